//! `maglev stability`: the eigenvalues of the whole sampled closed loop
//! linearised about rest, at every centring weight.

use std::path::PathBuf;

use maglev_analysis::stability::{analyse, EstimatorModel};

use crate::cli::{check_writable, load, say, usage, write_json, Outcome};

#[derive(clap::Args)]
pub struct StabilityArgs {
    #[arg(long, default_value = "table2")]
    pub scenario: String,
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    #[arg(long, value_name = "F.json")]
    pub json: Option<PathBuf>,
}

pub fn run(a: StabilityArgs) -> Outcome {
    let cfg = load(&a.config, &a.scenario, &a.sets).map_err(usage)?;
    check_writable(&a.json)?;
    let est = EstimatorModel::from_config(&cfg).map_err(|e| usage(format!("{e:#}")))?;
    let r = analyse(&cfg.name, &cfg.params, &cfg.config.control, &est);
    let mut text = format!(
        "stability of {} (estimator {}, {} states, linearised about rest): {}\n  largest |λ|^N over {:.0} s: {:.3e} (|λ| per tick {:.9})\n  slowest time constants (s):",
        r.scenario,
        r.estimator,
        r.states,
        if r.stable { "STABLE" } else { "UNSTABLE" },
        r.span_s,
        r.spectral_radius_over_span,
        r.spectral_radius
    );
    for p in r.slowest.iter().take(6) {
        text += &format!(" {:.2}", p.time_constant_s);
    }
    say(&(text + "\n"));
    if a.json.is_some() {
        write_json(&a.json, &r)?;
    }
    if r.stable {
        Ok(Ok(()))
    } else {
        Ok(Err(anyhow::anyhow!("the closed loop is unstable")))
    }
}
