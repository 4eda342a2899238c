//! Damaged copies of a recording, for fuzzing the reader (`maglev fuzz`,
//! the tests): bit flips, byte replacements, cuts, splices, and the damage a
//! generic fuzzer rarely finds in a structured file: an MCAP record's length
//! field inflated, a chunk lying about its sizes, a chunk changed with its
//! CRC made to match (so the damage reaches the decoders behind the CRC
//! check). Deterministic for a seed: the generator is ours, no dependency.

/// MCAP's magic, at both ends of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0F;
/// A record's opcode and length field.
const OPCODE_LEN: usize = 9;

/// SplitMix64: small, fast, and the same stream everywhere for a seed.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (0 if `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }
}

/// One top-level record of an MCAP file: where its opcode is, and its
/// length field as stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    pub at: usize,
    pub opcode: u8,
    pub len: u64,
}

impl Span {
    /// The record's content, if it lies inside `bytes`.
    pub fn body<'a>(&self, bytes: &'a [u8]) -> Option<&'a [u8]> {
        let start = self.at + OPCODE_LEN;
        let end = start.checked_add(usize::try_from(self.len).ok()?)?;
        bytes.get(start..end)
    }
}

/// The top-level records of `bytes`, after the magic, as far as their
/// lengths stay inside the file.
pub fn records(bytes: &[u8]) -> Vec<Span> {
    walk(bytes, MAGIC.len())
}

/// The records one after another from `from`, while they fit.
fn walk(bytes: &[u8], from: usize) -> Vec<Span> {
    let mut out = Vec::new();
    let mut at = from;
    while let Some(head) = bytes.get(at..at + OPCODE_LEN) {
        let len = u64::from_le_bytes(head[1..].try_into().unwrap_or([0; 8]));
        let span = Span {
            at,
            opcode: head[0],
            len,
        };
        if span.body(bytes).is_none() {
            break;
        }
        out.push(span);
        at += OPCODE_LEN + len as usize;
    }
    out
}

/// Where a chunk record's fields are: offsets into the file.
#[derive(Debug, Clone)]
pub struct ChunkFields {
    pub uncompressed_size: usize,
    pub uncompressed_crc: usize,
    pub compression_len: u32,
    pub compressed_size: usize,
    /// The (compressed) records.
    pub records: std::ops::Range<usize>,
}

/// The fields of the chunk record `span` of `bytes`.
pub fn chunk_fields(bytes: &[u8], span: Span) -> Option<ChunkFields> {
    let body = span.body(bytes)?;
    let start = span.at + OPCODE_LEN;
    let compression_len = u32::from_le_bytes(body.get(28..32)?.try_into().ok()?);
    let size_at = 32usize.checked_add(compression_len as usize)?;
    let compressed = u64::from_le_bytes(body.get(size_at..size_at + 8)?.try_into().ok()?);
    let records_at = size_at + 8;
    let records_end = records_at.checked_add(usize::try_from(compressed).ok()?)?;
    body.get(records_at..records_end)?;
    Some(ChunkFields {
        uncompressed_size: start + 16,
        uncompressed_crc: start + 24,
        compression_len,
        compressed_size: start + size_at,
        records: start + records_at..start + records_end,
    })
}

/// What was done to make a case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Mutation {
    BitFlips,
    ByteReplacements,
    Truncation,
    Splice,
    LengthInflation,
    ChunkSizeLie,
    /// Inside an uncompressed chunk, its CRC recomputed, the data section's
    /// zeroed (= not kept): the damage gets past every CRC.
    ChunkWithMatchingCrc,
}

impl Mutation {
    pub const ALL: [Mutation; 7] = [
        Mutation::BitFlips,
        Mutation::ByteReplacements,
        Mutation::Truncation,
        Mutation::Splice,
        Mutation::LengthInflation,
        Mutation::ChunkSizeLie,
        Mutation::ChunkWithMatchingCrc,
    ];

    /// Whether every CRC stays as it was: then a changed file that reads as
    /// a clean recording went undetected.
    pub fn keeps_crcs(self) -> bool {
        self != Mutation::ChunkWithMatchingCrc
    }
}

/// Lengths worth lying with: the limits' edges, the sizes that overflow,
/// the one a campaign found aborting the old reader.
const BIG: [u64; 10] = [
    u64::MAX,
    u64::MAX - 8,
    1 << 63,
    6_869_167_407_908_061_332,
    4_200_000_000,
    (32 << 20) + 1,
    1 << 32,
    u32::MAX as u64,
    0,
    1,
];

fn lie(rng: &mut Rng, was: u64) -> u64 {
    match rng.below(4) {
        0 => BIG[rng.below(BIG.len())],
        1 => was.wrapping_mul(2 + rng.below(1000) as u64),
        2 => was.wrapping_add(1 + rng.below(64) as u64),
        _ => rng.next_u64(),
    }
}

fn put_u64(bytes: &mut [u8], at: usize, v: u64) {
    if let Some(field) = bytes.get_mut(at..at + 8) {
        field.copy_from_slice(&v.to_le_bytes());
    }
}

