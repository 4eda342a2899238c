//! `maglev transmissibility`: stepped sines on the nonlinear closed loop, each
//! point measured by a lock-in (a Hann-windowed single-bin DFT) of the base and
//! platform acceleration, on one or more noise seeds, beside the passive
//! linear model.

use model::linear::linearize;
use model::DOF_NAMES;
use plant::Component;
use serde::Serialize;

use maglev_launch::config::{DofSignals, Loaded};
use maglev_launch::run::progress_bar;
use maglev_launch::sim::{ClosedLoop, RunOptions};

/// One point of a transmissibility curve, measured on one or more noise seeds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TransPoint {
    pub freq_hz: f64,
    /// |platform acceleration| / |base acceleration| on the axis, at freq_hz:
    /// the median over the seeds (for an even count, the geometric mean of
    /// the middle two).
    pub ratio: f64,
    /// 20·log10(ratio) (dB): the median over the seeds.
    pub db: f64,
    /// The worst (highest) dB of any seed, and that seed.
    pub db_worst: f64,
    pub worst_seed: u64,
    /// dB per seed, in the order of `TransJson::seeds`.
    pub db_by_seed: Vec<f64>,
    /// The passive plant's ratio from `maglev linearize`'s M, C, K.
    pub passive_linear_ratio: f64,
    pub passive_linear_db: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TransJson {
    pub axis: String,
    pub control: String,
    /// Sensor noise and bias were on during the measurement.
    pub noise: bool,
    /// The noise seeds every point was measured on.
    pub seeds: Vec<u64>,
    pub points: Vec<TransPoint>,
}

/// Cycles measured per point below 1 Hz when sensor noise is on.
///
/// The noise-bin arithmetic, at 0.1 Hz where the isolation band's −20 dB must
/// be resolved: the base moves 1 mm, so its acceleration amplitude is
/// (2π·0.1)²·1 mm = 3.95e-4 m/s² and −20 dB is 3.95e-5 m/s². In the isolation
/// band the loop drives the measured acceleration to zero, so the platform's
/// true acceleration carries the accelerometer noise, ≈ 5.6e-5 m/s²/√Hz per
/// translation DOF (white). A Hann-windowed single bin over T seconds has a
/// noise bandwidth ENBW = 1.5/T, and its amplitude estimate carries noise of
/// rms density·√(2·ENBW) = 5.6e-5·√(3/T). For that to sit 20 dB under the
/// −20 dB line (3.95e-6 m/s²: a worst-case error of 20·log10(1.1) = 0.8 dB
/// on a −20 dB reading) T must be ≥ 3·(5.6e-5/3.95e-6)² = 603 s: 60 cycles
/// at 0.1 Hz. Above 0.1 Hz the same 60 cycles do better (the base
/// acceleration grows as f² while T shrinks as 1/f); below it the loop
/// tracks the base (≈ 0 dB) and the relative loop, not the accelerometers,
/// holds the platform, so no −20 dB needs resolving there.
const NOISY_MEASURE_CYCLES: f64 = 60.0;

/// Settling and measuring time of a stepped-sine point (s). With control on
/// the blend's slow poles sit at the crossover: settle 10/ω_c first. Below 1 Hz
/// the platform's own low-frequency walk (accelerometer noise, docs/control.md)
/// is in the same band as the excitation, so measure over ten cycles: the Hann
/// window's leakage then keeps the walk out of the excitation's bin; with
/// sensor noise on, [`NOISY_MEASURE_CYCLES`].
fn point_durations(freq_hz: f64, control_on: bool, crossover_hz: f64, noise: bool) -> (f64, f64) {
    let period = 1.0 / freq_hz;
    let min_settle = if control_on {
        10.0 / (2.0 * std::f64::consts::PI * crossover_hz)
    } else {
        8.0
    };
    let (settle_cycles, mut measure_cycles) = if freq_hz < 0.05 {
        (2.0, 2.0)
    } else if freq_hz < 1.0 {
        (3.0, 10.0)
    } else {
        (3.0, 4.0)
    };
    if noise && freq_hz < 1.0 {
        measure_cycles = NOISY_MEASURE_CYCLES;
    }
    let settle: f64 = (settle_cycles * period).max(min_settle);
    // Measure over a whole number of cycles, at least 4 s.
    let cycles: f64 = f64::max(measure_cycles, (4.0 / period).ceil());
    (settle, cycles * period)
}

