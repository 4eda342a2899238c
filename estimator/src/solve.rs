//! The least-squares solves through the sensor geometry (`model::sensors`):
//! the relative pose from the PSDs, a body's 6-DOF acceleration from its
//! accelerometers, and what centripetal terms add to the latter.

use glam::DVec3;
use model::kinematics::attitude_matrix;
use nalgebra::{SMatrix, SVector};

use crate::Estimator;

/// A PSD pose and diag((HᵀWH)⁻¹), its variance per unit channel variance;
/// `None` when the channels left do not give one.
pub(crate) type Pose = Option<([f64; 6], [f64; 6])>;

impl Estimator {
    /// Relative pose from PSD channels `y` (m), with channel weights `w` (0 or
    /// 1), and diag((HᵀWH)⁻¹): the pose variance per unit channel variance.
    pub(crate) fn solve_pose(&self, y: &[f64; 8], w: &[f64; 8], all_good: bool) -> Pose {
        let h = &self.geometry.psd_matrix;
        let (pinv, cov) = if all_good {
            (self.geometry.psd_matrix_pinv, self.psd_cov_all)
        } else {
            let wm = SMatrix::<f64, 8, 8>::from_diagonal(&SVector::<f64, 8>::from_row_slice(w));
            let hw = h.transpose() * wm;
            let inv = (hw * h).try_inverse()?;
            (inv * hw, std::array::from_fn(|i| inv[(i, i)]))
        };
        let yv = SVector::<f64, 8>::from_row_slice(y);
        let mut x = pinv * yv;
        for _ in 0..self.psd_iterations {
            let c = attitude_matrix(DVec3::new(x[3], x[4], x[5]));
            let pred = self.geometry.psd_channels(DVec3::new(x[0], x[1], x[2]), c);
            let r = yv - SVector::<f64, 8>::from_row_slice(&pred);
            x += pinv * r;
        }
        Some(([x[0], x[1], x[2], x[3], x[4], x[5]], cov))
    }

    /// 6-DOF acceleration of a body from its six accelerometer channels (body
    /// axes), with gravity put back: a = f + Cᵀ·g, C from `theta_rad`.
    pub(crate) fn solve_accel(&self, ch: &[f64; 6], theta_rad: DVec3) -> [f64; 6] {
        let f = self.geometry.accel_matrix_inv * SVector::<f64, 6>::from_row_slice(ch);
        let g_body = if self.gravity_m_per_s2 != 0.0 {
            attitude_matrix(theta_rad).transpose() * DVec3::new(0.0, 0.0, -self.gravity_m_per_s2)
        } else {
            DVec3::ZERO
        };
        [
            f[0] + g_body.x,
            f[1] + g_body.y,
            f[2] + g_body.z,
            f[3],
            f[4],
            f[5],
        ]
    }

    /// What the centripetal terms ω×(ω×p) of a body turning at `omega` (rad/s,
    /// body frame) add to its solved 6-DOF acceleration: G⁻¹ of their
    /// projections on the channel axes.
    pub(crate) fn centripetal(&self, omega: DVec3) -> [f64; 6] {
        let g = &self.geometry;
        let mut ch = [0.0; 6];
        for s in 0..3 {
            let f = omega.cross(omega.cross(g.accel_pos_m[s]));
            ch[2 * s] = g.accel_axis[2 * s].dot(f);
            ch[2 * s + 1] = g.accel_axis[2 * s + 1].dot(f);
        }
        let f = g.accel_matrix_inv * SVector::<f64, 6>::from_row_slice(&ch);
        [f[0], f[1], f[2], f[3], f[4], f[5]]
    }
}
