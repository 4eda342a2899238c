//! Kinematics: the attitude matrix C (eq. 1), the angular-velocity map D (eq. 2),
//! and the actuator attitude factors C_a (eq. 3–5).
//!
//! The paper's C is `Rx(θx)·Ry(θy)·Rz(θz)` (its first row, `[cθy cθz, −cθy sθz, sθy]`,
//! is that product). Its D maps Euler-angle rates to the angular velocity
//! *expressed in the inertial frame*; the paper then uses ω in body-frame
//! products (eq. 10, 14). We resolve that by carrying the body-frame rate
//! `ω_b = Cᵀ·D·θ̇ = E·θ̇` (see `docs/model.md`, "typos and ambiguities").

use glam::{DMat3, DVec3};

/// sin and cos of the three Euler angles `[θx, θy, θz]` (rad), computed once
/// for every matrix of one attitude: `sin_cos` is the costliest call of a
/// plant stage, and C, D and E of one attitude share it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerTrig {
    pub sx: f64,
    pub cx: f64,
    pub sy: f64,
    pub cy: f64,
    pub sz: f64,
    pub cz: f64,
}

impl EulerTrig {
    #[inline]
    pub fn new(theta_rad: DVec3) -> Self {
        let (sx, cx) = theta_rad.x.sin_cos();
        let (sy, cy) = theta_rad.y.sin_cos();
        let (sz, cz) = theta_rad.z.sin_cos();
        EulerTrig {
            sx,
            cx,
            sy,
            cy,
            sz,
            cz,
        }
    }

    /// Attitude matrix C of eq. (1): platform frame → inertial frame.
    #[inline]
    pub fn attitude_matrix(&self) -> DMat3 {
        let EulerTrig {
            sx,
            cx,
            sy,
            cy,
            sz,
            cz,
        } = *self;
        // glam matrices are built from columns.
        DMat3::from_cols(
            DVec3::new(cy * cz, sx * sy * cz + sz * cx, sz * sx - cx * sy * cz),
            DVec3::new(-cy * sz, cx * cz - sx * sy * sz, cx * sy * sz + cz * sx),
            DVec3::new(sy, -sx * cy, cx * cy),
        )
    }

    /// D of eq. (2): Euler-angle rates → angular velocity in the inertial frame.
    #[inline]
    pub fn rate_matrix_inertial(&self) -> DMat3 {
        let EulerTrig { sx, cx, sy, cy, .. } = *self;
        DMat3::from_cols(
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, cx, sx),
            DVec3::new(sy, -cy * sx, cx * cy),
        )
    }

    /// E = Cᵀ·D: Euler-angle rates → angular velocity in the platform (body) frame.
    #[inline]
    pub fn rate_matrix_body(&self) -> DMat3 {
        let EulerTrig { sy, cy, sz, cz, .. } = *self;
        DMat3::from_cols(
            DVec3::new(cy * cz, -cy * sz, sy),
            DVec3::new(sz, cz, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        )
    }

    /// Inverse of [`Self::rate_matrix_body`]: body rate ω_b (rad/s) → Euler-angle
    /// rates θ̇ (rad/s). Singular at θy = ±90°, far outside the ±5 mm / few-mrad
    /// envelope of the platform.
    #[inline]
    pub fn euler_rates_from_body_rate(&self, omega_body: DVec3) -> DVec3 {
        let EulerTrig { sy, cy, sz, cz, .. } = *self;
        let thx = (cz * omega_body.x - sz * omega_body.y) / cy;
        let thy = sz * omega_body.x + cz * omega_body.y;
        let thz = omega_body.z - sy * thx;
        DVec3::new(thx, thy, thz)
    }
}

/// Attitude matrix C of eq. (1): platform frame → inertial frame,
/// for Euler angles `theta_rad = [θx, θy, θz]`.
#[inline]
pub fn attitude_matrix(theta_rad: DVec3) -> DMat3 {
    EulerTrig::new(theta_rad).attitude_matrix()
}

/// D of eq. (2): Euler-angle rates → angular velocity in the inertial frame.
#[inline]
pub fn rate_matrix_inertial(theta_rad: DVec3) -> DMat3 {
    EulerTrig::new(theta_rad).rate_matrix_inertial()
}

