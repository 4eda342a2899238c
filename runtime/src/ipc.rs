//! The iceoryx2 transport: one publish-subscribe service per topic, each with an
//! event service of the same name that publishers notify after every send, so a
//! blocked reader wakes up (publishing alone wakes nobody).
//!
//! Everything a run creates lives under its own [`RunId`]: service names start
//! with `maglev/<run>/` and iceoryx2's files (in `/dev/shm` and
//! `/tmp/iceoryx2`) with `mglv<run>_`, so two runs never see each other and a
//! test can check that a run left nothing behind.
//!
//! Buffers: lockstep never drops. Every reader's buffer holds
//! [`SUBSCRIBER_BUFFER`] messages and a publisher facing a full buffer waits
//! (iceoryx2 `RetryUntilDelivered`, through a handler that gives up only when
//! the process is told to stop). In real-time mode a full buffer drops the
//! message for that reader, and the drop is counted ([`Out::overflows`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::BackpressureAction;
use iceoryx2::prelude::*;
use msgs::{Port, Stamped};

/// The bound every message type of a topic meets.
pub use iceoryx2::prelude::ZeroCopySend as Message;

/// Messages each reader may hold unread. Lockstep needs one per node reader;
/// the observer may lag behind the loop by more, and a full buffer makes the
/// publisher wait rather than drop.
pub const SUBSCRIBER_BUFFER: usize = 64;
/// Messages the launcher's subscribers (the observer and recorder) hold:
/// deeper than a node's, so a recorder that stalls for a flush or a VM hiccup
/// (up to 65 ms measured) at 5 kHz loses nothing in real time (200 ms).
pub const OBSERVER_BUFFER: usize = 1024;
/// Readers per topic: the nodes, the observer (or recorder), and spares for a
/// process under development attached to a run.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Heartbeats come from every process.
pub const MAX_HEARTBEAT_PUBLISHERS: usize = 8;
/// How long a hybrid wait spins before it blocks.
pub const HYBRID_SPIN: Duration = Duration::from_micros(50);

static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    SIGNALLED.store(true, Ordering::SeqCst);
}

/// Turn SIGINT and SIGTERM into a flag ([`signalled`]) that every wait and
/// every blocked send checks, so a process ends by returning (and dropping its
/// iceoryx2 ports, which removes their files) rather than by dying.
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
}

/// Whether SIGINT or SIGTERM arrived since [`install_signal_handlers`].
pub fn signalled() -> bool {
    SIGNALLED.load(Ordering::Relaxed)
}

/// What the transport adds to every message, beside the payload the node
/// wrote: when it was sent and its place in its publisher's sequence. Nodes
/// never see it (it is not part of their deterministic output); latency
/// figures, gap checks and recordings read it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("maglev::runtime::Stamp/v1")]
pub struct Stamp {
    /// CLOCK_MONOTONIC at the send (ns): one clock for every process of the machine.
    pub sent_mono_ns: u64,
    /// 1 for the publisher's first message, then +1 per message.
    pub seq: u64,
}

/// CLOCK_MONOTONIC (ns), the clock every process of a run shares.
#[inline]
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we own; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A latency histogram (ns) under a name, filled by a reader or by a node's
/// wrapper, written out when the process ends.
pub struct LatencyLog {
    pub name: String,
    pub histogram: hdrhistogram::Histogram<u64>,
}

/// The latency logs of one process, shared by its readers.
pub type LatencyLogs = std::rc::Rc<std::cell::RefCell<Vec<LatencyLog>>>;

/// A handle on one log of [`LatencyLogs`].
#[derive(Clone)]
pub struct LatencyHandle {
    logs: LatencyLogs,
    index: usize,
}

impl LatencyHandle {
    /// Record one latency (ns). No allocation: the histogram's buckets exist.
    #[inline]
    pub fn record_ns(&self, ns: u64) {
        if let Some(log) = self.logs.borrow_mut().get_mut(self.index) {
            // Out of range (over 100 s) saturates rather than being lost.
            log.histogram.saturating_record(ns.max(1));
        }
    }
}

/// Percentiles of one latency log (µs), as processes write them and the
/// launcher reads them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencySummary {
    pub name: String,
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p99_9_us: f64,
    pub max_us: f64,
}

