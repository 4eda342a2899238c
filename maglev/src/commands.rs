//! The work behind each subcommand: run a scenario, linearise, measure
//! transmissibility. `main.rs` only parses arguments and maps errors to exit codes.

use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use model::linear::{linearize, ModeKind};
use model::DOF_NAMES;
use plant::Component;
use serde::Serialize;

use crate::analysis::{Analysis, ACC_UNITS};
use crate::config::{DofSignals, Loaded};
use crate::plots::{self, Line, Panel};
use crate::record::RunRecorder;
use crate::report::Summary;
use crate::sim::{ClosedLoop, RunOptions, TickRecord, Transport};

/// A finished run.
pub struct RunResult {
    pub summary: Summary,
    pub analysis: Analysis,
}

fn progress_bar(ticks: u64, label: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(ticks);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(label.to_string());
    bar
}

/// Run a loaded scenario on the in-process closed loop.
pub fn run_loaded(
    cfg: &Loaded,
    opts: RunOptions,
    show_progress: bool,
) -> anyhow::Result<RunResult> {
    run_loaded_on(cfg, opts, Transport::InProcess, show_progress)
}

/// Run a loaded scenario on the chosen transport.
pub fn run_loaded_on(
    cfg: &Loaded,
    opts: RunOptions,
    transport: Transport,
    show_progress: bool,
) -> anyhow::Result<RunResult> {
    run_loaded_with(cfg, opts, transport, show_progress, |_| {})
}

/// Run a loaded scenario on the chosen transport, also handing every tick's
/// record to `extra` (digests, recorders).
pub fn run_loaded_with(
    cfg: &Loaded,
    opts: RunOptions,
    transport: Transport,
    show_progress: bool,
    extra: impl FnMut(&TickRecord),
) -> anyhow::Result<RunResult> {
    run_loaded_recorded(cfg, opts, transport, show_progress, None, extra).map(|(r, _)| r)
}

/// The summary of a run from its analysis and how it went; the live run and
/// `maglev report` on its recording both make it here.
pub fn summary_of(
    run: &replay::info::RunInfo,
    analysis: &Analysis,
    end: &replay::info::RunEnd,
) -> Summary {
    let mut summary = Summary::new(
        &run.scenario,
        &run.scenario_description,
        run.rate_hz,
        run.duration_s,
        run.control == "on",
        run.seed,
        run.noise,
        analysis,
        run.analysis_window_s,
        end.wall_s,
    );
    summary.transport = run.transport.clone();
    summary.clock = run.clock.clone();
    summary.deadline_misses = end.deadline_misses;
    summary.deadline_misses_by_process = end.deadline_misses_by_process.clone();
    summary.overflows = end.overflows;
    summary.incomplete_ticks = end.incomplete_ticks;
    summary.dropped_messages_by_topic = end.dropped.clone();
    summary.dropped_messages = end
        .dropped
        .iter()
        .filter(|(t, _)| replay::Topic::from_channel(t).is_some_and(|t| t.is_per_tick()))
        .map(|(_, n)| n)
        .sum();
    summary
}

