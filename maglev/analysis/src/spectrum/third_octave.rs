//! Streaming ⅓-octave band rms (ANSI S1.11 style), for long runs.
//!
//! Why: the ISS micro-gravity requirement is written per ⅓-octave band
//! (1.6 µg from 0.01 to 0.1 Hz, f·16 µg from 0.1 to 100 Hz), and what matters
//! over hours — the gap management's jolts, a slow drift — shows up in the low
//! bands only over long windows. A 1-hour run at 5 kHz is 18 M ticks per DOF:
//! the bank never stores the signal, and it must cost little beside the
//! simulated tick, so it is multirate.
//!
//! Structure: 41 bands with nominal centres 10^(n/10) Hz, n = −20..=20 (0.01 to
//! 100 Hz), edges f·10^(±1/20). Each band is a 3rd-order Butterworth band-pass
//! (three biquads, bilinear transform with pre-warped edges, so the −3 dB
//! points are exactly the band edges). The bands are taken three at a time (one
//! octave: 10^0.3 ≈ 2): the top octave runs at the first rate that is at least
//! 10 times its upper edge (1250 Hz for a 5 kHz input), and each lower octave at
//! half the rate of the one above. Between two rates a 4th-order Butterworth
//! low-pass at 0.1 × the input rate guards against aliasing before every other
//! sample is dropped: at 0.455–0.5 of the rate (what folds onto the next
//! octave's bands) it attenuates > 100 dB, and at the next octave's upper edge
//! (≤ 0.056 of the rate) it loses < 0.02 dB. The cost per input sample is
//! about two low-pass evaluations (1 + ½ + ¼ + …) plus 4.5 biquads of bands.
//!
//! Measurement: a band starts from rest on the first sample; its first
//! [`SETTLE_PERIODS`] periods (of its centre frequency) are discarded, and it
//! is reported only if at least [`MEASURE_PERIODS`] periods were then
//! accumulated; otherwise `None`. For white noise a band reads
//! density·√(1.047·bandwidth): the noise bandwidth of a 3rd-order Butterworth
//! band-pass is (π/6)/sin(π/6) = 1.047 times its −3 dB bandwidth, as in any
//! ANSI filter-bank analyser (+2.3 % in rms, +0.2 dB).

use rustfft::num_complex::Complex64;

/// Number of bands: nominal centres 10^(n/10) Hz for n = −20..=20.
pub const N_BANDS: usize = 41;
/// n of the first band (0.01 Hz).
pub const FIRST_BAND_N: i32 = -20;
/// Periods of the centre frequency a band is left to settle before it is
/// accumulated (its slowest pole decays as exp(−0.36·f0·t): 10 periods leave
/// 3 % of a start-up transient in amplitude, 0.1 % in power).
pub const SETTLE_PERIODS: f64 = 10.0;
/// Periods of the centre frequency a band needs, after settling, to be reported.
pub const MEASURE_PERIODS: f64 = 10.0;
/// Smallest ratio of a band's processing rate to its upper edge (Hz / Hz).
const MIN_RATE_RATIO: f64 = 10.0;
/// A band whose upper edge is above this fraction of its rate cannot be
/// measured (input rate too low for it): reported as `None`.
const MAX_EDGE_FRACTION: f64 = 0.4;
/// Anti-alias low-pass corner as a fraction of the rate it runs at.
const AA_CORNER_FRACTION: f64 = 0.1;
/// Filter states smaller than this are set to zero every [`FLUSH_EVERY`]
/// samples of their rate, so that a signal that dies out never leaves the
/// filters computing on (slow) subnormal numbers. 1e-150 of any SI unit is
/// far below anything measurable.
const TINY: f64 = 1e-150;
const FLUSH_EVERY: u32 = 256;

/// Centre of band `i` (Hz), 10^((i − 20)/10).
pub fn centre_hz(i: usize) -> f64 {
    10f64.powf(f64::from(FIRST_BAND_N + i as i32) / 10.0)
}

