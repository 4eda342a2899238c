//! The playback's publishers: one per topic it sends on, each made from
//! the topic's port (`msgs::port`) as the live nodes make theirs.

use std::collections::BTreeMap;

use msgs::{port, Coils, Estimate, Health, Heartbeat, Sensors, Supervision, Topic, Truth, Wrench};
use runtime::ipc::{Ipc, IpcError, LossyOut, Message, Out};

use crate::reader::{Messages, Series};

/// One publisher per topic with something to send.
#[derive(Default)]
pub(super) struct Ports {
    sensors: Option<Out<Sensors>>,
    truth: Option<Out<Truth>>,
    estimate: Option<Out<Estimate>>,
    wrench_abs: Option<Out<Wrench>>,
    wrench_rel: Option<Out<Wrench>>,
    supervision: Option<Out<Supervision>>,
    coils: Option<Out<Coils>>,
    heartbeat: Option<LossyOut<Heartbeat>>,
    health: Option<LossyOut<Health>>,
}

impl Ports {
    pub(super) fn open(ipc: &Ipc, topics: &[Topic]) -> Result<Ports, IpcError> {
        let mut p = Ports::default();
        for &t in topics {
            match t {
                Topic::Sensors => p.sensors = Some(ipc.publisher(port::SENSORS)?),
                Topic::Truth => p.truth = Some(ipc.publisher(port::TRUTH)?),
                Topic::Estimate => p.estimate = Some(ipc.publisher(port::ESTIMATE)?),
                Topic::WrenchAbs => p.wrench_abs = Some(ipc.publisher(port::WRENCH_ABS)?),
                Topic::WrenchRel => p.wrench_rel = Some(ipc.publisher(port::WRENCH_REL)?),
                Topic::Supervision => p.supervision = Some(ipc.publisher(port::SUPERVISION)?),
                Topic::Coils => p.coils = Some(ipc.publisher(port::COILS)?),
                Topic::Heartbeat => p.heartbeat = Some(ipc.lossy_publisher(port::HEARTBEAT)?),
                Topic::Health => p.health = Some(ipc.lossy_publisher(port::HEALTH)?),
                Topic::Trace => {}
            }
        }
        Ok(p)
    }

    pub(super) fn send(&mut self, m: &Messages, topic: Topic, i: usize) -> Result<(), IpcError> {
        match topic {
            Topic::Sensors => send(&mut self.sensors, &m.sensors, i),
            Topic::Truth => send(&mut self.truth, &m.truth, i),
            Topic::Estimate => send(&mut self.estimate, &m.estimate, i),
            Topic::WrenchAbs => send(&mut self.wrench_abs, &m.wrench_abs, i),
            Topic::WrenchRel => send(&mut self.wrench_rel, &m.wrench_rel, i),
            Topic::Supervision => send(&mut self.supervision, &m.supervision, i),
            Topic::Coils => send(&mut self.coils, &m.coils, i),
            Topic::Heartbeat => send_lossy(&mut self.heartbeat, &m.heartbeat, i),
            Topic::Health => send_lossy(&mut self.health, &m.health, i),
            Topic::Trace => Ok(()),
        }
    }

    /// Messages a full reader lost, per per-tick topic published.
    pub(super) fn overflows(&self) -> BTreeMap<Topic, u64> {
        let mut out = BTreeMap::new();
        let mut put = |t: Topic, n: Option<u64>| {
            if let Some(n) = n {
                out.insert(t, n);
            }
        };
        put(Topic::Sensors, self.sensors.as_ref().map(Out::overflows));
        put(Topic::Truth, self.truth.as_ref().map(Out::overflows));
        put(Topic::Estimate, self.estimate.as_ref().map(Out::overflows));
        put(
            Topic::WrenchAbs,
            self.wrench_abs.as_ref().map(Out::overflows),
        );
        put(
            Topic::WrenchRel,
            self.wrench_rel.as_ref().map(Out::overflows),
        );
        put(
            Topic::Supervision,
            self.supervision.as_ref().map(Out::overflows),
        );
        put(Topic::Coils, self.coils.as_ref().map(Out::overflows));
        out
    }
}

// A port is missing only for a topic the plan never sends on: nothing to do.
fn send<T: Message + Copy + std::fmt::Debug + 'static>(
    out: &mut Option<Out<T>>,
    s: &Series<T>,
    i: usize,
) -> Result<(), IpcError> {
    match (out, s.entries.get(i)) {
        (Some(out), Some(e)) => out.send(e.msg).map(|_| ()),
        _ => Ok(()),
    }
}

fn send_lossy<T: Message + Copy + std::fmt::Debug + 'static>(
    out: &mut Option<LossyOut<T>>,
    s: &Series<T>,
    i: usize,
) -> Result<(), IpcError> {
    match (out, s.entries.get(i)) {
        (Some(out), Some(e)) => out.send(e.msg),
        _ => Ok(()),
    }
}
