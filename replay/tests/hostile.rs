//! Files made to hurt the reader, each from a campaign's finding: a record
//! length of exabytes (it aborted: "memory allocation of
//! 6869167407908061332 bytes failed"), a small file that took gigabytes of
//! memory, a flipped bit inside a chunk that read as a clean recording
//! (exit 0, wrong data). Each must now be an error or reported damage, in
//! bounded memory.

use std::path::{Path, PathBuf};

use replay::mutate::{chunk_fields, records, sample_recording, Span};
use replay::reader::{memory_bound, ReadError, RECORD_LIMIT};
use replay::recorder::Compression;

const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE: u8 = 0x05;
const OP_DATA_END: u8 = 0x0F;

fn scratch(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("maglev-hostile-{}-{name}", std::process::id()))
}

fn sample(name: &str, compression: Compression) -> Vec<u8> {
    sample_of(name, compression, 200)
}

fn sample_of(name: &str, compression: Compression, ticks: u64) -> Vec<u8> {
    let path = scratch(name);
    sample_recording(&path, ticks, compression).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    bytes
}

/// A chunk record of `records` (MCAP records, uncompressed) compressed by
/// `compression` ("", "lz4", "zstd"), claiming `uncompressed_size`.
fn chunk(records: &[u8], compression: &str, uncompressed_size: u64) -> Vec<u8> {
    let data = match compression {
        "" => records.to_vec(),
        "lz4" => {
            let mut e = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
            std::io::Write::write_all(&mut e, records).unwrap();
            e.finish().0
        }
        _ => zstd::bulk::compress(records, 3).unwrap(),
    };
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&uncompressed_size.to_le_bytes());
    body.extend_from_slice(&crc32fast::hash(records).to_le_bytes());
    body.extend_from_slice(&(compression.len() as u32).to_le_bytes());
    body.extend_from_slice(compression.as_bytes());
    body.extend_from_slice(&(data.len() as u64).to_le_bytes());
    body.extend_from_slice(&data);
    let mut rec = vec![OP_CHUNK];
    rec.extend_from_slice(&(body.len() as u64).to_le_bytes());
    rec.extend_from_slice(&body);
    rec
}

/// `file` with `inserted` put just before its data-end record: after every
/// message, so what is read before the damage is the whole recording.
fn before_data_end(file: &[u8], inserted: &[u8]) -> Vec<u8> {
    let end = records(file)
        .into_iter()
        .find(|s| s.opcode == OP_DATA_END)
        .unwrap();
    [&file[..end.at], inserted, &file[end.at..]].concat()
}

/// A record header claiming `len` bytes, and a few bytes of it.
fn claiming(opcode: u8, len: u64) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&len.to_le_bytes());
    r.extend_from_slice(&[0u8; 24]);
    r
}

/// This process's peak resident memory, bytes.
fn max_rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    let kib: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kib * 1024
}

fn read(bytes: &[u8]) -> Result<replay::Recording, ReadError> {
    replay::read_bytes(Path::new("x.mcap"), bytes)
}

#[test]
fn a_record_claiming_exabytes_is_damage_not_an_abort() {
    let file = sample("exa.mcap", Compression::None);
    let whole = read(&file).unwrap();
    for compression in ["", "lz4", "zstd"] {
        let inner = claiming(OP_MESSAGE, 6_869_167_407_908_061_332);
        let bad = before_data_end(&file, &chunk(&inner, compression, inner.len() as u64));
        let rec = read(&bad).unwrap();
        let why = rec.truncated.clone().expect("damage reported");
        assert!(why.contains("claims 6869167407908061332 bytes"), "{why}");
        assert!(why.contains("x.mcap is damaged"), "{why}");
        assert_eq!(rec.message_count(), whole.message_count());
    }
    // At the top level too, and a chunk claiming as much.
    let bad = before_data_end(&file, &claiming(0x80, u64::MAX));
    let why = read(&bad).unwrap().truncated.unwrap();
    assert!(why.contains("claims 18446744073709551615 bytes"), "{why}");
    let some = claiming(OP_MESSAGE, 3);
    let bad = before_data_end(&file, &chunk(&some, "lz4", 6_869_167_407_908_061_332));
    let why = read(&bad).unwrap().truncated.unwrap();
    assert!(why.contains("over the"), "{why}");
}

#[test]
fn a_small_file_cannot_take_gigabytes() {
    let file = sample_of("bomb.mcap", Compression::None, 10);
    // 1. A record inside a compressed chunk claiming 4.2 GB: the old reader
    //    zero-filled a buffer of that size before finding the data short.
    let inner = claiming(OP_MESSAGE, 4_200_000_000);
    let bad = before_data_end(&file, &chunk(&inner, "lz4", inner.len() as u64));
    assert!(bad.len() < 64_000, "{} bytes", bad.len());
    let why = read(&bad).unwrap().truncated.unwrap();
    assert!(why.contains("claims 4200000000 bytes"), "{why}");

    // 2. A decompression bomb of valid messages: one chunk of 30 MiB of the
    //    same message record, Zstandard makes it a few kilobytes; sixty of
    //    them would be 1.8 GB of messages held.
    let first_chunk = records(&file)
        .into_iter()
        .find(|s| s.opcode == OP_CHUNK)
        .unwrap();
    let f = chunk_fields(&file, first_chunk).unwrap();
    let message = inner_records(&file[f.records.clone()])
        .into_iter()
        .find(|r| r.opcode == OP_MESSAGE)
        .unwrap();
    let one = &file[f.records.start + message.at..][..9 + message.len as usize];
    let blob: Vec<u8> = one.repeat((30 << 20) / one.len());
    let bomb_chunk = chunk(&blob, "zstd", blob.len() as u64);
    drop(blob);
    let bomb = before_data_end(&file, &bomb_chunk.repeat(60));
    assert!(bomb.len() < 2_000_000, "{} bytes", bomb.len());
    let e = read(&bomb).unwrap_err();
    assert!(matches!(e, ReadError::TooBig { .. }), "{e}");
    assert_eq!(e.to_string().lines().count(), 1, "{e}");

    // 3. A chunk that decompresses past the limit is refused before.
    let big: Vec<u8> = one.repeat(RECORD_LIMIT / one.len() + 10);
    let bad = before_data_end(&file, &chunk(&big, "zstd", big.len() as u64));
    drop(big);
    let why = read(&bad).unwrap().truncated.unwrap();
    assert!(why.contains("over the"), "{why}");

    // The reader's bound, and 64 MiB for this test's own buffers (the
    // blobs it compressed): the old reader took 1.8 GB here.
    let peak = max_rss();
    assert!(
        peak < memory_bound(bomb.len() as u64) + (64 << 20) && peak < 1 << 30,
        "peak RSS {peak} bytes"
    );
}

