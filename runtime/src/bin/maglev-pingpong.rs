//! `maglev-pingpong`: the latency of bare iceoryx2 between two processes, the
//! baseline `maglev bench latency` compares our runtime's per-hop latency with.
//!
//! What it measures: two bare processes, this one and a copy of itself started
//! with `--peer`, exchange a 128-byte `#[repr(C)]` message (`[u64; 16]`: the
//! sequence number, the send time, filler). The parent publishes it on `ping`,
//! the peer echoes it on `pong`, the parent waits for the echo; each round
//! trip's time goes into an HDR histogram, and one hop is half a round trip.
//!
//! Why it is the baseline: it uses iceoryx2 directly, without our
//! [`runtime::ipc`] wrappers, lockstep tick checks, heartbeats or node code,
//! but does on every hop exactly what our transport does — `loan_uninit`,
//! `write_payload`, `send`, then `notify` on the event service of the same name
//! — and waits by the same strategy ([`Wait`]: `block` sleeps on the event
//! listener, `spin` polls `has_samples` and yields the core between polls, `hybrid` spins for [`HYBRID_SPIN`]
//! then blocks). What our runtime adds per hop is its hop latency minus this
//! one's.
//!
//! The run is isolated like every run of ours: a fresh [`RunId`], its own
//! iceoryx2 config and file prefix, and its files removed at the end. The peer
//! ends on a `stop` line or when its stdin closes (the parent died, even by
//! SIGKILL; it then removes what the dead parent left behind), so it never
//! outlives the parent; the parent kills a peer that misbehaves.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, ExitCode, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use runtime::ipc::{
    install_signal_handlers, signalled, RunId, Wait, HOUSEKEEPING_PERIOD, HYBRID_SPIN,
};

const PROGRAM: &str = "maglev-pingpong";
const USAGE: &str = "usage: maglev-pingpong [--wait block|spin|hybrid] [--round-trips N (default 20000)] [--warmup N (default 1000)] [--json FILE]";

/// The parent publishes on `ping`, the peer on `pong`.
const PING: &str = "ping";
const PONG: &str = "pong";
/// How long the peer may take to open its ports and say `ready`.
const READY_TIMEOUT: Duration = Duration::from_secs(10);
/// A round trip longer than this means the peer hangs: it is killed.
const PONG_TIMEOUT: Duration = Duration::from_secs(2);
/// How long the peer may take to end after `stop`.
const STOP_TIMEOUT: Duration = Duration::from_secs(2);
/// How long a peer whose parent died waits for the parent's node to show as
/// dead before it gives up removing the run's files.
const ORPHAN_CLEANUP: Duration = Duration::from_millis(500);
/// Messages each subscriber may hold; one is ever in flight.
const BUFFER: usize = 4;
/// Highest round trip the histogram holds (ns); longer ones saturate.
const HISTOGRAM_MAX_NS: u64 = 60_000_000_000;

/// The message: word 0 the sequence number, word 1 the send time (ns since the
/// parent's start), the rest filler the peer must echo unchanged.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Payload {
    words: [u64; 16],
}

const _: () = assert!(std::mem::size_of::<Payload>() == 128);

// SAFETY: `#[repr(C)]`, `Copy`, sixteen integers: no pointer, no heap, no
// lifetime. The type name carries the layout's version.
unsafe impl ZeroCopySend for Payload {
    unsafe fn type_name() -> &'static str {
        "maglev::pingpong::Payload/v1"
    }
}

impl Payload {
    fn new(seq: u64, sent_ns: u64) -> Payload {
        let mut words = [0u64; 16];
        words[0] = seq;
        words[1] = sent_ns;
        for (i, w) in words.iter_mut().enumerate().skip(2) {
            *w = seq
                .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                .rotate_left(i as u32);
        }
        Payload { words }
    }
}

/// Sleep on `listener` until notified or `budget` has passed; whether it was
/// notified. A signal (EINTR) is no error: housekeeping then sees it.
#[inline]
fn block(listener: &Listener<ipc::Service>, budget: Duration) -> Result<bool, String> {
    match listener.timed_wait(|_| {}, budget) {
        Ok(n) => Ok(n > 0),
        Err(ListenerWaitError::InterruptSignal) => Ok(false),
        Err(e) => Err(ice("wait")(e)),
    }
}

