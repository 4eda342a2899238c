//! # maglev-launch — a scenario loaded and run on any transport
//!
//! Loads configuration and scenarios ([`config`]), builds the nodes from them
//! ([`sim::NodeSpecs`]) and runs the closed loop in one thread ([`sim`]), on
//! threads ([`threads`]) or as processes on iceoryx2 ([`processes`]), recording
//! every message ([`record`]); [`run::Run`] is the one way to make a run.
//! [`playback`] reads a recording back into the launcher's terms.
//!
//! What it must never do: put logic that belongs to a node here (the nodes are
//! the product; this crate only wires them), give one transport another
//! result than the others, or let a bad input end in a panic instead of a
//! one-line error.

pub mod config;
pub mod playback;
pub mod processes;
pub mod record;
pub mod run;
pub mod sim;
pub mod threads;

pub use run::Run;
