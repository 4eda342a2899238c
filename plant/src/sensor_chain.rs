//! The parts of an accelerometer's signal chain that `sensors` leaves out:
//! scale-factor error, flicker (1/f) noise, bias random walk, a 2nd-order
//! anti-alias low-pass and the ADC's group delay, applied per channel once per
//! control tick as ideal → scale, + flicker, + random walk → filter → delay →
//! (in `sensors`) white noise, bias, quantisation and clamp.
//!
//! Each part is a small state machine in fixed-size arrays. This module must
//! never read the wall clock, do I/O, allocate after construction, or draw
//! randomness from anything but the `ChaCha8Rng` passed in. With every part
//! off (the serde defaults) `ChannelChain::apply` returns its input to the bit
//! and draws nothing, so older configurations' seeded runs keep their bits.
//! Keys carry their datasheet units in their names (µg, ppm, Hz, s); the
//! parts' constructors take SI (m/s², m/s²/√Hz, m/s²/√s). 1 µg = `G0`·1e-6 m/s².

use crate::sensors::G0;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, SQRT_2};

/// One µg in m/s².
const UG: f64 = G0 * 1e-6;

/// Most Gauss–Markov sections a flicker generator holds: one per decade plus
/// a guard decade at each end covers bands up to 13 decades wide.
pub const MAX_FLICKER_SECTIONS: usize = 16;

/// Length of the ADC delay line (a power of two, so the ring index is a mask)
/// and the longest delay it holds (ticks): the interpolation reads x_{k−m−1}.
pub const DELAY_LINE_LEN: usize = 64;
pub const MAX_DELAY_SAMPLES: f64 = (DELAY_LINE_LEN - 1) as f64;

/// With flicker on, f_hi ≤ this × tick rate: the top guard section (10·f_hi)
/// then sits ≤ f_s/5, where the sampled sections keep the stated ripple.
pub const FLICKER_MAX_BAND_TOP_PER_RATE: f64 = 1.0 / 50.0;

/// Bound on the summed sections' PSD about h²/f over the band (dB): interior
/// ripple ±0.24 dB (Poisson summation, 4·e^(−π²/ln 10)); the guard decades
/// hold the edges' droop to −0.27 dB (−0.51 dB without). Checked by a test.
pub const FLICKER_RIPPLE_DB: f64 = 0.3;

/// The key named, and why it was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sensor_noise.{key}: {reason}")]
pub struct ChainError {
    pub key: &'static str,
    pub reason: &'static str,
}

fn err<T>(key: &'static str, reason: &'static str) -> Result<T, ChainError> {
    Err(ChainError { key, reason })
}

fn nonneg(key: &'static str, v: f64) -> Result<(), ChainError> {
    match v.is_finite() && v >= 0.0 {
        true => Ok(()),
        false => err(key, "must be a finite number ≥ 0"),
    }
}

const BAND: &str = "flicker_band_hz";
const AA: &str = "anti_alias_hz";

fn check_rate(rate_hz: f64) -> Result<(), ChainError> {
    match rate_hz.is_finite() && rate_hz > 0.0 {
        true => Ok(()),
        false => err("rate_hz", "the tick rate must be a finite number > 0 (Hz)"),
    }
}

/// `[sensor_noise]` keys of the accelerometer chain. Every serde default turns
/// its part off, so an older configuration loads and runs bit for bit.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorChainFile {
    /// Flicker amplitude spectral density at 1 Hz (µg/√Hz): S(f) = h²/f,
    /// one-sided, with h this value. 0 = off.
    #[serde(default)]
    pub flicker_ug_per_rthz_at_1hz: f64,
    /// Band [f_lo, f_hi] (Hz) where the flicker follows 1/f. It flattens
    /// below f_lo/10 (finite variance) and falls as 1/f² above 10·f_hi.
    #[serde(default = "default_flicker_band_hz")]
    pub flicker_band_hz: [f64; 2],
    /// Bias random walk (µg/√s): the bias drifts by this·√t, 1σ. 0 = off.
    #[serde(default)]
    pub bias_random_walk_ug_per_rts: f64,
    /// 1σ of each channel's scale-factor error s (ppm), reading = (1 + s)·ideal,
    /// drawn by `draw_scale_errors_ppm`. 0 = off.
    #[serde(default)]
    pub scale_factor_sigma_ppm: f64,
    /// Anti-alias low-pass corner (Hz), 2nd-order Butterworth. 0 = no filter.
    #[serde(default)]
    pub anti_alias_hz: f64,
    /// ADC group delay (s); fractions of a tick are interpolated. 0 = none.
    #[serde(default)]
    pub adc_delay_s: f64,
}

fn default_flicker_band_hz() -> [f64; 2] {
    [1e-4, 10.0]
}

impl Default for SensorChainFile {
    /// The ideal chain: every part off.
    fn default() -> Self {
        SensorChainFile {
            flicker_ug_per_rthz_at_1hz: 0.0,
            flicker_band_hz: default_flicker_band_hz(),
            bias_random_walk_ug_per_rts: 0.0,
            scale_factor_sigma_ppm: 0.0,
            anti_alias_hz: 0.0,
            adc_delay_s: 0.0,
        }
    }
}

impl SensorChainFile {
    /// Assumptions, with reasons, for a navigation-grade servo / MEMS
    /// accelerometer of the class `SensorNoiseFile::paper` assumes (7 µg/√Hz):
    /// - flicker 1 µg/√Hz at 1 Hz: crosses the white floor at 1/49 Hz; its
    ///   Allan floor √(2 ln 2)·h ≈ 1.2 µg is of the order such parts quote;
    /// - band [1e-4, 10] Hz: 1e-4 Hz is one 2.8 h run (the variance grows only
    ///   as ln(f_hi/f_lo)); above 10 Hz flicker is ≥ 27 dB under the white;
    /// - bias random walk 0.05 µg/√s: 0.5 µg after 100 s, 3 µg after 1 h;
    /// - scale factor 100 ppm 1σ: a guess at the residual after calibration
    ///   (no source in this repository);
    /// - anti-alias corner 1 kHz = f_s/5 at the 5 kHz tick, a usual front
    ///   end: 8.1° of lag at 100 Hz (the discrete model: 7.0°);
    /// - ADC delay 100 µs: half a tick, a fast sigma-delta's decimation-filter
    ///   group delay (3.6° at 100 Hz).
    pub fn realistic() -> Self {
        SensorChainFile {
            flicker_ug_per_rthz_at_1hz: 1.0,
            flicker_band_hz: [1e-4, 10.0],
            bias_random_walk_ug_per_rts: 0.05,
            scale_factor_sigma_ppm: 100.0,
            anti_alias_hz: 1000.0,
            adc_delay_s: 100e-6,
        }
    }

