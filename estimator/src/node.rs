//! The estimator as a runtime node: its ports, the channel checks, and the
//! step that solves the channels and runs v1 or v2.

use glam::DVec3;
use msgs::{port, validity, Estimate, Port, Sensors};
use runtime::{Node, Tick};

use crate::solve::Pose;
use crate::{Estimator, EstimatorKind};

/// One tick's channels, checked and solved: what v1 and v2 step on.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Solved {
    pub(crate) tick: Tick,
    /// This tick's PSD pose and diag((HᵀWH)⁻¹), if there is one.
    pub(crate) pose: Pose,
    /// The PSD pose, else the estimate of the last tick (held).
    pub(crate) rel_pose: [f64; 6],
    /// The solved accelerations (gravity put back).
    pub(crate) platform_acc: [f64; 6],
    pub(crate) base_acc: [f64; 6],
    /// `Estimate::valid`, `Estimate::rejected_channels`.
    pub(crate) valid: u32,
    /// Every base accelerometer channel is in. v2 flies on without them
    /// (`step_v2`): the control needs the platform's motion, not the base's.
    pub(crate) base_ok: bool,
    pub(crate) rejected: u32,
    /// The largest accelerometer reading of the tick, both sets (m/s²).
    pub(crate) accel_level_mps2: f64,
}

/// Sensors in, the estimate out.
impl runtime::Ports for Estimator {
    type Inputs = (Port<Sensors>,);
    const INPUTS: Self::Inputs = (port::SENSORS,);
    const OUTPUT: Port<Estimate> = port::ESTIMATE;

    fn assemble((sensors,): (Sensors,)) -> Sensors {
        sensors
    }
}

impl Node for Estimator {
    type Input = Sensors;
    type Output = Estimate;
    const NAME: &'static str = "estimator";

    /// v1: a step on the held sensors (as every node). v2: the held sensors
    /// are not news — stepping the filter on them (the same pose, the same
    /// acceleration, tick after tick) would read the acceleration the pose
    /// does not show as a bias difference, which then decays over ten
    /// minutes: after a 150 ms freeze at 1 kHz in table2 the platform reached
    /// the gap (docs/estimator.md). So the filter predicts with an unknown
    /// input (0, variance [`MISSED_ACCEL_SIGMA`](crate::MISSED_ACCEL_SIGMA)²)
    /// and no pose; the other filters step on zero; the fusion correction is
    /// held at 0 for `FUSION_SETTLE_S` after the last missed tick.
    fn step_missed(&mut self, tick: Tick, held: &Sensors) {
        if self.kind == EstimatorKind::V1 || !self.started {
            // Held sensors repeat themselves: not a stuck channel.
            let _ = self.step_on(tick, held, false);
            return;
        }
        self.step_missed_v2();
    }

    fn step(&mut self, tick: Tick, s: &Sensors) -> Estimate {
        self.step_on(tick, s, true)
    }
}

impl Estimator {
    /// One step; `fresh`: the sensors are this tick's (else held ones, which
    /// the stuck and jump checks must not see).
    fn step_on(&mut self, tick: Tick, s: &Sensors, fresh: bool) -> Estimate {
        let mut rejected = 0u32;
        let mut clean = *s;
        // Reject non-finite and saturated channels; hold the last good value.
        for ch in 0..6 {
            let b = s.base_accel_mps2[ch];
            if !b.is_finite() || b.abs() >= self.base_accel_range_mps2 {
                rejected |= 1 << ch;
                clean.base_accel_mps2[ch] = self.last_good.base_accel_mps2[ch];
            }
            let p = s.platform_accel_mps2[ch];
            if !p.is_finite() || p.abs() >= self.platform_accel_range_mps2 {
                rejected |= 1 << (6 + ch);
                clean.platform_accel_mps2[ch] = self.last_good.platform_accel_mps2[ch];
            }
        }
        for ch in 0..8 {
            let v = s.psd_m[ch];
            if !v.is_finite() || v.abs() >= self.psd_range_m {
                rejected |= 1 << (12 + ch);
            }
        }
        // Stuck and jumping channels (`monitor.rs`): out for the rest of the
        // run, flown around like the ones out of range.
        let excluded = if fresh {
            self.monitor.update(s, rejected)
        } else {
            self.monitor.excluded()
        };
        for ch in 0..6 {
            if excluded & (1 << ch) != 0 && rejected & (1 << ch) == 0 {
                clean.base_accel_mps2[ch] = self.last_good.base_accel_mps2[ch];
            }
            if excluded & (1 << (6 + ch)) != 0 && rejected & (1 << (6 + ch)) == 0 {
                clean.platform_accel_mps2[ch] = self.last_good.platform_accel_mps2[ch];
            }
        }
        rejected |= excluded;
        let mut weights = [1.0; 8];
        let mut psd_bad = 0;
        for ch in 0..8 {
            if rejected & (1 << (12 + ch)) != 0 {
                let v = s.psd_m[ch];
                weights[ch] = 0.0;
                psd_bad += 1;
                clean.psd_m[ch] = if v.is_finite() { v } else { 0.0 };
            }
        }
        self.last_good = clean;

        let pose = if psd_bad == 0 {
            self.solve_pose(&clean.psd_m, &weights, true)
        } else if psd_bad <= 2 {
            self.solve_pose(&clean.psd_m, &weights, false)
        } else {
            None
        };
        let pose_ok = pose.is_some();
        let held = match self.kind {
            EstimatorKind::V1 => self.rel_pos_hat,
            EstimatorKind::V2 => std::array::from_fn(|i| self.v2.kf[i].z[0]),
        };
        let rel_pose = pose.map_or(held, |(p, _)| p);
        let theta_rel = DVec3::new(rel_pose[3], rel_pose[4], rel_pose[5]);
        let platform_acc = self.solve_accel(&clean.platform_accel_mps2, theta_rel);
        let base_acc = self.solve_accel(&clean.base_accel_mps2, DVec3::ZERO);
        let base_ok = rejected & 0x3f == 0;
        let platform_ok = rejected & 0xfc0 == 0;
        // v2 isolates on without the base's set: the absolute loop needs the
        // platform's acceleration, the relative loop the pose and its rate,
        // which the filter gets from the PSDs when the base's acceleration
        // (its input) is unknown. v1's observer runs on the difference of
        // both sets and has no such mode.
        let accel_ok = match self.kind {
            EstimatorKind::V1 => base_ok && platform_ok,
            EstimatorKind::V2 => platform_ok,
        };
        let valid = match (pose_ok, accel_ok) {
            (true, true) => validity::VALID,
            (true, false) => validity::PSD_ONLY,
            (false, true) => validity::ACCEL_ONLY,
            (false, false) => validity::INVALID,
        };
        let solved = Solved {
            tick,
            pose,
            rel_pose,
            platform_acc,
            base_acc,
            valid,
            base_ok,
            rejected,
            accel_level_mps2: clean
                .base_accel_mps2
                .iter()
                .chain(&clean.platform_accel_mps2)
                .fold(0.0f64, |m, v| m.max(v.abs())),
        };
        let mut out = match self.kind {
            EstimatorKind::V1 => self.step_v1(&solved),
            EstimatorKind::V2 => self.step_v2(&solved),
        };
        // The allocator checks the coils on them (`allocator::coil_monitor`).
        out.coil_current_a = s.coil_current_a;
        out.coils_tick = s.coils_tick;
        out
    }
}
