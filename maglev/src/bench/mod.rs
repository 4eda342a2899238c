//! `maglev bench latency`: what the processes transport costs, measured side
//! by side with its baseline in one run.
//!
//! - Lockstep: the table2 scenario as processes with every reader logging
//!   each message's latency (send stamp to receive, CLOCK_MONOTONIC) and the
//!   plant logging sensors-out to coils-back (the loop's end-to-end latency);
//!   the sustained ticks per second.
//! - The baseline: `maglev-pingpong`, bare iceoryx2 between two processes with
//!   the same wait strategy. The loop's critical path is five hops (sensors,
//!   estimate, supervision, wrench, coils), so the end-to-end figure is
//!   compared with five baseline hops.
//! - Throughput of the same scenario on threads and in one thread.

pub mod record;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use runtime::ipc::{LatencyReport, LatencySummary, Wait};
use serde::Serialize;

use maglev_launch::config::{Loaded, Source};
use maglev_launch::processes::{node_exe, run_processes, ProcessOptions};
use maglev_launch::sim::{ClosedLoop, RunOptions};

/// Hops from the plant's sensors back to its coils.
pub const CRITICAL_PATH_HOPS: f64 = 5.0;

/// Percentiles (µs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p99_9: f64,
    pub max: f64,
}

impl From<&LatencySummary> for Percentiles {
    fn from(s: &LatencySummary) -> Self {
        Percentiles {
            p50: s.p50_us,
            p90: s.p90_us,
            p99: s.p99_us,
            p99_9: s.p99_9_us,
            max: s.max_us,
        }
    }
}

/// One hop: a topic as one reader received it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hop {
    pub topic: String,
    pub reader: String,
    pub count: u64,
    pub us: Percentiles,
}

/// The processes in lockstep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LockstepFigures {
    pub ticks: u64,
    pub ticks_per_s: f64,
    pub end_to_end_us: Percentiles,
    pub hops: Vec<Hop>,
}

/// The bare-iceoryx2 baseline.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Baseline {
    pub round_trips: u64,
    pub hop_us: Percentiles,
}

/// The processes in real time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealtimeFigures {
    pub rate_hz: f64,
    pub seconds: f64,
    pub ticks: u64,
    /// Every process's misses added up, and each one's.
    pub deadline_misses: u64,
    pub deadline_misses_by_process: Vec<(String, u64)>,
    pub overflows: u64,
    /// Sensors sent by the plant to coils sent by the allocator (the plant
    /// takes them at the next tick's start).
    pub end_to_end_us: Percentiles,
}

/// The recorder's cost: the same real-time run recorded and not, twice each,
/// alternating (this VM's noise drifts over minutes).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingFigures {
    /// End-to-end p99 (µs) of each run, unrecorded and recorded.
    pub p99_without_us: Vec<f64>,
    pub p99_with_us: Vec<f64>,
    /// (mean recorded − mean unrecorded) / mean unrecorded.
    pub p99_cost: f64,
    /// Of the recorded real-time runs: file size (bytes), wall time, rate.
    pub file_bytes: u64,
    pub wall_s: f64,
    pub mb_per_s: f64,
    pub messages: u64,
    /// Messages of the loop's topics the recorder never received.
    pub dropped: u64,
    /// Deadline misses of the recorded runs, to compare with the unrecorded.
    pub deadline_misses_without: u64,
    pub deadline_misses_with: u64,
    /// Lockstep throughput of processes, recording (ticks/s), beside the
    /// unrecorded figure in `throughput_ticks_per_s.processes`.
    pub lockstep_recorded_ticks_per_s: f64,
    /// One thread, recording: there the recorder is the bottleneck, so this
    /// is about what the recorder can take (ticks/s, and MB/s of file).
    pub in_process_recorded_ticks_per_s: f64,
    pub in_process_recorded_mb_per_s: f64,
}

/// Everything `maglev bench latency` measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LatencyBench {
    pub wait: String,
    pub lockstep: LockstepFigures,
    pub baseline: Baseline,
    /// End-to-end p50 / (5 baseline hops at p50), and the same at p99.
    pub ratio_p50: f64,
    pub ratio_p99: f64,
    /// Lockstep ticks per second on each transport, the same scenario.
    pub throughput_ticks_per_s: Throughput,
    pub realtime: RealtimeFigures,
    pub recording: RecordingFigures,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Throughput {
    pub processes: f64,
    pub threads: f64,
    pub in_process: f64,
}

