//! Estimator v2's state and step: the per-DOF Kalman filters (module `kf`)
//! driven by the rotating-frame relative acceleration, the base tilt (ground
//! mode), the fused platform acceleration, and the prediction through a
//! missed tick.

use glam::DVec3;
use msgs::{validity, Estimate};

use crate::integrators::Section;
use crate::kf::{Biquad, BiquadState, DofKf, DofNoise};
use crate::level::Levelling;
use crate::node::Solved;
use crate::solve::Pose;
use crate::Estimator;

/// v2: the fusion correction is held at zero for this long after the start
/// (s), while the filter's velocity converges (its time constant is ≈ 12 ms):
/// the start-up velocity correction is not an acceleration error.
const FUSION_SETTLE_S: f64 = 0.1;
/// v2: corner of the leaky integrator that estimates the base's angular rate
/// from its angular acceleration (Hz), for the rotating-frame terms.
const BASE_RATE_CORNER_HZ: f64 = 0.005;

/// v2, gravity on: corner of the low-pass on the base's specific force that
/// gives its tilt (Hz), two cascaded second-order Butterworth sections. Only
/// gravity is at DC: a base whose displacement stays within X cannot sustain
/// a horizontal acceleration, (2πf)²X at f; at 0.01 Hz and 5 mm that is
/// 2 µrad of apparent tilt, and table2's 1 m/s² at 5 Hz is cut by (0.01/5)⁴.
/// The 7 µg/√Hz noise leaves ≈ 0.7 µrad rms (`docs/estimator.md`).
pub const TILT_CORNER_HZ: f64 = 0.01;

/// v2: 1σ of the relative acceleration assumed on a tick whose sensors never
/// came (m/s², rad/s²; `Node::step_missed`): about twice table2's vibration.
/// The filter predicts through such a tick with an input of 0 and this
/// uncertainty, so that when the sensors return their first innovations go
/// to r and v (whose variance has grown) and not to the bias difference.
pub const MISSED_ACCEL_SIGMA: f64 = 2.0;

/// Averaging time of the base's acceleration level (s), for the filter's
/// unknown input once the base's set is out.
pub const BASE_LEVEL_S: f64 = 10.0;

/// The unknown base acceleration's 1σ per sample is this many times its rms
/// before the set was lost (as [`MISSED_ACCEL_SIGMA`] is about twice
/// table2's vibration). A fixed σ of 2 m/s² there gave the filter ≈ 200 Hz
/// of bandwidth on the PSDs, 0.45 mm/s rms of velocity noise on a quiet
/// base (test `a_lost_base_channel_leaves_the_platform_set_and_the_psds_to_fly_on`).
pub const BASE_UNKNOWN_MARGIN: f64 = 2.0;

/// What the filter's input, the relative acceleration, is made of this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Input {
    /// Both accelerometer sets are in: u = a_p − a_b.
    Known,
    /// The base's set is out: u = a_p, the base's acceleration unknown.
    BaseUnknown,
    /// The platform's set is out: nothing known.
    Unknown,
}

/// Estimator v2's state.
#[derive(Debug, Clone)]
pub(crate) struct V2 {
    pub(crate) noise: [DofNoise; 6],
    pub(crate) kf: [DofKf; 6],
    fusion: [BiquadState; 6],
    pub(crate) lowpass: Biquad,
    /// Base angular rate (base frame) from its angular acceleration.
    base_rate: [Section; 3],
    /// The platform's angular rate from its own angular acceleration, once
    /// the base's is unknown (a base channel out); `None` before.
    platform_rate: Option<[Section; 3]>,
    /// The filter's input u of the previous tick.
    u_prev: [f64; 6],
    /// The fusion correction is held at 0 until `ticks` passes this: after
    /// the start, and again after missed ticks.
    settle_ticks: u64,
    /// `FUSION_SETTLE_S` in ticks.
    settle_len: u64,
    ticks: u64,
    /// The tilt low-pass and its state per specific-force axis of the base.
    tilt_lowpass: Biquad,
    tilt: [[BiquadState; 2]; 3],
    /// Ground mode: the mean sensor error removed from the platform's and
    /// the base's solved accelerations before anything uses them (off in
    /// orbit).
    platform_level: Levelling,
    base_level: Levelling,
    /// The filter's relative acceleration of the last tick (0 while it
    /// settles): the platform's own motion on a quiet base.
    rel_acc: [f64; 6],
    /// The filter's velocity at the last tick `rel_acc` counted (0 at the
    /// start: the platform starts at rest).
    level_v: [f64; 6],
    /// The base's tilt of the last tick its accelerometers were all in (rad).
    tilt_rad: [f64; 2],
    /// Mean square of the base's acceleration per DOF over the last
    /// [`BASE_LEVEL_S`] it was measured ((m/s²)², (rad/s²)²), and the
    /// average's weight per tick: once the base's set is out, the filter's
    /// unknown input is given this level (`filter_step`).
    base_mean_square: [f64; 6],
    base_level_decay: f64,
}

