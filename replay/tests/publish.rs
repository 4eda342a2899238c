//! Playback onto iceoryx2: a reader attached to the run gets every recorded
//! message, in order and bit for bit; a skipped topic gets nothing; a stalled
//! reader costs messages (counted) but never the playback; waiting for
//! readers that never come is an error; odd recordings are no panic; Ctrl-C
//! stops it cleanly. None of this may leave an iceoryx2 file of the run
//! behind.
//!
//! No assertion here is about time: the machine is shared and noisy.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::Duration;

use msgs::Topic;
use msgs::{Coils, Estimate, Health, Heartbeat, Sensors, Supervision, Truth, Wrench};
use replay::info::{RunEnd, RunInfo};
use replay::publish::{publish, PublishError, PublishOptions, PublishStats};
use replay::reader::Series;
use replay::recorder::{Recorder, RecorderOptions};
use replay::Recording;
use runtime::ipc::{leftover_files, In, Ipc, LossyIn, RunId, Wait, SUBSCRIBER_BUFFER};

/// Long enough for a subscriber thread to come up on a loaded machine; the
/// tests never wait it out unless something is broken.
const PATIENCE: Duration = Duration::from_secs(60);

fn scratch(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("maglev-publish-{}-{name}", std::process::id()))
}

fn info(ticks: u64) -> RunInfo {
    RunInfo {
        format_version: replay::info::FORMAT_VERSION,
        program_version: "test".into(),
        schema_version: msgs::SCHEMA_VERSION,
        scenario: "unit".into(),
        seed: 5,
        control: "on".into(),
        rate_hz: 1000.0,
        duration_s: ticks as f64 / 1000.0,
        ticks,
        transport: "processes".into(),
        clock: "realtime".into(),
        ..Default::default()
    }
}

/// A float per tick and slot, with the bit patterns a formatting or
/// conversion step would lose now and then: a NaN payload, -0.0, a subnormal.
fn f(k: u64, slot: u64) -> f64 {
    match (k + slot) % 17 {
        3 => f64::from_bits(0x7ff8_0000_0000_0000 | (k << 8) | slot),
        5 => -0.0,
        7 => f64::from_bits(k + 1),
        _ => (k as f64 + 0.1 * slot as f64) * 1e-3,
    }
}

fn fill<const N: usize>(k: u64, base: u64) -> [f64; N] {
    std::array::from_fn(|i| f(k, base + i as u64))
}

/// `ticks` ticks of every per-tick topic at 1 kHz, a heartbeat from each of
/// two processes every 10 ticks and a health report every 50. `finish`
/// false leaves the file as a killed recorder does.
fn write(path: &Path, ticks: u64, finish: bool) {
    let opts = RecorderOptions {
        chunk_size: 8192,
        ..Default::default()
    };
    let mut r = Recorder::create(path, &info(ticks), &[], opts).unwrap();
    for k in 0..ticks {
        let t = k * 1_000_000;
        let seq = k + 1;
        let s = Sensors {
            tick: k,
            base_accel_mps2: fill(k, 0),
            platform_accel_mps2: fill(k, 6),
            psd_m: fill(k, 12),
            coil_current_a: fill(k, 18),
            coils_tick: k.saturating_sub(1),
        };
        r.record(Topic::Sensors, 0, seq, t, t + 11, &s).unwrap();
        let truth = Truth {
            tick: k,
            base_pose: fill(k, 1),
            platform_acc: fill(k, 2),
            coil_current_a: fill(k, 3),
            max_gap_fraction: f(k, 4),
            ..Default::default()
        };
        r.record(Topic::Truth, 0, seq, t, t + 12, &truth).unwrap();
        let e = Estimate {
            tick: k,
            rel_pose: fill(k, 5),
            abs_disp: fill(k, 6),
            valid: (k % 2) as u32,
            rejected_channels: (k * 7) as u32,
            ..Default::default()
        };
        r.record(Topic::Estimate, 0, seq, t, t + 13, &e).unwrap();
        let abs = Wrench {
            tick: k,
            filtered: fill(k, 7),
            sliding: fill(k, 8),
            ..Default::default()
        };
        r.record(Topic::WrenchAbs, 0, seq, t, t + 14, &abs).unwrap();
        let rel = Wrench {
            tick: k,
            unfiltered: fill(k, 9),
            centring: fill(k, 10),
            ..Default::default()
        };
        r.record(Topic::WrenchRel, 0, seq, t, t + 15, &rel).unwrap();
        let sup = Supervision {
            tick: k,
            mode: if k < 50 {
                msgs::Mode::Levitate
            } else {
                msgs::Mode::Isolate
            },
            capture_weight: f(k, 11),
            centring_weight: f(k, 16),
            gap_fraction: fill(k, 12),
            max_gap_fraction: f(k, 13),
            collision_ticks: k / 3,
        };
        r.record(Topic::Supervision, 0, seq, t, t + 16, &sup)
            .unwrap();
        let c = Coils {
            tick: k,
            current_cmd_a: fill(k, 14),
            requested: fill(k, 15),
            achieved: fill(k, 16),
            saturation_scale: f(k, 17),
            failed_coils: k % 3,
        };
        r.record(Topic::Coils, 0, seq, t, t + 17, &c).unwrap();
        if k % 10 == 0 {
            for process in [1u32, 4] {
                let hb = Heartbeat {
                    process,
                    seq: k / 10 + 1,
                    ticks_done: k,
                    ..Default::default()
                };
                r.record(Topic::Heartbeat, process as usize, hb.seq, t, t, &hb)
                    .unwrap();
            }
        }
        if k % 50 == 0 {
            let h = Health {
                seq: k / 50 + 1,
                silent_mask: (k / 50) as u32,
                ..Default::default()
            };
            r.record(Topic::Health, 0, h.seq, t, t, &h).unwrap();
        }
    }
    if finish {
        r.finish(RunEnd {
            wall_s: ticks as f64 / 1000.0,
            ticks_observed: ticks,
            ..Default::default()
        })
        .unwrap();
    } else {
        r.flush().unwrap();
        std::mem::forget(r);
    }
}

