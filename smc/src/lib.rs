//! # smc — the control law both loops share
//!
//! The sliding-mode law of the paper (eq. 31–42): a surface `s = c₁e + c₂ė`, the
//! power reaching law `ṡ = −k₁s − k₂|s|^α sgn(s)` (eq. 34) with the boundary-layer
//! sign function of eq. (35), solved for the commanded acceleration (eq. 38).
//! And the complementary crossover filter pair that blends the two loops: a
//! low-pass on the relative path and, on the absolute path, the complementary
//! high-pass realised directly on the measured acceleration (a band-pass from
//! acceleration to displacement), so the two sum to one exactly.
//!
//! Shared by `controller-abs` and `controller-rel`, which differ in what their
//! error is (absolute or relative motion) and in which half of the filter pair
//! they use. This crate must never do I/O or allocate in `step`-path functions.

use glam::DVec3;
use model::dynamics::PaperModel;
use model::kinematics::EulerTrig;
use model::{Params, Vec6};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

mod bank;
pub use bank::{CrossoverBank, CrossoverFilter6};

/// Gains of one sliding-mode loop, in the paper's names. Section 4 writes
/// `k` and `m` for eq. (34)'s `k₁` and `k₂`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SlidingGains {
    /// c₁ (or c₃) of eq. (32)/(41): weight of the error in the surface (1/s).
    pub c1: f64,
    /// c₂ (or c₄): weight of the error rate in the surface (dimensionless, with c₁ in 1/s).
    pub c2: f64,
    /// k₁ of eq. (34): linear reaching gain (1/s). The paper's `k`.
    pub k1: f64,
    /// k₂ of eq. (34): power reaching gain. The paper's `m`.
    pub k2: f64,
    /// α of eq. (34), 0–2.
    pub alpha: f64,
    /// β of eq. (35): boundary-layer half width (m or rad of s).
    pub beta: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct GainError {
    pub key: &'static str,
    pub reason: &'static str,
}

impl SlidingGains {
    /// Section 5's experiment gains (the paper's c₁ = 2, c₂ = 0.01, k = 300,
    /// m = 1, α = 1.1, β = 0.05), the defaults of `config/paper.toml`.
    pub const PAPER_EXPERIMENT: SlidingGains = SlidingGains {
        c1: 2.0,
        c2: 0.01,
        k1: 300.0,
        k2: 1.0,
        alpha: 1.1,
        beta: 0.05,
    };

    pub fn validate(&self) -> Result<(), GainError> {
        let pos = |key, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(GainError {
                    key,
                    reason: "must be a finite number > 0",
                })
            }
        };
        pos("c1", self.c1)?;
        pos("c2", self.c2)?;
        pos("beta", self.beta)?;
        if !(self.k1.is_finite() && self.k1 >= 0.0) {
            return Err(GainError {
                key: "k1",
                reason: "must be a finite number ≥ 0",
            });
        }
        if !(self.k2.is_finite() && self.k2 >= 0.0) {
            return Err(GainError {
                key: "k2",
                reason: "must be a finite number ≥ 0",
            });
        }
        if !(self.alpha.is_finite() && (0.0..=2.0).contains(&self.alpha)) {
            return Err(GainError {
                key: "alpha",
                reason: "must be between 0 and 2 (section 4)",
            });
        }
        Ok(())
    }

    /// Stiffness of the linear part of the closed loop, `ë = −K_p e − K_v ė`:
    /// K_p = k₁c₁/c₂ (1/s²).
    pub fn linear_stiffness(&self) -> f64 {
        self.k1 * self.c1 / self.c2
    }

    /// Damping of the linear part: K_v = (c₁ + k₁c₂)/c₂ (1/s).
    pub fn linear_damping(&self) -> f64 {
        (self.c1 + self.k1 * self.c2) / self.c2
    }
}

/// Eq. (35): the sign function with a boundary layer, continuous with
/// `k_s = 1/β` inside the layer (the paper leaves k_s free; 1/β is the value that
/// makes it continuous).
#[inline]
pub fn sgn_boundary(s: f64, beta: f64) -> f64 {
    if s > beta {
        1.0
    } else if s < -beta {
        -1.0
    } else {
        s / beta
    }
}