/// Lower and upper edges of band `i` (Hz): centre · 10^(∓1/20).
pub fn edges_hz(i: usize) -> (f64, f64) {
    let c = centre_hz(i);
    (c * 10f64.powf(-0.05), c * 10f64.powf(0.05))
}

/// The ISS limit (µg rms per ⅓-octave band) at a band centre `f_hz`: 1.6 µg
/// from 0.01 to 0.1 Hz, f·16 µg from 0.1 to 100 Hz.
pub fn iss_limit_ug(f_hz: f64) -> f64 {
    if f_hz <= 0.1 {
        1.6
    } else {
        16.0 * f_hz
    }
}

/// One second-order section, transposed direct form II, on `L` signals at once
/// (same coefficients, one state per signal).
#[derive(Debug, Clone, Copy)]
struct Biquad<const L: usize> {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
    s1: [f64; L],
    s2: [f64; L],
}

impl<const L: usize> Biquad<L> {
    /// Section with poles `p`, conj(p) (z-plane) and numerator `b`.
    fn new(p: Complex64, b: [f64; 3]) -> Self {
        Biquad {
            b0: b[0],
            b1: b[1],
            b2: b[2],
            a1: -2.0 * p.re,
            a2: p.norm_sqr(),
            s1: [0.0; L],
            s2: [0.0; L],
        }
    }

    /// |H(e^{jω})| of the section at `w` (rad/sample).
    fn gain_at(&self, w: f64) -> f64 {
        let z1 = Complex64::from_polar(1.0, -w);
        let z2 = z1 * z1;
        let num = self.b0 + z1 * self.b1 + z2 * self.b2;
        let den = 1.0 + z1 * self.a1 + z2 * self.a2;
        (num / den).norm()
    }

    #[inline(always)]
    fn run(&mut self, x: &mut [f64; L]) {
        for j in 0..L {
            let xi = x[j];
            let y = self.b0 * xi + self.s1[j];
            self.s1[j] = self.b1 * xi - self.a1 * y + self.s2[j];
            self.s2[j] = self.b2 * xi - self.a2 * y;
            x[j] = y;
        }
    }

    fn flush_tiny(&mut self) {
        for v in self.s1.iter_mut().chain(self.s2.iter_mut()) {
            if v.abs() < TINY {
                *v = 0.0;
            }
        }
    }
}

/// Bilinear map (s normalised so that s = j·tan(ω/2)) of an s-plane pole.
fn bilinear(s: Complex64) -> Complex64 {
    (1.0 + s) / (1.0 - s)
}

/// 3rd-order Butterworth band-pass from `lo_hz` to `hi_hz` (−3 dB) at
/// `rate_hz`, unit gain at its (warped) centre.
fn band_pass<const L: usize>(lo_hz: f64, hi_hz: f64, rate_hz: f64) -> [Biquad<L>; 3] {
    let warp = |f: f64| (std::f64::consts::PI * f / rate_hz).tan();
    let (wl, wh) = (warp(lo_hz), warp(hi_hz));
    let w0 = (wl * wh).sqrt();
    let bw = wh - wl;
    let mut upper = Vec::with_capacity(3);
    for k in 0..3 {
        // Low-pass prototype pole of order 3.
        let p = Complex64::from_polar(1.0, std::f64::consts::PI * f64::from(2 * k + 4) / 6.0);
        let pb = p * bw;
        let disc = (pb * pb - 4.0 * w0 * w0).sqrt();
        for s in [(pb + disc) / 2.0, (pb - disc) / 2.0] {
            if s.im > 0.0 {
                upper.push(bilinear(s));
            }
        }
    }
    let wc = 2.0 * w0.atan();
    std::array::from_fn(|i| {
        let p = upper.get(i).copied().unwrap_or_default();
        let mut q = Biquad::new(p, [1.0, 0.0, -1.0]);
        let g = 1.0 / q.gain_at(wc).max(1e-300);
        q.b0 *= g;
        q.b2 *= g;
        q
    })
}

