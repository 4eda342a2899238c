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
//! What it must never do: read the wall clock, do I/O, allocate in `step`, or let
//! a NaN from a sensor reach its outputs.

mod kf;

use glam::DVec3;
use model::kinematics::attitude_matrix;
use model::sensors::SensorGeometry;
use msgs::{port, Estimate, Port, Sensors};
use nalgebra::{SMatrix, SVector};
use runtime::{Node, Tick};
use serde::{Deserialize, Serialize};

pub use kf::{Biquad, KfSteady};
use kf::{BiquadState, DofKf, DofNoise};

/// Standard gravity, for the µg and g units of the datasheets (m/s²); the
/// same constant as the plant's sensor model.
pub const G0: f64 = 9.80665;

/// Which estimator runs.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// Complementary observer; platform acceleration from its own accelerometers.
    #[default]
    V1,
    /// Per-DOF Kalman filter and fused platform acceleration.
    V2,
}

fn default_fusion_corner_hz() -> f64 {
    1.0
}

fn default_bias_random_walk() -> f64 {
    0.01
}

/// `[estimator]` of `config/paper.toml`.
///
/// The keys v2 added have defaults, so a configuration written before v2 (an
/// old recording's) still loads, and builds v1.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EstimatorFile {
    /// `"v1"` or `"v2"`; absent: v1.
    #[serde(default)]
    pub kind: EstimatorKind,
    /// v1: crossover of the relative-velocity observer (Hz): below it the
    /// velocity follows the PSD pose, above it the integrated accelerations.
    /// Checked, unused by v2 (its Kalman gains come from the noise model).
    pub rel_velocity_crossover_hz: f64,
    /// Corner of the high-passed integrators of the absolute motion (Hz).
    pub abs_highpass_hz: f64,
    /// Gauss–Newton refinements of the PSD pose (0 = linear solve only).
    pub psd_iterations: u32,
    /// v2: corner of the second-order low-pass on the PSD-derived acceleration
    /// correction (Hz): below it the platform acceleration is the average of
    /// the two accelerometer sets, above it the platform's own.
    #[serde(default = "default_fusion_corner_hz")]
    pub fusion_corner_hz: f64,
    /// v2: random walk of the bias difference δ in the filter's model
    /// (µg/√s): how fast the filter lets δ drift.
    #[serde(default = "default_bias_random_walk")]
    pub bias_random_walk_ug_per_rts: f64,
}

impl EstimatorFile {
    /// `[estimator]` of `config/paper.toml`.
    pub fn paper() -> EstimatorFile {
        EstimatorFile {
            kind: EstimatorKind::V2,
            rel_velocity_crossover_hz: 10.0,
            abs_highpass_hz: 0.005,
            psd_iterations: 2,
            fusion_corner_hz: default_fusion_corner_hz(),
            bias_random_walk_ug_per_rts: default_bias_random_walk(),
        }
    }
}

/// The sensor error model v2's Kalman filter assumes: the numbers of
/// `[sensor_noise]` (`plant::SensorNoiseFile`, which generates the errors in
/// simulation) that the estimator needs, in the same units. The estimator does
/// not depend on the simulator; `maglev::sim::NodeSpecs::new` copies them.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EstimatorNoise {
    /// Accelerometer noise density (µg/√Hz), each channel, platform and base.
    pub accel_noise_density_ug_per_rthz: f64,
    /// 1σ of the residual accelerometer bias per channel (µg).
    pub accel_bias_sigma_ug: f64,
    /// Accelerometer quantisation step (µg).
    pub accel_lsb_ug: f64,
    /// Full-scale range of the platform accelerometers (±g): readings at or
    /// beyond it are saturated and rejected.
    pub platform_accel_range_g: f64,
    /// Full-scale range of the base accelerometers (±g).
    pub base_accel_range_g: f64,
    /// PSD noise, 1σ per sample (µm).
    pub psd_noise_sigma_um: f64,
    /// PSD quantisation step (µm).
    pub psd_lsb_um: f64,
}

