//! # estimator — from raw channels to the motion the controllers need
//!
//! Reads the 20 sensor channels of one tick and produces, by least squares
//! through the sensor geometry (`model::sensors`):
//!
//! * the relative pose X (6) from the eight PSD channels — a linear solve refined
//!   by fixed-Jacobian Gauss–Newton iterations on the exact geometry;
//! * the 6-DOF accelerations of the platform and of the base from their six
//!   accelerometer channels each (gravity removed when it is on);
//! * the relative velocity Ẋ from a complementary observer: the PSD pose at low
//!   frequency, the integrated acceleration difference (platform − base) above
//!   its crossover, so no PSD noise is differentiated;
//! * the band-limited absolute velocity and displacement of the platform: its
//!   acceleration through third-order high-passed integrators, bias-free at DC.
//!
//! Filters are documented in `docs/estimator.md`. Every channel is checked: a
//! non-finite or saturated reading is rejected (its last good value held) and
//! flagged; the estimate is marked invalid when the remaining channels cannot
//! determine all six DOF.
//!
//! What it must never do: read the wall clock, do I/O, allocate in `step`, or let
//! a NaN from a sensor reach its outputs.

use glam::DVec3;
use model::kinematics::attitude_matrix;
use model::sensors::SensorGeometry;
use msgs::{Estimate, Sensors};
use nalgebra::{SMatrix, SVector};
use runtime::{Node, Tick};
use serde::{Deserialize, Serialize};

/// `[estimator]` of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EstimatorFile {
    /// Crossover of the relative-velocity observer (Hz): below it the velocity
    /// follows the PSD pose, above it the integrated accelerations.
    pub rel_velocity_crossover_hz: f64,
    /// Corner of the high-passed integrators of the absolute motion (Hz).
    pub abs_highpass_hz: f64,
    /// Gauss–Newton refinements of the PSD pose (0 = linear solve only).
    pub psd_iterations: u32,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("estimator.{key}: {reason}")]
pub struct EstimatorError {
    pub key: &'static str,
    pub reason: &'static str,
}

/// First-order Tustin sections, the building blocks of the absolute integrators.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Section {
    a: f64,
    b: f64,
    y: f64,
    u_prev: f64,
}

impl Section {
    /// Leaky integrator 1/(s + ω).
    fn leaky(w: f64, dt: f64) -> Self {
        let den = 1.0 + 0.5 * w * dt;
        Section {
            a: (1.0 - 0.5 * w * dt) / den,
            b: 0.5 * dt / den,
            ..Default::default()
        }
    }
    #[inline]
    fn leaky_step(&mut self, u: f64) -> f64 {
        self.y = self.a * self.y + self.b * (u + self.u_prev);
        self.u_prev = u;
        self.y
    }
    /// High-pass s/(s + ω).
    fn highpass(w: f64, dt: f64) -> Self {
        let den = 1.0 + 0.5 * w * dt;
        Section {
            a: (1.0 - 0.5 * w * dt) / den,
            b: 1.0 / den,
            ..Default::default()
        }
    }
    #[inline]
    fn highpass_step(&mut self, u: f64) -> f64 {
        self.y = self.a * self.y + self.b * (u - self.u_prev);
        self.u_prev = u;
        self.y
    }
}

/// Absolute velocity `s/(s+ω)²·a` and displacement `s/(s+ω)³·a` of one DOF.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct AbsIntegrator {
    integrate_acc: Section,
    highpass: Section,
    integrate_vel: Section,
}

impl AbsIntegrator {
    fn new(w: f64, dt: f64) -> Self {
        AbsIntegrator {
            integrate_acc: Section::leaky(w, dt),
            highpass: Section::highpass(w, dt),
            integrate_vel: Section::leaky(w, dt),
        }
    }
    #[inline]
    fn step(&mut self, acc: f64) -> (f64, f64) {
        let v_leaky = self.integrate_acc.leaky_step(acc);
        let v = self.highpass.highpass_step(v_leaky);
        let x = self.integrate_vel.leaky_step(v);
        (v, x)
    }
}

