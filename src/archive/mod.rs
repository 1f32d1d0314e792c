//! The run archive: `<output>/archive.sqlite`, an index of every run directory (SQLite, WAL
//! mode), for `gonio runs` and the daemon's web page.
//!
//! It is an index, not a record: the run directories are the record, and the archive can be
//! made again from them at any time ([`rebuild`]). So an archive error never stops a run —
//! [`record`] logs it and the run goes on — and an archive that is missing, corrupt or of a
//! newer schema than this build knows is moved aside (kept, renamed `…corrupt-<time>`) and
//! rebuilt. The schema is versioned with `PRAGMA user_version`: [`MIGRATIONS`] are applied in
//! order, each in its own transaction, so a kill -9 mid-migration leaves the previous version.
//! WAL with `synchronous = NORMAL` survives a process kill whole (a power cut may lose the last
//! transactions, which the next [`sync`] takes from the run directories again).
//!
//! - [`entry`]: one run's row, read from its directory;
//! - [`query`]: listing with filters, one run, two runs compared.

pub mod entry;
pub mod query;

use std::path::{Path, PathBuf};

use rusqlite::{params, Connection, OptionalExtension};

pub use entry::{Road, RunEntry, Valued};

use crate::config::Config;
use crate::rundir;

/// The archive's file name inside the output directory.
pub const FILE_NAME: &str = "archive.sqlite";

/// The schema, one step per version (`user_version` = steps applied). Never edit a step once
/// released: add one.
pub const MIGRATIONS: &[&str] = &[
    // 1: one row per run directory.
    "CREATE TABLE runs (
        dir TEXT PRIMARY KEY,
        run_id TEXT NOT NULL,
        campaign TEXT NOT NULL,
        sample TEXT NOT NULL,
        instrument TEXT,
        plan_source TEXT,
        started TEXT NOT NULL,
        started_unix REAL NOT NULL,
        updated TEXT NOT NULL,
        finished TEXT,
        state TEXT NOT NULL,
        cause TEXT,
        planned INTEGER NOT NULL,
        measured INTEGER NOT NULL,
        failed INTEGER NOT NULL,
        skipped INTEGER NOT NULL,
        instrument_secs REAL NOT NULL,
        wall_secs REAL NOT NULL,
        retries INTEGER NOT NULL,
        reconnects INTEGER NOT NULL,
        method TEXT,
        road TEXT NOT NULL,
        outputs TEXT NOT NULL
     );
     CREATE INDEX runs_sample ON runs (sample, started_unix);
     CREATE INDEX runs_campaign ON runs (campaign, started_unix);",
];

/// Why the archive could not be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArchiveError {
    /// SQLite refused (a corrupt file, a full disk, a lock held too long).
    #[error("{}: {source}", path.display())]
    Sql {
        /// The archive.
        path: PathBuf,
        /// Why.
        source: rusqlite::Error,
    },
    /// The file is of a newer schema than this build knows.
    #[error("{}: schema version {found}, newer than this gonio's {known}", path.display())]
    Newer {
        /// The archive.
        path: PathBuf,
        /// Its `user_version`.
        found: i64,
        /// The newest this build applies.
        known: usize,
    },
    /// Moving a corrupt archive aside failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The archive.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// An open archive.
pub struct Archive {
    conn: Connection,
    path: PathBuf,
}

/// The archive of a config: `<output>/archive.sqlite`.
pub fn path_of(cfg: &Config) -> PathBuf {
    cfg.output.join(FILE_NAME)
}

/// The campaign directories whose runs the archive of `cfg` indexes: every campaign's (its own
/// `output` included) and every other directory under the output (campaigns since removed
/// from the config still have their runs there).
pub fn roots_of(cfg: &Config) -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = cfg.campaigns.iter().map(|c| cfg.campaign_dir(c)).collect();
    for e in std::fs::read_dir(&cfg.output)
        .into_iter()
        .flatten()
        .flatten()
    {
        if e.file_type().is_ok_and(|t| t.is_dir()) && !roots.contains(&e.path()) {
            roots.push(e.path());
        }
    }
    roots.sort();
    roots.dedup();
    roots
}

