//! # allocator — from the wrench the loops ask for to eight coil currents
//!
//! Blends the two loops' wrenches as the supervisor directs, then solves
//! `B(θ)·f₀ = W` for the coil forces f₀, where B is the effectiveness matrix of
//! eq. (19)–(20) at the estimated attitude (`model::actuators::effectiveness`):
//!
//! * minimum norm, `f₀ = Bᵀ(BBᵀ)⁻¹W` (a 6×6 Cholesky solve per tick; SVD
//!   pseudo-inverse when failed coils leave BBᵀ singular);
//! * a failed coil is a zeroed column: the others take its share. A coil is
//!   failed when the configuration says so, or when its measured current
//!   stops following its commands (`coil_monitor.rs`, issue 12): from that
//!   tick on it is flown around and its amplifier inhibited
//!   (`Coils::failed_coils`, which switches the coil out in the plant); until
//!   the inhibit acts, the force of what it still carries (a stuck or railed
//!   amplifier) is taken out of the wrench the others make;
//! * the ground DC bias — the coil forces that carry the weight, `B⁺·[0 0 mg 0 0 0]`
//!   — is added on top (only when gravity is on);
//! * saturation scales the dynamic part alone by the largest factor in (0, 1]
//!   that keeps every coil within ±I_max, so the wrench keeps its direction and
//!   the weight stays carried.
//!
//! What it must never do: read the wall clock, do I/O, allocate in `step`, or
//! command a current beyond the limit or a non-finite one.

use glam::DVec3;
use model::actuators::effectiveness;
use model::kinematics::attitude_matrix;
use model::{Mat6, Mat6x8, Params, Vec6, Vec8, N_COILS};
use msgs::{port, Coils, Estimate, Mode, Port, Supervision, Wrench};
use runtime::{Node, Tick};
use serde::{Deserialize, Serialize};

pub mod coil_monitor;
use coil_monitor::CoilMonitor;

/// `[allocator]` of `config/paper.toml`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AllocatorFile {
    /// Coils (1–8) known to have failed; they are never commanded.
    pub failed_coils: Vec<u32>,
    /// The current a healthy coil's measurement may differ from its
    /// commands' lag by, beyond [`coil_monitor::RELATIVE_TOLERANCE`] of it
    /// (A); 0 (or absent, as in recordings made before) checks nothing.
    #[serde(default)]
    pub coil_current_tolerance_a: f64,
    /// Ticks in a row of mismatch that find a coil faulty (≥ 1).
    #[serde(default = "default_coil_check_ticks")]
    pub coil_check_ticks: u32,
}

fn default_coil_check_ticks() -> u32 {
    5
}

/// No coil failed, none checked.
impl Default for AllocatorFile {
    fn default() -> Self {
        AllocatorFile {
            failed_coils: vec![],
            coil_current_tolerance_a: 0.0,
            coil_check_ticks: default_coil_check_ticks(),
        }
    }
}

/// What an allocator process is built from.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct AllocatorSpec {
    pub params: model::ParamsFile,
    pub allocator: AllocatorFile,
}

impl AllocatorSpec {
    pub fn build(&self) -> Result<Allocator, String> {
        let params = self.params.to_si().map_err(|e| e.to_string())?;
        Allocator::new(params, &self.allocator).map_err(|e| e.to_string())
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AllocatorError {
    #[error("allocator.failed_coils: coil {0} does not exist (coils are 1–8)")]
    NoSuchCoil(u32),
    #[error("allocator.failed_coils: without coils {0:?} the rest cannot produce all six wrench components")]
    Uncontrollable(Vec<u32>),
    #[error("allocator.coil_current_tolerance_a: {0} must be finite and in [0, 1] A")]
    Tolerance(f64),
    #[error("allocator.coil_check_ticks: {0} must be in [1, 10000]")]
    CheckTicks(u32),
}

/// Everything the allocator reads on one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AllocatorInput {
    pub estimate: Estimate,
    pub abs: Wrench,
    pub rel: Wrench,
    pub supervision: Supervision,
}

/// The coil forces (N) of minimum norm that produce a wrench with one
/// matrix B: `Bᵀ(BBᵀ)⁻¹W` by Cholesky, or the SVD pseudo-inverse when coils
/// have failed or BBᵀ is singular.
enum MinNorm<'b> {
    Cholesky(&'b Mat6x8, nalgebra::Cholesky<f64, nalgebra::U6>),
    PseudoInverse(nalgebra::SMatrix<f64, N_COILS, 6>),
}

impl MinNorm<'_> {
    fn solve(&self, w: &Vec6) -> Vec8 {
        match self {
            MinNorm::Cholesky(b, ch) => b.transpose() * ch.solve(w),
            MinNorm::PseudoInverse(pinv) => pinv * w,
        }
    }
}

