//! One `Plant::step` (RK4 with the paper's single sub-step, amplifier lag,
//! cables, sensor sampling with noise on) under Table 2's six-DOF base
//! vibration with moving coil commands. `cargo bench -p plant --bench step`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use model::sensors::SensorGeometry;
use model::Params;
use msgs::Coils;
use plant::{Excitation, Plant, PlantSetup, SensorNoiseFile};
use runtime::{LockstepClock, Node};

const RATE_HZ: f64 = 5000.0;

fn plant() -> Plant {
    Plant::new(PlantSetup {
        params: Params::paper(),
        geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
        // `[sensor_noise]` of config/paper.toml.
        noise: SensorNoiseFile::paper(),
        rate_hz: RATE_HZ,
        substeps: 1,
        compute_latency_ticks: 0,
        coil_drive: Default::default(),
        excitation: Excitation::table2(2.0),
        initial_rel_pose: [0.5e-3, -0.3e-3, 0.2e-3, 1e-3, -0.5e-3, 0.8e-3],
        initial_current_a: [0.0; model::N_COILS],
        seed: 1,
        noise_on: true,
        faults: Vec::new(),
    })
    .expect("the plant builds")
}

fn step(c: &mut Criterion) {
    let mut plant = plant();
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    // One second of coil commands, tens of mA on every coil, cycled.
    let commands: Vec<Coils> = (0..RATE_HZ as u64)
        .map(|k| {
            let t = k as f64 / RATE_HZ;
            Coils {
                tick: k,
                current_cmd_a: std::array::from_fn(|a| {
                    0.02 * (2.0 * std::f64::consts::PI * (3.0 + a as f64) * t).sin()
                }),
                saturation_scale: 1.0,
                ..Default::default()
            }
        })
        .collect();
    let mut k = 0u64;
    c.bench_function("plant/step", |b| {
        b.iter(|| {
            let coils = &commands[(k % commands.len() as u64) as usize];
            let out = plant.step(black_box(clock.tick(k)), black_box(coils));
            k += 1;
            black_box(out)
        })
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
