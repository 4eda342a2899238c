//! The run of a node process: its `main` ([`main`]: command line, spec,
//! start-up, exit code, latency report) and the loop every node but the
//! plant runs from its declared ports ([`run_node`]).

use std::process::ExitCode;

use msgs::Stamped;

use super::{ChildArgs, Process, Subscribe, Wire, USAGE};
use crate::ipc::{IpcError, LatencyReport, LatencySummary};
use crate::ports::Ports;

impl Process {
    /// Write the latency logs to `--latency FILE`, if given.
    fn write_latency(&self) -> Result<(), String> {
        let (Some(path), Some(logs)) = (&self.args.latency, self.ipc.latency_logs()) else {
            return Ok(());
        };
        let report = LatencyReport {
            process: self.name.to_string(),
            logs: logs
                .borrow()
                .iter()
                .map(|l| LatencySummary::of(&l.name, &l.histogram))
                .collect(),
        };
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        // In the run's private directory: 0600, never through a link.
        crate::ipc::write_private_file(path, text.as_bytes())
            .map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// The `main` of a node process: parse the command line, read the spec, run
/// `body`, and turn the outcome into an exit code — 0 when the run completed
/// or the process was asked to stop, 1 on an error (printed as one line on
/// stderr), 2 on a bad command line or spec.
pub fn main<S, F>(name: &'static str, body: F) -> ExitCode
where
    S: serde::de::DeserializeOwned,
    F: FnOnce(&mut Process, S) -> Result<(), Box<dyn std::error::Error>>,
{
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let program = format!("maglev-{name}");
    let args = match ChildArgs::parse(&argv) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{program}: {e}\nusage: {program} {USAGE}");
            return ExitCode::from(2);
        }
    };
    let spec: S = match std::fs::read_to_string(&args.spec)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{program}: {}: {e}", args.spec.display());
            return ExitCode::from(2);
        }
    };
    let mut process = match Process::start(name, args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{program}: {e}");
            return ExitCode::from(1);
        }
    };
    let outcome = body(&mut process, spec);
    match outcome {
        Ok(()) => {
            let _ = process.finish();
            if let Err(e) = process.write_latency() {
                eprintln!("{program}: {e}");
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e) if matches!(e.downcast_ref::<IpcError>(), Some(IpcError::Stopped)) => {
            // Told to stop (real time ends that way): still report the counts.
            let _ = process.finish();
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{program}: {e}");
            ExitCode::from(1)
        }
    }
}

/// The loop of every node process but the plant's, from the node's declared
/// [`Ports`]: wait for the first input of tick k (real time: the next in
/// order, or the newest, by `Ports::CATCH_UP`), step the ticks it has no
/// message of on the inputs it last had, read the other inputs of the same
/// tick, step, publish, count the tick.
pub fn run_node<N>(p: &mut Process, mut node: N) -> Result<(), IpcError>
where
    N: Ports,
    N::Inputs: Subscribe,
    N::Output: Wire,
{
    let mut inputs = N::INPUTS.open(&p.ipc)?;
    let mut output = p.ipc.publisher(N::OUTPUT)?;
    p.ready()?;
    let (clock, mut k, mut held) = (p.clock(), 0, None);
    while k < clock.ticks {
        let first = N::Inputs::recv_first(p, &mut inputs, k, N::CATCH_UP)?;
        p.catch_up(&mut node, &held, k, first.tick());
        k = first.tick();
        let input = N::assemble(N::Inputs::recv_rest(p, &mut inputs, first, k)?);
        output.send(node.step(clock.tick(k), &input))?;
        held = Some(input);
        p.tick_done(k)?;
        k += 1;
    }
    Ok(())
}
