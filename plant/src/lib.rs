//! # plant — the nonlinear simulator standing in for the hardware
//!
//! Integrates the paper's nonlinear 6-DOF model (`model`, eq. 1–30) with a fixed
//! step: classical Runge–Kutta 4 with `substeps` sub-steps per control tick (the
//! choice and the convergence study are in `docs/integration.md`). The coil
//! currents follow a first-order amplifier lag toward the commanded currents,
//! limited to ±I_max, and are integrated exactly (the command is constant over a
//! tick). The base moves as the scenario prescribes and a direct force f_d may act
//! at r_d. At the end of every tick the plant samples its sensors — three
//! two-axis accelerometers on the base, three on the platform, four 2-D PSDs —
//! with seeded noise, bias, quantisation and saturation, and reports the truth
//! for analysis.
//!
//! Each coil's force constant varies with where the coil sits in its magnet
//! gap, `k_a(s) = k_a0·(1 + γ_a·s + κ·s²)` (`[actuators]
//! force_constant_gradient_per_m`, `force_constant_curvature_per_m2`;
//! `model::actuators::coil_forces`), evaluated at every Runge–Kutta stage
//! from the relative pose; with the circuit drive the back-EMF constant
//! follows it (it is the same constant), at the tick's start.
//!
//! With `[plant.coil_drive] drive = "circuit"` the currents are instead those
//! of `coil_drive`'s circuits (DAC, voltage-limited PI current loop, R–L coil
//! with back-EMF), at the same stage times (`circuit`, `docs/coil.md`).
//!
//! The plant is a node: `step(tick k, coils[k])` applies `coils[k − L]`
//! during [k, k+1) and returns the sensors and truth of tick k+1, where L is
//! the compute latency (`[plant] compute_latency_ticks`; 0 is the ideal loop
//! whose command acts the moment its sensors were read). It must never read the
//! wall clock, do I/O, allocate after construction, or draw randomness from
//! anything but its seeded generator.

mod circuit;
pub mod coil_drive;
mod coil_lines;
mod delay;
mod excitation;
pub mod faults;
mod passive;
pub mod sensor_chain;
pub mod sensors;
mod setup;
pub mod signal;

use glam::{DMat3, DVec3};
use model::cables::{cable_anchors, cable_load_anchored, BaseMotion, CableAnchor, PlatformMotion};
use model::dynamics::{rigid_body_accelerations, Loads, PlatformState};
use model::kinematics::{attitude_matrix, euler_from_matrix, EulerTrig};
use model::sensors::SensorGeometry;
use model::{Params, N_COILS};
use msgs::{Coils, Sensors, Truth};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use runtime::{Node, Tick};

pub use circuit::coil_velocities_mps;
use circuit::CircuitDrive;
use delay::CommandDelay;
pub use delay::MAX_COMPUTE_LATENCY_TICKS;
pub use excitation::{Excitation, PlantFile};
pub use faults::{message_topics, FaultFile, FaultKind, FaultTarget, Faults};
pub use passive::passive_acceleration;
pub use sensors::{SensorErrors, SensorNoiseFile};
pub use setup::{PlantError, PlantSetup, PlantSpec};
pub use signal::{Component, Peaks, Sample, Signal};

/// What the plant publishes at every tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantOutput {
    pub sensors: Sensors,
    pub truth: Truth,
}

/// What surrounds the platform at one instant.
#[derive(Debug, Clone, Copy)]
struct Surroundings {
    base: BaseMotion,
    /// Base attitude matrix C_b.
    c_base: DMat3,
    /// Direct disturbance f_d (N, platform frame).
    force_n: DVec3,
    /// Its moment about the centre of mass, (r_d − r_c) × f_d (eq. 27).
    force_moment_n_m: DVec3,
    /// The cables' anchors on the base.
    anchors: [CableAnchor; 2],
}

/// The platform's attitude in one evaluation of the equations of motion.
#[derive(Debug, Clone, Copy)]
struct Frame {
    /// Platform attitude matrix C.
    c: DMat3,
    /// Platform attitude relative to the base, C_bᵀ·C.
    c_rel: DMat3,
    /// Euler angles of `c_rel` (rad).
    theta_rel: DVec3,
}

#[derive(Debug, Clone, Copy, Default)]
struct Deriv {
    pos: DVec3,
    theta: DVec3,
    vel: DVec3,
    omega: DVec3,
}