impl EstimatorNoise {
    /// `[sensor_noise]` of `config/paper.toml`.
    pub fn paper() -> EstimatorNoise {
        EstimatorNoise {
            accel_noise_density_ug_per_rthz: 7.0,
            accel_bias_sigma_ug: 0.1,
            accel_lsb_ug: 0.1,
            platform_accel_range_g: 2.0,
            base_accel_range_g: 50.0,
            psd_noise_sigma_um: 1.5,
            psd_lsb_um: 0.2,
        }
    }

    fn validate(&self) -> Result<(), EstimatorError> {
        let noise = |key, reason| EstimatorError {
            section: "sensor_noise",
            key,
            reason,
        };
        for (key, v) in [
            (
                "accel_noise_density_ug_per_rthz",
                self.accel_noise_density_ug_per_rthz,
            ),
            ("accel_bias_sigma_ug", self.accel_bias_sigma_ug),
            ("accel_lsb_ug", self.accel_lsb_ug),
            ("psd_noise_sigma_um", self.psd_noise_sigma_um),
            ("psd_lsb_um", self.psd_lsb_um),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(noise(key, "must be a finite number ≥ 0"));
            }
        }
        for (key, v) in [
            ("platform_accel_range_g", self.platform_accel_range_g),
            ("base_accel_range_g", self.base_accel_range_g),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(noise(key, "must be a finite number > 0"));
            }
        }
        Ok(())
    }
}

/// A bad configuration value: `section.key: reason` (section `estimator`, or
/// `sensor_noise` for the noise model).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{section}.{key}: {reason}")]
pub struct EstimatorError {
    pub section: &'static str,
    pub key: &'static str,
    pub reason: &'static str,
}

impl EstimatorError {
    fn estimator(key: &'static str, reason: &'static str) -> Self {
        EstimatorError {
            section: "estimator",
            key,
            reason,
        }
    }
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

/// Floors of the per-channel variances (noise-free configurations): a PSD
/// variance of (1 nm)² keeps the filter's innovation variance positive, an
/// accelerometer variance of (1e-9 m/s²)² keeps its process noise positive.
const PSD_VAR_FLOOR: f64 = 1e-18;
const ACCEL_VAR_FLOOR: f64 = 1e-18;
/// v2: 1σ of the relative velocity when the filter starts (m/s, rad/s).
pub const INITIAL_VEL_SIGMA: f64 = 1e-3;
/// v2: the fusion correction is held at zero for this long after the start
/// (s), while the filter's velocity converges (its time constant is ≈ 12 ms):
/// the start-up velocity correction is not an acceleration error.
const FUSION_SETTLE_S: f64 = 0.1;
/// v2: corner of the leaky integrator that estimates the base's angular rate
/// from its angular acceleration (Hz), for the rotating-frame terms.
const BASE_RATE_CORNER_HZ: f64 = 0.005;

/// v2, gravity on: corner of the low-pass on the base's specific force that
/// gives its tilt (Hz), two cascaded second-order Butterworth sections. Only
/// gravity is at DC: a base whose displacement stays within X cannot sustain
/// a horizontal acceleration, (2πf)²X at f; at 0.01 Hz and 5 mm that is
/// 2 µrad of apparent tilt, and table2's 1 m/s² at 5 Hz is cut by (0.01/5)⁴.
/// The 7 µg/√Hz noise leaves ≈ 0.7 µrad rms (`docs/estimator.md`).
pub const TILT_CORNER_HZ: f64 = 0.01;

/// v2: 1σ of the relative acceleration assumed on a tick whose sensors never
/// came (m/s², rad/s²; `Node::step_missed`): about twice table2's vibration.
/// The filter predicts through such a tick with an input of 0 and this
/// uncertainty, so that when the sensors return their first innovations go
/// to r and v (whose variance has grown) and not to the bias difference.
pub const MISSED_ACCEL_SIGMA: f64 = 2.0;

/// Estimator v2's state.
#[derive(Debug, Clone)]
struct V2 {
    noise: [DofNoise; 6],
    kf: [DofKf; 6],
    fusion: [BiquadState; 6],
    lowpass: Biquad,
    /// Base angular rate (base frame) from its angular acceleration.
    base_rate: [Section; 3],
    /// The filter's input u of the previous tick.
    u_prev: [f64; 6],
    /// The fusion correction is held at 0 until `ticks` passes this: after
    /// the start, and again after missed ticks.
    settle_ticks: u64,
    /// `FUSION_SETTLE_S` in ticks.
    settle_len: u64,
    ticks: u64,
    /// The tilt low-pass and its state per specific-force axis of the base.
    tilt_lowpass: Biquad,
    tilt: [[BiquadState; 2]; 3],
}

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
}

