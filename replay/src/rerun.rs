//! Replay: a fresh instance of one node fed the inputs it was recorded
//! receiving, tick by tick; each output compared bit for bit (every scalar,
//! `msgs::Fields`) with the one it was recorded sending.
//!
//! What a node reads on tick k (lockstep, `../shared/DESIGN.md`):
//! estimator sensors[k]; supervisor estimate[k]; both loops estimate[k] and
//! supervision[k]; allocator estimate[k], wrench/abs[k], wrench/rel[k],
//! supervision[k]; the plant coils[k], answering sensors[k+1] and
//! truth[k+1] (and sensors[0], truth[0] before any tick).
//!
//! Real time: a node acts on its newest input and falls back on the last it
//! had, so each process traces what every published step read (`/trace`,
//! `msgs::Trace`); replay feeds exactly those messages, and steps the ticks a
//! node skipped on the inputs of its previous step, as the process did
//! (`runtime::process::Process::catch_up`).

use msgs::{Fields, Port, Topic, Value};
use runtime::ports::{InputPorts, Msg};
use runtime::{Node, Ports, Tick};

use crate::reader::{Messages, Recorded, Recording, Series};

/// The nodes a recording can replay, in process-graph order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    Plant,
    Estimator,
    Supervisor,
    ControllerAbs,
    ControllerRel,
    Allocator,
}

impl NodeKind {
    pub const ALL: [NodeKind; 6] = [
        NodeKind::Plant,
        NodeKind::Estimator,
        NodeKind::Supervisor,
        NodeKind::ControllerAbs,
        NodeKind::ControllerRel,
        NodeKind::Allocator,
    ];

    pub fn name(self) -> &'static str {
        match self {
            NodeKind::Plant => "plant",
            NodeKind::Estimator => "estimator",
            NodeKind::Supervisor => "supervisor",
            NodeKind::ControllerAbs => "controller-abs",
            NodeKind::ControllerRel => "controller-rel",
            NodeKind::Allocator => "allocator",
        }
    }

    pub fn from_name(name: &str) -> Option<NodeKind> {
        NodeKind::ALL.into_iter().find(|n| n.name() == name)
    }

    /// The topics the node reads, in the order its process reads them (the
    /// order of the input ticks in its real-time trace): its declared ports.
    pub fn inputs(self) -> Vec<Topic> {
        match self {
            NodeKind::Plant => vec![Topic::Coils],
            NodeKind::Estimator => <estimator::Estimator as Ports>::INPUTS.topics(),
            NodeKind::Supervisor => <supervisor::Supervisor as Ports>::INPUTS.topics(),
            NodeKind::ControllerAbs => <controller_abs::ControllerAbs as Ports>::INPUTS.topics(),
            NodeKind::ControllerRel => <controller_rel::ControllerRel as Ports>::INPUTS.topics(),
            NodeKind::Allocator => <allocator::Allocator as Ports>::INPUTS.topics(),
        }
    }

    /// The topics the node writes.
    pub fn outputs(self) -> &'static [Topic] {
        match self {
            NodeKind::Plant => &[Topic::Sensors, Topic::Truth],
            NodeKind::Estimator => &[Topic::Estimate],
            NodeKind::Supervisor => &[Topic::Supervision],
            NodeKind::ControllerAbs => &[Topic::WrenchAbs],
            NodeKind::ControllerRel => &[Topic::WrenchRel],
            NodeKind::Allocator => &[Topic::Coils],
        }
    }
}

/// The recording cannot replay this node.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    #[error("{path}: no channel {channel}, which the {node} {role}")]
    MissingChannel {
        path: String,
        channel: String,
        node: &'static str,
        role: &'static str,
    },
    #[error(
        "{path} was recorded with the real-time clock and has no step traces of the {node} \
         (channel /trace): without them nobody knows which tick it read"
    )]
    RealTime { path: String, node: &'static str },
    #[error(
        "{path}: the {node} read {recorded:?} in that order when it was recorded, and this \
         build declares {declared:?}: its real-time traces index the recorded order, so \
         replaying it here would feed it the wrong messages"
    )]
    InputOrder {
        path: String,
        node: &'static str,
        recorded: Vec<String>,
        declared: Vec<String>,
    },
}

