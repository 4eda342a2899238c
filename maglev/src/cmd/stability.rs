//! `maglev stability`: the eigenvalues of the whole sampled closed loop
//! linearised about rest, at every centring weight.

use maglev_analysis::stability::{
    analyse_with_margins, AsBuilt, EstimatorModel, MIN_GAIN_MARGIN_DB, MIN_PHASE_MARGIN_DEG,
};

use crate::cli::{check_writable, load, say, usage, write_json, ConfigJson, Outcome};

#[derive(clap::Args)]
pub struct StabilityArgs {
    /// The scenario whose configuration is analysed (its gains may differ).
    #[arg(long, default_value = "table2")]
    pub scenario: String,
    #[command(flatten)]
    pub out: ConfigJson,
    /// Also draw each loop's Bode plot (|L| and arg L per DOF, every
    /// centring weight) into this PNG.
    #[arg(long, value_name = "F.png")]
    pub plot: Option<std::path::PathBuf>,
}

pub fn run(a: StabilityArgs) -> Outcome {
    let cfg = load(&a.out.config, &a.scenario, &a.out.sets).map_err(usage)?;
    check_writable(&a.out.json)?;
    check_writable(&a.plot)?;
    let est = EstimatorModel::from_config(&cfg).map_err(|e| usage(format!("{e:#}")))?;
    // The plant as built: its [truth] and the compute latency.
    let built = AsBuilt::from_config(&cfg).map_err(|e| usage(format!("{e:#}")))?;
    let r = analyse_with_margins(&cfg.name, &cfg.params, &built, &cfg.config.control, &est);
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
    text += &format!(
        "\n  loop margins, opened at each DOF's wrench input, least over centring weights {:?} (needed: {} dB, {}°): {}\n",
        maglev_analysis::stability::CENTRING_WEIGHTS,
        MIN_GAIN_MARGIN_DB,
        MIN_PHASE_MARGIN_DEG,
        if r.margins_met == Some(true) { "MET" } else { "NOT MET" }
    );
    text += "    dof  gain up dB (at Hz)     gain down dB (at Hz)   phase deg (at Hz)     delay ms  |1+L| min\n";
    let opt = |v: Option<f64>, scale: f64, prec: usize| {
        v.map_or("none".to_string(), |v| format!("{:.prec$}", v * scale))
    };
    for d in r.margins.iter().flatten() {
        let m = &d.least;
        text += &format!(
            "    {:<3}  {:>6} ({:>9})   {:>6} ({:>9})    {:>6} ({:>9})   {:>8}  {:>9.3}\n",
            d.dof,
            opt(m.gain_margin_up_db, 1.0, 1),
            opt(m.gain_margin_up_hz, 1.0, 3),
            opt(m.gain_margin_down_db, 1.0, 1),
            opt(m.gain_margin_down_hz, 1.0, 4),
            opt(m.phase_margin_deg, 1.0, 1),
            opt(m.gain_crossover_hz, 1.0, 3),
            opt(m.delay_margin_s, 1e3, 2),
            m.modulus_margin
        );
    }
    say(&text);
    if let Some(p) = &a.plot {
        let f = maglev_plots::stability::loop_plot_frequencies(cfg.config.control.rate_hz);
        let responses = maglev_analysis::stability::loop_responses(
            &cfg.params,
            &built,
            &cfg.config.control,
            &est,
            &f,
        );
        let least: Vec<_> = r.margins.iter().flatten().map(|d| d.least).collect();
        maglev_plots::write_loop_plot(
            p,
            &format!(
                "loops of {} opened at each DOF's wrench input (the others closed), {} Hz",
                r.scenario, r.rate_hz
            ),
            &f,
            &responses,
            &least,
        )
        .map_err(|e| usage(format!("{e:#}")))?;
        say(&format!("plot: {}\n", p.display()));
    }
    if a.out.json.is_some() {
        write_json(&a.out.json, &r)?;
    }
    if r.stable {
        Ok(Ok(()))
    } else {
        Ok(Err(anyhow::anyhow!("the closed loop is unstable")))
    }
}
