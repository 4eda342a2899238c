//! What a run keeps from other local users (issue 12, local attack surface),
//! and what is left after its launcher is killed:
//! - another user can read none of a running run's files (specs, iceoryx2's
//!   root, its objects in /dev/shm), nor open the node counter, nor add a
//!   file, and the run completes undisturbed;
//! - a private directory made first by another user (or a symbolic link in
//!   its place) is refused, never used; so is a node counter made first;
//! - after a SIGKILL of the launcher, the next run removes everything of the
//!   dead one.
//!
//! The other user is uid 65534 through `setpriv`, which needs root: without
//! root or `setpriv` those tests say SKIPPED on stderr and pass (CI runs as
//! root, so there they run).

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use maglev_tests::{maglev_exe, processes_mentioning, runs_under, test_run_id};
use runtime::ipc::{leftover_files, node_counter_path, private_dir_in, Ipc, RunId, Wait};

const OTHER: u32 = 65534;

/// One launcher at a time: two cores.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Whether another user can be impersonated; if not, say why on stderr.
fn other_user_available(test: &str) -> bool {
    // SAFETY: geteuid(2) cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED {test}: needs root to act as uid {OTHER} through setpriv");
        return false;
    }
    let ok = Command::new("setpriv")
        .arg("--version")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("SKIPPED {test}: setpriv (util-linux) not found");
    }
    ok
}

/// `sh -c script` as the other user, `args` as `$1…`.
fn as_other(script: &str, args: &[&Path]) -> Output {
    Command::new("setpriv")
        .args([
            &format!("--reuid={OTHER}"),
            &format!("--regid={OTHER}"),
            "--clear-groups",
            "--",
            "sh",
            "-c",
            script,
            "sh",
        ])
        .args(args)
        .output()
        .expect("setpriv runs")
}

/// A scratch temp directory shared like /tmp (1777), so that only the
/// modes of what the run makes inside keep the other user out.
fn shared_tmp(tag: &str) -> tempfile::TempDir {
    let d = tempfile::Builder::new()
        .prefix(&format!("maglev-private-{tag}-"))
        .tempdir()
        .expect("a scratch directory");
    std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o1777)).unwrap();
    d
}

fn launch(tmp: &Path, sets: &[&str]) -> Child {
    let mut args = vec!["run", "--scenario", "table2", "--transport", "processes"];
    for s in sets {
        args.extend(["--set", s]);
    }
    args.extend(["--no-record", "--quiet"]);
    Command::new(maglev_exe())
        .args(args)
        .env("TMPDIR", tmp)
        .process_group(0)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("maglev starts")
}

