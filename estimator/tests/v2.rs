//! Estimator v2 against data generated exactly per its noise model.
//!
//! The synthetic source below plays a static base and a platform moving
//! relative to it with a known, smooth acceleration, integrated with the
//! filter's own discretisation (the acceleration of tick k acts over
//! (k−1, k]); it writes the 20 channels through the sensor geometry
//! (`SensorGeometry::accel_matrix`, `psd_channels`) and adds, per channel and
//! per sample, white Gaussian noise of σ = ρ·√(f_s/2) on the accelerometers and
//! σ_psd on the PSDs and a constant bias per accelerometer channel — what
//! `plant/src/sensors.rs` does, without quantisation (lsb 0 in the model
//! here). So the filter's covariance must be the actual error covariance.
//!
//! Tests: (a) the covariance of r̂, v̂ and δ̂ against Monte Carlo over 400
//! seeds; (b) the fused platform acceleration's low-frequency error is 1/√2 of
//! v1's; (c) the bias difference converges; (d) bad channels never reach the
//! outputs and lost PSD channels inflate the published 1σ; (e) no offset from
//! the rotating base's kinematics on the real plant under Table 2's vibration.

use estimator::{Estimator, EstimatorFile, EstimatorKind, EstimatorNoise, G0, INITIAL_VEL_SIGMA};
use glam::DVec3;
use model::kinematics::attitude_matrix;
use model::sensors::SensorGeometry;
use msgs::{Estimate, Sensors};
use nalgebra::SVector;
use runtime::{LockstepClock, Node};

const RATE_HZ: f64 = 5000.0;
const DT: f64 = 1.0 / RATE_HZ;

fn geometry() -> SensorGeometry {
    SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22)
}

/// SplitMix64 and Box–Muller: a small, seeded Gaussian source.
struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    fn new(seed: u64) -> Self {
        Rng {
            state: seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x1234_5678,
            spare: None,
        }
    }
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// The noise model of these tests: the paper's densities, no quantisation,
/// a bias of `bias_ug` per accelerometer channel.
fn noise(bias_ug: f64) -> EstimatorNoise {
    EstimatorNoise {
        accel_lsb_ug: 0.0,
        psd_lsb_um: 0.0,
        accel_bias_sigma_ug: bias_ug,
        ..EstimatorNoise::paper()
    }
}

fn estimator(kind: EstimatorKind, noise: &EstimatorNoise) -> Estimator {
    let cfg = EstimatorFile {
        kind,
        ..EstimatorFile::paper()
    };
    Estimator::with_noise(&cfg, geometry(), RATE_HZ, 0.0, 6e-3, noise).expect("builds")
}

/// The true state of one tick.
#[derive(Debug, Clone, Copy, Default)]
struct Truth {
    r: [f64; 6],
    v: [f64; 6],
    /// Platform acceleration in its own frame (= absolute: the base is still).
    acc: [f64; 6],
    /// Per DOF: the solved noise of the platform and of the base accelerometers.
    n_p: [f64; 6],
    n_b: [f64; 6],
    /// Bias difference per DOF.
    delta: [f64; 6],
}

struct Synth {
    geo: SensorGeometry,
    rng: Rng,
    sigma_acc: f64,
    sigma_psd: f64,
    bias_p: [f64; 6],
    bias_b: [f64; 6],
    delta: [f64; 6],
    r: [f64; 6],
    v: [f64; 6],
    k: u64,
    /// Relative acceleration per DOF: amplitude (m/s², rad/s²), frequency (Hz), phase.
    motion: [(f64, f64, f64); 6],
}

fn solve(geo: &SensorGeometry, ch: &[f64; 6]) -> [f64; 6] {
    let f = geo.accel_matrix_inv * SVector::<f64, 6>::from_row_slice(ch);
    std::array::from_fn(|i| f[i])
}

