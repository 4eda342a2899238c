//! The plots of one run: the paper's Figures 7–9 and 12–13 (time histories of
//! the platform's absolute displacement, velocity and acceleration with and
//! without control, the relative displacement and gap use, amplitude spectra
//! of platform and disturbance) and the ⅓-octave residual against the ISS
//! limit.

use std::path::Path;

use anyhow::Context;
use maglev_analysis::isolation::{History, ACC_UNITS};
use maglev_analysis::spectrum::amplitude_spectrum;
use maglev_analysis::summary::ThirdOctave;
use maglev_analysis::RunResult;
use model::DOF_NAMES;

use crate::chart::{grid_png, grid_png_loglog, Line, Panel};

/// Picks a series out of a history.
type Pick = fn(&History) -> &Vec<[f64; 6]>;

/// One time-history figure: file stem, quantity, units (translation,
/// rotation), the platform's series and the base's, if it has one.
struct HistoryPlot {
    file: &'static str,
    what: &'static str,
    units: [&'static str; 2],
    platform: Pick,
    base: Option<Pick>,
}

const HISTORY_PLOTS: [HistoryPlot; 3] = [
    HistoryPlot {
        file: "displacement",
        what: "absolute displacement",
        units: ["m", "rad"],
        platform: |h| &h.platform_pose,
        base: Some(|h| &h.base_pose),
    },
    HistoryPlot {
        file: "velocity",
        what: "absolute velocity",
        units: ["m/s", "rad/s"],
        platform: |h| &h.platform_vel,
        base: None,
    },
    HistoryPlot {
        file: "acceleration",
        what: "absolute acceleration",
        units: ["m/s²", "rad/s²"],
        platform: |h| &h.platform_acc,
        base: Some(|h| &h.base_acc),
    },
];

fn dof_column(v: &[[f64; 6]], i: usize) -> Vec<f64> {
    v.iter().map(|x| x[i]).collect()
}

/// The six columns of a DOF series.
fn columns(v: &[[f64; 6]]) -> Vec<Vec<f64>> {
    (0..6).map(|i| dof_column(v, i)).collect()
}

/// Six panels, one per DOF, each with the lines `lines_of(i)`.
fn dof_panels<'a>(
    y_labels: &'a [String],
    mut lines_of: impl FnMut(usize) -> Vec<Line<'a>>,
) -> Vec<Panel<'a>> {
    (0..6)
        .map(|i| Panel {
            title: DOF_NAMES[i],
            y_label: &y_labels[i],
            lines: lines_of(i),
        })
        .collect()
}

/// A run and the six columns of one of its series.
type RunColumns<'a> = (&'a RunResult, &'a Vec<Vec<f64>>);

/// Panel `i`'s time lines: the run's (label, run, its six columns) and, with
/// a control-off run, that one's too.
fn time_lines<'a>(
    (label, on, on_cols): (&'a str, &'a RunResult, &'a [Vec<f64>]),
    (off_label, off): (&'a str, Option<RunColumns<'a>>),
    i: usize,
) -> Vec<Line<'a>> {
    let mut lines = vec![Line {
        label,
        x: &on.analysis.history.t_s,
        y: &on_cols[i],
    }];
    if let Some((o, c)) = off {
        lines.push(Line {
            label: off_label,
            x: &o.analysis.history.t_s,
            y: &c[i],
        });
    }
    lines
}

/// Figures 7–9 and 12–13 for a run, and its ⅓-octave plot; the paths written.
pub fn write_run_plots(
    dir: &Path,
    on: &RunResult,
    off: Option<&RunResult>,
) -> anyhow::Result<Vec<String>> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create plot directory {}", dir.display()))?;
    let name = &on.summary.scenario;
    let control_label = format!("platform, control {}", on.summary.control);
    let figures = Figures {
        name,
        control_label: &control_label,
        on,
        off,
    };
    let mut written = Vec::new();
    for kind in &HISTORY_PLOTS {
        let path = dir.join(format!("{name}-{}.png", kind.file));
        write_history_plot(&path, &figures, kind)?;
        written.push(path.display().to_string());
    }
    let path = dir.join(format!("{name}-relative.png"));
    write_relative_plot(&path, &figures)?;
    written.push(path.display().to_string());
    let path = dir.join(format!("{name}-spectrum.png"));
    write_spectrum_plot(&path, &figures)?;
    written.push(path.display().to_string());
    let path = dir.join(format!("{name}-third_octave.png"));
    write_third_octave_plot(&path, name, &on.summary.metrics.third_octave)?;
    written.push(path.display().to_string());
    Ok(written)
}

/// The runs one set of figures compares: the run, and the same run with
/// control off if it was made.
struct Figures<'a> {
    name: &'a str,
    control_label: &'a str,
    on: &'a RunResult,
    off: Option<&'a RunResult>,
}

