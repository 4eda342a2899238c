//! The closed loop in one process: every node of the process graph of
//! `../shared/DESIGN.md`, wired through tick-bound mailboxes (the direct
//! transport of `runtime`) and run in lockstep by the plant's clock.
//!
//! Tick k: the estimator reads sensors[k]; the supervisor reads estimate[k];
//! both loops read estimate[k] and supervision[k] (for bumpless transfer,
//! docs/control.md); the allocator reads all of them and writes
//! coils[k]; the plant applies coils[k] during [k, k+1) and publishes
//! sensors[k+1]. Each node reads and writes the mailboxes of its declared
//! ports (`runtime::Ports`, in its crate), in the order of `STAGES`, which a
//! test checks against those declarations.

use allocator::{Allocator, AllocatorSpec};
use controller_abs::ControllerAbs;
use controller_rel::ControllerRel;
use estimator::{Estimator, EstimatorSpec};
use std::convert::Infallible;

use msgs::per_topic::{Holds, LoopMessage, Make, PerTopic, Plain, TopicMessage};
use msgs::{Port, Topic};
use plant::{Excitation, Plant, PlantSpec, Signal};
use runtime::ports::{InputPorts, Msg};
use runtime::{DeliveryError, LockstepClock, Mailbox, Node, Ports, Tick};
use smc::ControllerSpec;
use supervisor::Supervisor;
use supervisor::SupervisorSpec;

use crate::config::Loaded;

mod stalls;
use stalls::{Backlog, StallTick, Stalls, TakeTickOrLast};

/// Everything that was said on one tick: one message per loop topic.
pub type TickRecord = PerTopic<Plain>;

/// Run options that are not part of the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    pub control_on: bool,
    pub seed: u64,
}

/// How the nodes talk: DESIGN.md's transports. Never a change to a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Transport {
    /// Direct calls in one thread, tick-bound mailboxes (`ClosedLoop`).
    #[default]
    InProcess,
    /// One thread per node on crossbeam channels (`threads::run_threads`).
    Threads,
    /// One process per node on iceoryx2 (`processes::run_processes`).
    Processes {
        wait: runtime::ipc::Wait,
        clock: runtime::process::Clock,
    },
}

impl Transport {
    /// The name the summary JSON uses.
    pub fn name(self) -> &'static str {
        match self {
            Transport::InProcess => "in-process",
            Transport::Threads => "threads",
            Transport::Processes { .. } => "processes",
        }
    }
}

/// The six nodes of the process graph, built from one configuration; every
/// transport runs these same nodes.
pub struct Nodes {
    pub clock: LockstepClock,
    pub plant: Plant,
    pub estimator: Estimator,
    pub controller_abs: ControllerAbs,
    pub controller_rel: ControllerRel,
    pub supervisor: Supervisor,
    pub allocator: Allocator,
}

/// The six nodes and their mailboxes.
pub struct ClosedLoop {
    pub clock: LockstepClock,
    nodes: Nodes,
    bus: Bus,
    /// The scenario's process faults (`stalls.rs`), if it has any.
    stalls: Option<Box<Stalls>>,
}

/// A tick-bound mailbox per topic.
struct Mailboxes;

impl Holds for Mailboxes {
    type Of<T: TopicMessage> = Mailbox<T>;
}

/// One tick-bound mailbox per topic of the loop: the one-thread transport.
/// A node's declared ports ([`Ports`]) find their mailboxes here; the
/// truth's carries the plant's true state from one step to the next tick.
type Bus = PerTopic<Mailboxes>;

/// The bus's empty mailboxes, each named by its topic.
struct EmptyMailboxes;

impl<T: LoopMessage> Make<Mailboxes, T> for EmptyMailboxes {
    type Error = Infallible;
    fn make(&mut self, port: Port<T>) -> Result<Mailbox<T>, Infallible> {
        Ok(Mailbox::new(port.name()))
    }
}

