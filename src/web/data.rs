//! What the page shows, gathered from the files at each request: the config (instruments,
//! campaigns, schedules), the daemon's queue (through [`QueueSource`], which the daemon
//! provides), the live state of every running run (its `state.json`, rewritten after each
//! point) and the archive (every run). Nothing is cached, so the page is as fresh as the files.

use std::path::PathBuf;

use serde::Serialize;

use crate::archive::{Archive, RunEntry};
use crate::config::{Config, Port};
use crate::rundir::{self, files, RunState, Status as RunStatus};

/// The daemon's queue, as the daemon knows it.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Queue {
    /// When the daemon started.
    pub daemon_since: Option<jiff::Timestamp>,
    /// Each run in progress.
    pub running: Vec<RunningJob>,
    /// Each queued run, in queue order.
    pub queued: Vec<QueuedJob>,
}

/// A run in progress, as the daemon started it.
#[derive(Debug, Clone, Serialize)]
pub struct RunningJob {
    /// Its instrument.
    pub instrument: String,
    /// Its campaign.
    pub campaign: String,
    /// When it started.
    pub since: jiff::Timestamp,
}

/// A run waiting for its instrument.
#[derive(Debug, Clone, Serialize)]
pub struct QueuedJob {
    /// The instrument it waits for.
    pub instrument: String,
    /// Its campaign.
    pub campaign: String,
    /// Why it runs, in words (`due 2026-…`, `resuming an unfinished run`).
    pub why: String,
}

/// Where the page reads the daemon's queue from.
pub type QueueSource = std::sync::Arc<dyn Fn() -> Queue + Send + Sync>;

/// One instrument on the dashboard.
#[derive(Debug, Clone, Serialize)]
pub struct InstrumentView {
    /// Its name in the config.
    pub name: String,
    /// `sim` or the device path.
    pub port: String,
    /// The campaign running on it, if any.
    pub busy: Option<String>,
}

/// One campaign's schedule on the dashboard.
#[derive(Debug, Clone, Serialize)]
pub struct CampaignView {
    /// Name.
    pub name: String,
    /// Sample.
    pub sample: String,
    /// Instrument.
    pub instrument: String,
    /// The cron pattern.
    pub schedule: Option<String>,
    /// The time zone it is read in.
    pub timezone: String,
    /// Its next fire time, in that zone.
    pub next: Option<String>,
}

/// A run in progress, from its live `state.json`.
#[derive(Debug, Clone, Serialize)]
pub struct LiveRun {
    /// Campaign.
    pub campaign: String,
    /// Run id.
    pub run_id: String,
    /// Sample.
    pub sample: String,
    /// Points planned (so far, for an active run).
    pub planned: usize,
    /// Measured.
    pub done: usize,
    /// Without value.
    pub failed: usize,
    /// Out of reach.
    pub skipped: usize,
    /// Driver retries.
    pub retries: u64,
    /// Reconnections.
    pub reconnects: u64,
    /// Wall time acquiring (s).
    pub wall_secs: f64,
    /// Estimated time to the last point (s): the points left at this session's mean pace.
    pub eta_secs: Option<f64>,
    /// `acquired`: the completion is running.
    pub completing: bool,
    /// An active run's round and its latest uncertainties, in words.
    pub active: Option<String>,
}

/// The dashboard's data (`/api/status`).
#[derive(Debug, Clone, Serialize)]
pub struct Status {
    /// Now.
    pub now: String,
    /// When the daemon started.
    pub daemon_since: Option<String>,
    /// Instruments.
    pub instruments: Vec<InstrumentView>,
    /// Queued runs.
    pub queue: Vec<QueuedJob>,
    /// Campaigns and their next runs.
    pub campaigns: Vec<CampaignView>,
    /// Runs in progress.
    pub running: Vec<LiveRun>,
}

/// The newest run of each campaign that a live process holds (its lock taken) and that is
/// still working: running or acquired (completing).
pub fn live_runs(cfg: &Config) -> Vec<(PathBuf, RunState)> {
    let mut out = Vec::new();
    for c in &cfg.campaigns {
        let Some(dir) = rundir::runs(&cfg.campaign_dir(c)).pop() else {
            continue;
        };
        let Ok(s) = rundir::read_state(&dir) else {
            continue;
        };
        let working = matches!(s.status, RunStatus::Running | RunStatus::Acquired);
        if working && crate::lockfile::is_held(&dir.join(files::LOCK)) {
            out.push((dir, s));
        }
    }
    out
}

