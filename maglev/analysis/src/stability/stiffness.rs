//! Stiffnesses the ground adds to the plant about rest, for the tick map:
//! the carried weight turned with the platform's attitude, and the force
//! constant's gradient where the bias currents flow. Both are coil forces,
//! so the tick map puts them in the plant's K, where the modelled
//! accelerometers feel them as the real ones do. What this module must
//! never do: depend on anything but the parameters (no loop state).

use model::{Mat6, Params, Vec6, N_COILS};

use super::coil::unit_effectiveness_about_origin;

/// Ground mode: the wrench about the origin per true pose q (N/m, N, N·m)
/// of the bias currents' weight force W, through the centre of mass r_c,
/// turned with the platform's attitude θ: F = W·(θ_y, −θ_x, 0) (θ × ẑ W),
/// and its moment r_c × F. Gravity itself, at the same point, adds the
/// moment (θ × r_c) × (−W ẑ), which the weight force's own turn of the
/// lever cancels to first order when the trim makes W the true weight.
pub(super) fn weight_stiffness(weight_n: f64, com_m: glam::DVec3) -> Mat6 {
    let mut g = Mat6::zeros();
    // F_x = W θ_y, F_y = −W θ_x.
    g[(0, 4)] = weight_n;
    g[(1, 3)] = -weight_n;
    // r_c × F with F_z = 0.
    let (rx, ry, rz) = (com_m.x, com_m.y, com_m.z);
    g[(3, 3)] = rz * weight_n;
    g[(4, 4)] = rz * weight_n;
    g[(5, 3)] = -rx * weight_n;
    g[(5, 4)] = -ry * weight_n;
    g
}

/// The coil currents at rest (A): those the nominal allocator solves to
/// carry the weight `weight_n` (N, along +z about the nominal centre of
/// mass, all coils working: its minimum-norm solve `B_n⁺`, divided by each
/// coil's nominal force constant); zero in orbit.
pub(super) fn rest_currents_a(nominal: &Params, weight_n: f64) -> [f64; N_COILS] {
    if weight_n == 0.0 {
        return [0.0; N_COILS];
    }
    use glam::{DMat3, DVec3};
    let b = model::actuators::effectiveness(nominal, DMat3::IDENTITY, DVec3::ZERO);
    let f = b.transpose()
        * (b * b.transpose())
            .try_inverse()
            .unwrap_or_else(Mat6::zeros)
        * Vec6::new(0.0, 0.0, weight_n, 0.0, 0.0, 0.0);
    std::array::from_fn(|a| f[a] / nominal.coil_force_constant_n_per_a[a])
}

/// The stiffness (wrench about the origin per pose q: N/m, N, N·m/m,
/// N·m/rad) of the force constant's gradient with position where the coils
/// carry the currents `rest_current_a` (A) at rest: coil a's force
/// k_a(s)·i0_a changes by k_a0·γ_a·i0_a·s_a, s_a = b_aᵀ·q its place in its
/// gap (b_a its unit force and moment about the origin, as built), so
/// `dW/dq = Σ_a b_a·(k_a0·γ_a·i0_a)·b_aᵀ`. Symmetric; a positive
/// k·γ·i0 pulls the coil further the way it moved, a negative spring. The
/// curvature κ acts at second order only.
pub(super) fn gradient_stiffness(truth: &Params, rest_current_a: &[f64; N_COILS]) -> Mat6 {
    let b = unit_effectiveness_about_origin(truth);
    let mut g = Mat6::zeros();
    for a in 0..N_COILS {
        let k = truth.coil_force_constant_n_per_a[a]
            * truth.force_constant_gradient_per_m[a]
            * rest_current_a[a];
        if k != 0.0 {
            let col = b.column(a);
            g += col * col.transpose() * k;
        }
    }
    g
}
