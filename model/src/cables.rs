//! Umbilical cables: the deformation of eq. (21), force of eq. (22), moment of
//! eq. (23) and torsion of eq. (24)–(25).
//!
//! The plant uses the exact geometry (the anchor on the base and the attachment on
//! the platform, both moved by their full rotations); the controllers use the
//! linear matrices of eq. (21)–(23) through `dynamics::paper_matrices`. At rest the
//! cables carry no force (the paper's L_0i absorbs the pre-load).

use glam::{DMat3, DVec3};

use crate::kinematics::skew;
use crate::Params;

/// Kinematic state of the base (prescribed by the scenario). Inertial frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BaseMotion {
    /// Base frame origin (m).
    pub pos_m: DVec3,
    /// Euler angles of the base frame (rad), convention of eq. (1).
    pub theta_rad: DVec3,
    /// Origin velocity (m/s).
    pub vel_mps: DVec3,
    /// Angular velocity, inertial frame (rad/s).
    pub omega_radps: DVec3,
    /// Origin acceleration (m/s²).
    pub acc_mps2: DVec3,
    /// Angular acceleration, inertial frame (rad/s²).
    pub alpha_radps2: DVec3,
}

/// Cable load on the platform: force in the inertial frame (N) and moment about
/// the platform's centre of mass in the platform frame (N·m).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CableLoad {
    pub force_inertial_n: DVec3,
    pub moment_body_n_m: DVec3,
}

/// Where a cable's anchor on the base is and how fast it moves (inertial):
/// the base's part of the deformation and its rate in eq. (21), which depends
/// on the base motion alone, so a simulator evaluates it once per instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CableAnchor {
    /// Base origin plus the anchor's offset, `R_b + C_b r_ui` (m).
    pub pos_m: DVec3,
    /// Its velocity, `Ṙ_b + ω_b × (C_b r_ui)` (m/s).
    pub vel_mps: DVec3,
}

/// The anchors of both cables for the base motion `base` with attitude `c_base`.
#[inline]
pub fn cable_anchors(p: &Params, base: &BaseMotion, c_base: DMat3) -> [CableAnchor; 2] {
    p.cables.map(|cable| {
        let r_on_base = c_base * cable.attach_m;
        CableAnchor {
            pos_m: base.pos_m + r_on_base,
            vel_mps: base.vel_mps + base.omega_radps.cross(r_on_base),
        }
    })
}

/// Exact cable load (eq. 21–25 without the small-angle step of eq. 21).
///
/// `c` is the platform attitude C, `pos_m`/`vel_mps` the platform origin position
/// and velocity (inertial), `omega_body` its body rate, `c_base` the base attitude,
/// `theta_rel_rad` and `omega_rel_body` the platform attitude and rate relative to
/// the base (for the torsion terms, whose small-angle rate is taken as θ̇_r ≈ ω_rel).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn cable_load(
    p: &Params,
    c: DMat3,
    pos_m: DVec3,
    vel_mps: DVec3,
    omega_body: DVec3,
    base: &BaseMotion,
    c_base: DMat3,
    theta_rel_rad: DVec3,
    omega_rel_body: DVec3,
) -> CableLoad {
    let platform = PlatformMotion {
        c,
        pos_m,
        vel_mps,
        omega_body,
        theta_rel_rad,
        omega_rel_body,
    };
    cable_load_anchored(p, &platform, &cable_anchors(p, base, c_base), c_base)
}

/// The platform's side of [`cable_load`]: its attitude C, origin position and
/// velocity (inertial), body rate, and attitude and rate relative to the base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformMotion {
    pub c: DMat3,
    pub pos_m: DVec3,
    pub vel_mps: DVec3,
    pub omega_body: DVec3,
    pub theta_rel_rad: DVec3,
    pub omega_rel_body: DVec3,
}

/// [`cable_load`] with the anchors of [`cable_anchors`] given: the same
/// operations in the same order, so the same bits.
#[inline]
pub fn cable_load_anchored(
    p: &Params,
    m: &PlatformMotion,
    anchors: &[CableAnchor; 2],
    c_base: DMat3,
) -> CableLoad {
    let (c, omega_body, theta_rel_rad) = (m.c, m.omega_body, m.theta_rel_rad);
    let mut force = DVec3::ZERO;
    let mut moment_body = DVec3::ZERO;
    // E⁻ᵀ at the relative attitude, the same for both cables.
    let mut e_inv_t = None;
    for (cable, anchor) in p.cables.iter().zip(anchors) {
        let r_on_platform = c * cable.attach_m;
        // L_i of eq. (21): attachment on the platform minus anchor on the base.
        let deformation = (m.pos_m + r_on_platform) - anchor.pos_m;
        let deformation_rate = (m.vel_mps + c * omega_body.cross(cable.attach_m)) - anchor.vel_mps;
        // K_ci, C_ci are diagonal in the base frame.
        let d_b = c_base.transpose() * deformation;
        let dd_b = c_base.transpose() * deformation_rate;
        let f_b = -(cable.stiffness_n_per_m * d_b + cable.damping_n_s_per_m * dd_b);
        let f = c_base * f_b;
        force += f;
        // Eq. (23): r_fi × F_ci, r_fi from the centre of mass.
        let lever = cable.attach_m - p.com_offset_m;
        moment_body += lever.cross(c.transpose() * f);
        // Eq. (25): torsion about the relative angles. The spring part is applied
        // as the generalised force of the potential ½ θᵀK_rθ, τ = −E⁻ᵀ K_r θ, so
        // that it is exactly conservative; to first order it is eq. (25)'s −K_r θ.
        let k_theta = cable.torsion_stiffness_n_m_per_rad * theta_rel_rad;
        if k_theta != DVec3::ZERO {
            let inv = *e_inv_t.get_or_insert_with(|| torsion_e_inv_t(theta_rel_rad));
            moment_body -= inv * k_theta;
        }
        moment_body -= cable.torsion_damping_n_m_s_per_rad * m.omega_rel_body;
    }
    CableLoad {
        force_inertial_n: force,
        moment_body_n_m: moment_body,
    }
}

