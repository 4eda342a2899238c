//! The coils as sensors (issue 12): each coil's measured current against the
//! current its commands should make, so an open coil, a stuck or railed
//! amplifier, or one at half gain is found from what flows, not only from
//! configuration.
//!
//! The amplifier is a first-order lag of time constant τ toward its
//! command (`actuators.amplifier_time_constant_s`), and a command written at
//! tick k acts from tick k + 1 + latency: the current measured at tick k is
//! the lag's answer to the commands up to k − 1 − latency. The monitor runs
//! that lag on the commands it wrote and compares. A healthy coil differs
//! from it by the measurement's quantisation and by the plant's own spread
//! of τ; a faulty one by the part of its current it no longer carries. The
//! plant's τ is not the model's (the dispersions draw it from 0.1 to 1 ms
//! about the 0.5 ms nominal), and in real time a command may reach the
//! coils a few ticks late (the plant steps on the newest it has). So the lag
//! is run for each τ of [`TAU_FACTORS`] × nominal and every latency from
//! the configured one to [`MAX_LATENCY_TICKS`], and a coil *mismatches*
//! when its measurement is far from all of them:
//! `min |measured − expected| > tolerance_a + RELATIVE_TOLERANCE·|expected|`.
//! It is *found faulty* after `ticks` ticks of mismatch in a row. None of
//! the faults looks like another τ or latency for long: an open coil
//! carries 0, a stuck or railed one a constant, a half-gain one half of
//! every candidate.
//!
//! A fault that changes no current (a coil stuck at the value it would carry
//! anyway, an open coil commanded zero) cannot be seen this way, and costs
//! nothing until the current it should carry moves.
//!
//! Found is latched: the allocator flies on the other seven for the rest of
//! the run (`lib.rs`), a fault that clears is not trusted again.
//!
//! What it must never do: allocate, read a clock, or panic on a non-finite
//! reading (a non-finite measured current counts as a mismatch).

use model::N_COILS;

/// The part of the expected current a healthy coil may differ by: the
/// plant's τ may be off the model's by this fraction and more, and at
/// table2's frequencies that moves the current by about that share.
pub const RELATIVE_TOLERANCE: f64 = 0.25;
/// Commands remembered: the latency the monitor can allow for.
pub const MAX_LATENCY_TICKS: usize = 8;
/// The amplifier lags the monitor allows for, as multiples of the model's.
pub const TAU_FACTORS: [f64; 4] = [0.2, 0.45, 1.0, 2.0];
const N_TAU: usize = TAU_FACTORS.len();

/// Checks every coil's measured current against the lag of its commands.
#[derive(Debug, Clone)]
pub struct CoilMonitor {
    /// Lag factor per tick, e^(−dt/τ), per τ of [`TAU_FACTORS`].
    decay: [f64; N_TAU],
    /// Commands not yet acting, newest last (A).
    pending: [[f64; N_COILS]; MAX_LATENCY_TICKS + 1],
    latency: usize,
    /// The lag's current per τ, latency (from 0) and coil, where the
    /// measurement should be (A).
    expected_a: [[[f64; N_COILS]; MAX_LATENCY_TICKS + 1]; N_TAU],
    tolerance_a: f64,
    ticks: u32,
    over: [u32; N_COILS],
    /// Bit a: coil a + 1 found faulty.
    found: u32,
    /// Ticks the monitor has been fed since it started.
    fed: u64,
    /// The largest |residual| / limit seen on a coil never found faulty.
    peak_ratio: f64,
}

impl CoilMonitor {
    /// `dt_s` the tick, `tau_s` the amplifier lag, `latency_ticks` the ticks
    /// between a command's tick and the first it acts in, beyond the next
    /// one; `tolerance_a` the current a healthy coil may differ by (A),
    /// `ticks` the ticks in a row of mismatch that find it faulty.
    pub fn new(dt_s: f64, tau_s: f64, latency_ticks: u32, tolerance_a: f64, ticks: u32) -> Self {
        let decay = TAU_FACTORS.map(|f| {
            if tau_s > 0.0 && dt_s > 0.0 {
                (-dt_s / (f * tau_s)).exp()
            } else {
                0.0
            }
        });
        CoilMonitor {
            decay,
            pending: [[0.0; N_COILS]; MAX_LATENCY_TICKS + 1],
            latency: (latency_ticks as usize).min(MAX_LATENCY_TICKS),
            expected_a: [[[0.0; N_COILS]; MAX_LATENCY_TICKS + 1]; N_TAU],
            tolerance_a,
            ticks: ticks.max(1),
            over: [0; N_COILS],
            found: 0,
            fed: 0,
            peak_ratio: 0.0,
        }
    }

    /// Coils found faulty, bit a for coil a + 1.
    pub fn found(&self) -> u32 {
        self.found
    }

    /// The largest residual over its limit any coil not found faulty has
    /// shown: how close a healthy run came to a false alarm.
    pub fn peak_ratio(&self) -> f64 {
        self.peak_ratio
    }

    /// The currents the coils carry at the start (A): the plant's start-up
    /// bias, what the lag starts from and what waits in the latency.
    pub fn start_from(&mut self, currents_a: &[f64; N_COILS]) {
        self.expected_a = [[*currents_a; MAX_LATENCY_TICKS + 1]; N_TAU];
        self.pending = [*currents_a; MAX_LATENCY_TICKS + 1];
    }