impl V2 {
    /// At rest, with the prior covariance of `noise`; `fusion_corner_hz` of
    /// `[estimator]`; `level_s`: the levelling window, 0 = off (in orbit it is
    /// off whatever the key says); `rate_hz`: the control (and sampling) rate.
    pub(crate) fn new(
        noise: [DofNoise; 6],
        fusion_corner_hz: f64,
        level_s: f64,
        rate_hz: f64,
    ) -> V2 {
        let dt = 1.0 / rate_hz;
        V2 {
            noise,
            kf: std::array::from_fn(|i| DofKf::new(&noise[i], dt)),
            fusion: [BiquadState::default(); 6],
            lowpass: Biquad::butterworth_lowpass(fusion_corner_hz, dt),
            base_rate: [Section::leaky(2.0 * std::f64::consts::PI * BASE_RATE_CORNER_HZ, dt); 3],
            platform_rate: None,
            u_prev: [0.0; 6],
            settle_ticks: (FUSION_SETTLE_S * rate_hz).ceil() as u64,
            settle_len: (FUSION_SETTLE_S * rate_hz).ceil() as u64,
            ticks: 0,
            tilt_lowpass: Biquad::butterworth_lowpass(TILT_CORNER_HZ, dt),
            tilt: [[BiquadState::default(); 2]; 3],
            platform_level: Levelling::new(level_s, dt),
            base_level: Levelling::new(level_s, dt),
            rel_acc: [0.0; 6],
            level_v: [0.0; 6],
            tilt_rad: [0.0; 2],
            base_mean_square: [0.0; 6],
            base_level_decay: (-dt / BASE_LEVEL_S).exp(),
        }
    }
}

