//! Sensor geometry: where the paper's three two-axis accelerometers (on the base
//! and on the platform) and four two-dimensional PSDs sit, what each channel
//! ideally reads, and the linear maps the estimator inverts. Figure 1b of the
//! paper shows a layout but gives no coordinates; the layout here is a documented
//! assumption (`docs/model.md`): accelerometers at 120° on a circle, each reading
//! the tangential and the vertical axis; PSDs on the four sides, each reading the
//! two axes of its detector plane (tangential and vertical).

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::Mat6;

/// `[sensor_geometry]` of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorGeometryFile {
    /// Radius of the accelerometer circle (mm), same on base and platform.
    pub accel_radius_mm: f64,
    /// Azimuth of the first accelerometer (deg); the others follow at +120°, +240°.
    pub accel_first_azimuth_deg: f64,
    /// Radius at which the four PSDs sit, on the +x, +y, −x, −y sides (mm).
    pub psd_radius_mm: f64,
}

/// Positions and measuring axes (unit vectors, own body frame) of every channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorGeometry {
    pub accel_pos_m: [DVec3; 3],
    /// Channel 2i: tangential axis, channel 2i+1: vertical axis of accelerometer i.
    pub accel_axis: [DVec3; 6],
    pub psd_pos_m: [DVec3; 4],
    /// Channel 2i: tangential (u), channel 2i+1: vertical (v) of PSD i.
    pub psd_axis: [DVec3; 8],
    /// Channel matrix G with `channels = G · [a_origin; α]` (small angles, no
    /// centripetal terms), and its inverse.
    pub accel_matrix: Mat6,
    pub accel_matrix_inv: Mat6,
    /// PSD channel matrix (8×6) at rest: `channels ≈ H · X`, and the least-squares
    /// pseudo-inverse `(HᵀH)⁻¹Hᵀ` (6×8).
    pub psd_matrix: nalgebra::SMatrix<f64, 8, 6>,
    pub psd_matrix_pinv: nalgebra::SMatrix<f64, 6, 8>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sensor_geometry.{key}: {reason}")]
pub struct GeometryError {
    pub key: &'static str,
    pub reason: &'static str,
}

impl SensorGeometryFile {
    pub fn to_si(&self) -> Result<SensorGeometry, GeometryError> {
        if !(self.accel_radius_mm.is_finite() && self.accel_radius_mm > 0.0) {
            return Err(GeometryError {
                key: "accel_radius_mm",
                reason: "must be a finite number > 0",
            });
        }
        if !self.accel_first_azimuth_deg.is_finite() {
            return Err(GeometryError {
                key: "accel_first_azimuth_deg",
                reason: "must be finite",
            });
        }
        if !(self.psd_radius_mm.is_finite() && self.psd_radius_mm > 0.0) {
            return Err(GeometryError {
                key: "psd_radius_mm",
                reason: "must be a finite number > 0",
            });
        }
        Ok(SensorGeometry::new(
            self.accel_radius_mm * 1e-3,
            self.accel_first_azimuth_deg.to_radians(),
            self.psd_radius_mm * 1e-3,
        ))
    }
}

