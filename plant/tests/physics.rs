//! Tests of the model through the plant: linearisation, energy, sensors.

use glam::DVec3;
use model::linear::linearize;
use model::sensors::SensorGeometry;
use model::Params;
use msgs::Coils;
use plant::{Excitation, Plant, PlantSetup, SensorNoiseFile};
use runtime::{Node, Tick};

fn noise_file() -> SensorNoiseFile {
    SensorNoiseFile {
        accel_bias_sigma_ug: 1.0,
        accel_lsb_ug: 0.0,
        psd_lsb_um: 0.0,
        // The front end's filter and delay lag the truth on purpose
        // (docs/chain.md); these tests compare sensors with the truth.
        anti_alias_per_rate: 0.0,
        adc_delay_s: 0.0,
        ..SensorNoiseFile::paper()
    }
}

fn setup(params: Params, rate_hz: f64, substeps: u32, rel0: [f64; 6]) -> PlantSetup {
    PlantSetup {
        params,
        geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
        noise: noise_file(),
        rate_hz,
        substeps,
        compute_latency_ticks: 0,
        coil_drive: Default::default(),
        excitation: Excitation::default(),
        initial_rel_pose: rel0,
        initial_current_a: [0.0; 8],
        seed: 1,
        noise_on: false,
        faults: Vec::new(),
    }
}

/// Numeric linearisation of the nonlinear model at rest equals the analytic M, C, K.
#[test]
fn numeric_linearisation_equals_analytic_mck() {
    let p = Params::paper();
    let lin = linearize(&p);
    let minv = lin.mass.try_inverse().unwrap();
    let expect_k = -minv * lin.stiffness;
    let expect_c = -minv * lin.damping;
    let h = 1e-7;
    for j in 0..6 {
        let mut qp = [0.0; 6];
        let mut qm = [0.0; 6];
        qp[j] = h;
        qm[j] = -h;
        let ap = plant::passive_acceleration(&p, qp, [0.0; 6], [0.0; 6]);
        let am = plant::passive_acceleration(&p, qm, [0.0; 6], [0.0; 6]);
        let vp = plant::passive_acceleration(&p, [0.0; 6], qp, [0.0; 6]);
        let vm = plant::passive_acceleration(&p, [0.0; 6], qm, [0.0; 6]);
        let fp = plant::passive_acceleration(&p, [0.0; 6], [0.0; 6], {
            let mut f = [0.0; 6];
            f[j] = 1.0;
            f
        });
        for i in 0..6 {
            let dk = (ap[i] - am[i]) / (2.0 * h);
            let dc = (vp[i] - vm[i]) / (2.0 * h);
            let tol_k = 1e-6 * expect_k.abs().max();
            let tol_c = 1e-6 * expect_c.abs().max();
            assert!(
                (dk - expect_k[(i, j)]).abs() < tol_k,
                "K ({i},{j}): {dk} vs {}",
                expect_k[(i, j)]
            );
            assert!(
                (dc - expect_c[(i, j)]).abs() < tol_c,
                "C ({i},{j}): {dc} vs {}",
                expect_c[(i, j)]
            );
            assert!(
                (fp[i] - minv[(i, j)]).abs() < 1e-9 * minv.abs().max(),
                "M⁻¹ ({i},{j}): {} vs {}",
                fp[i],
                minv[(i, j)]
            );
        }
    }
}

