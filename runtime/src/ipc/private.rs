//! The per-user private directory every run keeps its files in:
//! `<tmp>/maglev-<uid>`, mode 0700, owned by the user. In the one under the
//! temp directory (`$TMPDIR`, else `/tmp`): one directory per run launched
//! (`run-<id>/`: the specs, the latency reports, and `launcher`, the
//! launcher's pid and start time, by which a later launcher tells a crashed
//! run from a running one). In the one under `/tmp` (the same one unless
//! `$TMPDIR` is set): iceoryx2's root (`iceoryx2/`: nodes, services, event
//! sockets), at a path short enough for a socket's.
//!
//! Why: iceoryx2's default root, `/tmp/iceoryx2`, is shared by every user —
//! whoever creates it first owns it, and everything in it was readable by
//! all — and a run directory made in `/tmp` with default modes exposed every
//! spec. A directory is only ever used after checking, on the path itself
//! (never following a symbolic link), that it is a directory owned by this
//! user that nobody else can read or write; anything else is refused with
//! one line naming the path and the owner, never used and never "fixed".

use std::fs::{DirBuilder, OpenOptions};
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

use super::error::IpcError;

/// iceoryx2's root under the private directory.
pub const ICEORYX_DIR: &str = "iceoryx2";
/// The temp directory of iceoryx2's root: always this one, short enough for
/// the event sockets' paths (at most 108 bytes) whatever `$TMPDIR` is.
pub const SYSTEM_TMP: &str = "/tmp";
/// The name of a run's directory under the private directory: this, then the run id.
pub const RUN_DIR_PREFIX: &str = "run-";
/// The file in a run's directory that names the launcher: `<pid> <start time>`.
pub const LAUNCHER_FILE: &str = "launcher";

/// The effective user id: whose files these are.
pub fn euid() -> u32 {
    // SAFETY: geteuid(2) cannot fail and touches no memory.
    unsafe { libc::geteuid() }
}

/// The private directory under `tmp`, whether or not it exists.
pub fn private_dir_in(tmp: &Path) -> PathBuf {
    tmp.join(format!("maglev-{}", euid()))
}

fn refuse(path: &Path, why: String) -> IpcError {
    IpcError::NotPrivate {
        path: path.display().to_string(),
        why,
    }
}

/// Check that `dir` is a directory (not a symbolic link) owned by this user,
/// with no permission for group or others.
pub fn verify_private_dir(dir: &Path) -> Result<(), IpcError> {
    let md = std::fs::symlink_metadata(dir).map_err(|e| refuse(dir, e.to_string()))?;
    if md.file_type().is_symlink() {
        return Err(refuse(dir, "is a symbolic link".into()));
    }
    if !md.is_dir() {
        return Err(refuse(dir, "is not a directory".into()));
    }
    if md.uid() != euid() {
        return Err(refuse(
            dir,
            format!(
                "is owned by uid {}, not by this user (uid {}); someone else made it first",
                md.uid(),
                euid()
            ),
        ));
    }
    if md.mode() & 0o077 != 0 {
        return Err(refuse(
            dir,
            format!("has mode {:04o}, not 0700", md.mode() & 0o7777),
        ));
    }
    Ok(())
}

/// Make `dir` with mode 0700 unless it exists, then verify it.
fn ensure_dir(dir: &Path) -> Result<(), IpcError> {
    match DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(refuse(dir, format!("cannot be created: {e}"))),
    }
    verify_private_dir(dir)
}

/// The private directory under `tmp`, made if missing and verified. `tmp`
/// itself may be shared (like `/tmp`) only with the sticky bit, or another
/// user could rename our directory away and put theirs in its place.
pub fn ensure_private_dir(tmp: &Path) -> Result<PathBuf, IpcError> {
    let md = std::fs::metadata(tmp).map_err(|e| refuse(tmp, e.to_string()))?;
    let shared = md.mode() & 0o022 != 0;
    let sticky = md.mode() & 0o1000 != 0;
    if shared && !sticky {
        return Err(refuse(
            tmp,
            "is writable by group or others without the sticky bit".into(),
        ));
    }
    let dir = private_dir_in(tmp);
    ensure_dir(&dir)?;
    Ok(dir)
}

/// iceoryx2's root under the private directory of `tmp`, made if missing and
/// verified.
pub fn ensure_iceoryx_root(tmp: &Path) -> Result<PathBuf, IpcError> {
    let root = ensure_private_dir(tmp)?.join(ICEORYX_DIR);
    ensure_dir(&root)?;
    Ok(root)
}

/// Create `dir/name` with mode 0600 and write `bytes`: never through a
/// symbolic link and never over an existing file (`O_EXCL`, `O_NOFOLLOW`).
pub fn write_private_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// A process's start time in clock ticks since boot (`/proc/<pid>/stat`
/// field 22): with the pid, it names one process even after the pid is
/// reused. `None` when the process does not exist.
pub fn process_start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let after = &stat[stat.rfind(')')? + 1..];
    after.split_whitespace().nth(19)?.parse().ok()
}

/// Whether the process named by a `launcher` file's text is still running.
/// Text that cannot be read names no process.
pub fn launcher_alive(text: &str) -> bool {
    let mut parts = text.split_whitespace();
    let (Some(Ok(pid)), Some(Ok(start))) = (
        parts.next().map(str::parse::<u32>),
        parts.next().map(str::parse::<u64>),
    ) else {
        return false;
    };
    process_start_time(pid) == Some(start)
}

