//! Estimator v2's per-DOF Kalman filter of the relative motion, the fusion
//! low-pass, and their steady state for a linear analysis.
//!
//! One filter per DOF i (the channel solves decouple the DOFs), state
//! z = [r, v, δ]: relative position and velocity of the platform with respect
//! to the base, and δ = b_p − b_b, the bias difference of the solved platform
//! and base accelerations. Input u = a_p − a_b (the two solved accelerations of
//! this tick), measurement y = the PSD pose of this tick:
//!
//! ```text
//! predict  z⁻ = F z + B u          F = [1 dt −½dt²; 0 1 −dt; 0 0 1], B = [½dt², dt, 0]ᵀ
//!          P⁻ = F P Fᵀ + Γ σ_u² Γᵀ + diag(0, 0, q_δ),   Γ = B
//! update   ν = y − r⁻,  S = P⁻₀₀ + R,  K = P⁻ H ᵀ / S (H = [1 0 0])
//!          z = z⁻ + K ν,   P = P⁻ − K H P⁻
//! ```
//!
//! The velocity correction K_v ν of a tick is an acceleration correction
//! c = K_v ν / dt (+ ½(u_k − u_{k−1}), the model's half-tick lag); the fused
//! platform acceleration is â_p = a_p − w_p (δ̂ − LP(c)), LP the second-order
//! Butterworth low-pass at the fusion corner (`docs/estimator.md` derives it).
//! u itself carries the rotating-frame terms (`Estimator::step_v2`), which are
//! products of small motions and vanish in a linearisation about rest.
//!
//! The covariance is a symmetric 3×3 held as its six upper entries, updated
//! in closed form: a few dozen flops per DOF, no allocation.

use nalgebra::Matrix3;

/// Symmetric 3×3 as `[p00, p01, p02, p11, p12, p22]`.
pub(crate) type Sym3 = [f64; 6];

/// Noise model of one DOF's filter (SI, per tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DofNoise {
    /// Variance of the white noise of u = a_p − a_b per sample: σ_p² + σ_b².
    pub q_accel: f64,
    /// Variance added to δ per tick (its random walk).
    pub q_bias: f64,
    /// Variance of the PSD pose of this DOF with every channel good.
    pub r_all: f64,
    /// Variance of one PSD channel (noise and quantisation): what the
    /// weighted solve's (HᵀWH)⁻¹ diagonal is scaled by.
    pub psd_channel_var: f64,
    /// Initial variances of r, v, δ.
    pub p0: [f64; 3],
    /// MMSE share of the platform accelerometers in the fused acceleration,
    /// σ_p² / (σ_p² + σ_b²).
    pub fusion_weight: f64,
}

/// One DOF's Kalman filter state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DofKf {
    pub z: [f64; 3],
    pub p: Sym3,
    dt: f64,
    h: f64,
    q_accel: f64,
    q_bias: f64,
}

impl DofKf {
    pub fn new(noise: &DofNoise, dt: f64) -> Self {
        DofKf {
            z: [0.0; 3],
            p: [noise.p0[0], 0.0, 0.0, noise.p0[1], 0.0, noise.p0[2]],
            dt,
            h: 0.5 * dt * dt,
            q_accel: noise.q_accel,
            q_bias: noise.q_bias,
        }
    }

    /// Time update with this tick's input u = a_p − a_b.
    #[inline]
    pub fn predict(&mut self, u: f64) {
        self.predict_with(u, self.q_accel);
    }

    /// Time update with an input of variance `q_accel` per sample (the
    /// model's, or a larger one when the input is unknown).
    #[inline]
    pub fn predict_with(&mut self, u: f64, q_accel: f64) {
        let (dt, h) = (self.dt, self.h);
        let [r, v, d] = self.z;
        let a = u - d;
        self.z = [r + dt * v + h * a, v + dt * a, d];
        let [p00, p01, p02, p11, p12, p22] = self.p;
        // M = F P (rows of F: (1, dt, −h), (0, 1, −dt), (0, 0, 1)).
        let m00 = p00 + dt * p01 - h * p02;
        let m01 = p01 + dt * p11 - h * p12;
        let m02 = p02 + dt * p12 - h * p22;
        let m11 = p11 - dt * p12;
        let m12 = p12 - dt * p22;
        // P⁻ = M Fᵀ + Q, upper triangle only (M Fᵀ is symmetric).
        let q = q_accel;
        self.p = [
            m00 + dt * m01 - h * m02 + h * h * q,
            m01 - dt * m02 + h * dt * q,
            m02,
            m11 - dt * m12 + dt * dt * q,
            m12,
            p22 + self.q_bias,
        ];
    }

