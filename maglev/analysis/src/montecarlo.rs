//! A Monte Carlo over plants as built: each run draws a truth from the
//! configuration's `[dispersions]` (seeded), flies the scenario on it with
//! the nominal software, and is measured like any run; optionally each
//! drawn plant's transmissibility is measured at chosen frequencies. The
//! campaign reports the distribution of every measure and names the worst
//! run with the command line that reproduces it bit for bit.
//!
//! Run `i` uses seed `seed + i` for its sensor noise and for its draw, so a
//! campaign's runs do not depend on how many there are or on the order the
//! cores finished them in.

use maglev_launch::config::Loaded;
use maglev_launch::run::{progress_bar, Run};
use maglev_launch::sim::RunOptions;
use model::DOF_NAMES;
use rand::SeedableRng;
use serde::Serialize;

use crate::isolation::PAPER_TABLE2_RATIO;
use crate::stability::{
    analyse_with_margins, AsBuilt, EstimatorModel, StabilityReport, MIN_GAIN_MARGIN_DB,
    MIN_PHASE_MARGIN_DEG,
};
use crate::transmissibility::{point_duration_s, transmissibility_point};
use crate::Analysed;

/// What a campaign runs.
#[derive(Debug, Clone)]
pub struct Options {
    pub runs: usize,
    /// Run i uses seed + i.
    pub seed: u64,
    pub control_on: bool,
    /// Transmissibility frequencies (Hz) measured on every drawn plant, on
    /// each axis of `trans_axes` (DOF indices); empty for none.
    pub trans_hz: Vec<f64>,
    pub trans_axes: Vec<usize>,
    /// Sensor noise on during the transmissibility points.
    pub trans_noise: bool,
    /// Analyse each drawn plant's linearised loop and margins.
    pub stability: bool,
    pub show_progress: bool,
    /// The command a drawn run is reproduced with, up to its seed and
    /// `--set`s: `maglev run --scenario table2` and any `--config`.
    pub reproduce_with: String,
}

/// One drawn plant and what it measured.
#[derive(Debug, Clone, Serialize)]
pub struct DrawnRun {
    pub index: usize,
    pub seed: u64,
    /// The drawn truth, as `--set` values.
    pub truth: Vec<String>,
    /// The command line that makes this run again.
    pub command: String,
    /// Why the run failed, if it did (then the measures are absent).
    pub error: Option<String>,
    /// Isolation ratio per DOF (None where the base did not move there).
    pub ratio: [Option<f64>; 6],
    /// Every DOF with a ratio above the paper's Table 2.
    pub above_table2: bool,
    pub max_gap_fraction: f64,
    pub collisions: u64,
    pub capture_episodes_after_levitate: u64,
    /// Ticks on which the allocator's coil check had found a coil faulty
    /// (`metrics.failures.failed_coil_ticks`): a healthy dispersed plant
    /// must show none.
    pub failed_coil_ticks: u64,
    /// dB at (axis, frequency), in the order of `Options::trans_axes` ×
    /// `Options::trans_hz`.
    pub transmissibility_db: Vec<TransAt>,
    /// The drawn plant's closed loop linearised about rest
    /// (`maglev stability`): stable at every centring weight.
    pub stable: bool,
    /// Its least loop margins over DOFs and centring weights (`None`: no
    /// crossing, an unbounded margin), and whether every loop meets
    /// [`MIN_GAIN_MARGIN_DB`] and [`MIN_PHASE_MARGIN_DEG`].
    pub gain_margin_db: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    pub margins_met: bool,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct TransAt {
    pub axis: &'static str,
    pub freq_hz: f64,
    pub db: f64,
}

/// Order statistics of one measure over the runs that have it.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Distribution {
    pub min: f64,
    pub p5: f64,
    pub median: f64,
    pub p95: f64,
    pub max: f64,
}