impl Synth {
    /// `random_v0`: the initial relative velocity drawn from the filter's prior
    /// (the position then drifts by that velocity: short runs only); else the
    /// one that keeps the motion bounded.
    fn new(seed: u64, noise: &EstimatorNoise, moving: bool, random_v0: bool) -> Self {
        let geo = geometry();
        let mut rng = Rng::new(seed);
        let ug = G0 * 1e-6;
        let bias_sigma = noise.accel_bias_sigma_ug * ug;
        let bias_p: [f64; 6] = std::array::from_fn(|_| bias_sigma * rng.normal());
        let bias_b: [f64; 6] = std::array::from_fn(|_| bias_sigma * rng.normal());
        let (dp, db) = (solve(&geo, &bias_p), solve(&geo, &bias_b));
        let motion: [(f64, f64, f64); 6] = std::array::from_fn(|i| {
            let amp = if !moving {
                0.0
            } else if i < 3 {
                2e-3
            } else {
                5e-3
            };
            (
                amp,
                0.3 + 0.1 * i as f64,
                2.0 * std::f64::consts::PI * rng.uniform(),
            )
        });
        Synth {
            geo,
            sigma_acc: noise.accel_noise_density_ug_per_rthz * ug * (RATE_HZ / 2.0).sqrt(),
            sigma_psd: noise.psd_noise_sigma_um * 1e-6,
            bias_p,
            bias_b,
            delta: std::array::from_fn(|i| dp[i] - db[i]),
            r: std::array::from_fn(|i| if i < 3 { 2e-4 } else { 3e-4 } * rng.normal()),
            v: std::array::from_fn(|i| {
                let (amp, f, ph) = motion[i];
                if random_v0 {
                    INITIAL_VEL_SIGMA * rng.normal()
                } else {
                    // v(t) = −A/ω·cos(ωt + φ): no mean velocity.
                    -amp / (2.0 * std::f64::consts::PI * f) * ph.cos()
                }
            }),
            k: 0,
            motion,
            rng,
        }
    }

    /// The sensors and the truth of the next tick.
    fn next(&mut self) -> (Sensors, Truth) {
        let t = self.k as f64 * DT;
        let a: [f64; 6] = std::array::from_fn(|i| {
            let (amp, f, ph) = self.motion[i];
            amp * (2.0 * std::f64::consts::PI * f * t + ph).sin()
        });
        if self.k > 0 {
            for i in 0..6 {
                self.r[i] += DT * self.v[i] + 0.5 * DT * DT * a[i];
                self.v[i] += DT * a[i];
            }
        }
        self.k += 1;
        // r̈ is the base-frame acceleration; the platform measures C_relᵀ r̈.
        let theta = DVec3::new(self.r[3], self.r[4], self.r[5]);
        let c_rel = attitude_matrix(theta);
        let lin = c_rel.transpose() * DVec3::new(a[0], a[1], a[2]);
        let acc = [lin.x, lin.y, lin.z, a[3], a[4], a[5]];
        let ideal = self.geo.accel_matrix * SVector::<f64, 6>::from_row_slice(&acc);
        let n_p_ch: [f64; 6] = std::array::from_fn(|_| self.sigma_acc * self.rng.normal());
        let n_b_ch: [f64; 6] = std::array::from_fn(|_| self.sigma_acc * self.rng.normal());
        let mut s = Sensors {
            tick: self.k - 1,
            psd_m: self
                .geo
                .psd_channels(DVec3::new(self.r[0], self.r[1], self.r[2]), c_rel),
            ..Default::default()
        };
        for ch in 0..6 {
            s.platform_accel_mps2[ch] = ideal[ch] + self.bias_p[ch] + n_p_ch[ch];
            s.base_accel_mps2[ch] = self.bias_b[ch] + n_b_ch[ch];
        }
        for ch in 0..8 {
            s.psd_m[ch] += self.sigma_psd * self.rng.normal();
        }
        let truth = Truth {
            r: self.r,
            v: self.v,
            acc,
            n_p: solve(&self.geo, &n_p_ch),
            n_b: solve(&self.geo, &n_b_ch),
            delta: self.delta,
        };
        (s, truth)
    }
}

fn step(est: &mut Estimator, k: u64, s: &Sensors) -> Estimate {
    est.step(LockstepClock::new(RATE_HZ, 1e6).tick(k), s)
}

/// The relative error of a sample variance of n independent Gaussian samples
/// has σ = √(2/n); these bounds are 4σ.
fn chi2_tolerance(n: usize) -> f64 {
    4.0 * (2.0 / n as f64).sqrt()
}

