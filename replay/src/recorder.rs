//! The recorder: every message of every topic into one MCAP file, one
//! channel per topic, as the run goes.
//!
//! Crash safety: the open chunk is closed and the file flushed to the kernel
//! every `flush_period` of wall time (100 ms by default), so a recorder killed
//! with SIGKILL loses at most its last period; the kernel keeps what was
//! written even when the process dies.
//!
//! Nothing lost silently: every message comes with its source's sequence
//! number; a gap is counted per topic, written to the end record and
//! returned to the caller for the summary.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::codec::{self, Recordable};
use crate::info::{self, RunEnd, RunInfo};
pub use crate::mcap_write::Compression;
use crate::mcap_write::McapWriter;
use msgs::Topic;

/// The largest chunk the recorder makes, whatever `chunk_size` asks: a chunk
/// ends once past its size, so it is at most this and one message, under
/// the reader's [`crate::reader::RECORD_LIMIT`] (a file we write, we read).
pub const MAX_CHUNK_SIZE: u64 = 16 << 20;

/// Most publishers one topic has (heartbeats: one per process).
pub const MAX_SOURCES: usize = msgs::PROCESSES.len();

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecorderOptions {
    /// Wall time between forced chunk ends and flushes.
    pub flush_period: Duration,
    pub compression: Compression,
    /// Largest uncompressed chunk (bytes) before a new one starts (at most
    /// [`MAX_CHUNK_SIZE`]).
    pub chunk_size: u64,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            flush_period: Duration::from_millis(100),
            compression: Compression::default(),
            chunk_size: 1 << 20,
        }
    }
}

/// A file the recorder could not write.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot create {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("recording {path}: the recorder thread could not be started or died")]
    Thread { path: PathBuf },
}

/// A file attached to the recording.
pub struct Attachment<'a> {
    pub name: &'a str,
    pub media_type: &'a str,
    pub data: &'a [u8],
}

/// Per-topic counts of a finished recording.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecordingStats {
    pub path: PathBuf,
    pub messages: u64,
    pub recorded: BTreeMap<String, u64>,
    pub dropped: BTreeMap<String, u64>,
    /// Bytes of the finished file.
    pub file_bytes: u64,
    /// Bytes of CDR payload written (before compression).
    pub payload_bytes: u64,
}

impl RecordingStats {
    /// Messages lost on per-tick topics (the lossy heartbeat/health excluded).
    pub fn dropped_per_tick(&self) -> u64 {
        self.dropped
            .iter()
            .filter(|(t, _)| Topic::from_channel(t).is_some_and(|t| t.is_per_tick()))
            .map(|(_, n)| n)
            .sum()
    }
}

pub struct Recorder {
    path: PathBuf,
    writer: Option<McapWriter<BufWriter<File>>>,
    channel: [u16; Topic::ALL.len()],
    last_seq: [[u64; MAX_SOURCES]; Topic::ALL.len()],
    recorded: [u64; Topic::ALL.len()],
    dropped: [u64; Topic::ALL.len()],
    payload_bytes: u64,
    opts: RecorderOptions,
    last_flush: Instant,
    since_check: u32,
}

fn now_unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

