//! A run's directory, `<output>/<campaign>/<run-id>/`, and its machine-readable state file.
//!
//! Files: `plan.txt` (the plan as run; an active run's later rounds in `plan-round-N.txt`),
//! `raw.txt` and `failed.txt` (the journals), `state.json`
//! (this module), then `table.bsdf`, `table.tsv`, `rtable.txt`, `rtable.rtb`, `report.md`,
//! `plots/`, `report.html` (and `table-zemax.bsdf` on request) once completed. `state.json` says `completed`
//! only once every one of them is durable.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::instrument::driver::RecoveryCounts;
use crate::instrument::protocol::Identity;
use crate::lockfile::TakeError;

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Acquiring (or the process died while acquiring).
    Running,
    /// Stopped by a signal; resumable.
    Interrupted,
    /// Every point done; completion not finished yet.
    Acquired,
    /// Table written.
    Completed,
    /// Stopped by an error; resumable once the cause is fixed.
    Failed,
}

/// The status as `state.json` spells it (`running`, `interrupted`, …), for messages.
pub fn status_name(s: Status) -> &'static str {
    match s {
        Status::Running => "running",
        Status::Interrupted => "interrupted",
        Status::Acquired => "acquired",
        Status::Completed => "completed",
        Status::Failed => "failed",
    }
}

/// Summary of the completion step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompletionSummary {
    /// Method used (its name in `state.json`).
    pub method: crate::complete::Method,
    /// Cells in the table.
    pub cells: usize,
    /// Warnings the completion gave.
    pub warnings: Vec<String>,
    /// Compute time (s).
    pub seconds: f64,
    /// The measurement noise read from the reciprocal pairs (absent in runs completed before
    /// it was recorded, and when too few pairs were measured both ways).
    #[serde(default)]
    pub noise: Option<crate::tabulate::NoiseEstimate>,
    /// The readings fused (issue 30), each with the table's value at its geometry before and
    /// after; absent when there were none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub readings: Vec<ReadingRecord>,
}

/// One reading fused into a run's completion, as `state.json` records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReadingRecord {
    /// The reading in its text form (`rl30m=312±5%`).
    pub reading: String,
    /// The table's value at its geometry before fusion (the reading's unit).
    pub before: f64,
    /// … and after.
    pub after: f64,
    /// The table's relative u there before and after.
    pub u_before: f64,
    /// …
    pub u_after: f64,
    /// ln(reading / after) in units of the reading's u.
    pub residual_u: f64,
    /// How it was fused.
    pub through: String,
}

/// `state.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Campaign name.
    pub campaign: String,
    /// Sample name.
    pub sample: String,
    /// Run id (the directory name).
    pub run_id: String,
    /// Status.
    pub status: Status,
    /// Points in the plan.
    pub planned: usize,
    /// Points measured.
    pub done: usize,
    /// Points the instrument could not measure.
    pub failed: usize,
    /// Points the instrument cannot reach.
    pub skipped: usize,
    /// The instrument that measured.
    pub instrument: Option<Identity>,
    /// Instrument time spent (s), over every session of the run.
    pub instrument_secs: f64,
    /// Wall time spent acquiring (s), over every session.
    pub wall_secs: f64,
    /// Sessions (1 + number of resumes).
    pub sessions: u32,
    /// What the driver had to overcome.
    pub recovery: RecoveryCounts,
    /// Start of the run.
    pub started: jiff::Timestamp,
    /// Last update.
    pub updated: jiff::Timestamp,
    /// End of the run, once completed.
    pub finished: Option<jiff::Timestamp>,
    /// Why it failed or was interrupted.
    pub message: Option<String>,
    /// The completion, once done.
    pub completion: Option<CompletionSummary>,
    /// An active (closed-loop) run's rounds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active: Option<crate::active::ActiveState>,
}

