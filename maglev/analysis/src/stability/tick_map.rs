//! The tick map: one control tick of the loop about rest as a matrix, the
//! nodes stepped in the order the one-thread loop declares (`sim::STAGES`).

use maglev_launch::sim::{Stage, STAGES};
use model::kinematics::skew;
use model::linear::linearize;
use model::{Mat6, Params, Vec6};
use msgs::Topic;
use nalgebra::DMatrix;
use smc::{Blend, ControlFile, CrossoverFilter6};

use super::coil::{CoilCircuit, STATES_PER_DOF};
use super::stiffness::{gradient_stiffness, rest_currents_a, weight_stiffness};
use super::{zoh, AsBuilt, EstimatorModel, FILTERS, PLANT};

/// The loop about rest: everything one column of the tick map needs.
struct LinearLoop<'a> {
    estimator: &'a EstimatorModel,
    /// Plant states: q, q̇, w, and with a circuit drive its back-EMF states
    /// ([`plant_states`]).
    plant_n: usize,
    /// Number of states, first estimator state, estimator states per DOF,
    /// first filter state, first delayed command (`latency` of them, 6
    /// states each, the newest first).
    n: usize,
    est0: usize,
    per_dof: usize,
    filt0: usize,
    delay0: usize,
    latency: usize,
    /// First front-end state, and states per signal (12 signals: the pose
    /// and the acceleration the estimator reads, per DOF).
    front0: usize,
    front: FrontEnd,
    dt: f64,
    /// The plant as built (M, C, K of the truth; K less the force
    /// constant's gradient stiffness where rest currents flow).
    lin: model::linear::Linearized,
    minv: Mat6,
    /// The paper's M, C, K at rest (the controllers' model terms).
    mx: Mat6,
    cx: Mat6,
    kx: Mat6,
    /// The nominal allocator's wrench about the nominal CoM → what the
    /// coils make about the true origin.
    to_plant: Mat6,
    psd_map: Mat6,
    accel_map: Mat6,
    /// The plant over one tick with the coil command held.
    phi: DMatrix<f64>,
    gamma: DMatrix<f64>,
    kp_a: f64,
    kv_a: f64,
    kp_r: f64,
    kv_r: f64,
    banks: [CrossoverFilter6; 2],
    weights: [f64; 2],
    /// Gravity (m/s², 0 in orbit) and the nominal weight the allocator's
    /// bias currents carry (N): on the ground a tilt the PSDs misread turns
    /// that weight sideways and puts gravity into the solved acceleration
    /// ([`LinearLoop::gravity_wrench`]).
    gravity: f64,
    weight_n: f64,
}

/// Every sensor channel's anti-alias filter and ADC delay. The same on
/// every channel, and linear, so the pose and acceleration the estimator
/// solves from the channels pass through it unchanged in form.
#[derive(Clone)]
struct FrontEnd {
    filter: Option<plant::sensor_chain::Biquad>,
    /// (m, a): y = (1 − a)·x_{k−m} + a·x_{k−m−1}, with m + 1 past inputs kept.
    delay: Option<(usize, f64)>,
}

impl FrontEnd {
    fn new(built: &AsBuilt, rate_hz: f64) -> Self {
        let filter = (built.anti_alias_hz > 0.0)
            .then(|| plant::sensor_chain::Biquad::new_lowpass(built.anti_alias_hz, rate_hz).ok())
            .flatten();
        let delay = (built.adc_delay_s > 0.0)
            .then(|| plant::sensor_chain::Delay::new(built.adc_delay_s, rate_hz).ok())
            .flatten()
            .map(|d| d.taps());
        FrontEnd { filter, delay }
    }

    fn per_signal(&self) -> usize {
        self.filter.as_ref().map_or(0, |_| 2) + self.delay.map_or(0, |(m, _)| m + 1)
    }
}

/// Plant states: q, q̇ and the lag's wrench w (18), then with a circuit
/// drive the back-EMF's η and z per DOF (12 more, `coil`).
fn plant_states(built: &AsBuilt) -> usize {
    PLANT + built.coil.as_ref().map_or(0, |_| 6 * STATES_PER_DOF)
}

/// Number of states of the tick map.
pub(super) fn states(built: &AsBuilt, control: &ControlFile, estimator: &EstimatorModel) -> usize {
    plant_states(built)
        + estimator.states()
        + FILTERS
        + 6 * built.latency_ticks as usize
        + 12 * FrontEnd::new(built, control.rate_hz).per_signal()
}