fn live(s: &RunState) -> LiveRun {
    let settled = s.done + s.failed + s.skipped;
    let left = s.planned.saturating_sub(settled);
    let eta_secs = (settled > 0 && s.wall_secs > 0.0 && s.status == RunStatus::Running)
        .then(|| left as f64 * s.wall_secs / settled as f64);
    LiveRun {
        campaign: s.campaign.clone(),
        run_id: s.run_id.clone(),
        sample: s.sample.clone(),
        planned: s.planned,
        done: s.done,
        failed: s.failed,
        skipped: s.skipped,
        retries: s.recovery.retries,
        reconnects: s.recovery.reconnects,
        wall_secs: s.wall_secs,
        eta_secs,
        completing: s.status == RunStatus::Acquired,
        active: s.active.as_ref().map(|a| a.summary()),
    }
}

/// The dashboard's data now.
pub fn status(cfg: &Config, queue: &Queue) -> Status {
    let now = jiff::Timestamp::now();
    let tz = cfg.time_zone();
    let instruments = cfg
        .instruments
        .iter()
        .map(|(name, i)| InstrumentView {
            name: name.clone(),
            port: match &i.port {
                Port::Sim(_) => "sim (embedded simulator)".into(),
                Port::Serial { path, .. } => path.display().to_string(),
            },
            busy: queue
                .running
                .iter()
                .find(|r| &r.instrument == name)
                .map(|r| r.campaign.clone()),
        })
        .collect();
    let campaigns = cfg
        .campaigns
        .iter()
        .map(|c| {
            let s = c.schedule.as_ref();
            CampaignView {
                name: c.name.clone(),
                sample: c.sample.clone(),
                instrument: cfg.instrument_of(c).0.to_string(),
                schedule: s.as_ref().map(|s| s.pattern().to_string()),
                timezone: cfg.timezone.clone(),
                next: s.and_then(|s| s.next_after(now).map(|t| s.show(t))),
            }
        })
        .collect();
    Status {
        now: crate::schedule::show_in(&tz, now),
        daemon_since: queue.daemon_since.map(|t| crate::schedule::show_in(&tz, t)),
        instruments,
        queue: queue.queued.clone(),
        campaigns,
        running: live_runs(cfg).iter().map(|(_, s)| live(s)).collect(),
    }
}

/// The archive of `cfg`, opened (rebuilt if missing or unusable).
pub fn archive(cfg: &Config) -> Result<Archive, String> {
    Archive::open_or_rebuild(
        &crate::archive::path_of(cfg),
        &crate::archive::roots_of(cfg),
    )
    .map(|(a, _)| a)
    .map_err(|e| e.to_string())
}

/// The archive's runs matching `f`; none while the output directory does not exist yet (the
/// page creates nothing).
pub fn list(cfg: &Config, f: &crate::archive::query::Filter) -> Result<Vec<RunEntry>, String> {
    if !cfg.output.is_dir() {
        return Ok(Vec::new());
    }
    archive(cfg)?.list(f).map_err(|e| e.to_string())
}

/// The archive's run `campaign/run_id`.
pub fn find(cfg: &Config, campaign: &str, run_id: &str) -> Result<Option<RunEntry>, String> {
    let f = crate::archive::query::Filter {
        campaign: Some(campaign.to_string()),
        ..Default::default()
    };
    Ok(list(cfg, &f)?.into_iter().find(|r| r.run_id == run_id))
}

