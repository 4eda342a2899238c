//! The coil drive's back-EMF about rest (`[plant.coil_drive] drive =
//! "circuit"`, `plant::coil_drive`), as 12 more continuous states of the
//! plant block.
//!
//! Per coil, with the reference held and the PI's gains Kp = L/τ, Ki = R/τ,
//! the drive is (module doc of `plant::coil_drive`, e = i_ref − i,
//! ε = v_I − R·i − k_e·w): de/dt = −e/τ − ε/L, dε/dt = −(R/L)·ε − k_e·ẇ. So,
//! unsaturated, i = i_ref/(τs+1) − k_e·H(s)·w with
//! H(s) = τs/((τs+1)(Ls+R)): the lag the tick map already has, and a
//! back-EMF term that vanishes at DC (the PI integrates the back-EMF out) and
//! acts above the current loop's corner. The coil velocities at rest are
//! w = B_oᵀ·q̇ (B_o: the unit-force effectiveness about the origin, the
//! geometry of `plant::coil_velocities_mps`), and the coils' wrench about
//! the origin is B_o·K·i, so the back-EMF adds −H(s)·D_e·q̇ to the plant's
//! wrench, D_e = B_o·diag(k_a·k_e,a)·B_oᵀ (k_e,a = k_a as built).
//!
//! A realisation without a derivative of q̇, per DOF: with u = D_e·q̇,
//! η̇ = −(R/L)·(η − u) and ż = −z/τ + (η − u)/L, z being the back-EMF's
//! wrench and η = B_o·K·(v_I − R·i) the integrators' voltage beyond R·i,
//! weighted as the wrench is (N·Ω). Then z = −H(s)·u.
//!
//! Left out, as they do not act about rest: the DAC's quantisation (a
//! step of 23 µA at 18 bits, a dead zone of ±½ step about any command) and
//! the ±V_s rail.

use model::{Mat6, Params, N_COILS};
use nalgebra::DMatrix;
use plant::coil_drive::{CoilDriveFile, DriveKind};

/// The back-EMF states per DOF (η, z).
pub(super) const STATES_PER_DOF: usize = 2;

/// What the linear model takes of a circuit drive.
#[derive(Debug, Clone, PartialEq)]
pub struct CoilCircuit {
    /// Coil inductance L (H).
    pub inductance_h: f64,
    /// Coil resistance R (Ω).
    pub resistance_ohm: f64,
    /// D_e = B_o·diag(k_a·k_e,a)·B_oᵀ (N·V·s/(A·m) = N·s·Ω/m per DOF, mixed
    /// units across translations and rotations): the back-EMF's wrench per
    /// relative velocity q̇, before the filter H(s).
    pub d_e: Mat6,
}

impl CoilCircuit {
    /// The circuit of plant `truth` driven as `file` says; `None` for the lag.
    pub fn new(truth: &Params, file: &CoilDriveFile) -> Option<Self> {
        if file.drive != DriveKind::Circuit {
            return None;
        }
        let b = unit_effectiveness_about_origin(truth);
        let mut weighted = b;
        for a in 0..N_COILS {
            // k_e,a = k_a: a Lorentz actuator's back-EMF constant (V·s/m) is
            // its force constant (N/A), which the plant passes to the drive.
            let k = truth.coil_force_constant_n_per_a[a];
            weighted.column_mut(a).scale_mut(k * k);
        }
        Some(CoilCircuit {
            inductance_h: file.inductance_h,
            resistance_ohm: file.resistance_ohm,
            d_e: weighted * b.transpose(),
        })
    }

    /// The continuous block of the back-EMF states [η; z] (12, DOF-major:
    /// η of DOF i at 2i, z at 2i + 1) against themselves, and against q̇:
    /// ẋ = A·x + B·q̇, with closed-loop time constant `tau_s` (s).
    pub(super) fn continuous(&self, tau_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = 6 * STATES_PER_DOF;
        let (l, r) = (self.inductance_h, self.resistance_ohm);
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = DMatrix::<f64>::zeros(n, 6);
        for i in 0..6 {
            let (eta, z) = (STATES_PER_DOF * i, STATES_PER_DOF * i + 1);
            a[(eta, eta)] = -r / l;
            a[(z, eta)] = 1.0 / l;
            a[(z, z)] = -1.0 / tau_s;
            for j in 0..6 {
                b[(eta, j)] = r / l * self.d_e[(i, j)];
                b[(z, j)] = -self.d_e[(i, j)] / l;
            }
        }
        (a, b)
    }

    /// Index of DOF `i`'s back-EMF wrench z in the block.
    pub(super) fn wrench_index(i: usize) -> usize {
        STATES_PER_DOF * i + 1
    }
}

