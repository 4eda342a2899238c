//! `maglev`: run the paper's scenarios, linearise, measure transmissibility,
//! check stability, replay and report recordings, benchmark the runtime.
//! Argument parsing and exit codes only: each subcommand's work is in
//! `cmd/<subcommand>.rs`, on top of the `maglev-launch`, `maglev-analysis` and
//! `maglev-plots` crates. Bad input (configuration, scenario, options, output
//! paths) ends with a one-line error and exit code 2; a failure inside a run
//! with exit code 1; a run that ran to its end and failed (a collision, a
//! non-finite state or command, Safe) with its reason and exit code 3.

mod bench;
mod cli;
mod cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use cli::{Outcome, Usage};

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

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (default table2) and print the per-DOF isolation table.
    Run(cmd::run::RunArgs),
    /// Re-run nodes against a recording: each fed its recorded inputs, its
    /// outputs compared bit for bit with the recorded ones (exit 0 only if
    /// all are identical); or play the recording back onto iceoryx2.
    Replay(cmd::replay::ReplayArgs),
    /// From a recording alone: the run's summary (the same JSON as the live
    /// run's) and plots.
    Report(cmd::report::ReportArgs),
    /// Write the passive plant linearised about rest: M, C, K, modes.
    Linearize(cli::ConfigJson),
    /// Eigenvalues of the whole closed loop linearised about rest (plant,
    /// amplifier, hold, observer, both loops' filters): is it stable, and how slow.
    Stability(cmd::stability::StabilityArgs),
    /// Benchmarks of the runtime, each beside its baseline in the same run.
    Bench {
        #[command(subcommand)]
        what: cmd::bench::BenchWhat,
    },
    /// Stepped-sine transmissibility: platform / base acceleration on one axis.
    Transmissibility(cmd::transmissibility::TransmissibilityArgs),
    /// Fly a scenario on many plants drawn from [dispersions]: the
    /// distribution of every measure, and the worst run's command line.
    Montecarlo(cmd::montecarlo::MonteCarloArgs),
    /// Fly a scenario once per single fault (every sensor channel, every
    /// coil, every node process): detection, action, collisions, gap use,
    /// isolation after.
    Faults(cmd::faults::FaultsArgs),
    /// Feed damaged recordings or configurations to their readers: counts
    /// panics, messages of several lines and peak memory (exit 1 if any).
    Fuzz(cmd::fuzz::FuzzArgs),
}

fn run(cli: Cli) -> Outcome {
    match cli.command {
        None => cmd::run::run(Default::default()),
        Some(Command::Run(a)) => cmd::run::run(a),
        Some(Command::Replay(a)) => cmd::replay::run(a),
        Some(Command::Report(a)) => cmd::report::run(a),
        Some(Command::Linearize(a)) => cmd::linearize::run(a),
        Some(Command::Stability(a)) => cmd::stability::run(a),
        Some(Command::Bench { what }) => cmd::bench::run(what),
        Some(Command::Transmissibility(a)) => cmd::transmissibility::run(a),
        Some(Command::Montecarlo(a)) => cmd::montecarlo::run(a),
        Some(Command::Faults(a)) => cmd::faults::run(a),
        Some(Command::Fuzz(a)) => cmd::fuzz::run(a),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<cli::RunFailed>().is_some() {
                ExitCode::from(3)
            } else {
                ExitCode::from(1)
            }
        }
        Err(Usage(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(2)
        }
    }
}
