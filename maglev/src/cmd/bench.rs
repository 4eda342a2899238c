//! `maglev bench`: benchmarks of the runtime, each beside its baseline in the
//! same run.

use std::path::PathBuf;

use crate::cli::{check_writable, say, usage, write_json, Outcome, WaitArg};

#[derive(clap::Subcommand)]
pub enum BenchWhat {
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
    /// What recording costs one-thread throughput: table2 as `maglev run`
    /// makes it, unrecorded and recorded with each chunk compression,
    /// alternated round by round; median wall times and their cost.
    /// Example: `maglev bench record --seconds 20 --rounds 5`.
    Record {
        /// Seconds of table2 per run.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
        /// Rounds (each runs every variant once).
        #[arg(long, default_value_t = 5)]
        rounds: usize,
        /// Write the figures as JSON here.
        #[arg(long, value_name = "F.json")]
        json: Option<PathBuf>,
    },
}

fn check_seconds(seconds: f64) -> Result<(), crate::cli::Usage> {
    if seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0 {
        Ok(())
    } else {
        Err(usage(format!(
            "--seconds: must be in (0, 3600], got {seconds}"
        )))
    }
}

pub fn run(what: BenchWhat) -> Outcome {
    let progress = |m: &str| eprintln!("bench: {m}");
    let (wait, seconds, rate, json) = match what {
        BenchWhat::Latency {
            wait,
            seconds,
            rate,
            json,
        } => (wait, seconds, rate, json),
        BenchWhat::Record {
            seconds,
            rounds,
            json,
        } => return record(seconds, rounds, json, &progress),
    };
    if !(rate.is_finite() && (1.0..=100_000.0).contains(&rate)) {
        return Err(usage(format!(
            "--rate: must be in [1, 100000] Hz, got {rate}"
        )));
    }
    check_seconds(seconds)?;
    check_writable(&json)?;
    let b = crate::bench::latency(wait.into(), seconds, rate, &progress);
    report(b, |b| b.table(), &json)
}

/// Print a bench's table and write its JSON, or hand on its failure.
fn report<B: serde::Serialize>(
    made: anyhow::Result<B>,
    table: impl Fn(&B) -> String,
    json: &Option<PathBuf>,
) -> Outcome {
    let b = match made {
        Ok(b) => b,
        Err(e) => return Ok(Err(e)),
    };
    say(&table(&b));
    if json.is_some() {
        write_json(json, &b)?;
    }
    Ok(Ok(()))
}

fn record(seconds: f64, rounds: usize, json: Option<PathBuf>, progress: &dyn Fn(&str)) -> Outcome {
    check_seconds(seconds)?;
    if !(1..=1000).contains(&rounds) {
        return Err(usage(format!(
            "--rounds: must be in [1, 1000], got {rounds}"
        )));
    }
    check_writable(&json)?;
    let b = crate::bench::table2(seconds, None)
        .and_then(|cfg| crate::bench::record::record(&cfg, rounds, progress));
    report(b, |b| b.table(), &json)
}
