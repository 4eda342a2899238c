//! Stability of the whole loop, not of a short run: the closed loop linearised
//! about rest — plant (M, C, K of `model::linear`), the amplifier lag, the
//! one-tick hold of the coil command, the estimator (v1's relative-velocity
//! observer, or v2's per-DOF Kalman filter at its steady-state gain and its
//! fusion low-pass), both controllers' crossover filters and model terms — as
//! one discrete-time state transition per control tick, and its eigenvalues.
//!
//! The map is built from the real filters (`smc::CrossoverFilter`), the nodes
//! stepped in the order the one-thread loop declares (`sim::STAGES`: a stage
//! that would read what no earlier one published is refused), applied to each basis vector
//! of the state (the loop is linear here, so the columns are exact). Left out,
//! because they do not act about rest: the reaching law's power term (≈ 1e-3 of
//! the linear term), current saturation, the supervisor's mode changes, sensor
//! noise, and the base (an input, not a pole).

use model::Params;
use nalgebra::DMatrix;
use serde::Serialize;
use smc::ControlFile;

mod tick_map;

pub use tick_map::tick_map;

/// Number of states: plant q, q̇, wrench (18), the estimator's
/// ([`EstimatorModel::states`]), the absolute loop's acceleration filters and
/// the relative loop's feedback filters, of the isolation blend and of the
/// centring blend (4 × 24).
///
/// The two cable-model filters (high-pass in `controller-abs`, low-pass in
/// `controller-rel`) are left out: they have the same input and the same
/// dynamics, so their states are equal, and their outputs sum to the input
/// exactly, so those states never reach the loop. Their poles are the
/// crossover filter's own, e^(−ω_c·dt), stable by construction; kept in the
/// matrix they would only be fourfold defective eigenvalues next to 1 that no
/// eigen-solver resolves (≈ ε^(1/4) ≈ 1e-4 error against a 1.3e-5 margin).
const PLANT: usize = 18;
const FILTERS: usize = 4 * 24;

/// The estimator as the linear analysis sees it.
#[derive(Debug, Clone)]
pub enum EstimatorModel {
    /// Complementary observer at this crossover (Hz): per DOF x̂, v̂.
    V1 { observer_hz: f64 },
    /// Kalman filter per DOF at its steady-state gain
    /// (`estimator::Estimator::steady_state`): per DOF z = [r, v, δ], the last
    /// input u, and the fusion low-pass's two inputs and two outputs.
    V2 {
        steady: Box<[estimator::KfSteady; 6]>,
    },
}

impl EstimatorModel {
    /// The model of the estimator a configuration builds (its kind, its noise
    /// model).
    pub fn from_config(cfg: &maglev_launch::config::Loaded) -> anyhow::Result<EstimatorModel> {
        let c = &cfg.config.estimator;
        Ok(match c.kind {
            estimator::EstimatorKind::V1 => EstimatorModel::V1 {
                observer_hz: c.rel_velocity_crossover_hz,
            },
            estimator::EstimatorKind::V2 => {
                let specs = maglev_launch::sim::NodeSpecs::new(
                    cfg,
                    maglev_launch::sim::RunOptions {
                        control_on: true,
                        seed: 0,
                    },
                )?;
                let est = specs.estimator.build().map_err(anyhow::Error::msg)?;
                EstimatorModel::V2 {
                    steady: Box::new(est.steady_state()),
                }
            }
        })
    }

    /// States per DOF.
    fn per_dof(&self) -> usize {
        match self {
            EstimatorModel::V1 { .. } => 2,
            EstimatorModel::V2 { .. } => 8,
        }
    }

    /// Number of estimator states.
    pub fn states(&self) -> usize {
        6 * self.per_dof()
    }

    /// Which estimator: "v1" or "v2".
    pub fn kind(&self) -> &'static str {
        match self {
            EstimatorModel::V1 { .. } => "v1",
            EstimatorModel::V2 { .. } => "v2",
        }
    }
}

/// One pole of the closed loop.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Pole {
    /// |λ|^N over the analysed span: < 1 is stable.
    pub magnitude_over_span: f64,
    /// |λ| per tick.
    pub magnitude: f64,
    /// Time constant −dt / ln|λ| (s); infinite when not decaying.
    pub time_constant_s: f64,
}

/// `maglev stability --json`.
#[derive(Debug, Clone, Serialize)]
pub struct StabilityReport {
    pub scenario: String,
    pub rate_hz: f64,
    /// `v1` or `v2`.
    pub estimator: &'static str,
    pub states: usize,
    /// The span over which the map's eigenvalues are taken (s).
    pub span_s: f64,
    /// Largest |λ| per tick (< 1: stable).
    pub spectral_radius: f64,
    /// Largest |λ|^N over the span (< 1: stable).
    pub spectral_radius_over_span: f64,
    pub stable: bool,
    /// The ten slowest poles (largest |λ|) at the worst centring weight.
    pub slowest: Vec<Pole>,
    /// The centring weight with the largest |λ|^N.
    pub worst_centring_weight: f64,
    /// Every analysed centring weight.
    pub by_centring_weight: Vec<WeightedStability>,
}