/// (a) The filter's covariance against Monte Carlo.
#[test]
fn covariance_matches_monte_carlo() {
    const SEEDS: u64 = 400;
    const TICKS: u64 = 7500; // 1.5 s
    const FIRST: u64 = 2500; // r and v have converged (time constant ≈ 12 ms)
    const EVERY: u64 = 500; // 0.1 s apart: nearly independent samples
    let model = noise(20.0);
    // Per DOF: Σ e², Σ e, Σ P for r and v at the sampled ticks; δ at the end.
    let mut sum_e2 = [[0.0; 6]; 3];
    let mut sum_e = [[0.0; 6]; 3];
    let mut sum_p = [[0.0; 6]; 3];
    let mut n_rv = 0usize;
    for seed in 0..SEEDS {
        let mut est = estimator(EstimatorKind::V2, &model);
        let mut src = Synth::new(seed, &model, true, true);
        for k in 0..TICKS {
            let (s, truth) = src.next();
            let out = step(&mut est, k, &s);
            let last = k == TICKS - 1;
            let sample_rv = k >= FIRST && (k - FIRST).is_multiple_of(EVERY);
            if sample_rv {
                n_rv += 1;
            }
            for i in 0..6 {
                if sample_rv {
                    let er = out.rel_pose[i] - truth.r[i];
                    let ev = out.rel_vel[i] - truth.v[i];
                    sum_e2[0][i] += er * er;
                    sum_e2[1][i] += ev * ev;
                    sum_e[0][i] += er;
                    sum_e[1][i] += ev;
                    sum_p[0][i] += out.rel_pose_std[i].powi(2);
                    sum_p[1][i] += out.rel_vel_std[i].powi(2);
                }
                if last {
                    let ed = out.accel_bias_diff[i] - truth.delta[i];
                    sum_e2[2][i] += ed * ed;
                    sum_e[2][i] += ed;
                    sum_p[2][i] += est.covariance()[i][2][2];
                }
            }
        }
    }
    let counts = [n_rv, n_rv, SEEDS as usize];
    let names = ["r", "v", "δ"];
    for q in 0..3 {
        let n = counts[q] as f64;
        // r and v samples 0.1 s apart are not quite independent: 1.25 × 4σ.
        let tol = chi2_tolerance(counts[q]) * if q < 2 { 1.25 } else { 1.0 };
        for i in 0..6 {
            let emp = sum_e2[q][i] / n;
            let filt = sum_p[q][i] / n;
            let ratio = emp / filt;
            println!(
                "{} DOF {i}: empirical σ {:.4e}, filter σ {:.4e}, variance ratio {ratio:.3} (±{tol:.3})",
                names[q],
                emp.sqrt(),
                filt.sqrt()
            );
            assert!(
                (ratio - 1.0).abs() < tol,
                "{} DOF {i}: empirical/filter variance {ratio:.3}, tolerance ±{tol:.3}",
                names[q]
            );
            // Unbiased: the mean error is within 4σ/√n of zero.
            let mean = sum_e[q][i] / n;
            assert!(
                mean.abs() < 4.0 * (filt / n).sqrt() * if q < 2 { 1.25 } else { 1.0 },
                "{} DOF {i}: mean error {mean:e}",
                names[q]
            );
        }
    }
}

/// A band-limited double integrator s/(s+ω)³ (Tustin sections), bias-free.
#[derive(Clone, Copy)]
struct DoubleIntegrator {
    a: f64,
    b_int: f64,
    b_hp: f64,
    y: [f64; 3],
    u: [f64; 3],
}

impl DoubleIntegrator {
    fn new(f_hz: f64) -> Self {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let den = 1.0 + 0.5 * w * DT;
        DoubleIntegrator {
            a: (1.0 - 0.5 * w * DT) / den,
            b_int: 0.5 * DT / den,
            b_hp: 1.0 / den,
            y: [0.0; 3],
            u: [0.0; 3],
        }
    }
    fn step(&mut self, x: f64) -> f64 {
        // 1/(s+ω), s/(s+ω), 1/(s+ω).
        self.y[0] = self.a * self.y[0] + self.b_int * (x + self.u[0]);
        self.u[0] = x;
        let x1 = self.y[0];
        self.y[1] = self.a * self.y[1] + self.b_hp * (x1 - self.u[1]);
        self.u[1] = x1;
        let x2 = self.y[1];
        self.y[2] = self.a * self.y[2] + self.b_int * (x2 + self.u[2]);
        self.u[2] = x2;
        self.y[2]
    }
}

/// (b) Below the fusion corner the fused platform acceleration's error is
/// ½(n_p + n_b): half the power of v1's n_p, which is what the absolute loop
/// double-integrates into the platform's walk.
#[test]
fn fused_acceleration_halves_the_low_frequency_noise_power() {
    const SEEDS: u64 = 6;
    const SECONDS: f64 = 100.0;
    const SKIP: f64 = 30.0;
    let model = noise(0.0);
    let ticks = (SECONDS * RATE_HZ) as u64;
    let skip = (SKIP * RATE_HZ) as u64;
    // Σ of the integrated errors²: v1 (measured), v2 (fused), the ideal ½(n_p + n_b).
    let mut power = [[0.0; 6]; 3];
    for seed in 0..SEEDS {
        let mut est = estimator(EstimatorKind::V2, &model);
        let mut src = Synth::new(1000 + seed, &model, true, false);
        let mut integ = [[DoubleIntegrator::new(0.05); 6]; 3];
        for k in 0..ticks {
            let (s, truth) = src.next();
            let out = step(&mut est, k, &s);
            for i in 0..6 {
                let errs = [
                    out.platform_acc_measured[i] - truth.acc[i],
                    out.platform_acc[i] - truth.acc[i],
                    0.5 * (truth.n_p[i] + truth.n_b[i]),
                ];
                for q in 0..3 {
                    let x = integ[q][i].step(errs[q]);
                    if k >= skip {
                        power[q][i] += x * x;
                    }
                }
            }
        }
    }
    for i in 0..6 {
        let v2_v1 = power[1][i] / power[0][i];
        let v2_ideal = power[1][i] / power[2][i];
        println!("DOF {i}: power v2/v1 {v2_v1:.3}, v2/ideal {v2_ideal:.3}");
        assert!(
            (0.40..0.62).contains(&v2_v1),
            "DOF {i}: v2/v1 low-band power {v2_v1:.3}, expected ≈ 0.5"
        );
        assert!(
            (0.9..1.12).contains(&v2_ideal),
            "DOF {i}: v2 against ½(n_p + n_b) {v2_ideal:.3}, expected ≈ 1"
        );
    }
}

