//! The threads transport: each of the six nodes in its own thread, every topic
//! a bounded crossbeam channel per reader, lockstep by the data flow itself —
//! a node computes tick k once it has received every input of tick k, and
//! checks that each carries k. The same nodes as `sim::ClosedLoop` (built by
//! `sim::Nodes::new`), so the same bits on every tick (test
//! `threads_give_the_same_bits_as_one_thread`).

use controller_abs::AbsInput;
use crossbeam_channel::{bounded, Receiver, Sender};
use msgs::{Coils, Estimate, Sensors, Stamped, Supervision, Truth, Wrench};
use runtime::{Node, Tick};
use smc::LoopInput;

use crate::config::Loaded;
use crate::sim::{Nodes, RunOptions, TickRecord};

/// Messages a node may queue ahead of its slowest reader. Lockstep needs 1;
/// a little slack lets the threads overlap without ever dropping anything
/// (a full channel blocks the sender).
const DEPTH: usize = 4;

fn recv<T: Stamped>(rx: &Receiver<T>, topic: &'static str, k: u64) -> anyhow::Result<T> {
    let m = rx
        .recv()
        .map_err(|_| anyhow::anyhow!("topic {topic}: its publisher stopped before tick {k}"))?;
    if m.tick() != k {
        anyhow::bail!("topic {topic}: expected tick {k}, got tick {}", m.tick());
    }
    Ok(m)
}

fn send<T>(tx: &Sender<T>, m: T, topic: &'static str) -> anyhow::Result<()> {
    tx.send(m)
        .map_err(|_| anyhow::anyhow!("topic {topic}: its reader stopped"))
}