/// A damaged copy of `base` (with `donor` as the source of spliced bytes),
/// and what was done. Structured mutations fall back on a bit flip when
/// `base` has nothing they apply to.
pub fn mutate(base: &[u8], donor: &[u8], rng: &mut Rng) -> (Mutation, Vec<u8>) {
    let kind = Mutation::ALL[rng.below(Mutation::ALL.len())];
    let mut out = base.to_vec();
    let done = match kind {
        Mutation::BitFlips => false,
        Mutation::ByteReplacements => {
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(out.len());
                if let Some(b) = out.get_mut(at) {
                    let was = *b;
                    let new = [0u8, 0xFF, 0x7F, 0x80, rng.next_u64() as u8][rng.below(5)];
                    // Always a change: a replacement by the same byte is none.
                    *b = if new == was { !was } else { new };
                }
            }
            !out.is_empty()
        }
        Mutation::Truncation => {
            out.truncate(rng.below(base.len()));
            true
        }
        Mutation::Splice => {
            let (from, len) = (rng.below(out.len()), rng.below(64.min(out.len() + 1)));
            let src = if rng.below(2) == 0 { donor } else { base };
            let s = rng.below(src.len());
            let piece = &src[s..(s + rng.below(256)).min(src.len())];
            let end = (from + len).min(out.len());
            out.splice(from..end, piece.iter().copied());
            out != base
        }
        Mutation::LengthInflation => inflate_length(&mut out, rng),
        Mutation::ChunkSizeLie => chunk_size_lie(&mut out, rng),
        Mutation::ChunkWithMatchingCrc => chunk_with_matching_crc(&mut out, rng),
    };
    if !done {
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(out.len());
            if let Some(b) = out.get_mut(at) {
                *b ^= 1 << rng.below(8);
            }
        }
        return (Mutation::BitFlips, out);
    }
    (kind, out)
}

/// A record's length field made a lie: a top-level record's, or one inside
/// an uncompressed chunk.
fn inflate_length(out: &mut [u8], rng: &mut Rng) -> bool {
    let top = records(out);
    let Some(&span) = top.get(rng.below(top.len())) else {
        return false;
    };
    let mut at = span.at;
    let mut was = span.len;
    if span.opcode == OP_CHUNK && rng.below(2) == 0 {
        if let Some(f) = chunk_fields(out, span).filter(|f| f.compression_len == 0) {
            let inner = walk(&out[..f.records.end], f.records.start);
            if let Some(r) = inner.get(rng.below(inner.len())) {
                (at, was) = (r.at, r.len);
            }
        }
    }
    put_u64(out, at + 1, lie(rng, was));
    true
}

/// A chunk's uncompressed or compressed size made a lie.
fn chunk_size_lie(out: &mut [u8], rng: &mut Rng) -> bool {
    let chunks: Vec<ChunkFields> = records(out)
        .into_iter()
        .filter(|s| s.opcode == OP_CHUNK)
        .filter_map(|s| chunk_fields(out, s))
        .collect();
    let Some(f) = chunks.get(rng.below(chunks.len())) else {
        return false;
    };
    let at = if rng.below(2) == 0 {
        f.uncompressed_size
    } else {
        f.compressed_size
    };
    let was = u64::from_le_bytes(out[at..at + 8].try_into().unwrap_or([0; 8]));
    put_u64(out, at, lie(rng, was));
    true
}

/// A byte inside an uncompressed chunk's records changed and the chunk's
/// CRC recomputed; the data section's CRC zeroed so it is not checked.
fn chunk_with_matching_crc(out: &mut [u8], rng: &mut Rng) -> bool {
    let top = records(out);
    let chunks: Vec<ChunkFields> = top
        .iter()
        .filter(|s| s.opcode == OP_CHUNK)
        .filter_map(|s| chunk_fields(out, *s))
        .filter(|f| f.compression_len == 0 && !f.records.is_empty())
        .collect();
    let Some(f) = chunks.get(rng.below(chunks.len())).cloned() else {
        return false;
    };
    for _ in 0..1 + rng.below(4) {
        let at = f.records.start + rng.below(f.records.len());
        out[at] = [0u8, 0xFF, rng.next_u64() as u8, out[at] ^ 0x80][rng.below(4)];
    }
    let crc = crc32fast::hash(&out[f.records.clone()]);
    out[f.uncompressed_crc..f.uncompressed_crc + 4].copy_from_slice(&crc.to_le_bytes());
    if let Some(end) = top.iter().find(|s| s.opcode == OP_DATA_END) {
        if let Some(field) = out.get_mut(end.at + OPCODE_LEN..end.at + OPCODE_LEN + 4) {
            field.copy_from_slice(&[0; 4]);
        }
    }
    true
}