/// Check that the recording can replay the node: it has every channel the
/// node reads and writes, with at least one message each; recorded in real
/// time, it has the node's traces, and the node read its inputs in the order
/// this build declares.
pub fn check(rec: &Recording, node: NodeKind) -> Result<(), ReplayError> {
    let path = rec.path.display().to_string();
    let inputs = node.inputs();
    // Real time: the traces index the inputs in the order the process read
    // them, which must still be the declared one (in lockstep every input is
    // of the step's own tick, in any order).
    if let (true, Some(recorded)) = (is_realtime(rec), rec.run.input_order.get(node.name())) {
        let declared: Vec<String> = inputs.iter().map(|t| t.name().to_string()).collect();
        if *recorded != declared {
            return Err(ReplayError::InputOrder {
                path,
                node: node.name(),
                recorded: recorded.clone(),
                declared,
            });
        }
    }
    if rec.run.clock == "realtime" && traces_of(rec, node).next().is_none() {
        return Err(ReplayError::RealTime {
            path,
            node: node.name(),
        });
    }
    let roles = inputs
        .iter()
        .map(|t| (t, "reads"))
        .chain(node.outputs().iter().map(|t| (t, "writes")));
    for (t, role) in roles {
        if !rec.channels.contains(t) || rec.messages.count(*t) == 0 {
            return Err(ReplayError::MissingChannel {
                path,
                channel: t.channel(),
                node: node.name(),
                role: if rec.channels.contains(t) {
                    if role == "reads" {
                        "reads (it holds no message)"
                    } else {
                        "writes (it holds no message)"
                    }
                } else {
                    role
                },
            });
        }
    }
    Ok(())
}

/// The first scalar where a replayed output differs from the recorded one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mismatch {
    pub tick: u64,
    pub topic: Topic,
    pub field: &'static str,
    pub index: usize,
    pub recorded: Value,
    pub replayed: Value,
    /// The field is an array (printed with its index).
    pub field_is_array: bool,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let field = if self.field_is_array {
            format!("{}[{}]", self.field, self.index)
        } else {
            self.field.to_string()
        };
        write!(
            f,
            "tick {}, topic {}, field {field}: recorded {}, replayed {}",
            self.tick, self.topic, self.recorded, self.replayed
        )
    }
}

/// What replaying one node found.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub node: NodeKind,
    /// Ticks replayed and compared.
    pub ticks: u64,
    /// Ticks where some output differed.
    pub mismatched_ticks: u64,
    pub first_mismatch: Option<Mismatch>,
    /// Why the replay stopped before the recording's end, if it did for
    /// another reason than the recording ending.
    pub stopped: Option<String>,
}

impl Verdict {
    pub fn identical(&self) -> bool {
        self.first_mismatch.is_none()
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.first_mismatch {
            None => write!(f, "{}: identical: {} ticks", self.node.name(), self.ticks)?,
            Some(m) => write!(
                f,
                "{}: MISMATCH at {m} ({} of {} ticks differ)",
                self.node.name(),
                self.mismatched_ticks,
                self.ticks
            )?,
        }
        match &self.stopped {
            Some(why) => write!(f, " (stopped: {why})"),
            None => Ok(()),
        }
    }
}

/// The first difference between a recorded message and its replay, in the
/// fields the recording has (`fields`, [`Recording::fields_of`]).
fn compare<T: Fields>(
    (tick, fields): (u64, usize),
    topic: Topic,
    recorded: &T,
    replayed: &T,
) -> Option<Mismatch> {
    let (field, index, recorded_value, replayed_value) =
        msgs::first_difference_in(recorded, replayed, fields)?;
    let mut scalars_of_field = 0;
    recorded.fields(&mut |name, _, _| scalars_of_field += usize::from(name == field));
    Some(Mismatch {
        tick,
        topic,
        field,
        index,
        recorded: recorded_value,
        replayed: replayed_value,
        field_is_array: scalars_of_field > 1,
    })
}

/// Report progress every this many ticks.
const PROGRESS_EVERY: u64 = 4096;

struct Tally {
    node: NodeKind,
    ticks: u64,
    mismatched: u64,
    first: Option<Mismatch>,
    stopped: Option<String>,
}

