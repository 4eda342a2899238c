//! The official Python MCAP reader (`mcap` with `mcap-ros2-support`) reads
//! every message of a recording and decodes it, from the schema in the file,
//! to the same bits the recorder was given: per channel, the count and the
//! `msgs::Digest` that `tests/python/read_recording.py` computes equal the
//! ones computed here. Needs Python 3 with venv (3.11 tested; .ci/run installs it); the venv
//! comes from `tests/python/setup.sh`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use msgs::Topic;
use msgs::{
    Coils, Digest, Estimate, Fields, FieldsMut, Health, Heartbeat, Mode, Sensors, Slot,
    Supervision, Truth, Wrench,
};
use replay::codec::Recordable;
use replay::info::{RunEnd, RunInfo};
use replay::recorder::{Attachment, Compression, Recorder, RecorderOptions};

const TICKS: u64 = 300;
const CONFIG: &[u8] = b"[control]\nrate_hz = 1000\n";

/// A file in the system's temp directory, unique to this process, removed
/// when dropped so a failing assertion leaves nothing behind.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        Scratch(std::env::temp_dir().join(format!(
            "maglev-python-reader-{}-{name}",
            std::process::id()
        )))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("replay sits in the workspace")
        .to_path_buf()
}

/// The venv's python, set up once per test process.
fn python() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| {
        // Absent Python must fail the test, not skip it: a skipped check
        // would let CI go green on a machine that never ran the reader.
        let base = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
        match Command::new(&base).arg("--version").output() {
            Ok(out) if out.status.success() => {}
            Ok(out) => panic!(
                "`{base} --version` failed ({}): this test needs Python 3 (3.11 tested) with venv and pip \
                 (set PYTHON to another interpreter)\n{}",
                out.status,
                String::from_utf8_lossy(&out.stderr)
            ),
            Err(e) => panic!(
                "cannot run `{base}` ({e}): this test needs Python 3 (3.11 tested) with venv and pip \
                 to check recordings with the official Python MCAP reader \
                 (set PYTHON to another interpreter)"
            ),
        }
        let root = repo_root();
        let venv = root.join("target").join("python-venv");
        let out = Command::new("bash")
            .arg(root.join("tests/python/setup.sh"))
            .arg(&venv)
            .current_dir(&root)
            .output()
            .expect("run bash tests/python/setup.sh");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "tests/python/setup.sh failed ({}):\n{stdout}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        let python = PathBuf::from(
            stdout
                .lines()
                .last()
                .expect("setup.sh prints python")
                .trim(),
        );
        assert!(
            python.exists(),
            "setup.sh printed {python:?}, which is not there"
        );
        python
    })
}

/// Runs the reader script: its exit status, stdout and stderr.
fn read_with_python(path: &Path) -> (i32, String, String) {
    let out = Command::new(python())
        .arg(repo_root().join("tests/python/read_recording.py"))
        .arg(path)
        .output()
        .expect("run read_recording.py");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn read_json(path: &Path) -> serde_json::Value {
    let (code, stdout, stderr) = read_with_python(path);
    assert_eq!(code, 0, "read_recording.py {path:?} failed:\n{stderr}");
    // Shown with --nocapture, and by cargo for a failing test.
    println!("{}: {stdout}", path.display());
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("not JSON ({e}):\n{stdout}"))
}

