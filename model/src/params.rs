//! Physical parameters: Table 1 and section 4 of the paper plus the documented
//! assumptions of `docs/model.md`, read from the `[platform]`, `[actuators]`,
//! `[cables]` and `[environment]` tables of `config/paper.toml` in the paper's
//! units (mm, kg·mm²) and converted to SI once, on load.

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::N_COILS;

const MM: f64 = 1e-3;
const KG_MM2: f64 = 1e-6;

/// The physics tables of `config/paper.toml`, in the units the file uses.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParamsFile {
    pub platform: PlatformFile,
    pub actuators: ActuatorsFile,
    pub cables: CablesFile,
    pub environment: EnvironmentFile,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlatformFile {
    /// m (kg), Table 1.
    pub mass_kg: f64,
    /// r_c (mm), platform frame, from the geometric centre. Table 1.
    pub com_offset_mm: [f64; 3],
    /// J (kg·mm²) about the centre of mass, platform axes, rows. Table 1.
    pub inertia_kg_mm2: [[f64; 3]; 3],
    /// r_d (mm): where the direct disturbance f_d acts. Table 1.
    pub disturbance_point_mm: [f64; 3],
}

fn unit_scales() -> [f64; N_COILS] {
    [1.0; N_COILS]
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn all_zero(v: &[f64; N_COILS]) -> bool {
    v.iter().all(|x| *x == 0.0)
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActuatorsFile {
    /// r_F1M (mm): actuator 1 from the centre of mass. Table 1.
    pub r_f1m_mm: [f64; 3],
    /// r_F2M (mm): actuator 2 from the centre of mass. Table 1.
    pub r_f2m_mm: [f64; 3],
    /// Coil force constant (N/A).
    pub force_constant_n_per_a: f64,
    /// Each coil's force constant as a fraction of `force_constant_n_per_a`
    /// (1 = the nominal; 1.05 = 5 % stronger), coils 1–8. All ones when not
    /// given: a `[truth]` sets a built platform's spread here.
    #[serde(default = "unit_scales")]
    pub force_constant_scale: [f64; N_COILS],
    /// Each coil's linear gradient γ_a (1/m) of its force constant with its
    /// position s_a in its magnet gap, coils 1–8: the plant's coil makes
    /// `k_a(s) = k_a0·(1 + γ_a·s + κ·s²)` (κ below), s_a (m) the coil's
    /// displacement from its magnet's centre along its own force axis. A coil
    /// assembled off the centre of a symmetric field profile sees a local
    /// gradient 2·κ·(offset). The plant alone uses it: the allocator and the
    /// controllers are linear about the centre and do not compensate it.
    /// Zero when not given, and then left out when written, so files and
    /// recordings made before it load, replay and serialise as before.
    #[serde(default, skip_serializing_if = "all_zero")]
    pub force_constant_gradient_per_m: [f64; N_COILS],
    /// κ (1/m²): the curvature of every coil's force constant with its
    /// position s in the gap (`force_constant_gradient_per_m`). An overhung
    /// coil's field falls off symmetrically about the centre, so κ < 0;
    /// −800 is 2 % less force at ±5 mm. Zero (a flat profile) when not
    /// given, and then left out when written.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub force_constant_curvature_per_m2: f64,
    /// Current limit of every coil amplifier (A), symmetric.
    pub current_limit_a: f64,
    /// First-order lag of the current amplifier (s).
    pub amplifier_time_constant_s: f64,
    /// Mechanical clearance at every coil along x, y, z (mm), symmetric.
    pub clearance_mm: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CablesFile {
    /// r_u1, r_u2 (mm): cable attachment points on the platform, from the
    /// geometric centre. Table 1.
    pub attach_mm: [[f64; 3]; 2],
    /// Diagonal of K_ui (N/m), section 4.
    pub stiffness_n_per_m: [f64; 3],
    /// Diagonal of C_ui (N·s/m), section 4.
    pub damping_n_s_per_m: [f64; 3],
    /// Diagonal of K_ri (N·m/rad), eq. 25. The paper gives none: zero by default.
    pub torsion_stiffness_n_m_per_rad: [f64; 3],
    /// Diagonal of C_ri (N·m·s/rad), eq. 25. Zero by default.
    pub torsion_damping_n_m_s_per_rad: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentFile {
    /// Gravity along −z of the inertial frame; off in orbit (the default).
    pub gravity: bool,
    /// Gravitational acceleration (m/s²) used when `gravity` is on.
    pub g_m_per_s2: f64,
}

/// One Lorentz actuator in SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuator {
    /// Coil centre from the platform's geometric centre (m), platform frame.
    pub position_m: DVec3,
    /// r_Fa = r_fa − r_c: coil centre from the centre of mass (m), platform frame.
    pub lever_from_com_m: DVec3,
    /// Pushing axis in the platform frame: 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// +1 or −1: the sign of C_a in eq. (3)–(5) (C5 = −C1, C7 = −C3, C4 = C8 = −C2).
    pub sign: f64,
    /// [`Self::direction`], built once from `axis` and `sign`: the plant asks
    /// for it eight times per evaluation of the equations of motion.
    direction: DVec3,
}

impl Actuator {
    fn new(position_m: DVec3, lever_from_com_m: DVec3, axis: usize, sign: f64) -> Self {
        let mut direction = DVec3::ZERO;
        direction[axis] = sign;
        Actuator {
            position_m,
            lever_from_com_m,
            axis,
            sign,
            direction,
        }
    }

    /// Unit pushing direction in the platform frame at zero attitude: `sign`
    /// on `axis`, 0 on the others.
    #[inline]
    pub fn direction(&self) -> DVec3 {
        self.direction
    }
}

/// One umbilical cable in SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cable {
    /// r_ui (m): attachment on the platform, from the geometric centre.
    pub attach_m: DVec3,
    /// Diagonal of K_ui (N/m), base frame.
    pub stiffness_n_per_m: DVec3,
    /// Diagonal of C_ui (N·s/m), base frame.
    pub damping_n_s_per_m: DVec3,
    /// Diagonal of K_ri (N·m/rad).
    pub torsion_stiffness_n_m_per_rad: DVec3,
    /// Diagonal of C_ri (N·m·s/rad).
    pub torsion_damping_n_m_s_per_rad: DVec3,
}

/// All physical parameters, SI.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub mass_kg: f64,
    /// r_c (m).
    pub com_offset_m: DVec3,
    /// J (kg·m²) about the centre of mass, platform axes.
    pub inertia_kg_m2: DMat3,
    /// J⁻¹ (1/(kg·m²)), kept because every dynamics evaluation needs it.
    pub inertia_inv: DMat3,
    /// r_d (m).
    pub disturbance_point_m: DVec3,
    pub actuators: [Actuator; N_COILS],
    pub force_constant_n_per_a: f64,
    /// Each coil's force constant (N/A): `force_constant_n_per_a` × its
    /// `force_constant_scale`.
    pub coil_force_constant_n_per_a: [f64; N_COILS],
    /// γ_a (1/m): each coil's force constant's linear gradient with its
    /// position s_a (m) in its gap, `k_a(s) = k_a0·(1 + γ_a·s + κ·s²)`
    /// (`model::actuators::coil_forces`; the plant's truth only).
    pub force_constant_gradient_per_m: [f64; N_COILS],
    /// κ (1/m²): the curvature of that profile, common to every coil.
    pub force_constant_curvature_per_m2: f64,
    pub current_limit_a: f64,
    pub amplifier_time_constant_s: f64,
    pub clearance_m: DVec3,
    pub cables: [Cable; 2],
    /// Gravitational acceleration (m/s²), 0 when gravity is off.
    pub gravity_m_per_s2: f64,
}

/// A parameter that fails a physical sanity check: the TOML key and why.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error("{key}: {reason}")]
pub struct ParamError {
    pub key: String,
    pub reason: String,
}

fn v3(a: [f64; 3], scale: f64) -> DVec3 {
    DVec3::new(a[0], a[1], a[2]) * scale
}

/// Turn a vector about z by `quarter_turns` × (−90°) (the clockwise azimuths of
/// DESIGN.md: actuators 3/4 are 1/2 turned by −90°, 5/6 by −180°, 7/8 by −270°).
fn turn_cw(v: DVec3, quarter_turns: usize) -> DVec3 {
    let mut r = v;
    for _ in 0..quarter_turns {
        r = DVec3::new(r.y, -r.x, r.z);
    }
    r
}

fn err(key: &str, reason: &str) -> ParamError {
    ParamError {
        key: key.to_string(),
        reason: reason.to_string(),
    }
}

/// Heaviest platform accepted (kg).
const MAX_MASS_KG: f64 = 1000.0;
/// Strongest gravity accepted (m/s²).
const MAX_G_M_PER_S2: f64 = 30.0;

fn finite(key: &str, vals: &[f64]) -> Result<(), ParamError> {
    if vals.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(err(key, "must be a finite number"))
    }
}

