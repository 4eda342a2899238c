//! Loading the configuration and the scenario: TOML files, built-in scenarios,
//! `--set KEY=VALUE` overrides, and one-line errors that name the file, the key
//! and the line.
//!
//! A scenario file holds the scenario keys (`description`, `duration_s`,
//! `ramp_s`, `analysis_window_s`, `initial_rel_pose_mm_mrad`, `noise`, `base`,
//! `disturbance`) and may override any table of `config/paper.toml` (for
//! example `[control.abs]`): the paper tuned its gains per scenario.
//!
//! The analysis window follows the run: `--set duration_s=T` without
//! `--set analysis_window_s=…` analyses from the scenario's own window start
//! (the end of its start-up) to T, so a longer run is measured whole rather
//! than through the scenario's 20 s window.

use std::fmt;

use plant::Component;
use serde::Deserialize;

/// `config/paper.toml`, built in so that `maglev` runs from any directory.
pub const PAPER_TOML: &str = include_str!("../../../config/paper.toml");

/// The built-in scenarios: name and text.
pub const BUILTIN_SCENARIOS: [(&str, &str); 9] = [
    (
        "table2",
        include_str!("../../../config/scenarios/table2.toml"),
    ),
    (
        "sweep",
        include_str!("../../../config/scenarios/sweep.toml"),
    ),
    ("step", include_str!("../../../config/scenarios/step.toml")),
    (
        "sine-track",
        include_str!("../../../config/scenarios/sine-track.toml"),
    ),
    (
        "table2-2hz",
        include_str!("../../../config/scenarios/table2-2hz.toml"),
    ),
    (
        "table2-10hz",
        include_str!("../../../config/scenarios/table2-10hz.toml"),
    ),
    (
        "table2-20hz",
        include_str!("../../../config/scenarios/table2-20hz.toml"),
    ),
    (
        "table2-50hz",
        include_str!("../../../config/scenarios/table2-50hz.toml"),
    ),
    (
        "quiet",
        include_str!("../../../config/scenarios/quiet.toml"),
    ),
];

/// A text and where it came from.
#[derive(Debug, Clone)]
pub struct Source {
    /// A path, or `builtin:NAME`.
    pub name: String,
    pub text: String,
}

impl Source {
    /// A built-in scenario by name, or a file by path.
    pub fn scenario(name_or_path: &str) -> Result<Source, ConfigError> {
        if let Some((name, text)) = BUILTIN_SCENARIOS.iter().find(|(n, _)| *n == name_or_path) {
            return Ok(Source {
                name: format!("builtin:{name}"),
                text: text.to_string(),
            });
        }
        Self::file(name_or_path).map_err(|mut e| {
            if !std::path::Path::new(name_or_path).exists() {
                let names: Vec<&str> = BUILTIN_SCENARIOS.iter().map(|(n, _)| *n).collect();
                e.message = format!(
                    "no such file, and not a built-in scenario ({})",
                    names.join(", ")
                );
            }
            e
        })
    }

    pub fn file(path: &str) -> Result<Source, ConfigError> {
        match std::fs::read_to_string(path) {
            Ok(text) => Ok(Source {
                name: path.to_string(),
                text,
            }),
            Err(e) => Err(ConfigError {
                file: path.to_string(),
                line: None,
                key: String::new(),
                message: e.to_string(),
            }),
        }
    }

    pub fn paper() -> Source {
        Source {
            name: "builtin:config/paper.toml".to_string(),
            text: PAPER_TOML.to_string(),
        }
    }
}

/// A bad configuration or scenario, as one line: `FILE:LINE: KEY: MESSAGE`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: String,
    pub line: Option<usize>,
    pub key: String,
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if !self.key.is_empty() {
            write!(f, ": key `{}`", self.key)?;
        }
        write!(f, ": {}", self.message.replace('\n', " "))
    }
}

impl std::error::Error for ConfigError {}