impl RunState {
    /// The state of a run that starts now: `running`, nothing done yet, no session counted.
    pub fn new(
        campaign: &str,
        sample: &str,
        run_id: &str,
        planned: usize,
        now: jiff::Timestamp,
    ) -> RunState {
        RunState {
            campaign: campaign.into(),
            sample: sample.into(),
            run_id: run_id.into(),
            status: Status::Running,
            planned,
            done: 0,
            failed: 0,
            skipped: 0,
            instrument: None,
            instrument_secs: 0.0,
            wall_secs: 0.0,
            sessions: 0,
            recovery: Default::default(),
            started: now,
            updated: now,
            finished: None,
            message: None,
            completion: None,
            active: None,
        }
    }
}

/// File names inside a run directory.
pub mod files {
    /// The plan as run.
    pub const PLAN: &str = "plan.txt";
    /// The measurement journal.
    pub const RAW: &str = "raw.txt";
    /// Points without value.
    pub const FAILED: &str = "failed.txt";
    /// The state file.
    pub const STATE: &str = "state.json";
    /// Completed table, adapted Radiant BSDF.
    pub const BSDF: &str = "table.bsdf";
    /// Completed table, TSV.
    pub const TSV: &str = "table.tsv";
    /// Human-readable report.
    pub const REPORT: &str = "report.md";
    /// The report as one self-contained page (plots embedded), which the web page serves.
    pub const REPORT_HTML: &str = "report.html";
    /// The CIE r-table of the completed table.
    pub const RTABLE: &str = "rtable.txt";
    /// The r-table as a DIALux r-table file (RTable.v1).
    pub const RTB: &str = "rtable.rtb";
    /// Completed table, Zemax/Radiant BSDF in specular-centred coordinates (on request).
    pub const ZEMAX: &str = "table-zemax.bsdf";
    /// Completed table, Radiance XML BSDF (isotropic tensor tree; on request).
    pub const RADIANCE: &str = "table-radiance.xml";
    /// PNG plots (directory).
    pub const PLOTS: &str = "plots";
    /// An active run's uncertainties against time, in [`PLOTS`].
    pub const ROUNDS_PLOT: &str = "rounds.png";
    /// Held (flock) by the process working on the run; holds its pid.
    pub const LOCK: &str = "run.lock";

    /// The plan of round `n` of an active run: `plan.txt` for the seed (round 1), then
    /// `plan-round-2.txt`, … (each written, fsynced, before its first point is measured).
    pub fn round_plan(n: usize) -> String {
        if n <= 1 {
            PLAN.to_string()
        } else {
            format!("plan-round-{n}.txt")
        }
    }
}

/// Reads a run's state.
pub fn read_state(dir: &Path) -> std::io::Result<RunState> {
    let text = std::fs::read_to_string(dir.join(files::STATE))?;
    serde_json::from_str(&text).map_err(std::io::Error::other)
}

/// Writes a run's state atomically; `durable` also fsyncs it (status changes), while
/// per-point updates skip the fsync: the journals, not this file, are the record.
pub fn write_state(dir: &Path, state: &RunState, durable: bool) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(state).map_err(std::io::Error::other)?;
    let path = dir.join(files::STATE);
    if durable {
        crate::atomic::write(&path, text.as_bytes()).or_else(|e| {
            // A full disk has no room for the temporary copy, and the run would stay
            // "running" on disk after failing: the state is then overwritten in place (its
            // own blocks are freed by the truncation). A crash during that write leaves it
            // torn, which a resume rebuilds from the journals.
            if e.kind() != std::io::ErrorKind::StorageFull {
                return Err(e);
            }
            std::fs::write(&path, text.as_bytes())
                .and_then(|()| std::fs::File::open(&path)?.sync_all())
                .map_err(|_| e)
        })
    } else {
        crate::atomic::write_fast(&path, text.as_bytes())
    }
}

/// Run directories of a campaign, oldest first.
///
/// Creation order is the run id's: the UTC second, then the suffix a second run in the same
/// second gets (`-2`, `-3`, … `-10`: compared as numbers, not as text). Directories being
/// created (hidden, see [`create`]) are not runs yet.
pub fn runs(campaign_dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(campaign_dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            !p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with('.'))
                && p.join(files::STATE).is_file()
        })
        .collect();
    v.sort_by_cached_key(|p| creation_key(&p.file_name().unwrap_or_default().to_string_lossy()));
    v
}

