//! The compute latency: a coil command reaches the amplifiers some ticks
//! after the sensors it was computed from.

use model::N_COILS;

/// Longest compute latency the plant models (ticks).
pub const MAX_COMPUTE_LATENCY_TICKS: u32 = 64;

/// The coil commands computed but not yet acting: a flight computer reads
/// the sensors of tick k, computes, and its command reaches the amplifiers
/// `latency` ticks later. A ring of the last `latency` commands.
#[derive(Debug, Clone)]
pub(crate) struct CommandDelay {
    pending: [[f64; N_COILS]; MAX_COMPUTE_LATENCY_TICKS as usize],
    latency: usize,
    next: usize,
}

impl CommandDelay {
    /// Before the first command, the amplifiers hold `initial_a` (the bias
    /// the run starts with).
    pub(crate) fn new(latency_ticks: u32, initial_a: [f64; N_COILS]) -> Self {
        CommandDelay {
            pending: [initial_a; MAX_COMPUTE_LATENCY_TICKS as usize],
            latency: latency_ticks as usize,
            next: 0,
        }
    }

    /// Take in the command computed this tick; give the one that acts now.
    #[inline]
    pub(crate) fn pass(&mut self, cmd_a: [f64; N_COILS]) -> [f64; N_COILS] {
        if self.latency == 0 {
            return cmd_a;
        }
        let acting = std::mem::replace(&mut self.pending[self.next], cmd_a);
        self.next = (self.next + 1) % self.latency;
        acting
    }
}
