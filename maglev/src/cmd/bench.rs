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
}

pub fn run(what: BenchWhat) -> Outcome {
    let BenchWhat::Latency {
        wait,
        seconds,
        rate,
        json,
    } = what;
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
    let b = match crate::bench::latency(wait.into(), seconds, rate, &progress) {
        Ok(b) => b,
        Err(e) => return Ok(Err(e)),
    };
    say(&b.table());
    if json.is_some() {
        write_json(&json, &b)?;
    }
    Ok(Ok(()))
}