/// The simulator.
#[derive(Debug, Clone)]
pub struct Plant {
    params: Params,
    geometry: SensorGeometry,
    errors: SensorErrors,
    rng: ChaCha8Rng,
    excitation: Excitation,
    state: PlatformState,
    /// Actual coil currents (A).
    current_a: [f64; N_COILS],
    dt_s: f64,
    substeps: u32,
    gravity: DVec3,
    /// The weight m·g (N, inertial).
    weight_n: DVec3,
    /// Per sub-step j, the rise `1 − e^{−u/τ}` of the coil currents at
    /// u = j·h, j·h + h/2 and j·h + h: the same at every tick.
    rise: Vec<[f64; 3]>,
    /// The rise at the end of the tick, u = dt.
    rise_end: f64,
    /// The surroundings of a base that never moves and no direct force: the
    /// same at every instant, so they are evaluated once.
    still: Option<Surroundings>,
    /// (time in s, surroundings) at the end of the last tick: those at the
    /// start of the next.
    env_end: Option<(f64, Surroundings)>,
    /// The derivative the last sampling computed, at the state, currents and
    /// surroundings that start the next tick: its first Runge–Kutta stage.
    sampled_deriv: Option<Deriv>,
    /// The ideal base accelerometer channels of a still base: the same at
    /// every tick.
    still_base_accel: Option<[f64; 6]>,
    delay: CommandDelay,
    /// The tick of the command that acted over the last tick (`Sensors::coils_tick`).
    acting_tick: u64,
    /// `drive = "circuit"`: the coil drives that replace the lag.
    circuit: Option<Box<CircuitDrive>>,
    /// The scenario's injected faults (`faults`).
    faults: Faults,
}

impl Plant {
    pub fn new(setup: PlantSetup) -> Result<Self, PlantError> {
        if setup.substeps == 0 || setup.substeps > 1000 {
            return Err(PlantError::Substeps(setup.substeps));
        }
        if !(setup.rate_hz.is_finite() && setup.rate_hz > 0.0) {
            return Err(PlantError::Rate(setup.rate_hz));
        }
        if setup.compute_latency_ticks > MAX_COMPUTE_LATENCY_TICKS {
            return Err(PlantError::Latency(setup.compute_latency_ticks));
        }
        setup.noise.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(setup.seed);
        let errors = setup.noise.build(setup.rate_hz, &mut rng, setup.noise_on)?;
        let gravity = DVec3::new(0.0, 0.0, -setup.params.gravity_m_per_s2);
        let dt_s = 1.0 / setup.rate_hz;
        let tau = setup.params.amplifier_time_constant_s;
        let h = dt_s / setup.substeps as f64;
        let circuit = CircuitDrive::for_setup(&setup, dt_s)?;
        let faults =
            Faults::new(&setup.faults, setup.rate_hz, setup.seed).map_err(PlantError::Fault)?;
        if circuit.is_some() && faults.has_coil_faults() {
            return Err(PlantError::Fault(
                "faults: coil faults are modelled with plant.coil_drive.drive = \"lag\" only"
                    .into(),
            ));
        }
        let mut plant = Plant {
            gravity,
            weight_n: gravity * setup.params.mass_kg,
            rise: (0..setup.substeps)
                .map(|j| {
                    let u0 = j as f64 * h;
                    [u0, u0 + 0.5 * h, u0 + h].map(|u| Self::rise(u, tau))
                })
                .collect(),
            rise_end: Self::rise(dt_s, tau),
            params: setup.params,
            geometry: setup.geometry,
            errors,
            rng,
            excitation: setup.excitation,
            state: PlatformState::default(),
            // The drive clamps the start-up bias to ±I_max as it would any
            // current; the truth must report what flows.
            current_a: circuit
                .as_ref()
                .map_or(setup.initial_current_a, |c| c.currents_a()),
            dt_s,
            substeps: setup.substeps,
            still: None,
            env_end: None,
            sampled_deriv: None,
            still_base_accel: None,
            delay: CommandDelay::new(setup.compute_latency_ticks, setup.initial_current_a),
            acting_tick: msgs::NO_COMMAND,
            circuit,
            faults,
        };
        if plant.excitation.is_still() {
            let env = plant.surroundings(0.0);
            plant.still = Some(env);
            plant.still_base_accel = Some(plant.base_accel(&env));
        }
        let base = plant.base_motion(0.0);
        let r = setup.initial_rel_pose;
        let c_b = attitude_matrix(base.theta_rad);
        let c_rel = attitude_matrix(DVec3::new(r[3], r[4], r[5]));
        plant.state = PlatformState {
            pos_m: base.pos_m + c_b * DVec3::new(r[0], r[1], r[2]),
            theta_rad: euler_from_matrix(c_b * c_rel),
            vel_mps: base.vel_mps,
            omega_body_radps: DVec3::ZERO,
        };
        Ok(plant)
    }

    /// The parameters the plant simulates with.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The drawn sensor errors (biases) of this run.
    pub fn sensor_errors(&self) -> &SensorErrors {
        &self.errors
    }

    /// The absolute platform state (for tests and the energy check).
    pub fn state(&self) -> &PlatformState {
        &self.state
    }

    /// The outputs of tick 0, before any coil command.
    pub fn initial_output(&mut self) -> PlantOutput {
        let env = self.surroundings(0.0);
        self.env_end = Some((0.0, env));
        self.sample(0, &env)
    }

    /// Base pose, rates and accelerations at `t` (s), inertial frame.
    #[inline]
    pub fn base_motion(&self, t: f64) -> BaseMotion {
        self.base_motion_and_attitude(t).0
    }

    /// [`Self::base_motion`] and the base attitude matrix
    /// ([`Excitation::base_motion_and_attitude`]).
    #[inline]
    fn base_motion_and_attitude(&self, t: f64) -> (BaseMotion, DMat3) {
        self.excitation.base_motion_and_attitude(t)
    }

