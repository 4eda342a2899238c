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

/// Ticks from which a run whose standard error is not a terminal (a log, CI)
/// reports its progress as plain lines, every 10 %: 200 s at 5 kHz, about 4 s
/// of wall time in one thread; shorter runs stay silent.
const PLAIN_PROGRESS_TICKS: u64 = 1_000_000;

/// A run's progress: the indicatif bar on a terminal; on anything else, for
/// long runs, a plain line on standard error every 10 %.
struct RunProgress {
    bar: ProgressBar,
    ticks: u64,
    every: u64,
    plain: bool,
    next_tenth: u64,
    label: String,
    start: Instant,
}

impl RunProgress {
    fn new(ticks: u64, label: &str, show: bool) -> Self {
        let bar = progress_bar(ticks, label, show);
        let plain = show && bar.is_hidden() && ticks >= PLAIN_PROGRESS_TICKS;
        RunProgress {
            bar,
            ticks,
            every: (ticks / 200).max(1),
            plain,
            next_tenth: 1,
            label: label.to_string(),
            start: Instant::now(),
        }
    }

    #[inline]
    fn tick(&mut self, k: u64) {
        if !k.is_multiple_of(self.every) {
            return;
        }
        self.bar.set_position(k);
        if self.plain && self.next_tenth < 10 && k * 10 >= self.next_tenth * self.ticks {
            eprintln!(
                "{}: {}0 % ({k} of {} ticks, {:.0} s of wall time)",
                self.label,
                self.next_tenth,
                self.ticks,
                self.start.elapsed().as_secs_f64()
            );
            self.next_tenth += 1;
        }
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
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
        .filter(|(t, _)| msgs::Topic::from_channel(t).is_some_and(|t| t.is_per_tick()))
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
    let mut progress = RunProgress::new(ticks, &label, show_progress);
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
            progress.tick(r.truth.tick);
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
    progress.finish();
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

    let path = dir.join(format!("{name}-third_octave.png"));
    write_third_octave_plot(&path, name, &on.summary.metrics.third_octave)?;
    written.push(path.display().to_string());
    Ok(written)
}

/// ⅓-octave band rms of x, y, z (µg) against the ISS limit, log-log; the
/// unresolved bands are left out.
pub fn write_third_octave_plot(
    path: &Path,
    name: &str,
    t: &crate::report::ThirdOctave,
) -> anyhow::Result<()> {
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
    plots::grid_png_loglog(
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

/// One point of a transmissibility curve, measured on one or more noise seeds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TransPoint {
    pub freq_hz: f64,
    /// |platform acceleration| / |base acceleration| on the axis, at freq_hz:
    /// the median over the seeds (for an even count, the geometric mean of
    /// the middle two).
    pub ratio: f64,
    /// 20·log10(ratio) (dB): the median over the seeds.
    pub db: f64,
    /// The worst (highest) dB of any seed, and that seed.
    pub db_worst: f64,
    pub worst_seed: u64,
    /// dB per seed, in the order of `TransJson::seeds`.
    pub db_by_seed: Vec<f64>,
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
    /// The noise seeds every point was measured on.
    pub seeds: Vec<u64>,
    pub points: Vec<TransPoint>,
}

/// Cycles measured per point below 1 Hz when sensor noise is on.
///
/// The noise-bin arithmetic, at 0.1 Hz where the isolation band's −20 dB must
/// be resolved: the base moves 1 mm, so its acceleration amplitude is
/// (2π·0.1)²·1 mm = 3.95e-4 m/s² and −20 dB is 3.95e-5 m/s². In the isolation
/// band the loop drives the measured acceleration to zero, so the platform's
/// true acceleration carries the accelerometer noise, ≈ 5.6e-5 m/s²/√Hz per
/// translation DOF (white). A Hann-windowed single bin over T seconds has a
/// noise bandwidth ENBW = 1.5/T, and its amplitude estimate carries noise of
/// rms density·√(2·ENBW) = 5.6e-5·√(3/T). For that to sit 20 dB under the
/// −20 dB line (3.95e-6 m/s²: a worst-case error of 20·log10(1.1) = 0.8 dB
/// on a −20 dB reading) T must be ≥ 3·(5.6e-5/3.95e-6)² = 603 s: 60 cycles
/// at 0.1 Hz. Above 0.1 Hz the same 60 cycles do better (the base
/// acceleration grows as f² while T shrinks as 1/f); below it the loop
/// tracks the base (≈ 0 dB) and the relative loop, not the accelerometers,
/// holds the platform, so no −20 dB needs resolving there.
const NOISY_MEASURE_CYCLES: f64 = 60.0;

/// Settling and measuring time of a stepped-sine point (s). With control on
/// the blend's slow poles sit at the crossover: settle 10/ω_c first. Below 1 Hz
/// the platform's own low-frequency walk (accelerometer noise, docs/control.md)
/// is in the same band as the excitation, so measure over ten cycles: the Hann
/// window's leakage then keeps the walk out of the excitation's bin; with
/// sensor noise on, [`NOISY_MEASURE_CYCLES`].
fn point_durations(freq_hz: f64, control_on: bool, crossover_hz: f64, noise: bool) -> (f64, f64) {
    let period = 1.0 / freq_hz;
    let min_settle = if control_on {
        10.0 / (2.0 * std::f64::consts::PI * crossover_hz)
    } else {
        8.0
    };
    let (settle_cycles, mut measure_cycles) = if freq_hz < 0.05 {
        (2.0, 2.0)
    } else if freq_hz < 1.0 {
        (3.0, 10.0)
    } else {
        (3.0, 4.0)
    };
    if noise && freq_hz < 1.0 {
        measure_cycles = NOISY_MEASURE_CYCLES;
    }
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
    let (settle, measure) = point_durations(
        freq_hz,
        opts.control_on,
        base.config.control.crossover_hz,
        noise,
    );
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

/// A stepped-sine transmissibility curve on the seed of `opts`, points
/// measured in parallel on all cores.
pub fn transmissibility(
    base: &Loaded,
    axis: usize,
    freqs: &[f64],
    opts: RunOptions,
    noise: bool,
    show_progress: bool,
) -> anyhow::Result<TransJson> {
    transmissibility_seeds(base, axis, freqs, opts, &[opts.seed], noise, show_progress)
}

/// The median of ratios (geometric mean of the middle two for an even count).
fn median_ratio(ratios: &[f64]) -> f64 {
    let mut v = ratios.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] * v[n / 2]).sqrt(),
    }
}

