//! Stability of the whole loop, not of a short run: the closed loop linearised
//! about rest — plant (M, C, K of `model::linear`), the amplifier lag, the
//! one-tick hold of the coil command (and with `[plant.coil_drive] drive =
//! "circuit"` the back-EMF of its current loops, `coil`), the estimator (v1's relative-velocity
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

use model::sensors::SensorGeometry;
use model::{Mat6, Params};
use nalgebra::DMatrix;
use serde::Serialize;
use smc::ControlFile;

mod coil;
mod margins;
mod poles;
mod stiffness;
mod tick_map;

pub use coil::{unit_effectiveness_about_origin, CoilCircuit};
pub use margins::{
    frequency_response, loop_margins, LoopMargins, MIN_GAIN_MARGIN_DB, MIN_PHASE_MARGIN_DEG,
};
use poles::poles_over_span;
pub use poles::radius_over_span;
pub use tick_map::{open_loops, tick_map, OpenLoops};

/// Number of states: plant q, q̇, wrench (18; with a circuit drive 12 more,
/// its back-EMF, `coil`), the estimator's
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

/// The plant as built, where the analysis lets it differ from the nominal
/// the controllers and the estimator assume (`[truth]`), and the loop's
/// timing: what the tick map puts between the software and the physics.
#[derive(Debug, Clone)]
pub struct AsBuilt {
    /// The plant's physics: M, C, K, the amplifier lag.
    pub params: Params,
    /// The wrench about the true centre of mass the coils make per wrench
    /// the nominal allocator was asked for: B_t·K_t·K_n⁻¹·B_n⁺ (identity for
    /// the nominal plant, to rounding).
    pub wrench_gain: Mat6,
    /// The pose the estimator's PSD solve reads per true pose, H_n⁺·H_t, and
    /// the acceleration its accelerometer solve reads per true one,
    /// G_n⁻¹·G_t (small angles; identity for the nominal layout).
    pub psd_map: Mat6,
    pub accel_map: Mat6,
    /// Ticks between the sensors and the coils acting
    /// (`[plant] compute_latency_ticks`).
    pub latency_ticks: u32,
    /// Every sensor channel's front end: anti-alias corner (Hz, 0 = none)
    /// and ADC delay (s). The chain's random parts do not act about rest,
    /// and its 100 ppm scale errors are left out.
    pub anti_alias_hz: f64,
    pub adc_delay_s: f64,
    /// `[plant.coil_drive] drive = "circuit"`: the back-EMF of its current
    /// loops ([`CoilCircuit`]; `None` for the lag). Its DAC does not act
    /// about rest.
    pub coil: Option<CoilCircuit>,
}

impl AsBuilt {
    /// The plant exactly as designed, with this latency.
    pub fn nominal(params: &Params, latency_ticks: u32) -> Self {
        AsBuilt {
            params: params.clone(),
            wrench_gain: Mat6::identity(),
            psd_map: Mat6::identity(),
            accel_map: Mat6::identity(),
            latency_ticks,
            anti_alias_hz: 0.0,
            adc_delay_s: 0.0,
            coil: None,
        }
    }

    /// The plant of a configuration: its `[truth]` against its nominal.
    pub fn from_config(cfg: &maglev_launch::config::Loaded) -> anyhow::Result<Self> {
        let truth = cfg
            .truth
            .clone()
            .params_file()
            .to_si()
            .map_err(|e| anyhow::anyhow!("truth.{}: {}", e.key, e.reason))?;
        let geometry = cfg
            .truth
            .sensor_geometry
            .to_si()
            .map_err(|e| anyhow::anyhow!("truth.{e}"))?;
        let mut built = Self::between(
            &cfg.params,
            &cfg.geometry,
            &truth,
            &geometry,
            cfg.config.plant.compute_latency_ticks,
        );
        built.anti_alias_hz =
            cfg.truth.sensor_noise.anti_alias_per_rate * cfg.config.control.rate_hz;
        built.adc_delay_s = cfg.truth.sensor_noise.adc_delay_s;
        built.coil = CoilCircuit::new(&truth, &cfg.config.plant.coil_drive);
        Ok(built)
    }