/// Eq. (32)–(38) for one DOF: the surface `s = c₁e + c₂ė` and the commanded
/// acceleration of the controlled coordinate,
/// `Ẍ = Ẍ₀ + (c₁ė + k₁s + k₂|s|^α sgn(s)) / c₂` with e = X₀ − X.
/// Returns `(ẍ_command, s)`.
#[inline]
pub fn sliding_accel(g: &SlidingGains, e: f64, e_dot: f64, target_acc: f64) -> (f64, f64) {
    let s = g.c1 * e + g.c2 * e_dot;
    // k₂ = 0 (the capture and centring laws) skips the costly powf.
    let power = if g.k2 != 0.0 {
        g.k2 * s.abs().powf(g.alpha) * sgn_boundary(s, g.beta)
    } else {
        0.0
    };
    let reach = g.k1 * s + power;
    (target_acc + (g.c1 * e_dot + reach) / g.c2, s)
}

/// Sanitise an input vector: a non-finite value becomes 0 so that nothing a
/// sensor can send turns into a NaN wrench.
#[inline]
pub fn finite6(v: &[f64; 6]) -> [f64; 6] {
    std::array::from_fn(|i| if v[i].is_finite() { v[i] } else { 0.0 })
}

/// Eq. (39)/(42)'s model part `C_x Ẋ + K_x X` and the mass matrix M_x, at the
/// estimated relative pose and rate.
#[inline]
pub fn model_terms(
    model: &PaperModel,
    rel_pose: &[f64; 6],
    rel_vel: &[f64; 6],
) -> (model::Mat6, Vec6) {
    let trig = EulerTrig::new(DVec3::new(rel_pose[3], rel_pose[4], rel_pose[5]));
    let omega = trig.rate_matrix_body() * DVec3::new(rel_vel[3], rel_vel[4], rel_vel[5]);
    let (mx, cx, kx) = model.matrices(&trig, omega);
    let x = Vec6::from_row_slice(rel_pose);
    let xd = Vec6::from_row_slice(rel_vel);
    (mx, cx * xd + kx * x)
}

type Mat4 = SMatrix<f64, 4, 4>;
type Vec4 = SVector<f64, 4>;

/// The complementary crossover pair with denominator `(s + ω_c)⁴`:
///
/// * low-pass  `L(s) = (6ω²s² + 4ω³s + ω⁴)/(s+ω)⁴`, rolling off as 1/s² above ω_c;
/// * high-pass `H(s) = 1 − L(s) = s³(s + 4ω)/(s+ω)⁴`, rolling off as s³ below ω_c,
///   so a constant accelerometer bias integrated twice still leaves no offset.
///
/// One instance filters one channel. It is the exact zero-order-hold
/// discretisation of the companion form of `1/(s+ω)⁴`, and every output is a
/// linear read-out of the same four states, so `low + high = input` holds to
/// rounding on every tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossoverFilter {
    phi: Mat4,
    gamma: Vec4,
    /// Denominator coefficients d0…d3 of (s+ω)⁴ = s⁴ + d3 s³ + d2 s² + d1 s + d0.
    d: [f64; 4],
    z: Vec4,
    last_input: f64,
}

/// The shape of a crossover pair's denominator `(s² + 2ζω₁s + ω₁²)(s + ω₂)²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossoverShape {
    /// ω₁/2π (Hz): the complex pair, which sets where the blend crosses over.
    pub pair_hz: f64,
    /// ζ of the pair.
    pub damping: f64,
    /// ω₂/ω₁: the double real pole, relative to the pair.
    pub real_pole_ratio: f64,
}

/// What the filter reads out after one update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CrossoverOutput {
    /// L(s)·u.
    pub low: f64,
    /// H(s)·u = u − L(s)·u.
    pub high: f64,
    /// H(s)/s²·u: for u an acceleration, the band-limited displacement.
    pub high_over_s2: f64,
    /// H(s)/s·u: for u an acceleration, the band-limited velocity.
    pub high_over_s: f64,
}

impl CrossoverFilter {
    /// The binomial pair `(s + ω_c)⁴` with crossover `crossover_hz`, for
    /// samples every `dt_s`.
    pub fn new(crossover_hz: f64, dt_s: f64) -> Self {
        Self::shaped(
            CrossoverShape {
                pair_hz: crossover_hz,
                damping: 1.0,
                real_pole_ratio: 1.0,
            },
            dt_s,
        )
    }

