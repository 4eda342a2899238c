//! What Safe does, decided in one pure place (issue 12), in the shape of
//! PX4's failsafe framework: `update(inputs) -> action`, the actions in an
//! order of precedence, each taken only after its condition has held for a
//! debounce time, so that one bad tick does not switch the loop.
//!
//! The estimate says what it can be trusted for (`msgs::validity`); the
//! action is the least severe one that still flies on what is left:
//!
//! | estimate | action | mode |
//! |---|---|---|
//! | valid | none | (the normal modes) |
//! | PSDs only (accelerometers out) | centre on the PSDs | `SafeCentre` |
//! | accelerometers only (PSD pose out) | hold on the predicted pose, `hold_s` at most | `SafeHold` |
//! | nothing, non-finite, or the hold ran out | coils off | `Safe` |
//!
//! Coils off is the last resort: with the base shaking, a platform left to
//! its cables drifts into the stops within seconds (the fault campaign's
//! baseline, docs/faults.md).
//!
//! What it must never do: read the wall clock, do I/O, allocate.

use msgs::validity;

/// The failsafe actions, in order of precedence (a later one is more
/// severe).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Action {
    /// Fly the normal modes.
    None,
    /// The capture law on the PSD pose alone.
    CentreOnPsd,
    /// The capture law on the pose predicted from the accelerometers.
    HoldOnAccel,
    /// No current in any coil.
    CoilsOff,
}

/// What the failsafe looks at each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeInputs {
    /// `Estimate::valid`.
    pub validity: u32,
    /// Every component of the estimated relative pose is finite.
    pub pose_finite: bool,
}

impl FailsafeInputs {
    /// The action this tick's estimate alone asks for.
    pub fn wanted(&self) -> Action {
        if !self.pose_finite {
            return Action::CoilsOff;
        }
        match self.validity {
            validity::VALID => Action::None,
            validity::PSD_ONLY => Action::CentreOnPsd,
            validity::ACCEL_ONLY => Action::HoldOnAccel,
            _ => Action::CoilsOff,
        }
    }
}

/// The failsafe's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Failsafe {
    /// Ticks a new action's condition must hold before it is taken.
    debounce_ticks: u32,
    /// Longest hold on the predicted pose (ticks).
    hold_ticks: u32,
    action: Action,
    /// The action asked for, and for how many ticks in a row.
    candidate: Action,
    candidate_run: u32,
    /// Ticks spent holding since the PSD pose was lost.
    hold_run: u32,
}

impl Failsafe {
    /// `debounce_ticks` ≥ 1 (`supervisor.invalid_ticks_to_safe`),
    /// `hold_ticks` ≥ 1 (`supervisor.hold_s` in ticks).
    pub fn new(debounce_ticks: u32, hold_ticks: u32) -> Failsafe {
        Failsafe {
            debounce_ticks: debounce_ticks.max(1),
            hold_ticks: hold_ticks.max(1),
            action: Action::None,
            candidate: Action::None,
            candidate_run: 0,
            hold_run: 0,
        }
    }

    /// The action in force.
    pub fn action(&self) -> Action {
        self.action
    }

