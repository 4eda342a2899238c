//! Lorentz actuators: the force vector f_0 (eq. 16), each actuator's force in the
//! inertial frame (eq. 17) and the total force and moment (eq. 19–20), written as
//! one 6×8 effectiveness matrix B with `[F_A; M_A] = B · f_0`.

use glam::{DMat3, DVec3};

use crate::kinematics::actuator_attitude_factor;
use crate::{Mat6x8, Params, N_COILS};

/// Unit force of actuator `a` in the platform frame: `C_a · U_a` of eq. (17)–(18),
/// the pushing direction scaled by the cos factor of eq. (3)–(5) at the
/// platform-to-base attitude `theta_rel_rad`.
#[inline]
pub fn unit_force_body(p: &Params, a: usize, theta_rel_rad: DVec3) -> DVec3 {
    let act = &p.actuators[a];
    act.direction() * actuator_attitude_factor(act.axis, theta_rel_rad)
}

/// The three cos factors of eq. (3)–(5), one per pushing axis, computed once
/// for all eight actuators.
#[inline]
fn cos_factors(theta_rel_rad: DVec3) -> [f64; 3] {
    [
        actuator_attitude_factor(0, theta_rel_rad),
        actuator_attitude_factor(1, theta_rel_rad),
        actuator_attitude_factor(2, theta_rel_rad),
    ]
}

/// The effectiveness matrix of eq. (19)–(20):
/// rows 0–2: `C·[C_1 … C_8]·U` (force in the inertial frame, N per N of f_0),
/// rows 3–5: `C·[R_1C_1 … R_8C_8]·U` (moment about the centre of mass, inertial frame).
/// `c` is the platform attitude matrix C, `theta_rel_rad` the attitude relative to
/// the base that the cos factors of C_a use.
#[inline]
pub fn effectiveness(p: &Params, c: DMat3, theta_rel_rad: DVec3) -> Mat6x8 {
    let mut b = Mat6x8::zeros();
    let cos = cos_factors(theta_rel_rad);
    for a in 0..N_COILS {
        let act = &p.actuators[a];
        let u = act.direction() * cos[act.axis];
        let f = c * u;
        let m = c * p.actuators[a].lever_from_com_m.cross(u);
        for i in 0..3 {
            b[(i, a)] = f[i];
            b[(i + 3, a)] = m[i];
        }
    }
    b
}

/// The position s_a (m) of coil `a` in its magnet gap: its displacement
/// from the magnet's centre along the magnet's axis (the coil's force
/// direction at rest, fixed in the base), exactly from the relative pose:
/// `rel_pos_m` the platform origin in the base frame, `c_rel` the platform
/// attitude relative to the base. To first order n_a·(t + θ × p_a).
#[inline]
pub fn gap_position_m(p: &Params, a: usize, rel_pos_m: DVec3, c_rel: DMat3) -> f64 {
    p.actuators[a]
        .direction()
        .dot(p.coil_displacement_m(a, rel_pos_m, c_rel))
}

/// Coil `a`'s force constant over its value at the centre of the gap at
/// gap position `s_m` (m): `1 + γ_a·s + κ·s²` (exactly 1 for a flat
/// profile, γ = κ = 0).
#[inline]
pub fn force_constant_factor(p: &Params, a: usize, s_m: f64) -> f64 {
    1.0 + (p.force_constant_gradient_per_m[a] + p.force_constant_curvature_per_m2 * s_m) * s_m
}

/// Whether any coil's force constant varies with its position in the gap.
#[inline]
pub fn has_force_constant_profile(p: &Params) -> bool {
    p.force_constant_curvature_per_m2 != 0.0
        || p.force_constant_gradient_per_m.iter().any(|g| *g != 0.0)
}

/// The coil forces f_0 of eq. (16) (N, coil 1…8) for the currents
/// `current_a` (A) at a relative pose (`rel_pos_m`, m, platform origin in
/// the base frame; `c_rel`, platform attitude relative to the base):
/// `f_a = k_a(s_a)·i_a`, `k_a(s) = k_a0·(1 + γ_a·s + κ·s²)` with s_a from
/// [`gap_position_m`]. A flat profile skips the pose and gives `k_a0·i_a`
/// to the bit, as before the profile existed.
#[inline]
pub fn coil_forces(
    p: &Params,
    current_a: &[f64; N_COILS],
    rel_pos_m: DVec3,
    c_rel: DMat3,
) -> [f64; N_COILS] {
    let k0 = &p.coil_force_constant_n_per_a;
    if !has_force_constant_profile(p) {
        return std::array::from_fn(|a| k0[a] * current_a[a]);
    }
    std::array::from_fn(|a| {
        let s = gap_position_m(p, a, rel_pos_m, c_rel);
        k0[a] * force_constant_factor(p, a, s) * current_a[a]
    })
}