/// Why a wait ended without a message.
enum Halt {
    /// Asked to stop (peer): not an error.
    Stop,
    Fail(String),
}

impl From<String> for Halt {
    fn from(e: String) -> Halt {
        Halt::Fail(e)
    }
}

fn ice<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> String + '_ {
    move |e| format!("iceoryx2: {what}: {e:?}")
}

/// One process's iceoryx2 node and ports: a publisher and its notifier on the
/// topic it sends, a subscriber (and, unless it spins, a listener) on the
/// topic it reads.
struct Ports {
    publisher: Publisher<ipc::Service, Payload, ()>,
    notifier: Notifier<ipc::Service>,
    subscriber: Subscriber<ipc::Service, Payload, ()>,
    listener: Option<Listener<ipc::Service>>,
    wait: Wait,
    // Declared last so it is dropped after the ports.
    _node: Node<ipc::Service>,
}

impl Ports {
    fn open(run: &RunId, name: &str, wait: Wait, send: &str, recv: &str) -> Result<Ports, String> {
        let config = run.config().map_err(|e| e.to_string())?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(ice("node name"))?)
            .config(&config)
            // SIGINT/SIGTERM are ours (`install_signal_handlers`).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ice("creating the node"))?;
        let pubsub = |topic: &str| {
            let name = format!("maglev/{run}/{topic}");
            let name = ServiceName::new(&name).map_err(ice("service name"))?;
            // Both processes open or create each service with these settings.
            node.service_builder(&name)
                .publish_subscribe::<Payload>()
                .enable_safe_overflow(false)
                .subscriber_max_buffer_size(BUFFER)
                .subscriber_max_borrowed_samples(1)
                .history_size(0)
                .max_subscribers(1)
                .max_publishers(1)
                .max_nodes(2)
                .open_or_create()
                .map_err(ice("publish-subscribe service"))
        };
        let event = |topic: &str| {
            let name = format!("maglev/{run}/{topic}");
            let name = ServiceName::new(&name).map_err(ice("service name"))?;
            node.service_builder(&name)
                .event()
                .max_listeners(1)
                .max_notifiers(1)
                .max_nodes(2)
                .open_or_create()
                .map_err(ice("event service"))
        };
        let publisher = pubsub(send)?
            .publisher_builder()
            .max_loaned_samples(1)
            // One message is ever in flight, so a buffer is never full and
            // this never acts; should it, the loss shows as a missing pong
            // rather than a hang.
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(ice("publisher"))?;
        let notifier = event(send)?
            .notifier_builder()
            .create()
            .map_err(ice("notifier"))?;
        let subscriber = pubsub(recv)?
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(ice("subscriber"))?;
        let listener = match wait {
            Wait::Spin => None,
            Wait::Block | Wait::Hybrid => Some(
                event(recv)?
                    .listener_builder()
                    .create()
                    .map_err(ice("listener"))?,
            ),
        };
        Ok(Ports {
            publisher,
            notifier,
            subscriber,
            listener,
            wait,
            _node: node,
        })
    }

    /// Publish `msg` as our transport does: loan, write, send, notify.
    #[inline]
    fn send(&self, msg: Payload) -> Result<(), String> {
        let sample = self.publisher.loan_uninit().map_err(ice("loan"))?;
        sample.write_payload(msg).send().map_err(ice("send"))?;
        self.notifier.notify().map_err(ice("notify"))?;
        Ok(())
    }

    #[inline]
    fn try_recv(&self) -> Result<Option<Payload>, String> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(ice("receive")(e)),
        }
    }

    /// Spin on the subscriber until it has a sample or `budget` has passed.
    #[inline]
    fn spin(&self, budget: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < budget {
            if self.subscriber.has_samples().unwrap_or(true) {
                return true;
            }
            // As `runtime::ipc::In::wait`: poll, and yield the core between polls.
            std::thread::yield_now();
        }
        false
    }

    /// Wait like `runtime::ipc::In::wait`, until a message may be there or
    /// `budget` has passed. Whether something woke it (a sample seen, a
    /// notification): false means the budget ran out.
    #[inline]
    fn wait(&self, budget: Duration) -> Result<bool, String> {
        match (self.wait, &self.listener) {
            (Wait::Spin, _) | (_, None) => Ok(self.spin(budget)),
            (Wait::Hybrid, Some(listener)) => {
                if self.spin(HYBRID_SPIN.min(budget)) {
                    return Ok(true);
                }
                block(listener, budget)
            }
            (Wait::Block, Some(listener)) => block(listener, budget),
        }
    }

    /// The next message, waiting by the strategy. `housekeeping` runs when a
    /// wait ran out its budget (and after every 1024 wake-ups that brought no
    /// message); it may end the wait.
    #[inline]
    fn recv(&self, mut housekeeping: impl FnMut() -> Result<(), Halt>) -> Result<Payload, Halt> {
        let mut empty_wakes = 0u32;
        loop {
            if let Some(msg) = self.try_recv()? {
                return Ok(msg);
            }
            let woke = self.wait(HOUSEKEEPING_PERIOD)?;
            if woke {
                empty_wakes = empty_wakes.wrapping_add(1);
            }
            if !woke || empty_wakes & 1023 == 0 {
                housekeeping()?;
            }
        }
    }
}

