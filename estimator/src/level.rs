//! Ground mode: the levelling of the solved accelerations.
//!
//! On the ground every accelerometer channel carries 1 g, and whatever makes
//! the estimator put gravity back along a slightly wrong direction leaves a
//! constant acceleration in its solves: the PSDs' zero error (2 µm over a
//! 0.22 m lever, ≈ 10 µrad, is 10 µg of false horizontal acceleration), a
//! base that is not level, the channels' axis errors (0.5° is 8.7 mg) and
//! scale factors (100 ppm of 1 g is 100 µg). The absolute loop integrates
//! the acceleration twice through its band-pass, which has no DC response
//! but a transient of ≈ b/ω² for a bias b that appears at once: 10 µg at the
//! 0.02 Hz crossover is 6 mm, beyond the gap (docs/ground.md). A platform
//! in a gap over a base on the ground cannot sustain an acceleration, so
//! the mean is error, and is removed — from the platform's and the base's
//! solves, before the filter (`v2.rs` says why there).
//!
//! What it must never do: hide the platform's own motion (hence the
//! relative acceleration taken out of the mean), or run on in orbit.
//!
//! The mean is taken over a levelling window at the start, `level_s`, while
//! the base is quiet and the platform levitated: the plain running mean
//! (gain 1/k, so a constant bias is gone from the first tick and the
//! estimate's error falls as the noise's 1/√t) of the acceleration less the
//! relative acceleration the filter sees, which on a quiet base is the
//! platform's whole motion (a sag at levitation, a slide down a tilt: the
//! loop goes on seeing those). Then it is frozen. Not tracked on: under a
//! base that shakes and turns, the accelerations in the turning frames
//! rectify into a few µg of DC that is not sensor error (measured: 30 µm/s²
//! in x under Table 2's vibration, noise off), and the bias drift that
//! tracking would follow (0.05 µg/√s) is what the filter's δ and the loop's
//! band-pass already carry in orbit.

/// The mean removed from an acceleration, per DOF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Levelling {
    /// The mean so far (m/s², rad/s²).
    mean: [f64; 6],
    /// Ticks averaged so far.
    count: u64,
    /// The first tick has been seen (its mean is provisional).
    primed: bool,
    /// Ticks of the levelling window; 0 = off.
    window: u64,
}

impl Levelling {
    /// Over the first `level_s` (0 = off) at a tick of `dt_s`.
    pub(crate) fn new(level_s: f64, dt_s: f64) -> Levelling {
        Levelling {
            mean: [0.0; 6],
            count: 0,
            primed: false,
            window: if level_s > 0.0 {
                (level_s / dt_s).round().max(1.0) as u64
            } else {
                0
            },
        }
    }

    /// Whether it removes anything.
    pub(crate) fn on(&self) -> bool {
        self.window > 0
    }

    /// Whether it still takes ticks into its mean (on, window not over).
    pub(crate) fn averaging(&self) -> bool {
        self.on() && self.count < self.window
    }

    /// Takes this tick's acceleration `acc` and relative acceleration
    /// `rel_acc` (the platform's with respect to the base, as the relative
    /// filter estimates it; zero for the base itself) into the mean of their
    /// difference while the window lasts, and returns `acc` with the mean
    /// removed; unchanged when off.
    pub(crate) fn step(&mut self, acc: [f64; 6], rel_acc: [f64; 6]) -> [f64; 6] {
        if !self.on() {
            return acc;
        }
        if !self.primed {
            // The first tick: no relative acceleration yet (the filter has
            // no velocity), so a provisional mean, replaced by the second
            // tick's, which starts the average.
            self.primed = true;
            self.mean = std::array::from_fn(|i| acc[i] - rel_acc[i]);
        } else if self.count < self.window {
            self.count += 1;
            let gain = 1.0 / self.count as f64;
            for i in 0..6 {
                self.mean[i] += gain * (acc[i] - rel_acc[i] - self.mean[i]);
            }
        }
        std::array::from_fn(|i| acc[i] - self.mean[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_passes_the_acceleration_through() {
        let mut l = Levelling::new(0.0, 2e-4);
        assert!(!l.on());
        let a = [1.0, -2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(l.step(a, [9.0; 6]), a);
    }

    #[test]
    fn the_window_is_a_plain_running_mean_then_frozen() {
        // Window 0.4 s at dt = 0.1 s: 4 ticks after the first, whose 7 is a
        // provisional mean (output 0). Samples 1, 2, 3, 4: means 1, 1.5, 2,
        // 2.5; outputs 0, 0.5, 1, 1.5. Then 10 is 10 − 2.5.
        let mut l = Levelling::new(0.4, 0.1);
        let mut out = Vec::new();
        for v in [7.0, 1.0, 2.0, 3.0, 4.0, 10.0, -1.0] {
            out.push(l.step([v; 6], [0.0; 6])[0]);
        }
        assert_eq!(out, vec![0.0, 0.0, 0.5, 1.0, 1.5, 7.5, -3.5]);
    }

    #[test]
    fn a_constant_bias_is_gone_from_the_first_tick() {
        let mut l = Levelling::new(8.0, 2e-4);
        let b = [1e-4, -2e-4, 9.8e-4, 5e-3, -5e-3, 1e-3];
        for _ in 0..100_000 {
            let out = l.step(b, [0.0; 6]);
            for (o, b) in out.iter().zip(b) {
                assert!(o.abs() <= 1e-15 * b.abs().max(1.0), "{o}");
            }
        }
    }

    #[test]
    fn the_relative_motion_stays_in_the_output() {
        // A bias of 1e-3 under a real motion the relative filter sees: the
        // platform sags and comes back (a = A sin(2πt/T) over one period T
        // inside the window). The mean of acc − rel_acc is the bias alone,
        // so the output is the motion to rounding.
        let dt = 1e-3;
        let mut l = Levelling::new(2.0, dt);
        for k in 0..3000 {
            let t = k as f64 * dt;
            let motion = 0.3 * (2.0 * std::f64::consts::PI * t / 0.5).sin();
            let out = l.step([1e-3 + motion; 6], [motion; 6]);
            assert!((out[0] - motion).abs() < 1e-15, "{} vs {motion}", out[0]);
        }
    }
}