    /// The pair with denominator `(s² + 2ζω₁s + ω₁²)(s + ω₂)²` (the binomial
    /// filter is ζ = 1, ω₂ = ω₁). Every monic quartic keeps the read-outs of
    /// [`CrossoverFilter::read`]: `L = (d₂s² + d₁s + d₀)/D`,
    /// `H = s³(s + d₃)/D`, so the pair stays complementary and H still rises
    /// as s³ (no offset from a constant accelerometer bias).
    pub fn shaped(shape: CrossoverShape, dt_s: f64) -> Self {
        let w1 = 2.0 * std::f64::consts::PI * shape.pair_hz;
        let w2 = w1 * shape.real_pole_ratio;
        let (a, b) = (2.0 * shape.damping * w1, w1 * w1);
        // (s² + a s + b)(s² + 2ω₂ s + ω₂²), coefficients d₀…d₃ of s⁰…s³.
        let d = [
            b * w2 * w2,
            a * w2 * w2 + 2.0 * b * w2,
            w2 * w2 + 2.0 * a * w2 + b,
            2.0 * w2 + a,
        ];
        let mut aug = SMatrix::<f64, 5, 5>::zeros();
        for i in 0..3 {
            aug[(i, i + 1)] = 1.0;
        }
        for (j, dj) in d.iter().enumerate() {
            aug[(3, j)] = -dj;
        }
        aug[(3, 4)] = 1.0;
        let e = (aug * dt_s).exp();
        let phi = e.fixed_view::<4, 4>(0, 0).into_owned();
        let gamma = e.fixed_view::<4, 1>(0, 4).into_owned();
        CrossoverFilter {
            phi,
            gamma,
            d,
            z: Vec4::zeros(),
            last_input: 0.0,
        }
    }

    /// Start in the steady state of a constant input `u` (no start-up transient).
    pub fn settle(&mut self, u: f64) {
        self.z = Vec4::new(u / self.d[0], 0.0, 0.0, 0.0);
        self.last_input = u;
    }

    /// Forget the past: all states to zero.
    pub fn reset(&mut self) {
        self.z = Vec4::zeros();
        self.last_input = 0.0;
    }

    /// The four states, for the linear analysis of the closed loop.
    pub fn state(&self) -> [f64; 4] {
        [self.z[0], self.z[1], self.z[2], self.z[3]]
    }

    /// Set the four states, for the linear analysis of the closed loop.
    pub fn set_state(&mut self, z: [f64; 4]) {
        self.z = Vec4::new(z[0], z[1], z[2], z[3]);
    }

    /// Feed one sample; read out the outputs at the new state.
    #[inline]
    pub fn update(&mut self, u: f64) -> CrossoverOutput {
        self.z = self.phi * self.z + self.gamma * u;
        self.last_input = u;
        self.read()
    }

    /// The outputs at the current state.
    #[inline]
    pub fn read(&self) -> CrossoverOutput {
        let z = &self.z;
        let d = &self.d;
        let low = d[0] * z[0] + d[1] * z[1] + d[2] * z[2];
        CrossoverOutput {
            low,
            high: self.last_input - low,
            high_over_s2: d[3] * z[1] + z[2],
            high_over_s: d[3] * z[2] + z[3],
        }
    }
}

