//! One `ControllerAbs::step` (crossover filters, model terms, six sliding
//! laws with the power reaching term) in Isolate on a moving estimate.
//! `cargo bench -p controller-abs --bench step`.

use controller_abs::{AbsInput, ControllerAbs};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use model::Params;
use msgs::Estimate;
use runtime::{LockstepClock, Node};
use smc::ControlFile;

const RATE_HZ: f64 = 5000.0;

/// One second of estimates: the platform moving a few tenths of a millimetre
/// (milliradian) at 0.7 Hz, accelerating by a few cm/s² at 5 Hz.
fn inputs() -> Vec<AbsInput> {
    use std::f64::consts::PI;
    let (w, wb) = (2.0 * PI * 0.7, 2.0 * PI * 5.0);
    let amp = |i: usize| if i < 3 { 3e-4 } else { 5e-4 };
    (0..RATE_HZ as u64)
        .map(|k| {
            let t = k as f64 / RATE_HZ;
            let ph = |i: usize| w * t + 0.9 * i as f64;
            let phb = |i: usize| wb * t + 0.6 * i as f64;
            AbsInput::isolating_with(Estimate {
                tick: k,
                rel_pose: std::array::from_fn(|i| amp(i) * ph(i).sin()),
                rel_vel: std::array::from_fn(|i| amp(i) * w * ph(i).cos()),
                platform_acc: std::array::from_fn(|i| 0.02 * phb(i).sin()),
                base_acc: std::array::from_fn(|i| 0.5 * (phb(i) + 1.0).sin()),
                valid: 1,
                ..Default::default()
            })
        })
        .collect()
}

fn step(c: &mut Criterion) {
    let inputs = inputs();
    let mut ctl = ControllerAbs::new(Params::paper(), &ControlFile::paper());
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    let mut k = 0u64;
    c.bench_function("controller-abs/step", |b| {
        b.iter(|| {
            let input = &inputs[(k % inputs.len() as u64) as usize];
            let out = ctl.step(black_box(clock.tick(k)), black_box(input));
            k += 1;
            black_box(out)
        })
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
