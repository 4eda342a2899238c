//! Reading a recording back: every message of every maglev channel, decoded
//! and checked against this build's schemas, plus the run's metadata and
//! attachments. A file that ends early (a killed recorder) or is damaged
//! part-way is read up to the last whole record, and says so in
//! [`Recording::truncated`]; everything else wrong is a [`ReadError`].

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::{Channel, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use msgs::per_topic::{EveryTopic, Holds, TopicMessage, Visit, VisitMut};

use crate::codec::{self, Recordable};
use crate::info::{self, RunEnd, RunInfo};
use crate::recorder::schema_of;
use msgs::{Port, Topic};

/// A recording that cannot be used at all.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not an MCAP file ({why})")]
    NotMcap { path: PathBuf, why: String },
    #[error("{path}: not a maglev recording ({why})")]
    NotMaglev { path: PathBuf, why: String },
    #[error("{path}: channel {channel} has message schema version {found}; this build reads version {expected}")]
    SchemaVersion {
        path: PathBuf,
        channel: String,
        found: String,
        expected: u32,
    },
    #[error("{path}: channel {channel}: {why}")]
    Schema {
        path: PathBuf,
        channel: String,
        why: String,
    },
    #[error("{path}: {source}")]
    Metadata {
        path: PathBuf,
        source: info::MetadataError,
    },
}

/// One recorded message and its MCAP header fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry<T> {
    pub msg: T,
    /// Logical time (ns since tick 0).
    pub log_time_ns: u64,
    /// The source's stamp (CLOCK_MONOTONIC ns for the processes transport).
    pub publish_time_ns: u64,
    pub seq: u32,
}

/// The messages of one channel, in recorded order.
#[derive(Debug, Clone, PartialEq)]
pub struct Series<T> {
    pub entries: Vec<Entry<T>>,
}

impl<T> Default for Series<T> {
    fn default() -> Self {
        Series {
            entries: Vec::new(),
        }
    }
}

impl<T: Copy> Series<T> {
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn messages(&self) -> impl Iterator<Item = &T> + '_ {
        self.entries.iter().map(|e| &e.msg)
    }
}

impl<T: Copy + msgs::Stamped> Series<T> {
    /// The message of tick `k`, if recorded. Ticks are recorded in order, so
    /// in lockstep entry k is tick k; otherwise a binary search.
    pub fn at_tick(&self, k: u64) -> Option<&T> {
        let direct = usize::try_from(k).ok().and_then(|i| self.entries.get(i));
        if let Some(e) = direct.filter(|e| e.msg.tick() == k) {
            return Some(&e.msg);
        }
        self.entries
            .binary_search_by_key(&k, |e| e.msg.tick())
            .ok()
            .map(|i| &self.entries[i].msg)
    }

    /// The last tick recorded.
    pub fn last_tick(&self) -> Option<u64> {
        self.entries.last().map(|e| e.msg.tick())
    }
}

/// A recorded series per topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeriesOf;

impl Holds for SeriesOf {
    type Of<T: TopicMessage> = Series<T>;
}

/// Every channel of a recording: `messages.coils`, `messages.heartbeat`…
/// read through `Deref` as the fields of [`EveryTopic`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Messages(pub EveryTopic<SeriesOf>);

impl std::ops::Deref for Messages {
    type Target = EveryTopic<SeriesOf>;
    fn deref(&self) -> &EveryTopic<SeriesOf> {
        &self.0
    }
}

impl std::ops::DerefMut for Messages {
    fn deref_mut(&mut self) -> &mut EveryTopic<SeriesOf> {
        &mut self.0
    }
}

/// A message type whose series a recording holds, found by its port.
pub use msgs::per_topic::TopicMessage as Recorded;

/// A series' length, or its entry's header fields (the message left out).
struct Look {
    index: usize,
    len: usize,
    header: Option<Entry<()>>,
}