    /// Measurement update with pose y of variance `r`. Returns the velocity
    /// correction K_v·ν applied this tick.
    #[inline]
    pub fn update(&mut self, y: f64, r: f64) -> f64 {
        let [p00, p01, p02, p11, p12, p22] = self.p;
        let inv = 1.0 / (p00 + r);
        let k = [p00 * inv, p01 * inv, p02 * inv];
        let nu = y - self.z[0];
        self.z[0] += k[0] * nu;
        self.z[1] += k[1] * nu;
        self.z[2] += k[2] * nu;
        self.p = [
            p00 * r * inv,
            p01 * r * inv,
            p02 * r * inv,
            p11 - k[1] * p01,
            p12 - k[1] * p02,
            p22 - k[2] * p02,
        ];
        k[1] * nu
    }

    /// The covariance as a full matrix.
    pub fn covariance(&self) -> [[f64; 3]; 3] {
        full(&self.p)
    }
}

fn full(p: &Sym3) -> [[f64; 3]; 3] {
    [[p[0], p[1], p[2]], [p[1], p[3], p[4]], [p[2], p[4], p[5]]]
}

/// Coefficients of a biquad `y = b0 u + b1 u₁ + b2 u₂ − a1 y₁ − a2 y₂`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 2],
}

impl Biquad {
    /// Second-order Butterworth low-pass ω²/(s² + √2ωs + ω²) at `corner_hz`,
    /// pre-warped Tustin for samples every `dt`: unit DC gain, zeros at Nyquist.
    pub fn butterworth_lowpass(corner_hz: f64, dt: f64) -> Self {
        let k = (std::f64::consts::PI * corner_hz * dt).tan();
        let norm = 1.0 / (1.0 + std::f64::consts::SQRT_2 * k + k * k);
        let b0 = k * k * norm;
        Biquad {
            b: [b0, 2.0 * b0, b0],
            a: [
                2.0 * (k * k - 1.0) * norm,
                (1.0 - std::f64::consts::SQRT_2 * k + k * k) * norm,
            ],
        }
    }
}

/// A biquad's state (direct form I).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct BiquadState {
    u: [f64; 2],
    y: [f64; 2],
}

impl BiquadState {
    /// The state of a unit-DC-gain filter that has seen `x` forever.
    pub fn at_rest(x: f64) -> Self {
        BiquadState {
            u: [x, x],
            y: [x, x],
        }
    }

    #[inline]
    pub fn step(&mut self, c: &Biquad, u: f64) -> f64 {
        let y = c.b[0] * u + c.b[1] * self.u[0] + c.b[2] * self.u[1]
            - c.a[0] * self.y[0]
            - c.a[1] * self.y[1];
        self.u = [u, self.u[0]];
        self.y = [y, self.y[0]];
        y
    }
}

/// The steady state of one DOF's filter and its fusion read-out: everything a
/// linear analysis of the loop needs to write estimator v2 as a linear map.
///
/// Per tick k, per DOF, with u_k = a_p − a_b (about rest the rotating-frame
/// terms of u are second order and drop out), y_k the PSD pose and a_p the
/// platform's solved acceleration:
///
/// ```text
/// z⁻ = F z_{k−1} + B u_k
/// ν  = y_k − z⁻[0]
/// z_k = z⁻ + gain · ν                     rel_pose = z_k[0], rel_vel = z_k[1], δ̂ = z_k[2]
/// c_k = gain[1] · ν / dt + ½ (u_k − u_{k−1})   acceleration correction
/// l_k = lowpass(c_k)                      biquad, `lowpass` (2 states)
/// â_p = a_p − fusion_weight · (z_k[2] − l_k)     platform_acc
/// ```
///
/// So per DOF the linear map holds z (3 states), u_{k−1} (1) and the
/// second-order low-pass (the code runs it in direct form I: last two inputs
/// and outputs). The gains are valid once the filter
/// has converged; r and v converge in ≈ 0.1 s, the δ entries take the bias
/// time constant of `docs/estimator.md` (≈ 10 min) — a linear analysis about
/// the steady state is the long-run loop.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct KfSteady {
    /// Control period (s).
    pub dt_s: f64,
    /// Transition of z = [r, v, δ].
    pub f: [[f64; 3]; 3],
    /// Input of u = a_p − a_b.
    pub b: [f64; 3],
    /// Steady a-posteriori gain K (z ← z⁻ + K ν).
    pub gain: [f64; 3],
    /// Steady covariance before the update (P⁻) and after it (P).
    pub p_prior: [[f64; 3]; 3],
    pub p_post: [[f64; 3]; 3],
    /// Noise model: variance of u per sample, of δ's random walk per tick, of
    /// the PSD pose with every channel good.
    pub q_accel: f64,
    pub q_bias: f64,
    pub r: f64,
    /// w_p of the read-out.
    pub fusion_weight: f64,
    /// The fusion low-pass LP(c).
    pub lowpass: Biquad,
}

/// The transition and input of the filter's model.
pub(crate) fn model(dt: f64) -> ([[f64; 3]; 3], [f64; 3]) {
    let h = 0.5 * dt * dt;
    (
        [[1.0, dt, -h], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]],
        [h, dt, 0.0],
    )
}