/// The allocator node.
#[derive(Debug, Clone)]
pub struct Allocator {
    params: Params,
    /// 1 for a working coil, 0 for a failed one.
    mask: [f64; N_COILS],
    all_working: bool,
    weight_wrench: Vec6,
    /// Bits of the coils configured as failed.
    configured_failed: u32,
    tolerance_a: f64,
    check_ticks: u32,
    /// Built on the first step, when the tick's length is known.
    monitor: Option<CoilMonitor>,
    /// Bits of the coils the monitor found faulty.
    found_failed: u32,
    /// What was written last tick (A).
    last_cmd_a: [f64; N_COILS],
}

impl Allocator {
    pub fn new(params: Params, cfg: &AllocatorFile) -> Result<Self, AllocatorError> {
        if !(cfg.coil_current_tolerance_a.is_finite()
            && (0.0..=1.0).contains(&cfg.coil_current_tolerance_a))
        {
            return Err(AllocatorError::Tolerance(cfg.coil_current_tolerance_a));
        }
        if !(1..=10_000).contains(&cfg.coil_check_ticks) {
            return Err(AllocatorError::CheckTicks(cfg.coil_check_ticks));
        }
        let mut mask = [1.0; N_COILS];
        let mut configured_failed = 0u32;
        for &c in &cfg.failed_coils {
            if !(1..=N_COILS as u32).contains(&c) {
                return Err(AllocatorError::NoSuchCoil(c));
            }
            mask[(c - 1) as usize] = 0.0;
            configured_failed |= 1 << (c - 1);
        }
        let mut b = effectiveness(&params, glam::DMat3::IDENTITY, DVec3::ZERO);
        for (a, m) in mask.iter().enumerate() {
            b.column_mut(a).scale_mut(*m);
        }
        if b.rank(1e-9) < 6 {
            return Err(AllocatorError::Uncontrollable(cfg.failed_coils.clone()));
        }
        let weight = params.mass_kg * params.gravity_m_per_s2;
        let mut a = Allocator {
            all_working: mask.iter().all(|m| *m == 1.0),
            mask,
            weight_wrench: Vec6::new(0.0, 0.0, weight, 0.0, 0.0, 0.0),
            params,
            configured_failed,
            tolerance_a: cfg.coil_current_tolerance_a,
            check_ticks: cfg.coil_check_ticks,
            monitor: None,
            found_failed: 0,
            last_cmd_a: [0.0; N_COILS],
        };
        a.last_cmd_a = a.bias_currents_a();
        Ok(a)
    }

    /// Coils found faulty from their currents so far, bit a for coil a + 1.
    pub fn found_failed_coils(&self) -> u32 {
        self.found_failed
    }

    /// How near a healthy coil came to being found faulty: its largest
    /// residual over its limit (0 with the check off).
    pub fn coil_check_peak_ratio(&self) -> f64 {
        self.monitor.as_ref().map_or(0.0, CoilMonitor::peak_ratio)
    }

    /// Feed the coil check this tick's measured currents and the command
    /// they answer (`Estimate::coils_tick`); fly around a coil newly found
    /// faulty.
    fn check_coils(&mut self, tick: Tick, measured_a: &[f64; N_COILS], coils_tick: u64) {
        if self.tolerance_a <= 0.0 {
            return;
        }
        let start = self.last_cmd_a;
        let (dt, tau, tol, n) = (
            tick.dt_s,
            self.params.amplifier_time_constant_s,
            self.tolerance_a,
            self.check_ticks,
        );
        let monitor = self.monitor.get_or_insert_with(|| {
            let mut m = CoilMonitor::new(dt, tau, tol, n);
            m.start_from(&start);
            m
        });
        // The configured ones carry nothing to compare.
        let found = monitor.update(measured_a, coils_tick) & !self.configured_failed;
        if found != self.found_failed {
            self.found_failed = found;
            for a in 0..N_COILS {
                if found & (1 << a) != 0 {
                    self.mask[a] = 0.0;
                }
            }
            self.all_working = false;
        }
    }