    /// The base motion, its attitude matrix and the direct force at `t` (s):
    /// everything outside the platform, evaluated once per stage time.
    #[inline]
    fn surroundings(&self, t: f64) -> Surroundings {
        if let Some(env) = self.still {
            return env;
        }
        let (base, c_base) = self.base_motion_and_attitude(t);
        let ramp = self.excitation.ramp_s;
        let f = &self.excitation.force;
        let p = &self.params;
        let force_n = DVec3::new(
            f[0].eval(t, ramp).x,
            f[1].eval(t, ramp).x,
            f[2].eval(t, ramp).x,
        );
        Surroundings {
            c_base,
            base,
            force_n,
            force_moment_n_m: (p.disturbance_point_m - p.com_offset_m).cross(force_n),
            anchors: cable_anchors(p, &base, c_base),
        }
    }

    /// Right-hand side of the equations of motion in surroundings `env` with
    /// coil currents `current_a`.
    #[inline]
    fn deriv(&self, env: &Surroundings, s: &PlatformState, current_a: &[f64; N_COILS]) -> Deriv {
        self.deriv_framed(env, s, current_a).0
    }

    /// [`Self::deriv`] and the platform's attitude with which it was computed,
    /// which the sampling needs too.
    #[inline]
    fn deriv_framed(
        &self,
        env: &Surroundings,
        s: &PlatformState,
        current_a: &[f64; N_COILS],
    ) -> (Deriv, Frame) {
        let p = &self.params;
        let base = &env.base;
        let trig = EulerTrig::new(s.theta_rad);
        let c = trig.attitude_matrix();
        let c_b = env.c_base;
        let c_rel = c_b.transpose() * c;
        let theta_rel = euler_from_matrix(c_rel);
        let omega_rel_body = s.omega_body_radps - c.transpose() * base.omega_radps;

        // Eq. (16): each coil's force f_0,a = k_a(s_a)·i_a, its force constant
        // taken where the relative pose puts the coil in its magnet gap (the
        // plant's truth; the allocator assumes k_a0). Eq. (17)–(20): those
        // forces at the current relative attitude, summed into a wrench.
        let r_rel = c_b.transpose() * (s.pos_m - base.pos_m);
        let f0 = model::actuators::coil_forces(p, current_a, r_rel, c_rel);
        let (f_act_body, m_act_body) = model::actuators::body_wrench(p, &f0, theta_rel);
        // Eq. (21)–(25): cables.
        let platform = PlatformMotion {
            c,
            pos_m: s.pos_m,
            vel_mps: s.vel_mps,
            omega_body: s.omega_body_radps,
            theta_rel_rad: theta_rel,
            omega_rel_body,
        };
        let cab = cable_load_anchored(p, &platform, &env.anchors, c_b);
        // Eq. (26)–(27): direct disturbance f_d at r_d.
        let loads = Loads {
            force_inertial_n: c * (f_act_body + env.force_n) + cab.force_inertial_n + self.weight_n,
            moment_body_n_m: m_act_body + cab.moment_body_n_m + env.force_moment_n_m,
        };
        let (acc, omega_dot) = rigid_body_accelerations(p, c, s.omega_body_radps, &loads);
        let d = Deriv {
            pos: s.vel_mps,
            theta: trig.euler_rates_from_body_rate(s.omega_body_radps),
            vel: acc,
            omega: omega_dot,
        };
        (
            d,
            Frame {
                c,
                c_rel,
                theta_rel,
            },
        )
    }

    #[inline]
    fn advance(s: &PlatformState, d: &Deriv, h: f64) -> PlatformState {
        PlatformState {
            pos_m: s.pos_m + d.pos * h,
            theta_rad: s.theta_rad + d.theta * h,
            vel_mps: s.vel_mps + d.vel * h,
            omega_body_radps: s.omega_body_radps + d.omega * h,
        }
    }

    /// 1 − e^{−u/τ} of the coil currents `u` seconds into the tick, exactly 0
    /// at u = 0 so that i(0) is i₀ to the bit: the first stage of a tick is
    /// then the derivative the sampling computed.
    fn rise(u: f64, tau: f64) -> f64 {
        -(-u / tau).exp_m1()
    }

    /// Coil currents where the current has risen by `rise` ([`Self::rise`]):
    /// the exact first-order response `i(u) = i_c + (i_0 − i_c) e^{−u/τ}`
    /// toward the limited command `i_c`.
    #[inline]
    fn currents_at(i0: &[f64; N_COILS], ic: &[f64; N_COILS], rise: f64) -> [f64; N_COILS] {
        std::array::from_fn(|a| i0[a] + (ic[a] - i0[a]) * rise)
    }

