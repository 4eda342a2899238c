//! Single-sided amplitude spectrum of a sampled real signal, used for the
//! Figure 13 style plots (acceleration / gap spectra of a run).
//!
//! The scaling is chosen so that a pure sine of amplitude `A` that falls on a
//! bin shows a peak of `A`, which makes the plots readable in the signal's own
//! unit (e.g. m/s²) rather than in a power density.
//!
//! [`third_octave`] is the streaming counterpart for long runs: ⅓-octave band
//! rms against the ISS limit, without storing the run.

pub mod third_octave;

use rustfft::{num_complex::Complex, FftPlanner};

/// Single-sided amplitude spectrum of a real signal sampled every `dt_s` seconds:
/// removes the mean, applies a Hann window, FFT (rustfft), and scales so that a
/// sine of amplitude A shows a peak of ≈ A (divide by the window's coherent gain).
/// Returns (frequencies in Hz, amplitudes in the signal's unit), bins 0..=n/2.
/// Empty input or dt_s <= 0 returns two empty vectors. Never panics, never NaN for finite input.
///
/// A non-finite `dt_s` is treated like `dt_s <= 0` (no meaningful frequency
/// axis exists). Non-finite samples do not panic but poison the result, as any
/// FFT would.
pub fn amplitude_spectrum(signal: &[f64], dt_s: f64) -> (Vec<f64>, Vec<f64>) {
    let n = signal.len();
    // NaN is not finite, so this also rejects a NaN step.
    if n == 0 || !dt_s.is_finite() || dt_s <= 0.0 {
        return (Vec::new(), Vec::new());
    }

    let n_bins = n / 2 + 1;
    let df_hz = 1.0 / (n as f64 * dt_s);
    let freqs_hz: Vec<f64> = (0..n_bins).map(|k| k as f64 * df_hz).collect();

    // Normalising by the largest magnitude keeps the mean and FFT sums far from
    // overflow, so huge-but-finite inputs cannot turn into inf - inf = NaN.
    let scale = signal
        .iter()
        .fold(0.0_f64, |m, v| if v.abs() > m { v.abs() } else { m });
    // A periodic Hann window of length 1 is a single zero, so there is nothing
    // to analyse; an all-zero signal has an all-zero spectrum.
    if n == 1 || scale == 0.0 {
        return (freqs_hz, vec![0.0; n_bins]);
    }
    if !scale.is_finite() {
        // Infinite or NaN samples: no panic, but the spectrum is meaningless.
        return (freqs_hz, vec![f64::NAN; n_bins]);
    }

    // Mean of the normalised samples: all terms are in [-1, 1], no overflow.
    let mean = signal.iter().map(|v| v / scale).sum::<f64>() / n as f64;

    // The periodic Hann (denominator n, not n-1) is the DFT-even form; it has
    // exactly 0.5 coherent gain and no leakage for on-bin sines.
    let two_pi_over_n = 2.0 * std::f64::consts::PI / n as f64;
    let mut window_sum = 0.0;
    let mut buf: Vec<Complex<f64>> = signal
        .iter()
        .enumerate()
        .map(|(k, v)| {
            let w = 0.5 * (1.0 - (two_pi_over_n * k as f64).cos());
            window_sum += w;
            Complex::new((v / scale - mean) * w, 0.0)
        })
        .collect();

    let mut planner = FftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n);
    fft.process(&mut buf);

    // Single-sided: energy of the negative frequencies is folded onto the
    // positive ones (factor 2), except for DC and (for even n) Nyquist, which
    // have no mirror image.
    let amps: Vec<f64> = buf
        .iter()
        .take(n_bins)
        .enumerate()
        .map(|(k, c)| {
            let fold = if k == 0 || 2 * k == n { 1.0 } else { 2.0 };
            fold * c.norm() / window_sum * scale
        })
        .collect();

    (freqs_hz, amps)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(amp: f64, f_hz: f64, fs_hz: f64, duration_s: f64) -> Vec<f64> {
        let n = (fs_hz * duration_s).round() as usize;
        (0..n)
            .map(|k| amp * (2.0 * std::f64::consts::PI * f_hz * k as f64 / fs_hz).sin())
            .collect()
    }

    fn argmax(v: &[f64]) -> usize {
        v.iter()
            .enumerate()
            .fold(
                (0, f64::MIN),
                |(bi, bv), (i, &x)| {
                    if x > bv {
                        (i, x)
                    } else {
                        (bi, bv)
                    }
                },
            )
            .0
    }

    #[test]
    fn sine_peak_amplitude_and_frequency() {
        let s = sine(0.3, 5.0, 1000.0, 10.0);
        let (f, a) = amplitude_spectrum(&s, 1e-3);
        assert_eq!(f.len(), s.len() / 2 + 1);
        assert_eq!(a.len(), f.len());
        let i = argmax(&a);
        assert!((f[i] - 5.0).abs() < 1e-9, "peak at {} Hz", f[i]);
        assert!((a[i] - 0.3).abs() / 0.3 < 0.02, "peak amplitude {}", a[i]);
        assert!(a.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn offset_is_removed() {
        let s: Vec<f64> = sine(1.0, 20.0, 500.0, 2.0)
            .iter()
            .map(|v| v + 100.0)
            .collect();
        let (_, a) = amplitude_spectrum(&s, 1.0 / 500.0);
        assert!(a[0] < 1e-9, "DC bin {}", a[0]);
    }

    #[test]
    fn odd_length_and_frequency_axis() {
        let (f, a) = amplitude_spectrum(&[1.0, -2.0, 3.0, 0.5, 2.0], 0.1);
        assert_eq!(f.len(), 3);
        assert_eq!(a.len(), 3);
        assert!((f[1] - 2.0).abs() < 1e-12); // 1 / (5 * 0.1 s)
        assert!(a.iter().all(|v| v.is_finite() && *v >= 0.0));
    }

    #[test]
    fn empty_and_bad_dt_give_empty() {
        assert_eq!(amplitude_spectrum(&[], 1e-3), (vec![], vec![]));
        assert_eq!(amplitude_spectrum(&[1.0, 2.0], 0.0), (vec![], vec![]));
        assert_eq!(amplitude_spectrum(&[1.0, 2.0], -1.0), (vec![], vec![]));
        assert_eq!(amplitude_spectrum(&[1.0, 2.0], f64::NAN), (vec![], vec![]));
    }

    #[test]
    fn degenerate_inputs_do_not_panic_or_nan() {
        let (f, a) = amplitude_spectrum(&[3.0], 1e-3);
        assert_eq!((f, a), (vec![0.0], vec![0.0]));
        let (_, a) = amplitude_spectrum(&[0.0; 16], 1e-3);
        assert!(a.iter().all(|v| *v == 0.0));
        let (_, a) = amplitude_spectrum(&[f64::MAX, -f64::MAX, f64::MAX, -f64::MAX], 1e-3);
        assert!(a.iter().all(|v| !v.is_nan()));
        let (_, a) = amplitude_spectrum(&[5e-324, 0.0, 5e-324, 0.0], 1e-3);
        assert!(a.iter().all(|v| v.is_finite()));
        // Non-finite samples must not panic; the values are unspecified.
        let _ = amplitude_spectrum(&[1.0, f64::NAN, f64::INFINITY], 1e-3);
    }
}
