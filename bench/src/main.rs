//! `maglev-pingpong`: the latency of bare iceoryx2 between two processes, the
//! baseline `maglev bench latency` compares our runtime's per-hop latency with.
//!
//! What it measures: two bare processes, this one and a copy of itself started
//! with `--peer`, exchange a 128-byte `#[repr(C)]` message (`[u64; 16]`: the
//! sequence number, the send time, filler). The parent publishes it on `ping`,
//! the peer echoes it on `pong`, the parent waits for the echo; each round
//! trip's time goes into an HDR histogram, and one hop is half a round trip.
//!
//! Why it is the baseline: it uses iceoryx2 directly, without our
//! [`runtime::ipc`] ports (`Ipc`, `Out`, `In`), stamps, lockstep tick checks,
//! heartbeats or node code, but does on every hop exactly what our transport
//! does — `loan_uninit`, `write_payload`, `send`, then `notify` on the event
//! service of the same name — and receives and waits with the runtime's own
//! code ([`runtime::ipc::Receiver`], by the same [`Wait`]: `block` sleeps on
//! the event listener, `spin` polls `has_samples` and yields the core between
//! polls, `hybrid` spins for [`runtime::ipc::HYBRID_SPIN`] then blocks). What
//! our runtime adds per hop is its hop latency minus this one's.
//!
//! The run is isolated like every run of ours: a fresh [`RunId`], its own
//! iceoryx2 config and file prefix, and its files removed at the end. The peer
//! is a member of a [`runtime::crew::Crew`], like the launcher's node
//! processes: it ends on a `stop` line or when its stdin closes (the parent
//! died, even by SIGKILL; it then removes what the dead parent left behind),
//! so it never outlives the parent; the parent kills a peer that misbehaves.
//!
//! What it must never do: measure anything but the bare transport (no node,
//! no runtime port wrapper on the measured path), leave a process or a file
//! of its run behind, or be linked into a production crate (it lives in the
//! `maglev-bench` crate so that it is not).
//!
//! Output: a table on stdout; with `--json FILE`, `{"wait", "round_trips",
//! "hop_us": {p50, p90, p99, p99_9, max}, "rtt_us": {…}}` (µs), which
//! `maglev bench latency` reads.

mod parent;
mod payload;
mod peer;
mod ports;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::{CommandFactory, Parser};
use iceoryx2::prelude::{set_log_level, LogLevel};
use runtime::ipc::{RunId, Wait};

const PROGRAM: &str = "maglev-pingpong";

/// The parent publishes on `ping`, the peer on `pong`.
const PING: &str = "ping";
const PONG: &str = "pong";

/// The command line.
#[derive(Debug, Parser)]
#[command(
    name = PROGRAM,
    about = "Latency of bare iceoryx2 between two processes: the baseline of `maglev bench latency`"
)]
struct Cli {
    /// How to wait for a message: block, spin or hybrid.
    #[arg(long, default_value = "block", value_name = "block|spin|hybrid")]
    wait: Wait,
    /// Round trips measured.
    #[arg(
        long,
        default_value_t = 20_000,
        value_name = "N",
        value_parser = clap::value_parser!(u64).range(1..),
        conflicts_with = "peer"
    )]
    round_trips: u64,
    /// Round trips before those, not measured.
    #[arg(
        long,
        default_value_t = 1_000,
        value_name = "N",
        conflicts_with = "peer"
    )]
    warmup: u64,
    /// Write the figures here as JSON.
    #[arg(long, value_name = "FILE", conflicts_with = "peer")]
    json: Option<PathBuf>,
    /// Run as the echoing peer of run `--run` (started by the parent).
    #[arg(long, requires = "run", hide = true)]
    peer: bool,
    /// The run of the peer.
    #[arg(long, requires = "peer", hide = true, value_parser = run_id, value_name = "ID")]
    run: Option<RunId>,
}

fn run_id(s: &str) -> Result<RunId, String> {
    RunId::new(s).map_err(|e| e.to_string())
}

/// What the parent measures.
#[derive(Debug, Clone, PartialEq)]
pub struct Opts {
    pub wait: Wait,
    pub round_trips: u64,
    pub warmup: u64,
    pub json: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq)]
enum Mode {
    Parent(Opts),
    Peer { run: RunId, wait: Wait },
}

impl Cli {
    fn mode(self) -> Result<Mode, clap::Error> {
        if let Some(run) = self.run {
            return Ok(Mode::Peer {
                run,
                wait: self.wait,
            });
        }
        if self.round_trips.checked_add(self.warmup).is_none() {
            return Err(Cli::command().error(
                ErrorKind::ValueValidation,
                "--round-trips plus --warmup: too many",
            ));
        }
        Ok(Mode::Parent(Opts {
            wait: self.wait,
            round_trips: self.round_trips,
            warmup: self.warmup,
            json: self.json,
        }))
    }
}

/// The mode `args` (without the program's name) ask for.
fn parse_mode(args: impl IntoIterator<Item = String>) -> Result<Mode, clap::Error> {
    let argv = std::iter::once(PROGRAM.to_string()).chain(args);
    Cli::try_parse_from(argv)?.mode()
}

fn main() -> ExitCode {
    let mode = match parse_mode(std::env::args().skip(1)) {
        Ok(m) => m,
        Err(e) => {
            // Help on stdout (exit 0), a bad command line on stderr (exit 2).
            let _ = e.print();
            return ExitCode::from(e.exit_code().clamp(0, 255) as u8);
        }
    };
    set_log_level(LogLevel::Error);
    let outcome = match mode {
        Mode::Parent(opts) => parent::parent_main(&opts),
        Mode::Peer { run, wait } => peer::peer_main(&run, wait),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{PROGRAM}: {e}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    fn parse(args: &[String]) -> Result<Mode, String> {
        parse_mode(args.iter().cloned()).map_err(|e| e.to_string())
    }

    #[test]
    fn defaults() {
        assert_eq!(
            parse(&[]),
            Ok(Mode::Parent(Opts {
                wait: Wait::Block,
                round_trips: 20_000,
                warmup: 1_000,
                json: None,
            }))
        );
    }

    #[test]
    fn flags() {
        assert_eq!(
            parse(&args(
                "--wait spin --round-trips 5 --warmup 0 --json x.json"
            )),
            Ok(Mode::Parent(Opts {
                wait: Wait::Spin,
                round_trips: 5,
                warmup: 0,
                json: Some(PathBuf::from("x.json")),
            }))
        );
        assert_eq!(
            parse(&args("--peer --run abc1 --wait hybrid")),
            Ok(Mode::Peer {
                run: RunId::new("abc1").unwrap(),
                wait: Wait::Hybrid
            })
        );
    }

    #[test]
    fn bad_flags_are_errors() {
        for bad in [
            "--wait",
            "--wait nap",
            "--round-trips 0",
            "--round-trips -3",
            "--warmup x",
            "--frobnicate",
            "--peer",
            "--run abc",
            "--peer --run ABC",
            "--peer --run abc --json f",
            "--round-trips 18446744073709551615 --warmup 1",
        ] {
            assert!(parse(&args(bad)).is_err(), "{bad}");
        }
    }

    #[test]
    fn help_and_errors_go_through_clap() {
        let help = parse_mode(args("--help")).unwrap_err();
        assert_eq!(help.kind(), ErrorKind::DisplayHelp);
        assert_eq!(help.exit_code(), 0);
        let bad = parse_mode(args("--wait nap")).unwrap_err();
        assert_eq!(bad.exit_code(), 2);
        assert!(bad.to_string().contains("unknown wait strategy `nap`"));
    }
}
