//! One `Estimator::step`, v1 and v2 side by side (PSD pose with two
//! Gauss–Newton refinements, accelerometer solves, then v1's complementary
//! observer or v2's six Kalman filters and fusion, absolute integrators) on
//! sensor messages recorded from the plant under Table 2's six-DOF base
//! vibration with noise on. `cargo bench -p estimator --bench step`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use estimator::{Estimator, EstimatorFile, EstimatorKind, EstimatorNoise};
use model::sensors::SensorGeometry;
use model::Params;
use msgs::{Coils, Sensors};
use plant::{Excitation, Plant, PlantSetup, SensorNoiseFile};
use runtime::{LockstepClock, Node};

const RATE_HZ: f64 = 5000.0;

fn geometry() -> SensorGeometry {
    SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22)
}

/// One second of sensor messages from the plant, past the 0.1 s fade-in.
fn recorded_sensors() -> Vec<Sensors> {
    let mut plant = Plant::new(PlantSetup {
        params: Params::paper(),
        geometry: geometry(),
        // `[sensor_noise]` of config/paper.toml.
        noise: SensorNoiseFile::paper(),
        rate_hz: RATE_HZ,
        substeps: 1,
        compute_latency_ticks: 0,
        coil_drive: Default::default(),
        excitation: Excitation::table2(0.1),
        initial_rel_pose: [0.5e-3, -0.3e-3, 0.2e-3, 1e-3, -0.5e-3, 0.8e-3],
        initial_current_a: [0.0; model::N_COILS],
        seed: 1,
        noise_on: true,
        faults: Vec::new(),
    })
    .expect("the plant builds");
    let clock = LockstepClock::new(RATE_HZ, 2.0);
    let coils = Coils {
        saturation_scale: 1.0,
        ..Default::default()
    };
    clock
        .iter()
        .map(|tick| {
            plant
                .step(
                    tick,
                    &Coils {
                        tick: tick.index,
                        ..coils
                    },
                )
                .sensors
        })
        .skip(RATE_HZ as usize)
        .collect()
}

fn step(c: &mut Criterion) {
    let sensors = recorded_sensors();
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    // `[estimator]` of config/paper.toml, once per kind, side by side.
    for kind in [EstimatorKind::V1, EstimatorKind::V2] {
        let cfg = EstimatorFile {
            kind,
            ..EstimatorFile::paper()
        };
        let mut est = Estimator::with_noise(
            &cfg,
            geometry(),
            RATE_HZ,
            0.0,
            6e-3,
            &EstimatorNoise::paper(),
        )
        .expect("builds");
        let mut k = 0u64;
        let name = match kind {
            EstimatorKind::V1 => "estimator/step/v1",
            EstimatorKind::V2 => "estimator/step/v2",
        };
        c.bench_function(name, |b| {
            b.iter(|| {
                let s = &sensors[(k % sensors.len() as u64) as usize];
                let out = est.step(black_box(clock.tick(k)), black_box(s));
                k += 1;
                black_box(out)
            })
        });
    }
}

criterion_group!(benches, step);
criterion_main!(benches);