fn recording(name: &str, ticks: u64, finish: bool) -> Recording {
    let path = scratch(name);
    write(&path, ticks, finish);
    let rec = replay::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    rec
}

/// What the process under development got.
#[derive(Default)]
struct Received {
    sensors: Vec<Sensors>,
    truth: Vec<Truth>,
    estimate: Vec<Estimate>,
    wrench_abs: Vec<Wrench>,
    wrench_rel: Vec<Wrench>,
    supervision: Vec<Supervision>,
    coils: Vec<Coils>,
    heartbeat: Vec<Heartbeat>,
    health: Vec<Health>,
    /// Sequence gaps the per-tick readers saw.
    gaps: u64,
}

impl Received {
    fn count(&self, t: Topic) -> usize {
        match t {
            Topic::Sensors => self.sensors.len(),
            Topic::Truth => self.truth.len(),
            Topic::Estimate => self.estimate.len(),
            Topic::WrenchAbs => self.wrench_abs.len(),
            Topic::WrenchRel => self.wrench_rel.len(),
            Topic::Supervision => self.supervision.len(),
            Topic::Coils => self.coils.len(),
            Topic::Heartbeat => self.heartbeat.len(),
            Topic::Health => self.health.len(),
            // Never played back.
            Topic::Trace => 0,
        }
    }
}

struct Readers {
    sensors: In<Sensors>,
    truth: In<Truth>,
    estimate: In<Estimate>,
    wrench_abs: In<Wrench>,
    wrench_rel: In<Wrench>,
    supervision: In<Supervision>,
    coils: In<Coils>,
    heartbeat: LossyIn<Heartbeat>,
    health: LossyIn<Health>,
}

fn drain<T>(input: &mut In<T>, into: &mut Vec<T>) -> usize
where
    T: runtime::ipc::Message + Copy + std::fmt::Debug + 'static,
{
    let before = into.len();
    while let Some(m) = input.try_recv().unwrap() {
        into.push(m);
    }
    into.len() - before
}

impl Readers {
    fn open(ipc: &Ipc) -> Readers {
        Readers {
            sensors: ipc.subscriber(msgs::port::SENSORS).unwrap(),
            truth: ipc.subscriber(msgs::port::TRUTH).unwrap(),
            estimate: ipc.subscriber(msgs::port::ESTIMATE).unwrap(),
            wrench_abs: ipc.subscriber(msgs::port::WRENCH_ABS).unwrap(),
            wrench_rel: ipc.subscriber(msgs::port::WRENCH_REL).unwrap(),
            supervision: ipc.subscriber(msgs::port::SUPERVISION).unwrap(),
            coils: ipc.subscriber(msgs::port::COILS).unwrap(),
            heartbeat: ipc.lossy_subscriber(msgs::port::HEARTBEAT).unwrap(),
            health: ipc.lossy_subscriber(msgs::port::HEALTH).unwrap(),
        }
    }

