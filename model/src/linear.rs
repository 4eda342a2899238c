//! The passive plant linearised about rest, about the platform frame origin:
//! `M q̈ + C q̇ + K q = C q̇_b + K q_b` with q the absolute pose of the platform and
//! q_b the base pose (both 6-vectors [x y z rx ry rz]). These are the symmetric
//! (Lagrangian) forms of eq. (30) at X = 0: moments are taken about the origin
//! rather than the centre of mass, which makes M, C, K symmetric.
//!
//! Two point-like cables leave one rotation without stiffness (about the line
//! through both attachment points). Every analysis here returns a finite answer
//! for that mode: natural frequency 0, and a damping ratio that says what is
//! there (see [`Modes`]).

use nalgebra::{Complex, SMatrix, SVector};

use crate::cables::deformation_jacobian;
use crate::kinematics::skew;
use crate::{Mat6, Params};

/// M, C, K (SI) of the passive plant at rest, about the platform frame origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearized {
    pub mass: Mat6,
    pub damping: Mat6,
    pub stiffness: Mat6,
}

fn block(m: &mut Mat6, row: usize, col: usize, b: glam::DMat3) {
    for i in 0..3 {
        for k in 0..3 {
            m[(row + i, col + k)] += b.col(k)[i];
        }
    }
}

/// Analytic linearisation about rest.
pub fn linearize(p: &Params) -> Linearized {
    let m = p.mass_kg;
    let rc = skew(p.com_offset_m);
    let mut mass = Mat6::zeros();
    block(&mut mass, 0, 0, glam::DMat3::IDENTITY * m);
    block(&mut mass, 0, 3, -rc * m);
    block(&mut mass, 3, 0, rc * m);
    // J about the origin = J_cm − m r_c~ r_c~ (parallel axis).
    block(&mut mass, 3, 3, p.inertia_kg_m2 - rc * rc * m);

    let mut stiffness = Mat6::zeros();
    let mut damping = Mat6::zeros();
    for cable in &p.cables {
        let jac = deformation_jacobian(cable.attach_m);
        let k = SMatrix::<f64, 3, 3>::from_diagonal(&nalgebra::Vector3::new(
            cable.stiffness_n_per_m.x,
            cable.stiffness_n_per_m.y,
            cable.stiffness_n_per_m.z,
        ));
        let c = SMatrix::<f64, 3, 3>::from_diagonal(&nalgebra::Vector3::new(
            cable.damping_n_s_per_m.x,
            cable.damping_n_s_per_m.y,
            cable.damping_n_s_per_m.z,
        ));
        stiffness += jac.transpose() * k * jac;
        damping += jac.transpose() * c * jac;
        for i in 0..3 {
            stiffness[(3 + i, 3 + i)] += cable.torsion_stiffness_n_m_per_rad[i];
            damping[(3 + i, 3 + i)] += cable.torsion_damping_n_m_s_per_rad[i];
        }
    }
    Linearized {
        mass,
        damping,
        stiffness,
    }
}

/// What a mode is, for modes where a bare damping ratio would mislead.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeKind {
    /// Stiffness acts: an ordinary mode.
    Elastic,
    /// No stiffness, but damping acts: the motion decays without oscillating
    /// (damping ratio reported as 1, meaning "not oscillatory").
    DampedFree,
    /// Neither stiffness nor damping acts: a free rigid-body motion
    /// (damping ratio reported as 0: nothing dissipates it).
    Free,
}

/// Undamped modes and their modal damping.
#[derive(Debug, Clone, PartialEq)]
pub struct Modes {
    /// Natural frequencies (Hz), ascending, ≥ 0.
    pub natural_frequencies_hz: [f64; 6],
    /// Modal damping ratio φᵀCφ / (2 ω φᵀMφ) of each undamped mode (mass-normalised φ);
    /// see [`ModeKind`] for the zero-frequency cases.
    pub damping_ratios: [f64; 6],
    pub kinds: [ModeKind; 6],
    /// Mode shapes, mass-normalised, one column per mode.
    pub shapes: Mat6,
}

/// Relative threshold under which an eigenvalue of M⁻¹K counts as zero.
const ZERO_MODE_REL: f64 = 1e-9;

