//! `maglev linearize`: the passive plant's M, C, K about the centred pose
//! (`model::linear`, the paper's eq. (1) linearised) and its modes.

use model::linear::{linearize, ModeKind};
use serde::Serialize;

use maglev_launch::config::Loaded;

/// `maglev linearize --json`.
#[derive(Debug, Clone, Serialize)]
pub struct LinearizeJson {
    #[serde(rename = "M")]
    pub m: Vec<Vec<f64>>,
    #[serde(rename = "C")]
    pub c: Vec<Vec<f64>>,
    #[serde(rename = "K")]
    pub k: Vec<Vec<f64>>,
    pub natural_frequencies_hz: [f64; 6],
    pub damping_ratios: [f64; 6],
    /// "elastic", "damped-free" (no stiffness; damping ratio reported as 1) or
    /// "free" (neither stiffness nor damping; damping ratio reported as 0).
    pub mode_kinds: Vec<String>,
}

fn rows(m: &model::Mat6) -> Vec<Vec<f64>> {
    (0..6)
        .map(|i| (0..6).map(|j| m[(i, j)]).collect())
        .collect()
}

pub fn linearize_json(cfg: &Loaded) -> LinearizeJson {
    let lin = linearize(&cfg.params);
    let modes = lin.modes();
    LinearizeJson {
        m: rows(&lin.mass),
        c: rows(&lin.damping),
        k: rows(&lin.stiffness),
        natural_frequencies_hz: modes.natural_frequencies_hz,
        damping_ratios: modes.damping_ratios,
        mode_kinds: modes
            .kinds
            .iter()
            .map(|k| match k {
                ModeKind::Elastic => "elastic",
                ModeKind::DampedFree => "damped-free",
                ModeKind::Free => "free",
            })
            .map(String::from)
            .collect(),
    }
}