// ---------------------------------------------------------------- command line

#[derive(Debug, Clone, PartialEq)]
struct Opts {
    wait: Wait,
    round_trips: u64,
    warmup: u64,
    json: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq)]
enum Mode {
    Parent(Opts),
    Peer { run: RunId, wait: Wait },
    Help,
}

fn parse(args: &[String]) -> Result<Mode, String> {
    let mut wait = Wait::Block;
    let mut round_trips = 20_000u64;
    let mut warmup = 1_000u64;
    let mut json = None;
    let mut peer = false;
    let mut run = None;
    let mut parent_only = None;
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{flag}: missing value"))
        };
        let count = |v: String| {
            v.parse::<u64>()
                .map_err(|_| format!("{flag}: `{v}` is not a whole number"))
        };
        match flag.as_str() {
            "-h" | "--help" => return Ok(Mode::Help),
            "--wait" => wait = value()?.parse()?,
            "--round-trips" => {
                round_trips = count(value()?)?;
                if round_trips == 0 {
                    return Err("--round-trips: must be at least 1".into());
                }
                parent_only = Some(flag);
            }
            "--warmup" => {
                warmup = count(value()?)?;
                parent_only = Some(flag);
            }
            "--json" => {
                json = Some(PathBuf::from(value()?));
                parent_only = Some(flag);
            }
            "--peer" => peer = true,
            "--run" => run = Some(RunId::new(&value()?).map_err(|e| e.to_string())?),
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    if round_trips.checked_add(warmup).is_none() {
        return Err("--round-trips plus --warmup: too many".into());
    }
    match (peer, run) {
        (true, Some(run)) => match parent_only {
            Some(flag) => Err(format!("{flag}: not with --peer")),
            None => Ok(Mode::Peer { run, wait }),
        },
        (true, None) => Err("--peer needs --run".into()),
        (false, Some(_)) => Err("--run is only for --peer".into()),
        (false, None) => Ok(Mode::Parent(Opts {
            wait,
            round_trips,
            warmup,
            json,
        })),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mode = match parse(&args) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{PROGRAM}: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    set_log_level(LogLevel::Error);
    let outcome = match mode {
        Mode::Help => {
            let _ = writeln!(std::io::stdout(), "{USAGE}");
            Ok(())
        }
        Mode::Parent(opts) => parent_main(&opts),
        Mode::Peer { run, wait } => peer_main(&run, wait),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{PROGRAM}: {e}");
            ExitCode::from(1)
        }
    }
}

// ---------------------------------------------------------------- the parent

fn parent_main(opts: &Opts) -> Result<(), String> {
    install_signal_handlers();
    let run = RunId::fresh();
    // Our node and ports are gone and the peer has ended when this returns.
    let measured = measure_run(&run, opts);
    let cleaned = run
        .remove_stale_resources()
        .and_then(|_| run.remove_domain())
        .map_err(|e| format!("cleaning up run {run}: {e}"));
    let rtt = measured?;
    cleaned?;
    report(opts, &rtt)
}