fn write_history_plot(path: &Path, f: &Figures, kind: &HistoryPlot) -> anyhow::Result<()> {
    let (name, control_label, on, off) = (f.name, f.control_label, f.on, f.off);
    let h_on = &on.analysis.history;
    let cols_on = columns((kind.platform)(h_on));
    let cols_off = off.map(|o| columns((kind.platform)(&o.analysis.history)));
    let cols_base = kind.base.map(|b| columns(b(h_on)));
    let y_labels: Vec<String> = (0..6)
        .map(|i| format!("{} ({})", kind.what, kind.units[usize::from(i >= 3)]))
        .collect();
    let panels = dof_panels(&y_labels, |i| {
        let mut lines = time_lines(
            (control_label, on, &cols_on),
            ("platform, control off", off.zip(cols_off.as_ref())),
            i,
        );
        if let Some(b) = &cols_base {
            lines.push(Line {
                label: "base",
                x: &h_on.t_s,
                y: &b[i],
            });
        }
        lines
    });
    grid_png(
        path,
        &format!("{name}: platform {}", kind.what),
        "time (s)",
        &panels,
        1400,
        1200,
    )
}

/// Relative displacement and gap use.
fn write_relative_plot(path: &Path, f: &Figures) -> anyhow::Result<()> {
    let (name, control_label, on, off) = (f.name, f.control_label, f.on, f.off);
    let h_on = &on.analysis.history;
    let rel = columns(&h_on.rel_pose);
    let rel_off = off.map(|o| columns(&o.analysis.history.rel_pose));
    let y_labels: Vec<String> = (0..6)
        .map(|i| {
            format!(
                "relative displacement ({})",
                if i < 3 { "m" } else { "rad" }
            )
        })
        .collect();
    let mut panels = dof_panels(&y_labels, |i| {
        time_lines(
            (control_label, on, &rel),
            ("control off", off.zip(rel_off.as_ref())),
            i,
        )
    });
    panels.push(Panel {
        title: "gap use (1 = contact)",
        y_label: "largest gap fraction",
        lines: vec![Line {
            label: control_label,
            x: &h_on.t_s,
            y: &h_on.max_gap,
        }],
    });
    grid_png(
        path,
        &format!("{name}: relative displacement and gap"),
        "time (s)",
        &panels,
        1400,
        1600,
    )
}

/// Figure 13: amplitude spectra over the analysis window.
fn write_spectrum_plot(path: &Path, f: &Figures) -> anyhow::Result<()> {
    let (name, control_label, on, off) = (f.name, f.control_label, f.on, f.off);
    let dt = on.analysis.dt_s();
    let spectra = |v: &[[f64; 6]]| -> Vec<(Vec<f64>, Vec<f64>)> {
        (0..6)
            .map(|i| amplitude_spectrum(&dof_column(v, i), dt))
            .collect()
    };
    let sp_plat = spectra(&on.analysis.window_platform_acc);
    let sp_base = spectra(&on.analysis.window_base_acc);
    let sp_off = off.map(|o| spectra(&o.analysis.window_platform_acc));
    let y_labels: Vec<String> = (0..6)
        .map(|i| format!("amplitude ({})", ACC_UNITS[i]))
        .collect();
    let panels = dof_panels(&y_labels, |i| {
        let mut lines = vec![
            Line {
                label: "disturbance (base)",
                x: &sp_base[i].0,
                y: &sp_base[i].1,
            },
            Line {
                label: control_label,
                x: &sp_plat[i].0,
                y: &sp_plat[i].1,
            },
        ];
        if let Some(s) = &sp_off {
            lines.push(Line {
                label: "platform, control off",
                x: &s[i].0,
                y: &s[i].1,
            });
        }
        lines
    });
    grid_png_loglog(
        path,
        &format!("{name}: acceleration spectra"),
        "frequency (Hz)",
        &panels,
        1400,
        1200,
    )
}

/// ⅓-octave band rms of x, y, z (µg) against the ISS limit, log-log; the
/// unresolved bands are left out.
pub fn write_third_octave_plot(path: &Path, name: &str, t: &ThirdOctave) -> anyhow::Result<()> {
    let resolved = |v: &[Option<f64>]| -> (Vec<f64>, Vec<f64>) {
        t.centre_hz
            .iter()
            .zip(v)
            .filter_map(|(f, r)| r.map(|r| (*f, r)))
            .unzip()
    };
    let series = [
        ("x", resolved(&t.band_rms.x)),
        ("y", resolved(&t.band_rms.y)),
        ("z", resolved(&t.band_rms.z)),
    ];
    let mut lines: Vec<Line> = series
        .iter()
        .map(|(label, (f, r))| Line { label, x: f, y: r })
        .collect();
    lines.push(Line {
        label: "ISS limit",
        x: &t.centre_hz,
        y: &t.iss_limit_ug,
    });
    let title = match (t.worst_margin_db, t.worst_band_hz, &t.worst_axis) {
        (Some(w), Some(f), Some(a)) => format!(
            "{name}: 1/3-octave platform acceleration (worst margin {w:.1} dB at {f:.3} Hz, {a})"
        ),
        _ => format!("{name}: 1/3-octave platform acceleration (no band resolved)"),
    };
    grid_png_loglog(
        path,
        &title,
        "band centre frequency (Hz)",
        &[Panel {
            title: "x, y, z against the ISS limit",
            y_label: "band rms (µg)",
            lines,
        }],
        1200,
        800,
    )
}