/// Run a loaded scenario on the chosen transport, recording every message
/// into `recorder` if given (finished here, also when the run fails: the
/// file then says why in its end record).
pub fn run_loaded_recorded(
    cfg: &Loaded,
    opts: RunOptions,
    transport: Transport,
    show_progress: bool,
    mut recorder: Option<RunRecorder>,
    mut extra: impl FnMut(&TickRecord),
) -> anyhow::Result<(RunResult, Option<replay::RecordingStats>)> {
    let ticks =
        runtime::LockstepClock::new(cfg.config.control.rate_hz, cfg.scenario.duration_s).ticks;
    let window = cfg.scenario.analysis_window_s;
    let mut analysis = Analysis::new(cfg.config.control.rate_hz, ticks, window);
    let label = format!(
        "{} (control {})",
        cfg.name,
        if opts.control_on { "on" } else { "off" }
    );
    let bar = progress_bar(ticks, &label, show_progress);
    let every = (ticks / 200).max(1);
    let start = Instant::now();
    let mut observed = 0u64;
    let mut process_run = None;
    let outcome = {
        // One thread and threads: the recorder sees what the observer sees.
        let (mut tick_recorder, process_recorder) = match transport {
            Transport::Processes { .. } => (None, recorder.as_mut()),
            _ => (recorder.as_mut(), None),
        };
        let observe = |r: &TickRecord| {
            analysis.observe(r);
            extra(r);
            if let Some(rec) = tick_recorder.as_deref_mut() {
                rec.record_tick(r);
            }
            observed += 1;
            if r.truth.tick.is_multiple_of(every) {
                bar.set_position(r.truth.tick);
            }
        };
        match transport {
            Transport::InProcess => {
                ClosedLoop::new(cfg, opts).and_then(|mut l| Ok(l.run(observe)?))
            }
            Transport::Threads => crate::threads::run_threads(cfg, opts, observe),
            Transport::Processes { wait, clock } => {
                let popts = crate::processes::ProcessOptions {
                    wait,
                    clock,
                    ..Default::default()
                };
                crate::processes::run_processes_recorded(
                    cfg,
                    opts,
                    &popts,
                    process_recorder,
                    observe,
                )
                .map(|run| process_run = Some(run))
            }
        }
    };
    let wall = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let mut end = replay::info::RunEnd {
        wall_s: wall,
        ticks_observed: observed,
        error: outcome
            .as_ref()
            .err()
            .map(|e| format!("{e:#}"))
            .unwrap_or_default(),
        ..Default::default()
    };
    if let Some(run) = &process_run {
        end.deadline_misses = run.deadline_misses.iter().map(|(_, n)| n).sum();
        end.overflows = run.overflows;
        end.incomplete_ticks = run.incomplete_ticks;
        end.deadline_misses_by_process = run
            .deadline_misses
            .iter()
            .map(|(n, m)| (n.to_string(), *m))
            .collect();
    }
    let stats = match recorder {
        Some(r) => {
            let finished = r.finish(end.clone());
            match (&outcome, finished) {
                (Err(_), _) => None,
                (Ok(_), Ok(stats)) => Some(stats),
                (Ok(_), Err(e)) => return Err(e),
            }
        }
        None => None,
    };
    outcome?;
    if let Some(st) = &stats {
        end.dropped = st.dropped.clone();
    }
    let run = crate::record::run_info(cfg, opts, transport);
    let summary = summary_of(&run, &analysis, &end);
    Ok((RunResult { summary, analysis }, stats))
}

