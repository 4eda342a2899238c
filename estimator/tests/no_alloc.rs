//! The estimator allocates nothing in `step` once it is built.
//!
//! `../shared/DESIGN.md`, "The node contract": a node's `step` is pure — no
//! wall clock, no I/O, no threads and no heap allocation after construction —
//! which is what lets the in-process, threaded and multi-process transports,
//! the recorder and the replay agree bit for bit and keeps the tick inside its
//! real-time budget. This test wraps the system allocator in one that counts
//! allocations and reallocations made on the calling thread while a `step` is
//! running (per-thread, so other test threads cannot pollute the count), builds
//! the estimator through `Estimator::new` as `maglev_launch::sim::Nodes::new` does,
//! warms it up, then requires exactly zero allocations over a few thousand
//! further steps. Its inputs are the sensor messages of a real `Plant` under
//! Table 2's six-DOF base vibration with noise on, all produced before counting
//! starts, with faults injected on some ticks so that every branch runs: one or
//! two rejected PSD channels (the weighted re-solve), three (no pose), and
//! non-finite accelerometer channels. A second estimator with gravity on (a
//! ground test) covers the gravity compensation. Both kinds, v1 (observer)
//! and v2 (Kalman filters and fusion), built as `EstimatorSpec::build` does,
//! with the sensor noise model.

use estimator::{Estimator, EstimatorFile, EstimatorKind, EstimatorNoise};
use model::sensors::SensorGeometry;
use model::Params;
use msgs::{Coils, Sensors};
use plant::{Excitation, Plant, PlantSetup, SensorNoiseFile};
use runtime::alloc_check::{counting, CountingAllocator};
use runtime::{LockstepClock, Node};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const RATE_HZ: f64 = 5000.0;
const WARM_UP: u64 = 10;
const MEASURED: u64 = 3000;

fn geometry() -> SensorGeometry {
    SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22)
}

/// Sensor messages of ticks 0…n of a plant under Table 2's base vibration
/// (faded in over 0.1 s), noise on, tens of mA moving in the coils.
fn recorded_sensors(n: u64) -> Vec<Sensors> {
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
        seed: 3,
        noise_on: true,
        faults: Vec::new(),
    })
    .expect("the plant builds");
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    let mut out = vec![plant.initial_output().sensors];
    for k in 0..n {
        let t = k as f64 / RATE_HZ;
        let coils = Coils {
            tick: k,
            current_cmd_a: std::array::from_fn(|a| {
                0.02 * (2.0 * std::f64::consts::PI * (3.0 + a as f64) * t).sin()
            }),
            saturation_scale: 1.0,
            ..Default::default()
        };
        out.push(plant.step(clock.tick(k), &coils).sensors);
    }
    // Faults, so that every branch of the channel checks runs.
    for (k, s) in out.iter_mut().enumerate() {
        if k % 250 == 7 {
            s.psd_m[1] = f64::NAN; // one PSD channel lost: weighted re-solve
        }
        if k % 333 == 11 {
            s.psd_m[4] = 7e-3; // saturated, beyond the 6 mm range
            s.psd_m[6] = f64::INFINITY; // two lost: still a pose
        }
        if k % 400 == 13 {
            s.psd_m[0] = f64::NAN;
            s.psd_m[3] = f64::NAN;
            s.psd_m[5] = -6e-3; // three lost: no pose this tick
        }
        if k % 150 == 17 {
            s.platform_accel_mps2[2] = f64::NAN;
        }
        if k % 170 == 19 {
            s.base_accel_mps2[4] = f64::NEG_INFINITY;
        }
    }
    out
}

fn estimator(kind: EstimatorKind, gravity_m_per_s2: f64) -> Estimator {
    // `[estimator]` and `[sensor_noise]` of config/paper.toml.
    let cfg = EstimatorFile {
        kind,
        ..EstimatorFile::paper()
    };
    Estimator::with_noise(
        &cfg,
        geometry(),
        RATE_HZ,
        gravity_m_per_s2,
        6e-3,
        &EstimatorNoise::paper(),
    )
    .expect("the estimator builds")
    // The recorded sensors are noisy: the stuck and jump checks run too.
    .check_channels(true)
}

#[test]
fn estimator_step_does_not_allocate() {
    let sensors = recorded_sensors(WARM_UP + MEASURED);
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    // Both kinds, in orbit (the paper's configuration) and on the ground.
    for (kind, gravity) in [
        (EstimatorKind::V1, 0.0),
        (EstimatorKind::V1, 9.80665),
        (EstimatorKind::V2, 0.0),
        (EstimatorKind::V2, 9.80665),
    ] {
        let mut est = estimator(kind, gravity);
        for k in 0..WARM_UP {
            est.step(clock.tick(k), &sensors[k as usize]);
        }
        let mut total = 0u64;
        let mut first_bad = None;
        let (mut valid, mut no_pose, mut rejected) = (0u64, 0u64, 0u64);
        for k in WARM_UP..WARM_UP + MEASURED {
            let input = &sensors[k as usize];
            let tick = clock.tick(k);
            let (out, n) = counting(|| est.step(tick, input));
            if n > 0 && first_bad.is_none() {
                first_bad = Some(k);
            }
            total += n;
            assert!(out
                .rel_pose
                .iter()
                .chain(&out.rel_vel)
                .chain(&out.platform_acc)
                .chain(&out.abs_disp)
                .chain(&out.rel_pose_std)
                .chain(&out.accel_bias_diff)
                .all(|v| v.is_finite()));
            valid += u64::from(out.valid == msgs::validity::VALID);
            no_pose += u64::from(out.rejected_channels.count_ones() >= 3);
            rejected += u64::from(out.rejected_channels != 0);
        }
        assert_eq!(
            total, 0,
            "Estimator::step ({kind:?}, gravity {gravity}) allocated {total} times over {MEASURED} steps \
             (first at tick {first_bad:?})"
        );
        // The faults were seen and most ticks were clean.
        assert!(no_pose > 0 && rejected > no_pose, "{no_pose} {rejected}");
        assert!(valid > MEASURED * 9 / 10, "{valid}");
    }
}