impl<T: TopicMessage> Visit<SeriesOf, T> for Look {
    fn visit(&mut self, _: Port<T>, s: &Series<T>) {
        self.len = s.len();
        self.header = s.entries.get(self.index).map(|e| Entry {
            msg: (),
            log_time_ns: e.log_time_ns,
            publish_time_ns: e.publish_time_ns,
            seq: e.seq,
        });
    }
}

impl Messages {
    /// Messages recorded on `topic`.
    pub fn count(&self, topic: Topic) -> usize {
        self.look(topic, 0).len
    }

    /// The MCAP header fields of `topic`'s message `i`, if there is one.
    pub fn header(&self, topic: Topic, i: usize) -> Option<Entry<()>> {
        self.look(topic, i).header
    }

    fn look(&self, topic: Topic, index: usize) -> Look {
        let mut look = Look {
            index,
            len: 0,
            header: None,
        };
        self.0.visit_topic(topic, &mut look);
        look
    }

    /// The series of `port`'s messages.
    pub fn series<T: Recorded>(&self, port: Port<T>) -> &Series<T> {
        self.0.get(port)
    }
}

/// A recording, read.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub run: RunInfo,
    /// `None` when the run did not end normally (killed, or the file is cut).
    pub end: Option<RunEnd>,
    pub attachments: BTreeMap<String, Vec<u8>>,
    pub messages: Messages,
    /// Every message in file order: (topic, index into its series).
    pub order: Vec<(Topic, u32)>,
    /// Channels present (whether or not they hold messages).
    pub channels: BTreeSet<Topic>,
    /// Messages on channels this build does not know (skipped).
    pub foreign_messages: u64,
    /// Why the file stops early, if it does: where, and how much was read.
    pub truncated: Option<String>,
    /// Bytes of the file.
    pub file_bytes: u64,
}

impl Recording {
    /// An attachment as text.
    pub fn attachment_text(&self, name: &str) -> Option<&str> {
        self.attachments
            .get(name)
            .and_then(|b| std::str::from_utf8(b).ok())
    }

    /// Total messages read.
    pub fn message_count(&self) -> usize {
        self.order.len()
    }
}

struct Builder {
    path: PathBuf,
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, Topic>,
    present: BTreeSet<Topic>,
    run: Option<RunInfo>,
    end: Option<RunEnd>,
    attachments: BTreeMap<String, Vec<u8>>,
    messages: Messages,
    order: Vec<(Topic, u32)>,
    foreign: u64,
    seen_header: bool,
}

/// One message decoded onto its topic's series: where it went, or why not.
struct Push<'a> {
    header: &'a mcap::records::MessageHeader,
    data: &'a [u8],
    at: Option<Result<u32, codec::DecodeError>>,
}

impl<T: TopicMessage + Recordable> VisitMut<SeriesOf, T> for Push<'_> {
    fn visit_mut(&mut self, _: Port<T>, series: &mut Series<T>) {
        self.at = Some(codec::decode::<T>(self.data).map(|msg| {
            series.entries.push(Entry {
                msg,
                log_time_ns: self.header.log_time,
                publish_time_ns: self.header.publish_time,
                seq: self.header.sequence,
            });
            (series.entries.len() - 1) as u32
        }));
    }
}

/// What stops reading: a hard error, or damage after which the readable
/// part stands.
enum Stop {
    Fatal(ReadError),
    Damaged(String),
}