    /// Take everything waiting; how many messages that was.
    fn drain(&mut self, r: &mut Received) -> usize {
        let mut n = drain(&mut self.sensors, &mut r.sensors)
            + drain(&mut self.truth, &mut r.truth)
            + drain(&mut self.estimate, &mut r.estimate)
            + drain(&mut self.wrench_abs, &mut r.wrench_abs)
            + drain(&mut self.wrench_rel, &mut r.wrench_rel)
            + drain(&mut self.supervision, &mut r.supervision)
            + drain(&mut self.coils, &mut r.coils);
        self.heartbeat
            .drain(|m| {
                r.heartbeat.push(m);
                n += 1;
            })
            .unwrap();
        self.health
            .drain(|m| {
                r.health.push(m);
                n += 1;
            })
            .unwrap();
        n
    }

    fn gaps(&self) -> u64 {
        self.sensors.gaps()
            + self.truth.gaps()
            + self.estimate.gaps()
            + self.wrench_abs.gaps()
            + self.wrench_rel.gaps()
            + self.supervision.gaps()
            + self.coils.gaps()
    }
}

/// A process under development, attached to `run` as a thread with its own
/// iceoryx2 node before the playback starts: subscribes to every topic,
/// reads as things come (or, if `stalled`, not until the playback is over),
/// and ends once `done` is raised and nothing more is waiting.
///
/// A subscriber older than the publisher is connected to it only once it
/// next looks for samples, and until then loses what does not fit its
/// buffer, uncounted. `publish` leaves readers a grace period for that; a
/// test on a loaded machine cannot rely on one, so the reader also looks
/// once when the playback asks it to (`look`), which it does from the first
/// progress call, after its publishers exist and before the first send.
fn attach(
    run: &RunId,
    stalled: bool,
    done: &Arc<AtomicBool>,
) -> (JoinHandle<Received>, mpsc::Sender<()>, mpsc::Receiver<()>) {
    let run = run.clone();
    let done = done.clone();
    let (look, looks) = mpsc::channel();
    let (looked, seen) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        let ipc = Ipc::new(&run, "dev", Wait::Spin, Arc::new(AtomicBool::new(false))).unwrap();
        let mut readers = Readers::open(&ipc);
        let mut got = Received::default();
        loop {
            if looks.try_recv().is_ok() {
                readers.drain(&mut got);
                looked.send(()).unwrap();
            }
            // Read before draining: everything was sent before `done` rose,
            // so an empty pass after it means nothing more is coming.
            let finished = done.load(Ordering::SeqCst);
            let n = if stalled && !finished {
                0
            } else {
                readers.drain(&mut got)
            };
            if n == 0 {
                if finished {
                    break;
                }
                std::thread::sleep(Duration::from_micros(100));
            }
        }
        got.gaps = readers.gaps();
        got
    });
    (reader, look, seen)
}

/// The reader's node is gone: remove the run's domain, as the launcher would
/// once every process of a run has ended (the playback leaves it while a
/// reader is attached), and check nothing of the run is left.
fn assert_clean_after_reader(run: &RunId) {
    run.remove_domain().unwrap();
    assert_no_leftovers(run);
}

fn assert_no_leftovers(run: &RunId) {
    let files = leftover_files(run);
    assert!(files.is_empty(), "run {run} left {files:?}");
}

/// `got` is `recorded`, message for message and bit for bit.
fn assert_same<T: msgs::Fields + Copy>(topic: Topic, recorded: &Series<T>, got: &[T]) {
    assert_eq!(got.len(), recorded.len(), "{topic}: messages received");
    for (i, (e, m)) in recorded.entries.iter().zip(got).enumerate() {
        assert_eq!(
            msgs::first_difference(&e.msg, m),
            None,
            "{topic}: message {i} differs"
        );
    }
}

/// `got` appears in `recorded`, in order, bit for bit (a lossy topic).
fn assert_subsequence<T: msgs::Fields>(topic: Topic, recorded: &Series<T>, got: &[T]) {
    let mut rest = recorded.entries.iter();
    for (i, m) in got.iter().enumerate() {
        assert!(
            rest.any(|e| msgs::first_difference(&e.msg, m).is_none()),
            "{topic}: received message {i} is not the next recorded one"
        );
    }
}