/// What an estimator process is built from (see `plant::PlantSpec` for why
/// tables as written rather than SI values).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct EstimatorSpec {
    pub estimator: EstimatorFile,
    pub sensor_geometry: model::sensors::SensorGeometryFile,
    /// The sensor error model (from `[sensor_noise]`). Absent in the specs of
    /// recordings made before v2, which can only be v1 (whose only use of it is
    /// the accelerometer ranges): the paper's.
    #[serde(default = "EstimatorNoise::paper")]
    pub sensor_noise: EstimatorNoise,
    /// Control rate (Hz), which is also the sensors' sampling rate.
    pub rate_hz: f64,
    pub gravity_m_per_s2: f64,
    /// PSD half range (m).
    pub psd_range_m: f64,
}

impl EstimatorSpec {
    pub fn build(&self) -> Result<Estimator, String> {
        let geometry = self.sensor_geometry.to_si().map_err(|e| e.to_string())?;
        Estimator::with_noise(
            &self.estimator,
            geometry,
            self.rate_hz,
            self.gravity_m_per_s2,
            self.psd_range_m,
            &self.sensor_noise,
        )
        .map_err(|e| e.to_string())
    }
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
        let nyquist = 0.5 * rate_hz;
        let below_nyquist = |v: f64| v.is_finite() && v > 0.0 && v < 0.1 * nyquist;
        if !below_nyquist(cfg.rel_velocity_crossover_hz) {
            return Err(EstimatorError::estimator(
                "rel_velocity_crossover_hz",
                "must be > 0 and below a tenth of the Nyquist frequency",
            ));
        }
        if !below_nyquist(cfg.abs_highpass_hz) {
            return Err(EstimatorError::estimator(
                "abs_highpass_hz",
                "must be > 0 and below a tenth of the Nyquist frequency",
            ));
        }
        if cfg.psd_iterations > 10 {
            return Err(EstimatorError::estimator("psd_iterations", "must be 0–10"));
        }
        if !below_nyquist(cfg.fusion_corner_hz) {
            return Err(EstimatorError::estimator(
                "fusion_corner_hz",
                "must be > 0 and below a tenth of the Nyquist frequency",
            ));
        }
        if !(cfg.bias_random_walk_ug_per_rts.is_finite()
            && cfg.bias_random_walk_ug_per_rts > 0.0
            && cfg.bias_random_walk_ug_per_rts <= 1e3)
        {
            return Err(EstimatorError::estimator(
                "bias_random_walk_ug_per_rts",
                "must be a finite number in (0, 1000] µg/√s",
            ));
        }
        noise.validate()?;
        let dt = 1.0 / rate_hz;
        let w_o = 2.0 * std::f64::consts::PI * cfg.rel_velocity_crossover_hz;
        let w_e = 2.0 * std::f64::consts::PI * cfg.abs_highpass_hz;