/// The estimator node.
#[derive(Debug, Clone)]
pub struct Estimator {
    geometry: SensorGeometry,
    dt_s: f64,
    gravity_m_per_s2: f64,
    psd_range_m: f64,
    psd_iterations: u32,
    /// Observer gains l1 = 2ζω (1/s), l2 = ω² (1/s²).
    l1: f64,
    l2: f64,
    rel_pos_hat: [f64; 6],
    rel_vel_hat: [f64; 6],
    abs: [AbsIntegrator; 6],
    last_good: Sensors,
    started: bool,
}

/// What an estimator process is built from (see `plant::PlantSpec` for why
/// tables as written rather than SI values).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct EstimatorSpec {
    pub estimator: EstimatorFile,
    pub sensor_geometry: model::sensors::SensorGeometryFile,
    /// Control rate (Hz).
    pub rate_hz: f64,
    pub gravity_m_per_s2: f64,
    /// PSD half range (m).
    pub psd_range_m: f64,
}

impl EstimatorSpec {
    pub fn build(&self) -> Result<Estimator, String> {
        let geometry = self.sensor_geometry.to_si().map_err(|e| e.to_string())?;
        Estimator::new(
            &self.estimator,
            geometry,
            self.rate_hz,
            self.gravity_m_per_s2,
            self.psd_range_m,
        )
        .map_err(|e| format!("estimator.{}: {}", e.key, e.reason))
    }
}

impl Estimator {
    /// `psd_range_m`: the PSD half range (m), readings at or beyond it are saturated.
    pub fn new(
        cfg: &EstimatorFile,
        geometry: SensorGeometry,
        rate_hz: f64,
        gravity_m_per_s2: f64,
        psd_range_m: f64,
    ) -> Result<Self, EstimatorError> {
        let nyquist = 0.5 * rate_hz;
        if !(cfg.rel_velocity_crossover_hz.is_finite()
            && cfg.rel_velocity_crossover_hz > 0.0
            && cfg.rel_velocity_crossover_hz < 0.1 * nyquist)
        {
            return Err(EstimatorError {
                key: "rel_velocity_crossover_hz",
                reason: "must be > 0 and below a tenth of the Nyquist frequency",
            });
        }
        if !(cfg.abs_highpass_hz.is_finite()
            && cfg.abs_highpass_hz > 0.0
            && cfg.abs_highpass_hz < 0.1 * nyquist)
        {
            return Err(EstimatorError {
                key: "abs_highpass_hz",
                reason: "must be > 0 and below a tenth of the Nyquist frequency",
            });
        }
        if cfg.psd_iterations > 10 {
            return Err(EstimatorError {
                key: "psd_iterations",
                reason: "must be 0–10",
            });
        }
        let dt = 1.0 / rate_hz;
        let w_o = 2.0 * std::f64::consts::PI * cfg.rel_velocity_crossover_hz;
        let w_e = 2.0 * std::f64::consts::PI * cfg.abs_highpass_hz;
        Ok(Estimator {
            geometry,
            dt_s: dt,
            gravity_m_per_s2,
            psd_range_m,
            psd_iterations: cfg.psd_iterations,
            l1: std::f64::consts::SQRT_2 * w_o,
            l2: w_o * w_o,
            rel_pos_hat: [0.0; 6],
            rel_vel_hat: [0.0; 6],
            abs: [AbsIntegrator::new(w_e, dt); 6],
            last_good: Sensors::default(),
            started: false,
        })
    }

    /// Relative pose from PSD channels `y` (m), with channel weights `w` (0 or 1).
    fn solve_pose(&self, y: &[f64; 8], w: &[f64; 8], all_good: bool) -> Option<[f64; 6]> {
        let h = &self.geometry.psd_matrix;
        let pinv = if all_good {
            self.geometry.psd_matrix_pinv
        } else {
            let wm = SMatrix::<f64, 8, 8>::from_diagonal(&SVector::<f64, 8>::from_row_slice(w));
            let hw = h.transpose() * wm;
            (hw * h).try_inverse()? * hw
        };
        let yv = SVector::<f64, 8>::from_row_slice(y);
        let mut x = pinv * yv;
        for _ in 0..self.psd_iterations {
            let c = attitude_matrix(DVec3::new(x[3], x[4], x[5]));
            let pred = self.geometry.psd_channels(DVec3::new(x[0], x[1], x[2]), c);
            let r = yv - SVector::<f64, 8>::from_row_slice(&pred);
            x += pinv * r;
        }
        Some([x[0], x[1], x[2], x[3], x[4], x[5]])
    }

