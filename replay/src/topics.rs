//! The recorded topics: every topic of the process graph, with its message
//! type and the channel name it has in a recording.

use msgs::topic;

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
    Heartbeat,
    Health,
    /// Real time: which inputs each node step used.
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

    /// The topic's name in the process graph (`msgs::topic`).
    pub fn name(self) -> &'static str {
        match self {
            Topic::Sensors => topic::SENSORS,
            Topic::Truth => topic::TRUTH,
            Topic::Estimate => topic::ESTIMATE,
            Topic::WrenchAbs => topic::WRENCH_ABS,
            Topic::WrenchRel => topic::WRENCH_REL,
            Topic::Supervision => topic::SUPERVISION,
            Topic::Coils => topic::COILS,
            Topic::Heartbeat => topic::HEARTBEAT,
            Topic::Health => topic::HEALTH,
            Topic::Trace => topic::TRACE,
        }
    }

    /// The channel's topic in an MCAP file: the name with a leading `/`, as
    /// Foxglove shows topics.
    pub fn channel(self) -> String {
        format!("/{}", self.name())
    }

    pub fn from_channel(channel: &str) -> Option<Topic> {
        let name = channel.strip_prefix('/').unwrap_or(channel);
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The message type's name (`maglev_msgs/msg/<TYPE>`).
    pub fn type_name(self) -> &'static str {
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
    pub fn is_per_tick(self) -> bool {
        !matches!(self, Topic::Heartbeat | Topic::Health)
    }

    /// Lossy by design (only the newest matters): a gap is counted but is not
    /// a lost record of the loop.
    pub fn is_lossy(self) -> bool {
        !self.is_per_tick()
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_map_back_to_topics() {
        for t in Topic::ALL {
            assert_eq!(Topic::from_channel(&t.channel()), Some(t));
            assert_eq!(Topic::ALL[t.index()], t);
        }
        assert_eq!(Topic::from_channel("/nope"), None);
    }
}
