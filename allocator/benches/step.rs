//! One `Allocator::step` (blend, effectiveness matrix at the estimated
//! attitude, minimum-norm Cholesky solve, saturation scaling) in Isolate with
//! the paper's parameters, on a moving estimate and moving wrenches.
//! `cargo bench -p allocator --bench step`.

use allocator::{Allocator, AllocatorFile, AllocatorInput};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use model::Params;
use msgs::{Estimate, Mode, Supervision, Wrench};
use runtime::{LockstepClock, Node};

const RATE_HZ: f64 = 5000.0;

/// A wrench of tick `k`: `force_n` newtons and a tenth of that in N·m, moving at `hz`.
fn wrench(k: u64, force_n: f64, hz: f64, phase: f64) -> [f64; 6] {
    let t = k as f64 / RATE_HZ;
    std::array::from_fn(|i| {
        let amp = if i < 3 { force_n } else { 0.1 * force_n };
        amp * (2.0 * std::f64::consts::PI * hz * t + phase + 0.7 * i as f64).sin()
    })
}

/// One second of inputs: the platform a few tenths of a millimetre
/// (milliradian) off centre, both loops asking for a fraction of a newton.
fn inputs() -> Vec<AllocatorInput> {
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let amp = |i: usize| if i < 3 { 3e-4 } else { 5e-4 };
    (0..RATE_HZ as u64)
        .map(|k| {
            let t = k as f64 / RATE_HZ;
            AllocatorInput {
                estimate: Estimate {
                    tick: k,
                    rel_pose: std::array::from_fn(|i| amp(i) * (w * t + 0.9 * i as f64).sin()),
                    valid: 1,
                    ..Default::default()
                },
                abs: Wrench {
                    tick: k,
                    filtered: wrench(k, 0.3, 5.0, 0.0),
                    ..Default::default()
                },
                rel: Wrench {
                    tick: k,
                    filtered: wrench(k, 0.05, 0.7, 1.0),
                    unfiltered: wrench(k, 0.5, 0.7, 2.0),
                    centring: wrench(k, 0.2, 0.7, 3.0),
                    ..Default::default()
                },
                supervision: Supervision {
                    tick: k,
                    mode: Mode::Isolate,
                    ..Default::default()
                },
            }
        })
        .collect()
}

fn step(c: &mut Criterion) {
    let inputs = inputs();
    let mut alloc = Allocator::new(
        Params::paper(),
        // The coil check on, as `config/paper.toml` has it.
        &AllocatorFile {
            coil_current_tolerance_a: 0.002,
            ..Default::default()
        },
    )
    .expect("builds");
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    let mut k = 0u64;
    c.bench_function("allocator/step", |b| {
        b.iter(|| {
            let input = &inputs[(k % inputs.len() as u64) as usize];
            let out = alloc.step(black_box(clock.tick(k)), black_box(input));
            k += 1;
            black_box(out)
        })
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
