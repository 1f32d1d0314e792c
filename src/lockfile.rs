//! Lock files that say who holds them: an exclusive `flock` on a file whose content names the
//! holder. The kernel releases the lock when the holder dies, however it dies, so a stale file
//! never blocks anyone; its content is only read to name a live holder in a refusal.
//! Used for the daemon's output directory and for each run directory.

use std::fs::File;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// Why a lock file could not be taken.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TakeError {
    /// Another process holds the lock.
    #[error("{} is locked by another process", path.display())]
    Held {
        /// The lock file.
        path: PathBuf,
        /// What the holder wrote into it (empty if unreadable).
        holder: String,
    },
    /// The lock file could not be opened or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Takes the lock on `path` (created if missing) and writes `holder` into it (fsynced), or
/// says what the current holder wrote ([`TakeError::Held`]).
pub fn take(path: &Path, holder: &str) -> Result<File, TakeError> {
    let io = |source| TakeError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io)?;
    refusal(path, file.try_lock())?;
    file.set_len(0).map_err(io)?;
    file.rewind().map_err(io)?;
    file.write_all(holder.as_bytes()).map_err(io)?;
    file.sync_all().map_err(io)?;
    Ok(file)
}

/// What a failed `try_lock` means: only `WouldBlock` is another holder; any other error (ENOLCK
/// on a network share that has no locks, say) is the file system's, and naming a holder then
/// (whatever stale pid the file holds) would send the user after a process that is not there.
fn refusal(path: &Path, r: Result<(), std::fs::TryLockError>) -> Result<(), TakeError> {
    match r {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(TakeError::Held {
            path: path.to_path_buf(),
            holder: std::fs::read_to_string(path).unwrap_or_default(),
        }),
        Err(std::fs::TryLockError::Error(source)) => Err(TakeError::Io {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// Whether a live process holds the lock on `path` (a missing file: nobody does). Read-only:
/// the file is neither created nor written, and the probe's shared lock goes with the probe.
/// For `gonio status`, which tells a run whose process died from one still measuring.
pub fn is_held(path: &Path) -> bool {
    match File::open(path) {
        Ok(file) => file.try_lock_shared().is_err(),
        Err(_) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 28: any lock error read as "held by another process", naming a stale pid.
    #[test]
    fn a_lock_error_is_not_taken_for_a_holder() {
        let p = Path::new("/x/run.lock");
        let enolck = std::io::Error::from_raw_os_error(37);
        match refusal(p, Err(std::fs::TryLockError::Error(enolck))) {
            Err(TakeError::Io { source, .. }) => assert_eq!(source.raw_os_error(), Some(37)),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            refusal(p, Err(std::fs::TryLockError::WouldBlock)),
            Err(TakeError::Held { .. })
        ));
    }

    #[test]
    fn held_while_taken_free_once_let_go() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("x.lock");
        assert!(!is_held(&path), "no file, no holder");
        let held = take(&path, "me").unwrap();
        assert!(is_held(&path));
        drop(held);
        assert!(!is_held(&path), "the file stays, the lock goes");
        assert!(path.exists());
    }
}
