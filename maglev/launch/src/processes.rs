//! The processes transport: every node its own OS process (the node crates'
//! `maglev-<node>` binaries) on iceoryx2, launched, watched and torn down from
//! here, with this process as the observer that reads every topic.
//!
//! A run: write each node's spec as JSON in a fresh run directory; open the
//! observer's subscribers; start the six processes under a fresh [`RunId`];
//! wait until each says `ready` (or name the one that did not); say `go`;
//! read every topic of every tick, checking between waits that no child has
//! died, that the supervisor's heartbeat watchdog reports no silent process,
//! and that nobody pressed Ctrl-C; then wait for the children to finish. On
//! any way out — success, error, Ctrl-C — the children still running are
//! stopped (SIGTERM, then SIGKILL), the dead ones' iceoryx2 files removed,
//! and the run directory deleted.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use msgs::{
    port, Coils, Estimate, Health, Heartbeat, Sensors, Supervision, Truth, Wrench, PROCESSES,
};
use runtime::ipc::{self, In, Ipc, IpcError, RunId, Wait};
use runtime::process::{ChildArgs, Clock};

use crate::config::Loaded;
use crate::record::RunRecorder;
use crate::sim::{NodeSpecs, RunOptions, TickRecord};
use msgs::Topic;
use replay::background::IntoAny;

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

/// A child process and what we hold of it.
struct Member {
    name: &'static str,
    child: Child,
    stdin: Option<ChildStdin>,
    status: Option<ExitStatus>,
}

/// Describe an exit status: the code, or the signal by name.
pub fn describe_status(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = status.code() {
        return format!("exit status {code}");
    }
    match status.signal() {
        Some(sig) => {
            let name = match sig {
                libc::SIGKILL => " (SIGKILL)",
                libc::SIGTERM => " (SIGTERM)",
                libc::SIGINT => " (SIGINT)",
                libc::SIGSEGV => " (SIGSEGV)",
                libc::SIGABRT => " (SIGABRT)",
                libc::SIGBUS => " (SIGBUS)",
                _ => "",
            };
            format!("signal {sig}{name}")
        }
        None => format!("{status}"),
    }
}

/// The children of one run. Dropping it stops whatever still runs and
/// removes what the run left behind, whatever way the run ended.
struct Crew {
    run: RunId,
    dir: PathBuf,
    members: Vec<Member>,
}

impl Crew {
    /// The first child that ended badly, or (if `any`) ended at all.
    fn check(&mut self, any: bool) -> anyhow::Result<()> {
        for m in &mut self.members {
            if m.status.is_none() {
                if let Ok(Some(st)) = m.child.try_wait() {
                    m.status = Some(st);
                }
            }
        }
        for m in &self.members {
            if let Some(st) = m.status {
                if !st.success() || any {
                    bail!("process {} ended with {}", m.name, describe_status(st));
                }
            }
        }
        Ok(())
    }

    fn all_exited(&mut self) -> bool {
        let _ = self.check(false);
        self.members.iter().all(|m| m.status.is_some())
    }

    /// Stop every child still running: `stop` on stdin, SIGTERM, then SIGKILL.
    fn stop_all(&mut self, grace: Duration) {
        for m in &mut self.members {
            if let Some(mut s) = m.stdin.take() {
                let _ = s.write_all(b"stop\n");
            }
        }
        let deadline = Instant::now() + grace / 2;
        while Instant::now() < deadline && !self.all_exited() {
            std::thread::sleep(Duration::from_millis(2));
        }
        for m in &mut self.members {
            if m.status.is_none() {
                // SAFETY: kill(2) on a pid we spawned and have not reaped.
                unsafe { libc::kill(m.child.id() as libc::pid_t, libc::SIGTERM) };
            }
        }
        let deadline = Instant::now() + grace / 2;
        while Instant::now() < deadline && !self.all_exited() {
            std::thread::sleep(Duration::from_millis(2));
        }
        for m in &mut self.members {
            if m.status.is_none() {
                let _ = m.child.kill();
                m.status = m.child.wait().ok();
            }
        }
    }
}

