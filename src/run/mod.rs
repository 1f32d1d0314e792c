//! One acquisition run, start to finish: plan → instrument → journals → completion → outputs,
//! one room per concern:
//!
//! - this file: starting or resuming a run (which run, its lock, a new run's directory);
//! - [`resume`]: taking an existing run up again (its state, rebuilt if unreadable; an active
//!   run's rounds so far);
//! - [`session`]: measuring on an open instrument, journaling each point;
//! - [`rounds`]: an active run's round loop (assess, record, plan the next round or stop);
//! - [`outputs`]: the completion and every output, then `completed`;
//! - [`report`]: the run's `report.md`.
//!
//! Every measured point is appended to `raw.txt` and fsynced before the instrument moves on;
//! a resumed run skips the points already journaled (in `raw.txt` or `failed.txt`), so after
//! any crash the journal holds each reachable plan point exactly once.

mod outputs;
mod report;
mod resume;
mod rounds;
mod session;

use outputs::finish;
use report::write_report;
use resume::{check_active_resume, later_rounds, resume_dir};
use rounds::ActiveLoop;
use session::acquire;

use std::path::{Path, PathBuf};
use std::time::Instant;

use tokio_util::sync::CancellationToken;

use crate::active::{self, ActiveState};
use crate::complete::{self, Options};
use crate::config::{Campaign, Config, PlanSource};
use crate::embedded_sim::EmbeddedSim;
use crate::formats::{bsdf, tsv};
use crate::instrument::driver::{
    Connector, DriverError, Instrument, PointOutcome, RecoveryCounts, SerialConnector,
};
use crate::instrument::protocol::{Identity, Limits};
use crate::journal::{self, Journal, NoValue};
use crate::plan::Strategy;
use crate::progress::Progress;
use crate::raw::{self, PlanPoint, Sample};
use crate::rundir::{self, files, CompletionSummary, RunState, Status};
use crate::table::BrdfTable;
use crate::tabulate;

/// How `gonio run` was asked to start.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Continue the newest unfinished run.
    pub resume: bool,
    /// Start a new run even if an unfinished one exists.
    pub fresh: bool,
}

