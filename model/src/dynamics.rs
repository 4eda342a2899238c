//! Rigid-body dynamics of the platform with its centre-of-mass offset:
//! eq. (9)–(15) as the Newton–Euler equations the plant integrates, and eq. (30)'s
//! M_x, C_x, K_x as the model the sliding-mode controllers invert.

use glam::{DMat3, DVec3};

use crate::cables::deformation_jacobian;
use crate::kinematics::{attitude_matrix, skew, EulerTrig};
use crate::{Mat6, Params};

/// Absolute state of the platform (inertial frame unless named otherwise).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlatformState {
    /// Position of the platform frame origin (geometric centre) (m).
    pub pos_m: DVec3,
    /// Euler angles of the platform attitude (rad), eq. (1).
    pub theta_rad: DVec3,
    /// Velocity of the platform frame origin (m/s).
    pub vel_mps: DVec3,
    /// Angular velocity in the platform (body) frame (rad/s).
    pub omega_body_radps: DVec3,
}

/// Everything that acts on the platform: total force in the inertial frame (N)
/// and total moment about the centre of mass in the platform frame (N·m).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Loads {
    pub force_inertial_n: DVec3,
    pub moment_body_n_m: DVec3,
}

/// Accelerations from eq. (11) and (14) (Newton about the centre of mass, Euler
/// in the body frame), solved for the origin's acceleration.
///
/// Returns `(a_origin (m/s², inertial), ω̇_b (rad/s², body))`:
/// `J ω̇ = M − ω × Jω`,  `a_o = F/m − C(ω̇ × r_c + ω × (ω × r_c))` (eq. 10).
#[inline]
pub fn rigid_body_accelerations(
    p: &Params,
    c: DMat3,
    omega_body: DVec3,
    loads: &Loads,
) -> (DVec3, DVec3) {
    let j = p.inertia_kg_m2;
    let omega_dot = p.inertia_inv * (loads.moment_body_n_m - omega_body.cross(j * omega_body));
    let rc = p.com_offset_m;
    let a_cm_rel = omega_dot.cross(rc) + omega_body.cross(omega_body.cross(rc));
    let a_origin = loads.force_inertial_n / p.mass_kg - c * a_cm_rel;
    (a_origin, omega_dot)
}

/// Kinetic energy (J): `½ m |v_cm|² + ½ ωᵀ J ω`.
pub fn kinetic_energy(p: &Params, s: &PlatformState) -> f64 {
    let c = attitude_matrix(s.theta_rad);
    let v_cm = s.vel_mps + c * s.omega_body_radps.cross(p.com_offset_m);
    0.5 * p.mass_kg * v_cm.length_squared()
        + 0.5 * s.omega_body_radps.dot(p.inertia_kg_m2 * s.omega_body_radps)
}

/// Write the 3×3 block at (`row`, `col`) of `m`. Both are 0 or 3, so the
/// inlined loops index the column-major storage at constant offsets.
#[inline(always)]
fn put3(m: &mut Mat6, row: usize, col: usize, b: DMat3) {
    let s = m.as_mut_slice();
    for k in 0..3 {
        let bk = b.col(k);
        for i in 0..3 {
            s[(col + k) * 6 + row + i] = bk[i];
        }
    }
}

/// M_x, C_x, K_x of eq. (30): `M_x Ẍ + C_x Ẋ + K_x X = F_u + F_w`, rows 0–2 the
/// force in the inertial frame, rows 3–5 the moment about the centre of mass in
/// the inertial frame, X = [r; θ] the relative pose.
///
/// `theta_rad` is the attitude used for C (the controllers pass the attitude
/// relative to the base, taking the inertial frame as the base frame as the paper
/// does), `omega_body` the body rate for the gyroscopic terms. D of the paper is
/// replaced by E = Cᵀ·D (see `kinematics`). Torsion K_r, C_r enter on the moment
/// rows (eq. 25).
pub fn paper_matrices(p: &Params, theta_rad: DVec3, omega_body: DVec3) -> (Mat6, Mat6, Mat6) {
    PaperModel::new(p).matrices(&EulerTrig::new(theta_rad), omega_body)
}

/// What [`paper_matrices`] takes from the parameters alone, computed once by
/// whoever evaluates the matrices at every tick: the mass block, r_c~, and per
/// cable its lever arm from the centre of mass and its stiffness and damping
/// times the two 3×3 blocks of its deformation Jacobian (eq. 21). Each is the
/// value the per-call computation gave, so the matrices have the same bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperModel {
    mass_kg: f64,
    /// m·I.
    mass_block: DMat3,
    /// r_c~.
    skew_com: DMat3,
    inertia_kg_m2: DMat3,
    cables: [CableBlocks; 2],
}