/// A small, valid recording of `ticks` ticks (every per-tick topic, every
/// message its tick's, a heartbeat every 10 ticks, a configuration
/// attachment, the end record), in chunks of 4 KiB so that a file has many:
/// the default corpus of `maglev fuzz recording`. Written to `path`.
pub fn sample_recording(
    path: &std::path::Path,
    ticks: u64,
    compression: crate::recorder::Compression,
) -> Result<(), crate::recorder::RecordError> {
    use crate::recorder::{Attachment, Recorder, RecorderOptions};
    use msgs::{Coils, Estimate, Heartbeat, Sensors, Supervision, Topic, Truth, Wrench};
    let info = crate::info::RunInfo {
        format_version: crate::info::FORMAT_VERSION,
        program_version: "fuzz corpus".into(),
        schema_version: msgs::SCHEMA_VERSION,
        scenario: "corpus".into(),
        rate_hz: 1000.0,
        duration_s: ticks as f64 / 1000.0,
        ticks,
        transport: "in-process".into(),
        clock: "lockstep".into(),
        control: "on".into(),
        ..Default::default()
    };
    let opts = RecorderOptions {
        compression,
        chunk_size: 4096,
        ..Default::default()
    };
    let config = Attachment {
        name: crate::info::CONFIG_ATTACHMENT,
        media_type: "application/toml",
        data: b"[control]\nrate_hz = 1000\n",
    };
    let mut r = Recorder::create(path, &info, &[config], opts)?;
    for k in 0..ticks {
        let (t, seq) = (k * 1_000_000, k + 1);
        let mut s = Sensors {
            tick: k,
            ..Default::default()
        };
        s.psd_m[3] = k as f64 * 1e-6;
        r.record(Topic::Sensors, 0, seq, t, t + 1, &s)?;
        let truth = Truth {
            tick: k,
            ..Default::default()
        };
        r.record(Topic::Truth, 0, seq, t, t + 2, &truth)?;
        let e = Estimate {
            tick: k,
            ..Default::default()
        };
        r.record(Topic::Estimate, 0, seq, t, t + 3, &e)?;
        let w = Wrench {
            tick: k,
            ..Default::default()
        };
        r.record(Topic::WrenchAbs, 0, seq, t, t, &w)?;
        r.record(Topic::WrenchRel, 0, seq, t, t, &w)?;
        let sup = Supervision {
            tick: k,
            mode: msgs::Mode::Isolate,
            ..Default::default()
        };
        r.record(Topic::Supervision, 0, seq, t, t, &sup)?;
        let c = Coils {
            tick: k,
            ..Default::default()
        };
        r.record(Topic::Coils, 0, seq, t, t, &c)?;
        if k % 10 == 0 {
            let hb = Heartbeat {
                process: 1,
                seq: k / 10 + 1,
                ..Default::default()
            };
            r.record(Topic::Heartbeat, 1, hb.seq, t, t, &hb)?;
        }
    }
    let end = crate::info::RunEnd {
        wall_s: ticks as f64 / 1000.0,
        ticks_observed: ticks,
        ..Default::default()
    };
    r.finish(end).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file() -> Vec<u8> {
        let mut w = crate::mcap_write::McapWriter::create(
            Vec::new(),
            "maglev",
            "test",
            crate::recorder::Compression::None,
            256,
        )
        .unwrap();
        let schema = w.add_schema("s", "ros2msg", b"float64 x").unwrap();
        let channel = w
            .add_channel(schema, "/c", "cdr", &Default::default())
            .unwrap();
        for i in 0..50u64 {
            w.message(channel, i as u32, i, i, |b| b.extend_from_slice(&[7; 12]))
                .unwrap();
        }
        w.finish().unwrap()
    }

    #[test]
    fn the_walk_finds_every_record_and_the_chunks_fields() {
        let bytes = file();
        let top = records(&bytes);
        let last = top.last().unwrap();
        // Up to the footer, whose end is the end magic.
        assert_eq!(
            last.at + OPCODE_LEN + last.len as usize,
            bytes.len() - MAGIC.len()
        );
        let chunks: Vec<_> = top.iter().filter(|s| s.opcode == OP_CHUNK).collect();
        assert!(chunks.len() > 3, "{}", chunks.len());
        let f = chunk_fields(&bytes, *chunks[0]).unwrap();
        let stored = u32::from_le_bytes(
            bytes[f.uncompressed_crc..f.uncompressed_crc + 4]
                .try_into()
                .unwrap(),
        );
        assert_eq!(stored, crc32fast::hash(&bytes[f.records]));
    }

    #[test]
    fn a_seed_gives_the_same_cases_and_each_changes_the_file() {
        let bytes = file();
        let run = |seed| {
            let mut rng = Rng::new(seed);
            (0..200)
                .map(|_| mutate(&bytes, &bytes, &mut rng))
                .collect::<Vec<_>>()
        };
        let a = run(5);
        assert_eq!(a, run(5));
        assert_ne!(a, run(6));
        for m in Mutation::ALL {
            assert!(a.iter().any(|(k, _)| *k == m), "{m:?} never made");
        }
        assert!(a.iter().all(|(_, out)| *out != bytes));
    }
}