        // v2's noise model, per DOF, exactly as the plant generates the errors
        // (plant/src/sensors.rs): white noise of σ = ρ·√(f_s/2) per sample on
        // every channel, plus quantisation (lsb²/12); solved through G⁻¹ and
        // (HᵀH)⁻¹Hᵀ, so σ_i² = σ_ch²·(G⁻¹G⁻ᵀ)_ii and R_i = σ_psd²·((HᵀH)⁻¹)_ii.
        let ug = G0 * 1e-6;
        let accel_var = ((noise.accel_noise_density_ug_per_rthz * ug).powi(2) * nyquist
            + (noise.accel_lsb_ug * ug).powi(2) / 12.0)
            .max(ACCEL_VAR_FLOOR);
        let psd_var = ((noise.psd_noise_sigma_um * 1e-6).powi(2)
            + (noise.psd_lsb_um * 1e-6).powi(2) / 12.0)
            .max(PSD_VAR_FLOOR);
        let ginv = geometry.accel_matrix_inv;
        let gg = ginv * ginv.transpose();
        let hth_inv = geometry.psd_matrix_pinv * geometry.psd_matrix_pinv.transpose();
        let psd_cov_all: [f64; 6] = std::array::from_fn(|i| hth_inv[(i, i)]);
        let bias_var = (noise.accel_bias_sigma_ug * ug).powi(2);
        let q_bias = (cfg.bias_random_walk_ug_per_rts * ug).powi(2) * dt;
        let dof_noise: [DofNoise; 6] = std::array::from_fn(|i| {
            // Same density and quantisation on platform and base.
            let (var_p, var_b) = (accel_var * gg[(i, i)], accel_var * gg[(i, i)]);
            let r_all = psd_var * psd_cov_all[i];
            DofNoise {
                q_accel: var_p + var_b,
                q_bias,
                r_all,
                psd_channel_var: psd_var,
                p0: [
                    r_all,
                    INITIAL_VEL_SIGMA * INITIAL_VEL_SIGMA,
                    (2.0 * bias_var * gg[(i, i)]).max(q_bias),
                ],
                fusion_weight: var_p / (var_p + var_b),
            }
        });
        let v2 = V2 {
            noise: dof_noise,
            kf: std::array::from_fn(|i| DofKf::new(&dof_noise[i], dt)),
            fusion: [BiquadState::default(); 6],
            lowpass: Biquad::butterworth_lowpass(cfg.fusion_corner_hz, dt),
            base_rate: [Section::leaky(2.0 * std::f64::consts::PI * BASE_RATE_CORNER_HZ, dt); 3],
            u_prev: [0.0; 6],
            settle_ticks: (FUSION_SETTLE_S * rate_hz).ceil() as u64,
            settle_len: (FUSION_SETTLE_S * rate_hz).ceil() as u64,
            ticks: 0,
            tilt_lowpass: Biquad::butterworth_lowpass(TILT_CORNER_HZ, dt),
            tilt: [[BiquadState::default(); 2]; 3],
        };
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
        })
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

    /// Relative pose from PSD channels `y` (m), with channel weights `w` (0 or
    /// 1), and diag((HᵀWH)⁻¹): the pose variance per unit channel variance.
    fn solve_pose(
        &self,
        y: &[f64; 8],
        w: &[f64; 8],
        all_good: bool,
    ) -> Option<([f64; 6], [f64; 6])> {
        let h = &self.geometry.psd_matrix;
        let (pinv, cov) = if all_good {
            (self.geometry.psd_matrix_pinv, self.psd_cov_all)
        } else {
            let wm = SMatrix::<f64, 8, 8>::from_diagonal(&SVector::<f64, 8>::from_row_slice(w));
            let hw = h.transpose() * wm;
            let inv = (hw * h).try_inverse()?;
            (inv * hw, std::array::from_fn(|i| inv[(i, i)]))
        };
        let yv = SVector::<f64, 8>::from_row_slice(y);
        let mut x = pinv * yv;
        for _ in 0..self.psd_iterations {
            let c = attitude_matrix(DVec3::new(x[3], x[4], x[5]));
            let pred = self.geometry.psd_channels(DVec3::new(x[0], x[1], x[2]), c);
            let r = yv - SVector::<f64, 8>::from_row_slice(&pred);
            x += pinv * r;
        }
        Some(([x[0], x[1], x[2], x[3], x[4], x[5]], cov))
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

    /// What the centripetal terms ω×(ω×p) of a body turning at `omega` (rad/s,
    /// body frame) add to its solved 6-DOF acceleration: G⁻¹ of their
    /// projections on the channel axes.
    fn centripetal(&self, omega: DVec3) -> [f64; 6] {
        let g = &self.geometry;
        let mut ch = [0.0; 6];
        for s in 0..3 {
            let f = omega.cross(omega.cross(g.accel_pos_m[s]));
            ch[2 * s] = g.accel_axis[2 * s].dot(f);
            ch[2 * s + 1] = g.accel_axis[2 * s + 1].dot(f);
        }
        let f = g.accel_matrix_inv * SVector::<f64, 6>::from_row_slice(&ch);
        [f[0], f[1], f[2], f[3], f[4], f[5]]
    }

    /// v1: complementary observer per DOF, `x̂' = v̂ + l1(y − x̂)`,
    /// `v̂' = a_rel + l2(y − x̂)`; platform acceleration as measured.
    #[allow(clippy::too_many_arguments)]
    fn step_v1(
        &mut self,
        tick: Tick,
        pose_ok: bool,
        rel_pose: [f64; 6],
        platform_acc: [f64; 6],
        base_acc: [f64; 6],
        valid: u32,
        rejected: u32,
    ) -> Estimate {
        if !self.started {
            self.rel_pos_hat = rel_pose;
            self.started = true;
        }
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
            valid,
            rejected_channels: rejected,
        }
    }

    /// v2: the Kalman filter per DOF and the fused platform acceleration.
    /// `pose`: this tick's PSD pose and diag((HᵀWH)⁻¹), if there is one;
    /// `platform_acc`, `base_acc`: the solved accelerations (gravity put back).
    fn step_v2(
        &mut self,
        tick: Tick,
        pose: Option<([f64; 6], [f64; 6])>,
        platform_acc: [f64; 6],
        base_acc: [f64; 6],
        valid: u32,
        rejected: u32,
    ) -> Estimate {
        let dt = self.dt_s;
        // Rotating-frame kinematics. The PSDs measure the platform in the base
        // frame, which turns; the accelerometers measure each body in its own
        // frame, with the centripetal terms of their offsets. Products of the
        // base's rotation and the relative motion rectify (5 Hz × 5 Hz → DC)
        // and would reach the fused acceleration as an offset.
        //
        // Every factor of a product is taken at tick k: a factor a tick late
        // shifts the product's rectified part by ω·dt of itself (0.6 % at 5 Hz).
        // r_k: this tick's pose, else the prediction; v_k ≈ v̂_{k−1} + dt·u_{k−1};
        // ω_b: the leaky integral of α_b up to tick k.
        let kf = &self.v2.kf;
        let v: [f64; 6] = std::array::from_fn(|i| kf[i].z[1] + dt * self.v2.u_prev[i]);
        let r: [f64; 6] = match &pose {
            Some((y, _)) => *y,
            None => std::array::from_fn(|i| kf[i].z[0] + dt * kf[i].z[1]),
        };
        let w_b_prev = DVec3::new(
            self.v2.base_rate[0].y,
            self.v2.base_rate[1].y,
            self.v2.base_rate[2].y,
        );
        let w_rel = DVec3::new(v[3], v[4], v[5]);
        let cb = self.centripetal(w_b_prev);
        let cp = self.centripetal(w_rel + w_b_prev);
        let a_b: [f64; 6] = std::array::from_fn(|i| base_acc[i] - cb[i]);
        let a_p: [f64; 6] = std::array::from_fn(|i| platform_acc[i] - cp[i]);
        let w_b = DVec3::new(
            self.v2.base_rate[0].leaky_step(a_b[3]),
            self.v2.base_rate[1].leaky_step(a_b[4]),
            self.v2.base_rate[2].leaky_step(a_b[5]),
        );
        let theta = DVec3::new(r[3], r[4], r[5]);
        let (lin_p, ang_p) = (
            DVec3::new(a_p[0], a_p[1], a_p[2]),
            DVec3::new(a_p[3], a_p[4], a_p[5]),
        );
        let (lin_b, alpha_b) = (
            DVec3::new(a_b[0], a_b[1], a_b[2]),
            DVec3::new(a_b[3], a_b[4], a_b[5]),
        );
        let (r_lin, v_lin) = (DVec3::new(r[0], r[1], r[2]), DVec3::new(v[0], v[1], v[2]));
        // r̈ = C_rel a_p − a_b − 2ω_b×ṙ − α_b×r − ω_b×(ω_b×r)     (base frame)
        // θ̈ ≈ α_p − α_b + θ×α_b + ω_rel×ω_b                       (small angles)
        let u_lin = lin_p + theta.cross(lin_p)
            - lin_b
            - 2.0 * w_b.cross(v_lin)
            - alpha_b.cross(r_lin)
            - w_b.cross(w_b.cross(r_lin));
        let u_ang = ang_p - alpha_b + theta.cross(alpha_b) + w_rel.cross(w_b);
        let u = [u_lin.x, u_lin.y, u_lin.z, u_ang.x, u_ang.y, u_ang.z];

        let gravity = self.gravity_m_per_s2;
        let v2 = &mut self.v2;
        // Base tilt (ground mode): the low frequencies of the base's specific
        // force f = a − g are gravity's direction in the base frame,
        // f = g·(−sin θy, sin θx cos θy, cos θx cos θy) (`attitude_matrix`).
        // `base_acc` had a level gravity put back (a = f − g ẑ).
        // In orbit (no gravity) there is no tilt to see: nothing to run.
        let base_tilt_rad = if gravity > 0.0 {
            let force = [base_acc[0], base_acc[1], base_acc[2] + gravity];
            if !self.started {
                v2.tilt = force.map(|f| [BiquadState::at_rest(f); 2]);
            }
            let lp: [f64; 3] = std::array::from_fn(|j| {
                let [s1, s2] = &mut v2.tilt[j];
                s2.step(&v2.tilt_lowpass, s1.step(&v2.tilt_lowpass, force[j]))
            });
            [lp[1].atan2(lp[2]), (-lp[0]).atan2(lp[1].hypot(lp[2]))]
        } else {
            [0.0; 2]
        };
        let mut correction = [0.0; 6];
        if !self.started {
            // Start at the first pose (or at the centre without one), at rest
            // relative to the base, with the prior covariance.
            for i in 0..6 {
                v2.kf[i] = DofKf::new(&v2.noise[i], dt);
                match pose {
                    Some((y, cov)) => {
                        v2.kf[i].z[0] = y[i];
                        v2.kf[i].p[0] = cov[i] * v2.noise[i].psd_channel_var;
                    }
                    None => v2.kf[i].p[0] = self.psd_range_m * self.psd_range_m,
                }
            }
            self.started = true;
        } else {
            for i in 0..6 {
                let kf = &mut v2.kf[i];
                kf.predict(u[i]);
                if let Some((y, cov)) = &pose {
                    let r = cov[i] * v2.noise[i].psd_channel_var;
                    // The model takes u_k as the acceleration over (k−1, k]; the
                    // velocity gained is really dt·(u_{k−1} + u_k)/2, so the
                    // correction carries −(u_k − u_{k−1})/2, which is not an
                    // accelerometer error: put it back (its noise, a difference,
                    // has no power at low frequency).
                    correction[i] = kf.update(y[i], r) / dt + 0.5 * (u[i] - v2.u_prev[i]);
                }
            }
        }
        v2.u_prev = u;
        v2.ticks = v2.ticks.saturating_add(1);
        let fusing = v2.ticks > v2.settle_ticks;
        let mut out = Estimate {
            tick: tick.index,
            base_acc,
            platform_acc_measured: platform_acc,
            base_tilt_rad,
            valid,
            rejected_channels: rejected,
            ..Default::default()
        };
        for i in 0..6 {
            let kf = &v2.kf[i];
            let c = if fusing { correction[i] } else { 0.0 };
            let lp = v2.fusion[i].step(&v2.lowpass, c);
            let fused = a_p[i] - v2.noise[i].fusion_weight * (kf.z[2] - lp);
            let (av, ax) = self.abs[i].step(fused);
            out.platform_acc[i] = fused;
            out.abs_vel[i] = av;
            out.abs_disp[i] = ax;
            out.rel_pose[i] = kf.z[0];
            out.rel_vel[i] = kf.z[1];
            out.accel_bias_diff[i] = kf.z[2];
            out.rel_pose_std[i] = kf.p[0].max(0.0).sqrt();
            out.rel_vel_std[i] = kf.p[3].max(0.0).sqrt();
        }
        out
    }
}

