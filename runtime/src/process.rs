//! What every node process shares: its command line, its spec file, the
//! start-up handshake with the launcher, heartbeats, the heartbeat watchdog
//! (run by the supervisor process) and a clean end on a signal or when the
//! launcher goes away.
//!
//! The handshake: the launcher starts each process with stdin and stdout piped.
//! The process builds its node and its ports, then prints `ready <name>` on
//! stdout. When every process is ready the launcher writes `go` on each stdin.
//! When stdin closes (the launcher ended, even by SIGKILL) the process stops at
//! its next wait and removes its iceoryx2 resources, so no process outlives
//! its run.

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use msgs::{port, Health, Heartbeat, Port, Stamped, PROCESSES};

use crate::ipc::{install_signal_handlers, In, Ipc, IpcError, LossyIn, LossyOut, RunId, Wait};
use crate::ports::{InputPorts, Ports};
use crate::{LockstepClock, Tick};

/// Time between two heartbeats of a process.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
/// A process silent for longer than this is reported by the watchdog: ten
/// missed heartbeats, so a loaded 2-core machine does not raise false alarms.
pub const HEARTBEAT_TIMEOUT: Duration = Duration::from_secs(1);

/// How the ticks of a run are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// The plant is the clock: tick k+1 starts when coils[k] is back. Every
    /// transport gives the same bits.
    #[default]
    Lockstep,
    /// The wall clock: the plant ticks at the rate whether or not the loop
    /// has answered; every node uses the newest inputs; a tick finished after
    /// the next one began is a deadline miss, counted.
    Realtime,
}

impl Clock {
    pub fn name(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }
}

impl std::str::FromStr for Clock {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Clock::Lockstep),
            "realtime" => Ok(Clock::Realtime),
            other => Err(format!("unknown clock `{other}` (lockstep or realtime)")),
        }
    }
}

/// The command line of a node process.
#[derive(Debug, Clone, PartialEq)]
pub struct ChildArgs {
    pub run: RunId,
    /// The node's spec, JSON.
    pub spec: PathBuf,
    pub wait: Wait,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Ticks in the run.
    pub ticks: u64,
    /// Measure latencies and write them here (JSON) at the end.
    pub latency: Option<PathBuf>,
    pub clock: Clock,
}

pub const USAGE: &str = "--run ID --spec FILE.json --rate-hz HZ --ticks N [--wait block|spin|hybrid] [--clock lockstep|realtime] [--latency FILE.json]";

impl ChildArgs {
    /// Parse `--run ID --spec FILE --rate-hz HZ --ticks N [--wait W]`.
    pub fn parse(args: &[String]) -> Result<ChildArgs, String> {
        let mut run = None;
        let mut spec = None;
        let mut wait = Wait::Block;
        let mut rate_hz = None;
        let mut ticks = None;
        let mut latency = None;
        let mut clock = Clock::Lockstep;
        let mut it = args.iter();
        while let Some(flag) = it.next() {
            let mut value = || {
                it.next()
                    .cloned()
                    .ok_or_else(|| format!("{flag}: missing value"))
            };
            match flag.as_str() {
                "--run" => run = Some(RunId::new(&value()?).map_err(|e| e.to_string())?),
                "--spec" => spec = Some(PathBuf::from(value()?)),
                "--latency" => latency = Some(PathBuf::from(value()?)),
                "--wait" => wait = value()?.parse()?,
                "--clock" => clock = value()?.parse()?,
                "--rate-hz" => {
                    let v = value()?;
                    let r: f64 = v
                        .parse()
                        .map_err(|_| format!("--rate-hz: `{v}` is not a number"))?;
                    if !(r.is_finite() && r > 0.0) {
                        return Err(format!("--rate-hz: must be > 0, got {v}"));
                    }
                    rate_hz = Some(r);
                }
                "--ticks" => {
                    let v = value()?;
                    ticks = Some(
                        v.parse()
                            .map_err(|_| format!("--ticks: `{v}` is not a whole number"))?,
                    );
                }
                other => return Err(format!("unknown argument `{other}`")),
            }
        }
        Ok(ChildArgs {
            run: run.ok_or("--run is required")?,
            spec: spec.ok_or("--spec is required")?,
            wait,
            rate_hz: rate_hz.ok_or("--rate-hz is required")?,
            ticks: ticks.ok_or("--ticks is required")?,
            latency,
            clock,
        })
    }

