//! # supervisor — never let the platform hit the gap, and never jolt it
//!
//! From the estimated relative pose it computes the displacement of every coil
//! in its magnet gap (`model::Params::coil_displacement_m`) and the gap use
//! (largest |displacement|/clearance over the three axes). It decides the mode
//! and how the clearance is managed:
//!
//! * **Levitate** for the first `levitate_s`: capture law only, to centre the
//!   platform before isolating;
//! * **Isolate**: the two loops, mixed between the isolation blend and the
//!   stiffer centring blend by the **centring weight** (docs/control.md,
//!   "Gap management"). The weight follows a smooth step of the gap-use
//!   envelope (instant rise, decay over `gap_envelope_s`) between
//!   `soft_limit` and `centring_full_limit`, and glides toward it no faster
//!   than 1/`centring_rise_s` up (1/`centring_urgent_rise_s` once the
//!   envelope is past `centring_full_limit`) and 1/`centring_fall_s` down per
//!   second, its rate itself changing smoothly (`centring_smoothing_s`): the
//!   crossover moves continuously, so the platform is never jolted. It starts
//!   at 1 on entering Isolate (after Levitate or Capture) and falls from there;
//! * **Capture** — an emergency only (a base shock on a collision course):
//!   when the gap use crosses `hard_limit`, capture law only, until the gap
//!   use falls below `release_limit`;
//! * **Safe** when the estimate has been short of valid for
//!   `invalid_ticks_to_safe` ticks, in the least severe of its three forms
//!   that still flies (module `failsafe`): **SafeCentre** (capture law on the
//!   PSDs, the accelerometers out), **SafeHold** (capture law on the pose
//!   predicted on the accelerometers, the PSDs out, `hold_s` at most), or
//!   **Safe** with the coils off; until the estimate has been valid as long
//!   again (then Levitate);
//! * **Idle** when control is off.
//!
//! Ticks with a gap use ≥ 1 are counted as collisions. Heartbeats and deadline
//! misses join with the multi-process runtime.
//!
//! What it must never do: read the wall clock, do I/O, allocate in `step`.

use glam::DVec3;
use model::kinematics::attitude_matrix;
use model::{Params, N_COILS};
use msgs::{port, Estimate, Mode, Port, Supervision};
use runtime::{Node, Tick};
use serde::{Deserialize, Serialize};

pub mod failsafe;
use failsafe::{Action, Failsafe, FailsafeInputs};

/// Longest run of invalid estimates (ticks) before Safe that a
/// configuration may ask for.
pub const MAX_INVALID_TICKS_TO_SAFE: u32 = 10_000;

/// `[supervisor]` of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SupervisorFile {
    /// Gap use (of its envelope) where the centring weight starts to rise.
    pub soft_limit: f64,
    /// Gap use (of its envelope) where the centring weight reaches 1.
    pub centring_full_limit: f64,
    /// Gap use where the supervisor switches to Capture (an emergency).
    pub hard_limit: f64,
    /// Gap use under which Capture returns to Isolate.
    pub release_limit: f64,
    /// Decay time constant of the gap-use envelope (s): the envelope jumps up
    /// with the gap use and falls back over this time, so the schedule sees
    /// the amplitude of a vibration, not its phase.
    pub gap_envelope_s: f64,
    /// Shortest time for the centring weight to rise from 0 to 1 (s) while
    /// the envelope is under `centring_full_limit`.
    pub centring_rise_s: f64,
    /// The same above `centring_full_limit` (s): the drift is then heading
    /// for the hard limit and must be turned faster.
    pub centring_urgent_rise_s: f64,
    /// Shortest time for the centring weight to fall from 1 to 0 (s).
    pub centring_fall_s: f64,
    /// Time the weight takes to reach its rate (s): its rate of change is
    /// itself limited, to (rate limit)/`centring_smoothing_s` per second, so
    /// the weight has no kinks, which would be steps in the commanded
    /// velocity (jolts).
    pub centring_smoothing_s: f64,
    /// Duration of the start-up Levitate phase (s).
    pub levitate_s: f64,
    /// Time the capture law takes to hand over to the blends when the
    /// start-up Levitate phase ends (s): its weight falls 1 → 0 on a raised
    /// cosine while the loops already run, so the command changes slowly
    /// enough for the absolute loop to absorb it. After an emergency Capture,
    /// and after the Levitate that follows Safe, the hand-over stays
    /// immediate (docs/control.md, "Gap management": a slow one there
    /// worsened the recovery from a frozen estimator). Absent (recordings made
    /// before it): 0, the hand-over in one tick.
    #[serde(default)]
    pub levitate_release_s: f64,
    /// Consecutive invalid estimates before Safe.
    pub invalid_ticks_to_safe: u32,
    /// Longest SafeHold (s): the capture law on the pose predicted from the
    /// accelerometers, which drifts, before the coils are cut. Absent
    /// (recordings made before SafeHold, whose estimates never asked for
    /// it): 1 s.
    #[serde(default = "default_hold_s")]
    pub hold_s: f64,
}

