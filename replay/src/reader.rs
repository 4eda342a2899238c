//! Reading a recording back: every message of every maglev channel, decoded
//! and checked against this build's schemas, plus the run's metadata and
//! attachments. A file that ends early (a killed recorder) or is damaged
//! part-way is read up to the last whole record, and says so in
//! [`Recording::truncated`]; everything else wrong is a [`ReadError`].
//!
//! The file is data from anywhere, so nothing in it sizes memory unchecked:
//! no record may claim more than [`RECORD_LIMIT`] bytes (a chunk neither
//! compressed nor decompressed), what is held once read is at most
//! [`held_budget`] of the file's size, and so the whole read stays under
//! [`memory_bound`]. Every CRC the file carries is checked: a chunk's before
//! any of its messages is used (a damaged chunk is dropped whole and reading
//! stops there, as at a cut: its CRC cannot say which message is wrong), the
//! data section's and the summary's when reached.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::{Channel, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use msgs::per_topic::{TopicMessage, VisitMut};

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
    #[error(
        "{path}: its messages take more than {budget} bytes of memory once read ({file_bytes}-byte \
         file): a decompression bomb, or a recording compressed better than {HELD_PER_FILE_BYTE}× \
         (the reader's bound)"
    )]
    TooBig {
        path: PathBuf,
        budget: u64,
        file_bytes: u64,
    },
}

/// The largest record a recording may hold, chunks included (compressed and
/// decompressed): the recorder's chunks end at 1 MiB (at most
/// [`crate::recorder::MAX_CHUNK_SIZE`]), its attachments are configuration
/// files of at most 1 MiB. A length field beyond it is damage, not an
/// allocation.
pub const RECORD_LIMIT: usize = 32 << 20;

/// Bytes read from the file at a time.
const READ_BLOCK: usize = 4 << 20;

/// What may be held once read (decoded messages, their order, attachments,
/// schemas), per byte of file: an uncompressed recording holds about its own
/// size, Zstandard compresses the loop's doubles ×1.3; past this, a file is
/// refused as a decompression bomb.
pub const HELD_PER_FILE_BYTE: u64 = 16;
/// ... and in any case up to this much, so that small files of very
/// compressible messages (a quiet run) still read.
pub const HELD_FLOOR: u64 = 64 << 20;

/// The most a recording of `file_bytes` bytes may hold once read.
pub fn held_budget(file_bytes: u64) -> u64 {
    file_bytes
        .saturating_mul(HELD_PER_FILE_BYTE)
        .saturating_add(HELD_FLOOR)
}

/// What the program's own code and data take before reading (measured: 15
/// MiB for `maglev report` before it opens the file; rounded up).
pub const BASE_RSS: u64 = 64 << 20;

/// Peak resident memory (bytes) of a process reading a file of `file_bytes`
/// bytes, at most: its base, three times what may be held (a growing series
/// holds its old and its doubled buffer while it moves), the chunk being
/// read twice (the file's bytes and their decompression) and a read block.
/// Measured against by `maglev fuzz` and the tests.
pub fn memory_bound(file_bytes: u64) -> u64 {
    BASE_RSS + 3 * held_budget(file_bytes) + 2 * (RECORD_LIMIT + READ_BLOCK) as u64
}

/// `text` on one line: an error message embeds what libraries say, and a
/// decoder's text may have line breaks.
pub fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// A string from the file, fit to quote in a one-line message: control
/// characters (a line break in a schema name) escaped.
pub fn printable(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

pub use crate::series::{Entry, Messages, Recorded, Series, SeriesOf};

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
    /// Topics recorded with fewer fields than this build's layout has (an
    /// older build's): how many they had. The rest read as their defaults,
    /// and a replay compares only these.
    pub older_layouts: BTreeMap<Topic, usize>,
    /// Why the file stops early, if it does (cut, or damaged: a CRC that
    /// does not match, a record too long): where, and how much was read.
    pub truncated: Option<String>,
    /// Bytes of the file.
    pub file_bytes: u64,
}

