//! What a recording says about its run besides the messages: the run's
//! identity at the start (`maglev.run`), its outcome at the end
//! (`maglev.run.end`). Both are MCAP metadata records, a string map each:
//! string fields are stored as they are, every other field as JSON text, so
//! Foxglove's metadata panel shows them readably.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Name of the metadata record written at the start of a recording.
pub const RUN_METADATA: &str = "maglev.run";
/// Name of the metadata record written when the run ended normally.
pub const END_METADATA: &str = "maglev.run.end";
/// The profile in the MCAP header.
pub const PROFILE: &str = "ros2";
/// Attachments: the configuration and scenario files as loaded, and the
/// node specs built from them (what every node of the run was constructed from).
pub const CONFIG_ATTACHMENT: &str = "config.toml";
pub const SCENARIO_ATTACHMENT: &str = "scenario.toml";
pub const SPECS_ATTACHMENT: &str = "node-specs.json";
/// Version of this layout of metadata and attachments.
pub const FORMAT_VERSION: u32 = 1;

/// The run a recording holds.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunInfo {
    pub format_version: u32,
    /// `maglev` version that recorded.
    pub program_version: String,
    /// `msgs::SCHEMA_VERSION` of the recorded messages.
    pub schema_version: u32,
    pub scenario: String,
    pub scenario_description: String,
    /// Where the configuration came from (a path or `builtin:…`).
    pub config_source: String,
    pub scenario_source: String,
    /// The `--set KEY=VALUE` overrides of the run, in order.
    pub sets: Vec<String>,
    pub seed: u64,
    /// "on" or "off".
    pub control: String,
    pub noise: bool,
    pub rate_hz: f64,
    pub duration_s: f64,
    pub ticks: u64,
    /// Analysis window of the summary (s from the start).
    pub analysis_window_s: [f64; 2],
    /// "in-process", "threads" or "processes".
    pub transport: String,
    /// "lockstep" or "realtime".
    pub clock: String,
    /// The processes' wait strategy, "" for the other transports.
    pub wait: String,
    /// Each node's input topics in the order its process reads them
    /// (`runtime::Ports::INPUTS`): the order of the input ticks of its
    /// real-time traces. Empty in recordings made before it was kept
    /// (29e959c and older), which read the order of that time.
    pub input_order: BTreeMap<String, Vec<String>>,
}

impl RunInfo {
    /// What the reader must know before it sizes anything from this
    /// record: a rate a run could have had, and a duration and tick count
    /// that agree with it and stay within a day (issue 12: `rate_hz` 1e17
    /// panicked on a capacity overflow, 0 gave a table of zeros).
    pub fn validate(&self) -> Result<(), MetadataError> {
        let err = |message: String| MetadataError {
            record: RUN_METADATA.to_string(),
            message,
        };
        if !(self.rate_hz.is_finite() && (100.0..=100_000.0).contains(&self.rate_hz)) {
            return Err(err(format!(
                "rate_hz {} is no control rate (100 to 100000 Hz)",
                self.rate_hz
            )));
        }
        if !(self.duration_s.is_finite() && (0.0..=86_400.0).contains(&self.duration_s)) {
            return Err(err(format!(
                "duration_s {} is not in [0, 86400] s",
                self.duration_s
            )));
        }
        let expected = (self.duration_s * self.rate_hz).round();
        if (self.ticks as f64 - expected).abs() > 1.0 {
            return Err(err(format!(
                "ticks {} disagrees with duration_s × rate_hz = {expected}",
                self.ticks
            )));
        }
        let [w0, w1] = self.analysis_window_s;
        if !(w0.is_finite() && w1.is_finite() && 0.0 <= w0 && w0 <= w1 && w1 <= self.duration_s) {
            return Err(err(format!(
                "analysis_window_s [{w0}, {w1}] is not inside [0, duration_s]"
            )));
        }
        Ok(())
    }
}

/// Keys added to a record after its format was first written: a recording
/// made before may lack them, and reads their defaults.
const ADDED_KEYS: [&str; 1] = ["input_order"];

