//! Estimator v1: the complementary observer of the relative velocity.

use msgs::{validity, Estimate};

use crate::node::Solved;
use crate::Estimator;

impl Estimator {
    /// v1: complementary observer per DOF, `x̂' = v̂ + l1(y − x̂)`,
    /// `v̂' = a_rel + l2(y − x̂)`; platform acceleration as measured.
    pub(crate) fn step_v1(&mut self, s: &Solved) -> Estimate {
        let pose_ok = s.pose.is_some();
        let (rel_pose, platform_acc, base_acc) = (s.rel_pose, s.platform_acc, s.base_acc);
        if !self.started {
            self.rel_pos_hat = rel_pose;
            self.started = true;
        }
        let dt = self.dt_s;
        let mut abs_vel = [0.0; 6];
        let mut abs_disp = [0.0; 6];
        for i in 0..6 {
            let innovation = if pose_ok {
                rel_pose[i] - self.rel_pos_hat[i]
            } else {
                0.0
            };
            // Without the accelerometers the observer runs on the pose alone.
            let a_rel = if s.valid == validity::PSD_ONLY || s.valid == validity::INVALID {
                0.0
            } else {
                platform_acc[i] - base_acc[i]
            };
            self.rel_pos_hat[i] += dt * (self.rel_vel_hat[i] + self.l1 * innovation);
            self.rel_vel_hat[i] += dt * (a_rel + self.l2 * innovation);
            let (v, x) = self.abs[i].step(platform_acc[i]);
            abs_vel[i] = v;
            abs_disp[i] = x;
        }
        Estimate {
            tick: s.tick.index,
            rel_pose,
            rel_vel: self.rel_vel_hat,
            platform_acc,
            base_acc,
            abs_vel,
            abs_disp,
            platform_acc_measured: platform_acc,
            accel_bias_diff: [0.0; 6],
            rel_pose_std: [0.0; 6],
            rel_vel_std: [0.0; 6],
            base_tilt_rad: [0.0; 2],
            valid: s.valid,
            rejected_channels: s.rejected,
            // Filled in by the step (`node.rs`).
            coil_current_a: [0.0; 8],
            coils_tick: msgs::NO_COMMAND,
        }
    }
}
