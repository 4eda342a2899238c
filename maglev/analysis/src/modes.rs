//! The summary's ticks and episodes per mode and law of the supervisor
//! (`metrics.modes`), from the analysis's counts.

use serde::Serialize;

use crate::isolation::Law;

/// Ticks and entries (episodes) of one mode or law.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq, Default)]
pub struct ModeCount {
    pub ticks: u64,
    pub episodes: u64,
}

/// Every mode and law of the supervisor; the ticks sum to the run's ticks.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq, Default)]
pub struct Modes {
    /// No control.
    pub idle: ModeCount,
    /// Start-up: capture law alone.
    pub levitate: ModeCount,
    /// Isolate with centring weight 0: isolation alone.
    pub isolate: ModeCount,
    /// Isolate with the centring law given some weight (> 0).
    pub centring: ModeCount,
    /// Hard gap limit: capture law alone.
    pub capture: ModeCount,
    /// Coils off.
    pub safe: ModeCount,
    /// Safe on the PSDs (capture law, accelerometers out).
    pub safe_centre: ModeCount,
    /// Safe on the accelerometers (capture law on the predicted pose).
    pub safe_hold: ModeCount,
}

impl Modes {
    pub(crate) fn from_counts(c: &crate::isolation::ModeCounts) -> Modes {
        let m = |l: Law| ModeCount {
            ticks: c.ticks[l as usize],
            episodes: c.episodes[l as usize],
        };
        Modes {
            idle: m(Law::Idle),
            levitate: m(Law::Levitate),
            isolate: m(Law::Isolate),
            centring: m(Law::Centring),
            capture: m(Law::Capture),
            safe: m(Law::Safe),
            safe_centre: m(Law::SafeCentre),
            safe_hold: m(Law::SafeHold),
        }
    }

    /// (name, count) in the order of [`Law::ALL`].
    pub fn as_array(&self) -> [(&'static str, ModeCount); 8] {
        [
            ("idle", self.idle),
            ("levitate", self.levitate),
            ("isolate", self.isolate),
            ("centring", self.centring),
            ("capture", self.capture),
            ("safe", self.safe),
            ("safe_centre", self.safe_centre),
            ("safe_hold", self.safe_hold),
        ]
    }
}
