//! `maglev run` records by default; `maglev replay` and `maglev report` on
//! files that are not what they should be: one line on stderr, exit code 2.

mod common;
use common::{maglev_in, scratch, text, Scratch};

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Output;

use msgs::Topic;
use replay::info::{self, RunInfo};

fn tmp(name: &str) -> Scratch {
    scratch("reccli", name)
}

/// Exit 2 and one line on stderr containing `needle`.
fn assert_usage_error(out: &Output, needle: &str) {
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains(needle), "expected {needle:?} in: {stderr}");
}

const SHORT: [&str; 4] = [
    "--set",
    "duration_s=1",
    "--set",
    "analysis_window_s=[0.5, 1.0]",
];

#[test]
fn run_records_by_default_into_runs_and_not_with_no_record() {
    let d = tmp("default");
    let out = maglev_in(&d.0, &[&["run", "--quiet"][..], &SHORT].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let files: Vec<_> = std::fs::read_dir(d.0.join("runs"))
        .expect("runs/ made")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    assert!(
        files[0].starts_with("table2-") && files[0].ends_with(".mcap"),
        "{files:?}"
    );
    let rec = replay::read(&d.0.join("runs").join(&files[0])).unwrap();
    assert_eq!(rec.messages.coils.len(), 5000);
    assert_eq!(rec.run.transport, "in-process");
    // A second run in the same second gets its own file.
    let out = maglev_in(&d.0, &[&["run", "--quiet"][..], &SHORT].concat());
    assert!(out.status.success());
    assert_eq!(std::fs::read_dir(d.0.join("runs")).unwrap().count(), 2);

    let d2 = tmp("none");
    let out = maglev_in(
        &d2.0,
        &[&["run", "--quiet", "--no-record"][..], &SHORT].concat(),
    );
    assert!(out.status.success());
    assert!(!d2.0.join("runs").exists());
    let out = maglev_in(
        &d2.0,
        &["run", "--quiet", "--no-record", "--record", "x.mcap"],
    );
    assert_eq!(
        out.status.code(),
        Some(2),
        "--record and --no-record conflict"
    );
}

#[test]
fn threads_recordings_replay_identically_too() {
    let d = tmp("threads");
    let out = maglev_in(
        &d.0,
        &[
            &[
                "run",
                "--quiet",
                "--transport",
                "threads",
                "--record",
                "t.mcap",
            ][..],
            &SHORT,
        ]
        .concat(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = maglev_in(&d.0, &["replay", "t.mcap", "--all", "--quiet"]);
    assert!(out.status.success(), "{}", text(&out.stdout));
    assert_eq!(
        text(&out.stdout).matches("identical: 5000 ticks").count(),
        6
    );
}

/// A hand-made MCAP with the run metadata and the given channels, each with
/// the schema version given.
fn handmade(path: &Path, topics: &[Topic], version: &str, clock: &str) {
    handmade_with(path, topics, version, clock, |_| {});
}

/// [`handmade`] with the run metadata changed by `edit`.
fn handmade_with(
    path: &Path,
    topics: &[Topic],
    version: &str,
    clock: &str,
    edit: impl FnOnce(&mut RunInfo),
) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(path).unwrap(),
    ))
    .unwrap();
    let meta = BTreeMap::from([("maglev_schema_version".to_string(), version.to_string())]);
    for t in topics {
        let (name, text) = replay::recorder::schema_of(*t);
        let s = w.add_schema(&name, "ros2msg", text.as_bytes()).unwrap();
        w.add_channel(s, &t.channel(), "cdr", &meta).unwrap();
    }
    let run = RunInfo {
        format_version: info::FORMAT_VERSION,
        schema_version: msgs::SCHEMA_VERSION,
        scenario: "table2".into(),
        control: "on".into(),
        rate_hz: 5000.0,
        ticks: 10,
        analysis_window_s: [0.0, 0.002],
        duration_s: 0.002,
        transport: "in-process".into(),
        clock: clock.into(),
        ..Default::default()
    };
    let mut run = run;
    edit(&mut run);
    w.write_metadata(&mcap::records::Metadata {
        name: info::RUN_METADATA.into(),
        metadata: info::to_map(&run),
    })
    .unwrap();
    w.finish().unwrap();
}