/// Exact zero-order-hold discretisation of `ẋ = A x + B u` over `dt`.
pub(crate) fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(a);
    aug.view_mut((0, n), (n, m)).copy_from(b);
    let e = (aug * dt).exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// Diagonal similarity scaling (Osborne balancing, powers of two so it adds no
/// rounding): the filter states differ in scale by up to ω_c⁻⁴ ≈ 1e5, which
/// spoils the eigen-solver's accuracy. Eigenvalues are unchanged.
fn balance(mut a: DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    for _ in 0..50 {
        let mut changed = false;
        for i in 0..n {
            let c: f64 = (0..n).filter(|&k| k != i).map(|k| a[(k, i)].abs()).sum();
            let r: f64 = (0..n).filter(|&k| k != i).map(|k| a[(i, k)].abs()).sum();
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / 2.0 {
                cc *= 2.0;
                rr /= 2.0;
                f *= 2.0;
            }
            while cc > rr * 2.0 {
                cc /= 2.0;
                rr *= 2.0;
                f /= 2.0;
            }
            if f != 1.0 {
                changed = true;
                for k in 0..n {
                    a[(k, i)] *= f;
                    a[(i, k)] /= f;
                }
            }
        }
        if !changed {
            break;
        }
    }
    a
}

/// Ticks spanned by the matrix power whose eigenvalues are taken: 2^18 ticks
/// (52 s at 5 kHz).
const POWER_OF_TWO: u32 = 18;

/// Eigenvalues of the tick map and the verdict.
///
/// The tick map has clusters of repeated eigenvalues within 1e-5 of 1 (each
/// crossover filter is a fourfold pole at e^(−ω_c·dt)), and the eigenvalues of
/// a fourfold cluster are only computable to ≈ ε^(1/4) ≈ 1e-4: far coarser
/// than their distance from the unit circle. So the eigenvalues are taken of
/// the map over 2^18 ticks (52 s, by repeated squaring), where a stable pole
/// has shrunk to |λ|^N ≪ 1 and an unstable one grown ≫ 1, and converted back
/// to a per-tick magnitude and a time constant.
pub fn analyse(
    scenario: &str,
    params: &Params,
    control: &ControlFile,
    estimator: &EstimatorModel,
) -> StabilityReport {
    let dt = 1.0 / control.rate_hz;
    let ticks = f64::from(2u32.pow(POWER_OF_TWO));
    let by_weight: Vec<WeightedStability> = CENTRING_WEIGHTS
        .iter()
        .map(|&w| {
            let poles = poles_over_span(&tick_map(params, control, estimator, w), dt, ticks);
            let rho_span = poles.first().map(|p| p.magnitude_over_span).unwrap_or(0.0);
            WeightedStability {
                centring_weight: w,
                spectral_radius: poles.first().map(|p| p.magnitude).unwrap_or(0.0),
                spectral_radius_over_span: rho_span,
                stable: rho_span < 1.0,
                slowest: poles.into_iter().take(10).collect(),
            }
        })
        .collect();
    let worst = by_weight
        .iter()
        .max_by(|a, b| {
            a.spectral_radius_over_span
                .total_cmp(&b.spectral_radius_over_span)
        })
        .cloned()
        .unwrap_or(WeightedStability {
            centring_weight: 0.0,
            spectral_radius: 0.0,
            spectral_radius_over_span: 0.0,
            stable: true,
            slowest: Vec::new(),
        });
    StabilityReport {
        scenario: scenario.to_string(),
        rate_hz: control.rate_hz,
        estimator: estimator.kind(),
        states: PLANT + estimator.states() + FILTERS,
        span_s: ticks * dt,
        spectral_radius: worst.spectral_radius,
        spectral_radius_over_span: worst.spectral_radius_over_span,
        stable: by_weight.iter().all(|w| w.stable),
        slowest: worst.slowest,
        worst_centring_weight: worst.centring_weight,
        by_centring_weight: by_weight,
    }
}

/// The centring weights the loop is analysed at: the isolation blend alone
/// (at rest), halfway (in the soft zone), the centring blend alone (at the
/// soft zone's top, and after Levitate or Capture). The weight moves slowly
/// (no faster than 0→1 in 2 s, its rate smoothed), so the loop is analysed
/// frozen at each.
pub const CENTRING_WEIGHTS: [f64; 3] = [0.0, 0.5, 1.0];

/// The stability of the loop at one centring weight.
#[derive(Debug, Clone, Serialize)]
pub struct WeightedStability {
    pub centring_weight: f64,
    pub spectral_radius: f64,
    pub spectral_radius_over_span: f64,
    pub stable: bool,
    pub slowest: Vec<Pole>,
}

/// Poles of a tick map, slowest first, from its power over `ticks`.
fn poles_over_span(map: &DMatrix<f64>, dt: f64, ticks: f64) -> Vec<Pole> {
    let mut m = balance(map.clone());
    for _ in 0..POWER_OF_TWO {
        m = &m * &m;
    }
    let eig = m.complex_eigenvalues();
    let mut poles: Vec<Pole> = eig
        .iter()
        .map(|mu| {
            let mag_n = mu.norm();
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