impl LatencySummary {
    pub fn of(name: &str, h: &hdrhistogram::Histogram<u64>) -> LatencySummary {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        LatencySummary {
            name: name.to_string(),
            count: h.len(),
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p99_9_us: us(0.999),
            max_us: h.max() as f64 / 1000.0,
        }
    }
}

/// What one process measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencyReport {
    pub process: String,
    pub logs: Vec<LatencySummary>,
}

fn new_histogram() -> hdrhistogram::Histogram<u64> {
    // 1 ns to 100 s at 3 significant digits: fixed buckets, allocated here once.
    hdrhistogram::Histogram::new_with_bounds(1, 100_000_000_000, 3)
        .unwrap_or_else(|_| hdrhistogram::Histogram::new(3).expect("3 significant digits"))
}

/// How a process waits for its next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wait {
    /// Sleep on the topic's event until a publisher notifies it.
    #[default]
    Block,
    /// Poll the subscriber, yielding the core between polls (never sleeps).
    Spin,
    /// Spin for [`HYBRID_SPIN`], then block.
    Hybrid,
}

impl Wait {
    pub fn name(self) -> &'static str {
        match self {
            Wait::Block => "block",
            Wait::Spin => "spin",
            Wait::Hybrid => "hybrid",
        }
    }
}

impl std::str::FromStr for Wait {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "block" => Ok(Wait::Block),
            "spin" => Ok(Wait::Spin),
            "hybrid" => Ok(Wait::Hybrid),
            other => Err(format!(
                "unknown wait strategy `{other}` (block, spin or hybrid)"
            )),
        }
    }
}

/// A failure of the transport, with the topic it concerns.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcError {
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx { what: String, detail: String },
    #[error("topic {topic}: expected tick {expected}, got tick {got}")]
    WrongTick {
        topic: &'static str,
        expected: u64,
        got: u64,
    },
    #[error("stopped (asked to stop, or the launcher went away)")]
    Stopped,
    #[error("run id `{0}`: must be 1–16 characters of a–z and 0–9")]
    BadRunId(String),
}

fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| IpcError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// The name of one run: the prefix of every service and shared-memory file it
/// creates.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunId(String);

impl RunId {
    pub fn new(s: &str) -> Result<RunId, IpcError> {
        let ok = !s.is_empty()
            && s.len() <= 16
            && s.bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit());
        if ok {
            Ok(RunId(s.to_string()))
        } else {
            Err(IpcError::BadRunId(s.to_string()))
        }
    }

    /// A fresh id: the process id and the wall clock's nanoseconds, base 36.
    pub fn fresh() -> RunId {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let mixed = nanos ^ ((std::process::id() as u64) << 40);
        RunId(base36(mixed))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The prefix of every file iceoryx2 creates for this run.
    pub fn file_prefix(&self) -> String {
        format!("mglv{}_", self.0)
    }

    /// iceoryx2's configuration for this run.
    pub fn config(&self) -> Result<Config, IpcError> {
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(self.file_prefix().as_bytes()).map_err(ice("file prefix"))?;
        Ok(config)
    }

    /// The iceoryx2 service of `topic` in this run.
    pub fn service_name(&self, topic: &str) -> Result<ServiceName, IpcError> {
        let name = format!("maglev/{}/{topic}", self.0);
        ServiceName::new(&name).map_err(ice(format!("service name {name}")))
    }

    /// Remove what processes of this run that died left behind. Returns how
    /// many dead processes were cleaned up.
    pub fn remove_stale_resources(&self) -> Result<usize, IpcError> {
        let config = self.config()?;
        let mut removed = 0;
        Node::<ipc::Service>::list(&config, |state| {
            if let NodeState::Dead(view) = state {
                if view.try_remove_stale_resources().is_ok() {
                    removed += 1;
                }
            }
            CallbackProgression::Continue
        })
        .map_err(ice("listing nodes"))?;
        Ok(removed)
    }

    /// Remove the run's last file: iceoryx2's per-domain node counter, which
    /// outlives every node by design. Call only when no process of this run
    /// is left (the launcher, after its children have ended and its own
    /// ports are gone).
    pub fn remove_domain(&self) -> Result<(), IpcError> {
        let config = self.config()?;
        // SAFETY: the caller guarantees no process uses this run's domain; no
        // other run shares it (the domain is named after the run).
        unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
            .map(|_| ())
            .map_err(ice("removing the domain's node counter"))
    }
}