/// Every run directory under `roots`, in each root's creation order.
pub fn run_dirs(roots: &[PathBuf]) -> Vec<PathBuf> {
    roots.iter().flat_map(|r| rundir::runs(r)).collect()
}

impl Archive {
    /// Opens (creating it if missing) and migrates the archive at `path`.
    pub fn open(path: &Path) -> Result<Archive, ArchiveError> {
        let sql = |source| ArchiveError::Sql {
            path: path.to_path_buf(),
            source,
        };
        let conn = Connection::open(path).map_err(sql)?;
        conn.busy_timeout(std::time::Duration::from_secs(10))
            .map_err(sql)?;
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(sql)?;
        conn.pragma_update(None, "synchronous", "NORMAL")
            .map_err(sql)?;
        let mut a = Archive {
            conn,
            path: path.to_path_buf(),
        };
        a.migrate()?;
        Ok(a)
    }

    /// Opens the archive at `path`; one that cannot be opened (corrupt, not a database, a newer
    /// schema) is moved aside and a new one rebuilt from `roots`; a new one is filled from
    /// `roots` too. Returns it and whether it was (re)built.
    pub fn open_or_rebuild(
        path: &Path,
        roots: &[PathBuf],
    ) -> Result<(Archive, bool), ArchiveError> {
        let existed = path.is_file();
        match Archive::open(path).and_then(|a| a.check().map(|()| a)) {
            Ok(mut a) if !existed => {
                a.sync(roots)?;
                Ok((a, true))
            }
            Ok(a) => Ok((a, false)),
            Err(e @ ArchiveError::Sql { .. }) | Err(e @ ArchiveError::Newer { .. }) => {
                let aside = path.with_extension(format!(
                    "sqlite.corrupt-{}",
                    jiff::Timestamp::now().strftime("%Y%m%dT%H%M%SZ")
                ));
                tracing::warn!(
                    "archive {}: {e}; moved to {} and rebuilt from the run directories",
                    path.display(),
                    aside.display()
                );
                let io = |source| ArchiveError::Io {
                    path: path.to_path_buf(),
                    source,
                };
                std::fs::rename(path, &aside).map_err(io)?;
                for ext in ["sqlite-wal", "sqlite-shm"] {
                    let _ = std::fs::remove_file(path.with_extension(ext));
                }
                let mut a = Archive::open(path)?;
                a.sync(roots)?;
                Ok((a, true))
            }
            Err(e) => Err(e),
        }
    }

