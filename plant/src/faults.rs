//! Faults injected into the plant at chosen ticks (`[[faults]]` of a
//! scenario, `--fault`): a sensor channel that reads NaN, sticks, drops out,
//! steps its bias or bursts noise; a coil that opens, sticks, or whose
//! amplifier gives half the commanded current or sits at its rail; a node
//! process that freezes or dies (`process[estimator]`: these the plant
//! leaves to whoever runs the loop, `maglev_launch::sim`).
//!
//! They are part of the plant's spec, so a recording replays them bit for
//! bit. A noise burst draws from its own generator, seeded by the run's seed
//! and the fault's place in the list: a fault changes nothing before it
//! starts, and the sensor noise streams stay those of the run without it.

use model::N_COILS;
use msgs::Sensors;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// One fault as a scenario writes it.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FaultFile {
    /// What fails: a sensor channel, `base_accel_mps2[i]` or
    /// `platform_accel_mps2[i]` (i = 0…5) or `psd_m[i]` (i = 0…7), as the
    /// channels are named in a recording; or `coil[i]` (i = 0…7, coil i + 1);
    /// or `process[NAME]`, a node process of the graph but the plant's.
    pub target: String,
    pub kind: FaultKind,
    /// When it starts (s): it acts from the tick nearest this time.
    pub start_s: f64,
    /// When it ends (s); absent: never.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    /// The bias step (m/s² or m, required), the noise burst's standard
    /// deviation (m/s² or m, required), the value a stuck channel or coil
    /// holds (absent: what it read or carried when the fault started), the
    /// rail a saturated amplifier sits at (A; absent: +I_max).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
}

/// What happens to the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// A sensor channel reads NaN.
    Nan,
    /// A sensor channel repeats one reading; a coil carries one current.
    Stuck,
    /// A sensor channel reads 0 (its signal lost).
    Dropout,
    /// A sensor channel's bias steps by `value`.
    BiasStep,
    /// A sensor channel gets white noise of standard deviation `value`.
    NoiseBurst,
    /// A coil carries no current (its circuit open).
    Open,
    /// A coil's amplifier gives half the commanded current.
    HalfGain,
    /// A coil's amplifier sits at its rail.
    Saturated,
    /// A process stops stepping and publishing until `end_s` (as SIGSTOP
    /// would), then steps the ticks it missed on its last inputs.
    Freeze,
    /// A process stops for good (as SIGKILL would).
    Kill,
    /// Every message of a loop topic published in [start, end) never
    /// arrives (as a dropped iceoryx2 sample would not).
    Lost,
}

impl FaultKind {
    pub const SENSOR: [FaultKind; 5] = [
        FaultKind::Nan,
        FaultKind::Stuck,
        FaultKind::Dropout,
        FaultKind::BiasStep,
        FaultKind::NoiseBurst,
    ];
    pub const COIL: [FaultKind; 4] = [
        FaultKind::Open,
        FaultKind::Stuck,
        FaultKind::HalfGain,
        FaultKind::Saturated,
    ];
    pub const PROCESS: [FaultKind; 2] = [FaultKind::Freeze, FaultKind::Kill];
    pub const MESSAGE: [FaultKind; 1] = [FaultKind::Lost];

    /// The name a scenario writes.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Nan => "nan",
            FaultKind::Stuck => "stuck",
            FaultKind::Dropout => "dropout",
            FaultKind::BiasStep => "bias_step",
            FaultKind::NoiseBurst => "noise_burst",
            FaultKind::Open => "open",
            FaultKind::HalfGain => "half_gain",
            FaultKind::Saturated => "saturated",
            FaultKind::Freeze => "freeze",
            FaultKind::Kill => "kill",
            FaultKind::Lost => "lost",
        }
    }

    pub fn from_name(name: &str) -> Option<FaultKind> {
        Self::SENSOR
            .iter()
            .chain(&Self::COIL)
            .chain(&Self::PROCESS)
            .chain(&Self::MESSAGE)
            .copied()
            .find(|k| k.name() == name)
    }
}

/// The sensor arrays of [`Sensors`], in a recording's names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorArray {
    BaseAccel,
    PlatformAccel,
    Psd,
}

