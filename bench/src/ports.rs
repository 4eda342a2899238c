//! One process's bare iceoryx2 ports: a publisher and its notifier on the
//! topic it sends, a [`Receiver`] (the runtime's subscriber and wait, with
//! no stamp, tick check or latency log) on the topic it reads.

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use runtime::ipc::{IpcError, Receiver, RunId, Wait, HOUSEKEEPING_PERIOD};

use crate::payload::Payload;

/// Messages each subscriber may hold; one is ever in flight.
const BUFFER: usize = 4;

/// Why a wait ended without a message.
pub enum Halt {
    /// Asked to stop (peer): not an error.
    Stop,
    Fail(String),
}

impl From<String> for Halt {
    fn from(e: String) -> Halt {
        Halt::Fail(e)
    }
}

impl From<IpcError> for Halt {
    fn from(e: IpcError) -> Halt {
        Halt::Fail(e.to_string())
    }
}

pub fn ice<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> String + '_ {
    move |e| format!("iceoryx2: {what}: {e:?}")
}

/// One process's iceoryx2 node and ports.
pub struct Ports {
    publisher: Publisher<ipc::Service, Payload, ()>,
    notifier: Notifier<ipc::Service>,
    rx: Receiver<Payload, ()>,
    // Declared last so it is dropped after the ports.
    _node: Node<ipc::Service>,
}

impl Ports {
    /// The node `name` of run `run`, publishing on `send` and reading
    /// `recv`, waiting by `wait`.
    pub fn open(
        run: &RunId,
        name: &str,
        wait: Wait,
        send: &'static str,
        recv: &'static str,
    ) -> Result<Ports, String> {
        let config = run.node_config().map_err(|e| e.to_string())?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(ice("node name"))?)
            .config(&config)
            // SIGINT/SIGTERM are ours (`install_signal_handlers`).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ice("creating the node"))?;
        let pubsub = |topic: &str| {
            let name = run.service_name(topic).map_err(|e| e.to_string())?;
            // Both processes open or create each service with these settings.
            node.service_builder(&name)
                .publish_subscribe::<Payload>()
                .enable_safe_overflow(false)
                .subscriber_max_buffer_size(BUFFER)
                .subscriber_max_borrowed_samples(1)
                .history_size(0)
                .max_subscribers(1)
                .max_publishers(1)
                .max_nodes(2)
                .open_or_create()
                .map_err(ice("publish-subscribe service"))
        };
        let event = |topic: &str| {
            let name = run.service_name(topic).map_err(|e| e.to_string())?;
            node.service_builder(&name)
                .event()
                .max_listeners(1)
                .max_notifiers(1)
                .max_nodes(2)
                .open_or_create()
                .map_err(ice("event service"))
        };
        let publisher = pubsub(send)?
            .publisher_builder()
            .max_loaned_samples(1)
            // One message is ever in flight, so a buffer is never full and
            // this never acts; should it, the loss shows as a missing pong
            // rather than a hang.
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(ice("publisher"))?;
        let notifier = event(send)?
            .notifier_builder()
            .create()
            .map_err(ice("notifier"))?;
        let subscriber = pubsub(recv)?
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(ice("subscriber"))?;
        let listener = match wait.blocks() {
            true => Some(
                event(recv)?
                    .listener_builder()
                    .create()
                    .map_err(ice("listener"))?,
            ),
            false => None,
        };
        Ok(Ports {
            publisher,
            notifier,
            rx: Receiver::new(recv, subscriber, listener, wait),
            _node: node,
        })
    }

    /// Publish `msg` as our transport does: loan, write, send, notify.
    #[inline]
    pub fn send(&self, msg: Payload) -> Result<(), String> {
        let sample = self.publisher.loan_uninit().map_err(ice("loan"))?;
        sample.write_payload(msg).send().map_err(ice("send"))?;
        self.notifier.notify().map_err(ice("notify"))?;
        Ok(())
    }

    /// The next message, waiting by the strategy (as `runtime::ipc::In`
    /// does, through the same [`Receiver`]). `housekeeping` runs when a
    /// wait ran out its budget (and after every 1024 wake-ups that brought
    /// no message); it may end the wait.
    #[inline]
    pub fn recv(
        &self,
        mut housekeeping: impl FnMut() -> Result<(), Halt>,
    ) -> Result<Payload, Halt> {
        let mut empty_wakes = 0u32;
        loop {
            if let Some(msg) = self.rx.receive(|m, _| *m)? {
                return Ok(msg);
            }
            let woke = self.rx.wait(HOUSEKEEPING_PERIOD)?;
            if woke {
                empty_wakes = empty_wakes.wrapping_add(1);
            }
            if !woke || empty_wakes & 1023 == 0 {
                housekeeping()?;
            }
        }
    }
}
