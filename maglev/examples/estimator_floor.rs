//! Noise floor of the platform acceleration the absolute loop integrates,
//! estimator v1 against v2, on the closed loop (`docs/estimator.md`).
//!
//! ```text
//! cargo run --release -p maglev --example estimator_floor -- \
//!     [--duration 600] [--seed 1] [--scenario NAME|FILE] [--set KEY=VALUE]… \
//!     [--png docs/estimator-floor.png]
//! ```
//!
//! Runs `sim::ClosedLoop` twice with the same seed, once with
//! `estimator.kind = "v1"` and once with `"v2"`, by default on a quiet base
//! (no base motion, sensor noise on) for `--duration` seconds. From the tick
//! records it takes the error of the estimated absolute platform acceleration,
//! `estimate.platform_acc − truth` (truth turned into the platform frame, in
//! which the accelerometers measure), for x, y, z, and
//!
//! * its power spectral density (one Hann-windowed FFT of the whole record,
//!   averaged in bands of 1/10 decade);
//! * the position error it makes through the absolute loop's band-limited
//!   double integrator H(s)/s² (`smc::CrossoverFilter`) at crossovers 0.01,
//!   0.02 and 0.05 Hz: its spectrum (0.01 Hz) and its rms, after `--skip`
//!   seconds (default 50 s);
//! * the same rms predicted from the noise model alone,
//!   σ² = ∫ ρ_i² |H(j2πf)|² / (2πf)⁴ df (v2: half the power);
//! * the closed loop's own walk: the rms of the platform's true position.
//!
//! It prints a table and draws the spectra to `--png`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use glam::DVec3;
use maglev_launch::config::{Loaded, Source};
use maglev_launch::sim::{ClosedLoop, RunOptions};
use maglev_plots::{grid_png_loglog, Line, Panel};
use model::kinematics::attitude_matrix;
use rustfft::{num_complex::Complex, FftPlanner};
use smc::CrossoverFilter;

const CROSSOVERS_HZ: [f64; 3] = [0.01, 0.02, 0.05];
/// The records are block-averaged by this factor before the spectra (5 kHz → 500 Hz).
const DECIMATE: usize = 10;
const AXES: [&str; 3] = ["x", "y", "z"];

struct Args {
    duration_s: f64,
    skip_s: f64,
    seed: u64,
    scenario: Option<String>,
    sets: Vec<String>,
    png: Option<PathBuf>,
}

fn parse_args() -> Result<Args> {
    let mut a = Args {
        duration_s: 600.0,
        skip_s: 50.0,
        seed: 1,
        scenario: None,
        sets: Vec::new(),
        png: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--duration" => a.duration_s = value()?.parse()?,
            "--skip" => a.skip_s = value()?.parse()?,
            "--seed" => a.seed = value()?.parse()?,
            "--scenario" => a.scenario = Some(value()?),
            "--set" => a.sets.push(value()?),
            "--png" => a.png = Some(PathBuf::from(value()?)),
            other => bail!("unknown argument {other}"),
        }
    }
    Ok(a)
}

/// What one run leaves for the analysis.
struct Run {
    kind: &'static str,
    /// Acceleration error per axis, block-averaged (m/s²).
    acc_err: [Vec<f64>; 3],
    /// Mean error per DOF over the analysis window (m/s², rad/s²).
    mean_err: [f64; 6],
    /// rms of the acceleration error per axis at full rate (m/s²).
    rms_err: [f64; 3],
    /// Position error through H(s)/s² per crossover and axis, block-averaged (m).
    pos_err: [[Vec<f64>; 3]; 3],
    /// rms of the platform's true position per axis after the skip (m).
    walk: [f64; 3],
    max_gap: f64,
    centring_ticks: u64,
    capture_ticks: u64,
    rate_hz: f64,
    wall_s: f64,
}

