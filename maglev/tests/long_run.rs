//! Long-run measures in the summary (⅓-octave bands against the ISS limit,
//! time in each mode and law, peak acceleration after start-up), the window
//! that follows `--set duration_s`, the quiet scenario, and transmissibility
//! over several noise seeds. Short runs: about three simulated minutes in all.

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

/// A scratch directory, removed with everything in it when dropped.
fn scratch(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("maglev-long-{tag}-"))
        .tempdir()
        .expect("a scratch directory")
}

fn maglev(args: &[&str]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_maglev"));
    cmd.args(args);
    if args.first() == Some(&"run") && !args.contains(&"--record") {
        cmd.arg("--no-record");
    }
    cmd.output().expect("maglev runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Band values: numbers or null.
fn bands(v: &Value) -> Vec<Option<f64>> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| {
            assert!(x.is_number() || x.is_null(), "{x}");
            x.as_f64()
        })
        .collect()
}

const DOFS: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

/// `maglev run --scenario quiet --set duration_s=120`: the window runs from
/// the end of start-up to the end; every new key is there and consistent
/// with the others.
#[test]
fn quiet_scenario_summary_has_consistent_long_run_metrics() {
    let d = scratch("quiet");
    let f = d.path().join("q.json");
    let out = maglev(&[
        "run",
        "--scenario",
        "quiet",
        "--set",
        "duration_s=120",
        "--summary",
        f.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("analysis window 1–120 s"), "{stdout}");
    assert!(stdout.contains("window 1.0–120.0 s"), "{stdout}");
    assert!(stdout.contains("1/3-octave vs ISS"), "{stdout}");
    assert!(stdout.contains("modes (ticks/entries)"), "{stdout}");
    let s = json(&f);
    assert_eq!(s["scenario"], "quiet");
    assert_eq!(s["noise"], true);
    assert_eq!(f64s(&s["analysis_window_s"]), [1.0, 120.0]);
    let m = &s["metrics"];
    // The contract keys are still there.
    assert_eq!(f64s(&m["peak_platform_acc"]).len(), 6);
    for dof in DOFS {
        assert!(s["isolation"][dof]["ratio"].is_null(), "no base motion");
    }

    // Modes: every tick in exactly one law; entries where there are ticks.
    let ticks = (120.0 * s["rate_hz"].as_f64().unwrap()).round() as u64;
    let mut sum = 0;
    for law in ["idle", "levitate", "isolate", "centring", "capture", "safe"] {
        let c = &m["modes"][law];
        let (t, e) = (
            c["ticks"].as_u64().unwrap(),
            c["episodes"].as_u64().unwrap(),
        );
        assert_eq!(t > 0, e > 0, "{law}: {c}");
        sum += t;
    }
    assert_eq!(sum, ticks);
    assert_eq!(m["modes"]["levitate"]["episodes"], 1);
    assert_eq!(m["modes"]["idle"]["ticks"], 0);
    let law_ticks = |l: &str| m["modes"][l]["ticks"].as_u64().unwrap();
    assert_eq!(
        m["capture_ticks"].as_u64().unwrap(),
        law_ticks("levitate") + law_ticks("capture") + law_ticks("centring")
    );
    assert!(
        m["capture_episodes_after_levitate"].as_u64().unwrap()
            <= m["modes"]["capture"]["episodes"].as_u64().unwrap()
    );
    // After start-up covers the window, so its peak is at least the window's.
    let after = f64s(&m["peak_platform_acc_after_levitate"]);
    let window = f64s(&m["peak_platform_acc"]);
    for i in 0..6 {
        assert!(after[i] >= window[i] && after[i].is_finite(), "{i}");
    }

    // ⅓-octave: 41 bands, null exactly where the window is too short.
    let t = &m["third_octave"];
    let centres = f64s(&t["centre_hz"]);
    assert_eq!(centres.len(), 41);
    assert!((centres[0] - 0.01).abs() < 1e-12 && (centres[40] - 100.0).abs() < 1e-9);
    let limit = f64s(&t["iss_limit_ug"]);
    assert_eq!(limit.len(), 41);
    assert_eq!(t["units"]["x"], "µg");
    assert_eq!(t["units"]["rz"], "µrad/s²");
    let span = 119.0;
    let mut resolved = 0;
    for dof in DOFS {
        let b = bands(&t["band_rms"][dof]);
        assert_eq!(b.len(), 41, "{dof}");
        for (i, v) in b.iter().enumerate() {
            let need = 20.0 / centres[i]; // settling + ten periods
            if need > 1.03 * span {
                assert!(v.is_none(), "{dof} {} Hz should be null", centres[i]);
            }
            if need < 0.97 * span {
                let v = v.unwrap_or_else(|| panic!("{dof} {} Hz unresolved", centres[i]));
                assert!(v > 0.0 && v.is_finite());
            }
        }
        resolved = b.iter().filter(|v| v.is_some()).count();
    }
    assert_eq!(t["bands_resolved"].as_u64().unwrap() as usize, resolved);
    assert!(resolved >= 25, "0.2–100 Hz at least: {resolved}");
    // Margins are 20·log10(limit / rms); the worst is their minimum.
    let mut worst = (f64::INFINITY, 0.0, "");
    for dof in ["x", "y", "z"] {
        let rms = bands(&t["band_rms"][dof]);
        let margin = bands(&t["margin_db"][dof]);
        for i in 0..41 {
            assert_eq!(rms[i].is_some(), margin[i].is_some());
            if let (Some(r), Some(mdb)) = (rms[i], margin[i]) {
                assert!((mdb - 20.0 * (limit[i] / r).log10()).abs() < 1e-9);
                if mdb < worst.0 {
                    worst = (mdb, centres[i], dof);
                }
            }
        }
    }
    assert_eq!(t["worst_margin_db"].as_f64().unwrap(), worst.0);
    assert_eq!(t["worst_band_hz"].as_f64().unwrap(), worst.1);
    assert_eq!(t["worst_axis"], worst.2);
    assert_eq!(t["all_under"].as_bool().unwrap(), worst.0 > 0.0);
}

/// `--set duration_s` alone moves the window's end to the end of the run;
/// with `analysis_window_s` too, the window is as given; a duration before
/// the window start is a one-line error.
#[test]
fn the_analysis_window_follows_a_changed_duration() {
    let d = scratch("window");
    let f = d.path().join("w.json");
    let out = maglev(&[
        "run",
        "--set",
        "duration_s=7",
        "--summary",
        f.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("analysis window 5–7 s"));
    assert_eq!(f64s(&json(&f)["analysis_window_s"]), [5.0, 7.0]);

    let out = maglev(&[
        "run",
        "--set",
        "duration_s=7",
        "--set",
        "analysis_window_s=[6.0, 7.0]",
        "--summary",
        f.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(!text(&out.stdout).contains("analysis window 5"));
    assert_eq!(f64s(&json(&f)["analysis_window_s"]), [6.0, 7.0]);

    let out = maglev(&["run", "--set", "duration_s=3", "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("duration_s") && err.contains("analysis_window_s"),
        "{err}"
    );
}

/// A recording reports the same long-run metrics as the live run, and its
/// plots include the ⅓-octave one.
#[test]
fn report_gives_the_live_long_run_metrics_and_the_third_octave_plot() {
    let d = scratch("report");
    let (rec, live, rep) = (
        d.path().join("r.mcap"),
        d.path().join("live.json"),
        d.path().join("rep.json"),
    );
    let out = maglev(&[
        "run",
        "--set",
        "duration_s=2",
        "--set",
        "analysis_window_s=[0.5, 2.0]",
        "--record",
        rec.to_str().unwrap(),
        "--summary",
        live.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let plots = d.path().join("plots");
    let out = maglev(&[
        "report",
        rec.to_str().unwrap(),
        "--summary",
        rep.to_str().unwrap(),
        "--plots",
        plots.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let (a, b) = (json(&live), json(&rep));
    for k in [
        "third_octave",
        "modes",
        "capture_episodes_after_levitate",
        "peak_platform_acc_after_levitate",
        "peak_platform_acc",
        "capture_ticks",
    ] {
        assert!(a["metrics"].get(k).is_some(), "live summary lacks {k}");
        assert_eq!(a["metrics"][k], b["metrics"][k], "{k}");
    }
    // 1.5 s of window: 20 periods fit from 15.8 Hz up.
    let x = bands(&a["metrics"]["third_octave"]["band_rms"]["x"]);
    assert!(x[..30].iter().all(Option::is_none) && x[33..].iter().all(Option::is_some));
    let png = plots.join("table2-third_octave.png");
    let size = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
    assert!(size > 10_000, "{}: {size} bytes", png.display());
}

/// `transmissibility --noise --seeds N`: every point on every seed, median
/// and worst per point. Control off keeps it cheap (8 s settling instead of
/// the crossover's 159 s) and makes every seed give the same bits: sensor
/// noise does not reach a passive platform.
#[test]
fn transmissibility_over_seeds_reports_median_and_worst() {
    let d = scratch("trans");
    let f = d.path().join("t.json");
    let out = maglev(&[
        "transmissibility",
        "--axis",
        "z",
        "--control",
        "off",
        "--from",
        "2",
        "--to",
        "5",
        "--points",
        "2",
        "--noise",
        "--seeds",
        "2",
        "--seed",
        "7",
        "--json",
        f.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("seeds 7–8") && stdout.contains("worst dB"),
        "{stdout}"
    );
    let t = json(&f);
    assert_eq!(t["noise"], true);
    assert_eq!(t["seeds"], serde_json::json!([7, 8]));
    let points = t["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for p in points {
        let by_seed = f64s(&p["db_by_seed"]);
        assert_eq!(by_seed.len(), 2);
        let db = p["db"].as_f64().unwrap();
        let worst = p["db_worst"].as_f64().unwrap();
        assert!((20.0 * p["ratio"].as_f64().unwrap().log10() - db).abs() < 1e-9);
        assert_eq!(worst, by_seed.iter().copied().fold(f64::MIN, f64::max));
        assert!(db <= worst + 1e-12);
        assert_eq!(
            by_seed[0], by_seed[1],
            "a passive platform ignores sensor noise"
        );
        assert_eq!(p["worst_seed"], 7);
        assert!(p["passive_linear_db"].is_number());
    }

    let out = maglev(&["transmissibility", "--axis", "z", "--seeds", "3"]);
    assert_eq!(out.status.code(), Some(2), "--seeds needs --noise");
    assert!(text(&out.stderr).contains("--noise"));
    let out = maglev(&["transmissibility", "--axis", "z", "--noise", "--seeds", "0"]);
    assert_eq!(out.status.code(), Some(2));
}