impl Tally {
    fn add(&mut self, found: [Option<Mismatch>; 2]) {
        self.ticks += 1;
        let first = found.into_iter().flatten().next();
        if let Some(m) = first {
            self.mismatched += 1;
            self.first.get_or_insert(m);
        }
    }

    fn verdict(self) -> Verdict {
        Verdict {
            node: self.node,
            ticks: self.ticks,
            mismatched_ticks: self.mismatched,
            first_mismatch: self.first,
            stopped: self.stopped,
        }
    }
}

fn tick_of(rec: &Recording, k: u64) -> Tick {
    Tick {
        index: k,
        dt_s: 1.0 / rec.run.rate_hz,
    }
}

fn is_realtime(rec: &Recording) -> bool {
    rec.run.clock == "realtime"
}

/// The traced steps of one node's process, in order.
fn traces_of(rec: &Recording, kind: NodeKind) -> impl Iterator<Item = &msgs::Trace> + '_ {
    let process = msgs::process_index(kind.name()).map(|i| i as u32);
    rec.messages
        .trace
        .messages()
        .filter(move |t| Some(t.process) == process)
}

/// The steps a node took: in real time its traces; in lockstep one step per
/// tick, every input of that same tick (what lockstep guarantees, so nothing
/// is traced).
fn steps<'a>(rec: &'a Recording, kind: NodeKind) -> Box<dyn Iterator<Item = msgs::Trace> + 'a> {
    if is_realtime(rec) {
        Box::new(traces_of(rec, kind).copied())
    } else {
        Box::new((0..rec.run.ticks).map(|k| msgs::Trace {
            tick: k,
            inputs: [k; 4],
            count: 4,
            ..Default::default()
        }))
    }
}

/// Input `i` of a step: the recorded message of the step's input tick, or
/// the default if the node had none; `Err` names a message not recorded.
fn traced<T: Copy + Default + msgs::Stamped>(
    series: &Series<T>,
    topic: Topic,
    tr: &msgs::Trace,
    i: usize,
) -> Result<T, String> {
    if tr.defaulted & (1 << i) != 0 {
        return Ok(T::default());
    }
    let k = tr.inputs[i];
    series.at_tick(k).copied().ok_or_else(|| {
        format!(
            "{} of tick {k}, read at tick {}, is not recorded",
            topic, tr.tick
        )
    })
}

impl Tally {
    fn new(node: NodeKind) -> Tally {
        Tally {
            node,
            ticks: 0,
            mismatched: 0,
            first: None,
            stopped: None,
        }
    }

    /// The replay ends at something missing: in lockstep that is where the
    /// recording ends (a truncated file); in real time a step the recording
    /// cannot feed, which is worth saying.
    fn stop(&mut self, rec: &Recording, why: String) {
        if is_realtime(rec) {
            self.stopped = Some(why);
        }
    }
}

/// Replay a node's steps (`steps`), stepping ticks it skipped on its
/// previous step's inputs as `runtime::process::Process::catch_up` did (in
/// lockstep none are skipped).
fn replay_steps<N: Node>(
    rec: &Recording,
    kind: NodeKind,
    node: &mut N,
    output: &Series<N::Output>,
    topic: Topic,
    input_of: impl Fn(&msgs::Trace) -> Result<N::Input, String>,
    progress: &mut dyn FnMut(u64),
) -> Verdict
where
    N::Output: Fields + msgs::Stamped,
{
    let mut tally = Tally::new(kind);
    let mut held: Option<N::Input> = None;
    let mut next = 0u64;
    for tr in steps(rec, kind) {
        if let Some(h) = &held {
            for j in next..tr.tick {
                node.step_missed(tick_of(rec, j), h);
            }
        }
        let input = match input_of(&tr) {
            Ok(i) => i,
            Err(why) => {
                tally.stop(rec, why);
                break;
            }
        };
        let Some(recorded) = output.at_tick(tr.tick) else {
            tally.stop(
                rec,
                format!("its output of tick {} is not recorded", tr.tick),
            );
            break;
        };
        let replayed = node.step(tick_of(rec, tr.tick), &input);
        tally.add([
            compare((tr.tick, rec.fields_of(topic)), topic, recorded, &replayed),
            None,
        ]);
        if tally.ticks.is_multiple_of(PROGRESS_EVERY) {
            progress(tr.tick);
        }
        held = Some(input);
        next = tr.tick + 1;
    }
    tally.verdict()
}

