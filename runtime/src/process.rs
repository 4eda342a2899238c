//! What every node process shares: its command line, its spec file, the
//! start-up handshake with the launcher, heartbeats, the heartbeat watchdog
//! (run by the supervisor process) and a clean end on a signal or when the
//! launcher goes away.
//!
//! The handshake: the launcher starts each process with stdin and stdout piped.
//! The process builds its node and its ports, then prints `ready <name>` on
//! stdout. When every process is ready the launcher writes `go` on each stdin.
//! When stdin closes (the launcher ended, even by SIGKILL) the process stops at
//! its next wait and removes its iceoryx2 resources, so no process outlives
//! its run.
//!
//! One concept a file, everything re-exported here: `args` (the command
//! line, the clock), `handshake` (start-up, `ready`/`go`/`stop`),
//! `heartbeat` (heartbeats, housekeeping, the watchdog), `realtime` (pacing,
//! deadline misses, the trace of each step's inputs), `inputs` (reading a
//! tick's inputs from the declared ports) and `run` (a node process's
//! `main`, the generic node loop).

mod args;
mod handshake;
mod heartbeat;
mod inputs;
mod realtime;
mod run;

pub use args::{ChildArgs, Clock, USAGE};
pub use heartbeat::{HEARTBEAT_PERIOD, HEARTBEAT_TIMEOUT};
pub use inputs::{Subscribe, Wire};
pub use run::{main, run_node};

use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::Arc;
use std::time::Instant;

use msgs::Heartbeat;

use crate::ipc::{Ipc, LossyOut, Out};
use crate::{LockstepClock, Tick};

/// One node process: its ports' factory, its clock and its housekeeping.
pub struct Process {
    pub name: &'static str,
    pub ipc: Ipc,
    pub args: ChildArgs,
    index: u32,
    go: Arc<AtomicBool>,
    /// Real time: the launcher's epoch (CLOCK_MONOTONIC ns), the start of tick 0.
    epoch_ns: Arc<AtomicU64>,
    heartbeat: LossyOut<Heartbeat>,
    last_beat: Instant,
    seq: u64,
    ticks_done: u64,
    deadline_misses: u64,
    last_missed: Option<u64>,
    watchdog: Option<heartbeat::Watchdog>,
    /// Real time: what the current step read, published with `tick_done`.
    trace: Option<Out<msgs::Trace>>,
    step_inputs: msgs::Trace,
}

impl Process {
    /// The clock of the run (lockstep).
    pub fn clock(&self) -> LockstepClock {
        LockstepClock {
            rate_hz: self.args.rate_hz,
            ticks: self.args.ticks,
        }
    }

    /// Every tick of the run.
    pub fn ticks(&self) -> impl Iterator<Item = Tick> {
        self.clock().iter()
    }
}
