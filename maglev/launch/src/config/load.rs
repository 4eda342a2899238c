//! `Loaded::load`: a configuration, a scenario on top and `--set`s on top of
//! both, merged, deserialised and checked, every error naming its file, key
//! and line.

use super::keys::{deserialize, line_of_key, locate, merge, parse_table, parse_value, set_path};
use super::truth;
use super::{ConfigError, ConfigFile, Loaded, ScenarioFile, Source, SCENARIO_KEYS};

/// A check that failed: the key and why. [`locate`] finds its file and line.
type Failed = (String, String);

fn failed(key: impl Into<String>, why: impl Into<String>) -> Failed {
    (key.into(), why.into())
}

/// A `--set` error (no file, no line).
fn set_error(key: &str, message: impl Into<String>) -> ConfigError {
    ConfigError {
        file: "--set".into(),
        line: None,
        key: key.to_string(),
        message: message.into(),
    }
}

/// A scenario's own keys, and the configuration tables it overrides (its
/// `[truth]` among them).
fn split_scenario(
    scenario: &Source,
    cfg: &toml::Table,
) -> Result<(toml::Table, toml::Table), ConfigError> {
    let mut scen = toml::Table::new();
    let mut overrides = toml::Table::new();
    for (k, v) in parse_table(scenario)? {
        if k == "truth" {
            overrides.insert(k, v);
        } else if SCENARIO_KEYS.contains(&k.as_str()) {
            scen.insert(k, v);
        } else if cfg.contains_key(&k) {
            overrides.insert(k, v);
        } else {
            return Err(ConfigError {
                file: scenario.name.clone(),
                line: line_of_key(&scenario.text, &k),
                key: k.clone(),
                message: format!(
                    "unknown key: a scenario holds {} or a table of the configuration",
                    SCENARIO_KEYS.join(", ")
                ),
            });
        }
    }
    Ok((scen, overrides))
}

/// Apply `--set KEY=VALUE`s to the scenario, the configuration or its
/// `[truth]`; the keys set.
fn apply_sets(
    sets: &[String],
    scen: &mut toml::Table,
    cfg: &mut toml::Table,
    truth_table: &mut toml::Table,
) -> Result<Vec<String>, ConfigError> {
    let mut set_keys: Vec<String> = Vec::with_capacity(sets.len());
    for s in sets {
        let Some((key, value)) = s.split_once('=') else {
            return Err(set_error(s, "expected KEY=VALUE"));
        };
        if key.trim() == FAULT_SET_KEY {
            add_fault(scen, value).map_err(|m| set_error(FAULT_SET_KEY, m))?;
            set_keys.push("faults".to_string());
            continue;
        }
        let (key, value) = (key.trim(), parse_value(value.trim()));
        set_keys.push(key.to_string());
        let top = key.split('.').next().unwrap_or("");
        if let Some(path) = key.strip_prefix("truth.") {
            truth::set(truth_table, path, value).map_err(|m| set_error(key, m))?;
            continue;
        }
        let target = if SCENARIO_KEYS.contains(&top) {
            // A scenario key left to its default is not in the file: add it.
            if !key.contains('.') && !scen.contains_key(top) {
                scen.insert(top.to_string(), value.clone());
            }
            &mut *scen
        } else {
            &mut *cfg
        };
        set_path(target, key, value).map_err(|m| set_error(key, m))?;
    }
    Ok(set_keys)
}

/// The `--set` key a `--fault` is: one fault in its compact form, added to
/// the scenario's `[[faults]]`.
pub const FAULT_SET_KEY: &str = "fault";

/// Add the fault `compact` (`plant::FaultFile::parse_compact`) to the
/// scenario's `faults`.
fn add_fault(scen: &mut toml::Table, compact: &str) -> Result<(), String> {
    let fault = plant::FaultFile::parse_compact(compact.trim())?;
    let value = toml::Value::try_from(&fault).map_err(|e| e.to_string())?;
    match scen
        .entry("faults")
        .or_insert_with(|| toml::Value::Array(Vec::new()))
    {
        toml::Value::Array(list) => {
            list.push(value);
            Ok(())
        }
        _ => Err("the scenario's faults is not an array of tables".into()),
    }
}