    /// Check the keys for tick rate `rate_hz`. The band's top is checked against
    /// the rate only with flicker on (no refusal over a key never set).
    pub fn validate(&self, rate_hz: f64) -> Result<(), ChainError> {
        let f = self;
        check_rate(rate_hz)?;
        nonneg("flicker_ug_per_rthz_at_1hz", f.flicker_ug_per_rthz_at_1hz)?;
        nonneg("bias_random_walk_ug_per_rts", f.bias_random_walk_ug_per_rts)?;
        nonneg("scale_factor_sigma_ppm", f.scale_factor_sigma_ppm)?;
        nonneg("anti_alias_hz", f.anti_alias_hz)?;
        flicker_layout(f.flicker_band_hz)?;
        let top = rate_hz * FLICKER_MAX_BAND_TOP_PER_RATE;
        if f.flicker_ug_per_rthz_at_1hz > 0.0 && f.flicker_band_hz[1] > top {
            return err(BAND, "f_hi must be ≤ tick rate / 50 with flicker on");
        }
        if f.anti_alias_hz > 0.0 {
            Biquad::new_lowpass(f.anti_alias_hz, rate_hz)?;
        }
        Delay::new(f.adc_delay_s, rate_hz).map(|_| ())
    }

    /// Draw N channels' scale-factor errors (ppm), one normal each in channel
    /// order; nothing at all when `scale_factor_sigma_ppm` is 0.
    pub fn draw_scale_errors_ppm<const N: usize>(&self, rng: &mut ChaCha8Rng) -> [f64; N] {
        if self.scale_factor_sigma_ppm == 0.0 {
            return [0.0; N];
        }
        std::array::from_fn(|_| self.scale_factor_sigma_ppm * rng.sample::<f64, _>(StandardNormal))
    }
}

/// (sections, lowest corner (Hz), ratio): ≤ a decade apart from f_lo/10 to 10·f_hi,
/// the guard decades standing in for the 1/f process beyond the band.
fn flicker_layout(band_hz: [f64; 2]) -> Result<(usize, f64, f64), ChainError> {
    let [lo, hi] = band_hz;
    if !(lo.is_finite() && lo > 0.0 && hi.is_finite() && hi > 0.0) {
        return err(BAND, "both edges must be finite numbers > 0 (Hz)");
    }
    if lo >= hi {
        return err(BAND, "must be [f_lo, f_hi] with f_lo < f_hi");
    }
    let (first, last) = (lo / 10.0, hi * 10.0);
    // The tolerance: a whole number of decades computed as 7.000…01 costs no section.
    let intervals = ((last / first).log10() - 1e-9).ceil().max(1.0);
    if intervals + 1.0 > MAX_FLICKER_SECTIONS as f64 {
        return err(BAND, "wider than 13 decades (16 sections)");
    }
    let ratio = (last / first).powf(1.0 / intervals);
    Ok((intervals as usize + 1, first, ratio))
}

/// Flicker (1/f) noise as a sum of first-order Gauss–Markov sections.
///
/// A section with corner f_c and variance σ² has the one-sided PSD
/// (2σ²/(π f_c)) / (1 + (f/f_c)²). Over corners spaced by a ratio r with
/// equal variances σ² = h²·ln r, f·S(f) summed averages exactly h² over each
/// factor r of frequency (Σ over ln f_c → ∫ du/(1 + u²) / ln r = π/(2 ln r));
/// what is left is a ripple periodic in log f. Each section is the exactly
/// sampled Ornstein–Uhlenbeck process x_{k+1} = a·x_k + b·n_k,
/// a = e^(−2π f_c dt), b = σ·√(1 − a²), started from its stationary
/// distribution so there is no start-up transient.
#[derive(Debug, Clone, PartialEq)]
pub struct Flicker {
    len: usize,
    corner_hz: [f64; MAX_FLICKER_SECTIONS],
    a: [f64; MAX_FLICKER_SECTIONS],
    b: [f64; MAX_FLICKER_SECTIONS],
    x: [f64; MAX_FLICKER_SECTIONS],
    dt_s: f64,
}

