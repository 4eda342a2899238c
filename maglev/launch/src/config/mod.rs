//! Loading the configuration and the scenario: TOML files, built-in scenarios,
//! `--set KEY=VALUE` overrides, and one-line errors that name the file, the key
//! and the line.
//!
//! A scenario file holds the scenario keys (`description`, `duration_s`,
//! `ramp_s`, `analysis_window_s`, `initial_rel_pose_mm_mrad`, `noise`, `base`,
//! `disturbance`) and may override any table of `config/paper.toml` (for
//! example `[control.abs]`): the paper tuned its gains per scenario.
//!
//! A `[truth]` table (or `--set truth.<table>.<key>=…`) gives the plant alone
//! other physics than the nominal every other node is built from
//! (`truth.rs`).
//!
//! The analysis window follows the run: `--set duration_s=T` without
//! `--set analysis_window_s=…` analyses from the scenario's own window start
//! (the end of its start-up) to T, so a longer run is measured whole rather
//! than through the scenario's 20 s window.

use std::fmt;

mod dispersions;
mod keys;
mod load;
mod truth;

pub use dispersions::DispersionsFile;
pub use keys::line_of_key;
pub use load::FAULT_SET_KEY;
pub use truth::TRUTH_TABLES;

use plant::Component;
use serde::Deserialize;

/// `config/paper.toml`, built in so that `maglev` runs from any directory.
pub const PAPER_TOML: &str = include_str!("../../../../config/paper.toml");

/// The built-in scenarios: name and text.
pub const BUILTIN_SCENARIOS: [(&str, &str); 10] = [
    (
        "table2",
        include_str!("../../../../config/scenarios/table2.toml"),
    ),
    (
        "table2-ground",
        include_str!("../../../../config/scenarios/table2-ground.toml"),
    ),
    (
        "sweep",
        include_str!("../../../../config/scenarios/sweep.toml"),
    ),
    (
        "step",
        include_str!("../../../../config/scenarios/step.toml"),
    ),
    (
        "sine-track",
        include_str!("../../../../config/scenarios/sine-track.toml"),
    ),
    (
        "table2-2hz",
        include_str!("../../../../config/scenarios/table2-2hz.toml"),
    ),
    (
        "table2-10hz",
        include_str!("../../../../config/scenarios/table2-10hz.toml"),
    ),
    (
        "table2-20hz",
        include_str!("../../../../config/scenarios/table2-20hz.toml"),
    ),
    (
        "table2-50hz",
        include_str!("../../../../config/scenarios/table2-50hz.toml"),
    ),
    (
        "quiet",
        include_str!("../../../../config/scenarios/quiet.toml"),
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

    /// A configuration or scenario file: a regular file (not a device, a
    /// FIFO or a directory, which would block or never end) of at most
    /// [`MAX_FILE_BYTES`], in UTF-8.
    pub fn file(path: &str) -> Result<Source, ConfigError> {
        let refuse = |message: String| ConfigError {
            file: path.to_string(),
            line: None,
            key: String::new(),
            message,
        };
        use std::io::Read;
        // Opened once and checked on the handle, so what is read is what was
        // checked. A FIFO opens without blocking only with O_NONBLOCK.
        #[cfg(unix)]
        let opened = {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new()
                .read(true)
                .custom_flags(libc::O_NONBLOCK)
                .open(path)
        };
        #[cfg(not(unix))]
        let opened = std::fs::File::open(path);
        let file = opened.map_err(|e| refuse(e.to_string()))?;
        let meta = file.metadata().map_err(|e| refuse(e.to_string()))?;
        if !meta.is_file() {
            return Err(refuse(
                "not a regular file (a configuration or scenario is a TOML file)".into(),
            ));
        }
        if meta.len() > MAX_FILE_BYTES {
            return Err(refuse(format!(
                "{} bytes: larger than the {MAX_FILE_BYTES} a configuration or scenario may be",
                meta.len()
            )));
        }
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        file.take(MAX_FILE_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| refuse(e.to_string()))?;
        if bytes.len() as u64 > MAX_FILE_BYTES {
            return Err(refuse(format!(
                "grew past {MAX_FILE_BYTES} bytes while read"
            )));
        }
        let text = String::from_utf8(bytes).map_err(|e| refuse(format!("not UTF-8: {e}")))?;
        Ok(Source {
            name: path.to_string(),
            text,
        })
    }

    pub fn paper() -> Source {
        Source {
            name: "builtin:config/paper.toml".to_string(),
            text: PAPER_TOML.to_string(),
        }
    }
}

/// Largest configuration or scenario file read (bytes): `config/paper.toml`
/// is 15 kB; a megabyte is no hand-written TOML.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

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
    /// Tolerances of the plant as built, for `maglev montecarlo`; no node
    /// reads them. Absent from recordings made before they existed, which
    /// load with the documented defaults.
    #[serde(default)]
    pub dispersions: DispersionsFile,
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
    /// `[[faults]]`: faults injected into the plant at chosen times (also
    /// `--fault TARGET:KIND@START[..END][=VALUE]`, which is `--set fault=…`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<plant::FaultFile>,
}