impl Estimator {
    /// v2: the Kalman filter per DOF and the fused platform acceleration.
    pub(crate) fn step_v2(&mut self, solved: &Solved) -> Estimate {
        let Solved {
            tick,
            pose,
            platform_acc,
            base_acc,
            valid,
            base_ok,
            rejected,
            ..
        } = *solved;
        // Ground mode: gravity, through the channels' scale and axis errors
        // and the PSDs' zero error, leaves a constant in both solves (mg for
        // 0.5° of axis error), which a quiet base and a levitated platform
        // show during the levelling window (`level.rs`). Removed here, before
        // the filter: a constant the filter's correction had to absorb would
        // reach the fused acceleration through the fusion low-pass's 1 s
        // transient, which no later mean removes cleanly.
        let levelled_platform = self.v2.platform_level.step(platform_acc, self.v2.rel_acc);
        // Without the base's accelerometers (a channel out) the filter's input
        // is the platform's acceleration alone, the base's being unknown: the
        // relative motion then comes from the PSDs (`filter_step`), the
        // absolute from the platform's set. A base channel cannot be told
        // from the platform's by the cross-check, so that case never reaches
        // here: it leaves the pair out.
        let base_acc = if base_ok { base_acc } else { [0.0; 6] };
        let levelled_base = if base_ok {
            self.v2.base_level.step(base_acc, [0.0; 6])
        } else {
            base_acc
        };
        let (u, a_p) = self.filter_input(&pose, levelled_platform, levelled_base, base_ok);
        if base_ok {
            self.v2.tilt_rad = self.base_tilt(base_acc);
        }
        let base_tilt_rad = self.v2.tilt_rad;
        let was_started = self.started;
        let accel_ok = valid == validity::VALID || valid == validity::ACCEL_ONLY;
        let input = match (accel_ok, base_ok) {
            (true, true) => Input::Known,
            (true, false) => Input::BaseUnknown,
            (false, _) => Input::Unknown,
        };
        let correction = self.filter_step(pose, u, input);
        let v2 = &mut self.v2;
        if input != Input::Known {
            // Back on the accelerometers, the filter re-converges first (as
            // after missed ticks).
            v2.settle_ticks = v2.ticks.saturating_add(1 + v2.settle_len);
        }
        v2.u_prev = u;
        v2.ticks = v2.ticks.saturating_add(1);
        let fusing = v2.ticks > v2.settle_ticks;
        let mut out = Estimate {
            tick: tick.index,
            base_acc,
            platform_acc_measured: platform_acc,
            base_tilt_rad,
            valid,
            rejected_channels: rejected,
            ..Default::default()
        };
        let mut lp = [0.0; 6];
        let fused: [f64; 6] = std::array::from_fn(|i| {
            if !base_ok {
                // v1's read-out: the platform's own set (docs/faults.md,
                // "A base channel lost"). Two read-outs that also took a bias
                // off did worse, measured: holding the fusion's last offset,
                // w·(δ̂ − l), carried the base's bias (δ is the difference of
                // both sets' biases) into the platform's acceleration, gap
                // use 0.58 against 0.34 in table2 over 10–20 s; the platform
                // set's bias seen by the PSDs, L(u) − d/dt L(v̂) below
                // 0.01 Hz, rectified the noise of the rotating-frame terms
                // (ω_b = ω_p − ω_rel, from the filter's velocity): 0.83
                // against 0.62 in quiet over 300 s. The bias it would remove
                // is 0.1 µg plus 0.05 µg/√s.
                return a_p[i];
            }
            let c = if fusing { correction[i] } else { 0.0 };
            lp[i] = v2.fusion[i].step(&v2.lowpass, c);
            a_p[i] - v2.noise[i].fusion_weight * (v2.kf[i].z[2] - lp[i])
        });
        // The acceleration the PSDs do not see stands in one channel: a bias
        // step there, in the base's set or the platform's (`crosscheck.rs`).
        if fusing && input == Input::Known {
            let level = solved.accel_level_mps2;
            if let Some(j) = self
                .crosscheck
                .update(&self.geometry.accel_matrix, &lp, level)
            {
                self.monitor.exclude((1 << j) | (1 << (6 + j)));
            }
        }
        // The platform's own motion for the levelling: what the filter's
        // velocity gained since the last tick counted. Not while the filter
        // settles (after the start, after missed ticks): its velocity then
        // converges from a prior, which is no motion (differentiated PSD
        // noise of mm/s). The first tick counted takes the whole gain since
        // the start, when the platform was at rest (velocity 0), so a sag in
        // the first 0.1 s is not lost. Only while the levelling averages (in
        // orbit, and after the window, nothing reads it).
        v2.rel_acc = if !v2.platform_level.averaging() {
            [0.0; 6]
        } else if was_started && fusing {
            let gained = std::array::from_fn(|i| (v2.kf[i].z[1] - v2.level_v[i]) / self.dt_s);
            v2.level_v = std::array::from_fn(|i| v2.kf[i].z[1]);
            gained
        } else {
            [0.0; 6]
        };
        for (i, &fused) in fused.iter().enumerate() {
            let kf = &v2.kf[i];
            let (av, ax) = self.abs[i].step(fused);
            out.platform_acc[i] = fused;
            out.abs_vel[i] = av;
            out.abs_disp[i] = ax;
            out.rel_pose[i] = kf.z[0];
            out.rel_vel[i] = kf.z[1];
            out.accel_bias_diff[i] = kf.z[2];
            out.rel_pose_std[i] = kf.p[0].max(0.0).sqrt();
            out.rel_vel_std[i] = kf.p[3].max(0.0).sqrt();
        }
        out
    }

