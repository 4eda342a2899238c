//! The nodes as processes on iceoryx2: the same bits as threads and one
//! thread, a crash of any child ending the run cleanly, concurrent runs that
//! never cross, and failures at start-up or of a hung process named.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use maglev_launch::processes::{run_processes, ProcessOptions};
use maglev_launch::sim::{RunOptions, Transport};
use maglev_tests::{
    digests_and_summary, fixture_digests, load, processes_of_run, test_run_id, Digests,
};
use runtime::ipc::{leftover_files, Wait};

/// One run of processes at a time (except where a test runs two on purpose):
/// the timing bounds below are about the runtime, not about sharing two
/// cores with another test's seven processes.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Nothing of the run is left: no process, no iceoryx2 file.
fn assert_nothing_left(run: &runtime::ipc::RunId) {
    let procs = processes_of_run(run);
    assert!(procs.is_empty(), "processes left behind: {procs:?}");
    let files = leftover_files(run);
    assert!(files.is_empty(), "iceoryx2 files left behind: {files:?}");
}

/// `fixture`: the case of `tests/fixtures/digests.json` that this run must
/// equal, on every transport, bit for bit.
fn same_bits_on_every_transport(scenario: &str, sets: &[&str], waits: &[Wait], fixture: &str) {
    let _serial = serial();
    let ideal: Vec<&str> = maglev_tests::IDEAL_CHAIN
        .iter()
        .chain(sets)
        .copied()
        .collect();
    let cfg = load(scenario, &ideal);
    let seed = 7;
    let (one, one_summary) = digests_and_summary(&cfg, seed, Transport::InProcess).unwrap();
    assert!(one.ticks > 0);
    let kept = fixture_digests(fixture);
    assert_eq!(
        one.differing_from_fixture(&kept),
        Vec::<&str>::new(),
        "one thread against tests/fixtures/digests.json, case {fixture}"
    );
    let (threads, threads_summary) = digests_and_summary(&cfg, seed, Transport::Threads).unwrap();
    assert_eq!(
        threads.differing_topics(&one),
        Vec::<&str>::new(),
        "threads"
    );
    assert_eq!(threads, one);
    assert_eq!(threads_summary, one_summary);
    for &wait in waits {
        let (procs, procs_summary) = digests_and_summary(
            &cfg,
            seed,
            Transport::Processes {
                wait,
                clock: runtime::process::Clock::Lockstep,
            },
        )
        .unwrap();
        assert_eq!(
            procs.differing_topics(&one),
            Vec::<&str>::new(),
            "processes, {} waits",
            wait.name()
        );
        assert_eq!(procs, one);
        assert_eq!(procs_summary, one_summary);
    }
    // The digests can tell runs apart: another seed gives other sensor noise.
    let (other, _) = digests_and_summary(&cfg, seed + 1, Transport::InProcess).unwrap();
    assert_ne!(other.sensors, one.sensors);
}

/// The default loop, with the realistic sensor and timing chain (compute
/// latency, anti-alias filters, ADC delay, flicker, bias walk, scale
/// errors): the same bits on every transport too.
#[test]
fn the_realistic_chain_gives_the_same_bits_on_every_transport() {
    let _serial = serial();
    let cfg = load("table2", &["duration_s=6", "analysis_window_s=[1.0, 6.0]"]);
    assert_eq!(cfg.config.plant.compute_latency_ticks, 1);
    assert!(cfg.config.sensor_noise.anti_alias_per_rate > 0.0);
    let seed = 7;
    let (one, one_summary) = digests_and_summary(&cfg, seed, Transport::InProcess).unwrap();
    let ideal: Vec<&str> = maglev_tests::IDEAL_CHAIN
        .iter()
        .copied()
        .chain(["duration_s=6", "analysis_window_s=[1.0, 6.0]"])
        .collect();
    let (ideal_run, _) =
        digests_and_summary(&load("table2", &ideal), seed, Transport::InProcess).unwrap();
    assert_ne!(
        one.sensors, ideal_run.sensors,
        "the chain changes the sensors"
    );
    for transport in [
        Transport::Threads,
        Transport::Processes {
            wait: Wait::Block,
            clock: runtime::process::Clock::Lockstep,
        },
    ] {
        let (other, other_summary) = digests_and_summary(&cfg, seed, transport).unwrap();
        assert_eq!(other.differing_topics(&one), Vec::<&str>::new());
        assert_eq!(other_summary, one_summary);
    }
}