/// The whole of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    pub platform: model::params::PlatformFile,
    pub actuators: model::params::ActuatorsFile,
    pub cables: model::params::CablesFile,
    pub environment: model::params::EnvironmentFile,
    pub sensor_geometry: model::sensors::SensorGeometryFile,
    pub sensor_noise: plant::SensorNoiseFile,
    pub plant: plant::PlantFile,
    pub estimator: estimator::EstimatorFile,
    pub control: smc::ControlFile,
    pub allocator: allocator::AllocatorFile,
    pub supervisor: supervisor::SupervisorFile,
}

/// Signals per DOF (base: m, rad) or per axis (disturbance: N).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DofSignals {
    #[serde(default)]
    pub x: Vec<Component>,
    #[serde(default)]
    pub y: Vec<Component>,
    #[serde(default)]
    pub z: Vec<Component>,
    #[serde(default)]
    pub rx: Vec<Component>,
    #[serde(default)]
    pub ry: Vec<Component>,
    #[serde(default)]
    pub rz: Vec<Component>,
}

/// Direct disturbance force per platform axis (N), acting at r_d.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceSignals {
    #[serde(default)]
    pub x: Vec<Component>,
    #[serde(default)]
    pub y: Vec<Component>,
    #[serde(default)]
    pub z: Vec<Component>,
}

/// The scenario keys of a scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    #[serde(default)]
    pub description: String,
    pub duration_s: f64,
    #[serde(default)]
    pub ramp_s: f64,
    /// [start, end] (s) over which the isolation table is measured.
    pub analysis_window_s: [f64; 2],
    /// Initial relative pose (mm, mrad).
    #[serde(default)]
    pub initial_rel_pose_mm_mrad: [f64; 6],
    /// Sensor noise and bias (default on).
    #[serde(default = "yes")]
    pub noise: bool,
    #[serde(default)]
    pub base: DofSignals,
    #[serde(default)]
    pub disturbance: ForceSignals,
}

fn yes() -> bool {
    true
}

const SCENARIO_KEYS: [&str; 8] = [
    "description",
    "duration_s",
    "ramp_s",
    "analysis_window_s",
    "initial_rel_pose_mm_mrad",
    "noise",
    "base",
    "disturbance",
];

/// Everything loaded and checked.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// Scenario name: the built-in name or the file stem.
    pub name: String,
    pub config: ConfigFile,
    pub scenario: ScenarioFile,
    pub params: model::Params,
    pub geometry: model::sensors::SensorGeometry,
    /// What it was loaded from, exactly: recordings carry these so a replay
    /// can load the same configuration again, with more `--set`s on top.
    pub config_source: Source,
    pub scenario_source: Source,
    pub sets: Vec<String>,
    /// Set when `--set duration_s` moved the end of the analysis window
    /// (`analysis_window_s` not set): what was done, for the user.
    pub window_note: Option<String>,
}

/// Line (1-based) of a byte offset.
fn line_of_offset(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|b| *b == b'\n')
        .count()
        + 1
}

/// Split `a.b[2].c` into segments `a`, `b`, `[2]`, `c`.
fn segments(path: &str) -> Vec<String> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let mut rest = part;
        while let Some(open) = rest.find('[') {
            if open > 0 {
                out.push(rest[..open].to_string());
            }
            let close = rest[open..]
                .find(']')
                .map(|c| c + open)
                .unwrap_or(rest.len() - 1);
            out.push(rest[open..=close].to_string());
            rest = &rest[(close + 1).min(rest.len())..];
        }
        if !rest.is_empty() {
            out.push(rest.to_string());
        }
    }
    out
}

