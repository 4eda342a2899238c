//! # controller-rel — tracking: keep the platform centred on the base
//!
//! The relative sliding-mode loop of eq. (40)–(42): its error is the relative
//! pose measured by the PSDs and the relative velocity of the estimator. Its
//! nominal wrench goes through the low-pass half of the crossover pair
//! (`smc::CrossoverFilter`), so it governs only below the crossover, where the
//! platform must follow the base; with the band-passed absolute loop the two
//! blend to one wrench (`docs/control.md`). The same wrench also goes through
//! the low-pass half of the centring blend (a higher crossover): the
//! supervisor weighs that blend in, smoothly, as the gap use grows. A second
//! set of gains gives the capture law, unfiltered, that the supervisor
//! switches to at start-up and in an emergency at the hard gap limit.
//!
//! On the ground the coils carry the weight: the allocator adds the nominal
//! weight wrench, and what it misses (a mass or force constant off by a few
//! %, the centre of mass off, the slope of a platform not quite level) the
//! capture law would hold only by sagging, 3 mm for 0.5 m/s² at its 2 Hz.
//! So while the platform levitates the capture law integrates its own
//! wrench into a trim (time constant `control.levitate_trim_s`), which is
//! then held and added to every wrench this loop sends: the bias currents
//! learnt before the isolation starts.
//!
//! What it must never do: read the wall clock, do I/O, allocate in `step`.

use model::dynamics::PaperModel;
use model::{Params, Vec6};
use msgs::{port, Estimate, Port, Supervision, Wrench};
use runtime::{Node, Tick};
use smc::{
    finite6, model_terms, sliding_accel, Blend, ControlFile, CrossoverBank, LoopInput, SlidingGains,
};

/// One complementary blend's low-pass half: the loop's memory of where the
/// platform was relative to the base.
#[derive(Debug, Clone)]
struct LowPassedLoop {
    /// Low-pass on the feedback part of eq. (42), M_x·Ẍ_cmd: cleared while
    /// the capture law acts (bumpless transfer).
    feedback: CrossoverBank,
    /// Low-pass on the model part, C_x Ẋ + K_x X: never cleared, so that with
    /// the absolute loop's high-pass the cables stay cancelled exactly.
    model: CrossoverBank,
}

impl LowPassedLoop {
    fn new(control: &ControlFile, blend: Blend) -> Self {
        LowPassedLoop {
            feedback: CrossoverBank::for_blend(control, blend),
            model: CrossoverBank::for_blend(control, blend),
        }
    }

    #[inline]
    fn update(&mut self, feedback: &[f64; 6], model: &[f64; 6]) -> [f64; 6] {
        self.feedback.update(feedback);
        self.model.update(model);
        let (fb, m) = (self.feedback.low(), self.model.low());
        std::array::from_fn(|i| fb[i] + m[i])
    }
}

/// The relative sliding-mode controller and the capture law.
#[derive(Debug, Clone)]
pub struct ControllerRel {
    /// M_x, C_x, K_x of eq. (30), their constant blocks computed once.
    model: PaperModel,
    gains: SlidingGains,
    capture: SlidingGains,
    feedforward: bool,
    /// The isolation blend's low-pass half.
    isolation: LowPassedLoop,
    /// The centring blend's low-pass half (higher crossover).
    centring: LowPassedLoop,
    /// Ground mode: the learnt trim of the weight wrench (N, N·m).
    trim: [f64; 6],
    /// dt / `levitate_trim_s` on the ground, else 0 (no trim).
    trim_gain: f64,
}

impl ControllerRel {
    /// Build from a process spec.
    pub fn from_spec(spec: &smc::ControllerSpec) -> Result<Self, String> {
        Ok(ControllerRel::new(spec.params_si()?, &spec.control))
    }

    pub fn new(params: Params, control: &ControlFile) -> Self {
        ControllerRel {
            model: PaperModel::new(&params),
            gains: control.rel,
            capture: control.capture,
            feedforward: control.base_accel_feedforward,
            isolation: LowPassedLoop::new(control, Blend::Isolation),
            centring: LowPassedLoop::new(control, Blend::Centring),
            trim: [0.0; 6],
            trim_gain: if params.gravity_m_per_s2 > 0.0 && control.levitate_trim_s > 0.0 {
                1.0 / (control.rate_hz * control.levitate_trim_s)
            } else {
                0.0
            },
        }
    }

