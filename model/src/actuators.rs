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
