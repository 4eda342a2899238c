//! Gain, phase and delay margins of each loop: the closed loop of
//! [`super::tick_map`] opened at the plant's wrench input of one DOF (the
//! other five closed, "loop at a time"), its frequency response on the unit
//! circle, and where it crosses |L| = 1 and the negative real axis.
//!
//! The response is one dense complex LU solve of (zI − A) per frequency, for
//! all six loops at once (the MIMO response G, then each loop with the
//! others closed). A Hessenberg reduction would make each frequency O(n²),
//! but it is not accurate enough here: the loop's resolvent near z = 1
//! reaches ≈ 1e13 (the tick map's transient growth), and an orthogonal
//! reduction's ε·‖A‖ error then drew a notch to |L| = 4 at 0.58 mHz into a
//! loop whose dense solve reads a smooth |L| = 1152 (and whose eigenvalues
//! stay stable at a third of the gain).

use nalgebra::{Complex, DMatrix};
use serde::Serialize;

use super::OpenLoops;

/// The margins the issue asks of every loop (classical: the gain may double
/// or halve, the phase may lag 30° more).
pub const MIN_GAIN_MARGIN_DB: f64 = 6.0;
pub const MIN_PHASE_MARGIN_DEG: f64 = 30.0;

/// Lowest frequency of the scan (Hz): below the slowest closed-loop poles
/// (time constants up to ≈ 3000 s) and the 0.01 Hz centring loop.
const F_MIN_HZ: f64 = 1e-5;
/// Scan points per decade (a 10 % step), before each crossing is refined.
const PER_DECADE: f64 = 25.0;
/// Most regula falsi (Illinois) steps on log f per crossing, and the width
/// in log f at which it stops.
const REFINE_STEPS: usize = 60;
const REFINE_TOL: f64 = 1e-10;

/// The margins of one loop, L = −(command computed)/(command applied).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct LoopMargins {
    /// How far the loop gain may rise before instability (dB): −20·log|L|
    /// where L crosses the negative real axis inside the unit circle.
    /// `None`: it never does.
    pub gain_margin_up_db: Option<f64>,
    /// How far the loop gain may fall (dB): 20·log|L| where L crosses the
    /// negative real axis outside the unit circle. `None`: it never does.
    pub gain_margin_down_db: Option<f64>,
    /// Where the two are (Hz): the phase crossovers that set them.
    pub gain_margin_up_hz: Option<f64>,
    pub gain_margin_down_hz: Option<f64>,
    /// The smaller of the two (`None`: the gain may change by any factor).
    pub gain_margin_db: Option<f64>,
    /// Smallest 180° − |arg L| where |L| = 1 (degrees), and where (Hz).
    /// `None`: |L| never crosses 1.
    pub phase_margin_deg: Option<f64>,
    pub gain_crossover_hz: Option<f64>,
    /// Smallest extra delay that would close a phase margin (s): the phase
    /// margin over its crossover angular frequency, least over crossovers.
    pub delay_margin_s: Option<f64>,
    /// Least |1 + L| over the scan: the distance to the critical point
    /// (1/peak sensitivity).
    pub modulus_margin: f64,
}

impl LoopMargins {
    /// Whether these margins meet [`MIN_GAIN_MARGIN_DB`] and
    /// [`MIN_PHASE_MARGIN_DEG`].
    pub fn met(&self) -> bool {
        self.gain_margin_db.is_none_or(|g| g >= MIN_GAIN_MARGIN_DB)
            && self
                .phase_margin_deg
                .is_none_or(|p| p >= MIN_PHASE_MARGIN_DEG)
    }

    /// Each margin the smaller of the two (for the worst over centring
    /// weights; `None` is an infinite margin).
    pub fn least(&self, other: &LoopMargins) -> LoopMargins {
        let min = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(x), Some(y)) => Some(x.min(y)),
            (x, None) => x,
            (None, y) => y,
        };
        // The frequency of the smaller margin of the two.
        let first = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => a <= b,
            (a, _) => a.is_some(),
        };
        let pick = |mine: bool, a: Option<f64>, b: Option<f64>| if mine { a } else { b };
        let phase_first = first(self.phase_margin_deg, other.phase_margin_deg);
        LoopMargins {
            gain_margin_up_hz: pick(
                first(self.gain_margin_up_db, other.gain_margin_up_db),
                self.gain_margin_up_hz,
                other.gain_margin_up_hz,
            ),
            gain_margin_down_hz: pick(
                first(self.gain_margin_down_db, other.gain_margin_down_db),
                self.gain_margin_down_hz,
                other.gain_margin_down_hz,
            ),
            gain_margin_up_db: min(self.gain_margin_up_db, other.gain_margin_up_db),
            gain_margin_down_db: min(self.gain_margin_down_db, other.gain_margin_down_db),
            gain_margin_db: min(self.gain_margin_db, other.gain_margin_db),
            phase_margin_deg: min(self.phase_margin_deg, other.phase_margin_deg),
            gain_crossover_hz: pick(phase_first, self.gain_crossover_hz, other.gain_crossover_hz),
            delay_margin_s: min(self.delay_margin_s, other.delay_margin_s),
            modulus_margin: self.modulus_margin.min(other.modulus_margin),
        }
    }
}