/// Picks a series out of a history.
type Pick = fn(&crate::analysis::History) -> &Vec<[f64; 6]>;
/// File stem, quantity, units (translation, rotation), platform series, base series.
type PlotKind = (
    &'static str,
    &'static str,
    [&'static str; 2],
    Pick,
    Option<Pick>,
);

fn dof_column(v: &[[f64; 6]], i: usize) -> Vec<f64> {
    v.iter().map(|x| x[i]).collect()
}

/// Figures 7–9 and 12–13 for a run: time histories of the platform's absolute
/// displacement, velocity and acceleration with and without control, the
/// relative displacement, and amplitude spectra of platform and disturbance.
pub fn write_run_plots(
    dir: &Path,
    on: &RunResult,
    off: Option<&RunResult>,
) -> anyhow::Result<Vec<String>> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create plot directory {}", dir.display()))?;
    let mut written = Vec::new();
    let name = &on.summary.scenario;
    let h_on = &on.analysis.history;
    let control_label = format!("platform, control {}", on.summary.control);
    let kinds: [PlotKind; 3] = [
        (
            "displacement",
            "absolute displacement",
            ["m", "rad"],
            |h| &h.platform_pose,
            Some(|h| &h.base_pose),
        ),
        (
            "velocity",
            "absolute velocity",
            ["m/s", "rad/s"],
            |h| &h.platform_vel,
            None,
        ),
        (
            "acceleration",
            "absolute acceleration",
            ["m/s²", "rad/s²"],
            |h| &h.platform_acc,
            Some(|h| &h.base_acc),
        ),
    ];
    for (file, what, units, platform_of, base_of) in kinds {
        let cols_on: Vec<Vec<f64>> = (0..6).map(|i| dof_column(platform_of(h_on), i)).collect();
        let cols_off: Option<Vec<Vec<f64>>> = off.map(|o| {
            (0..6)
                .map(|i| dof_column(platform_of(&o.analysis.history), i))
                .collect()
        });
        let cols_base: Option<Vec<Vec<f64>>> =
            base_of.map(|b| (0..6).map(|i| dof_column(b(h_on), i)).collect());
        let y_labels: Vec<String> = (0..6)
            .map(|i| format!("{what} ({})", units[usize::from(i >= 3)]))
            .collect();
        let panels: Vec<Panel> = (0..6)
            .map(|i| {
                let mut lines = vec![Line {
                    label: &control_label,
                    x: &h_on.t_s,
                    y: &cols_on[i],
                }];
                if let (Some(o), Some(c)) = (off, &cols_off) {
                    lines.push(Line {
                        label: "platform, control off",
                        x: &o.analysis.history.t_s,
                        y: &c[i],
                    });
                }
                if let Some(b) = &cols_base {
                    lines.push(Line {
                        label: "base",
                        x: &h_on.t_s,
                        y: &b[i],
                    });
                }
                Panel {
                    title: DOF_NAMES[i],
                    y_label: &y_labels[i],
                    lines,
                }
            })
            .collect();
        let path = dir.join(format!("{name}-{file}.png"));
        plots::grid_png(
            &path,
            &format!("{name}: platform {what}"),
            "time (s)",
            &panels,
            1400,
            1200,
        )?;
        written.push(path.display().to_string());
    }
    // Relative displacement and gap use.
    let rel: Vec<Vec<f64>> = (0..6).map(|i| dof_column(&h_on.rel_pose, i)).collect();
    let rel_off: Option<Vec<Vec<f64>>> = off.map(|o| {
        (0..6)
            .map(|i| dof_column(&o.analysis.history.rel_pose, i))
            .collect()
    });
    let y_labels: Vec<String> = (0..6)
        .map(|i| {
            format!(
                "relative displacement ({})",
                if i < 3 { "m" } else { "rad" }
            )
        })
        .collect();
    let mut panels: Vec<Panel> = (0..6)
        .map(|i| {
            let mut lines = vec![Line {
                label: &control_label,
                x: &h_on.t_s,
                y: &rel[i],
            }];
            if let (Some(o), Some(r)) = (off, &rel_off) {
                lines.push(Line {
                    label: "control off",
                    x: &o.analysis.history.t_s,
                    y: &r[i],
                });
            }
            Panel {
                title: DOF_NAMES[i],
                y_label: &y_labels[i],
                lines,
            }
        })
        .collect();
    panels.push(Panel {
        title: "gap use (1 = contact)",
        y_label: "largest gap fraction",
        lines: vec![Line {
            label: &control_label,
            x: &h_on.t_s,
            y: &h_on.max_gap,
        }],
    });
    let path = dir.join(format!("{name}-relative.png"));
    plots::grid_png(
        &path,
        &format!("{name}: relative displacement and gap"),
        "time (s)",
        &panels,
        1400,
        1600,
    )?;
    written.push(path.display().to_string());

    // Figure 13: amplitude spectra over the analysis window.
    let dt = on.analysis.dt_s();
    let spec =
        |v: &[[f64; 6]], i: usize| crate::spectrum::amplitude_spectrum(&dof_column(v, i), dt);
    let sp_plat: Vec<(Vec<f64>, Vec<f64>)> = (0..6)
        .map(|i| spec(&on.analysis.window_platform_acc, i))
        .collect();
    let sp_base: Vec<(Vec<f64>, Vec<f64>)> = (0..6)
        .map(|i| spec(&on.analysis.window_base_acc, i))
        .collect();
    let sp_off: Option<Vec<(Vec<f64>, Vec<f64>)>> = off.map(|o| {
        (0..6)
            .map(|i| spec(&o.analysis.window_platform_acc, i))
            .collect()
    });
    let y_labels: Vec<String> = (0..6)
        .map(|i| format!("amplitude ({})", ACC_UNITS[i]))
        .collect();
    let panels: Vec<Panel> = (0..6)
        .map(|i| {
            let mut lines = vec![
                Line {
                    label: "disturbance (base)",
                    x: &sp_base[i].0,
                    y: &sp_base[i].1,
                },
                Line {
                    label: &control_label,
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
            Panel {
                title: DOF_NAMES[i],
                y_label: &y_labels[i],
                lines,
            }
        })
        .collect();
    let path = dir.join(format!("{name}-spectrum.png"));
    plots::grid_png_loglog(
        &path,
        &format!("{name}: acceleration spectra"),
        "frequency (Hz)",
        &panels,
        1400,
        1200,
    )?;
    written.push(path.display().to_string());
    Ok(written)
}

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

/// One point of a transmissibility curve.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct TransPoint {
    pub freq_hz: f64,
    /// |platform acceleration| / |base acceleration| on the axis, at freq_hz.
    pub ratio: f64,
    pub db: f64,
    /// The passive plant's ratio from `maglev linearize`'s M, C, K.
    pub passive_linear_ratio: f64,
    pub passive_linear_db: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TransJson {
    pub axis: String,
    pub control: String,
    /// Sensor noise and bias were on during the measurement.
    pub noise: bool,
    pub points: Vec<TransPoint>,
}

/// Settling and measuring time of a stepped-sine point (s). With control on
/// the blend's slow poles sit at the crossover: settle 10/ω_c first. Below 1 Hz
/// the platform's own low-frequency walk (accelerometer noise, docs/control.md)
/// is in the same band as the excitation, so measure over ten cycles: the Hann
/// window's leakage then keeps the walk out of the excitation's bin.
fn point_durations(freq_hz: f64, control_on: bool, crossover_hz: f64) -> (f64, f64) {
    let period = 1.0 / freq_hz;
    let min_settle = if control_on {
        10.0 / (2.0 * std::f64::consts::PI * crossover_hz)
    } else {
        8.0
    };
    let (settle_cycles, measure_cycles) = if freq_hz < 0.05 {
        (2.0, 2.0)
    } else if freq_hz < 1.0 {
        (3.0, 10.0)
    } else {
        (3.0, 4.0)
    };
    let settle: f64 = (settle_cycles * period).max(min_settle);
    // Measure over a whole number of cycles, at least 4 s.
    let cycles: f64 = f64::max(measure_cycles, (4.0 / period).ceil());
    (settle, cycles * period)
}

/// Base motion of one stepped-sine point: displacement 1 mm (1 mrad), or less
/// where that would exceed 1 m/s² (1 rad/s²).
fn excitation_amplitude(freq_hz: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * freq_hz;
    (1e-3f64).min(1.0 / (w * w))
}

/// The lock-in measurement of one point: Hann-windowed single-bin DFT of the
/// base and platform acceleration on `axis` over whole cycles.
struct LockIn {
    w: f64,
    t0: f64,
    t1: f64,
    axis: usize,
    base: (f64, f64),
    plat: (f64, f64),
}

impl LockIn {
    fn add(&mut self, t: f64, base: f64, plat: f64) {
        if t < self.t0 || t >= self.t1 {
            return;
        }
        let u = (t - self.t0) / (self.t1 - self.t0);
        let hann = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * u).cos();
        let (s, c) = (self.w * t).sin_cos();
        self.base.0 += hann * base * c;
        self.base.1 += hann * base * s;
        self.plat.0 += hann * plat * c;
        self.plat.1 += hann * plat * s;
    }
    fn ratio(&self) -> f64 {
        let b = self.base.0.hypot(self.base.1);
        let p = self.plat.0.hypot(self.plat.1);
        if b > 0.0 {
            p / b
        } else {
            0.0
        }
    }
}

/// Log-spaced frequencies.
pub fn log_space(from: f64, to: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![from];
    }
    let (a, b) = (from.ln(), to.ln());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
        .collect()
}

