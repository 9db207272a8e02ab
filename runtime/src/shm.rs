//! Shared memory that cannot run out under a running stage.
//!
//! iceoryx2 keeps every segment in `/dev/shm` (a tmpfs) as a sparse file: a page gets its
//! memory when it is first written. When the tmpfs is full that first write is a SIGBUS,
//! wherever it happens: while iceoryx2 sets a service up, or minutes later in the 1 kHz loop
//! the first time a sample slot is used. Measured here with a 64 KiB `/dev/shm`: the supervisor
//! itself died by SIGBUS; with 256 KiB the ethercat stage did at start.
//!
//! Two defences:
//!
//! - [`ensure_free`] (called by [`crate::create_node`] for every node) refuses to start when
//!   `/dev/shm` has less than [`MIN_FREE_BYTES`] free, with an error that says so, instead of a
//!   SIGBUS somewhere inside iceoryx2;
//! - [`populate`] (called by [`crate::Stage::ready`]) gives every page of this process's
//!   writable touchplan segments its memory now (`madvise(MADV_POPULATE_WRITE)`, Linux 5.14:
//!   allocation without writing, so it is safe beside other processes using the segment). A
//!   full tmpfs is then an error at start, never a SIGBUS in the cycle.

use std::path::Path;

/// The free space a process needs in `/dev/shm` to start (a stage's node, heartbeat and ports
/// take up to about 1.5 MiB; measured with `config/launch/sim.toml`).
pub const MIN_FREE_BYTES: u64 = 4 << 20;

/// Where iceoryx2 keeps its segments.
pub const SHM_DIR: &str = "/dev/shm";

/// `MADV_POPULATE_WRITE` (Linux 5.14); not yet in every libc crate version.
const MADV_POPULATE_WRITE: libc::c_int = 23;

/// Errors of this module.
#[derive(Debug, thiserror::Error)]
pub enum ShmError {
    /// Too little free space to start.
    #[error(
        "{dir} has {free_kib} KiB free of {total_kib} KiB; a touchplan process needs at least \
         {need_kib} KiB for its shared memory: free space or enlarge {dir} (e.g. `mount -o \
         remount,size=256m {dir}`)"
    )]
    TooLittle {
        /// The directory.
        dir: String,
        /// Free (KiB).
        free_kib: u64,
        /// Size (KiB).
        total_kib: u64,
        /// Needed (KiB).
        need_kib: u64,
    },
    /// A segment's pages could not be given memory: the tmpfs is full.
    #[error(
        "cannot give the shared memory segment {path} ({kib} KiB) its memory: {reason}; {dir} has \
         {free_kib} KiB free"
    )]
    Exhausted {
        /// The segment.
        path: String,
        /// Its mapped size (KiB).
        kib: u64,
        /// The error of madvise.
        reason: std::io::Error,
        /// The directory.
        dir: String,
        /// Free (KiB) after the failure.
        free_kib: u64,
    },
    /// statvfs or /proc/self/maps failed.
    #[error("cannot inspect {what}: {reason}")]
    Inspect {
        /// What.
        what: String,
        /// Why.
        reason: std::io::Error,
    },
}

/// Free and total bytes of the file system at `dir`.
pub fn space(dir: &Path) -> Result<(u64, u64), ShmError> {
    let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()).map_err(|_| {
        ShmError::Inspect {
            what: dir.display().to_string(),
            reason: std::io::Error::from(std::io::ErrorKind::InvalidInput),
        }
    })?;
    // SAFETY: statvfs writes into the zeroed struct we own; the path is NUL-terminated.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return Err(ShmError::Inspect {
            what: dir.display().to_string(),
            reason: std::io::Error::last_os_error(),
        });
    }
    let frsize = st.f_frsize as u64;
    Ok((st.f_bavail as u64 * frsize, st.f_blocks as u64 * frsize))
}

/// Fails when `/dev/shm` has less than `need` bytes free. A system without `/dev/shm` passes
/// (iceoryx2 reports its own error then).
pub fn ensure_free(need: u64) -> Result<(), ShmError> {
    let dir = Path::new(SHM_DIR);
    let Ok((free, total)) = space(dir) else {
        return Ok(());
    };
    if free < need {
        return Err(ShmError::TooLittle {
            dir: SHM_DIR.into(),
            free_kib: free >> 10,
            total_kib: total >> 10,
            need_kib: need >> 10,
        });
    }
    Ok(())
}

