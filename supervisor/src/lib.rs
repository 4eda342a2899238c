//! # supervisor — never let the platform hit the gap
//!
//! From the estimated relative pose it computes the displacement of every coil
//! in its magnet gap (`model::Params::coil_displacement_m`) and the gap use
//! (largest |displacement|/clearance over the three axes). It decides the mode
//! and how much authority the capture law takes from the nominal blend:
//!
//! * **Levitate** for the first `levitate_s`: capture law only, to centre the
//!   platform before isolating;
//! * **Isolate**: nominal blend; between the soft and the hard limit the weight
//!   of the relative loop's centring law rises linearly from 0 to 1 (collision
//!   avoidance shifts authority to the relative loop, gently: the centring law
//!   acts on the low-passed relative motion, so the base vibration is not let in);
//! * **Capture** once the hard limit is crossed: capture law only, until the gap
//!   use falls below `release_limit` (hysteresis);
//! * **Safe** when the estimate has been invalid for `invalid_ticks_to_safe`
//!   ticks: coils off, until it has been valid as long again (then Levitate);
//! * **Idle** when control is off.
//!
//! Ticks with a gap use ≥ 1 are counted as collisions. Heartbeats and deadline
//! misses join with the multi-process runtime.
//!
//! What it must never do: read the wall clock, do I/O, allocate in `step`.

use glam::DVec3;
use model::kinematics::attitude_matrix;
use model::{Params, N_COILS};
use msgs::{Estimate, Mode, Supervision};
use runtime::{Node, Tick};
use serde::{Deserialize, Serialize};

/// `[supervisor]` of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SupervisorFile {
    /// Gap use where the capture law starts to take authority.
    pub soft_limit: f64,
    /// Gap use where the supervisor switches to Capture.
    pub hard_limit: f64,
    /// Gap use under which Capture returns to Isolate.
    pub release_limit: f64,
    /// Duration of the start-up Levitate phase (s).
    pub levitate_s: f64,
    /// Consecutive invalid estimates before Safe.
    pub invalid_ticks_to_safe: u32,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("supervisor.{key}: {reason}")]
pub struct SupervisorError {
    pub key: &'static str,
    pub reason: &'static str,
}

impl SupervisorFile {
    pub fn validate(&self) -> Result<(), SupervisorError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(self.release_limit) || !ok(self.soft_limit) || !ok(self.hard_limit) {
            return Err(SupervisorError {
                key: "soft_limit",
                reason: "limits must be finite numbers > 0",
            });
        }
        if !(self.release_limit <= self.soft_limit
            && self.soft_limit < self.hard_limit
            && self.hard_limit < 1.0)
        {
            return Err(SupervisorError {
                key: "hard_limit",
                reason: "need release_limit ≤ soft_limit < hard_limit < 1",
            });
        }
        if !(self.levitate_s.is_finite() && self.levitate_s >= 0.0) {
            return Err(SupervisorError {
                key: "levitate_s",
                reason: "must be a finite number ≥ 0",
            });
        }
        if self.invalid_ticks_to_safe == 0 {
            return Err(SupervisorError {
                key: "invalid_ticks_to_safe",
                reason: "must be ≥ 1",
            });
        }
        Ok(())
    }
}

/// The supervisor node.
#[derive(Debug, Clone)]
pub struct Supervisor {
    params: Params,
    cfg: SupervisorFile,
    mode: Mode,
    collision_ticks: u64,
    invalid_run: u32,
    valid_run: u32,
    /// Time at which the current Levitate phase ends (s).
    levitate_until_s: f64,
}

/// Gap use (|displacement| / clearance, largest axis) at every coil for a
/// relative pose (m, rad).
pub fn gap_fractions(params: &Params, rel_pose: &[f64; 6]) -> [f64; N_COILS] {
    let r = DVec3::new(rel_pose[0], rel_pose[1], rel_pose[2]);
    let c = attitude_matrix(DVec3::new(rel_pose[3], rel_pose[4], rel_pose[5]));
    std::array::from_fn(|a| {
        (params.coil_displacement_m(a, r, c) / params.clearance_m)
            .abs()
            .max_element()
    })
}

/// What a supervisor process is built from.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct SupervisorSpec {
    pub params: model::ParamsFile,
    pub supervisor: SupervisorFile,
    /// `--control on|off`: off keeps the supervisor in Idle.
    pub control_on: bool,
}

impl SupervisorSpec {
    pub fn build(&self) -> Result<Supervisor, String> {
        let params = self.params.to_si().map_err(|e| e.to_string())?;
        Supervisor::new(params, self.supervisor.clone(), self.control_on).map_err(|e| e.to_string())
    }
}

impl Supervisor {
    pub fn new(
        params: Params,
        cfg: SupervisorFile,
        control_on: bool,
    ) -> Result<Self, SupervisorError> {
        cfg.validate()?;
        Ok(Supervisor {
            params,
            levitate_until_s: cfg.levitate_s,
            cfg,
            mode: if control_on {
                Mode::Levitate
            } else {
                Mode::Idle
            },
            collision_ticks: 0,
            invalid_run: 0,
            valid_run: 0,
        })
    }
}

impl Node for Supervisor {
    type Input = Estimate;
    type Output = Supervision;
    const NAME: &'static str = "supervisor";

