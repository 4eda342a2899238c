//! Waiting for a playback's readers: counting each topic's subscribers
//! through a probe node of its own, then waking them so that they attach.

use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::prelude::{NodeName, PortFactory, ServiceName, SignalHandlingMode};
use iceoryx2::service::ipc;
use msgs::{Coils, Estimate, Health, Heartbeat, Sensors, Supervision, Topic, Truth, Wrench};
use runtime::ipc::{mono_ns, signalled, IpcError, Message, RunId, Stamp, HOUSEKEEPING_PERIOD};

use super::{sleep_until, PublishError};

/// Between two looks at the subscriber counts.
const SUBSCRIBER_POLL: Duration = Duration::from_millis(2);

/// How waiting for subscribers ended, when it did not fail.
pub(super) enum Waited {
    AllThere,
    Stopped,
}

/// The ports a topic's service has right now.
pub(super) struct Ports {
    pub subscribers: usize,
    pub publishers: usize,
}
pub(super) type Count = Box<dyn Fn() -> Ports>;

/// A probe node of its own in `run`, to count ports with.
pub(super) fn probe(run: &RunId) -> Result<Node<ipc::Service>, IpcError> {
    // The node counter made private before iceoryx2 makes it open to all.
    let config = run.node_config()?;
    let name = NodeName::new("replay-publish-probe").map_err(ice("probe node name"))?;
    NodeBuilder::new()
        .name(&name)
        .config(&config)
        // iceoryx2's own handler would replace ours, and Ctrl-C would go unseen.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ice("creating the subscriber probe node"))
}

/// The port counter of `topic`'s service, which must exist.
pub(super) fn count_of(
    node: &Node<ipc::Service>,
    run: &RunId,
    topic: Topic,
) -> Result<Count, IpcError> {
    match topic {
        Topic::Sensors => counter::<Sensors>(node, run, topic),
        Topic::Truth => counter::<Truth>(node, run, topic),
        Topic::Estimate => counter::<Estimate>(node, run, topic),
        Topic::WrenchAbs | Topic::WrenchRel => counter::<Wrench>(node, run, topic),
        Topic::Supervision => counter::<Supervision>(node, run, topic),
        Topic::Coils => counter::<Coils>(node, run, topic),
        Topic::Heartbeat => counter::<Heartbeat>(node, run, topic),
        Topic::Health => counter::<Health>(node, run, topic),
        Topic::Trace => counter::<msgs::Trace>(node, run, topic),
    }
}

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
pub(super) fn wait_for_subscribers(
    run: &RunId,
    topics: &[Topic],
    timeout: Duration,
) -> Result<Waited, PublishError> {
    let ipc_err = |source| PublishError::Ipc {
        run: run.clone(),
        source,
    };
    let node = probe(run).map_err(ipc_err)?;
    let mut counts: Vec<(Topic, Count)> = Vec::with_capacity(topics.len());
    for &t in topics {
        counts.push((t, count_of(&node, run, t).map_err(ipc_err)?));
    }
    let start = Instant::now();
    loop {
        let missing: Vec<Topic> = counts
            .iter()
            .filter(|(_, n)| n().subscribers == 0)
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
    Ok(Box::new(move || Ports {
        subscribers: service.dynamic_config().number_of_subscribers(),
        publishers: service.dynamic_config().number_of_publishers(),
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