    /// One tick: the action to take.
    pub fn update(&mut self, inputs: FailsafeInputs) -> Action {
        let mut wanted = inputs.wanted();
        // The predicted pose drifts: once the hold has run out, holding is
        // no longer a choice until the pose comes back.
        if wanted == Action::HoldOnAccel {
            self.hold_run = self.hold_run.saturating_add(1);
            if self.hold_run > self.hold_ticks {
                wanted = Action::CoilsOff;
            }
        } else if wanted < Action::HoldOnAccel {
            self.hold_run = 0;
        }
        if wanted == self.action {
            self.candidate_run = 0;
            self.candidate = wanted;
            return self.action;
        }
        if wanted == self.candidate {
            self.candidate_run = self.candidate_run.saturating_add(1);
        } else {
            self.candidate = wanted;
            self.candidate_run = 1;
        }
        // The hold running out acts at once: it has been debounced already.
        let expired = self.action == Action::HoldOnAccel
            && wanted == Action::CoilsOff
            && self.hold_run > self.hold_ticks;
        if self.candidate_run >= self.debounce_ticks || expired {
            self.action = wanted;
            self.candidate_run = 0;
        }
        self.action
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(validity: u32) -> FailsafeInputs {
        FailsafeInputs {
            validity,
            pose_finite: true,
        }
    }

    fn run(f: &mut Failsafe, validity: u32, n: u32) -> Action {
        let mut a = f.action();
        for _ in 0..n {
            a = f.update(input(validity));
        }
        a
    }

    #[test]
    fn each_estimate_has_its_action() {
        assert_eq!(input(validity::VALID).wanted(), Action::None);
        assert_eq!(input(validity::PSD_ONLY).wanted(), Action::CentreOnPsd);
        assert_eq!(input(validity::ACCEL_ONLY).wanted(), Action::HoldOnAccel);
        assert_eq!(input(validity::INVALID).wanted(), Action::CoilsOff);
        assert_eq!(input(99).wanted(), Action::CoilsOff, "an unknown value");
        let nan = FailsafeInputs {
            validity: validity::VALID,
            pose_finite: false,
        };
        assert_eq!(nan.wanted(), Action::CoilsOff);
        assert!(Action::None < Action::CentreOnPsd);
        assert!(Action::CentreOnPsd < Action::HoldOnAccel);
        assert!(Action::HoldOnAccel < Action::CoilsOff);
    }

    #[test]
    fn an_action_waits_for_its_debounce() {
        let mut f = Failsafe::new(3, 100);
        assert_eq!(run(&mut f, validity::PSD_ONLY, 2), Action::None);
        assert_eq!(run(&mut f, validity::PSD_ONLY, 1), Action::CentreOnPsd);
        // A bad tick that does not last changes nothing.
        assert_eq!(run(&mut f, validity::INVALID, 2), Action::CentreOnPsd);
        assert_eq!(run(&mut f, validity::PSD_ONLY, 5), Action::CentreOnPsd);
        // Back to none after as many good ticks.
        assert_eq!(run(&mut f, validity::VALID, 2), Action::CentreOnPsd);
        assert_eq!(run(&mut f, validity::VALID, 1), Action::None);
    }

    #[test]
    fn alternating_conditions_never_act() {
        let mut f = Failsafe::new(3, 100);
        for k in 0..100 {
            let v = if k % 2 == 0 {
                validity::VALID
            } else {
                validity::INVALID
            };
            assert_eq!(f.update(input(v)), Action::None, "tick {k}");
        }
    }

    #[test]
    fn the_hold_runs_out_into_coils_off() {
        let mut f = Failsafe::new(3, 10);
        assert_eq!(run(&mut f, validity::ACCEL_ONLY, 3), Action::HoldOnAccel);
        assert_eq!(run(&mut f, validity::ACCEL_ONLY, 7), Action::HoldOnAccel);
        assert_eq!(run(&mut f, validity::ACCEL_ONLY, 1), Action::CoilsOff);
        // Still no pose: coils stay off; the pose back, centring resumes.
        assert_eq!(run(&mut f, validity::ACCEL_ONLY, 50), Action::CoilsOff);
        assert_eq!(run(&mut f, validity::PSD_ONLY, 3), Action::CentreOnPsd);
        assert_eq!(run(&mut f, validity::VALID, 3), Action::None);
        // A new loss of the pose holds again, for the whole hold time.
        assert_eq!(run(&mut f, validity::ACCEL_ONLY, 10), Action::HoldOnAccel);
    }

    #[test]
    fn the_worst_condition_held_long_enough_wins() {
        let mut f = Failsafe::new(3, 1000);
        assert_eq!(run(&mut f, validity::PSD_ONLY, 3), Action::CentreOnPsd);
        assert_eq!(run(&mut f, validity::INVALID, 3), Action::CoilsOff);
        assert_eq!(run(&mut f, validity::PSD_ONLY, 3), Action::CentreOnPsd);
    }
}
