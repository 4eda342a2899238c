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
    // Mounting errors of each sensor as built: zero in the nominal
    // configuration, set under `[truth.sensor_geometry]` (or by a Monte Carlo
    // draw) so the plant's sensors sit where the estimator does not think. A
    // position error moves the point whose motion the sensor reads (mm, own
    // body frame); an axis error is a small rotation vector (deg, own body
    // frame) applied to the nominal axis, so its component along that axis
    // does nothing.
    /// Position error of platform accelerometers 1–3 (mm).
    #[serde(default)]
    pub platform_accel_position_error_mm: [[f64; 3]; 3],
    /// Axis error of platform accelerometer channels 1–6 (deg).
    #[serde(default)]
    pub platform_accel_axis_error_deg: [[f64; 3]; 6],
    /// Position error of base accelerometers 1–3 (mm).
    #[serde(default)]
    pub base_accel_position_error_mm: [[f64; 3]; 3],
    /// Axis error of base accelerometer channels 1–6 (deg).
    #[serde(default)]
    pub base_accel_axis_error_deg: [[f64; 3]; 6],
    /// Position error of PSDs 1–4 (mm).
    #[serde(default)]
    pub psd_position_error_mm: [[f64; 3]; 4],
    /// Axis error of PSD channels 1–8 (deg).
    #[serde(default)]
    pub psd_axis_error_deg: [[f64; 3]; 8],
}

/// Largest mounting position error accepted (mm): beyond it the sensor is
/// somewhere else, not misplaced.
pub const MAX_POSITION_ERROR_MM: f64 = 20.0;
/// Largest axis error accepted (deg): the rotation is applied exactly, but
/// the estimator's small-error view of it stops meaning much.
pub const MAX_AXIS_ERROR_DEG: f64 = 10.0;
/// Radii of the accelerometer and PSD rings (mm): from 2.5 × the largest
/// position error (a sensor never moved to the centre, where it would see
/// no rotation) to 2 m (ten times the paper's 200 mm platform).
pub const RADIUS_BOUNDS_MM: (f64, f64) = (50.0, 2000.0);

/// Move the points `pos_m` by `pos_err_mm` and turn the axes `axis` by
/// `axis_err_deg`. A zero error leaves the nominal value untouched (same
/// bits), so a nominal geometry is the layout exactly.
fn displace(
    pos_m: &mut [DVec3],
    pos_err_mm: &[[f64; 3]],
    axis: &mut [DVec3],
    axis_err_deg: &[[f64; 3]],
) {
    for (p, e) in pos_m.iter_mut().zip(pos_err_mm) {
        if *e != [0.0; 3] {
            *p += DVec3::from_array(*e) * 1e-3;
        }
    }
    for (n, e) in axis.iter_mut().zip(axis_err_deg) {
        if *e != [0.0; 3] {
            let rot = DVec3::from_array(*e) * (std::f64::consts::PI / 180.0);
            *n = (glam::DQuat::from_scaled_axis(rot) * *n).normalize();
        }
    }
}

