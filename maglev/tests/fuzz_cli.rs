//! `maglev fuzz` as CI runs it (a few thousand cases of each target, no
//! panic, one-line messages, memory within the bound), and damaged
//! recordings through the real commands: `maglev replay` and `maglev report`
//! end with exit 2 and one line on stderr, never with a crash or exit 0;
//! `--publish` onto a live run is refused the same way.

mod common;
use common::{maglev_in, scratch, text, Scratch};

use std::process::Output;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use replay::mutate::{mutate, records, Rng};

fn tmp(name: &str) -> Scratch {
    scratch("fuzzcli", name)
}

/// Exit 2 and one line on stderr.
fn assert_one_line_exit_2(out: &Output, what: &str) -> String {
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{what}: {stderr}");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "{what}: one line: {stderr}"
    );
    stderr
}

#[test]
fn the_ci_fuzz_of_both_readers_finds_nothing() {
    let d = tmp("ci");
    for (target, cases) in [("recording", "3000"), ("config", "2000")] {
        let out = maglev_in(
            &d.0,
            &["fuzz", target, "--cases", cases, "--seed", "12", "--quiet"],
        );
        let stdout = text(&out.stdout);
        assert!(
            out.status.success(),
            "{target}: {stdout}{}",
            text(&out.stderr)
        );
        assert!(stdout.contains(&format!("{cases} cases")), "{stdout}");
        assert!(stdout.contains(" 0 panics"), "{stdout}");
        assert!(
            stdout.contains(" 0 changed files read as clean"),
            "{stdout}"
        );
    }
}

#[test]
fn damaged_recordings_are_exit_2_with_one_line_from_replay_and_report() {
    let d = tmp("spawn");
    let out = maglev_in(
        &d.0,
        &[
            "run",
            "--quiet",
            "--record",
            "whole.mcap",
            "--set",
            "duration_s=0.4",
            "--set",
            "analysis_window_s=[0.2, 0.4]",
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let whole = std::fs::read(d.0.join("whole.mcap")).unwrap();
    let bad = d.0.join("bad.mcap");
    let bad_s = bad.to_str().unwrap();

    // The campaign's findings: a record claiming exabytes (an abort), a
    // flipped bit in a chunk (exit 0 with wrong data).
    let data_end = records(&whole)
        .into_iter()
        .find(|s| s.opcode == 0x0F)
        .unwrap();
    let mut huge = vec![0x05u8];
    huge.extend_from_slice(&6_869_167_407_908_061_332u64.to_le_bytes());
    huge.extend_from_slice(&[0; 16]);
    std::fs::write(
        &bad,
        [&whole[..data_end.at], &huge, &whole[data_end.at..]].concat(),
    )
    .unwrap();
    let e = assert_one_line_exit_2(&maglev_in(&d.0, &["report", bad_s]), "exabytes");
    assert!(e.contains("claims 6869167407908061332 bytes"), "{e}");
    let chunk = records(&whole)
        .into_iter()
        .filter(|s| s.opcode == 0x06)
        .nth(1)
        .unwrap();
    let mut flipped = whole.clone();
    flipped[chunk.at + chunk.len as usize / 2] ^= 0x20;
    std::fs::write(&bad, &flipped).unwrap();
    let e = assert_one_line_exit_2(
        &maglev_in(&d.0, &["replay", bad_s, "--all", "--quiet"]),
        "flipped bit",
    );
    assert!(e.contains("fails its CRC"), "{e}");

    // And cases of the fuzzer's, every CRC kept.
    let mut rng = Rng::new(99);
    let mut n = 0;
    while n < 10 {
        let (kind, bytes) = mutate(&whole, &whole, &mut rng);
        if !kind.keeps_crcs() || bytes == whole {
            continue;
        }
        n += 1;
        std::fs::write(&bad, &bytes).unwrap();
        let what = format!("{kind:?} (case {n})");
        assert_one_line_exit_2(&maglev_in(&d.0, &["report", bad_s]), &what);
        assert_one_line_exit_2(
            &maglev_in(&d.0, &["replay", bad_s, "--all", "--quiet"]),
            &what,
        );
    }
}

#[test]
fn publishing_onto_a_live_run_is_refused_unless_forced() {
    let d = tmp("live");
    let out = maglev_in(
        &d.0,
        &[
            "run",
            "--quiet",
            "--record",
            "r.mcap",
            "--set",
            "duration_s=0.05",
            "--set",
            "analysis_window_s=[0.0, 0.05]",
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let run = runtime::ipc::RunId::fresh();
    let live = runtime::ipc::Ipc::new(
        &run,
        "plant",
        runtime::ipc::Wait::Spin,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    let sensors = live.publisher(msgs::port::SENSORS).unwrap();
    let args = [
        "replay",
        "r.mcap",
        "--publish",
        "--speed",
        "0",
        "--run-id",
        run.as_str(),
    ];
    let e = assert_one_line_exit_2(&maglev_in(&d.0, &args), "live run");
    assert!(e.contains("is live") && e.contains("sensors"), "{e}");
    let forced = maglev_in(&d.0, &[&args[..], &["--force", "--quiet"]].concat());
    assert!(forced.status.success(), "{}", text(&forced.stderr));
    drop(sensors);
    drop(live);
    let _ = run.remove_stale_resources();
    let _ = run.remove_domain();
}
