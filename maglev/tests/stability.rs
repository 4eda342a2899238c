//! The whole loop is stable about rest for every built-in gain set, and the
//! linear analysis is not vacuous: a loop made unstable on purpose is caught.

use maglev_analysis::stability::{analyse, AsBuilt, EstimatorModel};
use maglev_launch::config::{Loaded, Source, BUILTIN_SCENARIOS};

/// table2's configuration with these `--set`s.
fn table2<S: AsRef<str>>(sets: &[S]) -> Loaded {
    let sets: Vec<String> = sets.iter().map(|s| s.as_ref().to_string()).collect();
    Loaded::load(
        &Source::paper(),
        &Source::scenario("table2").unwrap(),
        &sets,
    )
    .unwrap()
}

/// `cfg` (a table2-ground configuration) analysed with its loop margins.
fn ground_with_margins(cfg: &Loaded) -> maglev_analysis::stability::StabilityReport {
    maglev_analysis::stability::analyse_with_margins(
        "table2-ground",
        &cfg.params,
        &AsBuilt::from_config(cfg).unwrap(),
        &cfg.config.control,
        &EstimatorModel::from_config(cfg).unwrap(),
    )
}

#[test]
fn every_builtin_gain_set_is_stable_with_either_estimator() {
    for (name, _) in BUILTIN_SCENARIOS {
        let cfg = Loaded::load(&Source::paper(), &Source::scenario(name).unwrap(), &[]).unwrap();
        let configured = EstimatorModel::from_config(&cfg).unwrap();
        let v1 = EstimatorModel::V1 {
            observer_hz: cfg.config.estimator.rel_velocity_crossover_hz,
        };
        for est in [configured, v1] {
            let built = AsBuilt::from_config(&cfg).unwrap();
            let r = analyse(name, &cfg.params, &built, &cfg.config.control, &est);
            println!(
                "{name} ({}, {} states): |λ|^N over {:.0} s {:.3e}, slowest time constant {:.2} s",
                r.estimator,
                r.states,
                r.span_s,
                r.spectral_radius_over_span,
                r.slowest[0].time_constant_s
            );
            assert!(
                r.stable,
                "{name} ({}): |λ|^N {}",
                r.estimator, r.spectral_radius_over_span
            );
        }
    }
}

#[test]
fn the_paper_configuration_is_analysed_with_estimator_v2() {
    let cfg = Loaded::load(&Source::paper(), &Source::scenario("table2").unwrap(), &[]).unwrap();
    let est = EstimatorModel::from_config(&cfg).unwrap();
    assert_eq!(est.kind(), "v2");
    assert_eq!(est.states(), 48);
}

#[test]
fn an_unstable_loop_is_detected() {
    // Negative damping in both loops: ë = −K_p e + |K_v| ė diverges.
    let cfg = Loaded::load(
        &Source::paper(),
        &Source::scenario("table2").unwrap(),
        &["control.abs.c1=-2.0".into(), "control.rel.c1=-2.0".into()],
    );
    // c1 < 0 is refused by the configuration, so build the gains by hand.
    assert!(cfg.is_err());
    let ok = Loaded::load(&Source::paper(), &Source::scenario("table2").unwrap(), &[]).unwrap();
    let mut control = ok.config.control;
    // Weak relative loop behind the low-pass, much weaker than the absolute
    // loop: the slow divergence DESIGN.md warns about.
    control.rel.k1 = 0.05;
    control.rel.c1 = 1.0;
    control.rel.c2 = 0.01;
    control.abs.k1 = 300.0;
    let v2 = EstimatorModel::from_config(&ok).unwrap();
    let built = AsBuilt::from_config(&ok).unwrap();
    let weak = analyse("weak-rel", &ok.params, &built, &control, &v2);
    println!(
        "weak relative loop: |λ|^N {:.3e}",
        weak.spectral_radius_over_span
    );
    // Cross-checked on the nonlinear loop (docs/control.md, "Stability"): a
    // 1 mm offset grows instead of decaying.
    assert!(
        !weak.stable,
        "the paper's weak relative loop behind the low-pass diverges slowly"
    );
    let mut amp = ok.config.control;
    amp.abs.k1 = 3.0e4; // K_p = 6e6 1/s²: far beyond what the 5 kHz loop can hold
    let stiff = analyse("stiff", &ok.params, &built, &amp, &v2);
    println!(
        "over-stiff absolute loop: |λ|^N {:.3e}",
        stiff.spectral_radius_over_span
    );
    assert!(
        !stiff.stable,
        "an absolute loop at 400 Hz bandwidth must be unstable at 5 kHz with 0.5 ms lag"
    );
}

