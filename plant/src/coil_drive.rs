//! # coil_drive — the coil amplifiers as circuits, for `[plant.coil_drive] drive = "circuit"`
//!
//! The plant's own coil model (`drive = "lag"`, the default) is ideal: every
//! coil current follows an exact first-order lag of time constant τ toward
//! its command, clamped to ±I_max. This module is the realistic alternative,
//! per coil:
//!
//! 1. **DAC.** The controller's command (A) is quantised by a DAC of
//!    `dac_bits` bits spanning ±I_max (step 2·I_max / 2^bits, nearest step,
//!    half away from zero), then clamped to ±I_max. A non-finite command
//!    gives 0 A: a sensor fault upstream must leave the coil off, as in the
//!    lag model.
//! 2. **Current loop and coil.** An analog PI on the current error
//!    e = i_ref − i drives the coil L·di/dt = v − R·i − k_e·w, with its output
//!    v clamped to ±V_s. w (m/s) is the coil's velocity along its force axis
//!    relative to its magnet; for a Lorentz actuator k_e (V·s/m) is the force
//!    constant k (N/A), the same number in SI. The gains cancel the coil's
//!    pole, Kp = L/τ (V/A) and Ki = R/τ (V/(A·s)), so that the unsaturated
//!    loop is first order with time constant τ: with w = 0 it *is* the lag.
//!    Anti-windup by back-calculation, dv_I/dt = Ki·e + (v − v_PI)/T_t, with
//!    the tracking time T_t = Kp/Ki = L/R, the integral time of the PI.
//! 3. **Integration.** Over one control tick the reference and w are held:
//!    the reference is what the DAC latched, and w changes little in a
//!    200 µs tick (a few m/s² of relative acceleration change it by well
//!    under 1 mm/s, some 10 mV of back-EMF). Each of the 2n intervals
//!    between the plant's RK4 stage times is split into m equal internal
//!    steps, each ≤ τ/20 and ≤ (L/R)/20. Within a step the loop is linear on
//!    either side of the clamp, and each side is solved exactly (below); a
//!    step whose end lies in another regime than its start is bisected to the
//!    instant the voltage reaches or leaves the rail and finished in the new
//!    regime.
//!
//! ## Why each regime has a closed form
//! Let ε = v_I − R·i − k_e·w, the part of the integrator's voltage v_I not
//! spent on the coil's resistance and back-EMF. Unsaturated,
//! L·di/dt = Kp·e + ε, so de/dt = −e/τ − ε/L, and dε/dt = Ki·e − R·di/dt =
//! −(R/L)·ε. On a rail v = ±V_s, L·di/dt = ±V_s − R·i − k_e·w, and with
//! T_t = L/R the back-calculation gives again dε/dt = −(R/L)·ε. So ε decays
//! at R/L whatever the clamp does, and it is zero from an equilibrium: a
//! saturated transient from rest resumes as the exact lag the moment the
//! voltage leaves the rail, without windup or overshoot. That is why
//! T_t = L/R was chosen over conditional integration, which freezes ε away
//! from zero and makes the state slide along the rail. ε is non-zero only
//! after w changes between ticks (it jumps by −k_e·Δw); the integrator then
//! absorbs the new back-EMF within a few L/R.
//!
//! The module must never read the wall clock, do I/O, draw randomness, or
//! allocate in the per-tick path ([`CoilDrive::quantise`],
//! [`CoilDrive::advance_tick`]); it must not panic on any input.

use model::N_COILS;
use serde::{Deserialize, Serialize};

/// Coil inductance L (H) assumed for "circuit": a voice coil of the size that
/// gives 20 N/A. The paper gives none. With [`DEFAULT_RESISTANCE_OHM`] the
/// electrical time constant L/R is 0.5 ms, the paper configuration's τ.
pub const DEFAULT_INDUCTANCE_H: f64 = 2.0e-3;
/// Coil resistance R (Ω) assumed for "circuit": 36 W per coil at 3 A, a
/// plausible dissipation for a voice coil of this size. The paper gives none.
pub const DEFAULT_RESISTANCE_OHM: f64 = 4.0;
/// Amplifier supply V_s (V) assumed for "circuit": a common industrial rail,
/// twice the 12 V that R·I_max needs, leaving headroom for L·di/dt and
/// back-EMF (12 V of it is 0.6 m/s at 20 V·s/m, far beyond the platform's
/// velocities). With the default L, R and τ, Kp = R, and the voltage of an
/// unsaturated step from rest is R·i_ref throughout: the rail is then reached
/// only through back-EMF.
pub const DEFAULT_SUPPLY_VOLTAGE_V: f64 = 24.0;
/// DAC resolution assumed for "circuit": 18 bits, a common precision DAC;
/// over ±3 A one step is 22.9 µA, 0.46 mN at 20 N/A.
pub const DEFAULT_DAC_BITS: u32 = 18;

/// Largest inductance accepted (H): beyond it the value is a unit slip.
const MAX_INDUCTANCE_H: f64 = 10.0;
/// The largest internal step, as a fraction of the faster electrical time
/// constant: fine enough that the voltage cannot leave the rail and come back
/// unseen within a step.
const STEPS_PER_TIME_CONSTANT: f64 = 20.0;
/// Ceiling on the internal steps of one tick, so a slow tick or a tiny time
/// constant is a configuration error instead of an endless tick.
const MAX_STEPS_PER_TICK: f64 = 1_048_576.0;
/// Halvings that locate a rail crossing within an internal step: the
/// remaining bracket is 2^−24 of a step (≈ 1.5 ps at 25 µs), so the error of
/// finishing the bracket in the old regime is far below rounding.
const BISECTIONS: u32 = 24;
/// Largest number of RK4 sub-steps of the plant (`plant.substeps`).
const MAX_SUBSTEPS: u32 = 1000;

/// Which model turns commanded currents into coil currents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DriveKind {
    /// The plant's exact first-order lag with the current clamp: the ideal
    /// amplifier, and the default so that the bits of existing runs stay.
    #[default]
    Lag,
    /// [`CoilDrive`]: DAC, voltage-limited PI current loop, R–L coil with
    /// back-EMF.
    Circuit,
}

/// `[plant.coil_drive] drive = "lag" | "circuit"` and the circuit's keys. Every key
/// has a default, so a configuration written before them loads and keeps the
/// lag model; the circuit keys are read only with `drive = "circuit"`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoilDriveFile {
    pub drive: DriveKind,
    /// Coil inductance L (H), > 0 and ≤ 10.
    pub inductance_h: f64,
    /// Coil resistance R (Ω), > 0.
    pub resistance_ohm: f64,
    /// Amplifier supply V_s (V): the loop's output is clamped to ±V_s. At
    /// least R·I_max, so the rated current can be held.
    pub supply_voltage_v: f64,
    /// DAC resolution (bits) over ±I_max: 0 = no quantisation, else 4..=32.
    pub dac_bits: u32,
}

