//! PNG plots of simulation results (time histories, amplitude spectra and
//! transmissibility curves) drawn with `plotters`: the public entry points
//! and the grid of panels they lay out.
//!
//! The DejaVu Sans font is embedded in the binary and registered with
//! plotters' `ab_glyph` text renderer on first use, so plotting works on
//! machines (CI runners, containers) that have no system fonts at all
//! (`output`).
//!
//! Every entry point tolerates bad data rather than failing a whole run over
//! one plot: non-finite samples break the line, mismatched `x`/`y` lengths use
//! the shorter one (`prepare`), and empty or constant data still get a
//! readable axis (`axis`). One panel is drawn by `draw`.

mod axis;
mod draw;
mod output;
mod prepare;

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use draw::draw_panel;
use output::{font_px, render, Area, FONT};

/// One line on a panel.
#[derive(Debug, Clone, Copy)]
pub struct Line<'a> {
    /// Legend text; an empty label leaves the line out of the legend.
    pub label: &'a str,
    /// x values (time in s, or frequency in Hz)
    pub x: &'a [f64],
    /// y values, in the unit named by the panel's `y_label`.
    pub y: &'a [f64],
}

/// One panel of a grid.
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    /// Panel caption, e.g. "x".
    pub title: &'a str,
    /// y axis label including the unit, e.g. "acceleration (m/s²)".
    pub y_label: &'a str,
    /// Lines drawn on this panel; line `i` has the same colour in every panel.
    pub lines: Vec<Line<'a>>,
}

/// A grid of panels (2 columns × 3 rows for six panels; any count works: ceil(n/2) rows),
/// linear axes, shared x label, a legend in every panel, distinct colours per line index
/// (same colour for the same line index across panels). Writes a PNG of `width`×`height` px.
///
/// A single panel fills the whole width. The x label is written under the
/// bottom panel of each column only. The image format follows the file
/// extension, so `path` should end in `.png`.
pub fn grid_png(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    width: u32,
    height: u32,
) -> Result<()> {
    render(path, width, height, |root| {
        draw_grid(root, title, x_label, panels, Scale::Linear, Scale::Linear)
    })
}

/// Same, but log-scaled x axis and log-scaled y axis (for amplitude spectra); values <= 0
/// or non-finite are skipped; x range from the smallest positive x to the largest.
///
/// The y axis is limited to 10 decades below the largest value, so a single
/// numerically-zero bin (e.g. 1e-18 left after mean removal) cannot squash
/// the rest of the spectrum; values below that floor are drawn on the floor.
pub fn grid_png_loglog(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    width: u32,
    height: u32,
) -> Result<()> {
    render(path, width, height, |root| {
        draw_grid(root, title, x_label, panels, Scale::Log, Scale::Log)
    })
}

/// Same, but a log-scaled x axis and a linear y axis (for Bode plots:
/// frequency against dB or degrees); points with x <= 0 are skipped.
pub fn grid_png_logx(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    width: u32,
    height: u32,
) -> Result<()> {
    render(path, width, height, |root| {
        draw_grid(root, title, x_label, panels, Scale::Log, Scale::Linear)
    })
}

/// A single panel with log x (Hz) and linear y (dB), for transmissibility curves.
///
/// Axis labels are "frequency (Hz)" and "magnitude (dB)"; a dashed 0 dB line
/// marks unity gain whenever it lies inside the y range. Points with x <= 0
/// or non-finite values are skipped.
pub fn bode_png(path: &Path, title: &str, lines: &[Line], width: u32, height: u32) -> Result<()> {
    render(path, width, height, |root| {
        let body = title_area(root, title)?;
        let spec = PanelSpec {
            caption: "",
            x_label: "frequency (Hz)",
            y_label: "magnitude (dB)",
            lines,
            x_scale: Scale::Log,
            y_scale: Scale::Linear,
            unity_gain_line: true,
        };
        draw_panel(&body, &spec)
    })
}

// ---------------------------------------------------------------------------
// Layout

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scale {
    Linear,
    Log,
}

struct PanelSpec<'s, 'a> {
    caption: &'s str,
    x_label: &'s str,
    y_label: &'s str,
    lines: &'s [Line<'a>],
    x_scale: Scale,
    y_scale: Scale,
    unity_gain_line: bool,
}

fn title_px(area: &Area) -> u32 {
    let (w, h) = area.dim_in_pixel();
    font_px(f64::from(w.min(h)) * 0.04, 12.0, 36.0)
}