    /// Integrate over one tick from `t0` to `t_end` with commanded currents
    /// `cmd_a` and the coils of `inhibit` (bit a: coil a + 1) switched off;
    /// returns the surroundings at `t_end` for the sampling.
    fn integrate_tick(
        &mut self,
        k: u64,
        t0: f64,
        t_end: f64,
        cmd_a: &[f64; N_COILS],
        inhibit: u64,
    ) -> Surroundings {
        let lim = self.params.current_limit_a;
        let mut ic: [f64; N_COILS] = std::array::from_fn(|a| {
            let c = cmd_a[a];
            // A non-finite command (a sensor fault upstream) leaves the coil off.
            if c.is_finite() {
                c.clamp(-lim, lim)
            } else {
                0.0
            }
        });
        let mut i0 = self.current_a;
        if !self.faults.is_empty() {
            self.faults.apply_coils(k, &mut i0, &mut ic, lim);
        }
        // With `drive = "circuit"` (which models no coil faults) the command
        // of an inhibited coil is 0 already.
        if inhibit != 0 && self.circuit.is_none() {
            coil_lines::inhibit(inhibit, &mut i0, &mut ic);
        }
        let h = self.dt_s / self.substeps as f64;
        let mut s = self.state;
        if self.circuit.is_some() {
            self.advance_circuit(t0, cmd_a);
        }
        // The end of one sub-step is the start of the next: evaluate the
        // surroundings once per stage time (2n + 1 per tick, not 4n).
        let sampled = self.sampled_deriv.take();
        let (mut env_start, mut first_stage) = match self.env_end {
            Some((t, env)) if t == t0 => (env, sampled),
            _ => (self.surroundings(t0), None),
        };
        for j in 0..self.substeps {
            let u0 = j as f64 * h;
            let t = t0 + u0;
            let (ia, im, ib) = match &self.circuit {
                // Stage points 2j, 2j + 1, 2j + 2: u = j·h, j·h + h/2, j·h + h.
                Some(c) => {
                    let k = 2 * j as usize;
                    (c.stage(k), c.stage(k + 1), c.stage(k + 2))
                }
                None => {
                    let [ra, rm, rb] = self.rise[j as usize];
                    (
                        Self::currents_at(&i0, &ic, ra),
                        Self::currents_at(&i0, &ic, rm),
                        Self::currents_at(&i0, &ic, rb),
                    )
                }
            };
            let env_mid = self.surroundings(t + 0.5 * h);
            let env_end = if j + 1 == self.substeps {
                self.surroundings(t_end)
            } else {
                self.surroundings(t + h)
            };
            let k1 = match first_stage.take() {
                Some(d) => d,
                None => self.deriv(&env_start, &s, &ia),
            };
            let k2 = self.deriv(&env_mid, &Self::advance(&s, &k1, 0.5 * h), &im);
            let k3 = self.deriv(&env_mid, &Self::advance(&s, &k2, 0.5 * h), &im);
            let k4 = self.deriv(&env_end, &Self::advance(&s, &k3, h), &ib);
            env_start = env_end;
            let w = h / 6.0;
            s = PlatformState {
                pos_m: s.pos_m + (k1.pos + (k2.pos + k3.pos) * 2.0 + k4.pos) * w,
                theta_rad: s.theta_rad + (k1.theta + (k2.theta + k3.theta) * 2.0 + k4.theta) * w,
                vel_mps: s.vel_mps + (k1.vel + (k2.vel + k3.vel) * 2.0 + k4.vel) * w,
                omega_body_radps: s.omega_body_radps
                    + (k1.omega + (k2.omega + k3.omega) * 2.0 + k4.omega) * w,
            };
        }
        self.state = s;
        self.current_a = match &self.circuit {
            Some(c) => c.currents_a(),
            None => Self::currents_at(&i0, &ic, self.rise_end),
        };
        self.env_end = Some((t_end, env_start));
        env_start
    }

    /// The ideal base accelerometer channels in surroundings `env`.
    fn base_accel(&self, env: &Surroundings) -> [f64; 6] {
        let (base, c_b) = (&env.base, env.c_base);
        self.geometry.base_accel_channels(
            c_b.transpose() * (base.acc_mps2 - self.gravity),
            c_b.transpose() * base.omega_radps,
            c_b.transpose() * base.alpha_radps2,
        )
    }

