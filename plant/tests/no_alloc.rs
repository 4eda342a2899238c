//! The plant allocates nothing in `step` once it is built.
//!
//! `../shared/DESIGN.md`, "The node contract": a node's `step` is pure — no
//! wall clock, no I/O, no threads and no heap allocation after construction —
//! which is what lets the in-process, threaded and multi-process transports,
//! the recorder and the replay agree bit for bit and keeps the tick inside its
//! real-time budget. This test wraps the system allocator in one that counts
//! allocations and reallocations made on the calling thread while a `step` is
//! running (per-thread, so other test threads cannot pollute the count), builds
//! the plant through `Plant::new` as `maglev_launch::sim::Nodes::new` does, warms it
//! up, then requires exactly zero allocations over a few thousand further
//! steps on a non-trivial excitation: a six-DOF sinusoidal base vibration
//! (Table 2's amplitudes) fading in, a chirp and a step of direct force,
//! sensor noise and bias on (so the seeded generator runs), two RK4 sub-steps,
//! moving coil commands including out-of-limit and non-finite ones. Both coil
//! models: the exact lag and `[plant.coil_drive] drive = "circuit"` (its DAC,
//! current loops and back-EMF), whose stage currents live in a buffer the
//! plant allocated when it was built.

use model::sensors::SensorGeometry;
use model::Params;
use msgs::Coils;
use plant::coil_drive::{CoilDriveFile, DriveKind};
use plant::{Component, Excitation, FaultFile, Plant, PlantSetup, SensorNoiseFile, Signal};
use runtime::alloc_check::{counting, CountingAllocator};
use runtime::{LockstepClock, Node};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const RATE_HZ: f64 = 5000.0;
const WARM_UP: u64 = 10;
const MEASURED: u64 = 3000;

/// `[sensor_noise]` of `config/paper.toml`.
fn paper_noise() -> SensorNoiseFile {
    SensorNoiseFile::paper()
}

fn plant(coil_drive: CoilDriveFile, faults: Vec<FaultFile>) -> Plant {
    let excitation = Excitation {
        // Table 2 (config/scenarios/table2.toml), faded in over 0.1 s so the
        // measured steps run both inside and past the ramp.
        force: [
            Signal {
                components: vec![Component::Chirp {
                    amplitude: 0.05,
                    f_start_hz: 1.0,
                    f_end_hz: 50.0,
                    duration_s: 0.4,
                    start_s: 0.0,
                }],
            },
            Signal::default(),
            Signal {
                components: vec![Component::Step {
                    amplitude: 0.1,
                    start_s: 0.2,
                    rise_s: 0.02,
                }],
            },
        ],
        ..Excitation::table2(0.1)
    };
    Plant::new(PlantSetup {
        params: Params::paper(),
        geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
        noise: paper_noise(),
        rate_hz: RATE_HZ,
        substeps: 2,
        compute_latency_ticks: 0,
        coil_drive,
        excitation,
        initial_rel_pose: [0.5e-3, -0.3e-3, 0.2e-3, 1e-3, -0.5e-3, 0.8e-3],
        initial_current_a: [0.0; model::N_COILS],
        seed: 7,
        noise_on: true,
        faults,
    })
    .expect("the plant builds")
}

/// Coil commands of tick `k`: tens of mA moving on every coil, with one
/// command beyond the limit and one non-finite now and then.
fn coils(k: u64) -> Coils {
    let t = k as f64 / RATE_HZ;
    let mut c = Coils {
        tick: k,
        saturation_scale: 1.0,
        ..Default::default()
    };
    for (a, i) in c.current_cmd_a.iter_mut().enumerate() {
        *i = 0.02 * (2.0 * std::f64::consts::PI * (3.0 + a as f64) * t).sin();
    }
    if k % 499 == 1 {
        c.current_cmd_a[2] = 10.0;
    }
    if k % 131 == 2 {
        c.current_cmd_a[5] = f64::NAN;
    }
    c
}

#[test]
fn plant_step_does_not_allocate() {
    steps_without_allocating(CoilDriveFile::default(), Vec::new());
}

#[test]
fn plant_step_with_the_circuit_drive_does_not_allocate() {
    steps_without_allocating(
        CoilDriveFile {
            drive: DriveKind::Circuit,
            ..CoilDriveFile::default()
        },
        Vec::new(),
    );
}

/// Faults of every kind acting over the measured steps, starting and ending
/// inside them (the stuck ones capture their value then).
#[test]
fn plant_step_with_injected_faults_does_not_allocate() {
    let faults = [
        "psd_m[1]:stuck@0.01",
        "psd_m[2]:noise_burst@0.01=1e-5",
        "psd_m[4]:bias_step@0.02=1e-4",
        "platform_accel_mps2[0]:dropout@0.03..0.5",
        "base_accel_mps2[0]:nan@0.1..0.2",
        "coil[3]:open@0.05..0.3",
        "coil[4]:stuck@0.1",
        "coil[5]:half_gain@0",
        "coil[6]:saturated@0.4..0.402=0.05",
    ]
    .map(|f| FaultFile::parse_compact(f).expect("a fault"));
    steps_without_allocating(CoilDriveFile::default(), faults.to_vec());
}

fn steps_without_allocating(coil_drive: CoilDriveFile, faults: Vec<FaultFile>) {
    let mut plant = plant(coil_drive, faults);
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    let first = plant.initial_output();
    assert!(first.sensors.psd_m.iter().all(|v| v.is_finite()));
    for k in 0..WARM_UP {
        plant.step(clock.tick(k), &coils(k));
    }
    let mut total = 0u64;
    let mut first_bad = None;
    let mut last = first;
    for k in WARM_UP..WARM_UP + MEASURED {
        let input = coils(k);
        let tick = clock.tick(k);
        let (out, n) = counting(|| plant.step(tick, &input));
        if n > 0 && first_bad.is_none() {
            first_bad = Some(k);
        }
        total += n;
        last = out;
    }
    assert_eq!(
        total, 0,
        "Plant::step allocated {total} times over {MEASURED} steps (first at tick {first_bad:?})"
    );
    // The run was real: the noise is on and the platform moved.
    assert_eq!(last.sensors.tick, WARM_UP + MEASURED);
    assert!(plant.sensor_errors().noise_on);
    assert!(last
        .sensors
        .psd_m
        .iter()
        .chain(&last.sensors.platform_accel_mps2)
        .chain(&last.sensors.base_accel_mps2)
        .all(|v| v.is_finite()));
    assert!(last.truth.base_acc.iter().any(|v| v.abs() > 1e-3));
    assert!(
        last.truth.max_gap_fraction > 0.0 && last.truth.max_gap_fraction < 1.0,
        "{:?}",
        last.truth
    );
}