    /// The filter's input u = [r̈, θ̈] (the relative acceleration, base frame)
    /// from the solved accelerations, and the platform's acceleration cleared
    /// of its centripetal terms: `(u, a_p)`. Steps the base-rate integrators.
    /// `base_known` false: `base_acc` is unknown (zero), the platform's rate
    /// comes from its own angular acceleration.
    fn filter_input(
        &mut self,
        pose: &Pose,
        platform_acc: [f64; 6],
        base_acc: [f64; 6],
        base_known: bool,
    ) -> ([f64; 6], [f64; 6]) {
        let dt = self.dt_s;
        // Rotating-frame kinematics. The PSDs measure the platform in the base
        // frame, which turns; the accelerometers measure each body in its own
        // frame, with the centripetal terms of their offsets. Products of the
        // base's rotation and the relative motion rectify (5 Hz × 5 Hz → DC)
        // and would reach the fused acceleration as an offset.
        //
        // Every factor of a product is taken at tick k: a factor a tick late
        // shifts the product's rectified part by ω·dt of itself (0.6 % at 5 Hz).
        // r_k: this tick's pose, else the prediction; v_k ≈ v̂_{k−1} + dt·u_{k−1};
        // ω_b: the leaky integral of α_b up to tick k.
        let kf = &self.v2.kf;
        let v: [f64; 6] = std::array::from_fn(|i| kf[i].z[1] + dt * self.v2.u_prev[i]);
        let r: [f64; 6] = match pose {
            Some((y, _)) => *y,
            None => std::array::from_fn(|i| kf[i].z[0] + dt * kf[i].z[1]),
        };
        let w_b_prev = DVec3::new(
            self.v2.base_rate[0].y,
            self.v2.base_rate[1].y,
            self.v2.base_rate[2].y,
        );
        let w_rel = DVec3::new(v[3], v[4], v[5]);
        if !base_known {
            return self.filter_input_base_unknown(r, v, platform_acc);
        }
        let cb = self.centripetal(w_b_prev);
        let cp = self.centripetal(w_rel + w_b_prev);
        let a_b: [f64; 6] = std::array::from_fn(|i| base_acc[i] - cb[i]);
        let a_p: [f64; 6] = std::array::from_fn(|i| platform_acc[i] - cp[i]);
        let w_b = DVec3::new(
            self.v2.base_rate[0].leaky_step(a_b[3]),
            self.v2.base_rate[1].leaky_step(a_b[4]),
            self.v2.base_rate[2].leaky_step(a_b[5]),
        );
        let decay = self.v2.base_level_decay;
        for (ms, a) in self.v2.base_mean_square.iter_mut().zip(a_b) {
            *ms = decay * *ms + (1.0 - decay) * a * a;
        }
        let theta = DVec3::new(r[3], r[4], r[5]);
        let (lin_p, ang_p) = (
            DVec3::new(a_p[0], a_p[1], a_p[2]),
            DVec3::new(a_p[3], a_p[4], a_p[5]),
        );
        let (lin_b, alpha_b) = (
            DVec3::new(a_b[0], a_b[1], a_b[2]),
            DVec3::new(a_b[3], a_b[4], a_b[5]),
        );
        let (r_lin, v_lin) = (DVec3::new(r[0], r[1], r[2]), DVec3::new(v[0], v[1], v[2]));
        // r̈ = C_rel a_p − a_b − 2ω_b×ṙ − α_b×r − ω_b×(ω_b×r)     (base frame)
        // θ̈ ≈ α_p − α_b + θ×α_b + ω_rel×ω_b                       (small angles)
        let u_lin = lin_p + theta.cross(lin_p)
            - lin_b
            - 2.0 * w_b.cross(v_lin)
            - alpha_b.cross(r_lin)
            - w_b.cross(w_b.cross(r_lin));
        let u_ang = ang_p - alpha_b + theta.cross(alpha_b) + w_rel.cross(w_b);
        let u = [u_lin.x, u_lin.y, u_lin.z, u_ang.x, u_ang.y, u_ang.z];
        (u, a_p)
    }

