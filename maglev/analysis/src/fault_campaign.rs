//! `maglev faults`: a scenario flown once per single fault, and what each
//! did — when it was detected and by what action, whether the platform hit
//! the stops, how much of the gap it used, whether a non-finite coil command
//! left the allocator, and the isolation in a window after the fault.
//!
//! The list ([`single_faults`]) is every sensor channel × {NaN, stuck,
//! dropout, bias step} and every coil × {open, stuck, half gain, saturated},
//! every loop topic's messages lost for [`LOSS_S`], and every node process
//! × {frozen for [`FREEZE_S`], killed}, the last two played in one thread on
//! ticks (`maglev_launch::sim`, `stalls.rs`). Late messages are not
//! injected yet (docs/faults.md).
//!
//! Detection today is what the estimator and the supervisor do: a channel
//! left out by the estimator's range check, an invalid estimate, Safe. A
//! fault the loop rides through without any of them is "not detected",
//! whatever its effect; that is the measurement the detection, isolation and
//! recovery nodes are to improve.

use maglev_launch::config::{Loaded, FAULT_SET_KEY};
use maglev_launch::run::{progress_bar, Run};
use maglev_launch::sim::RunOptions;
use plant::faults::SensorArray;
use plant::{FaultFile, FaultKind};
use serde::Serialize;

use crate::isolation::PAPER_TABLE2_RATIO;
use crate::montecarlo::quoted;
use crate::Analysed;

/// A bias step per sensor kind: about a hundred times the noise floor and
/// well inside the range, a fault a cross-check should catch.
pub const ACCEL_BIAS_STEP_MPS2: f64 = 0.01;
pub const PSD_BIAS_STEP_M: f64 = 1e-4;

/// How long a process is frozen (s): half the heartbeat timeout, so that
/// the loop must ride it out (the watchdog does not end the run).
pub const FREEZE_S: f64 = 0.5;

/// How long every message of a topic is lost in the campaign (s): 50 ticks
/// at the paper's 5 kHz, a burst of drops a loaded reader would see.
pub const LOSS_S: f64 = 0.01;

/// Every single fault of the campaign, starting at `at_s`.
pub fn single_faults(at_s: f64) -> Vec<FaultFile> {
    let mut list = Vec::new();
    for array in SensorArray::ALL {
        let step = match array {
            SensorArray::Psd => PSD_BIAS_STEP_M,
            _ => ACCEL_BIAS_STEP_MPS2,
        };
        for i in 0..array.channels() {
            for kind in [
                FaultKind::Nan,
                FaultKind::Stuck,
                FaultKind::Dropout,
                FaultKind::BiasStep,
            ] {
                list.push(FaultFile {
                    target: format!("{}[{i}]", array.name()),
                    kind,
                    start_s: at_s,
                    end_s: None,
                    value: (kind == FaultKind::BiasStep).then_some(step),
                });
            }
        }
    }
    for a in 0..model::N_COILS {
        for kind in FaultKind::COIL {
            list.push(FaultFile {
                target: format!("coil[{a}]"),
                kind,
                start_s: at_s,
                end_s: None,
                value: None,
            });
        }
    }
    for topic in plant::message_topics() {
        list.push(FaultFile {
            target: format!("message[{}]", topic.name()),
            kind: FaultKind::Lost,
            start_s: at_s,
            end_s: Some(at_s + LOSS_S),
            value: None,
        });
    }
    for process in &msgs::PROCESSES[1..] {
        for kind in FaultKind::PROCESS {
            list.push(FaultFile {
                target: format!("process[{process}]"),
                kind,
                start_s: at_s,
                end_s: (kind == FaultKind::Freeze).then_some(at_s + FREEZE_S),
                value: None,
            });
        }
    }
    list
}

