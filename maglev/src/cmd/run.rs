//! `maglev run`: a scenario on a transport, its isolation table, summary,
//! recording and plots.

use std::path::PathBuf;

use maglev_analysis::Analysed;
use maglev_launch::record::{default_path, RunRecorder};
use maglev_launch::sim::{RunOptions, Transport};
use maglev_launch::Run;
use replay::recorder::{Compression, RecorderOptions};

use crate::cli::{
    check_writable, load, say, usage, write_json, write_plots, ClockArg, Common, Outcome,
    RunFailed, TransportArg, Usage, WaitArg,
};

#[derive(clap::Args)]
pub struct RunArgs {
    /// table2, table2-ground, sweep, step, sine-track, table2-{2,10,20,50}hz, quiet, or a scenario file.
    #[arg(long, default_value = "table2")]
    pub scenario: String,
    #[command(flatten)]
    pub common: Common,
    /// Write the summary JSON here.
    #[arg(long, value_name = "F.json")]
    pub summary: Option<PathBuf>,
    /// Write PNG plots into this directory (runs the scenario a second time
    /// with control off, for comparison).
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// How the nodes talk: direct calls in one thread, one thread per
    /// node on channels, or one process per node on iceoryx2 (same bits
    /// every way).
    #[arg(long, value_enum, default_value_t = TransportArg::InProcess)]
    pub transport: TransportArg,
    /// How processes wait for messages (`--transport processes` only):
    /// block on an event, spin, or spin 50 µs then block.
    #[arg(long, value_enum)]
    pub wait: Option<WaitArg>,
    /// How ticks are paced (`--transport processes` only): by the plant
    /// (lockstep, the same bits every time) or by the wall clock (real
    /// time: late answers are deadline misses, counted).
    #[arg(long, value_enum)]
    pub clock: Option<ClockArg>,
    /// Record every message to this MCAP file (default:
    /// runs/<scenario>-<UTC time>.mcap).
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "no_record")]
    pub record: Option<PathBuf>,
    /// Do not record.
    #[arg(long)]
    pub no_record: bool,
    /// Chunk compression of the recording: none (the fastest; doubles
    /// barely compress), lz4 (×1.2 smaller, about twice the recorder's
    /// work) or zstd (×1.3 smaller, slower still).
    #[arg(long, value_enum, default_value_t = CompressionArg::None)]
    pub compression: CompressionArg,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CompressionArg {
    None,
    Lz4,
    Zstd,
}

impl From<CompressionArg> for Compression {
    fn from(c: CompressionArg) -> Self {
        match c {
            CompressionArg::None => Compression::None,
            CompressionArg::Lz4 => Compression::Lz4,
            CompressionArg::Zstd => Compression::Zstd,
        }
    }
}

impl Default for RunArgs {
    /// A bare `maglev`: table2 in one thread, recorded to the default path.
    fn default() -> Self {
        RunArgs {
            scenario: "table2".into(),
            common: Common::default(),
            summary: None,
            plots: None,
            transport: TransportArg::InProcess,
            wait: None,
            clock: None,
            record: None,
            no_record: false,
            compression: CompressionArg::None,
        }
    }
}

/// Runs longer than this (s) are told how large their recording will be.
const LONG_RECORDING_S: f64 = 600.0;

fn transport(a: &RunArgs) -> Result<Transport, Usage> {
    Ok(match (a.transport, a.wait, a.clock) {
        (TransportArg::Processes, w, c) => Transport::Processes {
            wait: w.map(Into::into).unwrap_or_default(),
            clock: c.map(Into::into).unwrap_or_default(),
        },
        (_, Some(_), _) | (_, _, Some(_)) => {
            return Err(usage(
                "--wait and --clock apply to --transport processes only".to_string(),
            ))
        }
        (TransportArg::InProcess, None, None) => Transport::InProcess,
        (TransportArg::Threads, None, None) => Transport::Threads,
    })
}

pub fn run(a: RunArgs) -> Outcome {
    let transport = transport(&a)?;
    let cfg = load(&a.common.config, &a.scenario, &a.common.all_sets()).map_err(usage)?;
    check_writable(&a.summary)?;
    let opts = a.common.run_options();
    if let Some(note) = &cfg.window_note {
        say(&format!("{note}\n"));
    }
    if let Some(why) = maglev_launch::run::fault_refusal(&cfg, transport) {
        return Err(usage(&why));
    }
    // In one thread a stopped process or a lost message is played on held
    // inputs that no record holds; on processes every message is real.
    let unrecordable =
        maglev_launch::run::has_process_faults(&cfg) && transport == Transport::InProcess;
    let record_path = match (a.no_record, &a.record) {
        (true, _) => None,
        (false, Some(p)) => Some(p.clone()),
        (false, None) if unrecordable => {
            say("note: a run with process or message faults in one thread is not recorded (replay cannot feed it the inputs a stopped process or a lost message left held)\n");
            None
        }
        (false, None) => Some(default_path(&cfg.name)),
    };
    if unrecordable && record_path.is_some() {
        return Err(usage(
            "a run with process faults in one thread cannot be recorded: its held inputs are not in the \
             record a replay feeds (drop --record, or run it on --transport processes)",
        ));
    }
    let compression = Compression::from(a.compression);
    if record_path.is_some() && cfg.scenario.duration_s > LONG_RECORDING_S {
        let ticks = cfg.scenario.duration_s * cfg.config.control.rate_hz;
        eprintln!(
            "note: recording {:.0} s at {:.0} Hz makes a file of about {:.1} GB (--no-record not to)",
            cfg.scenario.duration_s,
            cfg.config.control.rate_hz,
            ticks * compression.bytes_per_tick() / 1e9
        );
    }
    let recorder = match &record_path {
        Some(p) => Some(
            RunRecorder::create(
                p,
                &cfg,
                opts,
                transport,
                RecorderOptions {
                    compression,
                    ..Default::default()
                },
            )
            .map_err(|e| usage(format!("{e:#}")))?,
        ),
        None => None,
    };
    let made = Run::new(&cfg, opts)
        .on(transport)
        .progress(!a.common.quiet)
        .record(recorder)
        .analysed_each(|_| {});
    let (result, stats) = match made {
        Ok(r) => r,
        Err(e) => {
            if let Some(p) = &record_path {
                eprintln!("recorded (up to the failure): {}", p.display());
            }
            return Ok(Err(e));
        }
    };
    say(&result.summary.table());
    if let Some(st) = &stats {
        say(&format!(
            "recorded: {} ({} messages, {:.1} MB, {} dropped)\n",
            st.path.display(),
            st.messages,
            st.file_bytes as f64 / 1e6,
            st.dropped_per_tick()
        ));
    }
    if a.summary.is_some() {
        write_json(&a.summary, &result.summary)?;
    }
    if let Some(dir) = &a.plots {
        let off = if opts.control_on {
            let off_opts = RunOptions {
                control_on: false,
                ..opts
            };
            let off_run = Run::new(&cfg, off_opts)
                .on(transport)
                .progress(!a.common.quiet)
                .analysed();
            match off_run {
                Ok(r) => Some(r),
                Err(e) => return Ok(Err(e)),
            }
        } else {
            None
        };
        write_plots(dir, &result, off.as_ref())?;
    }
    match &result.summary.failure {
        Some(why) => Ok(Err(RunFailed(why.clone()).into())),
        None => Ok(Ok(())),
    }
}