impl Distribution {
    /// Nearest-rank order statistics; None for no values.
    pub fn of(values: &[f64]) -> Option<Self> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Some(Distribution {
            min: v[0],
            p5: at(0.05),
            median: at(0.5),
            p95: at(0.95),
            max: v[v.len() - 1],
        })
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct DofRatios {
    pub dof: &'static str,
    pub paper_table2: f64,
    pub ratio: Option<Distribution>,
    /// Runs whose ratio in this DOF is above the paper's.
    pub above_table2: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct TransStats {
    pub axis: &'static str,
    pub freq_hz: f64,
    pub median_db: f64,
    pub worst_db: f64,
    pub worst_run: usize,
}

/// The campaign: its distributions and every run.
#[derive(Debug, Clone, Serialize)]
pub struct MonteCarlo {
    pub scenario: String,
    pub runs: usize,
    pub seed: u64,
    pub dispersions: maglev_launch::config::DispersionsFile,
    pub failed_runs: usize,
    pub ratios: Vec<DofRatios>,
    /// Runs above Table 2 in every DOF.
    pub above_table2_every_dof: usize,
    pub max_gap_fraction: Option<Distribution>,
    pub collisions: u64,
    pub runs_with_collisions: usize,
    pub capture_episodes_after_levitate: u64,
    pub runs_with_captures: usize,
    /// Runs in which the coil check found a coil faulty.
    pub runs_with_failed_coils: usize,
    pub transmissibility: Vec<TransStats>,
    /// Whether each run's stability was analysed (`Options::stability`);
    /// then the runs whose linearised closed loop is stable, and whose
    /// every loop meets the margins, and the least margins over the runs.
    pub stability_analysed: bool,
    pub runs_stable: usize,
    pub runs_margins_met: usize,
    pub gain_margin_db: Option<Distribution>,
    pub phase_margin_deg: Option<Distribution>,
    /// The worst run: a failed one, else the most collisions, else an
    /// unstable linear loop, else one short of the loop margins, else the
    /// smallest margin over Table 2 in any DOF.
    pub worst_run: Option<usize>,
    pub drawn: Vec<DrawnRun>,
}

enum Job {
    Isolation(usize),
    Stability(usize),
    Trans {
        run: usize,
        axis: usize,
        freq_hz: f64,
    },
}

/// Seed of the draw of run `seed`: its own stream of the generator, apart
/// from the plant's noise seeded with the same number.
fn draw_rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(u64::from_be_bytes(*b"truthdrw"));
    rng
}

/// Quote a `--set` for a POSIX shell (the reproducing command lines of
/// this campaign and of the fault campaign).
pub(crate) fn quoted(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Run the campaign on `base` (the user's configuration, scenario and
/// `--set`s).
pub fn monte_carlo(base: &Loaded, opts: &Options) -> anyhow::Result<MonteCarlo> {
    anyhow::ensure!(opts.runs > 0, "no runs to make");
    let seeds: Vec<u64> = (0..opts.runs as u64)
        .map(|i| opts.seed.checked_add(i))
        .collect::<Option<_>>()
        .ok_or_else(|| anyhow::anyhow!("seeds {} + {} overflow", opts.seed, opts.runs))?;
    let disp = &base.config.dispersions;
    let mut drawn = Vec::with_capacity(opts.runs);
    let mut loaded = Vec::with_capacity(opts.runs);
    for (i, &seed) in seeds.iter().enumerate() {
        let truth = disp.draw(&base.config, &mut draw_rng(seed));
        let sets: Vec<String> = base.sets.iter().chain(&truth).cloned().collect();
        let cfg = Loaded::load(&base.config_source, &base.scenario_source, &sets)
            .map_err(|e| anyhow::anyhow!("run {i} (seed {seed}): drawn truth refused: {e}"))?;
        let mut command = format!("{} --seed {seed}", opts.reproduce_with);
        for s in &sets {
            command.push_str(" --set ");
            command.push_str(&quoted(s));
        }
        loaded.push(cfg);
        drawn.push(DrawnRun {
            index: i,
            seed,
            truth,
            command,
            error: None,
            ratio: [None; 6],
            above_table2: false,
            max_gap_fraction: f64::NAN,
            collisions: 0,
            capture_episodes_after_levitate: 0,
            failed_coil_ticks: 0,
            transmissibility_db: Vec::new(),
            stable: false,
            gain_margin_db: None,
            phase_margin_deg: None,
            margins_met: false,
        });
    }
    let mut jobs: Vec<Job> = (0..opts.runs).map(Job::Isolation).collect();
    if opts.stability {
        jobs.extend((0..opts.runs).map(Job::Stability));
    }
    for run in 0..opts.runs {
        for &axis in &opts.trans_axes {
            for &freq_hz in &opts.trans_hz {
                jobs.push(Job::Trans { run, axis, freq_hz });
            }
        }
    }
    let crossover = base.config.control.crossover_hz;
    let length = |j: &Job| match j {
        Job::Isolation(_) => base.scenario.duration_s,
        // A few seconds of linear algebra: after the runs, before the
        // shortest points.
        Job::Stability(_) => 1.0,
        Job::Trans { freq_hz, .. } => {
            point_duration_s(*freq_hz, opts.control_on, crossover, opts.trans_noise)
        }
    };
    jobs.sort_by(|a, b| length(b).total_cmp(&length(a)));
    let label = format!(
        "monte carlo {} ({} runs{})",
        base.name,
        opts.runs,
        if opts.trans_hz.is_empty() {
            String::new()
        } else {
            format!(
                ", {} transmissibility points each",
                opts.trans_hz.len() * opts.trans_axes.len()
            )
        }
    );
    let bar = progress_bar(jobs.len() as u64, &label, opts.show_progress);
    let run_opts = |seed| RunOptions {
        control_on: opts.control_on,
        seed,
    };
    let results = crate::parallel::on_all_cores(
        &jobs,
        |job| match *job {
            Job::Isolation(i) => Measured::Isolation(
                Run::new(&loaded[i], run_opts(seeds[i]))
                    .progress(false)
                    .analysed()
                    .map(|r| Box::new(r.summary))
                    .map_err(|e| format!("{e:#}")),
            ),
            Job::Stability(i) => Measured::Stability(stability_of(&loaded[i])),
            Job::Trans { run, axis, freq_hz } => Measured::Trans(
                transmissibility_point(
                    &loaded[run],
                    axis,
                    freq_hz,
                    run_opts(seeds[run]),
                    opts.trans_noise,
                )
                .map_err(|e| format!("{e:#}")),
            ),
        },
        || bar.inc(1),
    );
    bar.finish_and_clear();
    for (job, r) in jobs.iter().zip(results) {
        match (job, r) {
            (Job::Isolation(i), Measured::Isolation(Ok(s))) => {
                let d = &mut drawn[*i];
                let iso = s.isolation.as_array();
                for k in 0..6 {
                    d.ratio[k] = iso[k].ratio;
                }
                d.above_table2 =
                    (0..6).all(|k| d.ratio[k].is_none_or(|r| r > PAPER_TABLE2_RATIO[k]));
                d.max_gap_fraction = s.max_gap_fraction;
                d.collisions = s.collisions;
                d.capture_episodes_after_levitate = s.metrics.capture_episodes_after_levitate;
                d.failed_coil_ticks = s.metrics.failures.failed_coil_ticks;
            }
            (Job::Stability(i), Measured::Stability(Ok(r))) => {
                let d = &mut drawn[*i];
                d.stable = r.stable;
                d.margins_met = r.margins_met == Some(true);
                let least = r
                    .margins
                    .iter()
                    .flatten()
                    .map(|m| m.least)
                    .reduce(|a, b| a.least(&b));
                d.gain_margin_db = least.and_then(|m| m.gain_margin_db);
                d.phase_margin_deg = least.and_then(|m| m.phase_margin_deg);
            }
            (Job::Trans { run, axis, freq_hz }, Measured::Trans(Ok(ratio))) => {
                drawn[*run].transmissibility_db.push(TransAt {
                    axis: DOF_NAMES[*axis],
                    freq_hz: *freq_hz,
                    db: 20.0 * ratio.max(1e-300).log10(),
                });
            }
            (
                Job::Isolation(i) | Job::Stability(i) | Job::Trans { run: i, .. },
                Measured::Isolation(Err(e)) | Measured::Stability(Err(e)) | Measured::Trans(Err(e)),
            ) => {
                drawn[*i].error.get_or_insert(e);
            }
            _ => anyhow::bail!("a Monte Carlo job came back as another kind"),
        }
    }
    // The points were measured longest first: put them back in order.
    let order = |t: &TransAt| {
        let a = opts.trans_axes.iter().position(|x| DOF_NAMES[*x] == t.axis);
        let f = opts.trans_hz.iter().position(|x| *x == t.freq_hz);
        (a, f)
    };
    for d in &mut drawn {
        d.transmissibility_db.sort_by_key(order);
    }
    Ok(aggregate(base, opts, drawn))
}

enum Measured {
    Isolation(Result<Box<crate::Summary>, String>),
    Stability(Result<Box<StabilityReport>, String>),
    Trans(Result<f64, String>),
}

/// `maglev stability` of a drawn plant.
fn stability_of(cfg: &Loaded) -> Result<Box<StabilityReport>, String> {
    let est = EstimatorModel::from_config(cfg).map_err(|e| format!("{e:#}"))?;
    let built = AsBuilt::from_config(cfg).map_err(|e| format!("{e:#}"))?;
    Ok(Box::new(analyse_with_margins(
        &cfg.name,
        &cfg.params,
        &built,
        &cfg.config.control,
        &est,
    )))
}

fn aggregate(base: &Loaded, opts: &Options, drawn: Vec<DrawnRun>) -> MonteCarlo {
    let ok: Vec<&DrawnRun> = drawn.iter().filter(|d| d.error.is_none()).collect();
    let ratios = (0..6)
        .map(|k| {
            let v: Vec<f64> = ok.iter().filter_map(|d| d.ratio[k]).collect();
            DofRatios {
                dof: DOF_NAMES[k],
                paper_table2: PAPER_TABLE2_RATIO[k],
                ratio: Distribution::of(&v),
                above_table2: v.iter().filter(|r| **r > PAPER_TABLE2_RATIO[k]).count(),
            }
        })
        .collect();
    let gaps: Vec<f64> = ok.iter().map(|d| d.max_gap_fraction).collect();
    let mut transmissibility = Vec::new();
    for &axis in &opts.trans_axes {
        for &freq_hz in &opts.trans_hz {
            let at: Vec<(usize, f64)> = ok
                .iter()
                .filter_map(|d| {
                    d.transmissibility_db
                        .iter()
                        .find(|t| t.axis == DOF_NAMES[axis] && t.freq_hz == freq_hz)
                        .map(|t| (d.index, t.db))
                })
                .collect();
            let dbs: Vec<f64> = at.iter().map(|(_, db)| *db).collect();
            if let (Some(dist), Some(&(worst_run, worst_db))) = (
                Distribution::of(&dbs),
                at.iter().max_by(|a, b| a.1.total_cmp(&b.1)),
            ) {
                transmissibility.push(TransStats {
                    axis: DOF_NAMES[axis],
                    freq_hz,
                    median_db: dist.median,
                    worst_db,
                    worst_run,
                });
            }
        }
    }
    let gms: Vec<f64> = ok.iter().filter_map(|d| d.gain_margin_db).collect();
    let pms: Vec<f64> = ok.iter().filter_map(|d| d.phase_margin_deg).collect();
    let margin = |d: &DrawnRun| {
        (0..6)
            .filter_map(|k| d.ratio[k].map(|r| r - PAPER_TABLE2_RATIO[k]))
            .fold(f64::INFINITY, f64::min)
    };
    let worst_run = drawn
        .iter()
        .max_by(|a, b| {
            // A plant whose linear loop is unstable or short of the
            // margins is worse than any isolation number.
            let flaws = |d: &DrawnRun| {
                let analysed = opts.stability;
                (
                    d.error.is_some(),
                    d.collisions,
                    analysed && !d.stable,
                    analysed && !d.margins_met,
                )
            };
            flaws(a)
                .cmp(&flaws(b))
                .then(margin(b).total_cmp(&margin(a)))
                // Of equals, the first run.
                .then(b.index.cmp(&a.index))
        })
        .map(|d| d.index);
    MonteCarlo {
        scenario: base.name.clone(),
        runs: drawn.len(),
        seed: opts.seed,
        dispersions: base.config.dispersions.clone(),
        failed_runs: drawn.len() - ok.len(),
        ratios,
        above_table2_every_dof: ok.iter().filter(|d| d.above_table2).count(),
        max_gap_fraction: Distribution::of(&gaps),
        collisions: ok.iter().map(|d| d.collisions).sum(),
        runs_with_collisions: ok.iter().filter(|d| d.collisions > 0).count(),
        capture_episodes_after_levitate: ok.iter().map(|d| d.capture_episodes_after_levitate).sum(),
        runs_with_captures: ok
            .iter()
            .filter(|d| d.capture_episodes_after_levitate > 0)
            .count(),
        runs_with_failed_coils: ok.iter().filter(|d| d.failed_coil_ticks > 0).count(),
        transmissibility,
        stability_analysed: opts.stability,
        runs_stable: ok.iter().filter(|d| d.stable).count(),
        runs_margins_met: ok.iter().filter(|d| d.stable && d.margins_met).count(),
        gain_margin_db: Distribution::of(&gms),
        phase_margin_deg: Distribution::of(&pms),
        worst_run,
        drawn,
    }
}

impl MonteCarlo {
    /// The campaign as a table for the terminal.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let last = self.seed + self.runs as u64 - 1;
        let _ = writeln!(
            o,
            "Monte Carlo of {}: {} plants drawn from [dispersions] (seeds {}–{last}), {} failed",
            self.scenario, self.runs, self.seed, self.failed_runs
        );
        let _ = writeln!(
            o,
            "ratio    min      p5       median   p95      max      > Table 2"
        );
        for r in &self.ratios {
            match &r.ratio {
                Some(d) => {
                    let _ = writeln!(
                        o,
                        "{:<6} {:>8.4} {:>8.4} {:>8.4} {:>8.4} {:>8.4}   {}/{} (paper {:.4})",
                        r.dof,
                        d.min,
                        d.p5,
                        d.median,
                        d.p95,
                        d.max,
                        r.above_table2,
                        self.runs,
                        r.paper_table2
                    );
                }
                None => {
                    let _ = writeln!(o, "{:<6} (the base does not move in this DOF)", r.dof);
                }
            }
        }
        let _ = writeln!(
            o,
            "above Table 2 in every DOF: {}/{} runs",
            self.above_table2_every_dof, self.runs
        );
        if let Some(g) = &self.max_gap_fraction {
            let _ = writeln!(
                o,
                "max gap fraction: min {:.3}, median {:.3}, p95 {:.3}, max {:.3}",
                g.min, g.median, g.p95, g.max
            );
        }
        let _ = writeln!(
            o,
            "collisions {} (in {} runs), capture episodes after levitate {} (in {} runs), \
             a coil found faulty in {} runs",
            self.collisions,
            self.runs_with_collisions,
            self.capture_episodes_after_levitate,
            self.runs_with_captures,
            self.runs_with_failed_coils
        );
        if self.stability_analysed {
            let _ = write!(
                o,
                "linearised closed loop stable: {}/{} runs; margins (≥ {MIN_GAIN_MARGIN_DB} dB, ≥ {MIN_PHASE_MARGIN_DEG}°) met: {}/{}",
                self.runs_stable, self.runs, self.runs_margins_met, self.runs
            );
            if let (Some(g), Some(p)) = (&self.gain_margin_db, &self.phase_margin_deg) {
                let _ = write!(
                    o,
                    "; least gain margin min {:.1} median {:.1} dB, least phase margin min {:.1} median {:.1}°",
                    g.min, g.median, p.min, p.median
                );
            }
            let _ = writeln!(o);
        }
        if !self.transmissibility.is_empty() {
            let _ = writeln!(o, "transmissibility   median dB   worst dB (run)");
            for t in &self.transmissibility {
                let _ = writeln!(
                    o,
                    "{:<3} {:>9.3} Hz   {:>9.1}   {:>8.1} (#{})",
                    t.axis, t.freq_hz, t.median_db, t.worst_db, t.worst_run
                );
            }
        }
        for d in self.drawn.iter().filter(|d| d.error.is_some()) {
            let _ = writeln!(
                o,
                "run #{} (seed {}) failed: {}",
                d.index,
                d.seed,
                d.error.as_deref().unwrap_or_default()
            );
        }
        if let Some(w) = self.worst_run.and_then(|i| self.drawn.get(i)) {
            let margin = (0..6)
                .filter_map(|k| w.ratio[k].map(|r| (r - PAPER_TABLE2_RATIO[k], k)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let what = match margin {
                Some((m, k)) => format!("margin over Table 2 {m:+.4} on {}", DOF_NAMES[k]),
                None => "no ratio".to_string(),
            };
            let linear = if !self.stability_analysed {
                String::new()
            } else if !w.stable {
                ", linear loop UNSTABLE".to_string()
            } else {
                let opt =
                    |v: Option<f64>, u: &str| v.map_or("none".into(), |v| format!("{v:.1} {u}"));
                format!(
                    ", margins {} / {}{}",
                    opt(w.gain_margin_db, "dB"),
                    opt(w.phase_margin_deg, "°"),
                    if w.margins_met { "" } else { " (SHORT)" }
                )
            };
            let _ = writeln!(
                o,
                "worst run #{} (seed {}): {what}, gap {:.3}, {} collisions{linear}; to run it again:\n  {}",
                w.index, w.seed, w.max_gap_fraction, w.collisions, w.command
            );
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev_launch::config::Source;

    /// table2 cut to 2 s: the campaign's mechanics, not its isolation.
    fn short() -> Loaded {
        let sets = [
            "duration_s=2.0".to_string(),
            "analysis_window_s=[0.5, 2.0]".to_string(),
        ];
        Loaded::load(
            &Source::paper(),
            &Source::scenario("table2").unwrap(),
            &sets,
        )
        .unwrap()
    }

    fn options(runs: usize, seed: u64) -> Options {
        Options {
            runs,
            seed,
            control_on: true,
            trans_hz: vec![],
            trans_axes: vec![],
            trans_noise: false,
            // The CLI test analyses the drawn plants; here only the runs.
            stability: false,
            show_progress: false,
            reproduce_with: "maglev run --scenario table2".into(),
        }
    }

    #[test]
    fn a_campaign_is_the_same_for_its_seed_and_each_run_is_its_command() {
        let base = short();
        let a = monte_carlo(&base, &options(3, 5)).unwrap();
        let b = monte_carlo(&base, &options(3, 5)).unwrap();
        let json = |m: &MonteCarlo| serde_json::to_string(m).unwrap();
        assert_eq!(json(&a), json(&b));
        assert_eq!(a.failed_runs, 0);
        // Each run differs: its own plant and its own noise.
        assert_ne!(a.drawn[0].ratio, a.drawn[1].ratio);
        assert_ne!(a.drawn[0].truth, a.drawn[1].truth);
        // Run 1 alone (seed 6) is run 1 of the campaign: a run does not
        // depend on how many there are.
        let alone = monte_carlo(&base, &options(1, 6)).unwrap();
        assert_eq!(alone.drawn[0].ratio, a.drawn[1].ratio);
        assert_eq!(alone.drawn[0].truth, a.drawn[1].truth);
        // And its --set line, loaded as `maglev run` would, flies it again.
        let d = &a.drawn[1];
        let sets: Vec<String> = base.sets.iter().chain(&d.truth).cloned().collect();
        for s in &sets {
            assert!(d.command.contains(&quoted(s)), "{} lacks {s}", d.command);
        }
        assert!(d.command.contains("--seed 6 "), "{}", d.command);
        let cfg = Loaded::load(
            &Source::paper(),
            &Source::scenario("table2").unwrap(),
            &sets,
        )
        .unwrap();
        let opts = RunOptions {
            control_on: true,
            seed: 6,
        };
        let again = Run::new(&cfg, opts).progress(false).analysed().unwrap();
        let ratios = again.summary.isolation.as_array().map(|i| i.ratio);
        assert_eq!(ratios, d.ratio);
    }

    /// The worst run is a plant with an unstable or short linear loop
    /// before one that only isolates less.
    #[test]
    fn a_plant_short_of_its_margins_is_the_worst_run() {
        let run = |index: usize, ratio: f64, stable: bool, met: bool| DrawnRun {
            index,
            seed: index as u64,
            truth: vec![],
            command: String::new(),
            error: None,
            ratio: [Some(ratio); 6],
            above_table2: true,
            max_gap_fraction: 0.3,
            collisions: 0,
            capture_episodes_after_levitate: 0,
            failed_coil_ticks: 0,
            transmissibility_db: vec![],
            stable,
            gain_margin_db: Some(if met { 11.0 } else { 4.0 }),
            phase_margin_deg: Some(40.0),
            margins_met: met,
        };
        let base = short();
        let mut opts = options(3, 1);
        opts.stability = true;
        let mc = aggregate(
            &base,
            &opts,
            vec![
                run(0, 0.96, true, true),
                run(1, 0.99, true, false),
                run(2, 0.99, true, true),
            ],
        );
        assert_eq!(mc.worst_run, Some(1));
        assert_eq!((mc.runs_stable, mc.runs_margins_met), (3, 2));
        assert!(mc.table().contains("(SHORT)"), "{}", mc.table());
        let mc = aggregate(
            &base,
            &opts,
            vec![run(0, 0.96, true, false), run(1, 0.99, false, true)],
        );
        assert_eq!(mc.worst_run, Some(1));
        assert!(mc.table().contains("UNSTABLE"));
        // Without the analysis, the isolation decides.
        opts.stability = false;
        let mc = aggregate(
            &base,
            &opts,
            vec![run(0, 0.96, true, true), run(1, 0.99, false, false)],
        );
        assert_eq!(mc.worst_run, Some(0));
    }

    #[test]
    fn order_statistics_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(|i| i as f64).collect();
        let d = Distribution::of(&v).unwrap();
        assert_eq!((d.min, d.max), (1.0, 100.0));
        // Rank round(0.05 × 99) = 5 (the sixth value), round(49.5) = 50.
        assert_eq!((d.p5, d.median, d.p95), (6.0, 51.0, 95.0));
        assert_eq!(Distribution::of(&[f64::NAN]), None);
        let one = Distribution::of(&[0.5]).unwrap();
        assert_eq!((one.min, one.p5, one.median, one.max), (0.5, 0.5, 0.5, 0.5));
    }

    #[test]
    fn a_set_is_quoted_for_the_shell() {
        assert_eq!(quoted("truth.a=[1.0, 2.0]"), "'truth.a=[1.0, 2.0]'");
        assert_eq!(quoted("it's"), r"'it'\''s'");
    }
}
