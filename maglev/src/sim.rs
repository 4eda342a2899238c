//! The closed loop in one process: every node of the process graph of
//! `../shared/DESIGN.md`, wired through tick-bound mailboxes (the direct
//! transport of `runtime`) and run in lockstep by the plant's clock.
//!
//! Tick k: the estimator reads sensors[k]; the supervisor reads estimate[k];
//! both loops read estimate[k] and supervision[k] (for bumpless transfer,
//! docs/control.md); the allocator reads all of them and writes
//! coils[k]; the plant applies coils[k] during [k, k+1) and publishes
//! sensors[k+1]. The next issue runs the same nodes as threads and processes.

use allocator::{Allocator, AllocatorInput, AllocatorSpec};
use controller_abs::ControllerAbs;
use controller_rel::ControllerRel;
use estimator::{Estimator, EstimatorSpec};
use msgs::{port, Coils, Estimate, Sensors, Supervision, Truth, Wrench};
use plant::{Excitation, Plant, PlantSpec, Signal};
use runtime::{DeliveryError, LockstepClock, Mailbox, Node, Tick};
use smc::ControllerSpec;
use smc::LoopInput;
use supervisor::Supervisor;
use supervisor::SupervisorSpec;

use crate::config::Loaded;

/// Everything that was said on one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickRecord {
    pub sensors: Sensors,
    /// The true state at tick k (the plant's output of the previous step).
    pub truth: Truth,
    pub estimate: Estimate,
    pub wrench_abs: Wrench,
    pub wrench_rel: Wrench,
    pub supervision: Supervision,
    pub coils: Coils,
}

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
    sensors: Mailbox<Sensors>,
    estimate: Mailbox<Estimate>,
    wrench_abs: Mailbox<Wrench>,
    wrench_rel: Mailbox<Wrench>,
    supervision: Mailbox<Supervision>,
    coils: Mailbox<Coils>,
    truth: Truth,
}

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
            plant: PlantSpec {
                params: params.clone(),
                sensor_geometry: c.sensor_geometry.clone(),
                noise: c.sensor_noise.clone(),
                rate_hz: rate,
                substeps: c.plant.substeps,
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
        let mut sensors = Mailbox::new(port::SENSORS.name());
        sensors.publish(first.sensors)?;
        Ok(ClosedLoop {
            clock: nodes.clock,
            nodes,
            sensors,
            estimate: Mailbox::new(port::ESTIMATE.name()),
            wrench_abs: Mailbox::new(port::WRENCH_ABS.name()),
            wrench_rel: Mailbox::new(port::WRENCH_REL.name()),
            supervision: Mailbox::new(port::SUPERVISION.name()),
            coils: Mailbox::new(port::COILS.name()),
            truth: first.truth,
        })
    }

    /// Run one tick of every node, in the order of the process graph.
    #[inline]
    pub fn step(&mut self, tick: Tick) -> Result<TickRecord, DeliveryError> {
        let k = tick.index;
        let sensors = self.sensors.take(k)?;
        self.estimate
            .publish(self.nodes.estimator.step(tick, &sensors))?;
        let estimate = self.estimate.peek(k)?;
        self.supervision
            .publish(self.nodes.supervisor.step(tick, &estimate))?;
        let supervision = self.supervision.peek(k)?;
        let loop_input = LoopInput {
            estimate,
            supervision,
        };
        self.wrench_abs
            .publish(self.nodes.controller_abs.step(tick, &loop_input))?;
        self.wrench_rel
            .publish(self.nodes.controller_rel.step(tick, &loop_input))?;
        let input = AllocatorInput {
            estimate: self.estimate.take(k)?,
            abs: self.wrench_abs.take(k)?,
            rel: self.wrench_rel.take(k)?,
            supervision: self.supervision.take(k)?,
        };
        self.coils
            .publish(self.nodes.allocator.step(tick, &input))?;
        let coils = self.coils.take(k)?;
        let out = self.nodes.plant.step(tick, &coils);
        let record = TickRecord {
            sensors,
            truth: self.truth,
            estimate: input.estimate,
            wrench_abs: input.abs,
            wrench_rel: input.rel,
            supervision: input.supervision,
            coils,
        };
        self.truth = out.truth;
        self.sensors.publish(out.sensors)?;
        Ok(record)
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
