//! `maglev transmissibility`: a stepped-sine curve on one axis, its table,
//! JSON and plot.

use std::path::PathBuf;

use clap::ValueEnum;
use maglev_analysis::transmissibility::{log_space, transmissibility_seeds, TransJson};
use model::DOF_NAMES;

use crate::cli::{check_writable, load, say, usage, write_json, Common, Outcome, Usage};

#[derive(clap::Args)]
pub struct TransmissibilityArgs {
    #[arg(long, value_enum)]
    pub axis: Axis,
    #[command(flatten)]
    pub common: Common,
    #[arg(long, default_value_t = 0.01)]
    pub from: f64,
    #[arg(long, default_value_t = 100.0)]
    pub to: f64,
    #[arg(long, default_value_t = 25)]
    pub points: usize,
    #[arg(long, value_name = "F.json")]
    pub json: Option<PathBuf>,
    #[arg(long, value_name = "F.png")]
    pub plot: Option<PathBuf>,
    /// Keep sensor noise and bias on during the measurement (default off:
    /// a transfer function; see docs/control.md for what noise does).
    /// Below 1 Hz each point is then measured over 60 cycles.
    #[arg(long)]
    pub noise: bool,
    /// With --noise: measure every point on N noise seeds (--seed, --seed
    /// + 1, …); the JSON's `db` is then the median, `db_worst` the worst.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub seeds: u64,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Axis {
    X,
    Y,
    Z,
    Rx,
    Ry,
    Rz,
}

/// The seeds to measure on, the options refused with a one-line reason.
fn seed_list(a: &TransmissibilityArgs) -> Result<Vec<u64>, Usage> {
    let (from, to, points, seeds) = (a.from, a.to, a.points, a.seeds);
    if !(from.is_finite()
        && to.is_finite()
        && from > 0.0
        && (to > from || (to == from && points == 1)))
    {
        return Err(Usage(format!(
            "--from {from} --to {to}: need 0 < from < to"
        )));
    }
    if !(1..=1000).contains(&points) {
        return Err(Usage(format!("--points {points}: need 1–1000")));
    }
    if !(1..=1000).contains(&seeds) {
        return Err(Usage(format!("--seeds {seeds}: need 1–1000")));
    }
    if seeds > 1 && !a.noise {
        return Err(Usage(format!(
            "--seeds {seeds}: needs --noise (without sensor noise every seed gives the same run)"
        )));
    }
    (0..seeds)
        .map(|i| a.common.seed.checked_add(i))
        .collect::<Option<Vec<u64>>>()
        .ok_or_else(|| {
            Usage(format!(
                "--seed {} --seeds {seeds}: the seeds overflow",
                a.common.seed
            ))
        })
}

/// The printed table: one row per point, with the worst seed if several.
fn table(t: &TransJson, axis: usize, seeds: &[u64]) -> String {
    let several = seeds.len() > 1;
    let mut table = format!(
        "transmissibility {} (control {}, noise {}{}):\n",
        DOF_NAMES[axis],
        t.control,
        if t.noise { "on" } else { "off" },
        if several {
            format!(", seeds {}–{}", seeds[0], seeds[seeds.len() - 1])
        } else {
            String::new()
        }
    );
    if several {
        table += "  freq (Hz)    ratio   median dB  worst dB (seed)  passive dB\n";
        for p in &t.points {
            table += &format!(
                "  {:>9.4} {:>9.3e} {:>9.2} {:>9.2} ({:>4})  {:>9.2}\n",
                p.freq_hz, p.ratio, p.db, p.db_worst, p.worst_seed, p.passive_linear_db
            );
        }
    } else {
        table += "  freq (Hz)    ratio        dB    passive dB\n";
        for p in &t.points {
            table += &format!(
                "  {:>9.4} {:>9.3e} {:>9.2} {:>9.2}\n",
                p.freq_hz, p.ratio, p.db, p.passive_linear_db
            );
        }
    }
    table
}

pub fn run(a: TransmissibilityArgs) -> Outcome {
    let seeds = seed_list(&a)?;
    let cfg = load(&a.common.config, "table2", &a.common.all_sets()).map_err(usage)?;
    if a.to > 0.25 * cfg.config.control.rate_hz {
        return Err(Usage(format!(
            "--to {}: above a quarter of the control rate",
            a.to
        )));
    }
    check_writable(&a.json)?;
    check_writable(&a.plot)?;
    let axis = a.axis as usize;
    let freqs = log_space(a.from, a.to, a.points);
    let measured = transmissibility_seeds(
        &cfg,
        axis,
        &freqs,
        a.common.run_options(),
        &seeds,
        a.noise,
        !a.common.quiet,
    );
    let t = match measured {
        Ok(t) => t,
        Err(e) => return Ok(Err(e)),
    };
    say(&table(&t, axis, &seeds));
    if a.json.is_some() {
        write_json(&a.json, &t)?;
    }
    if let Some(p) = &a.plot {
        maglev_plots::write_trans_plot(p, &t, &cfg.params).map_err(|e| usage(format!("{e:#}")))?;
        say(&format!("plot: {}\n", p.display()));
    }
    Ok(Ok(()))
}
