//! The summary JSON of `../shared/DESIGN.md` ("Contracts tools rely on") and the
//! table printed after a run.

use serde::Serialize;

use crate::failure::{failure_reason, FailureCounts};
use crate::isolation::{Analysis, DofIsolation, PAPER_TABLE2_RATIO};
use crate::spectrum::third_octave::{self, N_BANDS};
use model::DOF_NAMES;

/// 1 µg in m/s².
pub const MICRO_G_M_PER_S2: f64 = 9.80665e-6;
/// 1 mg in m/s².
pub const MILLI_G_M_PER_S2: f64 = 9.80665e-3;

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
    /// Ticks on which the capture or the centring law had some authority:
    /// `modes.levitate + modes.capture + modes.centring` ticks.
    pub capture_ticks: u64,
    /// Ticks on which the allocator scaled the wrench down to the current limit.
    pub saturated_ticks: u64,
    /// ⅓-octave band rms of the true platform acceleration over the analysis
    /// window, against the ISS limit.
    pub third_octave: ThirdOctave,
    /// Ticks and entries of each supervisor mode and law over the whole run.
    pub modes: Modes,
    /// Entries into Capture after the first Levitate phase ended.
    pub capture_episodes_after_levitate: u64,
    /// Largest |true platform acceleration| per DOF from the end of the first
    /// Levitate phase to the end of the run (m/s², rad/s²); null if the run
    /// never left Levitate (or never levitated: control off).
    pub peak_platform_acc_after_levitate: Option<[f64; 6]>,
    /// When each of those peaks happened (s from the start of the run).
    pub peak_platform_acc_after_levitate_at_s: Option<[f64; 6]>,
    /// Every change of law and the platform acceleration it caused.
    pub transitions: Transitions,
    /// Ticks of each kind of failure and when each began (`Summary::failure`).
    pub failures: FailureCounts,
}

/// The changes of law (mode, or the centring weight leaving or reaching 0)
/// and the jolt of each: the largest |true platform acceleration| per DOF in
/// the `jolt_window_s` after it.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Transitions {
    /// Every change of law in the run.
    pub count: u64,
    pub jolt_window_s: f64,
    /// The largest jolt per DOF of any transition from the exit of Levitate
    /// on (m/s², rad/s²); zeros when there was none.
    pub worst_jolt_after_levitate: [f64; 6],
    /// The first `analysis::MAX_TRANSITIONS_KEPT`, in order (`count` says if
    /// some were not kept).
    pub kept: Vec<TransitionJolt>,
}

/// One change of law.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TransitionJolt {
    /// Start of the new law (s from the start of the run).
    pub t_s: f64,
    /// Law names as in `modes`.
    pub from: &'static str,
    pub to: &'static str,
    /// Largest |true platform acceleration| per DOF in the jolt window (m/s², rad/s²).
    pub peak_acc: [f64; 6],
}

impl Transitions {
    fn from_analysis(a: &crate::isolation::Analysis) -> Transitions {
        Transitions {
            count: a.transition_count,
            jolt_window_s: crate::isolation::JOLT_WINDOW_S,
            worst_jolt_after_levitate: a.worst_transition_acc,
            kept: a
                .transitions
                .iter()
                .map(|t| TransitionJolt {
                    t_s: t.t_s,
                    from: t.from.name(),
                    to: t.to.name(),
                    peak_acc: t.peak_acc,
                })
                .collect(),
        }
    }

    /// The kept transition with the largest translational jolt.
    pub fn worst_kept(&self) -> Option<&TransitionJolt> {
        self.kept.iter().max_by(|a, b| {
            let m = |t: &TransitionJolt| t.peak_acc[..3].iter().fold(0.0f64, |x, &y| x.max(y));
            m(a).total_cmp(&m(b))
        })
    }
}

pub use crate::modes::{ModeCount, Modes};

/// Per-DOF arrays of band values (one per band, null where unresolved).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct PerDof<T> {
    pub x: T,
    pub y: T,
    pub z: T,
    pub rx: T,
    pub ry: T,
    pub rz: T,
}

impl<T: Clone> PerDof<T> {
    pub fn from_array(a: [T; 6]) -> Self {
        let [x, y, z, rx, ry, rz] = a;
        PerDof {
            x,
            y,
            z,
            rx,
            ry,
            rz,
        }
    }
    pub fn as_array(&self) -> [&T; 6] {
        [&self.x, &self.y, &self.z, &self.rx, &self.ry, &self.rz]
    }
}

/// Per-translation arrays (the ISS limit is on x, y, z).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct PerAxis<T> {
    pub x: T,
    pub y: T,
    pub z: T,
}