/// What one faulted run did.
#[derive(Debug, Clone, Serialize)]
pub struct FaultRun {
    /// The fault in `--fault` form.
    pub fault: String,
    pub detected: bool,
    /// From the fault's start to its detection (s).
    pub detect_latency_s: Option<f64>,
    /// What was done about it: `none`, `channel left out`, `safe (coils off)`.
    pub action: String,
    pub collisions: u64,
    pub max_gap_fraction: f64,
    pub nonfinite_commands: u64,
    /// The least of the six DOFs' isolation ratios over the window after
    /// the fault (none where the base does not move).
    pub ratio_after: Option<f64>,
    /// Every DOF above the paper's Table 2 ratio in that window.
    pub above_table2: bool,
    /// The run failed to run (an error, not a failure of the loop).
    pub error: Option<String>,
    /// `maglev run …` that reproduces it.
    pub command: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct FaultCampaign {
    pub scenario: String,
    pub fault_at_s: f64,
    pub analysis_window_s: [f64; 2],
    pub runs: Vec<FaultRun>,
}

pub struct Options {
    /// When every fault starts (s).
    pub at_s: f64,
    /// The run's length (s); the ratio is measured from `at_s + settle_s`.
    pub duration_s: f64,
    pub settle_s: f64,
    pub seed: u64,
    pub show_progress: bool,
    /// `maglev run --scenario S` and the user's options, to which each
    /// run's `--set`s are added.
    pub reproduce_with: String,
    /// Only the faults whose `--fault` form contains this.
    pub only: Option<String>,
}

/// Fly `base` once per single fault.
pub fn fault_campaign(base: &Loaded, opts: &Options) -> anyhow::Result<FaultCampaign> {
    let window = [opts.at_s + opts.settle_s, opts.duration_s];
    anyhow::ensure!(
        opts.at_s.is_finite() && opts.at_s >= 0.0 && window[0] < window[1],
        "the fault at {} s and {} s of settling leave no window before the end at {} s",
        opts.at_s,
        opts.settle_s,
        opts.duration_s
    );
    let faults: Vec<FaultFile> = single_faults(opts.at_s)
        .into_iter()
        .filter(|f| {
            opts.only
                .as_ref()
                .is_none_or(|o| f.compact().contains(o.as_str()))
        })
        .collect();
    anyhow::ensure!(!faults.is_empty(), "no fault matches --only");
    let mut jobs = Vec::with_capacity(faults.len());
    for f in &faults {
        let sets: Vec<String> = base
            .sets
            .iter()
            .cloned()
            .chain([
                format!("duration_s={}", opts.duration_s),
                format!("analysis_window_s=[{}, {}]", window[0], window[1]),
                format!("{FAULT_SET_KEY}={}", f.compact()),
            ])
            .collect();
        let cfg = Loaded::load(&base.config_source, &base.scenario_source, &sets)
            .map_err(|e| anyhow::anyhow!("{}: {e}", f.compact()))?;
        let mut command = format!("{} --seed {}", opts.reproduce_with, opts.seed);
        for s in &sets {
            command.push_str(" --set ");
            command.push_str(&quoted(s));
        }
        jobs.push((f.compact(), cfg, command));
    }
    let label = format!("faults {} ({} runs)", base.name, jobs.len());
    let bar = progress_bar(jobs.len() as u64, &label, opts.show_progress);
    let run_opts = RunOptions {
        control_on: true,
        seed: opts.seed,
    };
    let runs = crate::parallel::on_all_cores(
        &jobs,
        |(fault, cfg, command)| {
            let summary = Run::new(cfg, run_opts)
                .progress(false)
                .analysed()
                .map(|r| r.summary);
            row(
                fault,
                command,
                opts.at_s,
                summary.map_err(|e| format!("{e:#}")),
            )
        },
        || bar.inc(1),
    );
    bar.finish_and_clear();
    Ok(FaultCampaign {
        scenario: base.name.clone(),
        fault_at_s: opts.at_s,
        analysis_window_s: window,
        runs,
    })
}

/// The name of channel `bit` of `Estimate::rejected_channels`, as a fault
/// target is written.
pub fn channel_name(bit: u32) -> String {
    match bit {
        0..=5 => format!("base_accel_mps2[{bit}]"),
        6..=11 => format!("platform_accel_mps2[{}]", bit - 6),
        _ => format!("psd_m[{}]", bit - 12),
    }
}

/// What the estimator and the supervisor did: the channels left out, then
/// the forms of Safe entered, in order of severity; "none" if nothing.
fn action(f: &crate::failure::FailureCounts) -> String {
    let mut parts = Vec::new();
    let left_out: Vec<String> = (0..20)
        .filter(|b| f.rejected_channels_ever & (1 << b) != 0)
        .map(channel_name)
        .collect();
    if !left_out.is_empty() {
        parts.push(format!("left out {}", left_out.join(" ")));
    }
    let coils: Vec<String> = (0..8)
        .filter(|a| f.failed_coils_ever & (1 << a) != 0)
        .map(|a| format!("coil[{a}]"))
        .collect();
    if !coils.is_empty() {
        parts.push(format!("flew around {}", coils.join(" ")));
    }
    if f.stale_input_ticks > 0 {
        parts.push(format!("held inputs on {} ticks", f.stale_input_ticks));
    }
    if f.ended_early_s.is_some() {
        parts.push("watchdog ended the run".into());
    }
    for (ticks, what) in [
        (f.safe_centre_ticks, "safe: centre on PSDs"),
        (f.safe_hold_ticks, "safe: hold on accels"),
        (f.safe_ticks, "safe: coils off"),
    ] {
        if ticks > 0 {
            parts.push(what.to_string());
        }
    }
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join("; ")
    }
}

