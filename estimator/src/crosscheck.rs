//! The accelerometers checked against the PSDs (issue 12): analytic
//! redundancy for the one accelerometer fault the channel checks cannot see,
//! a bias step (a 1 mg step is a third of one sample's noise).
//!
//! v2's filter runs the relative motion on u = a_p − a_b and corrects it with
//! the PSD pose; the correction's low frequencies (the fusion low-pass l_k,
//! `kf.rs`) are the acceleration the two accelerometer sets report that the
//! PSDs do not see, beyond the bias difference δ̂ the filter has learnt. On
//! a healthy loop that is noise and model error; a bias step b in channel j
//! of either set makes it G⁻¹·e_j·b, so in channel space, G·l, it stands in
//! channel j alone. The check fires when one channel's residual stays above
//! its limit for `accel_crosscheck_s` while every other stays under half of
//! it. The limit is `accel_crosscheck_mps2` plus [`LIMIT_PER_ACCEL`] of the
//! accelerometers' envelope (the largest channel magnitude, decaying over
//! [`ENVELOPE_S`]): the model's errors grow with the vibration (the sweep's
//! 40 g at 100 Hz leaves 2.7 mg in one channel, measured).
//!
//! Which set the step is in cannot be told: in orbit only the difference of
//! the two sets is observable (docs/estimator.md), and both sets share the
//! layout. So the pair — channel j of the base and of the platform — is
//! left out, and with it the accelerometers' 6 channels for 6 DOF: the
//! estimate becomes the PSDs' alone, and the supervisor centres on them.
//!
//! What it must never do: allocate, read the clock, or fire on a residual
//! spread over several channels (motion the model does not hold, not a
//! channel).

use nalgebra::SVector;

use model::Mat6;

/// Share of the accelerometers' envelope added to the limit (20 ppm).
pub const LIMIT_PER_ACCEL: f64 = 2e-5;
/// Decay time of the envelope (s).
pub const ENVELOPE_S: f64 = 1.0;

/// The check's state.
#[derive(Debug, Clone)]
pub(crate) struct AccelCrossCheck {
    /// Residual that counts (m/s², channel space); 0 = off.
    limit_mps2: f64,
    /// Ticks a residual must last.
    persist_ticks: u32,
    /// Envelope of the accelerometer readings (m/s²) and its decay per tick.
    envelope_mps2: f64,
    decay: f64,
    /// The channel above the limit and for how many ticks in a row.
    channel: usize,
    run: u32,
    /// Largest single-channel residual seen, over its limit: how close a
    /// healthy run comes to a false alarm (docs/faults.md).
    peak_ratio: f64,
}

impl AccelCrossCheck {
    /// `dt_s`: the tick.
    pub(crate) fn new(limit_mps2: f64, persist_ticks: u32, dt_s: f64) -> AccelCrossCheck {
        AccelCrossCheck {
            limit_mps2,
            persist_ticks: persist_ticks.max(1),
            envelope_mps2: 0.0,
            decay: (-dt_s / ENVELOPE_S).exp(),
            channel: 0,
            run: 0,
            peak_ratio: 0.0,
        }
    }

    pub(crate) fn peak_ratio(&self) -> f64 {
        self.peak_ratio
    }