impl Flicker {
    /// h = `asd_at_1hz` (m/s²/√Hz, S(1 Hz) = h²), tick `dt_s`. Draws one normal
    /// per section, ascending corner, for the stationary start.
    pub fn new(
        asd_at_1hz: f64,
        band_hz: [f64; 2],
        dt_s: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self, ChainError> {
        nonneg("flicker_ug_per_rthz_at_1hz", asd_at_1hz)?;
        check_rate(1.0 / dt_s)?;
        let (len, first, ratio) = flicker_layout(band_hz)?;
        let sigma = asd_at_1hz * ratio.ln().sqrt();
        let zero = [0.0; MAX_FLICKER_SECTIONS];
        let (corner_hz, a, b, x) = (zero, zero, zero, zero);
        let mut f = Flicker {
            len,
            corner_hz,
            a,
            b,
            x,
            dt_s,
        };
        for i in 0..len {
            let fc = first * ratio.powi(i as i32);
            let w = 2.0 * PI * fc * dt_s;
            f.corner_hz[i] = fc;
            f.a[i] = (-w).exp();
            // 1 − a² as −expm1(−2w): no cancellation in the slow sections,
            // whose a is 1 − 1e-8 at the 5 kHz tick.
            f.b[i] = sigma * (-(-2.0 * w).exp_m1()).sqrt();
            f.x[i] = sigma * rng.sample::<f64, _>(StandardNormal);
        }
        Ok(f)
    }

    /// Advance one tick (one normal per section, ascending corner) and
    /// return the new flicker value (m/s²).
    #[inline]
    pub fn next(&mut self, rng: &mut ChaCha8Rng) -> f64 {
        let mut sum = 0.0;
        for i in 0..self.len {
            let n: f64 = rng.sample(StandardNormal);
            self.x[i] = self.a[i] * self.x[i] + self.b[i] * n;
            sum += self.x[i];
        }
        sum
    }

    /// The current flicker value (m/s²), without advancing.
    pub fn value(&self) -> f64 {
        self.x[..self.len].iter().sum()
    }

    /// Exact one-sided PSD of the sampled sum ((m/s²)²/Hz) at `f_hz` < f_s/2:
    /// Σ 2·dt·b² / |1 − a·e^(−jωdt)|², the denominator written
    /// (1 − a)² + 4a·sin²(ωdt/2) to keep its digits when a is near 1.
    pub fn psd(&self, f_hz: f64) -> f64 {
        let s = (PI * f_hz * self.dt_s).sin();
        let section = |i: usize| {
            let one_minus_a = -(-2.0 * PI * self.corner_hz[i] * self.dt_s).exp_m1();
            let den = one_minus_a * one_minus_a + 4.0 * self.a[i] * s * s;
            2.0 * self.dt_s * self.b[i] * self.b[i] / den
        };
        (0..self.len).map(section).sum()
    }
}

/// Bias random walk b_{k+1} = b_k + σ·√dt·n_k from b_0 = 0 (the constant
/// bias is `sensors`').
#[derive(Debug, Clone, PartialEq)]
pub struct RandomWalk {
    step: f64,
    value: f64,
}

impl RandomWalk {
    /// `sigma_per_rts` in SI per √s (m/s²/√s for an accelerometer).
    pub fn new(sigma_per_rts: f64, dt_s: f64) -> Self {
        let (step, value) = (sigma_per_rts * dt_s.sqrt(), 0.0);
        RandomWalk { step, value }
    }

    /// Advance one tick (one normal) and return the new value: after N calls
    /// its variance is σ²·N·dt.
    #[inline]
    pub fn next(&mut self, rng: &mut ChaCha8Rng) -> f64 {
        self.value += self.step * rng.sample::<f64, _>(StandardNormal);
        self.value
    }

    pub fn value(&self) -> f64 {
        self.value
    }
}

/// 2nd-order Butterworth low-pass (Q = 1/√2), the accelerometer front end's
/// anti-alias filter, as a biquad in direct form II transposed.
///
/// Why a discrete model is adequate: the chain gets the ideal value only at
/// the ticks, and the loop sees the filter only as gain and phase below
/// f_s/2. Pre-warped at the corner, the bilinear map is the analog filter
/// exactly at DC and at the corner (−3.01 dB, −90°) and in between is the
/// analog response at f_a = f_c·tan(πf/f_s)/tan(πf_c/f_s): for 1 kHz at
/// 5 kHz, 100 Hz maps to 86.6 Hz, 7.03° of lag for the analog 8.13°, gain
/// within 0.001 dB, less error below; 1° is small against a phase margin.
/// It does NOT model aliasing: the true signal above f_s/2 (sub-step
/// dynamics, structural modes) never reaches the chain, so what the real
/// filter lets fold into the band is absent (as in `sensors`' white noise,
/// which assumes a brick wall at f_s/2). DF2T loses DC-gain digits only for
/// corners ≲ f_s/1000, far from the anti-alias use (≈ f_s/5).
#[derive(Debug, Clone, PartialEq)]
pub struct Biquad {
    /// [b0, b1, b2, a1, a2] of the pre-warped bilinear Butterworth.
    c: [f64; 5],
    /// DF2T state [s1, s2].
    s: [f64; 2],
    rate_hz: f64,
}

impl Biquad {
    /// Low-pass with corner `corner_hz` at tick rate `rate_hz`, state 0. A
    /// corner at or above f_s/2 is an error (it cannot be pre-warped).
    pub fn new_lowpass(corner_hz: f64, rate_hz: f64) -> Result<Self, ChainError> {
        check_rate(rate_hz)?;
        if !(corner_hz.is_finite() && corner_hz > 0.0) {
            return err(AA, "the corner must be a finite number > 0 (Hz)");
        }
        if corner_hz >= 0.5 * rate_hz {
            return err(AA, "the corner must lie below tick rate / 2");
        }
        // s = K(1 − z⁻¹)/(1 + z⁻¹) with K = ω_c / tan(ω_c·T/2) puts the analog
        // corner on the digital one; k = tan(π f_c/f_s), 1/Q = √2.
        let k = (PI * corner_hz / rate_hz).tan();
        let norm = 1.0 / (1.0 + SQRT_2 * k + k * k);
        let (b0, a1) = (k * k * norm, 2.0 * (k * k - 1.0) * norm);
        let c = [b0, 2.0 * b0, b0, a1, (1.0 - SQRT_2 * k + k * k) * norm];
        let s = [0.0; 2];
        Ok(Biquad { c, s, rate_hz })
    }

    /// Set the state to the steady state of a constant input `x0`, so that
    /// input (gravity on a ground test) gives no start-up transient.
    pub fn reset(&mut self, x0: f64) {
        let [_, b1, b2, a1, a2] = self.c;
        let s2 = (b2 - a2) * x0;
        self.s = [(b1 - a1) * x0 + s2, s2];
    }

    /// The DF2T state (the stability analysis steps from every basis state).
    pub fn state(&self) -> [f64; 2] {
        self.s
    }
    pub fn set_state(&mut self, s: [f64; 2]) {
        self.s = s;
    }

    #[inline]
    pub fn next(&mut self, x: f64) -> f64 {
        let [b0, b1, b2, a1, a2] = self.c;
        let y = b0 * x + self.s[0];
        self.s = [b1 * x - a1 * y + self.s[1], b2 * x - a2 * y];
        y
    }