    /// Sensors and truth of tick `k` at the current state, in surroundings `env`
    /// (those of time k·dt).
    fn sample(&mut self, k: u64, env: &Surroundings) -> PlantOutput {
        let s = self.state;
        let currents = self.current_a;
        let (
            d,
            Frame {
                c,
                c_rel,
                theta_rel,
            },
        ) = self.deriv_framed(env, &s, &currents);
        self.sampled_deriv = Some(d);
        let base = env.base;
        let c_b = env.c_base;
        let r_rel = c_b.transpose() * (s.pos_m - base.pos_m);

        let p_ideal =
            self.geometry
                .accel_channels(c, d.vel, s.omega_body_radps, d.omega, self.gravity);
        let b_ideal = match self.still_base_accel {
            Some(b) => b,
            None => self.base_accel(env),
        };
        let psd_ideal = self.geometry.psd_channels(r_rel, c_rel);
        let e = &mut self.errors;
        let rng = &mut self.rng;
        // The chains start in the steady state of the first ideal readings
        // (gravity on a ground test gives no start-up transient).
        if k == 0 {
            e.platform_chain.reset(&p_ideal);
            e.base_chain.reset(&b_ideal);
            e.psd_chain.reset(&psd_ideal);
        }
        let p_ideal = e.platform_chain.apply(&p_ideal, rng);
        let b_ideal = e.base_chain.apply(&b_ideal, rng);
        let psd_ideal = e.psd_chain.apply(&psd_ideal, rng);
        let mut sensors = Sensors {
            tick: k,
            coils_tick: self.acting_tick,
            ..Default::default()
        };
        for ch in 0..6 {
            sensors.platform_accel_mps2[ch] =
                e.platform_accel
                    .read(p_ideal[ch], e.platform_accel_bias[ch], rng, e.noise_on);
        }
        for ch in 0..6 {
            sensors.base_accel_mps2[ch] =
                e.base_accel
                    .read(b_ideal[ch], e.base_accel_bias[ch], rng, e.noise_on);
        }
        for ch in 0..8 {
            sensors.psd_m[ch] = e.psd.read(psd_ideal[ch], e.psd_bias[ch], rng, e.noise_on);
        }
        sensors.coil_current_a =
            coil_lines::sensed(&currents, self.params.current_limit_a, e.noise_on);
        if !self.faults.is_empty() {
            self.faults.apply_sensors(k, &mut sensors);
        }

        let p = &self.params;
        let mut max_gap = 0.0f64;
        for a in 0..N_COILS {
            let disp = p.coil_displacement_m(a, r_rel, c_rel);
            let frac = (disp / p.clearance_m).abs().max_element();
            max_gap = max_gap.max(frac);
        }
        let omega_in = c * s.omega_body_radps;
        let alpha_in = c * d.omega;
        let six = |a: DVec3, b: DVec3| [a.x, a.y, a.z, b.x, b.y, b.z];
        let truth = Truth {
            tick: k,
            base_pose: six(base.pos_m, base.theta_rad),
            base_acc: six(base.acc_mps2, base.alpha_radps2),
            platform_pose: six(s.pos_m, s.theta_rad),
            platform_vel: six(s.vel_mps, omega_in),
            platform_acc: six(d.vel, alpha_in),
            rel_pose: six(r_rel, theta_rel),
            coil_current_a: currents,
            max_gap_fraction: max_gap,
        };
        PlantOutput { sensors, truth }
    }

    /// Total mechanical energy (J) with the base at rest: kinetic + cable springs.
    pub fn mechanical_energy(&self, t: f64) -> f64 {
        let base = self.base_motion(t);
        let c = attitude_matrix(self.state.theta_rad);
        let c_b = attitude_matrix(base.theta_rad);
        model::dynamics::kinetic_energy(&self.params, &self.state)
            + model::cables::cable_energy(&self.params, c, self.state.pos_m, &base, c_b)
    }
}

impl Node for Plant {
    type Input = Coils;
    type Output = PlantOutput;
    const NAME: &'static str = "plant";