/// Where iceoryx2 keeps a run's files on Linux: shared memory, and its root
/// directory (nodes, services, event sockets).
pub const SHM_DIR: &str = "/dev/shm";
pub const ICEORYX_ROOT: &str = "/tmp/iceoryx2";

/// Every file under `dir` (recursively) whose name starts with `prefix`.
pub fn files_with_prefix(dir: &std::path::Path, prefix: &str) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.is_dir() {
            out.extend(files_with_prefix(&path, prefix));
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path);
        }
    }
    out
}

/// What a run left in `/dev/shm` and `/tmp/iceoryx2`.
pub fn leftover_files(run: &RunId) -> Vec<std::path::PathBuf> {
    let prefix = run.file_prefix();
    let mut files = files_with_prefix(std::path::Path::new(SHM_DIR), &prefix);
    files.extend(files_with_prefix(
        std::path::Path::new(ICEORYX_ROOT),
        &prefix,
    ));
    files
}

/// Clean up after runs that crashed (the launcher itself killed): every run
/// whose files are all older than `min_age` and none of whose processes is
/// alive. Returns the runs cleaned.
pub fn sweep_stale_runs(min_age: Duration) -> Vec<RunId> {
    let mut runs: Vec<(RunId, std::time::SystemTime)> = Vec::new();
    let all = {
        let mut f = files_with_prefix(std::path::Path::new(SHM_DIR), "mglv");
        f.extend(files_with_prefix(
            std::path::Path::new(ICEORYX_ROOT),
            "mglv",
        ));
        f
    };
    for path in all {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let Some(id) = name
            .as_deref()
            .and_then(|n| n.strip_prefix("mglv"))
            .and_then(|n| n.split_once('_'))
            .and_then(|(id, _)| RunId::new(id).ok())
        else {
            continue;
        };
        let modified = std::fs::metadata(&path)
            .and_then(|m| m.modified())
            .unwrap_or_else(|_| std::time::SystemTime::now());
        match runs.iter_mut().find(|(r, _)| *r == id) {
            Some((_, newest)) => *newest = (*newest).max(modified),
            None => runs.push((id, modified)),
        }
    }
    let mut cleaned = Vec::new();
    for (run, newest) in runs {
        let old = newest.elapsed().map(|a| a >= min_age).unwrap_or(false);
        if !old {
            continue;
        }
        let Ok(config) = run.config() else { continue };
        let mut alive = false;
        let _ = Node::<ipc::Service>::list(&config, |state| {
            match state {
                NodeState::Dead(view) => {
                    let _ = view.try_remove_stale_resources();
                }
                _ => alive = true,
            }
            CallbackProgression::Continue
        });
        if !alive && run.remove_domain().is_ok() {
            cleaned.push(run);
        }
    }
    cleaned
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

fn base36(mut v: u64) -> String {
    const DIGITS: &[u8] = b"0123456789abcdefghijklmnopqrstuvwxyz";
    let mut out = Vec::new();
    loop {
        out.push(DIGITS[(v % 36) as usize]);
        v /= 36;
        if v == 0 {
            break;
        }
    }
    out.reverse();
    String::from_utf8(out).unwrap_or_default()
}

/// Lockstep or real time, as the transport sees it: whether a full reader
/// buffer makes the publisher wait or drops the message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Wait until the reader has room: nothing is ever lost.
    Wait,
    /// Drop the message for a reader whose buffer is full, and count it.
    DropAndCount,
}

/// One process's iceoryx2 node: the factory of its ports.
pub struct Ipc {
    node: Node<ipc::Service>,
    run: RunId,
    wait: Wait,
    stop: Arc<AtomicBool>,
    /// Set: every reader logs each message's latency, send to receive.
    latency: Option<LatencyLogs>,
    /// What a publisher does when a reader's buffer is full.
    delivery: Delivery,
    /// Messages dropped for full readers, over all this process's publishers.
    overflows: Arc<std::sync::atomic::AtomicU64>,
}