impl Drop for Crew {
    fn drop(&mut self) {
        self.stop_all(Duration::from_millis(600));
        let _ = self.run.remove_stale_resources();
        if self.members.iter().all(|m| m.status.is_some()) {
            let _ = self.run.remove_domain();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn write_spec<T: serde::Serialize>(dir: &Path, name: &str, spec: &T) -> anyhow::Result<PathBuf> {
    let path = dir.join(format!("{name}.json"));
    let text = serde_json::to_string_pretty(spec)
        .with_context(|| format!("writing the spec of {name}"))?;
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// The observer's marker that a real-time run is over.
#[derive(Debug)]
struct RunEnded;

impl std::fmt::Display for RunEnded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the run ended")
    }
}

impl std::error::Error for RunEnded {}

/// The message of tick `k` on `input`, once coils[k] is here: in lockstep it
/// must be there; in real time it may have been dropped (`Stopped` then
/// marks the tick incomplete).
fn fetch<T>(input: &mut In<T>, k: u64, clock: Clock) -> Result<T, IpcError>
where
    T: runtime::ipc::Message + Copy + std::fmt::Debug + msgs::Stamped + 'static,
{
    match clock {
        Clock::Lockstep => input.recv_tick(k, || Ok(())),
        Clock::Realtime => input.take_tick(k)?.ok_or(IpcError::Stopped),
    }
}

/// The observer's subscribers, one per topic.
struct Observer {
    sensors: In<Sensors>,
    truth: In<Truth>,
    estimate: In<Estimate>,
    abs: In<Wrench>,
    rel: In<Wrench>,
    supervision: In<Supervision>,
    coils: In<Coils>,
    /// Real time: what each node step read (replay needs it).
    trace: In<msgs::Trace>,
    health: ipc::LossyIn<Health>,
    heartbeats: ipc::LossyIn<Heartbeat>,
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

/// Hand `r` every message `input` received since the last call, with the
/// publisher's stamp.
fn record_tap<T>(r: &mut RunRecorder, input: &mut In<T>, topic: Topic)
where
    T: runtime::ipc::Message + IntoAny + msgs::Stamped,
{
    input.drain_tap(|m, stamp| {
        let t = r.log_time_ns(m.tick());
        r.record(topic, 0, stamp.seq, t, stamp.sent_mono_ns, m);
    });
}

impl Observer {
    fn tap_all(&mut self) {
        self.sensors.enable_tap();
        self.truth.enable_tap();
        self.estimate.enable_tap();
        self.abs.enable_tap();
        self.rel.enable_tap();
        self.supervision.enable_tap();
        self.coils.enable_tap();
        self.trace.enable_tap();
    }

    /// Record what every subscriber received since the last call, and the
    /// heartbeats and health reports drained meanwhile (`k`: the newest tick).
    fn record(
        &mut self,
        r: &mut RunRecorder,
        beats: &mut Vec<(Heartbeat, ipc::Stamp)>,
        health: &mut Vec<(Health, ipc::Stamp)>,
        k: u64,
    ) {
        record_tap(r, &mut self.sensors, Topic::Sensors);
        record_tap(r, &mut self.truth, Topic::Truth);
        record_tap(r, &mut self.estimate, Topic::Estimate);
        record_tap(r, &mut self.abs, Topic::WrenchAbs);
        record_tap(r, &mut self.rel, Topic::WrenchRel);
        record_tap(r, &mut self.supervision, Topic::Supervision);
        record_tap(r, &mut self.coils, Topic::Coils);
        // Several publishers on one topic: each process's sequence apart.
        self.trace.drain_tap(|m, stamp| {
            let t = r.log_time_ns(m.tick);
            r.record(
                Topic::Trace,
                m.process as usize,
                stamp.seq,
                t,
                stamp.sent_mono_ns,
                m,
            );
        });
        for (b, stamp) in beats.drain(..) {
            // A heartbeat's logical time: how far its process has got.
            let t = r.log_time_ns(b.ticks_done);
            r.record(
                Topic::Heartbeat,
                b.process as usize,
                stamp.seq,
                t,
                stamp.sent_mono_ns,
                &b,
            );
        }
        for (h, stamp) in health.drain(..) {
            let t = r.log_time_ns(k);
            r.record(Topic::Health, 0, stamp.seq, t, stamp.sent_mono_ns, &h);
        }
    }
}

/// [`run_processes`], recording every message the launcher receives into
/// `recorder` (when given).
pub fn run_processes_recorded(
    cfg: &Loaded,
    opts: RunOptions,
    popts: &ProcessOptions,
    mut recorder: Option<&mut RunRecorder>,
    mut observe: impl FnMut(&TickRecord),
) -> anyhow::Result<ProcessRun> {
    let specs = NodeSpecs::new(cfg, opts)?;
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
    let dir = std::env::temp_dir().join(format!("maglev-run-{run}"));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut crew = Crew {
        run: run.clone(),
        dir: dir.clone(),
        members: Vec::new(),
    };
    let spec_files = [
        write_spec(&dir, "plant", &specs.plant)?,
        write_spec(&dir, "estimator", &specs.estimator)?,
        write_spec(&dir, "supervisor", &specs.supervisor)?,
        write_spec(&dir, "controller", &specs.controller)?,
        write_spec(&dir, "controller", &specs.controller)?,
        write_spec(&dir, "allocator", &specs.allocator)?,
    ];

    // The observer is not in the loop: it always blocks, whatever the nodes do.
    let stop = Arc::new(AtomicBool::new(false));
    let observer_ipc = Ipc::new(&run, "launcher", Wait::Block, stop)?;
    let mut obs = Observer {
        sensors: observer_ipc.subscriber_with_buffer(port::SENSORS, ipc::OBSERVER_BUFFER)?,
        truth: observer_ipc.subscriber_with_buffer(port::TRUTH, ipc::OBSERVER_BUFFER)?,
        estimate: observer_ipc.subscriber_with_buffer(port::ESTIMATE, ipc::OBSERVER_BUFFER)?,
        abs: observer_ipc.subscriber_with_buffer(port::WRENCH_ABS, ipc::OBSERVER_BUFFER)?,
        rel: observer_ipc.subscriber_with_buffer(port::WRENCH_REL, ipc::OBSERVER_BUFFER)?,
        supervision: observer_ipc
            .subscriber_with_buffer(port::SUPERVISION, ipc::OBSERVER_BUFFER)?,
        coils: observer_ipc.subscriber_with_buffer(port::COILS, ipc::OBSERVER_BUFFER)?,
        trace: observer_ipc.subscriber_with_buffer(port::TRACE, ipc::OBSERVER_BUFFER)?,
        health: observer_ipc.lossy_subscriber(port::HEALTH)?,
        heartbeats: observer_ipc.lossy_subscriber(port::HEARTBEAT)?,
    };
    if recorder.is_some() {
        obs.tap_all();
    }
    // Heartbeats and health reports drained between ticks, for the recorder.
    let recording = recorder.is_some();
    let mut beats_seen: Vec<(Heartbeat, ipc::Stamp)> = Vec::new();
    let mut health_seen: Vec<(Health, ipc::Stamp)> = Vec::new();

    // Start every process; a reader thread per child turns its stdout into
    // (index, line) messages, None at end of file.
    let (line_tx, line_rx) = crossbeam_channel::unbounded::<(usize, Option<String>)>();
    for (i, ((name, exe), spec)) in exes.iter().zip(&spec_files).enumerate() {
        let args = ChildArgs {
            run: run.clone(),
            spec: spec.clone(),
            wait: popts.wait,
            rate_hz: specs.clock.rate_hz,
            ticks: specs.clock.ticks,
            latency: popts
                .measure_latency
                .then(|| dir.join(format!("{name}.latency.json"))),
            clock: popts.clock,
        };
        let mut child = Command::new(exe)
            .args(args.to_args())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        let stdout = child.stdout.take();
        let stdin = child.stdin.take();
        crew.members.push(Member {
            name,
            child,
            stdin,
            status: None,
        });
        if let Some(out) = stdout {
            let tx = line_tx.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines() {
                    match line {
                        Ok(l) => {
                            let _ = tx.send((i, Some(l)));
                        }
                        Err(_) => break,
                    }
                }
                let _ = tx.send((i, None));
            });
        }
    }
    drop(line_tx);

    // The handshake.
    let deadline = Instant::now() + popts.startup_timeout;
    let mut ready = vec![false; crew.members.len()];
    while !ready.iter().all(|r| *r) {
        if ipc::signalled() {
            bail!("interrupted during start-up");
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            let missing: Vec<&str> = crew
                .members
                .iter()
                .zip(&ready)
                .filter(|(_, r)| !**r)
                .map(|(m, _)| m.name)
                .collect();
            bail!(
                "process {} did not come up within {:.1} s",
                missing.join(", "),
                popts.startup_timeout.as_secs_f64()
            );
        }
        match line_rx.recv_timeout(left.min(Duration::from_millis(20))) {
            Ok((i, Some(line))) if line.trim() == format!("ready {}", crew.members[i].name) => {
                ready[i] = true;
            }
            Ok((i, Some(line))) => {
                eprintln!("{}: {line}", crew.members[i].name);
            }
            Ok((i, None)) => {
                // Its stdout closed: it is ending. Name it with its status.
                let name = crew.members[i].name;
                let st = crew.members[i].child.wait().ok();
                crew.members[i].status = st;
                bail!(
                    "process {name} ended during start-up with {}",
                    st.map(describe_status)
                        .unwrap_or_else(|| "unknown status".into())
                );
            }
            Err(_) => crew.check(true)?,
        }
    }
    // Real time: tick 0 begins a little after `go`, the same instant for all.
    let go_line = match popts.clock {
        Clock::Lockstep => "go\n".to_string(),
        Clock::Realtime => format!("go {}\n", ipc::mono_ns() + 20_000_000),
    };
    for m in &mut crew.members {
        if let Some(s) = &mut m.stdin {
            s.write_all(go_line.as_bytes())
                .and_then(|_| s.flush())
                .with_context(|| format!("telling {} to go", m.name))?;
        }
    }

    // The run.
    let go = Instant::now();
    let ticks = specs.clock.ticks;
    let mut last_health = Instant::now();
    let mut housekeeping = |crew: &mut Crew,
                            obs_health: &mut ipc::LossyIn<Health>,
                            health_seen: &mut Vec<(Health, ipc::Stamp)>|
     -> anyhow::Result<()> {
        if ipc::signalled() {
            bail!("interrupted");
        }
        crew.check(false)?;
        if last_health.elapsed() >= Duration::from_millis(50) {
            last_health = Instant::now();
            let mut silent = 0u32;
            let mut longest = 0u32;
            obs_health.drain_stamped(|h, stamp| {
                silent = h.silent_mask;
                longest = h.longest_silence_ms;
                if recording {
                    health_seen.push((h, stamp));
                }
            })?;
            if silent != 0 {
                let names: Vec<&str> = PROCESSES
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| silent & (1 << i) != 0)
                    .map(|(_, n)| *n)
                    .collect();
                bail!(
                    "the supervisor reports no heartbeat from {} for {:.1} s",
                    names.join(", "),
                    longest as f64 / 1000.0
                );
            }
        }
        Ok(())
    };
    let mut newest_beat: [Option<Heartbeat>; PROCESSES.len()] = [None; PROCESSES.len()];
    let mut incomplete_ticks = 0u64;
    let mut k = 0u64;
    // Real time: when the plant was seen to have finished.
    let mut plant_done: Option<Instant> = None;
    while k < ticks {
        let mut failure: Option<anyhow::Error> = None;
        let mut wait_tick = |crew: &mut Crew,
                             health: &mut ipc::LossyIn<Health>,
                             beats: &mut ipc::LossyIn<Heartbeat>|
         -> Result<(), IpcError> {
            let mut step = || -> anyhow::Result<()> {
                housekeeping(crew, health, &mut health_seen)?;
                beats.drain_stamped(|b, stamp| {
                    if let Some(slot) = newest_beat.get_mut(b.process as usize) {
                        *slot = Some(b);
                    }
                    if recording {
                        beats_seen.push((b, stamp));
                    }
                })?;
                if popts.clock == Clock::Realtime && crew.members[0].status.is_some() {
                    let since = *plant_done.get_or_insert_with(Instant::now);
                    if since.elapsed() > Duration::from_millis(300) {
                        // The plant is done and the loop has gone quiet.
                        bail!(RunEnded);
                    }
                }
                Ok(())
            };
            step().map_err(|e| {
                failure = Some(e);
                IpcError::Stopped
            })
        };
        // coils[k] is the last message of tick k: wait for it first and the
        // others are there already (one wake-up per tick, not seven).
        let waited = match popts.clock {
            Clock::Lockstep => obs.coils.recv_tick(k, || {
                wait_tick(&mut crew, &mut obs.health, &mut obs.heartbeats)
            }),
            Clock::Realtime => obs.coils.recv_at_least(k, || {
                wait_tick(&mut crew, &mut obs.health, &mut obs.heartbeats)
            }),
        };
        let coils = match waited {
            Ok(c) => c,
            Err(e) => match failure.take() {
                Some(f) if f.is::<RunEnded>() => break,
                Some(f) => return Err(f),
                None => return Err(anyhow!(e)),
            },
        };
        // Real time: ticks whose coils never came (the loop skipped them).
        incomplete_ticks += coils.tick - k;
        k = coils.tick;
        let rec = (|| -> Result<Option<TickRecord>, IpcError> {
            Ok(Some(TickRecord {
                sensors: fetch(&mut obs.sensors, k, popts.clock)?,
                truth: fetch(&mut obs.truth, k, popts.clock)?,
                estimate: fetch(&mut obs.estimate, k, popts.clock)?,
                wrench_abs: fetch(&mut obs.abs, k, popts.clock)?,
                wrench_rel: fetch(&mut obs.rel, k, popts.clock)?,
                supervision: fetch(&mut obs.supervision, k, popts.clock)?,
                coils,
            }))
        })();
        // Traces are read whether recorded or not: a full reader would make
        // the nodes count overflows.
        while obs.trace.try_recv()?.is_some() {}
        if let Some(r) = recorder.as_deref_mut() {
            obs.record(r, &mut beats_seen, &mut health_seen, k);
        }
        match rec {
            Ok(Some(r)) => observe(&r),
            Ok(None) => incomplete_ticks += 1,
            Err(IpcError::Stopped) => incomplete_ticks += 1,
            Err(e) => return Err(anyhow!(e)),
        }
        k += 1;
    }
    let wall_s = go.elapsed().as_secs_f64();