impl ParamsFile {
    /// Convert to SI and check every value is physically meaningful.
    pub fn to_si(&self) -> Result<Params, ParamError> {
        let p = &self.platform;
        let inertia = p.inertia_si()?;
        let a = &self.actuators;
        a.check()?;
        let com = v3(p.com_offset_mm, MM);
        let actuators = a.layout(com);
        let cables = self.cables.to_si()?;
        let e = &self.environment;
        e.check()?;

        Ok(Params {
            mass_kg: p.mass_kg,
            com_offset_m: com,
            inertia_kg_m2: inertia,
            inertia_inv: inertia.inverse(),
            disturbance_point_m: v3(p.disturbance_point_mm, MM),
            actuators,
            force_constant_n_per_a: a.force_constant_n_per_a,
            coil_force_constant_n_per_a: a
                .force_constant_scale
                .map(|s| a.force_constant_n_per_a * s),
            force_constant_gradient_per_m: a.force_constant_gradient_per_m,
            force_constant_curvature_per_m2: a.force_constant_curvature_per_m2,
            current_limit_a: a.current_limit_a,
            amplifier_time_constant_s: a.amplifier_time_constant_s,
            clearance_m: v3(a.clearance_mm, MM),
            cables,
            gravity_m_per_s2: if e.gravity { e.g_m_per_s2 } else { 0.0 },
        })
    }
}

