//! `gonio daemon`: scheduled campaigns, one run at a time per instrument.
//!
//! One event loop owns the schedule. At each campaign's fire time a job goes into its
//! instrument's queue; an idle instrument takes the next job and runs it exactly as
//! `gonio run` would (journals, completion, report) in a task of its own, so instruments work
//! in parallel while one instrument never runs two campaigns at once. A job for a campaign that
//! is already waiting in the queue merges with it (logged), so a slow instrument does not pile
//! up a backlog of identical runs.
//!
//! Start-up: before anything else, every run left unfinished by a crash or power loss
//! (`running`, `interrupted` or `acquired`) is queued to resume. Then each campaign's
//! `<output>/<campaign>/schedule.json` (the last fire time taken) is compared with the
//! schedule: a time missed while the daemon was down is run once if `catch_up = true`, else
//! logged and skipped. A fire the daemon took but whose run never started (it waited in a busy
//! instrument's queue when the daemon died) is pending in that file, and is treated the same.
//!
//! Signals (wired by [`serve`]): SIGTERM/SIGINT stop taking jobs, cancel the current runs (the
//! driver abandons the wait of the current point; the run is marked interrupted and resumes on
//! the next start) and return; SIGHUP reloads the config, keeping the old one if the new one
//! fails any check a start makes (the daemon lock of a new output included, which it then
//! holds instead of the old one's). Queued jobs follow their campaign to its new instrument.
//!
//! Time: fire times come from a [`Clock`]; sleeps are at most a minute long, so a wall clock
//! that jumps (NTP, suspend) is noticed within a minute. Tests use [`TokioClock`], wall time
//! derived from tokio's clock, so that paused-time tests advance both together.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use futures::future::BoxFuture;
use jiff::Timestamp;
use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;
use tracing::Instrument as _;

mod lock;
mod status;

pub use lock::{lock, running_daemon, Lock, LockError, LockInfo};
pub use status::status;

use crate::config::{Campaign, Config, ConfigError};
use crate::run::{self, RunOptions};
use crate::rundir;

/// The longest sleep between two looks at the wall clock.
const MAX_SLEEP: Duration = Duration::from_secs(60);

/// Where the daemon's lock and pid file live, inside the output directory.
pub const LOCK_FILE: &str = "daemon.lock";
/// Per campaign directory: the last fire time the daemon took.
pub const SCHEDULE_FILE: &str = "schedule.json";
/// Inside the output directory: what the daemon is running and what waits, for `gonio status`.
pub const STATE_FILE: &str = "daemon-state.json";

/// `daemon-state.json`: rewritten after every event of the loop.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct DaemonState {
    /// When it was written.
    pub updated: Option<Timestamp>,
    /// Every run in progress.
    pub running: Vec<Running>,
    /// Every queued run, in queue order.
    pub queued: Vec<Queued>,
}

/// A run in progress, in `daemon-state.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Running {
    /// The instrument.
    pub instrument: String,
    /// The campaign.
    pub campaign: String,
    /// When it started.
    pub since: Timestamp,
}

/// A queued run, in `daemon-state.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Queued {
    /// The instrument it waits for.
    pub instrument: String,
    /// The campaign.
    pub campaign: String,
    /// Why it runs (`"resume"`, `{"scheduled": time}`, `{"catch_up": time}`).
    pub why: JobKind,
}

/// The wall clock the schedule is read against.
pub trait Clock: Send + Sync {
    /// Now.
    fn now(&self) -> Timestamp;
}

/// The system's wall clock.
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Timestamp {
        Timestamp::now()
    }
}

/// Wall time that moves with tokio's clock from a fixed start (for paused-time tests).
#[derive(Debug, Clone, Copy)]
pub struct TokioClock {
    wall: Timestamp,
    mono: tokio::time::Instant,
}

impl TokioClock {
    /// A clock reading `wall` now.
    pub fn starting_at(wall: Timestamp) -> TokioClock {
        TokioClock {
            wall,
            mono: tokio::time::Instant::now(),
        }
    }
}

impl Clock for TokioClock {
    fn now(&self) -> Timestamp {
        let d = jiff::SignedDuration::try_from(self.mono.elapsed()).expect("elapsed fits");
        self.wall.checked_add(d).expect("in range")
    }
}

/// Why a job is run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    /// Continue a run left unfinished.
    Resume,
    /// The schedule fired at this time.
    Scheduled(Timestamp),
    /// A time missed while the daemon was down (`catch_up = true`).
    CatchUp(Timestamp),
}

impl JobKind {
    /// Why the job runs, in words, times in the zone `tz` (logs and `gonio status`).
    pub fn describe(&self, tz: &jiff::tz::TimeZone) -> String {
        match self {
            JobKind::Resume => "resuming an unfinished run".to_string(),
            JobKind::Scheduled(t) => format!("due {}", crate::schedule::show_in(tz, *t)),
            JobKind::CatchUp(t) => format!(
                "catching up {}, missed while down",
                crate::schedule::show_in(tz, *t)
            ),
        }
    }
}

/// A queued run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Job {
    /// Campaign name.
    pub campaign: String,
    /// Why.
    pub kind: JobKind,
}

/// How a run ended, as the daemon logs it: each with one line for the log.
#[derive(Debug, Clone)]
pub enum RunEnd {
    /// The run finished (table written).
    Completed(String),
    /// The run was interrupted by the daemon's stop (it resumes at the next start).
    Interrupted(String),
    /// The run failed (resumable once the cause is mended).
    Failed(String),
}

/// Runs one job; the real one is [`CampaignRunner`].
pub trait Runner: Send + Sync + 'static {
    /// Runs `job` of `campaign` (from `cfg`) until it ends or `cancel` fires.
    fn run(
        &self,
        cfg: Arc<Config>,
        campaign: Campaign,
        job: Job,
        cancel: CancellationToken,
    ) -> BoxFuture<'static, RunEnd>;
}

/// Runs jobs as `gonio run` does: [`run::run`], progress as log lines.
pub struct CampaignRunner;

impl Runner for CampaignRunner {
    fn run(
        &self,
        cfg: Arc<Config>,
        campaign: Campaign,
        job: Job,
        cancel: CancellationToken,
    ) -> BoxFuture<'static, RunEnd> {
        Box::pin(async move {
            let opts = match job.kind {
                JobKind::Resume => RunOptions {
                    resume: true,
                    fresh: false,
                },
                // A scheduled run is a new run: an unfinished one it finds failed (the others
                // were resumed at start-up) and keeps its data for `gonio run --resume`.
                JobKind::Scheduled(_) | JobKind::CatchUp(_) => RunOptions {
                    resume: false,
                    fresh: true,
                },
            };
            let mut progress = crate::progress::Log::new();
            match run::run(&cfg, &campaign, opts, cancel, &mut progress).await {
                Ok(out) => RunEnd::Completed(format!(
                    "run {} completed: {} measured, {} failed, {} skipped; {}",
                    out.state.run_id,
                    out.state.done,
                    out.state.failed,
                    out.state.skipped,
                    out.dir.display()
                )),
                Err(e @ run::RunError::Interrupted { .. }) => RunEnd::Interrupted(e.to_string()),
                Err(e) => RunEnd::Failed(e.to_string()),
            }
        })
    }
}

/// What the signal handlers tell the loop.
#[derive(Debug)]
pub enum Control {
    /// Use this config from now on.
    Reload(Box<Config>),
    /// Stop: no new jobs, cancel the current runs, return.
    Stop,
}