fn row(fault: &str, command: &str, at_s: f64, summary: Result<crate::Summary, String>) -> FaultRun {
    let s = match summary {
        Ok(s) => s,
        Err(e) => {
            return FaultRun {
                fault: fault.to_string(),
                detected: false,
                detect_latency_s: None,
                action: "none".into(),
                collisions: 0,
                max_gap_fraction: f64::NAN,
                nonfinite_commands: 0,
                ratio_after: None,
                above_table2: false,
                error: Some(e),
                command: command.to_string(),
            }
        }
    };
    let f = &s.metrics.failures;
    // The estimator's and the supervisor's reactions, from the fault's
    // start on: a channel left out, an invalid estimate, Safe.
    let detected_at = [
        f.first_rejected_channel_s,
        f.first_failed_coil_s,
        f.first_invalid_estimate_s,
        f.first_safe_s,
        f.first_safe_centre_s,
        f.first_safe_hold_s,
        f.first_stale_input_s,
        f.ended_early_s,
    ]
    .into_iter()
    .flatten()
    .filter(|t| *t >= at_s)
    .reduce(f64::min);
    let ratios = s.isolation.as_array().map(|d| d.ratio);
    let ratio_after = ratios.iter().flatten().copied().reduce(f64::min);
    FaultRun {
        fault: fault.to_string(),
        detected: detected_at.is_some(),
        detect_latency_s: detected_at.map(|t| t - at_s),
        action: action(f),
        collisions: s.collisions,
        max_gap_fraction: s.max_gap_fraction,
        nonfinite_commands: f.nonfinite_command_ticks,
        ratio_after,
        above_table2: ratio_after.is_some()
            && (0..6).all(|k| ratios[k].is_none_or(|r| r > PAPER_TABLE2_RATIO[k])),
        error: None,
        command: command.to_string(),
    }
}

impl FaultCampaign {
    /// The table: one row per fault, then the totals.
    pub fn table(&self) -> String {
        let mut out = format!(
            "faults on {} from {} s; isolation over {}–{} s\n",
            self.scenario, self.fault_at_s, self.analysis_window_s[0], self.analysis_window_s[1]
        );
        // The action column is as wide as its longest entry.
        let w = self
            .runs
            .iter()
            .map(|r| r.action.chars().count())
            .fold("action".len(), usize::max);
        out += &format!(
            "{:<42} {:>14} {:<w$} {:>10} {:>8} {:>9} {:>8}\n",
            "fault", "detected (s)", "action", "collisions", "max gap", "ratio", "nonfin"
        );
        for r in &self.runs {
            if let Some(e) = &r.error {
                out += &format!("{:<42} error: {e}\n", r.fault);
                continue;
            }
            let detected = r
                .detect_latency_s
                .map_or("no".to_string(), |l| format!("yes ({l:.4})"));
            let ratio = r.ratio_after.map_or("-".to_string(), |v| format!("{v:.4}"));
            out += &format!(
                "{:<42} {:>14} {:<w$} {:>10} {:>8.3} {:>9} {:>8}\n",
                r.fault,
                detected,
                r.action,
                r.collisions,
                r.max_gap_fraction,
                ratio,
                r.nonfinite_commands
            );
        }
        let n = self.runs.len();
        let count = |p: &dyn Fn(&FaultRun) -> bool| self.runs.iter().filter(|r| p(r)).count();
        out += &format!(
            "{n} faults: detected {}, collisions in {}, non-finite commands in {}, \
             above Table 2 after {}, errors {}\n",
            count(&|r| r.detected),
            count(&|r| r.collisions > 0),
            count(&|r| r.nonfinite_commands > 0),
            count(&|r| r.above_table2),
            count(&|r| r.error.is_some()),
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_list_holds_every_channel_coil_topic_and_process_with_each_kind_once() {
        let list = single_faults(10.0);
        // 20 sensor channels × 4 kinds + 8 coils × 4 kinds + 6 topics lost
        // + 5 node processes × {freeze, kill}.
        assert_eq!(list.len(), 20 * 4 + 8 * 4 + 6 + 5 * 2);
        let mut names: Vec<String> = list.iter().map(FaultFile::compact).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), list.len(), "no fault twice");
        for f in &list {
            f.check(20.0)
                .unwrap_or_else(|e| panic!("{}: {e}", f.compact()));
        }
    }
}
