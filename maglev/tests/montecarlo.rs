//! `maglev montecarlo` end to end: the CI's short campaign (10 drawn plants
//! on table2 cut to 6 s, each also analysed for stability and margins) and
//! its input errors. The 100-run campaigns of
//! issue 11 are documented commands (docs/REPRODUCTION.md).

use std::process::Command;

fn maglev(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_maglev"))
        .args(args)
        .output()
        .expect("maglev runs")
}

#[test]
fn ten_drawn_plants_all_isolate_above_table2_without_contact() {
    let json = std::env::temp_dir().join(format!("maglev-mc-{}.json", std::process::id()));
    let out = maglev(&[
        "montecarlo",
        "--runs",
        "10",
        "--quiet",
        "--set",
        "duration_s=6",
        "--set",
        "analysis_window_s=[2.0, 6.0]",
        "--json",
        json.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mc: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json);
    assert_eq!(mc["runs"], 10);
    assert_eq!(mc["failed_runs"], 0);
    assert_eq!(mc["collisions"], 0, "{text}");
    assert_eq!(mc["above_table2_every_dof"], 10, "{text}");
    // Each drawn plant's linearised loop: stable, with 6 dB and 30°.
    assert_eq!(mc["runs_stable"], 10, "{text}");
    assert_eq!(mc["runs_margins_met"], 10, "{text}");
    assert!(mc["phase_margin_deg"]["min"].as_f64().unwrap() >= 30.0);
    let drawn = mc["drawn"].as_array().unwrap();
    assert_eq!(drawn.len(), 10);
    // Every plant is its own: ten different masses, seeds 1..=10.
    let mut masses: Vec<String> = drawn
        .iter()
        .map(|d| d["truth"][0].as_str().unwrap().to_string())
        .collect();
    masses.dedup();
    assert_eq!(masses.len(), 10);
    assert_eq!(drawn[9]["seed"], 10);
    assert!(text.contains("worst run #") && text.contains("maglev run --scenario table2 --seed"));
}

#[test]
fn bad_campaigns_are_one_line_errors() {
    for (args, says) in [
        (vec!["--runs", "0"], "--runs 0"),
        (vec!["--trans-hz", "0.1,nan"], "--trans-hz NaN"),
        (
            vec!["--set", "dispersions.mass_rel=2"],
            "dispersions.mass_rel",
        ),
        (
            vec!["--set", "dispersions.amplifier_time_constant_s=[0.0, 1e-3]"],
            "amplifier_time_constant_s",
        ),
        (vec!["--trans-axes", "w"], "invalid value 'w'"),
    ] {
        let mut a = vec!["montecarlo"];
        a.extend(args);
        let out = maglev(&a);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{a:?}: {err}");
        assert!(err.contains(says), "{a:?}: {err}");
    }
}