/// Tick k's message of every topic, taken off the bus: the tick's record.
struct TakeTick<'a> {
    bus: &'a mut Bus,
    k: u64,
}

impl<T: LoopMessage> Make<Plain, T> for TakeTick<'_> {
    type Error = DeliveryError;
    #[inline]
    fn make(&mut self, port: Port<T>) -> Result<T, DeliveryError> {
        self.bus.get_mut(port).take(self.k)
    }
}

/// A node's inputs of tick k, read from the bus in its declared order.
trait FromBus: InputPorts {
    fn peek(&self, bus: &mut Bus, k: u64) -> Result<Self::Msgs, DeliveryError>;
    /// The same, a `silent` topic's message taken from `last` (`stalls.rs`).
    fn peek_or_last(
        &self,
        bus: &mut Bus,
        k: u64,
        silent: &[Topic],
        last: Option<&TickRecord>,
    ) -> Result<Self::Msgs, DeliveryError>;
    /// The input its process waits for.
    fn first_topic(&self) -> Topic;
    /// The same inputs as a tick's record holds them.
    fn read_record(&self, record: &TickRecord) -> Self::Msgs;
}

macro_rules! from_bus {
    ($($t:ident $i:tt),+) => {
        impl<$($t: Msg + LoopMessage),+> FromBus for ($(Port<$t>,)+) {
            #[inline]
            fn peek(&self, bus: &mut Bus, k: u64) -> Result<Self::Msgs, DeliveryError> {
                Ok(($(bus.get(self.$i).peek(k)?,)+))
            }
            fn peek_or_last(
                &self,
                bus: &mut Bus,
                k: u64,
                silent: &[Topic],
                last: Option<&TickRecord>,
            ) -> Result<Self::Msgs, DeliveryError> {
                Ok(($(stalls::or_last(bus, self.$i, k, silent, last)?,)+))
            }
            fn first_topic(&self) -> Topic {
                self.0.topic
            }
            fn read_record(&self, record: &TickRecord) -> Self::Msgs {
                ($(*record.get(self.$i),)+)
            }
        }
    };
}
from_bus!(A 0);
from_bus!(A 0, B 1);
from_bus!(A 0, B 1, C 2);
from_bus!(A 0, B 1, C 2, D 3);

/// Step one node of the loop on its declared inputs of tick k and publish its
/// output on its declared port.
#[inline]
fn step_node<N>(node: &mut N, bus: &mut Bus, tick: Tick) -> Result<(), DeliveryError>
where
    N: Ports,
    N::Inputs: FromBus,
    N::Output: LoopMessage,
{
    let input = N::assemble(N::INPUTS.peek(bus, tick.index)?);
    let out = node.step(tick, &input);
    bus.get_mut(N::OUTPUT).publish(out)
}

/// The nodes that one tick steps before the plant, in the order they step:
/// each one's inputs are the outputs of those before it (checked against the
/// declared ports by a test).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Estimator,
    Supervisor,
    ControllerAbs,
    ControllerRel,
    Allocator,
}

impl Stage {
    /// The stage's process, as `msgs::PROCESSES` names it.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Estimator => Estimator::NAME,
            Stage::Supervisor => Supervisor::NAME,
            Stage::ControllerAbs => ControllerAbs::NAME,
            Stage::ControllerRel => ControllerRel::NAME,
            Stage::Allocator => Allocator::NAME,
        }
    }

    /// The stage's node's declared input topics and output topic.
    pub fn ports(self) -> (Vec<Topic>, Topic) {
        fn of<N: Ports>() -> (Vec<Topic>, Topic) {
            (N::INPUTS.topics(), N::OUTPUT.topic)
        }
        match self {
            Stage::Estimator => of::<Estimator>(),
            Stage::Supervisor => of::<Supervisor>(),
            Stage::ControllerAbs => of::<ControllerAbs>(),
            Stage::ControllerRel => of::<ControllerRel>(),
            Stage::Allocator => of::<Allocator>(),
        }
    }
}

