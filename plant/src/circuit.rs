//! `[plant.coil_drive] drive = "circuit"` in the plant: the coil drives of
//! [`crate::coil_drive`] in place of the exact lag, fed with each coil's
//! back-EMF, and the velocity that back-EMF is made of.

use glam::{DMat3, DVec3};
use model::cables::BaseMotion;
use model::dynamics::PlatformState;
use model::kinematics::{attitude_matrix, euler_from_matrix};
use model::{Params, N_COILS};

use crate::coil_drive::{CoilDrive, CoilDriveFile, DriveError, DriveKind};
use crate::PlantSetup;

/// The eight drives and the currents of their last tick at the plant's RK4
/// stage times, kept in the plant so that a tick allocates nothing.
#[derive(Debug, Clone)]
pub(crate) struct CircuitDrive {
    drive: CoilDrive,
    /// k_e per coil (V·s/m): the force constant as built (N/A), the same
    /// number in SI for a Lorentz actuator, so that the power the coils put
    /// into the motion, f·w, is what the back-EMF takes from the circuit,
    /// k_e·w·i.
    back_emf_v_per_mps: [f64; N_COILS],
    /// Currents (A) at u_j = j·dt/(2n), j = 0..=2n, of the last tick.
    stages: Vec<[f64; N_COILS]>,
}

impl CircuitDrive {
    /// The drives `setup` asks for at a tick of `dt_s` (s): none for the lag.
    /// Boxed so that a lag plant keeps its size.
    pub(crate) fn for_setup(
        setup: &PlantSetup,
        dt_s: f64,
    ) -> Result<Option<Box<Self>>, DriveError> {
        if setup.coil_drive.drive == DriveKind::Lag {
            return Ok(None);
        }
        let drive = Self::new(
            &setup.coil_drive,
            &setup.params,
            dt_s,
            setup.substeps,
            &setup.initial_current_a,
        )?;
        Ok(Some(Box::new(drive)))
    }

    /// The drives of plant `p` at a control tick of `dt_s` (s) with `substeps`
    /// RK4 sub-steps, started in equilibrium at the currents `initial_a` (A):
    /// the bias a ground run starts levitated on must not start a transient.
    pub(crate) fn new(
        file: &CoilDriveFile,
        p: &Params,
        dt_s: f64,
        substeps: u32,
        initial_a: &[f64; N_COILS],
    ) -> Result<Self, DriveError> {
        let mut drive = CoilDrive::new(
            file,
            p.amplifier_time_constant_s,
            p.current_limit_a,
            dt_s,
            substeps,
        )?;
        drive.set_currents_a(initial_a);
        let stages = vec![drive.currents_a(); drive.stage_points()];
        Ok(CircuitDrive {
            drive,
            back_emf_v_per_mps: p.coil_force_constant_n_per_a,
            stages,
        })
    }

    /// Advance one tick with the acting command `cmd_a` (A) and the coil
    /// velocities `w_mps` (m/s) held over it, each coil's back-EMF constant
    /// scaled by `gap_factor` (its force constant's factor `1 + γ·s + κ·s²`
    /// where the coil sits in its gap; `None` for a flat profile, the
    /// constant to the bit); the currents at the stage times are then in
    /// [`Self::stage`].
    pub(crate) fn advance(
        &mut self,
        cmd_a: &[f64; N_COILS],
        w_mps: &[f64; N_COILS],
        gap_factor: Option<&[f64; N_COILS]>,
    ) {
        let k_e = match gap_factor {
            None => self.back_emf_v_per_mps,
            Some(f) => std::array::from_fn(|a| self.back_emf_v_per_mps[a] * f[a]),
        };
        let ok = self
            .drive
            .advance_tick(cmd_a, &k_e, w_mps, &mut self.stages)
            .is_ok();
        // The buffer was sized by the drive itself: the one error it reports
        // cannot happen.
        debug_assert!(ok, "the stage buffer holds the drive's stage points");
    }

    /// The currents (A) at stage point `j` (u = j·dt/(2n)) of the last tick.
    #[inline]
    pub(crate) fn stage(&self, j: usize) -> [f64; N_COILS] {
        self.stages[j]
    }