/// E⁻ᵀ at the relative attitude `theta_rel_rad`, for the torsion springs of
/// eq. (25). Not inlined: inlined, the compiler hoists its sines out of the
/// `k_theta != 0` branch (sines have no side effects), and the paper's
/// cables, which have no torsion stiffness, paid two `sin` per evaluation
/// for nothing.
#[inline(never)]
fn torsion_e_inv_t(theta_rel_rad: DVec3) -> DMat3 {
    crate::kinematics::rate_matrix_body(theta_rel_rad)
        .transpose()
        .inverse()
}

/// `[I, −(r)~]` of eq. (21) as a 3×6 matrix (rows) for an attachment point `r_m`.
#[inline]
pub fn deformation_jacobian(r_m: DVec3) -> nalgebra::SMatrix<f64, 3, 6> {
    let s = skew(r_m);
    let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
    for i in 0..3 {
        j[(i, i)] = 1.0;
        for k in 0..3 {
            j[(i, k + 3)] = -s.col(k)[i];
        }
    }
    j
}

/// Cable potential energy (J) for the conservation test:
/// `½ Σ dᵀ K d + ½ Σ θ_relᵀ K_r θ_rel`.
pub fn cable_energy(p: &Params, c: DMat3, pos_m: DVec3, base: &BaseMotion, c_base: DMat3) -> f64 {
    let theta_rel = crate::kinematics::euler_from_matrix(c_base.transpose() * c);
    p.cables
        .iter()
        .map(|cable| {
            let d = (pos_m + c * cable.attach_m) - (base.pos_m + c_base * cable.attach_m);
            let d_b = c_base.transpose() * d;
            0.5 * (cable.stiffness_n_per_m * d_b * d_b).element_sum()
                + 0.5 * (cable.torsion_stiffness_n_m_per_rad * theta_rel * theta_rel).element_sum()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The load as computed before the anchors were evaluated apart, in one
    /// expression per cable: the same operations on the same operands.
    #[allow(clippy::too_many_arguments)]
    fn as_before(
        p: &Params,
        (c, pos, vel, w): (DMat3, DVec3, DVec3, DVec3),
        base: &BaseMotion,
        c_b: DMat3,
        th: DVec3,
        w_rel: DVec3,
    ) -> (DVec3, DVec3) {
        let (mut f_sum, mut m_sum) = (DVec3::ZERO, DVec3::ZERO);
        for cable in &p.cables {
            let (a, rb) = (cable.attach_m, c_b * cable.attach_m);
            let d = c_b.transpose() * ((pos + c * a) - (base.pos_m + rb));
            let dd = c_b.transpose()
                * ((vel + c * w.cross(a)) - (base.vel_mps + base.omega_radps.cross(rb)));
            let f = c_b * -(cable.stiffness_n_per_m * d + cable.damping_n_s_per_m * dd);
            f_sum += f;
            m_sum += (a - p.com_offset_m).cross(c.transpose() * f);
            let k = cable.torsion_stiffness_n_m_per_rad * th;
            if k != DVec3::ZERO {
                m_sum -= crate::kinematics::rate_matrix_body(th)
                    .transpose()
                    .inverse()
                    * k;
            }
            m_sum -= cable.torsion_damping_n_m_s_per_rad * w_rel;
        }
        (f_sum, m_sum)
    }

    /// Anchors evaluated apart and E⁻ᵀ evaluated once give the bits of the
    /// load computed whole, for moving bases and platforms.
    #[test]
    fn anchored_load_gives_the_bits_of_the_whole_computation() {
        let p = Params::paper();
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut v3 = |scale: f64| {
            let mut one = || {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * scale
            };
            DVec3::new(one(), one(), one())
        };
        for k in 0..2000 {
            let s = if k % 2 == 0 { 1e-3 } else { 1.0 };
            let c = crate::kinematics::attitude_matrix(v3(s));
            let c_b = crate::kinematics::attitude_matrix(v3(s));
            let base = BaseMotion {
                pos_m: v3(s),
                theta_rad: v3(s),
                vel_mps: v3(s),
                omega_radps: v3(s),
                acc_mps2: v3(s),
                alpha_radps2: v3(s),
            };
            let (pos, vel, w, th, w_rel) = (v3(s), v3(s), v3(s), v3(s), v3(s));
            let th = if k % 7 == 0 { DVec3::ZERO } else { th };
            let load = cable_load(&p, c, pos, vel, w, &base, c_b, th, w_rel);
            let (f, m) = as_before(&p, (c, pos, vel, w), &base, c_b, th, w_rel);
            let bits = |v: DVec3| v.to_array().map(f64::to_bits);
            assert_eq!(bits(load.force_inertial_n), bits(f), "force {k}");
            assert_eq!(bits(load.moment_body_n_m), bits(m), "moment {k}");
        }
    }

    #[test]
    fn cable_force_at_small_offset_matches_eq22() {
        let p = Params::paper();
        let x = DVec3::new(1e-4, -2e-4, 3e-4);
        let load = cable_load(
            &p,
            DMat3::IDENTITY,
            x,
            DVec3::ZERO,
            DVec3::ZERO,
            &BaseMotion::default(),
            DMat3::IDENTITY,
            DVec3::ZERO,
            DVec3::ZERO,
        );
        // Two cables of 300 N/m each: −600 N/m · x.
        assert!((load.force_inertial_n + x * 600.0).length() < 1e-12);
    }
}
