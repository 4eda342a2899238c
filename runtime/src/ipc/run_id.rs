//! A run's name ([`RunId`]) and what it owns: every iceoryx2 service of a run
//! is named `maglev/<run>/…` and every file iceoryx2 makes for it starts with
//! `mglv<run>_`, so a run can be told from every other, checked for what it
//! left behind ([`leftover_files`]), and cleaned up after a crash
//! ([`sweep_stale_runs`]). iceoryx2's root is the user's private directory
//! (`private`), its objects in `/dev/shm` are 0600 (`shm`).

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use iceoryx2::prelude::*;

use super::error::{ice, IpcError};
use super::private::{self, ICEORYX_DIR, LAUNCHER_FILE};
use super::shm;

/// Where POSIX shared memory lives on Linux, for every user alike.
pub const SHM_DIR: &str = "/dev/shm";

/// The name of one run: the prefix of every service and shared-memory file it
/// creates. It also knows which temp directory holds the user's private
/// directory (by default the process's own, `$TMPDIR` or `/tmp`, which a
/// launcher's children inherit); a test can name another ([`RunId::under`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunId {
    id: String,
    tmp: Option<PathBuf>,
}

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
            Ok(RunId {
                id: s.to_string(),
                tmp: None,
            })
        } else {
            Err(IpcError::BadRunId(s.to_string()))
        }
    }

    /// A fresh id: 64 random bits from the kernel, base 36, so that no other
    /// user can guess a run's names and make its files first (the process id
    /// and the wall clock, should the kernel refuse).
    pub fn fresh() -> RunId {
        let mut bytes = [0u8; 8];
        // SAFETY: getrandom(2) writes at most `bytes.len()` bytes into it.
        let got = unsafe { libc::getrandom(bytes.as_mut_ptr().cast(), bytes.len(), 0) };
        let value = if got == bytes.len() as isize {
            u64::from_ne_bytes(bytes)
        } else {
            let nanos = SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0);
            nanos ^ ((std::process::id() as u64) << 40)
        };
        RunId {
            id: base36(value),
            tmp: None,
        }
    }

    /// The same run, its private directory under `tmp` rather than this
    /// process's temp directory (a test looking at a run whose launcher had
    /// another `$TMPDIR`).
    pub fn under(mut self, tmp: &Path) -> RunId {
        self.tmp = Some(tmp.to_path_buf());
        self
    }

    /// The temp directory holding the user's private directory.
    pub fn temp_dir(&self) -> PathBuf {
        self.tmp.clone().unwrap_or_else(std::env::temp_dir)
    }

    /// The run's directory (specs, reports), whether or not it exists.
    pub fn run_dir(&self) -> PathBuf {
        private::private_dir_in(&self.temp_dir()).join(format!(
            "{}{}",
            private::RUN_DIR_PREFIX,
            self.id
        ))
    }

    /// Make the run's directory, 0700, with this process as its launcher.
    pub fn create_run_dir(&self) -> Result<PathBuf, IpcError> {
        private::create_run_dir(&self.temp_dir(), &self.id)
    }

    /// iceoryx2's root for this run (the user's, not only this run's): in
    /// the private directory under `/tmp`, whatever `$TMPDIR` says, because
    /// iceoryx2 puts its event sockets there and a socket's path must fit in
    /// 108 bytes (under a test's `$TMPDIR` it did not: `ResourceCreationFailed`).
    pub fn iceoryx_root(&self) -> PathBuf {
        private::private_dir_in(Path::new(private::SYSTEM_TMP)).join(ICEORYX_DIR)
    }

    pub fn as_str(&self) -> &str {
        &self.id
    }

    /// The prefix of every file iceoryx2 creates for this run.
    pub fn file_prefix(&self) -> String {
        format!("mglv{}_", self.id)
    }

    /// iceoryx2's configuration for this run: its prefix, and its root in the
    /// user's private directory (made and verified here; refused if it is
    /// not private).
    pub fn config(&self) -> Result<Config, IpcError> {
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(self.file_prefix().as_bytes()).map_err(ice("file prefix"))?;
        let root = private::ensure_iceoryx_root(Path::new(private::SYSTEM_TMP))?;
        let mut bytes = root.into_os_string().into_encoded_bytes();
        bytes.push(b'/');
        config
            .global
            .set_root_path(&iceoryx2::prelude::Path::new(&bytes).map_err(ice("root path"))?);
        Ok(config)
    }

    /// [`RunId::config`] for making a node: first the run's node counter,
    /// made private to this user before iceoryx2 would make it open to all
    /// (`shm`).
    pub fn node_config(&self) -> Result<Config, IpcError> {
        let config = self.config()?;
        shm::claim_node_counter(self)?;
        Ok(config)
    }

    /// Check the run's objects in `/dev/shm`: all this user's, none open to
    /// others (set to 0600 if so). Returns how many had to be.
    pub fn make_private(&self) -> Result<usize, IpcError> {
        shm::make_private(self)
    }

    /// The iceoryx2 service of `topic` in this run.
    pub fn service_name(&self, topic: &str) -> Result<ServiceName, IpcError> {
        let name = format!("maglev/{}/{topic}", self.id);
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
        f.write_str(&self.id)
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
        // Never through a symbolic link: anyone can put one in /dev/shm.
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            out.extend(files_with_prefix(&path, prefix));
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path);
        }
    }
    out
}