    /// Gain and phase (rad, in (−π, 0] below f_s/2) at `f_hz`: H(e^(jωT))
    /// from the coefficients, for the loop's stability analysis.
    pub fn frequency_response(&self, f_hz: f64) -> (f64, f64) {
        let [b0, b1, b2, a1, a2] = self.c;
        let th = 2.0 * PI * f_hz / self.rate_hz;
        let (c1, s1, c2, s2) = (th.cos(), -th.sin(), (2.0 * th).cos(), -(2.0 * th).sin());
        let (nr, ni) = (b0 + b1 * c1 + b2 * c2, b1 * s1 + b2 * s2);
        let (dr, di) = (1.0 + a1 * c1 + a2 * c2, a1 * s1 + a2 * s2);
        // arg(N·conj D); a low-pass lags, so a wrap to +π near Nyquist is −π.
        let mut phase = (ni * dr - nr * di).atan2(nr * dr + ni * di);
        if phase > 0.5 * PI {
            phase -= 2.0 * PI;
        }
        (nr.hypot(ni) / dr.hypot(di), phase)
    }
}

/// ADC group delay of D = delay·f_s ticks, fractions by linear interpolation:
/// y_k = (1 − a)·x_{k−m} + a·x_{k−m−1}, m = ⌊D⌋, a = D − m. The default half
/// tick at 5 kHz is exactly linear phase (−ωT/2), and its gain at 100 Hz is
/// cos(π·100/5000) = 0.99803 (−0.017 dB, −0.20 %).
#[derive(Debug, Clone, PartialEq)]
pub struct Delay {
    line: [f64; DELAY_LINE_LEN],
    head: usize,
    whole: usize,
    frac: f64,
    rate_hz: f64,
}

impl Delay {
    /// Delay `delay_s` (s) at tick rate `rate_hz`, line filled with 0. More
    /// than `MAX_DELAY_SAMPLES` ticks is an error naming `adc_delay_s`.
    pub fn new(delay_s: f64, rate_hz: f64) -> Result<Self, ChainError> {
        const GRID: f64 = (1u64 << 20) as f64;
        nonneg("adc_delay_s", delay_s)?;
        check_rate(rate_hz)?;
        // D on a 2⁻²⁰-tick grid, so rounding cannot turn a whole or half tick
        // into a near miss (3/5000 s · 5000 Hz = 2.9999999999999996).
        let d = (delay_s * rate_hz * GRID).round() / GRID;
        if d > MAX_DELAY_SAMPLES {
            return err("adc_delay_s", "longer than the 63-tick line at this rate");
        }
        let (line, head, frac) = ([0.0; DELAY_LINE_LEN], 0, d - d.floor());
        Ok(Delay {
            line,
            head,
            whole: d.floor() as usize,
            frac,
            rate_hz,
        })
    }

    /// The delay as (m, a): y_k = (1 − a)·x_{k−m} + a·x_{k−m−1}.
    pub fn taps(&self) -> (usize, f64) {
        (self.whole, self.frac)
    }

    /// Fill the line with `x0`, the steady state of a constant input.
    pub fn reset(&mut self, x0: f64) {
        self.line = [x0; DELAY_LINE_LEN];
    }

    #[inline]
    pub fn next(&mut self, x: f64) -> f64 {
        const MASK: usize = DELAY_LINE_LEN - 1;
        self.head = (self.head + 1) & MASK;
        self.line[self.head] = x;
        let xm = self.line[(self.head + DELAY_LINE_LEN - self.whole) & MASK];
        if self.frac == 0.0 {
            return xm; // a whole-tick delay returns the sample itself, to the bit
        }
        let xm1 = self.line[(self.head + DELAY_LINE_LEN - self.whole - 1) & MASK];
        (1.0 - self.frac) * xm + self.frac * xm1
    }

    /// Gain and unwrapped phase (rad) at `f_hz` below f_s/2.
    pub fn frequency_response(&self, f_hz: f64) -> (f64, f64) {
        let th = 2.0 * PI * f_hz / self.rate_hz;
        let re = 1.0 - self.frac + self.frac * th.cos();
        let im = -self.frac * th.sin();
        (re.hypot(im), im.atan2(re) - self.whole as f64 * th)
    }
}

/// One accelerometer channel's chain. Parts off are `None`, skipped: they
/// neither touch the value nor draw. `Default` is the ideal chain.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChannelChain {
    /// Scale-factor error s as a fraction: reading = (1 + s)·ideal.
    scale: f64,
    flicker: Option<Flicker>,
    walk: Option<RandomWalk>,
    filter: Option<Biquad>,
    delay: Option<Delay>,
}

