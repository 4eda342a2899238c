//! `maglev replay` and `maglev report`: what a recording alone tells.
//!
//! Replay builds each node again — from the node specs the recording carries,
//! or, with `--set`, from its configuration and scenario loaded again with
//! the extra overrides — and hands it to `replay::rerun`. For `maglev report`
//! it gives the recorded ticks whole and the end of a run that was cut
//! (`maglev_analysis::recorded` measures them as a live run).

use anyhow::{anyhow, Context};
use msgs::per_topic::{LoopMessage, Make, Plain, Visit};
use msgs::Port;
use replay::info::{RunEnd, RunInfo};
use replay::reader::{Messages, Series, SeriesOf};
use replay::rerun::{self, NodeKind, Verdict};
use replay::Recording;

use crate::config::{Loaded, Source};
use crate::sim::{NodeSpecs, RunOptions, TickRecord};

/// The configuration a recording was run with, loaded again with `sets`
/// on top of the run's own.
pub fn load_config(rec: &Recording, sets: &[String]) -> anyhow::Result<Loaded> {
    let text = |name: &str| -> anyhow::Result<String> {
        rec.attachment_text(name)
            .map(str::to_string)
            .ok_or_else(|| anyhow!("{}: no attachment {name}", rec.path.display()))
    };
    let config = Source {
        name: rec.run.config_source.clone(),
        text: text(replay::info::CONFIG_ATTACHMENT)?,
    };
    let scenario = Source {
        name: rec.run.scenario_source.clone(),
        text: text(replay::info::SCENARIO_ATTACHMENT)?,
    };
    let all: Vec<String> = rec.run.sets.iter().chain(sets).cloned().collect();
    Loaded::load(&config, &scenario, &all).map_err(|e| anyhow!("{e}"))
}

fn run_options(run: &RunInfo) -> RunOptions {
    RunOptions {
        control_on: run.control == "on",
        seed: run.seed,
    }
}

/// What every node of the recorded run was built from; with `sets`, what it
/// would have been built from with those overrides.
pub fn node_specs(rec: &Recording, sets: &[String]) -> anyhow::Result<NodeSpecs> {
    if sets.is_empty() {
        let text = rec
            .attachment_text(replay::info::SPECS_ATTACHMENT)
            .ok_or_else(|| {
                anyhow!(
                    "{}: no attachment {}",
                    rec.path.display(),
                    replay::info::SPECS_ATTACHMENT
                )
            })?;
        return serde_json::from_str(text).with_context(|| {
            format!(
                "{}: attachment {} is not the node specs of this build",
                rec.path.display(),
                replay::info::SPECS_ATTACHMENT
            )
        });
    }
    let cfg = load_config(rec, sets)?;
    NodeSpecs::new(&cfg, run_options(&rec.run))
}

/// Replay the given nodes, one after the other, each a fresh instance.
pub fn replay_nodes(
    rec: &Recording,
    nodes: &[NodeKind],
    specs: &NodeSpecs,
    progress: &mut dyn FnMut(NodeKind, u64),
) -> anyhow::Result<Vec<Verdict>> {
    let e = anyhow::Error::msg;
    let mut out = Vec::new();
    for &kind in nodes {
        let mut p = |k: u64| progress(kind, k);
        let v = match kind {
            NodeKind::Plant => rerun::plant(
                rec,
                &mut specs.plant.build().map_err(e)?,
                specs.plant.initial_current_a,
                &mut p,
            ),
            NodeKind::Estimator => {
                rerun::estimator(rec, &mut specs.estimator.build().map_err(e)?, &mut p)
            }
            NodeKind::Supervisor => {
                rerun::supervisor(rec, &mut specs.supervisor.build().map_err(e)?, &mut p)
            }
            NodeKind::ControllerAbs => rerun::controller_abs(
                rec,
                &mut controller_abs::ControllerAbs::from_spec(&specs.controller).map_err(e)?,
                &mut p,
            ),
            NodeKind::ControllerRel => rerun::controller_rel(
                rec,
                &mut controller_rel::ControllerRel::from_spec(&specs.controller).map_err(e)?,
                &mut p,
            ),
            NodeKind::Allocator => {
                rerun::allocator(rec, &mut specs.allocator.build().map_err(e)?, &mut p)
            }
        };
        out.push(v);
    }
    Ok(out)
}

/// The message of tick k of every topic of a recording, if it has one.
struct AtTick<'a> {
    m: &'a Messages,
    k: u64,
}

impl<T: LoopMessage> Make<Plain, T> for AtTick<'_> {
    type Error = ();
    fn make(&mut self, port: Port<T>) -> Result<T, ()> {
        self.m.get(port).at_tick(self.k).copied().ok_or(())
    }
}

/// The ticks of a recording with every message of the tick present, in
/// order (what the live observer handed the analysis).
pub fn whole_ticks(rec: &Recording) -> impl Iterator<Item = TickRecord> + '_ {
    let m = &rec.messages;
    m.coils.messages().filter_map(move |c| {
        let mut record = TickRecord::try_make(&mut AtTick { m, k: c.tick }).ok()?;
        // This very entry, should a tick have been recorded twice.
        record.coils = *c;
        Some(record)
    })
}

/// Per loop topic: messages recorded, and missing by their sequence numbers.
struct Tally<'a>(&'a mut RunEnd);

impl<T: LoopMessage> Visit<SeriesOf, T> for Tally<'_> {
    fn visit(&mut self, port: Port<T>, s: &Series<T>) {
        let gaps = s
            .entries
            .windows(2)
            .map(|w| u64::from(w[1].seq.wrapping_sub(w[0].seq).saturating_sub(1)))
            .sum();
        self.0.dropped.insert(port.name().to_string(), gaps);
        self.0
            .recorded
            .insert(port.name().to_string(), s.len() as u64);
    }
}

/// How the run went, for a recording without an end record (a killed run):
/// wall time from the publish stamps, drops from the sequence numbers.
pub fn end_of_cut_run(rec: &Recording) -> RunEnd {
    let mut end = RunEnd::default();
    let stamps = rec.order.first().zip(rec.order.last());
    let publish = |&(t, i): &(msgs::Topic, u32)| -> u64 {
        let e = rec.messages.header(t, i as usize);
        e.expect("the recording's order points at its messages")
            .publish_time_ns
    };
    if let Some((a, b)) = stamps {
        end.wall_s = publish(b).saturating_sub(publish(a)) as f64 * 1e-9;
    }
    rec.messages.loop_topics.each(&mut Tally(&mut end));
    end.ticks_observed = rec.messages.coils.len() as u64;
    end
}