/// Publish with a reader attached before playback starts; the reader's haul.
fn play_to_reader(
    rec: &Recording,
    opts: &PublishOptions,
    stalled: bool,
) -> (PublishStats, Vec<(u64, u64)>, Received) {
    let done = Arc::new(AtomicBool::new(false));
    let (reader, look, looked) = attach(&opts.run, stalled, &done);
    let mut calls = Vec::new();
    let result = publish(rec, opts, &mut |sent, total| {
        if calls.is_empty() {
            look.send(()).unwrap();
            looked.recv().unwrap();
        }
        calls.push((sent, total));
    });
    done.store(true, Ordering::SeqCst);
    let got = reader.join().unwrap();
    let stats = result.unwrap();
    (stats, calls, got)
}

fn assert_progress(calls: &[(u64, u64)], total: u64) {
    assert_eq!(calls.first(), Some(&(0, total)));
    assert_eq!(calls.last(), Some(&(total, total)));
    assert!(calls.windows(2).all(|w| w[0].0 <= w[1].0));
}

#[test]
fn a_reader_gets_every_message_in_order_and_bit_for_bit() {
    let rec = recording("all.mcap", 400, true);
    let run = RunId::fresh();
    let opts = PublishOptions {
        run: run.clone(),
        speed: None,
        skip: Vec::new(),
        wait_for_subscribers: Some(PATIENCE),
        force: false,
    };
    let (stats, calls, got) = play_to_reader(&rec, &opts, false);

    let total = rec.message_count() as u64;
    assert_eq!(stats.total, total);
    assert!(!stats.stopped);
    assert_eq!(stats.messages_sent(), total);
    for t in Topic::ALL.into_iter().filter(|t| *t != Topic::Trace) {
        assert_eq!(stats.sent[&t], rec.messages.count(t) as u64, "{t}: sent");
    }
    assert_eq!(stats.messages_dropped(), 0, "{:?}", stats.dropped);
    assert_progress(&calls, total);

    let m = &rec.messages;
    assert_eq!(m.coils.len(), 400);
    assert_same(Topic::Sensors, &m.sensors, &got.sensors);
    assert_same(Topic::Truth, &m.truth, &got.truth);
    assert_same(Topic::Estimate, &m.estimate, &got.estimate);
    assert_same(Topic::WrenchAbs, &m.wrench_abs, &got.wrench_abs);
    assert_same(Topic::WrenchRel, &m.wrench_rel, &got.wrench_rel);
    assert_same(Topic::Supervision, &m.supervision, &got.supervision);
    assert_same(Topic::Coils, &m.coils, &got.coils);
    assert_eq!(got.gaps, 0);
    // Heartbeats and health are lossy by design: whatever came is recorded.
    assert_subsequence(Topic::Heartbeat, &m.heartbeat, &got.heartbeat);
    assert_subsequence(Topic::Health, &m.health, &got.health);

    assert_clean_after_reader(&run);
}

#[test]
fn a_skipped_topic_gets_nothing() {
    let rec = recording("skip.mcap", 300, true);
    let run = RunId::fresh();
    let opts = PublishOptions {
        run: run.clone(),
        speed: None,
        skip: vec![Topic::Coils, Topic::Health],
        wait_for_subscribers: Some(PATIENCE),
        force: false,
    };
    let (stats, calls, got) = play_to_reader(&rec, &opts, false);

    let total = (rec.message_count() - rec.messages.coils.len() - rec.messages.health.len()) as u64;
    assert_eq!(stats.total, total);
    assert_eq!(stats.messages_sent(), total);
    assert!(!stats.sent.contains_key(&Topic::Coils));
    assert!(!stats.sent.contains_key(&Topic::Health));
    assert_progress(&calls, total);

    assert_eq!(got.coils.len(), 0, "the skipped topic got messages");
    assert_eq!(got.health.len(), 0, "the skipped topic got messages");
    let m = &rec.messages;
    assert_same(Topic::Sensors, &m.sensors, &got.sensors);
    assert_same(Topic::Truth, &m.truth, &got.truth);
    assert_same(Topic::Estimate, &m.estimate, &got.estimate);
    assert_same(Topic::WrenchAbs, &m.wrench_abs, &got.wrench_abs);
    assert_same(Topic::WrenchRel, &m.wrench_rel, &got.wrench_rel);
    assert_same(Topic::Supervision, &m.supervision, &got.supervision);

    assert_clean_after_reader(&run);
}

