//! `maglev`: run the paper's scenarios, linearise, measure transmissibility.
//! Bad input (configuration, scenario, options, output paths) ends with a
//! one-line error and exit code 2; a failure inside a run with exit code 1.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use maglev::commands;
use maglev::config::{ConfigError, Loaded, Source};
use maglev::sim::RunOptions;
use model::DOF_NAMES;

#[derive(Parser)]
#[command(
    name = "maglev",
    version,
    about = "6-DOF maglev vibration isolation: simulation and analysis"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum OnOff {
    On,
    Off,
}

#[derive(clap::Args, Clone)]
struct Common {
    /// Configuration file (default: the built-in config/paper.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<String>,
    /// Override a configuration or scenario key, e.g. --set control.abs.k1=200.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Control on (closed loop) or off (passive platform, cables only).
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    control: OnOff,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (default table2) and print the per-DOF isolation table.
    Run {
        /// table2, sweep, step, sine-track, table2-{2,10,20,50}hz, quiet, or a scenario file.
        #[arg(long, default_value = "table2")]
        scenario: String,
        #[command(flatten)]
        common: Common,
        /// Write the summary JSON here.
        #[arg(long, value_name = "F.json")]
        summary: Option<PathBuf>,
        /// Write PNG plots into this directory (runs the scenario a second time
        /// with control off, for comparison).
        #[arg(long, value_name = "DIR")]
        plots: Option<PathBuf>,
        /// How the nodes talk: direct calls in one thread, one thread per
        /// node on channels, or one process per node on iceoryx2 (same bits
        /// every way).
        #[arg(long, value_enum, default_value_t = TransportArg::InProcess)]
        transport: TransportArg,
        /// How processes wait for messages (`--transport processes` only):
        /// block on an event, spin, or spin 50 µs then block.
        #[arg(long, value_enum)]
        wait: Option<WaitArg>,
        /// How ticks are paced (`--transport processes` only): by the plant
        /// (lockstep, the same bits every time) or by the wall clock (real
        /// time: late answers are deadline misses, counted).
        #[arg(long, value_enum)]
        clock: Option<ClockArg>,
        /// Record every message to this MCAP file (default:
        /// runs/<scenario>-<UTC time>.mcap).
        #[arg(long, value_name = "FILE.mcap", conflicts_with = "no_record")]
        record: Option<PathBuf>,
        /// Do not record.
        #[arg(long)]
        no_record: bool,
    },
    /// Re-run nodes against a recording: each fed its recorded inputs, its
    /// outputs compared bit for bit with the recorded ones (exit 0 only if
    /// all are identical); or play the recording back onto iceoryx2.
    #[command(group(clap::ArgGroup::new("what").required(true).args(["node", "all", "publish"])))]
    Replay {
        /// The recording (an MCAP file written by `maglev run`).
        file: PathBuf,
        /// Replay this node.
        #[arg(long, value_enum)]
        node: Option<NodeArg>,
        /// Replay every node.
        #[arg(long)]
        all: bool,
        /// Override a configuration or scenario key for the replayed nodes
        /// (on top of the run's own), e.g. --set control.abs.k1=200.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Publish the recording onto iceoryx2 under a fresh run id, for a
        /// process under development to attach to.
        #[arg(long)]
        publish: bool,
        /// Playback speed for --publish: 1 = as recorded (by log time), 0 = as
        /// fast as possible.
        #[arg(long, default_value_t = 1.0, requires = "publish")]
        speed: f64,
        /// With --publish: do not publish this topic (e.g. the output of the
        /// node under development). Repeatable.
        #[arg(long = "skip", value_name = "TOPIC", requires = "publish")]
        skip: Vec<String>,
        /// With --publish: the run id to publish under (default: a fresh one).
        #[arg(long, value_name = "ID", requires = "publish")]
        run_id: Option<String>,
        /// With --publish: wait up to this long (s) for a subscriber on every
        /// published topic before sending.
        #[arg(long, value_name = "SECONDS", requires = "publish")]
        wait_subscribers: Option<f64>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// From a recording alone: the run's summary (the same JSON as the live
    /// run's) and plots.
    Report {
        /// The recording (an MCAP file written by `maglev run`).
        file: PathBuf,
        /// Write the summary JSON here.
        #[arg(long, value_name = "F.json")]
        summary: Option<PathBuf>,
        /// Write PNG plots into this directory.
        #[arg(long, value_name = "DIR")]
        plots: Option<PathBuf>,
    },
    /// Write the passive plant linearised about rest: M, C, K, modes.
    Linearize {
        #[arg(long, value_name = "FILE")]
        config: Option<String>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Write the JSON here (default: standard output).
        #[arg(long, value_name = "F.json")]
        json: Option<PathBuf>,
    },
    /// Eigenvalues of the whole closed loop linearised about rest (plant,
    /// amplifier, hold, observer, both loops' filters): is it stable, and how slow.
    Stability {
        #[arg(long, default_value = "table2")]
        scenario: String,
        #[arg(long, value_name = "FILE")]
        config: Option<String>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        #[arg(long, value_name = "F.json")]
        json: Option<PathBuf>,
    },
    /// Benchmarks of the runtime, each beside its baseline in the same run.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Stepped-sine transmissibility: platform / base acceleration on one axis.
    Transmissibility {
        #[arg(long, value_enum)]
        axis: Axis,
        #[command(flatten)]
        common: Common,
        #[arg(long, default_value_t = 0.01)]
        from: f64,
        #[arg(long, default_value_t = 100.0)]
        to: f64,
        #[arg(long, default_value_t = 25)]
        points: usize,
        #[arg(long, value_name = "F.json")]
        json: Option<PathBuf>,
        #[arg(long, value_name = "F.png")]
        plot: Option<PathBuf>,
        /// Keep sensor noise and bias on during the measurement (default off:
        /// a transfer function; see docs/control.md for what noise does).
        /// Below 1 Hz each point is then measured over 60 cycles.
        #[arg(long)]
        noise: bool,
        /// With --noise: measure every point on N noise seeds (--seed, --seed
        /// + 1, …); the JSON's `db` is then the median, `db_worst` the worst.
        #[arg(long, default_value_t = 1, value_name = "N")]
        seeds: u64,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Per-hop and sensors-to-coils latency of the processes (HDR
    /// histograms), beside a bare iceoryx2 ping-pong with the same wait
    /// strategy; lockstep throughput of processes, threads and one thread.
    Latency {
        #[arg(long, value_enum, default_value_t = WaitArg::Block)]
        wait: WaitArg,
        /// Seconds of table2 to run, in lockstep and in real time.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Control rate of the real-time run (Hz).
        #[arg(long, default_value_t = 2000.0)]
        rate: f64,
        #[arg(long, value_name = "F.json")]
        json: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum NodeArg {
    Plant,
    Estimator,
    Supervisor,
    ControllerAbs,
    ControllerRel,
    Allocator,
}

impl From<NodeArg> for replay::rerun::NodeKind {
    fn from(n: NodeArg) -> Self {
        use replay::rerun::NodeKind as K;
        match n {
            NodeArg::Plant => K::Plant,
            NodeArg::Estimator => K::Estimator,
            NodeArg::Supervisor => K::Supervisor,
            NodeArg::ControllerAbs => K::ControllerAbs,
            NodeArg::ControllerRel => K::ControllerRel,
            NodeArg::Allocator => K::Allocator,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TransportArg {
    InProcess,
    Threads,
    Processes,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ClockArg {
    Lockstep,
    Realtime,
}

impl From<ClockArg> for runtime::process::Clock {
    fn from(c: ClockArg) -> Self {
        match c {
            ClockArg::Lockstep => runtime::process::Clock::Lockstep,
            ClockArg::Realtime => runtime::process::Clock::Realtime,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum WaitArg {
    Block,
    Spin,
    Hybrid,
}

impl From<WaitArg> for runtime::ipc::Wait {
    fn from(w: WaitArg) -> Self {
        match w {
            WaitArg::Block => runtime::ipc::Wait::Block,
            WaitArg::Spin => runtime::ipc::Wait::Spin,
            WaitArg::Hybrid => runtime::ipc::Wait::Hybrid,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Axis {
    X,
    Y,
    Z,
    Rx,
    Ry,
    Rz,
}

/// Print to standard output; a closed pipe (`maglev run | head`) is not an error.
fn say(text: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
}

/// Runs longer than this (s) are told how large their recording will be.
const LONG_RECORDING_S: f64 = 600.0;
/// Bytes of MCAP per recorded tick: 153.5 MB for table2's 100,000 ticks.
const RECORDED_BYTES_PER_TICK: f64 = 1535.0;

/// Errors that are the user's input: exit 2.
struct Usage(String);

fn usage<E: std::fmt::Display>(e: E) -> Usage {
    Usage(e.to_string())
}

fn load(config: &Option<String>, scenario: &str, sets: &[String]) -> Result<Loaded, ConfigError> {
    let cfg = match config {
        Some(path) => Source::file(path)?,
        None => Source::paper(),
    };
    Loaded::load(&cfg, &Source::scenario(scenario)?, sets)
}

fn write_json<T: serde::Serialize>(path: &Option<PathBuf>, value: &T) -> Result<(), Usage> {
    let text = serde_json::to_string_pretty(value).map_err(usage)?;
    match path {
        Some(p) => std::fs::write(p, text + "\n")
            .map_err(|e| Usage(format!("cannot write {}: {e}", p.display()))),
        None => {
            say(&(text + "\n"));
            Ok(())
        }
    }
}

fn check_writable(path: &Option<PathBuf>) -> Result<(), Usage> {
    if let Some(p) = path {
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new("."));
        if !dir.is_dir() {
            return Err(Usage(format!(
                "cannot write {}: directory {} does not exist",
                p.display(),
                dir.display()
            )));
        }
    }
    Ok(())
}

fn run(cli: Cli) -> Result<Result<(), anyhow::Error>, Usage> {
    let command = cli.command.unwrap_or(Command::Run {
        scenario: "table2".into(),
        common: Common {
            config: None,
            sets: vec![],
            seed: 1,
            control: OnOff::On,
            quiet: false,
        },
        summary: None,
        plots: None,
        transport: TransportArg::InProcess,
        wait: None,
        clock: None,
        record: None,
        no_record: false,
    });
    match command {
        Command::Run {
            scenario,
            common,
            summary,
            plots,
            transport,
            wait,
            clock,
            record,
            no_record,
        } => {
            let transport = match (transport, wait, clock) {
                (TransportArg::Processes, w, c) => maglev::sim::Transport::Processes {
                    wait: w.map(Into::into).unwrap_or_default(),
                    clock: c.map(Into::into).unwrap_or_default(),
                },
                (_, Some(_), _) | (_, _, Some(_)) => {
                    return Err(usage(
                        "--wait and --clock apply to --transport processes only".to_string(),
                    ))
                }
                (TransportArg::InProcess, None, None) => maglev::sim::Transport::InProcess,
                (TransportArg::Threads, None, None) => maglev::sim::Transport::Threads,
            };
            let cfg = load(&common.config, &scenario, &common.sets).map_err(usage)?;
            check_writable(&summary)?;
            let opts = RunOptions {
                control_on: common.control == OnOff::On,
                seed: common.seed,
            };
            if let Some(note) = &cfg.window_note {
                say(&format!("{note}\n"));
            }
            let record_path = match (no_record, record) {
                (true, _) => None,
                (false, Some(p)) => Some(p),
                (false, None) => Some(maglev::record::default_path(&cfg.name)),
            };
            if record_path.is_some() && cfg.scenario.duration_s > LONG_RECORDING_S {
                // 153.5 MB per 100,000 ticks of table2 (README, "What the output means").
                let ticks = cfg.scenario.duration_s * cfg.config.control.rate_hz;
                eprintln!(
                    "note: recording {:.0} s at {:.0} Hz makes a file of about {:.1} GB (--no-record not to)",
                    cfg.scenario.duration_s,
                    cfg.config.control.rate_hz,
                    ticks * RECORDED_BYTES_PER_TICK / 1e9
                );
            }
            let recorder = match &record_path {
                Some(p) => Some(
                    maglev::record::RunRecorder::create(
                        p,
                        &cfg,
                        opts,
                        transport,
                        Default::default(),
                    )
                    .map_err(|e| usage(format!("{e:#}")))?,
                ),
                None => None,
            };
            let (result, stats) = match commands::run_loaded_recorded(
                &cfg,
                opts,
                transport,
                !common.quiet,
                recorder,
                |_| {},
            ) {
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
            if summary.is_some() {
                write_json(&summary, &result.summary)?;
            }
            if let Some(dir) = plots {
                let off = if opts.control_on {
                    let off_opts = RunOptions {
                        control_on: false,
                        ..opts
                    };
                    match commands::run_loaded_on(&cfg, off_opts, transport, !common.quiet) {
                        Ok(r) => Some(r),
                        Err(e) => return Ok(Err(e)),
                    }
                } else {
                    None
                };
                match commands::write_run_plots(&dir, &result, off.as_ref()) {
                    Ok(files) => {
                        for f in files {
                            say(&format!("plot: {f}\n"));
                        }
                    }
                    Err(e) => return Err(usage(format!("{e:#}"))),
                }
            }
            Ok(Ok(()))
        }
        Command::Replay {
            file,
            node,
            all,
            sets,
            publish,
            speed,
            skip,
            run_id,
            wait_subscribers,
            quiet,
        } => {
            let rec = read_recording(&file, quiet)?;
            if publish {
                return publish_recording(&rec, speed, &skip, run_id, wait_subscribers, quiet);
            }
            let nodes: Vec<replay::rerun::NodeKind> = match (node, all) {
                (Some(n), _) => vec![n.into()],
                _ => replay::rerun::NodeKind::ALL.to_vec(),
            };
            for n in &nodes {
                replay::rerun::check(&rec, *n).map_err(usage)?;
            }
            let specs =
                maglev::playback::node_specs(&rec, &sets).map_err(|e| usage(format!("{e:#}")))?;
            let bar = replay_bar(rec.run.ticks, quiet);
            let verdicts =
                match maglev::playback::replay_nodes(&rec, &nodes, &specs, &mut |n, k| {
                    bar.set_message(n.name());
                    bar.set_position(k);
                }) {
                    Ok(v) => v,
                    Err(e) => return Ok(Err(e)),
                };
            bar.finish_and_clear();
            if !sets.is_empty() {
                say(&format!("replayed with --set {}\n", sets.join(" --set ")));
            }
            for v in &verdicts {
                say(&format!("{v}\n"));
            }
            if let Some(why) = &rec.truncated {
                return Err(Usage(format!("{why}; the readable part was replayed")));
            }
            let differ = verdicts.iter().filter(|v| !v.identical()).count();
            if differ > 0 {
                return Ok(Err(anyhow::anyhow!(
                    "{differ} of {} nodes differ from the recording",
                    verdicts.len()
                )));
            }
            Ok(Ok(()))
        }
        Command::Report {
            file,
            summary,
            plots,
        } => {
            check_writable(&summary)?;
            let rec = read_recording(&file, false)?;
            for t in [msgs::Topic::Truth, msgs::Topic::Coils] {
                if rec.messages.count(t) == 0 {
                    return Err(Usage(format!(
                        "{}: no messages on {}, which the report needs",
                        file.display(),
                        t.channel()
                    )));
                }
            }
            let result = maglev::playback::report(&rec);
            say(&result.summary.table());
            say(&format!(
                "from {}: {} messages, {} of {} ticks whole{}\n",
                file.display(),
                rec.message_count(),
                rec.messages.coils.len(),
                rec.run.ticks,
                if rec.end.is_none() {
                    ", no end record (the run did not end normally)"
                } else {
                    ""
                }
            ));
            if summary.is_some() {
                write_json(&summary, &result.summary)?;
            }
            if let Some(dir) = plots {
                match commands::write_run_plots(&dir, &result, None) {
                    Ok(files) => {
                        for f in files {
                            say(&format!("plot: {f}\n"));
                        }
                    }
                    Err(e) => return Err(usage(format!("{e:#}"))),
                }
            }
            if let Some(why) = &rec.truncated {
                return Err(Usage(format!("{why}; the readable part was reported")));
            }
            Ok(Ok(()))
        }
        Command::Stability {
            scenario,
            config,
            sets,
            json,
        } => {
            let cfg = load(&config, &scenario, &sets).map_err(usage)?;
            check_writable(&json)?;
            let est = maglev::stability::EstimatorModel::from_config(&cfg)
                .map_err(|e| usage(format!("{e:#}")))?;
            let r = maglev::stability::analyse(&cfg.name, &cfg.params, &cfg.config.control, &est);
            let mut text = format!(
                "stability of {} (estimator {}, {} states, linearised about rest): {}\n  largest |λ|^N over {:.0} s: {:.3e} (|λ| per tick {:.9})\n  slowest time constants (s):",
                r.scenario,
                r.estimator,
                r.states,
                if r.stable { "STABLE" } else { "UNSTABLE" },
                r.span_s,
                r.spectral_radius_over_span,
                r.spectral_radius
            );
            for p in r.slowest.iter().take(6) {
                text += &format!(" {:.2}", p.time_constant_s);
            }
            say(&(text + "\n"));
            if json.is_some() {
                write_json(&json, &r)?;
            }
            if r.stable {
                Ok(Ok(()))
            } else {
                Ok(Err(anyhow::anyhow!("the closed loop is unstable")))
            }
        }
        Command::Linearize { config, sets, json } => {
            let cfg = load(&config, "table2", &sets).map_err(usage)?;
            check_writable(&json)?;
            write_json(&json, &commands::linearize_json(&cfg))?;
            Ok(Ok(()))
        }
        Command::Bench {
            what:
                BenchWhat::Latency {
                    wait,
                    seconds,
                    rate,
                    json,
                },
        } => {
            if !(rate.is_finite() && (1.0..=100_000.0).contains(&rate)) {
                return Err(usage(format!(
                    "--rate: must be in [1, 100000] Hz, got {rate}"
                )));
            }
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
                return Err(usage(format!(
                    "--seconds: must be in (0, 3600], got {seconds}"
                )));
            }
            check_writable(&json)?;
            let progress = |m: &str| eprintln!("bench: {m}");
            let b = match maglev::bench::latency(wait.into(), seconds, rate, &progress) {
                Ok(b) => b,
                Err(e) => return Ok(Err(e)),
            };
            say(&b.table());
            if json.is_some() {
                write_json(&json, &b)?;
            }
            Ok(Ok(()))
        }
        Command::Transmissibility {
            axis,
            common,
            from,
            to,
            points,
            json,
            plot,
            noise,
            seeds,
        } => {
            if !(from.is_finite()
                && to.is_finite()
                && from > 0.0
                && (to > from || (to == from && points == 1)))
            {
                return Err(Usage(format!(
                    "--from {from} --to {to}: need 0 < from < to"
                )));
            }
            if !(1..=1000).contains(&points) {
                return Err(Usage(format!("--points {points}: need 1–1000")));
            }
            if !(1..=1000).contains(&seeds) {
                return Err(Usage(format!("--seeds {seeds}: need 1–1000")));
            }
            if seeds > 1 && !noise {
                return Err(Usage(format!(
                    "--seeds {seeds}: needs --noise (without sensor noise every seed gives the same run)"
                )));
            }
            let Some(seed_list) = (0..seeds)
                .map(|i| common.seed.checked_add(i))
                .collect::<Option<Vec<u64>>>()
            else {
                return Err(Usage(format!(
                    "--seed {} --seeds {seeds}: the seeds overflow",
                    common.seed
                )));
            };
            let cfg = load(&common.config, "table2", &common.sets).map_err(usage)?;
            if to > 0.25 * cfg.config.control.rate_hz {
                return Err(Usage(format!(
                    "--to {to}: above a quarter of the control rate"
                )));
            }
            check_writable(&json)?;
            check_writable(&plot)?;
            let opts = RunOptions {
                control_on: common.control == OnOff::On,
                seed: common.seed,
            };
            let axis = axis as usize;
            let freqs = commands::log_space(from, to, points);
            let t = match commands::transmissibility_seeds(
                &cfg,
                axis,
                &freqs,
                opts,
                &seed_list,
                noise,
                !common.quiet,
            ) {
                Ok(t) => t,
                Err(e) => return Ok(Err(e)),
            };
            let several = seed_list.len() > 1;
            let mut table = format!(
                "transmissibility {} (control {}, noise {}{}):\n",
                DOF_NAMES[axis],
                t.control,
                if noise { "on" } else { "off" },
                if several {
                    format!(
                        ", seeds {}–{}",
                        seed_list[0],
                        seed_list[seed_list.len() - 1]
                    )
                } else {
                    String::new()
                }
            );
            if several {
                table += "  freq (Hz)    ratio   median dB  worst dB (seed)  passive dB\n";
                for p in &t.points {
                    table += &format!(
                        "  {:>9.4} {:>9.3e} {:>9.2} {:>9.2} ({:>4})  {:>9.2}\n",
                        p.freq_hz, p.ratio, p.db, p.db_worst, p.worst_seed, p.passive_linear_db
                    );
                }
            } else {
                table += "  freq (Hz)    ratio        dB    passive dB\n";
                for p in &t.points {
                    table += &format!(
                        "  {:>9.4} {:>9.3e} {:>9.2} {:>9.2}\n",
                        p.freq_hz, p.ratio, p.db, p.passive_linear_db
                    );
                }
            }
            say(&table);
            if json.is_some() {
                write_json(&json, &t)?;
            }
            if let Some(p) = plot {
                commands::write_trans_plot(&p, &t, &cfg.params)
                    .map_err(|e| usage(format!("{e:#}")))?;
                say(&format!("plot: {}\n", p.display()));
            }
            Ok(Ok(()))
        }
    }
}

/// Read a recording, with a progress bar in bytes (drawn only on a terminal).
fn read_recording(file: &std::path::Path, quiet: bool) -> Result<replay::Recording, Usage> {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(0)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("reading {msg} [{bar:40}] {bytes}/{total_bytes}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(file.display().to_string());
    let rec = replay::read_with_progress(file, &mut |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    });
    bar.finish_and_clear();
    rec.map_err(usage)
}

fn replay_bar(ticks: u64, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(ticks);
    bar.set_style(
        indicatif::ProgressStyle::with_template("replay {msg} [{bar:40}] {percent:>3}% eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}

fn publish_recording(
    rec: &replay::Recording,
    speed: f64,
    skip: &[String],
    run_id: Option<String>,
    wait: Option<f64>,
    quiet: bool,
) -> Result<Result<(), anyhow::Error>, Usage> {
    use replay::publish::{publish, PublishOptions};
    if !(speed.is_finite() && speed >= 0.0) {
        return Err(Usage(format!(
            "--speed: must be ≥ 0 (0 = as fast as possible), got {speed}"
        )));
    }
    let skip = skip
        .iter()
        .map(|t| {
            msgs::Topic::from_channel(t).ok_or_else(|| {
                let names: Vec<&str> = msgs::Topic::ALL.iter().map(|t| t.name()).collect();
                Usage(format!("--skip {t}: no such topic ({})", names.join(", ")))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let wait_for_subscribers = match wait {
        None => None,
        Some(s) if s.is_finite() && s > 0.0 && s <= 3600.0 => {
            Some(std::time::Duration::from_secs_f64(s))
        }
        Some(s) => {
            return Err(Usage(format!(
                "--wait-subscribers: must be in (0, 3600] s, got {s}"
            )))
        }
    };
    let run = match run_id {
        Some(id) => runtime::ipc::RunId::new(&id).map_err(usage)?,
        None => runtime::ipc::RunId::fresh(),
    };
    // A given run id may already have readers: the process under
    // development may well have been started first.
    let opts = PublishOptions {
        run: run.clone(),
        speed: (speed > 0.0).then_some(speed),
        skip,
        wait_for_subscribers,
    };
    eprintln!(
        "publishing {} messages of {} on run id {run} (services maglev/{run}/<topic>, \
         iceoryx2 prefix {}){}",
        rec.message_count(),
        rec.path.display(),
        run.file_prefix(),
        if speed > 0.0 {
            format!(", at {speed}× the recorded pace")
        } else {
            ", as fast as the readers take them".to_string()
        }
    );
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(rec.message_count() as u64)
    };
    let stats = match publish(rec, &opts, &mut |sent, _| bar.set_position(sent)) {
        Ok(s) => s,
        Err(e) => return Ok(Err(e.into())),
    };
    bar.finish_and_clear();
    say(&format!(
        "published {} of {} messages in {:.2} s, {} dropped for full readers{}\n",
        stats.messages_sent(),
        stats.total,
        stats.wall_s,
        stats.messages_dropped(),
        if stats.stopped {
            " (stopped by Ctrl-C)"
        } else {
            ""
        }
    ));
    if stats.stopped {
        return Ok(Err(anyhow::anyhow!("interrupted")));
    }
    if let Some(why) = &rec.truncated {
        return Err(Usage(format!("{why}; the readable part was published")));
    }
    Ok(Ok(()))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
        Err(Usage(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(2)
        }
    }
}