/// splitmix64: every bit pattern is equally likely, so plain random f64s
/// already include NaNs with payloads now and then.
fn next(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The values a float encoding is most likely to get wrong.
const SPECIAL_F64: [u64; 12] = [
    0x7ff8_dead_beef_0001, // quiet NaN with a payload
    0x7ff0_0000_0000_0abc, // signalling NaN
    0xfff8_0000_0000_0001, // NaN with the sign bit
    0x8000_0000_0000_0000, // −0.0
    0x7ff0_0000_0000_0000, // +∞
    0xfff0_0000_0000_0000, // −∞
    0x0000_0000_0000_0001, // smallest subnormal
    0x000f_ffff_ffff_ffff, // largest subnormal
    0x8005_5555_5555_5555, // negative subnormal
    0x7fef_ffff_ffff_ffff, // f64::MAX
    0x0010_0000_0000_0000, // f64::MIN_POSITIVE
    0x3ff0_0000_0000_0001, // 1 + ε
];

/// Every scalar of `msg` from the generator: about one float in four special.
fn fill<T: FieldsMut>(msg: &mut T, rng: &mut u64) {
    msg.fields_mut(&mut |_, _, slot| {
        let r = next(rng);
        match slot {
            Slot::F64(x) => {
                *x = if r.is_multiple_of(4) {
                    f64::from_bits(SPECIAL_F64[(r >> 8) as usize % SPECIAL_F64.len()])
                } else {
                    f64::from_bits(next(rng))
                }
            }
            Slot::U64(x) => {
                *x = match r % 3 {
                    0 => u64::MAX - (r >> 60),
                    1 => r >> 40,
                    _ => next(rng),
                }
            }
            Slot::U32(x) => {
                *x = if r.is_multiple_of(3) {
                    u32::MAX
                } else {
                    (r >> 32) as u32
                }
            }
            Slot::Mode(m) => *m = Mode::ALL[(r >> 8) as usize % Mode::ALL.len()],
        }
    });
}

/// What the recorder was given, per channel: the digest after each message
/// (`prefix[n]` covers the first n), so a cut file can be checked too.
#[derive(Default)]
struct Expected {
    prefix: BTreeMap<String, Vec<Digest>>,
}

impl Expected {
    fn add<T: Fields>(&mut self, topic: Topic, msg: &T) {
        let p = self
            .prefix
            .entry(topic.channel())
            .or_insert_with(|| vec![Digest::default()]);
        let mut d = *p.last().unwrap();
        d.add(msg);
        p.push(d);
    }

    fn count(&self, channel: &str) -> usize {
        self.prefix[channel].len() - 1
    }
}

fn info() -> RunInfo {
    RunInfo {
        format_version: replay::info::FORMAT_VERSION,
        program_version: "test".into(),
        schema_version: msgs::SCHEMA_VERSION,
        scenario: "python-reader".into(),
        seed: 11,
        control: "on".into(),
        rate_hz: 1000.0,
        duration_s: TICKS as f64 / 1000.0,
        ticks: TICKS,
        transport: "processes".into(),
        clock: "lockstep".into(),
        ..Default::default()
    }
}

struct Writer<'a> {
    rec: Recorder,
    expected: &'a mut Expected,
}

impl Writer<'_> {
    fn put<T: Recordable>(&mut self, topic: Topic, source: usize, seq: u64, t: u64, msg: &T) {
        self.rec.record(topic, source, seq, t, t + 7, msg).unwrap();
        self.expected.add(topic, msg);
    }
}

/// Every topic for `TICKS` ticks, heartbeats from every process at
/// staggered rates (several in one tick share a log time), health every
/// tenth tick and the supervisor cycling through every mode.
fn write(path: &Path, compression: Compression) -> Expected {
    let mut expected = Expected::default();
    let opts = RecorderOptions {
        compression,
        // Many small chunks, so a cut file loses only its last few ticks.
        chunk_size: 4096,
        ..Default::default()
    };
    let rec = Recorder::create(
        path,
        &info(),
        &[Attachment {
            name: replay::info::CONFIG_ATTACHMENT,
            media_type: "application/toml",
            data: CONFIG,
        }],
        opts,
    )
    .unwrap();
    let mut w = Writer {
        rec,
        expected: &mut expected,
    };
    let mut rng = 0x5eed_u64;
    let mut hb_seq = [0u64; msgs::PROCESSES.len()];
    let mut health_seq = 0;
    for k in 0..TICKS {
        let t = k * 1_000_000;
        let seq = k + 1;
        macro_rules! per_tick {
            ($ty:ty, $($topic:expr),+) => {{
                let mut m = <$ty>::default();
                fill(&mut m, &mut rng);
                m.tick = k;
                $(w.put($topic, 0, seq, t, &m);)+
            }};
        }
        per_tick!(Sensors, Topic::Sensors);
        per_tick!(Truth, Topic::Truth);
        per_tick!(Estimate, Topic::Estimate);
        per_tick!(Wrench, Topic::WrenchAbs);
        per_tick!(Wrench, Topic::WrenchRel);
        let mut sup = Supervision::default();
        fill(&mut sup, &mut rng);
        sup.tick = k;
        // Every mode many times over, whatever the generator draws.
        sup.mode = Mode::ALL[k as usize % Mode::ALL.len()];
        w.put(Topic::Supervision, 0, seq, t, &sup);
        per_tick!(Coils, Topic::Coils);
        for p in 0..msgs::PROCESSES.len() {
            if k % (p as u64 + 2) == 0 {
                hb_seq[p] += 1;
                let mut hb = Heartbeat::default();
                fill(&mut hb, &mut rng);
                hb.process = p as u32;
                hb.seq = hb_seq[p];
                w.put(Topic::Heartbeat, p, hb.seq, t, &hb);
            }
        }
        // Real-time step traces: u64 arrays, from several processes.
        for p in 0..3u32 {
            let mut tr = msgs::Trace::default();
            fill(&mut tr, &mut rng);
            tr.process = p;
            tr.tick = k;
            w.put(Topic::Trace, p as usize, k + 1, t, &tr);
        }
        if k % 10 == 0 {
            health_seq += 1;
            let mut h = Health::default();
            fill(&mut h, &mut rng);
            h.seq = health_seq;
            w.put(Topic::Health, 0, health_seq, t, &h);
        }
    }
    let stats = w
        .rec
        .finish(RunEnd {
            wall_s: 0.25,
            ticks_observed: TICKS,
            ..Default::default()
        })
        .unwrap();
    for t in Topic::ALL {
        assert_eq!(
            stats.recorded[t.name()] as usize,
            expected.count(&t.channel())
        );
    }
    expected
}

