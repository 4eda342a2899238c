//! The processes transport: every node its own OS process (the node crates'
//! `maglev-<node>` binaries) on iceoryx2, launched, watched and torn down from
//! here, with this process as the observer that reads every topic.
//!
//! A run: write each node's spec as JSON in a fresh run directory (0700, in
//! the user's private directory; files 0600, never through a link); open the
//! observer's subscribers; start the six processes under a fresh [`RunId`];
//! wait until each says `ready` (or name the one that did not); say `go`;
//! read every topic of every tick, checking between waits that no child has
//! died, that the supervisor's heartbeat watchdog reports no silent process,
//! and that nobody pressed Ctrl-C; then wait for the children to finish. On
//! any way out — success, error, Ctrl-C — the children still running are
//! stopped (SIGTERM, then SIGKILL), the dead ones' iceoryx2 files removed,
//! and the run directory deleted (`runtime::crew`). Starting is in `start`,
//! observing in `observer`.

mod faults;
mod observer;
mod start;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use msgs::PROCESSES;
use runtime::crew::Crew;
use runtime::ipc::{self, RunId, Wait};
use runtime::process::Clock;

use crate::config::Loaded;
use crate::record::RunRecorder;
use crate::sim::{NodeSpecs, RunOptions, TickRecord};

/// How the processes transport runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessOptions {
    pub wait: Wait,
    /// How long every process has to say `ready`.
    pub startup_timeout: Duration,
    /// Where the `maglev-<node>` binaries are; default: beside this executable.
    pub exe_dir: Option<PathBuf>,
    /// The run's name (service and file prefix); default: a fresh one.
    pub run_id: Option<RunId>,
    /// Every process logs its latencies and reports them at the end.
    pub measure_latency: bool,
    pub clock: Clock,
}

impl Default for ProcessOptions {
    fn default() -> Self {
        ProcessOptions {
            wait: Wait::Block,
            startup_timeout: Duration::from_secs(10),
            exe_dir: None,
            run_id: None,
            measure_latency: false,
            clock: Clock::Lockstep,
        }
    }
}

/// What a finished run of processes reports besides its records.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessRun {
    pub run_id: String,
    pub ticks: u64,
    /// Wall time from `go` to the last tick observed (s).
    pub wall_s: f64,
    /// Per process, with `measure_latency`.
    pub latency: Vec<ipc::LatencyReport>,
    /// Ticks finished after the next had begun, per process (real time; 0 in lockstep).
    pub deadline_misses: Vec<(&'static str, u64)>,
    /// Messages the plant could not deliver to a full reader (real time).
    pub overflows: u64,
    /// Real time: ticks the observer could not assemble whole (a message of
    /// the tick was dropped on its way); they are left out of the analysis.
    pub incomplete_ticks: u64,
}

impl ProcessRun {
    /// What this run adds to its end record: deadline misses (in all and per
    /// process), overflows and incomplete ticks.
    pub fn add_to(&self, end: &mut replay::info::RunEnd) {
        end.deadline_misses = self.deadline_misses.iter().map(|(_, n)| n).sum();
        end.overflows = self.overflows;
        end.incomplete_ticks = self.incomplete_ticks;
        end.deadline_misses_by_process = self
            .deadline_misses
            .iter()
            .map(|(n, m)| (n.to_string(), *m))
            .collect();
    }
}

