//! An MCAP writer that builds each chunk in memory and hands it to the file
//! in one write.
//!
//! Why not `mcap::Writer`: it streams every message through three layers of
//! CRC-counting writers, a B-tree lookup or two and one small write per
//! header field, about 1,700 instructions per message. At seven messages a
//! tick that made the recorder's thread slower than the loop it records, and
//! the loop waited for it (docs/replay.md, "What recording costs one
//! thread"). Here a message is its 31-byte header and its payload appended
//! to a vector, and an index entry pushed; the CRCs are taken once per
//! chunk over the whole buffer. Everything off the hot path (schemas,
//! channels, metadata, attachments, the summary) is serialised by the `mcap`
//! crate's own record types, and the file is read back by the `mcap` crate
//! and by the official Python reader in the tests, CRCs checked.
//!
//! The layout follows the MCAP specification (mcap.dev/spec): magic, header,
//! schemas and channels, attachments and metadata, chunks each followed by
//! its message indexes, data end with the data section's CRC, then the
//! summary (schemas, channels, statistics, chunk, attachment and metadata
//! indexes), the summary offsets, the footer with the summary's CRC, magic.
//!
//! What this module must never do: write a record a reader cannot find
//! again (every chunk is indexed, every count is in the statistics), or
//! lose bytes handed to it once `flush` has returned.

use std::collections::BTreeMap;
use std::io::{self, Cursor, Write};

use binrw::BinWrite;
use mcap::records::{
    AttachmentHeader, AttachmentIndex, Channel, ChunkIndex, MessageIndexEntry, Metadata,
    MetadataIndex, SchemaHeader, Statistics, SummaryOffset,
};

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Record opcodes (MCAP specification, "Records").
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// Bytes of a message record before its payload: opcode, record length,
/// channel id, sequence, log time, publish time.
const MESSAGE_HEAD: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// How chunks are compressed. Doubles of noisy signals barely compress (LZ4
/// saves 17 %) and compression takes the recorder's thread 4–12× the CPU
/// of storing (docs/replay.md, "Measured"), CPU a loaded flight computer
/// would rather keep, so by default chunks are stored as they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// table2, 20 s: 209.4 MB, 0.38 µs per message (`examples/compression.rs`).
    #[default]
    None,
    /// 174.2 MB (×1.20), 1.41 µs per message.
    Lz4,
    /// 161.6 MB (×1.30), 4.56 µs per message.
    Zstd,
}

impl Compression {
    pub const ALL: [Compression; 3] = [Compression::None, Compression::Lz4, Compression::Zstd];

    /// The command line's name.
    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Lz4 => "lz4",
            Compression::Zstd => "zstd",
        }
    }

    /// The chunk record's compression field (MCAP: empty for none).
    fn chunk_field(self) -> &'static str {
        match self {
            Compression::None => "",
            other => other.name(),
        }
    }

    /// Bytes of a recording per one-thread tick (the seven loop topics),
    /// measured on table2 at 5 kHz: what a long run is warned it will need.
    pub fn bytes_per_tick(self) -> f64 {
        match self {
            Compression::None => 2094.0,
            Compression::Lz4 => 1742.0,
            Compression::Zstd => 1616.0,
        }
    }
}

/// The file being written, counting its bytes and taking the running CRC of
/// the section being written (the data section, then the summary).
struct Counted<W> {
    inner: W,
    position: u64,
    crc: crc32fast::Hasher,
}

