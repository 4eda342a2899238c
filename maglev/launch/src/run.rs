//! One run of a loaded scenario, whatever the transport: the [`Run`] builder.
//!
//! `Run::new(&cfg, opts).on(transport).progress(true).record(recorder)`, then
//! [`Run::go`] with an observer that sees every tick's record in tick order.
//! It returns what the run was ([`RunInfo`]) and how it ended ([`RunEnd`]),
//! with the recording's figures when one was made. The analysis of a run is
//! `maglev_analysis`'s business: it observes through the same `go`.

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use replay::info::{RunEnd, RunInfo};
use replay::recorder::RecordingStats;

use crate::config::Loaded;
use crate::record::RunRecorder;
use crate::sim::{ClosedLoop, RunOptions, TickRecord, Transport};

/// A progress bar of `ticks` steps on standard error, hidden unless `show`
/// (and by indicatif when standard error is not a terminal).
pub fn progress_bar(ticks: u64, label: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(ticks);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(label.to_string());
    bar
}

/// Ticks from which a run whose standard error is not a terminal (a log, CI)
/// reports its progress as plain lines, every 10 %: 200 s at 5 kHz, about 4 s
/// of wall time in one thread; shorter runs stay silent.
const PLAIN_PROGRESS_TICKS: u64 = 1_000_000;

/// A run's progress: the indicatif bar on a terminal; on anything else, for
/// long runs, a plain line on standard error every 10 %.
struct RunProgress {
    bar: ProgressBar,
    ticks: u64,
    every: u64,
    plain: bool,
    next_tenth: u64,
    label: String,
    start: Instant,
}

impl RunProgress {
    fn new(ticks: u64, label: &str, show: bool) -> Self {
        let bar = progress_bar(ticks, label, show);
        let plain = show && bar.is_hidden() && ticks >= PLAIN_PROGRESS_TICKS;
        RunProgress {
            bar,
            ticks,
            every: (ticks / 200).max(1),
            plain,
            next_tenth: 1,
            label: label.to_string(),
            start: Instant::now(),
        }
    }

    #[inline]
    fn tick(&mut self, k: u64) {
        if !k.is_multiple_of(self.every) {
            return;
        }
        self.bar.set_position(k);
        if self.plain && self.next_tenth < 10 && k * 10 >= self.next_tenth * self.ticks {
            eprintln!(
                "{}: {}0 % ({k} of {} ticks, {:.0} s of wall time)",
                self.label,
                self.next_tenth,
                self.ticks,
                self.start.elapsed().as_secs_f64()
            );
            self.next_tenth += 1;
        }
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// Whether the scenario stops a node process (`process[NAME]:freeze|kill`)
/// or loses a topic's messages (`message[TOPIC]:lost`): the first are played
/// in one thread (`sim::stalls`) and on processes (by signals,
/// `processes::faults`), the second in one thread only.
pub fn has_process_faults(cfg: &Loaded) -> bool {
    has_fault(cfg, |t| {
        matches!(
            t,
            plant::FaultTarget::Process(_) | plant::FaultTarget::Message(_)
        )
    })
}

/// Whether the scenario loses a topic's messages (`message[TOPIC]:lost`).
pub fn has_message_faults(cfg: &Loaded) -> bool {
    has_fault(cfg, |t| matches!(t, plant::FaultTarget::Message(_)))
}

fn has_fault(cfg: &Loaded, which: impl Fn(&plant::FaultTarget) -> bool) -> bool {
    cfg.scenario
        .faults
        .iter()
        .any(|f| plant::FaultTarget::parse(&f.target).is_ok_and(|t| which(&t)))
}

/// Why `transport` cannot play the scenario's faults, if it cannot: threads
/// play no process or message fault, processes no message fault.
pub fn fault_refusal(cfg: &Loaded, transport: Transport) -> Option<String> {
    match transport {
        Transport::InProcess => None,
        Transport::Threads if has_process_faults(cfg) => Some(
            "process and message faults (process[NAME], message[TOPIC]) are played in one \
             thread (--transport in-process), and process faults on processes (--transport processes)"
                .into(),
        ),
        Transport::Processes { .. } if has_message_faults(cfg) => Some(
            "message faults (message[TOPIC]) are played in one thread, on ticks (--transport in-process)"
                .into(),
        ),
        _ => None,
    }
}

/// A run to be made: the scenario, the options, the transport, whether to
/// show progress and where to record.
pub struct Run<'a> {
    cfg: &'a Loaded,
    opts: RunOptions,
    transport: Transport,
    show_progress: bool,
    recorder: Option<RunRecorder>,
}

/// A run that went to its end.
#[derive(Debug, Clone)]
pub struct Finished {
    /// The run's identity, as a recording of it starts.
    pub info: RunInfo,
    /// How it ended: wall time, ticks observed, deadline misses, drops.
    pub end: RunEnd,
    /// The recording's figures, if one was made.
    pub stats: Option<RecordingStats>,
}

impl<'a> Run<'a> {
    /// A run of `cfg` in one thread, silent, not recorded.
    pub fn new(cfg: &'a Loaded, opts: RunOptions) -> Self {
        Run {
            cfg,
            opts,
            transport: Transport::InProcess,
            show_progress: false,
            recorder: None,
        }
    }