impl Recording {
    /// The fields of `topic` the recording has: this build's count, or an
    /// older layout's.
    pub fn fields_of(&self, topic: Topic) -> usize {
        self.older_layouts
            .get(&topic)
            .copied()
            .unwrap_or(usize::MAX)
    }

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
    /// Each channel's topic and the fields its schema has (an older
    /// build's may have fewer than ours).
    channels: BTreeMap<u16, (Topic, usize)>,
    older_layouts: BTreeMap<Topic, usize>,
    present: BTreeSet<Topic>,
    run: Option<RunInfo>,
    end: Option<RunEnd>,
    attachments: BTreeMap<String, Vec<u8>>,
    messages: Messages,
    order: Vec<(Topic, u32)>,
    foreign: u64,
    seen_header: bool,
    /// Bytes held so far, against `budget` ([`held_budget`]).
    held: u64,
    budget: u64,
    file_bytes: u64,
}

/// One message decoded onto its topic's series: where it went, or why not.
struct Push<'a> {
    header: &'a mcap::records::MessageHeader,
    data: &'a [u8],
    /// The fields the channel's schema has.
    fields: usize,
    at: Option<Result<u32, codec::DecodeError>>,
    /// Bytes one entry of the series takes.
    size: usize,
}

impl<T: TopicMessage + Recordable> VisitMut<SeriesOf, T> for Push<'_> {
    fn visit_mut(&mut self, _: Port<T>, series: &mut Series<T>) {
        self.size = std::mem::size_of::<Entry<T>>();
        self.at = Some(
            codec::decode_prefix::<T>(self.data, self.fields).map(|msg| {
                series.entries.push(Entry {
                    msg,
                    log_time_ns: self.header.log_time,
                    publish_time_ns: self.header.publish_time,
                    seq: self.header.sequence,
                });
                (series.entries.len() - 1) as u32
            }),
        );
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
                self.hold(data.len() + header.name.len() + header.encoding.len())?;
                self.schemas
                    .insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => self.channel(c)?,
            Record::Message { header, data } => {
                let Some(&(topic, fields)) = self.channels.get(&header.channel_id) else {
                    self.foreign += 1;
                    return Ok(());
                };
                let mut push = Push {
                    header: &header,
                    data: &data,
                    fields,
                    at: None,
                    size: 0,
                };
                self.messages.0.visit_topic_mut(topic, &mut push);
                self.hold(push.size + std::mem::size_of::<(Topic, u32)>())?;
                match push.at.expect("the topic's series is visited") {
                    Ok(i) => self.order.push((topic, i)),
                    Err(e) => {
                        return Err(Stop::Damaged(format!(
                            "damaged at message {}: on {} it does not decode ({e})",
                            self.order.len() + 1,
                            topic.channel()
                        )))
                    }
                }
            }
            Record::Metadata(md) => {
                let merr = |mut source: info::MetadataError| {
                    source.message = printable(&source.message);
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
                self.hold(data.len() + header.name.len())?;
                self.attachments.insert(header.name, data.into_owned());
            }
            _ => {}
        }
        Ok(())
    }

    /// Count `bytes` more held: an error past the budget.
    fn hold(&mut self, bytes: usize) -> Result<(), Stop> {
        self.held = self.held.saturating_add(bytes as u64);
        if self.held > self.budget {
            return Err(Stop::Fatal(ReadError::TooBig {
                path: self.path.clone(),
                budget: self.budget,
                file_bytes: self.file_bytes,
            }));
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
                found: version
                    .map(|v| printable(v))
                    .unwrap_or_else(|| "(none)".into()),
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
        let (name, encoding) = (&printable(name), &printable(encoding));
        let (want_name, want_text) = schema_of(topic);
        if *name != want_name || encoding != codec::SCHEMA_ENCODING {
            return Err(fail(format!(
                "schema {name} ({encoding}), expected {want_name} ({})",
                codec::SCHEMA_ENCODING
            )));
        }
        let Some(fields) = codec::schema_compatible(text, want_text.as_bytes()) else {
            return Err(fail(format!(
                "schema {name} has another layout than this build's (same version {}): \
                     recorded by an incompatible build",
                msgs::SCHEMA_VERSION
            )));
        };
        self.channels.insert(c.id, (topic, fields));
        let ours = want_text
            .lines()
            .filter(|l| !l.contains('=') && !l.starts_with('#'))
            .count();
        if fields < ours {
            self.older_layouts.insert(topic, fields);
        }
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
    let mut b = Builder::new(path, file_bytes);
    let truncated = b.read_records(&mut file, file_bytes, progress)?;
    b.finish(truncated, file_bytes)
}

/// Read a recording held in memory, named `path` in messages: what
/// [`read`] makes of a file of these bytes (the fuzzer's way in).
pub fn read_bytes(path: &Path, bytes: &[u8]) -> Result<Recording, ReadError> {
    let file_bytes = bytes.len() as u64;
    let mut b = Builder::new(path, file_bytes);
    let truncated = b.read_records(&mut { bytes }, file_bytes, &mut |_, _| {})?;
    b.finish(truncated, file_bytes)
}

impl Builder {
    fn new(path: &Path, file_bytes: u64) -> Builder {
        Builder {
            path: path.to_path_buf(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            older_layouts: BTreeMap::new(),
            present: BTreeSet::new(),
            run: None,
            end: None,
            attachments: BTreeMap::new(),
            messages: Messages::default(),
            order: Vec::new(),
            foreign: 0,
            seen_header: false,
            held: 0,
            budget: held_budget(file_bytes),
            file_bytes,
        }
    }

    /// Every record of `file`, in order, through [`Builder::handle`]: `None`
    /// when the file is read to its end, else why it stops early.
    fn read_records(
        &mut self,
        file: &mut dyn Read,
        file_bytes: u64,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<Option<String>, ReadError> {
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_record_length_limit(RECORD_LIMIT)
                // Also bounds a chunk's compressed and decompressed sizes.
                .with_prevalidate_chunk_crcs(true)
                .with_validate_data_section_crc(true)
                .with_validate_summary_section_crc(true)
                .with_check_finishes_after_end_magic(true),
        );
        let mut bytes_read = 0u64;
        loop {
            match reader.next_event() {
                None => return Ok(None),
                Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                    let buf = reader.insert(n.min(READ_BLOCK));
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
                            return Ok(Some(format!(
                                "damaged after {bytes_read} bytes: a record does not parse ({})",
                                one_line(&e.to_string())
                            )));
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
        use mcap::McapError as E;
        let why = match e {
            E::UnexpectedEof => {
                return Ok(format!(
                    "the file ends after {bytes_read} bytes, inside a record: it was not \
                     closed (recorder killed?)"
                ))
            }
            E::BadChunkCrc { saved, calculated } => format!(
                "a chunk fails its CRC (stored {saved:08x}, computed {calculated:08x}): none of \
                 its messages is used"
            ),
            E::BadDataCrc { saved, calculated } => format!(
                "the data section fails its CRC (stored {saved:08x}, computed {calculated:08x}): \
                 a record outside the chunks is damaged"
            ),
            E::BadSummaryCrc { saved, calculated } => format!(
                "the summary section fails its CRC (stored {saved:08x}, computed \
                 {calculated:08x}): its index is damaged"
            ),
            E::RecordTooLarge { opcode, len } => format!(
                "a record (opcode {opcode:#04x}) claims {len} bytes, over the \
                 {RECORD_LIMIT}-byte limit"
            ),
            E::ChunkTooLarge(len) => {
                format!("a chunk claims {len} bytes, over the {RECORD_LIMIT}-byte limit")
            }
            other => one_line(&other.to_string()),
        };
        Ok(format!("damaged after reading {bytes_read} bytes: {why}"))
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
            // A cut file is the common case (a killed recorder); anything
            // else that stops the reading is damage.
            let (what, why) = match t.strip_prefix("damaged ") {
                Some(rest) => ("is damaged", rest.to_string()),
                None => ("is truncated:", t.clone()),
            };
            *t = format!(
                "{} {what} {why}; read {} messages up to tick {}",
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
            older_layouts: self.older_layouts,
            foreign_messages: self.foreign,
            truncated,
            file_bytes,
        })
    }
}