/// Why a run stopped without completing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The plan file is unusable.
    #[error(transparent)]
    Plan(#[from] raw::ParseError),
    /// An unfinished run exists and neither --resume nor --fresh was given.
    #[error("campaign '{campaign}' has an unfinished run at {dir} ({state}): continue it with --resume (once the cause is mended, if it failed), or start another with --fresh")]
    Unfinished {
        /// Campaign.
        campaign: String,
        /// Its directory.
        dir: PathBuf,
        /// Its status and why it stopped, as `state.json` has them.
        state: String,
    },
    /// The run is in use by another process.
    #[error(transparent)]
    Locked(#[from] rundir::LockError),
    /// The planner's settings cannot be met (checked with the config; here if the config
    /// changed under a resume).
    #[error("planner: {0}")]
    PlanRequest(#[from] crate::plan::RequestError),
    /// The plan has no point (e.g. an hour budget too small for one).
    #[error("campaign '{0}': the plan has no point to measure")]
    EmptyPlan(String),
    /// --resume with nothing to resume.
    #[error("campaign '{0}' has no unfinished run to resume")]
    NothingToResume(String),
    /// The instrument could not be used.
    #[error(transparent)]
    Instrument(#[from] DriverError),
    /// A journal could not be written or read.
    #[error(transparent)]
    Journal(#[from] journal::JournalError),
    /// The run directory could not be written.
    #[error("{path}: {source}")]
    Io {
        /// What.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Stopped by a signal; the run is marked interrupted.
    #[error("interrupted; continue with: gonio run {} --campaign {campaign} --resume", config.display())]
    Interrupted {
        /// Campaign.
        campaign: String,
        /// The config file the run was started from, for the resume command.
        config: PathBuf,
    },
    /// The completion failed (the raw data is kept).
    #[error("completion failed: {0}")]
    Completion(#[from] complete::CompleteError),
    /// A reading of another instrument (the campaign's, or `readings.txt` in the run
    /// directory) cannot be used.
    #[error("readings: {0}")]
    Readings(String),
    /// The completion's thread ended without a result (it panicked; the raw data is kept).
    #[error("the completion stopped without a result")]
    CompletionLost,
    /// A run cannot be resumed as its files or its campaign's config stand (a file edited or
    /// removed by hand, an active run whose config no longer has the active planner); nothing
    /// was measured.
    #[error("{path}: {why}")]
    Unresumable {
        /// The file at fault.
        path: PathBuf,
        /// Why, and what to do.
        why: String,
    },
}

impl RunError {
    /// Whether the user's input (config, plan, options) is at fault.
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            RunError::Plan(_)
                | RunError::Unfinished { .. }
                | RunError::NothingToResume(_)
                | RunError::EmptyPlan(_)
                | RunError::PlanRequest(_)
                | RunError::Unresumable { .. }
                | RunError::Completion(complete::CompleteError::TooSparse { .. })
                | RunError::Readings(_)
        )
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The run directory.
    pub dir: PathBuf,
    /// Its final state.
    pub state: RunState,
}

impl RunOutcome {
    /// Two lines for the user: where the run is, and what it measured in how much time.
    pub fn summary(&self) -> String {
        let s = &self.state;
        format!(
            "run {} completed: {}\n{} measured, {} failed, {} skipped of {}; instrument time \
             {:.0} s ({:.2} h), wall time {:.1} s",
            s.run_id,
            self.dir.display(),
            s.done,
            s.failed,
            s.skipped,
            s.planned,
            s.instrument_secs,
            s.instrument_secs / 3600.0,
            s.wall_secs
        )
    }
}

/// Runs blocking work (fsyncs, the completion, plots, planning) without stalling the runtime's
/// other tasks: on a multi-threaded runtime (`gonio run`, the daemon) the worker hands its
/// tasks to the others for the duration; on a current-thread runtime (unit tests) there are no
/// others to stall, and it simply runs.
fn blocking<T>(f: impl FnOnce() -> T) -> T {
    use tokio::runtime::{Handle, RuntimeFlavor};
    match Handle::try_current().map(|h| h.runtime_flavor()) {
        Ok(RuntimeFlavor::MultiThread) => tokio::task::block_in_place(f),
        _ => f(),
    }
}

fn key(p: &PlanPoint) -> tabulate::Key {
    tabulate::key(p.ti, p.phr, p.tr)
}

/// Runs (or resumes) a campaign.
pub async fn run(
    cfg: &Config,
    campaign: &Campaign,
    opts: RunOptions,
    cancel: CancellationToken,
    progress: &mut dyn Progress,
) -> Result<RunOutcome, RunError> {
    let campaign_dir = cfg.campaign_dir(campaign);
    std::fs::create_dir_all(&campaign_dir).map_err(io(&campaign_dir))?;
    let unfinished = rundir::to_resume(&campaign_dir);
    // An unfinished run another process is working on is refused at once, whatever was asked:
    // two processes appending to one journal would measure every point twice.
    let locked = match &unfinished {
        Some((dir, _)) if !opts.fresh || opts.resume => Some(rundir::lock(dir)?),
        _ => None,
    };
    let (dir, mut state, mut plan, lock) = match (unfinished, opts.resume) {
        (Some((dir, why)), true) => {
            tracing::info!("resuming run {} ({why})", dir.display());
            resume_dir(cfg, campaign, dir, why, locked.expect("locked above"))?
        }
        (None, true) => return Err(RunError::NothingToResume(campaign.name.clone())),
        (Some((dir, why)), false) if !opts.fresh => {
            let state = match rundir::read_state(&dir) {
                Ok(s) => match &s.message {
                    Some(m) => format!("{why}: {m}"),
                    None => why.to_string(),
                },
                Err(_) => why.to_string(),
            };
            return Err(RunError::Unfinished {
                campaign: campaign.name.clone(),
                dir,
                state,
            });
        }
        _ => blocking(|| {
            new_dir(
                &campaign_dir,
                campaign,
                &cfg.instrument_of(campaign).1.profile,
            )
        })?,
    };
    blocking(|| {
        crate::archive::record(
            &crate::archive::path_of(cfg),
            &crate::archive::roots_of(cfg),
            &dir,
            &state,
        )
    });
    check_active_resume(cfg, campaign, &dir, &state)?;
    // An active run: every round's plan so far, and the loop that plans the next ones.
    let rounds = match (campaign.plan.planner(), &state.active) {
        (Some(planner), Some(_)) => {
            let motors = cfg.instrument_of(campaign).1.profile;
            let later = later_rounds(&dir, &mut state, &plan, &motors, planner.integration)?;
            plan.extend(later);
            Some(ActiveLoop {
                planner: planner.clone(),
                motors,
                method: campaign.completion.method,
                planned: plan.clone(),
            })
        }
        _ => None,
    };
    let session = Instant::now();
    let wall_before = state.wall_secs;
    let result = acquire(
        cfg,
        campaign,
        &dir,
        &mut state,
        (&plan, rounds),
        &cancel,
        progress,
        session,
        wall_before,
    )
    .await;
    state.wall_secs = wall_before + session.elapsed().as_secs_f64();
    state.updated = jiff::Timestamp::now();
    if let Err(e) = result {
        let interrupted = matches!(e, RunError::Interrupted { .. });
        // A run that failed in its first session before journaling anything (a wrong port, an
        // instrument that never answered) leaves no directory: it holds nothing, and it would
        // only stand in the way of the next plain run.
        if !interrupted && state.sessions <= 1 && rundir::journaled_nothing(&dir) {
            match rundir::remove(&dir) {
                Ok(()) => {
                    blocking(|| crate::archive::forget(&crate::archive::path_of(cfg), &dir));
                    tracing::info!(
                        "run {} failed before measuring anything: its directory is removed",
                        dir.display()
                    );
                    return Err(e);
                }
                Err(re) => tracing::warn!("{}: not removed ({re})", dir.display()),
            }
        }
        state.status = if interrupted {
            Status::Interrupted
        } else {
            Status::Failed
        };
        state.message = Some(e.to_string());
        save_state(cfg, &dir, &state)?;
        return Err(e);
    }
    finish(cfg, campaign, dir, state, lock, &cancel).await
}

/// Writes a run's changed state durably, then indexes it in the archive (whose errors are
/// logged, never the run's: the run directory is the record).
fn save_state(cfg: &Config, dir: &Path, state: &RunState) -> Result<(), RunError> {
    rundir::write_state(dir, state, true).map_err(io(&dir.join(files::STATE)))?;
    blocking(|| {
        crate::archive::record(
            &crate::archive::path_of(cfg),
            &crate::archive::roots_of(cfg),
            dir,
            state,
        )
    });
    Ok(())
}

/// A run directory, its state and plan, and the lock held on it for the run's life.
type OpenRun = (PathBuf, RunState, Vec<PlanPoint>, rundir::RunLock);

/// A new run: the plan (made with the instrument's `profile` when a planner makes it), its
/// directory and journals.
fn new_dir(
    campaign_dir: &Path,
    campaign: &Campaign,
    profile: &crate::instrument::profile::MotionProfile,
) -> Result<OpenRun, RunError> {
    let (plan, origin) = match &campaign.plan {
        PlanSource::File(file) => (raw::read_plan(file)?, format!("from {}", file.display())),
        PlanSource::Planner(planner) => {
            let started = Instant::now();
            let p = planner.make(profile)?;
            tracing::info!(
                "planned {} points ({} strategy) in {:.2} s",
                p.len(),
                planner.strategy,
                started.elapsed().as_secs_f64()
            );
            (p, format!("made by the {} planner", planner.strategy))
        }
    };
    if plan.is_empty() {
        return Err(RunError::EmptyPlan(campaign.name.clone()));
    }
    let now = jiff::Timestamp::now();
    let (dir, id, lock, state) = rundir::create(campaign_dir, now, |dir, id| {
        let plan_text = crate::plan::to_text(
            &plan,
            &format!(
                "plan of campaign {} ({} points, {origin})",
                campaign.name,
                plan.len()
            ),
        );
        crate::atomic::write(&dir.join(files::PLAN), plan_text.as_bytes())?;
        Journal::create(
            &dir.join(files::RAW),
            &format!(
                "gonio raw journal: campaign {}, sample {}, run {id} (θi φr θr q)",
                campaign.name, campaign.sample
            ),
        )
        .map_err(std::io::Error::other)?;
        Journal::create(
            &dir.join(files::FAILED),
            "points without value: θi φr θr status reason",
        )
        .map_err(std::io::Error::other)?;
        let mut state = RunState::new(&campaign.name, &campaign.sample, id, plan.len(), now);
        if let Some(p) = campaign
            .plan
            .planner()
            .filter(|p| p.strategy == Strategy::Active)
        {
            state.active = Some(ActiveState {
                hours: p.hours.expect("validated: active needs hours"),
                targets: p.target.unwrap_or_default(),
                round: 1,
                planned_secs: crate::plan::instrument_time(&plan, profile, p.integration),
                rounds: Vec::new(),
                stop: None,
            });
        }
        rundir::write_state(dir, &state, true)?;
        Ok(state)
    })
    .map_err(io(campaign_dir))?;
    tracing::info!("new run {} ({id})", dir.display());
    Ok((dir, state, plan, lock))
}