/// `/metrics`: Prometheus text exposition (version 0.0.4) of the archive's runs, the live runs
/// and the queue. Counters sum over every run on disk (a running run's from its live state).
pub fn metrics(cfg: &Config, queue: &Queue) -> Result<String, String> {
    use std::collections::BTreeMap;
    use std::fmt::Write as _;
    let runs = list(cfg, &Default::default())?;
    let live: BTreeMap<PathBuf, RunState> = live_runs(cfg)
        .into_iter()
        .map(|(d, s)| (std::path::absolute(&d).unwrap_or(d), s))
        .collect();
    #[derive(Default)]
    struct Per {
        measured: u64,
        failed: u64,
        skipped: u64,
        retries: u64,
        reconnects: u64,
        duration_sum: f64,
        duration_count: u64,
        last_success: Option<f64>,
        states: BTreeMap<String, u64>,
    }
    let mut per: BTreeMap<String, Per> = BTreeMap::new();
    for c in &cfg.campaigns {
        per.entry(c.name.clone()).or_default();
    }
    for r in &runs {
        let p = per.entry(r.campaign.clone()).or_default();
        let (m, f, s, re, rc) = match live.get(&r.dir) {
            Some(l) => (
                l.done as u64,
                l.failed as u64,
                l.skipped as u64,
                l.recovery.retries,
                l.recovery.reconnects,
            ),
            None => (r.measured, r.failed, r.skipped, r.retries, r.reconnects),
        };
        p.measured += m;
        p.failed += f;
        p.skipped += s;
        p.retries += re;
        p.reconnects += rc;
        *p.states.entry(r.state.clone()).or_default() += 1;
        let secs = |t: &str| {
            t.parse::<jiff::Timestamp>()
                .ok()
                .map(|t| t.as_millisecond() as f64 / 1e3)
        };
        if let (Some(a), Some(b)) = (secs(&r.started), r.finished.as_deref().and_then(secs)) {
            if r.state == "completed" {
                p.duration_sum += b - a;
                p.duration_count += 1;
                p.last_success = Some(p.last_success.map_or(b, |x: f64| x.max(b)));
            }
        }
    }
    let mut o = String::new();
    let label = |s: &str| {
        s.replace('\\', "\\\\")
            .replace('"', "\\\"")
            .replace('\n', "\\n")
    };
    fn family(o: &mut String, name: &str, kind: &str, help: &str, rows: Vec<(String, f64)>) {
        let _ = writeln!(o, "# HELP {name} {help}\n# TYPE {name} {kind}");
        for (labels, v) in rows {
            let _ = writeln!(o, "{name}{labels} {v}");
        }
    }
    let by = |f: &dyn Fn(&Per) -> f64| -> Vec<(String, f64)> {
        per.iter()
            .map(|(c, p)| (format!("{{campaign=\"{}\"}}", label(c)), f(p)))
            .collect()
    };
    family(
        &mut o,
        "gonio_points_measured_total",
        "counter",
        "Points measured, over every run on disk.",
        by(&|p| p.measured as f64),
    );
    family(
        &mut o,
        "gonio_points_failed_total",
        "counter",
        "Points the instrument gave no value for.",
        by(&|p| p.failed as f64),
    );
    family(
        &mut o,
        "gonio_points_skipped_total",
        "counter",
        "Points out of the instrument's reach.",
        by(&|p| p.skipped as f64),
    );
    family(
        &mut o,
        "gonio_retries_total",
        "counter",
        "Queries or steps the driver retried.",
        by(&|p| p.retries as f64),
    );
    family(
        &mut o,
        "gonio_reconnects_total",
        "counter",
        "Reconnections after a lost link.",
        by(&|p| p.reconnects as f64),
    );
    let _ = writeln!(
        o,
        "# HELP gonio_run_duration_seconds Start to completion of completed runs.\n\
         # TYPE gonio_run_duration_seconds summary"
    );
    for (c, p) in &per {
        let _ = writeln!(
            o,
            "gonio_run_duration_seconds_sum{{campaign=\"{}\"}} {}\n\
             gonio_run_duration_seconds_count{{campaign=\"{}\"}} {}",
            label(c),
            p.duration_sum,
            label(c),
            p.duration_count
        );
    }
    let _ = writeln!(
        o,
        "# HELP gonio_last_success_timestamp_seconds End of the campaign's last completed run.\n\
         # TYPE gonio_last_success_timestamp_seconds gauge"
    );
    for (c, p) in &per {
        if let Some(t) = p.last_success {
            let _ = writeln!(
                o,
                "gonio_last_success_timestamp_seconds{{campaign=\"{}\"}} {t}",
                label(c)
            );
        }
    }
    let _ = writeln!(
        o,
        "# HELP gonio_runs Runs on disk by state.\n# TYPE gonio_runs gauge"
    );
    for (c, p) in &per {
        for (s, n) in &p.states {
            let _ = writeln!(
                o,
                "gonio_runs{{campaign=\"{}\",state=\"{}\"}} {n}",
                label(c),
                label(s)
            );
        }
    }
    let _ = writeln!(
        o,
        "# HELP gonio_queue_length Runs waiting for their instrument.\n\
         # TYPE gonio_queue_length gauge\ngonio_queue_length {}\n\
         # HELP gonio_running_runs Runs in progress.\n# TYPE gonio_running_runs gauge\n\
         gonio_running_runs {}",
        queue.queued.len(),
        live.len()
    );
    Ok(o)
}