fn run(args: &Args, kind: &'static str) -> Result<Run> {
    let scenario = match &args.scenario {
        Some(s) => Source::scenario(s)?,
        None => Source {
            name: "quiet".into(),
            text: format!(
                "description = \"quiet base, sensor noise on\"\n\
                 duration_s = {d:?}\nanalysis_window_s = [0.0, {d:?}]\n",
                d = args.duration_s
            ),
        },
    };
    let mut sets = vec![format!("estimator.kind={kind}")];
    sets.extend(args.sets.iter().cloned());
    let cfg = Loaded::load(&Source::paper(), &scenario, &sets)?;
    let rate_hz = cfg.config.control.rate_hz;
    let dt = 1.0 / rate_hz;
    let [w0, w1] = cfg.scenario.analysis_window_s;
    let skip = args.skip_s.max(w0);
    let mut sim = ClosedLoop::new(
        &cfg,
        RunOptions {
            control_on: true,
            seed: args.seed,
        },
    )?;
    let mut filters: [[CrossoverFilter; 3]; 3] =
        CROSSOVERS_HZ.map(|f| [CrossoverFilter::new(f, dt); 3]);
    let mut out = Run {
        kind,
        acc_err: Default::default(),
        mean_err: [0.0; 6],
        rms_err: [0.0; 3],
        pos_err: Default::default(),
        walk: [0.0; 3],
        max_gap: 0.0,
        centring_ticks: 0,
        capture_ticks: 0,
        rate_hz,
        wall_s: 0.0,
    };
    let (mut block_acc, mut block_pos) = ([0.0; 3], [[0.0; 3]; 3]);
    let (mut in_block, mut n_window, mut n_skip) = (0usize, 0u64, 0u64);
    let start = std::time::Instant::now();
    sim.run(|rec| {
        let t = rec.truth.tick as f64 * dt;
        let tr = &rec.truth;
        let c = attitude_matrix(DVec3::new(
            tr.platform_pose[3],
            tr.platform_pose[4],
            tr.platform_pose[5],
        ));
        let lin = c.transpose() * DVec3::from_slice(&tr.platform_acc[0..3]);
        let ang = c.transpose() * DVec3::from_slice(&tr.platform_acc[3..6]);
        let truth = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
        let err: [f64; 6] = std::array::from_fn(|i| rec.estimate.platform_acc[i] - truth[i]);
        for ax in 0..3 {
            block_acc[ax] += err[ax];
            for (ci, f) in filters.iter_mut().enumerate() {
                block_pos[ci][ax] += f[ax].update(err[ax]).high_over_s2;
            }
        }
        in_block += 1;
        if in_block == DECIMATE {
            for ax in 0..3 {
                out.acc_err[ax].push(block_acc[ax] / DECIMATE as f64);
                for ci in 0..3 {
                    out.pos_err[ci][ax].push(block_pos[ci][ax] / DECIMATE as f64);
                }
            }
            (block_acc, block_pos, in_block) = ([0.0; 3], [[0.0; 3]; 3], 0);
        }
        if t >= w0 && t <= w1 {
            n_window += 1;
            for i in 0..6 {
                out.mean_err[i] += err[i];
            }
            for ax in 0..3 {
                out.rms_err[ax] += err[ax] * err[ax];
            }
        }
        if t >= skip {
            n_skip += 1;
            for ax in 0..3 {
                out.walk[ax] += tr.platform_pose[ax] * tr.platform_pose[ax];
            }
        }
        out.max_gap = out.max_gap.max(tr.max_gap_fraction);
        out.centring_ticks += u64::from(rec.supervision.centring_weight > 0.0);
        out.capture_ticks += u64::from(rec.supervision.capture_weight > 0.0);
    })?;
    out.wall_s = start.elapsed().as_secs_f64();
    let nw = n_window.max(1) as f64;
    out.mean_err.iter_mut().for_each(|v| *v /= nw);
    out.rms_err.iter_mut().for_each(|v| *v = (*v / nw).sqrt());
    let ns = n_skip.max(1) as f64;
    out.walk.iter_mut().for_each(|v| *v = (*v / ns).sqrt());
    Ok(out)
}

/// rms of a block-averaged series from `skip_s` on.
fn rms_from(v: &[f64], fs: f64, skip_s: f64) -> f64 {
    let from = ((skip_s * fs) as usize).min(v.len());
    let tail = &v[from..];
    (tail.iter().map(|x| x * x).sum::<f64>() / tail.len().max(1) as f64).sqrt()
}

