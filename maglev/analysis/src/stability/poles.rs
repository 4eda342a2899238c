//! The poles of a tick map over a span long enough for its transient to
//! pass: repeated squaring of the balanced map, and the eigenvalues of the
//! power.

use nalgebra::DMatrix;

use super::{balance, Pole, POWER_OF_TWO};

/// The largest |λ|^N of a tick map over the span its verdict needs
/// ([`poles_over_span`]), and that span (s): < 1 is stable.
pub fn radius_over_span(map: &DMatrix<f64>, dt: f64) -> (f64, f64) {
    let (poles, ticks) = poles_over_span(map, dt);
    (
        poles.first().map_or(0.0, |p| p.magnitude_over_span),
        ticks * dt,
    )
}

/// Longest span tried (2^24 ticks, 56 min at 5 kHz): see [`poles_over_span`].
const MAX_POWER_OF_TWO: u32 = 24;

/// Poles of a tick map, slowest first, and the ticks of the span they were
/// taken over.
///
/// The loop is far from normal: a tick map's power grows by up to 1e13
/// (unscaled states) before it decays, and while it is that large its
/// eigenvalues are rounding, not poles. With the compute latency's states
/// the 2^18-tick power still read |λ|^N = 4 where powers 2^19 and 2^20
/// read 0.93 and a power iteration of the map itself over 2^20 ticks grew
/// by 0.999998 per tick. So the span starts at 2^18 ticks and doubles while
/// the largest |λ|^N is ≥ 1, up to 2^24: a stable loop's power falls below
/// 1 once its transient has passed, an unstable loop's grows without end.
pub(super) fn poles_over_span(map: &DMatrix<f64>, dt: f64) -> (Vec<Pole>, f64) {
    let mut m = balance(map.clone());
    for _ in 0..POWER_OF_TWO {
        m = &m * &m;
    }
    let mut k = POWER_OF_TWO;
    loop {
        let ticks = f64::from(2u32.pow(k));
        let poles = poles_of_power(&m, dt, ticks);
        let rho = poles.first().map(|p| p.magnitude_over_span).unwrap_or(0.0);
        // A power past 1e100 is an unstable loop's (a transient of a
        // stable one is 1e13 at most here); squaring it again would
        // overflow.
        let norm = m.norm();
        if rho < 1.0 || k == MAX_POWER_OF_TWO || norm.is_nan() || norm >= 1e100 {
            if !rho.is_finite() {
                // The power overflowed (an unstable loop): the map's own
                // eigenvalues still say how fast it diverges, |λ| per tick
                // and the growth time, where the power only says "inf".
                let own = poles_of_power(&balance(map.clone()), dt, 1.0);
                if own.first().is_some_and(|p| p.magnitude.is_finite()) {
                    let growth = own
                        .into_iter()
                        .map(|p| Pole {
                            magnitude_over_span: p.magnitude.powf(ticks),
                            time_constant_s: if p.magnitude > 1.0 {
                                dt / p.magnitude.ln()
                            } else {
                                p.time_constant_s
                            },
                            ..p
                        })
                        .collect();
                    return (growth, ticks);
                }
            }
            return (poles, ticks);
        }
        m = &m * &m;
        k += 1;
    }
}

/// Most QR sweeps the eigen-solver may take: a matrix it cannot reduce in
/// that many is not a stable loop's power (its entries overflowed).
const MAX_SCHUR_SWEEPS: usize = 100_000;

/// The poles of a tick map from `m`, its power over `ticks`.
fn poles_of_power(m: &DMatrix<f64>, dt: f64, ticks: f64) -> Vec<Pole> {
    let finite = m.iter().all(|v| v.is_finite());
    let schur = finite
        .then(|| nalgebra::Schur::try_new(m.clone(), f64::EPSILON, MAX_SCHUR_SWEEPS))
        .flatten();
    let Some(schur) = schur else {
        // No eigenvalues to be had: say unstable, never stable.
        return vec![Pole {
            magnitude_over_span: f64::INFINITY,
            magnitude: f64::INFINITY,
            time_constant_s: f64::INFINITY,
        }];
    };
    let eig = schur.complex_eigenvalues();
    let mut poles: Vec<Pole> = eig
        .iter()
        .map(|mu| {
            // A NaN is a value the solver lost: never read it as stable.
            let mag_n = match mu.norm() {
                m if m.is_nan() => f64::INFINITY,
                m => m,
            };
            // |λ| = |μ|^(1/N); ln|λ| = ln|μ| / N.
            let ln_mag = if mag_n > 0.0 {
                mag_n.ln() / ticks
            } else {
                f64::NEG_INFINITY
            };
            Pole {
                magnitude_over_span: mag_n,
                magnitude: ln_mag.exp(),
                time_constant_s: if ln_mag < 0.0 {
                    -dt / ln_mag
                } else {
                    f64::INFINITY
                },
            }
        })
        .collect();
    poles.sort_by(|a, b| b.magnitude_over_span.total_cmp(&a.magnitude_over_span));
    poles
}