fn hex(d: Digest) -> String {
    format!("0x{:016x}", d.0)
}

/// Counts of one JSON read, checked against `expected`'s digest prefixes.
fn check_channels(json: &serde_json::Value, expected: &Expected, what: &str) -> Vec<usize> {
    let channels = json["channels"].as_object().expect("channels object");
    let mut counts = Vec::new();
    for t in Topic::ALL {
        let ch = t.channel();
        let got = channels
            .get(&ch)
            .unwrap_or_else(|| panic!("{what}: no channel {ch} in {json}"));
        let n = got["count"].as_u64().expect("count") as usize;
        assert!(
            n <= expected.count(&ch),
            "{what} {ch}: {n} messages, {} recorded",
            expected.count(&ch)
        );
        assert_eq!(
            got["digest"].as_str(),
            Some(hex(expected.prefix[&ch][n]).as_str()),
            "{what} {ch}: the digest of its {n} messages differs"
        );
        counts.push(n);
    }
    assert_eq!(channels.len(), Topic::ALL.len(), "{what}: {json}");
    assert_eq!(
        json["messages"].as_u64(),
        Some(counts.iter().sum::<usize>() as u64)
    );
    counts
}

#[test]
fn python_reads_every_message_bit_for_bit() {
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let file = Scratch::new(&format!("full-{c:?}.mcap"));
        let expected = write(&file.0, c);
        let json = read_json(&file.0);
        let what = format!("{c:?}");
        let counts = check_channels(&json, &expected, &what);
        for (t, n) in Topic::ALL.iter().zip(&counts) {
            assert_eq!(*n, expected.count(&t.channel()), "{what} {t}: count");
        }
        assert_eq!(json["truncated"], false, "{what}");
        let run = &json["metadata"][replay::info::RUN_METADATA];
        assert_eq!(run["scenario"], "python-reader", "{json}");
        assert_eq!(run["ticks"], TICKS.to_string());
        let end = &json["metadata"][replay::info::END_METADATA];
        assert_eq!(end["ticks_observed"], TICKS.to_string(), "{json}");
        assert_eq!(
            json["attachments"],
            serde_json::json!([replay::info::CONFIG_ATTACHMENT])
        );
    }
}

#[test]
fn python_reads_a_cut_file_up_to_the_cut() {
    let full = Scratch::new("cut-source.mcap");
    let expected = write(&full.0, Compression::Lz4);
    let whole = std::fs::read(&full.0).unwrap();
    let cut = Scratch::new("cut.mcap");
    std::fs::write(&cut.0, &whole[..whole.len() * 6 / 10]).unwrap();
    let json = read_json(&cut.0);
    assert_eq!(json["truncated"], true, "{json}");
    let counts = check_channels(&json, &expected, "cut");
    for (t, n) in Topic::ALL.iter().zip(&counts) {
        assert!(*n > 0, "cut {t}: no message read");
    }
    assert!(
        counts
            .iter()
            .zip(Topic::ALL)
            .any(|(n, t)| *n < expected.count(&t.channel())),
        "a cut at 60 % lost nothing: {json}"
    );
    // The start of the file is intact, its end is gone.
    assert_eq!(
        json["metadata"][replay::info::RUN_METADATA]["scenario"],
        "python-reader"
    );
    assert!(json["metadata"].get(replay::info::END_METADATA).is_none());
    assert_eq!(
        json["attachments"],
        serde_json::json!([replay::info::CONFIG_ATTACHMENT])
    );
}

#[test]
fn python_rejects_what_is_not_a_recording() {
    let file = Scratch::new("not.mcap");
    std::fs::write(&file.0, "a text file, not a recording\n").unwrap();
    let (code, stdout, stderr) = read_with_python(&file.0);
    assert_eq!(code, 2, "{stdout}{stderr}");
    assert!(stdout.is_empty(), "{stdout}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    let (code, _, stderr) = read_with_python(&Scratch::new("absent.mcap").0);
    assert_eq!(code, 2, "{stderr}");
}