/// One-sided PSD (unit²/Hz) of the whole record, Hann window, averaged in
/// bands of 1/10 decade from `f_lo` up; returns (band centre, PSD).
fn banded_psd(x: &[f64], fs: f64, f_lo: f64) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    if n < 16 {
        return (Vec::new(), Vec::new());
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let w: Vec<f64> = (0..n)
        .map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / n as f64).cos())
        .collect();
    let s2: f64 = w.iter().map(|v| v * v).sum();
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .zip(&w)
        .map(|(v, wk)| Complex::new((v - mean) * wk, 0.0))
        .collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let df = fs / n as f64;
    let (mut f_out, mut p_out) = (Vec::new(), Vec::new());
    let per_decade = 10.0;
    let mut lo = f_lo;
    while lo < 0.5 * fs {
        let hi = lo * 10f64.powf(1.0 / per_decade);
        let (k0, k1) = (
            (lo / df).ceil() as usize,
            ((hi / df).ceil() as usize).min(n / 2),
        );
        // Skip the bins the window's leakage from DC dominates.
        let k0 = k0.max(3);
        if k1 > k0 {
            let p: f64 = buf[k0..k1].iter().map(|c| c.norm_sqr()).sum::<f64>() * 2.0
                / (fs * s2)
                / (k1 - k0) as f64;
            f_out.push((lo * hi).sqrt());
            p_out.push(p);
        }
        lo = hi;
    }
    (f_out, p_out)
}

/// The bands up to `f_max` of a PSD, as a density (√PSD) times `scale`.
fn below(f: Vec<f64>, p: Vec<f64>, f_max: f64, scale: f64) -> (Vec<f64>, Vec<f64>) {
    f.into_iter()
        .zip(p)
        .filter(|(f, _)| *f <= f_max)
        .map(|(f, p)| (f, p.sqrt() * scale))
        .unzip()
}

/// σ of the position error from white acceleration noise of one-sided density
/// `rho` (unit/√Hz) through H(s)/s² at `fc_hz`: ∫ ρ² |H|² / ω⁴ df.
fn predicted_walk(rho: f64, fc_hz: f64) -> f64 {
    let wc = 2.0 * std::f64::consts::PI * fc_hz;
    let (mut sum, n) = (0.0, 20_000);
    let (l0, l1) = ((1e-5 * fc_hz).ln(), (1e4 * fc_hz).ln());
    for k in 0..n {
        let f = (l0 + (l1 - l0) * (k as f64 + 0.5) / n as f64).exp();
        let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
        let h = s.powi(3) * (s + 4.0 * wc) / (s + wc).powi(4);
        sum += rho * rho * h.norm_sqr() / s.norm_sqr().powi(2) * f * (l1 - l0) / n as f64;
    }
    sum.sqrt()
}

fn main() -> Result<()> {
    let args = parse_args()?;
    let runs = [run(&args, "v1")?, run(&args, "v2")?];
    let fs = runs[0].rate_hz / DECIMATE as f64;

    // The noise model's prediction of v1: ρ per DOF through G⁻¹.
    let cfg = Loaded::load(&Source::paper(), &Source::scenario("table2")?, &args.sets)?;
    let ginv = cfg.geometry.accel_matrix_inv;
    let gg = ginv * ginv.transpose();
    let rho_ch = cfg.config.sensor_noise.accel_noise_density_ug_per_rthz * estimator::G0 * 1e-6;
    let rho: [f64; 3] = std::array::from_fn(|ax| rho_ch * gg[(ax, ax)].sqrt());

    print_header(&args, &runs);
    print_acc_error(&runs);
    print_low_band(&args, &runs, fs, &rho);
    print_position_error(&args, &runs, fs, &rho);
    print_walk(&runs);
    print_steady_state(&cfg, &args)?;
    if let Some(png) = &args.png {
        write_png(png, &args, &runs, fs)?;
        println!("wrote {}", png.display());
    }
    Ok(())
}