impl SensorArray {
    pub const ALL: [SensorArray; 3] = [
        SensorArray::BaseAccel,
        SensorArray::PlatformAccel,
        SensorArray::Psd,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SensorArray::BaseAccel => "base_accel_mps2",
            SensorArray::PlatformAccel => "platform_accel_mps2",
            SensorArray::Psd => "psd_m",
        }
    }

    pub fn channels(self) -> usize {
        match self {
            SensorArray::BaseAccel | SensorArray::PlatformAccel => 6,
            SensorArray::Psd => 8,
        }
    }

    fn channel(self, s: &mut Sensors, i: usize) -> &mut f64 {
        match self {
            SensorArray::BaseAccel => &mut s.base_accel_mps2[i],
            SensorArray::PlatformAccel => &mut s.platform_accel_mps2[i],
            SensorArray::Psd => &mut s.psd_m[i],
        }
    }
}

/// What a fault acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultTarget {
    Sensor(SensorArray, usize),
    Coil(usize),
    /// A node process, by its index in `msgs::PROCESSES` (never 0, the
    /// plant: it is the clock every other process follows).
    Process(usize),
    /// The messages of a loop topic but the truth (`msgs::Topic::LOOP`):
    /// what the nodes and the plant read.
    Message(msgs::Topic),
}

impl FaultTarget {
    /// `psd_m[3]`, `coil[5]`, … ([`FaultFile::target`]).
    pub fn parse(text: &str) -> Result<FaultTarget, String> {
        let bad = || {
            format!(
                "target {text:?}: expected base_accel_mps2[0-5], platform_accel_mps2[0-5], \
                 psd_m[0-7], coil[0-7], process[NAME] (NAME one of {}) or \
                 message[TOPIC] (TOPIC one of {})",
                msgs::PROCESSES[1..].join(", "),
                message_topics()
                    .map(|t| t.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        };
        let (name, rest) = text.trim().split_once('[').ok_or_else(bad)?;
        if name == "message" {
            return rest
                .strip_suffix(']')
                .and_then(|n| message_topics().find(|t| t.name() == n.trim()))
                .map(FaultTarget::Message)
                .ok_or_else(bad);
        }
        if name == "process" {
            return rest
                .strip_suffix(']')
                .and_then(|n| msgs::process_index(n.trim()))
                .filter(|i| *i > 0)
                .map(FaultTarget::Process)
                .ok_or_else(bad);
        }
        let index: usize = rest
            .strip_suffix(']')
            .and_then(|i| i.trim().parse().ok())
            .ok_or_else(bad)?;
        if name == "coil" {
            return (index < N_COILS)
                .then_some(FaultTarget::Coil(index))
                .ok_or_else(bad);
        }
        let array = SensorArray::ALL
            .into_iter()
            .find(|a| a.name() == name)
            .ok_or_else(bad)?;
        (index < array.channels())
            .then_some(FaultTarget::Sensor(array, index))
            .ok_or_else(bad)
    }
}

impl std::fmt::Display for FaultTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FaultTarget::Sensor(a, i) => write!(f, "{}[{i}]", a.name()),
            FaultTarget::Coil(i) => write!(f, "coil[{i}]"),
            FaultTarget::Process(i) => write!(f, "process[{}]", msgs::PROCESSES[*i]),
            FaultTarget::Message(t) => write!(f, "message[{}]", t.name()),
        }
    }
}

/// The topics whose messages a fault can lose: the loop's, but the truth
/// (no process reads it).
pub fn message_topics() -> impl Iterator<Item = msgs::Topic> {
    msgs::Topic::LOOP
        .into_iter()
        .filter(|t| *t != msgs::Topic::Truth)
}

/// Largest |value| a fault may carry: beyond any sensor's range or coil's
/// current, and far from overflowing what it is added to.
pub const MAX_FAULT_VALUE: f64 = 1e6;

impl FaultFile {
    /// The compact form of `--fault`: `TARGET:KIND@START[..END][=VALUE]`,
    /// e.g. `psd_m[3]:nan@10`, `coil[2]:open@5..7`,
    /// `platform_accel_mps2[1]:bias_step@10=0.01`.
    pub fn parse_compact(text: &str) -> Result<FaultFile, String> {
        let form = "expected TARGET:KIND@START[..END][=VALUE], e.g. psd_m[3]:nan@10";
        let (head, value) = match text.split_once('=') {
            Some((h, v)) => (h, Some(parse_number(v, "value")?)),
            None => (text, None),
        };
        let (what, when) = head
            .split_once('@')
            .ok_or_else(|| format!("{text:?}: {form}"))?;
        let (target, kind) = what
            .rsplit_once(':')
            .ok_or_else(|| format!("{text:?}: {form}"))?;
        let kind = FaultKind::from_name(kind.trim())
            .ok_or_else(|| format!("{text:?}: unknown kind {kind:?}; {}", kinds_text()))?;
        let (start, end) = match when.split_once("..") {
            Some((s, e)) => (s, Some(parse_number(e, "end")?)),
            None => (when, None),
        };
        Ok(FaultFile {
            target: target.trim().to_string(),
            kind,
            start_s: parse_number(start, "start")?,
            end_s: end,
            value,
        })
    }