    /// The trim learnt while levitating (N, N·m): zero in orbit.
    pub fn trim(&self) -> [f64; 6] {
        self.trim
    }
}

/// The estimate and the supervision in, the relative wrench out. The
/// supervision is read first: it is published after the estimate.
impl runtime::Ports for ControllerRel {
    type Inputs = (Port<Supervision>, Port<Estimate>);
    const INPUTS: Self::Inputs = (port::SUPERVISION, port::ESTIMATE);
    const OUTPUT: Port<Wrench> = port::WRENCH_REL;

    fn assemble((supervision, estimate): (Supervision, Estimate)) -> LoopInput {
        LoopInput {
            estimate,
            supervision,
        }
    }
}

impl Node for ControllerRel {
    type Input = LoopInput;
    type Output = Wrench;
    const NAME: &'static str = "controller-rel";

    fn step(&mut self, tick: Tick, input: &LoopInput) -> Wrench {
        let est = &input.estimate;
        if !input.isolating() {
            self.isolation.feedback.reset();
            self.centring.feedback.reset();
        }
        let rel_pose = finite6(&est.rel_pose);
        let rel_vel = finite6(&est.rel_vel);
        let (mx, model) = model_terms(&self.model, &rel_pose, &rel_vel);
        let mut a_nom = Vec6::zeros();
        let mut a_cap = Vec6::zeros();
        let mut sliding = [0.0; 6];
        for i in 0..6 {
            // Eq. (40): e_p = X₀ − X, target X₀ = 0 (centred).
            let (a, s) = sliding_accel(&self.gains, -rel_pose[i], -rel_vel[i], 0.0);
            a_nom[i] = a;
            sliding[i] = s;
            a_cap[i] = sliding_accel(&self.capture, -rel_pose[i], -rel_vel[i], 0.0).0;
        }
        let mut feedback = mx * a_nom;
        if self.feedforward {
            // Eq. (42)'s −F_w: the platform is given the base's acceleration.
            let base = finite6(&est.base_acc);
            feedback += mx * Vec6::from_row_slice(&base);
        }
        let capture = mx * a_cap;
        if self.trim_gain > 0.0 && input.supervision.mode == msgs::Mode::Levitate {
            // The integral of the capture law: at rest its wrench is the
            // weight error, which the trim takes over.
            for (t, c) in self.trim.iter_mut().zip(capture.iter()) {
                if c.is_finite() {
                    *t += self.trim_gain * c;
                }
            }
        }
        let unfiltered = capture + model;
        let feedback: [f64; 6] = std::array::from_fn(|i| feedback[i]);
        let model: [f64; 6] = std::array::from_fn(|i| model[i]);
        let mut out = Wrench {
            tick: tick.index,
            filtered: self.isolation.update(&feedback, &model),
            unfiltered: std::array::from_fn(|i| unfiltered[i]),
            centring: self.centring.update(&feedback, &model),
            sliding,
        };
        // In orbit nothing is added (not even a zero: −0 + 0 is +0, and the
        // recordings of before replay bit for bit).
        if self.trim_gain > 0.0 {
            for i in 0..6 {
                out.filtered[i] += self.trim[i];
                out.unfiltered[i] += self.trim[i];
                out.centring[i] += self.trim[i];
            }
        }
        out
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

    fn isolate(estimate: Estimate) -> LoopInput {
        smc::LoopInput::isolating_with(estimate)
    }

    #[test]
    fn capture_law_by_hand() {
        // X = 1 mm on z at rest: capture a = −(k c1/c2)·X = −157.9·1e-3 m/s²,
        // wrench = m·a + K_x X = 16·(−0.1579) + 600·1e-3 on z.
        let mut c = ControllerRel::new(Params::paper(), &control());
        let est = Estimate {
            rel_pose: [0.0, 0.0, 1e-3, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let w = c.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &isolate(est),
        );
        let wc = 4.0 * std::f64::consts::PI; // the 2 Hz capture law: k₁ = c₁ = 2π·2
        let expect = 16.0 * (-wc * wc * 1e-3) + 0.6;
        assert!(
            (w.unfiltered[2] - expect).abs() < 1e-9,
            "{} vs {expect}",
            w.unfiltered[2]
        );
        // The low-passed nominal wrench starts at (almost) nothing.
        assert!(w.filtered[2].abs() < 1e-6 * expect.abs());
    }

    #[test]
    fn low_pass_settles_to_the_full_wrench() {
        let mut c = ControllerRel::new(Params::paper(), &control());
        let est = Estimate {
            rel_pose: [1e-4, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let mut w = Wrench::default();
        // 20 / ω_c ≈ 320 s.
        for k in 0..(5000 * 320) {
            w = c.step(
                Tick {
                    index: k,
                    dt_s: 2e-4,
                },
                &isolate(Estimate { tick: k, ..est }),
            );
        }
        let full = 16.0 * (-6.0e4 * 1e-4) + 0.06;
        assert!(
            (w.filtered[0] - full).abs() < 1e-3 * full.abs(),
            "{} vs {full}",
            w.filtered[0]
        );
        // Captured: the feedback memory is cleared, only the cable model's
        // low-passed part (0.06 N) remains.
        let mut captured = isolate(Estimate { tick: 0, ..est });
        captured.supervision.mode = Mode::Capture;
        let w = c.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &captured,
        );
        assert!((w.filtered[0] - 0.06).abs() < 1e-3, "{}", w.filtered[0]);
    }

    /// The paper's plant on the ground.
    fn ground() -> Params {
        let mut p = Params::paper();
        p.gravity_m_per_s2 = 9.80665;
        p
    }

    fn levitating(estimate: Estimate) -> LoopInput {
        let mut input = isolate(estimate);
        input.supervision.mode = Mode::Levitate;
        input
    }

    #[test]
    fn levitating_on_the_ground_learns_a_trim_that_is_then_held() {
        // Sagged 1 mm on z at rest for 1 s of levitation at 5 kHz: the
        // capture law's feedback wrench is m·K·X = 16·(4π)²·1e-3 = 2.527 N
        // every tick, so with levitate_trim_s = 1 s the trim integrates to
        // 5000 · (1/5000) · 2.527 N.
        let ctl = ControlFile {
            levitate_trim_s: 1.0,
            ..control()
        };
        let sag = Estimate {
            rel_pose: [0.0, 0.0, -1e-3, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let tick = |k| Tick {
            index: k,
            dt_s: 2e-4,
        };
        let wc = 4.0 * std::f64::consts::PI;
        let per_tick = 16.0 * wc * wc * 1e-3;
        let mut c = ControllerRel::new(ground(), &ctl);
        // The same loop without the trim, fed the same.
        let mut twin = ControllerRel::new(
            ground(),
            &ControlFile {
                levitate_trim_s: 0.0,
                ..ctl
            },
        );
        for k in 0..5000 {
            let input = levitating(Estimate { tick: k, ..sag });
            c.step(tick(k), &input);
            twin.step(tick(k), &input);
        }
        let trim = c.trim();
        assert!(
            (trim[2] - per_tick).abs() < 1e-9,
            "{} vs {per_tick}",
            trim[2]
        );
        for i in [0, 1, 3, 4, 5] {
            assert!(trim[i].abs() < 1e-9 * per_tick, "{i}: {}", trim[i]);
        }
        // Isolating, centred: the trim is held and rides on every wrench.
        let centred = isolate(Estimate {
            tick: 5000,
            ..Default::default()
        });
        let w = c.step(tick(5000), &centred);
        let w_twin = twin.step(tick(5000), &centred);
        assert_eq!(c.trim(), trim);
        for i in 0..6 {
            for (a, b) in [
                (w.unfiltered[i], w_twin.unfiltered[i]),
                (w.filtered[i], w_twin.filtered[i]),
                (w.centring[i], w_twin.centring[i]),
            ] {
                assert!(
                    (a - b - trim[i]).abs() < 1e-12,
                    "{i}: {a} − {b} vs {}",
                    trim[i]
                );
            }
        }
        // In orbit, or with the key at 0, nothing is learnt.
        for (params, secs) in [(Params::paper(), 1.0), (ground(), 0.0)] {
            let mut c = ControllerRel::new(
                params,
                &ControlFile {
                    levitate_trim_s: secs,
                    ..control()
                },
            );
            for k in 0..100 {
                c.step(tick(k), &levitating(Estimate { tick: k, ..sag }));
            }
            assert_eq!(c.trim(), [0.0; 6]);
        }
    }
}