/// The estimate about rest: relative pose and velocity, and the platform
/// acceleration the absolute loop integrates.
#[derive(Clone, Copy)]
struct LinearEstimate {
    rel_pose: Vec6,
    rel_vel: Vec6,
    abs_acc: Vec6,
}

/// The linear model's values of what the stages of one tick have published
/// so far (the supervisor's output is the centring weight, held constant).
#[derive(Default)]
struct Published {
    estimate: Option<LinearEstimate>,
    /// Per blend, the absolute loop's wrench and the relative loop's.
    wrench_abs: Option<[Vec6; 2]>,
    wrench_rel: Option<[Vec6; 2]>,
    coils: Option<Vec6>,
}

/// A value of the model whose topic a stage reads: there once the ports
/// are checked, unless the model reads what its node does not declare.
fn read<T: Copy>(what: Option<T>, stage: Stage) -> T {
    what.unwrap_or_else(|| panic!("the model of {stage:?} reads beyond its declared ports"))
}

impl<'a> LinearLoop<'a> {
    fn new(
        params: &Params,
        built: &AsBuilt,
        control: &ControlFile,
        estimator: &'a EstimatorModel,
        centring_weight: f64,
    ) -> Self {
        let dt = 1.0 / control.rate_hz;
        let truth = &built.params;
        let gravity = truth.gravity_m_per_s2;
        let weight_n = params.mass_kg * gravity;
        let mut lin = linearize(truth);
        if gravity > 0.0 {
            // The bias currents' weight force turns with the platform's true
            // attitude at once; the allocator turns it back by the attitude
            // it estimates (in `allocate`, through the lag). A force of the
            // coils, so in K too: the accelerometers feel the coils, and
            // gravity, put back along the PSD attitude, then cancels it
            // where the PSDs are right. Beside K (as until issue 11 session
            // 5) the modelled accelerometers missed the turned support, read
            // −g·θ of false acceleration and called plants unstable that the
            // nonlinear loop held.
            lin.stiffness -= weight_stiffness(weight_n, truth.com_offset_m);
        }
        // The truth's force constants change with the coils' places in their
        // gaps where the bias currents flow: a stiffness of the plant as
        // built, which the accelerometers feel as they feel the cables'
        // (so it is in K, which `estimator_step` reads them from), and which
        // the allocator, linear about the centre, does not know.
        lin.stiffness -= gradient_stiffness(truth, &rest_currents_a(params, weight_n));
        let minv = lin.mass.try_inverse().expect("mass matrix is invertible");
        // The controllers' model terms are the nominal ones.
        let (mx, cx, kx) =
            model::dynamics::paper_matrices(params, glam::DVec3::ZERO, glam::DVec3::ZERO);
        // Moment about the true CoM → about the origin: M_o = M_cm + r_c × F.
        let mut t = Mat6::identity();
        let rc = skew(truth.com_offset_m);
        for i in 0..3 {
            for j in 0..3 {
                t[(3 + i, j)] = rc.col(j)[i];
            }
        }
        // Plant: p = [q, q̇, w], q̈ = M⁻¹(w − C q̇ − K q), ẇ = (w_cmd − w)/τ.
        let tau = truth.amplifier_time_constant_s;
        let plant_n = plant_states(built);
        let mut a = DMatrix::<f64>::zeros(plant_n, plant_n);
        let mut b = DMatrix::<f64>::zeros(plant_n, 6);
        let mk = -minv * lin.stiffness;
        let mc = -minv * lin.damping;
        for i in 0..6 {
            a[(i, 6 + i)] = 1.0;
            a[(12 + i, 12 + i)] = -1.0 / tau;
            b[(12 + i, i)] = 1.0 / tau;
            for j in 0..6 {
                a[(6 + i, j)] = mk[(i, j)];
                a[(6 + i, 6 + j)] = mc[(i, j)];
                a[(6 + i, 12 + j)] = minv[(i, j)];
            }
        }
        if let Some(circuit) = &built.coil {
            // p = [q, q̇, w, (η, z) per DOF]: the back-EMF states are driven
            // by q̇ and their wrench z adds to w in q̈ (`coil`).
            let (ac, bc) = circuit.continuous(tau);
            a.view_mut((PLANT, PLANT), (ac.nrows(), ac.ncols()))
                .copy_from(&ac);
            a.view_mut((PLANT, 6), (bc.nrows(), 6)).copy_from(&bc);
            for i in 0..6 {
                for j in 0..6 {
                    a[(6 + i, PLANT + CoilCircuit::wrench_index(j))] = minv[(i, j)];
                }
            }
        }
        let (phi, gamma) = zoh(&a, &b, dt);
        let gains = |g: &smc::SlidingGains| (g.linear_stiffness(), g.linear_damping());
        let (kp_a, kv_a) = gains(&control.abs);
        let (kp_r, kv_r) = gains(&control.rel);
        let latency = built.latency_ticks as usize;
        let front = FrontEnd::new(built, control.rate_hz);
        let delay0 = plant_n + estimator.states() + FILTERS;
        LinearLoop {
            estimator,
            plant_n,
            n: states(built, control, estimator),
            est0: plant_n,
            per_dof: estimator.per_dof(),
            filt0: plant_n + estimator.states(),
            delay0,
            latency,
            front0: delay0 + 6 * latency,
            front,
            dt,
            lin,
            minv,
            mx,
            cx,
            kx,
            to_plant: t * built.wrench_gain,
            psd_map: built.psd_map,
            accel_map: built.accel_map,
            phi,
            gamma,
            kp_a,
            kv_a,
            kp_r,
            kv_r,
            banks: [
                CrossoverFilter6::for_blend(control, Blend::Isolation),
                CrossoverFilter6::for_blend(control, Blend::Centring),
            ],
            weights: [1.0 - centring_weight, centring_weight],
            gravity,
            weight_n,
        }
    }

