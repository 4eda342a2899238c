//! Base motion and direct disturbance as analytic signals of time, so the
//! integrator can evaluate position, velocity and acceleration exactly at every
//! Runge–Kutta stage.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One component of a signal. Displacement amplitudes are m (translations) or rad
/// (rotations); for the direct disturbance they are N.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Component {
    /// `A sin(2π f t + φ)`, faded in over the scenario's ramp from `start_s`
    /// (s, default 0: zero before it; the phase still counts from t = 0).
    /// Give either the displacement amplitude `amplitude` or the peak-to-peak
    /// acceleration `accel_pp` (m/s² or rad/s²), from which
    /// `A = accel_pp / (2 (2πf)²)`.
    Sine {
        #[serde(default)]
        amplitude: Option<f64>,
        #[serde(default)]
        accel_pp: Option<f64>,
        freq_hz: f64,
        #[serde(default)]
        phase_deg: f64,
        /// Left out when 0, so specs written before it serialise the same.
        #[serde(default, skip_serializing_if = "is_zero")]
        start_s: f64,
    },
    /// Logarithmic sweep `A sin(φ(t))` from `f_start_hz` to `f_end_hz` over
    /// `duration_s`, starting at `start_s`, faded in over the ramp.
    Chirp {
        amplitude: f64,
        f_start_hz: f64,
        f_end_hz: f64,
        duration_s: f64,
        #[serde(default)]
        start_s: f64,
    },
    /// A step of `amplitude` at `start_s`, smoothed by a raised cosine over `rise_s`
    /// (a real shaking table cannot jump).
    Step {
        amplitude: f64,
        start_s: f64,
        rise_s: f64,
    },
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Value, first and second time derivative.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    pub x: f64,
    pub v: f64,
    pub a: f64,
}

impl std::ops::AddAssign for Sample {
    fn add_assign(&mut self, o: Sample) {
        self.x += o.x;
        self.v += o.v;
        self.a += o.a;
    }
}

/// Raised-cosine fade-in over `ramp_s` starting at `start_s`: value and derivatives.
fn envelope(t: f64, start_s: f64, ramp_s: f64) -> Sample {
    let u = t - start_s;
    if u <= 0.0 {
        return Sample::default();
    }
    if ramp_s <= 0.0 || u >= ramp_s {
        return Sample {
            x: 1.0,
            v: 0.0,
            a: 0.0,
        };
    }
    let w = PI / ramp_s;
    Sample {
        x: 0.5 * (1.0 - (w * u).cos()),
        v: 0.5 * w * (w * u).sin(),
        a: 0.5 * w * w * (w * u).cos(),
    }
}

fn modulate(e: Sample, s: Sample) -> Sample {
    Sample {
        x: e.x * s.x,
        v: e.v * s.x + e.x * s.v,
        a: e.a * s.x + 2.0 * e.v * s.v + e.x * s.a,
    }
}

/// Why a component is not a valid signal (the field and the reason).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct SignalError {
    pub field: &'static str,
    pub reason: String,
}

/// The largest magnitudes a [`Component`] reaches, before its fade-in:
/// what a scenario's physical bounds are checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peaks {
    /// |x| (m, rad, or N for the direct disturbance).
    pub value: f64,
    /// |ẍ| (m/s², rad/s²).
    pub accel: f64,
    /// The highest frequency it holds (Hz); 0 for a step.
    pub freq_hz: f64,
}

impl Component {
    /// [`Peaks`] of a component that [`Component::validate`] passed.
    pub fn peaks(&self) -> Peaks {
        match *self {
            Component::Sine {
                amplitude,
                accel_pp,
                freq_hz,
                ..
            } => {
                let w = 2.0 * PI * freq_hz;
                let amp = amplitude.unwrap_or_else(|| accel_pp.unwrap_or(0.0) / (2.0 * w * w));
                Peaks {
                    value: amp.abs(),
                    accel: amp.abs() * w * w,
                    freq_hz,
                }
            }
            // |ẍ| ≤ A(φ̇² + |φ̈|), φ̈ = φ̇·ln(f1/f0)/T (see `eval`).
            Component::Chirp {
                amplitude,
                f_start_hz,
                f_end_hz,
                duration_s,
                ..
            } => {
                let f = f_start_hz.max(f_end_hz);
                let w = 2.0 * PI * f;
                let sweep = (f_end_hz / f_start_hz).ln().abs() / duration_s;
                Peaks {
                    value: amplitude.abs(),
                    accel: amplitude.abs() * (w * w + w * sweep),
                    freq_hz: f,
                }
            }
            // A/2·(1 − cos(πu/T)): ẍ peaks at A/2·(π/T)².
            Component::Step {
                amplitude, rise_s, ..
            } => Peaks {
                value: amplitude.abs(),
                accel: 0.5 * amplitude.abs() * (PI / rise_s).powi(2),
                freq_hz: 0.0,
            },
        }
    }
}