/// ⅓-octave band rms of the true platform acceleration over the analysis
/// window (streamed, `spectrum::third_octave`): bands with nominal centres
/// 10^(n/10) Hz, n = −20..=20, edges centre·10^(±1/20). A band is null when
/// the window did not hold its settling plus ten periods of its centre
/// frequency (or the rate is too low for it).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct ThirdOctave {
    /// Band centres (Hz).
    pub centre_hz: Vec<f64>,
    /// Unit of each DOF's band rms: µg for x, y, z (1 µg = 9.80665e-6 m/s²),
    /// µrad/s² for rx, ry, rz.
    pub units: PerDof<String>,
    /// Band rms per DOF, in `units`; null where unresolved.
    pub band_rms: PerDof<Vec<Option<f64>>>,
    /// ISS limit per band (µg rms): 1.6 from 0.01 to 0.1 Hz, f·16 above.
    pub iss_limit_ug: Vec<f64>,
    /// 20·log10(limit / rms) per band for x, y, z (dB; > 0 is under the
    /// limit); null where unresolved.
    pub margin_db: PerAxis<Vec<Option<f64>>>,
    /// Bands resolved (the same for every DOF).
    pub bands_resolved: usize,
    /// The smallest margin over the resolved bands of x, y, z (dB), its band
    /// centre (Hz) and axis; null if no band was resolved.
    pub worst_margin_db: Option<f64>,
    pub worst_band_hz: Option<f64>,
    pub worst_axis: Option<String>,
    /// Every resolved band of x, y, z under the ISS limit; null if no band
    /// was resolved.
    pub all_under: Option<bool>,
}

/// Rms floor for the margin (µg): a platform that does not move at all has a
/// finite, very large margin rather than an infinite one.
const RMS_FLOOR_UG: f64 = 1e-9;

impl ThirdOctave {
    /// From a bank fed with the platform's true acceleration in SI.
    pub fn from_bank(bank: &third_octave::ThirdOctaveBank<6>) -> ThirdOctave {
        let rms = bank.rms();
        let centre_hz: Vec<f64> = (0..N_BANDS).map(third_octave::centre_hz).collect();
        let iss_limit_ug: Vec<f64> = centre_hz
            .iter()
            .map(|f| third_octave::iss_limit_ug(*f))
            .collect();
        let to_unit = |dof: usize, v: f64| {
            if dof < 3 {
                v / MICRO_G_M_PER_S2
            } else {
                v * 1e6
            }
        };
        let band_rms: [Vec<Option<f64>>; 6] = std::array::from_fn(|d| {
            rms.iter()
                .map(|b| b[d].filter(|v| v.is_finite()).map(|v| to_unit(d, v)))
                .collect()
        });
        let margin: [Vec<Option<f64>>; 3] = std::array::from_fn(|d| {
            band_rms[d]
                .iter()
                .zip(&iss_limit_ug)
                .map(|(r, lim)| r.map(|r| 20.0 * (lim / r.max(RMS_FLOOR_UG)).log10()))
                .collect()
        });
        let mut worst: Option<(f64, usize, usize)> = None;
        for (d, m) in margin.iter().enumerate() {
            for (i, v) in m.iter().enumerate() {
                if let Some(v) = *v {
                    if worst.is_none_or(|(w, _, _)| v < w) {
                        worst = Some((v, i, d));
                    }
                }
            }
        }
        let bands_resolved = (0..N_BANDS)
            .filter(|i| band_rms.iter().all(|b| b[*i].is_some()))
            .count();
        let [mx, my, mz] = margin;
        ThirdOctave {
            centre_hz: centre_hz.clone(),
            units: PerDof::from_array(std::array::from_fn(|d| {
                if d < 3 { "µg" } else { "µrad/s²" }.to_string()
            })),
            band_rms: PerDof::from_array(band_rms),
            iss_limit_ug,
            margin_db: PerAxis {
                x: mx,
                y: my,
                z: mz,
            },
            bands_resolved,
            worst_margin_db: worst.map(|w| w.0),
            worst_band_hz: worst.map(|w| centre_hz[w.1]),
            worst_axis: worst.map(|w| DOF_NAMES[w.2].to_string()),
            all_under: worst.map(|w| w.0 > 0.0),
        }
    }