/// (c) The bias difference converges: from a prior of σ_δ to within the
/// filter's σ, which after 30 s is a few per cent of the prior.
#[test]
fn bias_difference_converges() {
    let model = noise(50.0);
    let ticks = (30.0 * RATE_HZ) as u64;
    for seed in 0..4 {
        let mut est = estimator(EstimatorKind::V2, &model);
        let prior: [f64; 6] = std::array::from_fn(|i| est.covariance()[i][2][2].sqrt());
        let mut src = Synth::new(77 + seed, &model, true, false);
        let mut out = Estimate::default();
        let mut truth = Truth::default();
        for k in 0..ticks {
            let (s, t) = src.next();
            out = step(&mut est, k, &s);
            truth = t;
        }
        for i in 0..6 {
            let sigma = est.covariance()[i][2][2].sqrt();
            let err = out.accel_bias_diff[i] - truth.delta[i];
            assert!(
                sigma < 0.05 * prior[i],
                "seed {seed} DOF {i}: σ_δ {sigma:e} of prior {:e}",
                prior[i]
            );
            assert!(
                err.abs() < 4.5 * sigma,
                "seed {seed} DOF {i}: δ̂ − δ = {err:e}, σ {sigma:e} (δ = {:e})",
                truth.delta[i]
            );
        }
    }
}

/// (d) NaN, ∞ and saturated channels never reach the outputs; lost PSD
/// channels inflate the published 1σ, and with no pose at all it grows.
#[test]
fn bad_channels_never_reach_outputs_and_inflate_the_std() {
    let model = noise(0.1);
    let mut est = estimator(EstimatorKind::V2, &model);
    let mut src = Synth::new(5, &model, true, false);
    let finite = |o: &Estimate| {
        o.rel_pose
            .iter()
            .chain(&o.rel_vel)
            .chain(&o.platform_acc)
            .chain(&o.platform_acc_measured)
            .chain(&o.base_acc)
            .chain(&o.abs_vel)
            .chain(&o.abs_disp)
            .chain(&o.accel_bias_diff)
            .chain(&o.rel_pose_std)
            .chain(&o.rel_vel_std)
            .all(|v| v.is_finite())
    };
    let mut k = 0;
    let mut run = |est: &mut Estimator, n: u64, fault: &dyn Fn(&mut Sensors)| {
        let mut out = Estimate::default();
        for _ in 0..n {
            let (mut s, _) = src.next();
            fault(&mut s);
            out = step(est, k, &s);
            assert!(finite(&out), "tick {k}: {out:?}");
            k += 1;
        }
        out
    };
    let clean = run(&mut est, 2500, &|_| {});
    assert_eq!(clean.valid, 1);
    // Two PSD channels lost (a NaN and a saturated spot): still a pose, with
    // the weighted solve's larger variance.
    let two = run(&mut est, 500, &|s| {
        s.psd_m[0] = f64::NAN;
        s.psd_m[1] = 6.5e-3;
    });
    assert_eq!(two.valid, 1);
    assert_eq!(two.rejected_channels, (1 << 12) | (1 << 13));
    assert!(
        (0..6).any(|i| two.rel_pose_std[i] > 1.05 * clean.rel_pose_std[i]),
        "{:?} vs {:?}",
        two.rel_pose_std,
        clean.rel_pose_std
    );
    assert!((0..6).all(|i| two.rel_pose_std[i] >= 0.999 * clean.rel_pose_std[i]));
    // Three lost: no pose, the filter predicts and its σ grows every tick.
    let before = run(&mut est, 1, &|s| {
        s.psd_m[2] = f64::INFINITY;
        s.psd_m[3] = f64::NAN;
        s.psd_m[4] = -7e-3;
    });
    let after = run(&mut est, 50, &|s| {
        s.psd_m[2] = f64::INFINITY;
        s.psd_m[3] = f64::NAN;
        s.psd_m[4] = -7e-3;
    });
    assert_eq!(
        after.valid,
        msgs::validity::ACCEL_ONLY,
        "the pose predicted"
    );
    assert!((0..6).all(|i| after.rel_pose_std[i] > before.rel_pose_std[i]));
    assert!((0..6).all(|i| after.rel_vel_std[i] > before.rel_vel_std[i]));
    // Accelerometer channels: non-finite and saturated ones are held.
    let held = run(&mut est, 200, &|s| {
        s.platform_accel_mps2[0] = f64::NAN;
        s.platform_accel_mps2[3] = 3.0 * G0; // beyond ±2 g
        s.base_accel_mps2[1] = f64::NEG_INFINITY;
        s.base_accel_mps2[4] = -60.0 * G0; // beyond ±50 g
    });
    assert_eq!(held.valid, msgs::validity::PSD_ONLY, "the PSDs alone");
    assert_eq!(
        held.rejected_channels & 0xfff,
        (1 << 6) | (1 << 9) | (1 << 1) | (1 << 4)
    );
    // And it recovers.
    let back = run(&mut est, 2500, &|_| {});
    assert_eq!(back.valid, 1);
    for i in 0..6 {
        assert!(
            (back.rel_pose_std[i] - clean.rel_pose_std[i]).abs() < 0.01 * clean.rel_pose_std[i]
        );
    }
}