fn yes() -> bool {
    true
}

const SCENARIO_KEYS: [&str; 9] = [
    "description",
    "duration_s",
    "ramp_s",
    "analysis_window_s",
    "initial_rel_pose_mm_mrad",
    "noise",
    "base",
    "disturbance",
    "faults",
];

/// Everything loaded and checked.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// Scenario name: the built-in name or the file stem.
    pub name: String,
    /// The nominal configuration: what every node but the plant is built
    /// from.
    pub config: ConfigFile,
    /// The plant as built: `config` with `[truth]` on top (equal to it when
    /// there is no `[truth]`). Only its physics tables differ
    /// ([`TRUTH_TABLES`]).
    pub truth: ConfigFile,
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
        assert_eq!(l.config.clone().params_file(), model::ParamsFile::paper());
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

    /// A start past the stops is refused, the coil and its gap use named
    /// (issue 12: a 6.5 mm offset ran, "colliding" at t = 0); a start at the
    /// edge of the gap, or one that the truth's geometry allows, loads.
    #[test]
    fn an_initial_pose_inside_the_stops_is_refused() {
        let at = |pose: &str| {
            Loaded::load(
                &Source::paper(),
                &Source::scenario("table2").unwrap(),
                &[format!("initial_rel_pose_mm_mrad={pose}")],
            )
        };
        let e = at("[6.5, 0, 0, 0, 0, 0]").unwrap_err();
        assert_eq!(e.key, "initial_rel_pose_mm_mrad", "{e}");
        assert!(e.to_string().contains("at 1.30 of its clearance"), "{e}");
        // 4 mrad about z moves the coils 191 mm off the z axis by 0.77 mm in x.
        let e = at("[4.5, 0, 0, 0, 0, 4]").unwrap_err();
        assert!(e.to_string().contains("inside its stops"), "{e}");
        at("[4.9, 0, 0, 0, 0, 0]").unwrap();
        at("[0, -4.9, 0, 0, 0, 0]").unwrap();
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

    /// `[plant.coil_drive]`: the lag by default (a file without the table
    /// too), the circuit on request, and a bad value a one-line error naming
    /// its key, checked against the plant as built.
    #[test]
    fn the_coil_drive_is_configured_and_checked() {
        use plant::coil_drive::{CoilDriveFile, DriveKind};
        let t2 = Source::scenario("table2").unwrap();
        let load = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            Loaded::load(&Source::paper(), &t2, &sets)
        };
        let l = load(&[]).unwrap();
        assert_eq!(l.config.plant.coil_drive, CoilDriveFile::default());
        let old = Source {
            name: "old.toml".into(),
            text: PAPER_TOML
                .split("[plant.coil_drive]")
                .next()
                .unwrap()
                .to_string()
                + &PAPER_TOML[PAPER_TOML.find("[estimator]").unwrap()..],
        };
        let l = Loaded::load(&old, &t2, &[]).unwrap();
        assert_eq!(l.config.plant.coil_drive.drive, DriveKind::Lag);
        let l = load(&["plant.coil_drive.drive=circuit"]).unwrap();
        assert_eq!(l.config.plant.coil_drive.drive, DriveKind::Circuit);
        let key = |sets: &[&str]| load(sets).unwrap_err().key;
        assert_eq!(
            key(&["plant.coil_drive.drive=ideal"]),
            "plant.coil_drive.drive"
        );
        assert_eq!(
            key(&["plant.coil_drive.inductance_h=0"]),
            "plant.coil_drive.inductance_h"
        );
        assert_eq!(
            key(&["plant.coil_drive.dac_bits=2"]),
            "plant.coil_drive.dac_bits"
        );
        assert_eq!(
            key(&["plant.coil_drive.inductance_mh=2"]),
            "plant.coil_drive.inductance_mh"
        );
        // 4 Ω × 3 A needs 12 V: only the circuit has a supply to check.
        let low = "plant.coil_drive.supply_voltage_v=11";
        assert!(load(&[low]).is_ok());
        let e = load(&[low, "plant.coil_drive.drive=circuit"]).unwrap_err();
        assert_eq!(e.key, "plant.coil_drive.supply_voltage_v", "{e}");
        assert!(!e.to_string().contains('\n'), "{e}");
        // Against the current limit as built.
        let e = load(&[
            "plant.coil_drive.drive=circuit",
            "plant.coil_drive.supply_voltage_v=13",
            "truth.actuators.current_limit_a=3.5",
        ])
        .unwrap_err();
        assert_eq!(e.key, "plant.coil_drive.supply_voltage_v", "{e}");
    }
}
