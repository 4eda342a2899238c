//! Starting a run's processes: each node's spec written into the run
//! directory, the six children started on the shared [`Crew`], the start-up
//! handshake (each says `ready <name>`, or is named for not coming up), and
//! `go`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use runtime::crew::{describe_status, Crew};
use runtime::ipc::{self, RunId};
use runtime::process::{ChildArgs, Clock};

use super::ProcessOptions;
use crate::sim::NodeSpecs;

fn write_spec<T: serde::Serialize>(dir: &Path, name: &str, spec: &T) -> anyhow::Result<PathBuf> {
    let path = dir.join(format!("{name}.json"));
    let text = serde_json::to_string_pretty(spec)
        .with_context(|| format!("writing the spec of {name}"))?;
    // 0600, never over an existing file nor through a symbolic link.
    ipc::write_private_file(&path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Each process's spec file, in the order of `msgs::PROCESSES`.
pub(super) fn write_specs(dir: &Path, specs: &NodeSpecs) -> anyhow::Result<[PathBuf; 6]> {
    // Both loops share one controller spec (one file: a file is never rewritten).
    let controller = write_spec(dir, "controller", &specs.controller)?;
    Ok([
        write_spec(dir, "plant", &specs.plant)?,
        write_spec(dir, "estimator", &specs.estimator)?,
        write_spec(dir, "supervisor", &specs.supervisor)?,
        controller.clone(),
        controller,
        write_spec(dir, "allocator", &specs.allocator)?,
    ])
}

/// Start every process of the run on `crew`; their stdout lines reach
/// [`Crew::next_line`].
pub(super) fn spawn_all(
    crew: &mut Crew,
    exes: &[(&'static str, PathBuf)],
    spec_files: &[PathBuf],
    specs: &NodeSpecs,
    popts: &ProcessOptions,
    dir: &Path,
    run: &RunId,
) -> anyhow::Result<()> {
    for ((name, exe), spec) in exes.iter().zip(spec_files) {
        let args = ChildArgs {
            run: run.clone(),
            spec: spec.clone(),
            wait: popts.wait,
            rate_hz: specs.clock.rate_hz,
            ticks: specs.clock.ticks,
            latency: popts
                .measure_latency
                .then(|| dir.join(format!("{name}.latency.json"))),
            clock: popts.clock,
        };
        let mut command = Command::new(exe);
        command.args(args.to_args()).stderr(Stdio::inherit());
        crew.spawn(name, &mut command)
            .with_context(|| format!("starting {}", exe.display()))?;
    }
    Ok(())
}

/// Wait until every process has said `ready`, naming the ones that did not
/// within the start-up timeout or ended meanwhile.
pub(super) fn handshake(crew: &mut Crew, timeout: Duration) -> anyhow::Result<()> {
    let deadline = Instant::now() + timeout;
    let mut ready = vec![false; crew.members().len()];
    while !ready.iter().all(|r| *r) {
        if ipc::signalled() {
            bail!("interrupted during start-up");
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            let missing: Vec<&str> = crew
                .members()
                .iter()
                .zip(&ready)
                .filter(|(_, r)| !**r)
                .map(|(m, _)| m.name.as_str())
                .collect();
            bail!(
                "process {} did not come up within {:.1} s",
                missing.join(", "),
                timeout.as_secs_f64()
            );
        }
        match crew.next_line(left.min(Duration::from_millis(20))) {
            Ok((i, Some(line))) if line.trim() == format!("ready {}", crew.members()[i].name) => {
                ready[i] = true;
            }
            Ok((i, Some(line))) => {
                eprintln!("{}: {line}", crew.members()[i].name);
            }
            Ok((i, None)) => {
                // Its stdout closed: it is ending. Name it with its status.
                let m = &mut crew.members_mut()[i];
                let st = m.child.wait().ok();
                m.status = st;
                bail!(
                    "process {} ended during start-up with {}",
                    m.name,
                    st.map(describe_status)
                        .unwrap_or_else(|| "unknown status".into())
                );
            }
            // An end seen before its closed stdout: named the same way.
            Err(_) => crew.check(true).map_err(|e| {
                anyhow::anyhow!(
                    "process {} ended during start-up with {}",
                    e.name,
                    describe_status(e.status)
                )
            })?,
        }
    }
    Ok(())
}

/// Tell every process to go. Real time: tick 0 begins a little after `go`,
/// the same instant for all.
pub(super) fn go(crew: &mut Crew, clock: Clock) -> anyhow::Result<()> {
    let go_line = match clock {
        Clock::Lockstep => "go\n".to_string(),
        Clock::Realtime => format!("go {}\n", ipc::mono_ns() + 20_000_000),
    };
    for m in crew.members_mut() {
        if let Some(s) = &mut m.stdin {
            s.write_all(go_line.as_bytes())
                .and_then(|_| s.flush())
                .with_context(|| format!("telling {} to go", m.name))?;
        }
    }
    Ok(())
}