/// Measure one point on the nonlinear closed loop. `noise`: sensor noise and
/// bias on. A transfer function is measured without them by default: at the
/// low end the platform's accelerometer-noise walk (≈ 2 mm rms at a 0.01 Hz
/// crossover, docs/control.md) is larger than the transmitted motion and can
/// bring in the supervisor's centring law, so a noisy stepped sine measures
/// the walk, not the transfer.
pub fn transmissibility_point(
    base: &Loaded,
    axis: usize,
    freq_hz: f64,
    opts: RunOptions,
    noise: bool,
) -> anyhow::Result<f64> {
    let (settle, measure) =
        point_durations(freq_hz, opts.control_on, base.config.control.crossover_hz);
    let mut cfg = base.clone();
    let sine = Component::Sine {
        amplitude: Some(excitation_amplitude(freq_hz)),
        accel_pp: None,
        freq_hz,
        phase_deg: 0.0,
    };
    let mut dofs: [Vec<Component>; 6] = Default::default();
    dofs[axis].push(sine);
    let [x, y, z, rx, ry, rz] = dofs;
    cfg.scenario.base = DofSignals {
        x,
        y,
        z,
        rx,
        ry,
        rz,
    };
    cfg.scenario.disturbance = Default::default();
    cfg.scenario.duration_s = settle + measure;
    cfg.scenario.ramp_s = 0.5 * settle;
    cfg.scenario.analysis_window_s = [settle, settle + measure];
    cfg.scenario.initial_rel_pose_mm_mrad = [0.0; 6];
    cfg.scenario.noise = noise;
    let mut sim = ClosedLoop::new(&cfg, opts)?;
    let dt = 1.0 / cfg.config.control.rate_hz;
    let mut lock = LockIn {
        w: 2.0 * std::f64::consts::PI * freq_hz,
        t0: settle,
        t1: settle + measure,
        axis,
        base: (0.0, 0.0),
        plat: (0.0, 0.0),
    };
    sim.run(|r| {
        let t = r.truth.tick as f64 * dt;
        lock.add(
            t,
            r.truth.base_acc[lock.axis],
            r.truth.platform_acc[lock.axis],
        );
    })?;
    Ok(lock.ratio())
}