/// Sort key of a run id: `(time, suffix)`, a run without suffix being the first of its second.
fn creation_key(id: &str) -> (String, u64) {
    match id.rsplit_once('-') {
        Some((base, n)) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => {
            (base.to_string(), n.parse().unwrap_or(u64::MAX))
        }
        _ => (id.to_string(), 1),
    }
}

/// The outputs every completed run has (the plots aside, which are rebuilt by `gonio plot`):
/// a run marked completed without one of them is finished again on resume.
///
/// `report.html` is written with them, after the plots it embeds and before `completed`, but
/// is not required: a run completed by an older gonio has none, and finishing it again would
/// complete its data anew with today's method and overwrite the tables it was delivered with.
/// A missing page is only a missing view (the web page serves report.md's facts without it).
pub const REQUIRED_OUTPUTS: [&str; 5] = [
    files::BSDF,
    files::TSV,
    files::REPORT,
    files::RTABLE,
    files::RTB,
];

/// The first of [`REQUIRED_OUTPUTS`] missing from `dir`, if any.
pub fn missing_output(dir: &Path) -> Option<&'static str> {
    REQUIRED_OUTPUTS
        .into_iter()
        .find(|f| !dir.join(f).is_file())
}

/// Why a run needs more work, as [`to_resume`] ranks it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Unfinished {
    /// Running (the process died), interrupted or acquired: resumable as it stands.
    Resumable(Status),
    /// Marked completed, but an output is missing (killed while writing them, or removed by
    /// hand): the resume writes them again.
    OutputsMissing(&'static str),
    /// `state.json` cannot be read (a power cut can leave it empty or torn): the resume
    /// rebuilds it from the journals and the plans.
    StateUnreadable(String),
    /// Stopped by an error after measuring: resumable once the cause is mended.
    Failed,
    /// Stopped by an error before measuring anything (left by older versions, which kept such
    /// runs): resuming it is starting its plan afresh.
    FailedEmpty,
}

impl std::fmt::Display for Unfinished {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unfinished::Resumable(s) => write!(f, "{}", status_name(*s)),
            Unfinished::OutputsMissing(name) => {
                write!(f, "marked completed, but {name} is missing")
            }
            Unfinished::StateUnreadable(why) => write!(f, "state.json unreadable ({why})"),
            Unfinished::Failed => write!(f, "failed"),
            Unfinished::FailedEmpty => write!(f, "failed before measuring anything"),
        }
    }
}

impl Unfinished {
    /// Whether the daemon resumes it by itself: a failed run waits for a person to mend the
    /// cause and resume it.
    pub fn is_automatic(&self) -> bool {
        !matches!(self, Unfinished::Failed | Unfinished::FailedEmpty)
    }

    /// Rank for [`to_resume`]: lower is picked first.
    fn rank(&self) -> u8 {
        match self {
            Unfinished::Resumable(_)
            | Unfinished::OutputsMissing(_)
            | Unfinished::StateUnreadable(_) => 0,
            Unfinished::Failed => 1,
            Unfinished::FailedEmpty => 2,
        }
    }
}

/// Whether the run in `dir` needs more work, and why.
pub fn unfinished(dir: &Path) -> Option<Unfinished> {
    let state = match read_state(dir) {
        Ok(s) => s,
        Err(e) => return Some(Unfinished::StateUnreadable(e.to_string())),
    };
    match state.status {
        Status::Completed => missing_output(dir).map(Unfinished::OutputsMissing),
        Status::Failed if journaled_nothing(dir) => Some(Unfinished::FailedEmpty),
        Status::Failed => Some(Unfinished::Failed),
        s => Some(Unfinished::Resumable(s)),
    }
}

/// Whether neither journal of `dir` holds a point (only their header lines).
pub fn journaled_nothing(dir: &Path) -> bool {
    [files::RAW, files::FAILED].iter().all(|f| {
        std::fs::read_to_string(dir.join(f)).is_ok_and(|t| {
            t.lines()
                .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
                .count()
                <= 1
        })
    })
}

