//! The supervisor as its own process: estimate[k] in, supervision[k] out. It
//! also runs the heartbeat watchdog over every process and publishes `health`.

use msgs::port;
use runtime::process::{self, Process};
use runtime::Node;
use supervisor::SupervisorSpec;

fn main() -> std::process::ExitCode {
    process::main("supervisor", |p: &mut Process, spec: SupervisorSpec| {
        let mut supervisor = spec.build()?;
        let mut estimate = p.ipc.subscriber(port::ESTIMATE)?;
        let mut supervision = p.ipc.publisher(port::SUPERVISION)?;
        p.watch_heartbeats()?;
        p.ready()?;
        let (clock, mut k, mut held) = (p.clock(), 0, None);
        while k < clock.ticks {
            let e = p.recv_next(&mut estimate, k)?;
            p.catch_up(&mut supervisor, &held, k, e.tick);
            k = e.tick;
            supervision.send(supervisor.step(clock.tick(k), &e))?;
            held = Some(e);
            p.tick_done(k)?;
            k += 1;
        }
        Ok(())
    })
}