fn end_to_end(reports: &[LatencyReport]) -> anyhow::Result<Percentiles> {
    reports
        .iter()
        .filter(|r| r.process == "plant")
        .flat_map(|r| &r.logs)
        .find(|l| l.name == "sensors-to-coils")
        .map(Percentiles::from)
        .context("the plant reported no sensors-to-coils latency")
}

fn hops(reports: &[LatencyReport]) -> Vec<Hop> {
    let mut out = Vec::new();
    for r in reports {
        for l in &r.logs {
            if l.name != "sensors-to-coils" && l.count > 0 {
                out.push(Hop {
                    topic: l.name.clone(),
                    reader: r.process.clone(),
                    count: l.count,
                    us: Percentiles::from(l),
                });
            }
        }
    }
    out
}

/// Run `maglev-pingpong` with this wait strategy.
pub fn baseline(wait: Wait, round_trips: u64, dir: &Path) -> anyhow::Result<Baseline> {
    let exe = node_exe("pingpong", None)?;
    let json = dir.join("pingpong.json");
    let out = std::process::Command::new(&exe)
        .args([
            "--wait",
            wait.name(),
            "--round-trips",
            &round_trips.to_string(),
            "--json",
        ])
        .arg(&json)
        .output()
        .with_context(|| format!("running {}", exe.display()))?;
    if !out.status.success() {
        bail!(
            "{} failed: {}",
            exe.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = std::fs::read_to_string(&json).context("reading the ping-pong result")?;
    let b: Baseline = serde_json::from_str(&text).context("the ping-pong result")?;
    let _ = std::fs::remove_file(&json);
    Ok(b)
}

fn ticks_per_s(ticks: u64, wall_s: f64) -> f64 {
    ticks as f64 / wall_s.max(1e-9)
}

pub(crate) fn table2(seconds: f64, rate_hz: Option<f64>) -> anyhow::Result<Loaded> {
    let mut sets = vec![
        format!("duration_s={seconds}"),
        format!("analysis_window_s=[0.0, {seconds}]"),
    ];
    if let Some(r) = rate_hz {
        sets.push(format!("control.rate_hz={r}"));
    }
    Ok(Loaded::load(
        &Source::paper(),
        &Source::scenario("table2")?,
        &sets,
    )?)
}

/// The whole benchmark: `seconds` of table2 in lockstep at the configured
/// rate, and `seconds` in real time at `rate_hz`.
pub fn latency(
    wait: Wait,
    seconds: f64,
    rate_hz: f64,
    progress: &dyn Fn(&str),
) -> anyhow::Result<LatencyBench> {
    let cfg = table2(seconds, None)?;
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    progress(&format!(
        "processes, lockstep, {} waits, {seconds} s of table2…",
        wait.name()
    ));
    let popts = ProcessOptions {
        wait,
        measure_latency: true,
        ..Default::default()
    };
    let run = run_processes(&cfg, opts, &popts, |_| {})?;
    let lockstep = LockstepFigures {
        ticks: run.ticks,
        ticks_per_s: ticks_per_s(run.ticks, run.wall_s),
        end_to_end_us: end_to_end(&run.latency)?,
        hops: hops(&run.latency),
    };

    progress("raw iceoryx2 ping-pong baseline…");
    let dir: PathBuf = std::env::temp_dir();
    let baseline = baseline(wait, 20_000, &dir)?;

    progress("threads and one thread…");
    let start = Instant::now();
    maglev_launch::threads::run_threads(&cfg, opts, |_| {})?;
    let threads = ticks_per_s(run.ticks, start.elapsed().as_secs_f64());
    let start = Instant::now();
    ClosedLoop::new(&cfg, opts)?.run(|_| {})?;
    let in_process = ticks_per_s(run.ticks, start.elapsed().as_secs_f64());

    progress(&format!(
        "processes, real time at {rate_hz} Hz, {} waits, {seconds} s…",
        wait.name()
    ));
    let rt_cfg = table2(seconds, Some(rate_hz))?;
    let rt_opts = ProcessOptions {
        wait,
        measure_latency: true,
        clock: runtime::process::Clock::Realtime,
        ..Default::default()
    };
    let rt = run_processes(&rt_cfg, opts, &rt_opts, |_| {})?;
    let realtime = RealtimeFigures {
        rate_hz,
        seconds,
        ticks: rt.ticks,
        deadline_misses: rt.deadline_misses.iter().map(|(_, n)| n).sum(),
        deadline_misses_by_process: rt
            .deadline_misses
            .iter()
            .map(|(n, m)| (n.to_string(), *m))
            .collect(),
        overflows: rt.overflows,
        end_to_end_us: end_to_end(&rt.latency)?,
    };

    let recording = recording_cost(
        &cfg,
        &rt_cfg,
        opts,
        &rt_opts,
        realtime.end_to_end_us.p99,
        realtime.deadline_misses,
        progress,
    )?;

    let e2e = lockstep.end_to_end_us;
    Ok(LatencyBench {
        realtime,
        recording,
        wait: wait.name().to_string(),
        ratio_p50: e2e.p50 / (CRITICAL_PATH_HOPS * baseline.hop_us.p50),
        ratio_p99: e2e.p99 / (CRITICAL_PATH_HOPS * baseline.hop_us.p99),
        lockstep,
        baseline,
        throughput_ticks_per_s: Throughput {
            processes: ticks_per_s(run.ticks, run.wall_s),
            threads,
            in_process,
        },
    })
}

/// A recording in the temp directory, removed when dropped.
struct ScratchRecording(PathBuf);

impl Drop for ScratchRecording {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The recorder's cost in real time (end-to-end p99 recorded and not) and
/// its throughput in lockstep. `p99_first`: the unrecorded run just made.
fn recording_cost(
    cfg: &Loaded,
    rt_cfg: &Loaded,
    opts: RunOptions,
    rt_opts: &ProcessOptions,
    p99_first: f64,
    misses_first: u64,
    progress: &dyn Fn(&str),
) -> anyhow::Result<RecordingFigures> {
    use maglev_launch::record::RunRecorder;
    let scratch = ScratchRecording(
        std::env::temp_dir().join(format!("maglev-bench-{}.mcap", std::process::id())),
    );
    let transport = |clock| maglev_launch::sim::Transport::Processes {
        wait: rt_opts.wait,
        clock,
    };
    let mut p99_without = vec![p99_first];
    let mut p99_with = Vec::new();
    let (mut misses_without, mut misses_with) = (misses_first, 0);
    let (mut file_bytes, mut wall_s, mut messages, mut dropped) = (0, 0.0, 0, 0);
    // Recorded, recorded, unrecorded: with the first unrecorded run, two of each.
    for recorded in [true, true, false] {
        progress(&format!(
            "real time {}…",
            if recorded { "recorded" } else { "unrecorded" }
        ));
        let mut recorder = if recorded {
            Some(RunRecorder::create(
                &scratch.0,
                rt_cfg,
                opts,
                transport(runtime::process::Clock::Realtime),
                Default::default(),
            )?)
        } else {
            None
        };
        let run = maglev_launch::processes::run_processes_recorded(
            rt_cfg,
            opts,
            rt_opts,
            recorder.as_mut(),
            |_| {},
        )?;
        let p99 = end_to_end(&run.latency)?.p99;
        let misses: u64 = run.deadline_misses.iter().map(|(_, n)| n).sum();
        if let Some(r) = recorder {
            let stats = r.finish(replay::info::RunEnd {
                wall_s: run.wall_s,
                ..Default::default()
            })?;
            file_bytes = stats.file_bytes;
            messages = stats.messages;
            dropped += stats.dropped_per_tick();
            wall_s = run.wall_s;
            p99_with.push(p99);
            misses_with += misses;
        } else {
            p99_without.push(p99);
            misses_without += misses;
        }
    }
    progress("processes, lockstep, recorded…");
    let mut recorder = RunRecorder::create(
        &scratch.0,
        cfg,
        opts,
        transport(runtime::process::Clock::Lockstep),
        Default::default(),
    )?;
    let popts = ProcessOptions {
        wait: rt_opts.wait,
        ..Default::default()
    };
    let run = maglev_launch::processes::run_processes_recorded(
        cfg,
        opts,
        &popts,
        Some(&mut recorder),
        |_| {},
    )?;
    recorder.finish(Default::default())?;

    progress("one thread, recorded…");
    let mut recorder = RunRecorder::create(
        &scratch.0,
        cfg,
        opts,
        maglev_launch::sim::Transport::InProcess,
        Default::default(),
    )?;
    let start = Instant::now();
    ClosedLoop::new(cfg, opts)?.run(|r| recorder.record_tick(r))?;
    let in_process_s = start.elapsed().as_secs_f64();
    let in_process_file = recorder.finish(Default::default())?.file_bytes;

    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    Ok(RecordingFigures {
        p99_cost: (mean(&p99_with) - mean(&p99_without)) / mean(&p99_without),
        p99_without_us: p99_without,
        p99_with_us: p99_with,
        file_bytes,
        wall_s,
        mb_per_s: file_bytes as f64 / 1e6 / wall_s.max(1e-9),
        messages,
        dropped,
        deadline_misses_without: misses_without,
        deadline_misses_with: misses_with,
        lockstep_recorded_ticks_per_s: ticks_per_s(run.ticks, run.wall_s),
        in_process_recorded_ticks_per_s: ticks_per_s(run.ticks, in_process_s),
        in_process_recorded_mb_per_s: in_process_file as f64 / 1e6 / in_process_s.max(1e-9),
    })
}

impl LatencyBench {
    /// The table `maglev bench latency` prints.
    pub fn table(&self) -> String {
        let row = |name: &str, p: &Percentiles| {
            format!(
                "{name:<34} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}\n",
                p.p50, p.p90, p.p99, p.p99_9, p.max
            )
        };
        let mut s = format!(
            "latency, {} waits, lockstep, {} ticks (µs)\n{:<34} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
            self.wait, self.lockstep.ticks, "", "p50", "p90", "p99", "p99.9", "max"
        );
        for h in &self.lockstep.hops {
            s += &row(&format!("hop {} → {}", h.topic, h.reader), &h.us);
        }
        s += &row("end to end: sensors → coils", &self.lockstep.end_to_end_us);
        s += &row("baseline: one bare iceoryx2 hop", &self.baseline.hop_us);
        let five = |v: f64| v * CRITICAL_PATH_HOPS;
        s += &format!(
            "{:<34} {:>9.1} {:>9} {:>9.1}\n",
            "5 baseline hops",
            five(self.baseline.hop_us.p50),
            "",
            five(self.baseline.hop_us.p99)
        );
        s += &format!(
            "end to end / 5 baseline hops: p50 {:.2}×, p99 {:.2}×\n",
            self.ratio_p50, self.ratio_p99
        );
        let r = &self.realtime;
        s += &format!(
            "real time at {} Hz for {} s ({} ticks): {} deadline misses ({}), {} overflows\n",
            r.rate_hz,
            r.seconds,
            r.ticks,
            r.deadline_misses,
            r.deadline_misses_by_process
                .iter()
                .map(|(n, m)| format!("{n} {m}"))
                .collect::<Vec<_>>()
                .join(", "),
            r.overflows
        );
        s += &row("real time: sensors → coils sent", &r.end_to_end_us);
        let t = &self.throughput_ticks_per_s;
        s += &format!(
            "lockstep throughput: processes {:.0} ticks/s, threads {:.0}, in-process {:.0}\n",
            t.processes, t.threads, t.in_process
        );
        let c = &self.recording;
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.1}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        s += &format!(
            "recording, real time: end-to-end p99 without {} µs, with {} µs: cost {:+.1} %\n",
            list(&c.p99_without_us),
            list(&c.p99_with_us),
            100.0 * c.p99_cost
        );
        s += &format!(
            "  deadline misses without {}, with {}; recorder dropped {} messages\n",
            c.deadline_misses_without, c.deadline_misses_with, c.dropped
        );
        s += &format!(
            "  file {:.1} MB for {:.1} s ({} messages): {:.2} MB/s; lockstep recorded {:.0} ticks/s (unrecorded {:.0})\n",
            c.file_bytes as f64 / 1e6,
            c.wall_s,
            c.messages,
            c.mb_per_s,
            c.lockstep_recorded_ticks_per_s,
            t.processes
        );
        s += &format!(
            "  one thread recorded {:.0} ticks/s ({:.0} MB/s of file; unrecorded {:.0} ticks/s)\n",
            c.in_process_recorded_ticks_per_s, c.in_process_recorded_mb_per_s, t.in_process
        );
        s
    }
}
