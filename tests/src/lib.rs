//! # maglev-tests — the cross-process integration tests and their tools
//!
//! The tests under `tests/` run the whole loop as processes and check what
//! the runtime promises: the same bits on every transport, a crashed child
//! ending the run cleanly, concurrent runs that never cross, start-up and
//! watchdog failures that name the process. This library holds what they
//! share: per-topic digests of a run, and finding a run's processes in `/proc`.
//!
//! What it must never do: weaken a check to make it pass, or leave a process or
//! a shared-memory file behind when a test fails.
//!
//! The processes transport needs the `maglev-<node>` binaries beside the test
//! binary's directory: `cargo test --workspace --release` builds them.

use maglev_analysis::Analysed;
use maglev_launch::config::{Loaded, Source};
use maglev_launch::sim::{RunOptions, TickRecord, Transport};
use msgs::Digest;
use runtime::ipc::RunId;

/// A built-in scenario with `--set` overrides.
pub fn load(scenario: &str, sets: &[&str]) -> Loaded {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Loaded::load(
        &Source::paper(),
        &Source::scenario(scenario).expect("built-in scenario"),
        &sets,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// Per-topic digests of every message of a run, and how many there were.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Digests {
    pub ticks: u64,
    pub sensors: Digest,
    pub truth: Digest,
    pub estimate: Digest,
    pub wrench_abs: Digest,
    pub wrench_rel: Digest,
    pub supervision: Digest,
    pub coils: Digest,
    /// Every field of every message, those appended since the fixtures
    /// were made included (not in a fixture).
    pub whole: Digest,
}

/// Fields of the messages whose layout grew since the fixtures were made,
/// as they had them then: the per-topic digests cover these, so that the
/// fixtures keep proving the older fields unchanged (issue 12 appended the
/// measured coil currents and the coils flown around).
pub const FIXTURE_FIELDS: [(&str, usize); 3] = [("sensors", 4), ("estimate", 14), ("coils", 5)];

fn fixture_fields(topic: &str) -> usize {
    FIXTURE_FIELDS
        .iter()
        .find(|(t, _)| *t == topic)
        .map_or(usize::MAX, |(_, n)| *n)
}

impl Digests {
    pub fn add(&mut self, r: &TickRecord) {
        self.ticks += 1;
        self.sensors
            .add_prefix(&r.sensors, fixture_fields("sensors"));
        self.truth.add(&r.truth);
        self.estimate
            .add_prefix(&r.estimate, fixture_fields("estimate"));
        self.wrench_abs.add(&r.wrench_abs);
        self.wrench_rel.add(&r.wrench_rel);
        self.supervision.add(&r.supervision);
        self.coils.add_prefix(&r.coils, fixture_fields("coils"));
        let w = &mut self.whole;
        w.add(&r.sensors);
        w.add(&r.truth);
        w.add(&r.estimate);
        w.add(&r.wrench_abs);
        w.add(&r.wrench_rel);
        w.add(&r.supervision);
        w.add(&r.coils);
    }

    /// The digests as kept in a fixture: the tick count and each topic's
    /// digest in hex.
    pub fn to_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        m.insert("ticks".into(), self.ticks.into());
        for (name, d) in self.named() {
            m.insert(name.into(), format!("{:016x}", d.0).into());
        }
        serde_json::Value::Object(m)
    }

    /// Read what [`Self::to_json`] wrote; `None` if a field is missing or
    /// not a number.
    pub fn from_json(v: &serde_json::Value) -> Option<Digests> {
        let topic = |name: &str| {
            let hex = v.get(name)?.as_str()?;
            u64::from_str_radix(hex, 16).ok().map(Digest)
        };
        Some(Digests {
            ticks: v.get("ticks")?.as_u64()?,
            sensors: topic("sensors")?,
            truth: topic("truth")?,
            estimate: topic("estimate")?,
            wrench_abs: topic("wrench/abs")?,
            wrench_rel: topic("wrench/rel")?,
            supervision: topic("supervision")?,
            coils: topic("coils")?,
            whole: Digest::default(),
        })
    }

    fn named(&self) -> [(&'static str, Digest); 7] {
        [
            ("sensors", self.sensors),
            ("truth", self.truth),
            ("estimate", self.estimate),
            ("wrench/abs", self.wrench_abs),
            ("wrench/rel", self.wrench_rel),
            ("supervision", self.supervision),
            ("coils", self.coils),
        ]
    }

    /// The topics whose digests differ, "every field" if the whole
    /// messages do.
    pub fn differing_topics(&self, other: &Digests) -> Vec<&'static str> {
        let mut out = self.differing_from_fixture(other);
        if self.whole != other.whole {
            out.push("every field");
        }
        out
    }

    /// The topics whose digests differ in the fields a fixture has.
    pub fn differing_from_fixture(&self, fixture: &Digests) -> Vec<&'static str> {
        let mut out: Vec<&'static str> = self
            .named()
            .iter()
            .zip(fixture.named())
            .filter(|((_, a), (_, b))| a != b)
            .map(|((n, _), _)| *n)
            .collect();
        if self.ticks != fixture.ticks {
            out.push("ticks");
        }
        out
    }
}

