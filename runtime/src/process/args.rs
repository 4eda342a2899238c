//! The command line of a node process ([`ChildArgs`]), which the launcher
//! writes ([`ChildArgs::to_args`]) and the process reads back, and how its
//! ticks are paced ([`Clock`]).

use std::path::PathBuf;

use crate::ipc::{RunId, Wait};

/// How the ticks of a run are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// The plant is the clock: tick k+1 starts when `coils[k]` is back. Every
    /// transport gives the same bits.
    #[default]
    Lockstep,
    /// The wall clock: the plant ticks at the rate whether or not the loop
    /// has answered; every node uses the newest inputs; a tick finished after
    /// the next one began is a deadline miss, counted.
    Realtime,
}

impl Clock {
    pub fn name(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }
}

impl std::str::FromStr for Clock {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Clock::Lockstep),
            "realtime" => Ok(Clock::Realtime),
            other => Err(format!("unknown clock `{other}` (lockstep or realtime)")),
        }
    }
}

/// The command line of a node process.
#[derive(Debug, Clone, PartialEq)]
pub struct ChildArgs {
    pub run: RunId,
    /// The node's spec, JSON.
    pub spec: PathBuf,
    pub wait: Wait,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Ticks in the run.
    pub ticks: u64,
    /// Measure latencies and write them here (JSON) at the end.
    pub latency: Option<PathBuf>,
    pub clock: Clock,
}

pub const USAGE: &str = "--run ID --spec FILE.json --rate-hz HZ --ticks N [--wait block|spin|hybrid] [--clock lockstep|realtime] [--latency FILE.json]";

impl ChildArgs {
    /// Parse `--run ID --spec FILE --rate-hz HZ --ticks N [--wait W]`.
    pub fn parse(args: &[String]) -> Result<ChildArgs, String> {
        let mut run = None;
        let mut spec = None;
        let mut wait = Wait::Block;
        let mut rate_hz = None;
        let mut ticks = None;
        let mut latency = None;
        let mut clock = Clock::Lockstep;
        let mut it = args.iter();
        while let Some(flag) = it.next() {
            let mut value = || {
                it.next()
                    .cloned()
                    .ok_or_else(|| format!("{flag}: missing value"))
            };
            match flag.as_str() {
                "--run" => run = Some(RunId::new(&value()?).map_err(|e| e.to_string())?),
                "--spec" => spec = Some(PathBuf::from(value()?)),
                "--latency" => latency = Some(PathBuf::from(value()?)),
                "--wait" => wait = value()?.parse()?,
                "--clock" => clock = value()?.parse()?,
                "--rate-hz" => {
                    let v = value()?;
                    let r: f64 = v
                        .parse()
                        .map_err(|_| format!("--rate-hz: `{v}` is not a number"))?;
                    if !(r.is_finite() && r > 0.0) {
                        return Err(format!("--rate-hz: must be > 0, got {v}"));
                    }
                    rate_hz = Some(r);
                }
                "--ticks" => {
                    let v = value()?;
                    ticks = Some(
                        v.parse()
                            .map_err(|_| format!("--ticks: `{v}` is not a whole number"))?,
                    );
                }
                other => return Err(format!("unknown argument `{other}`")),
            }
        }
        Ok(ChildArgs {
            run: run.ok_or("--run is required")?,
            spec: spec.ok_or("--spec is required")?,
            wait,
            rate_hz: rate_hz.ok_or("--rate-hz is required")?,
            ticks: ticks.ok_or("--ticks is required")?,
            latency,
            clock,
        })
    }

    /// The arguments that `parse` reads back.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec![
            "--run".into(),
            self.run.to_string(),
            "--spec".into(),
            self.spec.display().to_string(),
            "--rate-hz".into(),
            // `{}` of an f64 is the shortest text that parses back to the same bits.
            format!("{}", self.rate_hz),
            "--ticks".into(),
            self.ticks.to_string(),
            "--wait".into(),
            self.wait.name().into(),
            "--clock".into(),
            self.clock.name().into(),
        ];
        if let Some(l) = &self.latency {
            args.push("--latency".into());
            args.push(l.display().to_string());
        }
        args
    }
}