type C64 = Complex<f64>;

/// The loops' frequency response.
struct Response<'a> {
    a: &'a DMatrix<f64>,
    b: DMatrix<C64>,
    c: DMatrix<C64>,
    dt: f64,
}

impl<'a> Response<'a> {
    fn new(ol: &'a OpenLoops, dt: f64) -> Self {
        let cplx = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
        Response {
            a: &ol.a,
            b: cplx(&ol.b),
            c: cplx(&ol.c),
            dt,
        }
    }

    /// Every loop's L at `f_hz`, each with the other loops closed
    /// (L_i = −(G_ii + G_ir·(I − G_rr)⁻¹·G_ri) for G = C(zI − A)⁻¹B, the
    /// loops closed by u = y); infinite where z is a pole.
    fn at(&self, f_hz: f64) -> Vec<C64> {
        let m = self.b.ncols();
        let inf = vec![Complex::new(f64::INFINITY, 0.0); m];
        let z = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * f_hz * self.dt);
        let n = self.a.nrows();
        let shifted = DMatrix::<C64>::from_fn(n, n, |i, j| {
            let d = if i == j { z } else { Complex::new(0.0, 0.0) };
            d - self.a[(i, j)]
        });
        let Some(x) = shifted.lu().solve(&self.b) else {
            return inf;
        };
        let g = &self.c * x;
        (0..m)
            .map(|i| {
                let rest: Vec<usize> = (0..m).filter(|&k| k != i).collect();
                if rest.is_empty() {
                    return -g[(i, i)];
                }
                let r = rest.len();
                let closed = DMatrix::<C64>::from_fn(r, r, |p, q| {
                    let id = if p == q { 1.0 } else { 0.0 };
                    Complex::new(id, 0.0) - g[(rest[p], rest[q])]
                });
                let g_ri = DMatrix::<C64>::from_fn(r, 1, |p, _| g[(rest[p], i)]);
                match closed.lu().solve(&g_ri) {
                    Some(u) => {
                        let back: C64 = (0..r).map(|p| g[(i, rest[p])] * u[p]).sum();
                        -(g[(i, i)] + back)
                    }
                    None => Complex::new(f64::INFINITY, 0.0),
                }
            })
            .collect()
    }
}

/// Every loop's L (with the others closed) at each frequency of `f_hz`,
/// z = e^(j2πf·dt), `ol` sampled every `dt` s: one row per frequency.
pub fn frequency_response(ol: &OpenLoops, dt: f64, f_hz: &[f64]) -> Vec<Vec<C64>> {
    let r = Response::new(ol, dt);
    f_hz.iter().map(|&f| r.at(f)).collect()
}

/// The margins of every loop of `ol` (one per input), sampled every `dt` s.
pub fn loop_margins(ol: &OpenLoops, dt: f64) -> Vec<LoopMargins> {
    let r = Response::new(ol, dt);
    let loops = ol.b.ncols();
    let f_max = 0.5 / dt;
    let decades = (f_max / F_MIN_HZ).log10();
    let points = (decades * PER_DECADE).ceil() as usize + 1;
    let freq = |k: usize| F_MIN_HZ * 10f64.powf(decades * k as f64 / (points - 1) as f64);
    let scan: Vec<(f64, Vec<C64>)> = (0..points).map(|k| (freq(k), r.at(freq(k)))).collect();
    (0..loops)
        .map(|i| {
            let curve: Vec<(f64, C64)> = scan.iter().map(|(f, l)| (*f, l[i])).collect();
            margins_of(&curve, &mut |f| r.at(f)[i])
        })
        .collect()
}