/// Run a scenario on a transport: its digests and its summary JSON with the
/// wall-clock fields (`wall_s`, `real_time_factor`), the transport's name and
/// its per-process breakdown of deadline misses (only processes have one; the
/// total stays) taken out, so that summaries of different transports compare.
pub fn digests_and_summary(
    cfg: &Loaded,
    seed: u64,
    transport: Transport,
) -> anyhow::Result<(Digests, String)> {
    let mut d = Digests::default();
    let opts = RunOptions {
        control_on: true,
        seed,
    };
    let (result, _) = maglev_launch::Run::new(cfg, opts)
        .on(transport)
        .analysed_each(|r| d.add(r))?;
    let mut summary = result.summary;
    summary.wall_s = 0.0;
    summary.real_time_factor = 0.0;
    summary.transport = String::new();
    summary.deadline_misses_by_process.clear();
    Ok((d, serde_json::to_string(&summary)?))
}

/// The `--set`s that turn the realistic sensor and timing chain off (issue
/// 11): the fixtures were made before it existed, with the ideal loop, and
/// keep proving that the ideal loop's bits have not changed.
pub const IDEAL_CHAIN: [&str; 7] = [
    "plant.compute_latency_ticks=0",
    "actuators.force_constant_curvature_per_m2=0",
    "sensor_noise.flicker_ug_per_rthz_at_1hz=0",
    "sensor_noise.bias_random_walk_ug_per_rts=0",
    "sensor_noise.scale_factor_sigma_ppm=0",
    "sensor_noise.anti_alias_per_rate=0",
    "sensor_noise.adc_delay_s=0",
];

/// The directory of the fixtures kept in the repository.
pub fn fixtures_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// The digests of `case` in `tests/fixtures/digests.json`: those of the
/// commit named there, before the graph was declared once (issue 10), which
/// every transport must still give bit for bit.
pub fn fixture_digests(case: &str) -> Digests {
    let path = fixtures_dir().join("digests.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Digests::from_json(&v["cases"][case])
        .unwrap_or_else(|| panic!("{}: no complete case {case}", path.display()))
}

/// A process of a run, found in `/proc`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunProcess {
    pub pid: i32,
    /// The node: `estimator`, `controller-abs`, …
    pub node: String,
}

/// Every live process whose command line carries `--run <run>`.
pub fn processes_of_run(run: &RunId) -> Vec<RunProcess> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in entries.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmdline
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let ours = args
            .windows(2)
            .any(|w| w[0] == "--run" && w[1] == run.as_str());
        // A zombie keeps its /proc entry but no command line, so it is not counted.
        if ours {
            let exe = args.first().cloned().unwrap_or_default();
            let node = std::path::Path::new(&exe)
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            out.push(RunProcess {
                pid,
                node: node.strip_prefix("maglev-").unwrap_or(&node).to_string(),
            });
        }
    }
    out
}

/// A run id unique to this test process and `tag`.
pub fn test_run_id(tag: u32) -> RunId {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    RunId::new(&format!(
        "t{}x{tag}x{}",
        std::process::id() % 100_000,
        nanos % 100_000
    ))
    .expect("a valid run id")
}

/// The runs whose directories a launcher run with `TMPDIR=tmp` made (in the
/// user's private directory under `tmp`), each knowing that `tmp`.
pub fn runs_under(tmp: &std::path::Path) -> Vec<RunId> {
    runtime::ipc::run_dirs_in(tmp)
        .into_iter()
        .filter_map(|(id, _)| RunId::new(&id).ok().map(|r| r.under(tmp)))
        .collect()
}

/// The `maglev` executable beside the node binaries.
pub fn maglev_exe() -> std::path::PathBuf {
    let plant =
        maglev_launch::processes::node_exe("plant", None).expect("the node binaries are built");
    plant.with_file_name("maglev")
}

/// Processes whose command line mentions `needle`.
pub fn processes_mentioning(needle: &str) -> Vec<i32> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in entries.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        if let Ok(cmdline) = std::fs::read(e.path().join("cmdline")) {
            if String::from_utf8_lossy(&cmdline).contains(needle) {
                out.push(pid);
            }
        }
    }
    out
}