/// Base motion of one stepped-sine point: displacement 1 mm (1 mrad), or less
/// where that would exceed 1 m/s² (1 rad/s²).
fn excitation_amplitude(freq_hz: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * freq_hz;
    (1e-3f64).min(1.0 / (w * w))
}

/// The lock-in measurement of one point: Hann-windowed single-bin DFT of the
/// base and platform acceleration on `axis` over whole cycles.
struct LockIn {
    w: f64,
    t0: f64,
    t1: f64,
    axis: usize,
    base: (f64, f64),
    plat: (f64, f64),
}

impl LockIn {
    fn add(&mut self, t: f64, base: f64, plat: f64) {
        if t < self.t0 || t >= self.t1 {
            return;
        }
        let u = (t - self.t0) / (self.t1 - self.t0);
        let hann = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * u).cos();
        let (s, c) = (self.w * t).sin_cos();
        self.base.0 += hann * base * c;
        self.base.1 += hann * base * s;
        self.plat.0 += hann * plat * c;
        self.plat.1 += hann * plat * s;
    }
    fn ratio(&self) -> f64 {
        let b = self.base.0.hypot(self.base.1);
        let p = self.plat.0.hypot(self.plat.1);
        if b > 0.0 {
            p / b
        } else {
            0.0
        }
    }
}

/// How long (s) one point takes to simulate: settling and measuring.
pub(crate) fn point_duration_s(
    freq_hz: f64,
    control_on: bool,
    crossover_hz: f64,
    noise: bool,
) -> f64 {
    let (settle, measure) = point_durations(freq_hz, control_on, crossover_hz, noise);
    settle + measure
}

/// Log-spaced frequencies.
pub fn log_space(from: f64, to: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![from];
    }
    let (a, b) = (from.ln(), to.ln());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
        .collect()
}

/// Measure one point on the nonlinear closed loop. `noise`: sensor noise and
/// bias on. A transfer function is measured without them by default: at the
/// low end the platform's accelerometer-noise walk (≈ 2 mm rms at a 0.01 Hz
/// crossover, docs/control.md) is larger than the transmitted motion and can
/// bring in the supervisor's centring law, so a noisy stepped sine measures
/// the walk, not the transfer.
pub fn transmissibility_point(
    base: &Loaded,
    axis: usize,
    freq_hz: f64,
    opts: RunOptions,
    noise: bool,
) -> anyhow::Result<f64> {
    let (settle, measure) = point_durations(
        freq_hz,
        opts.control_on,
        base.config.control.crossover_hz,
        noise,
    );
    let mut cfg = base.clone();
    let sine = Component::Sine {
        amplitude: Some(excitation_amplitude(freq_hz)),
        accel_pp: None,
        freq_hz,
        phase_deg: 0.0,
        start_s: 0.0,
    };
    let mut dofs: [Vec<Component>; 6] = Default::default();
    dofs[axis].push(sine);
    let [x, y, z, rx, ry, rz] = dofs;
    cfg.scenario.base = DofSignals {
        x,
        y,
        z,
        rx,
        ry,
        rz,
    };
    cfg.scenario.disturbance = Default::default();
    cfg.scenario.duration_s = settle + measure;
    cfg.scenario.ramp_s = 0.5 * settle;
    cfg.scenario.analysis_window_s = [settle, settle + measure];
    cfg.scenario.initial_rel_pose_mm_mrad = [0.0; 6];
    cfg.scenario.noise = noise;
    let mut sim = ClosedLoop::new(&cfg, opts)?;
    let dt = 1.0 / cfg.config.control.rate_hz;
    let mut lock = LockIn {
        w: 2.0 * std::f64::consts::PI * freq_hz,
        t0: settle,
        t1: settle + measure,
        axis,
        base: (0.0, 0.0),
        plat: (0.0, 0.0),
    };
    sim.run(|r| {
        let t = r.truth.tick as f64 * dt;
        lock.add(
            t,
            r.truth.base_acc[lock.axis],
            r.truth.platform_acc[lock.axis],
        );
    })?;
    Ok(lock.ratio())
}

/// A stepped-sine transmissibility curve on the seed of `opts`, points
/// measured in parallel on all cores.
pub fn transmissibility(
    base: &Loaded,
    axis: usize,
    freqs: &[f64],
    opts: RunOptions,
    noise: bool,
    show_progress: bool,
) -> anyhow::Result<TransJson> {
    transmissibility_seeds(base, axis, freqs, opts, &[opts.seed], noise, show_progress)
}