/// 4th-order Butterworth low-pass with its −3 dB corner at `corner_hz`, unit
/// gain at DC.
fn low_pass<const L: usize>(corner_hz: f64, rate_hz: f64) -> [Biquad<L>; 2] {
    let wc = (std::f64::consts::PI * corner_hz / rate_hz).tan();
    std::array::from_fn(|k| {
        let s = Complex64::from_polar(wc, std::f64::consts::PI * f64::from(2 * k as u32 + 5) / 8.0);
        let p = bilinear(s);
        let mut q = Biquad::new(p, [1.0, 2.0, 1.0]);
        let g = (1.0 + q.a1 + q.a2) / 4.0;
        q.b0 = g;
        q.b1 = 2.0 * g;
        q.b2 = g;
        q
    })
}

/// One band: its filter and its running sum of squares.
#[derive(Debug, Clone)]
struct Band<const L: usize> {
    index: usize,
    filter: [Biquad<L>; 3],
    /// Samples (at the band's rate) discarded while it settles.
    settle: u64,
    /// Samples needed after settling for the band to be reported.
    needed: u64,
    /// The input rate is too low for this band.
    usable: bool,
    sum_sq: [f64; L],
    count: u64,
}

/// One rate of the bank: the bands computed at it and the low-pass that feeds
/// the next (half) rate.
#[derive(Debug, Clone)]
struct Stage<const L: usize> {
    bands: Vec<Band<L>>,
    anti_alias: [Biquad<L>; 2],
    samples: u64,
    keep_next: bool,
    since_flush: u32,
}

/// The bank: feed it one sample of `L` signals per input tick with
/// [`ThirdOctaveBank::push`]; read the band rms with [`ThirdOctaveBank::rms`].
/// No allocation after construction.
#[derive(Debug, Clone)]
pub struct ThirdOctaveBank<const L: usize> {
    stages: Vec<Stage<L>>,
    rate_hz: f64,
    samples: u64,
}

impl<const L: usize> ThirdOctaveBank<L> {
    /// A bank for signals sampled at `rate_hz` (Hz). A rate that is not a
    /// finite positive number gives a bank that reports every band as `None`.
    pub fn new(rate_hz: f64) -> Self {
        let rate_ok = rate_hz.is_finite() && rate_hz > 0.0;
        let rate = if rate_ok { rate_hz } else { 1.0 };
        // Each octave (three bands) at the highest rate rate/2^k that is at
        // least 10 × the octave's top edge (rate itself if it is lower).
        let stage_of = |i: usize| {
            let top = i + (N_BANDS - 1 - i) % 3;
            let ratio = rate / (MIN_RATE_RATIO * edges_hz(top).1);
            ratio.log2().floor().max(0.0) as usize
        };
        let n_stages = stage_of(0) + 1;
        let mut stages: Vec<Stage<L>> = (0..n_stages)
            .map(|k| {
                let fs = rate / 2f64.powi(k as i32);
                Stage {
                    bands: Vec::new(),
                    anti_alias: low_pass(AA_CORNER_FRACTION * fs, fs),
                    samples: 0,
                    keep_next: true,
                    since_flush: 0,
                }
            })
            .collect();
        for i in 0..N_BANDS {
            let k = stage_of(i);
            let fs = rate / 2f64.powi(k as i32);
            let (lo, hi) = edges_hz(i);
            let f0 = centre_hz(i);
            let usable = rate_ok && hi < MAX_EDGE_FRACTION * fs;
            let filter = if usable {
                band_pass(lo, hi, fs)
            } else {
                band_pass(0.1 * fs, 0.2 * fs, fs)
            };
            stages[k].bands.push(Band {
                index: i,
                filter,
                settle: (SETTLE_PERIODS * fs / f0).ceil() as u64,
                needed: (MEASURE_PERIODS * fs / f0).ceil() as u64,
                usable,
                sum_sq: [0.0; L],
                count: 0,
            });
        }
        ThirdOctaveBank {
            stages,
            rate_hz,
            samples: 0,
        }
    }

