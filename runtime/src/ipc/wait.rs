//! How a reader waits for its next message ([`Wait`]): blocked on the
//! topic's event, spinning on the subscriber, or a spin and then a block.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;

use super::error::{ice, IpcError};

/// How long a hybrid wait spins before it blocks.
pub const HYBRID_SPIN: Duration = Duration::from_micros(50);

/// How long one wait may block before the caller's housekeeping runs
/// (heartbeat, stop check).
pub const HOUSEKEEPING_PERIOD: Duration = Duration::from_millis(20);

/// What a waiting receive runs between two waits (at least every
/// [`HOUSEKEEPING_PERIOD`]): the caller's stop check, heartbeat, watchdog.
/// An error ends the wait with that error.
pub trait Housekeeping: FnMut() -> Result<(), IpcError> {}
impl<F: FnMut() -> Result<(), IpcError>> Housekeeping for F {}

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
    /// Every strategy, in the order of the usage texts.
    pub const ALL: [Wait; 3] = [Wait::Block, Wait::Spin, Wait::Hybrid];

    pub fn name(self) -> &'static str {
        match self {
            Wait::Block => "block",
            Wait::Spin => "spin",
            Wait::Hybrid => "hybrid",
        }
    }

    /// Whether a reader waiting this way sleeps on an event listener (a spin
    /// never does, so it needs none).
    pub fn blocks(self) -> bool {
        self != Wait::Spin
    }

    /// Wait this way until `has_samples` says a message may be there, the
    /// `listener` (of the event service of `topic`) is notified, or `budget`
    /// has passed. Whether something woke it: false means the budget ran out
    /// (or a signal cut a blocked wait short). Without a listener every
    /// strategy spins.
    #[inline]
    pub fn wait_for(
        self,
        listener: Option<&Listener<ipc::Service>>,
        has_samples: impl Fn() -> bool,
        budget: Duration,
        topic: &str,
    ) -> Result<bool, IpcError> {
        match (self, listener) {
            (Wait::Spin, _) | (_, None) => Ok(spin(&has_samples, budget)),
            (Wait::Hybrid, Some(listener)) => {
                if spin(&has_samples, HYBRID_SPIN.min(budget)) {
                    return Ok(true);
                }
                block(listener, budget, topic)
            }
            (Wait::Block, Some(listener)) => block(listener, budget, topic),
        }
    }
}

/// Poll `has_samples` until it says yes (true) or `budget` has passed (false).
#[inline]
fn spin(has_samples: &impl Fn() -> bool, budget: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < budget {
        if has_samples() {
            return true;
        }
        // Give the core away between polls: with more spinning processes
        // than cores, a pure busy loop starves the very publisher it waits
        // for (measured: 40 ticks/s for seven processes on two cores).
        std::thread::yield_now();
    }
    false
}

/// Sleep on `listener` until notified (true) or `budget` has passed (false).
#[inline]
fn block(
    listener: &Listener<ipc::Service>,
    budget: Duration,
    topic: &str,
) -> Result<bool, IpcError> {
    match listener.timed_wait(|_| {}, budget) {
        Ok(n) => Ok(n > 0),
        // A signal cut the wait short (SIGCHLD when a child ends, or one of
        // ours, which `signalled()` reports): the caller looks again.
        Err(ListenerWaitError::InterruptSignal) => Ok(false),
        Err(e) => Err(ice(format!("wait on {topic}"))(e)),
    }
}

impl std::str::FromStr for Wait {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let unknown = || format!("unknown wait strategy `{s}` (block, spin or hybrid)");
        Wait::ALL
            .into_iter()
            .find(|w| w.name() == s)
            .ok_or_else(unknown)
    }
}