/// The window follows a changed duration unless it was given too: what was
/// done, for the user.
fn follow_duration(
    scenario: &mut ScenarioFile,
    set_keys: &[String],
) -> Result<Option<String>, ConfigError> {
    let duration_set = set_keys.iter().any(|k| k == "duration_s");
    let window_set = set_keys
        .iter()
        .any(|k| k == "analysis_window_s" || k.starts_with("analysis_window_s["));
    if !duration_set || window_set {
        return Ok(None);
    }
    let start = scenario.analysis_window_s[0];
    let end = scenario.duration_s;
    if end.is_finite() && start.is_finite() && end <= start {
        return Err(set_error(
            "duration_s",
            format!(
                "{end} s ends before the scenario's analysis window starts ({start} s); \
                 set analysis_window_s too"
            ),
        ));
    }
    scenario.analysis_window_s[1] = end;
    Ok(Some(format!(
        "analysis window {start}–{end} s: from the scenario's window start to the end \
         of the run (duration_s was set, analysis_window_s was not)"
    )))
}

/// The configuration in SI, checked, with the nodes that check their own
/// configuration built once here so a bad value is an input error with its
/// key, not a failure mid-run.
fn check_config(c: &ConfigFile) -> Result<(model::Params, model::sensors::SensorGeometry), Failed> {
    let (params, geometry) = check_physics(c, "")?;
    c.control
        .validate()
        .map_err(|e| failed(e.key, e.reason.to_string()))?;
    c.supervisor
        .validate()
        .map_err(|e| failed(format!("supervisor.{}", e.key), e.reason.to_string()))?;
    c.dispersions
        .validate()
        .map_err(|(key, reason)| failed(format!("dispersions.{key}"), reason))?;
    if !(1..=1000).contains(&c.plant.substeps) {
        return Err(failed("plant.substeps", "must be between 1 and 1000"));
    }
    if c.plant.compute_latency_ticks > plant::MAX_COMPUTE_LATENCY_TICKS {
        return Err(failed(
            "plant.compute_latency_ticks",
            format!("must be at most {}", plant::MAX_COMPUTE_LATENCY_TICKS),
        ));
    }
    if let Err(e) = allocator::Allocator::new(params.clone(), &c.allocator) {
        let (key, message) = match e {
            allocator::AllocatorError::NoSuchCoil(c) => (
                "allocator.failed_coils",
                format!("coil {c} does not exist (coils are 1–8)"),
            ),
            allocator::AllocatorError::Uncontrollable(v) => (
                "allocator.failed_coils",
                format!("without coils {v:?} the others cannot produce all six wrench components"),
            ),
            allocator::AllocatorError::Tolerance(v) => (
                "allocator.coil_current_tolerance_a",
                format!("{v} must be finite and in [0, 1] A"),
            ),
            allocator::AllocatorError::CheckTicks(n) => (
                "allocator.coil_check_ticks",
                format!("{n} must be in [1, 10000]"),
            ),
        };
        return Err(failed(key, message));
    }
    estimator::Estimator::new(
        &c.estimator,
        geometry,
        c.control.rate_hz,
        params.gravity_m_per_s2,
        c.sensor_noise.psd_range_mm * 1e-3,
    )
    .map_err(|e| failed(format!("estimator.{}", e.key), e.reason.to_string()))?;
    Ok((params, geometry))
}

/// `[plant.coil_drive]`, checked against the plant it drives (the truth's
/// τ and current limit) by building the drive as the plant will, so that a
/// bad value is an input error naming its key, not a plant that fails to
/// start. The lag checks the keys' ranges only (`CoilDriveFile::validate`).
fn check_coil_drive(c: &ConfigFile, truth: &model::Params) -> Result<(), Failed> {
    let file = &c.plant.coil_drive;
    let result = match file.drive {
        plant::coil_drive::DriveKind::Lag => file.validate(truth.current_limit_a),
        plant::coil_drive::DriveKind::Circuit => plant::coil_drive::CoilDrive::new(
            file,
            truth.amplifier_time_constant_s,
            truth.current_limit_a,
            1.0 / c.control.rate_hz,
            c.plant.substeps,
        )
        .map(|_| ()),
    };
    result.map_err(|e| failed(e.key, e.reason))
}

/// The configuration's `[truth]` table, taken out of it (empty if none).
fn take_truth(cfg: &mut toml::Table, sources: &[&Source]) -> Result<toml::Table, ConfigError> {
    match cfg.remove("truth") {
        None => Ok(toml::Table::new()),
        Some(t) => as_truth_table(t, sources),
    }
}

fn as_truth_table(value: toml::Value, sources: &[&Source]) -> Result<toml::Table, ConfigError> {
    match value {
        toml::Value::Table(t) => Ok(t),
        _ => Err(locate(
            sources,
            &sources[0].name,
            "truth",
            "must be a table ([truth.cables], …)".into(),
            &[],
        )),
    }
}