fn measure_run(run: &RunId, opts: &Opts) -> Result<Histogram<u64>, String> {
    // Our subscriber exists before the peer can send, and the peer's before
    // it says `ready`: no message is published to nobody.
    let ports = Ports::open(run, "pingpong", opts.wait, PING, PONG)?;
    let mut peer = Peer::spawn(run, opts.wait)?;
    let measured = ping_pong(&ports, &mut peer, opts);
    let stopped = peer.finish();
    let rtt = measured?;
    stopped?;
    Ok(rtt)
}

/// `warmup` unrecorded round trips, then `round_trips` recorded ones (ns).
fn ping_pong(ports: &Ports, peer: &mut Peer, opts: &Opts) -> Result<Histogram<u64>, String> {
    let mut rtt = Histogram::<u64>::new_with_bounds(1, HISTOGRAM_MAX_NS, 3)
        .map_err(|e| format!("histogram: {e}"))?;
    let epoch = Instant::now();
    for seq in 0..opts.warmup + opts.round_trips {
        let sent_ns = epoch.elapsed().as_nanos() as u64;
        let ping = Payload::new(seq, sent_ns);
        ports.send(ping)?;
        let waited = ports.recv(|| {
            if signalled() {
                return Err(Halt::Fail("interrupted".into()));
            }
            if let Some(status) = peer.exited() {
                return Err(Halt::Fail(format!("the peer ended early ({status})")));
            }
            let late =
                Duration::from_nanos((epoch.elapsed().as_nanos() as u64).saturating_sub(sent_ns));
            if late > PONG_TIMEOUT {
                peer.kill();
                return Err(Halt::Fail(format!(
                    "no pong to ping {seq} within {} s: killed the peer",
                    PONG_TIMEOUT.as_secs()
                )));
            }
            Ok(())
        });
        let pong = match waited {
            Ok(p) => p,
            Err(Halt::Fail(e)) => return Err(e),
            Err(Halt::Stop) => return Err("stopped".into()),
        };
        let now_ns = epoch.elapsed().as_nanos() as u64;
        if pong != ping {
            peer.kill();
            return Err(format!(
                "the peer echoed message {} for ping {seq}, or changed it: killed the peer",
                pong.words[0]
            ));
        }
        if seq >= opts.warmup {
            rtt.saturating_record(now_ns.saturating_sub(pong.words[1]).max(1));
        }
        // Housekeeping runs only when a wait runs dry; a signal must not wait
        // for that.
        if signalled() {
            return Err("interrupted".into());
        }
    }
    Ok(rtt)
}

/// The peer process, seen from the parent.
struct Peer {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<String>,
    status: Option<ExitStatus>,
}

