//! The coils as sensors (issue 12): each coil's measured current against the
//! current its commands should make, so an open coil, a stuck or railed
//! amplifier, or one at half gain is found from what flows, not only from
//! configuration.
//!
//! The amplifier is a first-order lag of time constant τ toward its
//! command (`actuators.amplifier_time_constant_s`). Which command drove it
//! over the last tick the sensors say (`Sensors::coils_tick`, passed on in
//! the estimate): the plant, or a DAQ, acknowledges the command it applied.
//! That is the command of the compute latency's tick before, but a lost
//! or late coils message leaves the amplifiers on an older one, and in real
//! time a command may act a few ticks late: told which, the monitor never
//! takes a command that did not act for a coil that did not follow it. It
//! remembers the commands it wrote ([`HISTORY_TICKS`]), runs the lag on the
//! acknowledged ones and compares. A healthy coil differs from it by the
//! measurement's quantisation and by the plant's own spread of τ; a faulty
//! one by the part of its current it no longer carries. The plant's τ is not
//! the model's (the dispersions draw it from 0.1 to 1 ms about the 0.5 ms
//! nominal), so the lag is run for each τ of [`TAU_FACTORS`] × nominal, and
//! a coil *mismatches* when its measurement is far from all of them:
//! `min |measured − expected| > tolerance_a + RELATIVE_TOLERANCE·|expected|`.
//! It is *found faulty* after `ticks` ticks of mismatch in a row. None of
//! the faults looks like another τ for long: an open coil carries 0, a
//! stuck or railed one a constant, a half-gain one half of every candidate.
//!
//! Nothing is compared while the start-up bias acts (no command yet), nor
//! for [`SETTLE_TAUS`] of the longest τ after an acknowledged command the
//! monitor does not remember (one older than its history, or one it never
//! wrote): the lag's state is unknown until it has settled.
//!
//! A fault that changes no current (a coil stuck at the value it would carry
//! anyway, an open coil commanded zero) cannot be seen this way, and costs
//! nothing until the current it should carry moves.
//!
//! Found is latched: the allocator flies on the other seven for the rest of
//! the run (`lib.rs`), a fault that clears is not trusted again.
//!
//! What it must never do: allocate, read a clock, or panic on a non-finite
//! reading (a non-finite measured current counts as a mismatch).

use model::N_COILS;
use msgs::NO_COMMAND;

/// The part of the expected current a healthy coil may differ by: the
/// plant's τ may be off the model's by this fraction and more, and at
/// table2's frequencies that moves the current by about that share.
pub const RELATIVE_TOLERANCE: f64 = 0.25;
/// Commands remembered, by tick: the oldest acknowledgement the monitor
/// can check against (the plant's compute latency is at most 64 ticks).
pub const HISTORY_TICKS: usize = 128;
/// The amplifier lags the monitor allows for, as multiples of the model's.
pub const TAU_FACTORS: [f64; 4] = [0.2, 0.45, 1.0, 2.0];
const N_TAU: usize = TAU_FACTORS.len();
/// After a command the monitor cannot look up, time constants of the
/// slowest candidate lag before it compares again (e^−5: 0.7 %).
pub const SETTLE_TAUS: f64 = 5.0;

/// Checks every coil's measured current against the lag of its commands.
#[derive(Debug, Clone)]
pub struct CoilMonitor {
    /// Lag factor per tick, e^(−dt/τ), per τ of [`TAU_FACTORS`].
    decay: [f64; N_TAU],
    /// The commands written, at `tick % HISTORY_TICKS` (A), and their ticks.
    written_a: [[f64; N_COILS]; HISTORY_TICKS],
    written_tick: [u64; HISTORY_TICKS],
    /// The acknowledged command last looked up, and its tick.
    acting_a: [f64; N_COILS],
    acting_tick: u64,
    /// `acting_a` is a guess ([`Self::advance`]): look the next
    /// acknowledgement up even if it is `acting_tick`.
    guessed: bool,
    /// The lag's current per τ and coil, where the measurement should be (A).
    expected_a: [[f64; N_COILS]; N_TAU],
    tolerance_a: f64,
    ticks: u32,
    settle_ticks: u32,
    /// Ticks left before comparing again.
    settling: u32,
    over: [u32; N_COILS],
    /// Bit a: coil a + 1 found faulty.
    found: u32,
    /// The largest |residual| / limit seen on a coil never found faulty.
    peak_ratio: f64,
}

