//! `maglev fuzz recording|config`: damaged inputs fed, in this process, to
//! the recording reader (`replay::read_bytes`, what `maglev replay` and
//! `maglev report` read files with) or to the configuration and scenario
//! loader (`cli::load`, what `maglev run --config/--scenario` uses). Each
//! case must end in a value or a one-line error: a panic, a message of more
//! than one line, a changed recording read as a clean one (every byte of a
//! recording is under a CRC), or a peak resident memory over the reader's
//! stated bound fails the run (exit 1). Deterministic for a seed: case `i`
//! is drawn from (seed, i) alone.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::Instant;

use replay::mutate::{mutate, Mutation, Rng};

use crate::cli::{say, usage, Outcome, Usage};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// The MCAP recording reader.
    Recording,
    /// The configuration and scenario loader.
    Config,
}

#[derive(clap::Args)]
pub struct FuzzArgs {
    /// What to feed damaged inputs to.
    #[arg(value_enum)]
    pub target: Target,
    /// How many damaged inputs.
    #[arg(long, default_value_t = 10_000)]
    pub cases: u64,
    /// Seed of the mutations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A valid input to damage (default: small recordings written for the
    /// purpose, uncompressed, LZ4 and Zstandard; for config, the built-in
    /// configuration and scenarios).
    #[arg(long, value_name = "FILE")]
    pub corpus: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Peak resident memory allowed for the configuration loader: its base and
/// what a configuration of at most `MAX_FILE_BYTES` (1 MiB) can grow to as
/// parsed tables (measured: under 5 MiB for the built-in files).
const CONFIG_RSS_BOUND: u64 = replay::reader::BASE_RSS + (64 << 20);

/// How each case ended.
#[derive(Default)]
struct Tally {
    clean: u64,
    damaged: u64,
    errors: u64,
    panics: u64,
    /// Changed, every CRC kept, and read as a clean recording.
    undetected: u64,
    multi_line: u64,
    /// The first case of each failure, to run again.
    first_failure: Option<String>,
    by_mutation: std::collections::BTreeMap<Mutation, u64>,
}

impl Tally {
    fn fail(&mut self, case: u64, what: &str) {
        if self.first_failure.is_none() {
            self.first_failure = Some(format!("case {case}: {what}"));
        }
    }
}

pub fn run(a: FuzzArgs) -> Outcome {
    let corpus = corpus(&a)?;
    let bar = if a.quiet || a.cases < 2000 {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(a.cases)
    };
    // A panic is counted and its message kept, not printed mid-bar.
    let last_panic = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let keep = last_panic.clone();
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if let Ok(mut p) = keep.lock() {
            *p = one_line(&info.to_string());
        }
    }));
    let scratch = std::env::temp_dir().join(format!("maglev-fuzz-{}", std::process::id()));
    let start = Instant::now();
    let mut t = Tally::default();
    let mut longest = 0usize;
    for case in 0..a.cases {
        // Each case from (seed, case) alone, so one can be replayed.
        let mut rng = Rng::new(a.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ case);
        let base = &corpus[rng.below(corpus.len())];
        let donor = &corpus[rng.below(corpus.len())];
        let (kind, mut bytes) = mutate(&base.1, &donor.1, &mut rng);
        // Half the configuration cases are damaged as TOML instead: values
        // out of their range reach the checks behind the parser.
        if a.target == Target::Config && rng.below(2) == 0 {
            if let Some(b) = toml_mutation(&base.1, &mut rng) {
                bytes = b;
            }
        }
        *t.by_mutation.entry(kind).or_default() += 1;
        longest = longest.max(bytes.len());
        let outcome = match a.target {
            Target::Recording => catch_unwind(|| recording_case(&bytes)),
            Target::Config => {
                catch_unwind(AssertUnwindSafe(|| config_case(&scratch, &base.0, &bytes)))
            }
        };
        match outcome {
            Err(_) => {
                t.panics += 1;
                let why = last_panic.lock().map(|p| p.clone()).unwrap_or_default();
                t.fail(case, &format!("{kind:?} of {}: panic: {why}", base.0));
            }
            Ok(Case::Error(e)) | Ok(Case::Damaged(e)) if e.contains('\n') => {
                t.multi_line += 1;
                t.fail(case, &format!("a message of several lines: {e:?}"));
            }
            Ok(Case::Error(_)) => t.errors += 1,
            Ok(Case::Damaged(_)) => t.damaged += 1,
            Ok(Case::Clean) => {
                t.clean += 1;
                if a.target == Target::Recording && kind.keeps_crcs() && bytes != base.1 {
                    t.undetected += 1;
                    t.fail(case, &format!("{kind:?} of {} read as clean", base.0));
                }
            }
        }
        if case % 256 == 0 {
            bar.set_position(case);
        }
    }
    bar.finish_and_clear();
    std::panic::set_hook(hook);
    let _ = std::fs::remove_file(&scratch);
    let wall = start.elapsed().as_secs_f64();
    let rss = max_rss_bytes();
    let bound = match a.target {
        Target::Recording => replay::reader::memory_bound(longest as u64),
        Target::Config => CONFIG_RSS_BOUND,
    };
    let mib = |b: u64| b as f64 / (1 << 20) as f64;
    let kinds: Vec<String> = t
        .by_mutation
        .iter()
        .map(|(k, n)| format!("{k:?} {n}"))
        .collect();
    say(&format!(
        "fuzz {}: {} cases (seed {}) in {wall:.1} s: {} read clean, {} read with the damage \
         reported, {} errors, {} panics, {} changed files read as clean, {} messages of \
         several lines; max RSS {:.1} MiB (bound {:.1} MiB)\n  mutations: {}\n",
        match a.target {
            Target::Recording => "recording",
            Target::Config => "config",
        },
        a.cases,
        a.seed,
        t.clean,
        t.damaged,
        t.errors,
        t.panics,
        t.undetected,
        t.multi_line,
        mib(rss),
        mib(bound),
        kinds.join(", ")
    ));
    let over = rss > bound;
    if t.panics + t.undetected + t.multi_line > 0 || over {
        let first = t.first_failure.unwrap_or_default();
        return Ok(Err(anyhow::anyhow!(
            "fuzz failed: {} panics, {} undetected, {} multi-line, RSS {}; first: {first}",
            t.panics,
            t.undetected,
            t.multi_line,
            if over { "over the bound" } else { "within" }
        )));
    }
    Ok(Ok(()))
}

