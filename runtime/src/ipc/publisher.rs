//! The sending ends of a topic: [`Out`] (every message reaches every reader,
//! which is woken by an event) and [`LossyOut`] (heartbeats, health: only
//! the newest matters), and how [`Ipc`] makes them.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::BackpressureAction;
use iceoryx2::prelude::*;
use msgs::Port;

use super::error::{ice, IpcError};
use super::service::{Delivery, Ipc};
use super::signals::signalled;
use super::stamp::{mono_ns, Stamp};

/// The sending end of one topic.
pub struct Out<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    topic: &'static str,
    publisher: Publisher<ipc::Service, T, Stamp>,
    notifier: Notifier<ipc::Service>,
    stop: Arc<AtomicBool>,
    sent: u64,
    overflows: u64,
    process_overflows: Arc<AtomicU64>,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> Out<T> {
    /// Write `msg` into a loaned shared-memory sample, send it, then wake the
    /// readers. A reader that could not take it is an overflow (real time) or,
    /// in lockstep, only happens when the process is stopping. Returns the
    /// send time (CLOCK_MONOTONIC, ns).
    pub fn send(&mut self, msg: T) -> Result<u64, IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(ice(format!("loan on {}", self.topic)))?;
        let sent_mono_ns = mono_ns();
        *sample.user_header_mut() = Stamp {
            sent_mono_ns,
            seq: self.sent + 1,
        };
        let sample = sample.write_payload(msg);
        match sample.send() {
            Ok(_) => {}
            Err(iceoryx2::port::SendError::UnableToDeliver) => {
                if self.stop.load(Ordering::Relaxed) || signalled() {
                    return Err(IpcError::Stopped);
                }
                self.overflows += 1;
                self.process_overflows.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => return Err(ice(format!("send on {}", self.topic))(e)),
        }
        self.sent += 1;
        self.notifier
            .notify()
            .map_err(ice(format!("notify on {}", self.topic)))?;
        Ok(sent_mono_ns)
    }

    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Messages a reader could not take (real-time delivery only).
    pub fn overflows(&self) -> u64 {
        self.overflows
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

/// A lossy sending end (safe overflow: a full reader loses its oldest).
pub struct LossyOut<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    topic: &'static str,
    publisher: Publisher<ipc::Service, T, Stamp>,
    seq: u64,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> LossyOut<T> {
    pub fn send(&mut self, msg: T) -> Result<(), IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(ice(format!("loan on {}", self.topic)))?;
        self.seq += 1;
        *sample.user_header_mut() = Stamp {
            sent_mono_ns: mono_ns(),
            seq: self.seq,
        };
        sample
            .write_payload(msg)
            .send()
            .map(|_| ())
            .map_err(ice(format!("send on {}", self.topic)))
    }
}

impl Ipc {
    /// A publisher on `port`.
    pub fn publisher<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<Out<T>, IpcError> {
        let topic = port.name();
        let delivery = self.delivery;
        let service = self.pubsub::<T>(topic, false)?;
        let stop = self.stop.clone();
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                if delivery == Delivery::DropAndCount {
                    return BackpressureAction::DiscardDataAndFail;
                }
                if stop.load(Ordering::Relaxed) || signalled() {
                    return BackpressureAction::DiscardDataAndFail;
                }
                // A reader far behind: do not burn the core it needs.
                if info.retries > 1000 {
                    std::thread::sleep(Duration::from_micros(50));
                }
                BackpressureAction::Retry
            })
            .create()
            .map_err(ice(format!("publisher on {topic}")))?;
        let notifier = self
            .event(topic)?
            .notifier_builder()
            .create()
            .map_err(ice(format!("notifier on {topic}")))?;
        Ok(Out {
            topic,
            publisher,
            notifier,
            stop: self.stop.clone(),
            sent: 0,
            overflows: 0,
            process_overflows: self.overflows.clone(),
        })
    }

    /// A lossy publisher (heartbeats, health: only the newest matters).
    pub fn lossy_publisher<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<LossyOut<T>, IpcError> {
        let topic = port.name();
        let publisher = self
            .pubsub::<T>(topic, true)?
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(ice(format!("publisher on {topic}")))?;
        Ok(LossyOut {
            topic,
            publisher,
            seq: 0,
        })
    }
}
