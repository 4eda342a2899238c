//! Recording a run: what the launcher hands the `replay` recorder on each
//! transport, and the run's identity and outcome around the messages.
//!
//! In one thread and on threads the recorder sees each tick's record as the
//! observer does (sequence = tick + 1, publish time = when it was observed);
//! with processes it sees every message each of the launcher's subscribers
//! received, with the publisher's own stamp and sequence number, so a message
//! lost on the way shows up as a gap.

use std::path::{Path, PathBuf};

use anyhow::Context;
use msgs::Topic;
use replay::background::{BackgroundRecorder, IntoAny};
use replay::info::{self, RunEnd, RunInfo};
use replay::recorder::{Attachment, Recorder, RecorderOptions, RecordingStats};

use crate::config::Loaded;
use crate::sim::{NodeSpecs, RunOptions, TickRecord, Transport};

/// The run's identity, as the recording's first metadata record.
pub fn run_info(cfg: &Loaded, opts: RunOptions, transport: Transport) -> RunInfo {
    let (clock, wait) = match transport {
        Transport::Processes { wait, clock } => (clock.name(), wait.name()),
        _ => ("lockstep", ""),
    };
    let clock_ticks =
        runtime::LockstepClock::new(cfg.config.control.rate_hz, cfg.scenario.duration_s);
    RunInfo {
        format_version: info::FORMAT_VERSION,
        program_version: env!("CARGO_PKG_VERSION").to_string(),
        schema_version: msgs::SCHEMA_VERSION,
        scenario: cfg.name.clone(),
        scenario_description: cfg.scenario.description.clone(),
        config_source: cfg.config_source.name.clone(),
        scenario_source: cfg.scenario_source.name.clone(),
        sets: cfg.sets.clone(),
        seed: opts.seed,
        control: if opts.control_on { "on" } else { "off" }.into(),
        noise: cfg.scenario.noise,
        rate_hz: cfg.config.control.rate_hz,
        duration_s: cfg.scenario.duration_s,
        ticks: clock_ticks.ticks,
        analysis_window_s: cfg.scenario.analysis_window_s,
        transport: transport.name().into(),
        clock: clock.into(),
        wait: wait.into(),
        input_order: replay::rerun::NodeKind::ALL
            .into_iter()
            .map(|n| {
                let topics = n.inputs().iter().map(|t| t.name().to_string()).collect();
                (n.name().to_string(), topics)
            })
            .collect(),
    }
}

/// The default recording of a run: `runs/<scenario>-<UTC time>.mcap`, with
/// `-2`, `-3`, … if that name is taken.
pub fn default_path(scenario: &str) -> PathBuf {
    let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%SZ");
    let dir = Path::new("runs");
    let first = dir.join(format!("{scenario}-{stamp}.mcap"));
    if !first.exists() {
        return first;
    }
    (2..)
        .map(|n| dir.join(format!("{scenario}-{stamp}-{n}.mcap")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

/// A run's recorder, writing on its own thread (`replay::background`).
pub struct RunRecorder {
    rec: BackgroundRecorder,
    ns_per_tick: f64,
    /// The writer failed: the run goes on, unrecorded, and fails at the end
    /// with the writer's error.
    failed: bool,
}

impl RunRecorder {
    /// Create the recording: header, channels, the run's metadata, the
    /// configuration and scenario as loaded, and the node specs.
    pub fn create(
        path: &Path,
        cfg: &Loaded,
        opts: RunOptions,
        transport: Transport,
        recorder: RecorderOptions,
    ) -> anyhow::Result<RunRecorder> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create directory {}", dir.display()))?;
        }
        let specs = NodeSpecs::new(cfg, opts)?;
        let specs_json = serde_json::to_string_pretty(&specs)?;
        let run = run_info(cfg, opts, transport);
        let rec = Recorder::create(
            path,
            &run,
            &[
                Attachment {
                    name: info::CONFIG_ATTACHMENT,
                    media_type: "application/toml",
                    data: cfg.config_source.text.as_bytes(),
                },
                Attachment {
                    name: info::SCENARIO_ATTACHMENT,
                    media_type: "application/toml",
                    data: cfg.scenario_source.text.as_bytes(),
                },
                Attachment {
                    name: info::SPECS_ATTACHMENT,
                    media_type: "application/json",
                    data: specs_json.as_bytes(),
                },
            ],
            recorder,
        )?;
        Ok(RunRecorder {
            rec: BackgroundRecorder::spawn(rec, recorder.flush_period),
            ns_per_tick: 1e9 / cfg.config.control.rate_hz,
            failed: false,
        })
    }

    pub fn path(&self) -> &Path {
        self.rec.path()
    }

    /// The logical time of tick `k` (ns).
    #[inline]
    pub fn log_time_ns(&self, k: u64) -> u64 {
        (k as f64 * self.ns_per_tick).round() as u64
    }

    /// Record one message (see `replay::Recorder::record`).
    #[inline]
    pub fn record<T: IntoAny>(
        &mut self,
        topic: Topic,
        source: usize,
        seq: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &T,
    ) {
        if !self.failed {
            self.failed = !self
                .rec
                .record(topic, source, seq, log_time_ns, publish_time_ns, msg);
        }
    }

    /// Record a whole tick as one observer saw it (one thread, threads).
    pub fn record_tick(&mut self, r: &TickRecord) {
        use msgs::per_topic::{Plain, TopicMessage, Visit};
        /// Every message of the tick, with the tick's stamps, in topic order.
        struct Each<'a> {
            rec: &'a mut RunRecorder,
            seq: u64,
            t: u64,
            now: u64,
        }
        impl<T: TopicMessage + IntoAny> Visit<Plain, T> for Each<'_> {
            #[inline]
            fn visit(&mut self, port: msgs::Port<T>, msg: &T) {
                let (seq, t, now) = (self.seq, self.t, self.now);
                self.rec.record(port.topic, 0, seq, t, now, msg);
            }
        }
        let k = r.coils.tick;
        let t = self.log_time_ns(k);
        let now = runtime::ipc::mono_ns();
        r.each(&mut Each {
            rec: self,
            seq: k + 1,
            t,
            now,
        });
    }

    /// Write the end record and close the file.
    pub fn finish(self, end: RunEnd) -> anyhow::Result<RecordingStats> {
        Ok(self.rec.finish(end)?)
    }
}