/// The run of a campaign that `--resume` (and the daemon at start-up) continues, and why it
/// has work left: the newest run resumable as it stands (running, interrupted, acquired, its
/// outputs or state to remake), else the newest failed run that measured something, else the
/// newest that failed before measuring. A newer failed run therefore does not strand an older
/// interrupted one behind it.
pub fn to_resume(campaign_dir: &Path) -> Option<(PathBuf, Unfinished)> {
    let mut best: Option<(PathBuf, Unfinished)> = None;
    for dir in runs(campaign_dir).into_iter().rev() {
        if let Some(u) = unfinished(&dir) {
            if best.as_ref().is_none_or(|(_, b)| u.rank() < b.rank()) {
                best = Some((dir, u));
            }
        }
    }
    best
}

/// Removes a run directory whole (renamed to a hidden name first, so a crash half-way leaves
/// no half-run behind: [`create`] clears such leftovers).
pub fn remove(dir: &Path) -> std::io::Result<()> {
    let (Some(parent), Some(name)) = (dir.parent(), dir.file_name()) else {
        return Err(std::io::Error::other("not a run directory"));
    };
    let hidden = parent.join(format!(".removing-{}", name.to_string_lossy()));
    std::fs::rename(dir, &hidden)?;
    crate::atomic::sync_dir(parent)?;
    std::fs::remove_dir_all(&hidden)
}

/// A fresh run id from the time (UTC, to the second), unused within `campaign_dir`.
pub fn new_run_id(campaign_dir: &Path, now: jiff::Timestamp) -> String {
    let base = now.strftime("%Y%m%dT%H%M%SZ").to_string();
    let unused =
        |id: &str| !campaign_dir.join(id).exists() && !campaign_dir.join(staging_name(id)).exists();
    if unused(&base) {
        return base;
    }
    (2..)
        .map(|i| format!("{base}-{i}"))
        .find(|id| unused(id))
        .expect("an unused suffix")
}

fn staging_name(id: &str) -> String {
    format!(".creating-{id}")
}

/// The lock a process holds on a run directory for as long as it measures or completes it.
///
/// An exclusive `flock` on `run.lock` inside the directory, which holds the pid of its holder;
/// the kernel releases it when the process dies, however it dies, so a run left by a crash is
/// free again at once.
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

/// Why a run directory could not be locked.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LockError {
    /// Another process holds it.
    #[error("run {dir} is in use by another gonio process{}", pid.map(|p| format!(" (pid {p})")).unwrap_or_default())]
    Held {
        /// The run directory.
        dir: PathBuf,
        /// The holder's pid, as it wrote it.
        pid: Option<u32>,
    },
    /// The lock file could not be opened or written.
    #[error("{path}: {source}")]
    Io {
        /// The lock file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Takes the lock of the run in `dir`, or says who holds it. Also removes the temporary files
/// an atomic write killed half-way left behind: with the lock held, nobody else writes here.
pub fn lock(dir: &Path) -> Result<RunLock, LockError> {
    let path = dir.join(files::LOCK);
    let file =
        crate::lockfile::take(&path, &format!("{}\n", std::process::id())).map_err(
            |e| match e {
                TakeError::Held { holder, .. } => LockError::Held {
                    dir: dir.to_path_buf(),
                    pid: holder.trim().parse().ok(),
                },
                TakeError::Io { path, source } => LockError::Io { path, source },
            },
        )?;
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if e.file_name()
            .to_string_lossy()
            .starts_with(crate::atomic::TMP_PREFIX)
        {
            let _ = std::fs::remove_file(e.path());
        }
    }
    Ok(RunLock { _file: file })
}