    /// `filter_input` without the base's acceleration. The platform's
    /// centripetal terms need its absolute rate, ω_rel + ω_b until now: with
    /// ω_b unknown, ω_rel alone would rectify the base's 5 Hz rocking into a
    /// constant acceleration (0.15 mg in table2, which drove the platform 4 mm
    /// off centre in 4 s, measured). So the platform's rate is integrated from
    /// its own angular acceleration, started at ω_rel + ω_b, and the base's is
    /// what is left, ω_p − ω_rel. The base's acceleration in u is taken as 0:
    /// the filter runs on it as an unknown input (`filter_step`).
    fn filter_input_base_unknown(
        &mut self,
        r: [f64; 6],
        v: [f64; 6],
        platform_acc: [f64; 6],
    ) -> ([f64; 6], [f64; 6]) {
        let dt = self.dt_s;
        let w_rel = DVec3::new(v[3], v[4], v[5]);
        let base_rate = &self.v2.base_rate;
        let rate = *self.v2.platform_rate.get_or_insert_with(|| {
            let mut p = [Section::leaky(2.0 * std::f64::consts::PI * BASE_RATE_CORNER_HZ, dt); 3];
            for (j, s) in p.iter_mut().enumerate() {
                s.y = base_rate[j].y + w_rel[j];
            }
            p
        });
        let w_p_prev = DVec3::new(rate[0].y, rate[1].y, rate[2].y);
        let cp = self.centripetal(w_p_prev);
        let a_p: [f64; 6] = std::array::from_fn(|i| platform_acc[i] - cp[i]);
        let rate = self.v2.platform_rate.as_mut().expect("set above");
        let w_p = DVec3::new(
            rate[0].leaky_step(a_p[3]),
            rate[1].leaky_step(a_p[4]),
            rate[2].leaky_step(a_p[5]),
        );
        let w_b = w_p - w_rel;
        for (j, s) in self.v2.base_rate.iter_mut().enumerate() {
            s.y = w_b[j];
        }
        let theta = DVec3::new(r[3], r[4], r[5]);
        let (lin_p, ang_p) = (
            DVec3::new(a_p[0], a_p[1], a_p[2]),
            DVec3::new(a_p[3], a_p[4], a_p[5]),
        );
        let (r_lin, v_lin) = (DVec3::new(r[0], r[1], r[2]), DVec3::new(v[0], v[1], v[2]));
        let u_lin =
            lin_p + theta.cross(lin_p) - 2.0 * w_b.cross(v_lin) - w_b.cross(w_b.cross(r_lin));
        let u_ang = ang_p + w_rel.cross(w_b);
        ([u_lin.x, u_lin.y, u_lin.z, u_ang.x, u_ang.y, u_ang.z], a_p)
    }

    /// The base's tilt [θx, θy] (rad) from its specific force, or zero
    /// without gravity.
    fn base_tilt(&mut self, base_acc: [f64; 6]) -> [f64; 2] {
        let gravity = self.gravity_m_per_s2;
        let v2 = &mut self.v2;
        // Base tilt (ground mode): the low frequencies of the base's specific
        // force f = a − g are gravity's direction in the base frame,
        // f = g·(−sin θy, sin θx cos θy, cos θx cos θy) (`attitude_matrix`).
        // `base_acc` had a level gravity put back (a = f − g ẑ).
        // In orbit (no gravity) there is no tilt to see: nothing to run.
        if gravity > 0.0 {
            let force = [base_acc[0], base_acc[1], base_acc[2] + gravity];
            if !self.started {
                v2.tilt = force.map(|f| [BiquadState::at_rest(f); 2]);
            }
            let lp: [f64; 3] = std::array::from_fn(|j| {
                let [s1, s2] = &mut v2.tilt[j];
                s2.step(&v2.tilt_lowpass, s1.step(&v2.tilt_lowpass, force[j]))
            });
            [lp[1].atan2(lp[2]), (-lp[0]).atan2(lp[1].hypot(lp[2]))]
        } else {
            [0.0; 2]
        }
    }

