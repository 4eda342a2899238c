//! The supervisor allocates nothing in `step` once it is built.
//!
//! `../shared/DESIGN.md`, "The node contract": a node's `step` is pure — no
//! wall clock, no I/O, no threads and no heap allocation after construction —
//! which is what lets the in-process, threaded and multi-process transports,
//! the recorder and the replay agree bit for bit and keeps the tick inside its
//! real-time budget. This test wraps the system allocator in one that counts
//! allocations and reallocations made on the calling thread while a `step` is
//! running (per-thread, so other test threads cannot pollute the count), builds
//! the supervisor through `Supervisor::new` with the paper's `[supervisor]` as
//! `maglev_launch::sim::Nodes::new` does (and once with control off), warms it up,
//! then requires exactly zero allocations over a few thousand further steps on
//! a moving estimate that walks it through every mode: Levitate, Isolate,
//! the soft zone, Capture with its hysteresis, a collision, invalid estimates
//! to Safe (and a non-finite pose), back to Levitate and Isolate; Idle.

use model::Params;
use msgs::{Estimate, Mode};
use runtime::alloc_check::{counting, CountingAllocator};
use runtime::{LockstepClock, Node};
use supervisor::{Supervisor, SupervisorFile};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const RATE_HZ: f64 = 5000.0;
const WARM_UP: u64 = 10;
const MEASURED: u64 = 4500;

/// The estimate of tick `k`: a few tenths of a millimetre (milliradian) of
/// motion about an offset along x that the schedule moves through the gap.
fn estimate(k: u64) -> Estimate {
    let t = k as f64 / RATE_HZ;
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let x_mm = match k {
        1500..1800 => 3.6, // soft zone: centring takes ~half the authority
        1800..1900 => 4.5, // beyond the hard limit: Capture
        1900..2100 => 1.1, // above the release limit: still Capture
        2500..2530 => 5.2, // contact: counted as collisions
        _ => 0.0,
    };
    let amp = |i: usize| if i < 3 { 3e-4 } else { 2e-4 };
    let mut e = Estimate {
        tick: k,
        rel_pose: std::array::from_fn(|i| amp(i) * (w * t + 0.9 * i as f64).sin()),
        rel_vel: std::array::from_fn(|i| amp(i) * w * (w * t + 0.9 * i as f64).cos()),
        valid: 1,
        ..Default::default()
    };
    e.rel_pose[0] += x_mm * 1e-3;
    match k {
        // Invalid for longer than invalid_ticks_to_safe: Safe.
        2700..2750 => e.valid = 0,
        2750..2760 => e.rel_pose[2] = f64::NAN,
        _ => {}
    }
    e
}

#[test]
fn supervisor_step_does_not_allocate() {
    // `[supervisor]` of config/paper.toml.
    let cfg = SupervisorFile::paper();
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    for control_on in [true, false] {
        let mut sup = Supervisor::new(Params::paper(), cfg.clone(), control_on, RATE_HZ)
            .expect("the supervisor builds");
        for k in 0..WARM_UP {
            sup.step(clock.tick(k), &estimate(k));
        }
        let mut total = 0u64;
        let mut first_bad = None;
        let mut ticks_in = [0u64; 5];
        let mut soft_zone = false;
        let mut last = None;
        for k in WARM_UP..WARM_UP + MEASURED {
            let input = estimate(k);
            let tick = clock.tick(k);
            let (out, n) = counting(|| sup.step(tick, &input));
            if n > 0 && first_bad.is_none() {
                first_bad = Some(k);
            }
            total += n;
            ticks_in[out.mode as usize] += 1;
            soft_zone |= out.mode == Mode::Isolate && out.centring_weight > 0.0;
            assert!(out.max_gap_fraction.is_finite());
            last = Some(out);
        }
        assert_eq!(
            total, 0,
            "Supervisor::step (control on: {control_on}) allocated {total} times over \
             {MEASURED} steps (first at tick {first_bad:?})"
        );
        let last = last.unwrap();
        if control_on {
            for mode in [Mode::Levitate, Mode::Isolate, Mode::Capture, Mode::Safe] {
                assert!(ticks_in[mode as usize] > 0, "{mode:?} not exercised");
            }
            assert!(soft_zone, "the soft zone was not exercised");
            assert_eq!(last.mode, Mode::Isolate);
        } else {
            assert_eq!(ticks_in[Mode::Idle as usize], MEASURED);
        }
        assert!(last.collision_ticks >= 30, "{}", last.collision_ticks);
    }
}