    /// The lowest and highest resolved band centres (Hz).
    pub fn resolved_range_hz(&self) -> Option<(f64, f64)> {
        let ok: Vec<f64> = self
            .centre_hz
            .iter()
            .zip(&self.band_rms.x)
            .filter(|(_, r)| r.is_some())
            .map(|(f, _)| *f)
            .collect();
        Some((*ok.first()?, *ok.last()?))
    }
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
    /// NaN (JSON null) once the true state was not a number.
    pub max_gap_fraction: f64,
    pub collisions: u64,
    /// Why the run failed, one line (a non-finite state, a collision, a
    /// non-finite coil command, Safe); null when it did not. `maglev run`
    /// exits 3 with it.
    pub failure: Option<String>,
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
            failure: failure_reason(a.collisions, &a.failures),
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
                third_octave: ThirdOctave::from_bank(&a.third_octave),
                modes: Modes::from_counts(&a.modes),
                capture_episodes_after_levitate: a.capture_episodes_after_levitate,
                peak_platform_acc_after_levitate: a
                    .after_levitate
                    .then_some(a.peak_platform_acc_after_levitate),
                peak_platform_acc_after_levitate_at_s: a
                    .after_levitate
                    .then_some(a.peak_platform_acc_after_levitate_at_s),
                transitions: Transitions::from_analysis(a),
                failures: a.failures,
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
                    format!(" ({:.2} mg)", v / MILLI_G_M_PER_S2)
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
        s += &self.long_run_lines();
        s += &format!(
            "wall {:.2} s, real-time factor {:.1}×\n",
            self.wall_s, self.real_time_factor
        );
        if let Some(why) = &self.failure {
            s += &format!("RUN FAILED: {why}\n");
        }
        s
    }

    /// Three lines: time in each mode and law, peak acceleration after
    /// start-up, and the ⅓-octave levels against the ISS limit.
    pub fn long_run_lines(&self) -> String {
        let m = &self.metrics;
        let mut s = String::from("modes (ticks/entries):");
        for (name, c) in m.modes.as_array() {
            if c.ticks > 0 || matches!(name, "isolate" | "centring" | "capture") {
                s += &format!(" {name} {}/{}", c.ticks, c.episodes);
            }
        }
        s += &format!(
            "; captures after levitate {}\n",
            m.capture_episodes_after_levitate
        );
        match (
            &m.peak_platform_acc_after_levitate,
            &m.peak_platform_acc_after_levitate_at_s,
        ) {
            (Some(p), Some(at)) => {
                s += &format!(
                    "peak after levitate: x {:.3} y {:.3} z {:.3} mg (at {:.1}, {:.1}, {:.1} s), rx {:.3e} ry {:.3e} rz {:.3e} rad/s²\n",
                    p[0] / MILLI_G_M_PER_S2,
                    p[1] / MILLI_G_M_PER_S2,
                    p[2] / MILLI_G_M_PER_S2,
                    at[0],
                    at[1],
                    at[2],
                    p[3],
                    p[4],
                    p[5]
                );
            }
            _ => s += "peak after levitate: – (the run never left Levitate)\n",
        }
        let tr = &m.transitions;
        let w = &tr.worst_jolt_after_levitate;
        s += &format!(
            "transitions {}: worst jolt in the {:.0} s after one: x {:.3} y {:.3} z {:.3} mg",
            tr.count,
            tr.jolt_window_s,
            w[0] / MILLI_G_M_PER_S2,
            w[1] / MILLI_G_M_PER_S2,
            w[2] / MILLI_G_M_PER_S2,
        );
        if let Some(t) = tr.worst_kept() {
            s += &format!(" ({} → {} at {:.1} s)", t.from, t.to, t.t_s);
        }
        s += "\n";
        let t = &m.third_octave;
        match (
            t.resolved_range_hz(),
            t.worst_margin_db,
            t.worst_band_hz,
            &t.worst_axis,
        ) {
            (Some((lo, hi)), Some(w), Some(f), Some(axis)) => {
                s += &format!(
                    "1/3-octave vs ISS (x, y, z; {} bands, {}–{} Hz): worst margin {w:.1} dB at {} Hz on {axis}, {}\n",
                    t.bands_resolved,
                    fmt_hz(lo),
                    fmt_hz(hi),
                    fmt_hz(f),
                    if w > 0.0 { "every band under" } else { "OVER the limit" }
                );
            }
            _ => {
                s += "1/3-octave vs ISS: no band resolved (the window is too short)\n";
            }
        }
        s
    }
}

/// A band centre for the terminal: 3 significant digits, no trailing zeros.
fn fmt_hz(f: f64) -> String {
    let decimals = if f > 0.0 && f.is_finite() {
        (2 - f.log10().floor() as i32).clamp(0, 6) as usize
    } else {
        0
    };
    let s = format!("{f:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}
