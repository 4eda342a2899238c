//! What makes a run a failure however its isolation reads — a true state
//! or a coil command that is not a number, a collision, Safe in any of its
//! three forms — counted per
//! tick by the analysis, and the one-line reason the summary carries and
//! `maglev run` exits 3 with. Must never decide from the isolation table:
//! a failed run's table can look perfect (a NaN platform read as still).

use serde::Serialize;

/// Ticks that make a run a failure (`Summary::failure`), and when each kind
/// first happened (s).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct FailureCounts {
    /// Ticks whose true state (pose, velocity, acceleration, gap use) holds a
    /// non-finite number.
    pub nonfinite_state_ticks: u64,
    pub first_nonfinite_state_s: Option<f64>,
    /// Ticks whose coil command holds a non-finite current.
    pub nonfinite_command_ticks: u64,
    pub first_nonfinite_command_s: Option<f64>,
    /// Ticks the estimator called its inputs invalid.
    pub invalid_estimate_ticks: u64,
    pub first_invalid_estimate_s: Option<f64>,
    /// Ticks on which the estimator left an input channel out (non-finite or
    /// at its range: `Estimate::rejected_channels`), when it first did, and
    /// every channel it ever left out (the masks' bits together: 0–5 base
    /// accelerometers, 6–11 platform, 12–19 PSD). Not a failure: with eight
    /// PSD channels for six DOF the pose is solved without one or two.
    pub rejected_channel_ticks: u64,
    pub first_rejected_channel_s: Option<f64>,
    pub rejected_channels_ever: u32,
    /// Ticks on which the allocator flew around a coil it found faulty
    /// from its measured current (`Coils::failed_coils`, less the coils
    /// configured as failed), when it first did, and every such coil (bit
    /// a: coil a + 1). Not a failure: seven coils carry six DOF.
    pub failed_coil_ticks: u64,
    pub first_failed_coil_s: Option<f64>,
    pub failed_coils_ever: u32,
    /// Ticks in Safe (coils off).
    pub safe_ticks: u64,
    pub first_safe_s: Option<f64>,
    /// Ticks in SafeCentre (the capture law on the PSDs, accelerometers out).
    pub safe_centre_ticks: u64,
    pub first_safe_centre_s: Option<f64>,
    /// Ticks in SafeHold (the capture law on the predicted pose, PSDs out).
    pub safe_hold_ticks: u64,
    pub first_safe_hold_s: Option<f64>,
    /// When the first contact began.
    pub first_collision_s: Option<f64>,
    /// Ticks on which a message of the loop was older than the tick's
    /// sensors: a process stopped, so the plant acted on held coils or a
    /// node on a held input (a process fault in one thread,
    /// `maglev_launch::sim`; a real-time observer sees whole ticks only and
    /// counts deadline misses instead), and when it first was. Not a
    /// failure alone.
    pub stale_input_ticks: u64,
    pub first_stale_input_s: Option<f64>,
    /// When the run was ended before its end: a process silent past the
    /// heartbeat timeout, the watchdog's end (`Summary::failure` says which).
    pub ended_early_s: Option<f64>,
}

/// Count a tick of one kind of failure at `t` (s).
pub(crate) fn count_at(ticks: &mut u64, first: &mut Option<f64>, t: f64) {
    *ticks += 1;
    first.get_or_insert(t);
}

/// Why a run failed, in one line, every kind that happened (a non-finite
/// true state first: nothing after it is physics); None when none did.
/// An invalid estimate alone is not a failure: the estimator may ride
/// through a lost channel, and if it cannot, the supervisor goes to Safe.
pub fn failure_reason(collisions: u64, f: &FailureCounts) -> Option<String> {
    let at = |t: Option<f64>| t.map_or(String::new(), |t| format!(" from t = {t:.4} s"));
    let mut why = Vec::new();
    if f.nonfinite_state_ticks > 0 {
        why.push(format!(
            "the true state was not a number on {} ticks{}",
            f.nonfinite_state_ticks,
            at(f.first_nonfinite_state_s)
        ));
    }
    if collisions > 0 {
        why.push(format!(
            "{collisions} collision{}{}",
            if collisions == 1 { "" } else { "s" },
            f.first_collision_s
                .map_or(String::new(), |t| format!(" (the first at t = {t:.4} s)"))
        ));
    }
    for (ticks, first, what) in [
        (
            f.nonfinite_command_ticks,
            f.first_nonfinite_command_s,
            "non-finite coil commands",
        ),
        (f.safe_ticks, f.first_safe_s, "Safe (coils off)"),
        (
            f.safe_centre_ticks,
            f.first_safe_centre_s,
            "Safe (centring on the PSDs, accelerometers out)",
        ),
        (
            f.safe_hold_ticks,
            f.first_safe_hold_s,
            "Safe (holding on the accelerometers, PSD pose out)",
        ),
    ] {
        if ticks > 0 {
            why.push(format!("{what} on {ticks} ticks{}", at(first)));
        }
    }
    (!why.is_empty()).then(|| why.join("; "))
}