/// The inputs of one traced step, read from the recording in the node's
/// declared order (`runtime::Ports::INPUTS`): input i is the message of the
/// trace's i-th input tick.
trait Traced: InputPorts {
    fn gather(&self, m: &Messages, tr: &msgs::Trace) -> Result<Self::Msgs, String>;
}

macro_rules! traced_tuple {
    ($($t:ident $i:tt),+) => {
        impl<$($t: Msg + Recorded),+> Traced for ($(Port<$t>,)+) {
            fn gather(&self, m: &Messages, tr: &msgs::Trace) -> Result<Self::Msgs, String> {
                Ok(($(traced(m.series(self.$i), self.$i.topic, tr, $i)?,)+))
            }
        }
    };
}
traced_tuple!(A 0);
traced_tuple!(A 0, B 1);
traced_tuple!(A 0, B 1, C 2);
traced_tuple!(A 0, B 1, C 2, D 3);

/// Replay a node of the loop from its declared ports.
fn replay_node<N>(
    rec: &Recording,
    kind: NodeKind,
    node: &mut N,
    progress: &mut dyn FnMut(u64),
) -> Verdict
where
    N: Ports,
    N::Inputs: Traced,
    N::Output: Fields + msgs::Stamped + Recorded,
{
    let m = &rec.messages;
    replay_steps(
        rec,
        kind,
        node,
        m.series(N::OUTPUT),
        N::OUTPUT.topic,
        |tr| Ok(N::assemble(N::INPUTS.gather(m, tr)?)),
        progress,
    )
}

pub fn estimator(
    rec: &Recording,
    node: &mut estimator::Estimator,
    progress: &mut dyn FnMut(u64),
) -> Verdict {
    replay_node(rec, NodeKind::Estimator, node, progress)
}

pub fn supervisor(
    rec: &Recording,
    node: &mut supervisor::Supervisor,
    progress: &mut dyn FnMut(u64),
) -> Verdict {
    replay_node(rec, NodeKind::Supervisor, node, progress)
}

pub fn controller_abs(
    rec: &Recording,
    node: &mut controller_abs::ControllerAbs,
    progress: &mut dyn FnMut(u64),
) -> Verdict {
    replay_node(rec, NodeKind::ControllerAbs, node, progress)
}

pub fn controller_rel(
    rec: &Recording,
    node: &mut controller_rel::ControllerRel,
    progress: &mut dyn FnMut(u64),
) -> Verdict {
    replay_node(rec, NodeKind::ControllerRel, node, progress)
}

pub fn allocator(
    rec: &Recording,
    node: &mut allocator::Allocator,
    progress: &mut dyn FnMut(u64),
) -> Verdict {
    replay_node(rec, NodeKind::Allocator, node, progress)
}

