//! # controller-abs — isolation: hold the platform still in inertial space
//!
//! The absolute sliding-mode loop of eq. (31)–(39). Its error is the platform's
//! absolute displacement and velocity — which no sensor measures. They come from
//! the platform accelerometers through the high-pass half of the crossover pair
//! (`smc::CrossoverFilter`): `H(s)/s²·a` and `H(s)/s·a`, a band-pass from
//! acceleration to displacement that is exact in the isolation band and has no
//! DC response to accelerometer bias. The model terms of eq. (39),
//! `C_x Ẋ + K_x X` (the cable forces, cancelled with the measured relative
//! motion), are passed through the same high-pass, so that with the low-passed
//! relative loop the two wrenches sum to one full eq. (39)/(42) wrench.
//!
//! Bumpless transfer: the band-limited displacement is the platform's memory of
//! where it was in inertial space. While the supervisor has the capture law in
//! charge (Levitate, Capture) or the coils off (Safe, Idle), the reference is
//! re-anchored at the current displacement on every tick (the velocity memory
//! is kept: it is the platform's real motion), so that returning to Isolate
//! does not pull the platform back to where it was before it was captured
//! (docs/control.md). This is why the loop reads the supervision of the same
//! tick besides the estimate.
//!
//! The same law runs twice, through the isolation crossover and through the
//! higher centring crossover (`Wrench::filtered`, `Wrench::centring`); the
//! supervisor's centring weight mixes the two blends in the allocator, so the
//! clearance is managed by a continuous change of crossover, never a switch.
//!
//! The base-acceleration terms of eq. (39), `−M_x R̈_d0 − F_w`, cancel exactly
//! when F_w's base part is written consistently as `−M_x R̈_d0` (see
//! `docs/control.md`): the loop needs no base accelerometer.
//!
//! What it must never do: read the wall clock, do I/O, allocate in `step`.

use model::dynamics::PaperModel;
use model::{Params, Vec6};
use msgs::{port, Estimate, Port, Supervision, Wrench};
use runtime::{Node, Tick};
use smc::{finite6, model_terms, sliding_accel, Blend, ControlFile, CrossoverBank, SlidingGains};

/// What the absolute loop reads on one tick.
pub type AbsInput = smc::LoopInput;

/// One complementary blend's high-pass half: the loop's memory of where the
/// platform was in inertial space.
#[derive(Debug, Clone)]
struct HighPassedLoop {
    /// Crossover filters on the platform's 6-DOF acceleration.
    acc: CrossoverBank,
    /// Crossover filters on the cable-cancellation wrench.
    model: CrossoverBank,
    /// Band-limited displacement (m, rad) at the last tick the capture law
    /// had authority: the inertial reference is re-anchored there.
    anchor: [f64; 6],
    /// Per-tick decay of the anchor, e^(−ω_c·dt): the band-pass forgets an old
    /// displacement on the crossover's time scale, so must the anchor.
    anchor_decay: [f64; 6],
}

impl HighPassedLoop {
    fn new(control: &ControlFile, blend: Blend) -> Self {
        let dt = 1.0 / control.rate_hz;
        let (t_hz, r_hz) = match blend {
            Blend::Isolation => (control.crossover_hz, control.rotation_crossover_hz),
            Blend::Centring => (
                control.centring_crossover_hz,
                control.centring_rotation_crossover_hz,
            ),
        };
        HighPassedLoop {
            acc: CrossoverBank::for_blend(control, blend),
            model: CrossoverBank::for_blend(control, blend),
            anchor: [0.0; 6],
            anchor_decay: std::array::from_fn(|i| {
                let f = if i < 3 { t_hz } else { r_hz };
                (-2.0 * std::f64::consts::PI * f * dt).exp()
            }),
        }
    }

