//! The `[estimator]` configuration: which kind runs and its settings, how they
//! are checked, the error that names a bad value, and the spec an estimator
//! process is built from.

use serde::{Deserialize, Serialize};

use crate::{Estimator, EstimatorNoise};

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
    /// v2, gravity on: the levelling window (s) at the start, over which the
    /// mean sensor error of the fused platform and the base accelerations is
    /// taken, then removed (`level.rs`); the base must be quiet in it. 0 =
    /// off. Absent (a recording made before it): 0, as those runs were flown.
    #[serde(default)]
    pub level_s: f64,
    /// v2, gravity on: the share of the base branch (a_b + r̈) in the fused
    /// x and y accelerations below `fusion_corner_hz`, in place of the noise
    /// model's 0.5 (1 = the base branch alone). On the ground the platform's
    /// horizontal accelerometers read its tilt times g, taken out along the
    /// PSD attitude, which the PSDs' axis errors couple to the translation:
    /// a sideways spring g·E that the platform branch passes on and the base
    /// branch does not (docs/ground.md). Absent (a recording made before
    /// it): the noise model's share, as those runs were flown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_xy_base_share: Option<f64>,
    /// v2: the accelerometer cross-check (`crosscheck.rs`): the residual in
    /// one accelerometer channel, against the PSDs, that counts as a fault
    /// (m/s²); 0 = off. Absent (a recording made before it): off.
    #[serde(default)]
    pub accel_crosscheck_mps2: f64,
    /// v2: how long the residual must last (s).
    #[serde(default = "default_crosscheck_s")]
    pub accel_crosscheck_s: f64,
}

fn default_crosscheck_s() -> f64 {
    0.1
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
            level_s: 8.0,
            ground_xy_base_share: Some(1.0),
            accel_crosscheck_mps2: 3e-3,
            accel_crosscheck_s: default_crosscheck_s(),
        }
    }

    /// Every value in range for a control (and sampling) rate of `rate_hz`.
    pub(crate) fn validate(&self, rate_hz: f64) -> Result<(), EstimatorError> {
        let nyquist = 0.5 * rate_hz;
        let below_nyquist = |v: f64| v.is_finite() && v > 0.0 && v < 0.1 * nyquist;
        if !below_nyquist(self.rel_velocity_crossover_hz) {
            return Err(EstimatorError::estimator(
                "rel_velocity_crossover_hz",
                "must be > 0 and below a tenth of the Nyquist frequency",
            ));
        }
        if !below_nyquist(self.abs_highpass_hz) {
            return Err(EstimatorError::estimator(
                "abs_highpass_hz",
                "must be > 0 and below a tenth of the Nyquist frequency",
            ));
        }
        if self.psd_iterations > 10 {
            return Err(EstimatorError::estimator("psd_iterations", "must be 0–10"));
        }
        if !below_nyquist(self.fusion_corner_hz) {
            return Err(EstimatorError::estimator(
                "fusion_corner_hz",
                "must be > 0 and below a tenth of the Nyquist frequency",
            ));
        }
        if !(self.bias_random_walk_ug_per_rts.is_finite()
            && self.bias_random_walk_ug_per_rts > 0.0
            && self.bias_random_walk_ug_per_rts <= 1e3)
        {
            return Err(EstimatorError::estimator(
                "bias_random_walk_ug_per_rts",
                "must be a finite number in (0, 1000] µg/√s",
            ));
        }
        let tick_s = 1.0 / rate_hz;
        if !(self.level_s == 0.0
            || (self.level_s.is_finite() && self.level_s >= 10.0 * tick_s && self.level_s <= 1e6))
        {
            return Err(EstimatorError::estimator(
                "level_s",
                "must be 0 (off) or a finite time of at least ten ticks and at most 1e6 s",
            ));
        }
        if !(self.accel_crosscheck_mps2.is_finite()
            && (0.0..=10.0).contains(&self.accel_crosscheck_mps2))
        {
            return Err(EstimatorError::estimator(
                "accel_crosscheck_mps2",
                "must be 0 (off) or a residual up to 10 m/s²",
            ));
        }
        if !(self.accel_crosscheck_s.is_finite()
            && self.accel_crosscheck_s >= tick_s
            && self.accel_crosscheck_s <= 10.0)
        {
            return Err(EstimatorError::estimator(
                "accel_crosscheck_s",
                "must be a time from one tick to 10 s",
            ));
        }
        if let Some(share) = self.ground_xy_base_share {
            if !(share.is_finite() && (0.0..=1.0).contains(&share)) {
                return Err(EstimatorError::estimator(
                    "ground_xy_base_share",
                    "must be a number from 0 (the platform branch alone) to 1 (the base branch alone)",
                ));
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
    /// The sensors are noisy (the scenario's `noise`): the stuck and jump
    /// checks can run (`Estimator::check_channels`). Absent (a recording
    /// made before the checks): false, as those runs were flown.
    #[serde(default)]
    pub sensors_noisy: bool,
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
        .map(|e| e.check_channels(self.sensors_noisy))
        .map_err(|e| e.to_string())
    }
}