    /// On this transport.
    pub fn on(mut self, transport: Transport) -> Self {
        self.transport = transport;
        self
    }

    /// Showing its progress on standard error.
    pub fn progress(mut self, show: bool) -> Self {
        self.show_progress = show;
        self
    }

    /// Recording every message into `recorder` if given (finished by the run,
    /// also when it fails: the file then says why in its end record).
    pub fn record(mut self, recorder: Option<RunRecorder>) -> Self {
        self.recorder = recorder;
        self
    }

    /// The loaded scenario this run makes.
    pub fn config(&self) -> &'a Loaded {
        self.cfg
    }

    /// The ticks the run will make.
    pub fn ticks(&self) -> u64 {
        runtime::LockstepClock::new(
            self.cfg.config.control.rate_hz,
            self.cfg.scenario.duration_s,
        )
        .ticks
    }

    /// Make the run, handing every tick's record to `observe` in tick order.
    pub fn go(self, mut observe: impl FnMut(&TickRecord)) -> anyhow::Result<Finished> {
        let ticks = self.ticks();
        let Run {
            cfg,
            opts,
            transport,
            show_progress,
            mut recorder,
        } = self;
        if let Some(why) = fault_refusal(cfg, transport) {
            anyhow::bail!("{why}");
        }
        if has_process_faults(cfg) && transport == Transport::InProcess && recorder.is_some() {
            anyhow::bail!(
                "a run with process faults in one thread is not recorded: its held inputs are \
                 not in the record a replay feeds (run it with --no-record, or on processes)"
            );
        }
        let label = format!(
            "{} (control {})",
            cfg.name,
            if opts.control_on { "on" } else { "off" }
        );
        let mut progress = RunProgress::new(ticks, &label, show_progress);
        let start = Instant::now();
        let mut observed = 0u64;
        let mut process_run = None;
        // One thread with process faults: the misses the loop counted, and
        // the watchdog's end of the run (`sim::stalls`).
        let mut stall_misses = None;
        let mut ended_by_watchdog = None;
        let outcome = {
            // One thread and threads: the recorder sees what the observer sees.
            let (mut tick_recorder, process_recorder) = match transport {
                Transport::Processes { .. } => (None, recorder.as_mut()),
                _ => (recorder.as_mut(), None),
            };
            let observe = |r: &TickRecord| {
                observe(r);
                if let Some(rec) = tick_recorder.as_deref_mut() {
                    rec.record_tick(r);
                }
                observed += 1;
                progress.tick(r.truth.tick);
            };
            match transport {
                Transport::InProcess => ClosedLoop::new(cfg, opts).and_then(|mut l| {
                    let ran = l.run(observe);
                    stall_misses = l.stall_misses();
                    match ran {
                        Err(e @ runtime::DeliveryError::Silent { .. }) => {
                            ended_by_watchdog = Some(e.to_string());
                            Ok(())
                        }
                        other => Ok(other?),
                    }
                }),
                Transport::Threads => crate::threads::run_threads(cfg, opts, observe),
                Transport::Processes { wait, clock } => {
                    let popts = crate::processes::ProcessOptions {
                        wait,
                        clock,
                        ..Default::default()
                    };
                    crate::processes::run_processes_recorded(
                        cfg,
                        opts,
                        &popts,
                        process_recorder,
                        observe,
                    )
                    .map(|run| process_run = Some(run))
                }
            }
        };
        progress.finish();
        let mut end = RunEnd {
            wall_s: start.elapsed().as_secs_f64(),
            ticks_observed: observed,
            error: outcome
                .as_ref()
                .err()
                .map(|e| format!("{e:#}"))
                .unwrap_or_default(),
            ..Default::default()
        };
        if let Some(run) = &process_run {
            run.add_to(&mut end);
        }
        if let Some(misses) = stall_misses {
            end.deadline_misses = misses.iter().map(|(_, m)| m).sum();
            end.deadline_misses_by_process = misses
                .into_iter()
                .map(|(p, m)| (p.to_string(), m))
                .collect();
        }
        if let Some(why) = ended_by_watchdog {
            end.error = why;
        }
        let stats = match recorder {
            Some(r) => {
                let finished = r.finish(end.clone());
                match (&outcome, finished) {
                    (Err(_), _) => None,
                    (Ok(_), Ok(stats)) => Some(stats),
                    (Ok(_), Err(e)) => return Err(e),
                }
            }
            None => None,
        };
        outcome?;
        if let Some(st) = &stats {
            end.dropped = st.dropped.clone();
        }
        Ok(Finished {
            info: crate::record::run_info(cfg, opts, transport),
            end,
            stats,
        })
    }
}
