//! What a run measured: peak-to-peak accelerations in the analysis window (the
//! paper's Table 2), gap use and collisions, decimated time histories for the
//! plots, full-rate window samples for spectra, and scenario metrics.

use serde::Serialize;

use crate::sim::TickRecord;

/// Unit of each DOF's acceleration.
pub const ACC_UNITS: [&str; 6] = ["m/s²", "m/s²", "m/s²", "rad/s²", "rad/s²", "rad/s²"];

/// Table 2 of the paper: isolation ratio per DOF.
pub const PAPER_TABLE2_RATIO: [f64; 6] = [0.9492, 0.9638, 0.9548, 0.8566, 0.865, 0.8734];

/// Largest number of points kept per decimated series.
const MAX_POINTS: usize = 20_000;
/// Longest window kept at full rate for spectra (s).
const MAX_SPECTRUM_S: f64 = 60.0;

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
    pub capture_ticks: u64,
    pub saturated_ticks: u64,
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
        }
    }

    /// Sampling period (s) of the window buffers.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    pub fn observe(&mut self, r: &TickRecord) {
        let k = r.truth.tick;
        let t = k as f64 * self.dt_s;
        let tr = &r.truth;
        self.max_gap_fraction = self.max_gap_fraction.max(tr.max_gap_fraction);
        let contact = tr.max_gap_fraction >= 1.0;
        if contact && !self.in_contact {
            self.collisions += 1;
        }
        self.in_contact = contact;
        if r.supervision.capture_weight > 0.0 {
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
                self.max_rel_in_window[i] = self.max_rel_in_window[i].max(tr.rel_pose[i].abs());
            }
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

    /// The isolation table over the analysis window.
    pub fn isolation(&self) -> [DofIsolation; 6] {
        std::array::from_fn(|i| {
            let d = (self.base_max[i] - self.base_min[i]).max(0.0);
            let p = (self.plat_max[i] - self.plat_min[i]).max(0.0);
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
