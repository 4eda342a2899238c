//! The sensor error model v2's Kalman filter assumes, and the per-DOF noise
//! of its filters derived from it.

use model::sensors::SensorGeometry;
use serde::{Deserialize, Serialize};

use crate::kf::DofNoise;
use crate::{EstimatorError, G0};

/// Floors of the per-channel variances (noise-free configurations): a PSD
/// variance of (1 nm)² keeps the filter's innovation variance positive, an
/// accelerometer variance of (1e-9 m/s²)² keeps its process noise positive.
const PSD_VAR_FLOOR: f64 = 1e-18;
const ACCEL_VAR_FLOOR: f64 = 1e-18;
/// v2: 1σ of the relative velocity when the filter starts (m/s, rad/s).
pub const INITIAL_VEL_SIGMA: f64 = 1e-3;

/// The sensor error model v2's Kalman filter assumes: the numbers of
/// `[sensor_noise]` (`plant::SensorNoiseFile`, which generates the errors in
/// simulation) that the estimator needs, in the same units. The estimator does
/// not depend on the simulator; `maglev_launch::sim::NodeSpecs::new` copies them.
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

    pub(crate) fn validate(&self) -> Result<(), EstimatorError> {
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

    /// v2's noise model, per DOF, exactly as the plant generates the errors
    /// (plant/src/sensors.rs): white noise of σ = ρ·√(f_s/2) per sample on
    /// every channel, plus quantisation (lsb²/12); solved through G⁻¹ and
    /// (HᵀH)⁻¹Hᵀ, so σ_i² = σ_ch²·(G⁻¹G⁻ᵀ)_ii and R_i = σ_psd²·((HᵀH)⁻¹)_ii.
    /// `psd_cov_all`: diag((HᵀH)⁻¹); `bias_random_walk_ug_per_rts`: that of
    /// `[estimator]`; `rate_hz`: the sampling rate.
    pub(crate) fn per_dof(
        &self,
        bias_random_walk_ug_per_rts: f64,
        geometry: &SensorGeometry,
        psd_cov_all: &[f64; 6],
        rate_hz: f64,
    ) -> [DofNoise; 6] {
        let nyquist = 0.5 * rate_hz;
        let dt = 1.0 / rate_hz;
        let ug = G0 * 1e-6;
        let accel_var = ((self.accel_noise_density_ug_per_rthz * ug).powi(2) * nyquist
            + (self.accel_lsb_ug * ug).powi(2) / 12.0)
            .max(ACCEL_VAR_FLOOR);
        let psd_var = ((self.psd_noise_sigma_um * 1e-6).powi(2)
            + (self.psd_lsb_um * 1e-6).powi(2) / 12.0)
            .max(PSD_VAR_FLOOR);
        let ginv = geometry.accel_matrix_inv;
        let gg = ginv * ginv.transpose();
        let bias_var = (self.accel_bias_sigma_ug * ug).powi(2);
        let q_bias = (bias_random_walk_ug_per_rts * ug).powi(2) * dt;
        std::array::from_fn(|i| {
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
        })
    }
}