    fn step(&mut self, tick: Tick, est: &Estimate) -> Supervision {
        let pose_finite = est.rel_pose.iter().all(|v| v.is_finite());
        let gaps = if pose_finite {
            gap_fractions(&self.params, &est.rel_pose)
        } else {
            [f64::INFINITY; N_COILS]
        };
        let max_gap = gaps.iter().fold(0.0f64, |m, g| m.max(*g));
        if max_gap >= 1.0 {
            self.collision_ticks += 1;
        }
        if est.valid == 1 && pose_finite {
            self.invalid_run = 0;
            self.valid_run = self.valid_run.saturating_add(1);
        } else {
            self.valid_run = 0;
            self.invalid_run = self.invalid_run.saturating_add(1);
        }
        let t = tick.t_s();
        let c = &self.cfg;
        self.mode = match self.mode {
            Mode::Idle => Mode::Idle,
            _ if self.invalid_run >= c.invalid_ticks_to_safe => Mode::Safe,
            Mode::Safe => {
                if self.valid_run >= c.invalid_ticks_to_safe {
                    self.levitate_until_s = t + c.levitate_s;
                    Mode::Levitate
                } else {
                    Mode::Safe
                }
            }
            Mode::Levitate if t < self.levitate_until_s => Mode::Levitate,
            Mode::Capture if max_gap >= c.release_limit => Mode::Capture,
            _ if max_gap >= c.hard_limit => Mode::Capture,
            _ => Mode::Isolate,
        };
        let capture_weight = match self.mode {
            Mode::Levitate | Mode::Capture => 1.0,
            Mode::Isolate => {
                ((max_gap - c.soft_limit) / (c.hard_limit - c.soft_limit)).clamp(0.0, 1.0)
            }
            Mode::Idle | Mode::Safe => 0.0,
        };
        Supervision {
            tick: tick.index,
            mode: self.mode,
            capture_weight,
            centring_weight: 0.0,
            gap_fraction: gaps.map(|g| if g.is_finite() { g } else { f64::MAX }),
            max_gap_fraction: if max_gap.is_finite() {
                max_gap
            } else {
                f64::MAX
            },
            collision_ticks: self.collision_ticks,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> SupervisorFile {
        SupervisorFile {
            soft_limit: 0.6,
            hard_limit: 0.85,
            release_limit: 0.2,
            levitate_s: 0.001,
            invalid_ticks_to_safe: 3,
        }
    }

    fn est(x_mm: f64, valid: u32) -> Estimate {
        Estimate {
            rel_pose: [x_mm * 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0],
            valid,
            ..Default::default()
        }
    }

    #[test]
    fn gap_by_hand() {
        // 2 mm along x uses 2/5 of every coil's x clearance.
        let g = gap_fractions(&Params::paper(), &[2e-3, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(g.iter().all(|v| (v - 0.4).abs() < 1e-12));
        // 10 mrad about z moves coil 1 (x = −67.4 mm, y = 201.29 mm from the
        // origin) by −y·θ along x ≈ 2.01 mm → 0.4026 of the clearance.
        let g = gap_fractions(&Params::paper(), &[0.0, 0.0, 0.0, 0.0, 0.0, 0.01]);
        assert!((g[0] - 0.4026).abs() < 1e-3, "{}", g[0]);
    }

    #[test]
    fn modes_and_authority() {
        let mut s = Supervisor::new(Params::paper(), cfg(), true).unwrap();
        let mut k = 0u64;
        let mut step = |s: &mut Supervisor, e: Estimate| {
            let out = s.step(
                Tick {
                    index: k,
                    dt_s: 2e-4,
                },
                &e,
            );
            k += 1;
            out
        };
        assert_eq!(step(&mut s, est(0.0, 1)).mode, Mode::Levitate);
        for _ in 0..10 {
            step(&mut s, est(0.0, 1));
        }
        let out = step(&mut s, est(0.0, 1));
        assert_eq!(out.mode, Mode::Isolate);
        assert_eq!(out.capture_weight, 0.0);
        // Halfway between soft (3 mm) and hard (4.25 mm).
        let out = step(&mut s, est(3.625, 1));
        assert_eq!(out.mode, Mode::Isolate);
        assert!((out.capture_weight - 0.5).abs() < 1e-9);
        assert_eq!(step(&mut s, est(4.5, 1)).mode, Mode::Capture);
        assert_eq!(step(&mut s, est(1.1, 1)).mode, Mode::Capture, "hysteresis");
        assert_eq!(step(&mut s, est(0.9, 1)).mode, Mode::Isolate);
        let out = step(&mut s, est(5.0, 1));
        assert_eq!(out.collision_ticks, 1);
        for _ in 0..3 {
            step(&mut s, est(0.0, 0));
        }
        assert_eq!(step(&mut s, est(0.0, 0)).mode, Mode::Safe);
        let mut nan = est(0.0, 1);
        nan.rel_pose[0] = f64::NAN;
        let out = step(&mut s, nan);
        assert_eq!(out.mode, Mode::Safe);
        assert!(out.max_gap_fraction.is_finite());
    }

    #[test]
    fn control_off_is_idle_and_limits_are_checked() {
        let mut s = Supervisor::new(Params::paper(), cfg(), false).unwrap();
        assert_eq!(
            s.step(
                Tick {
                    index: 0,
                    dt_s: 2e-4
                },
                &est(4.9, 1)
            )
            .mode,
            Mode::Idle
        );
        let bad = SupervisorFile {
            soft_limit: 0.9,
            ..cfg()
        };
        assert_eq!(
            Supervisor::new(Params::paper(), bad, true).unwrap_err().key,
            "hard_limit"
        );
    }
}
