//! `maglev faults`: the scenario flown once per single fault (every sensor
//! channel, every coil, every node process), and what each fault did.

use std::path::PathBuf;

use maglev_analysis::fault_campaign::{fault_campaign, Options};

use crate::cli::{check_writable, load, say, usage, write_json, Common, Outcome, RunFailed, Usage};

#[derive(clap::Args)]
#[command(
    after_help = "Example: maglev faults --scenario table2 --json faults.json\n\
    One fault at a time (docs/faults.md); exit 3 if any run ends in a collision or a \
    non-finite coil command."
)]
pub struct FaultsArgs {
    /// table2, table2-ground, quiet, … or a scenario file.
    #[arg(long, default_value = "table2")]
    pub scenario: String,
    #[command(flatten)]
    pub common: Common,
    /// When each fault starts (s).
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub at_s: f64,
    /// Length of each run (s).
    #[arg(long, default_value_t = 20.0, value_name = "S")]
    pub duration_s: f64,
    /// The isolation is measured from this long after the fault (s) to the end.
    #[arg(long, default_value_t = 2.0, value_name = "S")]
    pub settle_s: f64,
    /// Only the faults whose --fault form contains this, e.g. coil or psd_m[3].
    #[arg(long, value_name = "TEXT")]
    pub only: Option<String>,
    /// Write every run as JSON here.
    #[arg(long, value_name = "F.json")]
    pub json: Option<PathBuf>,
}

pub fn run(a: FaultsArgs) -> Outcome {
    if !a.common.faults.is_empty() {
        return Err(Usage(
            "--fault: the campaign injects its own faults, one per run; give a scenario without them"
                .into(),
        ));
    }
    for (name, v) in [
        ("--at-s", a.at_s),
        ("--duration-s", a.duration_s),
        ("--settle-s", a.settle_s),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Usage(format!(
                "{name} {v}: need a finite number of seconds ≥ 0"
            )));
        }
    }
    let mut sets = a.common.all_sets();
    sets.push(format!("duration_s={}", a.duration_s));
    sets.push(format!(
        "analysis_window_s=[{}, {}]",
        a.at_s + a.settle_s,
        a.duration_s
    ));
    // Loaded once with the campaign's times, so a bad scenario or time is a
    // one-line input error before any run.
    load(&a.common.config, &a.scenario, &sets).map_err(usage)?;
    let cfg = load(&a.common.config, &a.scenario, &a.common.all_sets()).map_err(usage)?;
    if !cfg.scenario.faults.is_empty() {
        return Err(Usage(format!(
            "{}: the scenario has [[faults]] of its own; the campaign injects one fault per run",
            a.scenario
        )));
    }
    check_writable(&a.json)?;
    let mut reproduce_with = format!("maglev run --scenario {}", a.scenario);
    if let Some(c) = &a.common.config {
        reproduce_with += &format!(" --config {c}");
    }
    let opts = Options {
        at_s: a.at_s,
        duration_s: a.duration_s,
        settle_s: a.settle_s,
        seed: a.common.seed,
        show_progress: !a.common.quiet,
        reproduce_with,
        only: a.only.clone(),
    };
    let campaign = match fault_campaign(&cfg, &opts) {
        Ok(c) => c,
        Err(e) => return Err(Usage(format!("{e:#}"))),
    };
    say(&campaign.table());
    if a.json.is_some() {
        write_json(&a.json, &campaign)?;
    }
    let bad = campaign
        .runs
        .iter()
        .filter(|r| r.collisions > 0 || r.nonfinite_commands > 0)
        .count();
    let errors = campaign.runs.iter().filter(|r| r.error.is_some()).count();
    if errors > 0 {
        return Ok(Err(anyhow::anyhow!(
            "{errors} of {} runs did not run",
            campaign.runs.len()
        )));
    }
    if bad > 0 {
        return Ok(Err(anyhow::Error::new(RunFailed(format!(
            "{bad} of {} faults ended in a collision or a non-finite coil command",
            campaign.runs.len()
        )))));
    }
    Ok(Ok(()))
}