impl Ipc {
    /// `name` names the process in iceoryx2's node list. `stop` is raised by
    /// whoever decides the process must end (stdin closed, a signal); every
    /// wait and every blocked send gives up when it is set.
    pub fn new(
        run: &RunId,
        name: &str,
        wait: Wait,
        stop: Arc<AtomicBool>,
    ) -> Result<Ipc, IpcError> {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
        let config = run.config()?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(ice("node name"))?)
            .config(&config)
            // Our own handler decides what a signal means (see `process`).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ice(format!("creating node {name}")))?;
        Ok(Ipc {
            node,
            run: run.clone(),
            wait,
            stop,
            latency: None,
            delivery: Delivery::Wait,
            overflows: Arc::default(),
        })
    }

    /// Lockstep waits for a full reader; real time drops and counts.
    pub fn set_delivery(&mut self, delivery: Delivery) {
        self.delivery = delivery;
    }

    /// Messages this process's publishers dropped for full readers.
    pub fn overflows(&self) -> u64 {
        self.overflows.load(Ordering::Relaxed)
    }

    /// Log the latency of every message every reader created from now on receives.
    pub fn measure_latency(&mut self) {
        self.latency.get_or_insert_with(Default::default);
    }

    /// A log of its own (for example the plant's sensors-to-coils time), if
    /// latency is measured.
    pub fn latency_log(&self, name: &str) -> Option<LatencyHandle> {
        let logs = self.latency.as_ref()?;
        logs.borrow_mut().push(LatencyLog {
            name: name.to_string(),
            histogram: new_histogram(),
        });
        Some(LatencyHandle {
            logs: logs.clone(),
            index: logs.borrow().len() - 1,
        })
    }

    /// Every latency log of this process.
    pub fn latency_logs(&self) -> Option<&LatencyLogs> {
        self.latency.as_ref()
    }

    pub fn wait_strategy(&self) -> Wait {
        self.wait
    }

    pub fn run_id(&self) -> &RunId {
        &self.run
    }

    pub fn stop_flag(&self) -> &Arc<AtomicBool> {
        &self.stop
    }

    fn pubsub<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        topic: &'static str,
        lossy: bool,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, Stamp>,
        IpcError,
    > {
        let name = self.run.service_name(topic)?;
        // Every process opens or creates each service with the same settings
        // (they must agree, or the open fails).
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .user_header::<Stamp>()
            .enable_safe_overflow(lossy)
            .subscriber_max_buffer_size(OBSERVER_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(MAX_HEARTBEAT_PUBLISHERS)
            .max_nodes(16)
            .open_or_create()
            .map_err(ice(format!("service {topic}")))
    }

    fn event(
        &self,
        topic: &'static str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        let name = self.run.service_name(topic)?;
        self.node
            .service_builder(&name)
            .event()
            .max_listeners(MAX_SUBSCRIBERS)
            .max_notifiers(MAX_HEARTBEAT_PUBLISHERS)
            .max_nodes(16)
            .open_or_create()
            .map_err(ice(format!("event service {topic}")))
    }

    /// A publisher on `port`.
    pub fn publisher<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<Out<T>, IpcError> {
        let topic = port.name();
        let delivery = self.delivery;
        let service = self.pubsub::<T>(topic, false)?;
        let stop = self.stop.clone();
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                if delivery == Delivery::DropAndCount {
                    return BackpressureAction::DiscardDataAndFail;
                }
                if stop.load(Ordering::Relaxed) || signalled() {
                    return BackpressureAction::DiscardDataAndFail;
                }
                // A reader far behind: do not burn the core it needs.
                if info.retries > 1000 {
                    std::thread::sleep(Duration::from_micros(50));
                }
                BackpressureAction::Retry
            })
            .create()
            .map_err(ice(format!("publisher on {topic}")))?;
        let notifier = self
            .event(topic)?
            .notifier_builder()
            .create()
            .map_err(ice(format!("notifier on {topic}")))?;
        Ok(Out {
            topic,
            publisher,
            notifier,
            stop: self.stop.clone(),
            sent: 0,
            overflows: 0,
            process_overflows: self.overflows.clone(),
        })
    }

    /// A subscriber on `port`, with an event listener unless the process spins.
    pub fn subscriber<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<In<T>, IpcError> {
        self.subscriber_with_buffer(port, SUBSCRIBER_BUFFER)
    }

    /// A subscriber holding up to `buffer` messages (at most [`OBSERVER_BUFFER`]).
    pub fn subscriber_with_buffer<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
        buffer: usize,
    ) -> Result<In<T>, IpcError> {
        let topic = port.name();
        let service = self.pubsub::<T>(topic, false)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer.min(OBSERVER_BUFFER))
            .create()
            .map_err(ice(format!("subscriber on {topic}")))?;
        let listener = match self.wait {
            Wait::Spin => None,
            Wait::Block | Wait::Hybrid => Some(
                self.event(topic)?
                    .listener_builder()
                    .create()
                    .map_err(ice(format!("listener on {topic}")))?,
            ),
        };
        Ok(In {
            topic,
            subscriber,
            listener,
            wait: self.wait,
            received: 0,
            last_seq: 0,
            gaps: 0,
            last_stamp: Stamp::default(),
            latency: self.latency_log(topic),
            pending: None,
            last: None,
            tap: None,
        })
    }

    /// A lossy publisher (heartbeats, health: only the newest matters).
    pub fn lossy_publisher<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<LossyOut<T>, IpcError> {
        let topic = port.name();
        let publisher = self
            .pubsub::<T>(topic, true)?
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(ice(format!("publisher on {topic}")))?;
        Ok(LossyOut {
            topic,
            publisher,
            seq: 0,
        })
    }

    /// A lossy subscriber, polled (heartbeats, health).
    pub fn lossy_subscriber<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<LossyIn<T>, IpcError> {
        let topic = port.name();
        let subscriber = self
            .pubsub::<T>(topic, true)?
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(ice(format!("subscriber on {topic}")))?;
        Ok(LossyIn { topic, subscriber })
    }
}

