//! One full control tick of all nodes (plant with its sub-steps, estimator,
//! both controllers, supervisor, allocator), in one thread, on the table2
//! scenario with sensor noise on. `cargo bench -p maglev --bench tick`.

use criterion::{criterion_group, criterion_main, Criterion};
use maglev_launch::config::{Loaded, Source};
use maglev_launch::sim::{ClosedLoop, RunOptions};

fn tick(c: &mut Criterion) {
    let cfg = Loaded::load(
        &Source::paper(),
        &Source::scenario("table2").unwrap(),
        &["duration_s=1000".into()],
    )
    .expect("table2 loads");
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    let mut sim = ClosedLoop::new(&cfg, opts).expect("builds");
    let clock = sim.clock;
    let mut k = 0u64;
    c.bench_function("closed_loop_tick_5khz", |b| {
        b.iter(|| {
            let r = sim.step(clock.tick(k)).expect("lockstep");
            k += 1;
            criterion::black_box(r.coils.current_cmd_a[0])
        })
    });
}

criterion_group!(benches, tick);
criterion_main!(benches);
