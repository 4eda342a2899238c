//! The channel checks beyond range (issue 12): a channel that repeats itself
//! exactly (stuck, or its signal lost and read as 0), and a PSD channel that
//! jumps alone. A channel found faulty is excluded for the rest of the run:
//! re-admitting it would need a test it cannot pass alone (a stuck PSD that
//! moves again may still be biased), and the estimator flies on the channels
//! left (`node.rs`).
//!
//! Both checks rest on the sensor noise, so they run only when the sensors
//! are noisy (`EstimatorSpec::sensors_noisy`): a noiseless channel on a still
//! platform repeats itself too.
//!
//! * **Stuck.** A noisy, quantised channel repeats its last reading with
//!   probability p ≈ 2·LSB/(σ√(2π)) (the 2 for the anti-alias filter's
//!   correlation of neighbouring samples); n readings alike in a row happen
//!   with pⁿ⁻¹. The check fires on the n-th, the n that makes pⁿ⁻¹ < 1e-12
//!   (at least [`MIN_STUCK_TICKS`]): 5 ticks for the accelerometers
//!   (σ ≈ 350 µg, LSB 0.1 µg), 14 for the PSDs (σ 1.5 µm, LSB 0.2 µm), at
//!   5 kHz.
//! * **Jump.** The second difference y(k) − 2y(k−1) + y(k−2) of a PSD channel
//!   is its noise (σ√6) plus the motion's acceleration times dt². A rigid
//!   motion moves several channels at once (4 tangential channels see x, y,
//!   rz; 4 vertical ones z, rx, ry), so a single channel whose second
//!   difference passes [`JUMP_SIGMAS`]·σ√6 + [`JUMP_ACCEL_MPS2`]·dt² while
//!   every other stays under it has stepped by itself: a bias step, or the
//!   start of a dropout. With two or more over it, it is motion (an impact),
//!   and nothing is excluded. The accelerometers have no such check: their
//!   per-sample noise (350 µg) hides a 1 mg step.
//!
//! Channels are numbered as in `Estimate::rejected_channels`: 0–5 base
//! accelerometers, 6–11 platform accelerometers, 12–19 PSDs.

use msgs::Sensors;

/// Channels checked: 6 + 6 accelerometer channels and 8 PSD channels.
pub(crate) const N_CHANNELS: usize = 20;
/// Bit of the first PSD channel in the channel masks.
const PSD_BIT: usize = 12;
/// Fewest readings alike in a row that count as stuck, whatever the noise
/// says.
pub const MIN_STUCK_TICKS: u32 = 5;
/// Most readings alike the check waits for (a coarsely quantised channel).
pub const MAX_STUCK_TICKS: u32 = 1000;
/// Probability of a false "stuck" per channel and check the threshold allows.
const STUCK_FALSE_ALARM: f64 = 1e-12;
/// Size of a PSD jump in σ of the second difference's noise.
pub const JUMP_SIGMAS: f64 = 10.0;
/// The largest relative acceleration a jump allows for (m/s²): ten times
/// table2's base vibration.
pub const JUMP_ACCEL_MPS2: f64 = 10.0;

/// The channels' values in mask order.
pub(crate) fn channels(s: &Sensors) -> [f64; N_CHANNELS] {
    let mut c = [0.0; N_CHANNELS];
    c[..6].copy_from_slice(&s.base_accel_mps2);
    c[6..12].copy_from_slice(&s.platform_accel_mps2);
    c[PSD_BIT..].copy_from_slice(&s.psd_m);
    c
}

/// Readings alike in a row at which a channel of noise `sigma` and
/// quantisation step `lsb` (same unit) counts as stuck; 0 (off) without
/// noise.
pub fn stuck_ticks(sigma: f64, lsb: f64) -> u32 {
    if !(sigma.is_finite() && sigma > 0.0 && lsb.is_finite() && lsb >= 0.0) {
        return 0;
    }
    let p = (2.0 * lsb / (sigma * (2.0 * std::f64::consts::PI).sqrt())).min(0.9);
    if p <= 0.0 {
        return MIN_STUCK_TICKS;
    }
    let n = (STUCK_FALSE_ALARM.ln() / p.ln()).ceil() + 1.0;
    (n as u32).clamp(MIN_STUCK_TICKS, MAX_STUCK_TICKS)
}

/// What the checks are set to: per channel the readings alike that count as stuck
/// (0 = no check), and the PSD jump threshold (m; 0 = no check).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorLimits {
    pub stuck_ticks: [u32; N_CHANNELS],
    pub psd_jump_m: f64,
}

