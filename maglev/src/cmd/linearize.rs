//! `maglev linearize`: the passive plant linearised about rest (M, C, K, modes).

use crate::cli::{check_writable, load, usage, write_json, ConfigJson, Outcome};

pub fn run(a: ConfigJson) -> Outcome {
    let cfg = load(&a.config, "table2", &a.sets).map_err(usage)?;
    check_writable(&a.json)?;
    write_json(&a.json, &maglev_analysis::linearize::linearize_json(&cfg))?;
    Ok(Ok(()))
}