impl Peer {
    /// Start the peer and wait for its `ready`.
    fn spawn(run: &RunId, wait: Wait) -> Result<Peer, String> {
        let exe = std::env::current_exe().map_err(|e| format!("finding this program: {e}"))?;
        let mut child = Command::new(&exe)
            .args(["--peer", "--run", run.as_str(), "--wait", wait.name()])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("starting the peer {}: {e}", exe.display()))?;
        let stdin = child.stdin.take();
        let stdout = child.stdout.take();
        let (tx, lines) = mpsc::channel();
        if let Some(stdout) = stdout {
            let spawned = std::thread::Builder::new()
                .name("peer-stdout".into())
                .spawn(move || {
                    for line in BufReader::new(stdout).lines() {
                        match line {
                            Ok(l) => {
                                let _ = tx.send(l);
                            }
                            Err(_) => break,
                        }
                    }
                });
            if let Err(e) = spawned {
                let mut peer = Peer {
                    child,
                    stdin,
                    lines,
                    status: None,
                };
                peer.kill();
                return Err(format!("reading the peer's output: {e}"));
            }
        }
        let mut peer = Peer {
            child,
            stdin,
            lines,
            status: None,
        };
        peer.await_ready()?;
        Ok(peer)
    }

    fn await_ready(&mut self) -> Result<(), String> {
        let deadline = Instant::now() + READY_TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.trim() == "ready" => return Ok(()),
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout) => {
                    self.kill();
                    return Err(format!(
                        "the peer did not say `ready` within {} s: killed it",
                        READY_TIMEOUT.as_secs()
                    ));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    let status = self.exited_within(STOP_TIMEOUT);
                    self.kill();
                    let status = status
                        .map(|s| s.to_string())
                        .unwrap_or("still running".into());
                    return Err(format!(
                        "the peer closed its output before it was ready ({status})"
                    ));
                }
            }
        }
    }

    /// The peer's exit status, if it has ended.
    fn exited(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    fn exited_within(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.exited() {
                return Some(s);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// End the peer now (it misbehaves).
    fn kill(&mut self) {
        self.stdin = None;
        if self.exited().is_none() {
            let _ = self.child.kill();
            self.status = self.child.wait().ok();
        }
    }

    /// Ask the peer to stop and wait for it; kill it if it does not.
    fn finish(&mut self) -> Result<(), String> {
        if let Some(mut stdin) = self.stdin.take() {
            let _ = writeln!(stdin, "stop").and_then(|_| stdin.flush());
        }
        match self.exited_within(STOP_TIMEOUT) {
            Some(s) if s.success() => Ok(()),
            Some(s) => Err(format!("the peer ended with {s}")),
            None => {
                self.kill();
                Err(format!(
                    "the peer did not stop within {} s: killed it",
                    STOP_TIMEOUT.as_secs()
                ))
            }
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if self.status.is_none() {
            let _ = self.finish();
        }
        // Reap it even if it was killed and `wait` failed once.
        if self.status.is_none() {
            self.kill();
        }
    }
}

/// p50, p90, p99, p99.9, max of `h` (ns), scaled by `scale` into µs.
fn quantiles(h: &Histogram<u64>, scale: f64) -> [(&'static str, f64); 5] {
    let us = |ns: u64| ns as f64 * scale / 1000.0;
    [
        ("p50", us(h.value_at_quantile(0.5))),
        ("p90", us(h.value_at_quantile(0.9))),
        ("p99", us(h.value_at_quantile(0.99))),
        ("p99_9", us(h.value_at_quantile(0.999))),
        ("max", us(h.max())),
    ]
}

fn report(opts: &Opts, rtt: &Histogram<u64>) -> Result<(), String> {
    let hop = quantiles(rtt, 0.5);
    let mut table = String::new();
    table.push_str(&format!(
        "raw iceoryx2 ping-pong, 2 processes, {}-byte payload; one hop = round trip / 2\n",
        std::mem::size_of::<Payload>()
    ));
    table.push_str(&format!(
        "{:<8} {:>11}  {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        "wait", "round trips", "p50 µs", "p90 µs", "p99 µs", "p99.9 µs", "max µs"
    ));
    table.push_str(&format!("{:<8} {:>11} ", opts.wait.name(), rtt.len()));
    for (_, v) in hop {
        table.push_str(&format!(" {v:>9.2}"));
    }
    table.push('\n');
    let _ = std::io::stdout().lock().write_all(table.as_bytes());

    if let Some(path) = &opts.json {
        let obj = |q: [(&'static str, f64); 5]| {
            serde_json::Value::Object(
                q.iter()
                    .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
                    .collect(),
            )
        };
        let doc = serde_json::json!({
            "wait": opts.wait.name(),
            "round_trips": rtt.len(),
            "hop_us": obj(hop),
            "rtt_us": obj(quantiles(rtt, 1.0)),
        });
        let text = serde_json::to_string_pretty(&doc).map_err(|e| format!("json: {e}"))?;
        std::fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}

// ---------------------------------------------------------------- the peer

fn peer_main(run: &RunId, wait: Wait) -> Result<(), String> {
    install_signal_handlers();
    // Belt and braces: should the parent die, SIGTERM us (which we turn into a
    // clean stop) even if our stdin somehow stayed open.
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets a flag of this process.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let told_to_stop = Arc::new(AtomicBool::new(false));
    {
        let (stop, told_to_stop) = (stop.clone(), told_to_stop.clone());
        std::thread::Builder::new()
            .name("stdin".into())
            .spawn(move || {
                for line in std::io::stdin().lock().lines() {
                    match line {
                        Ok(l) if l.trim() == "stop" => {
                            told_to_stop.store(true, Ordering::SeqCst);
                            break;
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
                // Told to stop, or the parent is gone.
                stop.store(true, Ordering::SeqCst);
            })
            .map_err(|e| format!("watching stdin: {e}"))?;
    }
    // Our node and ports are gone when this returns.
    let echoed = echo(run, wait, &stop);
    if !told_to_stop.load(Ordering::SeqCst) {
        clean_up_after_parent(run, &told_to_stop);
    }
    echoed
}

/// Open the ports, say `ready`, echo every ping until told to stop.
fn echo(run: &RunId, wait: Wait, stop: &AtomicBool) -> Result<(), String> {
    let ports = Ports::open(run, "pingpong-peer", wait, PONG, PING)?;
    {
        let mut out = std::io::stdout().lock();
        if writeln!(out, "ready").and_then(|_| out.flush()).is_err() {
            return Ok(()); // the parent is gone
        }
    }
    let housekeeping = || {
        if stop.load(Ordering::Relaxed) || signalled() {
            Err(Halt::Stop)
        } else {
            Ok(())
        }
    };
    loop {
        match ports.recv(housekeeping) {
            Ok(msg) => {
                ports.send(msg)?;
                if stop.load(Ordering::Relaxed) || signalled() {
                    return Ok(());
                }
            }
            Err(Halt::Stop) => return Ok(()),
            Err(Halt::Fail(e)) => return Err(e),
        }
    }
}

/// The parent died without cleaning up: once its node shows as dead and ours
/// is gone, remove what the run left (its files and the domain's counter).
fn clean_up_after_parent(run: &RunId, told_to_stop: &AtomicBool) {
    let Ok(config) = run.config() else { return };
    let deadline = Instant::now() + ORPHAN_CLEANUP;
    loop {
        let _ = run.remove_stale_resources();
        let mut alive = 0;
        let listed = Node::<ipc::Service>::list(&config, |state| {
            if !matches!(state, NodeState::Dead(_)) {
                alive += 1;
            }
            CallbackProgression::Continue
        });
        if listed.is_ok() && alive == 0 {
            let _ = run.remove_domain();
            return;
        }
        // Alive means the parent is ending normally (it cleans up) or is
        // still dying.
        if told_to_stop.load(Ordering::SeqCst) || Instant::now() >= deadline {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn defaults() {
        assert_eq!(
            parse(&[]),
            Ok(Mode::Parent(Opts {
                wait: Wait::Block,
                round_trips: 20_000,
                warmup: 1_000,
                json: None,
            }))
        );
    }

    #[test]
    fn flags() {
        assert_eq!(
            parse(&args(
                "--wait spin --round-trips 5 --warmup 0 --json x.json"
            )),
            Ok(Mode::Parent(Opts {
                wait: Wait::Spin,
                round_trips: 5,
                warmup: 0,
                json: Some(PathBuf::from("x.json")),
            }))
        );
        assert_eq!(
            parse(&args("--peer --run abc1 --wait hybrid")),
            Ok(Mode::Peer {
                run: RunId::new("abc1").unwrap(),
                wait: Wait::Hybrid
            })
        );
    }

    #[test]
    fn bad_flags_are_errors() {
        for bad in [
            "--wait",
            "--wait nap",
            "--round-trips 0",
            "--round-trips -3",
            "--warmup x",
            "--frobnicate",
            "--peer",
            "--run abc",
            "--peer --run ABC",
            "--peer --run abc --json f",
            "--round-trips 18446744073709551615 --warmup 1",
        ] {
            assert!(parse(&args(bad)).is_err(), "{bad}");
        }
    }

    #[test]
    fn payload_is_128_bytes_and_echo_checks_every_word() {
        assert_eq!(std::mem::size_of::<Payload>(), 128);
        let a = Payload::new(7, 1234);
        let mut b = a;
        b.words[15] ^= 1;
        assert_ne!(a, b);
        assert_eq!(a.words[0], 7);
        assert_eq!(a.words[1], 1234);
    }
}