/// Steady state of the filter: the stabilising solution of the filter's
/// discrete algebraic Riccati equation P⁻ = F P⁻ Fᵀ − F P⁻Hᵀ(HP⁻Hᵀ+R)⁻¹HP⁻Fᵀ + Q
/// by the structure-preserving doubling algorithm (Chu, Fan & Lin 2005):
/// each iteration doubles the horizon, so the bias mode's hundreds of seconds
/// (millions of ticks) take a few dozen iterations.
pub(crate) fn steady(noise: &DofNoise, dt: f64, lowpass: Biquad) -> KfSteady {
    let (f, b) = model(dt);
    let fm = Matrix3::from_fn(|i, j| f[i][j]);
    let g = Matrix3::from_fn(|i, j| b[i] * b[j] * noise.q_accel)
        + Matrix3::from_diagonal(&nalgebra::Vector3::new(0.0, 0.0, noise.q_bias));
    // X = Aᵀ X (I + G X)⁻¹ A + Hq with A = Fᵀ, G = HᵀR⁻¹H, Hq = Q.
    let mut a = fm.transpose();
    let mut gg = Matrix3::zeros();
    gg[(0, 0)] = 1.0 / noise.r_all;
    let mut x = g;
    let id = Matrix3::identity();
    for _ in 0..200 {
        let Some(w) = (id + gg * x).try_inverse() else {
            break;
        };
        let a_next = a * w * a;
        let g_next = gg + a * w * gg * a.transpose();
        let x_next = x + a.transpose() * x * w * a;
        let done = (x_next - x).norm() <= 1e-15 * x_next.norm();
        a = a_next;
        gg = 0.5 * (g_next + g_next.transpose());
        x = 0.5 * (x_next + x_next.transpose());
        if done {
            break;
        }
    }
    let s = x[(0, 0)] + noise.r_all;
    let gain = [x[(0, 0)] / s, x[(1, 0)] / s, x[(2, 0)] / s];
    let k = nalgebra::Vector3::new(gain[0], gain[1], gain[2]);
    let post = x - k * x.row(0);
    let post = 0.5 * (post + post.transpose());
    let to_arr = |m: &Matrix3<f64>| -> [[f64; 3]; 3] {
        [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ]
    };
    KfSteady {
        dt_s: dt,
        f,
        b,
        gain,
        p_prior: to_arr(&x),
        p_post: to_arr(&post),
        q_accel: noise.q_accel,
        q_bias: noise.q_bias,
        r: noise.r_all,
        fusion_weight: noise.fusion_weight,
        lowpass,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise() -> DofNoise {
        DofNoise {
            q_accel: 2.0 * (3.4e-3f64).powi(2),
            q_bias: (1e-7f64).powi(2) * 2e-4,
            r_all: (0.75e-6f64).powi(2),
            psd_channel_var: (1.5e-6f64).powi(2),
            p0: [(0.75e-6f64).powi(2), 1e-6, (1.4e-6f64).powi(2)],
            fusion_weight: 0.5,
        }
    }

    /// The doubling solution is a fixed point of one Riccati step, and the
    /// run-time covariance converges to it.
    #[test]
    fn steady_state_is_the_riccati_fixed_point() {
        let n = noise();
        let dt = 2e-4;
        let st = steady(&n, dt, Biquad::butterworth_lowpass(1.0, dt));
        let mut kf = DofKf::new(&n, dt);
        let pp = st.p_prior;
        kf.p = [pp[0][0], pp[0][1], pp[0][2], pp[1][1], pp[1][2], pp[2][2]];
        kf.update(0.0, n.r_all);
        kf.predict(0.0);
        let p = full(&kf.p);
        for i in 0..3 {
            for j in 0..3 {
                let scale = (pp[i][i] * pp[j][j]).sqrt();
                assert!(
                    (p[i][j] - pp[i][j]).abs() < 1e-9 * scale,
                    "{i}{j}: {} vs {}",
                    p[i][j],
                    pp[i][j]
                );
            }
        }
        // r and v converge in milliseconds.
        let mut kf = DofKf::new(&n, dt);
        let mut kv = 0.0;
        for _ in 0..20_000 {
            kf.predict(0.0);
            let p00 = kf.p[0];
            kv = kf.p[1] / (p00 + n.r_all);
            kf.update(0.0, n.r_all);
        }
        assert!(
            (kv - st.gain[1]).abs() < 1e-3 * st.gain[1],
            "{kv} vs {}",
            st.gain[1]
        );
        assert!((kf.p[0] - st.p_post[0][0]).abs() < 1e-3 * st.p_post[0][0]);
    }

    #[test]
    fn butterworth_has_unit_dc_gain() {
        let c = Biquad::butterworth_lowpass(1.0, 2e-4);
        let mut s = BiquadState::default();
        let mut y = 0.0;
        for _ in 0..100_000 {
            y = s.step(&c, 1.0);
        }
        // The poles sit 9e-4 inside the unit circle: 1 + a1 + a2 ≈ 1.6e-6 is
        // a difference of numbers of order 2, so the DC gain is 1 to ≈ 1e-10.
        assert!((y - 1.0).abs() < 1e-8, "{y}");
    }
}