    /// First state of filter bank `k` (abs isolation, rel isolation, abs
    /// centring, rel centring), channel `i`.
    fn bank(&self, k: usize, i: usize) -> usize {
        self.filt0 + 24 * k + 4 * i
    }

    /// The estimator's step from the sensors at t_k: the PSDs read q, the
    /// accelerometers q̈ (base at rest: a_b = 0, so a_p − a_b = q̈), each
    /// through the sensors as mounted.
    fn estimator_step(&self, s: &[f64], out: &mut [f64]) -> LinearEstimate {
        let dt = self.dt;
        let q_true = Vec6::from_fn(|i, _| s[i]);
        let qd = Vec6::from_fn(|i, _| s[6 + i]);
        let w = self.wrench(s);
        let acc_true = self.minv * (w - self.lin.damping * qd - self.lin.stiffness * q_true);
        let q_read: Vec6 = self.psd_map * q_true;
        // On the ground the channels read the specific force, gravity tilted
        // by the true attitude, (−gθ_y, gθ_x) on x, y (small angles), and
        // the estimator puts gravity back along the attitude its PSDs read
        // this tick: (+gθ_y, −gθ_x) of the front-ended pose. Equal when the
        // PSDs are right; a PSD axis error makes the difference.
        let g = self.gravity;
        let mut specific = acc_true;
        specific[0] -= g * q_true[4];
        specific[1] += g * q_true[3];
        let acc_read: Vec6 = self.accel_map * specific;
        let q = Vec6::from_fn(|i, _| self.front_end(i, q_read[i], s, out));
        let mut acc = Vec6::from_fn(|i, _| self.front_end(6 + i, acc_read[i], s, out));
        acc[0] += g * q[4];
        acc[1] -= g * q[3];
        let mut e = LinearEstimate {
            rel_pose: Vec6::zeros(),
            rel_vel: Vec6::zeros(),
            abs_acc: Vec6::zeros(),
        };
        for i in 0..6 {
            let o = self.est0 + self.per_dof * i;
            match self.estimator {
                EstimatorModel::V1 { observer_hz } => {
                    // Complementary observer; the pose is the PSD solve.
                    let w_o = 2.0 * std::f64::consts::PI * observer_hz;
                    let (l1, l2) = (std::f64::consts::SQRT_2 * w_o, w_o * w_o);
                    let (xh, vh) = (s[o], s[o + 1]);
                    let innov = q[i] - xh;
                    out[o] = xh + dt * (vh + l1 * innov);
                    out[o + 1] = vh + dt * (acc[i] + l2 * innov);
                    e.rel_pose[i] = q[i];
                    e.rel_vel[i] = out[o + 1];
                    e.abs_acc[i] = acc[i];
                }
                EstimatorModel::V2 { steady } => {
                    // The order of `Estimator::step_v2`: predict with u_k,
                    // update with the pose y_k, the velocity correction and
                    // the half-tick term, the fusion low-pass (direct form I),
                    // the fused read-out.
                    let k = &steady[i];
                    let u = acc[i];
                    let z = [s[o], s[o + 1], s[o + 2]];
                    let u_prev = s[o + 3];
                    let (lp_u1, lp_u2, lp_y1, lp_y2) = (s[o + 4], s[o + 5], s[o + 6], s[o + 7]);
                    let prior: [f64; 3] = std::array::from_fn(|r| {
                        (0..3).map(|c| k.f[r][c] * z[c]).sum::<f64>() + k.b[r] * u
                    });
                    let nu = q[i] - prior[0];
                    let post: [f64; 3] = std::array::from_fn(|r| prior[r] + k.gain[r] * nu);
                    let c = k.gain[1] * nu / k.dt_s + 0.5 * (u - u_prev);
                    let lp = &k.lowpass;
                    let l = lp.b[0] * c + lp.b[1] * lp_u1 + lp.b[2] * lp_u2
                        - lp.a[0] * lp_y1
                        - lp.a[1] * lp_y2;
                    out[o..o + 3].copy_from_slice(&post);
                    out[o + 3] = u;
                    out[o + 4..o + 8].copy_from_slice(&[c, lp_u1, l, lp_y1]);
                    e.rel_pose[i] = post[0];
                    e.rel_vel[i] = post[1];
                    e.abs_acc[i] = acc[i] - k.fusion_weight * (post[2] - l);
                }
            }
        }
        e
    }

