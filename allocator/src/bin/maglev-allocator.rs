//! The allocator as its own process: estimate[k], wrench/abs[k], wrench/rel[k]
//! and supervision[k] in; coils[k] out, which closes the loop at the plant.

use allocator::{AllocatorInput, AllocatorSpec};
use msgs::port;
use runtime::process::{self, Process};
use runtime::Node;

fn main() -> std::process::ExitCode {
    process::main("allocator", |p: &mut Process, spec: AllocatorSpec| {
        let mut allocator = spec.build()?;
        let mut estimate = p.ipc.subscriber(port::ESTIMATE)?;
        let mut abs = p.ipc.subscriber(port::WRENCH_ABS)?;
        let mut rel = p.ipc.subscriber(port::WRENCH_REL)?;
        let mut supervision = p.ipc.subscriber(port::SUPERVISION)?;
        let mut coils = p.ipc.publisher(port::COILS)?;
        p.ready()?;
        let (clock, mut k, mut held) = (p.clock(), 0, None);
        while k < clock.ticks {
            // The wrenches come last (they wait for the supervision, which
            // waits for the estimate): wait for them first, and the others
            // are there already — fewer wake-ups, the same inputs.
            let abs = p.recv_next(&mut abs, k)?;
            p.catch_up(&mut allocator, &held, k, abs.tick);
            k = abs.tick;
            let rel = p.recv_also(&mut rel, k)?;
            let input = AllocatorInput {
                estimate: p.recv_also(&mut estimate, k)?,
                abs,
                rel,
                supervision: p.recv_also(&mut supervision, k)?,
            };
            coils.send(allocator.step(clock.tick(k), &input))?;
            held = Some(input);
            p.tick_done(k)?;
            k += 1;
        }
        Ok(())
    })
}
