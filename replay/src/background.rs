//! The recorder on its own thread: the loop hands over messages in batches
//! through a bounded channel and goes on; encoding, compression and writing
//! happen on another core. A full channel makes the loop wait, never drops.
//! Measured in `maglev bench latency` ("one thread recorded").

use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender};
use msgs::{Coils, Estimate, Health, Heartbeat, Sensors, Supervision, Trace, Truth, Wrench};

use crate::codec::Recordable;
use crate::info::RunEnd;
use crate::recorder::{RecordError, Recorder, RecordingStats};
use msgs::Topic;

/// Any recordable message, by value. The estimate is the largest; boxing it
/// would cost the loop an allocation per message, which the batches exist
/// to avoid.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum AnyMessage {
    Sensors(Sensors),
    Truth(Truth),
    Estimate(Estimate),
    Wrench(Wrench),
    Supervision(Supervision),
    Coils(Coils),
    Heartbeat(Heartbeat),
    Health(Health),
    Trace(Trace),
}

/// Wraps a message of a recordable type.
pub trait IntoAny: Recordable {
    fn into_any(self) -> AnyMessage;
}

macro_rules! into_any {
    ($($t:ident),*) => {$(
        impl IntoAny for $t {
            #[inline]
            fn into_any(self) -> AnyMessage { AnyMessage::$t(self) }
        }
    )*};
}
into_any!(
    Sensors,
    Truth,
    Estimate,
    Wrench,
    Supervision,
    Coils,
    Heartbeat,
    Health,
    Trace
);

#[derive(Debug, Clone, Copy)]
struct Item {
    topic: Topic,
    source: usize,
    seq: u64,
    log_time_ns: u64,
    publish_time_ns: u64,
    msg: AnyMessage,
}

/// Messages per batch, and batches in flight: 2,048 × 8 messages are about
/// 2,300 ticks, half a second at 5 kHz of slack for a slow disk. A batch is
/// one wake-up of the writer: at 256 messages the futex calls alone cost
/// the loop a few per cent of a fast run.
const BATCH: usize = 2048;
const BATCHES_IN_FLIGHT: usize = 8;

/// A [`Recorder`] fed from another thread.
pub struct BackgroundRecorder {
    batch: Vec<Item>,
    tx: Option<Sender<Vec<Item>>>,
    /// Batches the writer has emptied, for the loop to fill again: new
    /// memory would cost the loop a page fault every few ticks.
    emptied: Receiver<Vec<Item>>,
    writer: Option<JoinHandle<Result<Recorder, RecordError>>>,
    path: std::path::PathBuf,
}

fn write(rec: &mut Recorder, it: &Item) -> Result<(), RecordError> {
    let (t, s, q, l, p) = (
        it.topic,
        it.source,
        it.seq,
        it.log_time_ns,
        it.publish_time_ns,
    );
    match &it.msg {
        AnyMessage::Sensors(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Truth(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Estimate(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Wrench(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Supervision(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Coils(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Heartbeat(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Health(m) => rec.record(t, s, q, l, p, m),
        AnyMessage::Trace(m) => rec.record(t, s, q, l, p, m),
    }
}

fn run_writer(
    mut rec: Recorder,
    rx: Receiver<Vec<Item>>,
    emptied: Sender<Vec<Item>>,
    flush_period: Duration,
) -> Result<Recorder, RecordError> {
    loop {
        match rx.recv_timeout(flush_period) {
            Ok(mut batch) => {
                for it in &batch {
                    write(&mut rec, it)?;
                }
                batch.clear();
                // Full only if the loop stopped taking them back: then this
                // one is freed here instead.
                let _ = emptied.try_send(batch);
            }
            // The loop is quiet (stalled, or between runs): what came is
            // flushed now, not when the next message comes.
            Err(RecvTimeoutError::Timeout) => rec.flush()?,
            Err(RecvTimeoutError::Disconnected) => return Ok(rec),
        }
    }
}

impl BackgroundRecorder {
    pub fn spawn(rec: Recorder, flush_period: Duration) -> BackgroundRecorder {
        let path = rec.path().to_path_buf();
        let (tx, rx) = bounded::<Vec<Item>>(BATCHES_IN_FLIGHT);
        let (emptied_tx, emptied) = bounded::<Vec<Item>>(BATCHES_IN_FLIGHT);
        let writer = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || run_writer(rec, rx, emptied_tx, flush_period));
        match writer {
            Ok(handle) => BackgroundRecorder {
                batch: Vec::with_capacity(BATCH),
                tx: Some(tx),
                emptied,
                writer: Some(handle),
                path,
            },
            // No thread to be had: the channel's receiver is gone with the
            // closure, so the first send reports it.
            Err(_) => BackgroundRecorder {
                batch: Vec::new(),
                tx: None,
                emptied: bounded(0).1,
                writer: None,
                path,
            },
        }
    }

    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// Queue one message (see [`Recorder::record`]). `false` once the writer
    /// has failed (its error comes from [`BackgroundRecorder::finish`]).
    #[inline]
    pub fn record<T: IntoAny>(
        &mut self,
        topic: Topic,
        source: usize,
        seq: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &T,
    ) -> bool {
        self.batch.push(Item {
            topic,
            source,
            seq,
            log_time_ns,
            publish_time_ns,
            msg: msg.into_any(),
        });
        if self.batch.len() >= BATCH {
            return self.send();
        }
        true
    }

    fn send(&mut self) -> bool {
        let next = self
            .emptied
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH));
        let batch = std::mem::replace(&mut self.batch, next);
        match &self.tx {
            Some(tx) => tx.send(batch).is_ok(),
            None => false,
        }
    }

    /// Hand over what is queued now (before a pause, so it gets flushed).
    pub fn push(&mut self) -> bool {
        self.batch.is_empty() || self.send()
    }

    /// Write everything queued, the end record and the summary; close the file.
    pub fn finish(mut self, end: RunEnd) -> Result<RecordingStats, RecordError> {
        self.push();
        self.tx = None;
        match self.writer.take().map(|h| h.join()) {
            Some(Ok(Ok(rec))) => rec.finish(end),
            Some(Ok(Err(e))) => Err(e),
            Some(Err(_)) | None => Err(RecordError::Thread {
                path: self.path.clone(),
            }),
        }
    }
}