    /// Remember the command going out, for the next tick and for when the
    /// coils acknowledge it.
    fn wrote(&mut self, out: &Coils) {
        self.last_cmd_a = out.current_cmd_a;
        if let Some(m) = &mut self.monitor {
            m.wrote(out.tick, &out.current_cmd_a);
        }
    }

    /// The ground bias currents at zero attitude (A): what carries the weight.
    /// Zero when gravity is off.
    pub fn bias_currents_a(&self) -> [f64; N_COILS] {
        if self.weight_wrench[2] == 0.0 {
            return [0.0; N_COILS];
        }
        let mut b = effectiveness(&self.params, glam::DMat3::IDENTITY, DVec3::ZERO);
        for (a, m) in self.mask.iter().enumerate() {
            b.column_mut(a).scale_mut(*m);
        }
        let f = self.min_norm(&b).solve(&self.weight_wrench);
        std::array::from_fn(|a| f[a] / self.params.coil_force_constant_n_per_a[a])
    }

    /// The minimum-norm solver of matrix `b`, factored once for every
    /// wrench solved with it (on the ground: the dynamic wrench and the
    /// weight).
    fn min_norm<'b>(&self, b: &'b Mat6x8) -> MinNorm<'b> {
        if self.all_working {
            let bbt: Mat6 = b * b.transpose();
            if let Some(ch) = bbt.cholesky() {
                return MinNorm::Cholesky(b, ch);
            }
        }
        MinNorm::PseudoInverse(
            b.pseudo_inverse(1e-12)
                .unwrap_or_else(|_| nalgebra::SMatrix::zeros()),
        )
    }

    /// The blended wrench request of this tick (N, N·m), before allocation:
    /// Levitate and Capture use the capture law alone; Isolate mixes the
    /// isolation blend (band-passed absolute + low-passed relative) with the
    /// centring blend (the same pair at the higher centring crossover) by the
    /// supervisor's centring weight. Each blend is complementary, so any mix
    /// of the two is too: the weight moves the crossover, it switches nothing.
    /// After Levitate or Capture the capture law hands over by the
    /// supervisor's capture weight, which falls smoothly from 1 to 0.
    pub fn blend(input: &AllocatorInput) -> [f64; 6] {
        let sup = &input.supervision;
        let unit = |v: f64, otherwise: f64| {
            if v.is_finite() {
                v.clamp(0.0, 1.0)
            } else {
                otherwise
            }
        };
        let capture = if matches!(
            sup.mode,
            Mode::Levitate | Mode::Capture | Mode::SafeCentre | Mode::SafeHold
        ) {
            1.0
        } else {
            unit(sup.capture_weight, 0.0)
        };
        let lambda = unit(sup.centring_weight, 1.0);
        std::array::from_fn(|i| {
            let isolation = input.abs.filtered[i] + input.rel.filtered[i];
            let centring = input.abs.centring[i] + input.rel.centring[i];
            let mix = (1.0 - lambda) * isolation + lambda * centring;
            // The pure cases are computed as before the capture weight was
            // mixed in, so recordings from then replay bit for bit.
            let w = if capture == 1.0 {
                input.rel.unfiltered[i]
            } else if capture == 0.0 {
                mix
            } else {
                capture * input.rel.unfiltered[i] + (1.0 - capture) * mix
            };
            if w.is_finite() {
                w
            } else {
                0.0
            }
        })
    }
}