#[test]
fn a_stalled_reader_costs_counted_messages_not_the_paced_playback() {
    let ticks = 300;
    let rec = recording("stalled.mcap", ticks, true);
    let run = RunId::fresh();
    let opts = PublishOptions {
        run: run.clone(),
        // 0.3 s recorded, played at 4x: the deadline code runs, briefly.
        speed: Some(4.0),
        skip: Vec::new(),
        wait_for_subscribers: Some(PATIENCE),
        force: false,
    };
    let (stats, calls, got) = play_to_reader(&rec, &opts, true);

    let total = rec.message_count() as u64;
    assert_eq!(stats.messages_sent(), total);
    assert_progress(&calls, total);
    // The reader's buffer holds SUBSCRIBER_BUFFER messages; each one after
    // that is lost to it, and counted.
    for t in Topic::LOOP {
        assert_eq!(
            stats.dropped[&t],
            ticks - SUBSCRIBER_BUFFER as u64,
            "{t}: dropped"
        );
        assert!(got.count(t) <= SUBSCRIBER_BUFFER, "{t}: received");
    }
    assert!(!stats.dropped.contains_key(&Topic::Heartbeat));
    assert_subsequence(Topic::Sensors, &rec.messages.sensors, &got.sensors);
    assert_subsequence(Topic::Coils, &rec.messages.coils, &got.coils);

    assert_clean_after_reader(&run);
}

#[test]
fn waiting_for_readers_that_never_come_is_an_error() {
    let rec = recording("alone.mcap", 200, true);
    let run = RunId::fresh();
    let opts = PublishOptions {
        run: run.clone(),
        speed: None,
        skip: vec![Topic::Truth],
        wait_for_subscribers: Some(Duration::from_millis(200)),
        force: false,
    };
    let mut calls = 0;
    let e = publish(&rec, &opts, &mut |_, _| calls += 1).unwrap_err();
    match &e {
        PublishError::NoSubscribers { topics, .. } => {
            let want: Vec<Topic> = Topic::LOOP
                .into_iter()
                .filter(|t| *t != Topic::Truth)
                .collect();
            assert_eq!(*topics, want);
        }
        other => panic!("expected NoSubscribers, got {other}"),
    }
    let text = e.to_string();
    assert!(
        text.starts_with("no subscriber on sensors, estimate"),
        "{text}"
    );
    assert!(!text.contains('\n'), "{text}");
    assert_eq!(calls, 0, "nothing was sent");
    // The playback was the run's only node: it removed everything itself.
    assert_no_leftovers(&run);
}

#[test]
fn odd_recordings_play_or_fail_cleanly() {
    let run = RunId::fresh();
    let opts = |speed| PublishOptions {
        run: run.clone(),
        speed,
        skip: Vec::new(),
        wait_for_subscribers: Some(Duration::from_millis(1)),
        force: false,
    };
    let quiet = &mut |_: u64, _: u64| {};

    // No messages at all: nothing to wait for, nothing to send.
    let empty = recording("empty.mcap", 0, true);
    let stats = publish(&empty, &opts(Some(1.0)), quiet).unwrap();
    assert_eq!((stats.total, stats.messages_sent()), (0, 0));
    assert!(stats.sent.is_empty());
    assert_no_leftovers(&run);

    // A file a killed recorder left, and the same cut short mid-way.
    let unclosed = recording("unclosed.mcap", 250, false);
    assert!(unclosed.truncated.is_some());
    let no_wait = PublishOptions {
        wait_for_subscribers: None,
        ..opts(None)
    };
    let stats = publish(&unclosed, &no_wait, quiet).unwrap();
    assert_eq!(stats.messages_sent(), unclosed.message_count() as u64);
    assert_no_leftovers(&run);

    let path = scratch("cut.mcap");
    write(&path, 2000, true);
    let whole = std::fs::read(&path).unwrap();
    std::fs::write(&path, &whole[..whole.len() / 2]).unwrap();
    let cut = replay::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert!(cut.truncated.is_some());
    let stats = publish(&cut, &no_wait, quiet).unwrap();
    assert_eq!(stats.messages_sent(), cut.message_count() as u64);
    assert_no_leftovers(&run);

    // A recording put together by hand whose order names a missing message.
    let mut broken = empty.clone();
    broken.order.push((Topic::Coils, 7));
    let e = publish(&broken, &no_wait, quiet).unwrap_err();
    assert!(matches!(e, PublishError::BadOrder { index: 7, .. }), "{e}");

    for speed in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = publish(&unclosed, &opts(Some(speed)), quiet).unwrap_err();
        assert!(matches!(e, PublishError::BadSpeed(_)), "{e}");
    }
    assert_no_leftovers(&run);
}

