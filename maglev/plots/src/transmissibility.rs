//! The transmissibility curve of `maglev transmissibility --plot`.

use std::path::Path;

use maglev_analysis::transmissibility::{log_space, TransJson};
use model::linear::linearize;
use model::DOF_NAMES;

use crate::chart::{bode_png, Line};

/// The transmissibility curve with the passive linear model beside it, drawn
/// finely (the linear model is cheap).
pub fn write_trans_plot(path: &Path, t: &TransJson, params: &model::Params) -> anyhow::Result<()> {
    let axis = DOF_NAMES.iter().position(|n| *n == t.axis).unwrap_or(0);
    let f: Vec<f64> = t.points.iter().map(|p| p.freq_hz).collect();
    let db: Vec<f64> = t.points.iter().map(|p| p.db).collect();
    let lin = linearize(params);
    let fine = log_space(
        f.first().copied().unwrap_or(0.01),
        f.last().copied().unwrap_or(100.0),
        400,
    );
    let pass_db: Vec<f64> = fine
        .iter()
        .map(|fr| {
            20.0 * lin.base_transmissibility(axis, *fr)[axis]
                .norm()
                .max(1e-300)
                .log10()
        })
        .collect();
    let limit = vec![-20.0; fine.len()];
    let worst: Vec<f64> = t.points.iter().map(|p| p.db_worst).collect();
    let several = t.seeds.len() > 1;
    let label = if several {
        format!(
            "simulated, control {}, median of {} seeds",
            t.control,
            t.seeds.len()
        )
    } else {
        format!("simulated, control {}", t.control)
    };
    let mut lines = vec![
        Line {
            label: &label,
            x: &f,
            y: &db,
        },
        Line {
            label: "passive, linear model",
            x: &fine,
            y: &pass_db,
        },
        Line {
            label: "-20 dB",
            x: &fine,
            y: &limit,
        },
    ];
    if several {
        lines.push(Line {
            label: "worst seed",
            x: &f,
            y: &worst,
        });
    }
    bode_png(
        path,
        &format!("transmissibility {} (platform / base acceleration)", t.axis),
        &lines,
        1200,
        800,
    )
}
