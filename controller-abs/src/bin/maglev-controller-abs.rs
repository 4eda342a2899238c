//! The absolute loop as its own process: estimate[k] and supervision[k] in,
//! wrench/abs[k] out.

use controller_abs::{AbsInput, ControllerAbs};
use msgs::port;
use runtime::process::{self, Process};
use runtime::Node;
use smc::ControllerSpec;

fn main() -> std::process::ExitCode {
    process::main("controller-abs", |p: &mut Process, spec: ControllerSpec| {
        let mut controller = ControllerAbs::from_spec(&spec)?;
        let mut estimate = p.ipc.subscriber(port::ESTIMATE)?;
        let mut supervision = p.ipc.subscriber(port::SUPERVISION)?;
        let mut wrench = p.ipc.publisher(port::WRENCH_ABS)?;
        p.ready()?;
        let (clock, mut k, mut held) = (p.clock(), 0, None);
        while k < clock.ticks {
            // supervision[k] comes after estimate[k]: wait for it first.
            let supervision = p.recv_next(&mut supervision, k)?;
            p.catch_up(&mut controller, &held, k, supervision.tick);
            k = supervision.tick;
            let input = AbsInput {
                estimate: p.recv_also(&mut estimate, k)?,
                supervision,
            };
            wrench.send(controller.step(clock.tick(k), &input))?;
            held = Some(input);
            p.tick_done(k)?;
            k += 1;
        }
        Ok(())
    })
}
