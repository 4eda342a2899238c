//! One `Supervisor::step` (gap use at all eight coils, mode logic) in Isolate
//! with the paper's limits, on a moving estimate.
//! `cargo bench -p supervisor --bench step`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use model::Params;
use msgs::{Estimate, Mode};
use runtime::{LockstepClock, Node};
use supervisor::{Supervisor, SupervisorFile};

const RATE_HZ: f64 = 5000.0;

/// One second of estimates: a few tenths of a millimetre (milliradian) of motion.
fn inputs() -> Vec<Estimate> {
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let amp = |i: usize| if i < 3 { 3e-4 } else { 2e-4 };
    (0..RATE_HZ as u64)
        .map(|k| {
            let t = k as f64 / RATE_HZ;
            Estimate {
                tick: k,
                rel_pose: std::array::from_fn(|i| amp(i) * (w * t + 0.9 * i as f64).sin()),
                rel_vel: std::array::from_fn(|i| amp(i) * w * (w * t + 0.9 * i as f64).cos()),
                valid: 1,
                ..Default::default()
            }
        })
        .collect()
}

fn step(c: &mut Criterion) {
    let inputs = inputs();
    // `[supervisor]` of config/paper.toml, without the start-up Levitate.
    let cfg = SupervisorFile {
        levitate_s: 0.0,
        ..SupervisorFile::paper()
    };
    let mut sup = Supervisor::new(Params::paper(), cfg, true, RATE_HZ).expect("builds");
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    assert_eq!(sup.step(clock.tick(0), &inputs[0]).mode, Mode::Isolate);
    let mut k = 1u64;
    c.bench_function("supervisor/step", |b| {
        b.iter(|| {
            let input = &inputs[(k % inputs.len() as u64) as usize];
            let out = sup.step(black_box(clock.tick(k)), black_box(input));
            k += 1;
            black_box(out)
        })
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