impl Component {
    /// Check the parameters; a signal that passes never produces NaN.
    pub fn validate(&self) -> Result<(), SignalError> {
        let bad = |field: &'static str, reason: &str| {
            Err(SignalError {
                field,
                reason: reason.to_string(),
            })
        };
        match *self {
            Component::Sine {
                amplitude,
                accel_pp,
                freq_hz,
                phase_deg,
                start_s,
            } => {
                if !(freq_hz.is_finite() && freq_hz > 0.0) {
                    return bad("freq_hz", "must be a finite number > 0");
                }
                if !(start_s.is_finite() && start_s >= 0.0) {
                    return bad("start_s", "must be a finite number ≥ 0");
                }
                if !phase_deg.is_finite() {
                    return bad("phase_deg", "must be finite");
                }
                match (amplitude, accel_pp) {
                    (Some(a), None) if a.is_finite() => Ok(()),
                    (None, Some(a)) if a.is_finite() && a >= 0.0 => Ok(()),
                    (Some(_), Some(_)) => bad("amplitude", "give amplitude or accel_pp, not both"),
                    (None, None) => bad("amplitude", "give amplitude or accel_pp"),
                    (Some(_), None) => bad("amplitude", "must be finite"),
                    (None, Some(_)) => bad("accel_pp", "must be a finite number ≥ 0"),
                }
            }
            Component::Chirp {
                amplitude,
                f_start_hz,
                f_end_hz,
                duration_s,
                start_s,
            } => {
                if !amplitude.is_finite() {
                    return bad("amplitude", "must be finite");
                }
                if !(f_start_hz.is_finite() && f_start_hz > 0.0) {
                    return bad("f_start_hz", "must be a finite number > 0");
                }
                if !(f_end_hz.is_finite() && f_end_hz > 0.0) {
                    return bad("f_end_hz", "must be a finite number > 0");
                }
                if !(duration_s.is_finite() && duration_s > 0.0) {
                    return bad("duration_s", "must be a finite number > 0");
                }
                if !(start_s.is_finite() && start_s >= 0.0) {
                    return bad("start_s", "must be a finite number ≥ 0");
                }
                Ok(())
            }
            Component::Step {
                amplitude,
                start_s,
                rise_s,
            } => {
                if !amplitude.is_finite() {
                    return bad("amplitude", "must be finite");
                }
                if !(start_s.is_finite() && start_s >= 0.0) {
                    return bad("start_s", "must be a finite number ≥ 0");
                }
                if !(rise_s.is_finite() && rise_s > 0.0) {
                    return bad("rise_s", "must be a finite number > 0");
                }
                Ok(())
            }
        }
    }

    /// Evaluate at `t` (s) with the fade-in `ramp_s` (s).
    pub fn eval(&self, t: f64, ramp_s: f64) -> Sample {
        match *self {
            Component::Sine {
                amplitude,
                accel_pp,
                freq_hz,
                phase_deg,
                start_s,
            } => {
                let w = 2.0 * PI * freq_hz;
                let amp = amplitude.unwrap_or_else(|| accel_pp.unwrap_or(0.0) / (2.0 * w * w));
                let ph = w * t + phase_deg.to_radians();
                let (s, c) = ph.sin_cos();
                let raw = Sample {
                    x: amp * s,
                    v: amp * w * c,
                    a: -amp * w * w * s,
                };
                modulate(envelope(t, start_s, ramp_s), raw)
            }
            Component::Chirp {
                amplitude,
                f_start_hz,
                f_end_hz,
                duration_s,
                start_s,
            } => {
                let u = t - start_s;
                if u < 0.0 || u > duration_s {
                    return Sample::default();
                }
                // φ(u) = 2π f0 T / L (e^{L u / T} − 1), L = ln(f1/f0): f(u) = f0 e^{L u/T}.
                let l = (f_end_hz / f_start_hz).ln();
                let (phi, phid, phidd) = if l.abs() < 1e-12 {
                    (2.0 * PI * f_start_hz * u, 2.0 * PI * f_start_hz, 0.0)
                } else {
                    let g = (l * u / duration_s).exp();
                    let phid = 2.0 * PI * f_start_hz * g;
                    (
                        2.0 * PI * f_start_hz * duration_s / l * (g - 1.0),
                        phid,
                        phid * l / duration_s,
                    )
                };
                let (s, c) = phi.sin_cos();
                let raw = Sample {
                    x: amplitude * s,
                    v: amplitude * c * phid,
                    a: -amplitude * s * phid * phid + amplitude * c * phidd,
                };
                modulate(envelope(t, start_s, ramp_s), raw)
            }
            Component::Step {
                amplitude,
                start_s,
                rise_s,
            } => {
                let e = envelope(t, start_s, rise_s);
                Sample {
                    x: amplitude * e.x,
                    v: amplitude * e.v,
                    a: amplitude * e.a,
                }
            }
        }
    }
}