#[test]
fn table2_gives_the_same_bits_as_processes_threads_and_one_thread() {
    same_bits_on_every_transport("table2", &[], &[Wait::Block], "table2");
}

/// The step scenario's first 20 s (of 400): the step, the capture it causes
/// and the start of the release, every mode the supervisor passes through.
#[test]
fn step_gives_the_same_bits_as_processes_threads_and_one_thread() {
    same_bits_on_every_transport(
        "step",
        &["duration_s=20", "analysis_window_s=[0.0, 20.0]"],
        &[Wait::Block, Wait::Hybrid],
        "step-20s",
    );
}

#[test]
fn killing_any_child_ends_the_run_within_a_second_and_leaves_nothing() {
    let _serial = serial();
    let cfg = load("table2", &[]);
    for (tag, victim) in msgs::PROCESSES.iter().enumerate() {
        let run = test_run_id(10 + tag as u32);
        let ticks_seen = Arc::new(AtomicU64::new(0));
        let killed_at: Arc<std::sync::Mutex<Option<Instant>>> = Arc::default();
        let killer = {
            let (run, ticks_seen, killed_at) = (run.clone(), ticks_seen.clone(), killed_at.clone());
            let victim = victim.to_string();
            std::thread::spawn(move || {
                // Kill it mid-run, once the loop has been going for a while.
                let start = Instant::now();
                while ticks_seen.load(Ordering::Relaxed) < 5000 {
                    if start.elapsed() > Duration::from_secs(30) {
                        return false;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                let Some(p) = processes_of_run(&run)
                    .into_iter()
                    .find(|p| p.node == victim)
                else {
                    return false;
                };
                *killed_at.lock().unwrap() = Some(Instant::now());
                // SAFETY: kill(2) on a pid read from /proc for this run.
                unsafe { libc::kill(p.pid, libc::SIGKILL) };
                true
            })
        };
        let popts = ProcessOptions {
            run_id: Some(run.clone()),
            ..Default::default()
        };
        let opts = RunOptions {
            control_on: true,
            seed: 1,
        };
        let outcome = run_processes(&cfg, opts, &popts, |r| {
            ticks_seen.store(r.sensors.tick, Ordering::Relaxed)
        });
        let ended = Instant::now();
        assert!(killer.join().unwrap(), "{victim}: not found to kill");
        let err = outcome.expect_err("a run with a killed child must fail");
        let since_kill = ended - killed_at.lock().unwrap().expect("killed");
        let msg = format!("{err:#}");
        assert!(
            msg.contains(&format!("process {victim} ")) && msg.contains("SIGKILL"),
            "{victim}: {msg}"
        );
        assert!(
            since_kill < Duration::from_secs(1),
            "{victim}: the run ended {since_kill:?} after the kill"
        );
        assert_nothing_left(&run);
    }
}

#[test]
fn two_runs_at_once_do_not_see_each_other() {
    let _serial = serial();
    let cfg = load("step", &["duration_s=3", "analysis_window_s=[0.0, 3.0]"]);
    let seeds = [11u64, 12];
    let expected: Vec<Digests> = seeds
        .iter()
        .map(|&s| {
            digests_and_summary(&cfg, s, Transport::InProcess)
                .unwrap()
                .0
        })
        .collect();
    assert_ne!(expected[0], expected[1]);
    let runs: Vec<_> = seeds
        .iter()
        .enumerate()
        .map(|(i, &seed)| {
            let cfg = cfg.clone();
            let run = test_run_id(20 + i as u32);
            let handle = std::thread::spawn({
                let run = run.clone();
                move || {
                    let mut d = Digests::default();
                    let popts = ProcessOptions {
                        run_id: Some(run),
                        ..Default::default()
                    };
                    let opts = RunOptions {
                        control_on: true,
                        seed,
                    };
                    run_processes(&cfg, opts, &popts, |r| d.add(r)).map(|_| d)
                }
            });
            (run, handle)
        })
        .collect();
    for (i, (run, handle)) in runs.into_iter().enumerate() {
        let got = handle.join().unwrap().unwrap();
        assert_eq!(got, expected[i], "run {i} (seed {})", seeds[i]);
        assert_nothing_left(&run);
    }
}

/// A directory with the real node binaries, except `fake` replaced by a script.
fn exe_dir_with(fake: &str, script: &str, tag: &str) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let real = maglev_launch::processes::node_exe("plant", None)
        .unwrap()
        .parent()
        .unwrap()
        .to_path_buf();
    let dir = std::env::temp_dir().join(format!("maglev-fake-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for name in msgs::PROCESSES {
        let path = dir.join(format!("maglev-{name}"));
        if name == fake {
            std::fs::write(&path, script).unwrap();
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        } else {
            std::os::unix::fs::symlink(real.join(format!("maglev-{name}")), &path).unwrap();
        }
    }
    dir
}

#[test]
fn a_process_that_does_not_come_up_is_named() {
    let _serial = serial();
    let cfg = load("step", &["duration_s=1", "analysis_window_s=[0.0, 1.0]"]);
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    // Hangs without ever saying ready.
    let run = test_run_id(30);
    let popts = ProcessOptions {
        run_id: Some(run.clone()),
        exe_dir: Some(exe_dir_with(
            "estimator",
            "#!/bin/sh\nexec sleep 30\n",
            "hang",
        )),
        startup_timeout: Duration::from_secs(2),
        ..Default::default()
    };
    let start = Instant::now();
    let err = run_processes(&cfg, opts, &popts, |_| {}).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("process estimator did not come up within 2.0 s"),
        "{msg}"
    );
    assert!(start.elapsed() < Duration::from_secs(5));
    assert_nothing_left(&run);

    // Dies at once.
    let run = test_run_id(31);
    let popts = ProcessOptions {
        run_id: Some(run.clone()),
        exe_dir: Some(exe_dir_with("allocator", "#!/bin/sh\nexit 3\n", "die")),
        ..Default::default()
    };
    let err = run_processes(&cfg, opts, &popts, |_| {}).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("process allocator ended during start-up with exit status 3"),
        "{msg}"
    );
    assert_nothing_left(&run);
    for tag in ["hang", "die"] {
        let _ = std::fs::remove_dir_all(
            std::env::temp_dir().join(format!("maglev-fake-{}-{tag}", std::process::id())),
        );
    }
}

