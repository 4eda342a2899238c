//! # node — the node contract, and nothing that moves a message
//!
//! The node contract of `../shared/DESIGN.md`: a node is a struct holding its
//! state with a pure `step(tick, input) -> output` ([`Node`]). Everything a
//! node knows about time is its [`Tick`], from the [`LockstepClock`]; the
//! direct transport for nodes called in one thread is the tick-bound
//! [`Mailbox`] (every delivery bound to its tick number, so a node can never
//! consume a message of another tick, [`DeliveryError`] otherwise); what a
//! node reads and writes is declared once ([`Ports`]); and [`alloc_check`]
//! checks the contract's "no heap allocation in `step`".
//!
//! It depends on `msgs` alone (and `serde`, which `msgs` uses), so a hardware
//! bridge, a bare-metal target or a new transport can run the same nodes. The
//! iceoryx2 transport and the node-process harness are in `runtime`, which
//! re-exports all of this under its old paths (`runtime::Node`, …).
//!
//! What this crate must never do: depend on a transport (iceoryx2, channels,
//! sockets) or on the operating system (libc, processes, the wall clock),
//! contain control or physics logic, let a message of tick k be consumed as
//! tick j, or drop a message silently.

pub mod alloc_check;
mod clock;
mod mailbox;
pub mod ports;

pub use clock::{LockstepClock, Tick};
pub use mailbox::{DeliveryError, Mailbox};
pub use ports::{CatchUp, Ports};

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