/// E = Cᵀ·D: Euler-angle rates → angular velocity in the platform (body) frame.
#[inline]
pub fn rate_matrix_body(theta_rad: DVec3) -> DMat3 {
    EulerTrig::new(theta_rad).rate_matrix_body()
}

/// Inverse of [`rate_matrix_body`]: body rate ω_b (rad/s) → Euler-angle rates θ̇ (rad/s).
#[inline]
pub fn euler_rates_from_body_rate(theta_rad: DVec3, omega_body: DVec3) -> DVec3 {
    EulerTrig::new(theta_rad).euler_rates_from_body_rate(omega_body)
}

/// Euler angles [θx, θy, θz] (rad) of an attitude matrix built as in eq. (1).
#[inline]
pub fn euler_from_matrix(c: DMat3) -> DVec3 {
    // c.col(j)[i] is C[i][j].
    let c02 = c.z_axis.x;
    let c12 = c.z_axis.y;
    let c22 = c.z_axis.z;
    let c01 = c.y_axis.x;
    let c00 = c.x_axis.x;
    DVec3::new(
        (-c12).atan2(c22),
        c02.clamp(-1.0, 1.0).asin(),
        (-c01).atan2(c00),
    )
}

/// Antisymmetric (cross-product) matrix `v~` of the paper: `skew(v) * u = v × u`.
#[inline]
pub fn skew(v: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, v.z, -v.y),
        DVec3::new(-v.z, 0.0, v.x),
        DVec3::new(v.y, -v.x, 0.0),
    )
}

/// The scalar that eq. (3)–(5) put on an actuator's pushing axis: C_a is the
/// identity except for `cos θ_axis` on that axis (C1 = diag(cos θx, 1, 1) for the
/// x-pushing actuator 1, C3 = diag(1, cos θy, 1) for y, C2 = diag(1, 1, cos θz)
/// for z). The angle is the attitude of the coil relative to its magnet, i.e. the
/// platform attitude relative to the base.
#[inline]
pub fn actuator_attitude_factor(axis: usize, theta_rel_rad: DVec3) -> f64 {
    theta_rel_rad[axis].cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rx(a: f64) -> DMat3 {
        DMat3::from_rotation_x(a)
    }
    fn ry(a: f64) -> DMat3 {
        DMat3::from_rotation_y(a)
    }
    fn rz(a: f64) -> DMat3 {
        DMat3::from_rotation_z(a)
    }

    #[test]
    fn eq1_is_rx_ry_rz() {
        let th = DVec3::new(0.3, -0.2, 0.7);
        let c = attitude_matrix(th);
        let expected = rx(th.x) * ry(th.y) * rz(th.z);
        assert!((c - expected)
            .to_cols_array()
            .iter()
            .all(|d| d.abs() < 1e-14));
    }

    #[test]
    fn euler_round_trip() {
        let th = DVec3::new(0.01, -0.02, 0.005);
        let back = euler_from_matrix(attitude_matrix(th));
        assert!((back - th).length() < 1e-14);
    }

    #[test]
    fn d_maps_rates_to_inertial_omega_and_e_to_body() {
        // Finite-difference the attitude: Ċ Cᵀ = skew(ω_inertial), Cᵀ Ċ = skew(ω_body).
        let th = DVec3::new(0.2, -0.3, 0.4);
        let thd = DVec3::new(0.5, -0.7, 0.9);
        let h = 1e-6;
        let cdot = (attitude_matrix(th + thd * h) - attitude_matrix(th - thd * h)) * (0.5 / h);
        let c = attitude_matrix(th);
        let w_in = rate_matrix_inertial(th) * thd;
        let w_b = rate_matrix_body(th) * thd;
        let s_in = cdot * c.transpose();
        let s_b = c.transpose() * cdot;
        let err_in = (s_in - skew(w_in))
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, d| m.max(d.abs()));
        let err_b = (s_b - skew(w_b))
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, d| m.max(d.abs()));
        assert!(err_in < 1e-8, "{err_in}");
        assert!(err_b < 1e-8, "{err_b}");
        let back = euler_rates_from_body_rate(th, w_b);
        assert!((back - thd).length() < 1e-12);
    }

    #[test]
    fn skew_is_cross() {
        let a = DVec3::new(1.0, -2.0, 3.0);
        let b = DVec3::new(0.5, 0.25, -4.0);
        assert!((skew(a) * b - a.cross(b)).length() < 1e-15);
    }
}