    /// The wrench on the platform about the origin in state `s`: the lag's,
    /// and with a circuit drive the back-EMF's on top.
    fn wrench(&self, s: &[f64]) -> Vec6 {
        Vec6::from_fn(|i, _| {
            let back_emf = if self.plant_n > PLANT {
                s[PLANT + CoilCircuit::wrench_index(i)]
            } else {
                0.0
            };
            s[12 + i] + back_emf
        })
    }

    /// Signal `j` (pose 0–5, acceleration 6–11) through the front end.
    fn front_end(&self, j: usize, x: f64, s: &[f64], out: &mut [f64]) -> f64 {
        let mut at = self.front0 + self.front.per_signal() * j;
        let mut v = x;
        if let Some(f) = &self.front.filter {
            let mut f = f.clone();
            f.set_state([s[at], s[at + 1]]);
            v = f.next(v);
            out[at..at + 2].copy_from_slice(&f.state());
            at += 2;
        }
        if let Some((m, a)) = self.front.delay {
            // s[at + i] holds the input of i + 1 ticks ago.
            let xm = if m == 0 { v } else { s[at + m - 1] };
            let xm1 = s[at + m];
            out[at] = v;
            out[at + 1..at + m + 1].copy_from_slice(&s[at..at + m]);
            v = if a == 0.0 {
                xm
            } else {
                (1.0 - a) * xm + a * xm1
            };
        }
        v
    }

    /// The absolute loop in each blend: the band-passed acceleration
    /// feedback, through the paper's M.
    fn abs_step(&self, e: &LinearEstimate, s: &[f64], out: &mut [f64]) -> [Vec6; 2] {
        std::array::from_fn(|b| {
            let mut a_abs = Vec6::zeros();
            for i in 0..6 {
                let mut f = self.banks[b].channels[i];
                let o = self.bank(2 * b, i);
                f.set_state([s[o], s[o + 1], s[o + 2], s[o + 3]]);
                let band = f.update(e.abs_acc[i]);
                out[o..o + 4].copy_from_slice(&f.state());
                a_abs[i] = -(self.kp_a * band.high_over_s2 + self.kv_a * band.high_over_s);
            }
            self.mx * a_abs
        })
    }

    /// The relative loop in each blend: the low-passed pose feedback.
    fn rel_step(&self, e: &LinearEstimate, s: &[f64], out: &mut [f64]) -> [Vec6; 2] {
        let mut lp_fb_in = Vec6::zeros();
        for i in 0..6 {
            lp_fb_in[i] = -(self.kp_r * e.rel_pose[i] + self.kv_r * e.rel_vel[i]);
        }
        let fb: Vec6 = self.mx * lp_fb_in;
        std::array::from_fn(|b| {
            let mut low_fb = Vec6::zeros();
            for i in 0..6 {
                let mut f = self.banks[b].channels[i];
                let o = self.bank(2 * b + 1, i);
                f.set_state([s[o], s[o + 1], s[o + 2], s[o + 3]]);
                low_fb[i] = f.update(fb[i]).low;
                out[o..o + 4].copy_from_slice(&f.state());
            }
            low_fb
        })
    }

