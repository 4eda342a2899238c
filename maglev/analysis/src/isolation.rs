//! What a run measured: peak-to-peak accelerations in the analysis window (the
//! paper's Table 2), gap use and collisions, decimated time histories for the
//! plots, full-rate window samples for spectra, and scenario metrics.
//!
//! Long runs (an hour is 18 M ticks at 5 kHz) are measured as they stream, in
//! constant memory: the ⅓-octave band rms of the true platform acceleration
//! over the window (`spectrum::third_octave`), the ticks and entries of each
//! supervisor mode and law over the whole run, and the peak acceleration after
//! the start-up Levitate phase and when it happened, and every change of law
//! with the peak acceleration in the [`JOLT_WINDOW_S`] after it — what shows
//! whether the gap management jolts the platform over hours, which a 20 s
//! window never sees.

use msgs::{Mode, Supervision};
use serde::Serialize;

use crate::failure::{count_at, FailureCounts};
use crate::spectrum::third_octave::ThirdOctaveBank;
use maglev_launch::sim::TickRecord;

/// Unit of each DOF's acceleration.
pub const ACC_UNITS: [&str; 6] = ["m/s²", "m/s²", "m/s²", "rad/s²", "rad/s²", "rad/s²"];

/// Table 2 of the paper: isolation ratio per DOF.
pub const PAPER_TABLE2_RATIO: [f64; 6] = [0.9492, 0.9638, 0.9548, 0.8566, 0.865, 0.8734];

/// Largest number of points kept per decimated series.
const MAX_POINTS: usize = 20_000;
/// Longest window kept at full rate for spectra (s).
const MAX_SPECTRUM_S: f64 = 60.0;
/// How long after a change of law its jolt is measured (s): the centring
/// weight glides for ≥ 2 s, the loop's slowest fast mode is well inside it.
pub const JOLT_WINDOW_S: f64 = 2.0;
/// Most transitions kept one by one (the rest are counted, and still enter
/// the worst jolt): a supervisor that chatters must not grow memory.
pub const MAX_TRANSITIONS_KEPT: usize = 1000;

/// One change of law, and the largest |true platform acceleration| per DOF
/// in the [`JOLT_WINDOW_S`] after it (m/s², rad/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub t_s: f64,
    pub from: Law,
    pub to: Law,
    pub peak_acc: [f64; 6],
}

/// What had authority on a tick: the supervisor's mode, with Isolate split by
/// whether the centring law had some weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Law {
    /// No control (`--control off`).
    Idle,
    /// Start-up: the capture law alone.
    Levitate,
    /// Isolation alone (centring weight 0).
    Isolate,
    /// Isolate with the centring law given some weight (> 0).
    Centring,
    /// Hard gap limit: the capture law alone.
    Capture,
    /// Coils off.
    Safe,
    /// Safe on the PSDs: the capture law alone, accelerometers out.
    SafeCentre,
    /// Safe on the accelerometers: the capture law on the predicted pose.
    SafeHold,
}

impl Law {
    /// Every law, in the order of [`ModeCounts`]'s arrays.
    pub const ALL: [Law; 8] = [
        Law::Idle,
        Law::Levitate,
        Law::Isolate,
        Law::Centring,
        Law::Capture,
        Law::Safe,
        Law::SafeCentre,
        Law::SafeHold,
    ];