/// Sensors in, the estimate out.
impl runtime::Ports for Estimator {
    type Inputs = (Port<Sensors>,);
    const INPUTS: Self::Inputs = (port::SENSORS,);
    const OUTPUT: Port<Estimate> = port::ESTIMATE;

    fn assemble((sensors,): (Sensors,)) -> Sensors {
        sensors
    }
}

impl Node for Estimator {
    type Input = Sensors;
    type Output = Estimate;
    const NAME: &'static str = "estimator";

    /// v1: a step on the held sensors (as every node). v2: the held sensors
    /// are not news — stepping the filter on them (the same pose, the same
    /// acceleration, tick after tick) would read the acceleration the pose
    /// does not show as a bias difference, which then decays over ten
    /// minutes: after a 150 ms freeze at 1 kHz in table2 the platform reached
    /// the gap (docs/estimator.md). So the filter predicts with an unknown
    /// input (0, variance [`MISSED_ACCEL_SIGMA`]²) and no pose; the other
    /// filters step on zero; the fusion correction is held at 0 for
    /// `FUSION_SETTLE_S` after the last missed tick.
    fn step_missed(&mut self, tick: Tick, held: &Sensors) {
        if self.kind == EstimatorKind::V1 || !self.started {
            let _ = self.step(tick, held);
            return;
        }
        let v2 = &mut self.v2;
        let q = MISSED_ACCEL_SIGMA * MISSED_ACCEL_SIGMA;
        for i in 0..6 {
            v2.kf[i].predict_with(0.0, q.max(v2.noise[i].q_accel));
            v2.fusion[i].step(&v2.lowpass, 0.0);
            self.abs[i].step(0.0);
        }
        for r in &mut v2.base_rate {
            r.leaky_step(0.0);
        }
        v2.u_prev = [0.0; 6];
        v2.ticks = v2.ticks.saturating_add(1);
        // When the sensors return, the filter re-converges from a grown
        // covariance: its velocity corrections are then the prediction's
        // error, not the accelerometers', and must not reach the fused
        // acceleration (as at the start).
        v2.settle_ticks = v2.ticks.saturating_add(v2.settle_len);
    }