/// What [`populate`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Populated {
    /// Writable touchplan mappings found.
    pub mappings: usize,
    /// Their bytes.
    pub bytes: u64,
    /// The kernel lacks `MADV_POPULATE_WRITE` (older than 5.14): nothing was done.
    pub unsupported: bool,
}

/// Gives every page of this process's writable mappings of `/dev/shm/<prefix>*` its memory now
/// (see the module docs). Read-only mappings are the writer's to populate.
pub fn populate(prefix: &str) -> Result<Populated, ShmError> {
    let maps = std::fs::read_to_string("/proc/self/maps").map_err(|e| ShmError::Inspect {
        what: "/proc/self/maps".into(),
        reason: e,
    })?;
    let want = format!("{SHM_DIR}/{prefix}");
    let mut done = Populated::default();
    for line in maps.lines() {
        // start-end perms offset dev inode path
        let mut f = line.split_whitespace();
        let (Some(range), Some(perms)) = (f.next(), f.next()) else {
            continue;
        };
        let Some(path) = f.nth(3) else {
            continue;
        };
        if !path.starts_with(&want) || perms.as_bytes().get(1) != Some(&b'w') {
            continue;
        }
        let Some((a, b)) = range.split_once('-') else {
            continue;
        };
        let (Ok(start), Ok(end)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16))
        else {
            continue;
        };
        let len = end.saturating_sub(start);
        // SAFETY: the range is one of this process's own mappings (from /proc/self/maps);
        // MADV_POPULATE_WRITE only faults its pages in, it does not change their contents.
        let rc = unsafe { libc::madvise(start as *mut libc::c_void, len, MADV_POPULATE_WRITE) };
        if rc != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EINVAL) && done.mappings == 0 {
                // An older kernel: nothing to be done, nothing lost.
                done.unsupported = true;
                return Ok(done);
            }
            let free = space(Path::new(SHM_DIR)).map_or(0, |(f, _)| f);
            return Err(ShmError::Exhausted {
                path: path.into(),
                kib: (len as u64) >> 10,
                reason: e,
                dir: SHM_DIR.into(),
                free_kib: free >> 10,
            });
        }
        done.mappings += 1;
        done.bytes += len as u64;
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_space_of_dev_shm_is_known() {
        let (free, total) = space(Path::new(SHM_DIR)).expect("statvfs /dev/shm");
        assert!(total > 0 && free <= total);
        assert!(ensure_free(0).is_ok());
        let e = ensure_free(u64::MAX).expect_err("nobody has 16 EiB");
        assert!(e.to_string().contains("/dev/shm has"), "{e}");
    }

    #[test]
    fn populating_touches_only_our_writable_segments() {
        // A segment of our own, mapped writable.
        let name = format!("tp-populate-test-{}", std::process::id());
        let path = format!("{SHM_DIR}/{name}");
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .expect("create");
        file.set_len(1 << 20).expect("size");
        use std::os::fd::AsRawFd;
        // SAFETY: a fresh shared mapping of our own file, unmapped below.
        let addr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                1 << 20,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        assert_ne!(addr, libc::MAP_FAILED);
        let used = |p: &str| {
            use std::os::unix::fs::MetadataExt;
            std::fs::metadata(p).expect("stat").blocks() * 512
        };
        assert_eq!(used(&path), 0, "sparse before");
        let done = populate(&name).expect("populate");
        if !done.unsupported {
            assert_eq!(done.mappings, 1);
            assert_eq!(done.bytes, 1 << 20);
            assert!(used(&path) >= 1 << 20, "pages allocated");
        }
        // Another prefix: untouched.
        assert_eq!(populate("no-such-prefix-").expect("none").mappings, 0);
        // SAFETY: unmapping what we mapped.
        unsafe { libc::munmap(addr, 1 << 20) };
        std::fs::remove_file(&path).expect("remove");
    }
}