/// The scenario, seed, skip and wall time of the two runs.
fn print_header(args: &Args, runs: &[Run; 2]) {
    println!(
        "{}, seed {}, skip {} s (wall: v1 {:.1} s, v2 {:.1} s)",
        args.scenario
            .clone()
            .unwrap_or_else(|| format!("quiet base, {} s", args.duration_s)),
        args.seed,
        args.skip_s,
        runs[0].wall_s,
        runs[1].wall_s
    );
}

/// rms and mean of the acceleration error of each run.
fn print_acc_error(runs: &[Run; 2]) {
    println!("acceleration error: rms over the window (µg) and mean per DOF (µg, µrad/s²)");
    for r in runs {
        println!(
            "  {}: rms x {:.1} y {:.1} z {:.1}   mean {}",
            r.kind,
            r.rms_err[0] / (estimator::G0 * 1e-6),
            r.rms_err[1] / (estimator::G0 * 1e-6),
            r.rms_err[2] / (estimator::G0 * 1e-6),
            r.mean_err
                .iter()
                .enumerate()
                .map(|(i, v)| if i < 3 {
                    format!("{:+.3}", v / (estimator::G0 * 1e-6))
                } else {
                    format!("{:+.3}", v * 1e6)
                })
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
}

/// The low band, where the walk is made: the mean density 0.005–0.2 Hz,
/// against the noise model's `rho` (ρ per axis through G⁻¹).
fn print_low_band(args: &Args, runs: &[Run; 2], fs: f64, rho: &[f64; 3]) {
    println!("acceleration error density, 0.005–0.2 Hz (µg/√Hz); predicted v1 ρ·√(G⁻¹G⁻ᵀ)_ii");
    for ax in 0..3 {
        let band = |r: &Run| {
            let (f, p) = banded_psd(&r.acc_err[ax], fs, 1.0 / args.duration_s);
            let sel: Vec<f64> = f
                .iter()
                .zip(&p)
                .filter(|(f, _)| (0.005..0.2).contains(*f))
                .map(|(_, p)| *p)
                .collect();
            (sel.iter().sum::<f64>() / sel.len().max(1) as f64).sqrt() / (estimator::G0 * 1e-6)
        };
        let (a, b) = (band(&runs[0]), band(&runs[1]));
        println!(
            "  {}: v1 {a:.2}, v2 {b:.2}, v2/v1 {:.3}; predicted v1 {:.2}",
            AXES[ax],
            b / a,
            rho[ax] / (estimator::G0 * 1e-6)
        );
    }
}

/// The table of position errors through H(s)/s² per crossover and axis,
/// measured and predicted.
fn print_position_error(args: &Args, runs: &[Run; 2], fs: f64, rho: &[f64; 3]) {
    println!(
        "position error through H(s)/s², rms after {} s (mm); predicted from the noise model",
        args.skip_s
    );
    println!("| f_c (Hz) | axis | v1 | v2 | v2/v1 | predicted v1 | predicted v2 |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (ci, fc) in CROSSOVERS_HZ.iter().enumerate() {
        for ax in 0..3 {
            let a = rms_from(&runs[0].pos_err[ci][ax], fs, args.skip_s);
            let b = rms_from(&runs[1].pos_err[ci][ax], fs, args.skip_s);
            let p1 = predicted_walk(rho[ax], *fc);
            println!(
                "| {fc} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                AXES[ax],
                a * 1e3,
                b * 1e3,
                b / a,
                p1 * 1e3,
                p1 / std::f64::consts::SQRT_2 * 1e3
            );
        }
    }
}

/// The closed loop's own walk and supervision counts per run.
fn print_walk(runs: &[Run; 2]) {
    println!("closed loop: rms of the platform's true position after the skip (mm)");
    for r in runs {
        println!(
            "  {}: x {:.3} y {:.3} z {:.3}   max gap {:.3}, centring ticks {}, capture ticks {}",
            r.kind,
            r.walk[0] * 1e3,
            r.walk[1] * 1e3,
            r.walk[2] * 1e3,
            r.max_gap,
            r.centring_ticks,
            r.capture_ticks
        );
    }
}

/// v2's steady state, from the configuration's noise model.
fn print_steady_state(cfg: &Loaded, args: &Args) -> Result<()> {
    let spec = maglev_launch::sim::NodeSpecs::new(
        cfg,
        RunOptions {
            control_on: true,
            seed: args.seed,
        },
    )?;
    let est = spec.estimator.build().map_err(anyhow::Error::msg)?;
    println!(
        "v2 steady state per DOF (SI): gains K_r K_v K_δ, 1σ of r v δ after the update, \
         slowest time constant"
    );
    for (i, st) in est.steady_state().iter().enumerate() {
        let f = nalgebra::Matrix3::from_fn(|r, c| st.f[r][c]);
        let k = nalgebra::Vector3::from_column_slice(&st.gain);
        let h = nalgebra::RowVector3::new(1.0, 0.0, 0.0);
        let closed = (nalgebra::Matrix3::identity() - k * h) * f;
        let slowest = closed
            .complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max);
        println!(
            "  {}: K {:.4e} {:.4e} {:.4e}; σ {:.3e} {:.3e} {:.3e}; τ {:.0} s; R {:.3e}, σ_u/sample {:.3e}",
            ["x", "y", "z", "rx", "ry", "rz"][i],
            st.gain[0],
            st.gain[1],
            st.gain[2],
            st.p_post[0][0].sqrt(),
            st.p_post[1][1].sqrt(),
            st.p_post[2][2].sqrt(),
            -st.dt_s / slowest.ln(),
            st.r,
            st.q_accel.sqrt()
        );
    }
    Ok(())
}

/// Per axis, the banded densities of the acceleration error (up to 100 Hz)
/// and of the position error at the lowest crossover (up to 1 Hz), v1 and v2.
fn spectra(args: &Args, runs: &[Run; 2], fs: f64) -> Vec<[(Vec<f64>, Vec<f64>); 2]> {
    let f_lo = 1.0 / args.duration_s;
    (0..3)
        .flat_map(|ax| {
            // Up to 100 Hz (the block average rolls off towards 250 Hz).
            let acc = |r: &Run| {
                let (f, p) = banded_psd(&r.acc_err[ax], fs, f_lo);
                below(f, p, 100.0, 1.0 / (estimator::G0 * 1e-6))
            };
            let pos = |r: &Run| {
                let from = ((args.skip_s * fs) as usize).min(r.pos_err[0][ax].len());
                // Up to 1 Hz: above, it falls as f⁻² and both kinds agree.
                let (f, p) = banded_psd(&r.pos_err[0][ax][from..], fs, f_lo);
                below(f, p, 1.0, 1e6)
            };
            [
                [acc(&runs[0]), acc(&runs[1])],
                [pos(&runs[0]), pos(&runs[1])],
            ]
        })
        .collect()
}

/// The spectra as a 3 × 2 grid of log-log panels.
fn write_png(png: &Path, args: &Args, runs: &[Run; 2], fs: f64) -> Result<()> {
    let spectra = spectra(args, runs, fs);
    let titles: Vec<String> = (0..3)
        .flat_map(|ax| {
            [
                format!("{}: platform acceleration error", AXES[ax]),
                format!(
                    "{}: position error through H(s)/s², f_c = 0.01 Hz",
                    AXES[ax]
                ),
            ]
        })
        .collect();
    let panels: Vec<Panel> = spectra
        .iter()
        .zip(&titles)
        .enumerate()
        .map(|(k, (s, title))| Panel {
            title,
            y_label: if k % 2 == 0 { "µg/√Hz" } else { "µm/√Hz" },
            lines: vec![
                Line {
                    label: "v1",
                    x: &s[0].0,
                    y: &s[0].1,
                },
                Line {
                    label: "v2",
                    x: &s[1].0,
                    y: &s[1].1,
                },
            ],
        })
        .collect();
    grid_png_loglog(
        png,
        &format!(
            "estimated − true platform acceleration, quiet base, {} s, seed {}",
            args.duration_s, args.seed
        ),
        "frequency (Hz)",
        &panels,
        1400,
        1200,
    )?;
    Ok(())
}