    fn step(&mut self, tick: Tick, s: &Sensors) -> Estimate {
        let mut rejected = 0u32;
        let mut clean = *s;
        // Reject non-finite and saturated channels; hold the last good value.
        for ch in 0..6 {
            let b = s.base_accel_mps2[ch];
            if !b.is_finite() || b.abs() >= self.base_accel_range_mps2 {
                rejected |= 1 << ch;
                clean.base_accel_mps2[ch] = self.last_good.base_accel_mps2[ch];
            }
            let p = s.platform_accel_mps2[ch];
            if !p.is_finite() || p.abs() >= self.platform_accel_range_mps2 {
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
        let held = match self.kind {
            EstimatorKind::V1 => self.rel_pos_hat,
            EstimatorKind::V2 => std::array::from_fn(|i| self.v2.kf[i].z[0]),
        };
        let rel_pose = pose.map_or(held, |(p, _)| p);
        let theta_rel = DVec3::new(rel_pose[3], rel_pose[4], rel_pose[5]);
        let platform_acc = self.solve_accel(&clean.platform_accel_mps2, theta_rel);
        let base_acc = self.solve_accel(&clean.base_accel_mps2, DVec3::ZERO);
        let valid = u32::from(pose_ok && rejected & 0xfff == 0);
        match self.kind {
            EstimatorKind::V1 => self.step_v1(
                tick,
                pose_ok,
                rel_pose,
                platform_acc,
                base_acc,
                valid,
                rejected,
            ),
            EstimatorKind::V2 => self.step_v2(tick, pose, platform_acc, base_acc, valid, rejected),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            assert_eq!(out.valid, 0, "an accelerometer channel is missing");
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