/// How the run ended, written when it did (a killed run has none).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunEnd {
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Ticks the run completed (the recorder observed).
    pub ticks_observed: u64,
    pub deadline_misses: u64,
    pub deadline_misses_by_process: BTreeMap<String, u64>,
    pub overflows: u64,
    pub incomplete_ticks: u64,
    /// Messages recorded, per topic.
    pub recorded: BTreeMap<String, u64>,
    /// Messages the recorder never received (sequence gaps), per topic.
    pub dropped: BTreeMap<String, u64>,
    /// Empty when the run succeeded, else its error.
    pub error: String,
}

/// Why a metadata record could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("metadata {record}: {message}")]
pub struct MetadataError {
    pub record: String,
    pub message: String,
}

/// A struct as a metadata string map.
pub fn to_map<T: Serialize>(value: &T) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    if let Ok(serde_json::Value::Object(obj)) = serde_json::to_value(value) {
        for (k, v) in obj {
            let text = match v {
                serde_json::Value::String(s) => s,
                other => other.to_string(),
            };
            out.insert(k, text);
        }
    }
    out
}

/// A metadata string map back into its struct. Which fields are strings is
/// read off the struct's default, so a string "1" stays a string.
pub fn from_map<T: Serialize + for<'de> Deserialize<'de> + Default>(
    record: &str,
    map: &BTreeMap<String, String>,
) -> Result<T, MetadataError> {
    let err = |message: String| MetadataError {
        record: record.to_string(),
        message,
    };
    let defaults = match serde_json::to_value(T::default()) {
        Ok(serde_json::Value::Object(o)) => o,
        _ => return Err(err("not a record type".into())),
    };
    let mut obj = serde_json::Map::new();
    for (k, default) in &defaults {
        let Some(text) = map.get(k) else {
            if ADDED_KEYS.contains(&k.as_str()) {
                obj.insert(k.clone(), default.clone());
                continue;
            }
            return Err(err(format!("has no key {k}")));
        };
        let v = if default.is_string() {
            serde_json::Value::String(text.clone())
        } else {
            serde_json::from_str(text).map_err(|e| err(format!("key {k}: {e}")))?
        };
        obj.insert(k.clone(), v);
    }
    serde_json::from_value(serde_json::Value::Object(obj)).map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_info_round_trips_through_a_string_map() {
        let info = RunInfo {
            format_version: FORMAT_VERSION,
            program_version: "0.1.0".into(),
            schema_version: 1,
            scenario: "1".into(),
            sets: vec!["control.abs.k1=2".into()],
            seed: 7,
            control: "on".into(),
            rate_hz: 5000.0,
            duration_s: 0.1 + 0.2,
            ticks: 1500,
            analysis_window_s: [5.0, 20.0],
            transport: "processes".into(),
            input_order: [("allocator".to_string(), vec!["wrench/abs".to_string()])].into(),
            ..Default::default()
        };
        let map = to_map(&info);
        assert_eq!(map["scenario"], "1");
        assert_eq!(map["rate_hz"], "5000.0");
        let back: RunInfo = from_map(RUN_METADATA, &map).unwrap();
        assert_eq!(back, info);
        // A recording from before `input_order` was kept reads it empty.
        let mut older = map.clone();
        older.remove("input_order");
        let back: RunInfo = from_map(RUN_METADATA, &older).unwrap();
        assert!(back.input_order.is_empty());
        assert_eq!(
            back,
            RunInfo {
                input_order: Default::default(),
                ..info.clone()
            }
        );
        let mut missing = map.clone();
        missing.remove("seed");
        let e = from_map::<RunInfo>(RUN_METADATA, &missing).unwrap_err();
        assert!(e.to_string().contains("seed"), "{e}");
        let mut bad = map;
        bad.insert("ticks".into(), "many".into());
        assert!(from_map::<RunInfo>(RUN_METADATA, &bad).is_err());
    }
}