    /// The arguments that `parse` reads back.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec![
            "--run".into(),
            self.run.to_string(),
            "--spec".into(),
            self.spec.display().to_string(),
            "--rate-hz".into(),
            // `{}` of an f64 is the shortest text that parses back to the same bits.
            format!("{}", self.rate_hz),
            "--ticks".into(),
            self.ticks.to_string(),
            "--wait".into(),
            self.wait.name().into(),
            "--clock".into(),
            self.clock.name().into(),
        ];
        if let Some(l) = &self.latency {
            args.push("--latency".into());
            args.push(l.display().to_string());
        }
        args
    }
}

/// A watchdog over every process's heartbeats (the supervisor process runs it).
struct Watchdog {
    heartbeats: LossyIn<Heartbeat>,
    health: LossyOut<Health>,
    /// When each process was last heard of, and whether it said it finished.
    last_seen: [Instant; PROCESSES.len()],
    finished: [bool; PROCESSES.len()],
    /// Each process's deadline misses, from its latest heartbeat.
    misses: [u64; PROCESSES.len()],
    reported_mask: u32,
    seq: u64,
}

impl Watchdog {
    fn check(&mut self, me: &str) -> Result<(), IpcError> {
        let now = Instant::now();
        let (last_seen, finished, misses) =
            (&mut self.last_seen, &mut self.finished, &mut self.misses);
        self.heartbeats.drain(|hb| {
            if let Some(i) = last_seen.get_mut(hb.process as usize) {
                *i = now;
                finished[hb.process as usize] |= hb.finished != 0;
                misses[hb.process as usize] = hb.deadline_misses;
            }
        })?;
        let mut mask = 0u32;
        let mut longest = Duration::ZERO;
        for (i, seen) in self.last_seen.iter().enumerate() {
            let silence = now.duration_since(*seen);
            if !self.finished[i] && PROCESSES[i] != me && silence > HEARTBEAT_TIMEOUT {
                mask |= 1 << i;
                longest = longest.max(silence);
            }
        }
        if mask & !self.reported_mask != 0 {
            for (i, name) in PROCESSES.iter().enumerate() {
                if mask & !self.reported_mask & (1 << i) != 0 {
                    eprintln!(
                        "{me}: no heartbeat from {name} for {:.1} s",
                        longest.as_secs_f64()
                    );
                }
            }
        }
        self.reported_mask = mask;
        self.seq += 1;
        self.health.send(Health {
            silent_mask: mask,
            longest_silence_ms: longest.as_millis().min(u32::MAX as u128) as u32,
            seq: self.seq,
            deadline_misses: self.misses.iter().sum(),
        })
    }
}

/// One node process: its ports' factory, its clock and its housekeeping.
pub struct Process {
    pub name: &'static str,
    pub ipc: Ipc,
    pub args: ChildArgs,
    index: u32,
    go: Arc<AtomicBool>,
    /// Real time: the launcher's epoch (CLOCK_MONOTONIC ns), the start of tick 0.
    epoch_ns: Arc<std::sync::atomic::AtomicU64>,
    heartbeat: LossyOut<Heartbeat>,
    last_beat: Instant,
    seq: u64,
    ticks_done: u64,
    deadline_misses: u64,
    last_missed: Option<u64>,
    watchdog: Option<Watchdog>,
    /// Real time: what the current step read, published with `tick_done`.
    trace: Option<crate::ipc::Out<msgs::Trace>>,
    step_inputs: msgs::Trace,
}