pub const STAGES: [Stage; 5] = [
    Stage::Estimator,
    Stage::Supervisor,
    Stage::ControllerAbs,
    Stage::ControllerRel,
    Stage::Allocator,
];

fn signal(components: &[plant::Component]) -> Signal {
    Signal {
        components: components.to_vec(),
    }
}

/// What every node is built from: plain, serialisable data. The processes
/// transport sends each node's spec to its process as JSON (exact float
/// round-trip), so every transport builds its nodes from the same values with
/// the same code; recordings carry them, so a replay builds them again.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NodeSpecs {
    pub clock: LockstepClock,
    pub plant: PlantSpec,
    pub estimator: EstimatorSpec,
    /// Both loops are built from the same spec.
    pub controller: ControllerSpec,
    pub supervisor: SupervisorSpec,
    pub allocator: AllocatorSpec,
}

impl NodeSpecs {
    pub fn new(cfg: &Loaded, opts: RunOptions) -> anyhow::Result<NodeSpecs> {
        let c = &cfg.config;
        let s = &cfg.scenario;
        let rate = c.control.rate_hz;
        let b = &s.base;
        let d = &s.disturbance;
        let params = c.clone().params_file();
        let allocator = AllocatorSpec {
            params: params.clone(),
            allocator: c.allocator.clone(),
        };
        // On the ground the run starts levitated: the bias already flows.
        let initial_current_a = if opts.control_on {
            allocator
                .build()
                .map_err(anyhow::Error::msg)?
                .bias_currents_a()
        } else {
            [0.0; model::N_COILS]
        };
        Ok(NodeSpecs {
            clock: LockstepClock::new(rate, s.duration_s),
            // The plant alone is built as it is, not as it was designed.
            plant: PlantSpec {
                params: cfg.truth.clone().params_file(),
                sensor_geometry: cfg.truth.sensor_geometry.clone(),
                noise: cfg.truth.sensor_noise.clone(),
                rate_hz: rate,
                substeps: c.plant.substeps,
                compute_latency_ticks: c.plant.compute_latency_ticks,
                coil_drive: c.plant.coil_drive.clone(),
                excitation: Excitation {
                    base: [
                        signal(&b.x),
                        signal(&b.y),
                        signal(&b.z),
                        signal(&b.rx),
                        signal(&b.ry),
                        signal(&b.rz),
                    ],
                    force: [signal(&d.x), signal(&d.y), signal(&d.z)],
                    ramp_s: s.ramp_s,
                },
                initial_rel_pose: s.initial_rel_pose_mm_mrad.map(|v| v * 1e-3),
                initial_current_a,
                seed: opts.seed,
                noise_on: s.noise,
                faults: s.faults.clone(),
            },
            estimator: EstimatorSpec {
                estimator: c.estimator.clone(),
                sensor_geometry: c.sensor_geometry.clone(),
                // v2's Kalman filter takes its noise model from the sensors'.
                sensor_noise: {
                    let n = &c.sensor_noise;
                    estimator::EstimatorNoise {
                        accel_noise_density_ug_per_rthz: n.accel_noise_density_ug_per_rthz,
                        accel_bias_sigma_ug: n.accel_bias_sigma_ug,
                        accel_lsb_ug: n.accel_lsb_ug,
                        platform_accel_range_g: n.platform_accel_range_g,
                        base_accel_range_g: n.base_accel_range_g,
                        psd_noise_sigma_um: n.psd_noise_sigma_um,
                        psd_lsb_um: n.psd_lsb_um,
                    }
                },
                rate_hz: rate,
                gravity_m_per_s2: cfg.params.gravity_m_per_s2,
                psd_range_m: c.sensor_noise.psd_range_mm * 1e-3,
                sensors_noisy: s.noise,
            },
            controller: ControllerSpec {
                params: params.clone(),
                control: c.control,
            },
            supervisor: SupervisorSpec {
                params,
                supervisor: c.supervisor.clone(),
                control_on: opts.control_on,
                rate_hz: rate,
            },
            allocator,
        })
    }
}