/// The realistic chain is in the analysis: its defaults keep the loop
/// stable, and too much of any timing part is caught (the same loop on
/// the nonlinear plant: docs/chain.md).
#[test]
fn the_sensor_and_timing_chain_is_modelled() {
    let analysed = |sets: &[&str]| {
        let cfg = table2(sets);
        let est = EstimatorModel::from_config(&cfg).unwrap();
        let built = AsBuilt::from_config(&cfg).unwrap();
        analyse("table2", &cfg.params, &built, &cfg.config.control, &est)
    };
    let default = analysed(&[]);
    assert!(default.stable, "{}", default.spectral_radius_over_span);
    // One tick of latency: 6 states; a 2-state filter and a 1-sample delay
    // line on each of 12 signals: 36.
    assert_eq!(default.states, 162 + 6 + 36);
    let ideal = analysed(&[
        "plant.compute_latency_ticks=0",
        "sensor_noise.anti_alias_per_rate=0",
        "sensor_noise.adc_delay_s=0",
    ]);
    assert!(ideal.stable);
    assert_eq!(ideal.states, 162);
    for too_much in [
        "plant.compute_latency_ticks=10",
        "sensor_noise.anti_alias_per_rate=0.004",
    ] {
        let r = analysed(&[too_much]);
        assert!(!r.stable, "{too_much}: {}", r.spectral_radius_over_span);
    }
}

/// The loop margins are the eigenvalues' verdict seen from the frequency
/// response: the gain margin is the force-constant scale at which the loop
/// goes unstable, the delay margin the compute latency at which it does, and
/// the paper's configuration meets the 6 dB and 30°.
#[test]
fn the_margins_predict_where_the_loop_goes_unstable() {
    use maglev_analysis::stability::{dof_margins, radius_over_span, tick_map};
    let load = |sets: &[String]| table2(sets);
    let nominal = load(&[]);
    let est = EstimatorModel::from_config(&nominal).unwrap();
    let built = AsBuilt::from_config(&nominal).unwrap();
    let control = &nominal.config.control;
    let margins = dof_margins(&nominal.params, &built, control, &est);
    let least = margins
        .iter()
        .map(|d| d.least)
        .reduce(|a, b| a.least(&b))
        .unwrap();
    println!("least margins of table2: {least:?}");
    assert!(
        margins
            .iter()
            .all(|d| d.by_centring_weight.iter().all(|w| w.margins.met())),
        "{margins:#?}"
    );
    let stable = |sets: &[String]| {
        let cfg = load(sets);
        let built = AsBuilt::from_config(&cfg).unwrap();
        let map = tick_map(&cfg.params, &built, &cfg.config.control, &est, 0.0);
        radius_over_span(&map, 1.0 / cfg.config.control.rate_hz).0 < 1.0
    };
    // Every coil stronger by the gain margin's factor, less or more 10 %.
    let factor = 10f64.powf(least.gain_margin_up_db.unwrap() / 20.0);
    let coils = |k: f64| {
        vec![format!(
            "truth.actuators.force_constant_scale=[{k}, {k}, {k}, {k}, {k}, {k}, {k}, {k}]"
        )]
    };
    assert!(stable(&coils(0.9 * factor)), "×{}", 0.9 * factor);
    assert!(!stable(&coils(1.1 * factor)), "×{}", 1.1 * factor);
    // The delay margin in ticks, on top of the configured latency.
    let dt = 1.0 / control.rate_hz;
    let extra = least.delay_margin_s.unwrap() / dt;
    let latency = |t: f64| vec![format!("plant.compute_latency_ticks={}", t as u32)];
    let base = nominal.config.plant.compute_latency_ticks as f64;
    assert!(stable(&latency(base + (extra - 0.3).floor())), "{extra}");
    assert!(!stable(&latency(base + (extra + 0.3).ceil())), "{extra}");
}