    /// The allocator: the mix of the two blends (Isolate), as a wrench about
    /// the origin. The model filters' outputs sum to the cable cancellation
    /// exactly in each blend (see [`FILTERS`]), so in any mix of them.
    fn allocate(&self, e: &LinearEstimate, abs: &[Vec6; 2], rel: &[Vec6; 2]) -> Vec6 {
        let cancel: Vec6 = self.cx * e.rel_vel + self.kx * e.rel_pose;
        let mut wrench_cm: Vec6 = cancel;
        if self.gravity > 0.0 {
            // The weight wrench solved at the estimated attitude: turned
            // back by it (the plant turns it forward by the true one).
            wrench_cm[0] -= self.weight_n * e.rel_pose[4];
            wrench_cm[1] += self.weight_n * e.rel_pose[3];
        }
        for b in 0..2 {
            wrench_cm += self.weights[b] * (abs[b] + rel[b]);
        }
        self.to_plant * wrench_cm
    }

    /// One tick from state `s`, the nodes stepped in `stages`' order, then
    /// the plant over [k, k+1) with the coil command held. A stage that reads
    /// what no earlier stage published is an error.
    fn step(&self, s: &[f64], stages: &[Stage]) -> Result<Vec<f64>, String> {
        self.step_open(s, stages, None).map(|(out, _)| out)
    }

    /// [`Self::step`] with the loops opened at the plant's wrench input:
    /// `open = Some(u)` puts `u` there in place of the command, and the
    /// command the loop would have applied is returned beside the next state
    /// (zero with the loops closed).
    fn step_open(
        &self,
        s: &[f64],
        stages: &[Stage],
        open: Option<Vec6>,
    ) -> Result<(Vec<f64>, Vec6), String> {
        let mut out = vec![0.0; self.n];
        let mut p = Published::default();
        // The plant's sensors start the tick; each stage reads what its
        // node declares (`runtime::Ports`) and publishes its output.
        let mut published = vec![Topic::Sensors];
        for &stage in stages {
            let (inputs, output) = stage.ports();
            if let Some(t) = inputs.iter().find(|t| !published.contains(t)) {
                return Err(format!("{stage:?} reads {t} before it is published"));
            }
            published.push(output);
            match stage {
                Stage::Estimator => p.estimate = Some(self.estimator_step(s, &mut out)),
                Stage::Supervisor => {}
                Stage::ControllerAbs => {
                    let e = read(p.estimate, stage);
                    p.wrench_abs = Some(self.abs_step(&e, s, &mut out));
                }
                Stage::ControllerRel => {
                    let e = read(p.estimate, stage);
                    p.wrench_rel = Some(self.rel_step(&e, s, &mut out));
                }
                Stage::Allocator => {
                    let (abs, rel) = (read(p.wrench_abs, stage), read(p.wrench_rel, stage));
                    let e = read(p.estimate, stage);
                    p.coils = Some(self.allocate(&e, &abs, &rel));
                }
            }
        }
        let computed = p
            .coils
            .ok_or("no stage published the coils the plant reads")?;
        // The compute latency: the command acting is the oldest delayed one.
        let mut w_cmd = if self.latency == 0 {
            computed
        } else {
            let oldest = self.delay0 + 6 * (self.latency - 1);
            let acting = Vec6::from_fn(|i, _| s[oldest + i]);
            // Each delayed command moves one place older; the computed one
            // is the newest.
            let (d0, len) = (self.delay0, 6 * (self.latency - 1));
            out[d0 + 6..d0 + 6 + len].copy_from_slice(&s[d0..d0 + len]);
            out[d0..d0 + 6].copy_from_slice(computed.as_slice());
            acting
        };
        let returned = match open {
            Some(u) => std::mem::replace(&mut w_cmd, u),
            None => Vec6::zeros(),
        };
        let pv = nalgebra::DVector::from_vec(s[..self.plant_n].to_vec());
        let uv = nalgebra::DVector::from_iterator(6, w_cmd.iter().copied());
        let next = &self.phi * pv + &self.gamma * uv;
        out[..self.plant_n].copy_from_slice(next.as_slice());
        Ok((out, returned))
    }

