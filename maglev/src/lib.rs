//! # maglev — the tool control engineers run
//!
//! Runs the paper's scenarios on the closed loop (`sim`), prints and writes the
//! isolation summary (`report`) on any transport (`sim` in one thread,
//! `threads`, `processes` on iceoryx2), linearises the passive plant and measures
//! transmissibility by stepped sines (`commands`), and draws the plots
//! (`plots`, `spectrum`). Configuration and scenarios are TOML (`config`).
//!
//! What it must never do: put logic that belongs to a node here (the nodes are
//! the product; this crate only wires, measures and reports), or let a bad input
//! end in a panic instead of a one-line error.

pub mod analysis;
pub mod bench;
pub mod commands;
pub mod config;
pub mod playback;
pub mod plots;
pub mod processes;
pub mod record;
pub mod report;
pub mod sim;
pub mod spectrum;
pub mod stability;
pub mod threads;