/// (e) On the real plant under Table 2's six-DOF base vibration, noise off
/// (passive platform on its cables, base turning ±1.4 mrad at 5 Hz): the
/// products of the base's rotation and the relative motion (centripetal,
/// Coriolis, Euler terms) rectify into an offset unless the filter's input
/// carries them (without them: 9 µg on x, measured in the closed loop). The
/// fused acceleration's mean error stays below 0.1 µg; v1's is 0.39 µg on x
/// here, the platform's own centripetal terms, which v2 also takes out.
#[test]
fn rotating_base_leaves_no_offset_in_the_fused_acceleration() {
    use model::Params;
    use msgs::Coils;
    use plant::{Excitation, Plant, PlantSetup, SensorNoiseFile};
    let mut plant = Plant::new(PlantSetup {
        params: Params::paper(),
        geometry: geometry(),
        noise: SensorNoiseFile {
            accel_lsb_ug: 0.0,
            psd_lsb_um: 0.0,
            ..SensorNoiseFile::paper()
        },
        rate_hz: RATE_HZ,
        substeps: 1,
        compute_latency_ticks: 0,
        coil_drive: Default::default(),
        excitation: Excitation::table2(0.5),
        initial_rel_pose: [0.0; 6],
        initial_current_a: [0.0; model::N_COILS],
        seed: 1,
        noise_on: false,
        faults: Vec::new(),
    })
    .expect("the plant builds");
    let mut est = estimator(EstimatorKind::V2, &noise(0.1));
    let clock = LockstepClock::new(RATE_HZ, 12.0);
    let coils = Coils {
        saturation_scale: 1.0,
        ..Default::default()
    };
    let mut out = plant.initial_output();
    let (mut sum, mut sum_v1, mut n) = ([0.0; 6], [0.0; 6], 0.0);
    for tick in clock.iter() {
        let e = est.step(tick, &out.sensors);
        if tick.t_s() >= 2.0 {
            let tr = &out.truth;
            let c = attitude_matrix(DVec3::new(
                tr.platform_pose[3],
                tr.platform_pose[4],
                tr.platform_pose[5],
            ));
            let lin = c.transpose() * DVec3::from_slice(&tr.platform_acc[0..3]);
            let ang = c.transpose() * DVec3::from_slice(&tr.platform_acc[3..6]);
            let truth = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
            for i in 0..6 {
                sum[i] += e.platform_acc[i] - truth[i];
                sum_v1[i] += e.platform_acc_measured[i] - truth[i];
            }
            n += 1.0;
        }
        out = plant.step(
            tick,
            &Coils {
                tick: tick.index,
                ..coils
            },
        );
    }
    let ug = G0 * 1e-6;
    for i in 0..6 {
        let mean = sum[i] / n;
        // Rotations in rad/s² against 0.1 µg over the 0.2 m lever arm.
        let limit = if i < 3 { 0.1 * ug } else { 0.1 * ug / 0.2 };
        println!("DOF {i}: mean error {mean:e} (v1: {:e})", sum_v1[i] / n);
        assert!(mean.abs() < limit, "DOF {i}: mean fused error {mean:e}");
    }
}