    /// The compact form back ([`Self::parse_compact`]).
    pub fn compact(&self) -> String {
        let mut s = format!("{}:{}@{}", self.target, self.kind.name(), self.start_s);
        if let Some(e) = self.end_s {
            s.push_str(&format!("..{e}"));
        }
        if let Some(v) = self.value {
            s.push_str(&format!("={v}"));
        }
        s
    }

    /// Checked against a run of `duration_s` seconds: the target exists,
    /// the kind fits it, the times and the value are possible.
    pub fn check(&self, duration_s: f64) -> Result<FaultTarget, String> {
        let target = FaultTarget::parse(&self.target)?;
        let kind = self.kind;
        let fits = match target {
            FaultTarget::Sensor(..) => FaultKind::SENSOR.contains(&kind),
            FaultTarget::Coil(_) => FaultKind::COIL.contains(&kind),
            FaultTarget::Process(_) => FaultKind::PROCESS.contains(&kind),
            FaultTarget::Message(_) => FaultKind::MESSAGE.contains(&kind),
        };
        if !fits {
            return Err(format!(
                "{}: {target} cannot be {}; {}",
                self.target,
                kind.name(),
                kinds_text()
            ));
        }
        if !(self.start_s.is_finite() && (0.0..=duration_s).contains(&self.start_s)) {
            return Err(format!(
                "start_s: {} is outside the run (0–{duration_s} s)",
                self.start_s
            ));
        }
        if let Some(e) = self.end_s {
            if !(e.is_finite() && e > self.start_s) {
                return Err(format!(
                    "end_s: {e} must be after start_s ({} s)",
                    self.start_s
                ));
            }
        }
        // A freeze ends (a process that never wakes is killed); a kill does not.
        match (kind, self.end_s) {
            (FaultKind::Freeze, None) => {
                return Err("end_s: a freeze needs an end (one that never ends is kill)".into())
            }
            (FaultKind::Kill, Some(_)) => {
                return Err("end_s: a killed process does not come back; give no end".into())
            }
            (FaultKind::Lost, None) => return Err(
                "end_s: lost messages need an end (a topic lost for good is its process killed)"
                    .into(),
            ),
            _ => {}
        }
        let needs_value = matches!(kind, FaultKind::BiasStep | FaultKind::NoiseBurst);
        let takes_value = needs_value || matches!(kind, FaultKind::Stuck | FaultKind::Saturated);
        match self.value {
            None if needs_value => Err(format!("value: {} needs one", kind.name())),
            Some(_) if !takes_value => Err(format!("value: {} takes none", kind.name())),
            Some(v) if !(v.is_finite() && v.abs() <= MAX_FAULT_VALUE) => Err(format!(
                "value: {v} is not a finite number of at most {MAX_FAULT_VALUE:e} in size"
            )),
            Some(v) if kind == FaultKind::NoiseBurst && v < 0.0 => Err(format!(
                "value: a noise burst's standard deviation is ≥ 0, got {v}"
            )),
            _ => Ok(target),
        }
    }
}

fn kinds_text() -> String {
    let names = |ks: &[FaultKind]| ks.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ");
    format!(
        "a sensor channel can be {}; a coil can be {}; a process can be {}; a message can be {}",
        names(&FaultKind::SENSOR),
        names(&FaultKind::COIL),
        names(&FaultKind::PROCESS),
        names(&FaultKind::MESSAGE)
    )
}

fn parse_number(text: &str, what: &str) -> Result<f64, String> {
    text.trim()
        .parse()
        .map_err(|_| format!("{what}: {:?} is not a number", text.trim()))
}