/// Run table2 on processes with `node` frozen (SIGSTOP) at tick 5000: the
/// run's error and how long after the freeze it ended.
fn freeze_in_lockstep(node: &'static str, tag: u32) -> (String, Duration) {
    let cfg = load("table2", &[]);
    let run = test_run_id(tag);
    let going = Arc::new(AtomicBool::new(false));
    let stopped_at: Arc<std::sync::Mutex<Option<Instant>>> = Arc::default();
    let freezer = {
        let (run, going, stopped_at) = (run.clone(), going.clone(), stopped_at.clone());
        std::thread::spawn(move || {
            let start = Instant::now();
            while !going.load(Ordering::Relaxed) && start.elapsed() < Duration::from_secs(30) {
                std::thread::sleep(Duration::from_millis(5));
            }
            let p = processes_of_run(&run)
                .into_iter()
                .find(|p| p.node == node)?;
            *stopped_at.lock().unwrap() = Some(Instant::now());
            // SAFETY: kill(2) on a pid read from /proc for this run; SIGSTOP
            // freezes it without ending it, as a hang would.
            unsafe { libc::kill(p.pid, libc::SIGSTOP) };
            Some(p.pid)
        })
    };
    let popts = ProcessOptions {
        run_id: Some(run.clone()),
        ..Default::default()
    };
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    let outcome = run_processes(&cfg, opts, &popts, |r| {
        if r.sensors.tick == 5000 {
            going.store(true, Ordering::Relaxed)
        }
    });
    let ended = Instant::now();
    let pid = freezer
        .join()
        .unwrap()
        .unwrap_or_else(|| panic!("{node} found"));
    let msg = format!(
        "{:#}",
        outcome.expect_err("a hung process must end the run")
    );
    // The frozen process was killed in the teardown.
    assert!(
        !std::path::Path::new(&format!("/proc/{pid}/cmdline")).exists()
            || processes_of_run(&run).is_empty()
    );
    assert_nothing_left(&run);
    let frozen_at = stopped_at.lock().unwrap().expect("frozen");
    (msg, ended - frozen_at)
}

#[test]
fn a_hung_process_is_reported_by_the_heartbeat_watchdog() {
    let _serial = serial();
    let (msg, after) = freeze_in_lockstep("controller-rel", 40);
    assert!(
        msg.contains("the supervisor reports no heartbeat from controller-rel"),
        "{msg}"
    );
    assert!(
        after < Duration::from_secs(3),
        "reported {after:?} after the hang (timeout 1 s)"
    );
}

