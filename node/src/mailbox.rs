//! The direct transport for nodes called in one thread: a [`Mailbox`] per
//! topic, each delivery bound to its tick ([`DeliveryError`] otherwise).

use msgs::Stamped;

/// A delivery that broke lockstep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeliveryError {
    Missing {
        topic: &'static str,
        expected: u64,
    },
    WrongTick {
        topic: &'static str,
        expected: u64,
        got: u64,
    },
    Overwrite {
        topic: &'static str,
        pending: u64,
        tick: u64,
    },
    /// A process published nothing from tick `since` to tick `tick`, past
    /// the heartbeat timeout: the run ends, as the watchdog ends it
    /// (a process fault in one thread, `maglev_launch::sim`).
    Silent {
        process: &'static str,
        since: u64,
        tick: u64,
    },
}

// Written out rather than derived (thiserror): this crate depends on `msgs` alone.
impl std::fmt::Display for DeliveryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            DeliveryError::Missing { topic, expected } => {
                write!(
                    f,
                    "topic {topic}: expected tick {expected}, nothing was published"
                )
            }
            DeliveryError::WrongTick {
                topic,
                expected,
                got,
            } => write!(f, "topic {topic}: expected tick {expected}, got tick {got}"),
            DeliveryError::Overwrite {
                topic,
                pending,
                tick,
            } => write!(
                f,
                "topic {topic}: tick {tick} published before tick {pending} was consumed"
            ),
            DeliveryError::Silent {
                process,
                since,
                tick,
            } => write!(
                f,
                "no heartbeat from {process} since tick {since} (tick {tick} now): frozen or \
                 dead past the heartbeat timeout, the watchdog ends the run"
            ),
        }
    }
}

impl std::error::Error for DeliveryError {}

/// Direct transport for one topic in one thread: a single slot that a producer
/// fills and a consumer takes, each delivery bound to its tick number. Publishing
/// over an unconsumed message is an error, never a silent drop.
#[derive(Debug, Clone)]
pub struct Mailbox<T> {
    topic: &'static str,
    slot: Option<T>,
    /// Messages that reached more than one reader are read with `peek`.
    published: u64,
}

impl<T: Copy + Stamped> Mailbox<T> {
    pub fn new(topic: &'static str) -> Self {
        Mailbox {
            topic,
            slot: None,
            published: 0,
        }
    }

    /// Publish a message; refuses to overwrite one not yet taken.
    pub fn publish(&mut self, msg: T) -> Result<(), DeliveryError> {
        if let Some(pending) = &self.slot {
            return Err(DeliveryError::Overwrite {
                topic: self.topic,
                pending: pending.tick(),
                tick: msg.tick(),
            });
        }
        self.slot = Some(msg);
        self.published += 1;
        Ok(())
    }

    /// Read the message of tick `expected` without consuming it (for topics with
    /// several readers).
    pub fn peek(&self, expected: u64) -> Result<T, DeliveryError> {
        match &self.slot {
            None => Err(DeliveryError::Missing {
                topic: self.topic,
                expected,
            }),
            Some(m) if m.tick() != expected => Err(DeliveryError::WrongTick {
                topic: self.topic,
                expected,
                got: m.tick(),
            }),
            Some(m) => Ok(*m),
        }
    }

    /// Take the message of tick `expected`.
    pub fn take(&mut self, expected: u64) -> Result<T, DeliveryError> {
        let m = self.peek(expected)?;
        self.slot = None;
        Ok(m)
    }

    /// Messages published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::Coils;

    #[test]
    fn mailbox_binds_ticks() {
        let mut mb = Mailbox::<Coils>::new("coils");
        assert!(matches!(mb.take(0), Err(DeliveryError::Missing { .. })));
        mb.publish(Coils {
            tick: 3,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(
            mb.peek(2),
            Err(DeliveryError::WrongTick {
                topic: "coils",
                expected: 2,
                got: 3
            })
        );
        assert!(matches!(
            mb.publish(Coils {
                tick: 4,
                ..Default::default()
            }),
            Err(DeliveryError::Overwrite {
                pending: 3,
                tick: 4,
                ..
            })
        ));
        assert_eq!(mb.take(3).unwrap().tick, 3);
        assert_eq!(mb.published(), 1);
    }

    #[test]
    fn delivery_errors_read_as_before() {
        let missing = DeliveryError::Missing {
            topic: "coils",
            expected: 2,
        };
        assert_eq!(
            missing.to_string(),
            "topic coils: expected tick 2, nothing was published"
        );
        let overwrite = DeliveryError::Overwrite {
            topic: "coils",
            pending: 3,
            tick: 4,
        };
        assert_eq!(
            overwrite.to_string(),
            "topic coils: tick 4 published before tick 3 was consumed"
        );
    }
}
