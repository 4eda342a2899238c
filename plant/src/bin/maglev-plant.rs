//! The plant as its own process: coils[k] in; sensors[k+1] and truth[k+1] out.
//!
//! Lockstep: the plant is the clock. It publishes sensors[0] on `go`, and
//! sensors[k+1] only once coils[k] has come back.
//!
//! Real time: the wall clock is. At the start of tick k+1 the plant takes the
//! newest coils it has — coils[k] if the loop answered within the period,
//! else an older one, and that is a deadline miss — integrates [k, k+1) and
//! publishes sensors[k+1], whatever the loop is doing. A reader too slow to
//! take sensors loses them (counted as overflows), as it would on hardware.

use msgs::{port, Coils};
use plant::PlantSpec;
use runtime::ipc::mono_ns;
use runtime::process::{self, Process};
use runtime::Node;

fn main() -> std::process::ExitCode {
    process::main("plant", |p: &mut Process, spec: PlantSpec| {
        let mut plant = spec.build()?;
        let mut coils = p.ipc.subscriber(port::COILS)?;
        let mut sensors = p.ipc.publisher(port::SENSORS)?;
        let mut truth = p.ipc.publisher(port::TRUTH)?;
        // Sensors out to coils back: the loop's whole latency, as the plant sees it.
        let end_to_end = p.ipc.latency_log("sensors-to-coils");
        p.ready()?;
        let clock = p.clock();
        let realtime = p.realtime();
        if realtime {
            p.sleep_until_tick(0)?;
        }
        let first = plant.initial_output();
        let mut sensors_sent_ns = sensors.send(first.sensors)?;
        truth.send(first.truth)?;
        // Real time, before the loop's first answer: the currents flowing at t = 0.
        let mut applied = Coils {
            tick: msgs::INITIAL_COILS_TICK,
            current_cmd_a: spec.initial_current_a,
            ..Default::default()
        };
        for tick in clock.iter() {
            let k = tick.index;
            if realtime {
                p.sleep_until_tick(k + 1)?;
                match coils.newest()? {
                    Some(c) => {
                        if c.tick == k {
                            if let Some(log) = &end_to_end {
                                log.record_ns(coils.last_stamp().sent_mono_ns - sensors_sent_ns);
                            }
                        } else {
                            p.miss(k);
                        }
                        applied = c;
                    }
                    None => p.miss(k),
                }
            } else {
                applied = p.recv(&mut coils, k)?;
                if let Some(log) = &end_to_end {
                    log.record_ns(mono_ns().saturating_sub(sensors_sent_ns));
                }
            }
            if realtime {
                p.trace_step(k, &[applied.tick])?;
            }
            let out = plant.step(tick, &applied);
            if k + 1 < clock.ticks {
                sensors_sent_ns = sensors.send(out.sensors)?;
                truth.send(out.truth)?;
            }
            if realtime {
                // The plant's own misses are the loop's late answers, counted above.
                p.housekeeping()?;
            } else {
                p.tick_done(k)?;
            }
        }
        Ok(())
    })
}
