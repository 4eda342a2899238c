//! Injected faults on the command line and in scenario files: refused with
//! one line when impossible, recorded, and replayed bit for bit.

mod common;
use common::{maglev_in, scratch, text, Scratch};
use maglev_analysis::isolation::PAPER_TABLE2_RATIO;

use std::path::Path;
use std::process::Command;

fn tmp(name: &str) -> Scratch {
    scratch("faults", name)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("the JSON written"))
        .expect("valid JSON")
}

const SHORT: [&str; 6] = [
    "--scenario",
    "table2",
    "--set",
    "duration_s=2",
    "--set",
    "analysis_window_s=[1.0, 2.0]",
];

#[test]
fn impossible_faults_are_one_line_errors() {
    let d = tmp("bad");
    for (fault, needle) in [
        ("psd_m[9]:nan@1", "psd_m[0-7]"),
        ("coil[0]:nan@1", "cannot be nan"),
        ("psd_m[0]:nan@5", "outside the run"),
        ("psd_m[0]:bias_step@1", "needs one"),
        ("psd_m[0]:nan", "expected TARGET:KIND@START"),
        ("psd_m[0]:stuck@1=inf", "finite"),
    ] {
        let out = maglev_in(
            &d.0,
            &[
                &["run", "--no-record", "--quiet", "--fault", fault][..],
                &SHORT,
            ]
            .concat(),
        );
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{fault}: {stderr}");
        assert_eq!(
            stderr.trim_end().lines().count(),
            1,
            "{fault}: one line: {stderr}"
        );
        assert!(
            stderr.contains(needle),
            "{fault}: expected {needle:?} in {stderr}"
        );
    }
}