impl PlatformFile {
    /// Check `[platform]`; J in SI (kg·m²).
    fn inertia_si(&self) -> Result<DMat3, ParamError> {
        finite("platform.mass_kg", &[self.mass_kg])?;
        // Eight 20 N/A coils at 2 A carry a few tens of kilograms; a
        // thousand is no platform this software flies.
        if !(self.mass_kg > 0.0 && self.mass_kg <= MAX_MASS_KG) {
            return Err(err("platform.mass_kg", "must be > 0 and at most 1000 kg"));
        }
        finite("platform.com_offset_mm", &self.com_offset_mm)?;
        finite("platform.disturbance_point_mm", &self.disturbance_point_mm)?;
        for row in &self.inertia_kg_mm2 {
            finite("platform.inertia_kg_mm2", row)?;
        }
        let j = self.inertia_kg_mm2;
        let inertia = DMat3::from_cols(
            DVec3::new(j[0][0], j[1][0], j[2][0]),
            DVec3::new(j[0][1], j[1][1], j[2][1]),
            DVec3::new(j[0][2], j[1][2], j[2][2]),
        ) * KG_MM2;
        let sym = (inertia - inertia.transpose())
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, d| m.max(d.abs()));
        if sym > 1e-12 {
            return Err(err("platform.inertia_kg_mm2", "must be symmetric"));
        }
        // Positive definite: leading principal minors > 0.
        let m1 = inertia.x_axis.x;
        let m2 = m1 * inertia.y_axis.y - inertia.y_axis.x * inertia.x_axis.y;
        let m3 = inertia.determinant();
        if !(m1 > 0.0 && m2 > 0.0 && m3 > 0.0) {
            return Err(err("platform.inertia_kg_mm2", "must be positive definite"));
        }
        Ok(inertia)
    }
}