/// One fault as the plant applies it.
#[derive(Debug, Clone)]
struct Active {
    target: FaultTarget,
    kind: FaultKind,
    start_tick: u64,
    /// First tick it no longer acts (u64::MAX: never ends).
    end_tick: u64,
    value: Option<f64>,
    /// What a stuck target holds once the fault has started.
    held: Option<f64>,
    rng: ChaCha8Rng,
}

impl Active {
    #[inline]
    fn acts_at(&self, k: u64) -> bool {
        (self.start_tick..self.end_tick).contains(&k)
    }
}

/// The faults of a run, ready to apply.
#[derive(Debug, Clone, Default)]
pub struct Faults {
    list: Vec<Active>,
}

/// The tick nearest `t_s` at `rate_hz`.
fn tick_at(t_s: f64, rate_hz: f64) -> u64 {
    (t_s * rate_hz).round().max(0.0) as u64
}

impl Faults {
    /// From a scenario's faults, at `rate_hz`, seeded by the run's `seed`.
    pub fn new(files: &[FaultFile], rate_hz: f64, seed: u64) -> Result<Faults, String> {
        let list = files
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let target =
                    FaultFile::check(f, f64::INFINITY).map_err(|e| format!("faults[{i}]: {e}"))?;
                // A stream apart from the sensor noise's (which draws from
                // the seed itself) and from every other fault's.
                let stream = seed
                    ^ 0x6661_756c_7400_0000
                    ^ (i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                Ok(Active {
                    target,
                    kind: f.kind,
                    start_tick: tick_at(f.start_s, rate_hz),
                    end_tick: f.end_s.map_or(u64::MAX, |e| tick_at(e, rate_hz)),
                    value: f.value,
                    held: None,
                    rng: ChaCha8Rng::seed_from_u64(stream),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(Faults { list })
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Whether any fault acts on a coil.
    pub fn has_coil_faults(&self) -> bool {
        self.list
            .iter()
            .any(|f| matches!(f.target, FaultTarget::Coil(_)))
    }

    /// The sensors of tick `k` as the faulty channels read them.
    pub fn apply_sensors(&mut self, k: u64, sensors: &mut Sensors) {
        for f in &mut self.list {
            let FaultTarget::Sensor(array, i) = f.target else {
                continue;
            };
            if !f.acts_at(k) {
                continue;
            }
            let reading = array.channel(sensors, i);
            *reading = match f.kind {
                FaultKind::Nan => f64::NAN,
                FaultKind::Stuck => *f.held.get_or_insert(f.value.unwrap_or(*reading)),
                FaultKind::Dropout => 0.0,
                FaultKind::BiasStep => *reading + f.value.unwrap_or(0.0),
                FaultKind::NoiseBurst => {
                    let n: f64 = f.rng.sample(StandardNormal);
                    *reading + f.value.unwrap_or(0.0) * n
                }
                // Coil and process kinds are refused for sensors by
                // `FaultFile::check`.
                FaultKind::Open
                | FaultKind::HalfGain
                | FaultKind::Saturated
                | FaultKind::Freeze
                | FaultKind::Kill
                | FaultKind::Lost => *reading,
            };
        }
    }

    /// The coil currents during [k, k+1): those flowing at the tick's start
    /// `i0` and the limited commands `ic` they tend to, as the faulty coils
    /// and amplifiers carry them. `limit_a` is ±I_max.
    pub fn apply_coils(
        &mut self,
        k: u64,
        i0: &mut [f64; N_COILS],
        ic: &mut [f64; N_COILS],
        limit_a: f64,
    ) {
        for f in &mut self.list {
            let FaultTarget::Coil(a) = f.target else {
                continue;
            };
            if !f.acts_at(k) {
                continue;
            }
            let held = match f.kind {
                FaultKind::Open => 0.0,
                FaultKind::Stuck => *f.held.get_or_insert(f.value.unwrap_or(i0[a])),
                FaultKind::Saturated => f.value.unwrap_or(limit_a).clamp(-limit_a, limit_a),
                FaultKind::HalfGain => {
                    ic[a] *= 0.5;
                    continue;
                }
                // Sensor and process kinds are refused for coils by
                // `FaultFile::check`.
                FaultKind::Nan
                | FaultKind::Dropout
                | FaultKind::BiasStep
                | FaultKind::NoiseBurst
                | FaultKind::Freeze
                | FaultKind::Kill
                | FaultKind::Lost => continue,
            };
            // An open circuit carries nothing at once; a stuck or railed
            // amplifier holds its current whatever the command.
            i0[a] = held;
            ic[a] = held;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(text: &str) -> FaultFile {
        FaultFile::parse_compact(text).expect("parses")
    }

    #[test]
    fn the_compact_form_parses_and_prints_back() {
        let f = fault("platform_accel_mps2[1]:bias_step@10..12.5=0.01");
        assert_eq!(f.target, "platform_accel_mps2[1]");
        assert_eq!(f.kind, FaultKind::BiasStep);
        assert_eq!(
            (f.start_s, f.end_s, f.value),
            (10.0, Some(12.5), Some(0.01))
        );
        assert_eq!(FaultFile::parse_compact(&f.compact()), Ok(f));
        assert_eq!(
            fault("coil[7]:open@5").check(20.0),
            Ok(FaultTarget::Coil(7))
        );
    }

    /// Every node process but the plant's can freeze or be killed.
    #[test]
    fn a_process_fault_names_its_process() {
        for (i, name) in msgs::PROCESSES.iter().enumerate().skip(1) {
            let f = fault(&format!("process[{name}]:freeze@1..1.5"));
            assert_eq!(f.check(20.0), Ok(FaultTarget::Process(i)));
            assert_eq!(
                FaultTarget::Process(i).to_string(),
                format!("process[{name}]")
            );
            assert_eq!(fault(&f.compact()), f);
        }
        let f = fault("process[controller-rel]:kill@3");
        assert_eq!((f.kind, f.end_s), (FaultKind::Kill, None));
        // The plant leaves them alone: its sensors and coils are unchanged.
        let mut faults = Faults::new(&[f], 1000.0, 1).unwrap();
        let mut s = sensors(1.0);
        faults.apply_sensors(5000, &mut s);
        assert_eq!(s, sensors(1.0));
    }

    #[test]
    fn a_message_fault_names_its_topic() {
        for topic in message_topics() {
            let f = fault(&format!("message[{}]:lost@1..1.01", topic.name()));
            assert_eq!(f.check(20.0), Ok(FaultTarget::Message(topic)));
            assert_eq!(
                FaultTarget::Message(topic).to_string(),
                format!("message[{}]", topic.name())
            );
            assert_eq!(fault(&f.compact()), f);
        }
        assert_eq!(
            message_topics().count(),
            6,
            "every loop topic but the truth"
        );
        let f = fault("message[sensors]:lost@1..2");
        let mut faults = Faults::new(&[f], 1000.0, 1).unwrap();
        let mut s = sensors(1.0);
        faults.apply_sensors(1500, &mut s);
        assert_eq!(s, sensors(1.0), "the loop loses them, the plant makes them");
    }

    #[test]
    fn impossible_faults_are_refused_with_a_reason() {
        for (text, why) in [
            ("psd_m[8]:nan@1", "expected"),
            ("coil[8]:open@1", "expected"),
            ("gyro[0]:nan@1", "expected"),
            ("psd_m[0]:open@1", "cannot be open"),
            ("coil[0]:nan@1", "cannot be nan"),
            ("psd_m[0]:nan@30", "outside the run"),
            ("psd_m[0]:nan@5..4", "after start_s"),
            ("psd_m[0]:bias_step@5", "needs one"),
            ("coil[0]:open@5=1", "takes none"),
            ("psd_m[0]:noise_burst@5=-1", "≥ 0"),
            ("psd_m[0]:stuck@5=1e300", "finite"),
            ("process[plant]:freeze@1..2", "expected"),
            ("process[gyro]:kill@1", "expected"),
            ("process[estimator]:nan@1", "cannot be nan"),
            ("psd_m[0]:freeze@1..2", "cannot be freeze"),
            ("process[estimator]:freeze@1", "needs an end"),
            ("process[allocator]:kill@1..2", "does not come back"),
            ("process[allocator]:kill@1=3", "takes none"),
            ("message[truth]:lost@1..2", "expected"),
            ("message[wrench]:lost@1..2", "expected"),
            ("message[estimate]:lost@1", "need an end"),
            ("message[estimate]:nan@1", "cannot be nan"),
            ("coil[0]:lost@1..2", "cannot be lost"),
            ("message[coils]:lost@1..2=4", "takes none"),
        ] {
            let err = fault(text).check(20.0).expect_err(text);
            assert!(err.contains(why), "{text}: {err}");
        }
        for text in [
            "psd_m[0]nan@1",
            "psd_m[0]:nan",
            "psd_m[0]:melt@1",
            "psd_m[0]:nan@x",
        ] {
            assert!(FaultFile::parse_compact(text).is_err(), "{text}");
        }
    }

    fn sensors(v: f64) -> Sensors {
        Sensors {
            tick: 0,
            base_accel_mps2: [v; 6],
            platform_accel_mps2: [v; 6],
            psd_m: [v; 8],
            coil_current_a: [0.0; 8],
            coils_tick: 0,
        }
    }

    #[test]
    fn each_sensor_fault_acts_on_its_channel_inside_its_window_only() {
        let files = [
            fault("psd_m[3]:nan@0.002..0.004"),
            fault("base_accel_mps2[0]:stuck@0.002"),
            fault("platform_accel_mps2[5]:dropout@0.002"),
            fault("psd_m[0]:bias_step@0.002=0.25"),
        ];
        // 1 kHz: ticks 2 and 3 for the NaN, from tick 2 for the rest.
        let mut faults = Faults::new(&files, 1000.0, 7).unwrap();
        let mut seen = Vec::new();
        for k in 0..6u64 {
            let mut s = sensors(k as f64);
            faults.apply_sensors(k, &mut s);
            seen.push(s);
        }
        for (k, s) in seen.iter().enumerate() {
            let v = k as f64;
            let from2 = k >= 2;
            assert_eq!(s.psd_m[3].is_nan(), (2..4).contains(&k), "tick {k}");
            assert_eq!(s.base_accel_mps2[0], if from2 { 2.0 } else { v });
            assert_eq!(s.platform_accel_mps2[5], if from2 { 0.0 } else { v });
            assert_eq!(s.psd_m[0], if from2 { v + 0.25 } else { v });
            // Untouched channels read what they read.
            assert_eq!(s.psd_m[1], v);
            assert_eq!(s.base_accel_mps2[1], v);
        }
    }

    #[test]
    fn a_noise_burst_has_its_standard_deviation_and_its_own_stream() {
        let burst = |seed| {
            let mut f = Faults::new(&[fault("psd_m[2]:noise_burst@0=0.5")], 1000.0, seed).unwrap();
            (0..20_000u64)
                .map(|k| {
                    let mut s = sensors(1.0);
                    f.apply_sensors(k, &mut s);
                    s.psd_m[2] - 1.0
                })
                .collect::<Vec<f64>>()
        };
        let a = burst(3);
        let n = a.len() as f64;
        let mean = a.iter().sum::<f64>() / n;
        let sd = (a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        // 20 000 draws: the sample sd is within 2 % of 0.5, the mean within 0.02.
        assert!((sd - 0.5).abs() < 0.01, "sd {sd}");
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert_eq!(a, burst(3), "deterministic for a seed");
        assert_ne!(a, burst(4));
    }

    #[test]
    fn each_coil_fault_sets_what_the_coil_carries() {
        let files = [
            fault("coil[0]:open@0"),
            fault("coil[1]:stuck@0"),
            fault("coil[2]:half_gain@0"),
            fault("coil[3]:saturated@0"),
            fault("coil[4]:saturated@0=-9"),
            fault("coil[5]:open@0.001..0.002"),
        ];
        let mut faults = Faults::new(&files, 1000.0, 1).unwrap();
        let mut i0 = [0.3; N_COILS];
        let mut ic = [1.0; N_COILS];
        faults.apply_coils(0, &mut i0, &mut ic, 2.0);
        assert_eq!(i0, [0.0, 0.3, 0.3, 2.0, -2.0, 0.3, 0.3, 0.3]);
        assert_eq!(ic, [0.0, 0.3, 0.5, 2.0, -2.0, 1.0, 1.0, 1.0]);
        // The stuck coil keeps the current it had when the fault started.
        let (mut i0, mut ic) = ([0.9; N_COILS], [1.5; N_COILS]);
        faults.apply_coils(1, &mut i0, &mut ic, 2.0);
        assert_eq!((i0[1], ic[1]), (0.3, 0.3));
        assert_eq!((i0[5], ic[5]), (0.0, 0.0), "coil 5 open during tick 1");
        let (mut i0, mut ic) = ([0.9; N_COILS], [1.5; N_COILS]);
        faults.apply_coils(2, &mut i0, &mut ic, 2.0);
        assert_eq!((i0[5], ic[5]), (0.9, 1.5), "coil 5 back after its end");
    }
}