impl<W: Write> Counted<W> {
    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.inner.write_all(bytes)?;
        self.crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    /// `put` of bytes whose CRC the caller has taken already.
    fn put_hashed(&mut self, bytes: &[u8], crc_of_bytes: &crc32fast::Hasher) -> io::Result<()> {
        self.inner.write_all(bytes)?;
        self.crc.combine(crc_of_bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    /// Write one record: opcode, length, content.
    fn record(&mut self, opcode: u8, content: &[u8]) -> io::Result<()> {
        let mut head = [0u8; 9];
        head[0] = opcode;
        head[1..].copy_from_slice(&(content.len() as u64).to_le_bytes());
        self.put(&head)?;
        self.put(content)
    }
}

/// A record's content serialised by the `mcap` crate's own types.
fn content<T>(record: &T) -> Vec<u8>
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    let mut buf = Vec::new();
    record
        .write_le(&mut Cursor::new(&mut buf))
        .expect("serialising into memory cannot fail");
    buf
}

/// The chunk being filled.
struct OpenChunk {
    /// The uncompressed records.
    records: Vec<u8>,
    /// Per channel id: where each of its messages starts in `records`.
    index: Vec<Vec<MessageIndexEntry>>,
    /// Earliest and latest log time in the chunk (ns).
    times: Option<(u64, u64)>,
}

/// Writes one MCAP file. Channel ids are dense from 1, as the caller adds
/// them; messages go to the open chunk, which ends at `chunk_size` bytes or
/// on `flush`.
pub struct McapWriter<W: Write> {
    out: Counted<W>,
    compression: Compression,
    chunk_size: usize,
    chunk: OpenChunk,
    /// Reused between chunks: the compressed records.
    compressed: Vec<u8>,
    schemas: Vec<(SchemaHeader, Vec<u8>)>,
    channels: Vec<Channel>,
    chunk_indexes: Vec<ChunkIndex>,
    attachment_indexes: Vec<AttachmentIndex>,
    metadata_indexes: Vec<MetadataIndex>,
    /// Messages per channel id (index 0 unused).
    counts: Vec<u64>,
    times: Option<(u64, u64)>,
}

impl<W: Write> McapWriter<W> {
    /// Write the magic and the header record.
    pub fn create(
        inner: W,
        profile: &str,
        library: &str,
        compression: Compression,
        chunk_size: usize,
    ) -> io::Result<McapWriter<W>> {
        let mut out = Counted {
            inner,
            position: 0,
            crc: crc32fast::Hasher::new(),
        };
        out.put(MAGIC)?;
        out.record(
            op::HEADER,
            &content(&mcap::records::Header {
                profile: profile.into(),
                library: library.into(),
            }),
        )?;
        Ok(McapWriter {
            out,
            compression,
            chunk_size,
            chunk: OpenChunk {
                // A hint only: the vector grows past it if a chunk does.
                records: Vec::with_capacity(chunk_size.min(1 << 24) + 2048),
                index: vec![Vec::new()],
                times: None,
            },
            compressed: Vec::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            counts: vec![0],
            times: None,
        })
    }

    /// Write a schema record; its id (from 1).
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let header = SchemaHeader {
            id: self.schemas.len() as u16 + 1,
            name: name.into(),
            encoding: encoding.into(),
        };
        self.out
            .record(op::SCHEMA, &schema_content(&header, data))?;
        let id = header.id;
        self.schemas.push((header, data.to_vec()));
        Ok(id)
    }

    /// Write a channel record; its id (from 1).
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<u16> {
        let channel = Channel {
            id: self.channels.len() as u16 + 1,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
            metadata: metadata.clone(),
        };
        self.out.record(op::CHANNEL, &content(&channel))?;
        let id = channel.id;
        self.channels.push(channel);
        self.chunk.index.push(Vec::new());
        self.counts.push(0);
        Ok(id)
    }

    /// Write a metadata record (outside any chunk) and index it.
    pub fn write_metadata(&mut self, metadata: &Metadata) -> io::Result<()> {
        self.end_chunk()?;
        let offset = self.out.position;
        let bytes = content(metadata);
        self.out.record(op::METADATA, &bytes)?;
        self.metadata_indexes.push(MetadataIndex {
            offset,
            length: self.out.position - offset,
            name: metadata.name.clone(),
        });
        Ok(())
    }