    /// Input rate (Hz).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Input samples pushed so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// One input sample of every signal (any unit; the rms is in the same unit).
    #[inline]
    pub fn push(&mut self, x: [f64; L]) {
        self.samples += 1;
        let mut x = x;
        let n = self.stages.len();
        for (k, st) in self.stages.iter_mut().enumerate() {
            st.samples += 1;
            for b in st.bands.iter_mut() {
                let mut y = x;
                for q in b.filter.iter_mut() {
                    q.run(&mut y);
                }
                if st.samples > b.settle {
                    for j in 0..L {
                        b.sum_sq[j] += y[j] * y[j];
                    }
                    b.count += 1;
                }
            }
            st.since_flush += 1;
            if st.since_flush >= FLUSH_EVERY {
                st.since_flush = 0;
                for q in st.anti_alias.iter_mut() {
                    q.flush_tiny();
                }
                for b in st.bands.iter_mut() {
                    for q in b.filter.iter_mut() {
                        q.flush_tiny();
                    }
                }
            }
            if k + 1 == n {
                break;
            }
            for q in st.anti_alias.iter_mut() {
                q.run(&mut x);
            }
            let keep = st.keep_next;
            st.keep_next = !keep;
            if !keep {
                break;
            }
        }
    }

    /// Band rms per band (index 0 = 0.01 Hz) and signal, in the input's unit;
    /// `None` where the band has not settled and gathered
    /// [`MEASURE_PERIODS`] periods, or the input rate is too low for it.
    pub fn rms(&self) -> Vec<[Option<f64>; L]> {
        let mut out = vec![[None; L]; N_BANDS];
        for st in &self.stages {
            for b in &st.bands {
                if b.usable && b.count >= b.needed && b.count > 0 {
                    out[b.index] =
                        std::array::from_fn(|j| Some((b.sum_sq[j] / b.count as f64).sqrt()));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn db(a: f64, b: f64) -> f64 {
        20.0 * (a / b).log10()
    }

    #[test]
    fn bands_and_limits() {
        assert!((centre_hz(0) - 0.01).abs() < 1e-15);
        assert!((centre_hz(20) - 1.0).abs() < 1e-12);
        assert!((centre_hz(40) - 100.0).abs() < 1e-9);
        let (lo, hi) = edges_hz(20);
        assert!((hi / lo - 10f64.powf(0.1)).abs() < 1e-12);
        assert_eq!(iss_limit_ug(0.05), 1.6);
        assert!((iss_limit_ug(1.0) - 16.0).abs() < 1e-12);
        assert!((iss_limit_ug(0.1) - 1.6).abs() < 1e-12);
    }

    /// A sine of amplitude A at a band centre reads A/√2 in its band (within
    /// 0.2 dB, the multirate chain in front of it included; measured ≤ 0.04 dB)
    /// and at least 30 dB less two bands away (measured ≈ 37 dB).
    #[test]
    fn sine_at_a_centre_reads_its_rms_in_its_band_only() {
        let rate = 5000.0;
        for &i in &[40usize, 33, 25, 21, 12, 2] {
            let f = centre_hz(i);
            let amp = 0.7;
            let mut bank = ThirdOctaveBank::<1>::new(rate);
            // Long enough for the band two below to settle and measure too.
            let n = (35.0 / f * rate) as u64;
            for k in 0..n {
                let t = k as f64 / rate;
                bank.push([amp * (2.0 * std::f64::consts::PI * f * t).sin()]);
            }
            let r = bank.rms();
            let own = r[i][0].expect("resolved");
            let want = amp / 2f64.sqrt();
            assert!(db(own, want).abs() < 0.2, "band {f} Hz: {own} vs {want}");
            for j in [i.checked_sub(2), Some(i + 2).filter(|j| *j < N_BANDS)]
                .into_iter()
                .flatten()
            {
                let other = r[j][0].expect("the band two away is resolved");
                assert!(
                    db(other, want) < -30.0,
                    "band {} Hz reads {other} for a sine at {f} Hz",
                    centre_hz(j)
                );
            }
        }
    }

    /// A band that has not had settling plus ten periods is None; a signal
    /// that dies out leaves no subnormal numbers behind (and reads 0).
    #[test]
    fn short_windows_are_unresolved() {
        let rate = 1000.0;
        let mut bank = ThirdOctaveBank::<2>::new(rate);
        for k in 0..(21 * 1000) {
            bank.push([if k == 0 { 1.0 } else { 0.0 }, 0.0]);
        }
        let r = bank.rms();
        // 21 s holds settling plus ten periods from 1 Hz up (0.79 Hz needs 25 s).
        for (i, band) in r.iter().enumerate() {
            let f = centre_hz(i);
            assert_eq!(band[0].is_some(), f > 0.9, "{f} Hz");
            if let Some(v) = band[1] {
                assert_eq!(v, 0.0);
            }
        }
        for st in &bank.stages {
            let sections = st
                .anti_alias
                .iter()
                .chain(st.bands.iter().flat_map(|b| b.filter.iter()));
            for q in sections {
                assert!(q.s1.iter().chain(q.s2.iter()).all(|v| !v.is_subnormal()));
            }
        }
        assert!(ThirdOctaveBank::<1>::new(f64::NAN)
            .rms()
            .iter()
            .all(|b| b[0].is_none()));
        // At 100 Hz input the top bands cannot be measured.
        let mut low = ThirdOctaveBank::<1>::new(100.0);
        for k in 0..100_000u64 {
            low.push([(k as f64 * 0.37).sin()]);
        }
        let r = low.rms();
        assert!(r[40][0].is_none() && r[30][0].is_some());
    }

    /// Deterministic white noise (xorshift + Box–Muller) of one-sided density
    /// S reads ≈ S·√(1.047·B) in every band with enough samples to average
    /// (within 5 %, 2 % on the mean over the bands).
    #[test]
    fn white_noise_reads_density_times_root_bandwidth() {
        let rate = 5000.0;
        let density = 3.0e-3; // units/√Hz
        let sigma = density * (rate / 2.0f64).sqrt();
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut bank = ThirdOctaveBank::<1>::new(rate);
        let seconds = 400.0;
        let n = (seconds * rate) as u64;
        for _ in 0..n / 2 {
            let (u1, u2) = (uniform(), uniform());
            let r = (-2.0 * u1.ln()).sqrt();
            let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
            bank.push([sigma * r * c]);
            bank.push([sigma * r * s]);
        }
        let r = bank.rms();
        let enbw = (std::f64::consts::PI / 6.0) / (std::f64::consts::PI / 6.0).sin();
        let mut ratios = Vec::new();
        for (i, band) in r.iter().enumerate() {
            let (lo, hi) = edges_hz(i);
            // Enough bandwidth × time for a 1σ error of ≲ 1.5 % in rms.
            if (hi - lo) * seconds < 1000.0 {
                continue;
            }
            let v = band[0].expect("resolved");
            let want = density * (enbw * (hi - lo)).sqrt();
            let ratio = v / want;
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "{} Hz: {v} vs {want}",
                centre_hz(i)
            );
            // Against the nominal bandwidth: the 2.3 % of the noise bandwidth.
            assert!((v / (density * (hi - lo).sqrt()) - 1.0).abs() < 0.07);
            ratios.push(ratio);
        }
        assert!(ratios.len() >= 10, "{} bands checked", ratios.len());
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        assert!((mean - 1.0).abs() < 0.02, "mean ratio {mean}");
    }

    #[test]
    fn deterministic() {
        let run = || {
            let mut b = ThirdOctaveBank::<1>::new(2000.0);
            for k in 0..50_000u64 {
                b.push([(k as f64 * 0.01).sin() + (k as f64 * 0.3).cos()]);
            }
            b.rms()
        };
        assert_eq!(run(), run());
    }
}