    /// One tick: `g` the accelerometer channel matrix (channels = G·[a; α]),
    /// `residual` per DOF (m/s², rad/s²), `level_mps2` the largest
    /// accelerometer reading of the tick. The channel pair to leave out, once.
    pub(crate) fn update(
        &mut self,
        g: &Mat6,
        residual: &[f64; 6],
        level_mps2: f64,
    ) -> Option<usize> {
        if level_mps2.is_finite() {
            self.envelope_mps2 = level_mps2.abs().max(self.envelope_mps2 * self.decay);
        }
        let limit = self.limit_mps2 + LIMIT_PER_ACCEL * self.envelope_mps2;
        let ch = g * SVector::<f64, 6>::from_row_slice(residual);
        let (mut first, mut second, mut j) = (0.0f64, 0.0f64, 0usize);
        for (i, v) in ch.iter().enumerate() {
            let a = v.abs();
            if a > first {
                second = first;
                first = a;
                j = i;
            } else if a > second {
                second = a;
            }
        }
        if !first.is_finite() {
            self.run = 0;
            return None;
        }
        let single = second < 0.5 * first;
        if single && self.limit_mps2 > 0.0 {
            self.peak_ratio = self.peak_ratio.max(first / limit);
        }
        if self.limit_mps2 <= 0.0 || !single || first <= limit {
            self.run = 0;
            return None;
        }
        if self.run > 0 && j == self.channel {
            self.run += 1;
        } else {
            self.channel = j;
            self.run = 1;
        }
        if self.run == self.persist_ticks {
            return Some(j);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> Mat6 {
        model::sensors::SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22).accel_matrix
    }

    /// The residual per DOF of a step `b` in channel `j`.
    fn step_in(j: usize, b: f64) -> [f64; 6] {
        let g = geometry();
        let mut e = SVector::<f64, 6>::zeros();
        e[j] = b;
        let r = g.try_inverse().unwrap() * e;
        std::array::from_fn(|i| r[i])
    }

    #[test]
    fn a_step_in_one_channel_is_found_after_its_persistence() {
        let g = geometry();
        for j in 0..6 {
            let mut c = AccelCrossCheck::new(3e-3, 10, 2e-4);
            for n in 1..=20 {
                let found = c.update(&g, &step_in(j, -0.01), 1.0);
                assert_eq!(found, (n == 10).then_some(j), "channel {j}, tick {n}");
            }
            // 1 mg + 20 ppm of 1 m/s² over a 3 mg limit.
            let limit = 3e-3 + LIMIT_PER_ACCEL;
            assert!(
                (c.peak_ratio() - 0.01 / limit).abs() < 1e-9,
                "{}",
                c.peak_ratio()
            );
        }
    }

    #[test]
    fn the_limit_grows_with_the_vibration() {
        let g = geometry();
        let mut c = AccelCrossCheck::new(3e-3, 10, 2e-4);
        // 400 m/s² (the sweep's end): the limit is 3 mg + 8 mg.
        for _ in 0..100 {
            assert_eq!(c.update(&g, &step_in(0, 0.01), 400.0), None);
        }
        // The vibration gone, the envelope decays over a second.
        let mut found = None;
        for k in 0..20_000 {
            if let Some(j) = c.update(&g, &step_in(0, 0.01), 0.0) {
                found = Some((j, k));
                break;
            }
        }
        let (j, k) = found.expect("found once the envelope fell");
        assert_eq!(j, 0);
        // 3e-3 + 2e-5·400·e^(−t) < 0.01 from t ≈ 0.13 s, plus 10 ticks.
        assert!((600..800).contains(&k), "{k}");
    }

    #[test]
    fn a_residual_spread_over_channels_is_not_a_channel() {
        let g = geometry();
        let mut c = AccelCrossCheck::new(3e-3, 10, 2e-4);
        // 1 mg on x: several channels see it.
        for _ in 0..100 {
            assert_eq!(c.update(&g, &[0.01, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0), None);
        }
    }

    #[test]
    fn small_or_brief_residuals_pass() {
        let g = geometry();
        let mut c = AccelCrossCheck::new(3e-3, 10, 2e-4);
        for k in 0..100 {
            assert_eq!(
                c.update(&g, &step_in(2, 2e-3), 1.0),
                None,
                "under the limit"
            );
            let brief = if k % 9 == 0 {
                [0.0; 6]
            } else {
                step_in(4, 0.01)
            };
            assert_eq!(c.update(&g, &brief, 1.0), None, "never 10 in a row");
        }
        let mut off = AccelCrossCheck::new(0.0, 10, 2e-4);
        for _ in 0..100 {
            assert_eq!(off.update(&g, &step_in(1, 1.0), 1.0), None, "off");
        }
        assert_eq!(c.update(&g, &[f64::NAN; 6], 1.0), None);
    }
}