#[test]
fn bad_recordings_are_one_line_errors_with_exit_code_2() {
    let d = tmp("bad");
    let p = |n: &str| d.0.join(n).to_str().unwrap().to_string();

    std::fs::write(p("notes.mcap"), "these are notes\n").unwrap();
    for cmd in ["replay", "report"] {
        let mut args = vec![cmd.to_string(), p("notes.mcap")];
        if cmd == "replay" {
            args.push("--all".into());
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_usage_error(&maglev_in(&d.0, &args), "not an MCAP file");
    }
    assert_usage_error(
        &maglev_in(&d.0, &["report", &p("absent.mcap")]),
        "absent.mcap",
    );

    let current = msgs::SCHEMA_VERSION.to_string();
    let other = msgs::SCHEMA_VERSION + 1;
    handmade(
        &d.0.join("other.mcap"),
        &Topic::ALL,
        &other.to_string(),
        "lockstep",
    );
    assert_usage_error(
        &maglev_in(&d.0, &["replay", &p("other.mcap"), "--all"]),
        &format!(
            "schema version {other}; this build reads version {}",
            msgs::SCHEMA_VERSION
        ),
    );

    let without_sensors: Vec<Topic> = Topic::ALL
        .into_iter()
        .filter(|t| *t != Topic::Sensors)
        .collect();
    handmade(
        &d.0.join("nosensors.mcap"),
        &without_sensors,
        &current,
        "lockstep",
    );
    assert_usage_error(
        &maglev_in(
            &d.0,
            &["replay", &p("nosensors.mcap"), "--node", "estimator"],
        ),
        "no channel /sensors, which the estimator reads",
    );
    handmade(&d.0.join("empty.mcap"), &Topic::ALL, &current, "lockstep");
    assert_usage_error(
        &maglev_in(&d.0, &["replay", &p("empty.mcap"), "--node", "supervisor"]),
        "holds no message",
    );
    assert_usage_error(
        &maglev_in(&d.0, &["report", &p("empty.mcap")]),
        "which the report needs",
    );
    handmade(&d.0.join("rt.mcap"), &Topic::ALL, &current, "realtime");
    assert_usage_error(
        &maglev_in(&d.0, &["replay", &p("rt.mcap"), "--all"]),
        "real-time clock",
    );

    // Command-line mistakes.
    let out = maglev_in(&d.0, &["replay", &p("empty.mcap")]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "--node, --all or --publish is required"
    );
    let out = maglev_in(&d.0, &["replay", &p("empty.mcap"), "--node", "pilot"]);
    assert_eq!(out.status.code(), Some(2));
    let out = maglev_in(&d.0, &["replay", &p("empty.mcap"), "--all", "--speed", "2"]);
    assert_eq!(out.status.code(), Some(2), "--speed needs --publish");
}

#[test]
fn a_cut_recording_is_replayed_and_reported_as_far_as_it_goes() {
    let d = tmp("cut");
    let out = maglev_in(
        &d.0,
        &[&["run", "--quiet", "--record", "whole.mcap"][..], &SHORT].concat(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let whole = std::fs::read(d.0.join("whole.mcap")).unwrap();
    std::fs::write(d.0.join("cut.mcap"), &whole[..whole.len() / 2]).unwrap();
    let out = maglev_in(&d.0, &["replay", "cut.mcap", "--all", "--quiet"]);
    assert_usage_error(&out, "cut.mcap is truncated");
    let stdout = text(&out.stdout);
    assert_eq!(stdout.matches(": identical: ").count(), 6, "{stdout}");
    let out = maglev_in(&d.0, &["report", "cut.mcap", "--summary", "cut.json"]);
    assert_usage_error(&out, "the readable part was reported");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.0.join("cut.json")).unwrap()).unwrap();
    assert_eq!(s["scenario"], "table2");
    assert!(text(&out.stdout).contains("no end record"));
}

#[test]
fn report_draws_the_run_plots_from_a_recording() {
    let d = tmp("plots");
    let out = maglev_in(
        &d.0,
        &[&["run", "--quiet", "--record", "r.mcap"][..], &SHORT].concat(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = maglev_in(&d.0, &["report", "r.mcap", "--plots", "plots"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for f in [
        "displacement",
        "velocity",
        "acceleration",
        "relative",
        "spectrum",
        "third_octave",
    ] {
        let p = d.0.join("plots").join(format!("table2-{f}.png"));
        let size = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(size > 10_000, "{}: {size} bytes", p.display());
    }
}

#[test]
fn bad_playback_options_are_one_line_errors() {
    let d = tmp("publish");
    let out = maglev_in(
        &d.0,
        &[&["run", "--quiet", "--record", "r.mcap"][..], &SHORT].concat(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let base = ["replay", "r.mcap", "--publish", "--quiet"];
    assert_usage_error(
        &maglev_in(&d.0, &[&base[..], &["--skip", "gossip"]].concat()),
        "--skip gossip: no such topic",
    );
    assert_usage_error(
        &maglev_in(&d.0, &[&base[..], &["--speed=-1"]].concat()),
        "--speed",
    );
    assert_usage_error(
        &maglev_in(&d.0, &[&base[..], &["--run-id", "Not/Valid"]].concat()),
        "Not/Valid",
    );
    assert_usage_error(
        &maglev_in(&d.0, &[&base[..], &["--wait-subscribers", "0"]].concat()),
        "--wait-subscribers",
    );
    // Nobody listening within the wait: a failure of the run (exit 1), named.
    let out = maglev_in(
        &d.0,
        &[&base[..], &["--wait-subscribers", "0.2", "--speed", "0"]].concat(),
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("no subscriber"),
        "{}",
        text(&out.stderr)
    );
}

/// The run metadata is checked before anything is sized from it (issue 12:
/// `rate_hz` = 1e17 panicked on a capacity overflow, 0 gave a table of
/// zeros with exit 0): one line, exit 2, naming the field.
#[test]
fn impossible_run_metadata_is_refused() {
    let d = tmp("meta");
    let current = msgs::SCHEMA_VERSION.to_string();
    type Edit = fn(&mut RunInfo);
    let cases: [(&str, Edit, &str); 4] = [
        ("fast", |r| r.rate_hz = 1e17, "rate_hz"),
        ("zero", |r| r.rate_hz = 0.0, "rate_hz"),
        ("long", |r| r.ticks = u64::MAX, "ticks"),
        (
            "window",
            |r| r.analysis_window_s = [0.0, 1e9],
            "analysis_window_s",
        ),
    ];
    for (name, edit, field) in cases {
        let f = d.0.join(format!("{name}.mcap"));
        handmade_with(&f, &Topic::ALL, &current, "lockstep", edit);
        let f = f.to_str().unwrap().to_string();
        for args in [
            vec!["replay", f.as_str(), "--all"],
            vec!["report", f.as_str()],
        ] {
            assert_usage_error(&maglev_in(&d.0, &args), field);
        }
    }
}