/// Ground mode: the base tilt (2 mrad about x, −1 mrad about y) from the base
/// accelerometers' gravity, while the base shakes horizontally at 5 Hz with
/// 1 m/s² (table2's level) and turns ±1.4 mrad at 5 Hz, with the paper's
/// noise: the estimate settles to the static tilt within a few µrad. In orbit
/// (gravity 0) it stays 0.
#[test]
fn base_tilt_from_gravity_in_ground_mode() {
    let g = 9.80665;
    let geo = geometry();
    let noise = noise(0.1);
    let cfg = EstimatorFile::paper();
    let mut ground = Estimator::with_noise(&cfg, geometry(), RATE_HZ, g, 6e-3, &noise).unwrap();
    let mut orbit = Estimator::with_noise(&cfg, geometry(), RATE_HZ, 0.0, 6e-3, &noise).unwrap();
    let tilt = [2e-3, -1e-3];
    let mut rng = Rng::new(7);
    let sigma = noise.accel_noise_density_ug_per_rthz * G0 * 1e-6 * (0.5 * RATE_HZ).sqrt();
    let centre = geo.psd_channels(DVec3::ZERO, attitude_matrix(DVec3::ZERO));
    let w = 2.0 * std::f64::consts::PI * 5.0;
    let ticks = (300.0 * RATE_HZ) as u64;
    let (mut last_g, mut last_o) = (Estimate::default(), Estimate::default());
    for k in 0..ticks {
        let t = k as f64 * DT;
        let wobble = 1.4e-3 * (w * t).sin();
        let att = attitude_matrix(DVec3::new(tilt[0] + wobble, tilt[1], 0.0));
        let alpha = DVec3::new(-w * w * 1.4e-3 * (w * t).sin(), 0.0, 0.0);
        let acc = DVec3::new((w * t).sin(), (w * t + 1.0).cos(), 0.0);
        // Platform riding with the base (no relative motion): same readings.
        let ch = geo.accel_channels(att, acc, DVec3::ZERO, alpha, DVec3::new(0.0, 0.0, -g));
        let mut s = Sensors {
            tick: k,
            psd_m: centre,
            ..Default::default()
        };
        for c in 0..6 {
            s.base_accel_mps2[c] = ch[c] + sigma * rng.normal();
            s.platform_accel_mps2[c] = ch[c] + sigma * rng.normal();
        }
        last_g = step(&mut ground, k, &s);
        // An estimator configured for orbit never reports a tilt.
        last_o = step(&mut orbit, k, &s);
    }
    for j in 0..2 {
        let err = last_g.base_tilt_rad[j] - tilt[j];
        println!("tilt axis {j}: error {err:.3e} rad");
        assert!(
            err.abs() < 5e-6,
            "axis {j}: estimated {} rad, true {}",
            last_g.base_tilt_rad[j],
            tilt[j]
        );
    }
    assert_eq!(last_o.base_tilt_rad, [0.0; 2]);
}