/// The median of ratios (geometric mean of the middle two for an even count).
fn median_ratio(ratios: &[f64]) -> f64 {
    let mut v = ratios.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] * v[n / 2]).sqrt(),
    }
}

fn to_db(ratio: f64) -> f64 {
    20.0 * ratio.max(1e-300).log10()
}

/// A stepped-sine transmissibility curve, every point measured on every seed
/// of `seeds` (the seed of `opts` is ignored); the points × seeds are spread
/// over all cores, longest first.
pub fn transmissibility_seeds(
    base: &Loaded,
    axis: usize,
    freqs: &[f64],
    opts: RunOptions,
    seeds: &[u64],
    noise: bool,
    show_progress: bool,
) -> anyhow::Result<TransJson> {
    anyhow::ensure!(!seeds.is_empty(), "no seed to measure on");
    let lin = linearize(&base.params);
    let mut jobs: Vec<(usize, usize)> = (0..freqs.len())
        .flat_map(|i| (0..seeds.len()).map(move |j| (i, j)))
        .collect();
    let length = |i: usize| {
        let (a, b) = point_durations(
            freqs[i],
            opts.control_on,
            base.config.control.crossover_hz,
            noise,
        );
        a + b
    };
    jobs.sort_by(|x, y| length(y.0).total_cmp(&length(x.0)));
    let bar = progress_bar(
        jobs.len() as u64,
        &format!(
            "transmissibility {} ({} points × {} seeds)",
            DOF_NAMES[axis],
            freqs.len(),
            seeds.len()
        ),
        show_progress,
    );
    let results = crate::parallel::on_all_cores(
        &jobs,
        |&(i, j)| {
            let o = RunOptions {
                seed: seeds[j],
                ..opts
            };
            transmissibility_point(base, axis, freqs[i], o, noise)
        },
        || bar.inc(1),
    );
    bar.finish_and_clear();
    let mut by_point = vec![vec![0.0; seeds.len()]; freqs.len()];
    for (&(i, j), r) in jobs.iter().zip(results) {
        by_point[i][j] = r?;
    }
    let mut points = Vec::with_capacity(freqs.len());
    for (f, ratios) in freqs.iter().zip(&by_point) {
        let ratio = median_ratio(ratios);
        let db_by_seed: Vec<f64> = ratios.iter().map(|r| to_db(*r)).collect();
        let (worst, db_worst) =
            db_by_seed
                .iter()
                .enumerate()
                .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, v)| {
                    if *v > bv {
                        (i, *v)
                    } else {
                        (bi, bv)
                    }
                });
        let passive = lin.base_transmissibility(axis, *f)[axis].norm();
        points.push(TransPoint {
            freq_hz: *f,
            ratio,
            db: to_db(ratio),
            db_worst,
            worst_seed: seeds[worst],
            db_by_seed,
            passive_linear_ratio: passive,
            passive_linear_db: to_db(passive),
        });
    }
    Ok(TransJson {
        axis: DOF_NAMES[axis].to_string(),
        control: if opts.control_on { "on" } else { "off" }.into(),
        noise,
        seeds: seeds.to_vec(),
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_seeds() {
        assert_eq!(median_ratio(&[0.3]), 0.3);
        assert_eq!(median_ratio(&[0.5, 0.1, 0.2]), 0.2);
        // Even count: the geometric mean of the middle two (their mean in dB).
        let m = median_ratio(&[0.1, 0.4, 1.0, 0.01]);
        assert!((m - 0.2).abs() < 1e-12, "{m}");
    }

    /// With noise on, every point below 1 Hz is measured over 60 cycles;
    /// without it, as before.
    #[test]
    fn noisy_points_below_1_hz_measure_60_cycles() {
        let (_, m) = point_durations(0.1, true, 0.01, true);
        assert!((m - 600.0).abs() < 1e-9, "{m}");
        let (_, m) = point_durations(0.1, true, 0.01, false);
        assert!((m - 100.0).abs() < 1e-9, "{m}");
        let (s, m) = point_durations(10.0, true, 0.01, true);
        assert!((m - 4.0).abs() < 1e-9 && s > 150.0, "{s} {m}");
    }
}
