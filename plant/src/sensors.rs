//! Sensor error models: white noise, a constant per-channel bias drawn from the
//! seed, quantisation and range saturation, for the accelerometers and the PSDs.
//! Documented values and their sources are in `docs/model.md` ("Sensors").

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Standard gravity, for the µg and g units of the datasheets (m/s²).
pub const G0: f64 = 9.80665;

/// `[sensor_noise]` of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorNoiseFile {
    /// Accelerometer noise density (µg/√Hz).
    pub accel_noise_density_ug_per_rthz: f64,
    /// 1σ of the residual accelerometer bias after start-up calibration (µg).
    pub accel_bias_sigma_ug: f64,
    /// Accelerometer quantisation step (µg).
    pub accel_lsb_ug: f64,
    /// Full-scale range of the platform accelerometers (±g).
    pub platform_accel_range_g: f64,
    /// Full-scale range of the base accelerometers (±g).
    pub base_accel_range_g: f64,
    /// PSD noise, 1σ per sample (µm): the 1.5 µm resolution of a 12 mm PSD.
    pub psd_noise_sigma_um: f64,
    /// 1σ of the PSD zero offset (µm).
    pub psd_bias_sigma_um: f64,
    /// PSD quantisation step (µm).
    pub psd_lsb_um: f64,
    /// PSD half range (mm): spots beyond it saturate.
    pub psd_range_mm: f64,
}

impl SensorNoiseFile {
    /// `[sensor_noise]` of `config/paper.toml`, for tests and benches (the
    /// program loads the file; `maglev`'s config tests check they agree).
    pub fn paper() -> SensorNoiseFile {
        SensorNoiseFile {
            accel_noise_density_ug_per_rthz: 7.0,
            accel_bias_sigma_ug: 0.1,
            accel_lsb_ug: 0.1,
            platform_accel_range_g: 2.0,
            base_accel_range_g: 50.0,
            psd_noise_sigma_um: 1.5,
            psd_bias_sigma_um: 2.0,
            psd_lsb_um: 0.2,
            psd_range_mm: 6.0,
        }
    }
}

/// One channel's error model in SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelModel {
    /// White noise 1σ per sample.
    pub sigma: f64,
    pub lsb: f64,
    pub range: f64,
}

impl ChannelModel {
    /// Corrupt an ideal reading. `bias` is the channel's constant offset.
    #[inline]
    pub fn read(&self, ideal: f64, bias: f64, rng: &mut ChaCha8Rng, noise_on: bool) -> f64 {
        let mut v = ideal;
        if noise_on {
            let n: f64 = rng.sample(StandardNormal);
            v += bias + self.sigma * n;
        }
        if self.lsb > 0.0 {
            v = round_half_away(v / self.lsb) * self.lsb;
        }
        v.clamp(-self.range, self.range)
    }
}

/// `x.round()` (half away from zero) to the bit, without the call: the
/// target's baseline SSE2 has no rounding instruction, so `f64::round` is a
/// software routine, twenty times per tick. Below 2⁵², truncation through
/// i64 is exact, `x − t` is the exact fraction, and the sign of x is copied
/// so that −0.4 gives −0 as `round` does; above, x is an integer (or not
/// finite) and `round` is called. Checked against `f64::round` on 2·10⁸
/// random and edge inputs (halves and their neighbours, powers of two,
/// zeros, subnormals, infinities, NaN) and by the test below.
#[inline]
fn round_half_away(x: f64) -> f64 {
    const EXACT_BELOW: f64 = 4_503_599_627_370_496.0; // 2⁵²
    if x.abs() < EXACT_BELOW {
        let t = ((x as i64) as f64).copysign(x);
        let fraction = x - t;
        if fraction >= 0.5 {
            t + 1.0
        } else if fraction <= -0.5 {
            t - 1.0
        } else {
            t
        }
    } else {
        x.round()
    }
}

/// All sensor error models and the biases drawn for this run.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorErrors {
    pub platform_accel: ChannelModel,
    pub base_accel: ChannelModel,
    pub psd: ChannelModel,
    pub platform_accel_bias: [f64; 6],
    pub base_accel_bias: [f64; 6],
    pub psd_bias: [f64; 8],
    pub noise_on: bool,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sensor_noise.{key}: {reason}")]
