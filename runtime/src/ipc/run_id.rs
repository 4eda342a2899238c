//! A run's name ([`RunId`]) and what it owns: every iceoryx2 service of a run
//! is named `maglev/<run>/…` and every file iceoryx2 makes for it starts with
//! `mglv<run>_`, so a run can be told from every other, checked for what it
//! left behind ([`leftover_files`]), and cleaned up after a crash
//! ([`sweep_stale_runs`]).

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use iceoryx2::prelude::*;

use super::error::{ice, IpcError};

/// Where iceoryx2 keeps a run's files on Linux: shared memory, and its root
/// directory (nodes, services, event sockets).
pub const SHM_DIR: &str = "/dev/shm";
pub const ICEORYX_ROOT: &str = "/tmp/iceoryx2";

/// The name of one run: the prefix of every service and shared-memory file it
/// creates.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunId(String);

/// The iceoryx2 nodes of a run, after [`RunId::clean_dead_nodes`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NodeCensus {
    /// Dead nodes whose resources were removed.
    pub cleaned: usize,
    /// Nodes not known to be dead (alive, or not readable).
    pub alive: usize,
}

impl RunId {
    pub fn new(s: &str) -> Result<RunId, IpcError> {
        let ok = !s.is_empty()
            && s.len() <= 16
            && s.bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit());
        if ok {
            Ok(RunId(s.to_string()))
        } else {
            Err(IpcError::BadRunId(s.to_string()))
        }
    }

    /// A fresh id: the process id and the wall clock's nanoseconds, base 36.
    pub fn fresh() -> RunId {
        let nanos = SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let mixed = nanos ^ ((std::process::id() as u64) << 40);
        RunId(base36(mixed))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The prefix of every file iceoryx2 creates for this run.
    pub fn file_prefix(&self) -> String {
        format!("mglv{}_", self.0)
    }

    /// iceoryx2's configuration for this run.
    pub fn config(&self) -> Result<Config, IpcError> {
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(self.file_prefix().as_bytes()).map_err(ice("file prefix"))?;
        Ok(config)
    }

    /// The iceoryx2 service of `topic` in this run.
    pub fn service_name(&self, topic: &str) -> Result<ServiceName, IpcError> {
        let name = format!("maglev/{}/{topic}", self.0);
        ServiceName::new(&name).map_err(ice(format!("service name {name}")))
    }

    /// Remove what processes of this run that died left behind, and count
    /// the nodes of the run that are left.
    pub fn clean_dead_nodes(&self) -> Result<NodeCensus, IpcError> {
        let config = self.config()?;
        let mut census = NodeCensus::default();
        Node::<ipc::Service>::list(&config, |state| {
            match state {
                NodeState::Dead(view) => {
                    if view.try_remove_stale_resources().is_ok() {
                        census.cleaned += 1;
                    }
                }
                _ => census.alive += 1,
            }
            CallbackProgression::Continue
        })
        .map_err(ice("listing nodes"))?;
        Ok(census)
    }

    /// Remove what processes of this run that died left behind. Returns how
    /// many dead processes were cleaned up.
    pub fn remove_stale_resources(&self) -> Result<usize, IpcError> {
        self.clean_dead_nodes().map(|c| c.cleaned)
    }

    /// Remove the run's last file: iceoryx2's per-domain node counter, which
    /// outlives every node by design. Call only when no process of this run
    /// is left (the launcher, after its children have ended and its own
    /// ports are gone).
    pub fn remove_domain(&self) -> Result<(), IpcError> {
        let config = self.config()?;
        // SAFETY: the caller guarantees no process uses this run's domain; no
        // other run shares it (the domain is named after the run).
        unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
            .map(|_| ())
            .map_err(ice("removing the domain's node counter"))
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

fn base36(mut v: u64) -> String {
    const DIGITS: &[u8] = b"0123456789abcdefghijklmnopqrstuvwxyz";
    let mut out = Vec::new();
    loop {
        out.push(DIGITS[(v % 36) as usize]);
        v /= 36;
        if v == 0 {
            break;
        }
    }
    out.reverse();
    String::from_utf8(out).unwrap_or_default()
}

/// Every file under `dir` (recursively) whose name starts with `prefix`.
pub fn files_with_prefix(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.is_dir() {
            out.extend(files_with_prefix(&path, prefix));
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path);
        }
    }
    out
}

/// Every file in `/dev/shm` and `/tmp/iceoryx2` whose name starts with `prefix`.
fn iceoryx_files(prefix: &str) -> Vec<PathBuf> {
    let mut files = files_with_prefix(Path::new(SHM_DIR), prefix);
    files.extend(files_with_prefix(Path::new(ICEORYX_ROOT), prefix));
    files
}

/// What a run left in `/dev/shm` and `/tmp/iceoryx2`.
pub fn leftover_files(run: &RunId) -> Vec<PathBuf> {
    iceoryx_files(&run.file_prefix())
}

/// Clean up after runs that crashed (the launcher itself killed): every run
/// whose files are all older than `min_age` and none of whose processes is
/// alive. Returns the runs cleaned.
pub fn sweep_stale_runs(min_age: Duration) -> Vec<RunId> {
    let mut cleaned = Vec::new();
    for (run, newest) in runs_on_disk() {
        let old = newest.elapsed().map(|a| a >= min_age).unwrap_or(false);
        if !old {
            continue;
        }
        // A run whose nodes cannot be listed counts as having none alive.
        let alive = matches!(run.clean_dead_nodes(), Ok(c) if c.alive > 0);
        if !alive && run.remove_domain().is_ok() {
            cleaned.push(run);
        }
    }
    cleaned
}

/// Every run with files in `/dev/shm` or `/tmp/iceoryx2`, with the time its
/// newest file was modified.
fn runs_on_disk() -> Vec<(RunId, SystemTime)> {
    let mut runs: Vec<(RunId, SystemTime)> = Vec::new();
    for path in iceoryx_files("mglv") {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let Some(id) = name
            .as_deref()
            .and_then(|n| n.strip_prefix("mglv"))
            .and_then(|n| n.split_once('_'))
            .and_then(|(id, _)| RunId::new(id).ok())
        else {
            continue;
        };
        let modified = std::fs::metadata(&path)
            .and_then(|m| m.modified())
            .unwrap_or_else(|_| SystemTime::now());
        match runs.iter_mut().find(|(r, _)| *r == id) {
            Some((_, newest)) => *newest = (*newest).max(modified),
            None => runs.push((id, modified)),
        }
    }
    runs
}