/// A sum of components.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
pub struct Signal {
    pub components: Vec<Component>,
}

impl Signal {
    #[inline]
    pub fn eval(&self, t: f64, ramp_s: f64) -> Sample {
        let mut s = Sample::default();
        for c in &self.components {
            s += c.eval(t, ramp_s);
        }
        s
    }

    pub fn is_zero(&self) -> bool {
        self.components.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(c: Component, ramp: f64, ts: &[f64]) {
        let h = 1e-6;
        for &t in ts {
            let s = c.eval(t, ramp);
            let v_num = (c.eval(t + h, ramp).x - c.eval(t - h, ramp).x) / (2.0 * h);
            let a_num = (c.eval(t + h, ramp).v - c.eval(t - h, ramp).v) / (2.0 * h);
            let sv = s.v.abs().max(1e-9);
            let sa = s.a.abs().max(1e-6);
            assert!(
                (v_num - s.v).abs() / sv < 1e-5,
                "{c:?} v at {t}: {v_num} vs {}",
                s.v
            );
            assert!(
                (a_num - s.a).abs() / sa < 1e-4,
                "{c:?} a at {t}: {a_num} vs {}",
                s.a
            );
        }
    }

    #[test]
    fn derivatives_are_consistent() {
        check_derivatives(
            Component::Sine {
                amplitude: Some(1e-3),
                accel_pp: None,
                freq_hz: 5.0,
                phase_deg: 30.0,
                start_s: 0.0,
            },
            2.0,
            &[0.5, 1.3, 3.1],
        );
        check_derivatives(
            Component::Sine {
                amplitude: Some(1e-3),
                accel_pp: None,
                freq_hz: 5.0,
                phase_deg: 30.0,
                start_s: 4.0,
            },
            2.0,
            &[4.5, 5.3, 7.1],
        );
        check_derivatives(
            Component::Chirp {
                amplitude: 1e-3,
                f_start_hz: 0.1,
                f_end_hz: 10.0,
                duration_s: 10.0,
                start_s: 0.0,
            },
            1.0,
            &[0.7, 2.0, 7.5],
        );
        check_derivatives(
            Component::Step {
                amplitude: 1e-3,
                start_s: 1.0,
                rise_s: 0.02,
            },
            0.0,
            &[1.005, 1.01, 1.017],
        );
    }

    #[test]
    fn a_sine_is_zero_before_its_start_and_faded_in_after_it() {
        let c = Component::Sine {
            amplitude: Some(1e-3),
            accel_pp: None,
            freq_hz: 5.0,
            phase_deg: 90.0,
            start_s: 10.0,
        };
        for t in [0.0, 3.0, 9.999] {
            assert_eq!(c.eval(t, 2.0), Sample::default(), "at {t}");
        }
        // Half-way up the 2 s raised cosine: half the amplitude; after the
        // ramp, the full sine with its phase counted from t = 0.
        let t = 11.0;
        let full = 1e-3 * (2.0 * PI * 5.0 * t + PI / 2.0).sin();
        assert!((c.eval(t, 2.0).x - 0.5 * full).abs() < 1e-15);
        let t = 12.3;
        let full = 1e-3 * (2.0 * PI * 5.0 * t + PI / 2.0).sin();
        assert!((c.eval(t, 2.0).x - full).abs() < 1e-15);
    }

    #[test]
    fn accel_pp_sets_the_peak_to_peak_acceleration() {
        let c = Component::Sine {
            amplitude: None,
            accel_pp: Some(1.0),
            freq_hz: 5.0,
            phase_deg: 0.0,
            start_s: 0.0,
        };
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for i in 0..2000 {
            let a = c.eval(10.0 + i as f64 * 1e-4, 1.0).a;
            lo = lo.min(a);
            hi = hi.max(a);
        }
        assert!((hi - lo - 1.0).abs() < 1e-3);
    }

    #[test]
    fn bad_components_are_refused() {
        let c = Component::Sine {
            amplitude: None,
            accel_pp: None,
            freq_hz: 1.0,
            phase_deg: 0.0,
            start_s: 0.0,
        };
        assert_eq!(c.validate().unwrap_err().field, "amplitude");
        let c = Component::Sine {
            amplitude: Some(1.0),
            accel_pp: None,
            freq_hz: 1.0,
            phase_deg: 0.0,
            start_s: -1.0,
        };
        assert_eq!(c.validate().unwrap_err().field, "start_s");
        let c = Component::Step {
            amplitude: 1.0,
            start_s: 0.0,
            rise_s: 0.0,
        };
        assert_eq!(c.validate().unwrap_err().field, "rise_s");
    }
}
