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

mod live;
mod ports;
mod subscribers;

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeState};
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::service::ipc;
use runtime::ipc::{
    install_signal_handlers, mono_ns, signalled, Delivery, Ipc, IpcError, RunId, Wait,
};

use crate::reader::Recording;
use msgs::Topic;

use ports::Ports;
use subscribers::{wait_for_subscribers, Waited};

/// How long a sleep towards a deadline (or a poll for subscribers) may last
/// before Ctrl-C is looked at again.
const STOP_CHECK: Duration = Duration::from_millis(20);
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
    /// Publish even onto a live run (one whose topics already have a
    /// publisher): refused otherwise ([`PublishError::LiveRun`]).
    pub force: bool,
}

impl PublishOptions {
    /// Everything, at the recorded pace, without waiting.
    pub fn new(run: RunId) -> PublishOptions {
        PublishOptions {
            run,
            speed: Some(1.0),
            skip: Vec::new(),
            wait_for_subscribers: None,
            force: false,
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
    #[error(
        "run {run} is live: {} already published by its nodes ({nodes} alive); the playback \
         would feed them a second source (use --force to publish anyway)",
        names(.topics)
    )]
    LiveRun {
        run: RunId,
        topics: Vec<Topic>,
        nodes: usize,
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
    refuse_live_run(&plan, opts)?;
    let result = play(rec, opts, &plan, progress);
    // Every port and node of the playback is dropped by now.
    clean_up(&opts.run);
    result
}

/// Unless `opts.force`, an error if `rec`'s playback onto `opts.run` would
/// publish a topic that already has a publisher there: a live run's
/// (module [`live`]). Done by [`publish`]; a caller may ask first, before it
/// says what it is about to do.
pub fn check_not_live(rec: &Recording, opts: &PublishOptions) -> Result<(), PublishError> {
    refuse_live_run(&plan(rec, &opts.skip)?, opts)
}

fn refuse_live_run(plan: &[Step], opts: &PublishOptions) -> Result<(), PublishError> {
    if opts.force {
        return Ok(());
    }
    let topics: Vec<Topic> = Topic::ALL
        .into_iter()
        .filter(|t| plan.iter().any(|s| s.topic == *t))
        .collect();
    let (busy, nodes) = live::live_publishers(&opts.run, &topics)?;
    if busy.is_empty() {
        return Ok(());
    }
    clean_up(&opts.run);
    Err(PublishError::LiveRun {
        run: opts.run.clone(),
        topics: busy,
        nodes,
    })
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
        let Some(log_time_ns) = m.header(topic, index as usize).map(|e| e.log_time_ns) else {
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