/// `schedule.json`: the last fire time the daemon took for a campaign, and the fire it took
/// that has no run directory yet.
///
/// `last_due` moves on as soon as a fire is taken, so that a restart does not take it again;
/// `pending` keeps the fire until its run exists, so that a fire waiting in a busy
/// instrument's queue when the daemon dies (kill -9, power loss) is not lost with the queue:
/// the next start runs it (as a catch-up) unless a run directory started after it exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
struct ScheduleMark {
    last_due: Timestamp,
    /// The latest fire taken whose run directory is not known to exist (absent in the files
    /// of older versions: nothing pending).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pending: Option<Timestamp>,
}

fn read_mark(campaign_dir: &Path) -> Option<ScheduleMark> {
    let text = std::fs::read_to_string(campaign_dir.join(SCHEDULE_FILE)).ok()?;
    serde_json::from_str::<ScheduleMark>(&text).ok()
}

fn write_mark(campaign_dir: &Path, mark: ScheduleMark) {
    let text = serde_json::to_string(&mark).expect("serializable");
    let r = std::fs::create_dir_all(campaign_dir)
        .and_then(|_| crate::atomic::write(&campaign_dir.join(SCHEDULE_FILE), text.as_bytes()));
    if let Err(e) = r {
        tracing::error!(
            "{}: cannot record the last fire time: {e}",
            campaign_dir.display()
        );
    }
}

/// Whether a run directory of the campaign started at or after `t` (the run of a fire at `t`
/// starts after it).
fn has_run_since(campaign_dir: &Path, t: Timestamp) -> bool {
    rundir::runs(campaign_dir)
        .iter()
        .rev()
        .any(|d| rundir::read_state(d).is_ok_and(|s| s.started >= t))
}

/// The scheduler's state.
pub struct Daemon<R: Runner, C: Clock> {
    cfg: Arc<Config>,
    runner: Arc<R>,
    clock: C,
    /// Next fire time per scheduled campaign.
    next: BTreeMap<String, Timestamp>,
    /// Waiting jobs per instrument.
    queues: BTreeMap<String, VecDeque<Job>>,
    /// Instrument → campaign it is running.
    busy: BTreeMap<String, String>,
    /// When each campaign last started a run (for a fair pick from the queue).
    last_started: BTreeMap<String, Timestamp>,
    tasks: JoinSet<(String, Job, RunEnd)>,
    /// Task id → instrument, to free the right one if a run task panics.
    task_instrument: BTreeMap<tokio::task::Id, String>,
    cancel: CancellationToken,
    /// The output directory's lock ([`lock`]), when the daemon holds it: a reload to another
    /// output moves it there.
    lock: Option<Lock>,
}

impl<R: Runner, C: Clock> Daemon<R, C> {
    /// A daemon for `cfg` (already validated, see [`check_startup`]).
    pub fn new(cfg: Config, runner: R, clock: C) -> Self {
        Daemon {
            cfg: Arc::new(cfg),
            runner: Arc::new(runner),
            clock,
            next: BTreeMap::new(),
            queues: BTreeMap::new(),
            busy: BTreeMap::new(),
            last_started: BTreeMap::new(),
            tasks: JoinSet::new(),
            task_instrument: BTreeMap::new(),
            cancel: CancellationToken::new(),
            lock: None,
        }
    }

    /// The daemon holds `lock`, its output directory's: a reload that changes the output
    /// takes the new one's lock first and lets this one go.
    pub fn holding(mut self, lock: Lock) -> Self {
        self.lock = Some(lock);
        self
    }

    fn campaign_dir(&self, name: &str) -> PathBuf {
        match self.cfg.campaigns.iter().find(|c| c.name == name) {
            Some(c) => self.cfg.campaign_dir(c),
            None => self.cfg.output.join(name),
        }
    }

    /// Start-up: resume unfinished runs, catch up or skip missed times, plan the next fires.
    fn start(&mut self) {
        let now = self.clock.now();
        let campaigns = self.cfg.campaigns.clone();
        for c in &campaigns {
            if let Some((dir, why)) = rundir::to_resume(&self.campaign_dir(&c.name)) {
                if why.is_automatic() {
                    tracing::info!(
                        campaign = %c.name,
                        "unfinished run {} found ({why}): resuming it first",
                        dir.display()
                    );
                    self.enqueue(Job {
                        campaign: c.name.clone(),
                        kind: JobKind::Resume,
                    });
                } else {
                    tracing::warn!(
                        campaign = %c.name,
                        "run {} {why}; left for `gonio run --resume`",
                        dir.display()
                    );
                }
            }
        }
        for c in &campaigns {
            let Some(schedule) = c.schedule.clone() else {
                tracing::info!(campaign = %c.name, "no schedule: not run by the daemon");
                continue;
            };
            let dir = self.campaign_dir(&c.name);
            let Some(old) = read_mark(&dir) else {
                write_mark(
                    &dir,
                    ScheduleMark {
                        last_due: now,
                        pending: None,
                    },
                );
                self.plan_next(c, now);
                continue;
            };
            let mut mark = old;
            // A fire taken before the daemon stopped whose run never started (it waited in a
            // busy instrument's queue): the queue died with the daemon, the mark did not.
            if let Some(p) = mark.pending {
                if has_run_since(&dir, p) {
                    // Its run exists (and was queued above to resume if unfinished).
                    mark.pending = None;
                } else if c.catch_up {
                    tracing::info!(
                        campaign = %c.name,
                        "{} was due but its run never started (the daemon stopped while it \
                         waited): running it once now (catch_up = true)",
                        schedule.show(p)
                    );
                    self.enqueue(Job {
                        campaign: c.name.clone(),
                        kind: JobKind::CatchUp(p),
                    });
                } else {
                    tracing::info!(
                        campaign = %c.name,
                        "{} was due but its run never started (the daemon stopped while it \
                         waited): skipped (catch_up = false)",
                        schedule.show(p)
                    );
                    mark.pending = None;
                }
            }
            if let Some(missed) = schedule
                .last_at_or_before(now)
                .filter(|&m| m > mark.last_due)
            {
                if c.catch_up {
                    tracing::info!(
                        campaign = %c.name,
                        "missed {} while down: running it once now (catch_up = true)",
                        schedule.show(missed)
                    );
                    self.enqueue(Job {
                        campaign: c.name.clone(),
                        kind: JobKind::CatchUp(missed),
                    });
                    mark.pending = Some(missed);
                } else {
                    tracing::info!(
                        campaign = %c.name,
                        "missed {} while down: skipped (catch_up = false)",
                        schedule.show(missed)
                    );
                }
                mark.last_due = missed;
            }
            if mark != old {
                write_mark(&dir, mark);
            }
            self.plan_next(c, now);
        }
    }

    fn plan_next(&mut self, c: &Campaign, now: Timestamp) {
        let Some(schedule) = c.schedule.clone() else {
            self.next.remove(&c.name);
            return;
        };
        match schedule.next_after(now) {
            Some(t) => {
                tracing::info!(campaign = %c.name, "next run at {}", schedule.show(t));
                self.next.insert(c.name.clone(), t);
            }
            None => {
                tracing::warn!(campaign = %c.name, "schedule '{}' never fires again", schedule.pattern());
                self.next.remove(&c.name);
            }
        }
    }

    fn instrument_of(&self, campaign: &str) -> Option<String> {
        self.cfg
            .campaigns
            .iter()
            .find(|c| c.name == campaign)
            .map(|c| self.cfg.instrument_of(c).0.to_string())
    }

