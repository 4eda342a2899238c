//! What every subcommand shares: the common options, the argument enums, how
//! errors map to exit codes, and writing to standard output and files.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::ValueEnum;
use maglev_launch::config::{ConfigError, Loaded, Source};

/// Errors that are the user's input: exit 2.
pub struct Usage(pub String);

pub fn usage<E: std::fmt::Display>(e: E) -> Usage {
    Usage(e.to_string())
}

/// A subcommand's outcome: `Err(Usage)` for bad input (exit 2), `Ok(Err)`
/// for a failure inside the work (exit 1), or, when that error is a
/// [`RunFailed`], a run that ran to its end and failed (exit 3).
pub type Outcome = Result<Result<(), anyhow::Error>, Usage>;

/// A run that went to its end and failed — a collision, a state or command
/// that is not a number, Safe — with the summary's one-line reason: exit 3,
/// so that no script reads it as a success.
#[derive(Debug)]
pub struct RunFailed(pub String);

impl std::fmt::Display for RunFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "run failed: {}", self.0)
    }
}

impl std::error::Error for RunFailed {}

/// Print to standard output; a closed pipe (`maglev run | head`) is not an error.
pub fn say(text: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    On,
    Off,
}

#[derive(clap::Args, Clone)]
pub struct Common {
    /// Configuration file (default: the built-in config/paper.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Override a configuration or scenario key, e.g. --set control.abs.k1=200.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Inject a fault, e.g. --fault psd_m[3]:nan@10..12, --fault coil[2]:open@5,
    /// --fault platform_accel_mps2[1]:bias_step@10=0.01, --fault
    /// process[estimator]:freeze@10..10.5 (the same as --set fault=…;
    /// docs/faults.md).
    #[arg(long = "fault", value_name = "TARGET:KIND@START[..END][=VALUE]")]
    pub faults: Vec<String>,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Control on (closed loop) or off (passive platform, cables only).
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    pub control: OnOff,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl Default for Common {
    fn default() -> Self {
        Common {
            config: None,
            sets: vec![],
            faults: vec![],
            seed: 1,
            control: OnOff::On,
            quiet: false,
        }
    }
}

impl Common {
    /// The `--set`s, then each `--fault` as the `--set fault=…` it is.
    pub fn all_sets(&self) -> Vec<String> {
        let faults = self
            .faults
            .iter()
            .map(|f| format!("{}={f}", maglev_launch::config::FAULT_SET_KEY));
        self.sets.iter().cloned().chain(faults).collect()
    }

    /// The run options these flags choose.
    pub fn run_options(&self) -> maglev_launch::sim::RunOptions {
        maglev_launch::sim::RunOptions {
            control_on: self.control == OnOff::On,
            seed: self.seed,
        }
    }
}

/// The configuration, its overrides and a JSON output: what `linearize`
/// and `stability` take.
#[derive(clap::Args)]
pub struct ConfigJson {
    /// Configuration file (default: the built-in config/paper.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Override a configuration or scenario key, e.g. --set control.abs.k1=200.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Write the JSON here (default: standard output).
    #[arg(long, value_name = "F.json")]
    pub json: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TransportArg {
    InProcess,
    Threads,
    Processes,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClockArg {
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
pub enum WaitArg {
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

/// Load a configuration (the built-in paper's if none) and a scenario, with `--set`s.
pub fn load(
    config: &Option<String>,
    scenario: &str,
    sets: &[String],
) -> Result<Loaded, ConfigError> {
    let cfg = match config {
        Some(path) => Source::file(path)?,
        None => Source::paper(),
    };
    Loaded::load(&cfg, &Source::scenario(scenario)?, sets)
}

/// Write `value` as pretty JSON to `path`, or to standard output if none.
pub fn write_json<T: serde::Serialize>(path: &Option<PathBuf>, value: &T) -> Result<(), Usage> {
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

/// Refuse, before any work, an output path whose directory does not exist.
pub fn check_writable(path: &Option<PathBuf>) -> Result<(), Usage> {
    if let Some(p) = path {
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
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

/// Write a run's plots into `dir` and name each file written.
pub fn write_plots(
    dir: &Path,
    on: &maglev_analysis::RunResult,
    off: Option<&maglev_analysis::RunResult>,
) -> Result<(), Usage> {
    let files = maglev_plots::write_run_plots(dir, on, off).map_err(|e| usage(format!("{e:#}")))?;
    for f in files {
        say(&format!("plot: {f}\n"));
    }
    Ok(())
}

/// A progress bar with this template, hidden if `quiet`.
pub fn bar(len: u64, template: &str, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(template)
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}