/// Run every tick with one thread per node, handing each tick's record to
/// `observe` on the calling thread.
pub fn run_threads(
    cfg: &Loaded,
    opts: RunOptions,
    mut observe: impl FnMut(&TickRecord),
) -> anyhow::Result<()> {
    let Nodes {
        clock,
        mut plant,
        mut estimator,
        mut controller_abs,
        mut controller_rel,
        mut supervisor,
        mut allocator,
    } = Nodes::new(cfg, opts)?;
    let ticks = clock.ticks;
    let tick = move |k: u64| -> Tick { clock.tick(k) };

    // One channel per (topic, reader).
    let (sens_est_tx, sens_est_rx) = bounded::<Sensors>(DEPTH);
    let (est_sup_tx, est_sup_rx) = bounded::<Estimate>(DEPTH);
    let (est_abs_tx, est_abs_rx) = bounded::<Estimate>(DEPTH);
    let (est_rel_tx, est_rel_rx) = bounded::<Estimate>(DEPTH);
    let (est_all_tx, est_all_rx) = bounded::<Estimate>(DEPTH);
    let (sup_abs_tx, sup_abs_rx) = bounded::<Supervision>(DEPTH);
    let (sup_rel_tx, sup_rel_rx) = bounded::<Supervision>(DEPTH);
    let (sup_all_tx, sup_all_rx) = bounded::<Supervision>(DEPTH);
    let (abs_all_tx, abs_all_rx) = bounded::<Wrench>(DEPTH);
    let (rel_all_tx, rel_all_rx) = bounded::<Wrench>(DEPTH);
    let (coils_plant_tx, coils_plant_rx) = bounded::<Coils>(DEPTH);
    // The observer reads every topic too.
    let (rec_sens_tx, rec_sens_rx) = bounded::<Sensors>(DEPTH);
    let (rec_truth_tx, rec_truth_rx) = bounded::<Truth>(DEPTH);
    let (rec_est_tx, rec_est_rx) = bounded::<Estimate>(DEPTH);
    let (rec_abs_tx, rec_abs_rx) = bounded::<Wrench>(DEPTH);
    let (rec_rel_tx, rec_rel_rx) = bounded::<Wrench>(DEPTH);
    let (rec_sup_tx, rec_sup_rx) = bounded::<Supervision>(DEPTH);
    let (rec_coils_tx, rec_coils_rx) = bounded::<Coils>(DEPTH);

    std::thread::scope(|s| -> anyhow::Result<()> {
        let plant_t = s.spawn(move || -> anyhow::Result<()> {
            let first = plant.initial_output();
            send(&sens_est_tx, first.sensors, "sensors")?;
            send(&rec_sens_tx, first.sensors, "sensors")?;
            send(&rec_truth_tx, first.truth, "truth")?;
            for k in 0..ticks {
                let coils = recv(&coils_plant_rx, "coils", k)?;
                let out = plant.step(tick(k), &coils);
                if k + 1 < ticks {
                    send(&sens_est_tx, out.sensors, "sensors")?;
                    send(&rec_sens_tx, out.sensors, "sensors")?;
                    send(&rec_truth_tx, out.truth, "truth")?;
                }
            }
            Ok(())
        });
        let est_t = s.spawn(move || -> anyhow::Result<()> {
            for k in 0..ticks {
                let e = estimator.step(tick(k), &recv(&sens_est_rx, "sensors", k)?);
                for tx in [
                    &est_sup_tx,
                    &est_abs_tx,
                    &est_rel_tx,
                    &est_all_tx,
                    &rec_est_tx,
                ] {
                    send(tx, e, "estimate")?;
                }
            }
            Ok(())
        });
        let sup_t = s.spawn(move || -> anyhow::Result<()> {
            for k in 0..ticks {
                let p = supervisor.step(tick(k), &recv(&est_sup_rx, "estimate", k)?);
                for tx in [&sup_abs_tx, &sup_rel_tx, &sup_all_tx, &rec_sup_tx] {
                    send(tx, p, "supervision")?;
                }
            }
            Ok(())
        });
        let abs_t = s.spawn(move || -> anyhow::Result<()> {
            for k in 0..ticks {
                let input = AbsInput {
                    estimate: recv(&est_abs_rx, "estimate", k)?,
                    supervision: recv(&sup_abs_rx, "supervision", k)?,
                };
                let w = controller_abs.step(tick(k), &input);
                send(&abs_all_tx, w, "wrench/abs")?;
                send(&rec_abs_tx, w, "wrench/abs")?;
            }
            Ok(())
        });
        let rel_t = s.spawn(move || -> anyhow::Result<()> {
            for k in 0..ticks {
                let input = LoopInput {
                    estimate: recv(&est_rel_rx, "estimate", k)?,
                    supervision: recv(&sup_rel_rx, "supervision", k)?,
                };
                let w = controller_rel.step(tick(k), &input);
                send(&rel_all_tx, w, "wrench/rel")?;
                send(&rec_rel_tx, w, "wrench/rel")?;
            }
            Ok(())
        });
        let all_t = s.spawn(move || -> anyhow::Result<()> {
            for k in 0..ticks {
                let input = allocator::AllocatorInput {
                    estimate: recv(&est_all_rx, "estimate", k)?,
                    abs: recv(&abs_all_rx, "wrench/abs", k)?,
                    rel: recv(&rel_all_rx, "wrench/rel", k)?,
                    supervision: recv(&sup_all_rx, "supervision", k)?,
                };
                let c = allocator.step(tick(k), &input);
                send(&coils_plant_tx, c, "coils")?;
                send(&rec_coils_tx, c, "coils")?;
            }
            Ok(())
        });
        // The observer, on this thread: one record per tick, in tick order.
        let mut observed = Ok(());
        for k in 0..ticks {
            let rec = (|| -> anyhow::Result<TickRecord> {
                Ok(TickRecord {
                    sensors: recv(&rec_sens_rx, "sensors", k)?,
                    truth: recv(&rec_truth_rx, "truth", k)?,
                    estimate: recv(&rec_est_rx, "estimate", k)?,
                    wrench_abs: recv(&rec_abs_rx, "wrench/abs", k)?,
                    wrench_rel: recv(&rec_rel_rx, "wrench/rel", k)?,
                    supervision: recv(&rec_sup_rx, "supervision", k)?,
                    coils: recv(&rec_coils_rx, "coils", k)?,
                })
            })();
            match rec {
                Ok(r) => observe(&r),
                Err(e) => {
                    observed = Err(e);
                    break;
                }
            }
        }
        // Stop reading so a node blocked on a full channel sees it closed.
        drop((
            rec_sens_rx,
            rec_truth_rx,
            rec_est_rx,
            rec_abs_rx,
            rec_rel_rx,
            rec_sup_rx,
            rec_coils_rx,
        ));
        let mut first_error = observed.err();
        for (name, h) in [
            ("plant", plant_t),
            ("estimator", est_t),
            ("supervisor", sup_t),
            ("controller-abs", abs_t),
            ("controller-rel", rel_t),
            ("allocator", all_t),
        ] {
            let r = h
                .join()
                .map_err(|_| anyhow::anyhow!("thread {name} panicked"))
                .and_then(|r| r.map_err(|e| e.context(format!("thread {name}"))));
            if let (Err(e), None) = (r, &first_error) {
                first_error = Some(e);
            }
        }
        match first_error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    })
}
