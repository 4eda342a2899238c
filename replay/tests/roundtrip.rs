//! A recording written, read back, cut short and damaged: what the reader
//! makes of each.

use std::path::PathBuf;

use msgs::Topic;
use msgs::{Coils, Estimate, Heartbeat, Sensors, Supervision, Truth, Wrench};
use replay::info::{RunEnd, RunInfo};
use replay::recorder::{Attachment, Compression, Recorder, RecorderOptions};
use replay::ReadError;

/// A file in the system's temp directory, unique to this process and test.
fn scratch(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("maglev-replay-{}-{name}", std::process::id()))
}

fn info(ticks: u64) -> RunInfo {
    RunInfo {
        format_version: replay::info::FORMAT_VERSION,
        program_version: "test".into(),
        schema_version: msgs::SCHEMA_VERSION,
        scenario: "unit".into(),
        seed: 3,
        control: "on".into(),
        rate_hz: 1000.0,
        duration_s: ticks as f64 / 1000.0,
        ticks,
        transport: "in-process".into(),
        clock: "lockstep".into(),
        ..Default::default()
    }
}

/// Write `ticks` ticks of every per-tick topic (each message marked by its
/// tick), and a heartbeat stream with one message missing.
fn write(path: &std::path::Path, ticks: u64, compression: Compression, finish: bool) {
    let opts = RecorderOptions {
        compression,
        chunk_size: 4096,
        ..Default::default()
    };
    let config = b"[control]\nrate_hz = 1000\n";
    let mut r = Recorder::create(
        path,
        &info(ticks),
        &[Attachment {
            name: replay::info::CONFIG_ATTACHMENT,
            media_type: "application/toml",
            data: config,
        }],
        opts,
    )
    .unwrap();
    for k in 0..ticks {
        let t = k * 1_000_000;
        let seq = k + 1;
        let mut s = Sensors {
            tick: k,
            ..Default::default()
        };
        s.psd_m[3] = k as f64 * 1e-6;
        if k == 2 {
            s.base_accel_mps2[0] = f64::from_bits(0x7ff0_0000_0000_0abc);
        }
        r.record(Topic::Sensors, 0, seq, t, t + 1, &s).unwrap();
        r.record(
            Topic::Truth,
            0,
            seq,
            t,
            t + 2,
            &Truth {
                tick: k,
                ..Default::default()
            },
        )
        .unwrap();
        r.record(
            Topic::Estimate,
            0,
            seq,
            t,
            t + 3,
            &Estimate {
                tick: k,
                ..Default::default()
            },
        )
        .unwrap();
        let w = Wrench {
            tick: k,
            ..Default::default()
        };
        r.record(Topic::WrenchAbs, 0, seq, t, t, &w).unwrap();
        r.record(Topic::WrenchRel, 0, seq, t, t, &w).unwrap();
        let sup = Supervision {
            tick: k,
            mode: msgs::Mode::Isolate,
            ..Default::default()
        };
        r.record(Topic::Supervision, 0, seq, t, t, &sup).unwrap();
        r.record(
            Topic::Coils,
            0,
            seq,
            t,
            t,
            &Coils {
                tick: k,
                ..Default::default()
            },
        )
        .unwrap();
        if k % 10 == 0 && k != 20 {
            let hb = Heartbeat {
                process: 1,
                seq: k / 10 + 1,
                ..Default::default()
            };
            r.record(Topic::Heartbeat, 1, hb.seq, t, t, &hb).unwrap();
        }
    }
    if finish {
        let stats = r
            .finish(RunEnd {
                wall_s: 0.5,
                ticks_observed: ticks,
                ..Default::default()
            })
            .unwrap();
        assert_eq!(stats.recorded["coils"], ticks);
        assert_eq!(
            stats.dropped["heartbeat"], 1,
            "the missing heartbeat is counted"
        );
        assert_eq!(stats.dropped_per_tick(), 0);
    } else {
        // As a killed recorder leaves it: flushed up to some point, no end.
        r.flush().unwrap();
        std::mem::forget(r);
    }
}