enum Case {
    Clean,
    /// Read, with a damage notice.
    Damaged(String),
    Error(String),
}

fn recording_case(bytes: &[u8]) -> Case {
    match replay::read_bytes(Path::new("case.mcap"), bytes) {
        Ok(rec) => match rec.truncated {
            None => Case::Clean,
            Some(why) => Case::Damaged(why),
        },
        Err(e) => Case::Error(e.to_string()),
    }
}

/// A damaged configuration (`name` "config") or scenario, through the file
/// and the loader `maglev run --config FILE --scenario FILE` uses.
fn config_case(scratch: &Path, name: &str, bytes: &[u8]) -> Case {
    if std::fs::write(scratch, bytes).is_err() {
        return Case::Error("cannot write the scratch file".into());
    }
    let file = scratch.to_string_lossy().into_owned();
    let loaded = if name == "config" {
        crate::cli::load(&Some(file), "table2", &[])
    } else {
        crate::cli::load(&None, &file, &[])
    };
    match loaded {
        Ok(_) => Case::Clean,
        Err(e) => Case::Error(e.to_string()),
    }
}

/// The valid inputs, named.
fn corpus(a: &FuzzArgs) -> Result<Vec<(String, Vec<u8>)>, Usage> {
    if let Some(path) = &a.corpus {
        let bytes =
            std::fs::read(path).map_err(|e| Usage(format!("--corpus {}: {e}", path.display())))?;
        if bytes.is_empty() {
            return Err(Usage(format!("--corpus {}: empty", path.display())));
        }
        let name = match a.target {
            Target::Config if is_config(&bytes) => "config".to_string(),
            _ => path.display().to_string(),
        };
        return Ok(vec![(name, bytes)]);
    }
    match a.target {
        Target::Config => {
            let mut c = vec![(
                "config".to_string(),
                maglev_launch::config::Source::paper().text.into_bytes(),
            )];
            for (s, text) in maglev_launch::config::BUILTIN_SCENARIOS {
                c.push((format!("scenario {s}"), text.as_bytes().to_vec()));
            }
            Ok(c)
        }
        Target::Recording => {
            use replay::recorder::Compression;
            let dir = std::env::temp_dir();
            let mut c = Vec::new();
            for comp in [Compression::None, Compression::Lz4, Compression::Zstd] {
                let path = dir.join(format!(
                    "maglev-fuzz-corpus-{}-{}.mcap",
                    std::process::id(),
                    comp.name()
                ));
                replay::mutate::sample_recording(&path, 60, comp).map_err(usage)?;
                let bytes = std::fs::read(&path).map_err(usage)?;
                let _ = std::fs::remove_file(&path);
                c.push((format!("sample ({})", comp.name()), bytes));
            }
            Ok(c)
        }
    }
}

/// A configuration describes the platform; a scenario does not.
fn is_config(bytes: &[u8]) -> bool {
    String::from_utf8_lossy(bytes).contains("[platform]")
}

/// Values that break a key's meaning rather than its syntax.
const ODD_VALUES: [&str; 16] = [
    "1e308",
    "-1e308",
    "1e400",
    "nan",
    "inf",
    "-inf",
    "-0.0",
    "0",
    "-1",
    "1e-320",
    "9223372036854775808",
    "18446744073709551615",
    "\"x\"",
    "[]",
    "{}",
    "true",
];

/// A number of `bytes` (TOML text) replaced by an odd value, a line
/// dropped, or a line repeated; `None` if there is nothing to do it to.
fn toml_mutation(bytes: &[u8], rng: &mut Rng) -> Option<Vec<u8>> {
    let text = std::str::from_utf8(bytes).ok()?;
    let lines: Vec<&str> = text.lines().collect();
    let n = rng.below(lines.len());
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    match rng.below(3) {
        0 => {
            let line = out.get_mut(n)?;
            let (key, _) = line.split_once('=')?;
            *line = format!("{key}= {}", ODD_VALUES[rng.below(ODD_VALUES.len())]);
        }
        1 => {
            out.remove(n);
        }
        _ => out.insert(n, lines.get(n)?.to_string()),
    }
    Some((out.join("\n") + "\n").into_bytes())
}

fn one_line(s: &str) -> String {
    replay::reader::one_line(s)
}

/// This process's peak resident set (bytes), from `getrusage`.
pub fn max_rss_bytes() -> u64 {
    // SAFETY: getrusage writes the struct it is given and nothing else.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return 0;
    }
    // Linux reports kilobytes.
    (usage.ru_maxrss.max(0) as u64) * 1024
}
