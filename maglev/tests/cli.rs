//! The command line: contracts of DESIGN.md and one-line errors with exit code 2.

use std::process::Command;

/// Runs `maglev`; a `run` without `--record` is not recorded (the default
/// would write into runs/ under the test's directory).
fn maglev(args: &[&str]) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_maglev"));
    cmd.args(args);
    if args.first() == Some(&"run") && !args.contains(&"--record") {
        cmd.arg("--no-record");
    }
    cmd.output().expect("maglev runs")
}

/// A scratch directory, removed when the test ends (pass or fail).
struct Scratch(std::path::PathBuf);

impl std::ops::Deref for Scratch {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tmp(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("maglev-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

#[test]
fn bad_scenario_file_names_file_key_and_line() {
    let d = tmp("bad");
    let f = d.join("bad.toml");
    std::fs::write(&f, "duration_s = 5.0\nanalysis_window_s = [0.0, 5.0]\n\n[[base.x]]\nkind = \"sine\"\namplitude = 1e-3\nfreq_hz = 0.0\n").unwrap();
    let out = maglev(&["run", "--scenario", f.to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(
        err.contains("bad.toml:7") && err.contains("base.x[0].freq_hz"),
        "{err}"
    );

    std::fs::write(
        &f,
        "duration_s = 5.0\nanalysis_window_s = [0.0, 5.0]\n[control.abs]\nk1 = \"fast\"\n",
    )
    .unwrap();
    let out = maglev(&["run", "--scenario", f.to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml:4") && err.contains("control.abs.k1"),
        "{err}"
    );

    let out = maglev(&["run", "--scenario", "nonexistent-scenario", "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
    let out = maglev(&["run", "--seed", "many"]);
    assert_eq!(out.status.code(), Some(2));
    let out = maglev(&[
        "transmissibility",
        "--axis",
        "x",
        "--from",
        "10",
        "--to",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = maglev(&["run", "--summary", "/nonexistent-dir/s.json", "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn run_writes_the_summary_contract_and_is_reproducible() {
    let d = tmp("run");
    let s1 = d.join("s1.json");
    let s2 = d.join("s2.json");
    for s in [&s1, &s2] {
        let out = maglev(&[
            "run",
            "--scenario",
            "table2",
            "--set",
            "duration_s=6",
            "--set",
            "analysis_window_s=[3.0, 6.0]",
            "--summary",
            s.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&s1).unwrap()).unwrap();
    let mut b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&s2).unwrap()).unwrap();
    for key in [
        "scenario",
        "rate_hz",
        "duration_s",
        "transport",
        "control",
        "isolation",
        "max_gap_fraction",
        "collisions",
        "deadline_misses",
        "wall_s",
        "real_time_factor",
    ] {
        assert!(a.get(key).is_some(), "summary lacks {key}");
    }
    for dof in ["x", "y", "z", "rx", "ry", "rz"] {
        for k in ["disturbance_pp", "platform_pp", "ratio"] {
            assert!(a["isolation"][dof][k].is_number(), "isolation.{dof}.{k}");
        }
    }
    assert_eq!(a["transport"], "in-process");
    // Identical apart from the wall-clock figures.
    for k in ["wall_s", "real_time_factor"] {
        b[k] = a[k].clone();
    }
    assert_eq!(a, b);
}

#[test]
fn linearize_writes_m_c_k_and_finite_modes() {
    let d = tmp("lin");
    let f = d.join("lin.json");
    let out = maglev(&["linearize", "--json", f.to_str().unwrap()]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
    for k in ["M", "C", "K"] {
        assert_eq!(v[k].as_array().unwrap().len(), 6);
    }
    let fr: Vec<f64> = v["natural_frequencies_hz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(fr.len(), 6);
    assert!(fr.windows(2).all(|w| w[0] <= w[1]), "ascending");
    assert_eq!(
        fr[0], 0.0,
        "the free rotation about the line through both cables"
    );
    assert!(v["damping_ratios"]
        .as_array()
        .unwrap()
        .iter()
        .all(|z| z.as_f64().is_some_and(f64::is_finite)));
}

#[test]
fn run_plots_are_written() {
    let d = tmp("plots");
    let out = maglev(&[
        "run",
        "--set",
        "duration_s=3",
        "--set",
        "analysis_window_s=[1.0, 3.0]",
        "--plots",
        d.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "displacement",
        "velocity",
        "acceleration",
        "relative",
        "spectrum",
        "third_octave",
    ] {
        let p = d.join(format!("table2-{f}.png"));
        assert!(
            std::fs::metadata(&p)
                .map(|m| m.len() > 10_000)
                .unwrap_or(false),
            "{}",
            p.display()
        );
    }
}

#[test]
fn stability_reports_stable_and_unstable_loops() {
    let out = maglev(&["stability"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("STABLE"));
    let out = maglev(&[
        "stability",
        "--set",
        "control.rel.k1=0.05",
        "--set",
        "control.rel.c1=1.0",
    ]);
    assert_eq!(out.status.code(), Some(1), "an unstable loop is a failure");
    assert!(String::from_utf8_lossy(&out.stdout).contains("UNSTABLE"));
}

#[test]
fn threads_transport_gives_the_same_summary() {
    let d = tmp("transport");
    let mut summaries = Vec::new();
    for t in ["in-process", "threads"] {
        let f = d.join(format!("{t}.json"));
        let out = maglev(&[
            "run",
            "--transport",
            t,
            "--set",
            "duration_s=2",
            "--set",
            "analysis_window_s=[1.0, 2.0]",
            "--summary",
            f.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
        assert_eq!(v["transport"], t);
        for k in ["wall_s", "real_time_factor", "transport"] {
            v[k] = serde_json::Value::Null;
        }
        summaries.push(v);
    }
    assert_eq!(summaries[0], summaries[1]);
}

/// A run that fails never looks like a success (issue 12): with the PSDs
/// saturating at 0.5 mm the supervisor goes to Safe and the platform hits
/// the stops. The run still prints its table and writes its summary, then
/// ends with exit code 3 and a one-line reason; the summary's `failure`
/// says the same. A run that succeeds has `failure` null and exits 0.
#[test]
fn a_failed_run_says_so_and_exits_3() {
    let d = tmp("failed");
    let s = d.join("s.json");
    let out = maglev(&[
        "run",
        "--quiet",
        "--set",
        "sensor_noise.psd_range_mm=0.5",
        "--set",
        "duration_s=6",
        "--summary",
        s.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(
        err.contains("run failed:") && err.contains("collision"),
        "{err}"
    );
    assert!(err.contains("Safe (coils off)"), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("RUN FAILED: "));
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&s).unwrap()).unwrap();
    assert!(j["collisions"].as_u64().unwrap() > 0);
    assert!(j["failure"].as_str().unwrap().contains("collision"));
    assert!(j["metrics"]["failures"]["safe_ticks"].as_u64().unwrap() > 0);

    let out = maglev(&[
        "run",
        "--quiet",
        "--set",
        "duration_s=6",
        "--summary",
        s.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&s).unwrap()).unwrap();
    assert!(j["failure"].is_null(), "{}", j["failure"]);
}

/// Values no platform, base or run can have are refused with a one-line
/// error naming the key (and for a file, the file and line), exit 2
/// (issue 12: each was accepted, and the 1e300 sine ran to a NaN state
/// that printed ratio 1.0000 and exited 0).
#[test]
fn physically_impossible_values_are_refused() {
    let d = tmp("bounds");
    let f = d.join("huge.toml");
    for (body, line, key) in [
        (
            "amplitude = 1e300\nfreq_hz = 5.0\n",
            6,
            "base.x[0].amplitude",
        ),
        ("amplitude = 1e-3\nfreq_hz = 1e12\n", 7, "base.x[0].freq_hz"),
        ("accel_pp = 1e9\nfreq_hz = 5.0\n", 6, "base.x[0].accel_pp"),
    ] {
        std::fs::write(
            &f,
            format!("duration_s = 5.0\nanalysis_window_s = [0.0, 5.0]\n\n[[base.x]]\nkind = \"sine\"\n{body}"),
        )
        .unwrap();
        let out = maglev(&["run", "--scenario", f.to_str().unwrap(), "--quiet"]);
        assert_eq!(out.status.code(), Some(2), "{body}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "one line: {err}");
        assert!(
            err.contains(&format!("huge.toml:{line}")) && err.contains(key),
            "{body}: {err}"
        );
    }
    for (set, key) in [
        ("platform.mass_kg=1e308", "platform.mass_kg"),
        ("environment.g_m_per_s2=1e6", "environment.g_m_per_s2"),
        (
            "initial_rel_pose_mm_mrad=[1e6,0,0,0,0,0]",
            "initial_rel_pose_mm_mrad",
        ),
        ("duration_s=1e6", "duration_s"),
        (
            "supervisor.invalid_ticks_to_safe=4294967295",
            "supervisor.invalid_ticks_to_safe",
        ),
        ("truth.platform.mass_kg=1e308", "truth.platform.mass_kg"),
    ] {
        let out = maglev(&["run", "--quiet", "--set", set]);
        assert_eq!(out.status.code(), Some(2), "{set}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "one line: {err}");
        assert!(err.contains(key), "{set}: {err}");
    }
}

/// `maglev` with a deadline: a command that hangs (reading a device that
/// never ends) is killed and reported, not waited for.
fn maglev_within(args: &[&str], secs: u64) -> Option<std::process::Output> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_maglev"))
        .args(args)
        .arg("--no-record")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("maglev starts");
    let end = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    while std::time::Instant::now() < end {
        if child.try_wait().expect("wait").is_some() {
            return Some(child.wait_with_output().expect("output"));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

/// A configuration or scenario is a regular TOML file of at most 1 MiB
/// (issue 12: `--scenario /dev/zero`, a FIFO or `/dev/urandom` hung while
/// memory grew ≈ 1.9 GB/s): anything else is one line and exit 2, at once.
#[test]
fn only_regular_files_of_bounded_size_are_read() {
    let d = tmp("files");
    let fifo = d.join("fifo.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let big = d.join("big.toml");
    std::fs::write(&big, "#".repeat(2 << 20)).unwrap();
    let (fifo, big, dir) = (
        fifo.to_str().unwrap().to_string(),
        big.to_str().unwrap().to_string(),
        d.to_str().unwrap().to_string(),
    );
    for (flag, path, why) in [
        ("--scenario", "/dev/zero", "not a regular file"),
        ("--config", "/dev/urandom", "not a regular file"),
        ("--scenario", fifo.as_str(), "not a regular file"),
        ("--config", dir.as_str(), "not a regular file"),
        ("--scenario", big.as_str(), "larger than the 1048576"),
    ] {
        let out = maglev_within(&["run", "--quiet", flag, path], 30)
            .unwrap_or_else(|| panic!("{flag} {path} did not end in 30 s"));
        assert_eq!(out.status.code(), Some(2), "{flag} {path}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "one line: {err}");
        assert!(
            err.contains(path) && err.contains(why),
            "{flag} {path}: {err}"
        );
    }
}

/// A relation between keys is blamed on the key the user set (issue 12:
/// `--set supervisor.soft_limit=0.9` was blamed on `centring_full_limit`
/// at a line of the built-in configuration).
#[test]
fn a_broken_relation_names_the_key_that_was_set() {
    let out = maglev(&["run", "--quiet", "--set", "supervisor.soft_limit=0.9"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--set: key `supervisor.soft_limit`"), "{err}");
}

/// Issue 12 (Why): "`--config ok.toml` is blamed on the built-in table2". A
/// bad value in a configuration file is an error naming that file, its line
/// and the key, and not the scenario.
#[test]
fn a_bad_config_file_is_named_not_the_scenario() {
    let d = tmp("bad-config");
    let paper = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper.toml");
    let text = std::fs::read_to_string(paper).unwrap();
    // `rate_hz` of `[control]` (other tables have one too).
    let mut lines: Vec<&str> = text.lines().collect();
    let control = lines.iter().position(|l| *l == "[control]").unwrap();
    let at = control
        + lines[control..]
            .iter()
            .position(|l| l.starts_with("rate_hz = "))
            .expect("[control] sets rate_hz");
    lines[at] = "rate_hz = -5.0";
    let (line, bad) = (at + 1, lines.join("\n"));
    let f = d.join("mine.toml");
    std::fs::write(&f, bad).unwrap();
    let out = maglev(&["run", "--config", f.to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(&format!("mine.toml:{line}")) && err.contains("control.rate_hz"),
        "{err}"
    );
    assert!(!err.contains("table2"), "{err}");
}
