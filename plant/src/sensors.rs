//! Sensor error models: white noise, a constant per-channel bias drawn from the
//! seed, quantisation and range saturation, for the accelerometers and the PSDs.
//! Documented values and their sources are in `docs/model.md` ("Sensors").

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::sensor_chain::{ChainError, ChannelChain, SensorChainFile};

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
    // The realistic chain (`sensor_chain`, docs/chain.md); every key absent
    // from an older file turns its part off. Flicker, random walk and scale
    // factor are the accelerometers'; the anti-alias filter and the ADC
    // delay are every channel's, PSDs included.
    /// Accelerometer flicker at 1 Hz (µg/√Hz), S(f) = h²/f; 0 = off.
    #[serde(default)]
    pub flicker_ug_per_rthz_at_1hz: f64,
    /// Where the flicker follows 1/f (Hz).
    #[serde(default = "default_flicker_band_hz")]
    pub flicker_band_hz: [f64; 2],
    /// Accelerometer bias random walk (µg/√s); 0 = off.
    #[serde(default)]
    pub bias_random_walk_ug_per_rts: f64,
    /// 1σ of each accelerometer channel's scale-factor error (ppm); 0 = off.
    #[serde(default)]
    pub scale_factor_sigma_ppm: f64,
    /// Anti-alias low-pass corner (2nd-order Butterworth) as a fraction of
    /// the control rate: a front end is designed for its loop's rate, so
    /// `control.rate_hz=1000` keeps a filter below its Nyquist. 0 = none.
    #[serde(default)]
    pub anti_alias_per_rate: f64,
    /// ADC group delay (s); 0 = none.
    #[serde(default)]
    pub adc_delay_s: f64,
}

fn default_flicker_band_hz() -> [f64; 2] {
    SensorChainFile::default().flicker_band_hz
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
            flicker_ug_per_rthz_at_1hz: 0.0,
            flicker_band_hz: [1e-4, 10.0],
            bias_random_walk_ug_per_rts: 0.05,
            scale_factor_sigma_ppm: 100.0,
            anti_alias_per_rate: 0.2,
            adc_delay_s: 100e-6,
        }
    }

    /// The accelerometers' chain at control rate `rate_hz`.
    pub fn chain(&self, rate_hz: f64) -> SensorChainFile {
        SensorChainFile {
            flicker_ug_per_rthz_at_1hz: self.flicker_ug_per_rthz_at_1hz,
            flicker_band_hz: self.flicker_band_hz,
            bias_random_walk_ug_per_rts: self.bias_random_walk_ug_per_rts,
            scale_factor_sigma_ppm: self.scale_factor_sigma_ppm,
            anti_alias_hz: self.anti_alias_per_rate * rate_hz,
            adc_delay_s: self.adc_delay_s,
        }
    }

    /// The PSDs' chain: the front end only.
    fn psd_chain(&self, rate_hz: f64) -> SensorChainFile {
        SensorChainFile {
            anti_alias_hz: self.anti_alias_per_rate * rate_hz,
            adc_delay_s: self.adc_delay_s,
            ..SensorChainFile::default()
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
    /// The chains each channel's ideal value passes first.
    pub platform_chain: ChainBank<6>,
    pub base_chain: ChainBank<6>,
    pub psd_chain: ChainBank<8>,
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
    /// from `rng`, then the chains (scale errors, flicker starts: nothing
    /// when those parts are off, so an ideal chain keeps the old draws). The
    /// white-noise σ per sample of a density ρ sampled at f_s behind an
    /// ideal anti-alias filter at f_s/2 is ρ·√(f_s/2). With noise off the
    /// chains keep their filter and delay and lose their random parts.
    pub fn build(
        &self,
        rate_hz: f64,
        rng: &mut ChaCha8Rng,
        noise_on: bool,
    ) -> Result<SensorErrors, ChainError> {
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
        let accel_chain = if noise_on {
            self.chain(rate_hz)
        } else {
            self.psd_chain(rate_hz)
        };
        let platform_scale = accel_chain.draw_scale_errors_ppm::<6>(rng);
        let base_scale = accel_chain.draw_scale_errors_ppm::<6>(rng);
        let platform_chain = ChainBank::new(&accel_chain, rate_hz, platform_scale, rng)?;
        let base_chain = ChainBank::new(&accel_chain, rate_hz, base_scale, rng)?;
        let psd_chain = ChainBank::new(&self.psd_chain(rate_hz), rate_hz, [0.0; 8], rng)?;
        Ok(SensorErrors {
            platform_accel: accel(self.platform_accel_range_g),
            base_accel: accel(self.base_accel_range_g),
            psd,
            platform_accel_bias,
            base_accel_bias,
            psd_bias,
            noise_on,
            platform_chain,
            base_chain,
            psd_chain,
        })
    }
}

/// N channels' chains (e.g. the 6 platform accelerometer channels), built,
/// drawn and applied in channel order.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainBank<const N: usize> {
    pub channels: [ChannelChain; N],
}

impl<const N: usize> ChainBank<N> {
    /// One chain per channel with its scale error (ppm), flicker starts drawn
    /// channel by channel; nothing is drawn if the file is refused.
    pub fn new(
        file: &SensorChainFile,
        rate_hz: f64,
        scale_error_ppm: [f64; N],
        rng: &mut ChaCha8Rng,
    ) -> Result<Self, ChainError> {
        file.validate(rate_hz)?;
        let mut first_err = None;
        let channels = std::array::from_fn(|i| {
            ChannelChain::new(file, rate_hz, scale_error_ppm[i], rng).unwrap_or_else(|e| {
                first_err.get_or_insert(e);
                ChannelChain::default()
            })
        });
        first_err.map_or(Ok(ChainBank { channels }), Err)
    }

    pub fn reset(&mut self, ideal0: &[f64; N]) {
        for (c, &x) in self.channels.iter_mut().zip(ideal0) {
            c.reset(x);
        }
    }

    /// One tick of every channel, in channel order.
    #[inline]
    pub fn apply(&mut self, ideal: &[f64; N], rng: &mut ChaCha8Rng) -> [f64; N] {
        let mut out = *ideal;
        for (c, v) in self.channels.iter_mut().zip(out.iter_mut()) {
            *v = c.apply(*v, rng);
        }
        out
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