impl ActuatorsFile {
    /// Check `[actuators]`.
    fn check(&self) -> Result<(), ParamError> {
        finite("actuators.r_f1m_mm", &self.r_f1m_mm)?;
        finite("actuators.r_f2m_mm", &self.r_f2m_mm)?;
        for (key, v) in [
            (
                "actuators.force_constant_n_per_a",
                self.force_constant_n_per_a,
            ),
            ("actuators.current_limit_a", self.current_limit_a),
            (
                "actuators.amplifier_time_constant_s",
                self.amplifier_time_constant_s,
            ),
        ] {
            finite(key, &[v])?;
            if v <= 0.0 {
                return Err(err(key, "must be > 0"));
            }
        }
        finite("actuators.force_constant_scale", &self.force_constant_scale)?;
        if self.force_constant_scale.iter().any(|s| *s <= 0.0) {
            return Err(err(
                "actuators.force_constant_scale",
                "every coil's scale must be > 0",
            ));
        }
        finite("actuators.clearance_mm", &self.clearance_mm)?;
        if self.clearance_mm.iter().any(|c| *c <= 0.0) {
            return Err(err("actuators.clearance_mm", "every clearance must be > 0"));
        }
        self.check_force_constant_profile()
    }

    /// The force constant's profile in the gap must keep every coil pushing
    /// the way it is commanded wherever the clearance lets it go: the factor
    /// `1 + γ_a·s + κ·s²` > 0 for |s| ≤ the clearance along the coil's axis.
    fn check_force_constant_profile(&self) -> Result<(), ParamError> {
        const GRADIENT: &str = "actuators.force_constant_gradient_per_m";
        const CURVATURE: &str = "actuators.force_constant_curvature_per_m2";
        finite(GRADIENT, &self.force_constant_gradient_per_m)?;
        let kappa = self.force_constant_curvature_per_m2;
        finite(CURVATURE, &[kappa])?;
        let widest = self.clearance_mm.iter().fold(0.0f64, |m, c| m.max(*c)) * MM;
        if 1.0 + kappa * widest * widest <= 0.0 {
            return Err(err(
                CURVATURE,
                "the force constant 1 + κ·s² must stay > 0 within the clearance",
            ));
        }
        for (a, gamma) in self.force_constant_gradient_per_m.iter().enumerate() {
            let c = self.clearance_mm[ActuatorsFile::AXIS[a]] * MM;
            if force_constant_factor_min(*gamma, kappa, c) <= 0.0 {
                return Err(err(
                    GRADIENT,
                    &format!(
                        "coil {}: the force constant 1 + γ·s + κ·s² must stay > 0 for \
                         |s| ≤ its clearance ({} mm)",
                        a + 1,
                        c / MM
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The eight actuators in SI, `com` the centre of mass r_c (m).
    fn layout(&self, com: DVec3) -> [Actuator; N_COILS] {
        let r1 = v3(self.r_f1m_mm, MM);
        let r2 = v3(self.r_f2m_mm, MM);
        std::array::from_fn(|i| {
            let base = if i % 2 == 0 { r1 } else { r2 };
            let lever = turn_cw(base, i / 2);
            Actuator::new(lever + com, lever, Self::AXIS[i], Self::SIGN[i])
        })
    }

    // Axis and sign per actuator, eq. (3)–(5) and (16):
    // 1: +x, 2: +z, 3: +y, 4: −z, 5: −x, 6: +z, 7: −y, 8: −z.
    const AXIS: [usize; N_COILS] = [0, 2, 1, 2, 0, 2, 1, 2];
    const SIGN: [f64; N_COILS] = [1.0, 1.0, 1.0, -1.0, -1.0, 1.0, -1.0, -1.0];
}

/// The least of `1 + γ·s + κ·s²` over |s| ≤ `c` (γ in 1/m, κ in 1/m², s and
/// c in m): at an end of the range, or at the vertex of a profile that curves
/// up (κ > 0) when the vertex lies within it.
fn force_constant_factor_min(gamma: f64, kappa: f64, c: f64) -> f64 {
    let f = |s: f64| 1.0 + gamma * s + kappa * s * s;
    let ends = f(-c).min(f(c));
    if kappa > 0.0 {
        let vertex = -gamma / (2.0 * kappa);
        if vertex.abs() <= c {
            return ends.min(f(vertex));
        }
    }
    ends
}

impl CablesFile {
    /// Check `[cables]`; the two cables in SI.
    fn to_si(&self) -> Result<[Cable; 2], ParamError> {
        for row in &self.attach_mm {
            finite("cables.attach_mm", row)?;
        }
        for (key, v) in [
            ("cables.stiffness_n_per_m", self.stiffness_n_per_m),
            ("cables.damping_n_s_per_m", self.damping_n_s_per_m),
            (
                "cables.torsion_stiffness_n_m_per_rad",
                self.torsion_stiffness_n_m_per_rad,
            ),
            (
                "cables.torsion_damping_n_m_s_per_rad",
                self.torsion_damping_n_m_s_per_rad,
            ),
        ] {
            finite(key, &v)?;
            if v.iter().any(|x| *x < 0.0) {
                return Err(err(key, "must be ≥ 0"));
            }
        }
        Ok(std::array::from_fn(|i| Cable {
            attach_m: v3(self.attach_mm[i], MM),
            stiffness_n_per_m: v3(self.stiffness_n_per_m, 1.0),
            damping_n_s_per_m: v3(self.damping_n_s_per_m, 1.0),
            torsion_stiffness_n_m_per_rad: v3(self.torsion_stiffness_n_m_per_rad, 1.0),
            torsion_damping_n_m_s_per_rad: v3(self.torsion_damping_n_m_s_per_rad, 1.0),
        }))
    }
}

impl EnvironmentFile {
    /// Check `[environment]`.
    fn check(&self) -> Result<(), ParamError> {
        finite("environment.g_m_per_s2", &[self.g_m_per_s2])?;
        if !(0.0..=MAX_G_M_PER_S2).contains(&self.g_m_per_s2) {
            return Err(err(
                "environment.g_m_per_s2",
                "must be in [0, 30] m/s² (Earth 9.81, Jupiter's cloud tops 24.8)",
            ));
        }
        Ok(())
    }
}

impl ParamsFile {
    /// The paper's physics tables (Table 1, section 4) with the documented
    /// defaults, as in `config/paper.toml`. For tests and examples; the
    /// program loads the file.
    pub fn paper() -> ParamsFile {
        ParamsFile {
            platform: PlatformFile {
                mass_kg: 16.0,
                com_offset_mm: [10.0, 10.0, 2.0],
                inertia_kg_mm2: [
                    [3.81e5, -571.84, -659.74],
                    [-571.84, 3.81e5, -855.16],
                    [-659.74, -855.16, 6.89e5],
                ],
                disturbance_point_mm: [51.48, -49.45, 59.31],
            },
            actuators: ActuatorsFile {
                r_f1m_mm: [-77.4, 191.29, 32.91],
                r_f2m_mm: [80.2, 192.29, 32.91],
                force_constant_n_per_a: 20.0,
                force_constant_scale: [1.0; N_COILS],
                force_constant_gradient_per_m: [0.0; N_COILS],
                force_constant_curvature_per_m2: -800.0,
                current_limit_a: 3.0,
                amplifier_time_constant_s: 5e-4,
                clearance_mm: [5.0, 5.0, 5.0],
            },
            cables: CablesFile {
                attach_mm: [[-133.8, -204.16, 38.09], [133.8, 204.16, 38.09]],
                stiffness_n_per_m: [300.0; 3],
                damping_n_s_per_m: [24.0; 3],
                torsion_stiffness_n_m_per_rad: [0.0; 3],
                torsion_damping_n_m_s_per_rad: [0.0; 3],
            },
            environment: EnvironmentFile {
                gravity: false,
                g_m_per_s2: 9.80665,
            },
        }
    }
}

impl Params {
    /// [`ParamsFile::paper`] in SI.
    pub fn paper() -> Params {
        ParamsFile::paper()
            .to_si()
            .expect("the built-in paper parameters are valid")
    }

    /// Position of coil `a` relative to the base at a relative pose: the gap use
    /// is this displacement over the clearance. `rel_pos_m` is the platform origin
    /// in the base frame, `c_rel` the platform attitude relative to the base.
    #[inline]
    pub fn coil_displacement_m(&self, a: usize, rel_pos_m: DVec3, c_rel: DMat3) -> DVec3 {
        let p = self.actuators[a].position_m;
        rel_pos_m + c_rel * p - p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actuator_layout_matches_design() {
        let p = Params::paper();
        // (1,2) on +y, (3,4) on +x, (5,6) on −y, (7,8) on −x.
        let sides = [(1, 1.0), (0, 1.0), (1, -1.0), (0, -1.0)];
        for (i, a) in p.actuators.iter().enumerate() {
            let (axis, sign) = sides[i / 2];
            assert!(
                a.lever_from_com_m[axis] * sign > 0.15,
                "actuator {} on the wrong side",
                i + 1
            );
        }
        // r_F3M is r_F1M turned by −90° about z.
        let r3 = p.actuators[2].lever_from_com_m;
        assert!((r3 - DVec3::new(0.19129, 0.0774, 0.03291)).length() < 1e-12);
    }

    #[test]
    fn bad_values_are_named() {
        let mut f = ParamsFile {
            platform: PlatformFile {
                mass_kg: -1.0,
                com_offset_mm: [0.0; 3],
                inertia_kg_mm2: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                disturbance_point_mm: [0.0; 3],
            },
            actuators: ActuatorsFile {
                r_f1m_mm: [0.0; 3],
                r_f2m_mm: [0.0; 3],
                force_constant_n_per_a: 1.0,
                force_constant_scale: [1.0; N_COILS],
                force_constant_gradient_per_m: [0.0; N_COILS],
                force_constant_curvature_per_m2: 0.0,
                current_limit_a: 1.0,
                amplifier_time_constant_s: 1e-3,
                clearance_mm: [1.0; 3],
            },
            cables: CablesFile {
                attach_mm: [[0.0; 3]; 2],
                stiffness_n_per_m: [0.0; 3],
                damping_n_s_per_m: [0.0; 3],
                torsion_stiffness_n_m_per_rad: [0.0; 3],
                torsion_damping_n_m_s_per_rad: [0.0; 3],
            },
            environment: EnvironmentFile {
                gravity: false,
                g_m_per_s2: 9.8,
            },
        };
        assert_eq!(f.to_si().unwrap_err().key, "platform.mass_kg");
        f.platform.mass_kg = 1.0;
        f.platform.inertia_kg_mm2[0][1] = 0.5;
        assert_eq!(f.to_si().unwrap_err().key, "platform.inertia_kg_mm2");
        f.platform.inertia_kg_mm2[0][1] = 0.0;
        f.cables.damping_n_s_per_m[1] = f64::NAN;
        assert_eq!(f.to_si().unwrap_err().key, "cables.damping_n_s_per_m");
        f.cables.damping_n_s_per_m[1] = 0.0;
        f.actuators.force_constant_scale[6] = 0.0;
        assert_eq!(f.to_si().unwrap_err().key, "actuators.force_constant_scale");
        f.actuators.force_constant_scale[6] = f64::INFINITY;
        assert_eq!(f.to_si().unwrap_err().key, "actuators.force_constant_scale");
    }

    /// Each coil's constant is the common one times its scale; without a
    /// scale (an older file) every coil has the common one.
    #[test]
    fn each_coil_has_its_force_constant() {
        let mut f = ParamsFile::paper();
        f.actuators.force_constant_scale[2] = 1.05;
        let p = f.to_si().unwrap();
        assert_eq!(p.coil_force_constant_n_per_a[2], 20.0 * 1.05);
        assert_eq!(p.coil_force_constant_n_per_a[3], 20.0);
        let old: ActuatorsFile = toml::from_str(
            "r_f1m_mm = [0.0, 0.0, 0.0]\nr_f2m_mm = [0.0, 0.0, 0.0]\n\
             force_constant_n_per_a = 2.0\ncurrent_limit_a = 1.0\n\
             amplifier_time_constant_s = 1e-3\nclearance_mm = [1.0, 1.0, 1.0]\n",
        )
        .unwrap();
        assert_eq!(old.force_constant_scale, [1.0; N_COILS]);
    }

    /// The profile's limits by hand, clearance 5 mm: κ = −800 /m² is
    /// 1 − 800·25e-6 = 0.98 at ±5 mm; κ = −40 000 is exactly 0 there, and
    /// refused. With κ = 0 a gradient of 200 /m is 1 − 200·5e-3 = 0 at
    /// −5 mm: refused, 199 /m passes. κ = +1e5 with γ = 680: the vertex
    /// s = −3.4 mm is inside the clearance and 1 − 680²/(4e5) = −0.156 there
    /// (both ends are > 0, 0.1 and 6.9): refused, naming the gradient; with
    /// γ = 600 the vertex is 1 − 0.9 = 0.1 and passes. Non-finite values
    /// are refused by key.
    #[test]
    fn a_force_constant_profile_that_reverses_a_coil_is_refused() {
        const G: &str = "actuators.force_constant_gradient_per_m";
        const K: &str = "actuators.force_constant_curvature_per_m2";
        let key = |f: &ParamsFile| f.to_si().err().map(|e| e.key);
        let mut f = ParamsFile::paper();
        assert_eq!(f.actuators.force_constant_curvature_per_m2, -800.0);
        let p = f.to_si().unwrap();
        assert_eq!(p.force_constant_curvature_per_m2, -800.0);
        assert_eq!(p.force_constant_gradient_per_m, [0.0; N_COILS]);
        f.actuators.force_constant_curvature_per_m2 = -40_000.0;
        assert_eq!(key(&f).as_deref(), Some(K));
        f.actuators.force_constant_curvature_per_m2 = -39_999.0;
        assert_eq!(key(&f), None);
        f.actuators.force_constant_curvature_per_m2 = f64::NAN;
        assert_eq!(key(&f).as_deref(), Some(K));
        f.actuators.force_constant_curvature_per_m2 = 0.0;
        f.actuators.force_constant_gradient_per_m[4] = 200.0;
        let e = f.to_si().unwrap_err();
        assert_eq!(e.key, G);
        assert!(e.reason.contains("coil 5"), "{}", e.reason);
        f.actuators.force_constant_gradient_per_m[4] = -199.0;
        assert_eq!(key(&f), None);
        f.actuators.force_constant_gradient_per_m[4] = 0.0;
        f.actuators.force_constant_curvature_per_m2 = 1e5;
        f.actuators.force_constant_gradient_per_m[1] = 680.0;
        // Both ends are > 0 (0.1 and 6.9): the vertex is what fails.
        assert_eq!(key(&f).as_deref(), Some(G));
        f.actuators.force_constant_gradient_per_m[1] = 600.0; // 1 − 0.9 > 0
        assert_eq!(key(&f), None);
        f.actuators.force_constant_gradient_per_m[1] = f64::INFINITY;
        assert_eq!(key(&f).as_deref(), Some(G));
        // The clearance along the coil's own axis counts: coil 1 pushes x.
        let mut f = ParamsFile::paper();
        f.actuators.force_constant_curvature_per_m2 = 0.0;
        f.actuators.clearance_mm = [2.0, 5.0, 5.0];
        f.actuators.force_constant_gradient_per_m[0] = 400.0; // 1 − 0.8 at −2 mm
        assert_eq!(key(&f), None);
        f.actuators.force_constant_gradient_per_m[2] = 400.0; // coil 3 pushes y: 1 − 2
        assert_eq!(key(&f).as_deref(), Some(G));
    }

    /// Without the profile's keys (an older file, an older recording) the
    /// profile is flat, and a flat profile is left out when written, so the
    /// file serialises as it did before the keys existed.
    #[test]
    fn an_older_file_has_a_flat_profile_and_writes_as_before() {
        let text = "r_f1m_mm = [0.0, 0.0, 0.0]\nr_f2m_mm = [0.0, 0.0, 0.0]\n\
                    force_constant_n_per_a = 2.0\ncurrent_limit_a = 1.0\n\
                    amplifier_time_constant_s = 1e-3\nclearance_mm = [1.0, 1.0, 1.0]\n";
        let old: ActuatorsFile = toml::from_str(text).unwrap();
        assert_eq!(old.force_constant_gradient_per_m, [0.0; N_COILS]);
        assert_eq!(old.force_constant_curvature_per_m2, 0.0);
        let written = toml::to_string(&old).unwrap();
        assert!(!written.contains("force_constant_gradient"), "{written}");
        assert!(!written.contains("force_constant_curvature"), "{written}");
        let mut curved = old.clone();
        curved.force_constant_curvature_per_m2 = -800.0;
        curved.force_constant_gradient_per_m[3] = 0.5;
        let written = toml::to_string(&curved).unwrap();
        assert!(
            written.contains("force_constant_curvature_per_m2 = -800.0"),
            "{written}"
        );
        let back: ActuatorsFile = toml::from_str(&written).unwrap();
        assert_eq!(back, curved);
    }
}