/// With damping zero and no control, total energy drifts < 1e-6 (relative) over 100 s.
#[test]
fn energy_is_conserved_without_damping() {
    let mut p = Params::paper();
    for c in &mut p.cables {
        c.damping_n_s_per_m = DVec3::ZERO;
        c.torsion_damping_n_m_s_per_rad = DVec3::ZERO;
        // Torsion springs on, so every DOF is elastic and the test covers eq. 25.
        c.torsion_stiffness_n_m_per_rad = DVec3::splat(2.0);
    }
    let rate = 5000.0;
    let mut plant = Plant::new(setup(
        p,
        rate,
        2,
        [1.0e-3, -0.5e-3, 0.8e-3, 2e-3, -1e-3, 3e-3],
    ))
    .unwrap();
    let e0 = plant.mechanical_energy(0.0);
    assert!(e0 > 1e-6);
    let coils = Coils::default();
    let n = (100.0 * rate) as u64;
    let mut worst = 0.0f64;
    for k in 0..n {
        let tick = Tick {
            index: k,
            dt_s: 1.0 / rate,
        };
        plant.step(tick, &Coils { tick: k, ..coils });
        if k % 1000 == 0 {
            let e = plant.mechanical_energy((k + 1) as f64 / rate);
            worst = worst.max(((e - e0) / e0).abs());
        }
    }
    let e = plant.mechanical_energy(n as f64 / rate);
    worst = worst.max(((e - e0) / e0).abs());
    assert!(worst < 1e-6, "relative energy drift {worst:e}");
}

/// The sensors read the truth: with noise off, the platform accelerometers and
/// PSDs invert to the true acceleration and pose.
#[test]
fn sensors_read_the_truth_without_noise() {
    let p = Params::paper();
    let mut plant = Plant::new(setup(p, 5000.0, 2, [1.0e-3, 0.0, 0.0, 0.0, 1e-3, 0.0])).unwrap();
    let geo = SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22);
    let mut out = plant.initial_output();
    for k in 0..100 {
        out = plant.step(
            Tick {
                index: k,
                dt_s: 2e-4,
            },
            &Coils {
                tick: k,
                ..Default::default()
            },
        );
    }
    let est = geo.psd_matrix_pinv * nalgebra::SVector::<f64, 8>::from_row_slice(&out.sensors.psd_m);
    for i in 0..6 {
        assert!((est[i] - out.truth.rel_pose[i]).abs() < 2e-8, "pose {i}");
    }
    let acc = geo.accel_matrix_inv
        * nalgebra::SVector::<f64, 6>::from_row_slice(&out.sensors.platform_accel_mps2);
    // The inverse ignores the centripetal terms ω×(ω×p), |ω|²·R at most.
    let w = out.truth.platform_vel;
    let centripetal = (w[3] * w[3] + w[4] * w[4] + w[5] * w[5]) * 0.2 / 0.2;
    // The accelerometers read in platform axes: compare with Cᵀ·truth.
    let pose = out.truth.platform_pose;
    let ct = model::kinematics::attitude_matrix(DVec3::new(pose[3], pose[4], pose[5])).transpose();
    let a = out.truth.platform_acc;
    let lin = ct * DVec3::new(a[0], a[1], a[2]);
    let ang = ct * DVec3::new(a[3], a[4], a[5]);
    let expect = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
    for i in 0..6 {
        let tol = 1e-9 + 2.0 * centripetal;
        assert!(
            (acc[i] - expect[i]).abs() < tol,
            "acc {i}: {} vs {}",
            acc[i],
            expect[i]
        );
    }
}

/// The same seed gives the same bits; another seed does not.
#[test]
fn noise_is_seeded() {
    let run = |seed| {
        let mut s = setup(Params::paper(), 5000.0, 1, [0.0; 6]);
        s.seed = seed;
        s.noise_on = true;
        let mut plant = Plant::new(s).unwrap();
        let mut v = Vec::new();
        for k in 0..50 {
            v.push(
                plant
                    .step(
                        Tick {
                            index: k,
                            dt_s: 2e-4,
                        },
                        &Coils::default(),
                    )
                    .sensors,
            );
        }
        v
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

#[test]
fn bad_setup_is_refused() {
    let mut s = setup(Params::paper(), 5000.0, 0, [0.0; 6]);
    assert!(Plant::new(s.clone()).is_err());
    s.substeps = 1;
    s.rate_hz = f64::NAN;
    assert!(Plant::new(s.clone()).is_err());
    s.rate_hz = 5000.0;
    s.noise.psd_range_mm = -1.0;
    let err = Plant::new(s).unwrap_err().to_string();
    assert!(err.contains("psd_range_mm"), "{err}");
}