    fn enqueue(&mut self, job: Job) {
        let Some(inst) = self.instrument_of(&job.campaign) else {
            return;
        };
        let queue = self.queues.entry(inst.clone()).or_default();
        // A fire merges with a new run of the campaign already waiting, not with a resumption
        // waiting: that continues an old run, and the fire asks for a new one.
        let new_run = |k: JobKind| k != JobKind::Resume;
        if queue
            .iter()
            .any(|j| j.campaign == job.campaign && new_run(j.kind) == new_run(job.kind))
        {
            tracing::info!(
                campaign = %job.campaign,
                "already waiting for instrument '{inst}': this fire merges with the queued run"
            );
            return;
        }
        queue.push_back(job.clone());
        if let Some(running) = self.busy.get(&inst) {
            tracing::info!(
                campaign = %job.campaign,
                "instrument '{inst}' is busy with campaign '{running}': queued (position {})",
                queue.len()
            );
        }
    }

    /// Queues every campaign whose fire time has come.
    fn fire_due(&mut self) {
        let now = self.clock.now();
        let due: Vec<(String, Timestamp)> = self
            .next
            .iter()
            .filter(|(_, &t)| t <= now)
            .map(|(n, &t)| (n.clone(), t))
            .collect();
        for (name, t) in due {
            let Some(c) = self.cfg.campaigns.iter().find(|c| c.name == name).cloned() else {
                self.next.remove(&name);
                continue;
            };
            // Taken, and pending until its run exists.
            write_mark(
                &self.campaign_dir(&name),
                ScheduleMark {
                    last_due: t,
                    pending: Some(t),
                },
            );
            self.enqueue(Job {
                campaign: name,
                kind: JobKind::Scheduled(t),
            });
            self.plan_next(&c, now);
        }
    }

    /// The queued job an idle instrument takes next: resumptions first, then the campaign
    /// that started a run least recently (never first), then the order of the queue — so
    /// campaigns that keep their instrument busy take turns instead of one of them hogging it.
    /// A campaign already running (on another instrument, after a reload moved it) waits: one
    /// sample is never measured twice at once.
    fn pick(&self, queue: &VecDeque<Job>) -> Option<usize> {
        queue
            .iter()
            .enumerate()
            .filter(|(_, j)| !self.busy.values().any(|c| *c == j.campaign))
            .min_by_key(|(i, j)| {
                (
                    j.kind != JobKind::Resume,
                    self.last_started.get(&j.campaign).copied(),
                    *i,
                )
            })
            .map(|(i, _)| i)
    }

    /// Starts the next job on every idle instrument.
    fn dispatch(&mut self) {
        let idle: Vec<String> = self
            .queues
            .iter()
            .filter(|(i, q)| !q.is_empty() && !self.busy.contains_key(*i))
            .map(|(i, _)| i.clone())
            .collect();
        for inst in idle {
            while let Some(i) = self.queues.get(&inst).and_then(|q| self.pick(q)) {
                let job = self
                    .queues
                    .get_mut(&inst)
                    .and_then(|q| q.remove(i))
                    .expect("picked");
                let Some(c) = self
                    .cfg
                    .campaigns
                    .iter()
                    .find(|c| c.name == job.campaign)
                    .cloned()
                else {
                    tracing::warn!(campaign = %job.campaign, "no longer in the config: dropped");
                    continue;
                };
                tracing::info!(
                    campaign = %c.name,
                    "starting on instrument '{inst}' ({})",
                    job.kind.describe(&self.cfg.time_zone())
                );
                self.busy.insert(inst.clone(), c.name.clone());
                self.last_started.insert(c.name.clone(), self.clock.now());
                let span = tracing::info_span!("run", campaign = %c.name);
                let fut =
                    self.runner
                        .run(self.cfg.clone(), c, job.clone(), self.cancel.child_token());
                let inst2 = inst.clone();
                let handle = self
                    .tasks
                    .spawn(async move { (inst2, job, fut.await) }.instrument(span));
                self.task_instrument.insert(handle.id(), inst.clone());
                break;
            }
        }
    }

    fn finished(&mut self, inst: String, job: Job, end: RunEnd) {
        self.busy.remove(&inst);
        if matches!(job.kind, JobKind::Scheduled(_) | JobKind::CatchUp(_)) {
            self.settle_pending(&job.campaign);
        }
        match end {
            RunEnd::Completed(message) => tracing::info!(campaign = %job.campaign, "{message}"),
            RunEnd::Interrupted(_) => tracing::warn!(
                campaign = %job.campaign,
                "run interrupted by the stop; the daemon resumes it when it starts again"
            ),
            RunEnd::Failed(message) => tracing::error!(
                campaign = %job.campaign,
                "run ended without a table: {message}"
            ),
        }
    }

    /// A new run of `campaign` ended (its run directory exists, or it failed before making
    /// one, which is its outcome too): the pending fire it ran is no longer pending. A fire
    /// taken after the run started stays pending (it waits in the queue).
    fn settle_pending(&mut self, campaign: &str) {
        let Some(started) = self.last_started.get(campaign).copied() else {
            return;
        };
        let dir = self.campaign_dir(campaign);
        if let Some(mut mark) = read_mark(&dir) {
            if mark.pending.is_some_and(|p| p <= started) {
                mark.pending = None;
                write_mark(&dir, mark);
            }
        }
    }

    /// SIGHUP: the new config if it passes every start-up check ([`check_startup`], and the
    /// lock of its output when that moves), else the old one stays, logged — a reload never
    /// accepts what a start would refuse. A daemon whose output moved holds the new output's
    /// lock, taken before the old one is let go, so that a second daemon started on the new
    /// output is refused instead of running every fire a second time.
    fn reload(&mut self, cfg: Config) {
        let keep = |why: String| tracing::error!("SIGHUP: keeping the old configuration: {why}");
        if let Err(e) = check_startup(&cfg) {
            return keep(e.to_string());
        }
        if self.lock.is_some() && !same_dir(&cfg.output, &self.cfg.output) {
            match lock(&cfg) {
                Ok(new) => {
                    tracing::info!(
                        "output moved from {} to {}: the daemon's lock moves with it",
                        self.cfg.output.display(),
                        cfg.output.display()
                    );
                    self.lock = Some(new);
                }
                Err(e) => {
                    return keep(format!(
                        "cannot take the new output's lock ({e}); this daemon keeps {}",
                        self.cfg.output.display()
                    ))
                }
            }
        }
        tracing::info!("configuration reloaded from {}", cfg.source.display());
        let old = std::mem::replace(&mut self.cfg, Arc::new(cfg));
        self.requeue(&old);
        let now = self.clock.now();
        self.next.clear();
        for c in self.cfg.campaigns.clone() {
            self.plan_next(&c, now);
        }
    }

    /// After a reload, each queued job waits for its campaign's instrument in the new config
    /// (a campaign moved to another instrument takes its jobs along); the jobs of a campaign
    /// no longer in the config are dropped, and their fires with them (no catch-up later).
    fn requeue(&mut self, old: &Config) {
        for (inst, queue) in std::mem::take(&mut self.queues) {
            for job in queue {
                let Some(c) = self.cfg.campaigns.iter().find(|c| c.name == job.campaign) else {
                    tracing::warn!(
                        campaign = %job.campaign,
                        "no longer in the configuration: its queued run ({}) is dropped",
                        job.kind.describe(&self.cfg.time_zone())
                    );
                    if let Some(c) = old.campaigns.iter().find(|c| c.name == job.campaign) {
                        let dir = old.campaign_dir(c);
                        if let Some(mark) = read_mark(&dir).filter(|m| m.pending.is_some()) {
                            write_mark(
                                &dir,
                                ScheduleMark {
                                    pending: None,
                                    ..mark
                                },
                            );
                        }
                    }
                    continue;
                };
                let to = self.cfg.instrument_of(c).0.to_string();
                if to != inst {
                    tracing::info!(
                        campaign = %c.name,
                        "now on instrument '{to}': its queued run moves there from '{inst}'"
                    );
                }
                self.queues.entry(to).or_default().push_back(job);
            }
        }
    }

