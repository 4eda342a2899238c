//! The estimator as its own process: sensors[k] in, estimate[k] out.

use estimator::EstimatorSpec;
use msgs::port;
use runtime::process::{self, Process};
use runtime::Node;

fn main() -> std::process::ExitCode {
    process::main("estimator", |p: &mut Process, spec: EstimatorSpec| {
        let mut estimator = spec.build()?;
        let mut sensors = p.ipc.subscriber(port::SENSORS)?;
        let mut estimate = p.ipc.publisher(port::ESTIMATE)?;
        p.ready()?;
        let (clock, mut k, mut held) = (p.clock(), 0, None);
        while k < clock.ticks {
            let s = p.recv_next(&mut sensors, k)?;
            p.catch_up(&mut estimator, &held, k, s.tick);
            k = s.tick;
            estimate.send(estimator.step(clock.tick(k), &s))?;
            held = Some(s);
            p.tick_done(k)?;
            k += 1;
        }
        Ok(())
    })
}
