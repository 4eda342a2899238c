//! [`Ipc`], one process's iceoryx2 node: the factory of its ports, which
//! opens (or creates) every topic's publish-subscribe service and event
//! service with the settings all processes of a run agree on. The ports it
//! makes are in `publisher` and `subscriber`.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use super::error::{ice, IpcError};
use super::latency::{LatencyHandle, LatencyLogs};
use super::run_id::RunId;
use super::stamp::Stamp;
use super::wait::Wait;

/// Messages each reader may hold unread. Lockstep needs one per node reader;
/// the observer may lag behind the loop by more, and a full buffer makes the
/// publisher wait rather than drop.
pub const SUBSCRIBER_BUFFER: usize = 64;
/// Messages a node's reader keeps for it while its process is stopped: a
/// whole heartbeat timeout's worth at `rate_hz` (after that the run ends),
/// so that on waking it steps every tick it missed on that tick's own
/// messages (`Process::recv_next` reads in order), never fewer than
/// [`SUBSCRIBER_BUFFER`].
/// At most [`MAX_BACKLOG`]: above 5 kHz a stall of nearly a whole timeout
/// is caught up on its last 5000 ticks only.
pub fn backlog_depth(rate_hz: f64) -> usize {
    let ticks = crate::process::HEARTBEAT_TIMEOUT.as_secs_f64() * rate_hz;
    // A rate is bounded by the configuration's checks; a non-finite one
    // (never built) takes the floor.
    if ticks.is_finite() {
        (ticks.ceil() as usize + 1).clamp(SUBSCRIBER_BUFFER, MAX_BACKLOG)
    } else {
        SUBSCRIBER_BUFFER
    }
}

/// The deepest backlog: one heartbeat timeout at the paper's 5 kHz.
pub const MAX_BACKLOG: usize = 5001;

/// The deepest reader any service allows, whatever the run's rate, so that
/// every process (a node, the launcher, a playback, a tool attached to a
/// run) opens a topic with the same settings. Each publisher maps
/// `MAX_SUBSCRIBERS` × this many messages; only the pages used are
/// resident (a lockstep table2 run of processes, 8 s in, 2026-12-22:
/// /dev/shm 5.1 MB resident, 123 MB mapped; with 1024 before, 6.4 and
/// 149 MB).
const SERVICE_MAX_BUFFER: usize = if MAX_BACKLOG > OBSERVER_BUFFER {
    MAX_BACKLOG
} else {
    OBSERVER_BUFFER
};

/// Messages the launcher's subscribers (the observer and recorder) hold:
/// deeper than a node's, so a recorder that stalls for a flush or a VM hiccup
/// (up to 65 ms measured) at 5 kHz loses nothing in real time (200 ms).
pub const OBSERVER_BUFFER: usize = 1024;
/// Readers per topic: the nodes, the observer (or recorder), and spares for a
/// process under development attached to a run.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Heartbeats come from every process.
pub const MAX_HEARTBEAT_PUBLISHERS: usize = 8;

/// Lockstep or real time, as the transport sees it: whether a full reader
/// buffer makes the publisher wait or drops the message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Wait until the reader has room: nothing is ever lost.
    Wait,
    /// Drop the message for a reader whose buffer is full, and count it.
    DropAndCount,
}

/// One process's iceoryx2 node: the factory of its ports.
pub struct Ipc {
    node: Node<ipc::Service>,
    pub(super) run: RunId,
    pub(super) wait: Wait,
    pub(super) stop: Arc<AtomicBool>,
    /// Set: every reader logs each message's latency, send to receive.
    latency: Option<LatencyLogs>,
    /// What a publisher does when a reader's buffer is full.
    pub(super) delivery: Delivery,
    /// Messages dropped for full readers, over all this process's publishers.
    pub(super) overflows: Arc<AtomicU64>,
    /// Messages a node's reader holds ([`backlog_depth`] at the run's rate).
    pub(super) backlog: usize,
}