/// The run a launcher with `TMPDIR=tmp` started, once its six processes are up.
fn wait_for_run(tmp: &Path, launcher: &mut Child) -> RunId {
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the run did not start"
        );
        assert!(
            launcher.try_wait().unwrap().is_none(),
            "the run ended early"
        );
        if let Some(run) = runs_under(tmp).pop() {
            if processes_mentioning(&tmp.display().to_string()).len() >= 6 {
                return run;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn wait_for_no_process(tmp: &Path) {
    let start = Instant::now();
    while !processes_mentioning(&tmp.display().to_string()).is_empty() {
        assert!(start.elapsed() < Duration::from_secs(20), "processes left");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn mode(p: &Path) -> u32 {
    std::fs::symlink_metadata(p).unwrap().mode() & 0o7777
}

fn short_run() -> [&'static str; 2] {
    ["duration_s=4", "analysis_window_s=[1.0, 4.0]"]
}

#[test]
fn another_user_can_neither_read_nor_disturb_a_running_run() {
    if !other_user_available("another_user_can_neither_read_nor_disturb_a_running_run") {
        return;
    }
    let _serial = serial();
    let d = shared_tmp("read");
    let tmp = d.path();
    // 8 s simulated (40,000 lockstep ticks): seconds of wall time, far more
    // than the checks below take (checked after them).
    let mut launcher = launch(tmp, &["duration_s=8", "analysis_window_s=[2.0, 8.0]"]);
    let run = wait_for_run(tmp, &mut launcher);

    let private = private_dir_in(tmp);
    let run_dir = run.run_dir();
    let root = run.iceoryx_root();
    let root_parent = root.parent().unwrap().to_path_buf();
    let specs: Vec<PathBuf> = std::fs::read_dir(&run_dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    let shm: Vec<PathBuf> = leftover_files(&run)
        .into_iter()
        .filter(|p| p.starts_with("/dev/shm"))
        .collect();
    let counter = node_counter_path(&run);
    assert!(shm.contains(&counter), "no node counter among {shm:?}");
    assert!(specs.len() >= 6, "{specs:?}");

    // What the run made, as its owner sees it.
    for dir in [&private, &run_dir, &root_parent, &root] {
        assert_eq!(mode(dir), 0o700, "{}", dir.display());
    }
    for f in &specs {
        assert_eq!(mode(f), 0o600, "{}", f.display());
    }
    for f in &shm {
        let md = std::fs::symlink_metadata(f).unwrap();
        assert_eq!(md.uid(), 0, "{}", f.display());
        assert_eq!(md.mode() & 0o077, 0, "{} is {:o}", f.display(), md.mode());
    }

    // What the other user can do with it: nothing.
    let readable = |p: &Path| as_other("cat \"$1\" > /dev/null", &[p]).status.success();
    let writable = |p: &Path| as_other(": >> \"$1\"", &[p]).status.success();
    for f in specs.iter().chain(&shm) {
        assert!(f.exists(), "{} went away before it was tried", f.display());
        assert!(!readable(f), "uid {OTHER} read {}", f.display());
        assert!(!writable(f), "uid {OTHER} opened {} to write", f.display());
    }
    for dir in [&private, &run_dir, &root_parent, &root] {
        assert!(
            !as_other("ls \"$1\"", &[dir]).status.success(),
            "uid {OTHER} listed {}",
            dir.display()
        );
        assert!(
            !as_other(": > \"$1/x\"", &[dir]).status.success(),
            "uid {OTHER} made a file in {}",
            dir.display()
        );
    }
    // The node counter cannot be made anew either (it exists, and is ours).
    assert!(!as_other("rm \"$1\"", &[&counter]).status.success());
    assert!(counter.exists());
    assert!(
        launcher.try_wait().unwrap().is_none(),
        "the run ended before every check was made (they need it running)"
    );

    // The run was not disturbed: it completes, and leaves nothing.
    let out = launcher.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_for_no_process(tmp);
    let left = leftover_files(&run);
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn a_private_directory_squatted_by_another_user_is_refused_never_used() {
    if !other_user_available("a_private_directory_squatted_by_another_user_is_refused_never_used") {
        return;
    }
    let _serial = serial();
    let d = shared_tmp("squat");
    let tmp = d.path();
    let private = private_dir_in(tmp);
    let decoy = tmp.join("decoy");
    // A directory made first, open to all; then a symbolic link to one.
    for script in [
        "mkdir -m 777 \"$1\"",
        "mkdir -m 777 \"$2\" && ln -s \"$2\" \"$1\"",
    ] {
        let made = as_other(script, &[&private, &decoy]);
        assert!(made.status.success(), "{made:?}");
        let out = launch(tmp, &short_run()).wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "ran in a squatted directory");
        assert!(stderr.contains("refusing to use it"), "{stderr}");
        assert!(
            stderr.contains(&private.display().to_string()),
            "names the path: {stderr}"
        );
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
        let target = if decoy.exists() { &decoy } else { &private };
        let inside: Vec<_> = std::fs::read_dir(target).unwrap().flatten().collect();
        assert!(inside.is_empty(), "wrote into it: {inside:?}");
        let owner = std::fs::symlink_metadata(&private).unwrap().uid();
        assert_eq!(owner, OTHER, "left as it was");
        assert!(as_other("rm -rf \"$1\" \"$2\"", &[&private, &decoy])
            .status
            .success());
    }
    // Once it is gone, the run makes its own and runs.
    let out = launch(tmp, &short_run()).wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(mode(&private), 0o700);
}

#[test]
fn a_node_counter_made_first_by_another_user_is_refused() {
    if !other_user_available("a_node_counter_made_first_by_another_user_is_refused") {
        return;
    }
    let run = test_run_id(1);
    let counter = node_counter_path(&run);
    let made = as_other("umask 0; : > \"$1\"", &[&counter]);
    assert!(made.status.success(), "{made:?}");
    let stop = Arc::new(AtomicBool::new(false));
    let refused = Ipc::new(&run, "probe", Wait::Block, stop).err();
    let _ = std::fs::remove_file(&counter);
    let e = refused
        .expect("a node on someone else's counter")
        .to_string();
    assert!(e.contains(&format!("owned by uid {OTHER}")), "{e}");
    assert!(e.contains("refusing to use it"), "{e}");
    assert!(leftover_files(&run).is_empty());
}

#[test]
fn after_a_sigkill_of_the_launcher_the_next_run_leaves_nothing_of_it() {
    let _serial = serial();
    let d = shared_tmp("killed");
    let tmp = d.path();
    let mut launcher = launch(tmp, &[]);
    let dead = wait_for_run(tmp, &mut launcher);
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    // Its children stop when their stdin closes; the launcher could clean
    // nothing: its run directory and its node counter, at least, are left.
    wait_for_no_process(tmp);
    let left = leftover_files(&dead);
    assert!(left.contains(&dead.run_dir()), "{left:?}");
    assert!(left.contains(&node_counter_path(&dead)), "{left:?}");

    // The next run (of the same user, same temp directory) sweeps it.
    let out = launch(tmp, &short_run()).wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left = leftover_files(&dead);
    assert!(left.is_empty(), "left of the killed run: {left:?}");
    assert_eq!(runs_under(tmp), Vec::<RunId>::new(), "run directories");
}