impl Default for CoilDriveFile {
    fn default() -> Self {
        CoilDriveFile {
            drive: DriveKind::Lag,
            inductance_h: DEFAULT_INDUCTANCE_H,
            resistance_ohm: DEFAULT_RESISTANCE_OHM,
            supply_voltage_v: DEFAULT_SUPPLY_VOLTAGE_V,
            dac_bits: DEFAULT_DAC_BITS,
        }
    }
}

/// A rejected key and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct DriveError {
    pub key: &'static str,
    pub reason: &'static str,
}

fn err(key: &'static str, reason: &'static str) -> DriveError {
    DriveError { key, reason }
}

fn positive(key: &'static str, v: f64) -> Result<(), DriveError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(key, "must be a finite number > 0"))
    }
}

impl CoilDriveFile {
    /// Check the keys. `current_limit_a` is `[actuators] current_limit_a`
    /// (A), which the supply must be able to drive through R. The ranges are
    /// checked whatever `drive` says (the defaults always pass, so a bad value
    /// is caught before it is used); the supply-against-current check only for
    /// "circuit", since the lag model has no supply and an old configuration
    /// with a large current limit must still load.
    pub fn validate(&self, current_limit_a: f64) -> Result<(), DriveError> {
        positive("plant.coil_drive.inductance_h", self.inductance_h)?;
        if self.inductance_h > MAX_INDUCTANCE_H {
            return Err(err("plant.coil_drive.inductance_h", "must be at most 10 H"));
        }
        positive("plant.coil_drive.resistance_ohm", self.resistance_ohm)?;
        positive("plant.coil_drive.supply_voltage_v", self.supply_voltage_v)?;
        if self.dac_bits != 0 && !(4..=32).contains(&self.dac_bits) {
            return Err(err(
                "plant.coil_drive.dac_bits",
                "must be 0 (no quantisation) or between 4 and 32",
            ));
        }
        if self.drive == DriveKind::Circuit {
            positive("actuators.current_limit_a", current_limit_a)?;
            if self.supply_voltage_v < self.resistance_ohm * current_limit_a {
                return Err(err(
                    "plant.coil_drive.supply_voltage_v",
                    "must be at least resistance_ohm × current_limit_a: \
                     below it the drive cannot hold its rated current",
                ));
            }
        }
        Ok(())
    }
}

/// e^{−a·t}-type factors of one solution interval of length t (s), shared by
/// every coil.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Decay {
    /// e^{−t·R/L}.
    ea: f64,
    /// e^{−t/τ}.
    eb: f64,
    /// 1 − e^{−t·R/L}, from `exp_m1` so that short steps keep their digits.
    one_minus_ea: f64,
    /// (e^{−a·t} − e^{−b·t})/(b − a) (s) with a = R/L, b = 1/τ: the response of
    /// the error to a unit ε. Written so it stays exact at a = b, which the
    /// defaults hit (L/R = τ).
    g_s: f64,
}

impl Decay {
    fn new(t_s: f64, a_per_s: f64, b_per_s: f64) -> Decay {
        let x = -(a_per_s - b_per_s).abs() * t_s;
        // (e^x − 1)/x → 1 as x → 0; `exp_m1` is accurate right down to it.
        let phi = if x == 0.0 { 1.0 } else { x.exp_m1() / x };
        Decay {
            ea: (-a_per_s * t_s).exp(),
            eb: (-b_per_s * t_s).exp(),
            one_minus_ea: -(-a_per_s * t_s).exp_m1(),
            g_s: t_s * (-a_per_s.min(b_per_s) * t_s).exp() * phi,
        }
    }
}

/// One coil's state. The current is kept as its error from the latched
/// reference, i = i_ref − e: the error decays geometrically to nothing, while
/// a current updated in place stops within about 10 ulp of the reference,
/// where the per-step change of an internal step falls below half an ulp.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Coil {
    /// The reference the DAC holds (A).
    i_ref_a: f64,
    /// e = i_ref − i (A).
    e_a: f64,
    /// The PI integrator's voltage v_I (V).
    v_int: f64,
}

impl Coil {
    fn current_a(&self) -> f64 {
        self.i_ref_a - self.e_a
    }
}

/// Which side of the clamp the amplifier is on.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Regime {
    Linear,
    /// The output is pinned at this voltage (V), ±V_s.
    Rail(f64),
}

/// Eight voltage-limited coil drives: DAC, PI current loop, R–L coil with
/// back-EMF. Built once; [`Self::advance_tick`] then integrates one control
/// tick without allocating.
#[derive(Debug, Clone, PartialEq)]
pub struct CoilDrive {
    inductance_h: f64,
    resistance_ohm: f64,
    supply_voltage_v: f64,
    /// Kp = L/τ (V/A).
    kp_v_per_a: f64,
    /// R/L (1/s).
    a_per_s: f64,
    /// 1/τ (1/s).
    b_per_s: f64,
    current_limit_a: f64,
    /// One DAC step (A); 0 = no quantisation.
    dac_step_a: f64,
    /// 2n + 1 for n plant sub-steps.
    stage_points: usize,
    /// Internal steps m between consecutive stage times.
    steps_per_stage: u32,
    /// One internal step (s).
    step_s: f64,
    /// [`Decay`] of one internal step, the same at every step.
    full: Decay,
    coils: [Coil; N_COILS],
    /// Per coil, whether the output was on a rail at any time of the last tick.
    saturated: [bool; N_COILS],
}