/// Second-order Butterworth low-pass, Tustin-discretised, one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass2 {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl LowPass2 {
    pub fn new(corner_hz: f64, dt_s: f64) -> Self {
        // Pre-warped bilinear transform of ω²/(s² + √2ωs + ω²).
        let k = (std::f64::consts::PI * corner_hz * dt_s).tan();
        let norm = 1.0 / (1.0 + std::f64::consts::SQRT_2 * k + k * k);
        let b0 = k * k * norm;
        LowPass2 {
            b: [b0, 2.0 * b0, b0],
            a: [
                2.0 * (k * k - 1.0) * norm,
                (1.0 - std::f64::consts::SQRT_2 * k + k * k) * norm,
            ],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }

    #[inline]
    pub fn update(&mut self, u: f64) -> f64 {
        let y = self.b[0] * u + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [u, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_layer_is_continuous() {
        assert_eq!(sgn_boundary(0.2, 0.1), 1.0);
        assert_eq!(sgn_boundary(-0.2, 0.1), -1.0);
        assert!((sgn_boundary(0.05, 0.1) - 0.5).abs() < 1e-15);
        assert!((sgn_boundary(0.1, 0.1) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn sliding_law_by_hand() {
        // c1 = 2, c2 = 0.01, k1 = 300, k2 = 1, α = 1.1, β = 0.05 (section 5).
        let g = SlidingGains::PAPER_EXPERIMENT;
        let (e, ed) = (1e-3, -2e-3);
        let s: f64 = 2.0 * 1e-3 + 0.01 * -2e-3; // 1.98e-3
        let expect = (2.0 * ed + 300.0 * s + s.powf(1.1) * (s / 0.05)) / 0.01;
        let (a, s_out) = sliding_accel(&g, e, ed, 0.0);
        assert!((s_out - s).abs() < 1e-18);
        assert!((a - expect).abs() < 1e-12, "{a} vs {expect}");
        assert!((g.linear_stiffness() - 6.0e4).abs() < 1e-9);
        assert!((g.linear_damping() - 500.0).abs() < 1e-9);
        let bad = SlidingGains { c2: 0.0, ..g };
        assert_eq!(bad.validate().unwrap_err().key, "c2");
    }

    #[test]
    fn crossover_pair_is_complementary_and_rejects_bias() {
        let dt = 2e-4;
        let mut f = CrossoverFilter::new(0.01, dt);
        // A constant "bias" of 1: low → 1, high → 0, band-limited displacement → 0.
        let mut out = CrossoverOutput::default();
        for _ in 0..(5000.0 * 2000.0) as usize / 10 {
            out = f.update(1.0);
            assert!((out.low + out.high - 1.0).abs() < 1e-9);
        }
        // After 200 s (≈ 12.6 / ω_c) the transient has died away to a few %.
        assert!((out.low - 1.0).abs() < 0.05, "low {}", out.low);
        assert!(out.high_over_s2.abs() < 30.0, "x {}", out.high_over_s2);
        // Long after: the displacement of a constant acceleration returns to 0.
        for _ in 0..(5000 * 3000) {
            out = f.update(1.0);
        }
        assert!(out.high_over_s2.abs() < 1e-3, "x {}", out.high_over_s2);
        assert!(out.high_over_s.abs() < 1e-4, "v {}", out.high_over_s);
    }

    #[test]
    fn high_over_s2_integrates_twice_in_band() {
        // 5 Hz acceleration sine: displacement amplitude a/ω².
        let dt = 2e-4;
        let mut f = CrossoverFilter::new(0.01, dt);
        let w = 2.0 * std::f64::consts::PI * 5.0;
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for k in 0..(5000 * 300) {
            let t = k as f64 * dt;
            // cos: the velocity from rest, sin(ωt)/ω, has no mean, so the only
            // start-up transient is a displacement offset, constant over the window.
            let out = f.update((w * t).cos());
            if t > 299.0 {
                lo = lo.min(out.high_over_s2);
                hi = hi.max(out.high_over_s2);
            }
        }
        let amp = 0.5 * (hi - lo);
        assert!(
            (amp - 1.0 / (w * w)).abs() / (1.0 / (w * w)) < 2e-3,
            "amplitude {amp}"
        );
    }
}

/// What either loop reads on one tick: the estimate and the supervisor's
/// decision for the same tick (for bumpless transfer, docs/control.md).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopInput {
    pub estimate: msgs::Estimate,
    pub supervision: msgs::Supervision,
}

impl LoopInput {
    /// An input in Isolate mode (the nominal blend has authority).
    pub fn isolating_with(estimate: msgs::Estimate) -> Self {
        LoopInput {
            estimate,
            supervision: msgs::Supervision {
                mode: msgs::Mode::Isolate,
                ..Default::default()
            },
        }
    }

    /// True when the nominal blend has authority (Isolate); false while the
    /// capture law acts or the coils are off, when the loops' memories of the
    /// past must not build up.
    pub fn isolating(&self) -> bool {
        self.supervision.mode == msgs::Mode::Isolate
    }
}

/// `[control]` of `config/paper.toml` (a scenario file may override any key).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControlFile {
    /// Control tick rate (Hz).
    pub rate_hz: f64,
    /// Crossover of the complementary blend for the translations (Hz): below it
    /// the relative loop governs (tracking), above it the absolute loop (isolation).
    pub crossover_hz: f64,
    /// Crossover for the rotations (Hz). Higher than the translations' because
    /// the accelerometers' angular noise, integrated twice below the crossover,
    /// would otherwise walk the platform's attitude into the gap (docs/control.md).
    pub rotation_crossover_hz: f64,
    /// Add eq. (42)'s −F_w base-acceleration feed-forward to the relative loop.
    pub base_accel_feedforward: bool,
    /// Absolute loop, eq. (31)–(39).
    pub abs: SlidingGains,
    /// Relative loop, eq. (40)–(42): c₃, c₄ are written c1, c2.
    pub rel: SlidingGains,
    /// Relative loop used alone when the supervisor captures the platform.
    pub capture: SlidingGains,
    /// ζ of the translation crossover's complex pair (1 with
    /// `crossover_real_pole_ratio` = 1: the binomial `(s + ω_c)⁴`).
    pub crossover_damping: f64,
    /// The translation crossover's double real pole, as a fraction of
    /// `crossover_hz` (docs/control.md, "Crossover shape").
    pub crossover_real_pole_ratio: f64,
    /// Crossover of the centring blend for the translations (Hz; the pair of
    /// the translation crossover's shape): the same two loops, with the
    /// relative loop governing up to this higher frequency. The supervisor
    /// weighs it in when the gap use grows.
    pub centring_crossover_hz: f64,
    /// Crossover of the centring blend for the rotations (Hz, binomial).
    pub centring_rotation_crossover_hz: f64,
    /// Ground mode: time constant (s) of the capture law's integral while
    /// the platform levitates — the trim of the bias currents, which carries
    /// what the nominal weight wrench does not (a mass or force constant
    /// off by a few %, the centre of mass off, a tilted platform's slope) and
    /// is held from then on (`controller-rel`). 0 = off; in orbit it is off
    /// whatever the key says. Absent (an older recording): 0.
    #[serde(default)]
    pub levitate_trim_s: f64,
    /// The absolute loop steps a tick it missed (a stall, `Node::step_missed`)
    /// on no acceleration instead of on the held estimate's, which copied
    /// once per missed tick is a motion that was not there
    /// (`controller-abs`). Absent (a recording made before 2026-12-21):
    /// false, the held estimate as it is, so that such a recording replays
    /// as it ran.
    #[serde(default)]
    pub abs_missed_ticks_still: bool,
}

/// Which of the two complementary blends a filter bank belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blend {
    /// The nominal blend at the isolation crossover.
    Isolation,
    /// The stiffer blend the supervisor weighs in to manage the clearance.
    Centring,
}

/// What a controller process (absolute or relative loop) is built from: the
/// platform tables as written and the `[control]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct ControllerSpec {
    pub params: model::ParamsFile,
    pub control: ControlFile,
}

impl ControllerSpec {
    /// The parameters in SI units.
    pub fn params_si(&self) -> Result<Params, String> {
        self.params.to_si().map_err(|e| e.to_string())
    }
}

impl ControlFile {
    /// `[control]` of `config/paper.toml`, for tests and examples (the program
    /// loads the file).
    pub fn paper() -> ControlFile {
        let pd = |hz: f64| {
            let w = 2.0 * std::f64::consts::PI * hz;
            SlidingGains {
                c1: w,
                c2: 1.0,
                k1: w,
                k2: 0.0,
                alpha: 1.0,
                beta: 0.001,
            }
        };
        ControlFile {
            rate_hz: 5000.0,
            crossover_hz: 0.0199,
            rotation_crossover_hz: 0.05,
            base_accel_feedforward: false,
            abs: SlidingGains::PAPER_EXPERIMENT,
            rel: SlidingGains::PAPER_EXPERIMENT,
            capture: pd(2.0),
            crossover_damping: 0.51,
            crossover_real_pole_ratio: 0.2513,
            centring_crossover_hz: 0.025,
            centring_rotation_crossover_hz: 0.1,
            levitate_trim_s: 1.0,
            abs_missed_ticks_still: true,
        }
    }

    /// The translation crossover's shape.
    pub fn translation_shape(&self) -> CrossoverShape {
        CrossoverShape {
            pair_hz: self.crossover_hz,
            damping: self.crossover_damping,
            real_pole_ratio: self.crossover_real_pole_ratio,
        }
    }

    pub fn validate(&self) -> Result<(), GainError> {
        if !(self.rate_hz.is_finite() && self.rate_hz >= 100.0 && self.rate_hz <= 100_000.0) {
            return Err(GainError {
                key: "control.rate_hz",
                reason: "must be between 100 and 100000",
            });
        }
        if !(self.crossover_hz.is_finite()
            && self.crossover_hz > 0.0
            && self.crossover_hz < 0.01 * self.rate_hz)
        {
            return Err(GainError {
                key: "control.crossover_hz",
                reason: "must be > 0 and below a hundredth of the rate",
            });
        }
        let prefix = |e: GainError, p: &'static str| GainError {
            key: match (p, e.key) {
                ("abs", "c1") => "control.abs.c1",
                ("abs", "c2") => "control.abs.c2",
                ("abs", "k1") => "control.abs.k1",
                ("abs", "k2") => "control.abs.k2",
                ("abs", "alpha") => "control.abs.alpha",
                ("abs", _) => "control.abs.beta",
                ("rel", "c1") => "control.rel.c1",
                ("rel", "c2") => "control.rel.c2",
                ("rel", "k1") => "control.rel.k1",
                ("rel", "k2") => "control.rel.k2",
                ("rel", "alpha") => "control.rel.alpha",
                ("rel", _) => "control.rel.beta",
                (_, "c1") => "control.capture.c1",
                (_, "c2") => "control.capture.c2",
                (_, "k1") => "control.capture.k1",
                (_, "k2") => "control.capture.k2",
                (_, "alpha") => "control.capture.alpha",
                _ => "control.capture.beta",
            },
            reason: e.reason,
        };
        self.abs.validate().map_err(|e| prefix(e, "abs"))?;
        self.rel.validate().map_err(|e| prefix(e, "rel"))?;
        self.capture.validate().map_err(|e| prefix(e, "capture"))?;
        if !(self.crossover_damping.is_finite()
            && self.crossover_damping >= 0.2
            && self.crossover_damping <= 2.0)
        {
            return Err(GainError {
                key: "control.crossover_damping",
                reason: "must be between 0.2 and 2",
            });
        }
        if !(self.crossover_real_pole_ratio.is_finite()
            && self.crossover_real_pole_ratio >= 0.05
            && self.crossover_real_pole_ratio <= 20.0)
        {
            return Err(GainError {
                key: "control.crossover_real_pole_ratio",
                reason: "must be between 0.05 and 20",
            });
        }
        let below_rate = |v: f64| v.is_finite() && v > 0.0 && v < 0.01 * self.rate_hz;
        if !(below_rate(self.rotation_crossover_hz)) {
            return Err(GainError {
                key: "control.rotation_crossover_hz",
                reason: "must be > 0 and below a hundredth of the rate",
            });
        }
        if !(below_rate(self.centring_crossover_hz)
            && self.centring_crossover_hz >= self.crossover_hz)
        {
            return Err(GainError {
                key: "control.centring_crossover_hz",
                reason: "must be at least crossover_hz and below a hundredth of the rate",
            });
        }
        if !(below_rate(self.centring_rotation_crossover_hz)
            && self.centring_rotation_crossover_hz >= self.rotation_crossover_hz)
        {
            return Err(GainError {
                key: "control.centring_rotation_crossover_hz",
                reason: "must be at least rotation_crossover_hz and below a hundredth of the rate",
            });
        }
        // Slower than the 2 Hz capture law by far, so the integral does not
        // spoil its damping; 0 turns it off.
        if !(self.levitate_trim_s == 0.0
            || (self.levitate_trim_s.is_finite()
                && self.levitate_trim_s >= 0.1
                && self.levitate_trim_s <= 1e4))
        {
            return Err(GainError {
                key: "control.levitate_trim_s",
                reason: "must be 0 (off) or between 0.1 and 10000 s",
            });
        }
        Ok(())
    }
}