/// The two wrenches, the estimate and the supervision in, the coil currents
/// out. The absolute wrench is read first: the wrenches come last (they wait
/// for the supervision, which waits for the estimate), so the others are
/// there by then — fewer wake-ups, the same inputs.
impl runtime::Ports for Allocator {
    type Inputs = (
        Port<Wrench>,
        Port<Wrench>,
        Port<Estimate>,
        Port<Supervision>,
    );
    const INPUTS: Self::Inputs = (
        port::WRENCH_ABS,
        port::WRENCH_REL,
        port::ESTIMATE,
        port::SUPERVISION,
    );
    const OUTPUT: Port<Coils> = port::COILS;
    // Its coils act on the plant, which does not wait: after a stall only
    // the present's command can still act (its coil check must not take
    // the backlog's for commands that did).
    const CATCH_UP: runtime::CatchUp = runtime::CatchUp::Newest;

    fn assemble(
        (abs, rel, estimate, supervision): (Wrench, Wrench, Estimate, Supervision),
    ) -> AllocatorInput {
        AllocatorInput {
            estimate,
            abs,
            rel,
            supervision,
        }
    }
}

impl Node for Allocator {
    type Input = AllocatorInput;
    type Output = Coils;
    const NAME: &'static str = "allocator";

    fn step(&mut self, tick: Tick, input: &AllocatorInput) -> Coils {
        self.check_coils(
            tick,
            &input.estimate.coil_current_a,
            input.estimate.coils_tick,
        );
        let mut out = Coils {
            tick: tick.index,
            saturation_scale: 1.0,
            failed_coils: u64::from(self.configured_failed | self.found_failed),
            ..Default::default()
        };
        if matches!(input.supervision.mode, Mode::Idle | Mode::Safe) {
            self.wrote(&out);
            return out;
        }
        let requested = Self::blend(input);
        let pose = &input.estimate.rel_pose;
        let theta = if pose[3..].iter().all(|v| v.is_finite()) {
            DVec3::new(pose[3], pose[4], pose[5])
        } else {
            DVec3::ZERO
        };
        // Unmasked: what a coil found faulty still pushes with (below).
        let full = effectiveness(&self.params, attitude_matrix(theta), theta);
        let mut b = full;
        if !self.all_working {
            for (a, m) in self.mask.iter().enumerate() {
                b.column_mut(a).scale_mut(*m);
            }
        }
        let w = Vec6::from_row_slice(&requested);
        // Each coil's own force constant: the nominal one unless the
        // configuration gives a calibrated spread.
        let kf = Vec8::from_row_slice(&self.params.coil_force_constant_n_per_a);
        let solver = self.min_norm(&b);
        let i_dyn = solver.solve(&w).component_div(&kf);
        // What the coils found faulty still carry (a stuck or railed
        // amplifier) pushes with the weight: the others carry both.
        let mut held = self.weight_wrench;
        if self.found_failed != 0 {
            for a in 0..N_COILS {
                let i = input.estimate.coil_current_a[a];
                if self.found_failed & (1 << a) != 0 && i.is_finite() {
                    held -= full.column(a)
                        * (kf[a]
                            * i.clamp(-self.params.current_limit_a, self.params.current_limit_a));
                }
            }
        }
        let i_bias = if held != Vec6::zeros() {
            solver.solve(&held).component_div(&kf)
        } else {
            Vec8::zeros()
        };
        // Largest s ∈ [0, 1] with |i_bias + s·i_dyn| ≤ I_max on every coil.
        let lim = self.params.current_limit_a;
        let mut scale: f64 = 1.0;
        for a in 0..N_COILS {
            let (ib, id) = (i_bias[a], i_dyn[a]);
            if id.abs() < 1e-300 {
                continue;
            }
            let room = if id > 0.0 { lim - ib } else { -lim - ib };
            scale = scale.min((room / id).max(0.0));
        }
        let cmd: Vec8 = i_bias + i_dyn * scale;
        for a in 0..N_COILS {
            let c = cmd[a] * self.mask[a];
            out.current_cmd_a[a] = if c.is_finite() {
                c.clamp(-lim, lim)
            } else {
                0.0
            };
        }
        // i·(s·k) per coil, in that order: the bits of the scalar form.
        let achieved = b * i_dyn.zip_map(&kf, |i, k| i * (scale * k));
        out.requested = requested;
        out.achieved = std::array::from_fn(|i| achieved[i]);
        out.saturation_scale = scale;
        self.wrote(&out);
        out
    }

