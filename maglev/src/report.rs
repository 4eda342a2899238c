//! The summary JSON of `../shared/DESIGN.md` ("Contracts tools rely on") and the
//! table printed after a run.

use serde::Serialize;

use crate::analysis::{Analysis, DofIsolation, PAPER_TABLE2_RATIO};
use model::DOF_NAMES;

/// Isolation per DOF, keyed x, y, z, rx, ry, rz.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct IsolationTable {
    pub x: DofIsolation,
    pub y: DofIsolation,
    pub z: DofIsolation,
    pub rx: DofIsolation,
    pub ry: DofIsolation,
    pub rz: DofIsolation,
}

impl IsolationTable {
    pub fn from_array(a: [DofIsolation; 6]) -> Self {
        IsolationTable {
            x: a[0],
            y: a[1],
            z: a[2],
            rx: a[3],
            ry: a[4],
            rz: a[5],
        }
    }
    pub fn as_array(&self) -> [DofIsolation; 6] {
        [self.x, self.y, self.z, self.rx, self.ry, self.rz]
    }
}

/// Scenario-specific measurements beyond the contract.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Metrics {
    /// Largest |relative displacement| per DOF inside the analysis window (m, rad).
    pub max_rel_in_window: [f64; 6],
    /// Largest |true platform acceleration| per DOF inside the window (m/s², rad/s²).
    pub peak_platform_acc: [f64; 6],
    /// Settling time of the relative displacement per translational DOF: s after
    /// the analysis window starts until it stays within the tolerance of its
    /// final value, over the whole run (null if it never did).
    pub settling_time_s: [Option<f64>; 3],
    /// Tolerance used for the settling time (m).
    pub settling_tolerance_m: f64,
    /// Ticks on which the capture law had authority (> 0 weight).
    pub capture_ticks: u64,
    /// Ticks on which the allocator scaled the wrench down to the current limit.
    pub saturated_ticks: u64,
}

/// The summary JSON.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    pub scenario: String,
    pub description: String,
    pub rate_hz: f64,
    pub duration_s: f64,
    pub transport: String,
    pub control: String,
    pub seed: u64,
    pub noise: bool,
    pub analysis_window_s: [f64; 2],
    pub isolation: IsolationTable,
    pub max_gap_fraction: f64,
    pub collisions: u64,
    pub deadline_misses: u64,
    /// `lockstep` or `realtime` (processes only; the other transports are lockstep).
    pub clock: String,
    /// Real time: messages dropped for a reader whose buffer was full, and
    /// ticks the analysis could not use because a message of theirs was dropped.
    pub overflows: u64,
    pub incomplete_ticks: u64,
    /// Deadline misses of each process (processes only).
    pub deadline_misses_by_process: std::collections::BTreeMap<String, u64>,
    /// Messages of the loop's topics the recorder never received (sequence
    /// gaps; 0 when the run was not recorded). Lockstep never drops; real
    /// time counts each drop here, never silently.
    pub dropped_messages: u64,
    /// The same, per topic (heartbeat and health included: they are lossy by
    /// design and not in `dropped_messages`).
    pub dropped_messages_by_topic: std::collections::BTreeMap<String, u64>,
    pub wall_s: f64,
    pub real_time_factor: f64,
    pub metrics: Metrics,
}

/// Settling tolerance: 2 % of a 1 mm step.
pub const SETTLING_TOL_M: f64 = 2e-5;

impl Summary {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scenario: &str,
        description: &str,
        rate_hz: f64,
        duration_s: f64,
        control_on: bool,
        seed: u64,
        noise: bool,
        a: &Analysis,
        window: [f64; 2],
        wall_s: f64,
    ) -> Summary {
        Summary {
            scenario: scenario.to_string(),
            description: description.to_string(),
            rate_hz,
            duration_s,
            transport: "in-process".into(),
            control: if control_on { "on" } else { "off" }.into(),
            seed,
            noise,
            analysis_window_s: window,
            isolation: IsolationTable::from_array(a.isolation()),
            max_gap_fraction: a.max_gap_fraction,
            collisions: a.collisions,
            deadline_misses: 0,
            clock: "lockstep".into(),
            overflows: 0,
            incomplete_ticks: 0,
            deadline_misses_by_process: Default::default(),
            dropped_messages: 0,
            dropped_messages_by_topic: Default::default(),
            wall_s,
            real_time_factor: if wall_s > 0.0 {
                duration_s / wall_s
            } else {
                0.0
            },
            metrics: Metrics {
                max_rel_in_window: a.max_rel_in_window,
                peak_platform_acc: a.peak_platform_acc,
                settling_time_s: std::array::from_fn(|i| {
                    a.settling_time_s(i, window[0], SETTLING_TOL_M)
                }),
                settling_tolerance_m: SETTLING_TOL_M,
                capture_ticks: a.capture_ticks,
                saturated_ticks: a.saturated_ticks,
            },
        }
    }

    /// The per-DOF isolation table for the terminal.
    pub fn table(&self) -> String {
        let mut s = format!(
            "scenario {} ({}, control {}, seed {}, noise {}): {:.1} s at {:.0} Hz, window {:.1}–{:.1} s\n",
            self.scenario,
            self.transport,
            self.control,
            self.seed,
            if self.noise { "on" } else { "off" },
            self.duration_s,
            self.rate_hz,
            self.analysis_window_s[0],
            self.analysis_window_s[1]
        );
        s += "DOF   disturbance pp         platform pp            ratio    Table 2\n";
        let table2 = self.scenario.starts_with("table2");
        for (i, d) in self.isolation.as_array().iter().enumerate() {
            let unit = if i < 3 { "m/s²  " } else { "rad/s²" };
            let ratio = d
                .ratio
                .map(|r| format!("{r:.4}"))
                .unwrap_or_else(|| "  –   ".into());
            let paper = if table2 {
                format!("{:.4}", PAPER_TABLE2_RATIO[i])
            } else {
                String::new()
            };
            let mg = |v: f64| {
                if i < 3 {
                    format!(" ({:.2} mg)", v / 9.80665e-3)
                } else {
                    String::new()
                }
            };
            s += &format!(
                "{:<4}  {:>10.4e} {}{:<12} {:>10.4e}{:<12} {}   {}\n",
                DOF_NAMES[i],
                d.disturbance_pp,
                unit,
                mg(d.disturbance_pp),
                d.platform_pp,
                mg(d.platform_pp),
                ratio,
                paper
            );
        }
        s += &format!(
            "max gap fraction {:.3}, collisions {}, capture ticks {}, saturated ticks {}\n",
            self.max_gap_fraction,
            self.collisions,
            self.metrics.capture_ticks,
            self.metrics.saturated_ticks
        );
        s += &format!(
            "wall {:.2} s, real-time factor {:.1}×\n",
            self.wall_s, self.real_time_factor
        );
        s
    }
}