/// The margins of one loop from its response scanned on `curve` (ascending
/// frequency, ending at Nyquist), each crossing refined with `at`.
fn margins_of(curve: &[(f64, C64)], at: &mut impl FnMut(f64) -> C64) -> LoopMargins {
    let mut out = LoopMargins {
        gain_margin_up_db: None,
        gain_margin_down_db: None,
        gain_margin_up_hz: None,
        gain_margin_down_hz: None,
        gain_margin_db: None,
        phase_margin_deg: None,
        gain_crossover_hz: None,
        delay_margin_s: None,
        modulus_margin: f64::INFINITY,
    };
    // A phase crossover at f where L = l: a margin up or down.
    let gain_margin = |out: &mut LoopMargins, f: f64, l: C64| {
        let db = 20.0 * l.norm().log10();
        let (margin, at) = if db < 0.0 {
            (&mut out.gain_margin_up_db, &mut out.gain_margin_up_hz)
        } else {
            (&mut out.gain_margin_down_db, &mut out.gain_margin_down_hz)
        };
        if margin.is_none_or(|m| db.abs() < m) {
            *margin = Some(db.abs());
            *at = Some(f);
        }
    };
    let log_gain = |l: C64| l.norm().ln();
    // sin(arg L): bounded, and zero where L is real.
    let sin_arg = |l: C64| l.im / l.norm();
    for w in curve.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        out.modulus_margin = out.modulus_margin.min((lo.1 + 1.0).norm());
        if !(lo.1.norm().is_finite() && hi.1.norm().is_finite()) {
            continue;
        }
        // |L| = 1 between the two: a phase margin.
        if log_gain(lo.1).signum() != log_gain(hi.1).signum() {
            let (f, l) = refine(lo, hi, at, log_gain);
            if (l.norm() - 1.0).abs() < 1e-6 {
                let pm = 180.0 - l.arg().abs().to_degrees();
                if out.phase_margin_deg.is_none_or(|p| pm < p) {
                    out.phase_margin_deg = Some(pm);
                    out.gain_crossover_hz = Some(f);
                }
                let dm = pm.to_radians() / (2.0 * std::f64::consts::PI * f);
                out.delay_margin_s = Some(out.delay_margin_s.map_or(dm, |d| d.min(dm)));
                out.modulus_margin = out.modulus_margin.min((l + 1.0).norm());
            }
        }
        // L crosses the real axis on its negative side: a gain margin. A
        // sign change through a pole (L unbounded) is not a crossing.
        if sin_arg(lo.1).signum() != sin_arg(hi.1).signum() && (lo.1.re < 0.0 || hi.1.re < 0.0) {
            let (f, l) = refine(lo, hi, at, sin_arg);
            if l.re < 0.0 && l.norm().is_finite() && sin_arg(l).abs() < 1e-6 {
                gain_margin(&mut out, f, l);
                out.modulus_margin = out.modulus_margin.min((l + 1.0).norm());
            }
        }
    }
    // At Nyquist (z = −1) L is real: negative there is a crossing the sign
    // test above may miss (its imaginary part is rounding).
    if let Some(&(f_nyquist, nyquist)) = curve.last() {
        out.modulus_margin = out.modulus_margin.min((nyquist + 1.0).norm());
        if nyquist.re < 0.0 && nyquist.norm().is_finite() {
            gain_margin(&mut out, f_nyquist, nyquist);
        }
    }
    out.gain_margin_db = match (out.gain_margin_up_db, out.gain_margin_down_db) {
        (Some(u), Some(d)) => Some(u.min(d)),
        (u, None) => u,
        (None, d) => d,
    };
    out
}