    fn sql(&self) -> impl Fn(rusqlite::Error) -> ArchiveError + '_ {
        |source| ArchiveError::Sql {
            path: self.path.clone(),
            source,
        }
    }

    fn migrate(&mut self) -> Result<(), ArchiveError> {
        let version: i64 = self
            .conn
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .map_err(self.sql())?;
        if version > MIGRATIONS.len() as i64 {
            return Err(ArchiveError::Newer {
                path: self.path.clone(),
                found: version,
                known: MIGRATIONS.len(),
            });
        }
        for (i, step) in MIGRATIONS.iter().enumerate().skip(version.max(0) as usize) {
            let path = self.path.clone();
            let sql = move |source| ArchiveError::Sql {
                path: path.clone(),
                source,
            };
            let tx = self.conn.transaction().map_err(&sql)?;
            tx.execute_batch(step).map_err(&sql)?;
            tx.pragma_update(None, "user_version", (i + 1) as i64)
                .map_err(&sql)?;
            tx.commit().map_err(&sql)?;
        }
        Ok(())
    }

    /// SQLite's own consistency check (`PRAGMA quick_check`).
    pub fn check(&self) -> Result<(), ArchiveError> {
        let ok: String = self
            .conn
            .query_row("PRAGMA quick_check", [], |r| r.get(0))
            .map_err(self.sql())?;
        if ok == "ok" {
            Ok(())
        } else {
            Err(ArchiveError::Sql {
                path: self.path.clone(),
                source: rusqlite::Error::SqliteFailure(
                    rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_CORRUPT),
                    Some(ok),
                ),
            })
        }
    }

    /// Writes (or replaces) one run's row.
    pub fn upsert(&self, e: &RunEntry) -> Result<(), ArchiveError> {
        upsert_on(&self.conn, e).map_err(self.sql())
    }

    /// Makes the archive agree with the run directories under `roots`: every run's row
    /// written again, rows of directories that no longer exist removed; one transaction.
    /// Returns how many runs it holds.
    pub fn sync(&mut self, roots: &[PathBuf]) -> Result<usize, ArchiveError> {
        let dirs = run_dirs(roots);
        let entries: Vec<RunEntry> = dirs
            .iter()
            .filter_map(|d| match RunEntry::read(d) {
                Ok(e) => Some(e),
                Err(e) => {
                    tracing::warn!("archive: {e}; not indexed until its state is rebuilt");
                    None
                }
            })
            .collect();
        let path = self.path.clone();
        let sql = move |source| ArchiveError::Sql {
            path: path.clone(),
            source,
        };
        let tx = self.conn.transaction().map_err(&sql)?;
        tx.execute("DELETE FROM runs", []).map_err(&sql)?;
        for e in &entries {
            upsert_on(&tx, e).map_err(&sql)?;
        }
        tx.commit().map_err(&sql)?;
        Ok(entries.len())
    }

    /// The row of the run in `dir`, if indexed.
    pub fn get_dir(&self, dir: &Path) -> Result<Option<RunEntry>, ArchiveError> {
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        self.conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM runs WHERE dir = ?1"),
                [dir.to_string_lossy()],
                from_row,
            )
            .optional()
            .map_err(self.sql())
    }

    /// Rows matching `filter`, oldest first.
    pub fn list(&self, filter: &query::Filter) -> Result<Vec<RunEntry>, ArchiveError> {
        let mut sql = format!("SELECT {COLUMNS} FROM runs WHERE 1");
        let mut args: Vec<Box<dyn rusqlite::ToSql>> = Vec::new();
        let mut add = |clause: &str, v: Box<dyn rusqlite::ToSql>| {
            args.push(v);
            sql.push_str(&format!(" AND {clause} ?{}", args.len()));
        };
        if let Some(s) = &filter.sample {
            add("sample =", Box::new(s.clone()));
        }
        if let Some(c) = &filter.campaign {
            add("campaign =", Box::new(c.clone()));
        }
        if let Some(s) = &filter.state {
            add("state =", Box::new(s.clone()));
        }
        if let Some(t) = filter.since {
            add("started_unix >=", Box::new(t.as_second() as f64));
        }
        sql.push_str(" ORDER BY started_unix, campaign, run_id");
        let mut st = self.conn.prepare(&sql).map_err(self.sql())?;
        let rows = st
            .query_map(rusqlite::params_from_iter(args.iter()), from_row)
            .map_err(self.sql())?;
        rows.collect::<Result<_, _>>().map_err(self.sql())
    }
}

const COLUMNS: &str = "dir, run_id, campaign, sample, instrument, plan_source, started, updated, \
     finished, state, cause, planned, measured, failed, skipped, instrument_secs, wall_secs, \
     retries, reconnects, method, road, outputs";

fn upsert_on(conn: &Connection, e: &RunEntry) -> rusqlite::Result<()> {
    let started_unix = e
        .started
        .parse::<jiff::Timestamp>()
        .map(|t| t.as_millisecond() as f64 / 1e3)
        .unwrap_or(0.0);
    let json = |v: serde_json::Result<String>| v.unwrap_or_default();
    conn.execute(
        &format!(
            "INSERT OR REPLACE INTO runs ({COLUMNS}, started_unix) VALUES \
             (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, \
              ?19, ?20, ?21, ?22, ?23)"
        ),
        params![
            e.dir.to_string_lossy(),
            e.run_id,
            e.campaign,
            e.sample,
            e.instrument,
            e.plan_source,
            e.started,
            e.updated,
            e.finished,
            e.state,
            e.cause,
            e.planned as i64,
            e.measured as i64,
            e.failed as i64,
            e.skipped as i64,
            e.instrument_secs,
            e.wall_secs,
            e.retries as i64,
            e.reconnects as i64,
            e.method,
            json(serde_json::to_string(&e.road)),
            json(serde_json::to_string(&e.outputs)),
            started_unix,
        ],
    )?;
    Ok(())
}