    /// Start the filters (the first tick), or predict them with `u` and
    /// update them with `pose`: the acceleration correction per DOF, zero on
    /// the first tick and without a pose. Without the accelerometers
    /// ([`Input::Unknown`]) the filters predict with an unknown input (0,
    /// variance [`MISSED_ACCEL_SIGMA`]²), so the velocity is the PSD pose's,
    /// and the correction is zero; without the base's ([`Input::BaseUnknown`])
    /// the same, on the platform's acceleration.
    fn filter_step(&mut self, pose: Pose, u: [f64; 6], input: Input) -> [f64; 6] {
        let dt = self.dt_s;
        let v2 = &mut self.v2;
        let mut correction = [0.0; 6];
        if !self.started {
            // Start at the first pose (or at the centre without one), at rest
            // relative to the base, with the prior covariance.
            for i in 0..6 {
                v2.kf[i] = DofKf::new(&v2.noise[i], dt);
                match pose {
                    Some((y, cov)) => {
                        v2.kf[i].z[0] = y[i];
                        v2.kf[i].p[0] = cov[i] * v2.noise[i].psd_channel_var;
                    }
                    None => v2.kf[i].p[0] = self.psd_range_m * self.psd_range_m,
                }
            }
            self.started = true;
        } else {
            let q_unknown = MISSED_ACCEL_SIGMA * MISSED_ACCEL_SIGMA;
            for i in 0..6 {
                let kf = &mut v2.kf[i];
                if input != Input::Known {
                    let (u_known, q) = if input == Input::BaseUnknown {
                        let m2 = BASE_UNKNOWN_MARGIN * BASE_UNKNOWN_MARGIN;
                        (u[i], m2 * v2.base_mean_square[i])
                    } else {
                        (0.0, q_unknown)
                    };
                    kf.predict_with(u_known, q.max(v2.noise[i].q_accel));
                    if let Some((y, cov)) = &pose {
                        kf.update(y[i], cov[i] * v2.noise[i].psd_channel_var);
                    }
                    continue;
                }
                kf.predict(u[i]);
                if let Some((y, cov)) = &pose {
                    let r = cov[i] * v2.noise[i].psd_channel_var;
                    // The model takes u_k as the acceleration over (k−1, k]; the
                    // velocity gained is really dt·(u_{k−1} + u_k)/2, so the
                    // correction carries −(u_k − u_{k−1})/2, which is not an
                    // accelerometer error: put it back (its noise, a difference,
                    // has no power at low frequency).
                    correction[i] = kf.update(y[i], r) / dt + 0.5 * (u[i] - v2.u_prev[i]);
                }
            }
        }
        correction
    }

    /// v2 through a tick whose sensors never came (`Node::step_missed` says
    /// why): the filters predict with an unknown input and no pose, the other
    /// filters step on zero, and the fusion correction is held at 0 again.
    pub(crate) fn step_missed_v2(&mut self) {
        let v2 = &mut self.v2;
        let q = MISSED_ACCEL_SIGMA * MISSED_ACCEL_SIGMA;
        for i in 0..6 {
            v2.kf[i].predict_with(0.0, q.max(v2.noise[i].q_accel));
            v2.fusion[i].step(&v2.lowpass, 0.0);
            self.abs[i].step(0.0);
        }
        for r in &mut v2.base_rate {
            r.leaky_step(0.0);
        }
        v2.u_prev = [0.0; 6];
        v2.ticks = v2.ticks.saturating_add(1);
        // When the sensors return, the filter re-converges from a grown
        // covariance: its velocity corrections are then the prediction's
        // error, not the accelerometers', and must not reach the fused
        // acceleration (as at the start).
        v2.settle_ticks = v2.ticks.saturating_add(v2.settle_len);
    }
}