    /// Writes `daemon-state.json` for `gonio status`; nothing else reads it, so a failure to
    /// write it is only logged (at debug level: it is retried after every event).
    fn write_state(&self) {
        let state = DaemonState {
            updated: Some(self.clock.now()),
            running: self
                .busy
                .iter()
                .map(|(i, c)| {
                    let since = self
                        .last_started
                        .get(c)
                        .copied()
                        .unwrap_or(Timestamp::UNIX_EPOCH);
                    Running {
                        instrument: i.clone(),
                        campaign: c.clone(),
                        since,
                    }
                })
                .collect(),
            queued: self
                .queues
                .iter()
                .flat_map(|(i, q)| {
                    q.iter().map(move |j| Queued {
                        instrument: i.clone(),
                        campaign: j.campaign.clone(),
                        why: j.kind,
                    })
                })
                .collect(),
        };
        let text = serde_json::to_string_pretty(&state).expect("serializable");
        if let Err(e) =
            crate::atomic::write_fast(&self.cfg.output.join(STATE_FILE), text.as_bytes())
        {
            tracing::debug!("{STATE_FILE} not written: {e}");
        }
    }

    /// Runs until [`Control::Stop`]. A run task that panicked, or a control channel that
    /// closed without a stop (its sender died), is a failure: the daemon stops as it would on
    /// a stop — runs interrupted, resumable — and says why, so that the process exits non-zero
    /// and a service manager restarts it rather than taking a silent death for a clean exit.
    pub async fn run(mut self, mut control: mpsc::Receiver<Control>) -> Result<(), Failure> {
        let mut failure = None;
        self.start();
        loop {
            self.dispatch();
            self.write_state();
            let now = self.clock.now();
            let wait = self
                .next
                .values()
                .min()
                .map(|&t| {
                    let d = now.duration_until(t);
                    Duration::try_from(d).unwrap_or(Duration::ZERO)
                })
                .unwrap_or(MAX_SLEEP)
                .min(MAX_SLEEP);
            tokio::select! {
                _ = tokio::time::sleep(wait) => self.fire_due(),
                Some(done) = self.tasks.join_next_with_id(), if !self.tasks.is_empty() => match done {
                    Ok((id, (inst, job, end))) => {
                        self.task_instrument.remove(&id);
                        self.finished(inst, job, end);
                    }
                    Err(e) => {
                        // A panic in a run: its run directory says where it stopped (and is
                        // resumed at the next start).
                        let inst = self.task_instrument.remove(&e.id()).unwrap_or_default();
                        self.busy.remove(&inst);
                        let why = Failure::RunPanicked { instrument: inst, source: e };
                        tracing::error!("{why}; stopping the daemon");
                        failure = Some(why);
                        break;
                    }
                },
                ctl = control.recv() => match ctl {
                    Some(Control::Reload(cfg)) => self.reload(*cfg),
                    Some(Control::Stop) => break,
                    None => {
                        let why = Failure::ControlLost;
                        tracing::error!("{why}; stopping the daemon");
                        failure = Some(why);
                        break;
                    }
                },
            }
        }
        let running: Vec<&str> = self.busy.values().map(String::as_str).collect();
        if running.is_empty() {
            tracing::info!("stopping; no run to interrupt");
        } else {
            tracing::info!("stopping; interrupting campaign(s) {}", running.join(", "));
        }
        self.cancel.cancel();
        while let Some(done) = self.tasks.join_next().await {
            if let Ok((inst, job, end)) = done {
                self.finished(inst, job, end);
            }
        }
        for (inst, q) in &self.queues {
            if !q.is_empty() {
                // Their fires stay pending in schedule.json: the next start runs them if the
                // campaign has catch_up = true.
                tracing::info!(
                    "instrument '{inst}': {} queued run(s) dropped (run on the next start with \
                     catch_up = true)",
                    q.len()
                );
            }
        }
        self.queues.clear();
        self.write_state();
        failure.map_or(Ok(()), Err)
    }
}

/// Whether two output paths name one directory (a reload to another spelling of the same
/// directory keeps its lock: taking it again would find it held, by this very daemon).
fn same_dir(a: &Path, b: &Path) -> bool {
    let real = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    real(a) == real(b)
}

/// Checks what the config cannot say by itself: at least one campaign is scheduled, and the
/// output directory can be written. Errors name the key.
pub fn check_startup(cfg: &Config) -> Result<(), ConfigError> {
    let err = |message: String| ConfigError::new(&cfg.source, None, message);
    if !cfg.campaigns.iter().any(|c| c.schedule.is_some()) {
        return Err(err(
            "no [[campaign]] has a schedule: nothing for the daemon to run".into(),
        ));
    }
    cfg.check_outputs(None)?;
    Ok(())
}

/// Why `gonio daemon` stopped other than on a signal.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DaemonError {
    /// The config (or the output directory) cannot be used: nothing ran.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The daemon ran and failed (a task panicked); the runs are resumable.
    #[error("daemon failed: {0}")]
    Failed(#[from] Failure),
}

/// Why a running daemon stopped by itself (the runs are interrupted, resumable).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Failure {
    /// A run task panicked (a bug): its run directory says where it stopped.
    #[error("the run on instrument '{instrument}' panicked: {source}")]
    RunPanicked {
        /// The instrument it ran on.
        instrument: String,
        /// The task's end.
        source: tokio::task::JoinError,
    },
    /// The control channel closed without a stop: its sender (the signal handler) died.
    #[error("the signal handler stopped unexpectedly")]
    ControlLost,
}

/// `gonio daemon CONFIG`: validates, locks, wires the signals and runs until SIGTERM/SIGINT.
pub async fn serve(config_path: &Path) -> Result<(), DaemonError> {
    let cfg = Config::load(config_path)?;
    check_startup(&cfg)?;
    let held = lock(&cfg).map_err(|e| ConfigError::new(&cfg.source, None, e.to_string()))?;
    if let Some(n) = crate::archive::sync_config(&cfg) {
        tracing::info!(
            "archive {}: {n} runs",
            crate::archive::path_of(&cfg).display()
        );
    }
    // The handlers are in place before the daemon says it started: a signal sent on that line
    // must not find the default action (death without a word, SIGHUP included).
    use tokio::signal::unix::{signal, SignalKind};
    let handler = |kind: SignalKind| {
        signal(kind)
            .map_err(|e| ConfigError::new(&cfg.source, None, format!("cannot catch signals: {e}")))
    };
    let (mut term, mut int, mut hup) = (
        handler(SignalKind::terminate())?,
        handler(SignalKind::interrupt())?,
        handler(SignalKind::hangup())?,
    );
    tracing::info!(
        "daemon started (pid {}) on {}: {} campaign(s), time zone {}",
        std::process::id(),
        config_path.display(),
        cfg.campaigns.len(),
        cfg.timezone
    );
    let (tx, rx) = mpsc::channel(8);
    let path = config_path.to_path_buf();
    let signals = tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = term.recv() => break,
                _ = int.recv() => break,
                _ = hup.recv() => match Config::load(&path) {
                    Ok(new) => {
                        if tx.send(Control::Reload(Box::new(new))).await.is_err() {
                            return;
                        }
                    }
                    Err(e) => tracing::error!("SIGHUP: keeping the old configuration: {e}"),
                },
            }
        }
        tracing::warn!("signal received: no new runs; interrupting the current ones");
        let _ = tx.send(Control::Stop).await;
    });
    let web_stop = CancellationToken::new();
    let web = start_web(&cfg, web_stop.clone()).await;
    let ran = Daemon::new(cfg, CampaignRunner, SystemClock)
        .holding(held)
        .run(rx)
        .await;
    signals.abort();
    web_stop.cancel();
    if let Some(task) = web {
        let _ = task.await;
    }
    match ran {
        Ok(()) => {
            tracing::info!("daemon stopped");
            Ok(())
        }
        Err(why) => Err(why.into()),
    }
}

