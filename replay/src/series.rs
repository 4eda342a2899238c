//! The messages of a recording as read: one [`Series`] of [`Entry`]s per
//! topic, in recorded order, looked up by tick or by port.

use msgs::per_topic::{EveryTopic, Holds, TopicMessage, Visit};
use msgs::{Port, Topic};

/// One recorded message and its MCAP header fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry<T> {
    pub msg: T,
    /// Logical time (ns since tick 0).
    pub log_time_ns: u64,
    /// The source's stamp (CLOCK_MONOTONIC ns for the processes transport).
    pub publish_time_ns: u64,
    pub seq: u32,
}

/// The messages of one channel, in recorded order.
#[derive(Debug, Clone, PartialEq)]
pub struct Series<T> {
    pub entries: Vec<Entry<T>>,
}

impl<T> Default for Series<T> {
    fn default() -> Self {
        Series {
            entries: Vec::new(),
        }
    }
}

impl<T: Copy> Series<T> {
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn messages(&self) -> impl Iterator<Item = &T> + '_ {
        self.entries.iter().map(|e| &e.msg)
    }
}

impl<T: Copy + msgs::Stamped> Series<T> {
    /// The message of tick `k`, if recorded. Ticks are recorded in order, so
    /// in lockstep entry k is tick k; otherwise a binary search.
    pub fn at_tick(&self, k: u64) -> Option<&T> {
        let direct = usize::try_from(k).ok().and_then(|i| self.entries.get(i));
        if let Some(e) = direct.filter(|e| e.msg.tick() == k) {
            return Some(&e.msg);
        }
        self.entries
            .binary_search_by_key(&k, |e| e.msg.tick())
            .ok()
            .map(|i| &self.entries[i].msg)
    }

    /// The last tick recorded.
    pub fn last_tick(&self) -> Option<u64> {
        self.entries.last().map(|e| e.msg.tick())
    }
}

/// A recorded series per topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeriesOf;

impl Holds for SeriesOf {
    type Of<T: TopicMessage> = Series<T>;
}

/// Every channel of a recording: `messages.coils`, `messages.heartbeat`…
/// read through `Deref` as the fields of [`EveryTopic`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Messages(pub EveryTopic<SeriesOf>);

impl std::ops::Deref for Messages {
    type Target = EveryTopic<SeriesOf>;
    fn deref(&self) -> &EveryTopic<SeriesOf> {
        &self.0
    }
}

impl std::ops::DerefMut for Messages {
    fn deref_mut(&mut self) -> &mut EveryTopic<SeriesOf> {
        &mut self.0
    }
}

/// A message type whose series a recording holds, found by its port.
pub use msgs::per_topic::TopicMessage as Recorded;

/// A series' length, or its entry's header fields (the message left out).
struct Look {
    index: usize,
    len: usize,
    header: Option<Entry<()>>,
}

impl<T: TopicMessage> Visit<SeriesOf, T> for Look {
    fn visit(&mut self, _: Port<T>, s: &Series<T>) {
        self.len = s.len();
        self.header = s.entries.get(self.index).map(|e| Entry {
            msg: (),
            log_time_ns: e.log_time_ns,
            publish_time_ns: e.publish_time_ns,
            seq: e.seq,
        });
    }
}

impl Messages {
    /// Messages recorded on `topic`.
    pub fn count(&self, topic: Topic) -> usize {
        self.look(topic, 0).len
    }

    /// The MCAP header fields of `topic`'s message `i`, if there is one.
    pub fn header(&self, topic: Topic, i: usize) -> Option<Entry<()>> {
        self.look(topic, i).header
    }

    fn look(&self, topic: Topic, index: usize) -> Look {
        let mut look = Look {
            index,
            len: 0,
            header: None,
        };
        self.0.visit_topic(topic, &mut look);
        look
    }

    /// The series of `port`'s messages.
    pub fn series<T: Recorded>(&self, port: Port<T>) -> &Series<T> {
        self.0.get(port)
    }
}