impl CoilMonitor {
    /// `dt_s` the tick, `tau_s` the amplifier lag; `tolerance_a` the current
    /// a healthy coil may differ by (A), `ticks` the ticks in a row of
    /// mismatch that find it faulty.
    pub fn new(dt_s: f64, tau_s: f64, tolerance_a: f64, ticks: u32) -> Self {
        let valid = tau_s > 0.0 && dt_s > 0.0;
        let decay = TAU_FACTORS.map(|f| {
            if valid {
                (-dt_s / (f * tau_s)).exp()
            } else {
                0.0
            }
        });
        let slowest_s = TAU_FACTORS.iter().fold(0.0f64, |m, f| m.max(*f)) * tau_s;
        let settle_ticks = if valid {
            (SETTLE_TAUS * slowest_s / dt_s).ceil().min(1e6) as u32
        } else {
            0
        };
        CoilMonitor {
            decay,
            written_a: [[0.0; N_COILS]; HISTORY_TICKS],
            written_tick: [NO_COMMAND; HISTORY_TICKS],
            acting_a: [0.0; N_COILS],
            acting_tick: NO_COMMAND,
            guessed: false,
            expected_a: [[0.0; N_COILS]; N_TAU],
            tolerance_a,
            ticks: ticks.max(1),
            settle_ticks,
            settling: 0,
            over: [0; N_COILS],
            found: 0,
            peak_ratio: 0.0,
        }
    }

    /// Coils found faulty, bit a for coil a + 1.
    pub fn found(&self) -> u32 {
        self.found
    }

    /// The largest residual over its limit any coil not found faulty has
    /// shown: how close a healthy run came to a false alarm.
    pub fn peak_ratio(&self) -> f64 {
        self.peak_ratio
    }

    /// The currents the coils carry at the start (A): the plant's start-up
    /// bias, what the lag starts from.
    pub fn start_from(&mut self, currents_a: &[f64; N_COILS]) {
        self.expected_a = [*currents_a; N_TAU];
        self.acting_a = *currents_a;
        self.acting_tick = NO_COMMAND;
    }

    /// The command written at `tick` (A), for when it is acknowledged.
    pub fn wrote(&mut self, tick: u64, command_a: &[f64; N_COILS]) {
        let slot = (tick % HISTORY_TICKS as u64) as usize;
        self.written_a[slot] = *command_a;
        self.written_tick[slot] = tick;
    }

    /// A tick with no fresh measurement (real time, after a stall): no
    /// acknowledgement either, so the lag moves on under `likely_a`, the
    /// command the coils most likely have (the last written, A), and
    /// nothing is compared.
    pub fn advance(&mut self, likely_a: &[f64; N_COILS]) {
        self.acting_a = *likely_a;
        self.guessed = true;
        self.lag();
    }

    /// Take the acknowledged command: look it up unless it is the one
    /// acting already; one not remembered starts the settling.
    fn acknowledge(&mut self, coils_tick: u64) {
        if coils_tick == self.acting_tick && !self.guessed {
            return;
        }
        self.acting_tick = coils_tick;
        self.guessed = false;
        let slot = (coils_tick % HISTORY_TICKS as u64) as usize;
        if coils_tick != NO_COMMAND && self.written_tick[slot] == coils_tick {
            self.acting_a = self.written_a[slot];
        } else {
            self.settling = self.settle_ticks;
        }
    }