/// A stepped-sine transmissibility curve, points measured in parallel on all cores.
pub fn transmissibility(
    base: &Loaded,
    axis: usize,
    freqs: &[f64],
    opts: RunOptions,
    noise: bool,
    show_progress: bool,
) -> anyhow::Result<TransJson> {
    let lin = linearize(&base.params);
    let bar = progress_bar(
        freqs.len() as u64,
        &format!("transmissibility {}", DOF_NAMES[axis]),
        show_progress,
    );
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(freqs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<anyhow::Result<f64>>>> =
        freqs.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= freqs.len() {
                    break;
                }
                let r = transmissibility_point(base, axis, freqs[i], opts, noise);
                if let Ok(mut slot) = results[i].lock() {
                    *slot = Some(r);
                }
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    let mut points = Vec::with_capacity(freqs.len());
    for (i, f) in freqs.iter().enumerate() {
        let r = results[i]
            .lock()
            .map_err(|_| anyhow::anyhow!("a transmissibility worker panicked"))?
            .take()
            .ok_or_else(|| anyhow::anyhow!("point {f} Hz was not measured"))??;
        let passive = lin.base_transmissibility(axis, *f)[axis].norm();
        points.push(TransPoint {
            freq_hz: *f,
            ratio: r,
            db: 20.0 * r.max(1e-300).log10(),
            passive_linear_ratio: passive,
            passive_linear_db: 20.0 * passive.max(1e-300).log10(),
        });
    }
    Ok(TransJson {
        axis: DOF_NAMES[axis].to_string(),
        control: if opts.control_on { "on" } else { "off" }.into(),
        noise,
        points,
    })
}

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
    let label = format!("simulated, control {}", t.control);
    plots::bode_png(
        path,
        &format!("transmissibility {} (platform / base acceleration)", t.axis),
        &[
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
        ],
        1200,
        800,
    )
}
