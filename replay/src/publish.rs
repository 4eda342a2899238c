//! Playback: a recording put back onto iceoryx2, so a process under
//! development can attach to a run's services and receive the recorded
//! traffic as the live nodes would have sent it.
//!
//! Ports come from [`runtime::ipc`], the transport the nodes use, so a reader
//! sees what it sees live: the same services, the same stamps, the same
//! wake-up events. Messages go out in file order. Paced playback keeps the
//! recorded log times (scaled by the speed) against absolute deadlines from
//! the start, so a late send is followed by catching up, never by drifting.
//!
//! Delivery: paced playback stands in for a real-time run, so a reader whose
//! buffer is full loses the message and the loss is counted, as in real-time
//! mode; a stalled reader never holds up the clock. Playback as fast as
//! possible has no clock to keep, and "as fast as possible" is only useful if
//! nothing is lost, so it goes at the pace of the slowest reader (lockstep
//! delivery). A topic nobody reads never blocks either way.
//!
//! What no count covers: a reader subscribed before the playback started is
//! connected to it only once it next looks for samples; what overflows its
//! buffer before then iceoryx2 drops without telling the sender. Waiting for
//! subscribers ([`PublishOptions::wait_for_subscribers`]) wakes them and
//! gives them the time to look before the first send.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::prelude::{
    CallbackProgression, NodeName, PortFactory, ServiceName, SignalHandlingMode,
};
use iceoryx2::service::ipc;
use msgs::{Coils, Estimate, Health, Heartbeat, Sensors, Supervision, Truth, Wrench};
use runtime::ipc::{
    install_signal_handlers, mono_ns, signalled, Delivery, Ipc, IpcError, LossyOut, Message, Out,
    RunId, Stamp, Wait, HOUSEKEEPING_PERIOD,
};

use crate::reader::{Messages, Recording, Series};
use msgs::{port, Topic};

/// How long a sleep towards a deadline (or a poll for subscribers) may last
/// before Ctrl-C is looked at again.
const STOP_CHECK: Duration = Duration::from_millis(20);
/// Between two looks at the subscriber counts.
const SUBSCRIBER_POLL: Duration = Duration::from_millis(2);
/// Progress is reported every this many messages (and at the end), so a
/// progress bar costs nothing at millions of messages per second.
const PROGRESS_EVERY: u64 = 1024;

/// What to play, onto which run, and how.
#[derive(Debug, Clone, PartialEq)]
pub struct PublishOptions {
    /// The run whose services receive the messages.
    pub run: RunId,
    /// 1.0 = recorded pace by log time, 2.0 = twice as fast; `None` = as fast
    /// as the slowest reader takes them (nothing dropped; a reader that stops
    /// reading stops the playback, until Ctrl-C).
    pub speed: Option<f64>,
    /// Topics not to publish, e.g. the output of the node being developed.
    pub skip: Vec<Topic>,
    /// Before sending, wait up to this long until every per-tick topic with
    /// messages to publish has at least one subscriber; an error if not.
    /// Once they are there, playback starts two housekeeping periods later
    /// (40 ms), the time readers subscribed before it take to attach.
    pub wait_for_subscribers: Option<Duration>,
}

impl PublishOptions {
    /// Everything, at the recorded pace, without waiting.
    pub fn new(run: RunId) -> PublishOptions {
        PublishOptions {
            run,
            speed: Some(1.0),
            skip: Vec::new(),
            wait_for_subscribers: None,
        }
    }
}

/// What a playback did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PublishStats {
    /// Messages to publish: the recording's, less the skipped topics'.
    pub total: u64,
    /// Messages handed to iceoryx2, per published topic (one a full reader
    /// lost is counted here and in `dropped`).
    pub sent: BTreeMap<Topic, u64>,
    /// Per-tick messages that at least one reader lost to a full buffer
    /// (paced playback only), among readers attached to the playback (see
    /// the module's docs). Heartbeat and health readers keep the newest and
    /// are not counted: iceoryx2 overwrites without telling the sender.
    pub dropped: BTreeMap<Topic, u64>,
    /// Wall time from the first send to the last (waiting for subscribers
    /// excluded).
    pub wall_s: f64,
    /// Ctrl-C (SIGINT or SIGTERM) ended the playback before the last message.
    pub stopped: bool,
}

impl PublishStats {
    pub fn messages_sent(&self) -> u64 {
        self.sent.values().sum()
    }