/// B_o: per coil, the unit force and its moment about the platform's origin
/// (the point whose pose q is) at rest, 6×8.
pub fn unit_effectiveness_about_origin(p: &Params) -> model::Mat6x8 {
    let mut b = model::Mat6x8::zeros();
    for (a, act) in p.actuators.iter().enumerate() {
        let u = act.direction();
        let m = act.position_m.cross(u);
        for i in 0..3 {
            b[(i, a)] = u[i];
            b[(3 + i, a)] = m[i];
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DVec3};
    use plant::coil_drive::CoilDrive;

    fn circuit() -> CoilDriveFile {
        CoilDriveFile {
            drive: DriveKind::Circuit,
            dac_bits: 0,
            ..CoilDriveFile::default()
        }
    }

    /// B_oᵀ·q̇ is the plant's coil velocity at rest, and B_o is the wrench
    /// about the origin the plant applies per unit coil force.
    #[test]
    fn the_linear_geometry_is_the_plants() {
        let p = Params::paper();
        let b = unit_effectiveness_about_origin(&p);
        let (v, om) = (
            DVec3::new(0.01, -0.02, 0.005),
            DVec3::new(0.03, 0.01, -0.02),
        );
        let w = plant::coil_velocities_mps(&p, DMat3::IDENTITY, DVec3::ZERO, v, om);
        let qd = model::Vec6::new(v.x, v.y, v.z, om.x, om.y, om.z);
        let w_lin = b.transpose() * qd;
        for a in 0..N_COILS {
            assert!((w[a] - w_lin[a]).abs() < 1e-16, "coil {a}");
        }
        let f0 = [0.3, -1.2, 0.7, 2.0, -0.4, 0.1, 0.9, -1.5];
        let (force, m_com) = model::actuators::body_wrench(&p, &f0, DVec3::ZERO);
        let m_o = m_com + p.com_offset_m.cross(force);
        let wrench = b * model::Vec8::from_row_slice(&f0);
        let want = [force.x, force.y, force.z, m_o.x, m_o.y, m_o.z];
        for i in 0..6 {
            assert!((wrench[i] - want[i]).abs() < 1e-15, "row {i}");
        }
    }

    /// The linear block against the drive itself: a relative velocity q̇
    /// held from t = 0 (each coil's w = B_oᵀ·q̇, k_e = k as built, coils with
    /// force constants 20·(0.9 … 1.25) N/A so that the k² weighting shows),
    /// the block discretised over a tick and stepped, against
    /// `CoilDrive::advance_tick` over the same ticks, its currents mapped to
    /// the wrench B_o·K·i. Both are exact solutions of the same linear
    /// equations, so they agree to rounding (asked: 1e-9 of the peak; a
    /// wrong sign, factor or time constant is off by its whole size); L/R = τ
    /// (the defaults) and L/R = 3.5·τ.
    #[test]
    fn the_back_emf_states_follow_the_drive() {
        let mut p = Params::paper();
        for (a, k) in p.coil_force_constant_n_per_a.iter_mut().enumerate() {
            *k *= 0.9 + 0.05 * a as f64;
        }
        let (tau, dt) = (p.amplifier_time_constant_s, 2e-4);
        let qd = model::Vec6::new(0.002, -0.001, 0.0015, 0.004, -0.003, 0.002);
        for inductance_h in [2e-3, 7e-3] {
            let file = CoilDriveFile {
                inductance_h,
                ..circuit()
            };
            let lin = CoilCircuit::new(&p, &file).expect("a circuit");
            let (a, b) = lin.continuous(tau);
            let (phi, gamma) = super::super::zoh(&a, &b, dt);
            let qdv = nalgebra::DVector::from_iterator(6, qd.iter().copied());
            let mut x = nalgebra::DVector::<f64>::zeros(12);
            let mut drive = CoilDrive::new(&file, tau, p.current_limit_a, dt, 1).unwrap();
            let mut out = [[0.0; N_COILS]; 3];
            let bo = unit_effectiveness_about_origin(&p);
            let w_v = bo.transpose() * qd;
            let w: [f64; N_COILS] = std::array::from_fn(|a| w_v[a]);
            let (mut peak, mut worst) = (0.0f64, 0.0f64);
            for _ in 0..50 {
                x = &phi * &x + &gamma * &qdv;
                drive
                    .advance_tick(
                        &[0.0; N_COILS],
                        &p.coil_force_constant_n_per_a,
                        &w,
                        &mut out,
                    )
                    .unwrap();
                let i = drive.currents_a();
                let ki = model::Vec8::from_fn(|a, _| p.coil_force_constant_n_per_a[a] * i[a]);
                let z_drive = bo * ki;
                for d in 0..6 {
                    let z_lin = x[CoilCircuit::wrench_index(d)];
                    peak = peak.max(z_drive[d].abs());
                    worst = worst.max((z_lin - z_drive[d]).abs());
                }
            }
            assert!(peak > 1e-3, "{peak}");
            assert!(worst < 1e-9 * peak, "L = {inductance_h}: {worst} vs {peak}");
        }
    }

    #[test]
    fn the_lag_has_no_circuit() {
        assert!(CoilCircuit::new(&Params::paper(), &CoilDriveFile::default()).is_none());
    }
}
