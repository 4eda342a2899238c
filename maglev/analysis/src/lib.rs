//! # maglev-analysis — what a run measured
//!
//! Streams a run's tick records into its measures ([`isolation`]: the paper's
//! Table 2 ratios, gap use, ⅓-octave bands, laws and transitions; what made
//! the run a failure, [`failure`]), makes the
//! summary JSON of `../shared/DESIGN.md` from them ([`summary`]), and holds the
//! analyses that make runs of their own: the passive linearisation
//! ([`linearize`]), stepped-sine transmissibility ([`transmissibility`]) and
//! the stability of the sampled closed loop ([`stability`]). Spectra are in
//! [`spectrum`].
//!
//! What it must never do: feed anything back into a run (it only observes),
//! or give a recorded run another summary than the live one gave.

pub mod failure;
pub mod fault_campaign;
pub mod isolation;
pub mod linearize;
pub mod modes;
pub mod montecarlo;
pub mod parallel;
pub mod spectrum;
pub mod stability;
pub mod summary;
pub mod transmissibility;

pub use isolation::Analysis;
pub use summary::Summary;

use maglev_launch::run::Run;
use maglev_launch::sim::TickRecord;
use replay::info::{RunEnd, RunInfo};
use replay::recorder::RecordingStats;
use replay::Recording;

/// A finished run and what it measured.
pub struct RunResult {
    pub summary: Summary,
    pub analysis: Analysis,
}

/// The summary of a run from its analysis and how it went; the live run and
/// `maglev report` on its recording both make it here.
pub fn summary_of(run: &RunInfo, analysis: &Analysis, end: &RunEnd) -> Summary {
    let mut summary = Summary::new(
        &run.scenario,
        &run.scenario_description,
        run.rate_hz,
        run.duration_s,
        run.control == "on",
        run.seed,
        run.noise,
        analysis,
        run.analysis_window_s,
        end.wall_s,
    );
    summary.transport = run.transport.clone();
    summary.clock = run.clock.clone();
    summary.deadline_misses = end.deadline_misses;
    summary.deadline_misses_by_process = end.deadline_misses_by_process.clone();
    summary.overflows = end.overflows;
    summary.incomplete_ticks = end.incomplete_ticks;
    if !end.error.is_empty() {
        // A run the watchdog ended (a process fault in one thread): a
        // failure whatever the ticks before it read.
        let ended = format!("ended at tick {}: {}", end.ticks_observed, end.error);
        summary.metrics.failures.ended_early_s = Some(end.ticks_observed as f64 / run.rate_hz);
        summary.failure = Some(match summary.failure.take() {
            Some(why) => format!("{why}; {ended}"),
            None => ended,
        });
    }
    summary.dropped_messages_by_topic = end.dropped.clone();
    summary.dropped_messages = end
        .dropped
        .iter()
        .filter(|(t, _)| msgs::Topic::from_channel(t).is_some_and(|t| t.is_per_tick()))
        .map(|(_, n)| n)
        .sum();
    summary
}

/// A run made with its analysis observing.
pub trait Analysed {
    /// Make the run and measure it.
    fn analysed(self) -> anyhow::Result<RunResult>;
    /// Make the run and measure it, also handing every tick's record to
    /// `extra` (digests); with the recording's figures if one was made.
    fn analysed_each(
        self,
        extra: impl FnMut(&TickRecord),
    ) -> anyhow::Result<(RunResult, Option<RecordingStats>)>;
}

impl Analysed for Run<'_> {
    fn analysed(self) -> anyhow::Result<RunResult> {
        self.analysed_each(|_| {}).map(|(r, _)| r)
    }

    fn analysed_each(
        self,
        mut extra: impl FnMut(&TickRecord),
    ) -> anyhow::Result<(RunResult, Option<RecordingStats>)> {
        let cfg = self.config();
        let mut analysis = Analysis::new(
            cfg.config.control.rate_hz,
            self.ticks(),
            cfg.scenario.analysis_window_s,
        );
        let finished = self.go(|r| {
            analysis.observe(r);
            extra(r);
        })?;
        let summary = summary_of(&finished.info, &analysis, &finished.end);
        Ok((RunResult { summary, analysis }, finished.stats))
    }
}

/// The summary and analysis of a recorded run, as the live run made them.
pub fn recorded(rec: &Recording) -> RunResult {
    let run = &rec.run;
    let mut analysis = Analysis::new(run.rate_hz, run.ticks, run.analysis_window_s);
    for r in maglev_launch::playback::whole_ticks(rec) {
        analysis.observe(&r);
    }
    let end = rec
        .end
        .clone()
        .unwrap_or_else(|| maglev_launch::playback::end_of_cut_run(rec));
    RunResult {
        summary: summary_of(run, &analysis, &end),
        analysis,
    }
}