    /// The lag over one tick, under the acting command.
    fn lag(&mut self) {
        for (expected, decay) in self.expected_a.iter_mut().zip(self.decay) {
            for (e, ic) in expected.iter_mut().zip(self.acting_a) {
                *e = ic + (*e - ic) * decay;
            }
        }
    }

    /// One tick: `measured_a` the currents the sensors read this tick,
    /// `coils_tick` the command they say drove the amplifiers over the tick
    /// before (`Sensors::coils_tick`). Returns the coils found faulty so far.
    pub fn update(&mut self, measured_a: &[f64; N_COILS], coils_tick: u64) -> u32 {
        self.acknowledge(coils_tick);
        self.lag();
        // The start-up bias is the plant's; nothing to compare before the
        // first command, or while an unknown one settles.
        if self.acting_tick == NO_COMMAND {
            return self.found;
        }
        if self.settling > 0 {
            self.settling -= 1;
            self.over = [0; N_COILS];
            return self.found;
        }
        for a in 0..N_COILS {
            if self.found & (1 << a) != 0 {
                continue;
            }
            // The τ that explains the measurement best.
            let mut ratio = f64::INFINITY;
            for expected in &self.expected_a {
                let limit = self.tolerance_a + RELATIVE_TOLERANCE * expected[a].abs();
                let r = (measured_a[a] - expected[a]).abs() / limit;
                if r < ratio {
                    ratio = r;
                }
            }
            // NaN compares false: a non-finite reading leaves ratio infinite.
            let mismatch = ratio > 1.0;
            if ratio.is_finite() {
                self.peak_ratio = self.peak_ratio.max(ratio);
            }
            if mismatch {
                self.over[a] += 1;
                if self.over[a] >= self.ticks {
                    self.found |= 1 << a;
                }
            } else {
                self.over[a] = 0;
            }
        }
        self.found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 2e-4;
    const TAU: f64 = 5e-4;

    /// The lag plant of `plant` (`drive = "lag"`), exact over a tick.
    fn lag(i: f64, ic: f64) -> f64 {
        ic + (i - ic) * (-DT / TAU).exp()
    }

    fn swinging(k: u64) -> [f64; N_COILS] {
        let t = k as f64 * DT;
        std::array::from_fn(|a| 0.3 * (2.0 * std::f64::consts::PI * (5.0 + a as f64) * t).sin())
    }

    /// The plant of the tests: commands act `latency` ticks after the one
    /// after they are written, except those of `held` ticks, lost on the
    /// way (the amplifiers keep the one before). Acknowledges what acted.
    struct LagPlant {
        current: [f64; N_COILS],
        /// (tick, command) written, oldest first.
        queue: Vec<(u64, [f64; N_COILS])>,
        acting: (u64, [f64; N_COILS]),
        latency: usize,
    }

    impl LagPlant {
        fn new(latency: usize) -> Self {
            LagPlant {
                current: [0.0; N_COILS],
                queue: Vec::new(),
                acting: (NO_COMMAND, [0.0; N_COILS]),
                latency,
            }
        }

        /// One tick: the command `latency` ticks old acts unless it was lost.
        fn tick(&mut self, lost: bool) -> u64 {
            if self.queue.len() > self.latency {
                let next = self.queue.remove(0);
                if !lost {
                    self.acting = next;
                }
            }
            for a in 0..N_COILS {
                self.current[a] = lag(self.current[a], self.acting.1[a]);
            }
            self.acting.0
        }
    }

    /// A healthy run with one tick of latency and a swinging command is
    /// never found; each fault is, on its coil alone, within a few ticks.
    #[test]
    fn each_coil_fault_is_found_on_its_coil_and_health_never() {
        for fault in ["none", "open", "stuck", "half", "rail"] {
            let mut m = CoilMonitor::new(DT, TAU, 1e-3, 5);
            let mut plant = LagPlant::new(1);
            let mut found_at = None;
            for k in 0..5000u64 {
                let acked = plant.tick(false);
                if k >= 2500 {
                    plant.current[3] = match fault {
                        "open" => 0.0,
                        "stuck" => 0.1,
                        "half" => 0.5 * plant.current[3],
                        "rail" => 2.0,
                        _ => plant.current[3],
                    };
                }
                let found = m.update(&plant.current, acked);
                if found != 0 && found_at.is_none() {
                    found_at = Some((k, found));
                }
                let cmd = swinging(k);
                m.wrote(k, &cmd);
                plant.queue.push((k, cmd));
            }
            match fault {
                "none" => {
                    assert_eq!(found_at, None);
                    assert!(m.peak_ratio() < 0.1, "{}", m.peak_ratio());
                }
                _ => {
                    let (k, found) = found_at.unwrap_or_else(|| panic!("{fault} not found"));
                    assert_eq!(found, 1 << 3, "{fault}");
                    assert!((2500..2600).contains(&k), "{fault} at {k}");
                }
            }
        }
    }

    /// Commands lost for 50 ticks leave the amplifiers on the last that
    /// arrived. Told so by the acknowledgement the monitor finds nothing;
    /// told instead that the newest acted (what the coils were sent), every
    /// coil mismatches and is found.
    #[test]
    fn a_command_held_by_lost_messages_is_no_fault_when_acknowledged() {
        for acknowledged in [true, false] {
            let mut m = CoilMonitor::new(DT, TAU, 1e-3, 5);
            let mut plant = LagPlant::new(0);
            for k in 0..3000u64 {
                let lost = (1000..1050).contains(&k);
                let acked = plant.tick(lost);
                let told = if acknowledged || k == 0 { acked } else { k - 1 };
                m.update(&plant.current, told);
                let cmd = swinging(k);
                m.wrote(k, &cmd);
                plant.queue.push((k, cmd));
            }
            if acknowledged {
                assert_eq!(m.found(), 0);
                assert!(m.peak_ratio() < 0.1, "{}", m.peak_ratio());
            } else {
                assert_ne!(m.found(), 0);
            }
        }
    }

    /// A command acknowledged that the monitor never wrote (or no longer
    /// remembers) is not compared against until the lag settles: a fault
    /// that starts meanwhile is found after that, and only on its coil.
    #[test]
    fn an_unknown_command_is_waited_out_then_checked() {
        let mut m = CoilMonitor::new(DT, TAU, 1e-3, 3);
        let mut plant = LagPlant::new(0);
        let mut found_at = None;
        for k in 0..2000u64 {
            let acked = plant.tick(false);
            if k >= 505 {
                plant.current[2] = 0.0;
            }
            let told = if (500..510).contains(&k) {
                1 << 40
            } else {
                acked
            };
            if m.update(&plant.current, told) != 0 && found_at.is_none() {
                found_at = Some(k);
            }
            let cmd = swinging(k);
            m.wrote(k, &cmd);
            plant.queue.push((k, cmd));
        }
        assert_eq!(m.found(), 1 << 2);
        // Settling: 5 × the slowest τ (2 × 0.5 ms) = 25 ticks from 500.
        let k = found_at.unwrap();
        assert!((525..535).contains(&k), "{k}");
    }

    /// A coil held at its command is never found; a non-finite reading is
    /// a mismatch, not a panic.
    #[test]
    fn a_nan_reading_is_a_mismatch_and_a_steady_coil_is_not() {
        let mut m = CoilMonitor::new(DT, TAU, 1e-3, 3);
        let cmd = [0.2; N_COILS];
        let mut i = [0.0; N_COILS];
        m.wrote(0, &cmd);
        for _ in 0..100 {
            for c in &mut i {
                *c = lag(*c, 0.2);
            }
            m.update(&i, 0);
        }
        assert_eq!(m.found(), 0);
        let mut bad = i;
        bad[5] = f64::NAN;
        for _ in 0..3 {
            m.update(&bad, 0);
        }
        assert_eq!(m.found(), 1 << 5);
    }
}