    /// The plant `truth` with sensors at `truth_geometry`, against the
    /// nominal `nominal` and `nominal_geometry`.
    pub fn between(
        nominal: &Params,
        nominal_geometry: &SensorGeometry,
        truth: &Params,
        truth_geometry: &SensorGeometry,
        latency_ticks: u32,
    ) -> Self {
        use glam::{DMat3, DVec3};
        let b_n = model::actuators::effectiveness(nominal, DMat3::IDENTITY, DVec3::ZERO);
        let b_t = model::actuators::effectiveness(truth, DMat3::IDENTITY, DVec3::ZERO);
        let mut b_t_scaled = b_t;
        for a in 0..model::N_COILS {
            let k_ratio =
                truth.coil_force_constant_n_per_a[a] / nominal.coil_force_constant_n_per_a[a];
            b_t_scaled.column_mut(a).scale_mut(k_ratio);
        }
        // The allocator's minimum-norm solve with all coils working.
        let b_n_pinv = b_n.transpose()
            * (b_n * b_n.transpose())
                .try_inverse()
                .unwrap_or_else(Mat6::zeros);
        let g_n_inv = nominal_geometry.accel_matrix_inv;
        AsBuilt {
            params: truth.clone(),
            wrench_gain: b_t_scaled * b_n_pinv,
            psd_map: nominal_geometry.psd_matrix_pinv * truth_geometry.psd_matrix,
            accel_map: g_n_inv * truth_geometry.accel_matrix,
            latency_ticks,
            anti_alias_hz: 0.0,
            adc_delay_s: 0.0,
            coil: None,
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
    /// Time constant −dt / ln|λ| (s) of a decaying pole; of a growing one
    /// whose power overflowed (an unstable loop), its e-folding time of
    /// growth dt / ln|λ|; infinite when neither is known.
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
    /// The span over which the worst weight's eigenvalues were taken (s).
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
    /// Each loop's margins, opened at its DOF's wrench input
    /// ([`margins`]), at every centring weight and the least over them;
    /// `None` when not asked for ([`analyse`] leaves them out,
    /// [`analyse_with_margins`] computes them).
    pub margins: Option<Vec<DofMargins>>,
    /// Every loop has ≥ [`MIN_GAIN_MARGIN_DB`] and ≥
    /// [`MIN_PHASE_MARGIN_DEG`] at every centring weight.
    pub margins_met: Option<bool>,
}

/// One DOF's loop margins.
#[derive(Debug, Clone, Serialize)]
pub struct DofMargins {
    pub dof: &'static str,
    /// Each margin the least over the centring weights.
    pub least: LoopMargins,
    pub by_centring_weight: Vec<WeightedMargins>,
}

/// A loop's margins at one centring weight.
#[derive(Debug, Clone, Serialize)]
pub struct WeightedMargins {
    pub centring_weight: f64,
    pub margins: LoopMargins,
}

/// Every loop's L (loop at a time, as [`dof_margins`] measures it) at each
/// frequency of `f_hz` (Hz), per centring weight of [`CENTRING_WEIGHTS`]:
/// `[weight][frequency][dof]`. For plots (`maglev stability --plot`).
pub fn loop_responses(
    params: &Params,
    built: &AsBuilt,
    control: &ControlFile,
    estimator: &EstimatorModel,
    f_hz: &[f64],
) -> Vec<Vec<Vec<nalgebra::Complex<f64>>>> {
    let dt = 1.0 / control.rate_hz;
    crate::parallel::on_all_cores(
        &CENTRING_WEIGHTS,
        |&w| frequency_response(&open_loops(params, built, control, estimator, w), dt, f_hz),
        || {},
    )
}

/// Every DOF's loop margins at every centring weight (the weights shared
/// over the cores: a few seconds of frequency response each).
pub fn dof_margins(
    params: &Params,
    built: &AsBuilt,
    control: &ControlFile,
    estimator: &EstimatorModel,
) -> Vec<DofMargins> {
    let dt = 1.0 / control.rate_hz;
    let by_weight: Vec<Vec<LoopMargins>> = crate::parallel::on_all_cores(
        &CENTRING_WEIGHTS,
        |&w| loop_margins(&open_loops(params, built, control, estimator, w), dt),
        || {},
    );
    (0..6)
        .map(|dof| {
            let by_centring_weight: Vec<WeightedMargins> = CENTRING_WEIGHTS
                .iter()
                .zip(&by_weight)
                .map(|(&w, m)| WeightedMargins {
                    centring_weight: w,
                    margins: m[dof],
                })
                .collect();
            let least = by_centring_weight
                .iter()
                .skip(1)
                .fold(by_centring_weight[0].margins, |acc, m| {
                    acc.least(&m.margins)
                });
            DofMargins {
                dof: model::DOF_NAMES[dof],
                least,
                by_centring_weight,
            }
        })
        .collect()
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
fn balance(a: DMatrix<f64>) -> DMatrix<f64> {
    balance_scaled(a).0
}

/// [`balance`], with the scaling d it applied: the result is D⁻¹·A·D for
/// D = diag(d).
pub(crate) fn balance_scaled(mut a: DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let n = a.nrows();
    let mut d = vec![1.0; n];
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
                d[i] *= f;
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
    (a, d)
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
    built: &AsBuilt,
    control: &ControlFile,
    estimator: &EstimatorModel,
) -> StabilityReport {
    let dt = 1.0 / control.rate_hz;
    let by_weight: Vec<WeightedStability> = CENTRING_WEIGHTS
        .iter()
        .map(|&w| {
            let map = tick_map(params, built, control, estimator, w);
            let (poles, ticks) = poles_over_span(&map, dt);
            let rho_span = poles.first().map(|p| p.magnitude_over_span).unwrap_or(0.0);
            WeightedStability {
                centring_weight: w,
                span_s: ticks * dt,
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
            span_s: 0.0,
            spectral_radius: 0.0,
            spectral_radius_over_span: 0.0,
            stable: true,
            slowest: Vec::new(),
        });
    StabilityReport {
        scenario: scenario.to_string(),
        rate_hz: control.rate_hz,
        estimator: estimator.kind(),
        states: tick_map::states(built, control, estimator),
        span_s: worst.span_s,
        spectral_radius: worst.spectral_radius,
        spectral_radius_over_span: worst.spectral_radius_over_span,
        stable: by_weight.iter().all(|w| w.stable),
        slowest: worst.slowest,
        worst_centring_weight: worst.centring_weight,
        by_centring_weight: by_weight,
        margins: None,
        margins_met: None,
    }
}

/// [`analyse`] and every loop's margins ([`dof_margins`]): a few seconds
/// more.
pub fn analyse_with_margins(
    scenario: &str,
    params: &Params,
    built: &AsBuilt,
    control: &ControlFile,
    estimator: &EstimatorModel,
) -> StabilityReport {
    let mut r = analyse(scenario, params, built, control, estimator);
    let margins = dof_margins(params, built, control, estimator);
    // Loop-at-a-time margins assume the loop opened is stable with the
    // other five closed; a closed loop that is unstable has no margin to
    // meet (on the ground a PSD axis error can make it so through two DOFs
    // at once while each loop's own crossing looks fine).
    r.margins_met = Some(
        r.stable
            && margins
                .iter()
                .all(|d| d.by_centring_weight.iter().all(|w| w.margins.met())),
    );
    r.margins = Some(margins);
    r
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
    /// The span its eigenvalues were taken over (s): 2^18 ticks, longer
    /// while a transient hides the verdict ([`poles_over_span`]).
    pub span_s: f64,
    pub spectral_radius: f64,
    pub spectral_radius_over_span: f64,
    pub stable: bool,
    pub slowest: Vec<Pole>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev_launch::config::{Loaded, Source};

    fn load(sets: &[&str]) -> Loaded {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Loaded::load(
            &Source::paper(),
            &Source::scenario("table2").unwrap(),
            &sets,
        )
        .unwrap()
    }

    fn off_identity(m: &Mat6) -> f64 {
        (m - Mat6::identity()).abs().max()
    }

    #[test]
    fn the_nominal_plant_is_built_as_designed() {
        let b = AsBuilt::from_config(&load(&[])).unwrap();
        assert!(off_identity(&b.wrench_gain) < 1e-12, "{}", b.wrench_gain);
        assert!(off_identity(&b.psd_map) < 1e-12);
        assert!(off_identity(&b.accel_map) < 1e-12);
        assert_eq!(b.params, load(&[]).params);
    }

    #[test]
    fn a_truth_reaches_the_analysis() {
        // Every coil 5 % stronger than the allocator thinks: every wrench
        // 5 % larger, B·1.05·B⁺ = 1.05·I.
        let b = AsBuilt::from_config(&load(&[
            "truth.actuators.force_constant_scale=[1.05,1.05,1.05,1.05,1.05,1.05,1.05,1.05]",
            "truth.cables.stiffness_n_per_m=[390.0, 390.0, 390.0]",
            "plant.compute_latency_ticks=2",
            "plant.coil_drive.drive=circuit",
        ]))
        .unwrap();
        assert!((b.wrench_gain - Mat6::identity() * 1.05).abs().max() < 1e-12);
        // The back-EMF of the coils as built: k_a·k_e,a = (1.05·20)².
        let d_nominal = CoilCircuit::new(
            &load(&[]).params,
            &plant::coil_drive::CoilDriveFile {
                drive: plant::coil_drive::DriveKind::Circuit,
                ..Default::default()
            },
        )
        .unwrap()
        .d_e;
        let d = b.coil.as_ref().expect("circuit").d_e;
        assert!((d - d_nominal * 1.1025).abs().max() < 1e-9 * d.abs().max());
        assert!(AsBuilt::from_config(&load(&[])).unwrap().coil.is_none());
        assert_eq!(b.params.cables[0].stiffness_n_per_m.x, 390.0);
        assert_eq!(b.latency_ticks, 2);
        // One PSD channel turned: the estimator's pose is no longer the true one.
        let t = AsBuilt::from_config(&load(&[
            "truth.sensor_geometry.psd_axis_error_deg=[[0,0,1],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]",
        ]))
        .unwrap();
        let err = off_identity(&t.psd_map);
        assert!(err > 1e-3 && err < 0.02, "{err}");
        assert!(off_identity(&t.accel_map) < 1e-12);
    }
}
