//! `maglev stability`: the eigenvalues of the whole sampled closed loop
//! linearised about rest, at every centring weight.

use maglev_analysis::stability::{analyse, AsBuilt, EstimatorModel};

use crate::cli::{check_writable, load, say, usage, write_json, ConfigJson, Outcome};

#[derive(clap::Args)]
pub struct StabilityArgs {
    /// The scenario whose configuration is analysed (its gains may differ).
    #[arg(long, default_value = "table2")]
    pub scenario: String,
    #[command(flatten)]
    pub out: ConfigJson,
}

pub fn run(a: StabilityArgs) -> Outcome {
    let cfg = load(&a.out.config, &a.scenario, &a.out.sets).map_err(usage)?;
    check_writable(&a.out.json)?;
    let est = EstimatorModel::from_config(&cfg).map_err(|e| usage(format!("{e:#}")))?;
    // The plant as built: its [truth] and the compute latency.
    let built = AsBuilt::from_config(&cfg).map_err(|e| usage(format!("{e:#}")))?;
    let r = analyse(&cfg.name, &cfg.params, &built, &cfg.config.control, &est);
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
    if a.out.json.is_some() {
        write_json(&a.out.json, &r)?;
    }
    if r.stable {
        Ok(Ok(()))
    } else {
        Ok(Err(anyhow::anyhow!("the closed loop is unstable")))
    }
}
