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
    /// The inhibit lines written with each command (`Coils::failed_coils`).
    pending_inhibit: [u64; MAX_COMPUTE_LATENCY_TICKS as usize],
    latency: usize,
    next: usize,
}

impl CommandDelay {
    /// Before the first command, the amplifiers hold `initial_a` (the bias
    /// the run starts with).
    pub(crate) fn new(latency_ticks: u32, initial_a: [f64; N_COILS]) -> Self {
        CommandDelay {
            pending: [initial_a; MAX_COMPUTE_LATENCY_TICKS as usize],
            pending_inhibit: [0; MAX_COMPUTE_LATENCY_TICKS as usize],
            latency: latency_ticks as usize,
            next: 0,
        }
    }

    /// Take in the command computed this tick and its inhibit lines; give
    /// the ones that act now.
    #[inline]
    pub(crate) fn pass(&mut self, cmd_a: [f64; N_COILS], inhibit: u64) -> ([f64; N_COILS], u64) {
        if self.latency == 0 {
            return (cmd_a, inhibit);
        }
        let acting = std::mem::replace(&mut self.pending[self.next], cmd_a);
        let inhibited = std::mem::replace(&mut self.pending_inhibit[self.next], inhibit);
        self.next = (self.next + 1) % self.latency;
        (acting, inhibited)
    }
}