/// `[plant.coil_drive] drive = "circuit"`: the back-EMF's 12 states join the
/// plant block, and the loop stays stable with its margins (docs/coil.md:
/// they move by tenths of a dB and of a degree).
#[test]
fn the_circuit_drive_is_modelled_and_stable() {
    use maglev_analysis::stability::analyse_with_margins;
    let load = |sets: &[&str]| table2(sets);
    let lag = load(&[]);
    let circ = load(&["plant.coil_drive.drive=circuit"]);
    let est = EstimatorModel::from_config(&circ).unwrap();
    let built = AsBuilt::from_config(&circ).unwrap();
    assert!(built.coil.is_some());
    let r = analyse_with_margins("table2", &circ.params, &built, &circ.config.control, &est);
    let lag_built = AsBuilt::from_config(&lag).unwrap();
    let r_lag = analyse("table2", &lag.params, &lag_built, &lag.config.control, &est);
    assert_eq!(r.states, r_lag.states + 12);
    assert!(r.stable, "|λ|^N {}", r.spectral_radius_over_span);
    assert_eq!(r.margins_met, Some(true));
}

/// On the ground the bias currents carry the weight, and a PSD axis error
/// turns translation into a misread tilt: gravity, put back along it,
/// enters the platform branch of the solved acceleration as a sideways
/// spring g·E·x. The analysis models both (`tick_map::weight_stiffness`,
/// in the plant's K so the modelled accelerometers feel the turned support
/// as the real ones do, and the estimator's gravity put back), and predicts
/// what the nonlinear run shows: with the PSD axis errors of a drawn plant
/// (`maglev montecarlo --scenario table2-ground`, seed 5) the loop is
/// stable in orbit; on the ground it is unstable with the noise model's
/// share of the platform branch in x and y, where the run keeps being
/// captured, and stable with the base branch alone, where it is not.
#[test]
fn the_ground_weight_and_tilt_are_modelled() {
    let psd_axes = "truth.sensor_geometry.psd_axis_error_deg=[[-0.47178585339883683, 0.2985185572463589, 0.4618128640059227], [0.19858018665370392, 0.20345984485496615, -0.3586953055143496], [-0.26168025711629034, 0.43942533177840115, 0.39887965688121874], [-0.32759563545227244, 0.35359008561991523, 0.32823922024336616], [0.21285538730732945, 0.05774729026833947, 0.3773650842774301], [-0.39104285182197795, -0.2421110420333185, -0.036386010808298175], [-0.0004953472435841322, -0.47412780711858327, 0.38798469126549917], [0.3968802119887065, -0.14390253735428898, 0.4382628119419505]]";
    let load = |scenario: &str, sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Loaded::load(
            &Source::paper(),
            &Source::scenario(scenario).unwrap(),
            &sets,
        )
        .unwrap()
    };
    let verdict = |cfg: &Loaded| {
        let est = EstimatorModel::from_config(cfg).unwrap();
        let built = AsBuilt::from_config(cfg).unwrap();
        analyse("ground", &cfg.params, &built, &cfg.config.control, &est)
    };
    let cfg = load("table2-ground", &[]);
    let nominal = ground_with_margins(&cfg);
    assert!(nominal.stable, "{}", nominal.spectral_radius_over_span);
    assert_eq!(nominal.margins_met, Some(true));
    assert!(verdict(&load("table2", &[psd_axes])).stable);
    // Seed 5's PSD axes on the ground: with the noise model's share of the
    // platform branch in x and y (0.5) the spring g·E·x makes the loop
    // unstable (e-folding in 2.8 s), with the base branch alone (the
    // paper's share 1) it is stable — and the nonlinear runs agree below.
    let half = "estimator.ground_xy_base_share=0.5";
    assert!(verdict(&load("table2-ground", &[psd_axes])).stable);
    assert!(!verdict(&load("table2-ground", &[psd_axes, half])).stable);
    use maglev_analysis::Analysed;
    let captures = |sets: &[&str]| {
        maglev_launch::Run::new(
            &load("table2-ground", sets),
            maglev_launch::sim::RunOptions {
                control_on: true,
                seed: 1,
            },
        )
        .analysed()
        .unwrap()
        .summary
        .metrics
        .capture_episodes_after_levitate
    };
    assert_eq!(captures(&[]), 0);
    assert_eq!(captures(&[psd_axes]), 0);
    assert!(captures(&[psd_axes, half]) > 0);
}

