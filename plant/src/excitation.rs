//! The `[plant]` table and what moves the platform's surroundings: the
//! scenario's base motion and direct force.

use serde::{Deserialize, Serialize};

use crate::{Component, Signal};

/// `[plant]` of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantFile {
    /// Runge–Kutta 4 sub-steps per control tick.
    pub substeps: u32,
    /// Ticks from the sensors a coil command is computed from to the tick it
    /// acts (0: at once, the ideal loop; absent from older files: 0).
    #[serde(default)]
    pub compute_latency_ticks: u32,
    /// `[plant.coil_drive]`: the exact lag (the default, and what a file
    /// without the table gets) or the circuits of [`crate::coil_drive`].
    #[serde(default)]
    pub coil_drive: crate::coil_drive::CoilDriveFile,
}

/// Base motion per DOF (m or rad) and the direct disturbance per platform axis (N).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
pub struct Excitation {
    pub base: [Signal; 6],
    /// f_d of eq. (26), platform frame, acting at r_d.
    pub force: [Signal; 3],
    /// Fade-in of sines and sweeps (s).
    pub ramp_s: f64,
}

impl Excitation {
    /// No base motion and no direct force at any time.
    pub fn is_still(&self) -> bool {
        self.base.iter().chain(&self.force).all(Signal::is_zero)
    }

    /// Section 5's base vibration (`config/scenarios/table2.toml`): Table 2's
    /// peak-to-peak accelerations at 5 Hz in all six DOF, phases 60° apart,
    /// faded in over `ramp_s`; no direct force. For tests and benches.
    pub fn table2(ramp_s: f64) -> Excitation {
        let sine = |accel_pp: f64, phase_deg: f64| Signal {
            components: vec![Component::Sine {
                amplitude: None,
                accel_pp: Some(accel_pp),
                freq_hz: 5.0,
                phase_deg,
                start_s: 0.0,
            }],
        };
        Excitation {
            base: [
                sine(1.06069, 0.0),
                sine(1.56210, 60.0),
                sine(1.11178, 120.0),
                sine(2.684, 180.0),
                sine(3.051, 240.0),
                sine(2.906, 300.0),
            ],
            force: Default::default(),
            ramp_s,
        }
    }
}
