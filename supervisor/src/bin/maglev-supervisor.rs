//! The supervisor as its own process: estimate[k] in, supervision[k] out. It
//! also runs the heartbeat watchdog over every process and publishes `health`.

use msgs::{topic, Estimate, Supervision};
use runtime::ipc::Delivery;
use runtime::process::{self, Process};
use runtime::Node;
use supervisor::SupervisorSpec;

fn main() -> std::process::ExitCode {
    process::main("supervisor", |p: &mut Process, spec: SupervisorSpec| {
        let mut supervisor = spec.build()?;
        let mut estimate = p.ipc.subscriber::<Estimate>(topic::ESTIMATE)?;
        let mut supervision = p
            .ipc
            .publisher::<Supervision>(topic::SUPERVISION, Delivery::Wait)?;
        p.watch_heartbeats()?;
        p.ready()?;
        for tick in p.ticks() {
            let e = p.recv(&mut estimate, tick.index)?;
            supervision.send(supervisor.step(tick, &e))?;
            p.tick_done()?;
        }
        Ok(())
    })
}
