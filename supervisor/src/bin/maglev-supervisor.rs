//! The supervisor as its own process: estimate[k] in, supervision[k] out
//! (its ports: `impl runtime::Ports for Supervisor`). It also runs the
//! heartbeat watchdog over every process and publishes `health`.

use runtime::process::{self, Process};
use supervisor::SupervisorSpec;

fn main() -> std::process::ExitCode {
    process::main("supervisor", |p: &mut Process, spec: SupervisorSpec| {
        let supervisor = spec.build()?;
        p.watch_heartbeats()?;
        Ok(process::run_node(p, supervisor)?)
    })
}