/// The sending end of one topic.
pub struct Out<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    topic: &'static str,
    publisher: Publisher<ipc::Service, T, Stamp>,
    notifier: Notifier<ipc::Service>,
    stop: Arc<AtomicBool>,
    sent: u64,
    overflows: u64,
    process_overflows: Arc<std::sync::atomic::AtomicU64>,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> Out<T> {
    /// Write `msg` into a loaned shared-memory sample, send it, then wake the
    /// readers. A reader that could not take it is an overflow (real time) or,
    /// in lockstep, only happens when the process is stopping. Returns the
    /// send time (CLOCK_MONOTONIC, ns).
    pub fn send(&mut self, msg: T) -> Result<u64, IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(ice(format!("loan on {}", self.topic)))?;
        let sent_mono_ns = mono_ns();
        *sample.user_header_mut() = Stamp {
            sent_mono_ns,
            seq: self.sent + 1,
        };
        let sample = sample.write_payload(msg);
        match sample.send() {
            Ok(_) => {}
            Err(iceoryx2::port::SendError::UnableToDeliver) => {
                if self.stop.load(Ordering::Relaxed) || signalled() {
                    return Err(IpcError::Stopped);
                }
                self.overflows += 1;
                self.process_overflows.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => return Err(ice(format!("send on {}", self.topic))(e)),
        }
        self.sent += 1;
        self.notifier
            .notify()
            .map_err(ice(format!("notify on {}", self.topic)))?;
        Ok(sent_mono_ns)
    }

    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Messages a reader could not take (real-time delivery only).
    pub fn overflows(&self) -> u64 {
        self.overflows
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

/// The receiving end of one topic.
pub struct In<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    topic: &'static str,
    subscriber: Subscriber<ipc::Service, T, Stamp>,
    listener: Option<Listener<ipc::Service>>,
    wait: Wait,
    received: u64,
    last_seq: u64,
    gaps: u64,
    last_stamp: Stamp,
    latency: Option<LatencyHandle>,
    /// A message read ahead and put back (`take_tick`).
    pending: Option<T>,
    /// The last message handed out (real time: what a late input falls back on).
    last: Option<T>,
    /// Every message received, with its stamp, until drained (the recorder's
    /// view: it sees what this reader skipped too). Off unless tapped.
    tap: Option<Vec<(T, Stamp)>>,
}

/// How long one wait may block before the caller's housekeeping runs
/// (heartbeat, stop check).
pub const HOUSEKEEPING_PERIOD: Duration = Duration::from_millis(20);

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> In<T> {
    /// The oldest unread message, if any.
    #[inline]
    pub fn try_recv(&mut self) -> Result<Option<T>, IpcError> {
        if let Some(m) = self.pending.take() {
            return Ok(Some(m));
        }
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                self.received += 1;
                let stamp = *sample.user_header();
                if let Some(log) = &self.latency {
                    log.record_ns(mono_ns().saturating_sub(stamp.sent_mono_ns));
                }
                // Messages missing between two received ones: lost.
                if stamp.seq > self.last_seq + 1 {
                    self.gaps += stamp.seq - self.last_seq - 1;
                }
                self.last_seq = stamp.seq;
                self.last_stamp = stamp;
                let msg = *sample.payload();
                if let Some(tap) = &mut self.tap {
                    tap.push((msg, stamp));
                }
                Ok(Some(msg))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(ice(format!("receive on {}", self.topic))(e)),
        }
    }

    /// Keep every message received, with its stamp, for [`In::drain_tap`]
    /// (the launcher's recorder; never a node: it allocates).
    pub fn enable_tap(&mut self) {
        self.tap = Some(Vec::with_capacity(256));
    }

    /// Hand every message received since the last drain to `f`, oldest
    /// first, including those a `take_tick`/`recv_at_least` skipped.
    pub fn drain_tap(&mut self, mut f: impl FnMut(&T, Stamp)) {
        if let Some(tap) = &mut self.tap {
            for (m, s) in tap.drain(..) {
                f(&m, s);
            }
        }
    }

    /// Whether this reader has handed out a message to fall back on.
    pub fn has_last(&self) -> bool {
        self.last.is_some()
    }

    /// Messages of this topic that never reached this reader (sequence gaps).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// The transport's stamp of the last message received.
    pub fn last_stamp(&self) -> Stamp {
        self.last_stamp
    }

    /// Wait (by this reader's strategy) until a message may be there or
    /// `budget` has passed. Returns without a message; call `try_recv`.
    pub fn wait(&self, budget: Duration) -> Result<(), IpcError> {
        match (self.wait, &self.listener) {
            (Wait::Spin, _) | (_, None) => {
                let start = Instant::now();
                while start.elapsed() < budget {
                    if self.subscriber.has_samples().unwrap_or(true) {
                        return Ok(());
                    }
                    // Give the core away between polls: with more spinning
                    // processes than cores, a pure busy loop starves the very
                    // publisher it waits for (measured: 40 ticks/s for seven
                    // processes on two cores).
                    std::thread::yield_now();
                }
                Ok(())
            }
            (Wait::Hybrid, Some(listener)) => {
                let start = Instant::now();
                while start.elapsed() < HYBRID_SPIN.min(budget) {
                    if self.subscriber.has_samples().unwrap_or(true) {
                        return Ok(());
                    }
                    std::thread::yield_now();
                }
                self.block(listener, budget)
            }
            (Wait::Block, Some(listener)) => self.block(listener, budget),
        }
    }

    fn block(&self, listener: &Listener<ipc::Service>, budget: Duration) -> Result<(), IpcError> {
        match listener.timed_wait(|_| {}, budget) {
            Ok(_) => Ok(()),
            // A signal cut the wait short (SIGCHLD when a child ends, or one
            // of ours, which `signalled()` reports): the caller looks again.
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(ice(format!("wait on {}", self.topic))(e)),
        }
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + Stamped + 'static> In<T> {
    /// The first message of tick `k` or later, dropping older ones.
    pub fn recv_at_least(
        &mut self,
        k: u64,
        mut housekeeping: impl FnMut() -> Result<(), IpcError>,
    ) -> Result<T, IpcError> {
        loop {
            while let Some(m) = self.try_recv()? {
                if m.tick() >= k {
                    self.last = Some(m);
                    return Ok(m);
                }
            }
            self.wait(HOUSEKEEPING_PERIOD)?;
            housekeeping()?;
        }
    }

    /// Real time: wait for a message of tick `k` or later, then drain the
    /// buffer and return the newest (after a stall, act on the present, not
    /// on the backlog).
    pub fn recv_newest_at_least(
        &mut self,
        k: u64,
        mut housekeeping: impl FnMut() -> Result<(), IpcError>,
    ) -> Result<T, IpcError> {
        loop {
            let mut newest = None;
            while let Some(m) = self.try_recv()? {
                if m.tick() >= k {
                    newest = Some(m);
                }
            }
            if let Some(m) = newest {
                self.last = Some(m);
                return Ok(m);
            }
            self.wait(HOUSEKEEPING_PERIOD)?;
            housekeeping()?;
        }
    }

    /// The message of tick `k` if it is here, without waiting; older ones are
    /// dropped and a newer one is kept for later.
    pub fn take_tick(&mut self, k: u64) -> Result<Option<T>, IpcError> {
        while let Some(m) = self.try_recv()? {
            if m.tick() == k {
                return Ok(Some(m));
            }
            if m.tick() > k {
                self.pending = Some(m);
                return Ok(None);
            }
        }
        Ok(None)
    }

    /// Real time: the message of tick `k` if it comes before `deadline_ns`
    /// (CLOCK_MONOTONIC), else the last one this reader had (or the default
    /// before any), which is a deadline miss: `(message, on_time)`.
    pub fn recv_by(
        &mut self,
        k: u64,
        deadline_ns: u64,
        mut housekeeping: impl FnMut() -> Result<(), IpcError>,
    ) -> Result<(T, bool), IpcError>
    where
        T: Default,
    {
        loop {
            if let Some(m) = self.take_tick(k)? {
                self.last = Some(m);
                return Ok((m, true));
            }
            let now = mono_ns();
            // A newer tick is here (k was lost on the way) or time is up.
            if self.pending.is_some() || now >= deadline_ns {
                return Ok((self.last.unwrap_or_default(), false));
            }
            let left = Duration::from_nanos(deadline_ns - now);
            self.wait(left.min(HOUSEKEEPING_PERIOD))?;
            housekeeping()?;
        }
    }

    /// The newest message waiting, if any (older ones dropped).
    pub fn newest(&mut self) -> Result<Option<T>, IpcError> {
        let mut newest = None;
        while let Some(m) = self.try_recv()? {
            newest = Some(m);
        }
        Ok(newest)
    }

    /// The message of tick `k`, waiting for it as long as it takes; between
    /// waits `housekeeping` runs (it may end the wait with an error). A message
    /// of another tick breaks lockstep and is an error.
    pub fn recv_tick(
        &mut self,
        k: u64,
        mut housekeeping: impl FnMut() -> Result<(), IpcError>,
    ) -> Result<T, IpcError> {
        loop {
            if let Some(m) = self.try_recv()? {
                if m.tick() != k {
                    return Err(IpcError::WrongTick {
                        topic: self.topic,
                        expected: k,
                        got: m.tick(),
                    });
                }
                return Ok(m);
            }
            self.wait(HOUSEKEEPING_PERIOD)?;
            housekeeping()?;
        }
    }
}

/// A lossy sending end (safe overflow: a full reader loses its oldest).
pub struct LossyOut<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    topic: &'static str,
    publisher: Publisher<ipc::Service, T, Stamp>,
    seq: u64,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> LossyOut<T> {
    pub fn send(&mut self, msg: T) -> Result<(), IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(ice(format!("loan on {}", self.topic)))?;
        self.seq += 1;
        *sample.user_header_mut() = Stamp {
            sent_mono_ns: mono_ns(),
            seq: self.seq,
        };
        sample
            .write_payload(msg)
            .send()
            .map(|_| ())
            .map_err(ice(format!("send on {}", self.topic)))
    }
}

/// A lossy receiving end, polled.
pub struct LossyIn<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    topic: &'static str,
    subscriber: Subscriber<ipc::Service, T, Stamp>,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> LossyIn<T> {
    /// Every message waiting, oldest first, handed to `f`.
    pub fn drain(&mut self, mut f: impl FnMut(T)) -> Result<(), IpcError> {
        self.drain_stamped(|m, _| f(m))
    }

    /// Every message waiting, oldest first, with its stamp.
    pub fn drain_stamped(&mut self, mut f: impl FnMut(T, Stamp)) -> Result<(), IpcError> {
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) => f(*s.payload(), *s.user_header()),
                Ok(None) => return Ok(()),
                Err(e) => return Err(ice(format!("receive on {}", self.topic))(e)),
            }
        }
    }
}