#[test]
fn every_message_reads_back_with_its_bits_and_times() {
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let path = scratch(&format!("full-{c:?}.mcap"));
        write(&path, 500, c, true);
        let rec = replay::read(&path).unwrap();
        assert_eq!(rec.truncated, None);
        assert_eq!(rec.run, info(500));
        let end = rec.end.as_ref().expect("end record");
        assert_eq!(end.wall_s, 0.5);
        assert_eq!(end.dropped["heartbeat"], 1);
        assert_eq!(
            rec.attachment_text(replay::info::CONFIG_ATTACHMENT),
            Some("[control]\nrate_hz = 1000\n")
        );
        let m = &rec.messages;
        assert_eq!(m.coils.len(), 500);
        assert_eq!(m.heartbeat.len(), 49);
        assert_eq!(m.sensors.at_tick(7).unwrap().psd_m[3], 7e-6);
        assert_eq!(
            m.sensors.at_tick(2).unwrap().base_accel_mps2[0].to_bits(),
            0x7ff0_0000_0000_0abc
        );
        assert_eq!(m.supervision.at_tick(9).unwrap().mode, msgs::Mode::Isolate);
        let e = m.truth.entries[11];
        assert_eq!(
            (e.log_time_ns, e.publish_time_ns, e.seq),
            (11_000_000, 11_000_002, 12)
        );
        assert_eq!(rec.message_count(), 500 * 7 + 49);
        assert!(Topic::ALL.iter().all(|t| rec.channels.contains(t)));
        std::fs::remove_file(&path).unwrap();
    }
}

#[test]
fn a_cut_file_reads_up_to_the_cut_and_says_so() {
    let path = scratch("cut.mcap");
    write(&path, 3000, Compression::Lz4, true);
    let whole = std::fs::read(&path).unwrap();
    for fraction in [0.3, 0.6, 0.8] {
        let cut = (whole.len() as f64 * fraction) as usize;
        std::fs::write(&path, &whole[..cut]).unwrap();
        let rec = replay::read(&path).unwrap();
        let why = rec.truncated.clone().expect("reported as truncated");
        assert!(why.contains("truncated"), "{why}");
        let n = rec.messages.coils.len() as u64;
        // 4 KiB chunks: a cut loses at most the chunk it falls in.
        assert!(
            n > (3000.0 * fraction) as u64 - 200,
            "{fraction}: {n} ticks"
        );
        assert_eq!(rec.messages.coils.last_tick(), Some(n - 1));
        // A cut in the summary section after the end record keeps it.
        assert!(n == 3000 || rec.end.is_none());
    }
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn an_unclosed_file_keeps_everything_flushed() {
    let path = scratch("unclosed.mcap");
    write(&path, 800, Compression::Lz4, false);
    let rec = replay::read(&path).unwrap();
    assert!(rec.truncated.is_some());
    assert_eq!(rec.messages.coils.len(), 800, "all flushed ticks are there");
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn bad_files_are_clear_errors() {
    let path = scratch("not.mcap");
    std::fs::write(&path, "a text file, not a recording\n").unwrap();
    let e = replay::read(&path).unwrap_err();
    assert!(matches!(e, ReadError::NotMcap { .. }), "{e}");
    assert!(e.to_string().contains("not an MCAP file"), "{e}");
    std::fs::write(&path, b"").unwrap();
    assert!(matches!(
        replay::read(&path),
        Err(ReadError::NotMcap { .. })
    ));
    let e = replay::read(&scratch("absent.mcap")).unwrap_err();
    assert!(matches!(e, ReadError::Open { .. }), "{e}");

    // A valid MCAP from another program.
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let e = replay::read(&path).unwrap_err();
    assert!(matches!(e, ReadError::NotMaglev { .. }), "{e}");

    // A channel of a future schema version.
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let (name, text) = replay::recorder::schema_of(Topic::Coils);
    let s = w.add_schema(&name, "ros2msg", text.as_bytes()).unwrap();
    let meta = std::collections::BTreeMap::from([(
        "maglev_schema_version".to_string(),
        (msgs::SCHEMA_VERSION + 1).to_string(),
    )]);
    w.add_channel(s, "/coils", "cdr", &meta).unwrap();
    w.finish().unwrap();
    drop(w);
    let e = replay::read(&path).unwrap_err();
    assert!(matches!(e, ReadError::SchemaVersion { .. }), "{e}");
    assert!(
        e.to_string()
            .contains(&format!("version {}", msgs::SCHEMA_VERSION + 1)),
        "{e}"
    );

    // The right version with another layout.
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let s = w
        .add_schema(&name, "ros2msg", b"uint64 tick\nfloat64[4] current_cmd_a\n")
        .unwrap();
    let meta = std::collections::BTreeMap::from([(
        "maglev_schema_version".to_string(),
        msgs::SCHEMA_VERSION.to_string(),
    )]);
    w.add_channel(s, "/coils", "cdr", &meta).unwrap();
    w.finish().unwrap();
    drop(w);
    let e = replay::read(&path).unwrap_err();
    assert!(matches!(e, ReadError::Schema { .. }), "{e}");
    std::fs::remove_file(&path).unwrap();
}