/// Positions and measuring axes (unit vectors, own body frame) of every channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorGeometry {
    /// The platform's accelerometers.
    pub accel_pos_m: [DVec3; 3],
    /// Channel 2i: tangential axis, channel 2i+1: vertical axis of accelerometer i.
    pub accel_axis: [DVec3; 6],
    /// The base's accelerometers: the same layout, but mounted on their own
    /// (their errors differ from the platform's under a truth).
    pub base_accel_pos_m: [DVec3; 3],
    pub base_accel_axis: [DVec3; 6],
    pub psd_pos_m: [DVec3; 4],
    /// Channel 2i: tangential (u), channel 2i+1: vertical (v) of PSD i.
    pub psd_axis: [DVec3; 8],
    /// Channel matrix G of the platform's accelerometers with `channels = G ·
    /// [a_origin; α]` (small angles, no centripetal terms), and its inverse.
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
        let (r_min, r_max) = RADIUS_BOUNDS_MM;
        if !(r_min..=r_max).contains(&self.accel_radius_mm) {
            return Err(GeometryError {
                key: "accel_radius_mm",
                reason: "must be a number of mm in [50, 2000]",
            });
        }
        // Beyond a turn or so the three azimuths, each this plus a third of
        // a turn, round to one angle (at 1e17° they coincide) and the ring
        // spans no rotation.
        if !(-360.0..=360.0).contains(&self.accel_first_azimuth_deg) {
            return Err(GeometryError {
                key: "accel_first_azimuth_deg",
                reason: "must be a number of degrees in [-360, 360]",
            });
        }
        if !(r_min..=r_max).contains(&self.psd_radius_mm) {
            return Err(GeometryError {
                key: "psd_radius_mm",
                reason: "must be a number of mm in [50, 2000]",
            });
        }
        let positions: [(&'static str, &[[f64; 3]]); 3] = [
            (
                "platform_accel_position_error_mm",
                &self.platform_accel_position_error_mm,
            ),
            (
                "base_accel_position_error_mm",
                &self.base_accel_position_error_mm,
            ),
            ("psd_position_error_mm", &self.psd_position_error_mm),
        ];
        let axes: [(&'static str, &[[f64; 3]]); 3] = [
            (
                "platform_accel_axis_error_deg",
                &self.platform_accel_axis_error_deg,
            ),
            ("base_accel_axis_error_deg", &self.base_accel_axis_error_deg),
            ("psd_axis_error_deg", &self.psd_axis_error_deg),
        ];
        let within = |rows: &[[f64; 3]], max: f64| {
            rows.iter()
                .all(|r| r.iter().all(|v| v.is_finite()) && DVec3::from_array(*r).length() <= max)
        };
        for (key, rows) in positions {
            if !within(rows, MAX_POSITION_ERROR_MM) {
                return Err(GeometryError {
                    key,
                    reason: "each error must be finite and at most 20 mm long",
                });
            }
        }
        for (key, rows) in axes {
            if !within(rows, MAX_AXIS_ERROR_DEG) {
                return Err(GeometryError {
                    key,
                    reason: "each error must be finite and at most 10° long",
                });
            }
        }
        let mut g = SensorGeometry::new(
            self.accel_radius_mm * 1e-3,
            self.accel_first_azimuth_deg.to_radians(),
            self.psd_radius_mm * 1e-3,
        );
        displace(
            &mut g.accel_pos_m,
            &self.platform_accel_position_error_mm,
            &mut g.accel_axis,
            &self.platform_accel_axis_error_deg,
        );
        displace(
            &mut g.base_accel_pos_m,
            &self.base_accel_position_error_mm,
            &mut g.base_accel_axis,
            &self.base_accel_axis_error_deg,
        );
        displace(
            &mut g.psd_pos_m,
            &self.psd_position_error_mm,
            &mut g.psd_axis,
            &self.psd_axis_error_deg,
        );
        g.try_with_matrices().map_err(|key| GeometryError {
            key,
            reason: "with these errors the sensors' layout does not span six DOF",
        })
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
        SensorGeometry {
            accel_pos_m,
            accel_axis,
            base_accel_pos_m: accel_pos_m,
            base_accel_axis: accel_axis,
            psd_pos_m,
            psd_axis,
            accel_matrix: Mat6::zeros(),
            accel_matrix_inv: Mat6::zeros(),
            psd_matrix: nalgebra::SMatrix::zeros(),
            psd_matrix_pinv: nalgebra::SMatrix::zeros(),
        }
        .try_with_matrices()
        .unwrap_or_else(|key| panic!("a ring layout spans six DOF ({key})"))
    }

    /// This geometry with its channel matrices computed from its positions
    /// and axes; the key of the errors that broke it if the accelerometers
    /// or the PSDs do not span six DOF.
    fn try_with_matrices(self) -> Result<Self, &'static str> {
        let (accel_pos_m, accel_axis) = (self.accel_pos_m, self.accel_axis);
        let (psd_pos_m, psd_axis) = (self.psd_pos_m, self.psd_axis);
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
        let g_inv = g.try_inverse().ok_or("platform_accel_position_error_mm")?;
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
            .ok_or("psd_position_error_mm")?;
        Ok(SensorGeometry {
            accel_matrix: g,
            accel_matrix_inv: g_inv,
            psd_matrix: h,
            psd_matrix_pinv: hth * h.transpose(),
            ..self
        })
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
        rigid_body_channels(
            &self.accel_pos_m,
            &self.accel_axis,
            f0,
            omega_body,
            alpha_body,
        )
    }

    /// [`Self::accel_channels`] for the base's accelerometers, whose origin
    /// feels the specific force `f0_body` (body frame).
    #[inline]
    pub fn base_accel_channels(
        &self,
        f0_body: DVec3,
        omega_body: DVec3,
        alpha_body: DVec3,
    ) -> [f64; 6] {
        rigid_body_channels(
            &self.base_accel_pos_m,
            &self.base_accel_axis,
            f0_body,
            omega_body,
            alpha_body,
        )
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

/// Specific force along each channel's axis, for a body whose origin feels
/// `f0` (body frame) and that turns at `omega_body` with `alpha_body`.
#[inline]
fn rigid_body_channels(
    pos_m: &[DVec3; 3],
    axis: &[DVec3; 6],
    f0: DVec3,
    omega_body: DVec3,
    alpha_body: DVec3,
) -> [f64; 6] {
    let mut out = [0.0; 6];
    for (ch, o) in out.iter_mut().enumerate() {
        let p = pos_m[ch / 2];
        let f = f0 + alpha_body.cross(p) + omega_body.cross(omega_body.cross(p));
        *o = axis[ch].dot(f);
    }
    out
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

    fn paper_file() -> SensorGeometryFile {
        SensorGeometryFile {
            accel_radius_mm: 200.0,
            accel_first_azimuth_deg: 90.0,
            psd_radius_mm: 220.0,
            platform_accel_position_error_mm: [[0.0; 3]; 3],
            platform_accel_axis_error_deg: [[0.0; 3]; 6],
            base_accel_position_error_mm: [[0.0; 3]; 3],
            base_accel_axis_error_deg: [[0.0; 3]; 6],
            psd_position_error_mm: [[0.0; 3]; 4],
            psd_axis_error_deg: [[0.0; 3]; 8],
        }
    }

    #[test]
    fn without_mounting_errors_the_geometry_is_the_layout_bit_for_bit() {
        let g = paper_file().to_si().unwrap();
        assert_eq!(
            g,
            SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22)
        );
        assert_eq!(g.base_accel_pos_m, g.accel_pos_m);
        assert_eq!(g.base_accel_axis, g.accel_axis);
    }

    #[test]
    fn a_turned_axis_reads_the_projection_on_the_turned_axis() {
        // Accelerometer 1 sits at azimuth 90°, (0, 0.2, 0) m; its channel 2
        // reads z. Turned 0.5° about x, z becomes (0, −sin 0.5°, cos 0.5°): a
        // pure 1 m/s² along y reads −sin 0.5° there, on the platform only.
        let mut f = paper_file();
        f.platform_accel_axis_error_deg[1] = [0.5, 0.0, 0.0];
        let g = f.to_si().unwrap();
        let a = DVec3::new(0.0, 1.0, 0.0);
        let z = DVec3::ZERO;
        let ch = g.accel_channels(DMat3::IDENTITY, a, z, z, z);
        let want = -(0.5f64.to_radians().sin());
        assert!((ch[1] - want).abs() < 1e-15, "{} vs {want}", ch[1]);
        assert!(ch[0].abs() < 1e-15);
        let base = g.base_accel_channels(a, z, z);
        assert!(base[1].abs() < 1e-15, "{}", base[1]);
        // The matrices follow the mounting: G·[a; 0] is what the channels read.
        let est = g.accel_matrix_inv * crate::Vec6::from_row_slice(&ch);
        assert!((est[1] - 1.0).abs() < 1e-12 && est[0].abs() < 1e-12);
    }

    #[test]
    fn a_moved_accelerometer_reads_the_motion_of_its_new_point() {
        // Accelerometer 1 raised 10 mm to (0, 0.2, 0.01) m: an angular
        // acceleration of 1 rad/s² about y gives α × p = (0.01, 0, 0) m/s²,
        // read along its tangential axis (−1, 0, 0) as −0.01. At the layout's
        // point it reads 0.
        let mut f = paper_file();
        f.base_accel_position_error_mm[0] = [0.0, 0.0, 10.0];
        let g = f.to_si().unwrap();
        let alpha = DVec3::new(0.0, 1.0, 0.0);
        let z = DVec3::ZERO;
        let base = g.base_accel_channels(z, z, alpha);
        assert!((base[0] + 0.01).abs() < 1e-15, "{}", base[0]);
        let platform = g.accel_channels(DMat3::IDENTITY, z, z, alpha, z);
        assert_eq!(platform[0], 0.0);
    }

    #[test]
    fn a_turned_psd_axis_mixes_the_other_direction_in() {
        // PSD 1 at (0.22, 0, 0) reads y on channel 1; turned 1° about z it
        // reads (−sin 1°, cos 1°, 0)·d, so 1 mm along x reads −sin 1° mm.
        let mut f = paper_file();
        f.psd_axis_error_deg[0] = [0.0, 0.0, 1.0];
        let g = f.to_si().unwrap();
        let ch = g.psd_channels(DVec3::new(1e-3, 0.0, 0.0), DMat3::IDENTITY);
        let want = -1e-3 * 1f64.to_radians().sin();
        assert!((ch[0] - want).abs() < 1e-18, "{} vs {want}", ch[0]);
        assert_eq!(ch[1], 0.0);
        let layout = paper_file().to_si().unwrap();
        let nominal = layout.psd_channels(DVec3::new(1e-3, 0.0, 0.0), DMat3::IDENTITY);
        assert_eq!(nominal[0], 0.0);
    }

    #[test]
    fn mounting_errors_out_of_range_name_their_key() {
        let mut f = paper_file();
        f.psd_position_error_mm[3] = [0.0, 25.0, 0.0];
        assert_eq!(f.to_si().unwrap_err().key, "psd_position_error_mm");
        let mut f = paper_file();
        f.base_accel_axis_error_deg[5] = [f64::NAN, 0.0, 0.0];
        assert_eq!(f.to_si().unwrap_err().key, "base_accel_axis_error_deg");
    }

    /// `maglev fuzz config --cases 1000000` case 85352 (and 11 more): a
    /// bit-flipped ring radius of a few fm, or an azimuth of 1e300°, made a
    /// layout that spans no rotation, and loading the configuration
    /// panicked ("accelerometer layout spans six DOF"). A radius outside
    /// [50, 2000] mm or an azimuth outside ±360° is now an error naming it;
    /// inside, the rings span six DOF whatever the mounting errors allow.
    #[test]
    fn a_ring_radius_out_of_bounds_is_an_error_not_a_panic() {
        for r in [
            1.5e-312,
            1e-3,
            49.9,
            2000.1,
            f64::INFINITY,
            f64::NAN,
            -200.0,
        ] {
            let mut f = paper_file();
            f.accel_radius_mm = r;
            assert_eq!(f.to_si().unwrap_err().key, "accel_radius_mm", "{r}");
            let mut f = paper_file();
            f.psd_radius_mm = r;
            assert_eq!(f.to_si().unwrap_err().key, "psd_radius_mm", "{r}");
        }
        // The second finding of that fuzz: a flipped azimuth of 1e300°.
        for deg in [1e300, -1e20, 360.5, f64::NAN] {
            let mut f = paper_file();
            f.accel_first_azimuth_deg = deg;
            assert_eq!(
                f.to_si().unwrap_err().key,
                "accel_first_azimuth_deg",
                "{deg}"
            );
        }
        // The worst the bounds allow: 50 mm rings, every sensor moved 20 mm
        // toward the centre and every axis turned by 10°.
        let mut f = paper_file();
        f.accel_radius_mm = 50.0;
        f.psd_radius_mm = 50.0;
        let g0 = f.to_si().unwrap();
        for (i, p) in g0.accel_pos_m.iter().enumerate() {
            let inward = -p.normalize() * 19.999;
            f.platform_accel_position_error_mm[i] = inward.to_array();
        }
        for (i, p) in g0.psd_pos_m.iter().enumerate() {
            let inward = -p.normalize() * 19.999;
            f.psd_position_error_mm[i] = inward.to_array();
        }
        for row in &mut f.platform_accel_axis_error_deg {
            *row = [10.0, 0.0, 0.0];
        }
        let g = f.to_si().unwrap();
        assert!(g.accel_matrix_inv.iter().all(|v| v.is_finite()));
        assert!(g.psd_matrix_pinv.iter().all(|v| v.is_finite()));
    }
}
