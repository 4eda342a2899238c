//! The `[plant]` table and what moves the platform's surroundings: the
//! scenario's base motion and direct force.

use glam::{DMat3, DVec3};
use model::cables::BaseMotion;
use model::kinematics::EulerTrig;
use serde::{Deserialize, Serialize};

use crate::{Component, Sample, Signal};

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

    /// Base pose, rates and accelerations at `t` (s), inertial frame, and
    /// the base attitude matrix, from one set of sines and cosines.
    #[inline]
    pub fn base_motion_and_attitude(&self, t: f64) -> (BaseMotion, DMat3) {
        let ramp = self.ramp_s;
        let s: [Sample; 6] = std::array::from_fn(|i| self.base[i].eval(t, ramp));
        let theta = DVec3::new(s[3].x, s[4].x, s[5].x);
        let thd = DVec3::new(s[3].v, s[4].v, s[5].v);
        let thdd = DVec3::new(s[3].a, s[4].a, s[5].a);
        let trig = EulerTrig::new(theta);
        let d = trig.rate_matrix_inertial();
        // Ḋ θ̇ of eq. (2), for the angular acceleration.
        let EulerTrig { sx, cx, sy, cy, .. } = trig;
        let d_dot = DMat3::from_cols(
            DVec3::ZERO,
            DVec3::new(0.0, -sx * thd.x, cx * thd.x),
            DVec3::new(
                cy * thd.y,
                sy * sx * thd.y - cy * cx * thd.x,
                -sx * cy * thd.x - cx * sy * thd.y,
            ),
        );
        let base = BaseMotion {
            pos_m: DVec3::new(s[0].x, s[1].x, s[2].x),
            theta_rad: theta,
            vel_mps: DVec3::new(s[0].v, s[1].v, s[2].v),
            omega_radps: d * thd,
            acc_mps2: DVec3::new(s[0].a, s[1].a, s[2].a),
            alpha_radps2: d * thdd + d_dot * thd,
        };
        (base, trig.attitude_matrix())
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