    /// 6-DOF acceleration of a body from its six accelerometer channels (body
    /// axes), with gravity put back: a = f + Cᵀ·g, C from `theta_rad`.
    fn solve_accel(&self, ch: &[f64; 6], theta_rad: DVec3) -> [f64; 6] {
        let f = self.geometry.accel_matrix_inv * SVector::<f64, 6>::from_row_slice(ch);
        let g_body = if self.gravity_m_per_s2 != 0.0 {
            attitude_matrix(theta_rad).transpose() * DVec3::new(0.0, 0.0, -self.gravity_m_per_s2)
        } else {
            DVec3::ZERO
        };
        [
            f[0] + g_body.x,
            f[1] + g_body.y,
            f[2] + g_body.z,
            f[3],
            f[4],
            f[5],
        ]
    }
}

impl Node for Estimator {
    type Input = Sensors;
    type Output = Estimate;
    const NAME: &'static str = "estimator";

    fn step(&mut self, tick: Tick, s: &Sensors) -> Estimate {
        let mut rejected = 0u32;
        let mut clean = *s;
        // Reject non-finite channels (and saturated PSDs); hold the last good value.
        for ch in 0..6 {
            if !s.base_accel_mps2[ch].is_finite() {
                rejected |= 1 << ch;
                clean.base_accel_mps2[ch] = self.last_good.base_accel_mps2[ch];
            }
            if !s.platform_accel_mps2[ch].is_finite() {
                rejected |= 1 << (6 + ch);
                clean.platform_accel_mps2[ch] = self.last_good.platform_accel_mps2[ch];
            }
        }
        let mut weights = [1.0; 8];
        let mut psd_bad = 0;
        for ch in 0..8 {
            let v = s.psd_m[ch];
            if !v.is_finite() || v.abs() >= self.psd_range_m {
                rejected |= 1 << (12 + ch);
                weights[ch] = 0.0;
                psd_bad += 1;
                clean.psd_m[ch] = if v.is_finite() { v } else { 0.0 };
            }
        }
        self.last_good = clean;

        let pose = if psd_bad == 0 {
            self.solve_pose(&clean.psd_m, &weights, true)
        } else if psd_bad <= 2 {
            self.solve_pose(&clean.psd_m, &weights, false)
        } else {
            None
        };
        let pose_ok = pose.is_some();
        let rel_pose = pose.unwrap_or(self.rel_pos_hat);
        let theta_rel = DVec3::new(rel_pose[3], rel_pose[4], rel_pose[5]);
        let platform_acc = self.solve_accel(&clean.platform_accel_mps2, theta_rel);
        let base_acc = self.solve_accel(&clean.base_accel_mps2, DVec3::ZERO);

        if !self.started {
            self.rel_pos_hat = rel_pose;
            self.started = true;
        }
        // Complementary observer, per DOF: x̂' = v̂ + l1(y − x̂), v̂' = a_rel + l2(y − x̂).
        let dt = self.dt_s;
        let mut abs_vel = [0.0; 6];
        let mut abs_disp = [0.0; 6];
        for i in 0..6 {
            let innovation = if pose_ok {
                rel_pose[i] - self.rel_pos_hat[i]
            } else {
                0.0
            };
            let a_rel = platform_acc[i] - base_acc[i];
            self.rel_pos_hat[i] += dt * (self.rel_vel_hat[i] + self.l1 * innovation);
            self.rel_vel_hat[i] += dt * (a_rel + self.l2 * innovation);
            let (v, x) = self.abs[i].step(platform_acc[i]);
            abs_vel[i] = v;
            abs_disp[i] = x;
        }
        Estimate {
            tick: tick.index,
            rel_pose,
            rel_vel: self.rel_vel_hat,
            platform_acc,
            base_acc,
            abs_vel,
            abs_disp,
            platform_acc_measured: platform_acc,
            accel_bias_diff: [0.0; 6],
            rel_pose_std: [0.0; 6],
            rel_vel_std: [0.0; 6],
            base_tilt_rad: [0.0; 2],
            valid: u32::from(pose_ok && rejected & 0xfff == 0),
            rejected_channels: rejected,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimator() -> Estimator {
        let geo = SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22);
        Estimator::new(
            &EstimatorFile {
                rel_velocity_crossover_hz: 10.0,
                abs_highpass_hz: 0.005,
                psd_iterations: 2,
            },
            geo,
            5000.0,
            0.0,
            6e-3,
        )
        .unwrap()
    }

    fn sensors_at(pose: [f64; 6]) -> Sensors {
        let geo = SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22);
        let c = attitude_matrix(DVec3::new(pose[3], pose[4], pose[5]));
        Sensors {
            tick: 0,
            psd_m: geo.psd_channels(DVec3::new(pose[0], pose[1], pose[2]), c),
            ..Default::default()
        }
    }