/// The plant: its initial output is compared first (as "tick 0"), then at
/// every tick k the coils it applied in, sensors[k+1] and truth[k+1] out. In
/// lockstep those are coils[k]; in real time the newest it had (traced), and
/// before the loop's first answer `initial_current_a` (A, the spec's).
pub fn plant(
    rec: &Recording,
    node: &mut plant::Plant,
    initial_current_a: [f64; 8],
    progress: &mut dyn FnMut(u64),
) -> Verdict {
    let m = &rec.messages;
    let mut tally = Tally::new(NodeKind::Plant);
    let first = node.initial_output();
    let (Some(s0), Some(t0)) = (m.sensors.at_tick(0), m.truth.at_tick(0)) else {
        return tally.verdict();
    };
    tally.add([
        compare(
            (0, rec.fields_of(Topic::Sensors)),
            Topic::Sensors,
            s0,
            &first.sensors,
        ),
        compare(
            (0, rec.fields_of(Topic::Truth)),
            Topic::Truth,
            t0,
            &first.truth,
        ),
    ]);
    let initial = msgs::Coils {
        tick: msgs::INITIAL_COILS_TICK,
        current_cmd_a: initial_current_a,
        ..Default::default()
    };
    for tr in steps(rec, NodeKind::Plant) {
        let k = tr.tick;
        let coils = if tr.inputs[0] == msgs::INITIAL_COILS_TICK {
            initial
        } else {
            match traced(&m.coils, Topic::Coils, &tr, 0) {
                Ok(c) => c,
                Err(why) => {
                    tally.stop(rec, why);
                    break;
                }
            }
        };
        // The last tick's answer is never sent.
        let (Some(s), Some(t)) = (m.sensors.at_tick(k + 1), m.truth.at_tick(k + 1)) else {
            if k + 1 < rec.run.ticks {
                tally.stop(rec, format!("its output of tick {} is not recorded", k + 1));
            }
            break;
        };
        let out = node.step(tick_of(rec, k), &coils);
        tally.add([
            compare(
                (k + 1, rec.fields_of(Topic::Sensors)),
                Topic::Sensors,
                s,
                &out.sensors,
            ),
            compare(
                (k + 1, rec.fields_of(Topic::Truth)),
                Topic::Truth,
                t,
                &out.truth,
            ),
        ]);
        if k.is_multiple_of(PROGRESS_EVERY) {
            progress(k);
        }
    }
    tally.verdict()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::info::RunInfo;

    fn realtime_recording(input_order: &[(&str, &[&str])]) -> Recording {
        Recording {
            path: "rt.mcap".into(),
            run: RunInfo {
                clock: "realtime".into(),
                input_order: input_order
                    .iter()
                    .map(|(n, t)| (n.to_string(), t.iter().map(|s| s.to_string()).collect()))
                    .collect(),
                ..Default::default()
            },
            end: None,
            attachments: Default::default(),
            messages: Messages::default(),
            order: Vec::new(),
            channels: Default::default(),
            older_layouts: Default::default(),
            foreign_messages: 0,
            truncated: None,
            file_bytes: 0,
        }
    }

    /// A node whose declared read order is not the one it was recorded with
    /// is refused by name, both orders shown: its traces would feed it the
    /// wrong messages, silently.
    #[test]
    fn a_node_declared_in_another_order_than_recorded_is_refused() {
        let rec = realtime_recording(&[(
            "allocator",
            &["wrench/rel", "wrench/abs", "estimate", "supervision"],
        )]);
        let e = check(&rec, NodeKind::Allocator).unwrap_err();
        assert!(
            matches!(&e, ReplayError::InputOrder { node: "allocator", declared, .. }
                if declared == &["wrench/abs", "wrench/rel", "estimate", "supervision"]),
            "{e}"
        );
        let text = e.to_string();
        assert!(text.contains("\"wrench/rel\", \"wrench/abs\""), "{text}");

        // The declared order passes this check (and fails on the next one:
        // this recording holds no traces).
        let rec = realtime_recording(&[(
            "allocator",
            &["wrench/abs", "wrench/rel", "estimate", "supervision"],
        )]);
        assert!(matches!(
            check(&rec, NodeKind::Allocator),
            Err(ReplayError::RealTime { .. })
        ));
        // Recordings from before the order was kept are not refused for it.
        let rec = realtime_recording(&[]);
        assert!(matches!(
            check(&rec, NodeKind::Allocator),
            Err(ReplayError::RealTime { .. })
        ));
    }

    /// The order kept in a recording is the one each node declares, which
    /// is the order its process reads (and traces) its inputs.
    #[test]
    fn the_declared_read_orders_are_the_processes() {
        let order = |n: NodeKind| -> Vec<&str> { n.inputs().iter().map(|t| t.name()).collect() };
        assert_eq!(order(NodeKind::Estimator), ["sensors"]);
        assert_eq!(order(NodeKind::Supervisor), ["estimate"]);
        assert_eq!(order(NodeKind::ControllerAbs), ["supervision", "estimate"]);
        assert_eq!(order(NodeKind::ControllerRel), ["supervision", "estimate"]);
        assert_eq!(
            order(NodeKind::Allocator),
            ["wrench/abs", "wrench/rel", "estimate", "supervision"]
        );
    }
}