/// The playback that `ctrl_c_stops_cleanly` interrupts, in a process of its
/// own: the signal flag is process-wide and never lowered, so raising it
/// here would stop every other test's playback.
#[test]
#[ignore = "run by ctrl_c_stops_cleanly, in a child process"]
fn ctrl_c_child() {
    // Run by hand (`--ignored`) it has no parent to stop it: nothing to do.
    let Ok(id) = std::env::var("MAGLEV_PUBLISH_RUN") else {
        return;
    };
    let run = RunId::new(&id).unwrap();
    let rec = recording(&format!("child-{run}.mcap"), 300, true);
    let opts = PublishOptions {
        run,
        // 0.3 s recorded, a thousand times slower: the signal comes first.
        speed: Some(0.001),
        skip: Vec::new(),
        wait_for_subscribers: None,
        force: false,
    };
    let stats = publish(&rec, &opts, &mut |sent, _| {
        if sent == 0 {
            // The handlers are in place: the parent may signal.
            println!("PLAYING");
            std::io::Write::flush(&mut std::io::stdout()).unwrap();
        }
    })
    .unwrap();
    println!(
        "STOPPED {} SENT {} OF {}",
        stats.stopped,
        stats.messages_sent(),
        stats.total
    );
}

#[test]
fn ctrl_c_stops_cleanly() {
    use std::io::BufRead;
    use std::process::{Command, Stdio};

    let run = RunId::fresh();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "ctrl_c_child", "--ignored", "--nocapture"])
        .env("MAGLEV_PUBLISH_RUN", run.as_str())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let (lines, seen) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if lines.send(line).is_err() {
                break;
            }
        }
    });
    let next = || seen.recv_timeout(PATIENCE);
    loop {
        match next() {
            Ok(line) if line == "PLAYING" => break,
            Ok(_) => {}
            Err(e) => {
                let _ = child.kill();
                panic!("the child never started playing ({e})");
            }
        }
    }
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let report = loop {
        match next() {
            Ok(line) if line.starts_with("STOPPED") => break line,
            Ok(_) => {}
            Err(e) => {
                let _ = child.kill();
                panic!("the child did not report ({e})");
            }
        }
    };
    assert!(child.wait().unwrap().success());
    let words: Vec<&str> = report.split(' ').collect();
    assert_eq!(words[1], "true", "{report}");
    let sent: u64 = words[3].parse().unwrap();
    let total: u64 = words[5].parse().unwrap();
    assert!(sent < total, "{report}");
    eprintln!("interrupted playback: {report}");
    assert_no_leftovers(&run);
}

/// A run whose loop already publishes (here: a node with a `/coils`
/// publisher, as a live run's allocator has) is refused, naming the topic;
/// `force` publishes anyway. A reader-only process on the run (the use of
/// `--run-id`) is not a live run: the tests above play to one.
#[test]
fn a_live_run_is_refused_unless_forced() {
    let rec = recording("live.mcap", 50, true);
    let run = RunId::fresh();
    let live = Ipc::new(
        &run,
        "allocator",
        Wait::Spin,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    let coils = live.publisher(msgs::port::COILS).unwrap();
    let opts = PublishOptions {
        run: run.clone(),
        speed: None,
        skip: Vec::new(),
        wait_for_subscribers: None,
        force: false,
    };
    let e = replay::publish::check_not_live(&rec, &opts).unwrap_err();
    let e2 = publish(&rec, &opts, &mut |_, _| {}).unwrap_err();
    for e in [&e, &e2] {
        assert!(
            matches!(e, PublishError::LiveRun { topics, .. } if topics == &vec![Topic::Coils]),
            "{e}"
        );
        let text = e.to_string();
        assert!(
            text.contains("is live") && text.contains("--force"),
            "{text}"
        );
        assert_eq!(text.lines().count(), 1, "{text}");
    }
    // The same run without the coils topic played is not refused.
    let skip_coils = PublishOptions {
        skip: vec![Topic::Coils],
        ..opts.clone()
    };
    replay::publish::check_not_live(&rec, &skip_coils).unwrap();
    let forced = PublishOptions {
        force: true,
        ..opts.clone()
    };
    let stats = publish(&rec, &forced, &mut |_, _| {}).unwrap();
    assert_eq!(stats.messages_sent(), rec.message_count() as u64);
    drop(coils);
    drop(live);
    // Once the live node is gone the run is no longer live.
    replay::publish::check_not_live(&rec, &opts).unwrap();
    let _ = run.remove_stale_resources();
    let _ = run.remove_domain();
    assert_no_leftovers(&run);
}
