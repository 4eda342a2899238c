//! `maglev bench record`: what recording costs a one-thread run, side by
//! side with the same run unrecorded, in one process.
//!
//! Each round runs table2 as `maglev run` does (the streaming analysis
//! included) unrecorded, then recorded with each chunk compression, in an
//! order that rotates from round to round so that every variant sees the
//! machine's load as often early as late. The figure is the median wall time
//! of each variant and its cost against the unrecorded median.

use std::path::PathBuf;
use std::time::Instant;

use maglev_analysis::Analysed;
use maglev_launch::config::Loaded;
use maglev_launch::record::RunRecorder;
use maglev_launch::sim::{RunOptions, Transport};
use maglev_launch::Run;
use replay::recorder::{Compression, RecorderOptions};
use serde::Serialize;

/// One way of running: unrecorded, or recorded with a compression.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Variant {
    /// `None`: not recorded.
    #[serde(serialize_with = "compression_name")]
    pub recorded: Option<Compression>,
}

fn compression_name<S: serde::Serializer>(
    c: &Option<Compression>,
    s: S,
) -> Result<S::Ok, S::Error> {
    s.serialize_str(c.map_or("unrecorded", Compression::name))
}

impl Variant {
    fn name(self) -> &'static str {
        self.recorded.map_or("unrecorded", Compression::name)
    }
}

/// The measured figures of one variant.
#[derive(Debug, Clone, Serialize)]
pub struct VariantFigures {
    pub variant: Variant,
    /// Wall time of each round (s), in round order.
    pub wall_s: Vec<f64>,
    pub median_wall_s: f64,
    /// Simulated seconds per wall second, from the median.
    pub real_time_factor: f64,
    /// Median wall time against the unrecorded median, minus one.
    pub cost: f64,
    /// Bytes of the recording (0 unrecorded).
    pub file_bytes: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RecordBench {
    pub scenario_s: f64,
    pub ticks: u64,
    pub rounds: usize,
    pub variants: Vec<VariantFigures>,
}

/// A recording in the temp directory, removed when dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// One run of `cfg` in one thread, as `maglev run` makes it: its wall time
/// (s) and the recording's size.
fn one_run(cfg: &Loaded, variant: Variant, scratch: &Scratch) -> anyhow::Result<(f64, u64)> {
    let opts = RunOptions {
        control_on: true,
        seed: 1,
    };
    // The last round's file goes before the clock starts: freeing a 200 MB
    // file's blocks takes 70–110 ms here, a cost of the file replaced, not
    // of this recording (docs/replay.md).
    let _ = std::fs::remove_file(&scratch.0);
    let start = Instant::now();
    let recorder = match variant.recorded {
        Some(compression) => Some(RunRecorder::create(
            &scratch.0,
            cfg,
            opts,
            Transport::InProcess,
            RecorderOptions {
                compression,
                ..Default::default()
            },
        )?),
        None => None,
    };
    let (_, stats) = Run::new(cfg, opts).record(recorder).analysed_each(|_| {})?;
    let wall_s = start.elapsed().as_secs_f64();
    match stats {
        Some(s) if s.dropped_per_tick() > 0 => anyhow::bail!(
            "the {} recording lost {} messages",
            variant.name(),
            s.dropped_per_tick()
        ),
        Some(s) => Ok((wall_s, s.file_bytes)),
        None => Ok((wall_s, 0)),
    }
}

/// `rounds` rounds of `cfg` unrecorded and recorded with every compression.
pub fn record(cfg: &Loaded, rounds: usize, progress: &dyn Fn(&str)) -> anyhow::Result<RecordBench> {
    let variants: Vec<Variant> = std::iter::once(None)
        .chain(Compression::ALL.into_iter().map(Some))
        .map(|recorded| Variant { recorded })
        .collect();
    let scratch = Scratch(
        std::env::temp_dir().join(format!("maglev-bench-record-{}.mcap", std::process::id())),
    );
    let mut walls = vec![Vec::new(); variants.len()];
    let mut bytes = vec![0; variants.len()];
    for round in 0..rounds {
        progress(&format!("round {} of {rounds}", round + 1));
        for j in 0..variants.len() {
            let i = (round + j) % variants.len();
            let (wall_s, file_bytes) = one_run(cfg, variants[i], &scratch)?;
            walls[i].push(wall_s);
            bytes[i] = file_bytes;
        }
    }
    let unrecorded = median(&walls[0]);
    let duration_s = cfg.scenario.duration_s;
    let figures = variants
        .iter()
        .zip(walls)
        .zip(bytes)
        .map(|((&variant, wall_s), file_bytes)| {
            let m = median(&wall_s);
            VariantFigures {
                variant,
                median_wall_s: m,
                real_time_factor: duration_s / m,
                cost: m / unrecorded - 1.0,
                wall_s,
                file_bytes,
            }
        })
        .collect();
    Ok(RecordBench {
        scenario_s: duration_s,
        ticks: Run::new(
            cfg,
            RunOptions {
                control_on: true,
                seed: 1,
            },
        )
        .ticks(),
        rounds,
        variants: figures,
    })
}

impl RecordBench {
    /// The table `maglev bench record` prints.
    pub fn table(&self) -> String {
        let mut out = format!(
            "table2, {} s ({} ticks) in one thread, {} rounds, median wall time\n\
             {:<12} {:>10} {:>11} {:>8} {:>10}\n",
            self.scenario_s,
            self.ticks,
            self.rounds,
            "",
            "wall (s)",
            "real time",
            "cost",
            "file (MB)"
        );
        for v in &self.variants {
            out += &format!(
                "{:<12} {:>10.3} {:>10.1}× {:>7.1}% {:>10.1}\n",
                v.variant.name(),
                v.median_wall_s,
                v.real_time_factor,
                100.0 * v.cost,
                v.file_bytes as f64 / 1e6
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    /// A short bench makes every variant, loses nothing, and an unrecorded
    /// run writes no file while a recorded one does.
    #[test]
    fn a_short_bench_measures_every_variant() {
        let cfg = super::super::table2(0.2, None).unwrap();
        let b = record(&cfg, 1, &|_| {}).unwrap();
        assert_eq!(b.variants.len(), 1 + Compression::ALL.len());
        assert_eq!(b.variants[0].file_bytes, 0);
        assert_eq!(b.variants[0].cost, 0.0);
        for v in &b.variants[1..] {
            assert!(v.file_bytes > 0, "{}", v.variant.name());
            assert_eq!(v.wall_s.len(), 1);
        }
        assert!(b.table().contains("lz4"));
    }
}