    /// The map, one basis vector of the state at a time (the loop is linear
    /// here, so the columns are exact).
    fn map(&self, stages: &[Stage]) -> Result<DMatrix<f64>, String> {
        let n = self.n;
        let mut m = DMatrix::<f64>::zeros(n, n);
        let mut e = vec![0.0; n];
        for j in 0..n {
            e[j] = 1.0;
            let col = self.step(&e, stages)?;
            e[j] = 0.0;
            for i in 0..n {
                m[(i, j)] = col[i];
            }
        }
        Ok(m)
    }
}

/// The loops opened at the plant's wrench input, as a state-space model
/// over one tick: x⁺ = A x + B u, y = C x, where u (one entry per DOF, or
/// per loop) is put in place of the command and y is the command the loop
/// computes (closing the loops is u = y, giving the tick map).
pub struct OpenLoops {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
}

/// The loop of [`tick_map`] opened at every DOF's wrench input.
pub fn open_loops(
    params: &Params,
    built: &AsBuilt,
    control: &ControlFile,
    estimator: &EstimatorModel,
    centring_weight: f64,
) -> OpenLoops {
    let lin = LinearLoop::new(params, built, control, estimator, centring_weight);
    let n = lin.n;
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut c = DMatrix::<f64>::zeros(6, n);
    let mut e = vec![0.0; n];
    let declared = "the declared stages publish before they read (sim's test checks the ports)";
    for j in 0..n {
        e[j] = 1.0;
        let (col, y) = lin
            .step_open(&e, &STAGES, Some(Vec6::zeros()))
            .expect(declared);
        e[j] = 0.0;
        a.set_column(j, &nalgebra::DVector::from_vec(col));
        c.set_column(j, &y);
    }
    // The command acting now was computed from earlier sensors (one tick of
    // hold at least), so u reaches y through the state only: no D term.
    let mut b = DMatrix::<f64>::zeros(n, 6);
    for k in 0..6 {
        let (col, _) = lin
            .step_open(&e, &STAGES, Some(Vec6::from_fn(|i, _| f64::from(i == k))))
            .expect(declared);
        b.set_column(k, &nalgebra::DVector::from_vec(col));
    }
    OpenLoops { a, b, c }
}