/// The line of the deepest part of `path` present in a TOML text.
pub fn line_of_key(text: &str, path: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut item = doc.as_item();
    let mut best: Option<usize> = None;
    for seg in segments(path) {
        if let Some(idx) = seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
            let i: usize = idx.parse().ok()?;
            match item.get(i) {
                Some(next) => {
                    if let Some(span) = next.span() {
                        best = Some(span.start);
                    } else if let Some(t) = next.as_table() {
                        best = t.span().map(|s| s.start).or(best);
                    }
                    item = next;
                }
                None => break,
            }
        } else {
            let key_span = item
                .as_table()
                .and_then(|t| t.key(&seg))
                .and_then(|k| k.span())
                .or_else(|| {
                    item.as_inline_table()
                        .and_then(|t| t.key(&seg))
                        .and_then(|k| k.span())
                });
            match item.get(seg.as_str()) {
                Some(next) => {
                    best = key_span
                        .map(|s| s.start)
                        .or(next.span().map(|s| s.start))
                        .or(best);
                    item = next;
                }
                None => break,
            }
        }
    }
    best.map(|o| line_of_offset(text, o))
}

fn parse_table(src: &Source) -> Result<toml::Table, ConfigError> {
    src.text.parse::<toml::Table>().map_err(|e| ConfigError {
        file: src.name.clone(),
        line: e.span().map(|s| line_of_offset(&src.text, s.start)),
        key: String::new(),
        message: format!("not valid TOML: {}", e.message()),
    })
}

fn merge(into: &mut toml::Table, from: toml::Table) {
    for (k, v) in from {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

/// Set a dotted key to a TOML value in a table; the key must already exist
/// (an override of a misspelt key must not pass silently).
fn set_path(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = table;
    for (i, p) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            return match t.get_mut(*p) {
                Some(slot) => {
                    *slot = value;
                    Ok(())
                }
                None => Err("no such key".to_string()),
            };
        }
        t = match t.get_mut(*p) {
            Some(toml::Value::Table(next)) => next,
            _ => return Err("no such key".to_string()),
        };
    }
    Err("empty key".to_string())
}

/// Parse a `--set` value as TOML (number, bool, array…), else as a string.
fn parse_value(text: &str) -> toml::Value {
    format!("v = {text}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

fn deserialize<T: serde::de::DeserializeOwned>(
    table: toml::Table,
    sources: &[&Source],
    fallback: &str,
    set_keys: &[String],
) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        locate(sources, fallback, &path, e.inner().to_string(), set_keys)
    })
}

/// An error at `key`: blamed on `--set` when a `--set` gave that key (or a
/// table above it), else placed in the first source whose text holds the key.
fn locate(
    sources: &[&Source],
    fallback: &str,
    key: &str,
    message: String,
    set_keys: &[String],
) -> ConfigError {
    let from_set = set_keys.iter().any(|sk| {
        key == sk
            || key
                .strip_prefix(sk.as_str())
                .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
    });
    if from_set {
        return ConfigError {
            file: "--set".into(),
            line: None,
            key: key.to_string(),
            message,
        };
    }
    for s in sources {
        if let Some(line) = (!key.is_empty())
            .then(|| line_of_key(&s.text, key))
            .flatten()
        {
            return ConfigError {
                file: s.name.clone(),
                line: Some(line),
                key: key.to_string(),
                message,
            };
        }
    }
    ConfigError {
        file: fallback.to_string(),
        line: None,
        key: key.to_string(),
        message,
    }
}