    /// No command goes out: the coils keep the last one, and the held
    /// estimate's currents are not news for the coil check.
    fn step_missed(&mut self, _: Tick, _: &AllocatorInput) {
        if let Some(m) = &mut self.monitor {
            m.advance(&self.last_cmd_a);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(w: [f64; 6]) -> AllocatorInput {
        AllocatorInput {
            abs: Wrench {
                filtered: w,
                ..Default::default()
            },
            supervision: Supervision {
                mode: Mode::Isolate,
                ..Default::default()
            },
            ..Default::default()
        }
    }

    fn tick() -> Tick {
        Tick {
            index: 0,
            dt_s: 2e-4,
        }
    }

    /// The capture weight mixes the capture law with the blends in Isolate;
    /// Levitate and Capture use the capture law whatever the weight says; a
    /// non-finite weight counts as 0 (capture) or 1 (centring).
    #[test]
    fn capture_weight_mixes_the_capture_law_in() {
        let mut i = input([0.0; 6]);
        i.abs.filtered[0] = 1.0; // isolation blend
        i.abs.centring[0] = 3.0; // centring blend
        i.rel.unfiltered[0] = 10.0; // capture law
        i.supervision.centring_weight = 0.5;
        i.supervision.capture_weight = 0.25;
        assert_eq!(Allocator::blend(&i)[0], 0.25 * 10.0 + 0.75 * 2.0);
        i.supervision.capture_weight = 0.0;
        assert_eq!(Allocator::blend(&i)[0], 2.0);
        i.supervision.capture_weight = f64::NAN;
        assert_eq!(Allocator::blend(&i)[0], 2.0);
        i.supervision.centring_weight = f64::NAN;
        assert_eq!(Allocator::blend(&i)[0], 3.0);
        i.supervision.mode = Mode::Capture;
        i.supervision.capture_weight = 0.0;
        assert_eq!(Allocator::blend(&i)[0], 10.0);
    }

    #[test]
    fn produces_the_requested_wrench() {
        let mut a = Allocator::new(
            Params::paper(),
            &AllocatorFile {
                failed_coils: vec![],
                ..Default::default()
            },
        )
        .unwrap();
        let w = [1.0, -2.0, 3.0, 0.1, -0.2, 0.3];
        let out = a.step(tick(), &input(w));
        for i in 0..6 {
            assert!((out.achieved[i] - w[i]).abs() < 1e-12, "{i}");
        }
        assert_eq!(out.saturation_scale, 1.0);
    }

    #[test]
    fn saturation_keeps_the_direction() {
        let mut a = Allocator::new(
            Params::paper(),
            &AllocatorFile {
                failed_coils: vec![],
                ..Default::default()
            },
        )
        .unwrap();
        let w = [500.0, 0.0, 200.0, 0.0, 10.0, 0.0];
        let out = a.step(tick(), &input(w));
        assert!(out.saturation_scale < 1.0);
        let peak = out.current_cmd_a.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        assert!((peak - 3.0).abs() < 1e-9, "one coil at the limit: {peak}");
        for i in 0..6 {
            assert!((out.achieved[i] - w[i] * out.saturation_scale).abs() < 1e-9);
        }
    }

    #[test]
    fn a_failed_coil_is_masked_and_the_rest_reallocate() {
        let mut a = Allocator::new(
            Params::paper(),
            &AllocatorFile {
                failed_coils: vec![2],
                ..Default::default()
            },
        )
        .unwrap();
        let w = [0.5, 0.2, 1.0, 0.05, -0.03, 0.02];
        let out = a.step(tick(), &input(w));
        assert_eq!(out.current_cmd_a[1], 0.0);
        for i in 0..6 {
            assert!((out.achieved[i] - w[i]).abs() < 1e-9, "{i}");
        }
        assert!(matches!(
            Allocator::new(
                Params::paper(),
                &AllocatorFile {
                    failed_coils: vec![9],
                    ..Default::default()
                }
            ),
            Err(AllocatorError::NoSuchCoil(9))
        ));
        assert!(matches!(
            Allocator::new(
                Params::paper(),
                &AllocatorFile {
                    failed_coils: vec![2, 4],
                    ..Default::default()
                }
            ),
            Err(AllocatorError::Uncontrollable(_))
        ));
    }

    /// A coil whose measured current stops following its commands (its
    /// amplifier stuck at 1 A) is found within the check's ticks, is never
    /// commanded again, and the other seven make the requested wrench with
    /// what it still pushes taken out; a healthy coil is never found.
    #[test]
    fn a_coil_found_stuck_online_is_flown_around() {
        let p = Params::paper();
        let cfg = AllocatorFile {
            coil_current_tolerance_a: 0.002,
            coil_check_ticks: 5,
            ..Default::default()
        };
        let mut a = Allocator::new(p.clone(), &cfg).unwrap();
        let w = [0.5, 0.2, 1.0, 0.05, -0.03, 0.02];
        let decay = (-tick().dt_s / p.amplifier_time_constant_s).exp();
        let (mut current, mut last) = ([0.0; N_COILS], [0.0; N_COILS]);
        let mut found_at = None;
        for k in 0..200u64 {
            // The lag plant without latency; coil 3 sticks at 1 A from tick 100.
            for c in 0..N_COILS {
                current[c] = last[c] + (current[c] - last[c]) * decay;
            }
            if k >= 100 {
                current[2] = 1.0;
            }
            let mut i = input(w);
            i.estimate.coil_current_a = current;
            i.estimate.coils_tick = k.checked_sub(1).unwrap_or(msgs::NO_COMMAND);
            let t = Tick {
                index: k,
                dt_s: tick().dt_s,
            };
            let out = a.step(t, &i);
            if out.failed_coils != 0 && found_at.is_none() {
                assert!(k >= 100, "a healthy coil was found at tick {k}");
                found_at = Some(k);
                assert_eq!(out.failed_coils, 1 << 2);
            }
            if let Some(f) = found_at {
                if k > f {
                    assert_eq!(out.current_cmd_a[2], 0.0);
                    // What the seven make plus what coil 3 pushes at 1 A.
                    let b = effectiveness(&p, glam::DMat3::IDENTITY, DVec3::ZERO);
                    let f_all = Vec8::from_fn(|c, _| {
                        let amps = if c == 2 { 1.0 } else { out.current_cmd_a[c] };
                        amps * p.coil_force_constant_n_per_a[c]
                    });
                    let made = b * f_all;
                    for d in 0..6 {
                        assert!(
                            (made[d] - w[d]).abs() < 1e-9,
                            "dof {d}: {} vs {}",
                            made[d],
                            w[d]
                        );
                    }
                }
            }
            last = out.current_cmd_a;
        }
        let k = found_at.expect("the stuck coil is found");
        assert!((100..110).contains(&k), "found at {k}");
        assert_eq!(a.found_failed_coils(), 1 << 2);
    }

    #[test]
    fn bad_coil_check_settings_are_refused() {
        for (tol, n) in [(f64::NAN, 5), (-1.0, 5), (2.0, 5), (0.002, 0)] {
            let cfg = AllocatorFile {
                coil_current_tolerance_a: tol,
                coil_check_ticks: n,
                ..Default::default()
            };
            assert!(Allocator::new(Params::paper(), &cfg).is_err(), "{tol} {n}");
        }
    }

    /// With a calibrated spread of force constants the currents differ
    /// coil by coil so that the forces, and the wrench, stay the requested.
    #[test]
    fn each_coils_own_force_constant_is_divided_out() {
        let mut p = Params::paper();
        p.gravity_m_per_s2 = 9.80665;
        let scale = [1.05, 0.95, 1.02, 0.97, 1.0, 1.04, 0.96, 1.01];
        p.coil_force_constant_n_per_a = scale.map(|s| p.force_constant_n_per_a * s);
        let nominal = Params {
            coil_force_constant_n_per_a: [p.force_constant_n_per_a; N_COILS],
            ..p.clone()
        };
        let none = AllocatorFile {
            failed_coils: vec![],
            ..Default::default()
        };
        let w = [0.3, -0.2, 0.5, 0.01, -0.02, 0.015];
        let spread = Allocator::new(p.clone(), &none)
            .unwrap()
            .step(tick(), &input(w));
        let same = Allocator::new(nominal, &none)
            .unwrap()
            .step(tick(), &input(w));
        let b = effectiveness(&p, glam::DMat3::IDENTITY, DVec3::ZERO);
        for (a, s) in scale.iter().enumerate() {
            // Force of coil a = k·s·i_spread = k·i_nominal.
            let f = p.coil_force_constant_n_per_a[a] * spread.current_cmd_a[a];
            let f0 = p.force_constant_n_per_a * same.current_cmd_a[a];
            assert!(
                (f - f0).abs() < 1e-12,
                "coil {}: {f} vs {f0} (scale {s})",
                a + 1
            );
        }
        let forces =
            Vec8::from_fn(|a, _| p.coil_force_constant_n_per_a[a] * spread.current_cmd_a[a]);
        let wrench = b * forces;
        assert!(
            (wrench[2] - (16.0 * 9.80665 + w[2])).abs() < 1e-9,
            "{}",
            wrench[2]
        );
        assert!((wrench[0] - w[0]).abs() < 1e-9);
    }

    #[test]
    fn ground_bias_carries_the_weight_on_the_vertical_coils() {
        let mut p = Params::paper();
        p.gravity_m_per_s2 = 9.80665;
        let mut a = Allocator::new(
            p.clone(),
            &AllocatorFile {
                failed_coils: vec![],
                ..Default::default()
            },
        )
        .unwrap();
        let out = a.step(tick(), &input([0.0; 6]));
        let b = effectiveness(&p, glam::DMat3::IDENTITY, DVec3::ZERO);
        let f = b * Vec8::from_row_slice(&out.current_cmd_a) * p.force_constant_n_per_a;
        assert!((f[2] - 16.0 * 9.80665).abs() < 1e-9);
        // About 2 A in each vertical coil (DESIGN.md), ±: coils 4 and 8 push −z.
        for &v in &[1usize, 3, 5, 7] {
            assert!(
                (out.current_cmd_a[v].abs() - 1.96).abs() < 0.2,
                "coil {}: {}",
                v + 1,
                out.current_cmd_a[v]
            );
        }
        // Idle and Safe command nothing.
        let mut idle = input([1.0; 6]);
        idle.supervision.mode = Mode::Safe;
        assert!(a
            .step(tick(), &idle)
            .current_cmd_a
            .iter()
            .all(|c| *c == 0.0));
    }

    /// Issue 12 (Why): "of the 28 coil pairs, 12 are refused as
    /// uncontrollable". That is the geometry's, not the allocator's. The
    /// four horizontal coils (1, 3, 5, 7: pushing along x or y) alone make
    /// F_x, F_y and M_z; the four vertical ones (2, 4, 6, 8) alone make F_z,
    /// M_x and M_y. Two lost from one group leave two coils for that group's
    /// three DOF: B's rank is 5 and some wrench cannot be made by any
    /// currents. So the 12 refused pairs are exactly the 6 + 6 within a
    /// group; the 16 mixed pairs fly (on 3 + 3).
    #[test]
    fn the_coil_pairs_that_leave_a_wrench_unmade_are_the_geometrys() {
        let p = Params::paper();
        let b = effectiveness(&p, glam::DMat3::IDENTITY, DVec3::ZERO);
        let vertical = |c: u32| p.actuators[(c - 1) as usize].axis == 2;
        let mut refused = 0;
        for i in 1..=8u32 {
            for j in i + 1..=8 {
                let mut six = b;
                six.column_mut((i - 1) as usize).fill(0.0);
                six.column_mut((j - 1) as usize).fill(0.0);
                let rank = six.rank(1e-9);
                let built = Allocator::new(
                    p.clone(),
                    &AllocatorFile {
                        failed_coils: vec![i, j],
                        ..Default::default()
                    },
                );
                let same_group = vertical(i) == vertical(j);
                assert_eq!(rank < 6, same_group, "coils {i}, {j}: rank {rank}");
                assert_eq!(built.is_err(), same_group, "coils {i}, {j}");
                refused += usize::from(same_group);
            }
        }
        assert_eq!(refused, 12);
        assert_eq!(
            (1..=8).filter(|&c| vertical(c)).collect::<Vec<_>>(),
            [2, 4, 6, 8]
        );
    }
}
