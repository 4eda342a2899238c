//! # estimator — from raw channels to the motion the controllers need
//!
//! Reads the 20 sensor channels of one tick and produces, by least squares
//! through the sensor geometry (`model::sensors`):
//!
//! * the relative pose X (6) from the eight PSD channels — a linear solve refined
//!   by fixed-Jacobian Gauss–Newton iterations on the exact geometry;
//! * the 6-DOF accelerations of the platform and of the base from their six
//!   accelerometer channels each (gravity removed when it is on);
//! * the relative velocity Ẋ;
//! * the platform's absolute acceleration, which the absolute loop integrates;
//! * the band-limited absolute velocity and displacement of the platform: its
//!   acceleration through third-order high-passed integrators, bias-free at DC.
//!
//! Two kinds, chosen by `estimator.kind` (`docs/estimator.md`):
//!
//! * **v1**: the relative velocity from a complementary observer (the PSD pose
//!   at low frequency, the integrated acceleration difference above its
//!   crossover); the relative pose is the PSD solve; the platform acceleration
//!   is its own accelerometers' solve.
//! * **v2**: per DOF a Kalman filter of z = [r, v, δ] (relative position,
//!   velocity, and the bias difference of the two accelerometer sets) driven by
//!   u = a_p − a_b and updated by the PSD pose, with its noise model from the
//!   sensor configuration and its covariance run at run time (published as
//!   1σ); the platform acceleration is fused with the base accelerometers and
//!   the PSDs below `fusion_corner_hz` (module `kf`), which takes √2 off the
//!   accelerometer noise the absolute loop integrates.
//!
//! Every channel is checked: a non-finite or saturated reading is rejected (its
//! last good value held) and flagged; the estimate is marked invalid when the
//! remaining channels cannot determine all six DOF.
//!
//! Where each part is: `node` (the ports, the channel checks, the step),
//! `solve` (the least-squares solves through the geometry), `v1` (the
//! observer), `v2` (v2's state and step) and `kf` (its Kalman filter and
//! fusion low-pass), `integrators` (those of the absolute motion), `config`
//! (`[estimator]`, its checks, the spec) and `noise` (the sensor error model
//! and v2's noise per DOF).
//!
//! What it must never do: read the wall clock, do I/O, allocate in `step`, or let
//! a NaN from a sensor reach its outputs.

mod config;
mod crosscheck;
mod integrators;
mod kf;
mod level;
mod monitor;
mod node;
mod noise;
mod solve;
mod v1;
mod v2;

use model::sensors::SensorGeometry;
use msgs::Sensors;

pub use config::{EstimatorError, EstimatorFile, EstimatorKind, EstimatorSpec};
pub use kf::{Biquad, KfSteady};
pub use monitor::{MonitorLimits, JUMP_ACCEL_MPS2, JUMP_SIGMAS, MAX_STUCK_TICKS, MIN_STUCK_TICKS};
pub use noise::{EstimatorNoise, INITIAL_VEL_SIGMA};
pub use v2::{MISSED_ACCEL_SIGMA, TILT_CORNER_HZ};

use integrators::AbsIntegrator;
use v2::V2;

/// Standard gravity, for the µg and g units of the datasheets (m/s²); the
/// same constant as the plant's sensor model.
pub const G0: f64 = 9.80665;

/// The estimator node.
#[derive(Debug, Clone)]
pub struct Estimator {
    kind: EstimatorKind,
    geometry: SensorGeometry,
    dt_s: f64,
    gravity_m_per_s2: f64,
    psd_range_m: f64,
    platform_accel_range_mps2: f64,
    base_accel_range_mps2: f64,
    psd_iterations: u32,
    /// diag((HᵀH)⁻¹): the pose variance per unit channel variance, all PSDs good.
    psd_cov_all: [f64; 6],
    /// v1 observer gains l1 = 2ζω (1/s), l2 = ω² (1/s²).
    l1: f64,
    l2: f64,
    rel_pos_hat: [f64; 6],
    rel_vel_hat: [f64; 6],
    abs: [AbsIntegrator; 6],
    v2: V2,
    last_good: Sensors,
    started: bool,
    /// The stuck and jump checks (`monitor`), from the noise model; off
    /// until [`Estimator::check_channels`] turns them on.
    monitor_limits: MonitorLimits,
    monitor: monitor::ChannelMonitor,
    /// v2's accelerometer cross-check against the PSDs (`crosscheck.rs`).
    crosscheck: crosscheck::AccelCrossCheck,
}