fn default_hold_s() -> f64 {
    1.0
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("supervisor.{key}: {reason}")]
pub struct SupervisorError {
    pub key: &'static str,
    pub reason: &'static str,
}

impl SupervisorFile {
    /// `[supervisor]` of `config/paper.toml` (reasons there and in
    /// docs/control.md), for tests and benches; the program loads the file.
    pub fn paper() -> SupervisorFile {
        SupervisorFile {
            soft_limit: 0.4,
            centring_full_limit: 0.6,
            hard_limit: 0.85,
            release_limit: 0.3,
            gap_envelope_s: 30.0,
            centring_rise_s: 20.0,
            centring_urgent_rise_s: 2.0,
            centring_fall_s: 60.0,
            centring_smoothing_s: 1.0,
            levitate_s: 0.2,
            levitate_release_s: 1.0,
            invalid_ticks_to_safe: 25,
            hold_s: 1.0,
        }
    }

    pub fn validate(&self) -> Result<(), SupervisorError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(self.release_limit) || !ok(self.soft_limit) || !ok(self.hard_limit) {
            return Err(SupervisorError {
                key: "soft_limit",
                reason: "limits must be finite numbers > 0",
            });
        }
        if !(self.centring_full_limit.is_finite()
            && self.soft_limit < self.centring_full_limit
            && self.centring_full_limit <= self.hard_limit)
        {
            return Err(SupervisorError {
                key: "centring_full_limit",
                reason: "need soft_limit < centring_full_limit ≤ hard_limit",
            });
        }
        if !(self.release_limit < self.hard_limit
            && self.soft_limit < self.hard_limit
            && self.hard_limit < 1.0)
        {
            return Err(SupervisorError {
                key: "hard_limit",
                reason: "need release_limit < hard_limit, soft_limit < hard_limit, hard_limit < 1",
            });
        }
        for (key, v) in [
            ("gap_envelope_s", self.gap_envelope_s),
            ("centring_rise_s", self.centring_rise_s),
            ("centring_urgent_rise_s", self.centring_urgent_rise_s),
            ("centring_fall_s", self.centring_fall_s),
            ("centring_smoothing_s", self.centring_smoothing_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SupervisorError {
                    key,
                    reason: "must be a finite number > 0",
                });
            }
        }
        if !(self.levitate_s.is_finite() && self.levitate_s >= 0.0) {
            return Err(SupervisorError {
                key: "levitate_s",
                reason: "must be a finite number ≥ 0",
            });
        }
        if !(self.hold_s.is_finite() && self.hold_s > 0.0 && self.hold_s <= 60.0) {
            return Err(SupervisorError {
                key: "hold_s",
                reason: "must be a finite number in (0, 60] s",
            });
        }
        if !(self.levitate_release_s.is_finite() && (0.0..=60.0).contains(&self.levitate_release_s))
        {
            return Err(SupervisorError {
                key: "levitate_release_s",
                reason: "must be a finite number in [0, 60] s",
            });
        }
        // A bound in ticks, not seconds: 10 000 is 2 s at 5 kHz. More lets
        // a dead estimator fly the coils blind for longer than the gap
        // lasts (u32::MAX disabled Safe outright).
        if !(1..=MAX_INVALID_TICKS_TO_SAFE).contains(&self.invalid_ticks_to_safe) {
            return Err(SupervisorError {
                key: "invalid_ticks_to_safe",
                reason: "must be in [1, 10000] ticks",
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
    /// What Safe does, and when (module `failsafe`).
    failsafe: Failsafe,
    /// Time at which the current Levitate phase ends (s).
    levitate_until_s: f64,
    /// Gap-use envelope: peak hold with exponential decay.
    gap_envelope: f64,
    /// Per-tick decay factor of the envelope.
    envelope_decay: f64,
    /// The centring weight's trajectory.
    weight: Glide,
    /// Ticks since the capture law began to hand over (None: not handing over).
    release_ticks: Option<u64>,
    /// The start-up Levitate phase has ended.
    started_up: bool,
    dt_s: f64,
}

/// A value moved toward a target with a bounded rate and a bounded rate of
/// change of the rate: it arrives without overshoot and without a kink.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Glide {
    value: f64,
    /// d(value)/dt (1/s).
    rate: f64,
}

impl Glide {
    /// One tick toward `target`: the rate at most `rate_max` (1/s), sped up
    /// by at most `rate_max / smoothing_s` per second and slowed down by at
    /// most `brake` per second (1/s², the largest speed-up of any regime, so
    /// that a drop of `rate_max` never leaves it arriving too fast).
    #[inline]
    fn step(&mut self, target: f64, rate_max: f64, smoothing_s: f64, brake: f64, dt: f64) {
        let error = target - self.value;
        // The rate that still stops at the target with this braking.
        let wanted = error.signum() * rate_max.min((2.0 * brake * error.abs()).sqrt());
        let slowing = wanted.abs() < self.rate.abs() || wanted * self.rate < 0.0;
        let accel = if slowing {
            brake
        } else {
            rate_max / smoothing_s
        };
        let dv = (wanted - self.rate).clamp(-accel * dt, accel * dt);
        self.rate += dv;
        self.value += self.rate * dt;
        if self.value <= 0.0 {
            self.value = 0.0;
            self.rate = self.rate.max(0.0);
        } else if self.value >= 1.0 {
            self.value = 1.0;
            self.rate = self.rate.min(0.0);
        }
    }
}

/// Smooth step 3u² − 2u³ of u clamped to [0, 1]: zero slope at both ends,
/// so the schedule starts and ends without a kink.
#[inline]
fn smooth_step(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Gap use (|displacement| / clearance, largest axis) at every coil for a
/// relative pose (m, rad).
#[inline]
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
    /// Control rate (Hz).
    pub rate_hz: f64,
}

impl SupervisorSpec {
    pub fn build(&self) -> Result<Supervisor, String> {
        let params = self.params.to_si().map_err(|e| e.to_string())?;
        Supervisor::new(
            params,
            self.supervisor.clone(),
            self.control_on,
            self.rate_hz,
        )
        .map_err(|e| e.to_string())
    }
}

impl Supervisor {
    /// `rate_hz`: the control rate (ticks per second).
    pub fn new(
        params: Params,
        cfg: SupervisorFile,
        control_on: bool,
        rate_hz: f64,
    ) -> Result<Self, SupervisorError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(SupervisorError {
                key: "rate_hz",
                reason: "must be a finite number > 0",
            });
        }
        cfg.validate()?;
        // The supervisor's clock is the tick; its period comes from the
        // parameters' control rate, passed in the spec as `rate_hz`.
        let dt = 1.0 / rate_hz;
        let hold_ticks = (cfg.hold_s * rate_hz).ceil().min(f64::from(u32::MAX)) as u32;
        Ok(Supervisor {
            failsafe: Failsafe::new(cfg.invalid_ticks_to_safe, hold_ticks),
            params,
            levitate_until_s: cfg.levitate_s,
            gap_envelope: 0.0,
            envelope_decay: (-dt / cfg.gap_envelope_s).exp(),
            weight: Glide {
                value: 1.0,
                rate: 0.0,
            },
            release_ticks: None,
            started_up: false,
            dt_s: dt,
            cfg,
            mode: if control_on {
                Mode::Levitate
            } else {
                Mode::Idle
            },
            collision_ticks: 0,
        })
    }
}

