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
        }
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
        let unfiltered = mx * a_cap + model;
        let feedback: [f64; 6] = std::array::from_fn(|i| feedback[i]);
        let model: [f64; 6] = std::array::from_fn(|i| model[i]);
        Wrench {
            tick: tick.index,
            filtered: self.isolation.update(&feedback, &model),
            unfiltered: std::array::from_fn(|i| unfiltered[i]),
            centring: self.centring.update(&feedback, &model),
            sliding,
        }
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
}
