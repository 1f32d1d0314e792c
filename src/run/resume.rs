//! Taking an existing run up again: its state (rebuilt from the journals and plans when
//! `state.json` is unreadable), and an active run's checks and the rounds planned so far.

use super::*;

pub(super) fn resume_dir(
    cfg: &Config,
    campaign: &Campaign,
    dir: PathBuf,
    why: rundir::Unfinished,
    lock: rundir::RunLock,
) -> Result<OpenRun, RunError> {
    let plan = raw::read_plan(&dir.join(files::PLAN))?;
    let state = match why {
        rundir::Unfinished::StateUnreadable(e) => {
            let state = rebuild_state(cfg, campaign, &dir, &plan)?;
            tracing::warn!(
                "{}: unreadable ({e}); rebuilt from the journals and the plans, which are the \
                 record (the instrument time and the recovery counts of the earlier sessions, \
                 and an active run's round records, are not in them and start again from zero)",
                dir.join(files::STATE).display()
            );
            rundir::write_state(&dir, &state, true).map_err(io(&dir.join(files::STATE)))?;
            state
        }
        _ => rundir::read_state(&dir).map_err(io(&dir.join(files::STATE)))?,
    };
    Ok((dir, state, plan, lock))
}

/// A run's state made anew from what is on disk: its plans (the seed's and, for an active
/// run, each round's), its id (the directory name: the UTC second it started) and the
/// campaign's config. The counts of measured, failed and skipped points are recounted from the
/// journals when the acquisition resumes.
pub(super) fn rebuild_state(
    cfg: &Config,
    campaign: &Campaign,
    dir: &Path,
    seed: &[PlanPoint],
) -> Result<RunState, RunError> {
    let id = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let started = id
        .get(..16)
        .and_then(|t| jiff::fmt::strtime::parse("%Y%m%dT%H%M%SZ", t).ok())
        .and_then(|t| t.to_datetime().ok())
        .and_then(|t| jiff::tz::TimeZone::UTC.to_timestamp(t).ok())
        .unwrap_or_else(jiff::Timestamp::now);
    let mut state = RunState::new(&campaign.name, &campaign.sample, &id, seed.len(), started);
    state.status = Status::Interrupted;
    state.updated = jiff::Timestamp::now();
    if let Some(p) = campaign
        .plan
        .planner()
        .filter(|p| p.strategy == Strategy::Active)
    {
        let profile = cfg.instrument_of(campaign).1.profile;
        let mut round = 1;
        let mut planned_secs = crate::plan::instrument_time(seed, &profile, p.integration);
        while dir.join(files::round_plan(round + 1)).exists() {
            let plan = raw::read_plan(&dir.join(files::round_plan(round + 1)))?;
            planned_secs += crate::plan::instrument_time(&plan, &profile, p.integration);
            state.planned += plan.len();
            round += 1;
        }
        state.active = Some(ActiveState {
            hours: p.hours.expect("validated: active needs hours"),
            targets: p.target.unwrap_or_default(),
            round,
            planned_secs,
            rounds: Vec::new(),
            stop: None,
        });
    }
    Ok(state)
}

/// An active run is resumed as its state records it: its campaign must still have the active
/// planner (whose integration time and limits the rounds use), and a run whose state has no
/// active record must have no round plans. The hours and targets are the run's own (a changed
/// config is said, not followed).
pub(super) fn check_active_resume(
    cfg: &Config,
    campaign: &Campaign,
    dir: &Path,
    state: &RunState,
) -> Result<(), RunError> {
    let planner = campaign
        .plan
        .planner()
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
pub(super) fn later_rounds(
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