/// The physics tables in SI, checked; a failed key is named from `prefix`
/// (`""` for the nominal configuration, `"truth."` for the plant's truth).
fn check_physics(
    c: &ConfigFile,
    prefix: &str,
) -> Result<(model::Params, model::sensors::SensorGeometry), Failed> {
    let params = c
        .clone()
        .params_file()
        .to_si()
        .map_err(|e| failed(format!("{prefix}{}", e.key), e.reason))?;
    let geometry = c.sensor_geometry.to_si().map_err(|e| {
        failed(
            format!("{prefix}sensor_geometry.{}", e.key),
            e.reason.to_string(),
        )
    })?;
    c.sensor_noise.validate().map_err(|e| {
        failed(
            format!("{prefix}sensor_noise.{}", e.key),
            e.reason.to_string(),
        )
    })?;
    c.sensor_noise
        .chain(c.control.rate_hz)
        .validate(c.control.rate_hz)
        .map_err(|e| {
            // The chain is checked at the tick rate, which is `[control]`'s.
            let key = match e.key {
                "rate_hz" => "control.rate_hz".to_string(),
                k => format!("{prefix}sensor_noise.{k}"),
            };
            failed(key, e.reason)
        })?;
    Ok((params, geometry))
}

/// Longest run (s): one day. Longer is a campaign of runs, not one run (a
/// day at 5 kHz is 4.3e8 ticks, hours of wall time).
const MAX_DURATION_S: f64 = 86_400.0;
/// Largest initial offset from the centre (mm, mrad): ten clearances, past
/// any pose the platform can have in its 5 mm gaps.
const MAX_INITIAL_OFFSET_MM_MRAD: f64 = 50.0;
/// Physical bounds of a scenario's signals, per kind of DOF: largest |x|
/// (m, rad, N) and |ẍ| (m/s², rad/s²; none for a force). A shaking table
/// moves its base by centimetres at a few g; these are a hundred times
/// that, so that only a mistyped value is refused.
const BASE_TRANSLATION_BOUNDS: (f64, f64) = (1.0, 1000.0);
const BASE_ROTATION_BOUNDS: (f64, f64) = (0.5, 10_000.0);
const DISTURBANCE_BOUNDS_N: f64 = 10_000.0;