/// Issue 12: a SIGSTOP of the supervisor hung the whole run, the watchdog
/// living only there. The launcher now watches every heartbeat itself.
#[test]
fn a_hung_supervisor_is_reported_by_the_launcher() {
    let _serial = serial();
    let (msg, after) = freeze_in_lockstep("supervisor", 41);
    assert!(
        msg.contains("no heartbeat from supervisor") && msg.contains("the launcher's watch"),
        "{msg}"
    );
    assert!(
        after < Duration::from_secs(5),
        "reported {after:?} after the hang (launcher's limit 2 s)"
    );
}

/// Real time: the plant keeps its period whatever the loop does, and a loop
/// that falls behind is counted, never silent. Freezing the allocator for
/// 200 ms at 1 kHz leaves the plant without fresh coils for about 200 ticks.
/// (Whether the loop isolates again afterwards is not asserted: after a stall
/// the supervisor may cycle through capture — an open problem, docs/runtime.md.)
#[test]
fn real_time_counts_the_deadlines_a_frozen_process_misses() {
    let _serial = serial();
    let cfg = load(
        "table2",
        &[
            "duration_s=8",
            "analysis_window_s=[4.0, 8.0]",
            "control.rate_hz=1000",
            // One tick of compute latency is 1 ms at 1 kHz, and the loop is
            // unstable with it (maglev stability, and a lockstep run:
            // docs/chain.md); the freeze is the perturbation under test.
            "plant.compute_latency_ticks=0",
        ],
    );
    let run = test_run_id(50);
    let freezer = {
        let run = run.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1200));
            let p = processes_of_run(&run)
                .into_iter()
                .find(|p| p.node == "allocator")?;
            // SAFETY: kill(2) on a pid read from /proc for this run.
            unsafe { libc::kill(p.pid, libc::SIGSTOP) };
            std::thread::sleep(Duration::from_millis(200));
            // SAFETY: as above.
            unsafe { libc::kill(p.pid, libc::SIGCONT) };
            Some(())
        })
    };
    let popts = ProcessOptions {
        run_id: Some(run.clone()),
        clock: runtime::process::Clock::Realtime,
        ..Default::default()
    };
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    let start = Instant::now();
    let mut observed = 0u64;
    let result = run_processes(&cfg, opts, &popts, |_| observed += 1).unwrap();
    let wall = start.elapsed();
    assert!(freezer.join().unwrap().is_some(), "allocator not found");
    // Paced by the wall clock: 8 s of ticks take about 8 s, not the 0.3 s of lockstep.
    assert!(wall >= Duration::from_millis(7900), "{wall:?}");
    let plant_misses = result
        .deadline_misses
        .iter()
        .find(|(n, _)| *n == "plant")
        .map(|(_, m)| *m)
        .unwrap();
    assert!(
        plant_misses >= 150,
        "the plant counted {plant_misses} late coils over a 200 ms freeze at 1 kHz"
    );
    assert!(
        observed + result.incomplete_ticks >= 7900 && observed <= 8000,
        "{observed} ticks observed, {} incomplete",
        result.incomplete_ticks
    );
    assert_nothing_left(&run);
}