/// Creates the run directory `campaign_dir/<id>` whole: `fill` writes its files into a hidden
/// staging directory, locked, which is then renamed into place. A crash half-way leaves only a
/// hidden `.creating-*` directory, never a run without its state; such leftovers (unlocked) are
/// removed by the next creation. Returns the directory, its id and its lock.
pub fn create<T>(
    campaign_dir: &Path,
    now: jiff::Timestamp,
    mut fill: impl FnMut(&Path, &str) -> std::io::Result<T>,
) -> std::io::Result<(PathBuf, String, RunLock, T)> {
    remove_abandoned(campaign_dir);
    loop {
        let id = new_run_id(campaign_dir, now);
        let staging = campaign_dir.join(staging_name(&id));
        match std::fs::create_dir(&staging) {
            Ok(()) => {}
            // Another process took this id in the same second: the next suffix.
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
        let lock = lock(&staging).map_err(std::io::Error::other)?;
        let filled = match fill(&staging, &id) {
            Ok(f) => f,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&staging);
                return Err(e);
            }
        };
        let dir = campaign_dir.join(&id);
        if dir.exists() {
            // Taken meanwhile (a run with this id created by another process): this staging
            // directory carries the id in its files, so it is dropped and made again.
            let _ = std::fs::remove_dir_all(&staging);
            continue;
        }
        std::fs::rename(&staging, &dir)?;
        crate::atomic::sync_dir(campaign_dir)?;
        return Ok((dir, id, lock, filled));
    }
}

/// Removes the staging directories of creations that died half-way (their lock is free).
fn remove_abandoned(campaign_dir: &Path) {
    for e in std::fs::read_dir(campaign_dir)
        .into_iter()
        .flatten()
        .flatten()
    {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if !name.starts_with(".creating-") && !name.starts_with(".removing-") {
            continue;
        }
        let path = e.path();
        if let Ok(lock) = lock(&path) {
            tracing::info!(
                "removing {}, left by a creation that did not finish",
                path.display()
            );
            let _ = std::fs::remove_dir_all(&path);
            drop(lock);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_sort_in_creation_order_past_nine_in_one_second() {
        let d = tempfile::tempdir().unwrap();
        let mut ids = vec!["20261214T100000Z".to_string()];
        ids.extend((2..=12).map(|i| format!("20261214T100000Z-{i}")));
        ids.push("20261214T100001Z".into());
        for id in &ids {
            std::fs::create_dir(d.path().join(id)).unwrap();
            std::fs::write(d.path().join(id).join(files::STATE), "{}").unwrap();
        }
        std::fs::create_dir(d.path().join(".creating-20261214T100002Z")).unwrap();
        std::fs::write(
            d.path()
                .join(".creating-20261214T100002Z")
                .join(files::STATE),
            "{}",
        )
        .unwrap();
        let got: Vec<String> = runs(d.path())
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(got, ids);
    }

    #[test]
    fn a_locked_run_names_its_holder_and_frees_on_drop() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join(".gonio-tmp-abc"), "torn").unwrap();
        let held = lock(d.path()).unwrap();
        assert!(
            !d.path().join(".gonio-tmp-abc").exists(),
            "leftover removed"
        );
        match lock(d.path()) {
            Err(LockError::Held { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("{other:?}"),
        }
        drop(held);
        lock(d.path()).unwrap();
    }

    #[test]
    fn creation_is_all_or_nothing() {
        let d = tempfile::tempdir().unwrap();
        let now = jiff::Timestamp::from_second(1_800_000_000).unwrap();
        // A creation that fails half-way leaves nothing; one killed half-way (its staging
        // directory left, unlocked) is cleared by the next creation.
        let e = create(d.path(), now, |dir, _| {
            std::fs::write(dir.join(files::PLAN), "# plan\n")?;
            Err::<(), _>(std::io::Error::other("disk full"))
        });
        assert!(e.is_err());
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
        let killed = d.path().join(".creating-20270115T080000Z");
        std::fs::create_dir(&killed).unwrap();
        std::fs::write(killed.join(files::STATE), "{}").unwrap();
        assert!(runs(d.path()).is_empty());
        let (dir, id, _lock, ()) = create(d.path(), now, |dir, _| {
            std::fs::write(dir.join(files::STATE), "{}")
        })
        .unwrap();
        assert_eq!(dir, d.path().join(&id));
        assert_eq!(runs(d.path()), vec![dir]);
        let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().flatten().collect();
        assert_eq!(left.len(), 1, "the abandoned staging directory is gone");
    }
}