impl ChannelChain {
    /// A channel at `rate_hz` with scale error `scale_error_ppm` (ppm), reset
    /// to ideal input 0. Draws only for flicker (its stationary start).
    pub fn new(
        file: &SensorChainFile,
        rate_hz: f64,
        scale_error_ppm: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self, ChainError> {
        let f = file;
        f.validate(rate_hz)?;
        if !scale_error_ppm.is_finite() {
            return err("scale_factor_sigma_ppm", "a channel's error must be finite");
        }
        let dt = 1.0 / rate_hz;
        let h = f.flicker_ug_per_rthz_at_1hz * UG;
        let rw = f.bias_random_walk_ug_per_rts * UG;
        let mut c = ChannelChain::default();
        if h > 0.0 {
            c.flicker = Some(Flicker::new(h, f.flicker_band_hz, dt, rng)?);
        }
        c.scale = scale_error_ppm * 1e-6;
        c.walk = (rw > 0.0).then(|| RandomWalk::new(rw, dt));
        if f.anti_alias_hz > 0.0 {
            c.filter = Some(Biquad::new_lowpass(f.anti_alias_hz, rate_hz)?);
        }
        if f.adc_delay_s > 0.0 {
            c.delay = Some(Delay::new(f.adc_delay_s, rate_hz)?);
        }
        c.reset(0.0);
        Ok(c)
    }

    /// Filter and delay to the steady state of constant input `ideal0` (plus
    /// flicker and walk as they stand): gravity starts without a transient.
    pub fn reset(&mut self, ideal0: f64) {
        let mut u = self.scaled(ideal0);
        u += self.flicker.as_ref().map_or(0.0, Flicker::value);
        u += self.walk.as_ref().map_or(0.0, RandomWalk::value);
        if let Some(b) = &mut self.filter {
            b.reset(u);
        }
        if let Some(d) = &mut self.delay {
            d.reset(u);
        }
    }

    #[inline]
    fn scaled(&self, ideal: f64) -> f64 {
        match self.scale != 0.0 {
            true => (1.0 + self.scale) * ideal,
            false => ideal,
        }
    }

    /// One tick: scale, + flicker, + walk, filter, delay. Draws the flicker
    /// sections (ascending corner), then the walk; nothing when both are off.
    /// Parts off are skipped, not applied as no-ops (−0.0 + 0.0 is +0.0).
    #[inline]
    pub fn apply(&mut self, ideal: f64, rng: &mut ChaCha8Rng) -> f64 {
        let mut v = self.scaled(ideal);
        if let Some(f) = &mut self.flicker {
            v += f.next(rng);
        }
        if let Some(w) = &mut self.walk {
            v += w.next(rng);
        }
        if let Some(b) = &mut self.filter {
            v = b.next(v);
        }
        if let Some(d) = &mut self.delay {
            v = d.next(v);
        }
        v
    }

    /// Gain and phase (rad) of the chain's linear part (scale, filter, delay)
    /// at `f_hz` below f_s/2, for the stability analysis.
    pub fn frequency_response(&self, f_hz: f64) -> (f64, f64) {
        let (mut gain, mut phase) = (1.0 + self.scale, 0.0);
        let parts = [
            self.filter.as_ref().map(|b| b.frequency_response(f_hz)),
            self.delay.as_ref().map(|d| d.frequency_response(f_hz)),
        ];
        for (g, p) in parts.into_iter().flatten() {
            (gain, phase) = (gain * g, phase + p);
        }
        (gain, phase)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::ChainBank;
    use rand::{RngCore, SeedableRng};

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    fn db(power_ratio: f64) -> f64 {
        10.0 * power_ratio.log10()
    }

    /// Every part off: `apply` is the identity to the bit (signed zeros,
    /// subnormals, infinities, NaN), construction, reset, apply and the scale
    /// draw take nothing from the generator, and the linear part is 1∠0.
    #[test]
    fn off_is_bit_identical_and_draws_nothing() {
        let file = SensorChainFile::default();
        let mut r = rng(7);
        let fresh = r.clone();
        let mut chain = ChannelChain::new(&file, 5000.0, 0.0, &mut r).unwrap();
        let scales = file.draw_scale_errors_ppm::<6>(&mut r);
        assert_eq!(scales, [0.0; 6]);
        let mut bank = ChainBank::<6>::new(&file, 5000.0, scales, &mut r).unwrap();
        chain.reset(G0);
        bank.reset(&[G0; 6]);
        let xs = [
            0.0,
            -0.0,
            5e-324,
            -5e-324,
            f64::MIN_POSITIVE,
            0.1 + 0.2,
            -G0,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for _ in 0..100 {
            for &x in &xs {
                assert_eq!(chain.apply(x, &mut r).to_bits(), x.to_bits(), "{x:e}");
            }
            let block = [xs[0], xs[1], xs[2], xs[5], xs[6], xs[10]];
            let out = bank.apply(&block, &mut r);
            assert_eq!(out.map(f64::to_bits), block.map(f64::to_bits));
        }
        assert_eq!(r, fresh);
        assert_eq!(r.clone().next_u64(), fresh.clone().next_u64());
        assert_eq!(chain.frequency_response(100.0), (1.0, 0.0));
    }

    /// An empty `[sensor_noise]` chain table loads as the ideal chain; one
    /// key set leaves the rest at their defaults; an unknown key is refused.
    #[test]
    fn serde_defaults_are_the_ideal_chain() {
        use serde::de::value::{Error, MapDeserializer};
        let empty = MapDeserializer::<_, Error>::new(std::iter::empty::<(&str, f64)>());
        assert_eq!(
            SensorChainFile::deserialize(empty).unwrap(),
            SensorChainFile::default()
        );
        let one = MapDeserializer::<_, Error>::new([("anti_alias_hz", 1000.0)].into_iter());
        let f = SensorChainFile::deserialize(one).unwrap();
        let expected = SensorChainFile {
            anti_alias_hz: 1000.0,
            ..SensorChainFile::default()
        };
        assert_eq!(f, expected);
        let unknown = MapDeserializer::<_, Error>::new([("anti_alias_khz", 1.0)].into_iter());
        assert!(SensorChainFile::deserialize(unknown).is_err());
    }

    /// DC gain 1; at the corner −3.01 dB and −90° (pre-warped), both from
    /// `frequency_response` and from driving `next` with a 1 kHz sine (five
    /// ticks a period, so 100 whole periods correlate exactly); at 100 Hz the
    /// analog response at the warped 86.5946 Hz, −7.0341°.
    #[test]
    fn biquad_gain_and_phase() {
        let b = Biquad::new_lowpass(1000.0, 5000.0).unwrap();
        let (g0, p0) = b.frequency_response(0.0);
        assert!((g0 - 1.0).abs() < 1e-12 && p0.abs() < 1e-12, "{g0} {p0}");
        let (gc, pc) = b.frequency_response(1000.0);
        assert!((20.0 * gc.log10() + 3.0103).abs() < 0.05, "{gc}");
        assert!((pc + 0.5 * PI).abs() < 1e-9, "{pc}");

        let mut s = b.clone();
        let x = |k: usize| (2.0 * PI * k as f64 / 5.0).sin();
        let c = |k: usize| (2.0 * PI * k as f64 / 5.0).cos();
        for k in 0..1000 {
            s.next(x(k));
        }
        let (mut i, mut q) = (0.0, 0.0);
        for k in 1000..1500 {
            let y = s.next(x(k));
            i += y * x(k) * 2.0 / 500.0;
            q += y * c(k) * 2.0 / 500.0;
        }
        assert!((i.hypot(q) - 0.5f64.sqrt()).abs() < 1e-9, "{i} {q}");
        assert!((q.atan2(i) + 0.5 * PI).abs() < 1e-9, "{i} {q}");

        let (g100, p100) = b.frequency_response(100.0);
        assert!(
            (p100.to_degrees() + 7.0341).abs() < 1e-3,
            "{}",
            p100.to_degrees()
        );
        assert!((20.0 * g100.log10() + 0.000244).abs() < 1e-5, "{g100}");
    }

    /// Corner at a quarter of the rate: k = tan(π/4) = 1, so b0 = (2 − √2)/2,
    /// a1 = 0, a2 = 3 − 2√2, and the impulse response is b0, 2b0,
    /// b0(1 − a2) = 3√2 − 4, −a2·2b0 = −(10 − 7√2), −a2·y2 = 24 − 17√2,
    /// −a2·y3 = 58 − 41√2.
    #[test]
    fn biquad_impulse_response_at_quarter_rate() {
        let mut b = Biquad::new_lowpass(1250.0, 5000.0).unwrap();
        let r = SQRT_2;
        let expected = [
            (2.0 - r) / 2.0,
            2.0 - r,
            3.0 * r - 4.0,
            -(10.0 - 7.0 * r),
            24.0 - 17.0 * r,
            58.0 - 41.0 * r,
        ];
        for (k, e) in expected.iter().enumerate() {
            let y = b.next(if k == 0 { 1.0 } else { 0.0 });
            assert!((y - e).abs() < 1e-12, "y[{k}] = {y}, expected {e}");
        }
    }

    /// `reset(x0)` then a constant x0 stays at x0 to 1e-12 for 10⁴ ticks;
    /// without the reset the same input starts at b0·x0 (a transient).
    #[test]
    fn biquad_reset_is_steady_state() {
        let mut b = Biquad::new_lowpass(1000.0, 5000.0).unwrap();
        assert!((b.next(G0) - G0).abs() > 1.0);
        for x0 in [G0, -3.3, 0.0] {
            b.reset(x0);
            for _ in 0..10_000 {
                let y = b.next(x0);
                assert!((y - x0).abs() < 1e-12, "{y} vs {x0}");
            }
        }
    }

    /// 3 ticks (3/5000 s · 5000 Hz = 2.9999999999999996, snapped): the
    /// input shifted by three, to the bit, the first three the reset value.
    #[test]
    fn delay_integer_is_an_exact_shift() {
        let mut d = Delay::new(3.0 / 5000.0, 5000.0).unwrap();
        d.reset(-1.0);
        let xs: Vec<f64> = (0..200).map(|k| (k as f64).sqrt() + 0.1).collect();
        for (k, &x) in xs.iter().enumerate() {
            let expected = if k < 3 { -1.0 } else { xs[k - 3] };
            assert_eq!(d.next(x).to_bits(), expected.to_bits(), "k = {k}");
        }
    }

    /// Half a tick (the 100 µs default at 5 kHz) is the mean of the two
    /// newest samples, 1.5 ticks the mean of the two before (0.5·a + 0.5·b
    /// rounds as (a + b)/2: the halvings are exact); 1.25 ticks is
    /// 0.75·x_{k−1} + 0.25·x_{k−2}; at 100 Hz the half tick has gain
    /// cos(π/50) = 0.998027 and phase −π/50 rad (−3.6°).
    #[test]
    fn delay_fractional_interpolates() {
        let xs: Vec<f64> = (0..200).map(|k| (0.37 * k as f64).sin() * 3.0).collect();
        for (delay_s, shift) in [(100e-6, 0), (300e-6, 1)] {
            let mut d = Delay::new(delay_s, 5000.0).unwrap();
            d.reset(2.0);
            let at = |k: isize| if k < 0 { 2.0 } else { xs[k as usize] };
            for k in 0..xs.len() as isize {
                let expected = (at(k - shift) + at(k - shift - 1)) / 2.0;
                assert_eq!(
                    d.next(xs[k as usize]).to_bits(),
                    expected.to_bits(),
                    "k = {k}"
                );
            }
        }
        // A quarter tick weighs the neighbours 3:1, and its phase at 1 Hz is
        // that of a 1.25-tick delay.
        let mut d = Delay::new(250e-6, 5000.0).unwrap();
        d.reset(2.0);
        let at = |k: isize| if k < 0 { 2.0 } else { xs[k as usize] };
        for k in 0..xs.len() as isize {
            let expected = 0.75 * at(k - 1) + 0.25 * at(k - 2);
            assert_eq!(
                d.next(xs[k as usize]).to_bits(),
                expected.to_bits(),
                "k = {k}"
            );
        }
        let ticks = -d.frequency_response(1.0).1 / (2.0 * PI / 5000.0);
        assert!((ticks - 1.25).abs() < 1e-6, "{ticks}");
        let (g, p) = Delay::new(100e-6, 5000.0)
            .unwrap()
            .frequency_response(100.0);
        assert!((g - 0.998_026_728_428_27).abs() < 1e-12, "{g}");
        assert!((p + PI / 50.0).abs() < 1e-12, "{p}");
    }

    /// 63 ticks fit the line; 63.5 and 64 ticks are errors naming the key.
    #[test]
    fn delay_too_long_is_an_error() {
        assert!(Delay::new(63.0 / 5000.0, 5000.0).is_ok());
        for ticks in [63.5, 64.0, 1e6] {
            let e = Delay::new(ticks / 5000.0, 5000.0).unwrap_err();
            assert_eq!(e.key, "adc_delay_s");
        }
    }

    /// Starts at 0; after N = 200 ticks at 5 kHz, Σb²/S over S = 4000 seeds
    /// estimates σ²·N·dt with relative standard deviation √(2/S) = 2.2 %;
    /// the tolerance is 5 of those (11 %).
    #[test]
    fn random_walk_variance_grows_as_n_dt() {
        let (sigma, dt, n, seeds) = (0.05 * UG, 1.0 / 5000.0, 200, 4000);
        let mut sum_sq = 0.0;
        for seed in 0..seeds {
            let mut r = rng(seed);
            let mut w = RandomWalk::new(sigma, dt);
            assert_eq!(w.value(), 0.0);
            for _ in 0..n {
                w.next(&mut r);
            }
            sum_sq += w.value() * w.value();
        }
        let ratio = sum_sq / seeds as f64 / (sigma * sigma * n as f64 * dt);
        let tol = 5.0 * (2.0 / seeds as f64).sqrt();
        assert!((ratio - 1.0).abs() < tol, "ratio {ratio}, tolerance {tol}");
    }

    /// The summed sections' exact PSD, from their a and b, is within
    /// ±`FLICKER_RIPPLE_DB` of h²/f over the band, for the default band at
    /// 5 kHz and at 500 Hz, a one-decade and a narrow band, and an 8-decade
    /// band whose top is at the rate/50 limit. The default has 8 sections,
    /// corners 1e-5 … 100 Hz.
    #[test]
    fn flicker_sections_follow_one_over_f_within_ripple() {
        let h = UG;
        let cases = [
            ([1e-4, 10.0], 5000.0),
            ([1e-4, 10.0], 500.0),
            ([1.0, 10.0], 5000.0),
            ([0.3, 2.0], 5000.0),
            ([1e-6, 100.0], 5000.0),
        ];
        for (band, rate) in cases {
            let f = Flicker::new(h, band, 1.0 / rate, &mut rng(1)).unwrap();
            for i in 0..=2000 {
                let fr = band[0] * (band[1] / band[0]).powf(i as f64 / 2000.0);
                let ripple = db(f.psd(fr) * fr / (h * h));
                assert!(
                    ripple.abs() <= FLICKER_RIPPLE_DB,
                    "{band:?} at {rate} Hz: {ripple} dB at {fr} Hz"
                );
            }
        }
        let f = Flicker::new(h, [1e-4, 10.0], 1.0 / 5000.0, &mut rng(1)).unwrap();
        assert_eq!(f.len, 8);
        assert!((f.corner_hz[0] - 1e-5).abs() < 1e-17);
        assert!((f.corner_hz[7] - 100.0).abs() < 1e-9);
    }

    /// Each section starts in its stationary distribution and stays there:
    /// Σ x_i²/σ² over 8 sections × 2000 seeds, at tick 0 and after 200
    /// ticks, averages 1 within 5 standard deviations of the estimator
    /// (√(2/16000) = 1.1 %, so ±5.6 %). A zero start would read 0 at tick 0.
    #[test]
    fn flicker_starts_stationary() {
        let h = UG;
        let sigma2 = h * h * std::f64::consts::LN_10;
        let seeds = 2000;
        let (mut at0, mut at200, mut count) = (0.0, 0.0, 0.0);
        for seed in 0..seeds {
            let mut r = rng(seed);
            let mut f = Flicker::new(h, [1e-4, 10.0], 1.0 / 5000.0, &mut r).unwrap();
            at0 += f.x[..f.len].iter().map(|x| x * x / sigma2).sum::<f64>();
            for _ in 0..200 {
                f.next(&mut r);
            }
            at200 += f.x[..f.len].iter().map(|x| x * x / sigma2).sum::<f64>();
            count += f.len as f64;
        }
        let tol = 5.0 * (2.0 / count).sqrt();
        for mean in [at0 / count, at200 / count] {
            assert!((mean - 1.0).abs() < tol, "{mean} (tolerance {tol})");
        }
    }

    /// In-place radix-2 FFT (test only; the module itself has no use for it).
    fn fft(re: &mut [f64], im: &mut [f64]) {
        let n = re.len();
        let mut j = 0;
        for i in 1..n {
            let mut bit = n >> 1;
            while j & bit != 0 {
                j ^= bit;
                bit >>= 1;
            }
            j |= bit;
            if i < j {
                re.swap(i, j);
                im.swap(i, j);
            }
        }
        let mut len = 2;
        while len <= n {
            let ang = -2.0 * PI / len as f64;
            for start in (0..n).step_by(len) {
                for k in 0..len / 2 {
                    let (wr, wi) = ((ang * k as f64).cos(), (ang * k as f64).sin());
                    let (a, b) = (start + k, start + k + len / 2);
                    let (tr, ti) = (re[b] * wr - im[b] * wi, re[b] * wi + im[b] * wr);
                    re[b] = re[a] - tr;
                    im[b] = im[a] - ti;
                    re[a] += tr;
                    im[a] += ti;
                }
            }
            len <<= 1;
        }
    }

    /// The generated flicker's PSD, estimated by an averaged Hann periodogram
    /// (8 segments of 2¹⁷ ticks at 500 Hz, one seed; the generator's maths
    /// does not depend on the rate, and 5 kHz is covered by the analytic test
    /// above): the log-log slope fitted over 0.03–3 Hz (two decades inside
    /// [1e-4, 10] Hz, 20 bands) is −1 ± 0.15, and the level in 1 Hz ± 12 %
    /// is h² within ±2 dB.
    #[test]
    fn flicker_estimated_psd_has_slope_minus_one() {
        let (h, rate, n, segments) = (UG, 500.0, 1usize << 17, 8);
        let dt = 1.0 / rate;
        let mut r = rng(2024);
        let mut f = Flicker::new(h, [1e-4, 10.0], dt, &mut r).unwrap();
        let window: Vec<f64> = (0..n)
            .map(|k| 0.5 - 0.5 * (2.0 * PI * k as f64 / n as f64).cos())
            .collect();
        let u = window.iter().map(|w| w * w).sum::<f64>() / n as f64;
        let mut psd = vec![0.0; n / 2];
        let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
        for _ in 0..segments {
            for v in re.iter_mut() {
                *v = f.next(&mut r);
            }
            let mean = re.iter().sum::<f64>() / n as f64;
            for (v, w) in re.iter_mut().zip(&window) {
                *v = (*v - mean) * w;
            }
            im.fill(0.0);
            fft(&mut re, &mut im);
            for k in 1..n / 2 {
                psd[k] +=
                    2.0 * dt / (n as f64 * u) * (re[k] * re[k] + im[k] * im[k]) / segments as f64;
            }
        }
        let df = rate / n as f64;
        let band_mean = |lo: f64, hi: f64| {
            let (a, b) = ((lo / df).ceil() as usize, (hi / df).floor() as usize);
            psd[a..=b].iter().sum::<f64>() / (b - a + 1) as f64
        };
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for i in 0..20 {
            let lo = 0.03 * 10f64.powf(i as f64 / 10.0);
            let hi = lo * 10f64.powf(0.1);
            xs.push(((lo * hi).sqrt()).log10());
            ys.push(band_mean(lo, hi).log10());
        }
        let (mx, my) = (xs.iter().sum::<f64>() / 20.0, ys.iter().sum::<f64>() / 20.0);
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
        let slope = sxy / sxx;
        assert!((slope + 1.0).abs() < 0.15, "slope {slope}");
        let level = db(band_mean(1.0 / 1.12, 1.12) / (h * h));
        assert!(level.abs() < 2.0, "level at 1 Hz {level} dB");
    }

    /// The chain is scale → + flicker → + random walk → filter → delay, and
    /// draws the flicker sections then the walk, channel by channel: the
    /// realistic chain equals the parts composed by hand from the same seed,
    /// to the bit, and leaves the generator in the same state. Its linear
    /// part at 100 Hz lags 7.034° + 3.6°.
    #[test]
    fn chain_composes_parts_in_documented_order() {
        let file = SensorChainFile::realistic();
        let (rate, dt, ppm) = (5000.0, 1.0 / 5000.0, 80.0);
        let mut ra = rng(42);
        let mut chain = ChannelChain::new(&file, rate, ppm, &mut ra).unwrap();
        let mut second = ChannelChain::new(&file, rate, -ppm, &mut ra).unwrap();
        chain.reset(G0);
        second.reset(-G0);
        let mut rb = rng(42);
        let mut bank = ChainBank::<2>::new(&file, rate, [ppm, -ppm], &mut rb).unwrap();
        bank.reset(&[G0, -G0]);
        assert_eq!(bank.channels, [chain.clone(), second.clone()]);

        let mut rc = rng(42);
        let mut fl = Flicker::new(UG, [1e-4, 10.0], dt, &mut rc).unwrap();
        let _ = Flicker::new(UG, [1e-4, 10.0], dt, &mut rc).unwrap();
        let mut walk = RandomWalk::new(0.05 * UG, dt);
        let mut bq = Biquad::new_lowpass(1000.0, rate).unwrap();
        let mut d = Delay::new(100e-6, rate).unwrap();
        let scale = 1.0 + ppm * 1e-6;
        bq.reset(scale * G0 + fl.value());
        d.reset(scale * G0 + fl.value());
        assert_eq!(ra, rc);
        for k in 0..2000 {
            let ideal = G0 + 1e-3 * (0.1 * k as f64).sin();
            let v = scale * ideal + fl.next(&mut rc) + walk.next(&mut rc);
            let expected = d.next(bq.next(v));
            assert_eq!(
                chain.apply(ideal, &mut ra).to_bits(),
                expected.to_bits(),
                "k = {k}"
            );
            let _ = second.apply(-ideal, &mut ra);
            // rc skips the second channel's draws by consuming the same count.
            for _ in 0..9 {
                let _: f64 = rc.sample(StandardNormal);
            }
            let out = bank.apply(&[ideal, -ideal], &mut rb);
            assert_eq!(out[0].to_bits(), expected.to_bits());
        }
        assert_eq!(ra, rc);
        assert_eq!(ra, rb);
        let (g, p) = chain.frequency_response(100.0);
        assert!(
            (p.to_degrees() + 7.0341 + 3.6).abs() < 1e-3,
            "{}",
            p.to_degrees()
        );
        assert!((g - scale * 0.998_027 * 0.999_972).abs() < 1e-5, "{g}");
    }

    /// validate() names the key of each fault.
    #[test]
    fn validate_names_the_key() {
        let key = |f: SensorChainFile, rate: f64| f.validate(rate).unwrap_err().key;
        let d = SensorChainFile::default;
        let r = SensorChainFile::realistic;
        assert!(d().validate(5000.0).is_ok());
        assert!(r().validate(5000.0).is_ok());
        for v in [-1.0, f64::NAN, f64::INFINITY] {
            let f = SensorChainFile {
                flicker_ug_per_rthz_at_1hz: v,
                ..d()
            };
            assert_eq!(key(f, 5000.0), "flicker_ug_per_rthz_at_1hz");
            let f = SensorChainFile {
                bias_random_walk_ug_per_rts: v,
                ..d()
            };
            assert_eq!(key(f, 5000.0), "bias_random_walk_ug_per_rts");
            let f = SensorChainFile {
                scale_factor_sigma_ppm: v,
                ..d()
            };
            assert_eq!(key(f, 5000.0), "scale_factor_sigma_ppm");
            let f = SensorChainFile {
                anti_alias_hz: v,
                ..d()
            };
            assert_eq!(key(f, 5000.0), "anti_alias_hz");
            let f = SensorChainFile {
                adc_delay_s: v,
                ..d()
            };
            assert_eq!(key(f, 5000.0), "adc_delay_s");
        }
        for band in [
            [10.0, 1e-4],
            [1.0, 1.0],
            [0.0, 10.0],
            [-1.0, 10.0],
            [f64::NAN, 10.0],
            [1e-9, 1e6],
        ] {
            let f = SensorChainFile {
                flicker_band_hz: band,
                ..d()
            };
            assert_eq!(key(f, 5000.0), "flicker_band_hz", "{band:?}");
        }
        // The band's top against the rate only matters with flicker on.
        let f = SensorChainFile {
            flicker_ug_per_rthz_at_1hz: 1.0,
            ..d()
        };
        assert_eq!(key(f, 400.0), "flicker_band_hz");
        assert!(d().validate(400.0).is_ok());
        // Corner at and above Nyquist; just below is fine.
        let f = SensorChainFile {
            anti_alias_hz: 2500.0,
            ..d()
        };
        assert_eq!(key(f, 5000.0), "anti_alias_hz");
        assert!(SensorChainFile {
            anti_alias_hz: 2499.0,
            ..d()
        }
        .validate(5000.0)
        .is_ok());
        // Delay beyond the 63-tick line.
        let f = SensorChainFile {
            adc_delay_s: 64.0 / 5000.0,
            ..d()
        };
        assert_eq!(key(f, 5000.0), "adc_delay_s");
        assert_eq!(key(d(), 0.0), "rate_hz");
        let e = SensorChainFile {
            adc_delay_s: 1.0,
            ..d()
        }
        .validate(5000.0)
        .unwrap_err();
        assert!(
            e.to_string().starts_with("sensor_noise.adc_delay_s: "),
            "{e}"
        );
        let e = ChannelChain::new(
            &SensorChainFile {
                anti_alias_hz: 3000.0,
                ..d()
            },
            5000.0,
            0.0,
            &mut rng(0),
        );
        assert_eq!(e.unwrap_err().key, "anti_alias_hz");
    }
}