    /// Commanded acceleration (eq. 38 in the band) and the high-passed cable
    /// terms; `sliding` receives s per DOF.
    #[inline]
    fn update(
        &mut self,
        gains: &SlidingGains,
        acc: &[f64; 6],
        cancel: &[f64; 6],
        captured: bool,
        sliding: &mut [f64; 6],
    ) -> (Vec6, [f64; 6]) {
        self.acc.update(acc);
        let (disp, vel) = self.acc.band();
        for i in 0..6 {
            if captured {
                self.anchor[i] = disp[i];
            } else {
                self.anchor[i] *= self.anchor_decay[i];
            }
        }
        self.model.update(cancel);
        let mut a_band = Vec6::zeros();
        for i in 0..6 {
            // Eq. (31): e_a = X₀ᴰ − Xᴰ with the target X₀ᴰ = 0 in the band.
            let (a, s) = sliding_accel(gains, self.anchor[i] - disp[i], -vel[i], 0.0);
            a_band[i] = a;
            sliding[i] = s;
        }
        (a_band, self.model.high())
    }
}

/// The absolute sliding-mode controller.
#[derive(Debug, Clone)]
pub struct ControllerAbs {
    /// M_x, C_x, K_x of eq. (30), their constant blocks computed once.
    model: PaperModel,
    gains: SlidingGains,
    /// The isolation blend's high-pass half.
    isolation: HighPassedLoop,
    /// The centring blend's high-pass half (higher crossover).
    centring: HighPassedLoop,
    /// Gravity on: the ground start-up levitates on a quiet base, so the
    /// loop starts from rest when the levitation ends.
    ground: bool,
    /// `ControlFile::abs_missed_ticks_still`.
    missed_ticks_still: bool,
}

impl ControllerAbs {
    /// Build from a process spec.
    pub fn from_spec(spec: &smc::ControllerSpec) -> Result<Self, String> {
        Ok(ControllerAbs::new(spec.params_si()?, &spec.control))
    }

    pub fn new(params: Params, control: &ControlFile) -> Self {
        ControllerAbs {
            model: PaperModel::new(&params),
            gains: control.abs,
            isolation: HighPassedLoop::new(control, Blend::Isolation),
            centring: HighPassedLoop::new(control, Blend::Centring),
            ground: params.gravity_m_per_s2 > 0.0,
            missed_ticks_still: control.abs_missed_ticks_still,
        }
    }
}

/// The estimate and the supervision in, the absolute wrench out. The
/// supervision is read first: it is published after the estimate, so the
/// estimate is there by then.
impl runtime::Ports for ControllerAbs {
    type Inputs = (Port<Supervision>, Port<Estimate>);
    const INPUTS: Self::Inputs = (port::SUPERVISION, port::ESTIMATE);
    const OUTPUT: Port<Wrench> = port::WRENCH_ABS;

    fn assemble((supervision, estimate): (Supervision, Estimate)) -> AbsInput {
        AbsInput {
            estimate,
            supervision,
        }
    }
}

impl Node for ControllerAbs {
    type Input = AbsInput;
    type Output = Wrench;
    const NAME: &'static str = "controller-abs";

    fn step(&mut self, tick: Tick, input: &AbsInput) -> Wrench {
        let est = &input.estimate;
        let rel_pose = finite6(&est.rel_pose);
        let rel_vel = finite6(&est.rel_vel);
        let acc = finite6(&est.platform_acc);
        let (mx, cancel) = model_terms(&self.model, &rel_pose, &rel_vel);
        let captured = !input.isolating();
        if self.ground && input.supervision.mode == msgs::Mode::Levitate {
            // On the ground the platform levitates at rest on a quiet base
            // while the estimator levels (docs/estimator.md, "Ground mode"):
            // what the acceleration band-pass integrated meanwhile is the
            // levelling's settling, not motion, and would be a velocity of
            // mm/s at the hand-over. The isolation starts from rest.
            self.isolation.acc.reset();
            self.centring.acc.reset();
        }
        let cancel_arr: [f64; 6] = std::array::from_fn(|i| cancel[i]);
        let mut sliding = [0.0; 6];
        let mut sliding_centring = [0.0; 6];
        let (a_iso, cancel_iso) =
            self.isolation
                .update(&self.gains, &acc, &cancel_arr, captured, &mut sliding);
        let (a_cen, cancel_cen) = self.centring.update(
            &self.gains,
            &acc,
            &cancel_arr,
            captured,
            &mut sliding_centring,
        );
        // M_x·Ẍ of the isolation command, for both of its wrenches.
        let inertial_iso = mx * a_iso;
        let filtered = inertial_iso + Vec6::from_row_slice(&cancel_iso);
        let centring = mx * a_cen + Vec6::from_row_slice(&cancel_cen);
        // Eq. (39) whole: the isolation command with the cable terms not high-passed.
        let unfiltered = inertial_iso + cancel;
        Wrench {
            tick: tick.index,
            filtered: std::array::from_fn(|i| filtered[i]),
            unfiltered: std::array::from_fn(|i| unfiltered[i]),
            centring: std::array::from_fn(|i| centring[i]),
            sliding,
        }
    }