impl MonitorLimits {
    /// No check at all (noiseless sensors).
    pub const OFF: MonitorLimits = MonitorLimits {
        stuck_ticks: [0; N_CHANNELS],
        psd_jump_m: 0.0,
    };

    /// From the sensors' per-sample noise and quantisation: accelerometers
    /// (m/s²), PSDs (m), at `dt_s` per sample.
    pub fn from_noise(
        accel_sigma: f64,
        accel_lsb: f64,
        psd_sigma: f64,
        psd_lsb: f64,
        dt_s: f64,
    ) -> MonitorLimits {
        let accel = stuck_ticks(accel_sigma, accel_lsb);
        let psd = stuck_ticks(psd_sigma, psd_lsb);
        let mut stuck_ticks = [accel; N_CHANNELS];
        stuck_ticks[PSD_BIT..].fill(psd);
        let psd_jump_m = if psd_sigma > 0.0 && psd_sigma.is_finite() {
            JUMP_SIGMAS * psd_sigma * 6f64.sqrt() + JUMP_ACCEL_MPS2 * dt_s * dt_s
        } else {
            0.0
        };
        MonitorLimits {
            stuck_ticks,
            psd_jump_m,
        }
    }
}

/// The checks' state: pure, no allocation (the estimator's `step` runs it).
#[derive(Debug, Clone)]
pub(crate) struct ChannelMonitor {
    limits: MonitorLimits,
    /// Each channel's last reading (bits compared: a repeat is exact).
    last: [f64; N_CHANNELS],
    /// Readings in a row equal to the one before.
    repeats: [u32; N_CHANNELS],
    /// The PSD channels' readings one and two ticks back.
    psd_1: [f64; 8],
    psd_2: [f64; 8],
    /// Good PSD readings in a row (the second difference needs 3).
    psd_run: [u32; 8],
    /// Channels found faulty: excluded for the rest of the run.
    excluded: u32,
}

impl ChannelMonitor {
    pub(crate) fn new(limits: MonitorLimits) -> ChannelMonitor {
        ChannelMonitor {
            limits,
            last: [f64::NAN; N_CHANNELS],
            repeats: [0; N_CHANNELS],
            psd_1: [0.0; 8],
            psd_2: [0.0; 8],
            psd_run: [0; 8],
            excluded: 0,
        }
    }

    /// The channels found faulty so far (mask order).
    pub(crate) fn excluded(&self) -> u32 {
        self.excluded
    }

    /// Leave out `mask` from now on (a cross-check's find).
    pub(crate) fn exclude(&mut self, mask: u32) {
        self.excluded |= mask;
    }