/// One cable's constant part of K_x and C_x.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CableBlocks {
    /// r_ui − r_c (platform frame).
    arm: DVec3,
    /// K_ci times the translation and rotation blocks of `[I, −(r_ui)~]`.
    stiffness: [DMat3; 2],
    /// C_ci times the same blocks.
    damping: [DMat3; 2],
    /// diag(K_ri), diag(C_ri).
    torsion_stiffness: DMat3,
    torsion_damping: DMat3,
}

impl PaperModel {
    pub fn new(p: &Params) -> Self {
        let cables = p.cables.map(|cable| {
            let jac = deformation_jacobian(cable.attach_m);
            let kc = DMat3::from_diagonal(cable.stiffness_n_per_m);
            let cc = DMat3::from_diagonal(cable.damping_n_s_per_m);
            let block = |col: usize| {
                DMat3::from_cols(
                    DVec3::new(jac[(0, col)], jac[(1, col)], jac[(2, col)]),
                    DVec3::new(jac[(0, col + 1)], jac[(1, col + 1)], jac[(2, col + 1)]),
                    DVec3::new(jac[(0, col + 2)], jac[(1, col + 2)], jac[(2, col + 2)]),
                )
            };
            let (left, right) = (block(0), block(3));
            CableBlocks {
                arm: cable.attach_m - p.com_offset_m,
                stiffness: [kc * left, kc * right],
                damping: [cc * left, cc * right],
                torsion_stiffness: DMat3::from_diagonal(cable.torsion_stiffness_n_m_per_rad),
                torsion_damping: DMat3::from_diagonal(cable.torsion_damping_n_m_s_per_rad),
            }
        });
        PaperModel {
            mass_kg: p.mass_kg,
            mass_block: DMat3::IDENTITY * p.mass_kg,
            skew_com: skew(p.com_offset_m),
            inertia_kg_m2: p.inertia_kg_m2,
            cables,
        }
    }

    /// M_x, C_x, K_x ([`paper_matrices`]) at the attitude whose sines and
    /// cosines are `trig`.
    #[inline]
    pub fn matrices(&self, trig: &EulerTrig, omega_body: DVec3) -> (Mat6, Mat6, Mat6) {
        let c = trig.attitude_matrix();
        let e = trig.rate_matrix_body();
        let (m, rc, j) = (self.mass_kg, self.skew_com, self.inertia_kg_m2);

        let mut mx = Mat6::zeros();
        put3(&mut mx, 0, 0, self.mass_block);
        put3(&mut mx, 0, 3, -(c * rc * e) * m);
        put3(&mut mx, 3, 3, c * j * e);

        let mut cx = Mat6::zeros();
        put3(&mut cx, 0, 3, c * skew(rc * omega_body) * e * m);
        put3(&mut cx, 3, 3, c * skew(omega_body) * j * e);

        let mut kx = Mat6::zeros();
        for cable in &self.cables {
            let lever = skew(c * cable.arm);
            for (b, col) in [0, 3].into_iter().enumerate() {
                let (kb, cb) = (cable.stiffness[b], cable.damping[b]);
                put3_add(&mut kx, 0, col, kb);
                put3_add(&mut kx, 3, col, lever * kb);
                put3_add(&mut cx, 0, col, cb);
                put3_add(&mut cx, 3, col, lever * cb);
            }
            put3_add(&mut kx, 3, 3, cable.torsion_stiffness);
            put3_add(&mut cx, 3, 3, cable.torsion_damping);
        }
        (mx, cx, kx)
    }
}

