//! `maglev montecarlo`: a scenario flown on many plants drawn from the
//! configuration's `[dispersions]`, the distribution of what each measured,
//! and the worst run's command line.

use std::path::PathBuf;

use maglev_analysis::montecarlo::{monte_carlo, Options};

use crate::cli::{check_writable, load, say, usage, write_json, Common, OnOff, Outcome, Usage};
use crate::cmd::transmissibility::Axis;

#[derive(clap::Args)]
#[command(
    after_help = "Example: maglev montecarlo --scenario table2 --runs 100 --json mc.json\n\
    Tolerances: config/paper.toml [dispersions] (--set dispersions.cable_stiffness_rel=0.1)."
)]
pub struct MonteCarloArgs {
    /// table2, table2-ground, sweep, step, sine-track, table2-{2,10,20,50}hz, quiet, or a scenario file.
    #[arg(long, default_value = "table2")]
    pub scenario: String,
    #[command(flatten)]
    pub common: Common,
    /// Plants to draw; run i uses seed --seed + i for its draw and its noise.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub runs: usize,
    /// Write the campaign (distributions and every run) as JSON here.
    #[arg(long, value_name = "F.json")]
    pub json: Option<PathBuf>,
    /// Also measure each drawn plant's transmissibility at these
    /// frequencies (Hz, comma-separated), e.g. 0.1,1,10,50.
    #[arg(long, value_delimiter = ',', value_name = "HZ,…")]
    pub trans_hz: Vec<f64>,
    /// The axes of --trans-hz.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Axis::X, Axis::Y, Axis::Z])]
    pub trans_axes: Vec<Axis>,
    /// Sensor noise on during the transmissibility points (below 1 Hz each
    /// point is then 60 cycles long).
    #[arg(long)]
    pub trans_noise: bool,
    /// Skip each drawn plant's stability and margin analysis (about 8 s of
    /// CPU per run): for campaigns that vary only what the linear loop
    /// does not see, such as sensor noise.
    #[arg(long)]
    pub no_stability: bool,
}

/// Most runs one campaign takes.
const MAX_RUNS: usize = 100_000;

pub fn run(a: MonteCarloArgs) -> Outcome {
    if !(1..=MAX_RUNS).contains(&a.runs) {
        return Err(Usage(format!("--runs {}: need 1–{MAX_RUNS}", a.runs)));
    }
    let cfg = load(&a.common.config, &a.scenario, &a.common.all_sets()).map_err(usage)?;
    let nyquist_quarter = 0.25 * cfg.config.control.rate_hz;
    if let Some(f) = a
        .trans_hz
        .iter()
        .find(|f| !(f.is_finite() && **f >= 1e-3 && **f <= nyquist_quarter))
    {
        return Err(Usage(format!(
            "--trans-hz {f}: need 0.001 Hz to a quarter of the control rate ({nyquist_quarter} Hz)"
        )));
    }
    check_writable(&a.json)?;
    let mut reproduce_with = format!("maglev run --scenario {}", a.scenario);
    if let Some(c) = &a.common.config {
        reproduce_with += &format!(" --config {c}");
    }
    if a.common.control == OnOff::Off {
        reproduce_with += " --control off";
    }
    let opts = Options {
        runs: a.runs,
        seed: a.common.seed,
        control_on: a.common.control == OnOff::On,
        trans_hz: a.trans_hz.clone(),
        trans_axes: a.trans_axes.iter().map(|x| *x as usize).collect(),
        trans_noise: a.trans_noise,
        stability: !a.no_stability,
        show_progress: !a.common.quiet,
        reproduce_with,
    };
    let mc = match monte_carlo(&cfg, &opts) {
        Ok(mc) => mc,
        Err(e) => return Ok(Err(e)),
    };
    say(&mc.table());
    if a.json.is_some() {
        write_json(&a.json, &mc)?;
    }
    if mc.failed_runs > 0 {
        return Ok(Err(anyhow::anyhow!(
            "{} of {} runs failed",
            mc.failed_runs,
            mc.runs
        )));
    }
    Ok(Ok(()))
}
