//! The same seed gives identical bits of every output of every node on every
//! tick; another seed does not.

use maglev_launch::config::{Loaded, Source};
use maglev_launch::sim::{ClosedLoop, RunOptions, TickRecord};

fn bits(r: &TickRecord) -> Vec<u64> {
    let mut v = Vec::with_capacity(160);
    let mut f = |xs: &[f64]| v.extend(xs.iter().map(|x| x.to_bits()));
    f(&r.sensors.base_accel_mps2);
    f(&r.sensors.platform_accel_mps2);
    f(&r.sensors.psd_m);
    f(&r.truth.platform_pose);
    f(&r.truth.platform_acc);
    f(&r.estimate.rel_pose);
    f(&r.estimate.rel_vel);
    f(&r.estimate.platform_acc);
    f(&r.estimate.base_acc);
    f(&r.estimate.abs_vel);
    f(&r.estimate.abs_disp);
    for w in [&r.wrench_abs, &r.wrench_rel] {
        f(&w.filtered);
        f(&w.unfiltered);
        f(&w.centring);
        f(&w.sliding);
    }
    f(&r.supervision.gap_fraction);
    f(&[r.supervision.capture_weight, r.supervision.max_gap_fraction]);
    f(&r.coils.current_cmd_a);
    f(&r.coils.achieved);
    f(&[r.coils.saturation_scale]);
    v.push(r.supervision.mode as u64);
    v.push(r.estimate.valid as u64);
    v
}

fn run(seed: u64, scenario: &str) -> Vec<Vec<u64>> {
    let cfg = Loaded::load(
        &Source::paper(),
        &Source::scenario(scenario).unwrap(),
        &["duration_s=3".into(), "analysis_window_s=[0.0, 3.0]".into()],
    )
    .unwrap();
    let mut sim = ClosedLoop::new(
        &cfg,
        RunOptions {
            control_on: true,
            seed,
        },
    )
    .unwrap();
    let mut out = Vec::new();
    sim.run(|r| out.push(bits(r))).unwrap();
    out
}

#[test]
fn same_seed_same_bits_on_every_tick() {
    for scenario in ["table2", "step"] {
        let a = run(7, scenario);
        let b = run(7, scenario);
        assert_eq!(a.len(), 15_000);
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "{scenario}: tick {k} differs");
        }
        let c = run(8, scenario);
        assert_ne!(a, c, "{scenario}: another seed must give other noise");
    }
}

/// DESIGN.md: the transport is a choice at launch, never a change to a node.
/// One thread per node on crossbeam channels gives the same bits as one thread.
#[test]
fn threads_give_the_same_bits_as_one_thread() {
    for scenario in ["table2", "step"] {
        let cfg = Loaded::load(
            &Source::paper(),
            &Source::scenario(scenario).unwrap(),
            &["duration_s=3".into(), "analysis_window_s=[0.0, 3.0]".into()],
        )
        .unwrap();
        let opts = RunOptions {
            control_on: true,
            seed: 3,
        };
        let mut one = Vec::new();
        ClosedLoop::new(&cfg, opts)
            .unwrap()
            .run(|r| one.push(bits(r)))
            .unwrap();
        let mut threaded = Vec::new();
        maglev_launch::threads::run_threads(&cfg, opts, |r| threaded.push(bits(r))).unwrap();
        assert_eq!(one.len(), threaded.len());
        for (k, (a, b)) in one.iter().zip(&threaded).enumerate() {
            assert_eq!(a, b, "{scenario}: tick {k} differs between transports");
        }
    }
}