    /// A tick missed (its process stopped, or one it waits on): the held
    /// estimate's acceleration is one sample of the platform's motion, and
    /// stepping it once per missed tick integrates it into a displacement
    /// and velocity that are not there, which the sliding law then pushes
    /// against (a 0.5 s stall at 5 kHz on a quiet base: 2500 copies of one
    /// sample, 390 N asked on waking, gap use 0.85; issue 12). Nothing is
    /// known of the motion meanwhile, so the band-pass keeps time on no
    /// acceleration: its memories are held, decaying as the crossover's
    /// (gap use 0.22 in the same run).
    fn step_missed(&mut self, tick: Tick, held: &AbsInput) {
        let mut input = *held;
        if self.missed_ticks_still {
            input.estimate.platform_acc = [0.0; 6];
        }
        let _ = self.step(tick, &input);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{Estimate, Mode};

    /// The paper's defaults with both crossovers at 0.01 Hz.
    fn control() -> ControlFile {
        ControlFile {
            rotation_crossover_hz: 0.01,
            ..ControlFile::paper()
        }
    }

    fn isolate(estimate: Estimate) -> AbsInput {
        smc::LoopInput::isolating_with(estimate)
    }

    #[test]
    fn at_rest_it_asks_for_nothing() {
        let mut c = ControllerAbs::new(Params::paper(), &control());
        let w = c.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &isolate(Estimate::default()),
        );
        assert!(w.filtered.iter().chain(&w.unfiltered).all(|v| *v == 0.0));
    }

