//! Ctrl-C on `maglev run --transport processes`: the run ends with a message
//! and exit code 1, and no process or iceoryx2 file of it is left — whether
//! the signal reaches the launcher alone or, as a terminal's Ctrl-C does, the
//! whole process group.

use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use maglev_tests::{maglev_exe, processes_mentioning, runs_under};
use runtime::ipc::{leftover_files, RunId};

/// The run directory the launcher made under `tmp`, once all six are up.
fn wait_for_run(tmp: &std::path::Path) -> RunId {
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the run did not start"
        );
        if let Some(run) = runs_under(tmp).pop() {
            let tag = tmp.display().to_string();
            if processes_mentioning(&tag).len() >= 6 {
                return run;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn interrupt(whole_group: bool, tag: &str) {
    let tmp = std::env::temp_dir().join(format!("maglev-int-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let mut child = Command::new(maglev_exe())
        .args([
            "run",
            "--scenario",
            "table2",
            "--transport",
            "processes",
            "--record",
            tmp.join("interrupted.mcap").to_str().unwrap(),
            "--quiet",
        ])
        .env("TMPDIR", &tmp)
        .process_group(0)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run = wait_for_run(&tmp);
    // Interrupt once the recorder has written its first chunk (the file
    // holds only its header and schemas, ≈ 31 kB, until then), not after a
    // fixed time: on a loaded machine the nodes may not have stepped yet
    // 300 ms after they exist, and a recording without messages is not
    // what this test is about.
    let record = tmp.join("interrupted.mcap");
    let waited = Instant::now();
    while std::fs::metadata(&record).map_or(0, |m| m.len()) < 200_000 {
        assert!(
            waited.elapsed() < Duration::from_secs(60),
            "no chunk recorded in 60 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let target = if whole_group {
        -(child.id() as i32)
    } else {
        child.id() as i32
    };
    // SAFETY: kill(2) on the child we spawned (or its process group).
    unsafe { libc::kill(target, libc::SIGINT) };
    let sent = Instant::now();
    let out = loop {
        if let Some(_status) = child.try_wait().unwrap() {
            break child.wait_with_output().unwrap();
        }
        assert!(
            sent.elapsed() < Duration::from_secs(5),
            "still running 5 s after SIGINT"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    let left = processes_mentioning(&tmp.display().to_string());
    assert!(left.is_empty(), "processes left: {left:?}");
    let files = leftover_files(&run);
    assert!(files.is_empty(), "files left: {files:?}");
    // The recording is closed properly and says how the run ended.
    let rec = replay::read(&tmp.join("interrupted.mcap")).unwrap();
    assert_eq!(rec.truncated, None);
    let end = rec.end.expect("an end record");
    assert!(end.error.contains("interrupted"), "{end:?}");
    assert!(!rec.messages.coils.is_empty());
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn ctrl_c_ends_the_run_and_leaves_nothing() {
    interrupt(false, "launcher");
    interrupt(true, "group");
}