    /// One tick's readings; `rejected`: the channels the range check refused
    /// this tick (they count neither as repeats nor in a second difference).
    /// Returns the channels excluded so far, this tick's finds included.
    pub(crate) fn update(&mut self, s: &Sensors, rejected: u32) -> u32 {
        let values = channels(s);
        for (ch, &v) in values.iter().enumerate() {
            let bit = 1u32 << ch;
            if rejected & bit != 0 {
                self.repeats[ch] = 0;
                self.last[ch] = f64::NAN;
                continue;
            }
            if v.to_bits() == self.last[ch].to_bits() {
                self.repeats[ch] = self.repeats[ch].saturating_add(1);
            } else {
                self.repeats[ch] = 0;
            }
            self.last[ch] = v;
            let n = self.limits.stuck_ticks[ch];
            if n > 0 && self.repeats[ch] + 1 >= n {
                self.excluded |= bit;
            }
        }
        if self.limits.psd_jump_m > 0.0 {
            let mut jumped = None;
            let mut jumps = 0;
            for i in 0..8 {
                let ch = PSD_BIT + i;
                let y = values[ch];
                if rejected & (1 << ch) != 0 {
                    self.psd_run[i] = 0;
                    continue;
                }
                if self.psd_run[i] >= 2 {
                    let d2 = y - 2.0 * self.psd_1[i] + self.psd_2[i];
                    if d2.abs() > self.limits.psd_jump_m && self.excluded & (1 << ch) == 0 {
                        jumps += 1;
                        jumped = Some(ch);
                    }
                }
                self.psd_2[i] = self.psd_1[i];
                self.psd_1[i] = y;
                self.psd_run[i] = self.psd_run[i].saturating_add(1);
            }
            if let (1, Some(ch)) = (jumps, jumped) {
                self.excluded |= 1 << ch;
            }
        }
        self.excluded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 2e-4;

    fn limits() -> MonitorLimits {
        // The paper's sensors at 5 kHz.
        let accel_sigma = 7e-6 * 9.80665 * 2500f64.sqrt();
        MonitorLimits::from_noise(accel_sigma, 0.1e-6 * 9.80665, 1.5e-6, 0.2e-6, DT)
    }

    /// Readings that change every tick (a deterministic stand-in for noise).
    fn noisy(k: u64) -> Sensors {
        let w = |c: usize| ((k as f64) * 0.37 + c as f64).sin();
        Sensors {
            tick: k,
            base_accel_mps2: std::array::from_fn(|c| 1e-3 * w(c)),
            platform_accel_mps2: std::array::from_fn(|c| 1e-3 * w(c + 6)),
            psd_m: std::array::from_fn(|c| 1e-6 * w(c + 12)),
            coil_current_a: [0.0; 8],
            coils_tick: msgs::NO_COMMAND,
        }
    }

    #[test]
    fn thresholds_follow_the_noise() {
        let l = limits();
        assert_eq!(l.stuck_ticks[0], 5, "accelerometers: σ ≫ LSB");
        assert_eq!(l.stuck_ticks[PSD_BIT], 14, "PSD: σ 1.5 µm, LSB 0.2 µm");
        assert!((l.psd_jump_m - (10.0 * 1.5e-6 * 6f64.sqrt() + 10.0 * DT * DT)).abs() < 1e-15);
        assert_eq!(stuck_ticks(0.0, 1e-6), 0, "no noise: no check");
        assert_eq!(stuck_ticks(1.0, 10.0), 264, "p capped at 0.9");
        assert_eq!(MonitorLimits::OFF.stuck_ticks, [0; N_CHANNELS]);
    }

    #[test]
    fn healthy_channels_are_never_excluded() {
        let mut m = ChannelMonitor::new(limits());
        for k in 0..10_000 {
            assert_eq!(m.update(&noisy(k), 0), 0, "tick {k}");
        }
    }

    #[test]
    fn a_stuck_channel_is_excluded_after_its_repeats() {
        let mut m = ChannelMonitor::new(limits());
        for k in 0..100 {
            m.update(&noisy(k), 0);
        }
        // Platform accelerometer channel 2 (bit 8) stuck, PSD channel 5
        // (bit 17) dropped out (reads 0).
        for n in 1..=20u32 {
            let mut s = noisy(100 + u64::from(n));
            s.platform_accel_mps2[2] = 0.25;
            s.psd_m[5] = 0.0;
            let out = m.update(&s, 0);
            // Found on the 5th (14th) reading alike: 4 (13) repeats.
            assert_eq!(out & (1 << 8) != 0, n >= 5, "accel after {n}");
            assert_eq!(out & (1 << 17) != 0, n >= 14, "psd after {n}");
            assert_eq!(out & !((1 << 8) | (1 << 17)), 0);
        }
        // Latched: moving again does not bring it back.
        assert_eq!(m.update(&noisy(500), 0), (1 << 8) | (1 << 17));
    }

    #[test]
    fn a_rejected_reading_breaks_a_run_of_repeats() {
        let mut m = ChannelMonitor::new(limits());
        for k in 0..50 {
            let mut s = noisy(k);
            s.base_accel_mps2[0] = 1.0;
            // Every fourth tick out of range: never 5 repeats in a row.
            let rejected = u32::from(k % 4 == 0);
            assert_eq!(m.update(&s, rejected), 0, "tick {k}");
        }
    }

    #[test]
    fn a_psd_channel_that_steps_alone_is_excluded_at_once() {
        let mut m = ChannelMonitor::new(limits());
        for k in 0..100 {
            m.update(&noisy(k), 0);
        }
        let mut s = noisy(100);
        s.psd_m[3] += 1e-4; // a 0.1 mm bias step
        assert_eq!(m.update(&s, 0), 1 << (PSD_BIT + 3));
    }

    #[test]
    fn a_step_in_several_psd_channels_is_motion() {
        let mut m = ChannelMonitor::new(limits());
        for k in 0..100 {
            m.update(&noisy(k), 0);
        }
        let mut s = noisy(100);
        s.psd_m[1] += 1e-4;
        s.psd_m[3] += 1e-4;
        assert_eq!(m.update(&s, 0), 0);
    }

    #[test]
    fn without_limits_nothing_is_checked() {
        let mut m = ChannelMonitor::new(MonitorLimits::OFF);
        let s = noisy(1);
        for _ in 0..2000 {
            assert_eq!(m.update(&s, 0), 0);
        }
    }
}
