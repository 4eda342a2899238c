//! The passive platform's equations of motion, for the linearisation test.

use glam::{DMat3, DVec3};
use model::cables::{cable_load, BaseMotion};
use model::dynamics::{rigid_body_accelerations, Loads, PlatformState};
use model::kinematics::{attitude_matrix, euler_from_matrix, euler_rates_from_body_rate};
use model::Params;

/// The plant's acceleration function for the linearisation test: generalized
/// acceleration [a_origin; θ̈] of the passive platform (no currents, base at rest)
/// at pose `q` and rate `qd` (θ̇), plus an applied force/moment about the origin.
pub fn passive_acceleration(
    params: &Params,
    q: [f64; 6],
    qd: [f64; 6],
    applied_origin: [f64; 6],
) -> [f64; 6] {
    let setup_theta = DVec3::new(q[3], q[4], q[5]);
    let thd = DVec3::new(qd[3], qd[4], qd[5]);
    let omega_body = model::kinematics::rate_matrix_body(setup_theta) * thd;
    let s = PlatformState {
        pos_m: DVec3::new(q[0], q[1], q[2]),
        theta_rad: setup_theta,
        vel_mps: DVec3::new(qd[0], qd[1], qd[2]),
        omega_body_radps: omega_body,
    };
    let c = attitude_matrix(s.theta_rad);
    let base = BaseMotion::default();
    let cab = cable_load(
        params,
        c,
        s.pos_m,
        s.vel_mps,
        s.omega_body_radps,
        &base,
        DMat3::IDENTITY,
        euler_from_matrix(c),
        s.omega_body_radps,
    );
    // Applied moment about the origin → about the CoM: M_cm = M_o − (C r_c) × F.
    let f_app = DVec3::new(applied_origin[0], applied_origin[1], applied_origin[2]);
    let m_app_o = DVec3::new(applied_origin[3], applied_origin[4], applied_origin[5]);
    let m_app_cm = m_app_o - (c * params.com_offset_m).cross(f_app);
    let loads = Loads {
        force_inertial_n: cab.force_inertial_n + f_app,
        moment_body_n_m: cab.moment_body_n_m + c.transpose() * m_app_cm,
    };
    let (acc, omega_dot) = rigid_body_accelerations(params, c, s.omega_body_radps, &loads);
    // θ̈ = E⁻¹(ω̇ − Ė θ̇): at rest the second term vanishes to first order; keep the
    // exact inverse for the first term.
    let thdd = euler_rates_from_body_rate(s.theta_rad, omega_dot);
    [acc.x, acc.y, acc.z, thdd.x, thdd.y, thdd.z]
}
