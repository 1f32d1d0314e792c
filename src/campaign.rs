//! One acquisition run, start to finish: plan → instrument → journals → completion → outputs.
//!
//! Every measured point is appended to `raw.txt` and fsynced before the instrument moves on;
//! a resumed run skips the points already journaled (in `raw.txt` or `failed.txt`), so after
//! any crash the journal holds each reachable plan point exactly once.

use std::path::{Path, PathBuf};
use std::time::Instant;

use tokio_util::sync::CancellationToken;

use crate::active::{self, ActiveState};
use crate::complete::{self, Options};
use crate::config::{Campaign, Config};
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
    Completion(String),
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
    let unfinished = rundir::newest_unfinished(&campaign_dir);
    // An unfinished run another process is working on is refused at once, whatever was asked:
    // two processes appending to one journal would measure every point twice.
    let locked = match &unfinished {
        Some(dir) if !opts.fresh || opts.resume => Some(rundir::lock(dir)?),
        _ => None,
    };
    let (dir, mut state, mut plan, _lock) = match (unfinished, opts.resume) {
        (Some(dir), true) => resume_dir(dir, locked.expect("locked above"))?,
        (None, true) => return Err(RunError::NothingToResume(campaign.name.clone())),
        (Some(dir), false) if !opts.fresh => {
            let state = match rundir::read_state(&dir) {
                Ok(s) => match &s.message {
                    Some(m) => format!("{}: {m}", rundir::status_name(s.status)),
                    None => rundir::status_name(s.status).to_string(),
                },
                Err(_) => "no readable state.json".to_string(),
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
    check_active_resume(cfg, campaign, &dir, &state)?;
    // An active run: every round's plan so far, and the loop that plans the next ones.
    let rounds = match (&campaign.planner, &state.active) {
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
    match result {
        Ok(()) => {}
        Err(e) => {
            state.status = if matches!(e, RunError::Interrupted { .. }) {
                Status::Interrupted
            } else {
                Status::Failed
            };
            state.message = Some(e.to_string());
            rundir::write_state(&dir, &state, true).map_err(io(&dir))?;
            return Err(e);
        }
    }
    blocking(|| finish(campaign, dir, state))
}

/// After the acquisition: the completion, its tables, report, r-tables and plots.
fn finish(campaign: &Campaign, dir: PathBuf, mut state: RunState) -> Result<RunOutcome, RunError> {
    state.status = Status::Acquired;
    rundir::write_state(&dir, &state, true).map_err(io(&dir))?;
    let (table, u, samples) = match complete_run(campaign, &dir, &mut state) {
        Ok(t) => t,
        Err(e) => {
            state.status = Status::Failed;
            state.message = Some(e.to_string());
            rundir::write_state(&dir, &state, true).map_err(io(&dir))?;
            return Err(e);
        }
    };
    state.status = Status::Completed;
    state.message = None;
    state.finished = Some(jiff::Timestamp::now());
    rundir::write_state(&dir, &state, true).map_err(io(&dir))?;
    write_report(&dir, &state, &table, u.as_ref())?;
    let rtable = crate::road::RTable::of(&|a, b, c| table.lookup(a, b, c));
    crate::atomic::write(&dir.join(files::RTABLE), rtable.to_text().as_bytes())
        .map_err(io(&dir))?;
    let q0 = crate::road::q0(&|a, b, c| table.lookup(a, b, c));
    crate::formats::rtb::write(&dir.join(files::RTB), &rtable, q0, &campaign.sample)
        .map_err(io(&dir))?;
    // Plots are a convenience: a failure is logged, the run stays completed.
    if let Err(e) = crate::plot::write_all(&dir.join(files::PLOTS), &table, &samples) {
        tracing::warn!("plots not written: {e}");
    }
    if let Some(a) = state.active.as_ref().filter(|a| !a.rounds.is_empty()) {
        let path = dir.join(files::PLOTS).join(files::ROUNDS_PLOT);
        let written = crate::plot::rounds_png(&a.rounds)
            .map_err(|e| e.to_string())
            .and_then(|png| crate::atomic::write_fast(&path, &png).map_err(|e| e.to_string()));
        if let Err(e) = written {
            tracing::warn!("{}: not written: {e}", path.display());
        }
    }
    Ok(RunOutcome { dir, state })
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
    let (plan, origin) = match (&campaign.plan, &campaign.planner) {
        (Some(file), _) => (raw::read_plan(file)?, format!("from {}", file.display())),
        (None, Some(planner)) => {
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
        (None, None) => unreachable!("validated: a plan file or a planner"),
    };
    if plan.is_empty() {
        return Err(RunError::EmptyPlan(campaign.name.clone()));
    }
    let now = jiff::Timestamp::now();
    let (dir, id, lock, state) = rundir::create(campaign_dir, now, |dir, id| {
        let plan_text: String = std::iter::once(format!(
            "# plan of campaign {} ({} points, {origin})\n",
            campaign.name,
            plan.len()
        ))
        .chain(
            plan.iter()
                .map(|p| format!("{}\t{}\t{}\n", p.ti, p.phr, p.tr)),
        )
        .collect();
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
            .planner
            .as_ref()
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

fn resume_dir(dir: PathBuf, lock: rundir::RunLock) -> Result<OpenRun, RunError> {
    let state = rundir::read_state(&dir).map_err(io(&dir.join(files::STATE)))?;
    let plan = raw::read_plan(&dir.join(files::PLAN))?;
    tracing::info!(
        "resuming run {} (was {})",
        dir.display(),
        crate::rundir::status_name(state.status)
    );
    Ok((dir, state, plan, lock))
}

/// An active run is resumed as its state records it: its campaign must still have the active
/// planner (whose integration time and limits the rounds use), and a run whose state has no
/// active record must have no round plans. The hours and targets are the run's own (a changed
/// config is said, not followed).
fn check_active_resume(
    cfg: &Config,
    campaign: &Campaign,
    dir: &Path,
    state: &RunState,
) -> Result<(), RunError> {
    let planner = campaign
        .planner
        .as_ref()
        .filter(|p| p.strategy == Strategy::Active);
    match (&state.active, planner) {
        (Some(a), Some(p)) => {
            if p.hours != Some(a.hours) || p.target.unwrap_or_default() != a.targets {
                let targets: Vec<String> = active::Quantity::ALL
                    .iter()
                    .filter_map(|&q| a.targets.of(q).map(|t| format!("{} = {t}", q.name())))
                    .collect();
                let targets = if targets.is_empty() {
                    "no target".to_string()
                } else {
                    format!("target {{ {} }}", targets.join(", "))
                };
                tracing::warn!(
                    "{}: the config's hours or target differ from the run's; the run keeps its own ({} h, {targets})",
                    cfg.source.display(),
                    a.hours,
                );
            }
            Ok(())
        }
        (Some(_), None) => Err(RunError::Unresumable {
            path: cfg.source.clone(),
            why: format!(
                "run {} is an active run (its state.json has rounds), but campaign '{}' no \
                 longer has [campaign.planner] strategy = \"active\": restore it to resume the \
                 run, or start a new one with --fresh",
                dir.display(),
                campaign.name
            ),
        }),
        (None, _) if dir.join(files::round_plan(2)).exists() => Err(RunError::Unresumable {
            path: dir.join(files::STATE),
            why: format!(
                "no active record, yet {} exists: the state was edited or replaced; restore it \
                 or start a new run with --fresh",
                files::round_plan(2)
            ),
        }),
        (None, _) => Ok(()),
    }
}

/// The plans of an active run's rounds after the seed (none for a new run). A round whose
/// plan was written just before the process died, before the state said so, is taken up too:
/// its plan is on disk, fsynced, and nothing of it is measured twice.
fn later_rounds(
    dir: &Path,
    state: &mut RunState,
    seed: &[PlanPoint],
    motors: &crate::instrument::profile::MotionProfile,
    integration: f64,
) -> Result<Vec<PlanPoint>, RunError> {
    let Some(a) = &mut state.active else {
        return Ok(Vec::new());
    };
    // The seed's points, then each round's: a point planned twice (a plan edited by hand)
    // would be measured twice.
    let mut seen: std::collections::HashSet<tabulate::Key> = std::collections::HashSet::new();
    let unique =
        |path: &Path, plan: &[PlanPoint], seen: &mut std::collections::HashSet<_>| match plan
            .iter()
            .find(|p| !seen.insert(key(p)))
        {
            Some(p) => Err(RunError::Unresumable {
                path: path.to_path_buf(),
                why: format!(
                    "the point ({}, {}, {}) is planned twice (in this plan or an earlier \
                     round's): the file was edited; restore it or start a new run with --fresh",
                    p.ti, p.phr, p.tr
                ),
            }),
            None => Ok(()),
        };
    unique(&dir.join(files::PLAN), seed, &mut seen)?;
    let mut plans = Vec::new();
    for n in 2.. {
        let path = dir.join(files::round_plan(n));
        if !path.exists() {
            if n <= a.round {
                return Err(RunError::Unresumable {
                    path,
                    why: format!(
                        "missing, yet state.json says round {} was reached: restore the file \
                         or start a new run with --fresh",
                        a.round
                    ),
                });
            }
            break;
        }
        let round = raw::read_plan(&path)?;
        unique(&path, &round, &mut seen)?;
        if n > a.round {
            a.round = n;
            a.planned_secs += crate::plan::instrument_time(&round, motors, integration);
            state.planned += round.len();
        }
        plans.extend(round);
    }
    Ok(plans)
}

#[allow(clippy::too_many_arguments)]
async fn acquire(
    cfg: &Config,
    campaign: &Campaign,
    dir: &Path,
    state: &mut RunState,
    (plan, mut rounds): (&[PlanPoint], Option<ActiveLoop>),
    cancel: &CancellationToken,
    progress: &mut dyn Progress,
    session: Instant,
    wall_before: f64,
) -> Result<(), RunError> {
    // What the journals already hold.
    let raw_path = dir.join(files::RAW);
    let failed_path = dir.join(files::FAILED);
    let (mut raw_j, raw_rec) = Journal::reopen(&raw_path)?;
    let (mut failed_j, failed_rec) = Journal::reopen(&failed_path)?;
    for (rec, path) in [(&raw_rec, &raw_path), (&failed_rec, &failed_path)] {
        if let Some(t) = &rec.torn {
            tracing::warn!(
                "{}: dropped a torn last line '{t}' (kept in .torn); its point is measured again",
                path.display()
            );
        }
    }
    let measured = journal::parse_samples(&raw_path, &raw_rec.lines)?;
    let no_value = journal::parse_failed(&failed_path, &failed_rec.lines)?;
    let mut settled: std::collections::BTreeSet<tabulate::Key> = measured
        .iter()
        .map(|s| tabulate::key(s.ti, s.phr, s.tr))
        .collect();
    settled.extend(no_value.iter().map(|(p, _)| key(p)));
    // A journaled point no plan has (a plan edited by hand) is settled all the same: the next
    // round must not choose it again.
    if let Some(r) = rounds.as_mut() {
        let planned = active::keys(&r.planned);
        let journaled = measured
            .iter()
            .map(|s| PlanPoint {
                ti: s.ti,
                phr: s.phr,
                tr: s.tr,
            })
            .chain(no_value.iter().map(|(p, _)| *p));
        let unplanned: Vec<PlanPoint> = journaled.filter(|p| !planned.contains(&key(p))).collect();
        r.planned.extend(unplanned);
    }
    state.done = measured.len();
    state.failed = no_value
        .iter()
        .filter(|(_, s)| *s == NoValue::Failed)
        .count();
    state.skipped = no_value.len() - state.failed;
    state.status = Status::Running;
    state.sessions += 1;
    state.message = None;
    let todo: Vec<PlanPoint> = plan
        .iter()
        .filter(|p| !settled.contains(&key(p)))
        .copied()
        .collect();
    progress.begin(plan.len() as u64, (plan.len() - todo.len()) as u64);
    let rounds_over = state.active.as_ref().is_none_or(|a| a.stop.is_some());
    if todo.is_empty() && rounds_over {
        progress.end();
        return Ok(());
    }

    let (_, inst_cfg) = cfg.instrument_of(campaign);
    let mut session = Session {
        dir,
        state,
        raw_j: &mut raw_j,
        failed_j: &mut failed_j,
        progress,
        started: session,
        wall_before,
        connected: false,
        rounds: rounds.as_mut(),
    };
    let result = if inst_cfg.is_sim() {
        let sim = EmbeddedSim::start(&inst_cfg.simulator.clone().unwrap_or_default())
            .await
            .map_err(io(Path::new("embedded simulator")))?;
        let inst = Instrument::new(sim.connector(), inst_cfg.driver.clone(), cancel.clone())
            .with_profile(inst_cfg.profile);
        let r = session.measure_all(inst, &todo).await;
        let _ = sim.stop().await;
        r
    } else {
        let port = SerialConnector {
            path: PathBuf::from(&inst_cfg.port),
        };
        let inst = Instrument::new(port, inst_cfg.driver.clone(), cancel.clone())
            .with_profile(inst_cfg.profile);
        session.measure_all(inst, &todo).await
    };
    session.progress.end();
    match result {
        Err(RunError::Instrument(DriverError::Cancelled)) => Err(RunError::Interrupted {
            campaign: campaign.name.clone(),
            config: cfg.source.clone(),
        }),
        other => other,
    }
}

/// One session of measurements on an open instrument: what it writes to.
struct Session<'a> {
    dir: &'a Path,
    state: &'a mut RunState,
    raw_j: &'a mut Journal,
    failed_j: &'a mut Journal,
    progress: &'a mut dyn Progress,
    started: Instant,
    wall_before: f64,
    /// Whether the instrument was connected and identified in this session.
    connected: bool,
    /// An active run's round loop.
    rounds: Option<&'a mut ActiveLoop>,
}

impl Session<'_> {
    /// Measures `todo` on `inst`; the state's recovery counters add this session's to the
    /// earlier sessions', whether the session completes or fails.
    async fn measure_all<C: Connector>(
        &mut self,
        mut inst: Instrument<C>,
        todo: &[PlanPoint],
    ) -> Result<(), RunError> {
        let before = self.state.recovery;
        let result = self.measure_rounds(&mut inst, todo, before).await;
        self.state.recovery = before + inst.recovery;
        result
    }

    /// `todo`, then (for an active run) round after round until the loop stops.
    async fn measure_rounds<C: Connector>(
        &mut self,
        inst: &mut Instrument<C>,
        todo: &[PlanPoint],
        recovery_before: RecoveryCounts,
    ) -> Result<(), RunError> {
        let mut todo = todo.to_vec();
        loop {
            if !todo.is_empty() {
                self.measure_points(inst, &todo, recovery_before).await?;
            }
            let Some(rounds) = self.rounds.as_deref_mut() else {
                return Ok(());
            };
            let (dir, state) = (self.dir, &mut *self.state);
            match blocking(|| rounds.next_round(dir, state))? {
                Some(batch) => {
                    let s = &*self.state;
                    self.progress
                        .begin(s.planned as u64, (s.done + s.failed + s.skipped) as u64);
                    todo = batch;
                }
                None => return Ok(()),
            }
        }
    }

    async fn measure_points<C: Connector>(
        &mut self,
        inst: &mut Instrument<C>,
        todo: &[PlanPoint],
        recovery_before: RecoveryCounts,
    ) -> Result<(), RunError> {
        let (dir, state) = (self.dir, &mut *self.state);
        if !self.connected {
            let identity: Identity = inst.connect().await?;
            if let Some(was) = &state.instrument {
                if *was != identity {
                    tracing::warn!("this run was started on {was}; continuing on {identity}");
                }
            }
            state.instrument = Some(identity);
            self.connected = true;
        }
        let limits: Limits = inst.limits().await?;
        let t0 = inst.instrument_time().await?.unwrap_or(0.0);
        let secs_before = state.instrument_secs;
        rundir::write_state(dir, state, true).map_err(io(dir))?;
        for (i, p) in todo.iter().enumerate() {
            if !limits.reachable(p.ti, p.phr, p.tr) {
                let why = format!(
                    "outside the instrument's limits (θi ≤ {}, θr ≤ {}, at least {}° from retroreflection)",
                    limits.ti_max, limits.tr_max, limits.retro_min
                );
                let line = journal::failed_line(p, NoValue::Skipped, &why);
                blocking(|| self.failed_j.append(&line))?;
                state.skipped += 1;
            } else {
                let mut outcome = inst.measure(p.ti, p.phr, p.tr).await?;
                if let Some(why) = failure(&outcome) {
                    tracing::info!(
                        "({}, {}, {}): {why}; measuring once more",
                        p.ti,
                        p.phr,
                        p.tr
                    );
                    outcome = inst.measure(p.ti, p.phr, p.tr).await?;
                }
                match outcome {
                    PointOutcome::Measured(q) => {
                        let s = Sample {
                            ti: p.ti,
                            phr: p.phr,
                            tr: p.tr,
                            q,
                        };
                        let line = raw::format_sample(&s);
                        blocking(|| self.raw_j.append(&line))?;
                        state.done += 1;
                    }
                    PointOutcome::Unreachable(e) => {
                        let line = journal::failed_line(p, NoValue::Skipped, &e.to_string());
                        blocking(|| self.failed_j.append(&line))?;
                        state.skipped += 1;
                    }
                    failure @ (PointOutcome::Exposure(_) | PointOutcome::Implausible(_)) => {
                        let why = self::failure(&failure).unwrap_or_default();
                        let line = journal::failed_line(p, NoValue::Failed, &why);
                        blocking(|| self.failed_j.append(&line))?;
                        state.failed += 1;
                    }
                }
            }
            if i % 10 == 9 || i + 1 == todo.len() {
                if let Some(t) = inst.instrument_time().await? {
                    state.instrument_secs = secs_before + (t - t0).max(0.0);
                }
            }
            state.recovery = recovery_before + inst.recovery;
            state.wall_secs = self.wall_before + self.started.elapsed().as_secs_f64();
            state.updated = jiff::Timestamp::now();
            blocking(|| rundir::write_state(dir, state, false)).map_err(io(dir))?;
            self.progress.update(state);
        }
        Ok(())
    }
}

/// An active run's round loop: after each round, complete what the journal holds, record the
/// targeted uncertainties, and plan the next round or stop ([`crate::active`]).
struct ActiveLoop {
    planner: crate::config::PlannerConfig,
    motors: crate::instrument::profile::MotionProfile,
    /// The campaign's completion method: the rounds are assessed with it ([`active::assess`]).
    method: crate::complete::Method,
    /// Every round's plan so far (measured, failed and skipped points alike).
    planned: Vec<PlanPoint>,
}

impl ActiveLoop {
    /// After the current round: records it in the state and returns the next round's plan
    /// (written to its file and fsynced first), or `None` once the run stops measuring.
    fn next_round(
        &mut self,
        dir: &Path,
        state: &mut RunState,
    ) -> Result<Option<Vec<PlanPoint>>, RunError> {
        let started = Instant::now();
        let Some(a) = state.active.as_ref() else {
            return Ok(None);
        };
        if a.stop.is_some() {
            return Ok(None);
        }
        let samples = raw::read_raw(&dir.join(files::RAW), raw::Layout::Paper)
            .map_err(|e| RunError::Completion(e.to_string()))?;
        let assessed = active::assess(&samples, self.method)
            .map_err(|e| RunError::Completion(e.to_string()))?;
        let limits = self.planner.limits();
        let ctx = active::Context {
            limits: &limits,
            motors: &self.motors,
            integration: self.planner.integration,
        };
        let spent = a.spent(state.instrument_secs);
        let earlier: Vec<active::Uncertainties> = a
            .rounds
            .iter()
            .filter(|r| r.round < a.round)
            .map(|r| r.u)
            .collect();
        let decision = active::decide(
            &ctx,
            &a.targets,
            (a.hours, spent),
            &earlier,
            &assessed,
            &self.planned,
        );
        let (done, planned) = (state.done, state.planned);
        let a = state.active.as_mut().expect("checked above");
        let round_points = planned - a.rounds.iter().map(|r| r.points).sum::<usize>();
        if a.rounds.last().is_none_or(|r| r.round < a.round) {
            a.rounds.push(active::RoundRecord {
                round: a.round,
                points: round_points,
                measured: done,
                instrument_secs: spent,
                compute_secs: started.elapsed().as_secs_f64(),
                u: assessed.u,
            });
        }
        tracing::info!(
            "round {} done ({} measured, {:.2} h of {} h): {}",
            a.round,
            done,
            spent / 3600.0,
            a.hours,
            assessed.u.describe(&a.targets)
        );
        // The record is durable before the next round's plan exists: a crash between the two
        // leaves either no next plan (the choice is made again, the same from the same
        // journal) or a next plan the resume takes up, never a round without its record.
        rundir::write_state(dir, state, true).map_err(io(dir))?;
        let a = state.active.as_mut().expect("checked above");
        let next = match decision {
            Ok(batch) => {
                let n = a.round + 1;
                let text = crate::plan::to_text(
                    &batch,
                    &format!(
                        "round {n} of campaign {} ({} points, chosen by the active planner)",
                        state.campaign,
                        batch.len()
                    ),
                );
                crate::atomic::write(&dir.join(files::round_plan(n)), text.as_bytes())
                    .map_err(io(dir))?;
                let secs =
                    crate::plan::instrument_time(&batch, &self.motors, self.planner.integration);
                a.round = n;
                a.planned_secs += secs;
                state.planned += batch.len();
                self.planned.extend(&batch);
                tracing::info!(
                    "round {n}: {} points, {secs:.0} s of instrument time",
                    batch.len()
                );
                Some(batch)
            }
            Err(stop) => {
                tracing::info!("active run stops measuring: {stop}");
                a.stop = Some(stop);
                None
            }
        };
        rundir::write_state(dir, state, true).map_err(io(dir))?;
        Ok(next)
    }
}

/// Why an outcome is a failed measurement (measured once more, then journaled as failed).
fn failure(outcome: &PointOutcome) -> Option<String> {
    match outcome {
        PointOutcome::Exposure(e) => Some(e.to_string()),
        PointOutcome::Implausible(q) => Some(format!(
            "implausible value {q:e} (outside the driver's q_min..q_max)"
        )),
        PointOutcome::Measured(_) | PointOutcome::Unreachable(_) => None,
    }
}

/// The completed table, its per-cell uncertainty (for methods that state one), and the raw
/// samples it was made from.
type Completed = (BrdfTable, Option<BrdfTable>, Vec<Sample>);

/// Completes the run's journal into its tables; returns the table, its uncertainty and the raw
/// samples for the report and the plots.
fn complete_run(
    campaign: &Campaign,
    dir: &Path,
    state: &mut RunState,
) -> Result<Completed, RunError> {
    let raw_path = dir.join(files::RAW);
    let samples = raw::read_raw(&raw_path, raw::Layout::Paper)
        .map_err(|e| RunError::Completion(e.to_string()))?;
    let options = Options {
        method: campaign.completion.method,
        grid: campaign.completion.grid.clone(),
    };
    let started = Instant::now();
    let tab = tabulate::tabulate(&samples);
    let done =
        complete::complete(&tab, &options).map_err(|e| RunError::Completion(e.to_string()))?;
    let seconds = started.elapsed().as_secs_f64();
    for w in &done.warnings {
        tracing::warn!("completion: {w}");
    }
    // ρ(θi) once, the TIS of both BSDF files.
    let rho = done.table.rho_all();
    bsdf::write_with_tis(&dir.join(files::BSDF), &done.table, "Measured", &rho).map_err(io(dir))?;
    tsv::write_with(&dir.join(files::TSV), &done.table, done.u.as_ref()).map_err(io(dir))?;
    if campaign.completion.zemax {
        let zemax = dir.join(files::ZEMAX);
        crate::formats::zemax::write_with_tis(&zemax, &done.table, "Measured", &rho)
            .map_err(io(dir))?;
    }
    if campaign.completion.radiance {
        let xml = dir.join(files::RADIANCE);
        crate::formats::radiance::write(&xml, &done.table, &campaign.sample).map_err(io(dir))?;
    }
    state.completion = Some(CompletionSummary {
        method: campaign.completion.method.to_string(),
        cells: done.table.len(),
        warnings: done.warnings,
        seconds,
        noise: tab.noise,
    });
    Ok((done.table, done.u, samples))
}

/// The report's section on an active run's rounds.
fn active_report(a: &ActiveState) -> String {
    use crate::active::Quantity;
    let mut r = format!("\n## Rounds (active planner, {} h budget)\n\n", a.hours);
    if let Some(stop) = a.stop {
        r.push_str(&format!(
            "Stopped measuring after round {}: {stop}.\n\n",
            a.round
        ));
    }
    let targets: Vec<String> = Quantity::ALL
        .iter()
        .filter_map(|&q| {
            a.targets
                .of(q)
                .map(|t| format!("{} ≤ {:.1} %", q.label(), 100.0 * t))
        })
        .collect();
    if targets.is_empty() {
        r.push_str("No stopping target: the run spends its budget.\n\n");
    } else {
        r.push_str(&format!("Targets: {}.\n\n", targets.join(", ")));
    }
    r.push_str(&format!(
        "Relative standard uncertainties (k = 1) after each round, from the completion \
         of what was measured by then (plotted in `{}/{}`):\n\n",
        files::PLOTS,
        files::ROUNDS_PLOT
    ));
    r.push_str("| round | points | measured | instrument time (h) | compute (s) |");
    for q in Quantity::ALL {
        r.push_str(&format!(" {} |", q.label()));
    }
    r.push_str(&format!(
        "\n|---|---|---|---|---|{}\n",
        "---|".repeat(Quantity::ALL.len())
    ));
    for x in &a.rounds {
        r.push_str(&format!(
            "| {} | {} | {} | {:.2} | {:.2} |",
            x.round,
            x.points,
            x.measured,
            x.instrument_secs / 3600.0,
            x.compute_secs
        ));
        for q in Quantity::ALL {
            r.push_str(&format!(" {:.1} % |", 100.0 * x.u.get(q)));
        }
        r.push('\n');
    }
    r
}

fn write_report(
    dir: &Path,
    s: &RunState,
    table: &BrdfTable,
    u: Option<&BrdfTable>,
) -> Result<(), RunError> {
    let mut r = String::new();
    r.push_str(&format!(
        "# Run {} of campaign {}\n\n",
        s.run_id, s.campaign
    ));
    r.push_str(&format!("- sample: {}\n", s.sample));
    if let Some(i) = &s.instrument {
        r.push_str(&format!("- instrument: {i}\n"));
    }
    r.push_str(&format!(
        "- points: {} planned, {} measured, {} failed, {} skipped (unreachable)\n",
        s.planned, s.done, s.failed, s.skipped
    ));
    r.push_str(&format!(
        "- instrument time: {:.0} s ({:.2} h); wall time: {:.1} s over {} session(s)\n",
        s.instrument_secs,
        s.instrument_secs / 3600.0,
        s.wall_secs,
        s.sessions
    ));
    r.push_str(&format!(
        "- recovered: {} retries, {} reconnections, {} re-homings\n",
        s.recovery.retries, s.recovery.reconnects, s.recovery.rehomes
    ));
    if let Some(a) = &s.active {
        r.push_str(&active_report(a));
    }
    if let Some(c) = &s.completion {
        r.push_str(&format!(
            "\n## Completion\n\nmethod `{}`, {} cells ({}×{}×{}) in {:.1} ms\n\n",
            c.method,
            c.cells,
            table.ti.len(),
            table.phr.len(),
            table.tr.len(),
            c.seconds * 1e3
        ));
        if let Some(n) = c.noise {
            r.push_str(&format!("{}\n\n", n.summary()));
        }
        if let Some(u) = u {
            r.push_str(&format!(
                "{} (column u of `{}`).\n\n",
                complete::uncertainty_summary(u),
                files::TSV
            ));
        }
        r.push_str("| θi | ρ(θi) |\n|---|---|\n");
        for (ti, rho) in table.ti.iter().zip(table.rho_all()) {
            r.push_str(&format!("| {ti} | {rho:.4} |\n"));
        }
        r.push_str(&format!(
            "\n## Road lighting\n\n{}\nThe r-table is in `{}` (for DIALux: `{}`); plots in `{}/`.\n",
            crate::road::Indicators::of_table(table).to_markdown_with(
                u.map(|u| crate::road::Indicators::uncertainty_of(table, u))
                    .as_ref()
            ),
            files::RTABLE,
            files::RTB,
            files::PLOTS
        ));
        if !c.warnings.is_empty() {
            r.push_str("\nWarnings:\n\n");
            for w in &c.warnings {
                r.push_str(&format!("- {w}\n"));
            }
        }
    }
    r.push_str(&format!(
        "\nFiles: `{}`, `{}`, `{}`, `{}`, `{}`, `{}`.\n",
        files::PLAN,
        files::RAW,
        files::FAILED,
        files::STATE,
        files::BSDF,
        files::TSV
    ));
    crate::atomic::write(&dir.join(files::REPORT), r.as_bytes()).map_err(io(dir))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_sim::device::{Device, DeviceConfig};
    use gonio_sim::models::Model;
    use gonio_sim::server::{serve, Speed};
    use std::sync::{Arc, Mutex};

    /// The simulated device on an in-memory duplex, a fresh one per `open`.
    struct Duplex(Arc<Mutex<Device>>);

    impl Connector for Duplex {
        type Io = tokio::io::DuplexStream;
        async fn open(&mut self) -> Result<Self::Io, crate::instrument::serial::OpenError> {
            let (host, dev) = tokio::io::duplex(4096);
            let device = self.0.clone();
            tokio::spawn(async move {
                let _ = serve(&device, dev, Speed::Instant, &CancellationToken::new()).await;
            });
            Ok(host)
        }
        fn describe(&self) -> String {
            "duplex".into()
        }
    }

    /// The run loop alone, without a PTY or a process: every reachable point journaled once
    /// with the model's value, the unreachable ones in failed.txt, the counts in the state.
    #[tokio::test]
    async fn the_run_loop_journals_every_point_once() {
        let d = tempfile::tempdir().unwrap();
        let model = Model::preset("asphalt").unwrap();
        let mut dc = DeviceConfig::new(model.clone());
        dc.noise = 0.0;
        let inst = Instrument::new(
            Duplex(Arc::new(Mutex::new(Device::new(dc)))),
            Default::default(),
            CancellationToken::new(),
        );
        let (raw_path, failed_path) = (d.path().join(files::RAW), d.path().join(files::FAILED));
        let mut raw_j = Journal::create(&raw_path, "raw").unwrap();
        let mut failed_j = Journal::create(&failed_path, "failed").unwrap();
        let todo: Vec<PlanPoint> = [(20.0, 0.0, 21.0), (20.0, 90.0, 30.0), (40.0, 180.0, 10.0)]
            .map(|(ti, phr, tr)| PlanPoint { ti, phr, tr })
            .to_vec();
        let mut state = RunState::new("c", "s", "id", todo.len(), jiff::Timestamp::now());
        let mut progress = crate::progress::Log::new();
        let mut session = Session {
            dir: d.path(),
            state: &mut state,
            raw_j: &mut raw_j,
            failed_j: &mut failed_j,
            progress: &mut progress,
            started: Instant::now(),
            wall_before: 0.0,
            connected: false,
            rounds: None,
        };
        session.measure_all(inst, &todo).await.unwrap();
        assert_eq!((state.done, state.skipped, state.failed), (2, 1, 0));
        let (_, rec) = Journal::reopen(&raw_path).unwrap();
        let samples = journal::parse_samples(&raw_path, &rec.lines).unwrap();
        assert_eq!(samples.len(), 2);
        for s in samples {
            let truth = model.q(s.ti, s.phr, s.tr);
            assert!((s.q / truth - 1.0).abs() < 1e-6, "{s:?} against {truth}");
        }
        let (_, rec) = Journal::reopen(&failed_path).unwrap();
        let failed = journal::parse_failed(&failed_path, &rec.lines).unwrap();
        assert_eq!(failed.len(), 1);
        assert_eq!((failed[0].0.phr, failed[0].1), (0.0, NoValue::Skipped));
    }
}