    /// Write an attachment record (with its CRC) and index it.
    pub fn attach(&mut self, attachment: &mcap::Attachment) -> io::Result<()> {
        self.end_chunk()?;
        let header = AttachmentHeader {
            log_time: attachment.log_time,
            create_time: attachment.create_time,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
        };
        let mut bytes = content(&header);
        bytes.extend_from_slice(&(attachment.data.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&attachment.data);
        // The CRC covers every field before it in the record's content.
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        let offset = self.out.position;
        self.out.record(op::ATTACHMENT, &bytes)?;
        self.attachment_indexes.push(AttachmentIndex {
            offset,
            length: self.out.position - offset,
            log_time: header.log_time,
            create_time: header.create_time,
            data_size: attachment.data.len() as u64,
            name: header.name,
            media_type: header.media_type,
        });
        Ok(())
    }

    /// Append one message to the open chunk; `payload` appends its bytes to
    /// the vector it is given. The chunk is written out once it holds
    /// `chunk_size` bytes.
    #[inline]
    pub fn message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time_ns: u64,
        publish_time_ns: u64,
        payload: impl FnOnce(&mut Vec<u8>),
    ) -> io::Result<()> {
        let c = channel_id as usize;
        if c == 0 || c >= self.counts.len() {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("message on channel {channel_id}, which was never added"),
            ));
        }
        let records = &mut self.chunk.records;
        let start = records.len();
        let mut head = [0u8; MESSAGE_HEAD];
        head[0] = op::MESSAGE;
        head[9..11].copy_from_slice(&channel_id.to_le_bytes());
        head[11..15].copy_from_slice(&sequence.to_le_bytes());
        head[15..23].copy_from_slice(&log_time_ns.to_le_bytes());
        head[23..31].copy_from_slice(&publish_time_ns.to_le_bytes());
        records.extend_from_slice(&head);
        payload(records);
        let length = (records.len() - start - 9) as u64;
        records[start + 1..start + 9].copy_from_slice(&length.to_le_bytes());
        self.chunk.index[c].push(MessageIndexEntry {
            log_time: log_time_ns,
            offset: start as u64,
        });
        self.counts[c] += 1;
        self.chunk.times = Some(match self.chunk.times {
            None => (log_time_ns, log_time_ns),
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
        });
        if self.chunk.records.len() >= self.chunk_size {
            self.end_chunk()?;
        }
        Ok(())
    }

    /// Bytes of payload and headers in the open chunk.
    pub fn open_chunk_bytes(&self) -> usize {
        self.chunk.records.len()
    }

    /// Write the open chunk (if it holds anything) and its message indexes.
    fn end_chunk(&mut self) -> io::Result<()> {
        let Some((start_time, end_time)) = self.chunk.times.take() else {
            return Ok(());
        };
        let records = &self.chunk.records;
        let mut records_crc = crc32fast::Hasher::new();
        records_crc.update(records);
        let uncompressed_crc = records_crc.clone().finalize();
        let data: &[u8] = match self.compression {
            Compression::None => records,
            Compression::Lz4 => {
                self.compressed = lz4_frame(records, std::mem::take(&mut self.compressed))?;
                &self.compressed
            }
            Compression::Zstd => {
                self.compressed = zstd_frame(records, std::mem::take(&mut self.compressed))?;
                &self.compressed
            }
        };
        let name = self.compression.chunk_field();
        let mut head = Vec::with_capacity(64);
        head.extend_from_slice(&start_time.to_le_bytes());
        head.extend_from_slice(&end_time.to_le_bytes());
        head.extend_from_slice(&(records.len() as u64).to_le_bytes());
        head.extend_from_slice(&uncompressed_crc.to_le_bytes());
        head.extend_from_slice(&(name.len() as u32).to_le_bytes());
        head.extend_from_slice(name.as_bytes());
        head.extend_from_slice(&(data.len() as u64).to_le_bytes());
        let chunk_start = self.out.position;
        let mut op_len = [0u8; 9];
        op_len[0] = op::CHUNK;
        op_len[1..].copy_from_slice(&((head.len() + data.len()) as u64).to_le_bytes());
        self.out.put(&op_len)?;
        self.out.put(&head)?;
        match self.compression {
            // The records are the chunk's data: their CRC is the data
            // section's for these bytes, not taken twice.
            Compression::None => self.out.put_hashed(data, &records_crc)?,
            _ => self.out.put(data)?,
        }
        let chunk_length = self.out.position - chunk_start;
        let compressed_size = data.len() as u64;
        let uncompressed_size = records.len() as u64;

        let index_start = self.out.position;
        let mut message_index_offsets = BTreeMap::new();
        let mut bytes = Vec::new();
        for (channel_id, entries) in self.chunk.index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            message_index_offsets.insert(channel_id as u16, self.out.position);
            bytes.clear();
            bytes.extend_from_slice(&(channel_id as u16).to_le_bytes());
            bytes.extend_from_slice(&((entries.len() * 16) as u32).to_le_bytes());
            for e in entries.iter() {
                bytes.extend_from_slice(&e.log_time.to_le_bytes());
                bytes.extend_from_slice(&e.offset.to_le_bytes());
            }
            self.out.record(op::MESSAGE_INDEX, &bytes)?;
            entries.clear();
        }
        self.chunk_indexes.push(ChunkIndex {
            message_start_time: start_time,
            message_end_time: end_time,
            chunk_start_offset: chunk_start,
            chunk_length,
            message_index_offsets,
            message_index_length: self.out.position - index_start,
            compression: name.into(),
            compressed_size,
            uncompressed_size,
        });
        self.times = Some(match self.times {
            None => (start_time, end_time),
            Some((a, b)) => (a.min(start_time), b.max(end_time)),
        });
        self.chunk.records.clear();
        Ok(())
    }

    /// End the open chunk and hand everything written to `W`'s own flush
    /// (for a file: to the kernel).
    pub fn flush(&mut self) -> io::Result<()> {
        self.end_chunk()?;
        self.out.inner.flush()
    }

    /// Write the last chunk, the data end, the summary and the footer, and
    /// hand back the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.end_chunk()?;
        let data_section_crc = self.out.crc.clone().finalize();
        self.out.record(
            op::DATA_END,
            &content(&mcap::records::DataEnd { data_section_crc }),
        )?;
        let summary_start = self.out.position;
        self.out.crc = crc32fast::Hasher::new();
        let mut offsets = Vec::new();
        let mut group = |out: &mut Counted<W>, opcode: u8, records: Vec<Vec<u8>>| {
            if records.is_empty() {
                return Ok::<(), io::Error>(());
            }
            let group_start = out.position;
            for r in &records {
                out.record(opcode, r)?;
            }
            offsets.push(SummaryOffset {
                group_opcode: opcode,
                group_start,
                group_length: out.position - group_start,
            });
            Ok(())
        };
        let schemas = self
            .schemas
            .iter()
            .map(|(h, d)| schema_content(h, d))
            .collect();
        group(&mut self.out, op::SCHEMA, schemas)?;
        let channels = self.channels.iter().map(content).collect();
        group(&mut self.out, op::CHANNEL, channels)?;
        let (message_start_time, message_end_time) = self.times.unwrap_or((0, 0));
        let statistics = Statistics {
            message_count: self.counts.iter().sum(),
            schema_count: self.schemas.len() as u16,
            channel_count: self.channels.len() as u32,
            attachment_count: self.attachment_indexes.len() as u32,
            metadata_count: self.metadata_indexes.len() as u32,
            chunk_count: self.chunk_indexes.len() as u32,
            message_start_time,
            message_end_time,
            channel_message_counts: self
                .counts
                .iter()
                .enumerate()
                .skip(1)
                .filter(|(_, &n)| n > 0)
                .map(|(id, &n)| (id as u16, n))
                .collect(),
        };
        group(&mut self.out, op::STATISTICS, vec![content(&statistics)])?;
        let chunks = self.chunk_indexes.iter().map(content).collect();
        group(&mut self.out, op::CHUNK_INDEX, chunks)?;
        let attachments = self.attachment_indexes.iter().map(content).collect();
        group(&mut self.out, op::ATTACHMENT_INDEX, attachments)?;
        let metadata = self.metadata_indexes.iter().map(content).collect();
        group(&mut self.out, op::METADATA_INDEX, metadata)?;
        let summary_offset_start = self.out.position;
        for o in &offsets {
            self.out.record(op::SUMMARY_OFFSET, &content(o))?;
        }
        // The footer's CRC covers the summary and the footer up to itself.
        let mut footer = [0u8; 9 + 20];
        footer[0] = op::FOOTER;
        footer[1..9].copy_from_slice(&20u64.to_le_bytes());
        footer[9..17].copy_from_slice(&summary_start.to_le_bytes());
        footer[17..25].copy_from_slice(&summary_offset_start.to_le_bytes());
        self.out.crc.update(&footer[..25]);
        let summary_crc = self.out.crc.clone().finalize();
        footer[25..].copy_from_slice(&summary_crc.to_le_bytes());
        self.out.inner.write_all(&footer)?;
        self.out.inner.write_all(MAGIC)?;
        self.out.inner.flush()?;
        Ok(self.out.inner)
    }
}

