//! The iceoryx2 transport: one publish-subscribe service per topic, each with an
//! event service of the same name that publishers notify after every send, so a
//! blocked reader wakes up (publishing alone wakes nobody).
//!
//! Everything a run creates lives under its own [`RunId`]: service names start
//! with `maglev/<run>/` and iceoryx2's files (in `/dev/shm` and iceoryx2's
//! root) with `mglv<run>_`, so two runs never see each other and a test can
//! check that a run left nothing behind. Nothing of a run is open to another
//! user: iceoryx2's root and the run's directory are in the user's private
//! directory (0700), and its objects in `/dev/shm` are 0600.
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
//! `private` (the user's private directory, run directories, private files),
//! `shm` (the run's objects in `/dev/shm` kept 0600),
//! `service` ([`Ipc`], the factory of a process's ports), `publisher` ([`Out`],
//! [`LossyOut`]) and `subscriber` ([`Receiver`], [`In`], [`LossyIn`]).

mod error;
mod latency;
mod private;
mod publisher;
mod run_id;
mod service;
mod shm;
mod signals;
mod stamp;
mod subscriber;
mod wait;

/// The bound every message type of a topic meets.
pub use iceoryx2::prelude::ZeroCopySend as Message;

pub use error::IpcError;
pub use latency::{LatencyHandle, LatencyLog, LatencyLogs, LatencyReport, LatencySummary};
pub use private::{
    ensure_private_dir, private_dir_in, run_dirs_in, verify_private_dir, write_private_file,
    ICEORYX_DIR, LAUNCHER_FILE, RUN_DIR_PREFIX, SYSTEM_TMP,
};
pub use publisher::{LossyOut, Out};
pub use run_id::{
    files_with_prefix, leftover_files, sweep_stale_runs, sweep_stale_runs_in, NodeCensus, RunId,
    SHM_DIR,
};
pub use service::{
    backlog_depth, Delivery, Ipc, MAX_BACKLOG, MAX_HEARTBEAT_PUBLISHERS, MAX_SUBSCRIBERS,
    OBSERVER_BUFFER, SUBSCRIBER_BUFFER,
};
pub use shm::{node_counter_path, NODE_COUNTER_NAME};
pub use signals::{install_signal_handlers, signalled};
pub use stamp::{mono_ns, Stamp};
pub use subscriber::{In, LossyIn, Receiver};
pub use wait::{Housekeeping, Wait, HOUSEKEEPING_PERIOD, HYBRID_SPIN};