#[test]
fn ground_levelling_removes_what_gravity_leaves_and_keeps_the_motion() {
    // On the ground, a quiet base, the platform levitated and sagging 1 mm
    // on z and coming back over the first second (a weight error the trim
    // takes out), every accelerometer channel off by a constant of up to
    // 0.4 mg — what gravity leaves through axis and scale errors — noise
    // off. After the levelling, the fused acceleration is the platform's
    // true one: the constants are gone, and the sag was not averaged away
    // with them.
    let g = 9.80665;
    let geo = geometry();
    // The filter's gains are the paper's noise model's; the channels here
    // carry no noise, so the errors are the levelling's alone.
    let cfg = EstimatorFile::paper();
    assert_eq!(cfg.level_s, 8.0);
    let run = |level_s: f64| {
        let cfg = EstimatorFile {
            level_s,
            ..cfg.clone()
        };
        let mut est =
            Estimator::with_noise(&cfg, geometry(), RATE_HZ, g, 6e-3, &noise(0.0)).unwrap();
        let off_p = [3e-3, -2e-3, 1e-3, 4e-3, -1e-3, 2e-3];
        let off_b = [-1e-3, 2.5e-3, 0.5e-3, -3e-3, 1.5e-3, -2e-3];
        let (sag_m, period_s) = (1e-3, 1.0);
        let w = 2.0 * std::f64::consts::PI / period_s;
        let gravity = DVec3::new(0.0, 0.0, -g);
        let base_ch = geo.accel_channels(
            attitude_matrix(DVec3::ZERO),
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::ZERO,
            gravity,
        );
        let (mut worst_sag, mut worst_after): (f64, f64) = (0.0, 0.0);
        for k in 0..(12.0 * RATE_HZ) as u64 {
            let t = k as f64 * DT;
            let (z, a_z) = if t < period_s {
                (
                    -sag_m * (1.0 - (w * t).cos()),
                    -sag_m * w * w * (w * t).cos(),
                )
            } else {
                (0.0, 0.0)
            };
            let att = attitude_matrix(DVec3::ZERO);
            let ch = geo.accel_channels(
                att,
                DVec3::new(0.0, 0.0, a_z),
                DVec3::ZERO,
                DVec3::ZERO,
                gravity,
            );
            let mut s = Sensors {
                tick: k,
                psd_m: geo.psd_channels(DVec3::new(0.0, 0.0, z), att),
                ..Default::default()
            };
            for c in 0..6 {
                s.platform_accel_mps2[c] = ch[c] + off_p[c];
                s.base_accel_mps2[c] = base_ch[c] + off_b[c];
            }
            let e = step(&mut est, k, &s);
            let err = (0..6)
                .map(|i| (e.platform_acc[i] - if i == 2 { a_z } else { 0.0 }).abs())
                .fold(0.0, f64::max);
            if (0.3..period_s).contains(&t) {
                worst_sag = worst_sag.max(err);
            } else if t >= 8.5 {
                worst_after = worst_after.max(err);
            }
        }
        (worst_sag, worst_after)
    };
    let (worst_sag, worst_after) = run(cfg.level_s);
    println!(
        "worst error: during the sag {worst_sag:.3e}, after the levelling {worst_after:.3e} m/s²"
    );
    // The sag's acceleration peaks at 0.039 m/s²: averaged away with the
    // constants it would be wrong by that much. What is left in the sag is
    // the filter settling in its first 0.1 s (measured 1.5e-3).
    assert!(worst_sag < 4e-3, "{worst_sag}");
    // Below the 0.1 µg residual bias of a calibrated accelerometer.
    assert!(worst_after < 1e-6, "{worst_after}");
    // Without the levelling the constants stay.
    let (_, unlevelled) = run(0.0);
    assert!(unlevelled > 1e-3, "{unlevelled}");
}

/// On the ground x and y take the base branch's share `ground_xy_base_share`
/// below the fusion corner (docs/ground.md); z, the rotations and every DOF
/// in orbit keep the noise model's share (equal accelerometers: ½); a file
/// without the key (an old recording's) keeps it on the ground too.
#[test]
fn on_the_ground_x_and_y_take_the_base_branch_share() {
    let noise = noise(0.0);
    let share = |g: f64, key: Option<f64>| {
        let cfg = EstimatorFile {
            ground_xy_base_share: key,
            ..EstimatorFile::paper()
        };
        let est = Estimator::with_noise(&cfg, geometry(), RATE_HZ, g, 6e-3, &noise).unwrap();
        est.steady_state().map(|s| s.fusion_weight)
    };
    assert_eq!(EstimatorFile::paper().ground_xy_base_share, Some(1.0));
    assert_eq!(share(G0, Some(1.0)), [1.0, 1.0, 0.5, 0.5, 0.5, 0.5]);
    assert_eq!(share(G0, Some(0.8)), [0.8, 0.8, 0.5, 0.5, 0.5, 0.5]);
    assert_eq!(share(0.0, Some(1.0)), [0.5; 6]);
    assert_eq!(share(G0, None), [0.5; 6]);
    for bad in [-0.1, 1.5, f64::NAN, f64::INFINITY] {
        let cfg = EstimatorFile {
            ground_xy_base_share: Some(bad),
            ..EstimatorFile::paper()
        };
        let err = Estimator::with_noise(&cfg, geometry(), RATE_HZ, G0, 6e-3, &noise).unwrap_err();
        assert!(err.to_string().contains("ground_xy_base_share"), "{err}");
    }
}