impl Estimator {
    /// With the paper's sensor error model ([`EstimatorNoise::paper`]): for
    /// checking a configuration and for tests. The node is built by
    /// [`Estimator::with_noise`] (`EstimatorSpec::build`) with the configured one.
    /// `psd_range_m`: the PSD half range (m), readings at or beyond it are saturated.
    pub fn new(
        cfg: &EstimatorFile,
        geometry: SensorGeometry,
        rate_hz: f64,
        gravity_m_per_s2: f64,
        psd_range_m: f64,
    ) -> Result<Self, EstimatorError> {
        Self::with_noise(
            cfg,
            geometry,
            rate_hz,
            gravity_m_per_s2,
            psd_range_m,
            &EstimatorNoise::paper(),
        )
    }

    /// `noise`: the sensor error model, from which v2's Kalman filter takes its
    /// process and measurement noise.
    pub fn with_noise(
        cfg: &EstimatorFile,
        geometry: SensorGeometry,
        rate_hz: f64,
        gravity_m_per_s2: f64,
        psd_range_m: f64,
        noise: &EstimatorNoise,
    ) -> Result<Self, EstimatorError> {
        cfg.validate(rate_hz)?;
        noise.validate()?;
        let dt = 1.0 / rate_hz;
        let w_o = 2.0 * std::f64::consts::PI * cfg.rel_velocity_crossover_hz;
        let w_e = 2.0 * std::f64::consts::PI * cfg.abs_highpass_hz;
        let hth_inv = geometry.psd_matrix_pinv * geometry.psd_matrix_pinv.transpose();
        let psd_cov_all: [f64; 6] = std::array::from_fn(|i| hth_inv[(i, i)]);
        let mut dof_noise = noise.per_dof(
            cfg.bias_random_walk_ug_per_rts,
            &geometry,
            &psd_cov_all,
            rate_hz,
        );
        if let (Some(share), true) = (cfg.ground_xy_base_share, gravity_m_per_s2 > 0.0) {
            dof_noise[0].fusion_weight = share;
            dof_noise[1].fusion_weight = share;
        }
        let level_s = if gravity_m_per_s2 > 0.0 {
            cfg.level_s
        } else {
            0.0
        };
        let v2 = V2::new(dof_noise, cfg.fusion_corner_hz, level_s, rate_hz);
        Ok(Estimator {
            kind: cfg.kind,
            geometry,
            dt_s: dt,
            gravity_m_per_s2,
            psd_range_m,
            platform_accel_range_mps2: noise.platform_accel_range_g * G0,
            base_accel_range_mps2: noise.base_accel_range_g * G0,
            psd_iterations: cfg.psd_iterations,
            psd_cov_all,
            l1: std::f64::consts::SQRT_2 * w_o,
            l2: w_o * w_o,
            rel_pos_hat: [0.0; 6],
            rel_vel_hat: [0.0; 6],
            abs: [AbsIntegrator::new(w_e, dt); 6],
            v2,
            last_good: Sensors::default(),
            started: false,
            monitor_limits: MonitorLimits::from_noise(
                noise.accel_noise_density_ug_per_rthz * 1e-6 * G0 * (rate_hz / 2.0).sqrt(),
                noise.accel_lsb_ug * 1e-6 * G0,
                noise.psd_noise_sigma_um * 1e-6,
                noise.psd_lsb_um * 1e-6,
                dt,
            ),
            monitor: monitor::ChannelMonitor::new(MonitorLimits::OFF),
            crosscheck: crosscheck::AccelCrossCheck::new(
                cfg.accel_crosscheck_mps2,
                (cfg.accel_crosscheck_s * rate_hz).round() as u32,
                dt,
            ),
        })
    }

