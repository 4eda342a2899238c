//! The receiving ends of a topic: [`Receiver`], the bare subscriber and its
//! wait that every reader is built on; [`In`], a node's or the launcher's
//! reader (tick checks, sequence gaps, latency, fall-backs in real time);
//! [`LossyIn`], polled (heartbeats, health); and how [`Ipc`] makes them.

use std::ops::ControlFlow;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use msgs::{Port, Stamped};

use super::error::{ice, IpcError};
use super::latency::LatencyHandle;
use super::service::{Ipc, SUBSCRIBER_BUFFER};
use super::stamp::{mono_ns, Stamp};
use super::wait::{Housekeeping, Wait, HOUSEKEEPING_PERIOD};

/// One subscriber of a topic with its user header `H`, and how it waits:
/// its strategy and, unless it spins, the listener of the topic's event
/// service. The receive and the wait of every reader of ours ([`In`],
/// [`LossyIn`]), and of the bare-iceoryx2 baseline (`maglev-pingpong`), so
/// that the baseline waits exactly as the runtime does.
pub struct Receiver<T, H>
where
    T: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    H: ZeroCopySend + Copy + std::fmt::Debug + 'static,
{
    topic: &'static str,
    subscriber: Subscriber<ipc::Service, T, H>,
    listener: Option<Listener<ipc::Service>>,
    wait: Wait,
}