/// Starts the web page of `cfg` (unless `[web] enabled = false`) until `stop`: its queue read
/// from `daemon-state.json`. An address that cannot be bound is logged as an error and the
/// daemon runs on without the page (it measures; the page only shows). The page keeps the
/// config it started with: a SIGHUP reload reaches it at the next start.
async fn start_web(cfg: &Config, stop: CancellationToken) -> Option<tokio::task::JoinHandle<()>> {
    if !cfg.web.enabled {
        return None;
    }
    let (output, tz, since) = (cfg.output.clone(), cfg.time_zone(), Timestamp::now());
    let queue: crate::web::QueueSource = std::sync::Arc::new(move || {
        let state: DaemonState = std::fs::read_to_string(output.join(STATE_FILE))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        crate::web::Queue {
            daemon_since: Some(since),
            running: state
                .running
                .into_iter()
                .map(|r| crate::web::RunningJob {
                    instrument: r.instrument,
                    campaign: r.campaign,
                    since: r.since,
                })
                .collect(),
            queued: state
                .queued
                .into_iter()
                .map(|q| crate::web::QueuedJob {
                    instrument: q.instrument,
                    campaign: q.campaign,
                    why: q.why.describe(&tz),
                })
                .collect(),
        }
    });
    match crate::web::serve(cfg.clone(), queue, stop).await {
        Ok((addr, task)) => {
            tracing::info!("web page at http://{addr}/");
            Some(task)
        }
        Err(e) => {
            tracing::error!(
                "web page not served: cannot listen on {} ({e}); the daemon runs on without it \
                 (web.listen in {})",
                cfg.web.listen,
                cfg.source.display()
            );
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// One recorded run: campaign, why, start, end.
    type Ran = (String, JobKind, Timestamp, Timestamp);

    /// A run that takes a fixed (virtual) time per campaign and records when it ran.
    #[derive(Clone, Default)]
    struct Recorder {
        took: BTreeMap<String, u64>,
        log: Arc<Mutex<Vec<Ran>>>,
        clock: Option<TokioClock>,
        /// Also keep run directories as `run::run` does: a new run makes one (state
        /// `running`) when it starts, and a run that ends marks it completed.
        dirs: bool,
    }

    impl Runner for Recorder {
        fn run(
            &self,
            cfg: Arc<Config>,
            campaign: Campaign,
            job: Job,
            cancel: CancellationToken,
        ) -> BoxFuture<'static, RunEnd> {
            let secs = self.took.get(&campaign.name).copied().unwrap_or(1);
            let log = self.log.clone();
            let clock = self.clock.expect("a clock");
            let dirs = self.dirs.then(|| cfg.campaign_dir(&campaign));
            Box::pin(async move {
                let t0 = clock.now();
                let run = dirs.as_ref().and_then(|cd| match job.kind {
                    JobKind::Resume => rundir::to_resume(cd).map(|(d, _)| d),
                    _ => {
                        let id = rundir::new_run_id(cd, t0);
                        let dir = cd.join(&id);
                        std::fs::create_dir_all(&dir).unwrap();
                        let state = rundir::RunState::new(&campaign.name, "s", &id, 1, t0);
                        rundir::write_state(&dir, &state, true).unwrap();
                        Some(dir)
                    }
                });
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_secs(secs)) => {}
                    _ = cancel.cancelled() => {}
                }
                if let Some(dir) = run {
                    let mut state = rundir::read_state(&dir).unwrap();
                    state.status = rundir::Status::Completed;
                    // A completed run has its outputs (else it is finished again on resume).
                    for f in rundir::REQUIRED_OUTPUTS {
                        std::fs::write(dir.join(f), "").unwrap();
                    }
                    rundir::write_state(&dir, &state, true).unwrap();
                }
                log.lock()
                    .unwrap()
                    .push((campaign.name.clone(), job.kind, t0, clock.now()));
                RunEnd::Completed(String::new())
            })
        }
    }

    fn config(dir: &Path, body: &str) -> Config {
        std::fs::write(dir.join("plan.txt"), "# plan\n10 180 10\n").unwrap();
        let path = dir.join("c.toml");
        std::fs::write(&path, body).unwrap();
        Config::load(&path).unwrap()
    }

    const START: &str = "2026-12-13T00:00:00Z";

    /// Runs the daemon in paused time for `secs` seconds; returns the runs.
    async fn run_for(cfg: Config, took: &[(&str, u64)], secs: u64) -> Vec<Ran> {
        let rec = Recorder {
            took: took.iter().map(|(n, s)| (n.to_string(), *s)).collect(),
            clock: Some(TokioClock::starting_at(START.parse().unwrap())),
            ..Default::default()
        };
        run_daemon(cfg, rec, secs).await
    }

    /// Runs a daemon with `rec` for `secs` seconds from now (tokio's clock goes on from where
    /// an earlier daemon of the test left it); returns everything `rec` recorded.
    async fn run_daemon(cfg: Config, rec: Recorder, secs: u64) -> Vec<Ran> {
        let (tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(Daemon::new(cfg, rec.clone(), rec.clock.unwrap()).run(rx));
        tokio::time::sleep(Duration::from_secs(secs)).await;
        tx.send(Control::Stop).await.unwrap();
        h.await.unwrap().expect("a clean stop");
        let v = rec.log.lock().unwrap().clone();
        v
    }

    fn mark(last_due: &str, pending: Option<&str>) -> ScheduleMark {
        ScheduleMark {
            last_due: last_due.parse().unwrap(),
            pending: pending.map(|p| p.parse().unwrap()),
        }
    }

    /// A run that panics, as a bug in a run would.
    struct Panicker;

    impl Runner for Panicker {
        fn run(
            &self,
            _: Arc<Config>,
            _: Campaign,
            _: Job,
            _: CancellationToken,
        ) -> BoxFuture<'static, RunEnd> {
            Box::pin(async { panic!("a bug in the run") })
        }
    }

    /// A panicking run and a dead signal handler both end the daemon with an error (the
    /// process then exits non-zero, and a service manager restarts it).
    #[tokio::test(start_paused = true)]
    async fn a_panic_or_a_dead_signal_task_fails_the_daemon() {
        let d = tempfile::tempdir().unwrap();
        let start: Timestamp = START.parse().unwrap();
        let (_tx, rx) = mpsc::channel(1);
        let daemon = Daemon::new(
            config(d.path(), &one("* * * * * *")),
            Panicker,
            TokioClock::starting_at(start),
        );
        let e = tokio::time::timeout(Duration::from_secs(10), daemon.run(rx))
            .await
            .expect("the daemon stops by itself")
            .unwrap_err();
        assert!(matches!(e, Failure::RunPanicked { .. }), "{e}");
        let text = e.to_string();
        assert!(
            text.contains("panicked") && text.contains("a bug in the run"),
            "{text}"
        );

        let rec = Recorder {
            clock: Some(TokioClock::starting_at(start)),
            ..Default::default()
        };
        let (tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(
            Daemon::new(
                config(d.path(), &one("* * * * * *")),
                rec.clone(),
                rec.clock.unwrap(),
            )
            .run(rx),
        );
        tokio::time::sleep(Duration::from_secs(3)).await;
        drop(tx);
        let e = h.await.unwrap().unwrap_err();
        assert!(matches!(e, Failure::ControlLost), "{e}");
        assert!(e.to_string().contains("signal handler"), "{e}");
    }

    const INSTRUMENT: &str = "\n[instruments.sim]\nport = \"sim\"\n";

    /// A campaign of the test configs, on the one instrument.
    fn campaign(name: &str, schedule: &str) -> String {
        format!(
            "[[campaign]]\nname = \"{name}\"\nsample = \"s\"\nplan = \"plan.txt\"\nschedule = \"{schedule}\"\n"
        )
    }

    /// Instruments `one` and `two`.
    const TWO_INSTRUMENTS: &str =
        "[instruments.one]\nport = \"sim\"\n[instruments.two]\nport = \"sim\"\n";

    /// A campaign of the test configs on instrument `inst`.
    fn campaign_on(name: &str, inst: &str, schedule: &str) -> String {
        campaign(name, schedule).replace(
            "[[campaign]]\n",
            &format!("[[campaign]]\ninstrument = \"{inst}\"\n"),
        )
    }

    /// A recorder on a clock from [`START`] whose campaign a's runs take 100 s, the others 1 s.
    fn slow_a() -> Recorder {
        Recorder {
            took: [("a".to_string(), 100)].into_iter().collect(),
            clock: Some(TokioClock::starting_at(START.parse().unwrap())),
            ..Default::default()
        }
    }

    /// Campaign `a` alone.
    fn one(a: &str) -> String {
        format!("{INSTRUMENT}{}", campaign("a", a))
    }

    /// Campaigns `a` and `b` on one instrument.
    fn two_on_one(a: &str, b: &str) -> String {
        format!("{INSTRUMENT}{}{}", campaign("a", a), campaign("b", b))
    }

    fn disjoint(runs: &[Ran]) {
        let mut v: Vec<_> = runs.iter().map(|r| (r.2, r.3)).collect();
        v.sort();
        for w in v.windows(2) {
            assert!(w[0].1 <= w[1].0, "overlap: {w:?}");
        }
    }

    #[tokio::test(start_paused = true)]
    async fn campaigns_on_one_instrument_run_in_turn() {
        let d = tempfile::tempdir().unwrap();
        // Both every 10 s; a takes 4 s, b 3 s: a, then b, every 10 s.
        let cfg = config(d.path(), &two_on_one("*/10 * * * * *", "*/10 * * * * *"));
        let runs = run_for(cfg, &[("a", 4), ("b", 3)], 35).await;
        disjoint(&runs);
        let names: Vec<&str> = runs.iter().map(|r| r.0.as_str()).collect();
        assert_eq!(names, ["a", "b", "a", "b", "a", "b"], "{runs:?}");
        // b waited for a.
        assert_eq!(runs[1].2, runs[0].3);
    }

    #[tokio::test(start_paused = true)]
    async fn overlapping_schedules_queue_and_merge() {
        let d = tempfile::tempdir().unwrap();
        // a fires every 5 s but takes 12 s; b every 5 s, 1 s. The instrument never runs two
        // at once, and a waiting campaign is queued once, not once per fire.
        let cfg = config(d.path(), &two_on_one("*/5 * * * * *", "*/5 * * * * *"));
        let runs = run_for(cfg, &[("a", 12), ("b", 1)], 60).await;
        disjoint(&runs);
        let a = runs.iter().filter(|r| r.0 == "a").count();
        let b = runs.iter().filter(|r| r.0 == "b").count();
        // 60 s of 13-s cycles (a then b): about 4–5 of each, far fewer than the 12 fires.
        assert!((4..=5).contains(&a) && (4..=5).contains(&b), "{runs:?}");
        // Alternation: no campaign runs twice in a row while the other waits.
        for w in runs.windows(2) {
            assert_ne!(w[0].0, w[1].0, "{runs:?}");
        }
    }

    #[tokio::test(start_paused = true)]
    async fn the_state_file_shows_what_runs_and_what_waits() {
        let d = tempfile::tempdir().unwrap();
        let cfg = config(d.path(), &two_on_one("*/10 * * * * *", "*/10 * * * * *"));
        let path = cfg.output.join(STATE_FILE);
        let start: Timestamp = START.parse().unwrap();
        let rec = Recorder {
            took: [("a".to_string(), 6), ("b".to_string(), 6)]
                .into_iter()
                .collect(),
            clock: Some(TokioClock::starting_at(start)),
            ..Default::default()
        };
        let (tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(Daemon::new(cfg, rec.clone(), rec.clock.unwrap()).run(rx));
        // At 12 s: a (fired at 10) runs, b waits.
        tokio::time::sleep(Duration::from_secs(12)).await;
        let state: DaemonState =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(state.running.len(), 1, "{state:?}");
        assert_eq!(
            (
                state.running[0].instrument.as_str(),
                state.running[0].campaign.as_str()
            ),
            ("sim", "a")
        );
        assert_eq!(state.queued.len(), 1);
        assert_eq!(state.queued[0].campaign, "b");
        assert!(
            matches!(state.queued[0].why, JobKind::Scheduled(_)),
            "{state:?}"
        );
        // Named fields, in words (issue 28: it read `["sim","c","due …"]`).
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("\"instrument\"") && text.contains("\"scheduled\""),
            "{text}"
        );
        tx.send(Control::Stop).await.unwrap();
        h.await.unwrap().expect("a clean stop");
        let state: DaemonState =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert!(
            state.running.is_empty() && state.queued.is_empty(),
            "{state:?}"
        );
    }

    #[tokio::test(start_paused = true)]
    async fn instruments_work_in_parallel() {
        let d = tempfile::tempdir().unwrap();
        let body = r#"
[instruments.one]
port = "sim"
[instruments.two]
port = "sim"
[[campaign]]
name = "a"
instrument = "one"
sample = "s"
plan = "plan.txt"
schedule = "*/10 * * * * *"
[[campaign]]
name = "b"
instrument = "two"
sample = "s"
plan = "plan.txt"
schedule = "*/10 * * * * *"
"#;
        let runs = run_for(config(d.path(), body), &[("a", 5), ("b", 5)], 15).await;
        assert_eq!(runs.len(), 2, "{runs:?}");
        assert_eq!(runs[0].2, runs[1].2, "both start at the same fire time");
    }

    #[tokio::test(start_paused = true)]
    async fn missed_times_are_caught_up_once_or_skipped() {
        for catch_up in [true, false] {
            let d = tempfile::tempdir().unwrap();
            let body = format!(
                "{}catch_up = {catch_up}\n",
                two_on_one("0 3 * * *", "0 4 * * *")
            );
            // The daemon last took a's time two days ago: two nights were missed.
            let cfg = config(d.path(), &body);
            write_mark(&cfg.output.join("a"), mark("2026-12-11T03:00:00Z", None));
            write_mark(&cfg.output.join("b"), mark("2026-12-11T04:00:00Z", None));
            let runs = run_for(cfg.clone(), &[], 10).await;
            // Only b has catch_up set (the line follows it); it runs once, for the last time.
            if catch_up {
                assert_eq!(runs.len(), 1, "{runs:?}");
                assert_eq!(runs[0].0, "b");
                assert_eq!(
                    runs[0].1,
                    JobKind::CatchUp("2026-12-12T04:00:00Z".parse().unwrap())
                );
            } else {
                assert!(runs.is_empty(), "{runs:?}");
            }
            // Either way the missed time is taken: a restart does not run it again.
            assert_eq!(
                read_mark(&cfg.output.join("b")).map(|m| m.last_due),
                Some("2026-12-12T04:00:00Z".parse().unwrap())
            );
            assert!(run_for(cfg, &[], 10).await.is_empty());
        }
    }

    /// The daemon dies (kill -9: no stop, nothing written on the way out) while a's run
    /// measures and b's fire waits in the instrument's queue. The next start resumes a's run
    /// and runs b's lost fire, once; a's fire, whose run exists, is not run again.
    #[tokio::test(start_paused = true)]
    async fn a_fire_waiting_behind_a_busy_instrument_survives_kill_9() {
        let d = tempfile::tempdir().unwrap();
        // Daily, 5 s apart: nothing else falls due during the test.
        let body = format!(
            "{INSTRUMENT}{}catch_up = true\n{}catch_up = true\n",
            campaign("a", "5 0 0 * * *"),
            campaign("b", "10 0 0 * * *")
        );
        let cfg = config(d.path(), &body);
        let clock = TokioClock::starting_at(START.parse().unwrap());
        let rec = Recorder {
            took: [("a".to_string(), 100), ("b".to_string(), 1)]
                .into_iter()
                .collect(),
            clock: Some(clock),
            dirs: true,
            ..Default::default()
        };
        let (_tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(Daemon::new(cfg.clone(), rec.clone(), clock).run(rx));
        tokio::time::sleep(Duration::from_secs(20)).await;
        h.abort();
        assert!(h.await.unwrap_err().is_cancelled());
        assert!(rec.log.lock().unwrap().is_empty(), "nothing ended");

        let at = |s: &str| -> Timestamp { s.parse().unwrap() };
        let runs = run_daemon(cfg.clone(), rec.clone(), 300).await;
        let kinds: Vec<(&str, JobKind)> = runs.iter().map(|r| (r.0.as_str(), r.1)).collect();
        assert_eq!(
            kinds,
            [
                ("a", JobKind::Resume),
                ("b", JobKind::CatchUp(at("2026-12-13T00:00:10Z")))
            ],
            "{runs:?}"
        );
        // Settled: a third start has nothing to do.
        for c in ["a", "b"] {
            assert_eq!(read_mark(&cfg.output.join(c)).unwrap().pending, None, "{c}");
        }
        rec.log.lock().unwrap().clear();
        assert!(run_daemon(cfg, rec.clone(), 10).await.is_empty());
    }

    /// A resumption waiting does not swallow a fire of its campaign: the fire asks for a new
    /// run, the resumption continues an old one; both run, the resumption first.
    #[tokio::test(start_paused = true)]
    async fn a_resumption_and_a_catch_up_of_one_campaign_both_run() {
        let d = tempfile::tempdir().unwrap();
        let body = format!(
            "{INSTRUMENT}{}catch_up = true\n",
            campaign("a", "0 3 * * *")
        );
        let cfg = config(d.path(), &body);
        write_mark(&cfg.output.join("a"), mark("2026-12-11T03:00:00Z", None));
        let run = cfg.output.join("a").join("20261211T030000Z");
        std::fs::create_dir_all(&run).unwrap();
        let mut state = rundir::RunState::new(
            "a",
            "s",
            "20261211T030000Z",
            1,
            "2026-12-11T03:00:00Z".parse().unwrap(),
        );
        state.status = rundir::Status::Interrupted;
        rundir::write_state(&run, &state, true).unwrap();
        let runs = run_for(cfg, &[], 10).await;
        let kinds: Vec<JobKind> = runs.iter().map(|r| r.1).collect();
        assert_eq!(
            kinds,
            [
                JobKind::Resume,
                JobKind::CatchUp("2026-12-12T03:00:00Z".parse().unwrap())
            ],
            "{runs:?}"
        );
    }

    #[tokio::test(start_paused = true)]
    async fn unfinished_runs_resume_first() {
        let d = tempfile::tempdir().unwrap();
        let cfg = config(d.path(), &two_on_one("* * * * * *", "* * * * * *"));
        // An interrupted run of b.
        let run = cfg.output.join("b").join("20261212T000000Z");
        std::fs::create_dir_all(&run).unwrap();
        let mut state =
            rundir::RunState::new("b", "s", "20261212T000000Z", 1, START.parse().unwrap());
        state.status = rundir::Status::Interrupted;
        state.sessions = 1;
        rundir::write_state(&run, &state, true).unwrap();
        let runs = run_for(cfg, &[], 3).await;
        assert_eq!(runs[0].0, "b");
        assert_eq!(runs[0].1, JobKind::Resume);
        assert!(runs.len() >= 2, "scheduled runs follow: {runs:?}");
    }

    #[tokio::test(start_paused = true)]
    async fn reload_takes_the_new_schedule() {
        let d = tempfile::tempdir().unwrap();
        let cfg = config(d.path(), &two_on_one("0 0 1 1 *", "0 0 1 1 *"));
        let start: Timestamp = START.parse().unwrap();
        let rec = Recorder {
            clock: Some(TokioClock::starting_at(start)),
            ..Default::default()
        };
        let log = rec.log.clone();
        let (tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(Daemon::new(cfg, rec.clone(), rec.clock.unwrap()).run(rx));
        tokio::time::sleep(Duration::from_secs(5)).await;
        assert!(log.lock().unwrap().is_empty());
        let new = config(d.path(), &two_on_one("*/2 * * * * *", "0 0 1 1 *"));
        tx.send(Control::Reload(Box::new(new))).await.unwrap();
        tokio::time::sleep(Duration::from_secs(5)).await;
        tx.send(Control::Stop).await.unwrap();
        h.await.unwrap().expect("a clean stop");
        let runs = log.lock().unwrap().clone();
        assert!(
            runs.len() >= 2 && runs.iter().all(|r| r.0 == "a"),
            "{runs:?}"
        );
    }

    /// Instruments `one` and `two`; a takes `one` for 100 s from 00:00:05, b and c fire at
    /// 00:00:10 and wait for it. At 00:00:20 a reload moves b to `two` and removes c: b starts
    /// on `two` at once, c's queued run is dropped.
    #[tokio::test(start_paused = true)]
    async fn a_reload_moves_queued_runs_to_their_campaigns_new_instrument() {
        let d = tempfile::tempdir().unwrap();
        let before = format!(
            "{TWO_INSTRUMENTS}{}{}{}",
            campaign_on("a", "one", "5 0 0 * * *"),
            campaign_on("b", "one", "10 0 0 * * *"),
            campaign_on("c", "one", "10 0 0 * * *")
        );
        let after = format!(
            "{TWO_INSTRUMENTS}{}{}",
            campaign_on("a", "one", "5 0 0 * * *"),
            campaign_on("b", "two", "10 0 0 * * *")
        );
        let cfg = config(d.path(), &before);
        let state_file = cfg.output.join(STATE_FILE);
        let rec = slow_a();
        let (tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(Daemon::new(cfg, rec.clone(), rec.clock.unwrap()).run(rx));
        tokio::time::sleep(Duration::from_secs(20)).await;
        let state = |path: &Path| -> DaemonState {
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
        };
        assert_eq!(state(&state_file).queued.len(), 2);
        tx.send(Control::Reload(Box::new(config(d.path(), &after))))
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let now = state(&state_file);
        let running: Vec<(&str, &str)> = now
            .running
            .iter()
            .map(|r| (r.instrument.as_str(), r.campaign.as_str()))
            .collect();
        assert_eq!(running, [("one", "a"), ("two", "b")], "{now:?}");
        assert!(now.queued.is_empty(), "c's run is dropped: {now:?}");
        tokio::time::sleep(Duration::from_secs(200)).await;
        tx.send(Control::Stop).await.unwrap();
        h.await.unwrap().expect("a clean stop");
        let runs = rec.log.lock().unwrap().clone();
        let names: Vec<&str> = runs.iter().map(|r| r.0.as_str()).collect();
        assert_eq!(names, ["b", "a"], "b ends first, c never runs: {runs:?}");
    }

    /// a runs on `one` from 00:00:05 for 100 s; a reload moves it to `two`, where its next fire
    /// (00:00:40) waits until the run on `one` ends: one sample is never measured twice at
    /// once.
    #[tokio::test(start_paused = true)]
    async fn a_campaign_moved_while_running_does_not_run_twice_at_once() {
        let d = tempfile::tempdir().unwrap();
        let on = |inst: &str| {
            format!(
                "{TWO_INSTRUMENTS}{}",
                campaign_on("a", inst, "5,40 0 0 * * *")
            )
        };
        let rec = slow_a();
        let (tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(
            Daemon::new(
                config(d.path(), &on("one")),
                rec.clone(),
                rec.clock.unwrap(),
            )
            .run(rx),
        );
        tokio::time::sleep(Duration::from_secs(20)).await;
        tx.send(Control::Reload(Box::new(config(d.path(), &on("two")))))
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_secs(300)).await;
        tx.send(Control::Stop).await.unwrap();
        h.await.unwrap().expect("a clean stop");
        let runs = rec.log.lock().unwrap().clone();
        assert_eq!(runs.len(), 2, "{runs:?}");
        disjoint(&runs);
    }

    /// A reload is checked as a start is: a config without a schedule, an output that cannot
    /// be written, or an output whose lock another daemon holds is refused and the old config
    /// kept (its schedule still fires, its lock still held); a good config with a new output
    /// moves the lock there.
    #[tokio::test(start_paused = true)]
    async fn a_reload_runs_the_startup_checks_and_moves_the_lock() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("a-file"), "").unwrap();
        let body = |output: &str, schedule: Option<&str>| {
            let c = campaign("a", schedule.unwrap_or("-"));
            let c = match schedule {
                Some(_) => c,
                None => c.replace("schedule = \"-\"\n", ""),
            };
            format!("output = \"{output}\"\n{INSTRUMENT}{c}")
        };
        let first = config(d.path(), &body("runs", Some("0 0 1 1 *")));
        let rec = Recorder {
            clock: Some(TokioClock::starting_at(START.parse().unwrap())),
            ..Default::default()
        };
        check_startup(&first).unwrap();
        let held = lock(&first).unwrap();
        let (tx, rx) = mpsc::channel(1);
        let h = tokio::spawn(
            Daemon::new(first.clone(), rec.clone(), rec.clock.unwrap())
                .holding(held)
                .run(rx),
        );
        let reload = |text: String| {
            let cfg = config(d.path(), &text);
            let tx = tx.clone();
            async move {
                tx.send(Control::Reload(Box::new(cfg))).await.unwrap();
                // Long enough for two runs on a 2-s schedule.
                tokio::time::sleep(Duration::from_secs(7)).await;
            }
        };
        let ran = || rec.log.lock().unwrap().len();
        // A good reload to another output: its schedule fires, the lock moves.
        reload(body("runs2", Some("*/2 * * * * *"))).await;
        let second = d.path().join("runs2");
        assert!(ran() >= 2, "{:?}", rec.log.lock().unwrap());
        assert_eq!(
            running_daemon(&second).map(|i| i.pid),
            Some(std::process::id())
        );
        assert!(
            running_daemon(&first.output).is_none(),
            "the old lock is let go"
        );
        // Refused: no schedule, an output that cannot be written, an output held by another
        // daemon. Each time the schedule still fires, and the lock stays on runs2.
        let other = config(d.path(), &body("runs3", Some("0 0 1 1 *")));
        check_startup(&other).unwrap();
        let _other_daemon = lock(&other).unwrap();
        for bad in [
            body("runs2", None),
            body("a-file/runs", Some("0 0 1 1 *")),
            body("runs3", Some("0 0 1 1 *")),
        ] {
            let n = ran();
            reload(bad.clone()).await;
            assert!(ran() >= n + 2, "the old schedule fires on: {bad}");
            assert!(running_daemon(&second).is_some(), "{bad}");
        }
        tx.send(Control::Stop).await.unwrap();
        h.await.unwrap().expect("a clean stop");
        assert!(running_daemon(&second).is_none(), "let go at the stop");
    }

    #[test]
    fn startup_checks_name_the_problem() {
        let d = tempfile::tempdir().unwrap();
        let cfg = config(
            d.path(),
            &two_on_one("* * * * *", "* * * * *").replace("schedule = \"* * * * *\"\n", ""),
        );
        let e = check_startup(&cfg).unwrap_err().to_string();
        assert!(e.contains("schedule"), "{e}");
        let mut cfg = config(d.path(), &two_on_one("* * * * *", "* * * * *"));
        let file = d.path().join("a-file");
        std::fs::write(&file, "").unwrap();
        cfg.output = file.join("runs");
        let e = check_startup(&cfg).unwrap_err().to_string();
        assert!(e.contains("output") && e.contains("c.toml"), "{e}");
    }

    #[test]
    fn a_campaign_can_have_its_own_output() {
        let d = tempfile::tempdir().unwrap();
        let body = two_on_one("* * * * *", "* * * * *")
            .replace("name = \"b\"\n", "name = \"b\"\noutput = \"elsewhere\"\n");
        let cfg = config(d.path(), &body);
        let b = cfg.campaigns.iter().find(|c| c.name == "b").unwrap();
        let base = std::fs::canonicalize(d.path()).unwrap();
        assert_eq!(cfg.campaign_dir(b), base.join("elsewhere").join("b"));
        assert_eq!(
            cfg.campaign_dir(&cfg.campaigns[0]),
            base.join("runs").join("a")
        );
        check_startup(&cfg).unwrap();
        std::fs::write(d.path().join("a-file"), "").unwrap();
        let bad = config(d.path(), &body.replace("\"elsewhere\"", "\"a-file/x\""));
        let e = check_startup(&bad).unwrap_err().to_string();
        assert!(e.contains("campaign[1] ('b').output"), "{e}");
    }

    #[test]
    fn one_daemon_per_output_directory() {
        let d = tempfile::tempdir().unwrap();
        let cfg = config(d.path(), &two_on_one("* * * * *", "* * * * *"));
        std::fs::create_dir_all(&cfg.output).unwrap();
        assert!(running_daemon(&cfg.output).is_none());
        let held = lock(&cfg).unwrap();
        let info = running_daemon(&cfg.output).expect("seen as running");
        assert_eq!(info.pid, std::process::id());
        let e = lock(&cfg).err().expect("second lock refused");
        match &e {
            LockError::Held {
                holder: Some(i), ..
            } => assert_eq!(i.pid, std::process::id()),
            other => panic!("{other}"),
        }
        assert!(e.to_string().contains("another daemon"), "{e}");
        drop(held);
        assert!(running_daemon(&cfg.output).is_none());
    }
}