impl Ipc {
    /// `name` names the process in iceoryx2's node list. `stop` is raised by
    /// whoever decides the process must end (stdin closed, a signal); every
    /// wait and every blocked send gives up when it is set.
    pub fn new(
        run: &RunId,
        name: &str,
        wait: Wait,
        stop: Arc<AtomicBool>,
    ) -> Result<Ipc, IpcError> {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
        let config = run.node_config()?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(ice("node name"))?)
            .config(&config)
            // Our own handler decides what a signal means (see `process`).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ice(format!("creating node {name}")))?;
        Ok(Ipc {
            node,
            run: run.clone(),
            wait,
            stop,
            latency: None,
            delivery: Delivery::Wait,
            overflows: Arc::default(),
            backlog: SUBSCRIBER_BUFFER,
        })
    }

    /// The run's loop rate: a node's readers hold a heartbeat timeout of
    /// ticks ([`backlog_depth`]). Every process of a run, and whoever
    /// creates its services, sets the same.
    pub fn set_rate(&mut self, rate_hz: f64) {
        self.backlog = backlog_depth(rate_hz);
    }

    /// Messages a node's reader holds.
    pub fn backlog(&self) -> usize {
        self.backlog
    }

    /// Messages any reader of this process's services may hold: the
    /// launcher's observer and recorder hold this many, so that they lose
    /// nothing of a node's catching up after a stall either.
    pub fn max_buffer(&self) -> usize {
        self.backlog.max(OBSERVER_BUFFER)
    }

    /// Lockstep waits for a full reader; real time drops and counts.
    pub fn set_delivery(&mut self, delivery: Delivery) {
        self.delivery = delivery;
    }

    /// Messages this process's publishers dropped for full readers.
    pub fn overflows(&self) -> u64 {
        self.overflows.load(Ordering::Relaxed)
    }

    /// Log the latency of every message every reader created from now on receives.
    pub fn measure_latency(&mut self) {
        self.latency.get_or_insert_with(Default::default);
    }

    /// A log of its own (for example the plant's sensors-to-coils time), if
    /// latency is measured.
    pub fn latency_log(&self, name: &str) -> Option<LatencyHandle> {
        let logs = self.latency.as_ref()?;
        Some(LatencyHandle::add(logs, name))
    }

    /// Every latency log of this process.
    pub fn latency_logs(&self) -> Option<&LatencyLogs> {
        self.latency.as_ref()
    }

    pub fn wait_strategy(&self) -> Wait {
        self.wait
    }

    pub fn run_id(&self) -> &RunId {
        &self.run
    }

    pub fn stop_flag(&self) -> &Arc<AtomicBool> {
        &self.stop
    }

    /// The publish-subscribe service of `topic` (`lossy`: a full reader loses
    /// its oldest message instead of holding the publisher up).
    pub(super) fn pubsub<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        topic: &'static str,
        lossy: bool,
    ) -> Result<publish_subscribe::PortFactory<ipc::Service, T, Stamp>, IpcError> {
        let name = self.run.service_name(topic)?;
        // Every process opens or creates each service with the same settings
        // (they must agree, or the open fails).
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .user_header::<Stamp>()
            .enable_safe_overflow(lossy)
            .subscriber_max_buffer_size(SERVICE_MAX_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(MAX_HEARTBEAT_PUBLISHERS)
            .max_nodes(16)
            .open_or_create()
            .map_err(ice(format!("service {topic}")))
    }

    /// The event service of `topic`, which its publishers notify.
    pub(super) fn event(
        &self,
        topic: &'static str,
    ) -> Result<event::PortFactory<ipc::Service>, IpcError> {
        let name = self.run.service_name(topic)?;
        self.node
            .service_builder(&name)
            .event()
            .max_listeners(MAX_SUBSCRIBERS)
            .max_notifiers(MAX_HEARTBEAT_PUBLISHERS)
            .max_nodes(16)
            .open_or_create()
            .map_err(ice(format!("event service {topic}")))
    }
}
