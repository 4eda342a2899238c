//! The estimator as its own process: sensors[k] in, estimate[k] out.

use estimator::EstimatorSpec;
use msgs::{topic, Estimate, Sensors};
use runtime::ipc::Delivery;
use runtime::process::{self, Process};
use runtime::Node;

fn main() -> std::process::ExitCode {
    process::main("estimator", |p: &mut Process, spec: EstimatorSpec| {
        let mut estimator = spec.build()?;
        let mut sensors = p.ipc.subscriber::<Sensors>(topic::SENSORS)?;
        let mut estimate = p
            .ipc
            .publisher::<Estimate>(topic::ESTIMATE, Delivery::Wait)?;
        p.ready()?;
        for tick in p.ticks() {
            let s = p.recv(&mut sensors, tick.index)?;
            estimate.send(estimator.step(tick, &s))?;
            p.tick_done()?;
        }
        Ok(())
    })
}