/// What a run left: its objects in `/dev/shm`, its files in iceoryx2's
/// root, and its run directory.
pub fn leftover_files(run: &RunId) -> Vec<PathBuf> {
    let prefix = run.file_prefix();
    let mut files = files_with_prefix(Path::new(SHM_DIR), &prefix);
    files.extend(files_with_prefix(&run.iceoryx_root(), &prefix));
    let dir = run.run_dir();
    if std::fs::symlink_metadata(&dir).is_ok() {
        files.push(dir);
    }
    files
}

/// Clean up after runs that crashed (the launcher itself killed), this
/// user's only:
/// - every run directory whose launcher is gone (pid and start time) and
///   none of whose iceoryx2 nodes is alive: its dead nodes' resources, its
///   node counter and the directory are removed, at once;
/// - every other run (no directory: a replay's, a benchmark's) whose files
///   are all older than `min_age` and none of whose nodes is alive.
///
/// Returns the runs cleaned.
pub fn sweep_stale_runs(min_age: Duration) -> Vec<RunId> {
    sweep_stale_runs_in(&std::env::temp_dir(), min_age)
}

/// [`sweep_stale_runs`] for the private directory under `tmp`.
pub fn sweep_stale_runs_in(tmp: &Path, min_age: Duration) -> Vec<RunId> {
    let mut cleaned = Vec::new();
    let mut with_dir = Vec::new();
    for (id, dir) in private::run_dirs_in(tmp) {
        let Ok(run) = RunId::new(&id).map(|r| r.under(tmp)) else {
            continue;
        };
        with_dir.push(run.clone());
        let launcher = std::fs::read_to_string(dir.join(LAUNCHER_FILE));
        let gone = match &launcher {
            Ok(text) => !private::launcher_alive(text),
            // Made but not yet recorded, or recorded never: go by age.
            Err(_) => modified_before(&dir, min_age),
        };
        if gone && !has_live_nodes(&run) {
            let _ = run.remove_domain();
            if std::fs::remove_dir_all(&dir).is_ok() {
                cleaned.push(run);
            }
        }
    }
    for (run, newest) in runs_on_disk(tmp) {
        if with_dir.contains(&run) {
            continue;
        }
        let old = newest.elapsed().map(|a| a >= min_age).unwrap_or(false);
        if old && !has_live_nodes(&run) && run.remove_domain().is_ok() {
            cleaned.push(run);
        }
    }
    cleaned
}

/// Whether a node of `run` is alive, after removing the dead ones' resources.
/// A run whose nodes cannot be listed counts as having none alive.
fn has_live_nodes(run: &RunId) -> bool {
    matches!(run.clean_dead_nodes(), Ok(c) if c.alive > 0)
}

fn modified_before(path: &Path, age: Duration) -> bool {
    std::fs::symlink_metadata(path)
        .and_then(|m| m.modified())
        .map(|t| t.elapsed().map(|a| a >= age).unwrap_or(false))
        .unwrap_or(false)
}

/// Every run of this user's with files in `/dev/shm` or iceoryx2's root
/// under `tmp`, with the time its newest file was modified.
fn runs_on_disk(tmp: &Path) -> Vec<(RunId, SystemTime)> {
    let mut runs: Vec<(RunId, SystemTime)> = Vec::new();
    let mut files: Vec<PathBuf> = files_with_prefix(Path::new(SHM_DIR), "mglv")
        .into_iter()
        .filter(|p| shm::owned_by_us(p))
        .collect();
    files.extend(files_with_prefix(
        &private::private_dir_in(Path::new(private::SYSTEM_TMP)).join(ICEORYX_DIR),
        "mglv",
    ));
    for path in files {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let Some(id) = name
            .as_deref()
            .and_then(|n| n.strip_prefix("mglv"))
            .and_then(|n| n.split_once('_'))
            .and_then(|(id, _)| RunId::new(id).ok())
        else {
            continue;
        };
        let id = id.under(tmp);
        let modified = std::fs::symlink_metadata(&path)
            .and_then(|m| m.modified())
            .unwrap_or_else(|_| SystemTime::now());
        match runs.iter_mut().find(|(r, _)| *r == id) {
            Some((_, newest)) => *newest = (*newest).max(modified),
            None => runs.push((id, modified)),
        }
    }
    runs
}
