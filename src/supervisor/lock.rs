//! Which process runs an experiment: an advisory lock on `lock` in its directory, held by the
//! [`Supervisor`](super::Supervisor) for as long as it is open.
//!
//! Two processes appending to one journal would corrupt it, so opening an experiment that
//! another process holds is refused. The lock dies with its process (kill -9 included), so a
//! listing can tell an experiment that runs now from one whose process went away mid-run
//! ("interrupted"), which the journal alone cannot.

use std::fs::{File, OpenOptions, TryLockError};
use std::path::{Path, PathBuf};

use super::journal::JournalError;

/// The lock file's name in the experiment directory.
pub const LOCK_FILE: &str = "lock";

/// An experiment directory held by this process.
#[derive(Debug)]
pub struct RunLock {
    /// Dropping the file releases the lock.
    _file: File,
}

/// Why [`RunLock::acquire`] failed.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process (or another open supervisor here) holds the experiment.
    #[error(
        "{0}: the experiment is being run by another process (a daemon or another `dyret evolve`)"
    )]
    Busy(PathBuf),
    /// The lock file could not be opened or locked.
    #[error(transparent)]
    Io(#[from] JournalError),
}

impl RunLock {
    /// Takes the lock of the experiment directory `dir` (which must exist).
    ///
    /// # Errors
    /// [`LockError::Busy`] while someone else holds it; [`LockError::Io`] if the file cannot
    /// be opened or locked.
    pub fn acquire(dir: &Path) -> Result<Self, LockError> {
        let path = dir.join(LOCK_FILE);
        let io = |source| JournalError::Io {
            path: path.clone(),
            source,
        };
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io)?;
        // A listing (`is_held`) holds a shared lock for a moment: retry briefly before calling
        // the experiment busy.
        for attempt in 0..20 {
            match file.try_lock() {
                Ok(()) => return Ok(Self { _file: file }),
                Err(TryLockError::WouldBlock) if attempt < 19 => {
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                Err(TryLockError::WouldBlock) => break,
                Err(TryLockError::Error(e)) => return Err(io(e).into()),
            }
        }
        Err(LockError::Busy(dir.to_path_buf()))
    }
}

/// Whether a live process holds the experiment in `dir`: `Some(false)` when nobody does (or
/// the directory predates the lock), `None` when it cannot be told (no permission to open it).
pub fn is_held(dir: &Path) -> Option<bool> {
    let file = match File::open(dir.join(LOCK_FILE)) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Some(false),
        Err(_) => return None,
    };
    match file.try_lock_shared() {
        Ok(()) => Some(false),
        Err(TryLockError::WouldBlock) => Some(true),
        Err(TryLockError::Error(_)) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_experiment_is_busy_until_released() {
        let tmp = tempfile::tempdir().unwrap();
        assert_eq!(is_held(tmp.path()), Some(false));
        let lock = RunLock::acquire(tmp.path()).unwrap();
        assert_eq!(is_held(tmp.path()), Some(true));
        assert!(matches!(
            RunLock::acquire(tmp.path()),
            Err(LockError::Busy(_))
        ));
        drop(lock);
        assert_eq!(is_held(tmp.path()), Some(false));
        RunLock::acquire(tmp.path()).unwrap();
    }
}
