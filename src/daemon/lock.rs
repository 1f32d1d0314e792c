//! One daemon per output directory: `<output>/daemon.lock`, an flock held while the daemon
//! runs, holding who it is (pid, config, start) for `gonio status` and for the refusal a second
//! daemon gets.

use std::path::{Path, PathBuf};

use jiff::Timestamp;
use serde::{Deserialize, Serialize};

use super::LOCK_FILE;
use crate::config::Config;
use crate::lockfile::TakeError;

/// The daemon's lock on its output directory, held while it runs.
pub struct Lock {
    _file: std::fs::File,
}

/// What `daemon.lock` says of the daemon that holds (or held) it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LockInfo {
    /// Process id.
    pub pid: u32,
    /// Its config file.
    pub config: PathBuf,
    /// When it started.
    pub started: Timestamp,
}

/// Why the daemon could not take its output directory's lock.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LockError {
    /// Another daemon holds it.
    #[error(
        "another daemon already runs on {}{}",
        output.display(),
        holder
            .as_ref()
            .map(|i| format!(" (pid {}, config {})", i.pid, i.config.display()))
            .unwrap_or_default()
    )]
    Held {
        /// The output directory.
        output: PathBuf,
        /// Who holds it, when its lock file says so.
        holder: Option<LockInfo>,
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

/// Takes the output directory's daemon lock, or says who holds it.
pub fn lock(cfg: &Config) -> Result<Lock, LockError> {
    let path = cfg.output.join(LOCK_FILE);
    let info = LockInfo {
        pid: std::process::id(),
        config: cfg.source.clone(),
        started: Timestamp::now(),
    };
    let text = serde_json::to_string(&info).expect("serializable");
    let file = crate::lockfile::take(&path, &text).map_err(|e| match e {
        TakeError::Held { holder, .. } => LockError::Held {
            output: cfg.output.clone(),
            holder: serde_json::from_str(&holder).ok(),
        },
        TakeError::Io { path, source } => LockError::Io { path, source },
    })?;
    Ok(Lock { _file: file })
}

/// The daemon that holds the output directory's lock now, if any.
pub fn running_daemon(output: &Path) -> Option<LockInfo> {
    let path = output.join(LOCK_FILE);
    if !crate::lockfile::is_held(&path) {
        return None;
    }
    let text = std::fs::read_to_string(&path).ok()?;
    serde_json::from_str(&text).ok()
}