impl CoilDrive {
    /// Build the drives at rest with no current. `tau_s` is
    /// `amplifier_time_constant_s` (s), the closed-loop time constant;
    /// `current_limit_a` (A) bounds the reference; `dt_s` is the control tick
    /// (s) and `substeps` the plant's RK4 sub-steps n per tick, 1..=1000.
    /// `file.drive` must be "circuit": with "lag" the plant keeps its exact
    /// lag and needs no drive.
    pub fn new(
        file: &CoilDriveFile,
        tau_s: f64,
        current_limit_a: f64,
        dt_s: f64,
        substeps: u32,
    ) -> Result<Self, DriveError> {
        if file.drive != DriveKind::Circuit {
            return Err(err(
                "plant.coil_drive.drive",
                "is \"lag\": the plant's exact lag model needs no coil drive",
            ));
        }
        positive("actuators.amplifier_time_constant_s", tau_s)?;
        positive("actuators.current_limit_a", current_limit_a)?;
        file.validate(current_limit_a)?;
        positive("control.rate_hz", dt_s)?;
        if substeps == 0 || substeps > MAX_SUBSTEPS {
            return Err(err("plant.substeps", "must be between 1 and 1000"));
        }
        let (l, r) = (file.inductance_h, file.resistance_ohm);
        let stage_s = dt_s / (2.0 * substeps as f64);
        let fastest_s = tau_s.min(l / r);
        // The relative slack keeps a ratio that is an integer up to rounding
        // (100 µs / 25 µs) from taking one step more.
        let m = (stage_s * STEPS_PER_TIME_CONSTANT / fastest_s * (1.0 - 1e-12))
            .ceil()
            .max(1.0);
        let per_tick = m * 2.0 * substeps as f64;
        if per_tick.is_nan() || per_tick > MAX_STEPS_PER_TICK {
            return Err(err(
                "control.rate_hz",
                "the tick is too long for the coil's electrical time constants \
                 (more than 2^20 internal steps per tick)",
            ));
        }
        let steps_per_stage = m as u32;
        let step_s = stage_s / m;
        let a_per_s = r / l;
        let b_per_s = 1.0 / tau_s;
        let dac_step_a = if file.dac_bits == 0 {
            0.0
        } else {
            2.0 * current_limit_a / 2f64.powi(file.dac_bits as i32)
        };
        Ok(CoilDrive {
            inductance_h: l,
            resistance_ohm: r,
            supply_voltage_v: file.supply_voltage_v,
            kp_v_per_a: l / tau_s,
            a_per_s,
            b_per_s,
            current_limit_a,
            dac_step_a,
            stage_points: 2 * substeps as usize + 1,
            steps_per_stage,
            step_s,
            full: Decay::new(step_s, a_per_s, b_per_s),
            coils: [Coil {
                i_ref_a: 0.0,
                e_a: 0.0,
                v_int: 0.0,
            }; N_COILS],
            saturated: [false; N_COILS],
        })
    }

    /// What the DAC puts out for the commands `cmd_a` (A): the nearest DAC
    /// step (half away from zero), clamped to ±I_max; a non-finite command
    /// gives 0 A. Idempotent: a quantised value passes unchanged.
    pub fn quantise(&self, cmd_a: &[f64; N_COILS]) -> [f64; N_COILS] {
        let (step, lim) = (self.dac_step_a, self.current_limit_a);
        cmd_a.map(|c| {
            if !c.is_finite() {
                return 0.0;
            }
            // Clamp first so the division cannot overflow; ±I_max is itself a
            // step (I_max / step = 2^(bits−1)), so the second clamp only
            // guards rounding.
            let c = c.clamp(-lim, lim);
            let q = if step > 0.0 {
                (c / step).round() * step
            } else {
                c
            };
            q.clamp(-lim, lim)
        })
    }

    /// Integrate one control tick. `cmd_a` (A) is the controller's command,
    /// held over the tick; it passes through [`Self::quantise`] here (a
    /// command already quantised gives the same bits). `back_emf_v_per_mps`
    /// is each coil's k_e (V·s/m), numerically its force constant (N/A), and
    /// `coil_vel_mps` its velocity w (m/s) along its force axis relative to
    /// its magnet, both held over the tick; a non-finite k_e·w counts as 0 V.
    ///
    /// `out_a` must hold the 2n + 1 stage points: `out_a[j]` receives the
    /// currents (A) at u_j = j·dt/(2n) into the tick, `out_a[0]` the state at
    /// the tick's start to the bit; the state is left at the tick's end,
    /// `out_a[2n]`. A wrong length is an error and changes nothing.
    pub fn advance_tick(
        &mut self,
        cmd_a: &[f64; N_COILS],
        back_emf_v_per_mps: &[f64; N_COILS],
        coil_vel_mps: &[f64; N_COILS],
        out_a: &mut [[f64; N_COILS]],
    ) -> Result<(), DriveError> {
        if out_a.len() != self.stage_points {
            return Err(err(
                "out_a",
                "must hold 2·substeps + 1 stage points, one per RK4 stage time",
            ));
        }
        let i_ref = self.quantise(cmd_a);
        let bemf_v: [f64; N_COILS] = std::array::from_fn(|a| {
            let v = back_emf_v_per_mps[a] * coil_vel_mps[a];
            // A diverged velocity must not turn the current into NaN; the
            // plant's own state shows the fault.
            if v.is_finite() {
                v
            } else {
                0.0
            }
        });
        self.saturated = [false; N_COILS];
        out_a[0] = self.currents_a();
        // A new reference: the current is continuous, its error jumps.
        for (c, &r) in self.coils.iter_mut().zip(&i_ref) {
            if c.i_ref_a != r {
                c.e_a = r - c.current_a();
                c.i_ref_a = r;
            }
        }
        for point in out_a.iter_mut().skip(1) {
            for a in 0..N_COILS {
                let mut c = self.coils[a];
                let mut saturated = self.saturated[a];
                for _ in 0..self.steps_per_stage {
                    c = self.step(c, bemf_v[a], &mut saturated);
                }
                self.coils[a] = c;
                self.saturated[a] = saturated;
                point[a] = c.current_a();
            }
        }
        Ok(())
    }

    /// The coil currents (A) now: at the end of the last tick.
    pub fn currents_a(&self) -> [f64; N_COILS] {
        self.coils.map(|c| c.current_a())
    }

    /// The PI integrators' voltages v_I (V). At a steady state they hold what
    /// the coil needs, R·i + k_e·w.
    pub fn integrator_v(&self) -> [f64; N_COILS] {
        self.coils.map(|c| c.v_int)
    }

    /// Start the coils at currents `current_a` (A), in equilibrium at rest:
    /// v_I = R·i, so the output R·i holds them with w = 0 and ε = 0, and a
    /// reference equal to them keeps them to the bit. Clamped to ±I_max, a
    /// non-finite value gives 0 A. Not quantised: this is the physical
    /// current, and the first reference the DAC latches moves it by up to
    /// half a step.
    pub fn set_currents_a(&mut self, current_a: &[f64; N_COILS]) {
        let lim = self.current_limit_a;
        for (c, &i) in self.coils.iter_mut().zip(current_a) {
            let i = if i.is_finite() {
                i.clamp(-lim, lim)
            } else {
                0.0
            };
            *c = Coil {
                i_ref_a: i,
                e_a: 0.0,
                v_int: self.resistance_ohm * i,
            };
        }
        self.saturated = [false; N_COILS];
    }