impl SensorGeometry {
    pub fn new(accel_radius_m: f64, first_azimuth_rad: f64, psd_radius_m: f64) -> Self {
        let ring = |r: f64, phi: f64| DVec3::new(r * phi.cos(), r * phi.sin(), 0.0);
        let tangent = |phi: f64| DVec3::new(-phi.sin(), phi.cos(), 0.0);
        let mut accel_pos_m = [DVec3::ZERO; 3];
        let mut accel_axis = [DVec3::ZERO; 6];
        for i in 0..3 {
            let phi = first_azimuth_rad + i as f64 * 2.0 * std::f64::consts::PI / 3.0;
            accel_pos_m[i] = ring(accel_radius_m, phi);
            accel_axis[2 * i] = tangent(phi);
            accel_axis[2 * i + 1] = DVec3::Z;
        }
        let mut psd_pos_m = [DVec3::ZERO; 4];
        let mut psd_axis = [DVec3::ZERO; 8];
        for i in 0..4 {
            let phi = i as f64 * std::f64::consts::FRAC_PI_2;
            psd_pos_m[i] = ring(psd_radius_m, phi);
            psd_axis[2 * i] = tangent(phi);
            psd_axis[2 * i + 1] = DVec3::Z;
        }
        // Channel = n · (a + α × p) = n·a + (p × n)·α.
        let mut g = Mat6::zeros();
        for ch in 0..6 {
            let n = accel_axis[ch];
            let p = accel_pos_m[ch / 2];
            let pn = p.cross(n);
            for k in 0..3 {
                g[(ch, k)] = n[k];
                g[(ch, k + 3)] = pn[k];
            }
        }
        let g_inv = g.try_inverse().expect("accelerometer layout spans six DOF");
        // PSD: displacement of point p ≈ r + θ × p → n·r + (p × n)·θ.
        let mut h = nalgebra::SMatrix::<f64, 8, 6>::zeros();
        for ch in 0..8 {
            let n = psd_axis[ch];
            let p = psd_pos_m[ch / 2];
            let pn = p.cross(n);
            for k in 0..3 {
                h[(ch, k)] = n[k];
                h[(ch, k + 3)] = pn[k];
            }
        }
        let hth = (h.transpose() * h)
            .try_inverse()
            .expect("PSD layout spans six DOF");
        SensorGeometry {
            accel_pos_m,
            accel_axis,
            psd_pos_m,
            psd_axis,
            accel_matrix: g,
            accel_matrix_inv: g_inv,
            psd_matrix: h,
            psd_matrix_pinv: hth * h.transpose(),
        }
    }

    /// Ideal specific-force readings (m/s²) of three accelerometers on a rigid body
    /// with attitude `c`, origin acceleration `acc_inertial` (m/s²), body rate
    /// `omega_body` (rad/s) and body angular acceleration `alpha_body` (rad/s²), in
    /// gravity `gravity_inertial` (m/s², e.g. (0, 0, −g)).
    #[inline]
    pub fn accel_channels(
        &self,
        c: DMat3,
        acc_inertial: DVec3,
        omega_body: DVec3,
        alpha_body: DVec3,
        gravity_inertial: DVec3,
    ) -> [f64; 6] {
        let f0 = c.transpose() * (acc_inertial - gravity_inertial);
        let mut out = [0.0; 6];
        for (ch, o) in out.iter_mut().enumerate() {
            let p = self.accel_pos_m[ch / 2];
            let f = f0 + alpha_body.cross(p) + omega_body.cross(omega_body.cross(p));
            *o = self.accel_axis[ch].dot(f);
        }
        out
    }

    /// Ideal PSD readings (m): the displacement of each PSD's point on the platform
    /// relative to its laser on the base, along the detector axes, for the
    /// platform origin at `rel_pos_m` (base frame) and relative attitude `c_rel`.
    #[inline]
    pub fn psd_channels(&self, rel_pos_m: DVec3, c_rel: DMat3) -> [f64; 8] {
        let mut out = [0.0; 8];
        for (ch, o) in out.iter_mut().enumerate() {
            let p = self.psd_pos_m[ch / 2];
            let d = rel_pos_m + c_rel * p - p;
            *o = self.psd_axis[ch].dot(d);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accel_matrix_inverts_rigid_body_motion() {
        let g = SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22);
        let a = DVec3::new(0.1, -0.2, 0.3);
        let alpha = DVec3::new(1.0, -2.0, 0.5);
        let ch = g.accel_channels(DMat3::IDENTITY, a, DVec3::ZERO, alpha, DVec3::ZERO);
        let est = g.accel_matrix_inv * crate::Vec6::from_row_slice(&ch);
        for i in 0..3 {
            assert!((est[i] - a[i]).abs() < 1e-12);
            assert!((est[i + 3] - alpha[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn psd_pinv_recovers_small_pose() {
        let g = SensorGeometry::new(0.2, 0.0, 0.22);
        let x = [1e-4, -2e-4, 5e-5, 1e-4, -3e-4, 2e-4];
        let c = crate::kinematics::attitude_matrix(DVec3::new(x[3], x[4], x[5]));
        let ch = g.psd_channels(DVec3::new(x[0], x[1], x[2]), c);
        let est = g.psd_matrix_pinv * nalgebra::SVector::<f64, 8>::from_row_slice(&ch);
        for i in 0..6 {
            assert!((est[i] - x[i]).abs() < 1e-7, "{i}: {} vs {}", est[i], x[i]);
        }
    }
}