    /// Turn the stuck and jump checks (`monitor.rs`) on, with the limits of
    /// the noise model, or off. They need noisy sensors: a noiseless channel
    /// on a still platform repeats itself. Before the first step only.
    pub fn check_channels(mut self, noisy: bool) -> Self {
        let limits = if noisy {
            self.monitor_limits
        } else {
            MonitorLimits::OFF
        };
        self.monitor = monitor::ChannelMonitor::new(limits);
        self
    }

    /// The largest single-channel residual of the accelerometer cross-check
    /// so far over its limit (1 = a fault): how close a run came to one.
    pub fn crosscheck_peak_ratio(&self) -> f64 {
        self.crosscheck.peak_ratio()
    }

    /// The limits the checks use when they are on.
    pub fn monitor_limits(&self) -> MonitorLimits {
        self.monitor_limits
    }

    /// Which estimator this is.
    pub fn kind(&self) -> EstimatorKind {
        self.kind
    }

    /// v2's steady state per DOF: the Kalman gains, covariances, noise model
    /// and the fusion read-out (`KfSteady` documents the linear map), for a
    /// linear analysis of the loop. Computed from the noise model (whatever
    /// `kind` is); not for `step`.
    pub fn steady_state(&self) -> [KfSteady; 6] {
        std::array::from_fn(|i| kf::steady(&self.v2.noise[i], self.dt_s, self.v2.lowpass))
    }

