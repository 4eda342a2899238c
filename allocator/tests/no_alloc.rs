//! The allocator allocates nothing in `step` once it is built.
//!
//! `../shared/DESIGN.md`, "The node contract": a node's `step` is pure — no
//! wall clock, no I/O, no threads and no heap allocation after construction —
//! which is what lets the in-process, threaded and multi-process transports,
//! the recorder and the replay agree bit for bit and keeps the tick inside its
//! real-time budget. This test wraps the system allocator in one that counts
//! allocations and reallocations made on the calling thread while a `step` is
//! running (per-thread, so other test threads cannot pollute the count), builds
//! allocators through `Allocator::new` as `maglev_launch::sim::Nodes::new` does — the
//! paper's (in orbit, all coils: the Cholesky solve), a ground test (the
//! weight-carrying bias) and one with a failed coil (the SVD pseudo-inverse) —
//! warms them up, then requires exactly zero allocations over a few thousand
//! further steps on a moving estimate and moving wrenches from both loops,
//! through Levitate, Isolate (with and without centring authority), Capture and
//! Safe, with saturating requests and non-finite channels now and then.

use allocator::{Allocator, AllocatorFile, AllocatorInput};
use model::Params;
use msgs::{Estimate, Mode, Supervision, Wrench};
use runtime::alloc_check::{counting, CountingAllocator};
use runtime::{LockstepClock, Node};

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

/// A wrench of tick `k`: `force_n` newtons and a tenth of that in N·m, moving at `hz`.
fn wrench(k: u64, force_n: f64, hz: f64, phase: f64) -> [f64; 6] {
    let t = k as f64 / RATE_HZ;
    std::array::from_fn(|i| {
        let amp = if i < 3 { force_n } else { 0.1 * force_n };
        amp * (2.0 * std::f64::consts::PI * hz * t + phase + 0.7 * i as f64).sin()
    })
}

fn input(k: u64) -> AllocatorInput {
    let mut abs = Wrench {
        tick: k,
        filtered: wrench(k, 0.3, 5.0, 0.0),
        unfiltered: wrench(k, 0.3, 5.0, 0.1),
        ..Default::default()
    };
    if k % 211 == 3 {
        // Far beyond what ±3 A can give: the dynamic part is scaled down.
        abs.filtered = [500.0, -300.0, 200.0, 10.0, -20.0, 5.0];
    }
    if k % 389 == 7 {
        abs.filtered[2] = f64::NAN;
    }
    AllocatorInput {
        estimate: estimate(k),
        abs,
        rel: Wrench {
            tick: k,
            filtered: wrench(k, 0.05, 0.7, 1.0),
            unfiltered: wrench(k, 0.5, 0.7, 2.0),
            centring: wrench(k, 0.2, 0.7, 3.0),
            ..Default::default()
        },
        supervision: supervision(k),
    }
}

#[test]
fn allocator_step_does_not_allocate() {
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    let mut ground = Params::paper();
    ground.gravity_m_per_s2 = 9.80665;
    // The last case checks the coils, with coil 5's amplifier stuck at
    // 1 A: the check, and the allocation around what it finds, must not
    // allocate either.
    let cases = [
        ("in orbit", Params::paper(), vec![], false),
        ("on the ground", ground.clone(), vec![], false),
        ("coil 2 failed", ground.clone(), vec![2], false),
        ("coil 5 found stuck", ground, vec![], true),
    ];
    for (name, params, failed_coils, check) in cases {
        let decay = (-1.0 / (RATE_HZ * params.amplifier_time_constant_s)).exp();
        let mut alloc = Allocator::new(
            params,
            &AllocatorFile {
                failed_coils,
                coil_current_tolerance_a: if check { 0.002 } else { 0.0 },
                ..Default::default()
            },
        )
        .expect("the allocator builds");
        // The coils as a lag plant without latency, coil 5 stuck.
        let mut measured = [0.0; 8];
        let mut input = |k: u64, last: &[f64; 8]| {
            for (m, c) in measured.iter_mut().zip(last) {
                *m = c + (*m - c) * decay;
            }
            measured[4] = 1.0;
            let mut i = input(k);
            i.estimate.coil_current_a = measured;
            i.estimate.coils_tick = k.checked_sub(1).unwrap_or(msgs::NO_COMMAND);
            i
        };
        let mut last = [0.0; 8];
        for k in 0..WARM_UP {
            last = alloc.step(clock.tick(k), &input(k, &last)).current_cmd_a;
        }
        if check {
            assert_ne!(alloc.found_failed_coils() & (1 << 4), 0, "{name}");
        }
        let mut total = 0u64;
        let mut first_bad = None;
        let mut ticks_in = [0u64; 5];
        let mut saturated = 0u64;
        let mut commanded = false;
        for k in WARM_UP..WARM_UP + MEASURED {
            let input = input(k, &last);
            let tick = clock.tick(k);
            let (out, n) = counting(|| alloc.step(tick, &input));
            if n > 0 && first_bad.is_none() {
                first_bad = Some(k);
            }
            total += n;
            ticks_in[input.supervision.mode as usize] += 1;
            assert!(out
                .current_cmd_a
                .iter()
                .all(|i| i.is_finite() && i.abs() <= 3.0));
            saturated += u64::from(out.saturation_scale < 1.0);
            commanded |= out.current_cmd_a.iter().any(|i| i.abs() > 1e-3);
            last = out.current_cmd_a;
        }
        assert_eq!(
            total, 0,
            "Allocator::step ({name}) allocated {total} times over {MEASURED} steps \
             (first at tick {first_bad:?})"
        );
        for mode in [Mode::Levitate, Mode::Isolate, Mode::Capture, Mode::Safe] {
            assert!(ticks_in[mode as usize] > 0, "{mode:?} not exercised");
        }
        assert!(saturated > 0, "{name}: saturation not exercised");
        assert!(commanded, "{name}: no current commanded");
    }
}
