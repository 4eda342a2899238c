//! The plant as its own process: coils[k] in; sensors[k+1] and truth[k+1] out.
//! It is the lockstep clock: it publishes sensors[0] on `go`, and sensors[k+1]
//! only once coils[k] has come back.

use msgs::{topic, Coils, Sensors, Truth};
use plant::PlantSpec;
use runtime::ipc::Delivery;
use runtime::process::{self, Process};
use runtime::Node;

fn main() -> std::process::ExitCode {
    process::main("plant", |p: &mut Process, spec: PlantSpec| {
        let mut plant = spec.build()?;
        let mut coils = p.ipc.subscriber::<Coils>(topic::COILS)?;
        let mut sensors = p.ipc.publisher::<Sensors>(topic::SENSORS, Delivery::Wait)?;
        let mut truth = p.ipc.publisher::<Truth>(topic::TRUTH, Delivery::Wait)?;
        // Sensors out to coils back: the loop's whole latency, as the plant sees it.
        let end_to_end = p.ipc.latency_log("sensors-to-coils");
        p.ready()?;
        let ticks = p.clock().ticks;
        let first = plant.initial_output();
        let mut sensors_sent_ns = sensors.send(first.sensors)?;
        truth.send(first.truth)?;
        for tick in p.ticks() {
            let c = p.recv(&mut coils, tick.index)?;
            if let Some(log) = &end_to_end {
                log.record_ns(runtime::ipc::mono_ns().saturating_sub(sensors_sent_ns));
            }
            let out = plant.step(tick, &c);
            if tick.index + 1 < ticks {
                sensors_sent_ns = sensors.send(out.sensors)?;
                truth.send(out.truth)?;
            }
            p.tick_done()?;
        }
        Ok(())
    })
}
