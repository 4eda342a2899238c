//! # runtime — how nodes are run, never what they compute
//!
//! The node contract of `../shared/DESIGN.md` ([`Node`], [`Tick`], the
//! tick-bound [`Mailbox`], the [`LockstepClock`], the declared [`Ports`]) is
//! the `node` crate's, re-exported here under the paths the node crates use.
//! This crate adds what needs the operating system: the iceoryx2 transport
//! between processes ([`ipc`]: zero-copy publish-subscribe with event
//! wake-ups, per-run names, wait strategies), the harness every node process
//! shares ([`process`]: command line, start-up handshake, heartbeats and
//! their watchdog, clean stop), and the lifecycle of a run's child processes
//! ([`crew`]: start, watch, stop, clean up). Threads on crossbeam channels are
//! wired by the `maglev` launcher. No transport requires any change to a node.
//!
//! What this crate must never do: contain control or physics logic, let a
//! message of tick k be consumed as tick j, drop a message silently, leave
//! a process or a file of a run behind, or let another local user read or
//! write a run's files (`ipc`: the user's private directory, 0600 objects in
//! `/dev/shm`).

pub mod crew;
pub mod ipc;
pub mod process;

pub use node::{alloc_check, ports};
pub use node::{CatchUp, DeliveryError, LockstepClock, Mailbox, Node, Ports, Tick};