impl<T, H> Receiver<T, H>
where
    T: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    H: ZeroCopySend + Copy + std::fmt::Debug + 'static,
{
    /// `listener` is the one of `topic`'s event service; without one every
    /// wait spins.
    pub fn new(
        topic: &'static str,
        subscriber: Subscriber<ipc::Service, T, H>,
        listener: Option<Listener<ipc::Service>>,
        wait: Wait,
    ) -> Self {
        Receiver {
            topic,
            subscriber,
            listener,
            wait,
        }
    }

    /// The oldest unread message, if any, handed to `f` with its header
    /// while it is still in shared memory (before its sample is released).
    #[inline]
    pub fn receive<R>(&self, f: impl FnOnce(&T, &H) -> R) -> Result<Option<R>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(f(sample.payload(), sample.user_header()))),
            Ok(None) => Ok(None),
            Err(e) => Err(ice(format!("receive on {}", self.topic))(e)),
        }
    }

    /// Wait (by this reader's strategy) until a message may be there or
    /// `budget` has passed. Returns without a message, and whether something
    /// woke it (false: the budget ran out); call `receive`.
    #[inline]
    pub fn wait(&self, budget: Duration) -> Result<bool, IpcError> {
        let has_samples = || self.subscriber.has_samples().unwrap_or(true);
        self.wait
            .wait_for(self.listener.as_ref(), has_samples, budget, self.topic)
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

/// The receiving end of one topic.
pub struct In<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    rx: Receiver<T, Stamp>,
    received: u64,
    last_seq: u64,
    gaps: u64,
    last_stamp: Stamp,
    latency: Option<LatencyHandle>,
    /// A message read ahead and put back (`take_tick`).
    pending: Option<T>,
    /// The last message handed out (real time: what a late input falls back on).
    last: Option<T>,
    /// Every message received, with its stamp, until drained (the recorder's
    /// view: it sees what this reader skipped too). Off unless tapped.
    tap: Option<Vec<(T, Stamp)>>,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> In<T> {
    /// The oldest unread message, if any.
    #[inline]
    pub fn try_recv(&mut self) -> Result<Option<T>, IpcError> {
        if let Some(m) = self.pending.take() {
            return Ok(Some(m));
        }
        let latency = &self.latency;
        let received = self.rx.receive(|msg, stamp| {
            if let Some(log) = latency {
                log.record_ns(mono_ns().saturating_sub(stamp.sent_mono_ns));
            }
            (*msg, *stamp)
        })?;
        let Some((msg, stamp)) = received else {
            return Ok(None);
        };
        self.received += 1;
        // Messages missing between two received ones: lost.
        if stamp.seq > self.last_seq + 1 {
            self.gaps += stamp.seq - self.last_seq - 1;
        }
        self.last_seq = stamp.seq;
        self.last_stamp = stamp;
        if let Some(tap) = &mut self.tap {
            tap.push((msg, stamp));
        }
        Ok(Some(msg))
    }

    /// Keep every message received, with its stamp, for [`In::drain_tap`]
    /// (the launcher's recorder; never a node: it allocates).
    pub fn enable_tap(&mut self) {
        self.tap = Some(Vec::with_capacity(256));
    }

    /// Hand every message received since the last drain to `f`, oldest
    /// first, including those a `take_tick`/`recv_at_least` skipped.
    pub fn drain_tap(&mut self, mut f: impl FnMut(&T, Stamp)) {
        if let Some(tap) = &mut self.tap {
            for (m, s) in tap.drain(..) {
                f(&m, s);
            }
        }
    }

    /// Whether this reader has handed out a message to fall back on.
    pub fn has_last(&self) -> bool {
        self.last.is_some()
    }

    /// Messages of this topic that never reached this reader (sequence gaps).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// The transport's stamp of the last message received.
    pub fn last_stamp(&self) -> Stamp {
        self.last_stamp
    }

    /// Wait (by this reader's strategy) until a message may be there or
    /// `budget` has passed. Returns without a message; call `try_recv`.
    #[inline]
    pub fn wait(&self, budget: Duration) -> Result<(), IpcError> {
        self.rx.wait(budget).map(|_| ())
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    pub fn topic(&self) -> &'static str {
        self.rx.topic()
    }
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + Stamped + 'static> In<T> {
    /// The loop of every waiting receive: `look` either ends it (`Break`)
    /// or says how long to wait before it looks again (`Continue`), and
    /// `housekeeping` runs after each wait.
    #[inline]
    fn look_and_wait<R>(
        &mut self,
        mut look: impl FnMut(&mut Self) -> Result<ControlFlow<R, Duration>, IpcError>,
        mut housekeeping: impl Housekeeping,
    ) -> Result<R, IpcError> {
        loop {
            match look(self)? {
                ControlFlow::Break(r) => return Ok(r),
                ControlFlow::Continue(budget) => self.wait(budget)?,
            }
            housekeeping()?;
        }
    }

    /// The first message of tick `k` or later, dropping older ones.
    pub fn recv_at_least(
        &mut self,
        k: u64,
        housekeeping: impl Housekeeping,
    ) -> Result<T, IpcError> {
        self.recv_from(k, false, housekeeping)
    }

    /// Real time: wait for a message of tick `k` or later, then drain the
    /// buffer and return the newest (after a stall, act on the present, not
    /// on the backlog).
    pub fn recv_newest_at_least(&mut self, k: u64, hk: impl Housekeeping) -> Result<T, IpcError> {
        self.recv_from(k, true, hk)
    }

    /// A message of tick `k` or later, older ones dropped: the first one,
    /// or (`newest`) the newest once the buffer is drained.
    fn recv_from(&mut self, k: u64, newest: bool, hk: impl Housekeeping) -> Result<T, IpcError> {
        let look = |me: &mut Self| {
            let mut found = None;
            while let Some(m) = me.try_recv()? {
                if m.tick() >= k {
                    found = Some(m);
                    if !newest {
                        break;
                    }
                }
            }
            Ok(match found {
                Some(m) => {
                    me.last = Some(m);
                    ControlFlow::Break(m)
                }
                None => ControlFlow::Continue(HOUSEKEEPING_PERIOD),
            })
        };
        self.look_and_wait(look, hk)
    }

    /// The message of tick `k` if it is here, without waiting; older ones are
    /// dropped and a newer one is kept for later.
    pub fn take_tick(&mut self, k: u64) -> Result<Option<T>, IpcError> {
        while let Some(m) = self.try_recv()? {
            if m.tick() == k {
                return Ok(Some(m));
            }
            if m.tick() > k {
                self.pending = Some(m);
                return Ok(None);
            }
        }
        Ok(None)
    }

    /// Real time: the message of tick `k` if it comes before `deadline_ns`
    /// (CLOCK_MONOTONIC), else the last one this reader had (or the default
    /// before any), which is a deadline miss: `(message, on_time)`.
    pub fn recv_by(
        &mut self,
        k: u64,
        deadline_ns: u64,
        housekeeping: impl Housekeeping,
    ) -> Result<(T, bool), IpcError>
    where
        T: Default,
    {
        let look = |me: &mut Self| {
            if let Some(m) = me.take_tick(k)? {
                me.last = Some(m);
                return Ok(ControlFlow::Break((m, true)));
            }
            let now = mono_ns();
            // A newer tick is here (k was lost on the way) or time is up.
            if me.pending.is_some() || now >= deadline_ns {
                return Ok(ControlFlow::Break((me.last.unwrap_or_default(), false)));
            }
            let left = Duration::from_nanos(deadline_ns - now);
            Ok(ControlFlow::Continue(left.min(HOUSEKEEPING_PERIOD)))
        };
        self.look_and_wait(look, housekeeping)
    }

    /// The newest message waiting, if any (older ones dropped).
    pub fn newest(&mut self) -> Result<Option<T>, IpcError> {
        let mut newest = None;
        while let Some(m) = self.try_recv()? {
            newest = Some(m);
        }
        Ok(newest)
    }

    /// The message of tick `k`, waiting for it as long as it takes; between
    /// waits `housekeeping` runs (it may end the wait with an error). A message
    /// of another tick breaks lockstep and is an error.
    pub fn recv_tick(&mut self, k: u64, housekeeping: impl Housekeeping) -> Result<T, IpcError> {
        let look = |me: &mut Self| match me.try_recv()? {
            Some(m) if m.tick() != k => Err(IpcError::WrongTick {
                topic: me.topic(),
                expected: k,
                got: m.tick(),
            }),
            Some(m) => Ok(ControlFlow::Break(m)),
            None => Ok(ControlFlow::Continue(HOUSEKEEPING_PERIOD)),
        };
        self.look_and_wait(look, housekeeping)
    }
}

/// A lossy receiving end, polled.
pub struct LossyIn<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    rx: Receiver<T, Stamp>,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> LossyIn<T> {
    /// Every message waiting, oldest first, handed to `f`.
    pub fn drain(&mut self, mut f: impl FnMut(T)) -> Result<(), IpcError> {
        self.drain_stamped(|m, _| f(m))
    }

    /// Every message waiting, oldest first, with its stamp.
    pub fn drain_stamped(&mut self, mut f: impl FnMut(T, Stamp)) -> Result<(), IpcError> {
        while self.rx.receive(|m, s| f(*m, *s))?.is_some() {}
        Ok(())
    }
}

impl Ipc {
    /// A subscriber on `port`, with an event listener unless the process spins.
    pub fn subscriber<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<In<T>, IpcError> {
        self.subscriber_with_buffer(port, SUBSCRIBER_BUFFER)
    }

    /// A node's reader of `port`: it holds a heartbeat timeout of messages
    /// ([`Ipc::backlog`]), which the node catches up on after a stall.
    pub fn backlog_subscriber<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<In<T>, IpcError> {
        self.subscriber_with_buffer(port, self.backlog)
    }

    /// A subscriber holding up to `buffer` messages (at most [`Ipc::max_buffer`]).
    pub fn subscriber_with_buffer<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
        buffer: usize,
    ) -> Result<In<T>, IpcError> {
        let topic = port.name();
        let subscriber = self.open_subscriber::<T>(topic, false, buffer.min(self.max_buffer()))?;
        let listener = if self.wait.blocks() {
            let event = self.event(topic)?;
            let listener = event.listener_builder().create();
            Some(listener.map_err(ice(format!("listener on {topic}")))?)
        } else {
            None
        };
        Ok(In {
            rx: Receiver::new(topic, subscriber, listener, self.wait),
            received: 0,
            last_seq: 0,
            gaps: 0,
            last_stamp: Stamp::default(),
            latency: self.latency_log(topic),
            pending: None,
            last: None,
            tap: None,
        })
    }

    /// A lossy subscriber, polled (heartbeats, health).
    pub fn lossy_subscriber<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        port: Port<T>,
    ) -> Result<LossyIn<T>, IpcError> {
        let topic = port.name();
        let subscriber = self.open_subscriber::<T>(topic, true, SUBSCRIBER_BUFFER)?;
        // Polled, never waited on: no listener.
        let rx = Receiver::new(topic, subscriber, None, Wait::Spin);
        Ok(LossyIn { rx })
    }

    /// A subscriber of `topic`'s publish-subscribe service holding up to
    /// `buffer` messages.
    fn open_subscriber<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
        &self,
        topic: &'static str,
        lossy: bool,
        buffer: usize,
    ) -> Result<Subscriber<ipc::Service, T, Stamp>, IpcError> {
        self.pubsub::<T>(topic, lossy)?
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(ice(format!("subscriber on {topic}")))
    }
}
