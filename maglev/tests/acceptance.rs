//! Issue 2's acceptance checks on the nonlinear closed loop, in one process.
//! Each test states the requirement it measures.

use maglev_analysis::isolation::PAPER_TABLE2_RATIO;
use maglev_analysis::transmissibility::{transmissibility, transmissibility_point};
use maglev_analysis::Analysed;
use maglev_launch::config::{Loaded, Source};
use maglev_launch::sim::RunOptions;
use maglev_launch::Run;
use model::linear::linearize;
use model::DOF_NAMES;

fn load(scenario: &str, sets: &[&str]) -> Loaded {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Loaded::load(
        &Source::paper(),
        &Source::scenario(scenario).unwrap(),
        &sets,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

const ON: RunOptions = RunOptions {
    control_on: true,
    seed: 1,
};

/// Every DOF's ratio at or above Table 2's.
fn assert_above_table2(r: &maglev_analysis::summary::Summary, what: &str) {
    for (i, d) in r.isolation.as_array().iter().enumerate() {
        let ratio = d.ratio.expect("every DOF is excited");
        assert!(
            ratio >= PAPER_TABLE2_RATIO[i],
            "{what} {}: ratio {ratio:.4} < Table 2's {}",
            DOF_NAMES[i],
            PAPER_TABLE2_RATIO[i]
        );
    }
}

/// `maglev run --scenario table2`, sensor noise on: ratio ≥ Table 2 in every
/// DOF, no collision, gap never reached.
#[test]
fn table2_isolation_meets_the_paper() {
    let r = Run::new(&load("table2", &[]), ON)
        .analysed()
        .unwrap()
        .summary;
    assert!(r.noise);
    assert_above_table2(&r, "table2");
    assert_eq!(r.collisions, 0);
    assert!(
        r.max_gap_fraction < 1.0,
        "max gap fraction {}",
        r.max_gap_fraction
    );
}

/// `maglev run --scenario table2-ground` (issue 11): the paper's experiment
/// as it was run — gravity on, bias currents trimmed while levitating, the
/// estimator levelled on a quiet base — with noise and the realistic chain,
/// and a plant 3 % lighter and a coil set 5 % weaker than the model: above
/// Table 2 in every DOF, no capture after the levitation, no collision.
#[test]
fn table2_on_the_ground_meets_the_paper() {
    for sets in [
        &[][..],
        &[
            "truth.platform.mass_kg=15.52",
            "truth.actuators.force_constant_n_per_a=19.0",
        ][..],
    ] {
        let r = Run::new(&load("table2-ground", sets), ON)
            .analysed()
            .unwrap()
            .summary;
        assert!(r.noise);
        assert_above_table2(&r, &format!("table2-ground {sets:?}"));
        assert_eq!(r.collisions, 0, "{sets:?}");
        assert_eq!(r.metrics.capture_episodes_after_levitate, 0, "{sets:?}");
        assert!(
            r.max_gap_fraction < 0.85,
            "{sets:?}: gap {}",
            r.max_gap_fraction
        );
    }
}

/// The passive platform (control off) is what the cables allow: at 5 Hz it
/// isolates far less than the loop.
#[test]
fn control_off_isolates_less() {
    let cfg = load("table2", &[]);
    let on = Run::new(&cfg, ON).analysed().unwrap().summary;
    let off = Run::new(
        &cfg,
        RunOptions {
            control_on: false,
            ..ON
        },
    )
    .analysed()
    .unwrap()
    .summary;
    for i in 0..6 {
        let (a, b) = (on.isolation.as_array()[i], off.isolation.as_array()[i]);
        assert!(
            a.platform_pp < 0.5 * b.platform_pp,
            "{}: on {a:?} off {b:?}",
            DOF_NAMES[i]
        );
    }
}

/// `--control off` transmissibility agrees with the frequency response of
/// `maglev linearize`'s M, C, K within 1 %, on x, y and z.
#[test]
fn passive_transmissibility_matches_the_linear_model() {
    let cfg = load("table2", &[]);
    let lin = linearize(&cfg.params);
    let off = RunOptions {
        control_on: false,
        seed: 1,
    };
    for axis in 0..3 {
        let freqs = [0.2, 0.97, 3.0, 20.0, 100.0];
        let t = transmissibility(&cfg, axis, &freqs, off, false, false).unwrap();
        for p in &t.points {
            let expect = lin.base_transmissibility(axis, p.freq_hz)[axis].norm();
            assert!(
                (p.ratio - expect).abs() <= 0.01 * expect,
                "{} at {} Hz: simulated {} vs linear {}",
                DOF_NAMES[axis],
                p.freq_hz,
                p.ratio,
                expect
            );
        }
    }
}

/// With control on: ≤ −20 dB from 0.1 to 100 Hz, and below the passive curve
/// from 0.05 Hz up (a coarse grid here; `maglev transmissibility` gives the fine
/// one). Measured as a transfer function, sensor noise off (docs/control.md).
#[test]
fn controlled_transmissibility_is_below_minus_20_db_and_the_passive_curve() {
    let cfg = load("table2", &[]);
    let lin = linearize(&cfg.params);
    for axis in 0..3 {
        for f in [0.05, 0.1, 1.0, 10.0, 100.0] {
            let r = transmissibility_point(&cfg, axis, f, ON, false).unwrap();
            let db = 20.0 * r.log10();
            let passive = lin.base_transmissibility(axis, f)[axis].norm();
            assert!(
                r < passive,
                "{} at {f} Hz: {r} not below passive {passive}",
                DOF_NAMES[axis]
            );
            if f >= 0.1 {
                assert!(db <= -20.0, "{} at {f} Hz: {db:.1} dB", DOF_NAMES[axis]);
            }
        }
    }
}

/// sine-track: the relative displacement stays below 0.1 mm (5 % of the 2 mm
/// base motion) after the first 60 s.
#[test]
fn sine_track_follows_the_base() {
    let r = Run::new(&load("sine-track", &[]), ON)
        .analysed()
        .unwrap()
        .summary;
    assert_eq!(r.analysis_window_s[0], 60.0);
    let max_rel = r.metrics.max_rel_in_window[0];
    assert!(max_rel < 1e-4, "relative x after 60 s: {max_rel:e} m");
    assert_eq!(r.collisions, 0);
}

/// step: the gap is never exceeded, with and without control; with control the
/// platform feels less of the step.
#[test]
fn step_never_touches_the_gap() {
    let cfg = load("step", &[]);
    let on = Run::new(&cfg, ON).analysed().unwrap().summary;
    let off = Run::new(
        &cfg,
        RunOptions {
            control_on: false,
            ..ON
        },
    )
    .analysed()
    .unwrap()
    .summary;
    for s in [&on, &off] {
        assert_eq!(s.collisions, 0);
        assert!(s.max_gap_fraction < 1.0);
    }
    for i in 0..3 {
        assert!(on.metrics.peak_platform_acc[i] < off.metrics.peak_platform_acc[i]);
    }
}

/// A long quiet base: the blended loops neither diverge slowly nor walk the
/// platform into the gap (DESIGN.md: a weak relative loop can diverge over tens
/// of minutes, which a 20 s run never shows).
#[test]
fn twenty_minutes_of_quiet_base_stay_centred() {
    let quiet = Source {
        name: "quiet.toml".into(),
        text: "description = \"quiet base\"\nduration_s = 1200.0\nanalysis_window_s = [600.0, 1200.0]\n".into(),
    };
    let cfg = Loaded::load(&Source::paper(), &quiet, &[]).unwrap();
    let r = Run::new(&cfg, ON).analysed().unwrap();
    assert_eq!(r.summary.collisions, 0);
    assert!(
        r.summary.max_gap_fraction < 1.0,
        "gap {}",
        r.summary.max_gap_fraction
    );
    // No slow divergence: the second ten minutes stay clear of the gap too.
    let h = &r.analysis.history;
    let half = h.t_s.len() / 2;
    let peak =
        |range: std::ops::Range<usize>| h.max_gap[range].iter().fold(0.0f64, |m, g| m.max(*g));
    let (first, second) = (peak(0..half), peak(half..h.t_s.len()));
    assert!(
        second < 1.0,
        "second half reached gap use {second} (first half {first})"
    );
}
