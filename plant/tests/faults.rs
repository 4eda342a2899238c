//! Injected faults change their target from their tick on, and nothing else:
//! the same plant with and without a fault gives the same bits before it
//! starts and on every other channel after (the coils' commands are the same
//! open-loop sequence in both, so no feedback carries a fault elsewhere).

use model::sensors::SensorGeometry;
use model::{Params, N_COILS};
use msgs::Coils;
use plant::{Excitation, FaultFile, Plant, PlantOutput, PlantSetup, SensorNoiseFile};
use runtime::{LockstepClock, Node};

const RATE_HZ: f64 = 5000.0;
const TICKS: u64 = 1500;

fn run(faults: &[&str]) -> Vec<PlantOutput> {
    let mut plant = Plant::new(PlantSetup {
        params: Params::paper(),
        geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
        noise: SensorNoiseFile::paper(),
        rate_hz: RATE_HZ,
        substeps: 1,
        compute_latency_ticks: 0,
        coil_drive: Default::default(),
        excitation: Excitation::table2(0.05),
        initial_rel_pose: [0.2e-3, -0.1e-3, 0.1e-3, 0.0, 0.0, 0.0],
        initial_current_a: [0.0; N_COILS],
        seed: 11,
        noise_on: true,
        faults: faults
            .iter()
            .map(|f| FaultFile::parse_compact(f).expect("a fault"))
            .collect(),
    })
    .expect("the plant builds");
    let clock = LockstepClock::new(RATE_HZ, 1.0);
    let mut out = vec![plant.initial_output()];
    for k in 0..TICKS {
        let t = k as f64 / RATE_HZ;
        let coils = Coils {
            tick: k,
            current_cmd_a: std::array::from_fn(|a| 0.05 * (40.0 * t + a as f64).sin()),
            saturation_scale: 1.0,
            ..Default::default()
        };
        out.push(plant.step(clock.tick(k), &coils));
    }
    out
}

fn channels(o: &PlantOutput) -> Vec<f64> {
    let s = &o.sensors;
    s.base_accel_mps2
        .iter()
        .chain(&s.platform_accel_mps2)
        .chain(&s.psd_m)
        .copied()
        .collect()
}

/// Channel index in [`channels`]' order: base 0–5, platform 6–11, PSD 12–19.
#[test]
fn a_sensor_fault_changes_its_channel_from_its_tick_and_nothing_else() {
    let plain = run(&[]);
    // 0.1 s = tick 500; 0.2 s = tick 1000.
    for (fault, channel) in [
        ("psd_m[3]:nan@0.1..0.2", 15),
        ("platform_accel_mps2[2]:stuck@0.1", 8),
        ("base_accel_mps2[5]:dropout@0.1", 5),
        ("psd_m[0]:bias_step@0.1=1e-4", 12),
        ("psd_m[7]:noise_burst@0.1..0.2=1e-5", 19),
    ] {
        let faulty = run(&[fault]);
        for (k, (p, f)) in plain.iter().zip(&faulty).enumerate() {
            assert_eq!(
                p.truth, f.truth,
                "{fault}: the plant moved differently at {k}"
            );
            let (p, f) = (channels(p), channels(f));
            for c in 0..p.len() {
                let same = p[c].to_bits() == f[c].to_bits();
                let acts = c == channel && k >= 500 && (k < 1000 || !fault.contains(".."));
                // A stuck channel holds what it read at its first tick.
                let held_own = fault.contains("stuck") && k == 500;
                assert_eq!(
                    same,
                    !acts || held_own,
                    "{fault}: tick {k} channel {c}: {} vs {}",
                    p[c],
                    f[c]
                );
            }
        }
        let k = 700;
        let (p, f) = (channels(&plain[k])[channel], channels(&faulty[k])[channel]);
        match fault.split(':').nth(1).and_then(|s| s.split('@').next()) {
            Some("nan") => assert!(f.is_nan()),
            Some("stuck") => assert_eq!(f, channels(&plain[500])[channel]),
            Some("dropout") => assert_eq!(f, 0.0),
            Some("bias_step") => assert!((f - p - 1e-4).abs() < 1e-12, "{f} {p}"),
            Some("noise_burst") => assert!((f - p).abs() < 1e-4, "{f} {p}"),
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn a_coil_fault_sets_the_current_that_flows_from_its_tick() {
    let plain = run(&[]);
    let faulty = run(&["coil[2]:open@0.1..0.2", "coil[6]:half_gain@0.1"]);
    for k in 0..=500 {
        assert_eq!(plain[k], faulty[k], "the same before the faults, tick {k}");
    }
    for k in 501..=1000 {
        // Open: nothing flows from the end of the first faulty tick.
        assert_eq!(faulty[k].truth.coil_current_a[2], 0.0, "tick {k}");
    }
    // Half gain: once the lag (τ = 0.5 ms, a few ticks) has settled, half
    // the current of the plant without the fault.
    let (p, f) = (
        plain[1400].truth.coil_current_a[6],
        faulty[1400].truth.coil_current_a[6],
    );
    assert!(p.abs() > 0.01, "{p}");
    assert!((f - 0.5 * p).abs() < 0.02 * p.abs(), "{f} vs half of {p}");
    // The open coil carries current again after its end.
    assert!(faulty[1400].truth.coil_current_a[2].abs() > 0.01);
    // The platform moved differently: the faults reach the plant.
    assert_ne!(
        plain[1400].truth.platform_pose,
        faulty[1400].truth.platform_pose
    );
}

#[test]
fn coil_faults_need_the_lag_drive() {
    let setup = |drive| PlantSetup {
        params: Params::paper(),
        geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
        noise: SensorNoiseFile::paper(),
        rate_hz: RATE_HZ,
        substeps: 1,
        compute_latency_ticks: 0,
        coil_drive: plant::coil_drive::CoilDriveFile {
            drive,
            ..Default::default()
        },
        excitation: Excitation::default(),
        initial_rel_pose: [0.0; 6],
        initial_current_a: [0.0; N_COILS],
        seed: 1,
        noise_on: false,
        faults: vec![FaultFile::parse_compact("coil[0]:open@0").unwrap()],
    };
    let err = Plant::new(setup(plant::coil_drive::DriveKind::Circuit)).unwrap_err();
    assert!(err.to_string().contains("lag"), "{err}");
    assert!(Plant::new(setup(plant::coil_drive::DriveKind::Lag)).is_ok());
}
