//! `maglev replay`: re-run nodes against a recording and compare bit for bit,
//! or publish the recording onto iceoryx2.

use std::path::{Path, PathBuf};

use clap::ValueEnum;
use replay::rerun::NodeKind;

use crate::cli::{bar, say, usage, Outcome, Usage};

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["node", "all", "publish"])))]
pub struct ReplayArgs {
    /// The recording (an MCAP file written by `maglev run`).
    pub file: PathBuf,
    /// Replay this node.
    #[arg(long, value_enum)]
    pub node: Option<NodeArg>,
    /// Replay every node.
    #[arg(long)]
    pub all: bool,
    /// Override a configuration or scenario key for the replayed nodes
    /// (on top of the run's own), e.g. --set control.abs.k1=200.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Publish the recording onto iceoryx2 under a fresh run id, for a
    /// process under development to attach to.
    #[arg(long)]
    pub publish: bool,
    /// Playback speed for --publish: 1 = as recorded (by log time), 0 = as
    /// fast as possible.
    #[arg(long, default_value_t = 1.0, requires = "publish")]
    pub speed: f64,
    /// With --publish: do not publish this topic (e.g. the output of the
    /// node under development). Repeatable.
    #[arg(long = "skip", value_name = "TOPIC", requires = "publish")]
    pub skip: Vec<String>,
    /// With --publish: the run id to publish under (default: a fresh one).
    #[arg(long, value_name = "ID", requires = "publish")]
    pub run_id: Option<String>,
    /// With --publish: publish even onto a live run (one whose topics already
    /// have a publisher), which is refused otherwise.
    #[arg(long, requires = "publish")]
    pub force: bool,
    /// With --publish: wait up to this long (s) for a subscriber on every
    /// published topic before sending.
    #[arg(long, value_name = "SECONDS", requires = "publish")]
    pub wait_subscribers: Option<f64>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NodeArg {
    Plant,
    Estimator,
    Supervisor,
    ControllerAbs,
    ControllerRel,
    Allocator,
}

impl From<NodeArg> for NodeKind {
    fn from(n: NodeArg) -> Self {
        match n {
            NodeArg::Plant => NodeKind::Plant,
            NodeArg::Estimator => NodeKind::Estimator,
            NodeArg::Supervisor => NodeKind::Supervisor,
            NodeArg::ControllerAbs => NodeKind::ControllerAbs,
            NodeArg::ControllerRel => NodeKind::ControllerRel,
            NodeArg::Allocator => NodeKind::Allocator,
        }
    }
}

/// Read a recording, with a progress bar in bytes (drawn only on a terminal).
pub fn read_recording(file: &Path, quiet: bool) -> Result<replay::Recording, Usage> {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        bar(0, "reading {msg} [{bar:40}] {bytes}/{total_bytes}", false)
    };
    bar.set_message(file.display().to_string());
    let rec = replay::read_with_progress(file, &mut |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    });
    bar.finish_and_clear();
    rec.map_err(usage)
}

pub fn run(a: ReplayArgs) -> Outcome {
    let rec = read_recording(&a.file, a.quiet)?;
    if a.publish {
        return publish_recording(&rec, &a);
    }
    let nodes: Vec<NodeKind> = match (a.node, a.all) {
        (Some(n), _) => vec![n.into()],
        _ => NodeKind::ALL.to_vec(),
    };
    for n in &nodes {
        replay::rerun::check(&rec, *n).map_err(usage)?;
    }
    let specs =
        maglev_launch::playback::node_specs(&rec, &a.sets).map_err(|e| usage(format!("{e:#}")))?;
    let bar = bar(
        rec.run.ticks,
        "replay {msg} [{bar:40}] {percent:>3}% eta {eta}",
        a.quiet,
    );
    let replayed = maglev_launch::playback::replay_nodes(&rec, &nodes, &specs, &mut |n, k| {
        bar.set_message(n.name());
        bar.set_position(k);
    });
    let verdicts = match replayed {
        Ok(v) => v,
        Err(e) => return Ok(Err(e)),
    };
    bar.finish_and_clear();
    if !a.sets.is_empty() {
        say(&format!("replayed with --set {}\n", a.sets.join(" --set ")));
    }
    for v in &verdicts {
        say(&format!("{v}\n"));
    }
    if let Some(why) = &rec.truncated {
        return Err(Usage(format!("{why}; the readable part was replayed")));
    }
    let differ = verdicts.iter().filter(|v| !v.identical()).count();
    if differ > 0 {
        return Ok(Err(anyhow::anyhow!(
            "{differ} of {} nodes differ from the recording",
            verdicts.len()
        )));
    }
    Ok(Ok(()))
}