impl Process {
    fn start(name: &'static str, args: ChildArgs) -> Result<Process, Box<dyn std::error::Error>> {
        let index = msgs::process_index(name).ok_or_else(|| format!("unknown process {name}"))?;
        install_signal_handlers();
        let stop = Arc::new(AtomicBool::new(false));
        let go = Arc::new(AtomicBool::new(false));
        let epoch_ns = Arc::new(std::sync::atomic::AtomicU64::new(0));
        {
            let (stop, go, epoch) = (stop.clone(), go.clone(), epoch_ns.clone());
            std::thread::Builder::new()
                .name("stdin".into())
                .spawn(move || {
                    let stdin = std::io::stdin();
                    for line in stdin.lock().lines() {
                        match line {
                            // `go` or `go EPOCH_NS` (real time).
                            Ok(l) if l.split_whitespace().next() == Some("go") => {
                                let e = l.split_whitespace().nth(1).and_then(|e| e.parse().ok());
                                epoch.store(e.unwrap_or(0), Ordering::SeqCst);
                                go.store(true, Ordering::SeqCst);
                            }
                            Ok(l) if l.trim() == "stop" => break,
                            Ok(_) => {}
                            Err(_) => break,
                        }
                    }
                    // The launcher closed our stdin or asked us to stop.
                    stop.store(true, Ordering::SeqCst);
                })?;
        }
        let mut ipc = Ipc::new(&args.run, name, args.wait, stop)?;
        if args.latency.is_some() {
            ipc.measure_latency();
        }
        if args.clock == Clock::Realtime {
            // Real time never waits for a slow reader: it drops and counts.
            ipc.set_delivery(crate::ipc::Delivery::DropAndCount);
        }
        let heartbeat = ipc.lossy_publisher(port::HEARTBEAT)?;
        let trace = match args.clock {
            Clock::Realtime => Some(ipc.publisher(port::TRACE)?),
            Clock::Lockstep => None,
        };
        Ok(Process {
            name,
            ipc,
            args,
            index: index as u32,
            go,
            epoch_ns,
            heartbeat,
            last_beat: Instant::now() - HEARTBEAT_PERIOD,
            seq: 0,
            ticks_done: 0,
            deadline_misses: 0,
            last_missed: None,
            watchdog: None,
            trace,
            step_inputs: msgs::Trace {
                process: index as u32,
                ..Default::default()
            },
        })
    }

    /// Note input tick `tick` of the current step (`first`: it begins a step).
    fn note_input(&mut self, tick: u64, defaulted: bool, first: bool) {
        let t = &mut self.step_inputs;
        if first {
            t.count = 0;
            t.defaulted = 0;
        }
        if let Some(slot) = t.inputs.get_mut(t.count as usize) {
            *slot = tick;
            if defaulted {
                t.defaulted |= 1 << t.count;
            }
            t.count += 1;
        }
    }

    /// Real time: publish what step `k` read (replay needs it; lockstep
    /// steps read tick k, nothing to say).
    fn send_trace(&mut self, k: u64) -> Result<(), IpcError> {
        if let Some(out) = &mut self.trace {
            self.step_inputs.tick = k;
            out.send(self.step_inputs)?;
        }
        Ok(())
    }

    /// Real time, for a node without `recv_next` (the plant): step `k` read
    /// these input ticks; published now.
    pub fn trace_step(&mut self, k: u64, inputs: &[u64]) -> Result<(), IpcError> {
        for (i, tick) in inputs.iter().enumerate() {
            self.note_input(*tick, false, i == 0);
        }
        self.send_trace(k)
    }

    /// Watch every process's heartbeats and publish `health` (the supervisor).
    pub fn watch_heartbeats(&mut self) -> Result<(), IpcError> {
        let now = Instant::now();
        self.watchdog = Some(Watchdog {
            heartbeats: self.ipc.lossy_subscriber(port::HEARTBEAT)?,
            health: self.ipc.lossy_publisher(port::HEALTH)?,
            last_seen: [now; PROCESSES.len()],
            finished: [false; PROCESSES.len()],
            misses: [0; PROCESSES.len()],
            reported_mask: 0,
            seq: 0,
        });
        Ok(())
    }

    /// The clock of the run (lockstep).
    pub fn clock(&self) -> LockstepClock {
        LockstepClock {
            rate_hz: self.args.rate_hz,
            ticks: self.args.ticks,
        }
    }

