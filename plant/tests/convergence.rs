//! Convergence study of the fixed-step integration (docs/integration.md): the
//! plant driven open-loop by Table-2-like base motion in all six DOF, a 20 ms
//! base step and coil currents that switch every tick (the worst case for a
//! fixed step), integrated with 1, 2, 4 and 8 RK4 sub-steps per 5 kHz tick and
//! compared with 64 sub-steps.

use model::sensors::SensorGeometry;
use model::Params;
use msgs::Coils;
use plant::{Component, Excitation, Plant, PlantSetup, SensorNoiseFile, Signal};
use runtime::{Node, Tick};

fn run(substeps: u32) -> ([f64; 6], [f64; 6]) {
    let sine = |amp: f64, f: f64, ph: f64| Component::Sine {
        amplitude: Some(amp),
        accel_pp: None,
        freq_hz: f,
        phase_deg: ph,
        start_s: 0.0,
    };
    let mut base: [Signal; 6] = Default::default();
    for (i, b) in base.iter_mut().enumerate() {
        b.components.push(sine(
            if i < 3 { 5e-4 } else { 1.4e-3 },
            5.0,
            60.0 * i as f64,
        ));
    }
    base[0].components.push(Component::Step {
        amplitude: 1e-3,
        start_s: 0.3,
        rise_s: 0.02,
    });
    let mut plant = Plant::new(PlantSetup {
        params: Params::paper(),
        geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
        noise: SensorNoiseFile {
            accel_noise_density_ug_per_rthz: 0.0,
            accel_bias_sigma_ug: 0.0,
            accel_lsb_ug: 0.0,
            platform_accel_range_g: 1e3,
            base_accel_range_g: 1e3,
            psd_noise_sigma_um: 0.0,
            psd_bias_sigma_um: 0.0,
            psd_lsb_um: 0.0,
            psd_range_mm: 1e3,
            flicker_ug_per_rthz_at_1hz: 0.0,
            flicker_band_hz: [1e-4, 10.0],
            bias_random_walk_ug_per_rts: 0.0,
            scale_factor_sigma_ppm: 0.0,
            anti_alias_per_rate: 0.0,
            adc_delay_s: 0.0,
        },
        rate_hz: 5000.0,
        substeps,
        compute_latency_ticks: 0,
        coil_drive: Default::default(),
        excitation: Excitation {
            base,
            force: Default::default(),
            ramp_s: 0.1,
        },
        initial_rel_pose: [0.0; 6],
        initial_current_a: [0.0; 8],
        seed: 1,
        noise_on: false,
        faults: Vec::new(),
    })
    .unwrap();
    let mut out = plant.initial_output();
    for k in 0..5000u64 {
        // Currents switching sign every tick, up to ±1 A: a hard input for a fixed step.
        let s = if k % 2 == 0 { 1.0 } else { -1.0 };
        let coils = Coils {
            tick: k,
            current_cmd_a: std::array::from_fn(|a| {
                s * (0.2 + 0.1 * a as f64) * (1.0 + (k as f64 * 1e-3).sin())
            }),
            ..Default::default()
        };
        out = plant.step(
            Tick {
                index: k,
                dt_s: 2e-4,
            },
            &coils,
        );
    }
    (out.truth.platform_pose, out.truth.platform_acc)
}

#[test]
fn rk4_sub_steps_converge_at_fourth_order() {
    let (ref_pose, ref_acc) = run(64);
    let mut errors = Vec::new();
    for n in [1u32, 2, 4, 8] {
        let (pose, acc) = run(n);
        let ep = (0..6)
            .map(|i| (pose[i] - ref_pose[i]).abs())
            .fold(0.0, f64::max);
        let ea = (0..6)
            .map(|i| (acc[i] - ref_acc[i]).abs())
            .fold(0.0, f64::max);
        println!(
            "substeps {n}: max pose error {ep:.3e} (m or rad), max acceleration error {ea:.3e}"
        );
        errors.push(ep);
    }
    // The default, 1 sub-step, is within 1e-9 of the reference after 1 s:
    // a thousandth of the PSD resolution.
    assert!(errors[0] < 1e-9, "1 sub-step: {:e}", errors[0]);
    // Fourth order: halving the step divides the error by about 16.
    let ratio = errors[1] / errors[2];
    assert!(ratio > 8.0, "error ratio 2→4 sub-steps {ratio}");
}
