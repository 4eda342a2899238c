//! The iceoryx2 transport: one publish-subscribe service per topic, each with an
//! event service of the same name that publishers notify after every send, so a
//! blocked reader wakes up (publishing alone wakes nobody).
//!
//! Everything a run creates lives under its own [`RunId`]: service names start
//! with `maglev/<run>/` and iceoryx2's files (in `/dev/shm` and
//! `/tmp/iceoryx2`) with `mglv<run>_`, so two runs never see each other and a
//! test can check that a run left nothing behind.
//!
//! Buffers: lockstep never drops. Every reader's buffer holds
//! [`SUBSCRIBER_BUFFER`] messages and a publisher facing a full buffer waits
//! (iceoryx2 `RetryUntilDelivered`, through a handler that gives up only when
//! the process is told to stop). In real-time mode a full buffer drops the
//! message for that reader, and the drop is counted ([`Out::overflows`]).
//!
//! One concept a file, everything re-exported here: `signals` (SIGINT and
//! SIGTERM as a flag), `stamp` (the shared clock, the stamp on every
//! message), `latency` (latency logs), `wait` (wait strategies), `error`,
//! `run_id` (a run's name, what it leaves behind, the sweep of crashed runs),
//! `service` ([`Ipc`], the factory of a process's ports), `publisher` ([`Out`],
//! [`LossyOut`]) and `subscriber` ([`Receiver`], [`In`], [`LossyIn`]).

mod error;
mod latency;
mod publisher;
mod run_id;
mod service;
mod signals;
mod stamp;
mod subscriber;
mod wait;

/// The bound every message type of a topic meets.
pub use iceoryx2::prelude::ZeroCopySend as Message;

pub use error::IpcError;
pub use latency::{LatencyHandle, LatencyLog, LatencyLogs, LatencyReport, LatencySummary};
pub use publisher::{LossyOut, Out};
pub use run_id::{
    files_with_prefix, leftover_files, sweep_stale_runs, NodeCensus, RunId, ICEORYX_ROOT, SHM_DIR,
};
pub use service::{
    Delivery, Ipc, MAX_HEARTBEAT_PUBLISHERS, MAX_SUBSCRIBERS, OBSERVER_BUFFER, SUBSCRIBER_BUFFER,
};
pub use signals::{install_signal_handlers, signalled};
pub use stamp::{mono_ns, Stamp};
pub use subscriber::{In, LossyIn, Receiver};
pub use wait::{Housekeeping, Wait, HOUSEKEEPING_PERIOD, HYBRID_SPIN};