    /// Per coil, whether the amplifier's output was on its ±V_s rail at any
    /// time of the last tick (diagnostics).
    pub fn voltage_saturated(&self) -> [bool; N_COILS] {
        self.saturated
    }

    /// 2n + 1: the length `advance_tick` needs for `out_a`.
    pub fn stage_points(&self) -> usize {
        self.stage_points
    }

    /// Internal steps m between consecutive stage times.
    pub fn internal_steps_per_stage(&self) -> u32 {
        self.steps_per_stage
    }

    /// One DAC step (A); 0 without quantisation.
    pub fn dac_step_a(&self) -> f64 {
        self.dac_step_a
    }

    /// The regime of coil state `c`. Exactly on the rail counts as linear:
    /// there both agree.
    fn regime(&self, c: &Coil) -> Regime {
        let v = self.kp_v_per_a * c.e_a + c.v_int;
        let vs = self.supply_voltage_v;
        if v > vs {
            Regime::Rail(vs)
        } else if v < -vs {
            Regime::Rail(-vs)
        } else {
            Regime::Linear
        }
    }

    /// The exact solution of `regime` over the interval of `d`, from `c`
    /// with back-EMF `bemf_v` (V).
    fn evolve(&self, c: &Coil, bemf_v: f64, regime: Regime, d: &Decay) -> Coil {
        let r = self.resistance_ohm;
        let i0 = c.current_a();
        let eps_v = c.v_int - r * i0 - bemf_v;
        let e_a = match regime {
            // e(t) = e₀·e^{−t/τ} − (ε₀/L)·g(t).
            Regime::Linear => c.e_a * d.eb - eps_v * d.g_s / self.inductance_h,
            // i(t) = i₀ + (V − R·i₀ − k_e·w)/R · (1 − e^{−t·R/L}).
            Regime::Rail(v) => c.e_a - (v - r * i0 - bemf_v) * d.one_minus_ea / r,
        };
        let i = c.i_ref_a - e_a;
        // ε decays at R/L in both regimes (module doc); the integrator is what
        // ε, R·i and the back-EMF add up to.
        Coil {
            i_ref_a: c.i_ref_a,
            e_a,
            v_int: eps_v * d.ea + r * i + bemf_v,
        }
    }