impl Nodes {
    /// Build every node from a loaded configuration.
    pub fn new(cfg: &Loaded, opts: RunOptions) -> anyhow::Result<Nodes> {
        Self::from_specs(&NodeSpecs::new(cfg, opts)?)
    }

    pub fn from_specs(specs: &NodeSpecs) -> anyhow::Result<Nodes> {
        let e = anyhow::Error::msg;
        Ok(Nodes {
            clock: specs.clock,
            plant: specs.plant.build().map_err(e)?,
            estimator: specs.estimator.build().map_err(e)?,
            controller_abs: ControllerAbs::from_spec(&specs.controller).map_err(e)?,
            controller_rel: ControllerRel::from_spec(&specs.controller).map_err(e)?,
            supervisor: specs.supervisor.build().map_err(e)?,
            allocator: specs.allocator.build().map_err(e)?,
        })
    }
}

impl ClosedLoop {
    /// Build every node from a loaded configuration.
    pub fn new(cfg: &Loaded, opts: RunOptions) -> anyhow::Result<ClosedLoop> {
        let mut nodes = Nodes::new(cfg, opts)?;
        let first = nodes.plant.initial_output();
        let mut bus = Bus::make(&mut EmptyMailboxes);
        bus.sensors.publish(first.sensors)?;
        bus.truth.publish(first.truth)?;
        Ok(ClosedLoop {
            clock: nodes.clock,
            nodes,
            bus,
            stalls: Stalls::new(&cfg.scenario.faults, cfg.config.control.rate_hz).map(Box::new),
        })
    }

    /// Run one tick of every node, in the order of the process graph.
    #[inline]
    pub fn step(&mut self, tick: Tick) -> Result<TickRecord, DeliveryError> {
        if self.stalls.is_some() {
            return self.step_with_stalls(tick);
        }
        let k = tick.index;
        let (n, bus) = (&mut self.nodes, &mut self.bus);
        for stage in STAGES {
            match stage {
                Stage::Estimator => step_node(&mut n.estimator, bus, tick)?,
                Stage::Supervisor => step_node(&mut n.supervisor, bus, tick)?,
                Stage::ControllerAbs => step_node(&mut n.controller_abs, bus, tick)?,
                Stage::ControllerRel => step_node(&mut n.controller_rel, bus, tick)?,
                Stage::Allocator => step_node(&mut n.allocator, bus, tick)?,
            }
        }
        // Returned as made, not unwrapped and wrapped again: two fewer
        // copies of the whole record per tick.
        let record = TickRecord::try_make(&mut TakeTick { bus, k });
        if let Ok(r) = &record {
            let out = n.plant.step(tick, &r.coils);
            bus.sensors.publish(out.sensors)?;
            bus.truth.publish(out.truth)?;
        }
        record
    }