/// (f) Issue 12's checks on a moving, noisy platform (`monitor.rs`,
/// `crosscheck.rs`): a healthy minute leaves no channel out and comes no
/// closer than half the cross-check's limit; a stuck platform channel, a
/// PSD bias step and a 1 mg accelerometer bias step are each found, the
/// first two alone, the last with its pair (which set it is in cannot be
/// told in orbit), and the estimate says what is left to fly on.
#[test]
fn faulty_channels_are_found_and_healthy_ones_never() {
    let model = noise(0.1);
    let build = || estimator(EstimatorKind::V2, &model).check_channels(true);
    let mut est = build();
    let mut src = Synth::new(21, &model, true, false);
    for k in 0..(60.0 * RATE_HZ) as u64 {
        let (s, _) = src.next();
        let out = step(&mut est, k, &s);
        assert_eq!(out.rejected_channels, 0, "tick {k}");
        assert_eq!(out.valid, msgs::validity::VALID, "tick {k}");
    }
    assert!(
        est.crosscheck_peak_ratio() < 0.5,
        "{}",
        est.crosscheck_peak_ratio()
    );

    // Each fault from 5 s: (what, the channels it must leave out, the
    // validity after, the longest it may take (s)).
    type Fault = fn(&mut Sensors, f64);
    let cases: [(&str, Fault, u32, u32, f64); 3] = [
        (
            "platform accelerometer 2 stuck",
            |s, _| s.platform_accel_mps2[2] = 0.123,
            1 << 8,
            msgs::validity::PSD_ONLY,
            0.002,
        ),
        (
            "PSD 5 steps by 0.1 mm",
            |s, _| s.psd_m[5] += 1e-4,
            1 << 17,
            msgs::validity::VALID,
            0.0,
        ),
        (
            "platform accelerometer 4 steps by 1 mg",
            |s, _| s.platform_accel_mps2[4] += 0.01,
            (1 << 4) | (1 << 10),
            msgs::validity::PSD_ONLY,
            0.5,
        ),
    ];
    for (what, fault, mask, validity, within_s) in cases {
        let mut est = build();
        let mut src = Synth::new(22, &model, true, false);
        let start = (5.0 * RATE_HZ) as u64;
        let mut found_at = None;
        let mut out = Estimate::default();
        for k in 0..(8.0 * RATE_HZ) as u64 {
            let (mut s, _) = src.next();
            if k >= start {
                fault(&mut s, k as f64 * DT);
            }
            out = step(&mut est, k, &s);
            if k < start {
                assert_eq!(out.rejected_channels, 0, "{what}: tick {k}");
            } else if found_at.is_none() && out.rejected_channels != 0 {
                found_at = Some((k - start) as f64 * DT);
                assert_eq!(out.rejected_channels, mask, "{what}");
            }
        }
        let t = found_at.unwrap_or_else(|| panic!("{what}: never found"));
        assert!(t <= within_s, "{what}: found after {t} s");
        assert_eq!(out.rejected_channels, mask, "{what}: latched");
        assert_eq!(out.valid, validity, "{what}");
        assert!(out
            .rel_pose
            .iter()
            .chain(&out.rel_vel)
            .all(|v| v.is_finite()));
    }
}

/// (g) Issue 12: a base accelerometer channel lost. The base's set is needed
/// only by the filter's input and the fusion, so v2 flies on: the estimate
/// stays valid, on the platform's set (its acceleration as measured, bias
/// and noise included) and the PSDs (the relative motion, the base's
/// acceleration an unknown input). Before, the estimate fell to the PSDs
/// alone and the supervisor centred on them (ratio 0.227 in table2).
#[test]
fn a_lost_base_channel_leaves_the_platform_set_and_the_psds_to_fly_on() {
    let model = noise(0.1);
    let mut est = estimator(EstimatorKind::V2, &model).check_channels(true);
    let mut src = Synth::new(23, &model, true, false);
    let start = (5.0 * RATE_HZ) as u64;
    let end = (8.0 * RATE_HZ) as u64;
    let (mut vel_err2, mut acc_err2, mut n) = ([0.0f64; 6], [0.0f64; 6], 0.0);
    for k in 0..end {
        let (mut s, truth) = src.next();
        if k >= start {
            s.base_accel_mps2[3] = f64::NAN;
        }
        let out = step(&mut est, k, &s);
        if k < start {
            continue;
        }
        assert_eq!(out.rejected_channels, 1 << 3, "tick {k}");
        assert_eq!(out.valid, msgs::validity::VALID, "tick {k}");
        assert_eq!(out.base_acc, [0.0; 6], "tick {k}: the base's set is out");
        // The last second, once the filter has settled on the PSDs.
        if k >= end - RATE_HZ as u64 {
            n += 1.0;
            for i in 0..6 {
                vel_err2[i] += (out.rel_vel[i] - truth.v[i]).powi(2);
                // The platform's set as measured: its own noise, solved.
                acc_err2[i] += (out.platform_acc[i] - truth.acc[i] - truth.n_p[i]).powi(2);
            }
        }
    }
    for i in 0..6 {
        let (vel_rms, acc_rms) = ((vel_err2[i] / n).sqrt(), (acc_err2[i] / n).sqrt());
        // The motion's velocity amplitude is 1 mm/s (5 mrad/s): the PSDs
        // alone give it to a few percent.
        let motion = if i < 3 { 1e-3 } else { 2.5e-3 };
        assert!(
            vel_rms < 0.05 * motion,
            "DOF {i}: velocity error {vel_rms:e} rms"
        );
        // What is left is the platform set's bias (0.1 µg per channel).
        assert!(
            acc_rms < 1e-5,
            "DOF {i}: acceleration error {acc_rms:e} rms"
        );
    }
}