/// The publish options `--publish` asks for, refused with a one-line reason.
fn publish_options(a: &ReplayArgs) -> Result<replay::publish::PublishOptions, Usage> {
    if !(a.speed.is_finite() && a.speed >= 0.0) {
        return Err(Usage(format!(
            "--speed: must be ≥ 0 (0 = as fast as possible), got {}",
            a.speed
        )));
    }
    let skip = a
        .skip
        .iter()
        .map(|t| {
            msgs::Topic::from_channel(t).ok_or_else(|| {
                let names: Vec<&str> = msgs::Topic::ALL.iter().map(|t| t.name()).collect();
                Usage(format!("--skip {t}: no such topic ({})", names.join(", ")))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let wait_for_subscribers = match a.wait_subscribers {
        None => None,
        Some(s) if s.is_finite() && s > 0.0 && s <= 3600.0 => {
            Some(std::time::Duration::from_secs_f64(s))
        }
        Some(s) => {
            return Err(Usage(format!(
                "--wait-subscribers: must be in (0, 3600] s, got {s}"
            )))
        }
    };
    let run = match &a.run_id {
        Some(id) => runtime::ipc::RunId::new(id).map_err(usage)?,
        None => runtime::ipc::RunId::fresh(),
    };
    // A given run id may already have readers: the process under
    // development may well have been started first.
    Ok(replay::publish::PublishOptions {
        run,
        speed: (a.speed > 0.0).then_some(a.speed),
        skip,
        wait_for_subscribers,
        force: a.force,
    })
}

fn publish_recording(rec: &replay::Recording, a: &ReplayArgs) -> Outcome {
    let opts = publish_options(a)?;
    // Refused before anything is said or sent: the run asked for was the
    // wrong one (bad input), not a failed playback.
    match replay::publish::check_not_live(rec, &opts) {
        Err(e @ replay::publish::PublishError::LiveRun { .. }) => return Err(Usage(e.to_string())),
        Err(e) => return Ok(Err(e.into())),
        Ok(()) => {}
    }
    let run = &opts.run;
    eprintln!(
        "publishing {} messages of {} on run id {run} (services maglev/{run}/<topic>, \
         iceoryx2 prefix {}){}",
        rec.message_count(),
        rec.path.display(),
        run.file_prefix(),
        if a.speed > 0.0 {
            format!(", at {}× the recorded pace", a.speed)
        } else {
            ", as fast as the readers take them".to_string()
        }
    );
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(rec.message_count() as u64)
    };
    let stats = match replay::publish::publish(rec, &opts, &mut |sent, _| bar.set_position(sent)) {
        Ok(s) => s,
        Err(e @ replay::publish::PublishError::LiveRun { .. }) => return Err(Usage(e.to_string())),
        Err(e) => return Ok(Err(e.into())),
    };
    bar.finish_and_clear();
    say(&format!(
        "published {} of {} messages in {:.2} s, {} dropped for full readers{}\n",
        stats.messages_sent(),
        stats.total,
        stats.wall_s,
        stats.messages_dropped(),
        if stats.stopped {
            " (stopped by Ctrl-C)"
        } else {
            ""
        }
    ));
    if stats.stopped {
        return Ok(Err(anyhow::anyhow!("interrupted")));
    }
    if let Some(why) = &rec.truncated {
        return Err(Usage(format!("{why}; the readable part was published")));
    }
    Ok(Ok(()))
}