fn schema_content(header: &SchemaHeader, data: &[u8]) -> Vec<u8> {
    let mut bytes = content(header);
    bytes.extend_from_slice(&(data.len() as u32).to_le_bytes());
    bytes.extend_from_slice(data);
    bytes
}

/// One LZ4 frame of `records`, as MCAP readers expect it (no block
/// checksums: the chunk has its own CRC).
fn lz4_frame(records: &[u8], mut buf: Vec<u8>) -> io::Result<Vec<u8>> {
    buf.clear();
    let mut enc = lz4::EncoderBuilder::new()
        .level(0)
        .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
        .build(buf)?;
    enc.write_all(records)?;
    let (buf, result) = enc.finish();
    result.map(|()| buf)
}

/// One Zstandard frame of `records`, at the library's default level, on as
/// many worker threads as the machine has cores (as `mcap::Writer` did).
fn zstd_frame(records: &[u8], mut buf: Vec<u8>) -> io::Result<Vec<u8>> {
    buf.clear();
    let mut enc = zstd::stream::Encoder::new(buf, 0)?;
    enc.multithread(std::thread::available_parallelism().map_or(1, |n| n.get() as u32))?;
    enc.write_all(records)?;
    enc.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::read::Options;

    const COMPRESSIONS: [Compression; 3] = [Compression::None, Compression::Lz4, Compression::Zstd];

    /// A payload that differs from message to message.
    fn payload(i: u32) -> Vec<u8> {
        (0..(i % 97) + 3).map(|k| (i * 31 + k) as u8).collect()
    }

    /// `n` messages over three channels, chunks of `chunk_size` bytes, an
    /// attachment and two metadata records; the file's bytes.
    fn file(compression: Compression, chunk_size: usize, n: u32) -> Vec<u8> {
        let mut w =
            McapWriter::create(Vec::new(), "maglev", "test", compression, chunk_size).unwrap();
        let s = w.add_schema("a/b", "ros2msg", b"float64 x").unwrap();
        let meta = BTreeMap::from([("k".to_string(), "v".to_string())]);
        let channels: Vec<u16> = (0..3)
            .map(|c| w.add_channel(s, &format!("/t{c}"), "cdr", &meta).unwrap())
            .collect();
        w.write_metadata(&Metadata {
            name: "first".into(),
            metadata: meta.clone(),
        })
        .unwrap();
        w.attach(&mcap::Attachment {
            log_time: 1,
            create_time: 2,
            name: "config.toml".into(),
            media_type: "text/plain".into(),
            data: std::borrow::Cow::Borrowed(b"duration_s = 1"),
        })
        .unwrap();
        for i in 0..n {
            let p = payload(i);
            w.message(
                channels[(i % 3) as usize],
                i + 1,
                1000 + u64::from(i),
                7,
                |out| out.extend_from_slice(&p),
            )
            .unwrap();
            if i == n / 2 {
                w.flush().unwrap();
            }
        }
        w.write_metadata(&Metadata {
            name: "last".into(),
            metadata: meta,
        })
        .unwrap();
        w.finish().unwrap()
    }

    #[test]
    fn every_message_reads_back_in_order_through_the_mcap_crate() {
        for c in COMPRESSIONS {
            let bytes = file(c, 4096, 3000);
            let opts = Options::ValidateChunkCrcs.into();
            let stream = mcap::MessageStream::new_with_options(&bytes, opts).unwrap();
            let mut i = 0u32;
            for m in stream {
                let m = m.unwrap();
                assert_eq!(m.channel.topic, format!("/t{}", i % 3), "{c:?}");
                assert_eq!(m.sequence, i + 1);
                assert_eq!(m.log_time, 1000 + u64::from(i));
                assert_eq!(m.publish_time, 7);
                assert_eq!(&m.data[..], &payload(i)[..]);
                assert_eq!(m.channel.schema.as_ref().unwrap().name, "a/b");
                i += 1;
            }
            assert_eq!(i, 3000, "{c:?}");
        }
    }

    #[test]
    fn the_summary_counts_and_indexes_every_message() {
        for c in COMPRESSIONS {
            let bytes = file(c, 4096, 3000);
            let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
            let stats = summary.stats.as_ref().unwrap();
            assert_eq!(stats.message_count, 3000);
            assert_eq!(stats.channel_message_counts.values().sum::<u64>(), 3000);
            assert_eq!((stats.schema_count, stats.channel_count), (1, 3));
            assert_eq!((stats.attachment_count, stats.metadata_count), (1, 2));
            assert_eq!(
                (stats.message_start_time, stats.message_end_time),
                (1000, 3999)
            );
            assert!(summary.chunk_indexes.len() > 10, "{c:?}: small chunks");
            assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
            // Each message index entry leads to its message, and the chunks
            // hold the messages in order.
            let mut seen = 0;
            for chunk in &summary.chunk_indexes {
                assert_eq!(chunk.compression, c.chunk_field());
                let indexes = summary.read_message_indexes(&bytes, chunk).unwrap();
                for (channel, entries) in &indexes {
                    for e in entries {
                        let m = summary.seek_message(&bytes, chunk, e).unwrap();
                        assert_eq!(m.channel.id, channel.id);
                        assert_eq!(m.log_time, e.log_time);
                        seen += 1;
                    }
                }
                let in_chunk: Vec<u64> = summary
                    .stream_chunk(&bytes, chunk)
                    .unwrap()
                    .map(|m| m.unwrap().log_time)
                    .collect();
                assert_eq!(in_chunk.first(), Some(&chunk.message_start_time));
                assert_eq!(in_chunk.last(), Some(&chunk.message_end_time));
            }
            assert_eq!(seen, 3000, "{c:?}");
            let names: Vec<String> = summary
                .metadata_indexes
                .iter()
                .map(|m| mcap::read::metadata(&bytes, m).unwrap().name)
                .collect();
            assert_eq!(names, ["first", "last"]);
            let a = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
            assert_eq!(&a.data[..], b"duration_s = 1");
        }
    }

    #[test]
    fn the_data_and_summary_crcs_are_those_of_the_bytes() {
        let bytes = file(Compression::None, 4096, 500);
        let footer = mcap::read::footer(&bytes).unwrap();
        let summary_start = footer.summary_start as usize;
        // The data end record (opcode, length 4, CRC) ends where the summary starts.
        let data_end = summary_start - 13;
        assert_eq!(bytes[data_end], op::DATA_END);
        let saved = u32::from_le_bytes(bytes[data_end + 9..summary_start].try_into().unwrap());
        assert_eq!(saved, crc32fast::hash(&bytes[..data_end]));
        let footer_crc_at = bytes.len() - 8 - 4;
        assert_eq!(
            footer.summary_crc,
            crc32fast::hash(&bytes[summary_start..footer_crc_at])
        );
    }

    #[test]
    fn a_flipped_bit_in_a_chunk_fails_its_crc() {
        let mut bytes = file(Compression::None, 1 << 20, 300);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let chunk = &summary.chunk_indexes[0];
        // Well inside the chunk's records: past its header, before its end.
        let at = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
        bytes[at] ^= 0x10;
        let opts = Options::ValidateChunkCrcs.into();
        let stream = mcap::MessageStream::new_with_options(&bytes, opts).unwrap();
        let failed = stream.filter_map(Result::err).next();
        assert!(
            matches!(failed, Some(mcap::McapError::BadChunkCrc { .. })),
            "{failed:?}"
        );
    }

    #[test]
    fn an_unbounded_chunk_size_makes_one_chunk() {
        let bytes = file(Compression::None, usize::MAX, 2000);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        // One chunk each side of the flush halfway.
        assert_eq!(summary.chunk_indexes.len(), 2);
        assert_eq!(summary.stats.unwrap().message_count, 2000);
    }

    #[test]
    fn a_message_on_a_channel_never_added_is_an_error() {
        let mut w = McapWriter::create(Vec::new(), "", "", Compression::None, 1024).unwrap();
        for channel in [0, 1, 7] {
            let e = w.message(channel, 1, 0, 0, |_| {}).unwrap_err();
            assert_eq!(e.kind(), io::ErrorKind::InvalidInput);
        }
        assert_eq!(w.open_chunk_bytes(), 0);
    }
}
