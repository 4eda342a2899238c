//! Recording a run of processes and replaying it: every node identical on
//! every tick, a changed gain found at the first tick it matters, the
//! report's summary equal to the live run's, the official Python reader
//! decoding every message to the same bits, and a run killed with SIGKILL
//! leaving a file readable up to its last flush.

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use maglev_launch::sim::{RunOptions, Transport};
use maglev_tests::{fixtures_dir, load, maglev_exe, processes_mentioning};
use msgs::Digest;
use msgs::Topic;

/// A scratch directory, removed with everything in it when the test ends
/// (pass or fail).
fn scratch(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("maglev-rec-{tag}-"))
        .tempdir()
        .expect("a scratch directory")
}

fn maglev(args: &[&str]) -> Output {
    Command::new(maglev_exe())
        .args(args)
        .output()
        .expect("maglev runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The first tick where the absolute loop's output differs between the
/// whole loop run live with and without `set`, and the field: found without
/// the replay, so the replay's answer is checked, not repeated.
fn first_live_difference(set: &str) -> (u64, &'static str) {
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    let mut runs = Vec::new();
    for sets in [vec![], vec![set]] {
        let cfg = load("table2", &sets);
        let mut wrench = Vec::new();
        maglev_launch::Run::new(&cfg, opts)
            .on(Transport::InProcess)
            .go(|r| wrench.push(r.wrench_abs))
            .unwrap();
        runs.push(wrench);
    }
    runs[0]
        .iter()
        .zip(&runs[1])
        .find_map(|(a, b)| msgs::first_difference(a, b).map(|(f, ..)| (a.tick, f)))
        .expect("the gain changes the absolute loop's output")
}

#[test]
fn a_recorded_run_of_processes_replays_bit_for_bit_and_reports_its_summary() {
    let d = scratch("table2");
    let file = d.path().join("table2.mcap");
    let f = file.to_str().unwrap();
    let live = d.path().join("live.json");
    let out = maglev(&[
        "run",
        "--scenario",
        "table2",
        "--transport",
        "processes",
        "--record",
        f,
        "--summary",
        live.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("recorded: "),
        "{}",
        text(&out.stdout)
    );

    // Every node, every tick.
    let out = maglev(&["replay", f, "--all", "--quiet"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", text(&out.stderr));
    for node in replay::rerun::NodeKind::ALL {
        assert!(
            stdout.contains(&format!("{}: identical: 100000 ticks", node.name())),
            "{stdout}"
        );
    }

    // The report's summary is the live run's, field for field.
    let rep = d.path().join("report.json");
    let out = maglev(&["report", f, "--summary", rep.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(json(&rep), json(&live));

    // One gain changed: the absolute loop differs from the first tick where
    // it does live, on the same field; every other node stays identical.
    let set = "control.abs.k1=301";
    let (tick, field) = first_live_difference(set);
    let out = maglev(&["replay", f, "--all", "--set", set, "--quiet"]);
    let stdout = text(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{stdout}\n{}",
        text(&out.stderr)
    );
    let line = stdout
        .lines()
        .find(|l| l.starts_with("controller-abs:"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        line.contains(&format!(
            "MISMATCH at tick {tick}, topic wrench/abs, field {field}["
        )),
        "live runs first differ at tick {tick} in {field}; the replay says: {line}"
    );
    for node in replay::rerun::NodeKind::ALL {
        if node != replay::rerun::NodeKind::ControllerAbs {
            assert!(
                stdout.contains(&format!("{}: identical: 100000 ticks", node.name())),
                "{stdout}"
            );
        }
    }
    assert!(text(&out.stderr).contains("1 of 6 nodes differ"));
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The official Python reader's per-channel counts and digests of a file
/// (`tests/python/read_recording.py` in the venv of `tests/python/setup.sh`).
fn python_digests(file: &Path) -> serde_json::Value {
    let root = repo_root();
    let setup = Command::new("bash")
        .arg(root.join("tests/python/setup.sh"))
        .arg(root.join("target/python-venv"))
        .output()
        .expect("bash runs tests/python/setup.sh");
    assert!(
        setup.status.success(),
        "tests/python/setup.sh failed (the official Python MCAP reader is needed; \
         .ci/run installs Python): {}",
        text(&setup.stderr)
    );
    let stdout = text(&setup.stdout);
    let python = stdout.lines().last().unwrap().trim().to_string();
    let out = Command::new(&python)
        .arg(root.join("tests/python/read_recording.py"))
        .arg(file)
        .output()
        .expect("python runs");
    assert!(out.status.success(), "{}", text(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_official_python_reader_decodes_a_recording_of_processes_to_the_same_bits() {
    let d = scratch("python");
    let file = d.path().join("short.mcap");
    let out = maglev(&[
        "run",
        "--transport",
        "processes",
        "--set",
        "duration_s=2",
        "--set",
        "analysis_window_s=[1.0, 2.0]",
        "--record",
        file.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let rec = replay::read(&file).unwrap();
    let m = &rec.messages;
    let mut ours: BTreeMap<String, (usize, Digest)> = BTreeMap::new();
    fn digest<T: msgs::Fields + Copy>(s: &replay::reader::Series<T>) -> Digest {
        let mut d = Digest::default();
        s.messages().for_each(|x| d.add(x));
        d
    }
    let all = [
        (Topic::Sensors, digest(&m.sensors)),
        (Topic::Truth, digest(&m.truth)),
        (Topic::Estimate, digest(&m.estimate)),
        (Topic::WrenchAbs, digest(&m.wrench_abs)),
        (Topic::WrenchRel, digest(&m.wrench_rel)),
        (Topic::Supervision, digest(&m.supervision)),
        (Topic::Coils, digest(&m.coils)),
        (Topic::Heartbeat, digest(&m.heartbeat)),
        (Topic::Health, digest(&m.health)),
    ];
    for (t, dg) in all {
        ours.insert(t.channel(), (m.count(t), dg));
    }
    assert_eq!(m.coils.len(), 10_000);
    assert!(m.heartbeat.len() >= 6, "heartbeats are recorded too");
    let py = python_digests(&file);
    assert_eq!(py["truncated"], false);
    assert_eq!(py["messages"].as_u64(), Some(rec.message_count() as u64));
    for (channel, (count, dg)) in ours {
        let c = &py["channels"][&channel];
        if count == 0 {
            continue;
        }
        assert_eq!(c["count"].as_u64(), Some(count as u64), "{channel}");
        assert_eq!(
            c["digest"].as_str(),
            Some(format!("0x{:016x}", dg.0).as_str()),
            "{channel}"
        );
    }
}

/// The run's id, from the run directory the launcher made under `tmp`.
fn run_id_under(tmp: &Path) -> Option<runtime::ipc::RunId> {
    maglev_tests::runs_under(tmp).pop()
}

#[test]
fn a_run_killed_with_sigkill_leaves_a_recording_readable_up_to_the_last_flush() {
    let d = scratch("killed");
    let file = d.path().join("killed.mcap");
    let tmp = d.path().join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let mut child = Command::new(maglev_exe())
        .args([
            "run",
            "--scenario",
            "step",
            "--transport",
            "processes",
            "--record",
            file.to_str().unwrap(),
            "--quiet",
        ])
        .env("TMPDIR", &tmp)
        .process_group(0)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Let it record for a while: a few flush periods at least.
    let start = Instant::now();
    while std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0) < 8_000_000 {
        assert!(start.elapsed() < Duration::from_secs(60), "not recording");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    let killed_at_ns = runtime::ipc::mono_ns();
    child.kill().unwrap();
    child.wait().unwrap();

    // The file reads up to the cut; the report says so and still reports.
    let summary = d.path().join("killed.json");
    let out = maglev(&[
        "report",
        file.to_str().unwrap(),
        "--summary",
        summary.to_str().unwrap(),
    ]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains("truncated"), "{stderr}");
    let s = json(&summary);
    assert_eq!(s["scenario"], "step");
    assert_eq!(s["transport"], "processes");

    // What was lost: at most the last flush period (100 ms), plus the time
    // the launcher's subscribers lag behind the publishers.
    let rec = replay::read(&file).unwrap();
    assert!(rec.truncated.is_some());
    let last_ns = rec
        .messages
        .coils
        .entries
        .last()
        .expect("coils recorded")
        .publish_time_ns;
    let lost_ms = killed_at_ns.saturating_sub(last_ns) as f64 * 1e-6;
    println!(
        "killed after {} ticks recorded; the last recorded message was sent {lost_ms:.1} ms \
         before the kill",
        rec.messages.coils.len()
    );
    // How much is lost depends on the scheduler (16–55 ms on an idle
    // machine, 396 ms once with three builds on the two cores): measured
    // and printed, not asserted (docs/replay.md "Crash safety"). What does
    // not depend on it: what was recorded is every tick from the first, none
    // missing, and at least what was on disk before the kill.
    assert!(lost_ms >= 0.0, "a message recorded after the kill");
    for (i, e) in rec.messages.coils.entries.iter().enumerate() {
        assert_eq!(
            e.msg.tick, i as u64,
            "the recorded coils are a prefix of the run"
        );
    }
    assert!(
        std::fs::metadata(&file).unwrap().len() >= 8_000_000,
        "the file lost what was flushed before the kill"
    );

    // The readable part replays, and the truncation is the exit code's reason.
    let out = maglev(&[
        "replay",
        file.to_str().unwrap(),
        "--node",
        "estimator",
        "--quiet",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stdout).starts_with("estimator: identical: "),
        "{}",
        text(&out.stdout)
    );

    // The children end on the launcher's death (stdin closes); remove what
    // the killed launcher could not.
    let start = Instant::now();
    while !processes_mentioning(&tmp.display().to_string()).is_empty() {
        assert!(start.elapsed() < Duration::from_secs(10), "children left");
        std::thread::sleep(Duration::from_millis(20));
    }
    // What the next launcher's sweep does: the launcher is gone, so its run
    // directory, its node's files and the node counter go.
    if let Some(run) = run_id_under(&tmp) {
        runtime::ipc::sweep_stale_runs_in(&tmp, Duration::ZERO);
        let left = runtime::ipc::leftover_files(&run);
        assert!(left.is_empty(), "{left:?}");
    }
}

#[test]
fn a_recording_published_onto_iceoryx2_reaches_a_process_under_development() {
    let d = scratch("publish");
    let file = d.path().join("short.mcap");
    let out = maglev(&[
        "run",
        "--set",
        "duration_s=1",
        "--set",
        "analysis_window_s=[0.5, 1.0]",
        "--record",
        file.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let rec = replay::read(&file).unwrap();
    let run = maglev_tests::test_run_id(41);
    // A developer's estimator reads sensors: play those only.
    let mut child = Command::new(maglev_exe())
        .args([
            "replay",
            file.to_str().unwrap(),
            "--publish",
            "--speed",
            "0",
            "--run-id",
            run.as_str(),
            "--wait-subscribers",
            "30",
            "--skip",
            "truth",
            "--skip",
            "estimate",
            "--skip",
            "wrench/abs",
            "--skip",
            "wrench/rel",
            "--skip",
            "supervision",
            "--skip",
            "coils",
            "--quiet",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let ipc = runtime::ipc::Ipc::new(&run, "dev", runtime::ipc::Wait::Block, stop).unwrap();
    let mut sensors = ipc.subscriber(msgs::port::SENSORS).unwrap();
    let mut got = Vec::new();
    let start = Instant::now();
    while got.len() < rec.messages.sensors.len() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "got {}",
            got.len()
        );
        if child.try_wait().unwrap().is_some() {
            // It has sent everything it will: take what is waiting.
            while let Some(m) = sensors.try_recv().unwrap() {
                got.push(m);
            }
            break;
        }
        match sensors.try_recv().unwrap() {
            Some(m) => got.push(m),
            None => std::thread::sleep(Duration::from_micros(200)),
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(got.len(), rec.messages.sensors.len());
    assert!(
        text(&out.stderr).contains(&format!("on run id {run}")),
        "{}",
        text(&out.stderr)
    );
    for (a, b) in rec.messages.sensors.messages().zip(&got) {
        assert_eq!(msgs::first_difference(a, b), None, "tick {}", a.tick);
    }
    drop(sensors);
    drop(ipc);
    let _ = run.remove_domain();
}

#[test]
fn a_real_time_recording_with_a_stalled_node_replays_bit_for_bit_from_its_traces() {
    let d = scratch("realtime");
    let file = d.path().join("rt.mcap");
    let tmp = d.path().join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let mut child = Command::new(maglev_exe())
        .args([
            "run",
            "--transport",
            "processes",
            "--clock",
            "realtime",
            "--set",
            "control.rate_hz=1000",
            // 1 ms of latency at 1 kHz is unstable (docs/chain.md).
            "--set",
            "plant.compute_latency_ticks=0",
            "--set",
            "duration_s=4",
            "--set",
            "analysis_window_s=[1.0, 4.0]",
            "--record",
            file.to_str().unwrap(),
            "--summary",
            d.path().join("rt.json").to_str().unwrap(),
            "--quiet",
        ])
        .env("TMPDIR", &tmp)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Freeze the estimator for 150 ms mid-run: every node downstream falls
    // back on held inputs and steps the ticks it missed when it wakes.
    let start = Instant::now();
    let estimator = loop {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the run did not start"
        );
        if child.try_wait().unwrap().is_some() {
            let out = child.wait_with_output().unwrap();
            panic!("the run ended before it was seen: {}", text(&out.stderr));
        }
        let found = run_id_under(&tmp).and_then(|run| {
            maglev_tests::processes_of_run(&run)
                .into_iter()
                .find(|p| p.node == "estimator")
        });
        if let Some(p) = found {
            break p.pid;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    std::thread::sleep(Duration::from_millis(2000));
    // SAFETY: kill(2) on a pid read from /proc for this run.
    unsafe { libc::kill(estimator, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(150));
    // SAFETY: as above.
    unsafe { libc::kill(estimator, libc::SIGCONT) };
    let out = child.wait_with_output().unwrap();
    // Exit 3 is a run that failed physically (a collision, Safe): at 1 kHz in
    // real time on a shared two-core machine that is the scheduler's doing
    // (docs/runtime.md), not this test's verdict, which is the replay below.
    assert!(
        matches!(out.status.code(), Some(0 | 3)),
        "{}",
        text(&out.stderr)
    );
    let s = json(&d.path().join("rt.json"));
    let estimator_misses = s["deadline_misses_by_process"]["estimator"]
        .as_u64()
        .unwrap();
    assert!(
        estimator_misses >= 100,
        "estimator misses {estimator_misses}"
    );
    assert_eq!(s["dropped_messages"], 0);

    let rec = replay::read(&file).unwrap();
    let out = maglev(&["replay", file.to_str().unwrap(), "--all", "--quiet"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", text(&out.stderr));
    for node in replay::rerun::NodeKind::ALL {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("{}:", node.name())))
            .unwrap_or_else(|| panic!("{stdout}"));
        assert!(line.contains(": identical: "), "{line}");
        let n: u64 = line
            .rsplit(": identical: ")
            .next()
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .unwrap();
        // Every step the process traced is replayed, none dropped. How many
        // steps that is belongs to the scheduler (CI saw the estimator
        // publish 2887 of 4000 ticks after its 150 ms stop, and in Safe the
        // loops stop), so it is the recording's count that is compared.
        let process = msgs::process_index(node.name()).map(|i| i as u32);
        let traced = rec
            .messages
            .trace
            .messages()
            .filter(|t| Some(t.process) == process)
            .count() as u64;
        assert!(n > 0, "{line}");
        assert_eq!(n, traced, "{line}");
        println!("{line}");
    }
    // A changed gain still shows, at a traced step.
    let out = maglev(&[
        "replay",
        file.to_str().unwrap(),
        "--node",
        "controller-rel",
        "--set",
        "control.rel.c1=2.5",
        "--quiet",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stdout).contains("controller-rel: MISMATCH at tick"));
}

/// Recordings made at commit 29e959c, before the graph was declared once
/// (issue 10; `tests/fixtures/README.md`): every node of each still replays
/// identical on every step it took, so the rewiring kept both the bits and
/// the order in which each node reads its inputs (real time's traces index
/// them).
#[test]
fn recordings_made_before_the_graph_was_declared_once_replay_identical() {
    let cases: [(&str, [u64; 6]); 2] = [
        ("table2-0.3s-lockstep.mcap", [1500; 6]),
        (
            "table2-1.5s-realtime-1khz-stalled.mcap",
            [1500, 1362, 1352, 1343, 1347, 1338],
        ),
    ];
    for (name, steps) in cases {
        let file = fixtures_dir().join(name);
        let out = maglev(&["replay", file.to_str().unwrap(), "--all", "--quiet"]);
        let stdout = text(&out.stdout);
        assert!(
            out.status.success(),
            "{name}: {stdout}\n{}",
            text(&out.stderr)
        );
        for (node, n) in replay::rerun::NodeKind::ALL.into_iter().zip(steps) {
            let line = format!("{}: identical: {n} ticks", node.name());
            assert!(
                stdout.lines().any(|l| l == line),
                "{name}: expected `{line}` in\n{stdout}"
            );
        }
    }
}
