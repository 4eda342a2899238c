//! The loops' Bode plot of `maglev stability --plot`: each DOF's loop (opened
//! at its wrench input, the others closed) in magnitude and phase, at every
//! centring weight, with the margins' reference lines.

use std::path::Path;

use maglev_analysis::stability::{LoopMargins, CENTRING_WEIGHTS};
use maglev_analysis::transmissibility::log_space;
use model::DOF_NAMES;
use nalgebra::Complex;

use crate::chart::{grid_png_logx, Line, Panel};

/// Plot points from 10 µHz to just below Nyquist.
const POINTS: usize = 300;

/// The frequencies (Hz) a loop plot is drawn at for a control rate (Hz).
pub fn loop_plot_frequencies(rate_hz: f64) -> Vec<f64> {
    log_space(1e-5, 0.499 * rate_hz, POINTS)
}

/// Bode plot of `responses` (`[weight][frequency][dof]`, as
/// `maglev_analysis::stability::loop_responses` gives them at `f_hz`): left
/// column |L| in dB with 0 dB, right column arg L in degrees (unwrapped
/// from the lowest frequency) with −180° and −150° (a 30° phase margin). `margins` (one per DOF, the least over the
/// weights) name each panel's margins.
pub fn write_loop_plot(
    path: &Path,
    title: &str,
    f_hz: &[f64],
    responses: &[Vec<Vec<Complex<f64>>>],
    margins: &[LoopMargins],
) -> anyhow::Result<()> {
    anyhow::ensure!(
        responses.len() == CENTRING_WEIGHTS.len() && margins.len() == DOF_NAMES.len(),
        "a loop plot needs every centring weight and every DOF"
    );
    let labels: Vec<String> = CENTRING_WEIGHTS
        .iter()
        .map(|w| format!("centring weight {w}"))
        .collect();
    // [weight][dof] series of dB and degrees.
    let series = |f: &dyn Fn(Complex<f64>) -> f64| -> Vec<Vec<Vec<f64>>> {
        responses
            .iter()
            .map(|by_f| {
                (0..DOF_NAMES.len())
                    .map(|d| by_f.iter().map(|l| f(l[d])).collect())
                    .collect()
            })
            .collect()
    };
    let db = series(&|l| 20.0 * l.norm().max(1e-300).log10());
    // The phase unwrapped along frequency, so the −180° crossings read as
    // crossings, not as jumps of 360°.
    let mut deg = series(&|l| l.arg().to_degrees());
    for by_dof in &mut deg {
        for phase in by_dof {
            unwrap_degrees(phase);
        }
    }
    let zero = vec![0.0; f_hz.len()];
    let critical = vec![-180.0; f_hz.len()];

    let band_low = vec![-150.0; f_hz.len()];

    let captions: Vec<(String, String)> = DOF_NAMES
        .iter()
        .zip(margins)
        .map(|(name, m)| {
            let opt = |v: Option<f64>, unit: &str| {
                v.map_or("none".to_string(), |v| format!("{v:.1} {unit}"))
            };
            (
                format!("{name}: |L|, gain margin {}", opt(m.gain_margin_db, "dB")),
                format!(
                    "{name}: arg L, phase margin {} at {}",
                    opt(m.phase_margin_deg, "°"),
                    opt(m.gain_crossover_hz, "Hz")
                ),
            )
        })
        .collect();
    let mut panels = Vec::with_capacity(2 * DOF_NAMES.len());
    for d in 0..DOF_NAMES.len() {
        let mut mag: Vec<Line> = (0..responses.len())
            .map(|w| Line {
                label: &labels[w],
                x: f_hz,
                y: &db[w][d],
            })
            .collect();
        mag.push(Line {
            label: "0 dB",
            x: f_hz,
            y: &zero,
        });
        let mut phase: Vec<Line> = (0..responses.len())
            .map(|w| Line {
                label: &labels[w],
                x: f_hz,
                y: &deg[w][d],
            })
            .collect();
        phase.push(Line {
            label: "−180°",
            x: f_hz,
            y: &critical,
        });
        phase.push(Line {
            label: "−150° (30° margin)",
            x: f_hz,
            y: &band_low,
        });
        panels.push(Panel {
            title: &captions[d].0,
            y_label: "|L| (dB)",
            lines: mag,
        });
        panels.push(Panel {
            title: &captions[d].1,
            y_label: "arg L (°)",
            lines: phase,
        });
    }
    grid_png_logx(path, title, "frequency (Hz)", &panels, 1600, 2400)
}

/// Remove the 360° jumps of a phase sampled along frequency (degrees).
fn unwrap_degrees(phase: &mut [f64]) {
    let mut offset = 0.0;
    for k in 1..phase.len() {
        let step = phase[k] + offset - phase[k - 1];
        if step > 180.0 {
            offset -= 360.0;
        } else if step < -180.0 {
            offset += 360.0;
        }
        phase[k] += offset;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_phase_is_unwrapped_across_the_cut() {
        let mut p = vec![-170.0, -179.0, 175.0, 160.0, -10.0 - 360.0 + 360.0];
        unwrap_degrees(&mut p);
        assert_eq!(p[..4], [-170.0, -179.0, -185.0, -200.0]);
        // −10° after −200°: a jump of +190° is read as −170° more lag.
        assert_eq!(p[4], -370.0);
    }

    #[test]
    fn a_loop_plot_is_drawn_and_refuses_missing_loops() {
        let f = loop_plot_frequencies(5000.0);
        let z = |k: f64| Complex::new(k, -k);
        let responses: Vec<Vec<Vec<Complex<f64>>>> = (0..3)
            .map(|w| {
                f.iter()
                    .map(|fr| vec![z(100.0 / (1.0 + fr) + w as f64); 6])
                    .collect()
            })
            .collect();
        let m = LoopMargins {
            gain_margin_up_db: Some(12.0),
            gain_margin_down_db: None,
            gain_margin_up_hz: Some(250.0),
            gain_margin_down_hz: None,
            gain_margin_db: Some(12.0),
            phase_margin_deg: Some(45.0),
            gain_crossover_hz: Some(80.0),
            delay_margin_s: Some(1.5e-3),
            modulus_margin: 0.6,
        };
        let path = std::env::temp_dir().join(format!("maglev-loops-{}.png", std::process::id()));
        write_loop_plot(&path, "test", &f, &responses, &[m; 6]).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 10_000);
        let _ = std::fs::remove_file(&path);
        assert!(write_loop_plot(&path, "test", &f, &responses[..2], &[m; 6]).is_err());
        assert!(!path.exists());
    }
}