    /// The currents (A) at the end of the last tick.
    pub(crate) fn currents_a(&self) -> [f64; N_COILS] {
        self.drive.currents_a()
    }
}

impl crate::Plant {
    /// Advance the coil drives over the tick starting at `t0` (s) with the
    /// acting command `cmd_a` (A; the drive's DAC clamps and quantises it),
    /// each coil's back-EMF from its velocity at the tick's start, held over
    /// the tick (`coil_drive`: it changes by well under 1 mm/s in a tick).
    pub(crate) fn advance_circuit(&mut self, t0: f64, cmd_a: &[f64; N_COILS]) {
        let env = match self.env_end {
            Some((t, env)) if t == t0 => env,
            _ => self.surroundings(t0),
        };
        let p = &self.params;
        let w = coil_velocities_of(p, &self.state, &env.base, env.c_base);
        // The back-EMF constant is the force constant, so it follows the
        // coil's place in its gap as the force does (held over the tick, as
        // the velocity is): the power balance f·w = k_e·w·i holds.
        let gap_factor = model::actuators::has_force_constant_profile(p).then(|| {
            let c_b = env.c_base;
            let c_rel = c_b.transpose() * attitude_matrix(self.state.theta_rad);
            let r_rel = c_b.transpose() * (self.state.pos_m - env.base.pos_m);
            std::array::from_fn(|a| {
                let s = model::actuators::gap_position_m(p, a, r_rel, c_rel);
                model::actuators::force_constant_factor(p, a, s)
            })
        });
        if let Some(circuit) = self.circuit.as_mut() {
            circuit.advance(cmd_a, &w, gap_factor.as_ref());
        }
    }
}

/// [`coil_velocities_mps`] of the platform in state `s` (absolute, as the
/// plant integrates it) over a base moving as `base` with attitude `c_b`.
pub(crate) fn coil_velocities_of(
    p: &Params,
    s: &PlatformState,
    base: &BaseMotion,
    c_b: DMat3,
) -> [f64; N_COILS] {
    let c = attitude_matrix(s.theta_rad);
    let c_rel = c_b.transpose() * c;
    let omega_bb = c_b.transpose() * base.omega_radps;
    let r_rel = c_b.transpose() * (s.pos_m - base.pos_m);
    // ṙ_rel in the base frame, which turns at ω_b.
    let rel_vel = c_b.transpose() * (s.vel_mps - base.vel_mps) - omega_bb.cross(r_rel);
    let omega_rel = s.omega_body_radps - c.transpose() * base.omega_radps;
    coil_velocities_mps(p, c_rel, euler_from_matrix(c_rel), rel_vel, omega_rel)
}