    pub fn messages_dropped(&self) -> u64 {
        self.dropped.values().sum()
    }
}

/// A playback that could not go on.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    #[error("speed must be a positive, finite factor of the recorded pace (got {0})")]
    BadSpeed(f64),
    #[error(
        "the recording's message {position} is {topic} message {index}, but it holds {len} \
         {topic} messages"
    )]
    BadOrder {
        position: usize,
        topic: Topic,
        index: u32,
        len: usize,
    },
    #[error(
        "no subscriber on {} within {:.1} s on run {run}",
        names(.topics),
        .waited.as_secs_f64()
    )]
    NoSubscribers {
        run: RunId,
        topics: Vec<Topic>,
        waited: Duration,
    },
    #[error("run {run}: {source}")]
    Ipc {
        run: RunId,
        #[source]
        source: IpcError,
    },
}

fn names(topics: &[Topic]) -> String {
    topics
        .iter()
        .map(|t| t.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Play `rec` onto `opts.run`. `progress` hears (messages sent, messages to
/// send): first (0, total) once the subscribers are there and just before the
/// first send, then as playback goes, and last with the final count. Returns
/// when every message is out, or on Ctrl-C (`stopped`); either way this
/// playback's iceoryx2 files are gone, and the run's last file (its domain's
/// node counter) too unless a reader of the run is still attached.
///
/// Installs the SIGINT/SIGTERM handlers of [`runtime::ipc`]: Ctrl-C ends the
/// playback by returning, which is what lets it clean up.
pub fn publish(
    rec: &Recording,
    opts: &PublishOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<PublishStats, PublishError> {
    if let Some(speed) = opts.speed {
        if !(speed.is_finite() && speed > 0.0) {
            return Err(PublishError::BadSpeed(speed));
        }
    }
    let plan = plan(rec, &opts.skip)?;
    install_signal_handlers();
    let ipc_err = |source| PublishError::Ipc {
        run: opts.run.clone(),
        source,
    };
    // Whatever a crashed earlier playback or reader of this run left would
    // count against the services' port limits.
    opts.run.remove_stale_resources().map_err(ipc_err)?;
    let result = play(rec, opts, &plan, progress);
    // Every port and node of the playback is dropped by now.
    clean_up(&opts.run);
    result
}

/// One message to send: where it is in its series, and its log time.
#[derive(Clone, Copy)]
struct Step {
    topic: Topic,
    index: u32,
    log_time_ns: u64,
}

/// The messages to send, in file order, each checked to exist: the recording
/// is plain data and may have been put together by hand.
fn plan(rec: &Recording, skip: &[Topic]) -> Result<Vec<Step>, PublishError> {
    let m = &rec.messages;
    let mut steps = Vec::with_capacity(rec.order.len());
    for (position, &(topic, index)) in rec.order.iter().enumerate() {
        // Traces describe the recorded nodes' steps, for replay: nothing a
        // process under development reads.
        if skip.contains(&topic) || topic == Topic::Trace {
            continue;
        }
        let Some(log_time_ns) = log_time(m, topic, index as usize) else {
            return Err(PublishError::BadOrder {
                position,
                topic,
                index,
                len: m.count(topic),
            });
        };
        steps.push(Step {
            topic,
            index,
            log_time_ns,
        });
    }
    Ok(steps)
}

fn entry_time<T>(s: &Series<T>, i: usize) -> Option<u64> {
    s.entries.get(i).map(|e| e.log_time_ns)
}

fn log_time(m: &Messages, topic: Topic, i: usize) -> Option<u64> {
    match topic {
        Topic::Sensors => entry_time(&m.sensors, i),
        Topic::Truth => entry_time(&m.truth, i),
        Topic::Estimate => entry_time(&m.estimate, i),
        Topic::WrenchAbs => entry_time(&m.wrench_abs, i),
        Topic::WrenchRel => entry_time(&m.wrench_rel, i),
        Topic::Supervision => entry_time(&m.supervision, i),
        Topic::Coils => entry_time(&m.coils, i),
        Topic::Heartbeat => entry_time(&m.heartbeat, i),
        Topic::Health => entry_time(&m.health, i),
        Topic::Trace => entry_time(&m.trace, i),
    }
}

/// One publisher per topic with something to send.
#[derive(Default)]
struct Ports {
    sensors: Option<Out<Sensors>>,
    truth: Option<Out<Truth>>,
    estimate: Option<Out<Estimate>>,
    wrench_abs: Option<Out<Wrench>>,
    wrench_rel: Option<Out<Wrench>>,
    supervision: Option<Out<Supervision>>,
    coils: Option<Out<Coils>>,
    heartbeat: Option<LossyOut<Heartbeat>>,
    health: Option<LossyOut<Health>>,
}

impl Ports {
    fn open(ipc: &Ipc, topics: &[Topic]) -> Result<Ports, IpcError> {
        let mut p = Ports::default();
        for &t in topics {
            match t {
                Topic::Sensors => p.sensors = Some(ipc.publisher(port::SENSORS)?),
                Topic::Truth => p.truth = Some(ipc.publisher(port::TRUTH)?),
                Topic::Estimate => p.estimate = Some(ipc.publisher(port::ESTIMATE)?),
                Topic::WrenchAbs => p.wrench_abs = Some(ipc.publisher(port::WRENCH_ABS)?),
                Topic::WrenchRel => p.wrench_rel = Some(ipc.publisher(port::WRENCH_REL)?),
                Topic::Supervision => p.supervision = Some(ipc.publisher(port::SUPERVISION)?),
                Topic::Coils => p.coils = Some(ipc.publisher(port::COILS)?),
                Topic::Heartbeat => p.heartbeat = Some(ipc.lossy_publisher(port::HEARTBEAT)?),
                Topic::Health => p.health = Some(ipc.lossy_publisher(port::HEALTH)?),
                Topic::Trace => {}
            }
        }
        Ok(p)
    }

    fn send(&mut self, m: &Messages, topic: Topic, i: usize) -> Result<(), IpcError> {
        match topic {
            Topic::Sensors => send(&mut self.sensors, &m.sensors, i),
            Topic::Truth => send(&mut self.truth, &m.truth, i),
            Topic::Estimate => send(&mut self.estimate, &m.estimate, i),
            Topic::WrenchAbs => send(&mut self.wrench_abs, &m.wrench_abs, i),
            Topic::WrenchRel => send(&mut self.wrench_rel, &m.wrench_rel, i),
            Topic::Supervision => send(&mut self.supervision, &m.supervision, i),
            Topic::Coils => send(&mut self.coils, &m.coils, i),
            Topic::Heartbeat => send_lossy(&mut self.heartbeat, &m.heartbeat, i),
            Topic::Health => send_lossy(&mut self.health, &m.health, i),
            Topic::Trace => Ok(()),
        }
    }

    /// Messages a full reader lost, per per-tick topic published.
    fn overflows(&self) -> BTreeMap<Topic, u64> {
        let mut out = BTreeMap::new();
        let mut put = |t: Topic, n: Option<u64>| {
            if let Some(n) = n {
                out.insert(t, n);
            }
        };
        put(Topic::Sensors, self.sensors.as_ref().map(Out::overflows));
        put(Topic::Truth, self.truth.as_ref().map(Out::overflows));
        put(Topic::Estimate, self.estimate.as_ref().map(Out::overflows));
        put(
            Topic::WrenchAbs,
            self.wrench_abs.as_ref().map(Out::overflows),
        );
        put(
            Topic::WrenchRel,
            self.wrench_rel.as_ref().map(Out::overflows),
        );
        put(
            Topic::Supervision,
            self.supervision.as_ref().map(Out::overflows),
        );
        put(Topic::Coils, self.coils.as_ref().map(Out::overflows));
        out
    }
}

// A port is missing only for a topic the plan never sends on: nothing to do.
fn send<T: Message + Copy + std::fmt::Debug + 'static>(
    out: &mut Option<Out<T>>,
    s: &Series<T>,
    i: usize,
) -> Result<(), IpcError> {
    match (out, s.entries.get(i)) {
        (Some(out), Some(e)) => out.send(e.msg).map(|_| ()),
        _ => Ok(()),
    }
}

fn send_lossy<T: Message + Copy + std::fmt::Debug + 'static>(
    out: &mut Option<LossyOut<T>>,
    s: &Series<T>,
    i: usize,
) -> Result<(), IpcError> {
    match (out, s.entries.get(i)) {
        (Some(out), Some(e)) => out.send(e.msg),
        _ => Ok(()),
    }
}

/// Everything iceoryx2 happens in here, so that every port and node is
/// dropped when it returns and the caller can remove the run's domain.
fn play(
    rec: &Recording,
    opts: &PublishOptions,
    plan: &[Step],
    progress: &mut dyn FnMut(u64, u64),
) -> Result<PublishStats, PublishError> {
    let run = &opts.run;
    let ipc_err = |source| PublishError::Ipc {
        run: run.clone(),
        source,
    };
    let topics: Vec<Topic> = Topic::ALL
        .into_iter()
        .filter(|t| plan.iter().any(|s| s.topic == *t))
        .collect();
    let total = plan.len() as u64;
    let mut stats = PublishStats {
        total,
        ..Default::default()
    };
    let mut ipc = Ipc::new(
        run,
        "replay-publish",
        Wait::Block,
        Arc::new(AtomicBool::new(false)),
    )
    .map_err(ipc_err)?;
    ipc.set_delivery(match opts.speed {
        Some(_) => Delivery::DropAndCount,
        None => Delivery::Wait,
    });
    let mut ports = Ports::open(&ipc, &topics).map_err(ipc_err)?;

    if let Some(timeout) = opts.wait_for_subscribers {
        let wanted: Vec<Topic> = topics.iter().copied().filter(|t| t.is_per_tick()).collect();
        match wait_for_subscribers(run, &wanted, timeout)? {
            Waited::AllThere => {}
            Waited::Stopped => {
                stats.stopped = true;
                return Ok(stats);
            }
        }
    }

    let mut sent = [0u64; Topic::ALL.len()];
    let mut count = 0u64;
    progress(0, total);
    let start = Instant::now();
    let start_ns = mono_ns();
    let origin_ns = plan.first().map(|s| s.log_time_ns).unwrap_or(0);
    for step in plan {
        if let Some(speed) = opts.speed {
            // Log times before the first one (not expected, but the file is
            // data) go out at once rather than wrapping round.
            let offset = step.log_time_ns.saturating_sub(origin_ns) as f64 / speed;
            // `as` saturates: an absurd offset is a deadline at the end of time.
            let deadline = start_ns.saturating_add(offset as u64);
            if !sleep_until(deadline) {
                stats.stopped = true;
                break;
            }
        } else if signalled() {
            stats.stopped = true;
            break;
        }
        match ports.send(&rec.messages, step.topic, step.index as usize) {
            Ok(()) => {}
            Err(IpcError::Stopped) => {
                stats.stopped = true;
                break;
            }
            Err(e) => return Err(ipc_err(e)),
        }
        sent[step.topic.index()] += 1;
        count += 1;
        if count.is_multiple_of(PROGRESS_EVERY) {
            progress(count, total);
        }
    }
    stats.wall_s = start.elapsed().as_secs_f64();
    if !count.is_multiple_of(PROGRESS_EVERY) {
        progress(count, total);
    }
    stats.sent = topics.iter().map(|&t| (t, sent[t.index()])).collect();
    stats.dropped = ports.overflows();
    Ok(stats)
}

/// Sleep until `deadline_ns` (CLOCK_MONOTONIC); false if Ctrl-C came first.
fn sleep_until(deadline_ns: u64) -> bool {
    loop {
        if signalled() {
            return false;
        }
        let now = mono_ns();
        if now >= deadline_ns {
            return true;
        }
        std::thread::sleep(Duration::from_nanos(deadline_ns - now).min(STOP_CHECK));
    }
}

enum Waited {
    AllThere,
    Stopped,
}

/// How many subscribers a topic's service has right now.
type Count = Box<dyn Fn() -> usize>;

/// Wait until each of `topics` has a subscriber, then give the subscribers
/// the time to attach.
///
/// Counting: `Out` does not expose its service, so a node of its own opens
/// each service (created by now, by our publishers) and reads the subscriber
/// count from the service's dynamic config, where every port registers on
/// creation; each send re-reads that list, so the publisher delivers to
/// every subscriber counted here.
///
/// Attaching: a subscriber created before our publisher is connected only
/// once it next looks for samples. Until then its buffer fills, and past
/// [`runtime::ipc::SUBSCRIBER_BUFFER`] messages iceoryx2 drops the rest
/// without telling the sender (not a full buffer of a connected reader, so
/// neither counted nor waited for). Nothing shows the sender that a
/// subscriber has attached, so: wake every topic's listeners (a blocked
/// reader looks, and attaches), and wait two housekeeping periods, within
/// which every maglev reader looks even if it missed the wake-up.
fn wait_for_subscribers(
    run: &RunId,
    topics: &[Topic],
    timeout: Duration,
) -> Result<Waited, PublishError> {
    let ipc_err = |source| PublishError::Ipc {
        run: run.clone(),
        source,
    };
    let config = run.config().map_err(ipc_err)?;
    let name = NodeName::new("replay-publish-probe")
        .map_err(ice("probe node name"))
        .map_err(ipc_err)?;
    let node = NodeBuilder::new()
        .name(&name)
        .config(&config)
        // iceoryx2's own handler would replace ours, and Ctrl-C would go unseen.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ice("creating the subscriber probe node"))
        .map_err(ipc_err)?;
    let mut counts: Vec<(Topic, Count)> = Vec::with_capacity(topics.len());
    for &t in topics {
        let count = match t {
            Topic::Sensors => counter::<Sensors>(&node, run, t),
            Topic::Truth => counter::<Truth>(&node, run, t),
            Topic::Estimate => counter::<Estimate>(&node, run, t),
            Topic::WrenchAbs | Topic::WrenchRel => counter::<Wrench>(&node, run, t),
            Topic::Supervision => counter::<Supervision>(&node, run, t),
            Topic::Coils => counter::<Coils>(&node, run, t),
            Topic::Heartbeat => counter::<Heartbeat>(&node, run, t),
            Topic::Health => counter::<Health>(&node, run, t),
            Topic::Trace => counter::<msgs::Trace>(&node, run, t),
        }
        .map_err(ipc_err)?;
        counts.push((t, count));
    }
    let start = Instant::now();
    loop {
        let missing: Vec<Topic> = counts
            .iter()
            .filter(|(_, n)| n() == 0)
            .map(|(t, _)| *t)
            .collect();
        if missing.is_empty() {
            break;
        }
        if signalled() {
            return Ok(Waited::Stopped);
        }
        let waited = start.elapsed();
        if waited >= timeout {
            return Err(PublishError::NoSubscribers {
                run: run.clone(),
                topics: missing,
                waited,
            });
        }
        std::thread::sleep(SUBSCRIBER_POLL.min(timeout - waited));
    }
    for &t in topics {
        wake(&node, run, t).map_err(ipc_err)?;
    }
    let grace = 2 * HOUSEKEEPING_PERIOD.as_nanos() as u64;
    if !sleep_until(mono_ns().saturating_add(grace)) {
        return Ok(Waited::Stopped);
    }
    Ok(Waited::AllThere)
}

/// The service name `runtime::ipc` gives a topic, and its text for errors.
fn service_name(run: &RunId, topic: Topic) -> Result<(String, ServiceName), IpcError> {
    let service = run.service_name(topic.name())?;
    Ok((service.to_string(), service))
}

fn counter<T: Message + Copy + std::fmt::Debug + 'static>(
    node: &Node<ipc::Service>,
    run: &RunId,
    topic: Topic,
) -> Result<Count, IpcError> {
    let (name, service_name) = service_name(run, topic)?;
    // Opening checks the payload and header types only: the settings are the
    // publisher's, whatever they are.
    let service = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .user_header::<Stamp>()
        .open()
        .map_err(ice(format!("opening {name} to count its subscribers")))?;
    Ok(Box::new(move || {
        service.dynamic_config().number_of_subscribers()
    }))
}

/// Notify `topic`'s event without a sample: its blocked readers wake, find
/// nothing, and are attached to our publisher from then on.
fn wake(node: &Node<ipc::Service>, run: &RunId, topic: Topic) -> Result<(), IpcError> {
    let (name, service_name) = service_name(run, topic)?;
    node.service_builder(&service_name)
        .event()
        .open()
        .map_err(ice(format!("opening the event of {name}")))?
        .notifier_builder()
        .create()
        .map_err(ice(format!("notifier on {name}")))?
        .notify()
        .map(|_| ())
        .map_err(ice(format!("waking the readers of {name}")))
}

fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| IpcError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// Remove what the playback leaves: its own files went with its ports; the
/// domain's node counter outlives every node and may go only when no node of
/// the run is left (a reader still attached keeps it, and the launcher's
/// sweep of stale runs removes it later).
fn clean_up(run: &RunId) {
    let _ = run.remove_stale_resources();
    let Ok(config) = run.config() else { return };
    let mut alive = 0;
    let listed = Node::<ipc::Service>::list(&config, |state| {
        if !matches!(state, NodeState::Dead(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    if listed.is_ok() && alive == 0 {
        let _ = run.remove_domain();
    }
}