/// Add `b` to the 3×3 block at (`row`, `col`) of `m` (as [`put3`]).
#[inline(always)]
fn put3_add(m: &mut Mat6, row: usize, col: usize, b: DMat3) {
    let s = m.as_mut_slice();
    for k in 0..3 {
        let bk = b.col(k);
        for i in 0..3 {
            s[(col + k) * 6 + row + i] += bk[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn to_glam(m: &nalgebra::SMatrix<f64, 3, 6>, col: usize) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(m[(0, col)], m[(1, col)], m[(2, col)]),
            DVec3::new(m[(0, col + 1)], m[(1, col + 1)], m[(2, col + 1)]),
            DVec3::new(m[(0, col + 2)], m[(1, col + 2)], m[(2, col + 2)]),
        )
    }

    /// The matrices as they were computed before [`PaperModel`] kept the
    /// constant blocks: everything from the parameters at every call.
    fn as_before(p: &Params, trig: &EulerTrig, omega_body: DVec3) -> (Mat6, Mat6, Mat6) {
        let c = trig.attitude_matrix();
        let e = trig.rate_matrix_body();
        let m = p.mass_kg;
        let rc = p.com_offset_m;
        let j = p.inertia_kg_m2;

        let mut mx = Mat6::zeros();
        put3(&mut mx, 0, 0, DMat3::IDENTITY * m);
        put3(&mut mx, 0, 3, -(c * skew(rc) * e) * m);
        put3(&mut mx, 3, 3, c * j * e);

        let mut cx = Mat6::zeros();
        put3(&mut cx, 0, 3, c * skew(skew(rc) * omega_body) * e * m);
        put3(&mut cx, 3, 3, c * skew(omega_body) * j * e);

        let mut kx = Mat6::zeros();
        for cable in &p.cables {
            let jac = deformation_jacobian(cable.attach_m);
            let lever = skew(c * (cable.attach_m - p.com_offset_m));
            let kc = DMat3::from_diagonal(cable.stiffness_n_per_m);
            let cc = DMat3::from_diagonal(cable.damping_n_s_per_m);
            for (col, _) in [(0usize, ()), (3, ())] {
                let jb = to_glam(&jac, col);
                let kb = kc * jb;
                let cb = cc * jb;
                put3_add(&mut kx, 0, col, kb);
                put3_add(&mut kx, 3, col, lever * kb);
                put3_add(&mut cx, 0, col, cb);
                put3_add(&mut cx, 3, col, lever * cb);
            }
            put3_add(
                &mut kx,
                3,
                3,
                DMat3::from_diagonal(cable.torsion_stiffness_n_m_per_rad),
            );
            put3_add(
                &mut cx,
                3,
                3,
                DMat3::from_diagonal(cable.torsion_damping_n_m_s_per_rad),
            );
        }
        (mx, cx, kx)
    }

    /// The constant blocks kept by [`PaperModel`] give the bits of the
    /// per-call computation at any attitude and rate.
    #[test]
    fn kept_blocks_give_the_bits_of_the_per_call_matrices() {
        let p = Params::paper();
        let model = PaperModel::new(&p);
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = |scale: f64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * scale
        };
        for k in 0..2000 {
            let scale = if k % 2 == 0 { 0.02 } else { 3.0 };
            let theta = DVec3::new(next(scale), next(scale), next(scale));
            let omega = DVec3::new(next(scale), next(scale), next(scale));
            let trig = EulerTrig::new(theta);
            let (a, b) = (model.matrices(&trig, omega), as_before(&p, &trig, omega));
            let bits = |m: &Mat6| m.map(f64::to_bits);
            assert_eq!(bits(&a.0), bits(&b.0), "M_x at {k}");
            assert_eq!(bits(&a.1), bits(&b.1), "C_x at {k}");
            assert_eq!(bits(&a.2), bits(&b.2), "K_x at {k}");
        }
    }

    #[test]
    fn pure_force_through_com_gives_no_rotation() {
        let p = Params::paper();
        let loads = Loads {
            force_inertial_n: DVec3::new(1.6, 0.0, 0.0),
            moment_body_n_m: DVec3::ZERO,
        };
        let (a, w) = rigid_body_accelerations(&p, DMat3::IDENTITY, DVec3::ZERO, &loads);
        assert!((a - DVec3::new(0.1, 0.0, 0.0)).length() < 1e-15);
        assert_eq!(w, DVec3::ZERO);
    }

    #[test]
    fn paper_matrices_at_rest_are_the_linear_cable_model() {
        let p = Params::paper();
        let (mx, _cx, kx) = paper_matrices(&p, DVec3::ZERO, DVec3::ZERO);
        assert!((mx[(0, 0)] - 16.0).abs() < 1e-12);
        assert!((kx[(0, 0)] - 600.0).abs() < 1e-12);
        // Moment rows of K_x about the CoM for a pure translation x: Σ (r_fi)~ K e_x.
        let mut expect = DVec3::ZERO;
        for cable in &p.cables {
            expect += (cable.attach_m - p.com_offset_m).cross(DVec3::new(300.0, 0.0, 0.0));
        }
        for i in 0..3 {
            assert!((kx[(3 + i, 0)] - expect[i]).abs() < 1e-12);
        }
    }
}