pub struct NoiseError {
    pub key: &'static str,
    pub reason: &'static str,
}

impl SensorNoiseFile {
    pub fn validate(&self) -> Result<(), NoiseError> {
        let nonneg = [
            (
                "accel_noise_density_ug_per_rthz",
                self.accel_noise_density_ug_per_rthz,
            ),
            ("accel_bias_sigma_ug", self.accel_bias_sigma_ug),
            ("accel_lsb_ug", self.accel_lsb_ug),
            ("psd_noise_sigma_um", self.psd_noise_sigma_um),
            ("psd_bias_sigma_um", self.psd_bias_sigma_um),
            ("psd_lsb_um", self.psd_lsb_um),
        ];
        for (key, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(NoiseError {
                    key,
                    reason: "must be a finite number ≥ 0",
                });
            }
        }
        let pos = [
            ("platform_accel_range_g", self.platform_accel_range_g),
            ("base_accel_range_g", self.base_accel_range_g),
            ("psd_range_mm", self.psd_range_mm),
        ];
        for (key, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(NoiseError {
                    key,
                    reason: "must be a finite number > 0",
                });
            }
        }
        Ok(())
    }

    /// Build the error models for a sampling rate `rate_hz` and draw the biases
    /// from `rng`. The white-noise σ per sample of a density ρ sampled at f_s
    /// behind an ideal anti-alias filter at f_s/2 is ρ·√(f_s/2).
    pub fn build(&self, rate_hz: f64, rng: &mut ChaCha8Rng, noise_on: bool) -> SensorErrors {
        let ug = G0 * 1e-6;
        let accel_sigma = self.accel_noise_density_ug_per_rthz * ug * (rate_hz / 2.0).sqrt();
        let accel = |range_g: f64| ChannelModel {
            sigma: accel_sigma,
            lsb: self.accel_lsb_ug * ug,
            range: range_g * G0,
        };
        let psd = ChannelModel {
            sigma: self.psd_noise_sigma_um * 1e-6,
            lsb: self.psd_lsb_um * 1e-6,
            range: self.psd_range_mm * 1e-3,
        };
        let mut draw = |sigma: f64| -> f64 {
            let n: f64 = rng.sample(StandardNormal);
            sigma * n
        };
        let platform_accel_bias = std::array::from_fn(|_| draw(self.accel_bias_sigma_ug * ug));
        let base_accel_bias = std::array::from_fn(|_| draw(self.accel_bias_sigma_ug * ug));
        let psd_bias = std::array::from_fn(|_| draw(self.psd_bias_sigma_um * 1e-6));
        SensorErrors {
            platform_accel: accel(self.platform_accel_range_g),
            base_accel: accel(self.base_accel_range_g),
            psd,
            platform_accel_bias,
            base_accel_bias,
            psd_bias,
            noise_on,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::round_half_away;

    /// `round_half_away` is `f64::round` to the bit at the halves, their
    /// neighbours, the signed zeros, 2⁵² and beyond, and over a sweep of
    /// readings per LSB.
    #[test]
    fn round_half_away_is_round_to_the_bit() {
        let mut xs = vec![0.0, -0.0, 0.49999999999999994, 4_503_599_627_370_495.5];
        xs.extend([
            f64::INFINITY,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            2f64.powi(52),
        ]);
        for k in -3000i64..3000 {
            let h = k as f64 + 0.5;
            let near = [h.to_bits() - 1, h.to_bits() + 1].map(f64::from_bits);
            xs.extend([h, k as f64, near[0], near[1]]);
        }
        let mut x = 1.0e-3;
        while x < 1e18 {
            xs.push(x * 1.37);
            x *= 1.01;
        }
        for x in xs.iter().flat_map(|&x| [x, -x]) {
            assert_eq!(round_half_away(x).to_bits(), x.round().to_bits(), "{x:e}");
        }
        assert!(round_half_away(f64::NAN).is_nan());
    }
}