/// The fusion corner on the ground (`docs/ground.md`, "The fusion corner on
/// the ground"): seed 9's PSD axes (`maglev montecarlo --scenario
/// table2-ground`) read its translations as tilts, and what the fusion's
/// high-pass lets through of the gravity put back along them grows a slow
/// x–y mode at 0.015 Hz with the isolation blend alone (centring weight 0)
/// when the corner is at orbit's 1 Hz; at table2-ground's 2 Hz the loop is
/// stable at every weight, with its margins.
#[test]
fn on_the_ground_the_fusion_corner_keeps_the_psd_tilt_out() {
    let psd_axes = "truth.sensor_geometry.psd_axis_error_deg=[[-0.331461759790457, -0.22306246365461652, 0.2517149428691927], [0.3403198116069628, -0.23744214401840485, -0.18490276792903243], [-0.23325183793587118, 0.14109847612850912, 0.4077875878803148], [-0.48521955539806627, -0.4848683689748001, 0.36153002206869833], [0.37818506456986545, 0.07225467578451761, -0.24946389847006673], [-0.05269232156655612, 0.40801011975957246, 0.0123721848233308], [-0.355396979583392, 0.4477668555747245, -0.25651465309406646], [0.25941826597955253, 0.26037443141361716, 0.4458280813360984]]";
    let load = |sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Loaded::load(
            &Source::paper(),
            &Source::scenario("table2-ground").unwrap(),
            &sets,
        )
        .unwrap()
    };
    let cfg = load(&[psd_axes]);
    assert_eq!(cfg.config.estimator.fusion_corner_hz, 2.0);
    let held = ground_with_margins(&cfg);
    assert!(held.stable, "{}", held.spectral_radius_over_span);
    assert_eq!(held.margins_met, Some(true));
    let cfg = load(&[psd_axes, "estimator.fusion_corner_hz=1.0"]);
    let est = EstimatorModel::from_config(&cfg).unwrap();
    let built = AsBuilt::from_config(&cfg).unwrap();
    let orbit_corner = analyse("ground", &cfg.params, &built, &cfg.config.control, &est);
    assert!(!orbit_corner.stable);
    for w in &orbit_corner.by_centring_weight {
        // Only the isolation blend alone grows, and slowly (|λ| per tick
        // 1.0000025: e-folding in ≈ 80 s); the centring blend holds it.
        assert_eq!(w.stable, w.centring_weight > 0.0, "{w:?}");
        assert!(w.spectral_radius < 1.00001, "{w:?}");
    }
}

/// The force constant's gradient with position (`docs/chain.md`) acts about
/// rest where the ground's bias currents flow: every coil 0.8 /m (a coil
/// 0.5 mm off centre, the dispersion's edge) is a stiffness of ≈ ±2.7
/// N·m/rad in rx/ry that the allocator does not know. The loop holds it,
/// with its margins, as the nonlinear run does (it isolates and is never
/// captured).
#[test]
fn the_force_constant_gradient_is_modelled_and_held() {
    let grad = "truth.actuators.force_constant_gradient_per_m=[0.8,0.8,0.8,0.8,0.8,0.8,0.8,0.8]";
    let cfg = Loaded::load(
        &Source::paper(),
        &Source::scenario("table2-ground").unwrap(),
        &[grad.to_string()],
    )
    .unwrap();
    let r = ground_with_margins(&cfg);
    assert!(r.stable, "{}", r.spectral_radius_over_span);
    assert_eq!(r.margins_met, Some(true));
    use maglev_analysis::Analysed;
    let summary = maglev_launch::Run::new(
        &cfg,
        maglev_launch::sim::RunOptions {
            control_on: true,
            seed: 1,
        },
    )
    .analysed()
    .unwrap()
    .summary;
    assert_eq!(summary.metrics.capture_episodes_after_levitate, 0);
    assert_eq!(summary.collisions, 0);
}