    /// Apply `coils[k − latency]` during [k, k+1) (before the first
    /// command, the start-up bias); return the outputs of tick k+1.
    fn step(&mut self, tick: Tick, coils: &Coils) -> PlantOutput {
        let next = tick.next();
        let acting = self
            .delay
            .pass(coils.current_cmd_a, coils.failed_coils, coils.tick);
        let env = self.integrate_tick(
            tick.index,
            tick.t_s(),
            next.t_s(),
            &acting.current_a,
            acting.inhibit,
        );
        self.acting_tick = acting.tick;
        self.sample(next.index, &env)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use coil_drive::CoilDriveFile;

    fn plant(excitation: Excitation, substeps: u32) -> Plant {
        driven(excitation, substeps, CoilDriveFile::default())
    }

    fn driven(excitation: Excitation, substeps: u32, coil_drive: CoilDriveFile) -> Plant {
        Plant::new(PlantSetup {
            params: Params::paper(),
            geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
            noise: SensorNoiseFile::paper(),
            rate_hz: 5000.0,
            substeps,
            compute_latency_ticks: 0,
            coil_drive,
            excitation,
            initial_rel_pose: [0.5e-3, -0.3e-3, 0.2e-3, 1e-3, -0.5e-3, 0.8e-3],
            initial_current_a: [0.0; N_COILS],
            seed: 3,
            noise_on: true,
            faults: Vec::new(),
        })
        .expect("the plant builds")
    }

    /// The reuses (surroundings of a still base, those at the end of a tick,
    /// the sampling's derivative as the next first stage) are exact: a plant
    /// that forgets them before every tick gives the same bits.
    #[test]
    fn reused_evaluations_give_the_same_bits_as_fresh_ones() {
        for (excitation, substeps, drive) in [
            (Excitation::table2(0.1), 1, CoilDriveFile::default()),
            (Excitation::table2(0.0), 3, CoilDriveFile::default()),
            (Excitation::default(), 1, CoilDriveFile::default()),
            (Excitation::table2(0.0), 2, circuit(18)),
            (Excitation::default(), 1, circuit(18)),
        ] {
            let still = excitation.is_still();
            let mut reusing = driven(excitation.clone(), substeps, drive.clone());
            let mut fresh = driven(excitation, substeps, drive);
            assert_eq!(reusing.still.is_some(), still);
            assert_eq!(reusing.still_base_accel.is_some(), still);
            let (tau, h) = (
                reusing.params.amplifier_time_constant_s,
                reusing.dt_s / substeps as f64,
            );
            for (j, rise) in reusing.rise.iter().enumerate() {
                let u0 = j as f64 * h;
                let fresh_rise = [u0, u0 + 0.5 * h, u0 + h].map(|u| -(-u / tau).exp_m1());
                assert_eq!(rise.map(f64::to_bits), fresh_rise.map(f64::to_bits));
            }
            assert_eq!(reusing.rise_end, -(-reusing.dt_s / tau).exp_m1());
            assert_eq!(reusing.initial_output(), fresh.initial_output());
            let clock = runtime::LockstepClock::new(5000.0, 1.0);
            for k in 0..400u64 {
                fresh.still = None;
                fresh.env_end = None;
                fresh.sampled_deriv = None;
                fresh.still_base_accel = None;
                let mut coils = Coils {
                    tick: k,
                    saturation_scale: 1.0,
                    ..Default::default()
                };
                for (a, i) in coils.current_cmd_a.iter_mut().enumerate() {
                    *i = 0.05 * ((k as f64) * 0.01 * (1.0 + a as f64)).sin();
                }
                let tick = clock.tick(k);
                assert_eq!(
                    reusing.step(tick, &coils),
                    fresh.step(tick, &coils),
                    "tick {k}"
                );
            }
        }
    }

    /// With a latency of L ticks the command of tick k acts during
    /// [k + L, k + L + 1): before that, the start-up current holds.
    #[test]
    fn a_command_acts_after_the_compute_latency() {
        let mut p = plant(Excitation::default(), 1);
        p.delay = CommandDelay::new(2, [0.0; N_COILS]);
        let mut undelayed = plant(Excitation::default(), 1);
        let cmd = |k: u64| Coils {
            tick: k,
            current_cmd_a: [0.1 * (k + 1) as f64; N_COILS],
            ..Default::default()
        };
        let rise = Plant::rise(p.dt_s, p.params.amplifier_time_constant_s);
        let mut currents = Vec::new();
        for k in 0..4u64 {
            let tick = Tick {
                index: k,
                dt_s: 2e-4,
            };
            let out = p.step(tick, &cmd(k));
            currents.push(out.truth.coil_current_a[0]);
            undelayed.step(tick, &cmd(k));
        }
        // Ticks 0 and 1 act on the start-up 0 A; tick 2 on tick 0's 0.1 A.
        assert_eq!(currents[0], 0.0);
        assert_eq!(currents[1], 0.0);
        assert!((currents[2] - 0.1 * rise).abs() < 1e-15, "{currents:?}");
        let i3 = 0.1 * rise + (0.2 - 0.1 * rise) * rise;
        assert!((currents[3] - i3).abs() < 1e-15, "{currents:?}");
        assert!(undelayed.current_a[0] > currents[3]);
        // Beyond the longest latency the plant refuses to build.
        let mut setup = PlantSetup {
            params: Params::paper(),
            geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
            noise: SensorNoiseFile::paper(),
            rate_hz: 5000.0,
            substeps: 1,
            compute_latency_ticks: MAX_COMPUTE_LATENCY_TICKS + 1,
            coil_drive: Default::default(),
            excitation: Excitation::default(),
            initial_rel_pose: [0.0; 6],
            initial_current_a: [0.0; N_COILS],
            seed: 1,
            noise_on: false,
            faults: Vec::new(),
        };
        assert!(matches!(
            Plant::new(setup.clone()),
            Err(PlantError::Latency(65))
        ));
        setup.compute_latency_ticks = MAX_COMPUTE_LATENCY_TICKS;
        assert!(Plant::new(setup).is_ok());
    }

    fn circuit(dac_bits: u32) -> CoilDriveFile {
        CoilDriveFile {
            drive: coil_drive::DriveKind::Circuit,
            dac_bits,
            ..CoilDriveFile::default()
        }
    }

    /// With no back-EMF (a platform at rest, a still base) and no DAC the
    /// circuit is the lag: over the first tick of a step command the stage
    /// currents the RK4 uses, and so the state, agree with the lag plant's to
    /// rounding. A stage point taken from the wrong index (the tick's end for
    /// its middle, say) moves the state by 1e-4 of itself.
    #[test]
    fn at_rest_the_circuit_plant_is_the_lag_plant() {
        for substeps in [1, 3] {
            let mut lag = plant(Excitation::default(), substeps);
            let mut circ = driven(Excitation::default(), substeps, circuit(0));
            lag.initial_output();
            circ.initial_output();
            let coils = Coils {
                current_cmd_a: [0.4, -0.2, 1.1, -2.5, 0.05, 0.7, -0.9, 2.0],
                ..Default::default()
            };
            let tick = Tick {
                index: 0,
                dt_s: 2e-4,
            };
            let (a, b) = (lag.step(tick, &coils), circ.step(tick, &coils));
            for i in 0..N_COILS {
                let (x, y) = (a.truth.coil_current_a[i], b.truth.coil_current_a[i]);
                assert!((x - y).abs() < 1e-15, "coil {i}: {x} vs {y} A");
            }
            let (x, y) = (lag.state.vel_mps, circ.state.vel_mps);
            assert!((x - y).length() < 1e-12 * x.length(), "{x} vs {y}");
            assert!(x.length() > 1e-6);
        }
    }

    /// The back-EMF of a moving platform, by hand: at rest pose, moving at
    /// v, ω with no command, each coil sees w_a = u_a·(v + ω × p_a) and its
    /// current after one tick is −k_e·w_a·(dt/L)·e^{−dt/τ} (with L/R = τ,
    /// the step response of k_e·τs/((τs+1)(Ls+R)) over s is t·e^{−t/τ}/L):
    /// 0.067 A per volt of back-EMF, opposing the motion.
    #[test]
    fn a_moving_platform_induces_currents_that_oppose_it() {
        let mut p = driven(Excitation::default(), 2, circuit(18));
        p.state.pos_m = DVec3::ZERO;
        p.state.theta_rad = DVec3::ZERO;
        let (v, om) = (
            DVec3::new(0.01, -0.02, 0.015),
            DVec3::new(0.03, 0.01, -0.02),
        );
        p.state.vel_mps = v;
        p.state.omega_body_radps = om;
        p.initial_output();
        let out = p.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &Coils::default(),
        );
        let (dt, tau, l) = (2e-4, 5e-4, 2e-3);
        let mut power = 0.0;
        for a in 0..N_COILS {
            let act = &p.params.actuators[a];
            let w = act.direction().dot(v + om.cross(act.position_m));
            let k = p.params.coil_force_constant_n_per_a[a];
            let expected = -k * w * dt / l * (-dt / tau).exp();
            let got = out.truth.coil_current_a[a];
            // The DAC holds 0 A exactly; the rest is rounding.
            assert!(
                (got - expected).abs() < 1e-12,
                "coil {a}: {got} vs {expected} A"
            );
            assert!(expected.abs() > 1e-3, "coil {a}: {expected} A");
            power += k * got * w;
        }
        assert!(power < 0.0, "{power} W");
    }

