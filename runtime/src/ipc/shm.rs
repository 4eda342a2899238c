//! A run's objects in `/dev/shm`, which POSIX shared memory puts in one flat
//! directory shared by every user (iceoryx2's root path does not move them):
//! they are kept to mode 0600 and to this user instead.
//!
//! What iceoryx2 0.10 creates there (read in iceoryx2-cal's
//! `dynamic_storage/posix_shared_memory.rs` and checked on a run, see
//! `docs/runtime.md`): every data segment, service and connection is 0600,
//! except the per-domain node counter (`GlobalManagementSegment`), which it
//! creates with `enable_global_access(true)`, i.e. 0666, with no setting to
//! change it. Any local user could open it and write the counter, or create
//! it first, and make every node of a starting run fail.
//!
//! So every process of a run makes the counter itself, before iceoryx2
//! does, at 0600 ([`claim_node_counter`]): the same name, size and contents
//! iceoryx2 gives it (the storage's version word, then the counter at 0),
//! which iceoryx2 then opens instead of creating its own. One that exists
//! already is used only if it is this user's and private. Should a later
//! iceoryx2 name or lay it out differently, [`make_private`] (the launcher,
//! after every process is up) still finds whatever is open to others and
//! sets it to 0600, and refuses a run one of whose objects is someone
//! else's; the test `the_node_counter_is_ours_and_iceoryx2_uses_it` fails.

use std::ffi::CString;
use std::io::Write;
use std::os::fd::FromRawFd;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use super::error::IpcError;
use super::private::euid;
use super::run_id::{files_with_prefix, RunId, SHM_DIR};

/// The node counter's name after the run's prefix: the SHA-1 of its type
/// name (`iceoryx2::node::global_management_segment::State`) in hex,
/// `_node`, and the version suffix of iceoryx2 0.10.0.
pub const NODE_COUNTER_NAME: &str =
    "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt";

/// iceoryx2's package version word for 0.10.0 (major << 32 | minor << 16 | patch):
/// a storage whose first word is 0 is still being made, and iceoryx2 waits.
const ICEORYX_VERSION: u64 = 10 << 16;

/// The path of the run's node counter in `/dev/shm`.
pub fn node_counter_path(run: &RunId) -> PathBuf {
    Path::new(SHM_DIR).join(format!("{}{NODE_COUNTER_NAME}", run.file_prefix()))
}

fn refuse(path: &Path, why: String) -> IpcError {
    IpcError::NotPrivate {
        path: path.display().to_string(),
        why,
    }
}

/// Check that the object at `path` is a regular file owned by this user.
fn verify_ours(path: &Path) -> Result<std::fs::Metadata, IpcError> {
    let md = std::fs::symlink_metadata(path).map_err(|e| refuse(path, e.to_string()))?;
    if !md.file_type().is_file() {
        return Err(refuse(path, "is not a regular file".into()));
    }
    if md.uid() != euid() {
        return Err(refuse(
            path,
            format!(
                "is owned by uid {}, not by this user (uid {})",
                md.uid(),
                euid()
            ),
        ));
    }
    Ok(md)
}

/// Make the run's node counter at 0600 unless it exists; one that exists is
/// accepted only if it is this user's and private to it.
pub fn claim_node_counter(run: &RunId) -> Result<(), IpcError> {
    let path = node_counter_path(run);
    let name = format!("/{}{NODE_COUNTER_NAME}", run.file_prefix());
    let cname = CString::new(name).map_err(|e| refuse(&path, e.to_string()))?;
    // Write-only until it is whole, as iceoryx2 does: an opener waits for it
    // to become readable.
    // SAFETY: shm_open(3) with a valid C string; the fd is owned below.
    let fd = unsafe {
        libc::shm_open(
            cname.as_ptr(),
            libc::O_CREAT | libc::O_EXCL | libc::O_RDWR | libc::O_NOFOLLOW | libc::O_CLOEXEC,
            0o200 as libc::mode_t,
        )
    };
    if fd < 0 {
        let err = std::io::Error::last_os_error();
        if err.kind() != std::io::ErrorKind::AlreadyExists {
            return Err(refuse(&path, format!("cannot be created: {err}")));
        }
        // Another process of this run made it (or is making it).
        let md = verify_ours(&path)?;
        if md.mode() & 0o077 != 0 {
            return Err(refuse(
                &path,
                format!("has mode {:04o}, not 0600", md.mode() & 0o7777),
            ));
        }
        return Ok(());
    }
    // SAFETY: fd is a fresh descriptor nobody else owns.
    let mut file = unsafe { std::fs::File::from_raw_fd(fd) };
    let mut contents = [0u8; 16];
    contents[..8].copy_from_slice(&ICEORYX_VERSION.to_ne_bytes());
    let made = file
        .write_all(&contents)
        .and_then(|_| file.set_permissions(std::fs::Permissions::from_mode(0o600)));
    if let Err(e) = made {
        // SAFETY: unlinking the name this call created.
        unsafe { libc::shm_unlink(cname.as_ptr()) };
        return Err(refuse(&path, format!("cannot be written: {e}")));
    }
    Ok(())
}