    #[test]
    fn cancels_the_cable_spring_by_hand() {
        // X = 1 mm along x, at rest, no acceleration: the unfiltered wrench is the
        // cable force K_x X = 600 N/m · 1 mm on x (plus its moment about the CoM).
        let mut c = ControllerAbs::new(Params::paper(), &control());
        let est = Estimate {
            rel_pose: [1e-3, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let w = c.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &isolate(est),
        );
        assert!((w.unfiltered[0] - 0.6).abs() < 1e-12, "{}", w.unfiltered[0]);
        // The filtered wrench starts with the high-pass of a step: all of it.
        assert!((w.filtered[0] - 0.6).abs() < 1e-6, "{}", w.filtered[0]);
    }

    #[test]
    fn pushes_against_absolute_velocity() {
        // A platform accelerating along +x for 10 ms: the loop pushes back (−x).
        let mut c = ControllerAbs::new(Params::paper(), &control());
        let est = Estimate {
            platform_acc: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let mut w = Wrench::default();
        for k in 0..50 {
            w = c.step(
                Tick {
                    index: k,
                    dt_s: 2e-4,
                },
                &isolate(Estimate { tick: k, ..est }),
            );
        }
        assert!(w.filtered[0] < -0.1, "{}", w.filtered[0]);
    }

    #[test]
    fn capture_re_anchors_the_inertial_reference() {
        // The platform is pushed 0.1 m/s² for 10 ms, then braked as long: it
        // has moved (≈ 1e-5 m) and stopped. In Isolate the loop pushes it back;
        // after one captured tick the reference is where it is, so it does not.
        let run = |capture_at_end: bool| {
            let mut c = ControllerAbs::new(Params::paper(), &control());
            let mut w = Wrench::default();
            for k in 0..101u64 {
                let a = if k < 50 {
                    0.1
                } else if k < 100 {
                    -0.1
                } else {
                    0.0
                };
                let mut input = isolate(Estimate {
                    tick: k,
                    platform_acc: [a, 0.0, 0.0, 0.0, 0.0, 0.0],
                    ..Default::default()
                });
                if capture_at_end && k == 99 {
                    input.supervision.mode = Mode::Capture;
                }
                w = c.step(
                    Tick {
                        index: k,
                        dt_s: 2e-4,
                    },
                    &input,
                );
            }
            w.filtered[0]
        };
        let isolated = run(false);
        let re_anchored = run(true);
        assert!(
            isolated < -0.05,
            "pushes back against the displacement: {isolated}"
        );
        assert!(
            re_anchored.abs() < 0.02 * isolated.abs(),
            "{re_anchored} vs {isolated}"
        );
    }

    #[test]
    fn on_the_ground_the_isolation_starts_from_rest_after_levitating() {
        // 0.1 m/s² read for 8 ms while levitating (a levelling that has not
        // settled yet), 2 ms of rest still levitating, then one isolating
        // tick. In orbit the loop keeps the velocity it integrated (0.8 mm/s)
        // and brakes against it; on the ground the levitation leaves it
        // nothing to brake.
        let run = |gravity: f64| {
            let mut params = Params::paper();
            params.gravity_m_per_s2 = gravity;
            let mut c = ControllerAbs::new(params, &control());
            let mut w = Wrench::default();
            for k in 0..51u64 {
                let a = if k < 40 { 0.1 } else { 0.0 };
                let mut input = isolate(Estimate {
                    tick: k,
                    platform_acc: [a, 0.0, 0.0, 0.0, 0.0, 0.0],
                    ..Default::default()
                });
                if k < 50 {
                    input.supervision.mode = Mode::Levitate;
                }
                w = c.step(
                    Tick {
                        index: k,
                        dt_s: 2e-4,
                    },
                    &input,
                );
            }
            w.filtered[0]
        };
        let orbit = run(0.0);
        let ground = run(9.80665);
        assert!(orbit < -1.0, "brakes the remembered velocity: {orbit}");
        assert!(ground.abs() < 1e-9, "{ground}");
    }

    /// Missed ticks integrate no acceleration: after a stall on a held
    /// sample, the loop asks what it asks when the platform kept still, not
    /// the push against a motion integrated from copies of one sample.
    #[test]
    fn missed_ticks_integrate_no_motion() {
        let tick = |index| Tick { index, dt_s: 2e-4 };
        let moving = Estimate {
            platform_acc: [1e-3, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let still = Estimate::default();
        let mut missed = ControllerAbs::new(Params::paper(), &control());
        let mut kept_still = ControllerAbs::new(Params::paper(), &control());
        missed.step(tick(0), &isolate(moving));
        kept_still.step(tick(0), &isolate(moving));
        for k in 1..2500 {
            missed.step_missed(tick(k), &isolate(moving));
            kept_still.step(tick(k), &isolate(still));
        }
        let a = missed.step(tick(2500), &isolate(still));
        let b = kept_still.step(tick(2500), &isolate(still));
        assert_eq!(a.filtered, b.filtered);
        // Stepping the held sample instead is a push of newtons.
        let mut stepped = ControllerAbs::new(Params::paper(), &control());
        for k in 0..2500 {
            stepped.step(tick(k), &isolate(moving));
        }
        let c = stepped.step(tick(2500), &isolate(still));
        assert!((c.filtered[0] - b.filtered[0]).abs() > 1.0, "{c:?}");
        // Which a recording made before the key replays with (absent: false).
        let old = ControlFile {
            abs_missed_ticks_still: false,
            ..control()
        };
        let mut as_recorded = ControllerAbs::new(Params::paper(), &old);
        as_recorded.step(tick(0), &isolate(moving));
        for k in 1..2500 {
            as_recorded.step_missed(tick(k), &isolate(moving));
        }
        assert_eq!(as_recorded.step(tick(2500), &isolate(still)), c);
    }

    #[test]
    fn bad_input_is_sanitised() {
        let mut c = ControllerAbs::new(Params::paper(), &control());
        // NaN in, finite out.
        let bad = Estimate {
            platform_acc: [f64::NAN; 6],
            rel_pose: [f64::INFINITY; 6],
            ..Default::default()
        };
        let w = c.step(
            Tick {
                index: 51,
                dt_s: 2e-4,
            },
            &isolate(bad),
        );
        assert!(w.filtered.iter().all(|v| v.is_finite()));
    }
}