/// Where the node binaries are: `exe_dir`, else `$MAGLEV_NODE_DIR`, else the
/// directory of this executable (or its parent, for a test binary in `deps/`).
pub fn node_exe(name: &str, exe_dir: Option<&Path>) -> anyhow::Result<PathBuf> {
    let file = format!("maglev-{name}");
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Some(d) = exe_dir {
        dirs.push(d.to_path_buf());
    } else if let Some(d) = std::env::var_os("MAGLEV_NODE_DIR") {
        dirs.push(PathBuf::from(d));
    } else if let Ok(exe) = std::env::current_exe() {
        if let Some(d) = exe.parent() {
            dirs.push(d.to_path_buf());
            if let Some(up) = d.parent() {
                dirs.push(up.to_path_buf());
            }
        }
    }
    for d in &dirs {
        let p = d.join(&file);
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!(
        "{file} not found in {}: build the node binaries with `cargo build --release --workspace`",
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// Run every tick with each node its own process, handing each tick's record
/// to `observe` in tick order.
pub fn run_processes(
    cfg: &Loaded,
    opts: RunOptions,
    popts: &ProcessOptions,
    observe: impl FnMut(&TickRecord),
) -> anyhow::Result<ProcessRun> {
    run_processes_recorded(cfg, opts, popts, None, observe)
}

/// [`run_processes`], recording every message the launcher receives into
/// `recorder` (when given).
pub fn run_processes_recorded(
    cfg: &Loaded,
    opts: RunOptions,
    popts: &ProcessOptions,
    recorder: Option<&mut RunRecorder>,
    observe: impl FnMut(&TickRecord),
) -> anyhow::Result<ProcessRun> {
    let specs = NodeSpecs::new(cfg, opts)?;
    let mut injections = faults::Injections::new(&cfg.scenario.faults, specs.clock.rate_hz)?;
    let exes: Vec<(&'static str, PathBuf)> = PROCESSES
        .iter()
        .map(|n| node_exe(n, popts.exe_dir.as_deref()).map(|p| (*n, p)))
        .collect::<anyhow::Result<_>>()?;
    ipc::install_signal_handlers();
    // What earlier runs that crashed left behind (their processes are gone).
    ipc::sweep_stale_runs(Duration::from_secs(10));
    let run = popts.run_id.clone().unwrap_or_else(RunId::fresh);
    if !ipc::leftover_files(&run).is_empty() {
        bail!("run id {run} is in use: iceoryx2 files with its prefix exist");
    }
    // The run's directory: fresh (never an existing one), 0700, in the
    // user's private directory, with this process recorded as its launcher
    // so that a later launcher can tell if this one died (`sweep_stale_runs`).
    let dir = run.create_run_dir()?;
    // Declared before the observer's ports, so dropped after them.
    let mut crew = Crew::new(run.clone()).with_dir(dir.clone());
    let spec_files = start::write_specs(&dir, &specs)?;
    let mut obs = observer::Observer::open(&run, specs.clock.rate_hz, recorder.is_some())?;
    start::spawn_all(&mut crew, &exes, &spec_files, &specs, popts, &dir, &run)?;
    start::handshake(&mut crew, popts.startup_timeout)?;
    // Every process has made its ports: none of the run's objects in
    // /dev/shm may be someone else's or open to others (runtime::ipc::shm).
    run.make_private()?;
    start::go(&mut crew, popts.clock)?;
    let go = Instant::now();
    let ticks = specs.clock.ticks;
    let seen = obs.observe_run(
        &mut crew,
        ticks,
        popts.clock,
        recorder,
        &mut injections,
        observe,
    );
    // A process still stopped takes no `stop` and no SIGTERM.
    injections.release(&mut crew);
    let seen = seen?;
    let wall_s = go.elapsed().as_secs_f64();
    let latency = if popts.measure_latency {
        latency_reports(&dir)?
    } else {
        Vec::new()
    };
    Ok(ProcessRun {
        run_id: run.to_string(),
        ticks,
        wall_s,
        latency,
        deadline_misses: seen.deadline_misses,
        overflows: seen.overflows,
        incomplete_ticks: seen.incomplete_ticks,
    })
}

/// Every process's latency report, written at its end into the run directory.
fn latency_reports(dir: &Path) -> anyhow::Result<Vec<ipc::LatencyReport>> {
    PROCESSES
        .iter()
        .map(|name| {
            let path = dir.join(format!("{name}.latency.json"));
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading the latency report of {name}"))?;
            serde_json::from_str(&text)
                .with_context(|| format!("{}: not a latency report", path.display()))
        })
        .collect()
}