/// A chunk's records field decompressed (`None` when it does not decompress).
fn decompressed(data: &[u8], compression: Compression) -> Option<Vec<u8>> {
    match compression {
        Compression::None => Some(data.to_vec()),
        Compression::Lz4 => {
            let mut out = Vec::new();
            let mut d = lz4::Decoder::new(data).ok()?;
            std::io::Read::read_to_end(&mut d, &mut out).ok()?;
            Some(out)
        }
        Compression::Zstd => zstd::stream::decode_all(data).ok(),
    }
}

/// The records inside an uncompressed chunk's records field, at offsets
/// relative to it.
fn inner_records(records_field: &[u8]) -> Vec<Span> {
    let mut framed = replay::mutate::MAGIC.to_vec();
    framed.extend_from_slice(records_field);
    records(&framed)
        .into_iter()
        .map(|s| Span { at: s.at - 8, ..s })
        .collect()
}

#[test]
fn a_flipped_bit_anywhere_is_never_a_clean_read() {
    for compression in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let file = sample(&format!("flip-{}.mcap", compression.name()), compression);
        let whole = read(&file).unwrap();
        assert_eq!(whole.truncated, None);
        // Inside the third chunk: its CRC fails, none of its messages is
        // used, and reading stops there. (A flipped bit in compressed data
        // can leave the records as they were, a match offset moved onto
        // equal bytes; then the data section's CRC finds it, after every
        // message was read, rightly.)
        let third = records(&file)
            .into_iter()
            .filter(|s| s.opcode == OP_CHUNK)
            .nth(2)
            .unwrap();
        let f = chunk_fields(&file, third).unwrap();
        let mut bad = file.clone();
        bad[(f.records.start + f.records.end) / 2] ^= 0x04;
        let content_changed = decompressed(&bad[f.records.clone()], compression)
            != decompressed(&file[f.records.clone()], compression);
        match read(&bad) {
            Ok(rec) => {
                let why = rec.truncated.clone().expect("the damage is reported");
                assert!(why.contains("is damaged"), "{why}");
                if content_changed {
                    assert!(
                        rec.message_count() < whole.message_count(),
                        "{}: {} of {} messages: {why}",
                        compression.name(),
                        rec.message_count(),
                        whole.message_count()
                    );
                } else {
                    assert!(why.contains("data section fails its CRC"), "{why}");
                }
            }
            // A compressed chunk may instead fail to decompress.
            Err(e) => panic!("{e}"),
        }
        // Every 97th byte of the file, one bit each: an error or damage.
        for at in (0..file.len()).step_by(97) {
            let mut bad = file.clone();
            bad[at] ^= 1 << (at % 8);
            if let Ok(rec) = read(&bad) {
                assert!(
                    rec.truncated.is_some(),
                    "{compression:?}: byte {at} read as clean"
                );
            }
        }
    }
}

#[test]
fn honest_recordings_read_within_the_bound() {
    for compression in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let file = sample(&format!("ok-{}.mcap", compression.name()), compression);
        let rec = read(&file).unwrap();
        assert_eq!(rec.truncated, None);
        assert_eq!(rec.messages.coils.len(), 200);
    }
    assert!(memory_bound(0) < 1 << 30);
}

/// `maglev fuzz recording --seed 1` case 88253: a schema name with a line
/// break, changed behind a matching chunk CRC, made a message of two lines.
/// (The fuzz case itself moved when the layouts grew: the file is made
/// here with that schema name.)
#[test]
fn fuzz_case_88253_a_line_break_in_a_schema_name_stays_on_one_line() {
    let mut bytes = Vec::new();
    {
        let mut w = mcap::Writer::new(std::io::Cursor::new(&mut bytes)).unwrap();
        let (_, text) = replay::recorder::schema_of(msgs::Topic::Sensors);
        let schema = w
            .add_schema("maglev_msgs/msg/Sensors\nevil", "ros2msg", text.as_bytes())
            .unwrap();
        let meta = std::collections::BTreeMap::from([(
            "maglev_schema_version".to_string(),
            msgs::SCHEMA_VERSION.to_string(),
        )]);
        let channel = w.add_channel(schema, "/sensors", "cdr", &meta).unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 1,
            log_time: 0,
            publish_time: 0,
        };
        w.write_to_known_channel(&header, &[0, 1, 0, 0]).unwrap();
        w.finish().unwrap();
    }
    let text = match read(&bytes) {
        Ok(rec) => rec.truncated.unwrap_or_default(),
        Err(e) => e.to_string(),
    };
    assert!(text.contains("schema"), "{text}");
    assert_eq!(text.lines().count(), 1, "{text}");
}