    // Every tick observed: the children end on their own (in real time, a
    // node still waiting for a tick the plant dropped is told to stop).
    let grace = match popts.clock {
        Clock::Lockstep => Duration::from_secs(5),
        Clock::Realtime => Duration::from_secs(1),
    };
    let deadline = Instant::now() + grace;
    while !crew.all_exited() {
        if Instant::now() > deadline {
            if popts.clock == Clock::Lockstep {
                bail!("the processes did not end within 5 s of the last tick");
            }
            crew.stop_all(Duration::from_millis(600));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    crew.check(false)?;
    obs.heartbeats.drain_stamped(|b, stamp| {
        if let Some(slot) = newest_beat.get_mut(b.process as usize) {
            *slot = Some(b);
        }
        if recording {
            beats_seen.push((b, stamp));
        }
    })?;
    while obs.trace.try_recv()?.is_some() {}
    if let Some(r) = recorder {
        // What came after the last tick observed (real time: late messages).
        obs.record(
            r,
            &mut beats_seen,
            &mut health_seen,
            ticks.saturating_sub(1),
        );
    }
    let deadline_misses: Vec<(&'static str, u64)> = PROCESSES
        .iter()
        .zip(&newest_beat)
        .map(|(n, b)| (*n, b.map(|b| b.deadline_misses).unwrap_or(0)))
        .collect();
    let overflows = newest_beat.iter().flatten().map(|b| b.overflows).sum();
    let mut latency = Vec::new();
    if popts.measure_latency {
        for name in PROCESSES {
            let path = dir.join(format!("{name}.latency.json"));
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading the latency report of {name}"))?;
            latency.push(
                serde_json::from_str(&text)
                    .with_context(|| format!("{}: not a latency report", path.display()))?,
            );
        }
    }
    Ok(ProcessRun {
        run_id: run.to_string(),
        ticks,
        wall_s,
        latency,
        deadline_misses,
        overflows,
        incomplete_ticks,
    })
}