/// The scenario's times, window, initial pose and signals, checked against
/// physical bounds at the control rate `rate_hz` (a signal must lie below
/// its Nyquist frequency).
fn check_scenario(s: &ScenarioFile, rate_hz: f64) -> Result<(), Failed> {
    if !(s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= MAX_DURATION_S) {
        return Err(failed(
            "duration_s",
            format!("must be a finite number of seconds in (0, {MAX_DURATION_S}] (one day)"),
        ));
    }
    if !(s.ramp_s.is_finite() && s.ramp_s >= 0.0) {
        return Err(failed("ramp_s", "must be a finite number ≥ 0"));
    }
    let [w0, w1] = s.analysis_window_s;
    if !(w0.is_finite() && w1.is_finite() && 0.0 <= w0 && w0 < w1 && w1 <= s.duration_s) {
        return Err(failed(
            "analysis_window_s",
            "must be [start, end] with 0 ≤ start < end ≤ duration_s",
        ));
    }
    if s.initial_rel_pose_mm_mrad
        .iter()
        .any(|v| !(v.is_finite() && v.abs() <= MAX_INITIAL_OFFSET_MM_MRAD))
    {
        return Err(failed(
            "initial_rel_pose_mm_mrad",
            format!(
                "every value must be finite and within ±{MAX_INITIAL_OFFSET_MM_MRAD} mm or mrad (ten clearances)"
            ),
        ));
    }
    for (i, f) in s.faults.iter().enumerate() {
        f.check(s.duration_s)
            .map_err(|e| failed(format!("faults[{i}]"), e))?;
    }
    let t = Some(BASE_TRANSLATION_BOUNDS);
    let r = Some(BASE_ROTATION_BOUNDS);
    let dofs = [
        ("base.x", &s.base.x, t),
        ("base.y", &s.base.y, t),
        ("base.z", &s.base.z, t),
        ("base.rx", &s.base.rx, r),
        ("base.ry", &s.base.ry, r),
        ("base.rz", &s.base.rz, r),
        ("disturbance.x", &s.disturbance.x, None),
        ("disturbance.y", &s.disturbance.y, None),
        ("disturbance.z", &s.disturbance.z, None),
    ];
    for (key, comps, bounds) in dofs {
        for (i, c) in comps.iter().enumerate() {
            let at = |field: &str| format!("{key}[{i}].{field}");
            c.validate().map_err(|e| failed(at(e.field), e.reason))?;
            let p = c.peaks();
            if p.freq_hz >= 0.5 * rate_hz {
                return Err(failed(
                    at("freq_hz"),
                    format!(
                        "{} Hz is at or above the Nyquist frequency of the {rate_hz} Hz loop",
                        p.freq_hz
                    ),
                ));
            }
            let (max_value, max_accel, unit) = match bounds {
                Some((v, a)) if key.starts_with("base.r") => (v, Some(a), "rad"),
                Some((v, a)) => (v, Some(a), "m"),
                None => (DISTURBANCE_BOUNDS_N, None, "N"),
            };
            // The key the file gave the size in.
            let size = match c {
                plant::Component::Sine {
                    accel_pp: Some(_), ..
                } => "accel_pp",
                _ => "amplitude",
            };
            if p.value > max_value {
                return Err(failed(
                    at(size),
                    format!(
                        "{:e} {unit} is beyond the bound of {max_value} {unit}",
                        p.value
                    ),
                ));
            }
            if let Some(a) = max_accel.filter(|a| p.accel > *a) {
                return Err(failed(
                    at(size),
                    format!(
                        "its peak acceleration {:e} {unit}/s² is beyond the bound of {a} {unit}/s²",
                        p.accel
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The built-in name or the file stem.
/// The initial pose must leave every coil inside its gap, in the plant's
/// own geometry (`truth`): at 1.0 of the clearance a coil touches its stop, so
/// a pose past it is one the platform cannot be released from.
fn check_initial_gap(s: &ScenarioFile, truth: &model::Params) -> Result<(), Failed> {
    let pose = s.initial_rel_pose_mm_mrad.map(|v| v * 1e-3);
    let gaps = supervisor::gap_fractions(truth, &pose);
    let (coil, worst) =
        gaps.iter()
            .enumerate()
            .fold((0, 0.0f64), |m, (a, g)| if *g > m.1 { (a, *g) } else { m });
    if worst >= 1.0 {
        return Err(failed(
            "initial_rel_pose_mm_mrad",
            format!(
                "puts coil {} at {worst:.2} of its clearance: the platform would start inside \
                 its stops (1.0 is contact); keep every coil under 1.0",
                coil + 1
            ),
        ));
    }
    Ok(())
}

fn scenario_name(scenario: &Source) -> String {
    scenario
        .name
        .strip_prefix("builtin:")
        .map(str::to_string)
        .unwrap_or_else(|| {
            std::path::Path::new(&scenario.name)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| scenario.name.clone())
        })
}

impl Loaded {
    /// Load `config` with `scenario` on top and `sets` (KEY=VALUE) on top of both.
    pub fn load(
        config: &Source,
        scenario: &Source,
        sets: &[String],
    ) -> Result<Loaded, ConfigError> {
        let mut cfg = parse_table(config)?;
        let (mut scen, mut overrides) = split_scenario(scenario, &cfg)?;
        let both = [scenario, config];
        let mut truth_table = take_truth(&mut cfg, &both)?;
        if let Some(t) = overrides.remove("truth") {
            merge(&mut truth_table, as_truth_table(t, &both)?);
        }
        merge(&mut cfg, overrides);
        let set_keys = apply_sets(sets, &mut scen, &mut cfg, &mut truth_table)?;
        let located =
            |(key, message): Failed| locate(&both, &scenario.name, &key, message, &set_keys);
        truth::check_keys(&truth_table, &cfg).map_err(located)?;
        let mut truth_cfg = cfg.clone();
        merge(&mut truth_cfg, truth_table);
        let config_file: ConfigFile = deserialize(cfg, &both, &config.name, &set_keys)?;
        // The nominal tables deserialised: what fails now is a truth value.
        let truth_file: ConfigFile =
            serde_path_to_error::deserialize(toml::Value::Table(truth_cfg))
                .map_err(|e| located((format!("truth.{}", e.path()), e.inner().to_string())))?;
        let mut scenario_file: ScenarioFile =
            deserialize(scen, &[scenario], &scenario.name, &set_keys)?;
        let window_note = follow_duration(&mut scenario_file, &set_keys)?;
        let (params, geometry) = check_config(&config_file).map_err(located)?;
        let (truth_params, _) = check_physics(&truth_file, "truth.").map_err(located)?;
        check_coil_drive(&config_file, &truth_params).map_err(located)?;
        check_scenario(&scenario_file, config_file.control.rate_hz).map_err(located)?;
        check_initial_gap(&scenario_file, &truth_params).map_err(located)?;
        Ok(Loaded {
            name: scenario_name(scenario),
            config: config_file,
            truth: truth_file,
            scenario: scenario_file,
            params,
            geometry,
            config_source: config.clone(),
            scenario_source: scenario.clone(),
            sets: sets.to_vec(),
            window_note,
        })
    }
}