/// Total actuator force (N, platform frame) and moment about the centre of mass
/// (N·m, platform frame) for coil forces `f0_n` (eq. 16 order: coil 1…8).
#[inline]
pub fn body_wrench(p: &Params, f0_n: &[f64; N_COILS], theta_rel_rad: DVec3) -> (DVec3, DVec3) {
    let mut force = DVec3::ZERO;
    let mut moment = DVec3::ZERO;
    let cos = cos_factors(theta_rel_rad);
    for (a, f) in f0_n.iter().enumerate() {
        let act = &p.actuators[a];
        let u = act.direction() * (cos[act.axis] * *f);
        force += u;
        moment += p.actuators[a].lever_from_com_m.cross(u);
    }
    (force, moment)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One hand-computed wrench per actuator, at zero attitude, 1 N of coil force.
    /// Force = sign·e_axis; moment = r_Fa × force with r_Fa from Table 1 turned as
    /// DESIGN.md says.
    #[test]
    fn hand_computed_wrench_per_actuator() {
        let p = Params::paper();
        let b = effectiveness(&p, DMat3::IDENTITY, DVec3::ZERO);
        // (Fx, Fy, Fz, Mx, My, Mz) per actuator, computed by hand in metres:
        // r1 = (-0.0774, 0.19129, 0.03291) pushing +x:
        //   M = r × (1,0,0) = (0, rz, -ry) = (0, 0.03291, -0.19129)
        // r2 = (0.0802, 0.19229, 0.03291) pushing +z:
        //   M = r × (0,0,1) = (ry, -rx, 0) = (0.19229, -0.0802, 0)
        // r3 = (0.19129, 0.0774, 0.03291) pushing +y:
        //   M = r × (0,1,0) = (-rz, 0, rx) = (-0.03291, 0, 0.19129)
        // r4 = (0.19229, -0.0802, 0.03291) pushing -z:
        //   M = -(ry, -rx, 0) = (0.0802, 0.19229, 0)
        // r5 = (0.0774, -0.19129, 0.03291) pushing -x:
        //   M = -(0, rz, -ry) = (0, -0.03291, -0.19129)
        // r6 = (-0.0802, -0.19229, 0.03291) pushing +z:
        //   M = (ry, -rx, 0) = (-0.19229, 0.0802, 0)
        // r7 = (-0.19129, -0.0774, 0.03291) pushing -y:
        //   M = -(-rz, 0, rx) = (0.03291, 0, 0.19129)
        // r8 = (-0.19229, 0.0802, 0.03291) pushing -z:
        //   M = -(ry, -rx, 0) = (-0.0802, -0.19229, 0)
        let expected: [[f64; 6]; 8] = [
            [1.0, 0.0, 0.0, 0.0, 0.03291, -0.19129],
            [0.0, 0.0, 1.0, 0.19229, -0.0802, 0.0],
            [0.0, 1.0, 0.0, -0.03291, 0.0, 0.19129],
            [0.0, 0.0, -1.0, 0.0802, 0.19229, 0.0],
            [-1.0, 0.0, 0.0, 0.0, -0.03291, -0.19129],
            [0.0, 0.0, 1.0, -0.19229, 0.0802, 0.0],
            [0.0, -1.0, 0.0, 0.03291, 0.0, 0.19129],
            [0.0, 0.0, -1.0, -0.0802, -0.19229, 0.0],
        ];
        for (a, col) in expected.iter().enumerate() {
            for (i, e) in col.iter().enumerate() {
                assert!(
                    (b[(i, a)] - e).abs() < 1e-12,
                    "actuator {} row {}: {} vs {}",
                    a + 1,
                    i,
                    b[(i, a)],
                    e
                );
            }
        }
        assert_eq!(b.rank(1e-9), 6, "the eight coils must span all six DOF");
    }

    #[test]
    fn cos_factor_reduces_the_pushing_force() {
        let p = Params::paper();
        let th = DVec3::new(0.01, 0.0, 0.0);
        let u1 = unit_force_body(&p, 0, th);
        assert!((u1.x - 0.01f64.cos()).abs() < 1e-15);
        let u3 = unit_force_body(&p, 2, th);
        assert_eq!(u3.y, 1.0, "actuator 3 uses cos θy, which is 1 here");
    }

    /// Coil 2 pushes +z from p = r_F2 + r_c = (0.0902, 0.20229, 0.03491) m
    /// (from the geometric centre). Platform 1 mm up and turned 1 mrad about x:
    /// s_2 = n·(t + C_rel·p − p) with n = +z; C_rel·p − p about x by θ is
    /// (0, p_y(cos θ − 1) − p_z sin θ, p_y sin θ + p_z(cos θ − 1)), so
    /// s_2 = 1e-3 + p_y sin θ + p_z(cos θ − 1). Its force at 1.5 A with
    /// γ_2 = 3 /m, κ = −800 /m²: 20·(1 + 3 s + −800 s²)·1.5 N.
    #[test]
    fn a_coils_force_constant_follows_its_gap_position() {
        let mut p = Params::paper();
        p.force_constant_gradient_per_m = [0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        p.force_constant_curvature_per_m2 = -800.0;
        let th: f64 = 1e-3;
        let c_rel = crate::kinematics::attitude_matrix(DVec3::new(th, 0.0, 0.0));
        let t = DVec3::new(0.0, 0.0, 1e-3);
        let pos = p.actuators[1].position_m;
        assert!((pos - DVec3::new(0.0902, 0.20229, 0.03491)).length() < 1e-15);
        let s2 = 1e-3 + pos.y * th.sin() + pos.z * (th.cos() - 1.0);
        let got = gap_position_m(&p, 1, t, c_rel);
        // C·p − p cancels 0.2 m to 1e-3: rounding of ε·0.2 m.
        assert!((got - s2).abs() < 1e-16, "{got} vs {s2}");
        let mut i = [0.0; N_COILS];
        i[1] = 1.5;
        i[3] = -0.5;
        let f = coil_forces(&p, &i, t, c_rel);
        let want = 20.0 * (1.0 + 3.0 * s2 - 800.0 * s2 * s2) * 1.5;
        assert!(
            (f[1] - want).abs() < 1e-12 * want.abs(),
            "{} vs {want}",
            f[1]
        );
        // Coil 4 pushes −z: moving up takes it −1 mm (and more) into its
        // gap; κ alone acts on it, symmetric in s.
        let s4 = gap_position_m(&p, 3, t, c_rel);
        assert!((s4 + 1e-3).abs() < 2e-4, "{s4}");
        let want4 = 20.0 * (1.0 - 800.0 * s4 * s4) * -0.5;
        assert!((f[3] - want4).abs() < 1e-12 * want4.abs());
        // Coils without current make no force whatever the profile.
        assert_eq!(f[0], 0.0);
    }

    /// A flat profile is the constant force constant to the bit, whatever
    /// the pose.
    #[test]
    fn a_flat_profile_is_the_constant_force_constant() {
        let mut p = Params::paper();
        p.force_constant_gradient_per_m = [0.0; N_COILS];
        p.force_constant_curvature_per_m2 = 0.0;
        let i = [0.3, -1.2, 0.7, 2.0, -0.4, 0.1, 0.9, -1.5];
        let c_rel = crate::kinematics::attitude_matrix(DVec3::new(2e-3, -1e-3, 3e-3));
        let f = coil_forces(&p, &i, DVec3::new(1e-3, -2e-3, 4e-3), c_rel);
        for a in 0..N_COILS {
            assert_eq!(
                f[a].to_bits(),
                (p.coil_force_constant_n_per_a[a] * i[a]).to_bits()
            );
            assert_eq!(force_constant_factor(&p, a, 4e-3), 1.0);
        }
    }

    #[test]
    fn body_wrench_agrees_with_matrix() {
        let p = Params::paper();
        let th = DVec3::new(0.002, -0.001, 0.003);
        let f0 = [0.3, -1.2, 0.7, 2.0, -0.4, 0.1, 0.9, -1.5];
        let (fb, mb) = body_wrench(&p, &f0, th);
        let b = effectiveness(&p, DMat3::IDENTITY, th);
        let w = b * crate::Vec8::from_row_slice(&f0);
        for i in 0..3 {
            assert!((w[i] - fb[i]).abs() < 1e-14);
            assert!((w[i + 3] - mb[i]).abs() < 1e-14);
        }
    }
}