/// The closed loop's tick map as a matrix, from the parameters, the control
/// gains, the estimator and the supervisor's centring weight (held constant:
/// 0 is the isolation blend alone, 1 the centring blend alone). The nodes
/// step in the order the one-thread loop declares (`sim::STAGES`).
pub fn tick_map(
    params: &Params,
    built: &AsBuilt,
    control: &ControlFile,
    estimator: &EstimatorModel,
    centring_weight: f64,
) -> DMatrix<f64> {
    LinearLoop::new(params, built, control, estimator, centring_weight)
        .map(&STAGES)
        .expect("the declared stages publish before they read (sim's test checks the ports)")
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::N_COILS;

    fn paper() -> maglev_launch::config::Loaded {
        use maglev_launch::config::{Loaded, Source};
        Loaded::load(&Source::paper(), &Source::scenario("table2").unwrap(), &[]).unwrap()
    }

    /// The map steps the nodes in the declared order; any order in which a
    /// node would read what is not yet published is refused, not modelled.
    #[test]
    fn the_tick_map_follows_the_declared_stages_and_refuses_another_order() {
        let cfg = paper();
        let est = EstimatorModel::V1 { observer_hz: 1.0 };
        let built = AsBuilt::nominal(&cfg.params, 1);
        let lin = LinearLoop::new(&cfg.params, &built, &cfg.config.control, &est, 0.5);
        let declared = lin.map(&STAGES).expect("the declared order");
        assert_eq!(declared.nrows(), PLANT + est.states() + FILTERS + 6);
        let mut swapped = STAGES;
        swapped.swap(0, 1);
        let e = lin.map(&swapped).unwrap_err();
        assert!(e.contains("Supervisor reads estimate"), "{e}");
        let mut late = STAGES;
        late.swap(3, 4);
        let e = lin.map(&late).unwrap_err();
        assert!(e.contains("Allocator reads wrench/rel"), "{e}");
        let e = lin.map(&STAGES[..4]).unwrap_err();
        assert!(e.contains("coils"), "{e}");
    }

    /// Opening the loops and closing them again (u = y) is the tick map
    /// itself, with the latency's states and without, with the circuit
    /// drive's back-EMF states and without.
    #[test]
    fn the_open_loops_closed_are_the_tick_map() {
        let cfg = paper();
        let est = EstimatorModel::V1 { observer_hz: 1.0 };
        for (latency, circuit) in [(0, false), (2, false), (1, true)] {
            let mut built = AsBuilt::nominal(&cfg.params, latency);
            if circuit {
                built.coil = CoilCircuit::new(&cfg.params, &circuit_drive());
            }
            let closed = tick_map(&cfg.params, &built, &cfg.config.control, &est, 0.5);
            let ol = open_loops(&cfg.params, &built, &cfg.config.control, &est, 0.5);
            let again = &ol.a + &ol.b * &ol.c;
            let err = (&again - &closed).abs().max() / closed.abs().max();
            assert!(err < 1e-12, "latency {latency}, circuit {circuit}: {err}");
            // The loops are really open: the applied command is not the
            // computed one, and every DOF's command is computed.
            assert!((&ol.a - &closed).abs().max() > 1e-3);
            for k in 0..6 {
                assert!(ol.c.row(k).abs().max() > 0.0 && ol.b.column(k).abs().max() > 0.0);
            }
        }
    }

    fn circuit_drive() -> plant::coil_drive::CoilDriveFile {
        plant::coil_drive::CoilDriveFile {
            drive: plant::coil_drive::DriveKind::Circuit,
            ..Default::default()
        }
    }

    /// The circuit drive adds 12 plant states and nothing else, and its
    /// back-EMF reaches the loop: a velocity of the platform moves the
    /// back-EMF states within the tick, and their wrench moves the platform
    /// and what the estimator reads (its acceleration) in the next.
    #[test]
    fn the_circuit_drive_adds_its_back_emf_to_the_plant_block() {
        let cfg = paper();
        let est = EstimatorModel::V1 { observer_hz: 1.0 };
        let lag = AsBuilt::nominal(&cfg.params, 1);
        let mut circ = lag.clone();
        circ.coil = CoilCircuit::new(&cfg.params, &circuit_drive());
        let control = &cfg.config.control;
        assert_eq!(
            states(&circ, control, &est),
            states(&lag, control, &est) + 12
        );
        let m_circ = tick_map(&cfg.params, &circ, control, &est, 0.0);
        let lin = LinearLoop::new(&cfg.params, &circ, control, &est, 0.0);
        // A unit x velocity: the back-EMF's x wrench builds up against it.
        let z_x = PLANT + CoilCircuit::wrench_index(0);
        assert!(m_circ[(z_x, 6)] < 0.0, "{}", m_circ[(z_x, 6)]);
        // A back-EMF wrench pushes the platform as the lag's wrench does.
        for i in 0..12 {
            let (a, b) = (m_circ[(i, z_x)], m_circ[(i, 12)]);
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-30),
                "row {i}: {a} vs {b}"
            );
        }
        // The estimator reads the wrench's acceleration.
        let mut s = vec![0.0; lin.n];
        s[z_x] = 1.0;
        let w = lin.wrench(&s);
        assert_eq!(w[0], 1.0);
    }

    /// A built-in scenario on the paper's configuration with `sets`.
    fn load(scenario: &str, sets: &[&str]) -> maglev_launch::config::Loaded {
        use maglev_launch::config::{Loaded, Source};
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Loaded::load(
            &Source::paper(),
            &Source::scenario(scenario).unwrap(),
            &sets,
        )
        .unwrap()
    }

    fn ground(sets: &[&str]) -> maglev_launch::config::Loaded {
        load("table2-ground", sets)
    }

    /// One coil by hand: coil 2 pushes +z from p = (0.0902, 0.20229,
    /// 0.03491) m (from the origin), so b = (0, 0, 1, p_y, −p_x, 0); with
    /// k = 20 N/A, γ = 2.5 /m and 1.2 A at rest, k·γ·i0 = 60 N/m and
    /// G = 60·b·bᵀ: G_zz = 60, G_z,rx = 60·0.20229 = 12.1374, G_z,ry =
    /// −60·0.0902 = −5.412, G_rx,rx = 60·0.20229² = 2.455274646, G_rx,ry =
    /// −60·0.20229·0.0902 = −1.09479348, G_ry,ry = 60·0.0902² = 0.4881624,
    /// symmetric, 0 elsewhere. Without a gradient or without current: 0.
    #[test]
    fn the_gradient_stiffness_of_one_coil_by_hand() {
        let mut p = Params::paper();
        p.force_constant_gradient_per_m[1] = 2.5;
        let mut i0 = [0.0; N_COILS];
        i0[1] = 1.2;
        i0[3] = 0.7; // no gradient there
        let g = gradient_stiffness(&p, &i0);
        let mut want = Mat6::zeros();
        for (r, c, v) in [
            (2, 2, 60.0),
            (2, 3, 12.1374),
            (2, 4, -5.412),
            (3, 3, 2.455274646),
            (3, 4, -1.09479348),
            (4, 4, 0.4881624),
        ] {
            want[(r, c)] = v;
            want[(c, r)] = v;
        }
        assert!((g - want).abs().max() < 1e-12, "{g}");
        assert_eq!(gradient_stiffness(&p, &[0.0; N_COILS]), Mat6::zeros());
        p.force_constant_gradient_per_m = [0.0; N_COILS];
        assert_eq!(gradient_stiffness(&p, &[1.0; N_COILS]), Mat6::zeros());
    }

    /// The rest currents are the ground allocator's bias currents; in
    /// orbit none flow.
    #[test]
    fn the_rest_currents_are_the_allocators_bias() {
        let cfg = ground(&[]);
        let weight = cfg.params.mass_kg * cfg.params.gravity_m_per_s2;
        assert!(weight > 150.0);
        let i0 = rest_currents_a(&cfg.params, weight);
        let alloc =
            allocator::Allocator::new(cfg.params.clone(), &allocator::AllocatorFile::default())
                .unwrap();
        let bias = alloc.bias_currents_a();
        for a in 0..N_COILS {
            assert!(
                (i0[a] - bias[a]).abs() < 1e-12,
                "coil {a}: {} vs {}",
                i0[a],
                bias[a]
            );
        }
        assert!(bias[1].abs() > 1.0);
        assert_eq!(rest_currents_a(&cfg.params, 0.0), [0.0; N_COILS]);
    }

    /// The gradient acts about rest where a current flows at rest: on the
    /// ground its stiffness enters the plant's velocity rows of the tick
    /// over one tick as dt·M⁻¹·G (to the ZOH's O(dt²) terms, ≈ 3e-4
    /// relative here); in orbit, and on the ground with γ = 0, the map has
    /// the same bits as without it, and the curvature κ (second order about
    /// rest) changes no bit either.
    #[test]
    fn the_gradient_reaches_the_tick_map_on_the_ground_only() {
        let est = EstimatorModel::V1 { observer_hz: 1.0 };
        let grad =
            "truth.actuators.force_constant_gradient_per_m=[0.8,-0.8,0.8,0.8,-0.8,0.8,0.8,-0.8]";
        let flat = "actuators.force_constant_curvature_per_m2=0";
        let map = |cfg: &maglev_launch::config::Loaded| {
            let built = AsBuilt::from_config(cfg).unwrap();
            let lin = LinearLoop::new(&cfg.params, &built, &cfg.config.control, &est, 0.5);
            let m = lin.map(&STAGES).unwrap();
            (lin, m)
        };
        // Orbit: no rest current, so the gradient and κ change no bit.
        let (_, orbit) = map(&paper());
        assert_eq!(orbit, map(&load("table2", &[grad])).1);
        assert_eq!(orbit, map(&load("table2", &[flat])).1);
        // Ground, γ = 0: κ changes no bit.
        let (lin0, m0) = map(&ground(&[]));
        assert_eq!(m0, map(&ground(&[flat])).1);
        // Ground with the gradient: the plant's stiffness moves by G.
        let cfg = ground(&[grad]);
        let (lin, m) = map(&cfg);
        assert_ne!(m, m0);
        let weight = cfg.params.mass_kg * cfg.truth.environment.g_m_per_s2;
        let built = AsBuilt::from_config(&cfg).unwrap();
        let g = gradient_stiffness(&built.params, &rest_currents_a(&cfg.params, weight));
        assert!(g.abs().max() > 1.0, "{g}");
        // In K, so that the accelerometers the estimator reads feel it too
        // (left out of their reading, it made the loop unstable).
        assert_eq!(lin.lin.stiffness, lin0.lin.stiffness - g);
        let want = lin.minv * g * lin.dt;
        let got = (&lin.phi - &lin0.phi).view((6, 0), (6, 6)).into_owned();
        let err = (&got - nalgebra::DMatrix::from_fn(6, 6, |i, j| want[(i, j)]))
            .abs()
            .max();
        assert!(
            err < 1e-3 * want.abs().max(),
            "{err} vs {}",
            want.abs().max()
        );
    }
}