impl Loaded {
    /// Load `config` with `scenario` on top and `sets` (KEY=VALUE) on top of both.
    pub fn load(
        config: &Source,
        scenario: &Source,
        sets: &[String],
    ) -> Result<Loaded, ConfigError> {
        let mut cfg = parse_table(config)?;
        let scen_all = parse_table(scenario)?;
        let mut scen = toml::Table::new();
        let mut overrides = toml::Table::new();
        for (k, v) in scen_all {
            if SCENARIO_KEYS.contains(&k.as_str()) {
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
        merge(&mut cfg, overrides);
        let mut set_keys: Vec<String> = Vec::with_capacity(sets.len());
        for s in sets {
            let Some((key, value)) = s.split_once('=') else {
                return Err(ConfigError {
                    file: "--set".into(),
                    line: None,
                    key: s.clone(),
                    message: "expected KEY=VALUE".into(),
                });
            };
            let (key, value) = (key.trim(), parse_value(value.trim()));
            set_keys.push(key.to_string());
            let top = key.split('.').next().unwrap_or("");
            let target = if SCENARIO_KEYS.contains(&top) {
                // A scenario key left to its default is not in the file: add it.
                if !key.contains('.') && !scen.contains_key(top) {
                    scen.insert(top.to_string(), value.clone());
                }
                &mut scen
            } else {
                &mut cfg
            };
            set_path(target, key, value).map_err(|m| ConfigError {
                file: "--set".into(),
                line: None,
                key: key.to_string(),
                message: m,
            })?;
        }
        let both = [scenario, config];
        let config_file: ConfigFile = deserialize(cfg, &both, &config.name, &set_keys)?;
        let mut scenario_file: ScenarioFile =
            deserialize(scen, &[scenario], &scenario.name, &set_keys)?;
        // The window follows a changed duration unless it was given too.
        let mut window_note = None;
        let duration_set = set_keys.iter().any(|k| k == "duration_s");
        let window_set = set_keys
            .iter()
            .any(|k| k == "analysis_window_s" || k.starts_with("analysis_window_s["));
        if duration_set && !window_set {
            let start = scenario_file.analysis_window_s[0];
            let end = scenario_file.duration_s;
            if end.is_finite() && start.is_finite() && end <= start {
                return Err(ConfigError {
                    file: "--set".into(),
                    line: None,
                    key: "duration_s".into(),
                    message: format!(
                        "{end} s ends before the scenario's analysis window starts ({start} s); \
                         set analysis_window_s too"
                    ),
                });
            }
            scenario_file.analysis_window_s[1] = end;
            window_note = Some(format!(
                "analysis window {start}–{end} s: from the scenario's window start to the end \
                 of the run (duration_s was set, analysis_window_s was not)"
            ));
        }
        let fail = |key: &str, message: String| {
            Err(locate(&both, &scenario.name, key, message, &set_keys))
        };

        let params = match config_file.clone().params_file().to_si() {
            Ok(p) => p,
            Err(e) => return fail(&e.key, e.reason),
        };
        let geometry = match config_file.sensor_geometry.to_si() {
            Ok(g) => g,
            Err(e) => return fail(&format!("sensor_geometry.{}", e.key), e.reason.to_string()),
        };
        if let Err(e) = config_file.sensor_noise.validate() {
            return fail(&format!("sensor_noise.{}", e.key), e.reason.to_string());
        }
        if let Err(e) = config_file.control.validate() {
            return fail(e.key, e.reason.to_string());
        }
        if let Err(e) = config_file.supervisor.validate() {
            return fail(&format!("supervisor.{}", e.key), e.reason.to_string());
        }
        if !(1..=1000).contains(&config_file.plant.substeps) {
            return fail("plant.substeps", "must be between 1 and 1000".into());
        }
        // Nodes that check their own configuration: build them once here so a
        // bad value is an input error with its key, not a failure mid-run.
        if let Err(e) = allocator::Allocator::new(params.clone(), &config_file.allocator) {
            let message = match e {
                allocator::AllocatorError::NoSuchCoil(c) => {
                    format!("coil {c} does not exist (coils are 1–8)")
                }
                allocator::AllocatorError::Uncontrollable(v) => {
                    format!(
                        "without coils {v:?} the others cannot produce all six wrench components"
                    )
                }
            };
            return fail("allocator.failed_coils", message);
        }
        if let Err(e) = estimator::Estimator::new(
            &config_file.estimator,
            geometry,
            config_file.control.rate_hz,
            params.gravity_m_per_s2,
            config_file.sensor_noise.psd_range_mm * 1e-3,
        ) {
            return fail(&format!("estimator.{}", e.key), e.reason.to_string());
        }
        let s = &scenario_file;
        if !(s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= 1.0e6) {
            return fail(
                "duration_s",
                "must be a finite number of seconds in (0, 1e6]".into(),
            );
        }
        if !(s.ramp_s.is_finite() && s.ramp_s >= 0.0) {
            return fail("ramp_s", "must be a finite number ≥ 0".into());
        }
        let [w0, w1] = s.analysis_window_s;
        if !(w0.is_finite() && w1.is_finite() && 0.0 <= w0 && w0 < w1 && w1 <= s.duration_s) {
            return fail(
                "analysis_window_s",
                "must be [start, end] with 0 ≤ start < end ≤ duration_s".into(),
            );
        }
        if s.initial_rel_pose_mm_mrad.iter().any(|v| !v.is_finite()) {
            return fail("initial_rel_pose_mm_mrad", "must be finite".into());
        }
        let dofs = [
            ("base.x", &s.base.x),
            ("base.y", &s.base.y),
            ("base.z", &s.base.z),
            ("base.rx", &s.base.rx),
            ("base.ry", &s.base.ry),
            ("base.rz", &s.base.rz),
            ("disturbance.x", &s.disturbance.x),
            ("disturbance.y", &s.disturbance.y),
            ("disturbance.z", &s.disturbance.z),
        ];
        for (key, comps) in dofs {
            for (i, c) in comps.iter().enumerate() {
                if let Err(e) = c.validate() {
                    return fail(&format!("{key}[{i}].{}", e.field), e.reason);
                }
            }
        }
        let name = scenario
            .name
            .strip_prefix("builtin:")
            .map(str::to_string)
            .unwrap_or_else(|| {
                std::path::Path::new(&scenario.name)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| scenario.name.clone())
            });
        Ok(Loaded {
            name,
            config: config_file,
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

impl ConfigFile {
    /// The physics tables, for `model::ParamsFile::to_si`.
    pub fn params_file(self) -> model::ParamsFile {
        model::ParamsFile {
            platform: self.platform,
            actuators: self.actuators,
            cables: self.cables,
            environment: self.environment,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scen(text: &str) -> Source {
        Source {
            name: "s.toml".into(),
            text: text.into(),
        }
    }

    const OK: &str = "duration_s = 1.0\nanalysis_window_s = [0.0, 1.0]\n";

    /// The `paper()` constructors the crates' tests and benches build from
    /// are `config/paper.toml`'s sections.
    #[test]
    fn the_crates_paper_defaults_are_the_config_file() {
        let l = Loaded::load(&Source::paper(), &Source::scenario("table2").unwrap(), &[]).unwrap();
        assert_eq!(l.config.sensor_noise, plant::SensorNoiseFile::paper());
        assert_eq!(l.config.estimator, estimator::EstimatorFile::paper());
        assert_eq!(l.config.supervisor, supervisor::SupervisorFile::paper());
    }

    #[test]
    fn every_builtin_scenario_loads() {
        for (name, _) in BUILTIN_SCENARIOS {
            let s = Source::scenario(name).unwrap();
            let l = Loaded::load(&Source::paper(), &s, &[]).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(l.name, name);
        }
    }

    #[test]
    fn errors_name_file_key_and_line() {
        let e = Loaded::load(
            &Source::paper(),
            &scen(&format!(
                "{OK}\n[[base.x]]\nkind = \"sine\"\namplitude = 1e-3\nfreq_hz = -5.0\n"
            )),
            &[],
        )
        .unwrap_err();
        assert_eq!(
            (e.file.as_str(), e.line, e.key.as_str()),
            ("s.toml", Some(7), "base.x[0].freq_hz"),
            "{e}"
        );
        let e =
            Loaded::load(&Source::paper(), &scen(&format!("{OK}bogus = 3\n")), &[]).unwrap_err();
        assert_eq!((e.line, e.key.as_str()), (Some(3), "bogus"), "{e}");
        let e = Loaded::load(
            &Source::paper(),
            &scen(&format!("{OK}[control.abs]\nc3 = 1.0\n")),
            &[],
        )
        .unwrap_err();
        assert_eq!(e.file, "s.toml", "{e}");
        assert!(e.to_string().contains("c3"), "{e}");
        let e = Loaded::load(&Source::paper(), &scen("duration_s = \"long\"\n"), &[]).unwrap_err();
        assert_eq!((e.line, e.key.as_str()), (Some(1), "duration_s"), "{e}");
        let e = Loaded::load(&Source::paper(), &scen("duration_s = = 1"), &[]).unwrap_err();
        assert_eq!(e.line, Some(1), "{e}");
        assert!(e.to_string().starts_with("s.toml:1: not valid TOML"), "{e}");
        let e =
            Loaded::load(&Source::paper(), &scen(OK), &["control.abs.k1=-3".into()]).unwrap_err();
        assert_eq!(e.key, "control.abs.k1", "{e}");
        let e =
            Loaded::load(&Source::paper(), &scen(OK), &["control.abs.k9=3".into()]).unwrap_err();
        assert_eq!(
            (e.file.as_str(), e.key.as_str()),
            ("--set", "control.abs.k9"),
            "{e}"
        );
        let e = Loaded::load(
            &Source::paper(),
            &scen("duration_s = 1.0\nanalysis_window_s = [0.0, 2.0]\n"),
            &[],
        )
        .unwrap_err();
        assert_eq!(
            (e.line, e.key.as_str()),
            (Some(2), "analysis_window_s"),
            "{e}"
        );
        assert!(Source::scenario("no-such-thing")
            .unwrap_err()
            .to_string()
            .contains("built-in"));
    }

    #[test]
    fn set_overrides_and_scenario_tables_merge() {
        let l = Loaded::load(
            &Source::paper(),
            &scen(&format!("{OK}[control]\ncrossover_hz = 0.02\n")),
            &[
                "control.abs.k1=42".into(),
                "duration_s=0.5".into(),
                "analysis_window_s=[0.0, 0.5]".into(),
            ],
        )
        .unwrap();
        assert_eq!(l.config.control.crossover_hz, 0.02);
        assert_eq!(l.config.control.abs.k1, 42.0);
        assert_eq!(
            l.config.control.rel.k1, 300.0,
            "untouched keys keep paper.toml's values"
        );
        assert_eq!(l.scenario.duration_s, 0.5);
        assert!(l.window_note.is_none(), "both were set");
    }

    /// `--set duration_s` alone: analyse from the scenario's window start to
    /// the new end; both set: as given; a duration before the window start:
    /// a one-line error naming duration_s.
    #[test]
    fn the_window_follows_a_changed_duration() {
        let t2 = Source::scenario("table2").unwrap();
        let load = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            Loaded::load(&Source::paper(), &t2, &sets)
        };
        let l = load(&[]).unwrap();
        assert_eq!(l.scenario.analysis_window_s, [5.0, 20.0]);
        assert!(l.window_note.is_none());
        let l = load(&["duration_s=300"]).unwrap();
        assert_eq!(l.scenario.analysis_window_s, [5.0, 300.0]);
        assert!(l.window_note.as_deref().unwrap_or("").contains("5–300 s"));
        let l = load(&["duration_s=10"]).unwrap();
        assert_eq!(l.scenario.analysis_window_s, [5.0, 10.0]);
        let l = load(&["duration_s=300", "analysis_window_s=[10.0, 20.0]"]).unwrap();
        assert_eq!(l.scenario.analysis_window_s, [10.0, 20.0]);
        let e = load(&["duration_s=4"]).unwrap_err();
        assert_eq!(
            (e.file.as_str(), e.key.as_str()),
            ("--set", "duration_s"),
            "{e}"
        );
        assert!(e.to_string().contains("analysis_window_s"), "{e}");
        let q = Loaded::load(
            &Source::paper(),
            &Source::scenario("quiet").unwrap(),
            &["duration_s=120".into()],
        )
        .unwrap();
        assert_eq!(q.scenario.analysis_window_s, [1.0, 120.0]);
        assert!(q.scenario.noise);
    }
}
