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
    let mut force = DVec3::ZERO;
    let mut moment_body = DVec3::ZERO;
    for cable in &p.cables {
        let r_on_platform = c * cable.attach_m;
        let r_on_base = c_base * cable.attach_m;
        // L_i of eq. (21): attachment on the platform minus anchor on the base.
        let deformation = (pos_m + r_on_platform) - (base.pos_m + r_on_base);
        let deformation_rate = (vel_mps + c * omega_body.cross(cable.attach_m))
            - (base.vel_mps + base.omega_radps.cross(r_on_base));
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
            let e = crate::kinematics::rate_matrix_body(theta_rel_rad);
            moment_body -= e.transpose().inverse() * k_theta;
        }
        moment_body -= cable.torsion_damping_n_m_s_per_rad * omega_rel_body;
    }
    CableLoad {
        force_inertial_n: force,
        moment_body_n_m: moment_body,
    }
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
