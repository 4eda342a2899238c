//! # runtime — how nodes are run, never what they compute
//!
//! The node contract of `../shared/DESIGN.md`: a node is a struct holding its
//! state with a pure `step(tick, input) -> output`. This crate defines that
//! contract ([`Node`], [`Tick`]), the direct transport for nodes called in one
//! thread ([`Mailbox`], which binds every delivery to its tick number so a node can
//! never consume a message of another tick), and the lockstep clock
//! ([`LockstepClock`]); the iceoryx2 transport between processes ([`ipc`]:
//! zero-copy publish-subscribe with event wake-ups, per-run names, wait
//! strategies) and the harness every node process shares ([`process`]:
//! command line, start-up handshake, heartbeats and their watchdog, clean
//! stop). Threads on crossbeam channels are wired by the `maglev` launcher.
//! No transport requires any change to a node.
//!
//! What this crate must never do: contain control or physics logic, let a
//! message of tick k be consumed as tick j, or drop a message silently.

pub mod alloc_check;
pub mod ipc;
pub mod ports;
pub mod process;

pub use ports::Ports;

use msgs::Stamped;

/// The logical time of one control tick. `t = index · dt` is computed by
/// multiplication every time (never accumulated) so every transport agrees on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    pub index: u64,
    /// Control period (s).
    pub dt_s: f64,
}

impl Tick {
    /// Logical time of this tick (s).
    #[inline]
    pub fn t_s(&self) -> f64 {
        self.index as f64 * self.dt_s
    }

    /// The following tick.
    #[inline]
    pub fn next(&self) -> Tick {
        Tick {
            index: self.index + 1,
            dt_s: self.dt_s,
        }
    }
}

/// The node contract. `step` must be pure: no wall clock, no I/O, no threads, no
/// heap allocation, randomness only from a seeded generator in `self`. Everything
/// a node knows about time comes from `tick`.
pub trait Node {
    /// Plain data, all the node reads on one tick.
    type Input: Copy;
    /// Plain data, all the node writes on one tick.
    type Output: Copy;
    /// The node's name, as used for processes, topics and replay.
    const NAME: &'static str;
    fn step(&mut self, tick: Tick, input: &Self::Input) -> Self::Output;

    /// A tick the node never saw (real time, after a stall; the replay of
    /// such a run): `held` is the last input it did see, its output is
    /// unused. It lets the node's filters keep time with the clock. The
    /// default steps on the held input; a node whose state would take stale
    /// inputs for new information (a Kalman filter) says what it knows
    /// instead. Same contract as `step`.
    fn step_missed(&mut self, tick: Tick, held: &Self::Input) {
        let _ = self.step(tick, held);
    }
}

/// A delivery that broke lockstep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DeliveryError {
    #[error("topic {topic}: expected tick {expected}, nothing was published")]
    Missing { topic: &'static str, expected: u64 },
    #[error("topic {topic}: expected tick {expected}, got tick {got}")]
    WrongTick {
        topic: &'static str,
        expected: u64,
        got: u64,
    },
    #[error("topic {topic}: tick {tick} published before tick {pending} was consumed")]
    Overwrite {
        topic: &'static str,
        pending: u64,
        tick: u64,
    },
}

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

/// The lockstep clock: the plant is the clock, ticks 0, 1, … at a fixed rate.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LockstepClock {
    pub rate_hz: f64,
    pub ticks: u64,
}

impl LockstepClock {
    /// A clock of `duration_s` at `rate_hz`: `round(duration · rate)` ticks.
    pub fn new(rate_hz: f64, duration_s: f64) -> Self {
        LockstepClock {
            rate_hz,
            ticks: (duration_s * rate_hz).round().max(0.0) as u64,
        }
    }

    pub fn dt_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Tick number `index`.
    pub fn tick(&self, index: u64) -> Tick {
        Tick {
            index,
            dt_s: self.dt_s(),
        }
    }

    /// All ticks of the run.
    pub fn iter(&self) -> impl Iterator<Item = Tick> {
        let dt = self.dt_s();
        (0..self.ticks).map(move |index| Tick { index, dt_s: dt })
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
    fn time_is_multiplied_not_accumulated() {
        let clock = LockstepClock::new(5000.0, 1.0);
        assert_eq!(clock.ticks, 5000);
        let t = clock.tick(4999);
        assert_eq!(t.t_s(), 4999.0 * (1.0 / 5000.0));
    }
}