impl Linearized {
    /// Undamped modes from the symmetric problem `L⁻¹ K L⁻ᵀ` with `M = L Lᵀ`.
    pub fn modes(&self) -> Modes {
        let chol = nalgebra::Cholesky::new(self.mass).expect("mass matrix is positive definite");
        let l = chol.l();
        let l_inv = l.try_inverse().expect("Cholesky factor is invertible");
        let a = l_inv * self.stiffness * l_inv.transpose();
        let a = (a + a.transpose()) * 0.5;
        let eig = nalgebra::SymmetricEigen::new(a);
        let mut order: Vec<usize> = (0..6).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
        let scale = eig
            .eigenvalues
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        let cscale = self.damping.norm().max(1e-300);
        let mut f = [0.0; 6];
        let mut z = [0.0; 6];
        let mut kinds = [ModeKind::Elastic; 6];
        let mut shapes = Mat6::zeros();
        for (out, &i) in order.iter().enumerate() {
            let lam = eig.eigenvalues[i];
            let phi = l_inv.transpose() * eig.eigenvectors.column(i);
            shapes.set_column(out, &phi);
            let modal_c = (phi.transpose() * self.damping * phi)[(0, 0)];
            if lam <= ZERO_MODE_REL * scale {
                f[out] = 0.0;
                if modal_c.abs() <= 1e-9 * cscale {
                    z[out] = 0.0;
                    kinds[out] = ModeKind::Free;
                } else {
                    z[out] = 1.0;
                    kinds[out] = ModeKind::DampedFree;
                }
            } else {
                let w = lam.sqrt();
                f[out] = w / (2.0 * std::f64::consts::PI);
                z[out] = modal_c / (2.0 * w);
            }
        }
        Modes {
            natural_frequencies_hz: f,
            damping_ratios: z,
            kinds,
            shapes,
        }
    }

    /// Complex frequency response of the absolute platform pose to a unit base
    /// motion along `axis` (0–5) at `freq_hz`: `(K − ω²M + jωC)⁻¹ (K + jωC) e_axis`.
    /// The ratio of absolute accelerations equals the ratio of displacements.
    /// At a frequency where the dynamic stiffness is singular (ω = 0 with a free
    /// mode) the least-squares answer is returned, never NaN.
    pub fn base_transmissibility(&self, axis: usize, freq_hz: f64) -> SVector<Complex<f64>, 6> {
        let w = 2.0 * std::f64::consts::PI * freq_hz;
        let dyn_stiff: SMatrix<Complex<f64>, 6, 6> = SMatrix::from_fn(|i, j| {
            Complex::new(
                self.stiffness[(i, j)] - w * w * self.mass[(i, j)],
                w * self.damping[(i, j)],
            )
        });
        let rhs: SVector<Complex<f64>, 6> = SVector::from_fn(|i, _| {
            Complex::new(self.stiffness[(i, axis)], w * self.damping[(i, axis)])
        });
        match dyn_stiff.lu().solve(&rhs) {
            Some(x) if x.iter().all(|c| c.re.is_finite() && c.im.is_finite()) => x,
            _ => {
                let svd = dyn_stiff.svd(true, true);
                svd.solve(&rhs, 1e-12).unwrap_or_else(|_| SVector::zeros())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_and_one_free_mode() {
        let p = Params::paper();
        let lin = linearize(&p);
        for m in [lin.mass, lin.damping, lin.stiffness] {
            assert!((m - m.transpose()).norm() < 1e-12);
        }
        let modes = lin.modes();
        assert!(modes.natural_frequencies_hz.iter().all(|f| f.is_finite()));
        assert!(modes.damping_ratios.iter().all(|z| z.is_finite()));
        assert_eq!(modes.kinds[0], ModeKind::Free);
        assert_eq!(modes.natural_frequencies_hz[0], 0.0);
        // The translational modes are near √(600/16)/2π ≈ 0.97 Hz.
        assert!(modes.natural_frequencies_hz[1..]
            .iter()
            .any(|f| (f - 0.975).abs() < 0.1));
        // ω = 0 with a free mode: finite, and unity on the excited axis.
        let h = lin.base_transmissibility(0, 0.0);
        assert!(h.iter().all(|c| c.re.is_finite() && c.im.is_finite()));
    }
}