    /// A drive the plant cannot build is an error naming its key.
    #[test]
    fn a_bad_drive_is_refused_by_key() {
        let mut setup = PlantSetup {
            params: Params::paper(),
            geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
            noise: SensorNoiseFile::paper(),
            rate_hz: 5000.0,
            substeps: 1,
            compute_latency_ticks: 0,
            coil_drive: CoilDriveFile {
                supply_voltage_v: 10.0,
                ..circuit(18)
            },
            excitation: Excitation::default(),
            initial_rel_pose: [0.0; 6],
            initial_current_a: [0.0; N_COILS],
            seed: 1,
            noise_on: false,
            faults: Vec::new(),
        };
        let e = Plant::new(setup.clone()).unwrap_err().to_string();
        assert!(e.starts_with("plant.coil_drive.supply_voltage_v:"), "{e}");
        setup.coil_drive.supply_voltage_v = 12.0;
        // The bias the run starts on flows, clamped to ±I_max as in the drive.
        setup.initial_current_a = [1.0, -4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5];
        let mut p = Plant::new(setup).expect("builds");
        let out = p.initial_output();
        assert_eq!(&out.truth.coil_current_a[..2], &[1.0, -3.0]);
    }

    /// A plant at rest, without noise, in orbit, at `pose` (m, rad) with
    /// `current_a` (A) flowing.
    fn at_rest(params: Params, pose: [f64; 6], current_a: [f64; N_COILS]) -> Plant {
        Plant::new(PlantSetup {
            params,
            geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
            noise: SensorNoiseFile::paper(),
            rate_hz: 5000.0,
            substeps: 1,
            compute_latency_ticks: 0,
            coil_drive: CoilDriveFile::default(),
            excitation: Excitation::default(),
            initial_rel_pose: pose,
            initial_current_a: current_a,
            seed: 1,
            noise_on: false,
            faults: Vec::new(),
        })
        .expect("the plant builds")
    }

    /// The inertial z force (N) that the currents of `with` make beyond
    /// those of `without`, both at the same state: m·(Δa_o + Δα × C·r_c),
    /// the load of `rigid_body_accelerations` taken back out of the truth.
    fn coil_force_z(p: &Params, with: &Truth, without: &Truth) -> f64 {
        let c = attitude_matrix(DVec3::from_slice(&with.platform_pose[3..]));
        let d = |i: usize| with.platform_acc[i] - without.platform_acc[i];
        let (da, dalpha) = (DVec3::new(d(0), d(1), d(2)), DVec3::new(d(3), d(4), d(5)));
        (p.mass_kg * (da + dalpha.cross(c * p.com_offset_m))).z
    }