impl Builder {
    fn handle(&mut self, rec: Record<'_>) -> Result<(), Stop> {
        let path = self.path.clone();
        match rec {
            Record::Header(_) => self.seen_header = true,
            Record::Schema { header, data } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => self.channel(c)?,
            Record::Message { header, data } => {
                let Some(&topic) = self.channels.get(&header.channel_id) else {
                    self.foreign += 1;
                    return Ok(());
                };
                let mut push = Push {
                    header: &header,
                    data: &data,
                    at: None,
                };
                self.messages.0.visit_topic_mut(topic, &mut push);
                match push.at.expect("the topic's series is visited") {
                    Ok(i) => self.order.push((topic, i)),
                    Err(e) => {
                        return Err(Stop::Damaged(format!(
                            "message {} on {} does not decode ({e})",
                            self.order.len() + 1,
                            topic.channel()
                        )))
                    }
                }
            }
            Record::Metadata(md) => {
                let merr = |source| {
                    Stop::Fatal(ReadError::Metadata {
                        path: path.clone(),
                        source,
                    })
                };
                if md.name == info::RUN_METADATA {
                    let run: RunInfo = info::from_map(&md.name, &md.metadata).map_err(merr)?;
                    run.validate().map_err(merr)?;
                    self.run = Some(run);
                } else if md.name == info::END_METADATA {
                    let end: RunEnd = info::from_map(&md.name, &md.metadata).map_err(merr)?;
                    self.end = Some(end);
                }
            }
            Record::Attachment { header, data, .. } => {
                self.attachments.insert(header.name, data.into_owned());
            }
            _ => {}
        }
        Ok(())
    }

    /// A channel record: one of this build's topics must have this build's
    /// schema version, encoding and schema; another topic's is skipped.
    fn channel(&mut self, c: Channel) -> Result<(), Stop> {
        let Some(topic) = Topic::from_channel(&c.topic) else {
            return Ok(());
        };
        let path = self.path.clone();
        let fail = |why: String| {
            Stop::Fatal(ReadError::Schema {
                path: path.clone(),
                channel: c.topic.clone(),
                why,
            })
        };
        let version = c.metadata.get("maglev_schema_version");
        if version.map(String::as_str) != Some(&msgs::SCHEMA_VERSION.to_string()) {
            return Err(Stop::Fatal(ReadError::SchemaVersion {
                path,
                channel: c.topic.clone(),
                found: version.cloned().unwrap_or_else(|| "(none)".into()),
                expected: msgs::SCHEMA_VERSION,
            }));
        }
        if c.message_encoding != codec::MESSAGE_ENCODING {
            return Err(fail(format!(
                "message encoding {:?}, this build reads {:?}",
                c.message_encoding,
                codec::MESSAGE_ENCODING
            )));
        }
        let Some((name, encoding, text)) = self.schemas.get(&c.schema_id) else {
            return Err(fail(format!("schema {} is not in the file", c.schema_id)));
        };
        let (want_name, want_text) = schema_of(topic);
        if *name != want_name || encoding != codec::SCHEMA_ENCODING {
            return Err(fail(format!(
                "schema {name} ({encoding}), expected {want_name} ({})",
                codec::SCHEMA_ENCODING
            )));
        }
        if text.as_slice() != want_text.as_bytes() {
            return Err(fail(format!(
                "schema {name} has another layout than this build's (same version {}): \
                     recorded by an incompatible build",
                msgs::SCHEMA_VERSION
            )));
        }
        self.channels.insert(c.id, topic);
        self.present.insert(topic);
        Ok(())
    }
}

/// Read a whole recording.
pub fn read(path: &Path) -> Result<Recording, ReadError> {
    read_with_progress(path, &mut |_, _| {})
}

