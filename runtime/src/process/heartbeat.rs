//! Heartbeats: every process publishes one every [`HEARTBEAT_PERIOD`] from
//! its housekeeping, and the supervisor process runs the watchdog that
//! reports any process silent for longer than [`HEARTBEAT_TIMEOUT`].

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use msgs::{port, Health, Heartbeat, PROCESSES};

use super::Process;
use crate::ipc::{IpcError, LossyIn, LossyOut};

/// Time between two heartbeats of a process.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
/// A process silent for longer than this is reported by the watchdog: ten
/// missed heartbeats, so a loaded 2-core machine does not raise false alarms.
pub const HEARTBEAT_TIMEOUT: Duration = Duration::from_secs(1);

/// A watchdog over every process's heartbeats (the supervisor process runs it).
pub(super) struct Watchdog {
    heartbeats: LossyIn<Heartbeat>,
    health: LossyOut<Health>,
    /// When each process was last heard of, and whether it said it finished.
    last_seen: [Instant; PROCESSES.len()],
    finished: [bool; PROCESSES.len()],
    /// Each process's deadline misses, from its latest heartbeat.
    misses: [u64; PROCESSES.len()],
    reported_mask: u32,
    seq: u64,
}

impl Watchdog {
    fn check(&mut self, me: &str) -> Result<(), IpcError> {
        let now = Instant::now();
        let (last_seen, finished, misses) =
            (&mut self.last_seen, &mut self.finished, &mut self.misses);
        self.heartbeats.drain(|hb| {
            if let Some(i) = last_seen.get_mut(hb.process as usize) {
                *i = now;
                finished[hb.process as usize] |= hb.finished != 0;
                misses[hb.process as usize] = hb.deadline_misses;
            }
        })?;
        let mut mask = 0u32;
        let mut longest = Duration::ZERO;
        for (i, seen) in self.last_seen.iter().enumerate() {
            let silence = now.duration_since(*seen);
            if !self.finished[i] && PROCESSES[i] != me && silence > HEARTBEAT_TIMEOUT {
                mask |= 1 << i;
                longest = longest.max(silence);
            }
        }
        if mask & !self.reported_mask != 0 {
            for (i, name) in PROCESSES.iter().enumerate() {
                if mask & !self.reported_mask & (1 << i) != 0 {
                    eprintln!(
                        "{me}: no heartbeat from {name} for {:.1} s",
                        longest.as_secs_f64()
                    );
                }
            }
        }
        self.reported_mask = mask;
        self.seq += 1;
        self.health.send(Health {
            silent_mask: mask,
            longest_silence_ms: longest.as_millis().min(u32::MAX as u128) as u32,
            seq: self.seq,
            deadline_misses: self.misses.iter().sum(),
        })
    }
}

impl Process {
    /// Watch every process's heartbeats and publish `health` (the supervisor).
    pub fn watch_heartbeats(&mut self) -> Result<(), IpcError> {
        let now = Instant::now();
        self.watchdog = Some(Watchdog {
            heartbeats: self.ipc.lossy_subscriber(port::HEARTBEAT)?,
            health: self.ipc.lossy_publisher(port::HEALTH)?,
            last_seen: [now; PROCESSES.len()],
            finished: [false; PROCESSES.len()],
            misses: [0; PROCESSES.len()],
            reported_mask: 0,
            seq: 0,
        });
        Ok(())
    }

    /// The stop check, the heartbeat when one is due, the watchdog.
    pub fn housekeeping(&mut self) -> Result<(), IpcError> {
        if crate::ipc::signalled() || self.ipc.stop_flag().load(Ordering::Relaxed) {
            self.ipc.stop_flag().store(true, Ordering::SeqCst);
            return Err(IpcError::Stopped);
        }
        if self.last_beat.elapsed() >= HEARTBEAT_PERIOD {
            self.beat(false)?;
            if let Some(w) = &mut self.watchdog {
                w.check(self.name)?;
            }
        }
        Ok(())
    }

    fn beat(&mut self, finished: bool) -> Result<(), IpcError> {
        self.last_beat = Instant::now();
        self.seq += 1;
        self.heartbeat.send(Heartbeat {
            process: self.index,
            finished: finished as u32,
            seq: self.seq,
            ticks_done: self.ticks_done,
            deadline_misses: self.deadline_misses,
            overflows: self.ipc.overflows(),
        })
    }

    /// The last heartbeat, with the final counts, once the loop is over.
    pub fn finish(&mut self) -> Result<(), IpcError> {
        self.beat(true)
    }
}
