//! The playback's publishers: one per topic it sends on, each made from
//! the topic's port (`msgs::port`) as the live nodes make theirs.

use std::collections::BTreeMap;

use msgs::per_topic::{EveryTopic, Holds, Make, TopicMessage, Visit, VisitMut};
use msgs::{Port, Topic};
use runtime::ipc::{Ipc, IpcError, LossyOut, Out};

use crate::reader::Messages;

/// A topic's publisher, of the kind the live node's is: per-tick topics
/// deliver every message (or count the loss), liveness ones keep the newest.
// Ten of them, made once: the lossy one's unused bytes cost nothing.
#[allow(clippy::large_enum_variant)]
enum Publisher<T: TopicMessage> {
    PerTick(Out<T>),
    Lossy(LossyOut<T>),
}

/// A publisher per topic, if the plan sends on it.
struct Publishers;

impl Holds for Publishers {
    type Of<T: TopicMessage> = Option<Publisher<T>>;
}

/// One publisher per topic with something to send.
pub(super) struct Ports(EveryTopic<Publishers>);

/// The publishers of `topics`; the trace is never sent (its readers are
/// replays, which read the file).
struct Open<'a> {
    ipc: &'a Ipc,
    topics: &'a [Topic],
}

impl<T: TopicMessage> Make<Publishers, T> for Open<'_> {
    type Error = IpcError;
    fn make(&mut self, port: Port<T>) -> Result<Option<Publisher<T>>, IpcError> {
        let t = port.topic;
        if !self.topics.contains(&t) || t == Topic::Trace {
            return Ok(None);
        }
        Ok(Some(match t.is_lossy() {
            true => Publisher::Lossy(self.ipc.lossy_publisher(port)?),
            false => Publisher::PerTick(self.ipc.publisher(port)?),
        }))
    }
}

/// Message `i` of a topic's series, sent on its publisher.
struct SendOne<'a> {
    m: &'a Messages,
    i: usize,
    sent: Result<(), IpcError>,
}

impl<T: TopicMessage> VisitMut<Publishers, T> for SendOne<'_> {
    fn visit_mut(&mut self, port: Port<T>, out: &mut Option<Publisher<T>>) {
        // A port is missing only for a topic the plan never sends on: nothing to do.
        self.sent = match (out, self.m.get(port).entries.get(self.i)) {
            (Some(Publisher::PerTick(out)), Some(e)) => out.send(e.msg).map(|_| ()),
            (Some(Publisher::Lossy(out)), Some(e)) => out.send(e.msg),
            _ => Ok(()),
        };
    }
}

/// The losses of every per-tick publisher.
struct Overflows(BTreeMap<Topic, u64>);

impl<T: TopicMessage> Visit<Publishers, T> for Overflows {
    fn visit(&mut self, port: Port<T>, out: &Option<Publisher<T>>) {
        if let Some(Publisher::PerTick(out)) = out {
            self.0.insert(port.topic, out.overflows());
        }
    }
}

impl Ports {
    pub(super) fn open(ipc: &Ipc, topics: &[Topic]) -> Result<Ports, IpcError> {
        EveryTopic::try_make(&mut Open { ipc, topics }).map(Ports)
    }

    pub(super) fn send(&mut self, m: &Messages, topic: Topic, i: usize) -> Result<(), IpcError> {
        let mut send = SendOne { m, i, sent: Ok(()) };
        self.0.visit_topic_mut(topic, &mut send);
        send.sent
    }

    /// Messages a full reader lost, per per-tick topic published.
    pub(super) fn overflows(&self) -> BTreeMap<Topic, u64> {
        let mut o = Overflows(BTreeMap::new());
        self.0.each(&mut o);
        o.0
    }
}