    /// v2's current covariance of [r, v, δ] per DOF (SI); for v1 the filter
    /// does not run and this is its initial value.
    pub fn covariance(&self) -> [[[f64; 3]; 3]; 6] {
        std::array::from_fn(|i| self.v2.kf[i].covariance())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use model::kinematics::attitude_matrix;
    use msgs::Estimate;
    use runtime::{Node, Tick};
    use serde::Deserialize;

    const KINDS: [EstimatorKind; 2] = [EstimatorKind::V1, EstimatorKind::V2];

    fn estimator(kind: EstimatorKind) -> Estimator {
        let geo = SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22);
        Estimator::new(
            &EstimatorFile {
                kind,
                ..EstimatorFile::paper()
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

    fn tick(index: u64) -> Tick {
        Tick { index, dt_s: 2e-4 }
    }

    #[test]
    fn pose_from_psds_is_exact_after_gauss_newton() {
        for kind in KINDS {
            let mut e = estimator(kind);
            let pose = [2e-3, -1e-3, 3e-3, 5e-3, -4e-3, 6e-3];
            let out = e.step(tick(0), &sensors_at(pose));
            // At the edge of the envelope (3 mm, 6 mrad) two fixed-Jacobian
            // iterations leave ~1e-9: a thousandth of the PSD noise.
            for i in 0..6 {
                assert!(
                    (out.rel_pose[i] - pose[i]).abs() < 1e-8,
                    "{kind:?} {i}: {}",
                    out.rel_pose[i]
                );
            }
            assert_eq!(out.valid, 1);
        }
    }

    #[test]
    fn nan_and_saturated_channels_are_rejected() {
        for kind in KINDS {
            let mut e = estimator(kind);
            let pose = [1e-3, 0.0, 0.0, 0.0, 0.0, 0.0];
            let mut s = sensors_at(pose);
            s.psd_m[0] = f64::NAN;
            s.psd_m[3] = 7e-3; // beyond the 6 mm range
            s.platform_accel_mps2[2] = f64::INFINITY;
            s.base_accel_mps2[5] = 60.0 * G0; // beyond the ±50 g range
            let out = e.step(tick(0), &s);
            assert!(out
                .rel_pose
                .iter()
                .chain(&out.platform_acc)
                .chain(&out.rel_vel)
                .chain(&out.base_acc)
                .all(|v| v.is_finite()));
            assert_ne!(out.rejected_channels & (1 << 12), 0);
            assert_ne!(out.rejected_channels & (1 << 15), 0);
            assert_ne!(out.rejected_channels & (1 << 8), 0);
            assert_ne!(out.rejected_channels & (1 << 5), 0);
            assert_eq!(
                out.valid,
                msgs::validity::PSD_ONLY,
                "an accelerometer channel is missing: the PSDs alone hold"
            );
            // The six remaining PSD channels still give the pose.
            assert!((out.rel_pose[0] - 1e-3).abs() < 1e-9);
            assert!(out.base_acc.iter().all(|v| v.abs() < 1e-12));
        }
    }

    #[test]
    fn velocity_tracks_a_ramp() {
        // The pose moves at 1 mm/s along x; no accelerations. v̂ → 1 mm/s.
        for kind in KINDS {
            let mut e = estimator(kind);
            let mut out = Estimate::default();
            for k in 0..5000 {
                let t = k as f64 * 2e-4;
                out = e.step(tick(k), &sensors_at([1e-3 * t, 0.0, 0.0, 0.0, 0.0, 0.0]));
            }
            assert!(
                (out.rel_vel[0] - 1e-3).abs() < 1e-6,
                "{kind:?}: {}",
                out.rel_vel[0]
            );
        }
    }

    #[test]
    fn kinds_are_spelt_v1_and_v2() {
        #[derive(Deserialize)]
        struct K {
            kind: EstimatorKind,
        }
        let parse = |s: &str| {
            K::deserialize(serde::de::value::MapDeserializer::<
                _,
                serde::de::value::Error,
            >::new([("kind", s)].into_iter()))
            .map(|k| k.kind)
        };
        assert_eq!(parse("v1").unwrap(), EstimatorKind::V1);
        assert_eq!(parse("v2").unwrap(), EstimatorKind::V2);
        assert!(parse("v3").is_err());
    }

    #[test]
    fn bad_config_is_named() {
        let geo = SensorGeometry::new(0.2, 0.0, 0.22);
        let bad = |cfg: EstimatorFile, noise: EstimatorNoise| {
            Estimator::with_noise(&cfg, geo, 5000.0, 0.0, 6e-3, &noise).unwrap_err()
        };
        let p = EstimatorFile::paper;
        let n = EstimatorNoise::paper;
        let cases = [
            (
                bad(
                    EstimatorFile {
                        abs_highpass_hz: -1.0,
                        ..p()
                    },
                    n(),
                ),
                "estimator.abs_highpass_hz",
            ),
            (
                bad(
                    EstimatorFile {
                        fusion_corner_hz: f64::NAN,
                        ..p()
                    },
                    n(),
                ),
                "estimator.fusion_corner_hz",
            ),
            (
                bad(
                    EstimatorFile {
                        fusion_corner_hz: 1000.0,
                        ..p()
                    },
                    n(),
                ),
                "estimator.fusion_corner_hz",
            ),
            (
                bad(
                    EstimatorFile {
                        bias_random_walk_ug_per_rts: 0.0,
                        ..p()
                    },
                    n(),
                ),
                "estimator.bias_random_walk_ug_per_rts",
            ),
            (
                bad(
                    p(),
                    EstimatorNoise {
                        accel_noise_density_ug_per_rthz: -7.0,
                        ..n()
                    },
                ),
                "sensor_noise.accel_noise_density_ug_per_rthz",
            ),
            (
                bad(
                    p(),
                    EstimatorNoise {
                        psd_noise_sigma_um: f64::INFINITY,
                        ..n()
                    },
                ),
                "sensor_noise.psd_noise_sigma_um",
            ),
            (
                bad(
                    p(),
                    EstimatorNoise {
                        base_accel_range_g: 0.0,
                        ..n()
                    },
                ),
                "sensor_noise.base_accel_range_g",
            ),
        ];
        for (err, path) in cases {
            assert_eq!(format!("{}.{}", err.section, err.key), path);
            assert!(err.to_string().starts_with(path), "{err}");
        }
        // What config checking calls names the key the same way.
        let err = Estimator::new(
            &EstimatorFile {
                psd_iterations: 11,
                ..p()
            },
            geo,
            5000.0,
            0.0,
            6e-3,
        )
        .unwrap_err();
        assert_eq!(err.key, "psd_iterations");
    }
}
