//! # replay — every message on disk, and every node again from it
//!
//! The recorder ([`recorder`]) writes every message of every topic into one
//! MCAP file while a run goes, on any transport: one channel per topic,
//! CDR payloads described by generated `ros2msg` schemas ([`codec`]: why CDR),
//! log time = the tick's logical time, publish time = the source's stamp, the
//! run's identity and outcome as metadata records and its configuration as
//! attachments ([`info`]), each chunk built in memory ([`mcap_write`]). The reader ([`reader`]) reads it back, checks it
//! against this build's schemas and reads as far as a truncated file goes.
//! Re-execution ([`rerun`]) feeds a fresh node the inputs it was recorded
//! receiving and compares its outputs bit for bit. Playback ([`publish`])
//! puts a recording back onto iceoryx2 for a process under development.
//! The reader takes any file: its limits bound the memory a file can make
//! it use and every CRC is checked ([`reader`]); [`mutate`] makes the
//! damaged files `maglev fuzz` feeds it.
//!
//! What this crate must never do: change a node's inputs between recording
//! and replay (no float formatting, no resampling), drop or reorder a
//! recorded message without counting it, let a file's contents size an
//! allocation unchecked or panic on one, or build a node differently from
//! the live run (nodes come built from their specs by the caller).

pub mod background;
pub mod codec;
pub mod info;
pub mod mcap_write;
pub mod mutate;
pub mod publish;
pub mod reader;
pub mod recorder;
pub mod rerun;
pub mod series;

pub use reader::{read, read_bytes, read_with_progress, ReadError, Recording};
pub use recorder::{Recorder, RecorderOptions, RecordingStats};