fn from_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<RunEntry> {
    let dir: String = r.get(0)?;
    let road: String = r.get(20)?;
    let outputs: String = r.get(21)?;
    let n = |i: usize| r.get::<_, i64>(i).map(|v| v.max(0) as u64);
    Ok(RunEntry {
        dir: PathBuf::from(dir),
        run_id: r.get(1)?,
        campaign: r.get(2)?,
        sample: r.get(3)?,
        instrument: r.get(4)?,
        plan_source: r.get(5)?,
        started: r.get(6)?,
        updated: r.get(7)?,
        finished: r.get(8)?,
        state: r.get(9)?,
        cause: r.get(10)?,
        planned: n(11)?,
        measured: n(12)?,
        failed: n(13)?,
        skipped: n(14)?,
        instrument_secs: r.get(15)?,
        wall_secs: r.get(16)?,
        retries: n(17)?,
        reconnects: n(18)?,
        method: r.get(19)?,
        road: serde_json::from_str(&road).unwrap_or_default(),
        outputs: serde_json::from_str(&outputs).unwrap_or_default(),
    })
}

/// Records the run in `dir` (its state just written) in the archive at `path`, creating or
/// rebuilding the archive from `roots` when it is missing or unusable. Never fails: the run
/// directories are the record, and an archive error is logged for the run to go on.
pub fn record(path: &Path, roots: &[PathBuf], dir: &Path, state: &rundir::RunState) {
    let entry = RunEntry::of(dir, state);
    let done = Archive::open_or_rebuild(path, roots).and_then(|(a, _)| a.upsert(&entry));
    if let Err(e) = done {
        tracing::warn!(
            "archive not updated for run {} ({e}); `gonio archive rebuild` remakes it",
            dir.display()
        );
    }
}

/// Makes the archive of `cfg` agree with its run directories (the daemon at start-up: a kill
/// -9 may have left it a state change behind, or torn); rebuilt when unusable. Errors are
/// logged; returns how many runs it holds.
pub fn sync_config(cfg: &Config) -> Option<usize> {
    let roots = roots_of(cfg);
    let synced = Archive::open_or_rebuild(&path_of(cfg), &roots).and_then(|(mut a, built)| {
        if built {
            a.list(&Default::default()).map(|v| v.len())
        } else {
            a.sync(&roots)
        }
    });
    match synced {
        Ok(n) => Some(n),
        Err(e) => {
            tracing::warn!("archive not synced with the run directories: {e}");
            None
        }
    }
}

/// Removes the row of a run directory that was removed (a run that failed before measuring
/// anything); an error is logged.
pub fn forget(path: &Path, dir: &Path) {
    let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    if !path.is_file() {
        return;
    }
    let done = Archive::open(path).and_then(|a| {
        a.conn
            .execute("DELETE FROM runs WHERE dir = ?1", [dir.to_string_lossy()])
            .map(|_| ())
            .map_err(a.sql())
    });
    if let Err(e) = done {
        tracing::warn!("archive: run {} not removed from it ({e})", dir.display());
    }
}

/// `gonio archive rebuild`: the archive of `cfg` made anew from its run directories (the old
/// file, if any, replaced). Returns the archive's path and how many runs it holds.
pub fn rebuild(cfg: &Config) -> Result<(PathBuf, usize), ArchiveError> {
    let path = path_of(cfg);
    let io = |source| ArchiveError::Io {
        path: path.clone(),
        source,
    };
    std::fs::create_dir_all(&cfg.output).map_err(io)?;
    // Built beside and renamed over: a reader never sees a half-built archive.
    let tmp = path.with_extension("sqlite.rebuilding");
    for ext in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{ext}", tmp.display()));
    }
    let n = {
        let mut a = Archive::open(&tmp)?;
        let n = a.sync(&roots_of(cfg))?;
        a.conn
            .pragma_update(None, "journal_mode", "DELETE")
            .map_err(a.sql())?;
        n
    };
    for ext in ["sqlite-wal", "sqlite-shm"] {
        let _ = std::fs::remove_file(path.with_extension(ext));
    }
    std::fs::rename(&tmp, &path).map_err(io)?;
    Ok((path, n))
}

#[cfg(test)]
mod tests;