    /// Every tick of the run.
    pub fn ticks(&self) -> impl Iterator<Item = Tick> {
        self.clock().iter()
    }

    /// Tell the launcher this process is ready, then wait for its `go`.
    pub fn ready(&mut self) -> Result<(), IpcError> {
        let mut out = std::io::stdout().lock();
        writeln!(out, "ready {}", self.name)
            .and_then(|_| out.flush())
            .map_err(|_| IpcError::Stopped)?;
        drop(out);
        while !self.go.load(Ordering::SeqCst) {
            self.housekeeping()?;
            std::thread::sleep(Duration::from_micros(200));
        }
        Ok(())
    }

    /// The stop check, the heartbeat when one is due, the watchdog.
    pub fn housekeeping(&mut self) -> Result<(), IpcError> {
        if crate::ipc::signalled() || self.ipc.stop_flag().load(Ordering::Relaxed) {
            self.ipc.stop_flag().store(true, Ordering::SeqCst);
            return Err(IpcError::Stopped);
        }
        if self.last_beat.elapsed() >= HEARTBEAT_PERIOD {
            self.beat(false)?;
            if let Some(w) = &mut self.watchdog {
                w.check(self.name)?;
            }
        }
        Ok(())
    }

    fn beat(&mut self, finished: bool) -> Result<(), IpcError> {
        self.last_beat = Instant::now();
        self.seq += 1;
        self.heartbeat.send(Heartbeat {
            process: self.index,
            finished: finished as u32,
            seq: self.seq,
            ticks_done: self.ticks_done,
            deadline_misses: self.deadline_misses,
            overflows: self.ipc.overflows(),
        })
    }

    /// The message of tick `k` on `input` (lockstep: wait as long as it takes).
    #[inline]
    pub fn recv<T>(&mut self, input: &mut In<T>, k: u64) -> Result<T, IpcError>
    where
        T: iceoryx2::prelude::ZeroCopySend + Copy + std::fmt::Debug + Stamped + 'static,
    {
        input.recv_tick(k, || self.housekeeping())
    }

    /// A second input of tick `k` (after `recv_next` gave the first): in
    /// lockstep exactly tick k; in real time tick k if it comes before tick
    /// k+1 begins, else the last one (a deadline miss, counted).
    pub fn recv_also<T>(&mut self, input: &mut In<T>, k: u64) -> Result<T, IpcError>
    where
        T: iceoryx2::prelude::ZeroCopySend + Copy + std::fmt::Debug + Stamped + Default + 'static,
    {
        if !self.realtime() {
            return input.recv_tick(k, || self.housekeeping());
        }
        let deadline = self.tick_start_ns(k + 1);
        let had_one = input.has_last();
        let (m, on_time) = input.recv_by(k, deadline, || self.housekeeping())?;
        if !on_time {
            self.miss(k);
        }
        self.note_input(m.tick(), !on_time && !had_one, false);
        Ok(m)
    }

    /// Count finished tick `k`; in real time, a deadline miss if tick k+1
    /// has already begun. Heartbeat if one is due.
    #[inline]
    pub fn tick_done(&mut self, k: u64) -> Result<(), IpcError> {
        self.send_trace(k)?;
        self.ticks_done += 1;
        if self.args.clock == Clock::Realtime && crate::ipc::mono_ns() > self.tick_start_ns(k + 1) {
            self.miss(k);
        }
        self.housekeeping()
    }

    pub fn realtime(&self) -> bool {
        self.args.clock == Clock::Realtime
    }

    /// Real time: when tick `k` begins (CLOCK_MONOTONIC ns).
    pub fn tick_start_ns(&self, k: u64) -> u64 {
        let epoch = self.epoch_ns.load(Ordering::Relaxed);
        epoch + (k as f64 * 1e9 / self.args.rate_hz).round() as u64
    }

