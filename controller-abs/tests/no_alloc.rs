//! The absolute controller allocates nothing in `step` once it is built.
//!
//! `../shared/DESIGN.md`, "The node contract": a node's `step` is pure — no
//! wall clock, no I/O, no threads and no heap allocation after construction —
//! which is what lets the in-process, threaded and multi-process transports,
//! the recorder and the replay agree bit for bit and keeps the tick inside its
//! real-time budget. This test wraps the system allocator in one that counts
//! allocations and reallocations made on the calling thread while a `step` is
//! running (per-thread, so other test threads cannot pollute the count), builds
//! the controller through `ControllerAbs::new` with the paper's `[control]`
//! as `maglev_launch::sim::Nodes::new` does, warms it up, then requires exactly zero
//! allocations over a few thousand further steps on a moving estimate (small
//! nonzero poses, velocities and accelerations, the power reaching law
//! active), through Levitate, Isolate (with and without centring authority),
//! Capture (re-anchoring) and Safe, with a non-finite channel now and then.

use controller_abs::{AbsInput, ControllerAbs};
use model::Params;
use msgs::{Estimate, Mode, Supervision};
use runtime::alloc_check::{counting, CountingAllocator};
use runtime::{LockstepClock, Node};
use smc::ControlFile;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const RATE_HZ: f64 = 5000.0;
const WARM_UP: u64 = 10;
const MEASURED: u64 = 3000;

/// The estimate of tick `k`: the platform moving a few tenths of a millimetre
/// (milliradian) about the centre at 0.7 Hz, accelerating by a few cm/s² at
/// 5 Hz, on a base shaking at 5 Hz; a non-finite channel now and then.
fn estimate(k: u64) -> Estimate {
    use std::f64::consts::PI;
    let t = k as f64 / RATE_HZ;
    let (w, wb) = (2.0 * PI * 0.7, 2.0 * PI * 5.0);
    let amp = |i: usize| if i < 3 { 3e-4 } else { 5e-4 };
    let ph = |i: usize| w * t + 0.9 * i as f64;
    let phb = |i: usize| wb * t + 0.6 * i as f64;
    let mut e = Estimate {
        tick: k,
        rel_pose: std::array::from_fn(|i| amp(i) * ph(i).sin()),
        rel_vel: std::array::from_fn(|i| amp(i) * w * ph(i).cos()),
        platform_acc: std::array::from_fn(|i| 0.02 * phb(i).sin()),
        base_acc: std::array::from_fn(|i| 0.5 * (phb(i) + 1.0).sin()),
        abs_vel: std::array::from_fn(|i| -0.02 / wb * phb(i).cos()),
        abs_disp: std::array::from_fn(|i| -0.02 / (wb * wb) * phb(i).sin()),
        valid: 1,
        rejected_channels: 0,
        ..Default::default()
    };
    if k % 777 == 5 {
        e.rel_pose[1] = f64::NAN;
        e.platform_acc[4] = f64::INFINITY;
        e.valid = 0;
        e.rejected_channels = 1 << 10;
    }
    e
}

/// The supervision of tick `k`: Levitate, then Isolate (first with the
/// nominal blend alone, then with the centring law taking authority between
/// the soft and the hard gap limit), a Capture, Isolate again, a short Safe.
fn supervision(k: u64) -> Supervision {
    let (mode, capture_weight, centring_weight) = match k {
        0..200 => (Mode::Levitate, 1.0, 0.0),
        200..1200 => (Mode::Isolate, 0.0, 0.0),
        1200..1500 => (Mode::Isolate, 0.0, (k - 1200) as f64 / 300.0),
        1500..1800 => (Mode::Capture, 1.0, 0.0),
        2500..2520 => (Mode::Safe, 0.0, 0.0),
        _ => (Mode::Isolate, 0.0, 0.0),
    };
    Supervision {
        tick: k,
        mode,
        capture_weight,
        centring_weight,
        max_gap_fraction: 0.1 + 0.8 * capture_weight.max(centring_weight),
        gap_fraction: [0.1 + 0.8 * capture_weight.max(centring_weight); 8],
        collision_ticks: 0,
    }
}

#[test]
fn controller_abs_step_does_not_allocate() {
    let mut ctl = ControllerAbs::new(Params::paper(), &ControlFile::paper());
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    let input = |k: u64| AbsInput {
        estimate: estimate(k),
        supervision: supervision(k),
    };
    for k in 0..WARM_UP {
        ctl.step(clock.tick(k), &input(k));
    }
    let mut total = 0u64;
    let mut first_bad = None;
    let mut ticks_in = [0u64; 5];
    let mut pushed_in_isolate = false;
    for k in WARM_UP..WARM_UP + MEASURED {
        let input = input(k);
        let tick = clock.tick(k);
        let (w, n) = counting(|| ctl.step(tick, &input));
        if n > 0 && first_bad.is_none() {
            first_bad = Some(k);
        }
        total += n;
        ticks_in[input.supervision.mode as usize] += 1;
        assert!(w
            .filtered
            .iter()
            .chain(&w.unfiltered)
            .chain(&w.sliding)
            .all(|v| v.is_finite()));
        pushed_in_isolate |= input.isolating() && w.filtered.iter().any(|v| v.abs() > 1e-3);
    }
    assert_eq!(
        total, 0,
        "ControllerAbs::step allocated {total} times over {MEASURED} steps \
         (first at tick {first_bad:?})"
    );
    for mode in [Mode::Levitate, Mode::Isolate, Mode::Capture, Mode::Safe] {
        assert!(ticks_in[mode as usize] > 0, "{mode:?} not exercised");
    }
    assert!(pushed_in_isolate, "the loop never acted");
}