    /// One internal step from `c`; `saturated` is set if the output was on a
    /// rail during it.
    fn step(&self, c: Coil, bemf_v: f64, saturated: &mut bool) -> Coil {
        let start = self.regime(&c);
        let end = self.evolve(&c, bemf_v, start, &self.full);
        let after = self.regime(&end);
        *saturated |= start != Regime::Linear || after != Regime::Linear;
        if after == start {
            return end;
        }
        // The voltage reached or left the rail within the step: find when, so
        // the step is not finished in the wrong regime.
        let (mut lo_s, mut hi_s) = (0.0, self.step_s);
        let mut at_hi = end;
        for _ in 0..BISECTIONS {
            let mid_s = 0.5 * (lo_s + hi_s);
            let d = Decay::new(mid_s, self.a_per_s, self.b_per_s);
            let c_mid = self.evolve(&c, bemf_v, start, &d);
            if self.regime(&c_mid) == start {
                lo_s = mid_s;
            } else {
                hi_s = mid_s;
                at_hi = c_mid;
            }
        }
        let next = self.regime(&at_hi);
        let d = Decay::new(self.step_s - hi_s, self.a_per_s, self.b_per_s);
        self.evolve(&at_hi, bemf_v, next, &d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The counting allocator of the node crates' `no_alloc` tests. It counts
    // only on a thread that armed it, so the crate's other unit tests, which
    // now run on it too, are unaffected.
    #[global_allocator]
    static GLOBAL: runtime::alloc_check::CountingAllocator =
        runtime::alloc_check::CountingAllocator;

    /// The paper configuration: τ = 0.5 ms, I_max = 3 A, 5 kHz.
    const TAU_S: f64 = 5e-4;
    const LIM_A: f64 = 3.0;
    const DT_S: f64 = 2e-4;
    /// k_e of every coil (V·s/m): the paper's 20 N/A.
    const K_E: [f64; N_COILS] = [20.0; N_COILS];
    const STILL: [f64; N_COILS] = [0.0; N_COILS];

    fn circuit() -> CoilDriveFile {
        CoilDriveFile {
            drive: DriveKind::Circuit,
            ..CoilDriveFile::default()
        }
    }

    fn build(file: &CoilDriveFile, substeps: u32) -> CoilDrive {
        CoilDrive::new(file, TAU_S, LIM_A, DT_S, substeps).expect("valid drive")
    }

    /// Run one tick and return its stage points (and check `out[0]`).
    fn tick(d: &mut CoilDrive, cmd: &[f64; N_COILS], w: &[f64; N_COILS]) -> Vec<[f64; N_COILS]> {
        let mut out = vec![[f64::NAN; N_COILS]; d.stage_points()];
        let before = d.currents_a();
        d.advance_tick(cmd, &K_E, w, &mut out)
            .expect("right length");
        assert_eq!(out[0], before, "out[0] is the state at the tick's start");
        assert_eq!(*out.last().unwrap(), d.currents_a());
        out
    }

    /// Unsaturated with w = 0 the loop is the exact lag at every stage time,
    /// for L/R equal to τ (the defaults, the a = b branch of `Decay`), longer
    /// and shorter, and for n = 1, 3 and 1000 sub-steps. Each internal step is
    /// an exact solution, so the only error is rounding: at most an ulp of the
    /// ≤ 0.9 A error e per internal step (1.1e-16 A) and an ulp of the ≤ 3 A
    /// current in each of the two subtractions i = i_ref − e, one here and
    /// one in the lag formula (4.4e-16 A). Measured: 3 % of that bound.
    #[test]
    fn unsaturated_without_back_emf_is_the_first_order_lag() {
        let i0: [f64; N_COILS] = std::array::from_fn(|a| -1.75 + 0.5 * a as f64);
        let r: [f64; N_COILS] =
            std::array::from_fn(|a| i0[a] + if a % 2 == 0 { 0.9 } else { -0.9 });
        for l_h in [2e-3, 5e-3, 1e-3] {
            for n in [1u32, 3, 1000] {
                let file = CoilDriveFile {
                    inductance_h: l_h,
                    dac_bits: 0,
                    ..circuit()
                };
                let mut d = build(&file, n);
                // Internal step ≤ τ/20 and ≤ (L/R)/20.
                let h = DT_S / (2.0 * n as f64) / d.internal_steps_per_stage() as f64;
                assert!(h <= TAU_S.min(l_h / 4.0) / 20.0 * (1.0 + 1e-9), "{h}");
                d.set_currents_a(&i0);
                let mut steps = 0u32;
                for k in 0..3 {
                    let out = tick(&mut d, &r, &STILL);
                    for (j, point) in out.iter().enumerate() {
                        if j > 0 {
                            steps += d.internal_steps_per_stage();
                        }
                        let t = k as f64 * DT_S + j as f64 * DT_S / (2.0 * n as f64);
                        let tol = 8.9e-16 + 1.1e-16 * steps as f64;
                        for a in 0..N_COILS {
                            let lag = r[a] + (i0[a] - r[a]) * (-t / TAU_S).exp();
                            assert!(
                                (point[a] - lag).abs() <= tol,
                                "L {l_h} n {n} tick {k} point {j} coil {a}: {} vs {lag}",
                                point[a]
                            );
                        }
                    }
                    assert_eq!(d.voltage_saturated(), [false; N_COILS]);
                }
                if n == 1 {
                    // 60 τ: e^{−60} of 0.9 A is 1e-26 A, below half an ulp of
                    // r, so i_ref − e is the reference itself.
                    for _ in 0..150 {
                        tick(&mut d, &r, &STILL);
                    }
                    assert_eq!(d.currents_a(), r);
                }
            }
        }
        // 100 µs between stage points over τ/20 = 25 µs: four steps, not five.
        assert_eq!(build(&circuit(), 1).internal_steps_per_stage(), 4);
    }

    /// The steady state with the DAC on is the quantised reference, exactly.
    #[test]
    fn the_steady_state_is_what_the_dac_put_out() {
        let mut d = build(&circuit(), 1);
        let cmd = [1.0, -0.3, 0.123456789, 2.0, -2.0, 0.0, 1e-7, -1e-5];
        let q = d.quantise(&cmd);
        assert_ne!(q[2], cmd[2]);
        for _ in 0..200 {
            tick(&mut d, &cmd, &STILL);
        }
        assert_eq!(d.currents_a(), q);
    }

    /// A large step on a low supply: L = 10 mH makes Kp = 20 V/A, so a 3 A
    /// step asks for 60 V from a 13 V rail.
    #[test]
    fn a_saturated_step_slews_at_the_rail_and_does_not_overshoot() {
        let file = CoilDriveFile {
            inductance_h: 10e-3,
            supply_voltage_v: 13.0,
            dac_bits: 0,
            ..circuit()
        };
        let mut i0 = [0.0; N_COILS];
        i0[3] = -1.0;
        let cmd = [3.0, 3.0, -3.0, 3.0, 0.0, 0.0, 0.0, 0.0];
        let mut w = STILL;
        w[0] = 0.1; // 2 V of back-EMF
        w[3] = -0.05; // −1 V

        // The initial slope, over the first 0.1 µs of a tick of n = 1000.
        let n = 1000;
        let mut d = build(&file, n);
        d.set_currents_a(&i0);
        let out = tick(&mut d, &cmd, &w);
        let u1 = DT_S / (2.0 * n as f64);
        // di/dt(0) = (V_s − R·i₀ − k_e·w)/L, by hand:
        // coil 0: (13 − 0 − 2)/0.01 = 1100 A/s; coil 1: 13/0.01 = 1300 A/s;
        // coil 2: −1300 A/s; coil 3: (13 + 4 + 1)/0.01 = 1800 A/s.
        // Over the first 0.1 µs the slope falls by a·u/2 = 2e-5 of itself.
        for (a, slope) in [(0, 1100.0), (1, 1300.0), (2, -1300.0), (3, 1800.0)] {
            let got = (out[1][a] - out[0][a]) / u1;
            assert!((got / slope - 1.0).abs() < 1e-4, "coil {a}: {got} A/s");
        }
        // On the rail the whole first tick, i(u) = i₀ + (V − R·i₀ − k_e·w)/R·
        // (1 − e^{−u·R/L}); 2000 internal steps of ≤ 1 ulp (4.4e-16 A) each.
        for (j, p) in out.iter().enumerate() {
            let rise = 1.0 - (-400.0 * j as f64 * u1).exp();
            assert!((p[0] - 2.75 * rise).abs() < 1e-12);
            assert!((p[3] - (-1.0 + 4.5 * rise)).abs() < 1e-12);
        }
        assert_eq!(
            d.voltage_saturated(),
            [true, true, true, true, false, false, false, false]
        );

        // The whole transient at n = 1.
        // Coil 1 by hand: with ε = 0 the PI asks for Kp·e + R·i = 60 − 16·i
        // volts, so it leaves the 13 V rail at i* = 47/16 A, reached at
        // t* = ln(3.25/(3.25 − 47/16))/400 s; from there it is the lag toward
        // 3 A. Coil 2 mirrors it.
        let mut d = build(&file, 1);
        d.set_currents_a(&i0);
        let i_star = 47.0 / 16.0;
        let t_star = (3.25f64 / (3.25 - i_star)).ln() / 400.0;
        let hand = |t: f64| {
            if t <= t_star {
                3.25 * (1.0 - (-400.0 * t).exp())
            } else {
                3.0 - (3.0 - i_star) * (-(t - t_star) / TAU_S).exp()
            }
        };
        let mut worst = 0.0f64;
        let mut peak = [f64::NEG_INFINITY; 2];
        for k in 0..100 {
            for (j, p) in tick(&mut d, &cmd, &w).iter().enumerate() {
                let t = (k as f64 + j as f64 / 2.0) * DT_S;
                worst = worst
                    .max((p[1] - hand(t)).abs())
                    .max((p[2] + hand(t)).abs());
                peak[0] = peak[0].max(p[1]);
                peak[1] = peak[1].max(-p[2]);
                // Coil 0 cannot hold 3 A against 2 V of back-EMF on 13 V: it
                // creeps to (13 − 2)/4 = 2.75 A and no further.
                assert!(p[0] <= 2.75);
            }
        }
        // The rail exit falls inside an internal step; the bisection puts it
        // within 2^−24 of the 25 µs step. Else only rounding, over 800 steps.
        assert!(worst < 1e-13, "{worst:e}");
        assert!(peak[0] <= 3.0 && peak[1] <= 3.0, "overshoot: {peak:?}");
        let i = d.currents_a();
        // Coil 3 started with ε = +1 V (the back-EMF appeared at t = 0), which
        // pushes it past the reference by a little, as a real loop would.
        assert!(i[3] > 3.0 && i[3] < 3.0001, "{}", i[3]);
        // 20 ms = 8 L/R: 2.75·(1 − e^{−8}), still on the rail.
        assert!(
            (i[0] - 2.75 * (1.0 - (-8.0f64).exp())).abs() < 1e-13,
            "{}",
            i[0]
        );
        // Coil 3 left the rail too: 11 V holds 3 A against −1 V.
        assert_eq!(
            d.voltage_saturated(),
            [true, false, false, false, false, false, false, false]
        );
    }

    /// A constant w with the reference held: the integrator takes up k_e·w
    /// and the current returns to the reference. With ε₀ = −k_e·w the error
    /// is e(t) = (k_e·w/L)·(e^{−a t} − e^{−b t})/(b − a), a = R/L, b = 1/τ,
    /// which at a = b (the defaults) is (k_e·w/L)·t·e^{−t/τ}.
    #[test]
    fn back_emf_is_absorbed_by_the_integrator() {
        for l_h in [2e-3, 5e-3] {
            let file = CoilDriveFile {
                inductance_h: l_h,
                dac_bits: 0,
                ..circuit()
            };
            let mut d = build(&file, 1);
            let i_ref = [2.0, -1.5, 0.0, 3.0, -3.0, 1.0, 0.5, -0.5];
            d.set_currents_a(&i_ref);
            let w = [0.05, 0.05, -0.1, 0.02, -0.02, 0.3, 0.0, -0.3];
            let (a_, b_) = (4.0 / l_h, 1.0 / TAU_S);
            let response = |t: f64| {
                if l_h == 2e-3 {
                    t * (-t / TAU_S).exp()
                } else {
                    ((-a_ * t).exp() - (-b_ * t).exp()) / (b_ - a_)
                }
            };
            let mut at_tau = f64::NAN;
            for k in 0..40 {
                let out = tick(&mut d, &i_ref, &w);
                if k == 2 {
                    at_tau = out[1][0];
                }
                for (j, p) in out.iter().enumerate() {
                    let t = (k as f64 + j as f64 / 2.0) * DT_S;
                    for a in 0..N_COILS {
                        let e = K_E[a] * w[a] / l_h * response(t);
                        assert!(
                            (p[a] - (i_ref[a] - e)).abs() < 1e-14,
                            "L {l_h} tick {k} point {j} coil {a}"
                        );
                    }
                }
            }
            if l_h == 2e-3 {
                // Coil 0 at t = τ = 0.5 ms, the midpoint of tick 2, by hand:
                // the deepest dip, (1 V/2 mH)·0.5 ms·e^{−1} = 0.0919699 A.
                assert!((at_tau - (2.0 - 0.0919699)).abs() < 1e-7, "{at_tau}");
            }
            for _ in 0..300 {
                tick(&mut d, &i_ref, &w);
            }
            let (i, v) = (d.currents_a(), d.integrator_v());
            for a in 0..N_COILS {
                assert!((i[a] - i_ref[a]).abs() < 1e-14, "coil {a}: {}", i[a]);
            }
            // R·i + k_e·w by hand: coil 0 4·2 + 20·0.05 = 9 V; coil 2 0 − 2 =
            // −2 V; coil 5 4 + 6 = 10 V; coil 7 −2 − 6 = −8 V.
            for (a, volts) in [
                (0, 9.0),
                (1, -5.0),
                (2, -2.0),
                (3, 12.4),
                (5, 10.0),
                (7, -8.0),
            ] {
                assert!((v[a] - volts).abs() < 1e-12, "coil {a}: {} V", v[a]);
            }
            assert_eq!(d.voltage_saturated(), [false; N_COILS]);
        }
    }

    /// Cross-check against the PI written out as in a textbook and
    /// integrated by classical RK4: v_PI = Kp·e + v_I, v = clamp(v_PI, ±V_s),
    /// L·di/dt = v − R·i − k_e·w, dv_I/dt = Ki·e + (v − v_PI)/T_t with
    /// T_t = Kp/Ki. L/R = 2.33 ms ≠ τ, steps into both rails, back-EMF
    /// changing every tick, references beyond what the supply can hold. RK4
    /// loses its order where the clamp's kink falls inside a step, so the
    /// reference is run at two step sizes, 50 ns and 12.5 ns: the gap to the
    /// drive must shrink like the reference's own O(h²) error (≥ 8× for 4×
    /// finer; measured 19×) to below 2e-11 A (measured 9e-12 A): what is
    /// left is the reference's error, not the drive's.
    #[test]
    fn matches_a_fine_rk4_of_the_textbook_loop() {
        let (l, r, vs) = (7e-3, 3.0, 10.0);
        let file = CoilDriveFile {
            inductance_h: l,
            resistance_ohm: r,
            supply_voltage_v: vs,
            dac_bits: 0,
            ..circuit()
        };
        let n = 2;
        let mut d = build(&file, n);
        let i0: [f64; N_COILS] = std::array::from_fn(|a| 0.3 * a as f64 - 1.0);
        d.set_currents_a(&i0);
        let (kp, ki) = (l / TAU_S, r / TAU_S);
        let tt = kp / ki;
        let f = |i: f64, q: f64, i_ref: f64, bemf: f64| {
            let e = i_ref - i;
            let v_pi = kp * e + q;
            let v = v_pi.clamp(-vs, vs);
            ((v - r * i - bemf) / l, ki * e + (v - v_pi) / tt)
        };
        let rk4 = |(mut i, mut q): (f64, f64), i_ref: f64, bemf: f64, steps: usize| {
            let h = DT_S / (2.0 * n as f64) / steps as f64;
            for _ in 0..steps {
                let k1 = f(i, q, i_ref, bemf);
                let k2 = f(i + 0.5 * h * k1.0, q + 0.5 * h * k1.1, i_ref, bemf);
                let k3 = f(i + 0.5 * h * k2.0, q + 0.5 * h * k2.1, i_ref, bemf);
                let k4 = f(i + h * k3.0, q + h * k3.1, i_ref, bemf);
                i += h / 6.0 * (k1.0 + 2.0 * (k2.0 + k3.0) + k4.0);
                q += h / 6.0 * (k1.1 + 2.0 * (k2.1 + k3.1) + k4.1);
            }
            (i, q)
        };
        let start: [(f64, f64); N_COILS] = std::array::from_fn(|a| (i0[a], r * i0[a]));
        let (mut coarse, mut fine) = (start, start);
        let levels = [3.0, -3.0, 0.5, 2.2, -0.7];
        let (mut gap_coarse, mut gap_fine, mut gap_v) = (0.0f64, 0.0f64, 0.0f64);
        let mut railed = 0;
        for k in 0..40usize {
            let cmd: [f64; N_COILS] = std::array::from_fn(|a| levels[(k / 7 + a) % levels.len()]);
            let w: [f64; N_COILS] =
                std::array::from_fn(|a| 0.2 * (0.7 * k as f64 + a as f64).sin());
            let out = tick(&mut d, &cmd, &w);
            railed += d.voltage_saturated().iter().filter(|s| **s).count();
            for p in out.iter().skip(1) {
                for a in 0..N_COILS {
                    let bemf = K_E[a] * w[a];
                    coarse[a] = rk4(coarse[a], cmd[a], bemf, 1000);
                    fine[a] = rk4(fine[a], cmd[a], bemf, 4000);
                    gap_coarse = gap_coarse.max((p[a] - coarse[a].0).abs());
                    gap_fine = gap_fine.max((p[a] - fine[a].0).abs());
                }
            }
            for a in 0..N_COILS {
                gap_v = gap_v.max((d.integrator_v()[a] - fine[a].1).abs());
            }
        }
        // A real test of the clamp: many coil-ticks on a rail.
        assert!(railed > 100, "{railed}");
        assert!(gap_fine < 2e-11, "{gap_fine:e} A");
        assert!(
            gap_fine * 8.0 < gap_coarse,
            "{gap_fine:e} vs {gap_coarse:e} A"
        );
        assert!(gap_v < 1e-10, "{gap_v:e} V");
    }

    #[test]
    fn the_dac_rounds_to_the_nearest_step_half_away_from_zero() {
        let d = build(&circuit(), 1);
        // 6 A over 2^18 codes.
        let s = d.dac_step_a();
        assert_eq!(s, 2.288818359375e-5);
        assert_eq!(s, 6.0 / 262_144.0);
        let q = d.quantise(&[
            0.5 * s,
            -0.5 * s,
            0.49 * s,
            2.5 * s,
            -2.5 * s,
            1.0,
            5.0,
            f64::NAN,
        ]);
        // 1 A: 1/s = 43 690.67 codes → 43 691·6/2^18 = 262 146/262 144 A.
        assert_eq!(
            q,
            [
                s,
                -s,
                0.0,
                3.0 * s,
                -3.0 * s,
                262_146.0 / 262_144.0,
                3.0,
                0.0
            ]
        );
        let q = d.quantise(&[
            f64::INFINITY,
            f64::NEG_INFINITY,
            -5.0,
            3.0,
            -3.0,
            1e308,
            -1e-300,
            2.9999999,
        ]);
        assert_eq!(q, [0.0, 0.0, -3.0, 3.0, -3.0, 3.0, 0.0, 3.0]);
        // Idempotent, so a caller may pass an already quantised reference.
        for x in 0..1000 {
            let c = [(x as f64 * 0.0061).sin() * 3.2; N_COILS];
            let once = d.quantise(&c);
            assert_eq!(d.quantise(&once), once);
            assert!((once[0] - c[0].clamp(-3.0, 3.0)).abs() <= 0.5 * s * (1.0 + 1e-9));
        }
        // 4 bits: 0.375 A steps.
        let coarse = build(
            &CoilDriveFile {
                dac_bits: 4,
                ..circuit()
            },
            1,
        );
        assert_eq!(coarse.dac_step_a(), 0.375);
        let q = coarse.quantise(&[0.1875, -0.1875, 1.0, 2.9, -1.4, 0.18, -0.0, 0.5625]);
        assert_eq!(q, [0.375, -0.375, 1.125, 3.0, -1.5, 0.0, 0.0, 0.75]);
        // 0 bits: clamp and non-finite only.
        let ideal = build(
            &CoilDriveFile {
                dac_bits: 0,
                ..circuit()
            },
            1,
        );
        let q = ideal.quantise(&[1.2345, 4.0, -4.0, f64::NAN, -0.1, 0.0, 3.0, f64::INFINITY]);
        assert_eq!(q, [1.2345, 3.0, -3.0, 0.0, -0.1, 0.0, 3.0, 0.0]);
    }

    #[test]
    fn bad_keys_are_rejected_by_name() {
        let ok = circuit();
        assert_eq!(ok.validate(LIM_A), Ok(()));
        let key_of = |edit: fn(&mut CoilDriveFile)| {
            let mut f = circuit();
            edit(&mut f);
            f.validate(LIM_A).unwrap_err().key
        };
        let inductance: [fn(&mut CoilDriveFile); 3] = [
            |f| f.inductance_h = 0.0,
            |f| f.inductance_h = f64::NAN,
            |f| f.inductance_h = 10.5,
        ];
        for edit in inductance {
            assert_eq!(key_of(edit), "plant.coil_drive.inductance_h");
        }
        let resistance: [fn(&mut CoilDriveFile); 3] = [
            |f| f.resistance_ohm = -4.0,
            |f| f.resistance_ohm = 0.0,
            |f| f.resistance_ohm = f64::INFINITY,
        ];
        for edit in resistance {
            assert_eq!(key_of(edit), "plant.coil_drive.resistance_ohm");
        }
        let supply: [fn(&mut CoilDriveFile); 3] = [
            |f| f.supply_voltage_v = 0.0,
            |f| f.supply_voltage_v = f64::NAN,
            |f| f.supply_voltage_v = -24.0,
        ];
        for edit in supply {
            assert_eq!(key_of(edit), "plant.coil_drive.supply_voltage_v");
        }
        assert_eq!(key_of(|f| f.dac_bits = 3), "plant.coil_drive.dac_bits");
        assert_eq!(key_of(|f| f.dac_bits = 33), "plant.coil_drive.dac_bits");
        // 4 Ω × 3 A = 12 V: 11.9 V cannot hold the rated current, 12 V can.
        let low = CoilDriveFile {
            supply_voltage_v: 11.9,
            ..ok.clone()
        };
        let e = low.validate(LIM_A).unwrap_err();
        assert_eq!(e.key, "plant.coil_drive.supply_voltage_v");
        assert!(
            e.to_string().contains("cannot hold its rated current"),
            "{e}"
        );
        assert_eq!(
            CoilDriveFile {
                supply_voltage_v: 12.0,
                ..ok.clone()
            }
            .validate(LIM_A),
            Ok(())
        );
        // The lag model has no supply: an old configuration with a large
        // current limit still loads.
        assert_eq!(CoilDriveFile::default().validate(10.0), Ok(()));
        for bits in [0, 4, 32] {
            assert_eq!(
                CoilDriveFile {
                    dac_bits: bits,
                    ..ok.clone()
                }
                .validate(LIM_A),
                Ok(())
            );
        }
        // `new`: its own arguments.
        let new_key = |f: &CoilDriveFile, tau: f64, lim: f64, dt: f64, n: u32| {
            CoilDrive::new(f, tau, lim, dt, n).unwrap_err().key
        };
        assert_eq!(
            new_key(&CoilDriveFile::default(), TAU_S, LIM_A, DT_S, 1),
            "plant.coil_drive.drive"
        );
        assert_eq!(
            new_key(&ok, 0.0, LIM_A, DT_S, 1),
            "actuators.amplifier_time_constant_s"
        );
        assert_eq!(
            new_key(&ok, f64::NAN, LIM_A, DT_S, 1),
            "actuators.amplifier_time_constant_s"
        );
        assert_eq!(
            new_key(&ok, TAU_S, -3.0, DT_S, 1),
            "actuators.current_limit_a"
        );
        assert_eq!(
            new_key(&ok, TAU_S, 7.0, DT_S, 1),
            "plant.coil_drive.supply_voltage_v"
        );
        assert_eq!(new_key(&ok, TAU_S, LIM_A, 0.0, 1), "control.rate_hz");
        assert_eq!(
            new_key(&ok, TAU_S, LIM_A, f64::INFINITY, 1),
            "control.rate_hz"
        );
        // 10 s ticks at 25 µs steps: 400 000 internal steps a tick, allowed;
        // 100 s ticks would take 4 000 000.
        assert!(CoilDrive::new(&ok, TAU_S, LIM_A, 10.0, 1).is_ok());
        assert_eq!(new_key(&ok, TAU_S, LIM_A, 100.0, 1), "control.rate_hz");
        assert_eq!(new_key(&ok, TAU_S, LIM_A, DT_S, 0), "plant.substeps");
        assert_eq!(new_key(&ok, TAU_S, LIM_A, DT_S, 1001), "plant.substeps");
        assert!(CoilDrive::new(&ok, TAU_S, LIM_A, DT_S, 1000).is_ok());
    }

    /// Started at a bias and commanded to it, the coils hold it to the bit,
    /// on the DAC's grid with the DAC on and anywhere without it.
    #[test]
    fn set_currents_is_an_equilibrium() {
        let s = 6.0 / 262_144.0;
        let on_grid = [
            0.0,
            1.0 * s,
            -12_345.0 * s,
            131_072.0 * s,
            -131_072.0 * s,
            43_691.0 * s,
            -7.0 * s,
            99_999.0 * s,
        ];
        let anywhere = [
            0.1234567,
            -2.123456789,
            1e-9,
            3.0,
            -3.0,
            0.0,
            2.9999,
            -1.0 / 3.0,
        ];
        for (file, i) in [
            (circuit(), on_grid),
            (
                CoilDriveFile {
                    dac_bits: 0,
                    ..circuit()
                },
                anywhere,
            ),
        ] {
            let mut d = build(&file, 2);
            d.set_currents_a(&i);
            assert_eq!(d.quantise(&i), i);
            let v = d.integrator_v();
            for _ in 0..50 {
                for p in tick(&mut d, &i, &STILL) {
                    assert_eq!(p, i);
                }
            }
            assert_eq!(d.integrator_v(), v);
        }
        let mut d = build(&circuit(), 1);
        d.set_currents_a(&[f64::NAN, 5.0, -5.0, f64::NEG_INFINITY, 1.0, 1.0, 1.0, 1.0]);
        assert_eq!(&d.currents_a()[..4], &[0.0, 3.0, -3.0, 0.0]);
    }

    #[test]
    fn a_wrong_output_length_is_an_error_and_changes_nothing() {
        let mut d = build(&circuit(), 3);
        assert_eq!(d.stage_points(), 7);
        d.set_currents_a(&[0.5; N_COILS]);
        let before = d.clone();
        for len in [0, 1, 6, 8] {
            let mut out = vec![[0.0; N_COILS]; len];
            let e = d
                .advance_tick(&[2.0; N_COILS], &K_E, &STILL, &mut out)
                .unwrap_err();
            assert_eq!(e.key, "out_a");
            assert_eq!(d, before);
        }
        let mut out = [[0.0; N_COILS]; 7];
        assert!(d
            .advance_tick(&[2.0; N_COILS], &K_E, &STILL, &mut out)
            .is_ok());
        // A diverged velocity does not reach the current.
        let mut w = STILL;
        w[0] = f64::NAN;
        w[1] = f64::INFINITY;
        d.advance_tick(&[2.0; N_COILS], &K_E, &w, &mut out).unwrap();
        assert!(out.iter().flatten().all(|i| i.is_finite()));
        assert_eq!(out[6][0], out[6][2]);
    }

    #[test]
    fn older_configurations_load_as_the_lag_model() {
        use serde::de::value::{Error, MapDeserializer};
        let load = |pairs: &[(&'static str, &'static str)]| {
            CoilDriveFile::deserialize(MapDeserializer::<_, Error>::new(pairs.iter().copied()))
        };
        let file = load(&[]).expect("no keys");
        assert_eq!(file, CoilDriveFile::default());
        assert_eq!(file.drive, DriveKind::Lag);
        assert_eq!(
            (
                file.inductance_h,
                file.resistance_ohm,
                file.supply_voltage_v,
                file.dac_bits
            ),
            (2e-3, 4.0, 24.0, 18)
        );
        assert_eq!(load(&[("drive", "circuit")]).unwrap(), circuit());
        assert_eq!(load(&[("drive", "lag")]).unwrap().drive, DriveKind::Lag);
        assert!(load(&[("drive", "ideal")]).is_err());
        let e = load(&[("inductance_mh", "2")]).unwrap_err();
        assert!(e.to_string().contains("inductance_mh"), "{e}");
    }

    /// The per-tick path allocates nothing: ticks with rail crossings (the
    /// bisection), back-EMF and non-finite inputs, counted by the allocator.
    #[test]
    fn the_tick_does_not_allocate() {
        let file = CoilDriveFile {
            inductance_h: 10e-3,
            supply_voltage_v: 13.0,
            ..circuit()
        };
        let mut d = build(&file, 2);
        let mut out = [[0.0; N_COILS]; 5];
        d.advance_tick(&[0.0; N_COILS], &K_E, &STILL, &mut out)
            .unwrap();
        let ((), allocations) = runtime::alloc_check::counting(|| {
            for k in 0..400 {
                let sign = if (k / 50) % 2 == 0 { 1.0 } else { -1.0 };
                let mut cmd = [3.0 * sign, -2.0 * sign, 0.1, 0.0, 1.0, -1.0, 2.5, -2.5];
                if k % 17 == 0 {
                    cmd[3] = f64::NAN;
                }
                let w = [0.05 * sign; N_COILS];
                let q = d.quantise(&cmd);
                d.advance_tick(&q, &K_E, &w, &mut out).unwrap();
            }
        });
        assert_eq!(allocations, 0);
        assert!(out.iter().flatten().all(|i| i.is_finite()));
    }
}