impl Recorder {
    /// Create `path` and write the header, the schemas and channels of every
    /// topic, the run's metadata and the attachments.
    pub fn create(
        path: &Path,
        run: &RunInfo,
        attachments: &[Attachment],
        opts: RecorderOptions,
    ) -> Result<Recorder, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let werr = |source| RecordError::Write {
            path: path.to_path_buf(),
            source,
        };
        let mut writer = McapWriter::create(
            BufWriter::with_capacity(1 << 16, file),
            info::PROFILE,
            &format!("maglev {}", env!("CARGO_PKG_VERSION")),
            opts.compression,
            usize::try_from(opts.chunk_size.min(MAX_CHUNK_SIZE)).unwrap_or(usize::MAX),
        )
        .map_err(werr)?;
        let mut channel = [0u16; Topic::ALL.len()];
        let version = BTreeMap::from([(
            "maglev_schema_version".to_string(),
            msgs::SCHEMA_VERSION.to_string(),
        )]);
        for t in Topic::ALL {
            let (name, text) = schema_of(t);
            let schema = writer
                .add_schema(&name, codec::SCHEMA_ENCODING, text.as_bytes())
                .map_err(werr)?;
            channel[t.index()] = writer
                .add_channel(schema, &t.channel(), codec::MESSAGE_ENCODING, &version)
                .map_err(werr)?;
        }
        writer
            .write_metadata(&mcap::records::Metadata {
                name: info::RUN_METADATA.into(),
                metadata: info::to_map(run),
            })
            .map_err(werr)?;
        let created = now_unix_ns();
        for a in attachments {
            writer
                .attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: created,
                    name: a.name.to_string(),
                    media_type: a.media_type.to_string(),
                    data: std::borrow::Cow::Borrowed(a.data),
                })
                .map_err(werr)?;
        }
        writer.flush().map_err(werr)?;
        Ok(Recorder {
            path: path.to_path_buf(),
            writer: Some(writer),
            channel,
            last_seq: [[0; MAX_SOURCES]; Topic::ALL.len()],
            recorded: [0; Topic::ALL.len()],
            dropped: [0; Topic::ALL.len()],
            payload_bytes: 0,
            opts,
            last_flush: Instant::now(),
            since_check: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn options(&self) -> RecorderOptions {
        self.opts
    }

    /// Record one message. `source` tells the publishers of one topic apart
    /// (the process index for heartbeats, else 0); `seq` is that source's
    /// sequence number (1, 2, …): a jump is counted as dropped messages.
    /// Times are in ns: `log_time_ns` the logical tick time, `publish_time_ns`
    /// the source's stamp.
    pub fn record<T: Recordable>(
        &mut self,
        topic: Topic,
        source: usize,
        seq: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &T,
    ) -> Result<(), RecordError> {
        debug_assert_eq!(T::TYPE, topic.type_name());
        let t = topic.index();
        let source = source.min(MAX_SOURCES - 1);
        let last = self.last_seq[t][source];
        if seq > last + 1 {
            self.dropped[t] += seq - last - 1;
        }
        self.last_seq[t][source] = seq;
        self.recorded[t] += 1;
        let path = &self.path;
        if let Some(w) = self.writer.as_mut() {
            let mut payload = 0;
            // MCAP's sequence is 32 bits; 2^32 ticks are 9.9 days at 5 kHz.
            w.message(
                self.channel[t],
                seq as u32,
                log_time_ns,
                publish_time_ns,
                |out| {
                    let before = out.len();
                    codec::append(msg, out);
                    payload = out.len() - before;
                },
            )
            .map_err(|source| RecordError::Write {
                path: path.clone(),
                source,
            })?;
            self.payload_bytes += payload as u64;
        }
        // Look at the clock every 64 messages, not every one.
        self.since_check += 1;
        if self.since_check >= 64 {
            self.since_check = 0;
            if self.last_flush.elapsed() >= self.opts.flush_period {
                self.flush()?;
            }
        }
        Ok(())
    }

    /// End the open chunk and hand everything to the kernel.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.last_flush = Instant::now();
        let path = &self.path;
        match self.writer.as_mut() {
            Some(w) => w.flush().map_err(|source| RecordError::Write {
                path: path.clone(),
                source,
            }),
            None => Ok(()),
        }
    }

    pub fn dropped(&self, topic: Topic) -> u64 {
        self.dropped[topic.index()]
    }

    pub fn recorded(&self, topic: Topic) -> u64 {
        self.recorded[topic.index()]
    }

    fn counts(&self, of: &[u64; Topic::ALL.len()]) -> BTreeMap<String, u64> {
        Topic::ALL
            .iter()
            .map(|t| (t.name().to_string(), of[t.index()]))
            .collect()
    }

    /// Write the end record (`end`'s counts are filled in here) and the
    /// summary section, and close the file.
    pub fn finish(mut self, mut end: RunEnd) -> Result<RecordingStats, RecordError> {
        end.recorded = self.counts(&self.recorded);
        end.dropped = self.counts(&self.dropped);
        let path = self.path.clone();
        let werr = |source| RecordError::Write {
            path: path.clone(),
            source,
        };
        if let Some(mut w) = self.writer.take() {
            w.write_metadata(&mcap::records::Metadata {
                name: info::END_METADATA.into(),
                metadata: info::to_map(&end),
            })
            .map_err(werr)?;
            w.finish().map_err(werr)?;
        }
        let file_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        Ok(RecordingStats {
            path,
            messages: self.recorded.iter().sum(),
            recorded: end.recorded,
            dropped: end.dropped,
            file_bytes,
            payload_bytes: self.payload_bytes,
        })
    }
}

/// The schema name and text of a topic's message type.
pub fn schema_of(topic: Topic) -> (String, String) {
    use msgs::*;
    match topic {
        Topic::Sensors => named::<Sensors>(),
        Topic::Truth => named::<Truth>(),
        Topic::Estimate => named::<Estimate>(),
        Topic::WrenchAbs | Topic::WrenchRel => named::<Wrench>(),
        Topic::Supervision => named::<Supervision>(),
        Topic::Coils => named::<Coils>(),
        Topic::Heartbeat => named::<Heartbeat>(),
        Topic::Health => named::<Health>(),
        Topic::Trace => named::<Trace>(),
    }
}

fn named<T: Recordable>() -> (String, String) {
    (codec::schema_name::<T>(), codec::ros2msg_schema::<T>())
}