    #[test]
    fn pose_from_psds_is_exact_after_gauss_newton() {
        let mut e = estimator();
        let pose = [2e-3, -1e-3, 3e-3, 5e-3, -4e-3, 6e-3];
        let out = e.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &sensors_at(pose),
        );
        // At the edge of the envelope (3 mm, 6 mrad) two fixed-Jacobian
        // iterations leave ~1e-9: a thousandth of the PSD noise.
        for i in 0..6 {
            assert!(
                (out.rel_pose[i] - pose[i]).abs() < 1e-8,
                "{i}: {}",
                out.rel_pose[i]
            );
        }
        assert_eq!(out.valid, 1);
    }

    #[test]
    fn nan_and_saturated_channels_are_rejected() {
        let mut e = estimator();
        let pose = [1e-3, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut s = sensors_at(pose);
        s.psd_m[0] = f64::NAN;
        s.psd_m[3] = 7e-3; // beyond the 6 mm range
        s.platform_accel_mps2[2] = f64::INFINITY;
        let out = e.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &s,
        );
        assert!(out
            .rel_pose
            .iter()
            .chain(&out.platform_acc)
            .chain(&out.rel_vel)
            .all(|v| v.is_finite()));
        assert_ne!(out.rejected_channels & (1 << 12), 0);
        assert_ne!(out.rejected_channels & (1 << 15), 0);
        assert_ne!(out.rejected_channels & (1 << 8), 0);
        assert_eq!(out.valid, 0, "an accelerometer channel is missing");
        // The six remaining PSD channels still give the pose.
        assert!((out.rel_pose[0] - 1e-3).abs() < 1e-9);
    }

    #[test]
    fn observer_velocity_tracks_a_ramp() {
        // The pose moves at 1 mm/s along x; no accelerations. v̂ → 1 mm/s.
        let mut e = estimator();
        let mut out = Estimate::default();
        for k in 0..5000 {
            let t = k as f64 * 2e-4;
            out = e.step(
                Tick {
                    index: k,
                    dt_s: 2e-4,
                },
                &sensors_at([1e-3 * t, 0.0, 0.0, 0.0, 0.0, 0.0]),
            );
        }
        assert!((out.rel_vel[0] - 1e-3).abs() < 1e-6, "{}", out.rel_vel[0]);
    }

    #[test]
    fn bad_config_is_named() {
        let geo = SensorGeometry::new(0.2, 0.0, 0.22);
        let cfg = EstimatorFile {
            rel_velocity_crossover_hz: 10.0,
            abs_highpass_hz: -1.0,
            psd_iterations: 2,
        };
        assert_eq!(
            Estimator::new(&cfg, geo, 5000.0, 0.0, 6e-3)
                .unwrap_err()
                .key,
            "abs_highpass_hz"
        );
    }
}
