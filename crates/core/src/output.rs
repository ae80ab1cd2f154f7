//! Writing output files safely: the data goes to a temporary file beside the destination, which is
//! renamed over it only when complete, so a failure never leaves a partial file. The file gets
//! the permissions a plain `File::create` would give it (read-write for everyone, less the
//! umask), not the owner-only ones of a temporary file.
//!
//! A temporary's name carries the writing process's id (`.facetalk-<pid>-<random>.tmp`), so that a
//! run resumed after a crash or a `SIGKILL` can remove the temporaries of processes that are gone
//! ([`remove_stale_temporaries`]) without touching those of a process still writing.

use std::io::Write;
use std::path::Path;

/// The start of every temporary's name.
const TEMP_PREFIX: &str = ".facetalk-";
/// The end of a temporary file's name.
const TEMP_SUFFIX: &str = ".tmp";

/// The name prefix of this process's temporaries: `.facetalk-<pid>-`.
pub fn temp_prefix() -> String {
    format!("{TEMP_PREFIX}{}-", std::process::id())
}

/// Writes `bytes` to `path` atomically (temporary file in the same directory, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(if dir.exists() {
            std::io::Error::new(
                std::io::ErrorKind::NotADirectory,
                format!("{} is not a directory", dir.display()),
            )
        } else {
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("the directory {} does not exist", dir.display()),
            )
        });
    }
    // The caller names the destination; keep only the cause (tempfile's messages name the
    // temporary file, which would only confuse).
    let plain = |e: std::io::Error| std::io::Error::new(e.kind(), e.kind().to_string());
    let mut builder = tempfile::Builder::new();
    let prefix = temp_prefix();
    builder.prefix(&prefix).suffix(TEMP_SUFFIX);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir).map_err(plain)?;
    tmp.write_all(bytes).map_err(plain)?;
    tmp.as_file().sync_all().map_err(plain)?;
    tmp.persist(path).map_err(|e| plain(e.error))?;
    Ok(())
}

/// Removes from `dir` the temporaries (files `.facetalk-<pid>-….tmp`, directories
/// `.facetalk-frames-<pid>-…`) of processes that no longer run, and returns how many it removed.
/// Those of running processes stay. Where a process cannot be looked up (not Unix), nothing is
/// removed.
pub fn remove_stale_temporaries(dir: &Path) -> std::io::Result<usize> {
    let mut removed = 0;
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(temporary_owner) else {
            continue;
        };
        if process_is_running(pid) != Some(false) {
            continue;
        }
        let path = entry.path();
        let result = if entry.file_type()?.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        match result {
            Ok(()) => removed += 1,
            // Another resumed run removed it first.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(removed)
}

/// The process id in a temporary's name: `.facetalk-<pid>-….tmp` or `.facetalk-frames-<pid>-…`.
fn temporary_owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix(TEMP_PREFIX)?;
    let (rest, is_file) = match rest.strip_prefix("frames-") {
        Some(rest) => (rest, false),
        None => (rest, true),
    };
    if is_file && !name.ends_with(TEMP_SUFFIX) {
        return None;
    }
    let (pid, _) = rest.split_once('-')?;
    pid.parse().ok()
}

/// Whether process `pid` runs (`None`: cannot tell).
#[cfg(unix)]
fn process_is_running(pid: u32) -> Option<bool> {
    let pid = libc::pid_t::try_from(pid).ok()?;
    if pid <= 0 {
        return None;
    }
    // SAFETY: `kill` with signal 0 sends nothing; it only checks that the process exists and
    // may be signalled. It reads no memory of ours.
    let status = unsafe { libc::kill(pid, 0) };
    if status == 0 {
        return Some(true);
    }
    match std::io::Error::last_os_error().raw_os_error() {
        Some(libc::ESRCH) => Some(false),
        // EPERM: it exists, under another user.
        _ => Some(true),
    }
}

/// Whether process `pid` runs (`None`: cannot tell).
#[cfg(not(unix))]
fn process_is_running(_pid: u32) -> Option<bool> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_whole_file_and_leaves_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        write_atomic(&path, b"hello").unwrap();
        write_atomic(&path, b"bye").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"bye");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        assert!(write_atomic(&dir.path().join("missing/out.bin"), b"x").is_err());
    }

    #[cfg(unix)]
    #[test]
    fn permissions_are_those_of_a_plainly_created_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain.bin");
        std::fs::File::create(&plain).unwrap();
        let atomic = dir.path().join("atomic.bin");
        write_atomic(&atomic, b"x").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&atomic), mode(&plain));
    }

    #[test]
    fn temporaries_name_their_process() {
        assert!(temp_prefix().starts_with(".facetalk-"));
        assert_eq!(temporary_owner(".facetalk-123-abc.tmp"), Some(123));
        assert_eq!(temporary_owner(".facetalk-frames-77-x1"), Some(77));
        assert_eq!(temporary_owner(".facetalk-123-abc"), None);
        assert_eq!(temporary_owner("talk.glb"), None);
        assert_eq!(temporary_owner(".facetalk-x-abc.tmp"), None);
    }

    #[cfg(unix)]
    #[test]
    fn only_the_temporaries_of_finished_processes_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        // A process that has exited: its id is free (until reused, which the test does not
        // wait for).
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let gone = child.id();
        child.wait().unwrap();
        let ours = dir.path().join(format!("{}x.tmp", temp_prefix()));
        let stale = dir.path().join(format!(".facetalk-{gone}-x.tmp"));
        let stale_frames = dir.path().join(format!(".facetalk-frames-{gone}-x"));
        let output = dir.path().join("talk.glb");
        for file in [&ours, &stale, &output] {
            std::fs::write(file, b"x").unwrap();
        }
        std::fs::create_dir(&stale_frames).unwrap();
        std::fs::write(stale_frames.join("frame_000000.obj"), b"v 0 0 0").unwrap();
        assert_eq!(remove_stale_temporaries(dir.path()).unwrap(), 2);
        assert!(ours.exists() && output.exists());
        assert!(!stale.exists() && !stale_frames.exists());
        assert_eq!(remove_stale_temporaries(dir.path()).unwrap(), 0);
    }
}