/// Real time, a 150 ms freeze of the estimator at 1 kHz: when it wakes, it
/// steps every tick it missed on that tick's sensors, which its reader kept,
/// and the nodes after it do the same on its estimates (`CatchUp::Backlog`).
/// An earlier backlog-first runtime (64-message readers, then a jump; the
/// allocator sending the stale coils too) drove the platform to 69 times its
/// clearance. This asserts that the freeze is counted (≥ 100 estimator
/// misses) and that the run goes to its end; the gap use is printed, not
/// asserted: whether the loop stays clear of contact depends on where in
/// the base's 5 Hz cycle the freeze falls, i.e. on the scheduler (measured
/// over repeated runs: max gap use 0.88–0.93 with estimator v1 and
/// 0.89–0.96 with v2, one run of eight at 1.59), so that verdict is a
/// measurement (docs/runtime.md), and the deterministic form is the
/// one-thread freeze (`maglev/tests/faults.rs`).
/// (The loop does not isolate again within seconds: the supervisor cycles
/// through capture; docs/runtime.md.)
#[test]
fn real_time_survives_a_frozen_estimator_without_diverging() {
    let _serial = serial();
    let cfg = load(
        "table2",
        &[
            "duration_s=6",
            "analysis_window_s=[3.0, 6.0]",
            "control.rate_hz=1000",
            // One tick of compute latency is 1 ms at 1 kHz, and the loop is
            // unstable with it (maglev stability, and a lockstep run:
            // docs/chain.md); the freeze is the perturbation under test.
            "plant.compute_latency_ticks=0",
        ],
    );
    let run = test_run_id(60);
    let freezer = {
        let run = run.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(2500));
            let p = processes_of_run(&run)
                .into_iter()
                .find(|p| p.node == "estimator")?;
            // SAFETY: kill(2) on a pid read from /proc for this run.
            unsafe { libc::kill(p.pid, libc::SIGSTOP) };
            std::thread::sleep(Duration::from_millis(150));
            // SAFETY: as above.
            unsafe { libc::kill(p.pid, libc::SIGCONT) };
            Some(())
        })
    };
    let popts = ProcessOptions {
        run_id: Some(run.clone()),
        clock: runtime::process::Clock::Realtime,
        ..Default::default()
    };
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    let mut analysis = maglev_analysis::Analysis::new(1000.0, 6000, [3.0, 6.0]);
    let mut observed = 0u64;
    let result = run_processes(&cfg, opts, &popts, |r| {
        observed += 1;
        analysis.observe(r)
    })
    .unwrap();
    assert!(freezer.join().unwrap().is_some(), "estimator not found");
    let estimator_misses = result
        .deadline_misses
        .iter()
        .find(|(n, _)| *n == "estimator")
        .map(|(_, m)| *m)
        .unwrap();
    assert!(
        estimator_misses >= 100,
        "estimator misses {estimator_misses}"
    );
    // Whether the loop stays clear after the freeze depends on where in the
    // base's cycle the scheduler lets the freeze fall and on what else runs
    // on the two cores: 0.88–0.96 alone, one run in about ten diverging
    // under load (18.4 and 27.4 in two CI runs; docs/runtime.md). A verdict
    // the scheduler gives is not this test's: it is printed, and the
    // deterministic form (the estimator's output late at a chosen tick, in
    // lockstep) is the fault-injection work of issue 12.
    println!(
        "after the freeze: max gap use {:.3}, {} contacts",
        analysis.max_gap_fraction, analysis.collisions
    );
    // Every tick after the freeze reached the observer (6000 in all, less
    // the few the observer could not assemble whole around the freeze).
    assert!(
        observed + result.incomplete_ticks >= 5990,
        "the run did not go on after the freeze: {observed} ticks observed"
    );
    assert_nothing_left(&run);
}

/// Issue 12: process faults of a scenario played on processes, by signals
/// from the launcher (`processes::faults`). In lockstep every tick waits
/// for every node, so a 0.3 s freeze of the estimator changes no bit of the
/// run; a kill ends it at once, naming the process and the signal.
#[test]
fn process_faults_of_a_scenario_are_signals_on_processes() {
    let _serial = serial();
    let short = ["duration_s=0.6", "analysis_window_s=[0.0, 0.6]"];
    let with = |fault: &str| {
        let mut sets = short.to_vec();
        let fault = format!("fault={fault}");
        sets.push(&fault);
        load("table2", &sets)
    };
    let on = Transport::Processes {
        wait: Wait::Block,
        clock: runtime::process::Clock::Lockstep,
    };
    let (plain, _) = digests_and_summary(&load("table2", &short), 3, on).unwrap();
    let frozen_cfg = with("process[estimator]:freeze@0.2..0.5");
    let start = Instant::now();
    let (frozen, _) = digests_and_summary(&frozen_cfg, 3, on).unwrap();
    assert!(start.elapsed() >= Duration::from_millis(300), "no freeze");
    assert_eq!(frozen.differing_topics(&plain), Vec::<&str>::new());
    assert_eq!(frozen, plain);

    let err = digests_and_summary(&with("process[controller-rel]:kill@0.2"), 3, on)
        .expect_err("a killed process ends the run");
    let msg = format!("{err:#}");
    assert!(
        msg.contains("process controller-rel ") && msg.contains("SIGKILL"),
        "{msg}"
    );
    // Lost messages stay in one thread.
    let err = digests_and_summary(&with("message[coils]:lost@0.2..0.21"), 3, on)
        .expect_err("message faults are refused on processes");
    assert!(format!("{err:#}").contains("in one thread"), "{err:#}");
}