    /// Count a deadline miss of tick `k` noticed by the node's own loop (the
    /// plant: coils not back in time). A tick counts once, however many of
    /// its inputs were late.
    pub fn miss(&mut self, k: u64) {
        if self.last_missed != Some(k) {
            self.last_missed = Some(k);
            self.deadline_misses += 1;
        }
    }

    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Real time: sleep until tick `k` begins, with housekeeping. Blocking
    /// waits sleep on the clock (absolute, so no drift); spin and hybrid
    /// sleep to 50 µs before it and poll the rest, for a sharper edge.
    pub fn sleep_until_tick(&mut self, k: u64) -> Result<(), IpcError> {
        let target = self.tick_start_ns(k);
        let sharp = self.args.wait != Wait::Block;
        loop {
            self.housekeeping()?;
            let now = crate::ipc::mono_ns();
            if now >= target {
                return Ok(());
            }
            let left = target - now;
            let until = if sharp && left > 50_000 {
                target - 50_000
            } else if sharp {
                std::thread::yield_now();
                continue;
            } else {
                target
            };
            // At most one housekeeping period at a time.
            let until = until.min(now + crate::ipc::HOUSEKEEPING_PERIOD.as_nanos() as u64);
            let ts = libc::timespec {
                tv_sec: (until / 1_000_000_000) as libc::time_t,
                tv_nsec: (until % 1_000_000_000) as libc::c_long,
            };
            // SAFETY: an absolute sleep on CLOCK_MONOTONIC with a timespec we own;
            // an interruption only ends the sleep early, and the loop looks again.
            unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
        }
    }

    /// The input that starts a node's tick. Lockstep: exactly tick `k`.
    /// Real time: the newest message of tick `k` or later, the older ones
    /// dropped — after a stall the node acts on the present, not on a
    /// backlog; the ticks it skipped are stepped by [`Process::catch_up`].
    pub fn recv_next<T>(&mut self, input: &mut In<T>, k: u64) -> Result<T, IpcError>
    where
        T: iceoryx2::prelude::ZeroCopySend + Copy + std::fmt::Debug + Stamped + 'static,
    {
        if self.realtime() {
            let m = input.recv_newest_at_least(k, || self.housekeeping())?;
            self.note_input(m.tick(), false, true);
            Ok(m)
        } else {
            input.recv_tick(k, || self.housekeeping())
        }
    }

    /// Real time: step `node` (`Node::step_missed`) on its last inputs `held`
    /// for every tick from `from` up to (not including) `to` that it never
    /// saw, its outputs unused, so that its filters and integrators keep time with the wall
    /// clock. Each skipped tick is a deadline miss. Nothing to do in lockstep,
    /// where no tick is ever skipped.
    pub fn catch_up<N: crate::Node>(
        &mut self,
        node: &mut N,
        held: &Option<N::Input>,
        from: u64,
        to: u64,
    ) {
        let Some(input) = held else { return };
        let clock = self.clock();
        for j in from..to {
            node.step_missed(clock.tick(j), input);
            self.miss(j);
        }
    }

    /// Write the latency logs to `--latency FILE`, if given.
    fn write_latency(&self) -> Result<(), String> {
        let (Some(path), Some(logs)) = (&self.args.latency, self.ipc.latency_logs()) else {
            return Ok(());
        };
        let report = crate::ipc::LatencyReport {
            process: self.name.to_string(),
            logs: logs
                .borrow()
                .iter()
                .map(|l| crate::ipc::LatencySummary::of(&l.name, &l.histogram))
                .collect(),
        };
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The last heartbeat, with the final counts, once the loop is over.
    pub fn finish(&mut self) -> Result<(), IpcError> {
        self.beat(true)
    }
}

/// The `main` of a node process: parse the command line, read the spec, run
/// `body`, and turn the outcome into an exit code — 0 when the run completed
/// or the process was asked to stop, 1 on an error (printed as one line on
/// stderr), 2 on a bad command line or spec.
pub fn main<S, F>(name: &'static str, body: F) -> ExitCode
where
    S: serde::de::DeserializeOwned,
    F: FnOnce(&mut Process, S) -> Result<(), Box<dyn std::error::Error>>,
{
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let program = format!("maglev-{name}");
    let args = match ChildArgs::parse(&argv) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{program}: {e}\nusage: {program} {USAGE}");
            return ExitCode::from(2);
        }
    };
    let spec: S = match std::fs::read_to_string(&args.spec)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{program}: {}: {e}", args.spec.display());
            return ExitCode::from(2);
        }
    };
    let mut process = match Process::start(name, args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{program}: {e}");
            return ExitCode::from(1);
        }
    };
    let outcome = body(&mut process, spec);
    match outcome {
        Ok(()) => {
            let _ = process.finish();
            if let Err(e) = process.write_latency() {
                eprintln!("{program}: {e}");
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e) if matches!(e.downcast_ref::<IpcError>(), Some(IpcError::Stopped)) => {
            // Told to stop (real time ends that way): still report the counts.
            let _ = process.finish();
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{program}: {e}");
            ExitCode::from(1)
        }
    }
}