    /// One tick of a loop with process faults (`stalls.rs`).
    fn step_with_stalls(&mut self, tick: Tick) -> Result<TickRecord, DeliveryError> {
        let k = tick.index;
        let (n, bus, clock) = (&mut self.nodes, &mut self.bus, &self.clock);
        let Some(st) = self.stalls.as_deref_mut() else {
            unreachable!("step_with_stalls is called with stalls")
        };
        st.silent.clear();
        if stalls::is_lost(&st.lost, Topic::Sensors, k) {
            // The plant published them at the end of the last tick; they
            // never arrive.
            bus.sensors.take(k)?;
            st.silent.push(Topic::Sensors);
        }
        let stopped = st.stopped_at(k)?;
        let last = st.last.as_ref();
        let mut t = StallTick {
            bus: &mut *bus,
            clock,
            tick,
            silent: &mut st.silent,
            last,
            backlog: Backlog {
                records: &mut st.backlog,
                start: st.backlog_start,
            },
            lost: &st.lost,
        };
        for (i, stage) in STAGES.into_iter().enumerate() {
            let (stopped, misses) = (stopped[i], &mut st.misses[i + 1]);
            match stage {
                Stage::Estimator => t.step(&mut n.estimator, &mut st.estimator, stopped, misses)?,
                Stage::Supervisor => {
                    t.step(&mut n.supervisor, &mut st.supervisor, stopped, misses)?
                }
                Stage::ControllerAbs => t.step(
                    &mut n.controller_abs,
                    &mut st.controller_abs,
                    stopped,
                    misses,
                )?,
                Stage::ControllerRel => t.step(
                    &mut n.controller_rel,
                    &mut st.controller_rel,
                    stopped,
                    misses,
                )?,
                Stage::Allocator => t.step(&mut n.allocator, &mut st.allocator, stopped, misses)?,
            }
        }
        let record = TickRecord::try_make(&mut TakeTickOrLast {
            bus,
            k,
            silent: &st.silent,
            last,
        })?;
        if st.silent.contains(&Topic::Coils) {
            st.misses[0] += 1;
        }
        let out = n.plant.step(tick, &record.coils);
        bus.sensors.publish(out.sensors)?;
        bus.truth.publish(out.truth)?;
        st.keep(k, record);
        Ok(record)
    }

    /// A loop with process faults: each process's deadline misses, as a
    /// real-time run of processes counts them (`stalls.rs`).
    pub fn stall_misses(&self) -> Option<Vec<(&'static str, u64)>> {
        let st = self.stalls.as_deref()?;
        Some(msgs::PROCESSES.iter().copied().zip(st.misses).collect())
    }

    /// Run every tick, handing each record to `observe`.
    pub fn run(&mut self, mut observe: impl FnMut(&TickRecord)) -> Result<(), DeliveryError> {
        let clock = self.clock;
        for tick in clock.iter() {
            let rec = self.step(tick)?;
            observe(&rec);
        }
        Ok(())
    }

