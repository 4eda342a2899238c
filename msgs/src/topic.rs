//! The topics of the process graph: the one list of them, each with its
//! name (the iceoryx2 service name after a per-run prefix, and the MCAP
//! channel after a `/`) and its message type. [`Port`] ties a topic to its
//! message type, so that a publisher or subscriber made from one cannot
//! carry another type.

use std::marker::PhantomData;

use crate::{Coils, Estimate, Health, Heartbeat, Sensors, Supervision, Trace, Truth, Wrench};

/// A topic of the process graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Topic {
    Sensors,
    Truth,
    Estimate,
    WrenchAbs,
    WrenchRel,
    Supervision,
    Coils,
    /// Liveness of every process (lossy: only the newest matters).
    Heartbeat,
    /// The supervisor process's watchdog report on the heartbeats.
    Health,
    /// Real time: which inputs each node step used (for replay).
    Trace,
}

impl Topic {
    pub const ALL: [Topic; 10] = [
        Topic::Sensors,
        Topic::Truth,
        Topic::Estimate,
        Topic::WrenchAbs,
        Topic::WrenchRel,
        Topic::Supervision,
        Topic::Coils,
        Topic::Heartbeat,
        Topic::Health,
        Topic::Trace,
    ];

    /// The topics of the loop's data flow, what one tick of it says (the
    /// others are liveness and traces), in [`Self::ALL`]'s order.
    pub const LOOP: [Topic; 7] = {
        // The first seven of ALL (a test checks which they are).
        let mut loop_topics = [Topic::Sensors; 7];
        let mut i = 0;
        while i < loop_topics.len() {
            loop_topics[i] = Topic::ALL[i];
            i += 1;
        }
        loop_topics
    };

    /// The topic's name in the process graph.
    pub const fn name(self) -> &'static str {
        match self {
            Topic::Sensors => "sensors",
            Topic::Truth => "truth",
            Topic::Estimate => "estimate",
            Topic::WrenchAbs => "wrench/abs",
            Topic::WrenchRel => "wrench/rel",
            Topic::Supervision => "supervision",
            Topic::Coils => "coils",
            Topic::Heartbeat => "heartbeat",
            Topic::Health => "health",
            Topic::Trace => "trace",
        }
    }

    /// The topic of a name given by [`Self::name`].
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The channel's topic in an MCAP file: the name with a leading `/`, as
    /// Foxglove shows topics.
    pub fn channel(self) -> String {
        format!("/{}", self.name())
    }

    pub fn from_channel(channel: &str) -> Option<Topic> {
        Topic::from_name(channel.strip_prefix('/').unwrap_or(channel))
    }

    /// The message type's name (`maglev_msgs/msg/<TYPE>`).
    pub const fn type_name(self) -> &'static str {
        match self {
            Topic::Sensors => "Sensors",
            Topic::Truth => "Truth",
            Topic::Estimate => "Estimate",
            Topic::WrenchAbs | Topic::WrenchRel => "Wrench",
            Topic::Supervision => "Supervision",
            Topic::Coils => "Coils",
            Topic::Heartbeat => "Heartbeat",
            Topic::Health => "Health",
            Topic::Trace => "Trace",
        }
    }

    /// Topics whose messages carry a tick; the others (heartbeats, health)
    /// are about wall time and liveness.
    pub const fn is_per_tick(self) -> bool {
        !matches!(self, Topic::Heartbeat | Topic::Health)
    }

    /// Lossy by design (only the newest matters): a gap is counted but is not
    /// a lost record of the loop.
    pub const fn is_lossy(self) -> bool {
        !self.is_per_tick()
    }

    pub const fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A topic and the type of its messages.
pub struct Port<T> {
    pub topic: Topic,
    msg: PhantomData<fn() -> T>,
}

impl<T> Port<T> {
    const fn new(topic: Topic) -> Self {
        Port {
            topic,
            msg: PhantomData,
        }
    }

    pub const fn name(&self) -> &'static str {
        self.topic.name()
    }
}

impl<T> Clone for Port<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Port<T> {}

impl<T> std::fmt::Debug for Port<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Port({})", self.topic.name())
    }
}

/// Every topic with its message type.
pub mod port {
    use super::*;

    pub const SENSORS: Port<Sensors> = Port::new(Topic::Sensors);
    pub const TRUTH: Port<Truth> = Port::new(Topic::Truth);
    pub const ESTIMATE: Port<Estimate> = Port::new(Topic::Estimate);
    pub const WRENCH_ABS: Port<Wrench> = Port::new(Topic::WrenchAbs);
    pub const WRENCH_REL: Port<Wrench> = Port::new(Topic::WrenchRel);
    pub const SUPERVISION: Port<Supervision> = Port::new(Topic::Supervision);
    pub const COILS: Port<Coils> = Port::new(Topic::Coils);
    pub const HEARTBEAT: Port<Heartbeat> = Port::new(Topic::Heartbeat);
    pub const HEALTH: Port<Health> = Port::new(Topic::Health);
    pub const TRACE: Port<Trace> = Port::new(Topic::Trace);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_channels_map_back_to_topics() {
        for t in Topic::ALL {
            assert_eq!(Topic::from_channel(&t.channel()), Some(t));
            assert_eq!(Topic::from_name(t.name()), Some(t));
            assert_eq!(Topic::ALL[t.index()], t);
        }
        assert_eq!(Topic::from_channel("/nope"), None);
        let data: Vec<Topic> = Topic::ALL
            .into_iter()
            .filter(|t| t.is_per_tick() && *t != Topic::Trace)
            .collect();
        assert_eq!(data, Topic::LOOP);
    }

    /// Each port's message type is its topic's: the type names agree.
    #[test]
    fn every_port_carries_its_topics_type() {
        fn type_of<T>(_: Port<T>) -> &'static str {
            let full = std::any::type_name::<T>();
            full.rsplit("::").next().unwrap_or(full)
        }
        let ports = [
            (port::SENSORS.topic, type_of(port::SENSORS)),
            (port::TRUTH.topic, type_of(port::TRUTH)),
            (port::ESTIMATE.topic, type_of(port::ESTIMATE)),
            (port::WRENCH_ABS.topic, type_of(port::WRENCH_ABS)),
            (port::WRENCH_REL.topic, type_of(port::WRENCH_REL)),
            (port::SUPERVISION.topic, type_of(port::SUPERVISION)),
            (port::COILS.topic, type_of(port::COILS)),
            (port::HEARTBEAT.topic, type_of(port::HEARTBEAT)),
            (port::HEALTH.topic, type_of(port::HEALTH)),
            (port::TRACE.topic, type_of(port::TRACE)),
        ];
        assert_eq!(ports.len(), Topic::ALL.len());
        for ((topic, ty), all) in ports.into_iter().zip(Topic::ALL) {
            assert_eq!(topic, all);
            assert_eq!(ty, topic.type_name(), "{topic}");
        }
    }
}