#[test]
fn a_faulted_run_records_its_faults_and_replays_bit_for_bit() {
    let d = tmp("replay");
    let faults = [
        "--fault",
        "psd_m[3]:noise_burst@0.5..1.5=2e-6",
        "--fault",
        "coil[1]:half_gain@1",
        "--fault",
        "base_accel_mps2[2]:bias_step@1.2=1e-4",
    ];
    let out = maglev_in(
        &d.0,
        &[
            &[
                "run",
                "--quiet",
                "--record",
                "f.mcap",
                "--summary",
                "f.json",
            ][..],
            &SHORT,
            &faults,
        ]
        .concat(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let rec = replay::read(&d.0.join("f.mcap")).expect("the recording reads");
    let specs = rec
        .attachment_text("node-specs.json")
        .expect("the specs attached");
    for needle in ["noise_burst", "half_gain", "bias_step", "coil[1]"] {
        assert!(specs.contains(needle), "{needle} in the plant's spec");
    }
    let out = maglev_in(&d.0, &["replay", "f.mcap", "--all", "--quiet"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", text(&out.stderr));
    assert_eq!(stdout.matches("identical").count(), 6, "{stdout}");

    // The same run without the faults is another run: they reached the plant.
    let out = maglev_in(
        &d.0,
        &[
            &["run", "--quiet", "--no-record", "--summary", "plain.json"][..],
            &SHORT,
        ]
        .concat(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_ne!(
        json(&d.0.join("f.json"))["metrics"],
        json(&d.0.join("plain.json"))["metrics"]
    );
}

#[test]
fn a_scenario_table_of_faults_is_the_command_line_s_run() {
    let d = tmp("table");
    let builtin = include_str!("../../config/scenarios/table2.toml");
    let scenario = format!(
        "{builtin}\n[[faults]]\ntarget = \"coil[4]\"\nkind = \"stuck\"\nstart_s = 1.0\n\n\
         [[faults]]\ntarget = \"platform_accel_mps2[3]\"\nkind = \"dropout\"\nstart_s = 1.5\nend_s = 1.6\n"
    );
    std::fs::write(d.0.join("t2f.toml"), scenario).unwrap();
    let common = [
        "--set",
        "duration_s=2",
        "--set",
        "analysis_window_s=[1.0, 2.0]",
        "--quiet",
        "--no-record",
    ];
    let from_file = maglev_in(
        &d.0,
        &[
            &["run", "--scenario", "t2f.toml", "--summary", "file.json"][..],
            &common,
        ]
        .concat(),
    );
    // The dropout is found (a platform channel alike for 5 ticks): Safe
    // centres on the PSDs for the rest of the run, a failed run.
    assert_eq!(
        from_file.status.code(),
        Some(3),
        "{}",
        text(&from_file.stderr)
    );
    assert!(text(&from_file.stderr).contains("Safe (centring on the PSDs"));
    let from_cli = maglev_in(
        &d.0,
        &[
            &["run", "--scenario", "table2", "--summary", "cli.json"][..],
            &common,
            &[
                "--fault",
                "coil[4]:stuck@1",
                "--fault",
                "platform_accel_mps2[3]:dropout@1.5..1.6",
            ],
        ]
        .concat(),
    );
    assert_eq!(
        from_cli.status.code(),
        Some(3),
        "{}",
        text(&from_cli.stderr)
    );
    assert_eq!(
        json(&d.0.join("file.json"))["metrics"],
        json(&d.0.join("cli.json"))["metrics"]
    );
}

/// A railed amplifier (2 A on coil 3 whatever its command): before the
/// coils were measured it pushed the platform into the stops and Safe cut
/// the rest (8 of 8 campaign runs collided). Now its current gives it away
/// within a few ticks, its amplifier is inhibited and the other seven fly
/// on: no collision, no Safe, the coil named in the summary.
#[test]
fn a_railed_amplifier_is_found_from_its_current_and_flown_around() {
    let d = tmp("railed");
    let out = maglev_in(
        &d.0,
        &[
            &[
                "run",
                "--no-record",
                "--quiet",
                "--summary",
                "s.json",
                "--fault",
                "coil[2]:saturated@1",
            ][..],
            &SHORT,
        ]
        .concat(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let s = json(&d.0.join("s.json"));
    let f = &s["metrics"]["failures"];
    assert_eq!(f["failed_coils_ever"], 1 << 2, "{f}");
    let found = f["first_failed_coil_s"].as_f64().expect("found");
    assert!((1.0..1.01).contains(&found), "found at {found} s");
    assert_eq!(s["collisions"], 0);
    assert!(s["max_gap_fraction"].as_f64().unwrap() < 0.5, "{s}");
}

/// The campaign on a few faults: every row names its fault and the command
/// that reproduces it, that command gives the row's numbers, and the exit
/// code says whether any fault ended in a collision or a non-finite command.
#[test]
fn the_fault_campaign_reports_each_fault_with_the_run_that_reproduces_it() {
    let d = tmp("campaign");
    let out = maglev_in(
        &d.0,
        &[
            "faults",
            "--scenario",
            "table2",
            "--only",
            "psd_m[5]",
            "--at-s",
            "2",
            "--duration-s",
            "4",
            "--settle-s",
            "1",
            "--quiet",
            "--json",
            "c.json",
        ],
    );
    let c = json(&d.0.join("c.json"));
    let runs = c["runs"].as_array().expect("runs");
    let faults: Vec<&str> = runs.iter().map(|r| r["fault"].as_str().unwrap()).collect();
    assert_eq!(
        faults,
        [
            "psd_m[5]:nan@2",
            "psd_m[5]:stuck@2",
            "psd_m[5]:dropout@2",
            "psd_m[5]:bias_step@2=0.0001"
        ]
    );
    let failed = runs.iter().any(|r| {
        r["collisions"].as_u64().unwrap() > 0 || r["nonfinite_commands"].as_u64().unwrap() > 0
    });
    assert_eq!(
        out.status.code(),
        Some(if failed { 3 } else { 0 }),
        "{}",
        text(&out.stderr)
    );
    for key in [
        "detected",
        "detect_latency_s",
        "action",
        "max_gap_fraction",
        "ratio_after",
    ] {
        assert!(runs[0].get(key).is_some(), "{key} in every row");
    }
    // The stuck channel's run, again with `maglev run`.
    let row = &runs[1];
    let command = row["command"].as_str().unwrap();
    let rest = command.strip_prefix("maglev ").expect("a maglev command");
    let again = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "exec \"$0\" {rest} --quiet --no-record --summary again.json"
        ))
        .arg(env!("CARGO_BIN_EXE_maglev"))
        .current_dir(&d.0)
        .output()
        .unwrap();
    assert!(
        matches!(again.status.code(), Some(0 | 3)),
        "{}",
        text(&again.stderr)
    );
    let s = json(&d.0.join("again.json"));
    assert_eq!(s["collisions"], row["collisions"]);
    assert_eq!(s["max_gap_fraction"], row["max_gap_fraction"]);
}

/// Issue 12: a base accelerometer channel lost. Before, the estimate fell
/// to the PSDs alone, the supervisor centred on them and isolation was gone
/// (ratio 0.227 in table2, exit 3 for Safe). Now the platform's set and the
/// PSDs fly on: no Safe, the channel named, every DOF above the paper's
/// Table 2.
#[test]
fn a_lost_base_channel_is_flown_around_and_isolation_holds() {
    let d = tmp("base-lost");
    let (out, s) = run_with_summary(
        &d.0,
        &[
            "--set",
            "duration_s=6",
            "--set",
            "analysis_window_s=[4.0, 6.0]",
            "--fault",
            "base_accel_mps2[3]:nan@2",
        ],
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let f = &s["metrics"]["failures"];
    assert_eq!(f["rejected_channels_ever"], 1 << 3, "{f}");
    assert_eq!(s["collisions"], 0);
    let dofs = ["x", "y", "z", "rx", "ry", "rz"];
    for (dof, paper) in dofs.into_iter().zip(PAPER_TABLE2_RATIO) {
        let ratio = s["isolation"][dof]["ratio"].as_f64().expect("ratio");
        assert!(ratio > paper, "{dof}: {ratio} against Table 2's {paper}");
    }
}

/// `maglev run --no-record --quiet --summary s.json` of table2 with `extra`
/// in `dir`: the output and the summary (JSON null if none was written).
fn run_with_summary(dir: &Path, extra: &[&str]) -> (std::process::Output, serde_json::Value) {
    let _ = std::fs::remove_file(dir.join("s.json"));
    let out = maglev_in(
        dir,
        &[
            &[
                "run",
                "--no-record",
                "--quiet",
                "--summary",
                "s.json",
                "--scenario",
                "table2",
            ][..],
            extra,
        ]
        .concat(),
    );
    let s = std::fs::read_to_string(dir.join("s.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    (out, s)
}

/// A frozen estimator, played on ticks in one thread (issue 12: its
/// real-time verdict was the scheduler's): every node waiting on it and the
/// plant miss exactly the frozen ticks, the run's summary is the same every
/// time, and the held inputs are counted from the freeze's first tick.
#[test]
fn a_frozen_estimator_is_played_on_ticks_the_same_every_time() {
    let d = tmp("frozen");
    let args = [
        "--set",
        "duration_s=3",
        "--set",
        "analysis_window_s=[2.0, 3.0]",
        "--fault",
        "process[estimator]:freeze@1..1.5",
    ];
    let mut summaries = Vec::new();
    for _ in 0..2 {
        let (out, mut s) = run_with_summary(&d.0, &args);
        assert!(
            matches!(out.status.code(), Some(0 | 3)),
            "{}",
            text(&out.stderr)
        );
        s.as_object_mut().unwrap().remove("wall_s");
        s.as_object_mut().unwrap().remove("real_time_factor");
        summaries.push(s);
    }
    assert_eq!(summaries[0], summaries[1], "the same run twice");
    let s = &summaries[0];
    for process in [
        "plant",
        "estimator",
        "supervisor",
        "controller-abs",
        "controller-rel",
        "allocator",
    ] {
        assert_eq!(
            s["deadline_misses_by_process"][process], 2500,
            "{process}: {}",
            s["deadline_misses_by_process"]
        );
    }
    let f = &s["metrics"]["failures"];
    assert_eq!(f["stale_input_ticks"], 2500, "{f}");
    assert_eq!(f["first_stale_input_s"], 1.0, "{f}");
    assert!(f["ended_early_s"].is_null(), "{f}");
}

/// Every DOF's isolation ratio in summary `s` above the paper's Table 2.
fn above_table2(s: &serde_json::Value, when: &str) {
    let dofs = ["x", "y", "z", "rx", "ry", "rz"];
    for (dof, paper) in dofs
        .iter()
        .zip(maglev_analysis::isolation::PAPER_TABLE2_RATIO)
    {
        let r = s["isolation"][dof]["ratio"].as_f64().unwrap();
        assert!(r > paper, "{dof}: ratio {r} {when} (Table 2: {paper})");
    }
}

/// Issue 12 (Why): "a 0.5 s estimator stall … drives isolation to −6 … −8
/// at gap use 0.9". Frozen for 0.5 s at 10 s, the estimator catches up on
/// its backlog and every node after it in turn: over 12–20 s the platform
/// isolates above Table 2 in every DOF, without a capture. (Main bfcc954,
/// which stepped the missed ticks on the held input, gave ratio −9.31 here:
/// `maglev faults --scenario table2 --only process`, docs/faults.md.)
#[test]
fn a_half_second_estimator_stall_leaves_isolation_above_table2() {
    let d = tmp("stall-isolates");
    let (out, s) = run_with_summary(
        &d.0,
        &[
            "--set",
            "duration_s=20",
            "--set",
            "analysis_window_s=[12.0, 20.0]",
            "--fault",
            "process[estimator]:freeze@10..10.5",
        ],
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert_eq!(s["collisions"], 0);
    assert!(
        s["max_gap_fraction"].as_f64().unwrap() < 1.0,
        "{}",
        s["max_gap_fraction"]
    );
    above_table2(&s, "after the stall");
    assert_eq!(
        s["metrics"]["capture_episodes_after_levitate"], 0,
        "{}",
        s["metrics"]["transitions"]
    );
}

/// A killed process: the run ends 1 s later (the heartbeat timeout), exit
/// 3, the summary written up to then, the failure naming the process.
#[test]
fn a_killed_process_ends_the_run_by_the_watchdog() {
    let d = tmp("killed");
    let (out, s) = run_with_summary(
        &d.0,
        &[
            "--set",
            "duration_s=4",
            "--set",
            "analysis_window_s=[0.5, 4.0]",
            "--fault",
            "process[allocator]:kill@1",
        ],
    );
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("no heartbeat from allocator"), "{stderr}");
    let why = s["failure"].as_str().expect("a failure");
    assert!(
        why.contains("no heartbeat from allocator since tick 5000"),
        "{why}"
    );
    let ended = s["metrics"]["failures"]["ended_early_s"].as_f64().unwrap();
    assert!((ended - 2.0).abs() < 1e-3, "ended at {ended} s");
}

/// Process faults run in one thread (not recorded) and on processes;
/// message faults in one thread only: anything else is a one-line usage
/// error, and a plain `maglev run` with one in one thread says it records
/// nothing (and does not).
#[test]
fn process_faults_are_refused_where_they_cannot_be_played() {
    let d = tmp("process-refused");
    let fault = "process[supervisor]:freeze@1..1.5";
    for (fault, extra, needle) in [
        (
            fault,
            &["--transport", "threads"][..],
            "--transport in-process",
        ),
        (fault, &["--record", "r.mcap"][..], "cannot be recorded"),
        (
            "message[coils]:lost@1..1.01",
            &["--transport", "threads"][..],
            "message[TOPIC]",
        ),
        (
            "message[coils]:lost@1..1.01",
            &["--transport", "processes"][..],
            "in one thread",
        ),
    ] {
        let out = maglev_in(
            &d.0,
            &[&["run", "--quiet", "--fault", fault][..], extra, &SHORT].concat(),
        );
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(needle), "{extra:?}: {stderr}");
    }
    let out = maglev_in(&d.0, &[&["run", "--fault", fault][..], &SHORT].concat());
    assert!(
        matches!(out.status.code(), Some(0 | 3)),
        "{}",
        text(&out.stderr)
    );
    assert!(
        text(&out.stdout).contains("not recorded"),
        "{}",
        text(&out.stdout)
    );
    assert!(!d.0.join("runs").exists(), "nothing recorded");
}

/// Issue 12 (Why): "accelerometer saturation is never flagged". Past its
/// range an accelerometer reads its rail: the estimator leaves the channel
/// out from the first tick and the summary says which. The base's six
/// (a 0.4 mg range against table2's base motion) are flown around on the
/// platform's set and the PSDs, still above Table 2; the platform's six
/// (5 µg) leave no absolute measurement, so the supervisor centres on the
/// PSDs (SafeCentre): off the stops, and a failed run, exit 3, saying why.
#[test]
fn saturated_accelerometers_are_flagged_and_flown_around_or_centred() {
    let d = tmp("saturated");
    let window = [
        "--set",
        "duration_s=6",
        "--set",
        "analysis_window_s=[3.0, 6.0]",
    ];
    let (out, s) = run_with_summary(
        &d.0,
        &[
            &window[..],
            &["--set", "sensor_noise.base_accel_range_g=0.0004"],
        ]
        .concat(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let f = &s["metrics"]["failures"];
    assert_eq!(f["rejected_channels_ever"], 0b11_1111, "{f}");
    assert_eq!(f["first_rejected_channel_s"], 0.0, "{f}");
    assert_eq!(s["collisions"], 0);
    above_table2(&s, "base accelerometers saturated");

    let (out, s) = run_with_summary(
        &d.0,
        &[
            &window[..],
            &["--set", "sensor_noise.platform_accel_range_g=0.000005"],
        ]
        .concat(),
    );
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("accelerometers out"), "{stderr}");
    let f = &s["metrics"]["failures"];
    assert_eq!(f["rejected_channels_ever"], 0b11_1111 << 6, "{f}");
    assert!(f["safe_centre_ticks"].as_u64().unwrap() > 29_000, "{f}");
    assert_eq!(f["safe_ticks"], 0, "coils never cut: {f}");
    assert_eq!(s["collisions"], 0);
    assert!(
        s["max_gap_fraction"].as_f64().unwrap() < 0.5,
        "{}",
        s["max_gap_fraction"]
    );
}