/// The estimate in, the supervision out.
impl runtime::Ports for Supervisor {
    type Inputs = (Port<Estimate>,);
    const INPUTS: Self::Inputs = (port::ESTIMATE,);
    const OUTPUT: Port<Supervision> = port::SUPERVISION;

    fn assemble((estimate,): (Estimate,)) -> Estimate {
        estimate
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
        let action = self.failsafe.update(FailsafeInputs {
            validity: est.valid,
            pose_finite,
        });
        let t = tick.t_s();
        let c = &self.cfg;
        self.mode = match (self.mode, action) {
            (Mode::Idle, _) => Mode::Idle,
            (_, Action::CentreOnPsd) => Mode::SafeCentre,
            (_, Action::HoldOnAccel) => Mode::SafeHold,
            (_, Action::CoilsOff) => Mode::Safe,
            (m, Action::None) if m.is_safe() => {
                self.levitate_until_s = t + c.levitate_s;
                Mode::Levitate
            }
            (Mode::Levitate, _) if t < self.levitate_until_s => Mode::Levitate,
            (Mode::Capture, _) if max_gap >= c.release_limit => Mode::Capture,
            _ if max_gap >= c.hard_limit => Mode::Capture,
            _ => Mode::Isolate,
        };
        // The envelope rises with the gap use at once and decays slowly: the
        // schedule follows the amplitude of the motion, not its phase.
        let gap_for_envelope = if max_gap.is_finite() { max_gap } else { 1.0 };
        self.gap_envelope = gap_for_envelope.max(self.gap_envelope * self.envelope_decay);
        if self.mode != Mode::Levitate {
            self.started_up = true;
        }
        let capture_weight = match self.mode {
            Mode::Levitate => {
                self.release_ticks = (!self.started_up).then_some(0);
                1.0
            }
            Mode::Capture | Mode::SafeCentre | Mode::SafeHold => {
                self.release_ticks = None;
                1.0
            }
            Mode::Isolate => match self.release_ticks {
                // Leaving Levitate: the capture law fades out on a raised
                // cosine (zero slope at both ends) over `levitate_release_s`,
                // the blends fade in.
                Some(n) => {
                    let u = (n + 1) as f64 * self.dt_s / c.levitate_release_s.max(self.dt_s);
                    if u >= 1.0 {
                        self.release_ticks = None;
                        0.0
                    } else {
                        self.release_ticks = Some(n + 1);
                        0.5 * (1.0 + (std::f64::consts::PI * u).cos())
                    }
                }
                None => 0.0,
            },
            Mode::Idle | Mode::Safe => {
                self.release_ticks = None;
                0.0
            }
        };
        let centring_weight = if self.mode == Mode::Isolate {
            let target = smooth_step(
                (self.gap_envelope - c.soft_limit) / (c.centring_full_limit - c.soft_limit),
            );
            let rate_max = if target <= self.weight.value {
                1.0 / c.centring_fall_s
            } else if self.gap_envelope >= c.centring_full_limit {
                1.0 / c.centring_urgent_rise_s
            } else {
                1.0 / c.centring_rise_s
            };
            let brake =
                1.0 / (c.centring_urgent_rise_s.min(c.centring_rise_s) * c.centring_smoothing_s);
            self.weight
                .step(target, rate_max, c.centring_smoothing_s, brake, self.dt_s);
            self.weight.value
        } else {
            // Every entry into Isolate starts from the centring blend and
            // lets the weight fall: bumpless, and centred first.
            self.weight = Glide {
                value: 1.0,
                rate: 0.0,
            };
            0.0
        };
        Supervision {
            tick: tick.index,
            mode: self.mode,
            capture_weight,
            centring_weight,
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

    const RATE_HZ: f64 = 5000.0;

    fn cfg() -> SupervisorFile {
        SupervisorFile {
            levitate_s: 0.001,
            invalid_ticks_to_safe: 3,
            ..SupervisorFile::paper()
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

    struct Run {
        sup: Supervisor,
        k: u64,
    }

    impl Run {
        fn new(control_on: bool) -> Self {
            Run {
                sup: Supervisor::new(Params::paper(), cfg(), control_on, RATE_HZ).unwrap(),
                k: 0,
            }
        }
        fn step(&mut self, e: Estimate) -> Supervision {
            let out = self.sup.step(
                Tick {
                    index: self.k,
                    dt_s: 1.0 / RATE_HZ,
                },
                &e,
            );
            self.k += 1;
            out
        }
        fn steps(&mut self, n: u64, e: Estimate) -> Supervision {
            let mut out = Supervision::default();
            for _ in 0..n {
                out = self.step(e);
            }
            out
        }
    }

    #[test]
    fn centring_weight_is_scheduled_smoothly_and_rate_limited() {
        let mut r = Run::new(true);
        assert_eq!(r.step(est(0.0, 1)).mode, Mode::Levitate);
        r.steps(10, est(0.0, 1));
        // Isolate starts in the centring blend and falls from there, reaching
        // 0 in the fall time (60 s) plus the smoothing (1 s), exactly.
        let out = r.step(est(0.0, 1));
        assert_eq!(out.mode, Mode::Isolate);
        assert!(out.capture_weight > 0.99, "the capture law hands over");
        assert!(out.centring_weight > 0.99, "{}", out.centring_weight);
        let out = r.steps(30 * 5000, est(0.0, 1));
        assert_eq!(out.capture_weight, 0.0);
        assert!(
            (out.centring_weight - 0.5).abs() < 0.02,
            "{}",
            out.centring_weight
        );
        let out = r.steps(32 * 5000, est(0.0, 1));
        assert_eq!(out.centring_weight, 0.0);
        // Halfway between the soft (2 mm) and full (3 mm) limits the target is
        // smooth_step(½) = ½, approached at the gentle rate (0→1 in 20 s).
        let out = r.steps(5000, est(2.5, 1));
        assert!(
            out.centring_weight < 0.06,
            "rises slowly: {}",
            out.centring_weight
        );
        let out = r.steps(20 * 5000, est(2.5, 1));
        assert!(
            (out.centring_weight - 0.5).abs() < 1e-6,
            "{}",
            out.centring_weight
        );
        // Past the full limit it turns fast (0→1 in 2 s).
        let out = r.steps(2 * 5000, est(3.5, 1));
        assert!(out.centring_weight > 0.9, "urgent: {}", out.centring_weight);
        // The envelope holds the gap use: back at the centre the weight falls
        // only as the envelope decays (30 s).
        let out = r.steps(5000, est(0.0, 1));
        assert!(out.centring_weight > 0.95, "{}", out.centring_weight);
        // Whatever the gap does, the weight's rate is bounded by the urgent
        // rise and its rate of change by that over the smoothing time: no
        // step in the commanded velocity.
        let dt = 1.0 / RATE_HZ;
        let (mut w1, mut w0) = (out.centring_weight, out.centring_weight);
        for k in 0..200_000u64 {
            let x = 4.0 * ((k as f64 * 1e-4).sin() * (k as f64 * 3e-3).cos()).abs();
            let w = r.step(est(x, 1)).centring_weight;
            assert!((w - w1).abs() <= dt / 2.0 + 1e-15, "rate at {k}");
            if k > 0 {
                let curvature = (w - 2.0 * w1 + w0).abs();
                assert!(curvature <= dt * dt / 2.0 + 1e-15, "curvature at {k}");
            }
            (w0, w1) = (w1, w);
        }
    }

    #[test]
    fn capture_is_for_the_hard_limit_only_and_releases_into_centring() {
        let mut r = Run::new(true);
        r.steps(20, est(0.0, 1));
        assert_eq!(r.step(est(4.0, 1)).mode, Mode::Isolate, "0.8 < hard limit");
        let out = r.step(est(4.5, 1));
        assert_eq!(out.mode, Mode::Capture);
        assert_eq!(out.capture_weight, 1.0);
        assert_eq!(out.centring_weight, 0.0);
        assert_eq!(r.step(est(1.6, 1)).mode, Mode::Capture, "hysteresis");
        let out = r.step(est(1.4, 1));
        assert_eq!(out.mode, Mode::Isolate);
        assert!(
            out.centring_weight > 0.99,
            "released into the centring blend"
        );
        let out = r.step(est(5.0, 1));
        assert_eq!(out.collision_ticks, 1);
    }

    /// After Levitate the capture weight falls 1 → 0 on a raised cosine over
    /// `levitate_release_s`: monotone, no step larger than
    /// the cosine's steepest (π/2 per release time), 0 from then on.
    #[test]
    fn capture_law_hands_over_smoothly() {
        let mut r = Run::new(true);
        let release_ticks = (SupervisorFile::paper().levitate_release_s * RATE_HZ) as u64;
        let levitate = r.steps(5, est(0.0, 1));
        assert_eq!(
            (levitate.mode, levitate.capture_weight),
            (Mode::Levitate, 1.0)
        );
        let mut last = 1.0;
        let max_step = std::f64::consts::FRAC_PI_2 / release_ticks as f64 * 1.0001;
        let mut n = 0;
        loop {
            let out = r.step(est(0.0, 1));
            n += 1;
            assert_eq!(out.mode, Mode::Isolate);
            assert!(out.capture_weight <= last, "monotone");
            assert!(last - out.capture_weight <= max_step, "tick {n}: smooth");
            last = out.capture_weight;
            if last == 0.0 {
                break;
            }
            assert!(n < 2 * release_ticks, "never released");
        }
        assert!(n.abs_diff(release_ticks) <= 1, "{n} ticks");
        assert_eq!(r.steps(100, est(0.0, 1)).capture_weight, 0.0);
        // After an emergency capture the hand-over is immediate.
        assert_eq!(r.step(est(4.5, 1)).mode, Mode::Capture);
        let out = r.step(est(1.0, 1));
        assert_eq!((out.mode, out.capture_weight), (Mode::Isolate, 0.0));
        // Configured to 0: the old one-tick hand-over.
        let mut instant = Run {
            sup: Supervisor::new(
                Params::paper(),
                SupervisorFile {
                    levitate_release_s: 0.0,
                    ..cfg()
                },
                true,
                RATE_HZ,
            )
            .unwrap(),
            k: 0,
        };
        instant.steps(5, est(0.0, 1));
        let out = instant.step(est(0.0, 1));
        assert_eq!((out.mode, out.capture_weight), (Mode::Isolate, 0.0));
    }

    #[test]
    fn invalid_estimates_go_safe_and_nan_is_contained() {
        let mut r = Run::new(true);
        r.steps(20, est(0.0, 1));
        r.steps(3, est(0.0, 0));
        assert_eq!(r.step(est(0.0, 0)).mode, Mode::Safe);
        let mut nan = est(0.0, 1);
        nan.rel_pose[0] = f64::NAN;
        let out = r.step(nan);
        assert_eq!(out.mode, Mode::Safe);
        assert!(out.max_gap_fraction.is_finite());
        assert!(out.centring_weight.is_finite());
        // Valid again for as long: Levitate, then Isolate, handed over at
        // once (a recovery, not the start-up).
        assert_eq!(r.steps(3, est(0.0, 1)).mode, Mode::Levitate);
        let out = r.steps(10, est(0.0, 1));
        assert_eq!((out.mode, out.capture_weight), (Mode::Isolate, 0.0));
    }

    #[test]
    fn safe_flies_on_what_is_left() {
        use msgs::validity::{ACCEL_ONLY, PSD_ONLY, VALID};
        let mut r = Run::new(true);
        r.steps(20, est(0.0, VALID));
        // Accelerometers out: the capture law centres on the PSDs.
        r.steps(2, est(0.0, PSD_ONLY));
        let out = r.step(est(0.0, PSD_ONLY));
        assert_eq!((out.mode, out.capture_weight), (Mode::SafeCentre, 1.0));
        // The PSD pose out too, briefly: still centring (debounced).
        r.steps(2, est(0.0, 0));
        assert_eq!(r.step(est(0.0, PSD_ONLY)).mode, Mode::SafeCentre);
        // The PSDs out, the accelerometers back: hold on the predicted pose
        // for hold_s (1 s here), then coils off.
        assert_eq!(r.steps(3, est(0.0, ACCEL_ONLY)).mode, Mode::SafeHold);
        let out = r.steps(5000 - 4, est(0.0, ACCEL_ONLY));
        assert_eq!((out.mode, out.capture_weight), (Mode::SafeHold, 1.0));
        let out = r.steps(2, est(0.0, ACCEL_ONLY));
        assert_eq!((out.mode, out.capture_weight), (Mode::Safe, 0.0));
        // Everything back: Levitate, then Isolate.
        assert_eq!(r.steps(3, est(0.0, VALID)).mode, Mode::Levitate);
        assert_eq!(r.steps(10, est(0.0, VALID)).mode, Mode::Isolate);
    }

    #[test]
    fn control_off_is_idle_and_limits_are_checked() {
        let mut r = Run::new(false);
        let out = r.step(est(4.9, 1));
        assert_eq!(out.mode, Mode::Idle);
        assert_eq!(out.centring_weight, 0.0);
        let bad = SupervisorFile {
            soft_limit: 0.9,
            ..cfg()
        };
        assert_eq!(
            Supervisor::new(Params::paper(), bad, true, RATE_HZ)
                .unwrap_err()
                .key,
            "centring_full_limit"
        );
        let bad = SupervisorFile {
            centring_rise_s: 0.0,
            ..cfg()
        };
        assert_eq!(
            Supervisor::new(Params::paper(), bad, true, RATE_HZ)
                .unwrap_err()
                .key,
            "centring_rise_s"
        );
    }
}