    /// Coil 2 pushes +z. The platform 1 mm up (s_2 = +1 mm), at rest, coil 2
    /// at 1.2 A alone, γ_2 = 2.5 /m, κ = −800 /m²: its force is
    /// 20·(1 + 2.5·1e-3 − 800·1e-6)·1.2 = 24.0408 N, against 24 N with a
    /// flat profile. Checked at the start and after one tick with the
    /// current held (the lag holds it exactly), where s_2 is what the
    /// truth's relative pose says; the cables' load is taken out by a plant
    /// at the same state without current.
    #[test]
    fn a_coils_force_follows_its_place_in_the_gap() {
        let mut params = Params::paper();
        params.force_constant_gradient_per_m[1] = 2.5;
        params.force_constant_curvature_per_m2 = -800.0;
        let mut i = [0.0; N_COILS];
        i[1] = 1.2;
        let pose = [0.0, 0.0, 1e-3, 0.0, 0.0, 0.0];
        let mut p = at_rest(params.clone(), pose, i);
        let mut none = at_rest(params.clone(), pose, [0.0; N_COILS]);
        let (out, reference) = (p.initial_output(), none.initial_output());
        let f = coil_force_z(&params, &out.truth, &reference.truth);
        let want: f64 = 20.0 * (1.0 + 2.5 * 1e-3 - 800.0 * 1e-6) * 1.2;
        assert!((want - 24.0408).abs() < 1e-12);
        assert!((f - want).abs() < 1e-12 * want, "{f} vs {want} N");
        // One tick on: the platform has moved (by ~1e-8 m); the force is the
        // profile's at the new gap position.
        let coils = Coils {
            current_cmd_a: i,
            ..Default::default()
        };
        let out = p.step(
            Tick {
                index: 0,
                dt_s: 2e-4,
            },
            &coils,
        );
        assert_eq!(out.truth.coil_current_a, i);
        let mut none = at_rest(params.clone(), pose, [0.0; N_COILS]);
        none.state = p.state;
        let reference = none.initial_output();
        let r = out.truth.rel_pose;
        let c_rel = attitude_matrix(DVec3::new(r[3], r[4], r[5]));
        let s2 = model::actuators::gap_position_m(&params, 1, DVec3::new(r[0], r[1], r[2]), c_rel);
        assert!(s2 != 1e-3 && (s2 - 1e-3).abs() < 1e-6, "{s2}");
        let f = coil_force_z(&params, &out.truth, &reference.truth);
        let want = 20.0 * (1.0 + 2.5 * s2 - 800.0 * s2 * s2) * 1.2;
        assert!((f - want).abs() < 1e-12 * want, "{f} vs {want} N");
        // A flat profile at the same place: the constant 24 N.
        params.force_constant_gradient_per_m = [0.0; N_COILS];
        params.force_constant_curvature_per_m2 = 0.0;
        let mut flat = at_rest(params.clone(), pose, i);
        let mut none = at_rest(params.clone(), pose, [0.0; N_COILS]);
        let f = coil_force_z(
            &params,
            &flat.initial_output().truth,
            &none.initial_output().truth,
        );
        assert!((f - 24.0).abs() < 1e-12 * 24.0, "{f} N");
    }

    /// The plant of `params` stepped 400 ticks (a shaking base, varying
    /// commands, noise on, two sub-steps, one tick of latency; the lag and
    /// the circuit drive): a digest of its sensors and truth per drive.
    fn digest_of_400_ticks(params: Params) -> [u64; 2] {
        [CoilDriveFile::default(), circuit(18)].map(|drive| {
            let mut p = Plant::new(PlantSetup {
                params: params.clone(),
                geometry: SensorGeometry::new(0.2, std::f64::consts::FRAC_PI_2, 0.22),
                noise: SensorNoiseFile::paper(),
                rate_hz: 5000.0,
                substeps: 2,
                compute_latency_ticks: 1,
                coil_drive: drive,
                excitation: Excitation::table2(0.1),
                initial_rel_pose: [0.5e-3, -0.3e-3, 0.2e-3, 1e-3, -0.5e-3, 0.8e-3],
                initial_current_a: [0.1; N_COILS],
                seed: 5,
                noise_on: true,
                faults: Vec::new(),
            })
            .expect("the plant builds");
            let mut d = msgs::Digest::default();
            // The sensors as they were before the coil currents were measured.
            let old_sensor_fields = 4;
            let out = p.initial_output();
            d.add_prefix(&out.sensors, old_sensor_fields);
            d.add(&out.truth);
            let clock = runtime::LockstepClock::new(5000.0, 1.0);
            for k in 0..400u64 {
                let mut coils = Coils {
                    tick: k,
                    saturation_scale: 1.0,
                    ..Default::default()
                };
                for (a, i) in coils.current_cmd_a.iter_mut().enumerate() {
                    *i = 0.8 * ((k as f64) * 0.013 * (1.0 + a as f64)).sin();
                }
                let out = p.step(clock.tick(k), &coils);
                d.add_prefix(&out.sensors, old_sensor_fields);
                d.add(&out.truth);
            }
            d.0
        })
    }

    /// A flat profile leaves the plant's bits as they were before the
    /// profile existed: the digests below were computed at 2f187e6 (before
    /// the profile) with this very function on `Params::paper()`, which had
    /// no profile then. A curved profile changes them, with either drive.
    #[test]
    fn a_flat_profile_changes_no_bit_and_a_curved_one_does() {
        let before = [0x9d3d_163e_2449_fe4a, 0xfba8_869f_8d0c_6093];
        let mut params = Params::paper();
        params.force_constant_curvature_per_m2 = 0.0;
        assert_eq!(digest_of_400_ticks(params.clone()), before);
        params.force_constant_curvature_per_m2 = -800.0;
        let curved = digest_of_400_ticks(params.clone());
        assert!(curved[0] != before[0] && curved[1] != before[1]);
        params.force_constant_curvature_per_m2 = 0.0;
        params.force_constant_gradient_per_m[6] = 0.8;
        let sloped = digest_of_400_ticks(params);
        assert!(sloped[0] != before[0] && sloped[1] != before[1]);
    }
}
