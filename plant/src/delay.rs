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
    /// The tick of each command (`Coils::tick`), acknowledged in the
    /// sensors once it acts (`Sensors::coils_tick`).
    pending_tick: [u64; MAX_COMPUTE_LATENCY_TICKS as usize],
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
            pending_tick: [msgs::NO_COMMAND; MAX_COMPUTE_LATENCY_TICKS as usize],
            latency: latency_ticks as usize,
            next: 0,
        }
    }

    /// Take in the command computed this tick, its inhibit lines and its
    /// tick; give the ones that act now.
    #[inline]
    pub(crate) fn pass(&mut self, cmd_a: [f64; N_COILS], inhibit: u64, tick: u64) -> Acting {
        if self.latency == 0 {
            return Acting {
                current_a: cmd_a,
                inhibit,
                tick,
            };
        }
        let acting = Acting {
            current_a: std::mem::replace(&mut self.pending[self.next], cmd_a),
            inhibit: std::mem::replace(&mut self.pending_inhibit[self.next], inhibit),
            tick: std::mem::replace(&mut self.pending_tick[self.next], tick),
        };
        self.next = (self.next + 1) % self.latency;
        acting
    }
}

/// The command the amplifiers are driven by over a tick.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Acting {
    /// Commanded currents (A).
    pub(crate) current_a: [f64; N_COILS],
    /// Inhibit lines (`Coils::failed_coils`).
    pub(crate) inhibit: u64,
    /// The command's tick, or `msgs::NO_COMMAND` for the start-up bias.
    pub(crate) tick: u64,
}