/// Every object of the run in `/dev/shm` must be this user's; those open to
/// group or others are set to 0600. Returns how many were.
pub fn make_private(run: &RunId) -> Result<usize, IpcError> {
    let mut fixed = 0;
    for path in files_with_prefix(Path::new(SHM_DIR), &run.file_prefix()) {
        let md = match verify_ours(&path) {
            Ok(md) => md,
            // Removed meanwhile (a port of a process that ended): nothing to do.
            Err(_) if std::fs::symlink_metadata(&path).is_err() => continue,
            Err(e) => return Err(e),
        };
        if md.mode() & 0o077 != 0 {
            // Not a symlink (checked above), and /dev/shm is sticky: only we
            // could have swapped it since.
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
                .map_err(|e| refuse(&path, format!("cannot be made private: {e}")))?;
            fixed += 1;
        }
    }
    Ok(fixed)
}

/// Whether a file in `/dev/shm` is this user's: a sweep never touches
/// another user's runs.
pub fn owned_by_us(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.uid() == euid())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::{Ipc, Wait};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    fn counter_value(run: &RunId) -> u32 {
        let bytes = std::fs::read(node_counter_path(run)).unwrap();
        u32::from_ne_bytes(bytes[8..12].try_into().unwrap())
    }

    #[test]
    fn the_node_counter_is_ours_and_iceoryx2_uses_it() {
        let run = RunId::fresh();
        let stop = Arc::new(AtomicBool::new(false));
        let a = Ipc::new(&run, "a", Wait::Block, stop.clone()).unwrap();
        let path = node_counter_path(&run);
        let md = std::fs::symlink_metadata(&path).unwrap();
        assert_eq!(md.mode() & 0o7777, 0o600);
        assert_eq!(md.uid(), euid());
        // iceoryx2 made no counter of its own: it counted on ours.
        let mgmt: Vec<PathBuf> = files_with_prefix(Path::new(SHM_DIR), &run.file_prefix())
            .into_iter()
            .filter(|p| p.to_string_lossy().ends_with("global_mgmt"))
            .collect();
        assert_eq!(mgmt, vec![path.clone()]);
        assert_eq!(counter_value(&run), 1);
        let b = Ipc::new(&run, "b", Wait::Block, stop).unwrap();
        assert_eq!(counter_value(&run), 2);
        // Nothing of the run in /dev/shm is open to anyone else.
        assert_eq!(make_private(&run).unwrap(), 0);
        drop((a, b));
        run.remove_domain().unwrap();
        assert_eq!(crate::ipc::leftover_files(&run), Vec::<PathBuf>::new());
    }

    #[test]
    fn an_open_object_of_the_run_is_made_private() {
        let run = RunId::fresh();
        let path = Path::new(SHM_DIR).join(format!("{}probe", run.file_prefix()));
        std::fs::write(&path, b"x").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o666)).unwrap();
        let fixed = make_private(&run);
        let mode = std::fs::metadata(&path).unwrap().mode() & 0o777;
        std::fs::remove_file(&path).unwrap();
        assert_eq!(fixed.unwrap(), 1);
        assert_eq!(mode, 0o600);
    }
}