fn to_db(ratio: f64) -> f64 {
    20.0 * ratio.max(1e-300).log10()
}

/// A stepped-sine transmissibility curve, every point measured on every seed
/// of `seeds` (the seed of `opts` is ignored); the points × seeds are spread
/// over all cores, longest first.
pub fn transmissibility_seeds(
    base: &Loaded,
    axis: usize,
    freqs: &[f64],
    opts: RunOptions,
    seeds: &[u64],
    noise: bool,
    show_progress: bool,
) -> anyhow::Result<TransJson> {
    anyhow::ensure!(!seeds.is_empty(), "no seed to measure on");
    let lin = linearize(&base.params);
    let mut jobs: Vec<(usize, usize)> = (0..freqs.len())
        .flat_map(|i| (0..seeds.len()).map(move |j| (i, j)))
        .collect();
    let length = |i: usize| {
        let (a, b) = point_durations(
            freqs[i],
            opts.control_on,
            base.config.control.crossover_hz,
            noise,
        );
        a + b
    };
    jobs.sort_by(|x, y| length(y.0).total_cmp(&length(x.0)));
    let bar = progress_bar(
        jobs.len() as u64,
        &format!(
            "transmissibility {} ({} points × {} seeds)",
            DOF_NAMES[axis],
            freqs.len(),
            seeds.len()
        ),
        show_progress,
    );
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(jobs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<anyhow::Result<f64>>>> =
        jobs.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let n = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&(i, j)) = jobs.get(n) else {
                    break;
                };
                let o = RunOptions {
                    seed: seeds[j],
                    ..opts
                };
                let r = transmissibility_point(base, axis, freqs[i], o, noise);
                if let Ok(mut slot) = results[n].lock() {
                    *slot = Some(r);
                }
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    let mut by_point = vec![vec![0.0; seeds.len()]; freqs.len()];
    for (n, &(i, j)) in jobs.iter().enumerate() {
        by_point[i][j] = results[n]
            .lock()
            .map_err(|_| anyhow::anyhow!("a transmissibility worker panicked"))?
            .take()
            .ok_or_else(|| {
                anyhow::anyhow!("point {} Hz, seed {} was not measured", freqs[i], seeds[j])
            })??;
    }
    let mut points = Vec::with_capacity(freqs.len());
    for (f, ratios) in freqs.iter().zip(&by_point) {
        let ratio = median_ratio(ratios);
        let db_by_seed: Vec<f64> = ratios.iter().map(|r| to_db(*r)).collect();
        let (worst, db_worst) =
            db_by_seed
                .iter()
                .enumerate()
                .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, v)| {
                    if *v > bv {
                        (i, *v)
                    } else {
                        (bi, bv)
                    }
                });
        let passive = lin.base_transmissibility(axis, *f)[axis].norm();
        points.push(TransPoint {
            freq_hz: *f,
            ratio,
            db: to_db(ratio),
            db_worst,
            worst_seed: seeds[worst],
            db_by_seed,
            passive_linear_ratio: passive,
            passive_linear_db: to_db(passive),
        });
    }
    Ok(TransJson {
        axis: DOF_NAMES[axis].to_string(),
        control: if opts.control_on { "on" } else { "off" }.into(),
        noise,
        seeds: seeds.to_vec(),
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
    plots::bode_png(
        path,
        &format!("transmissibility {} (platform / base acceleration)", t.axis),
        &lines,
        1200,
        800,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_seeds() {
        assert_eq!(median_ratio(&[0.3]), 0.3);
        assert_eq!(median_ratio(&[0.5, 0.1, 0.2]), 0.2);
        // Even count: the geometric mean of the middle two (their mean in dB).
        let m = median_ratio(&[0.1, 0.4, 1.0, 0.01]);
        assert!((m - 0.2).abs() < 1e-12, "{m}");
    }

    /// With noise on, every point below 1 Hz is measured over 60 cycles;
    /// without it, as before.
    #[test]
    fn noisy_points_below_1_hz_measure_60_cycles() {
        let (_, m) = point_durations(0.1, true, 0.01, true);
        assert!((m - 600.0).abs() < 1e-9, "{m}");
        let (_, m) = point_durations(0.1, true, 0.01, false);
        assert!((m - 100.0).abs() < 1e-9, "{m}");
        let (s, m) = point_durations(10.0, true, 0.01, true);
        assert!((m - 4.0).abs() < 1e-9 && s > 150.0, "{s} {m}");
    }
}