/// Read a whole recording, telling `progress` (bytes read, file bytes) as
/// it goes: a minute's recording at 5 kHz is half a gigabyte.
pub fn read_with_progress(
    path: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Recording, ReadError> {
    let mut file = std::fs::File::open(path).map_err(|source| ReadError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let file_bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
    let mut b = Builder::new(path);
    let truncated = b.read_records(&mut file, file_bytes, progress)?;
    b.finish(truncated, file_bytes)
}

impl Builder {
    fn new(path: &Path) -> Builder {
        Builder {
            path: path.to_path_buf(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            present: BTreeSet::new(),
            run: None,
            end: None,
            attachments: BTreeMap::new(),
            messages: Messages::default(),
            order: Vec::new(),
            foreign: 0,
            seen_header: false,
        }
    }

    /// Every record of `file`, in order, through [`Builder::handle`]: `None`
    /// when the file is read to its end, else why it stops early.
    fn read_records(
        &mut self,
        file: &mut std::fs::File,
        file_bytes: u64,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<Option<String>, ReadError> {
        let mut reader = LinearReader::new();
        let mut bytes_read = 0u64;
        loop {
            match reader.next_event() {
                None => return Ok(None),
                Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                    let buf = reader.insert(n.min(1 << 24));
                    let got = match file.read(buf) {
                        Ok(got) => got,
                        Err(source) => {
                            return Err(ReadError::Open {
                                path: self.path.clone(),
                                source,
                            })
                        }
                    };
                    bytes_read += got as u64;
                    reader.notify_read(got);
                    progress(bytes_read, file_bytes);
                }
                Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                    let rec = match mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(e) if self.seen_header => {
                            return Ok(Some(format!("a damaged record ({e})")));
                        }
                        Err(e) => return Err(self.not_mcap(&e.to_string())),
                    };
                    match self.handle(rec) {
                        Ok(()) => {}
                        Err(Stop::Fatal(e)) => return Err(e),
                        Err(Stop::Damaged(why)) => return Ok(Some(why)),
                    }
                }
                Some(Err(e)) => return self.stream_error(e, bytes_read).map(Some),
            }
        }
    }

    /// Why the stream stops at `e` after `bytes_read` bytes: before the
    /// header, not an MCAP file (an error); after it, a cut or damaged one.
    fn stream_error(&self, e: mcap::McapError, bytes_read: u64) -> Result<String, ReadError> {
        if !self.seen_header {
            return Err(self.not_mcap(&match e {
                mcap::McapError::BadMagic => "no MCAP magic at the start".to_string(),
                mcap::McapError::UnexpectedEof => "too short".to_string(),
                other => other.to_string(),
            }));
        }
        Ok(match e {
            mcap::McapError::UnexpectedEof => format!(
                "the file ends after {bytes_read} bytes, inside a record: it was not \
                 closed (recorder killed?)"
            ),
            other => format!("damaged after {bytes_read} bytes ({other})"),
        })
    }

    fn not_mcap(&self, why: &str) -> ReadError {
        ReadError::NotMcap {
            path: self.path.clone(),
            why: why.to_string(),
        }
    }

    /// The recording read, `truncated` saying why it stops early if it does:
    /// an error if it is not a maglev recording of this schema version.
    fn finish(
        mut self,
        truncated: Option<String>,
        file_bytes: u64,
    ) -> Result<Recording, ReadError> {
        let path = self.path.as_path();
        let mut truncated = truncated;
        let Some(run) = self.run.take() else {
            return Err(ReadError::NotMaglev {
                path: path.to_path_buf(),
                why: format!("no {} metadata record", info::RUN_METADATA),
            });
        };
        if run.schema_version != msgs::SCHEMA_VERSION {
            return Err(ReadError::SchemaVersion {
                path: path.to_path_buf(),
                channel: "(all)".into(),
                found: run.schema_version.to_string(),
                expected: msgs::SCHEMA_VERSION,
            });
        }
        if let Some(t) = &mut truncated {
            *t = format!(
                "{} is truncated: {t}; read {} messages up to tick {}",
                path.display(),
                self.order.len(),
                self.messages
                    .coils
                    .last_tick()
                    .map(|k| k.to_string())
                    .unwrap_or_else(|| "(none)".into())
            );
        }
        Ok(Recording {
            path: self.path,
            run,
            end: self.end,
            attachments: self.attachments,
            messages: self.messages,
            order: self.order,
            channels: self.present,
            foreign_messages: self.foreign,
            truncated,
            file_bytes,
        })
    }
}