/// Make the run directory `run-<id>` (mode 0700) in the private directory of
/// `tmp` and record this process in it as the run's launcher. Fails if it
/// exists: a run directory is never reused.
pub fn create_run_dir(tmp: &Path, id: &str) -> Result<PathBuf, IpcError> {
    let dir = ensure_private_dir(tmp)?.join(format!("{RUN_DIR_PREFIX}{id}"));
    DirBuilder::new()
        .mode(0o700)
        .create(&dir)
        .map_err(|e| refuse(&dir, format!("cannot be created: {e}")))?;
    verify_private_dir(&dir)?;
    let pid = std::process::id();
    let start = process_start_time(pid).unwrap_or(0);
    write_private_file(
        &dir.join(LAUNCHER_FILE),
        format!("{pid} {start}\n").as_bytes(),
    )
    .map_err(|e| refuse(&dir, format!("cannot record the launcher: {e}")))?;
    Ok(dir)
}

/// The run directories in the private directory of `tmp`, with their run id
/// (as written in the name; not checked).
pub fn run_dirs_in(tmp: &Path) -> Vec<(String, PathBuf)> {
    let dir = private_dir_in(tmp);
    if verify_private_dir(&dir).is_err() {
        return Vec::new();
    }
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let id = name.strip_prefix(RUN_DIR_PREFIX)?.to_string();
            Some((id, e.path()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("runtime-private-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_private_directory_is_made_0700_and_reused() {
        let tmp = scratch("made");
        let dir = ensure_private_dir(&tmp).unwrap();
        let md = std::fs::symlink_metadata(&dir).unwrap();
        assert_eq!(md.mode() & 0o7777, 0o700);
        assert_eq!(md.uid(), euid());
        assert_eq!(ensure_private_dir(&tmp).unwrap(), dir);
        let root = ensure_iceoryx_root(&tmp).unwrap();
        assert_eq!(
            std::fs::metadata(root).unwrap().mode() & 0o7777,
            0o700,
            "iceoryx2's root"
        );
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    #[test]
    fn a_symlink_or_an_open_directory_is_refused_not_used() {
        let tmp = scratch("refused");
        let elsewhere = tmp.join("elsewhere");
        std::fs::create_dir(&elsewhere).unwrap();
        std::fs::set_permissions(&elsewhere, std::fs::Permissions::from_mode(0o700)).unwrap();
        std::os::unix::fs::symlink(&elsewhere, private_dir_in(&tmp)).unwrap();
        let e = ensure_private_dir(&tmp).unwrap_err().to_string();
        assert!(e.contains("symbolic link"), "{e}");
        assert!(!e.contains('\n'), "one line: {e}");
        std::fs::remove_file(private_dir_in(&tmp)).unwrap();

        std::fs::create_dir(private_dir_in(&tmp)).unwrap();
        std::fs::set_permissions(private_dir_in(&tmp), std::fs::Permissions::from_mode(0o755))
            .unwrap();
        let e = ensure_private_dir(&tmp).unwrap_err().to_string();
        assert!(e.contains("0755"), "{e}");
        // Refused, not repaired.
        let mode = std::fs::metadata(private_dir_in(&tmp)).unwrap().mode();
        assert_eq!(mode & 0o777, 0o755);
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    #[test]
    fn a_shared_temp_directory_without_the_sticky_bit_is_refused() {
        let tmp = scratch("nosticky");
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o777)).unwrap();
        assert!(ensure_private_dir(&tmp).is_err());
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o1777)).unwrap();
        assert!(ensure_private_dir(&tmp).is_ok());
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    #[test]
    fn a_run_directory_is_fresh_private_and_names_its_launcher() {
        let tmp = scratch("rundir");
        let dir = create_run_dir(&tmp, "abc").unwrap();
        assert_eq!(std::fs::metadata(&dir).unwrap().mode() & 0o7777, 0o700);
        let launcher = dir.join(LAUNCHER_FILE);
        assert_eq!(std::fs::metadata(&launcher).unwrap().mode() & 0o777, 0o600);
        assert!(launcher_alive(&std::fs::read_to_string(&launcher).unwrap()));
        assert!(create_run_dir(&tmp, "abc").is_err(), "never reused");
        assert_eq!(run_dirs_in(&tmp), vec![("abc".to_string(), dir.clone())]);
        // A file is never written through a symlink nor over another file.
        std::os::unix::fs::symlink(tmp.join("target"), dir.join("spec.json")).unwrap();
        assert!(write_private_file(&dir.join("spec.json"), b"{}").is_err());
        assert!(!tmp.join("target").exists());
        assert!(write_private_file(&launcher, b"1 2").is_err());
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    #[test]
    fn a_launcher_is_alive_only_with_its_own_start_time() {
        let me = std::process::id();
        let start = process_start_time(me).unwrap();
        assert!(launcher_alive(&format!("{me} {start}")));
        assert!(
            !launcher_alive(&format!("{me} {}", start + 1)),
            "pid reused"
        );
        assert!(!launcher_alive("garbage"));
        assert!(!launcher_alive(""));
    }
}