/// Draws the figure title and returns the area left below it. The extra top
/// margin keeps ascenders from touching the image edge, which plotters'
/// `titled` (at most 5 px padding) does not guarantee.
fn title_area<'a>(root: &Area<'a>, title: &str) -> Result<Area<'a>> {
    let px = title_px(root);
    let padded = root.margin(px / 3, 0, 0, 0);
    Ok(padded.titled(title, (FONT, px))?)
}

fn draw_grid(
    root: &Area,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    x_scale: Scale,
    y_scale: Scale,
) -> Result<()> {
    let body = title_area(root, title)?;
    if panels.is_empty() {
        let (w, h) = body.dim_in_pixel();
        let grey = BLACK.mix(0.6);
        let style = TextStyle::from((FONT, title_px(root)).into_font())
            .color(&grey)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ));
        body.draw_text("(no panels)", &style, (w as i32 / 2, h as i32 / 2))?;
        return Ok(());
    }
    let cols = if panels.len() == 1 { 1 } else { 2 };
    let rows = panels.len().div_ceil(cols);
    let areas = body.split_evenly((rows, cols));
    for (i, (panel, area)) in panels.iter().zip(areas.iter()).enumerate() {
        // Only the lowest panel of each column carries the shared x label.
        let bottom_of_column = i + cols >= panels.len();
        let spec = PanelSpec {
            caption: panel.title,
            x_label: if bottom_of_column { x_label } else { "" },
            y_label: panel.y_label,
            lines: &panel.lines,
            x_scale,
            y_scale,
            unity_gain_line: false,
        };
        draw_panel(area, &spec)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    use super::output::MIN_SIDE_PX;

    fn tmp_png(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("maglev-plots-{}-{}.png", name, std::process::id()))
    }

    fn assert_png(path: &Path) {
        let meta = std::fs::metadata(path).unwrap();
        assert!(
            meta.len() > 1000,
            "{} is only {} bytes",
            path.display(),
            meta.len()
        );
        // Checked: the scratch file is not needed any more.
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn six_panel_time_grid() {
        let t: Vec<f64> = (0..5000).map(|k| k as f64 * 1e-3).collect();
        let names = ["x", "y", "z", "roll", "pitch", "yaw"];
        let sig: Vec<(Vec<f64>, Vec<f64>)> = (0..6)
            .map(|i| {
                let f = 1.0 + i as f64;
                let a: Vec<f64> = t
                    .iter()
                    .map(|t| (2.0 * std::f64::consts::PI * f * t).sin() * 0.2 * (i + 1) as f64)
                    .collect();
                let b: Vec<f64> = a.iter().map(|v| 0.8 * v + 0.01).collect();
                (a, b)
            })
            .collect();
        let panels: Vec<Panel> = names
            .iter()
            .zip(&sig)
            .map(|(n, (a, b))| Panel {
                title: n,
                y_label: "acceleration (m/s²)",
                lines: vec![
                    Line {
                        label: "reference",
                        x: &t,
                        y: a,
                    },
                    Line {
                        label: "measured",
                        x: &t,
                        y: b,
                    },
                ],
            })
            .collect();
        let path = tmp_png("grid");
        grid_png(&path, "Accelerations", "time (s)", &panels, 1400, 1200).unwrap();
        assert_png(&path);
    }

    #[test]
    fn loglog_grid() {
        let dt = 1e-3;
        let t: Vec<f64> = (0..10_000).map(|k| k as f64 * dt).collect();
        let s: Vec<f64> = t
            .iter()
            .map(|t| 0.3 * (2.0 * std::f64::consts::PI * 5.0 * t).sin() + 0.01 * (300.0 * t).sin())
            .collect();
        let (f, a) = maglev_analysis::spectrum::amplitude_spectrum(&s, dt);
        let a2: Vec<f64> = a.iter().map(|v| v * 0.5).collect();
        let panels: Vec<Panel> = ["x", "y", "z"]
            .iter()
            .map(|n| Panel {
                title: n,
                y_label: "amplitude (m/s²)",
                lines: vec![
                    Line {
                        label: "open loop",
                        x: &f,
                        y: &a,
                    },
                    Line {
                        label: "closed loop",
                        x: &f,
                        y: &a2,
                    },
                ],
            })
            .collect();
        let path = tmp_png("loglog");
        grid_png_loglog(
            &path,
            "Acceleration spectra",
            "frequency (Hz)",
            &panels,
            1200,
            900,
        )
        .unwrap();
        assert_png(&path);
    }

    #[test]
    fn bode_plot() {
        let f: Vec<f64> = (0..400)
            .map(|k| 0.1 * 10f64.powf(k as f64 / 100.0))
            .collect();
        let db = |zeta: f64| -> Vec<f64> {
            f.iter()
                .map(|f| {
                    let r = f / 8.0;
                    let num = 1.0 + (2.0 * zeta * r).powi(2);
                    let den = (1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2);
                    10.0 * (num / den).log10()
                })
                .collect()
        };
        let (a, b) = (db(0.1), db(0.5));
        let lines = [
            Line {
                label: "ζ = 0.1",
                x: &f,
                y: &a,
            },
            Line {
                label: "ζ = 0.5",
                x: &f,
                y: &b,
            },
        ];
        let path = tmp_png("bode");
        bode_png(&path, "Transmissibility", &lines, 1000, 650).unwrap();
        assert_png(&path);
    }

    #[test]
    fn edge_cases_do_not_panic() {
        let nan = [f64::NAN; 10];
        let idx: Vec<f64> = (0..10).map(f64::from).collect();
        let constant = [2.5; 10];
        let zeros = [0.0; 10];
        let huge = [1e308, -1e308, f64::MAX, f64::INFINITY, 5e-324];
        // Spans more decades than f64 can take as a ratio (used to hang
        // plotters' log tick search).
        let wide = [1e-200, 1.0, 1e300];
        let mut gappy: Vec<f64> = idx.iter().map(|v| v.sin()).collect();
        gappy[3] = f64::NAN;
        gappy[7] = f64::NEG_INFINITY;
        let panels = vec![
            Panel {
                title: "empty",
                y_label: "",
                lines: vec![Line {
                    label: "nothing",
                    x: &[],
                    y: &[],
                }],
            },
            Panel {
                title: "all NaN",
                y_label: "m",
                lines: vec![Line {
                    label: "nan",
                    x: &idx,
                    y: &nan,
                }],
            },
            Panel {
                title: "constant",
                y_label: "m",
                lines: vec![
                    Line {
                        label: "2.5",
                        x: &idx,
                        y: &constant,
                    },
                    Line {
                        label: "zero",
                        x: &idx,
                        y: &zeros,
                    },
                ],
            },
            Panel {
                title: "single point",
                y_label: "m",
                lines: vec![Line {
                    label: "one",
                    x: &[1.0],
                    y: &[3.0],
                }],
            },
            Panel {
                title: "mismatched / gaps / extremes",
                y_label: "m",
                lines: vec![
                    Line {
                        label: "short x",
                        x: &idx[..4],
                        y: &gappy,
                    },
                    Line {
                        label: "gappy",
                        x: &idx,
                        y: &gappy,
                    },
                    Line {
                        label: "",
                        x: &idx[..5],
                        y: &huge,
                    },
                    Line {
                        label: "wide",
                        x: &wide,
                        y: &wide,
                    },
                ],
            },
            Panel {
                title: "no lines",
                y_label: "m",
                lines: vec![],
            },
            Panel {
                title: "odd count",
                y_label: "m",
                lines: vec![Line {
                    label: "line 0",
                    x: &idx,
                    y: &idx,
                }],
            },
        ];
        for (name, log) in [("edge-lin", false), ("edge-log", true)] {
            let path = tmp_png(name);
            if log {
                grid_png_loglog(&path, "edge cases", "x", &panels, 900, 1100).unwrap();
            } else {
                grid_png(&path, "edge cases", "x", &panels, 900, 1100).unwrap();
            }
            assert_png(&path);
        }
        let path = tmp_png("edge-bode");
        bode_png(&path, "", &panels[4].lines, 400, 300).unwrap();
        assert_png(&path);
        let path = tmp_png("edge-none");
        grid_png(&path, "", "", &[], 300, 200).unwrap();
        assert_png(&path);
        let path = tmp_png("edge-tiny");
        grid_png(&path, "tiny", "t", &panels, MIN_SIDE_PX, MIN_SIDE_PX).unwrap();
        assert!(path.exists());
    }

    #[test]
    fn errors_name_the_path() {
        let path = std::env::temp_dir()
            .join("maglev-no-such-dir-for-plots")
            .join("out.png");
        let line = [Line {
            label: "a",
            x: &[0.0, 1.0],
            y: &[0.0, 1.0],
        }];
        let err = bode_png(&path, "t", &line, 400, 300).unwrap_err();
        assert!(
            format!("{err:#}").contains(&path.display().to_string()),
            "{err:#}"
        );
        let ok_dir = tmp_png("bad-size");
        let err = bode_png(&ok_dir, "t", &line, 0, 300).unwrap_err();
        assert!(format!("{err:#}").contains(&ok_dir.display().to_string()));
    }
}