    pub fn plant(&self) -> &Plant {
        &self.nodes.plant
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-thread order agrees with the declared ports: each stage reads
    /// only what the plant (sensors) or an earlier stage published this tick,
    /// each topic has one writer, and the last stage writes the coils the
    /// plant reads.
    #[test]
    fn every_stage_reads_only_what_was_published_before_it() {
        let mut published = vec![Topic::Sensors];
        for stage in STAGES {
            let (inputs, output) = stage.ports();
            for t in inputs {
                assert!(
                    published.contains(&t),
                    "{stage:?} reads {t} before it is published"
                );
            }
            assert!(!published.contains(&output), "{output} has two writers");
            published.push(output);
        }
        assert_eq!(published.last(), Some(&Topic::Coils));
    }

    /// The stall path counts misses by `msgs::PROCESSES` index, stage i at
    /// i + 1 (the plant is 0).
    #[test]
    fn the_stages_are_the_processes_after_the_plant() {
        let names: Vec<&str> = STAGES.iter().map(|s| s.name()).collect();
        assert_eq!(names, msgs::PROCESSES[1..]);
    }

    fn table2_with(sets: &[&str]) -> Loaded {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Loaded::load(
            &crate::config::Source::paper(),
            &crate::config::Source::scenario("table2").unwrap(),
            &sets,
        )
        .unwrap()
    }

    /// A frozen supervisor (`stalls.rs`): the estimator goes on; the
    /// supervisor and every node waiting on it publish nothing, so the
    /// tick's record holds their last messages and the plant acts on held
    /// coils; on waking they step the present again. Before the freeze the
    /// loop is the plain path's, bit for bit.
    #[test]
    fn a_frozen_process_stops_its_consumers_and_its_last_messages_are_held() {
        let rate = 5000;
        let cfg = table2_with(&["duration_s=0.2", "analysis_window_s=[0.0, 0.2]"]);
        let frozen = table2_with(&[
            "duration_s=0.2",
            "analysis_window_s=[0.0, 0.2]",
            "fault=process[supervisor]:freeze@0.1..0.102",
        ]);
        let opts = RunOptions {
            control_on: true,
            seed: 3,
        };
        let mut plain = ClosedLoop::new(&cfg, opts).unwrap();
        let mut faulted = ClosedLoop::new(&frozen, opts).unwrap();
        assert!(plain.stalls.is_none() && faulted.stalls.is_some());
        let (start, end) = (rate / 10, rate / 10 + 10);
        for tick in plain.clock.iter() {
            let a = plain.step(tick).unwrap();
            let b = faulted.step(tick).unwrap();
            let k = tick.index;
            if k < start {
                assert_eq!(a, b, "tick {k}");
                continue;
            }
            assert_eq!(b.estimate.tick, k, "the estimator goes on");
            let held = (start..end).contains(&k);
            let expect = if held { start - 1 } else { k };
            for (topic, stamp) in [
                ("supervision", b.supervision.tick),
                ("wrench_abs", b.wrench_abs.tick),
                ("wrench_rel", b.wrench_rel.tick),
                ("coils", b.coils.tick),
            ] {
                assert_eq!(stamp, expect, "{topic} at tick {k}");
            }
        }
        let misses = faulted.stall_misses().unwrap();
        assert_eq!(
            misses,
            vec![
                ("plant", 10),
                ("estimator", 0),
                ("supervisor", 10),
                ("controller-abs", 10),
                ("controller-rel", 10),
                ("allocator", 10),
            ]
        );
    }

    /// A 0.2 s table2 loop with `fault`, and the same nodes built fresh, to
    /// be fed by hand what the loop's records say.
    fn faulted_and_fresh(fault: &str) -> (ClosedLoop, Nodes) {
        let cfg = table2_with(&[
            "duration_s=0.2",
            "analysis_window_s=[0.0, 0.2]",
            &format!("fault={fault}"),
        ]);
        let opts = RunOptions {
            control_on: true,
            seed: 3,
        };
        (
            ClosedLoop::new(&cfg, opts).unwrap(),
            Nodes::new(&cfg, opts).unwrap(),
        )
    }

    /// Woken, a node steps the ticks it missed on their own messages and
    /// publishes them for the nodes that waited on it, which do the same:
    /// the estimator, the supervisor and the absolute loop end exactly
    /// where a chain that never stopped, fed the same sensors, would be.
    /// (On the held input, the absolute loop never saw the motion of the
    /// stall: capture-release cycles on table2, docs/faults.md.)
    #[test]
    fn a_woken_chain_catches_up_on_its_backlog_as_if_it_had_never_stopped() {
        let (mut faulted, mut fresh) = faulted_and_fresh("process[estimator]:freeze@0.1..0.12");
        let (start, end) = (500, 600);
        for tick in faulted.clock.iter() {
            let r = faulted.step(tick).unwrap();
            let estimate = fresh
                .estimator
                .step(tick, &Estimator::assemble((r.sensors,)));
            let supervision = fresh
                .supervisor
                .step(tick, &Supervisor::assemble((estimate,)));
            let wrench_abs = fresh
                .controller_abs
                .step(tick, &ControllerAbs::assemble((supervision, estimate)));
            let k = tick.index;
            if (start..end).contains(&k) {
                assert_eq!(r.estimate.tick, start - 1, "held at {k}");
                continue;
            }
            assert_eq!(r.estimate, estimate, "estimate at tick {k}");
            assert_eq!(r.supervision, supervision, "supervision at tick {k}");
            assert_eq!(r.wrench_abs, wrench_abs, "wrench_abs at tick {k}");
        }
    }

    /// Lost: the estimates of ticks 500–509 are made but never arrive. The
    /// estimator goes on as ever; its readers read the last one that came,
    /// the nodes that wait on it wait (deadline misses), and on the next
    /// estimate they step the lost ticks on held inputs: none is in the
    /// backlog.
    #[test]
    fn a_lost_message_is_held_for_its_readers_and_left_out_of_the_backlog() {
        let (mut faulted, mut fresh) = faulted_and_fresh("message[estimate]:lost@0.1..0.102");
        let (start, end) = (500, 510);
        for tick in faulted.clock.iter() {
            let r = faulted.step(tick).unwrap();
            let estimate = fresh
                .estimator
                .step(tick, &Estimator::assemble((r.sensors,)));
            let k = tick.index;
            if (start..end).contains(&k) {
                assert_eq!(r.estimate.tick, start - 1, "estimate held at {k}");
                assert_eq!(r.coils.tick, start - 1, "coils held at {k}");
                continue;
            }
            assert_eq!(r.estimate, estimate, "the estimator goes on: tick {k}");
            assert_eq!(r.coils.tick, k, "coils at tick {k}");
        }
        assert_eq!(
            faulted.stall_misses().unwrap(),
            vec![
                ("plant", 10),
                ("estimator", 0),
                ("supervisor", 10),
                ("controller-abs", 10),
                ("controller-rel", 10),
                ("allocator", 10),
            ]
        );
    }

    /// Coils lost for 10 ms leave the amplifiers on the last command that
    /// came, and the plant says so (`Sensors::coils_tick`): the allocator's
    /// coil check, which takes the currents against the commands that
    /// acted, finds no coil faulty. (Checked against the newest command
    /// written, as before the acknowledgement, it found all eight.)
    #[test]
    fn lost_coils_are_not_taken_for_failed_coils() {
        // Past the start-up, once the coils swing with the isolation.
        let cfg = table2_with(&[
            "duration_s=2.1",
            "analysis_window_s=[0.0, 2.1]",
            "fault=message[coils]:lost@2..2.01",
        ]);
        let opts = RunOptions {
            control_on: true,
            seed: 3,
        };
        let mut faulted = ClosedLoop::new(&cfg, opts).unwrap();
        let (start, end) = (10_000, 10_050);
        let mut held_acks = 0;
        for tick in faulted.clock.iter() {
            let r = faulted.step(tick).unwrap();
            let k = tick.index;
            assert_eq!(r.coils.failed_coils, 0, "a coil found faulty at tick {k}");
            if (start + 2..end).contains(&k) {
                assert!(
                    r.sensors.coils_tick < start,
                    "tick {k}: {}",
                    r.sensors.coils_tick
                );
                held_acks += 1;
            } else if k > end + 2 {
                assert!(
                    r.sensors.coils_tick + 3 > k,
                    "tick {k}: {}",
                    r.sensors.coils_tick
                );
            }
        }
        assert_eq!(held_acks, 48);
    }

    /// Killed: the run ends once the process has been silent past the
    /// heartbeat timeout (1 s), naming it.
    #[test]
    fn a_killed_process_ends_the_run_after_the_heartbeat_timeout() {
        let cfg = table2_with(&[
            "duration_s=2",
            "analysis_window_s=[0.0, 2.0]",
            "fault=process[controller-rel]:kill@0.5",
        ]);
        let mut l = ClosedLoop::new(
            &cfg,
            RunOptions {
                control_on: true,
                seed: 1,
            },
        )
        .unwrap();
        let mut last = 0;
        let e = l.run(|r| last = r.truth.tick).unwrap_err();
        assert_eq!(
            e,
            DeliveryError::Silent {
                process: "controller-rel",
                since: 2500,
                tick: 7501
            }
        );
        assert_eq!(last, 7500);
        assert!(
            e.to_string().contains("no heartbeat from controller-rel"),
            "{e}"
        );
    }
}