/// Each coil's velocity w (m/s) along its force axis relative to its magnet,
/// the velocity its back-EMF k_e·w is made of.
///
/// The coil sits at `position_m` on the platform, its magnet on the base.
/// `c_rel` (platform → base) and `theta_rel_rad` are the platform's attitude
/// relative to the base, `rel_vel_base_mps` the velocity of the platform's
/// origin relative to the base in base coordinates (the time derivative of
/// the relative position r_rel, taken in the base frame) and
/// `omega_rel_body_radps` the platform's angular velocity relative to the
/// base in platform coordinates. The coil's velocity relative to the base is
/// then ṙ_rel + C_rel·(ω_rel × p_a), and w is its component along the force
/// the coil makes, C_rel·u_a with u_a of [`model::actuators::unit_force_body`]
/// (cos factor included): the same geometry as the Lorentz force, so Σ f_a·w_a
/// is the power the coils put into the relative motion.
pub fn coil_velocities_mps(
    p: &Params,
    c_rel: DMat3,
    theta_rel_rad: DVec3,
    rel_vel_base_mps: DVec3,
    omega_rel_body_radps: DVec3,
) -> [f64; N_COILS] {
    // In platform coordinates: C_relᵀ·ṙ_rel + ω_rel × p_a.
    let v_origin = c_rel.transpose() * rel_vel_base_mps;
    std::array::from_fn(|a| {
        let v = v_origin + omega_rel_body_radps.cross(p.actuators[a].position_m);
        model::actuators::unit_force_body(p, a, theta_rel_rad).dot(v)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::kinematics::EulerTrig;

    /// A platform and a base both moving and turning, at a tilted attitude:
    /// w of every coil is the finite difference of its displacement from its
    /// magnet (`Params::coil_displacement_m`, the gap the plant reports),
    /// projected on its force axis. Central differences over ±h, h = 1e-5 s:
    /// the error is O(h²·|d³x/dt³|), far below the 1e-9 m/s asked.
    #[test]
    fn the_coil_velocity_is_the_rate_of_its_displacement() {
        let p = Params::paper();
        let (pos0, vel) = (
            DVec3::new(1e-3, -2e-3, 0.5e-3),
            DVec3::new(0.02, -0.01, 0.03),
        );
        let (th0, thd) = (DVec3::new(0.02, -0.015, 0.03), DVec3::new(0.3, -0.2, 0.25));
        let (bpos0, bvel) = (DVec3::new(0.1, 0.2, -0.3), DVec3::new(-0.04, 0.05, 0.01));
        let (bth0, bthd) = (DVec3::new(-0.01, 0.02, 0.015), DVec3::new(-0.1, 0.15, 0.2));
        // Relative pose at time t, every angle and position moving linearly.
        let rel = |t: f64| {
            let c = attitude_matrix(th0 + thd * t);
            let c_b = attitude_matrix(bth0 + bthd * t);
            let r_rel = c_b.transpose() * (pos0 + vel * t - bpos0 - bvel * t);
            (r_rel, c_b.transpose() * c)
        };
        // The plant's state and base motion at t = 0, as it integrates them.
        let s = PlatformState {
            pos_m: pos0,
            theta_rad: th0,
            vel_mps: vel,
            omega_body_radps: EulerTrig::new(th0).rate_matrix_body() * thd,
        };
        let base = BaseMotion {
            pos_m: bpos0,
            theta_rad: bth0,
            vel_mps: bvel,
            omega_radps: EulerTrig::new(bth0).rate_matrix_inertial() * bthd,
            acc_mps2: DVec3::ZERO,
            alpha_radps2: DVec3::ZERO,
        };
        let w = coil_velocities_of(&p, &s, &base, attitude_matrix(bth0));
        let (_, c_rel) = rel(0.0);
        let theta_rel = euler_from_matrix(c_rel);
        let h = 1e-5;
        let (rp, cp) = rel(h);
        let (rm, cm) = rel(-h);
        for (a, w_a) in w.iter().enumerate() {
            let rate =
                (p.coil_displacement_m(a, rp, cp) - p.coil_displacement_m(a, rm, cm)) / (2.0 * h);
            let axis = c_rel * model::actuators::unit_force_body(&p, a, theta_rel);
            let fd = axis.dot(rate);
            assert!((w_a - fd).abs() < 1e-9, "coil {a}: {w_a} vs {fd} m/s");
            assert!(fd.abs() > 1e-3, "coil {a} moves: {fd} m/s");
        }
    }

    /// Power conjugacy: at rest attitude the velocities are B_unitᵀ·q̇ with
    /// B_unit the unit-force effectiveness about the origin, so Σ f_a·w_a is
    /// the wrench about the origin times q̇, whatever the forces.
    #[test]
    fn the_coil_velocities_are_power_conjugate_to_the_wrench() {
        let p = Params::paper();
        let v = DVec3::new(0.01, -0.02, 0.005);
        let om = DVec3::new(0.03, 0.01, -0.02);
        let w = coil_velocities_mps(&p, DMat3::IDENTITY, DVec3::ZERO, v, om);
        let f0 = [0.3, -1.2, 0.7, 2.0, -0.4, 0.1, 0.9, -1.5];
        let (force, moment_com) = model::actuators::body_wrench(&p, &f0, DVec3::ZERO);
        let moment_origin = moment_com + p.com_offset_m.cross(force);
        let power_coils: f64 = f0.iter().zip(&w).map(|(f, w)| f * w).sum();
        let power_wrench = force.dot(v) + moment_origin.dot(om);
        assert!(
            (power_coils - power_wrench).abs() < 1e-15,
            "{power_coils} vs {power_wrench} W"
        );
        assert!(power_wrench.abs() > 1e-3);
    }
}