/// What a message needs to travel between processes.
pub trait Wire:
    iceoryx2::prelude::ZeroCopySend + Copy + std::fmt::Debug + Stamped + Default + 'static
{
}
impl<T> Wire for T where
    T: iceoryx2::prelude::ZeroCopySend + Copy + std::fmt::Debug + Stamped + Default + 'static
{
}

/// The subscribers of a tuple of input ports, and the reading of one tick's
/// messages from them in the declared order.
pub trait Subscribe: InputPorts {
    type Subs;
    /// The message type of the first port, the one a tick waits for.
    type First: Wire;
    fn open(&self, ipc: &Ipc) -> Result<Self::Subs, IpcError>;
    /// The message that starts a tick ([`Process::recv_next`]).
    fn recv_first(p: &mut Process, subs: &mut Self::Subs, k: u64) -> Result<Self::First, IpcError>;
    /// The other inputs of tick `k` ([`Process::recv_also`]), in order.
    fn recv_rest(
        p: &mut Process,
        subs: &mut Self::Subs,
        first: Self::First,
        k: u64,
    ) -> Result<Self::Msgs, IpcError>;
}

macro_rules! subscribe {
    ($a:ident $(, $t:ident $i:tt)*) => {
        impl<$a: Wire $(, $t: Wire)*> Subscribe for (Port<$a>, $(Port<$t>,)*) {
            type Subs = (In<$a>, $(In<$t>,)*);
            type First = $a;
            fn open(&self, ipc: &Ipc) -> Result<Self::Subs, IpcError> {
                Ok((ipc.subscriber(self.0)?, $(ipc.subscriber(self.$i)?,)*))
            }
            fn recv_first(p: &mut Process, subs: &mut Self::Subs, k: u64) -> Result<$a, IpcError> {
                p.recv_next(&mut subs.0, k)
            }
            #[allow(unused_variables)]
            fn recv_rest(
                p: &mut Process,
                subs: &mut Self::Subs,
                first: $a,
                k: u64,
            ) -> Result<Self::Msgs, IpcError> {
                Ok((first, $(p.recv_also(&mut subs.$i, k)?,)*))
            }
        }
    };
}
subscribe!(A);
subscribe!(A, B 1);
subscribe!(A, B 1, C 2);
subscribe!(A, B 1, C 2, D 3);

/// The loop of every node process but the plant's, from the node's declared
/// [`Ports`]: wait for the first input of tick k, step the ticks it never
/// saw on the inputs it last had (real time, after a stall), read the other
/// inputs of the same tick, step, publish, count the tick.
pub fn run_node<N>(p: &mut Process, mut node: N) -> Result<(), IpcError>
where
    N: Ports,
    N::Inputs: Subscribe,
    N::Output: Wire,
{
    let mut inputs = N::INPUTS.open(&p.ipc)?;
    let mut output = p.ipc.publisher(N::OUTPUT)?;
    p.ready()?;
    let (clock, mut k, mut held) = (p.clock(), 0, None);
    while k < clock.ticks {
        let first = N::Inputs::recv_first(p, &mut inputs, k)?;
        p.catch_up(&mut node, &held, k, first.tick());
        k = first.tick();
        let input = N::assemble(N::Inputs::recv_rest(p, &mut inputs, first, k)?);
        output.send(node.step(clock.tick(k), &input))?;
        held = Some(input);
        p.tick_done(k)?;
        k += 1;
    }
    Ok(())
}