    /// A tick with no fresh measurement (real time, after a stall): the lag
    /// moves on under `acting_a`, the command the coils kept (A), and
    /// nothing is compared.
    pub fn advance(&mut self, acting_a: &[f64; N_COILS]) {
        self.push(acting_a);
    }

    /// The lag over one tick, under the command that acted in it.
    fn push(&mut self, commanded_a: &[f64; N_COILS]) {
        self.pending.copy_within(1.., 0);
        self.pending[MAX_LATENCY_TICKS] = *commanded_a;
        for (by_latency, decay) in self.expected_a.iter_mut().zip(self.decay) {
            for (d, expected) in by_latency.iter_mut().enumerate() {
                let acting = &self.pending[MAX_LATENCY_TICKS - d];
                for a in 0..N_COILS {
                    let ic = acting[a];
                    expected[a] = ic + (expected[a] - ic) * decay;
                }
            }
        }
        self.fed += 1;
    }

    /// One tick: `measured_a` the currents the sensors read this tick,
    /// `commanded_a` what the allocator wrote last tick. Returns the coils
    /// found faulty so far.
    pub fn update(&mut self, measured_a: &[f64; N_COILS], commanded_a: &[f64; N_COILS]) -> u32 {
        // The command that acted over the last tick entered `latency` ticks ago.
        self.push(commanded_a);
        // The first tick's measurement follows the start-up currents, which
        // the monitor was told; nothing to compare before the first command.
        if self.fed <= 1 + self.latency as u64 {
            return self.found;
        }
        for a in 0..N_COILS {
            if self.found & (1 << a) != 0 {
                continue;
            }
            // The τ and latency that explain the measurement best.
            let mut ratio = f64::INFINITY;
            for by_latency in &self.expected_a {
                for expected in &by_latency[self.latency..] {
                    let limit = self.tolerance_a + RELATIVE_TOLERANCE * expected[a].abs();
                    let r = (measured_a[a] - expected[a]).abs() / limit;
                    if r < ratio {
                        ratio = r;
                    }
                }
            }
            // NaN compares false: a non-finite reading leaves ratio infinite.
            let mismatch = ratio > 1.0;
            if ratio.is_finite() {
                self.peak_ratio = self.peak_ratio.max(ratio);
            }
            if mismatch {
                self.over[a] += 1;
                if self.over[a] >= self.ticks {
                    self.found |= 1 << a;
                }
            } else {
                self.over[a] = 0;
            }
        }
        self.found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 2e-4;
    const TAU: f64 = 5e-4;

    /// The lag plant of `plant` (`drive = "lag"`), exact over a tick.
    fn lag(i: f64, ic: f64) -> f64 {
        ic + (i - ic) * (-DT / TAU).exp()
    }

    /// A healthy run with one tick of latency and a swinging command is
    /// never found; each fault is, on its coil alone, within a few ticks.
    #[test]
    fn each_coil_fault_is_found_on_its_coil_and_health_never() {
        for fault in ["none", "open", "stuck", "half", "rail"] {
            let mut m = CoilMonitor::new(DT, TAU, 1, 1e-3, 5);
            let mut current = [0.0; N_COILS];
            let mut queue = [[0.0; N_COILS]; 2];
            let mut found_at = None;
            for k in 0..5000u64 {
                let t = k as f64 * DT;
                let cmd: [f64; N_COILS] = std::array::from_fn(|a| {
                    0.3 * (2.0 * std::f64::consts::PI * (5.0 + a as f64) * t).sin()
                });
                // The plant: command k acts over [k + 1, k + 2).
                let acting = queue[0];
                for a in 0..N_COILS {
                    current[a] = lag(current[a], acting[a]);
                }
                if k >= 2500 {
                    current[3] = match fault {
                        "open" => 0.0,
                        "stuck" => 0.1,
                        "half" => 0.5 * current[3],
                        "rail" => 2.0,
                        _ => current[3],
                    };
                }
                let found = m.update(&current, &queue[1]);
                if found != 0 && found_at.is_none() {
                    found_at = Some((k, found));
                }
                queue = [queue[1], cmd];
            }
            match fault {
                "none" => {
                    assert_eq!(found_at, None);
                    assert!(m.peak_ratio() < 0.1, "{}", m.peak_ratio());
                }
                _ => {
                    let (k, found) = found_at.unwrap_or_else(|| panic!("{fault} not found"));
                    assert_eq!(found, 1 << 3, "{fault}");
                    assert!((2500..2600).contains(&k), "{fault} at {k}");
                }
            }
        }
    }

    /// A coil held at its command is never found; a non-finite reading is
    /// a mismatch, not a panic.
    #[test]
    fn a_nan_reading_is_a_mismatch_and_a_steady_coil_is_not() {
        let mut m = CoilMonitor::new(DT, TAU, 0, 1e-3, 3);
        let cmd = [0.2; N_COILS];
        let mut i = [0.0; N_COILS];
        for _ in 0..100 {
            for c in &mut i {
                *c = lag(*c, 0.2);
            }
            m.update(&i, &cmd);
        }
        assert_eq!(m.found(), 0);
        let mut bad = i;
        bad[5] = f64::NAN;
        for _ in 0..3 {
            m.update(&bad, &cmd);
        }
        assert_eq!(m.found(), 1 << 5);
    }
}
