//! `maglev linearize`: the passive plant linearised about rest (M, C, K, modes).

use std::path::PathBuf;

use crate::cli::{check_writable, load, usage, write_json, Outcome};

#[derive(clap::Args)]
pub struct LinearizeArgs {
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Write the JSON here (default: standard output).
    #[arg(long, value_name = "F.json")]
    pub json: Option<PathBuf>,
}

pub fn run(a: LinearizeArgs) -> Outcome {
    let cfg = load(&a.config, "table2", &a.sets).map_err(usage)?;
    check_writable(&a.json)?;
    write_json(&a.json, &maglev_analysis::linearize::linearize_json(&cfg))?;
    Ok(Ok(()))
}
