//! `maglev report`: a recording's summary (the same JSON as the live run's)
//! and plots, from the recording alone.

use std::path::PathBuf;

use crate::cli::{check_writable, say, write_json, write_plots, Outcome, Usage};
use crate::cmd::replay::read_recording;

#[derive(clap::Args)]
pub struct ReportArgs {
    /// The recording (an MCAP file written by `maglev run`).
    pub file: PathBuf,
    /// Write the summary JSON here.
    #[arg(long, value_name = "F.json")]
    pub summary: Option<PathBuf>,
    /// Write PNG plots into this directory.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
}

pub fn run(a: ReportArgs) -> Outcome {
    check_writable(&a.summary)?;
    let rec = read_recording(&a.file, false)?;
    for t in [msgs::Topic::Truth, msgs::Topic::Coils] {
        if rec.messages.count(t) == 0 {
            return Err(Usage(format!(
                "{}: no messages on {}, which the report needs",
                a.file.display(),
                t.channel()
            )));
        }
    }
    let result = maglev_analysis::recorded(&rec);
    say(&result.summary.table());
    say(&format!(
        "from {}: {} messages, {} of {} ticks whole{}\n",
        a.file.display(),
        rec.message_count(),
        rec.messages.coils.len(),
        rec.run.ticks,
        if rec.end.is_none() {
            ", no end record (the run did not end normally)"
        } else {
            ""
        }
    ));
    if a.summary.is_some() {
        write_json(&a.summary, &result.summary)?;
    }
    if let Some(dir) = &a.plots {
        write_plots(dir, &result, None)?;
    }
    if let Some(why) = &rec.truncated {
        return Err(Usage(format!("{why}; the readable part was reported")));
    }
    Ok(Ok(()))
}