    /// The name the summary JSON uses.
    pub fn name(self) -> &'static str {
        match self {
            Law::Idle => "idle",
            Law::Levitate => "levitate",
            Law::Isolate => "isolate",
            Law::Centring => "centring",
            Law::Capture => "capture",
            Law::Safe => "safe",
            Law::SafeCentre => "safe_centre",
            Law::SafeHold => "safe_hold",
        }
    }

    /// The law of a supervision message. Schema 2 gives the centring law its
    /// weight in `centring_weight`; supervisors before that ramped
    /// `capture_weight` between 0 and 1 in Isolate instead: both count as
    /// centring.
    pub fn of(s: &Supervision) -> Law {
        match s.mode {
            Mode::Idle => Law::Idle,
            Mode::Levitate => Law::Levitate,
            Mode::Capture => Law::Capture,
            Mode::Safe => Law::Safe,
            Mode::SafeCentre => Law::SafeCentre,
            Mode::SafeHold => Law::SafeHold,
            Mode::Isolate if s.centring_weight > 0.0 || s.capture_weight > 0.0 => Law::Centring,
            Mode::Isolate => Law::Isolate,
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Ticks and episodes (entries from another law, the first tick counting as
/// one) of each [`Law`], indexed as [`Law::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ModeCounts {
    pub ticks: [u64; 8],
    pub episodes: [u64; 8],
}

/// Decimated histories for plots. Index i is sample i.
#[derive(Debug, Clone, Default)]
pub struct History {
    pub t_s: Vec<f64>,
    pub base_pose: Vec<[f64; 6]>,
    pub platform_pose: Vec<[f64; 6]>,
    pub platform_vel: Vec<[f64; 6]>,
    pub platform_acc: Vec<[f64; 6]>,
    pub base_acc: Vec<[f64; 6]>,
    pub rel_pose: Vec<[f64; 6]>,
    pub max_gap: Vec<f64>,
}

/// Accumulates a run tick by tick; no per-tick allocation beyond the
/// pre-sized buffers.
#[derive(Debug, Clone)]
pub struct Analysis {
    dt_s: f64,
    window: [f64; 2],
    decimate: u64,
    pub history: History,
    base_min: [f64; 6],
    base_max: [f64; 6],
    plat_min: [f64; 6],
    plat_max: [f64; 6],
    pub max_gap_fraction: f64,
    pub collisions: u64,
    in_contact: bool,
    /// Full-rate samples in the (first 60 s of the) window.
    pub window_base_acc: Vec<[f64; 6]>,
    pub window_platform_acc: Vec<[f64; 6]>,
    window_cap: usize,
    /// Largest |relative displacement| per DOF inside the window (m, rad).
    pub max_rel_in_window: [f64; 6],
    /// Largest |platform acceleration| per DOF inside the window.
    pub peak_platform_acc: [f64; 6],
    /// Ticks on which the capture or the centring law had some authority
    /// (Levitate, Capture, or Isolate with centring).
    pub capture_ticks: u64,
    pub saturated_ticks: u64,
    /// ⅓-octave bank of the true platform acceleration (SI) over the window.
    pub third_octave: ThirdOctaveBank<6>,
    /// Ticks and entries of each law over the whole run.
    pub modes: ModeCounts,
    last_law: Option<Law>,
    /// The first Levitate phase has ended (a tick of another law followed it).
    pub after_levitate: bool,
    /// Entries into Capture after the first Levitate phase ended.
    pub capture_episodes_after_levitate: u64,
    /// Largest |true platform acceleration| per DOF from the end of the first
    /// Levitate phase to the end of the run (m/s², rad/s²).
    pub peak_platform_acc_after_levitate: [f64; 6],
    /// When each of those peaks happened (s).
    pub peak_platform_acc_after_levitate_at_s: [f64; 6],
    /// The first [`MAX_TRANSITIONS_KEPT`] changes of law.
    pub transitions: Vec<Transition>,
    /// Every change of law (the first tick is not one).
    pub transition_count: u64,
    /// The largest per-DOF jolt of any transition after the start-up began to
    /// end (the exit from Levitate included), kept or not.
    pub worst_transition_acc: [f64; 6],
    /// The transition whose jolt is being measured: its first tick and its
    /// index in `transitions` if kept.
    open_transition: Option<(u64, Option<usize>)>,
    /// What makes a run a failure, however its isolation reads.
    pub failures: FailureCounts,
    /// A DOF whose true platform acceleration was non-finite in the window:
    /// its peak-to-peak is NaN from then on (`f64::max` would skip it).
    plat_nonfinite: [bool; 6],
    /// The coils failed on the first tick: the configured ones (the coil
    /// check cannot find one before its first comparison, ticks later).
    configured_failed_coils: Option<u32>,
}

/// One DOF of the isolation table.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct DofIsolation {
    /// Peak-to-peak base acceleration (m/s² or rad/s²).
    pub disturbance_pp: f64,
    /// Peak-to-peak true platform acceleration at its frame origin.
    pub platform_pp: f64,
    /// 1 − platform/disturbance; None where the base did not move in this DOF.
    pub ratio: Option<f64>,
}

impl Analysis {
    pub fn new(rate_hz: f64, ticks: u64, window: [f64; 2]) -> Self {
        let decimate = (ticks / MAX_POINTS as u64).max(1);
        let n = (ticks / decimate + 1) as usize;
        let window_cap =
            (((window[1] - window[0]).min(MAX_SPECTRUM_S)) * rate_hz).ceil() as usize + 1;
        let mut history = History::default();
        history.t_s.reserve(n);
        for v in [
            &mut history.base_pose,
            &mut history.platform_pose,
            &mut history.platform_vel,
            &mut history.platform_acc,
            &mut history.base_acc,
            &mut history.rel_pose,
        ] {
            v.reserve(n);
        }
        history.max_gap.reserve(n);
        Analysis {
            dt_s: 1.0 / rate_hz,
            window,
            decimate,
            history,
            base_min: [f64::MAX; 6],
            base_max: [f64::MIN; 6],
            plat_min: [f64::MAX; 6],
            plat_max: [f64::MIN; 6],
            max_gap_fraction: 0.0,
            collisions: 0,
            in_contact: false,
            window_base_acc: Vec::with_capacity(window_cap),
            window_platform_acc: Vec::with_capacity(window_cap),
            window_cap,
            max_rel_in_window: [0.0; 6],
            peak_platform_acc: [0.0; 6],
            capture_ticks: 0,
            saturated_ticks: 0,
            third_octave: ThirdOctaveBank::new(rate_hz),
            modes: ModeCounts::default(),
            last_law: None,
            after_levitate: false,
            capture_episodes_after_levitate: 0,
            peak_platform_acc_after_levitate: [0.0; 6],
            peak_platform_acc_after_levitate_at_s: [0.0; 6],
            transitions: Vec::with_capacity(64),
            transition_count: 0,
            worst_transition_acc: [0.0; 6],
            open_transition: None,
            failures: FailureCounts::default(),
            plat_nonfinite: [false; 6],
            configured_failed_coils: None,
        }
    }

    /// The analysis window (s).
    pub fn window_s(&self) -> [f64; 2] {
        self.window
    }

    /// Sampling period (s) of the window buffers.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    pub fn observe(&mut self, r: &TickRecord) {
        let k = r.truth.tick;
        let t = k as f64 * self.dt_s;
        let tr = &r.truth;
        self.observe_failures(r, t);
        // NaN once a state was not a number: stays (`max` would drop it).
        if !self.max_gap_fraction.is_nan() {
            self.max_gap_fraction = self.max_gap_fraction.max(tr.max_gap_fraction);
        }
        let contact = tr.max_gap_fraction >= 1.0;
        if contact && !self.in_contact {
            self.collisions += 1;
            self.failures.first_collision_s.get_or_insert(t);
        }
        self.in_contact = contact;
        let law = Law::of(&r.supervision);
        let i = law.index();
        self.modes.ticks[i] += 1;
        if self.last_law != Some(law) {
            self.modes.episodes[i] += 1;
            if self.last_law == Some(Law::Levitate) && !self.after_levitate {
                self.after_levitate = true;
            }
            if law == Law::Capture && self.after_levitate {
                self.capture_episodes_after_levitate += 1;
            }
            if let Some(from) = self.last_law {
                self.transition_count += 1;
                let kept = (self.transitions.len() < MAX_TRANSITIONS_KEPT).then(|| {
                    self.transitions.push(Transition {
                        t_s: t,
                        from,
                        to: law,
                        peak_acc: [0.0; 6],
                    });
                    self.transitions.len() - 1
                });
                self.open_transition = Some((k, kept));
            }
        }
        self.last_law = Some(law);
        if let Some((start, kept)) = self.open_transition {
            if (k - start) as f64 * self.dt_s < JOLT_WINDOW_S {
                for i in 0..6 {
                    let a = tr.platform_acc[i].abs();
                    if let Some(j) = kept {
                        let p = &mut self.transitions[j].peak_acc[i];
                        *p = p.max(a);
                    }
                    if self.after_levitate {
                        self.worst_transition_acc[i] = self.worst_transition_acc[i].max(a);
                    }
                }
            } else {
                self.open_transition = None;
            }
        }
        if self.after_levitate {
            for i in 0..6 {
                let a = tr.platform_acc[i].abs();
                if a > self.peak_platform_acc_after_levitate[i] {
                    self.peak_platform_acc_after_levitate[i] = a;
                    self.peak_platform_acc_after_levitate_at_s[i] = t;
                }
            }
        }
        if matches!(law, Law::Levitate | Law::Capture | Law::Centring) {
            self.capture_ticks += 1;
        }
        if r.coils.saturation_scale < 1.0 {
            self.saturated_ticks += 1;
        }
        if t >= self.window[0] && t <= self.window[1] {
            for i in 0..6 {
                self.peak_platform_acc[i] = self.peak_platform_acc[i].max(tr.platform_acc[i].abs());
                self.base_min[i] = self.base_min[i].min(tr.base_acc[i]);
                self.base_max[i] = self.base_max[i].max(tr.base_acc[i]);
                self.plat_min[i] = self.plat_min[i].min(tr.platform_acc[i]);
                self.plat_max[i] = self.plat_max[i].max(tr.platform_acc[i]);
                self.plat_nonfinite[i] |= !tr.platform_acc[i].is_finite();
                self.max_rel_in_window[i] = self.max_rel_in_window[i].max(tr.rel_pose[i].abs());
            }
            self.third_octave.push(tr.platform_acc);
            if self.window_base_acc.len() < self.window_cap {
                self.window_base_acc.push(tr.base_acc);
                self.window_platform_acc.push(tr.platform_acc);
            }
        }
        if k.is_multiple_of(self.decimate) {
            let h = &mut self.history;
            h.t_s.push(t);
            h.base_pose.push(tr.base_pose);
            h.platform_pose.push(tr.platform_pose);
            h.platform_vel.push(tr.platform_vel);
            h.platform_acc.push(tr.platform_acc);
            h.base_acc.push(tr.base_acc);
            h.rel_pose.push(tr.rel_pose);
            h.max_gap.push(tr.max_gap_fraction);
        }
    }

    /// The failure counts of one tick: a non-finite true state or command,
    /// an invalid estimate, Safe.
    fn observe_failures(&mut self, r: &TickRecord, t: f64) {
        let tr = &r.truth;
        let f = &mut self.failures;
        let state_finite = [
            &tr.platform_pose[..],
            &tr.platform_vel,
            &tr.platform_acc,
            &tr.rel_pose,
            &[tr.max_gap_fraction],
        ]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()));
        if !state_finite {
            count_at(
                &mut f.nonfinite_state_ticks,
                &mut f.first_nonfinite_state_s,
                t,
            );
            // A gap use that is not a number is no evidence of a free gap.
            self.max_gap_fraction = f64::NAN;
        }
        // The truth is the plant's own, never held: it says the tick (a
        // lost sensors message leaves the record's sensors held too).
        let now = r.sensors.tick.max(r.truth.tick);
        let stamps = [
            r.sensors.tick,
            r.estimate.tick,
            r.supervision.tick,
            r.wrench_abs.tick,
            r.wrench_rel.tick,
            r.coils.tick,
        ];
        if stamps.iter().any(|&m| m < now) {
            count_at(&mut f.stale_input_ticks, &mut f.first_stale_input_s, t);
        }
        if !r.coils.current_cmd_a.iter().all(|c| c.is_finite()) {
            count_at(
                &mut f.nonfinite_command_ticks,
                &mut f.first_nonfinite_command_s,
                t,
            );
        }
        if r.estimate.valid == 0 {
            count_at(
                &mut f.invalid_estimate_ticks,
                &mut f.first_invalid_estimate_s,
                t,
            );
        }
        if r.estimate.rejected_channels != 0 {
            count_at(
                &mut f.rejected_channel_ticks,
                &mut f.first_rejected_channel_s,
                t,
            );
            f.rejected_channels_ever |= r.estimate.rejected_channels;
        }
        let failed = r.coils.failed_coils as u32;
        let configured = *self.configured_failed_coils.get_or_insert(failed);
        let found_coils = failed & !configured;
        if found_coils != 0 {
            count_at(&mut f.failed_coil_ticks, &mut f.first_failed_coil_s, t);
            f.failed_coils_ever |= found_coils;
        }
        match r.supervision.mode {
            Mode::Safe => count_at(&mut f.safe_ticks, &mut f.first_safe_s, t),
            Mode::SafeCentre => count_at(&mut f.safe_centre_ticks, &mut f.first_safe_centre_s, t),
            Mode::SafeHold => count_at(&mut f.safe_hold_ticks, &mut f.first_safe_hold_s, t),
            _ => {}
        }
    }

    /// The isolation table over the analysis window.
    pub fn isolation(&self) -> [DofIsolation; 6] {
        std::array::from_fn(|i| {
            let d = (self.base_max[i] - self.base_min[i]).max(0.0);
            let p = if self.plat_nonfinite[i] {
                f64::NAN
            } else {
                (self.plat_max[i] - self.plat_min[i]).max(0.0)
            };
            let ratio = (d > 1e-12).then(|| 1.0 - p / d);
            DofIsolation {
                disturbance_pp: d,
                platform_pp: p,
                ratio,
            }
        })
    }

    /// Settling time (s after `from_s`) of the relative displacement of DOF `i`:
    /// the last time it was farther than `tol` from its final value (the mean of
    /// the last 5 % of the run). None if it never settled before the end.
    pub fn settling_time_s(&self, i: usize, from_s: f64, tol: f64) -> Option<f64> {
        let h = &self.history;
        let n = h.t_s.len();
        if n < 20 {
            return None;
        }
        let tail = &h.rel_pose[n - n / 20..];
        let fin = tail.iter().map(|p| p[i]).sum::<f64>() / tail.len() as f64;
        let last_out = (0..n)
            .rev()
            .find(|&j| h.t_s[j] >= from_s && (h.rel_pose[j][i] - fin).abs() > tol);
        match last_out {
            Some(j) if j + 1 >= n - n / 20 => None,
            Some(j) => Some(h.t_s[j] - from_s),
            None => Some(0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sup(mode: Mode, capture_weight: f64, centring_weight: f64) -> Supervision {
        Supervision {
            mode,
            capture_weight,
            centring_weight,
            ..Default::default()
        }
    }

    /// Schema 2 (centring weight) and the older ramped capture weight in
    /// Isolate both count as centring.
    #[test]
    fn laws_of_both_supervisor_semantics() {
        assert_eq!(Law::of(&sup(Mode::Isolate, 0.0, 0.0)), Law::Isolate);
        assert_eq!(Law::of(&sup(Mode::Isolate, 0.0, 0.3)), Law::Centring);
        assert_eq!(Law::of(&sup(Mode::Isolate, 0.4, 0.0)), Law::Centring);
        assert_eq!(Law::of(&sup(Mode::Capture, 1.0, 0.0)), Law::Capture);
        assert_eq!(Law::of(&sup(Mode::Levitate, 1.0, 0.0)), Law::Levitate);
        assert_eq!(Law::of(&sup(Mode::Safe, 0.0, 0.0)), Law::Safe);
        assert_eq!(Law::of(&sup(Mode::Idle, 0.0, 0.0)), Law::Idle);
    }

    /// A state that stops being a number is never read as a quiet one: the
    /// gap use and the DOF's peak-to-peak stay NaN after finite ticks follow
    /// (`f64::max` would skip it), and each kind of failure is counted from
    /// its first tick; the reason names them, the non-finite state first.
    #[test]
    fn a_non_finite_state_stays_a_failure() {
        let mut a = Analysis::new(1000.0, 10, [0.0, 0.01]);
        for k in 0..6u64 {
            let mut r = TickRecord::default();
            r.truth.tick = k;
            r.estimate.valid = 1;
            r.truth.base_acc[0] = if k % 2 == 0 { 1.0 } else { -1.0 };
            r.truth.max_gap_fraction = 0.1;
            if k == 2 {
                r.truth.platform_acc[0] = f64::NAN;
                r.truth.max_gap_fraction = f64::NAN;
                r.estimate.valid = 0;
            }
            if k >= 3 {
                r.supervision.mode = Mode::Safe;
            }
            if k == 1 || k == 3 {
                r.estimate.rejected_channels = 1 << (12 + k);
            }
            if k == 4 {
                r.coils.current_cmd_a[7] = f64::INFINITY;
                r.truth.max_gap_fraction = 1.2;
            }
            a.observe(&r);
        }
        assert!(a.max_gap_fraction.is_nan());
        assert_eq!(a.collisions, 1);
        let iso = a.isolation();
        assert!(iso[0].platform_pp.is_nan());
        assert!(iso[0].ratio.is_some_and(f64::is_nan));
        let f = a.failures;
        assert_eq!(
            (f.nonfinite_state_ticks, f.first_nonfinite_state_s),
            (1, Some(0.002))
        );
        assert_eq!(
            (f.invalid_estimate_ticks, f.first_invalid_estimate_s),
            (1, Some(0.002))
        );
        assert_eq!((f.safe_ticks, f.first_safe_s), (3, Some(0.003)));
        assert_eq!(
            (f.rejected_channel_ticks, f.first_rejected_channel_s),
            (2, Some(0.001))
        );
        assert_eq!(f.rejected_channels_ever, (1 << 13) | (1 << 15));
        assert_eq!(
            (f.nonfinite_command_ticks, f.first_nonfinite_command_s),
            (1, Some(0.004))
        );
        assert_eq!(f.first_collision_s, Some(0.004));
        let why = crate::failure::failure_reason(a.collisions, &f).unwrap();
        assert!(
            why.starts_with("the true state was not a number on 1 ticks"),
            "{why}"
        );
        for part in [
            "1 collision (",
            "non-finite coil commands on 1",
            "Safe (coils off) on 3",
        ] {
            assert!(why.contains(part), "{why}");
        }
        assert_eq!(
            crate::failure::failure_reason(0, &FailureCounts::default()),
            None
        );
    }

    /// Ticks and entries per law, captures after start-up, and the peak after
    /// the first Levitate (not during it).
    #[test]
    fn mode_counts_and_after_levitate() {
        let mut a = Analysis::new(1000.0, 10, [0.0, 0.01]);
        let seq = [
            (Mode::Levitate, 1.0, 0.0, 9.0),
            (Mode::Levitate, 1.0, 0.0, 9.0),
            (Mode::Isolate, 0.0, 0.0, 1.0),
            (Mode::Isolate, 0.0, 0.5, -2.0),
            (Mode::Capture, 1.0, 0.0, 0.5),
            (Mode::Isolate, 0.0, 0.0, 0.0),
            (Mode::Capture, 1.0, 0.0, 0.0),
        ];
        for (k, (mode, cw, zw, acc)) in seq.into_iter().enumerate() {
            let mut r = TickRecord::default();
            r.truth.tick = k as u64;
            r.truth.platform_acc[0] = acc;
            r.supervision = sup(mode, cw, zw);
            a.observe(&r);
        }
        let t = |l: Law| (a.modes.ticks[l as usize], a.modes.episodes[l as usize]);
        assert_eq!(t(Law::Levitate), (2, 1));
        assert_eq!(t(Law::Isolate), (2, 2));
        assert_eq!(t(Law::Centring), (1, 1));
        assert_eq!(t(Law::Capture), (2, 2));
        assert_eq!(a.modes.ticks.iter().sum::<u64>(), 7);
        assert_eq!(a.capture_episodes_after_levitate, 2);
        assert_eq!(a.capture_ticks, 5);
        assert!(a.after_levitate);
        assert_eq!(a.peak_platform_acc_after_levitate[0], 2.0);
        assert_eq!(a.peak_platform_acc_after_levitate_at_s[0], 0.003);
    }

    /// Each change of law is kept with the peak in the 2 s after it; a
    /// transition cut short by the next one ends there; the worst jolt counts
    /// from the exit of Levitate on.
    #[test]
    fn transitions_and_their_jolts() {
        let rate = 10.0; // 2 s = 20 ticks
        let mut a = Analysis::new(rate, 100, [0.0, 10.0]);
        let feed = |a: &mut Analysis, k: u64, mode: Mode, zw: f64, acc: f64| {
            let mut r = TickRecord::default();
            r.truth.tick = k;
            r.truth.platform_acc[1] = acc;
            r.supervision = sup(mode, 0.0, zw);
            a.observe(&r);
        };
        // Levitate 0–9, Isolate 10–49 (jolt 3.0 at tick 12, 5.0 at tick 31:
        // outside the 2 s window), centring 50–52 (4.0 at 51), Isolate 53.. .
        for k in 0..60 {
            let (mode, zw) = match k {
                0..=9 => (Mode::Levitate, 0.0),
                50..=52 => (Mode::Isolate, 0.2),
                _ => (Mode::Isolate, 0.0),
            };
            let acc = match k {
                5 => 50.0,
                12 => 3.0,
                31 => 5.0,
                51 => 4.0,
                55 => 1.0,
                _ => 0.0,
            };
            feed(&mut a, k, mode, zw, acc);
        }
        assert_eq!(a.transition_count, 3);
        let tr = &a.transitions;
        assert_eq!((tr[0].from, tr[0].to), (Law::Levitate, Law::Isolate));
        assert!((tr[0].t_s - 1.0).abs() < 1e-12);
        assert_eq!(tr[0].peak_acc[1], 3.0);
        assert_eq!((tr[1].from, tr[1].to), (Law::Isolate, Law::Centring));
        assert_eq!(tr[1].peak_acc[1], 4.0, "cut short at tick 53");
        assert_eq!(tr[2].peak_acc[1], 1.0);
        assert_eq!(a.worst_transition_acc[1], 4.0);
        assert_eq!(a.peak_platform_acc_after_levitate[1], 5.0);
        assert!((a.peak_platform_acc_after_levitate_at_s[1] - 3.1).abs() < 1e-12);
    }
}
