//! Which chunk compression the recorder should use: re-records every
//! message of a recording with none, LZ4 and Zstandard, side by side, and
//! prints file size, ratio and the time spent recording.
//!
//!     cargo run --release -p replay --example compression -- RECORDING.mcap

use std::time::Instant;

use msgs::Topic;
use replay::info::RunEnd;
use replay::recorder::{Compression, Recorder, RecorderOptions};
use replay::Recording;

fn rerecord(rec: &Recording, compression: Compression, out: &std::path::Path) -> (u64, f64) {
    let opts = RecorderOptions {
        compression,
        ..Default::default()
    };
    let start = Instant::now();
    let mut r = Recorder::create(out, &rec.run, &[], opts).expect("create");
    let m = &rec.messages;
    for &(topic, i) in &rec.order {
        let i = i as usize;
        macro_rules! put {
            ($series:expr) => {{
                let e = &$series.entries[i];
                r.record(
                    topic,
                    0,
                    e.seq as u64,
                    e.log_time_ns,
                    e.publish_time_ns,
                    &e.msg,
                )
                .expect("record")
            }};
        }
        match topic {
            Topic::Sensors => put!(m.sensors),
            Topic::Truth => put!(m.truth),
            Topic::Estimate => put!(m.estimate),
            Topic::WrenchAbs => put!(m.wrench_abs),
            Topic::WrenchRel => put!(m.wrench_rel),
            Topic::Supervision => put!(m.supervision),
            Topic::Coils => put!(m.coils),
            Topic::Heartbeat => put!(m.heartbeat),
            Topic::Health => put!(m.health),
            Topic::Trace => put!(m.trace),
        }
    }
    let stats = r.finish(RunEnd::default()).expect("finish");
    (stats.file_bytes, start.elapsed().as_secs_f64())
}

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: compression RECORDING.mcap");
        std::process::exit(2);
    };
    let rec = match replay::read(std::path::Path::new(&path)) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let n = rec.message_count();
    println!("{n} messages, {} ticks", rec.messages.coils.len());
    let mut raw = 0;
    for c in Compression::ALL {
        let name = c.name();
        let out = std::env::temp_dir().join(format!("maglev-compression-{name}.mcap"));
        let (bytes, s) = rerecord(&rec, c, &out);
        if raw == 0 {
            raw = bytes;
        }
        println!(
            "{name:<5} {:>8.1} MB  ratio {:.2}  {:.2} s  {:.0} MB/s of file, {:.2} µs per message",
            bytes as f64 / 1e6,
            raw as f64 / bytes as f64,
            s,
            raw as f64 / 1e6 / s,
            s * 1e6 / n as f64
        );
        let _ = std::fs::remove_file(&out);
    }
}
