//! `touchplan-test-snoop`: a would-be intruder for the security tests. Run as another user
//! (`setpriv --reuid=nobody ...`), it watches directories (inotify, plus a rescan every
//! millisecond for what inotify coalesced) and tries to open every file whose name starts with
//! one of the given prefixes, read-only and read-write, the moment it appears. At SIGTERM (or
//! after `--duration`) it prints one line: `seen=N opened=M` and then every file it could
//! open, and exits 0.
//!
//! ```text
//! touchplan-test-snoop --dir /dev/shm --dir /tmp/x --prefix tp_ [--duration 10]
//! ```

use clap::Parser;
use std::collections::BTreeSet;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Args {
    /// Directories to watch (each must be readable by this user to be watched).
    #[arg(long = "dir", required = true)]
    dirs: Vec<PathBuf>,
    /// File-name prefixes of interest.
    #[arg(long = "prefix", required = true)]
    prefixes: Vec<String>,
    /// Stop after this many seconds (0 = at SIGTERM only).
    #[arg(long, default_value_t = 0.0)]
    duration: f64,
}

fn try_open(p: &Path) -> bool {
    let ro = std::fs::File::open(p).is_ok();
    let rw = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(p)
        .is_ok();
    ro || rw
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    touchplan_runtime::signals::block_termination_signals()?;
    let sig = touchplan_runtime::signals::termination_signalfd()?;
    // SAFETY: plain syscall, result checked.
    let ifd = unsafe { libc::inotify_init1(libc::IN_NONBLOCK | libc::IN_CLOEXEC) };
    anyhow::ensure!(
        ifd >= 0,
        "inotify_init1: {}",
        std::io::Error::last_os_error()
    );
    let mut watched = Vec::new();
    for d in &args.dirs {
        let c = std::ffi::CString::new(d.as_os_str().as_bytes())?;
        // SAFETY: valid descriptor and C string.
        let wd = unsafe {
            libc::inotify_add_watch(ifd, c.as_ptr(), libc::IN_CREATE | libc::IN_MOVED_TO)
        };
        if wd >= 0 {
            watched.push(d.clone());
        }
    }
    let interesting = |name: &[u8]| args.prefixes.iter().any(|p| name.starts_with(p.as_bytes()));
    let mut seen = BTreeSet::new();
    let mut opened = BTreeSet::new();
    let end =
        (args.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.duration));
    let mut buf = [0u8; 64 * 1024];
    let consider = |path: PathBuf, seen: &mut BTreeSet<PathBuf>, opened: &mut BTreeSet<PathBuf>| {
        if try_open(&path) {
            opened.insert(path.clone());
        }
        seen.insert(path);
    };
    loop {
        if touchplan_runtime::signals::read_signal(&sig).is_some()
            || end.is_some_and(|e| Instant::now() >= e)
        {
            break;
        }
        // SAFETY: reading into our buffer from our non-blocking descriptor.
        let n = unsafe { libc::read(ifd, buf.as_mut_ptr().cast(), buf.len()) };
        if n > 0 {
            let mut off = 0usize;
            while off + std::mem::size_of::<libc::inotify_event>() <= n as usize {
                // SAFETY: the kernel wrote whole events into the buffer.
                let ev: libc::inotify_event =
                    unsafe { std::ptr::read_unaligned(buf.as_ptr().add(off).cast()) };
                let name_start = off + std::mem::size_of::<libc::inotify_event>();
                let name_end = name_start + ev.len as usize;
                let raw = &buf[name_start..name_end.min(n as usize)];
                let name: Vec<u8> = raw.iter().copied().take_while(|b| *b != 0).collect();
                if interesting(&name) {
                    // The watch descriptor order matches `watched`.
                    if let Some(dir) = watched.get((ev.wd - 1) as usize) {
                        let p = dir.join(std::ffi::OsStr::from_bytes(&name));
                        consider(p, &mut seen, &mut opened);
                    }
                }
                off = name_end;
            }
        }
        for d in &args.dirs {
            if let Ok(rd) = std::fs::read_dir(d) {
                for e in rd.flatten() {
                    let name = e.file_name();
                    if interesting(name.as_bytes()) && !seen.contains(&e.path()) {
                        consider(e.path(), &mut seen, &mut opened);
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    println!(
        "seen={} opened={} watched={}",
        seen.len(),
        opened.len(),
        watched.len()
    );
    for p in &opened {
        println!("{}", p.display());
    }
    Ok(())
}