/// The point between `lo` and `hi` (frequency, L) where `g(L)` changes
/// sign: regula falsi on log f with the Illinois correction (a few steps
/// for a smooth crossing; one that does not converge ends at the bracket
/// end nearer zero, which the caller's check then refuses).
fn refine(
    lo: (f64, C64),
    hi: (f64, C64),
    at: &mut impl FnMut(f64) -> C64,
    g: impl Fn(C64) -> f64,
) -> (f64, C64) {
    let (mut xa, mut ga, mut la) = (lo.0.ln(), g(lo.1), lo.1);
    let (mut xb, mut gb, mut lb) = (hi.0.ln(), g(hi.1), hi.1);
    let mut kept = 0i8;
    for _ in 0..REFINE_STEPS {
        if (xb - xa).abs() < REFINE_TOL {
            break;
        }
        let mut x = (xa * gb - xb * ga) / (gb - ga);
        if !x.is_finite() || x <= xa.min(xb) || x >= xa.max(xb) {
            x = 0.5 * (xa + xb);
        }
        let l = at(x.exp());
        let gx = g(l);
        if gx == 0.0 {
            return (x.exp(), l);
        }
        if gx.signum() == gb.signum() {
            (xb, gb, lb) = (x, gx, l);
            if kept == -1 {
                ga *= 0.5;
            }
            kept = -1;
        } else {
            (xa, ga, la) = (x, gx, l);
            if kept == 1 {
                gb *= 0.5;
            }
            kept = 1;
        }
    }
    if g(la).abs() <= g(lb).abs() {
        (xa.exp(), la)
    } else {
        (xb.exp(), lb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-state loop with a hand-computed response: the plant
    /// x⁺ = a·x + u and the controller y = −k·x, so L(z) = k/(z − a).
    fn first_order(a: f64, k: f64) -> OpenLoops {
        OpenLoops {
            a: DMatrix::from_element(1, 1, a),
            b: DMatrix::from_element(1, 1, 1.0),
            c: DMatrix::from_element(1, 1, -k),
        }
    }

    #[test]
    fn a_first_order_loop_has_its_hand_computed_margins() {
        // L(z) = k/(z − a) is real and negative at z = −1 only:
        // L(−1) = −k/(1 + a), so the gain may rise by (1 + a)/k.
        let (a, k, dt) = (0.5, 0.3, 1e-3);
        let m = loop_margins(&first_order(a, k), dt)[0];
        let up = 20.0 * ((1.0 + a) / k).log10();
        let got = m.gain_margin_up_db.expect("a phase crossover at Nyquist");
        assert!((got - up).abs() < 1e-3, "{got} vs {up}");
        // |L| < 1 everywhere (k < 1 − a): no gain crossover, no phase margin.
        assert_eq!(m.phase_margin_deg, None);
        assert!(m.met());
        // Raise k past 1 − a: |L| = 1 where |z − a| = k, i.e.
        // cos θ = (1 + a² − k²)/(2a); the phase margin is 180° − |arg L|.
        let k = 0.8;
        let m = loop_margins(&first_order(a, k), dt)[0];
        let theta = ((1.0 + a * a - k * k) / (2.0 * a)).acos();
        let z = Complex::from_polar(1.0, theta);
        let l = Complex::new(k, 0.0) / (z - a);
        let pm = 180.0 - l.arg().abs().to_degrees();
        let got = m.phase_margin_deg.expect("a gain crossover");
        assert!((got - pm).abs() < 1e-6, "{got} vs {pm}");
        let f = theta / (2.0 * std::f64::consts::PI * dt);
        assert!((m.gain_crossover_hz.unwrap() / f - 1.0).abs() < 1e-6);
        let dm = pm.to_radians() / (2.0 * std::f64::consts::PI * f);
        assert!((m.delay_margin_s.unwrap() / dm - 1.0).abs() < 1e-6);
        // |1 + L| is least at Nyquist here: |1 − k/(1 + a)|.
        assert!((m.modulus_margin - (1.0 - k / (1.0 + a))).abs() < 1e-3);
    }

    #[test]
    fn a_loop_near_its_limit_fails_the_margins() {
        // k = 1.4 with a = 0.5: L(−1) = −0.933, a gain margin of 0.6 dB.
        let m = loop_margins(&first_order(0.5, 1.4), 1e-3)[0];
        let g = m.gain_margin_db.unwrap();
        assert!((g - 20.0 * (1.5f64 / 1.4).log10()).abs() < 1e-3, "{g}");
        assert!(!m.met());
    }

    /// Loop at a time: loop 1 of a coupled pair, loop 2 closed, is the
    /// single loop of the system with loop 2 closed by hand.
    #[test]
    fn each_loop_is_measured_with_the_others_closed() {
        let a = DMatrix::from_row_slice(2, 2, &[0.5, 0.2, -0.3, 0.6]);
        let b = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        let c = DMatrix::from_row_slice(2, 2, &[-0.8, 0.05, 0.1, -0.4]);
        let both = OpenLoops {
            a: a.clone(),
            b: b.clone(),
            c: c.clone(),
        };
        let one = OpenLoops {
            a: &a + b.column(1) * c.row(1),
            b: b.columns(0, 1).into_owned(),
            c: c.rows(0, 1).into_owned(),
        };
        let f = [1.0, 37.0, 211.0, 499.0];
        let mimo = frequency_response(&both, 1e-3, &f);
        let siso = frequency_response(&one, 1e-3, &f);
        for (m, s) in mimo.iter().zip(&siso) {
            assert!((m[0] - s[0]).norm() < 1e-12 * s[0].norm(), "{m:?} vs {s:?}");
        }
        // Decoupled loops are each their own.
        let diag = first_order(0.5, 0.8);
        let l = frequency_response(&diag, 1e-3, &[100.0])[0][0];
        let z = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * 0.1);
        assert!((l - Complex::new(0.8, 0.0) / (z - 0.5)).norm() < 1e-12);
    }
}
