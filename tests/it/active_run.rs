//! `strategy = "active"` as a process over a real PTY: rounds planned from the completed
//! table, journaled like any run, resumable after kill -9 within a round, with a stopping
//! target, against the simulator and against a scripted device that reports no instrument time
//! and doubles its replies.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use gonio::active::Stop;
use gonio::raw::{read_plan, read_raw, Layout, PlanPoint};
use gonio::rundir::{files, read_state, Status};
use gonio::tabulate::{key, Key};

use crate::support;

/// Short timeouts, so that the dropped replies of a faulty link cost little wall time.
const FAST_DRIVER: &str = "timeout_secs = 0.3\nmotion_timeout_secs = 1.0\nmeasure_timeout_secs = 1.0\nretry_initial_secs = 0.001";

use crate::support::{gonio, quiet_run, run_ok};

/// A config in `dir`: one campaign `c` with an active planner of `hours` and `planner_extra`
/// settings, on `instrument`.
fn config(dir: &Path, instrument: &str, hours: f64, planner_extra: &str) -> PathBuf {
    let text = format!(
        "output = \"runs\"\n[instruments.i]\n{instrument}\n[[campaign]]\nname = \"c\"\nsample = \"s\"\n\
         [campaign.planner]\nstrategy = \"active\"\nhours = {hours}\n{planner_extra}\n"
    );
    let p = dir.join("c.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn only_run(dir: &Path) -> PathBuf {
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.join("runs/c"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    runs.into_iter().next().unwrap()
}

/// Every round's plan, in order.
fn round_plans(run: &Path) -> Vec<Vec<PlanPoint>> {
    (1..)
        .map(|n| run.join(files::round_plan(n)))
        .take_while(|p| p.exists())
        .map(|p| read_plan(&p).unwrap())
        .collect()
}

fn k(p: &PlanPoint) -> Key {
    key(p.ti, p.phr, p.tr)
}

/// No point is planned twice over the rounds, nor a point whose reciprocal mirror was planned;
/// the journal holds every reachable planned point exactly once.
fn assert_rounds_consistent(run: &Path) {
    let plans = round_plans(run);
    let mut planned: HashSet<Key> = HashSet::new();
    for (n, plan) in plans.iter().enumerate() {
        for p in plan {
            let mirror = key(p.tr, p.phr, p.ti);
            assert!(planned.insert(k(p)), "round {} plans {p:?} again", n + 1);
            if mirror != k(p) {
                assert!(
                    !planned.contains(&mirror),
                    "round {} plans the mirror of {p:?}",
                    n + 1
                );
            }
        }
    }
    let raw = read_raw(&run.join(files::RAW), Layout::Paper).unwrap();
    let mut settled: Vec<Key> = raw.iter().map(|s| key(s.ti, s.phr, s.tr)).collect();
    // failed.txt: θi φr θr status reason.
    let failed = std::fs::read_to_string(run.join(files::FAILED)).unwrap();
    for line in failed.lines().filter(|l| !l.starts_with('#')) {
        let v: Vec<f64> = line
            .split('\t')
            .take(3)
            .map(|x| x.parse().unwrap())
            .collect();
        settled.push(key(v[0], v[1], v[2]));
    }
    let unique: HashSet<Key> = settled.iter().copied().collect();
    assert_eq!(unique.len(), settled.len(), "a point journaled twice");
    assert_eq!(
        unique,
        planned,
        "journals vs planned points: {} journaled, {} planned",
        unique.len(),
        planned.len()
    );
}

#[test]
fn an_active_run_measures_rounds_records_them_and_reports_them() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &format!(
            "port = \"sim\"\n[instruments.i.simulator]\nsample = \"marking\"\n\
             faults = \"drop=0.01,garble=0.01\"\n[instruments.i.driver]\n{FAST_DRIVER}"
        ),
        0.3,
        "",
    );
    run_ok(&cfg, &[]);
    let run = only_run(d.path());
    let state = read_state(&run).unwrap();
    assert_eq!(state.status, Status::Completed);
    let a = state.active.as_ref().expect("an active run's state");
    let plans = round_plans(&run);
    assert!(plans.len() >= 3, "{} rounds", plans.len());
    assert_eq!(a.round, plans.len());
    assert_eq!(
        a.stop,
        Some(Stop::BudgetSpent),
        "no target: the budget is spent"
    );
    // One record per round, in order, with what it measured and the time so far.
    assert_eq!(
        a.rounds.iter().map(|r| r.round).collect::<Vec<_>>(),
        (1..=plans.len()).collect::<Vec<_>>()
    );
    for (r, plan) in a.rounds.iter().zip(&plans) {
        assert_eq!(r.points, plan.len());
    }
    for w in a.rounds.windows(2) {
        assert!(w[1].measured > w[0].measured && w[1].instrument_secs > w[0].instrument_secs);
    }
    assert_eq!(state.planned, plans.iter().map(Vec::len).sum::<usize>());
    // Within the budget (the rounds' plans fit what was left).
    assert!(a.planned_secs <= 0.3 * 3600.0 + 1.0, "{} s", a.planned_secs);
    // The rounds after the seed look where the targeted quantities are decided: the retro
    // rim (retro hole, RL 30 m) gets a larger share of their points than of the seed's.
    let rim_share = |points: &[PlanPoint]| {
        let near = points
            .iter()
            .filter(|p| gonio::angles::retro_angle(p.ti, p.phr, p.tr) < 10.0)
            .count();
        near as f64 / points.len() as f64
    };
    let later: Vec<PlanPoint> = plans[1..].concat();
    assert!(
        rim_share(&later) > 1.5 * rim_share(&plans[0]),
        "rim share: seed {:.2}, later rounds {:.2}",
        rim_share(&plans[0]),
        rim_share(&later)
    );
    for r in &a.rounds {
        for q in gonio::active::Quantity::ALL {
            let u = r.u.get(q);
            assert!(u.is_finite() && u > 0.0, "round {}: {q:?} {u}", r.round);
        }
    }
    assert_rounds_consistent(&run);
    let report = std::fs::read_to_string(run.join(files::REPORT)).unwrap();
    assert!(
        report.contains("## Rounds (active planner, 0.3 h budget)"),
        "{report}"
    );
    let rows = report
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(" % |"))
        .count();
    assert!(rows >= plans.len(), "{report}");
    assert!(run.join("plots").join(files::ROUNDS_PLOT).is_file());
    let status = gonio().arg("status").arg(&cfg).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(
        text.contains(&format!(
            "active: round {} (stopped: the instrument-time budget is spent)",
            plans.len()
        )) && text.contains("RL 30 m ±"),
        "{text}"
    );
}

/// Targets met by the seed are confirmed by one more round, aimed at them, before the run
/// stops: one assessment alone can be optimistic.
#[test]
fn a_target_met_by_the_seed_stops_the_run_once_a_second_round_confirms_it() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        "port = \"sim\"",
        0.5,
        "target = { table = 0.5, q0 = 0.5 }",
    );
    run_ok(&cfg, &[]);
    let run = only_run(d.path());
    let a = read_state(&run).unwrap().active.unwrap();
    assert_eq!(a.stop, Some(Stop::TargetsMet));
    assert_eq!((a.round, a.rounds.len()), (2, 2));
    assert!(run.join(files::round_plan(2)).exists());
    assert!(!run.join(files::round_plan(3)).exists());
    for r in &a.rounds {
        assert!(r.u.table <= 0.5 && r.u.q0 <= 0.5, "{r:?}");
    }
    // Well short of the budget.
    assert!(a.planned_secs < 0.5 * 3600.0 * 0.9, "{} s", a.planned_secs);
}

/// Writes in `dir` the config of an active run of 0.2 h on the simulator at 40× real time (a
/// point takes ~0.05 s: the seed, ~130 points, ~7 s, round 2 a few s), starts it and kills
/// it (SIGKILL) a few points into round 2; returns the config, the run and its seed's length.
fn killed_in_round_2(dir: &Path) -> (PathBuf, PathBuf, usize) {
    let cfg = config(
        dir,
        "port = \"sim\"\n[instruments.i.simulator]\nspeed = \"40\"",
        0.2,
        "",
    );
    let mut child = quiet_run(&cfg, &[]).spawn().unwrap();
    let started = Instant::now();
    let (run, seed_len) = loop {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "round 2 never started"
        );
        std::thread::sleep(Duration::from_millis(30));
        let Ok(mut rd) = std::fs::read_dir(dir.join("runs/c")) else {
            continue;
        };
        let Some(Ok(e)) = rd.next() else { continue };
        let run = e.path();
        if !run.join(files::round_plan(2)).exists() {
            continue;
        }
        let seed_len = read_plan(&run.join(files::PLAN)).unwrap().len();
        let lines = std::fs::read_to_string(run.join(files::RAW))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        // The journal's header line, the seed, then a few of round 2.
        if lines > 1 + seed_len + 5 {
            break (run, seed_len);
        }
    };
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    (cfg, run, seed_len)
}

#[test]
fn kill_9_within_a_round_then_resume_continues_that_round() {
    let d = tempfile::tempdir().unwrap();
    let (cfg, run, seed_len) = killed_in_round_2(d.path());
    let round2 = std::fs::read(run.join(files::round_plan(2))).unwrap();
    let before = read_raw(&run.join(files::RAW), Layout::Paper).unwrap();
    assert!(
        before.len() < seed_len + read_plan(&run.join(files::round_plan(2))).unwrap().len(),
        "killed after round 2 ended"
    );
    run_ok(&cfg, &["--resume"]);
    assert_eq!(only_run(d.path()), run);
    // Round 2 went on as planned: its plan is the same file, and the journal kept its head.
    assert_eq!(
        std::fs::read(run.join(files::round_plan(2))).unwrap(),
        round2
    );
    let after = read_raw(&run.join(files::RAW), Layout::Paper).unwrap();
    assert_eq!(&after[..before.len()], &before[..]);
    assert_rounds_consistent(&run);
    let state = read_state(&run).unwrap();
    assert_eq!((state.status, state.sessions), (Status::Completed, 2));
    let a = state.active.unwrap();
    assert_eq!(
        a.rounds.iter().map(|r| r.round).collect::<Vec<_>>(),
        (1..=a.round).collect::<Vec<_>>(),
        "each round recorded once"
    );
}

/// A resume follows the run's own files: an active run whose config lost the active planner,
/// a round's plan removed or edited to plan a point twice, a state without its active record
/// are refused (exit 2, naming the file) before anything is measured; restored, the run goes
/// on as if nothing happened.
#[test]
fn a_resume_refuses_edited_rounds_and_a_config_without_the_active_planner() {
    let d = tempfile::tempdir().unwrap();
    let (cfg, run, _) = killed_in_round_2(d.path());
    let raw = run.join(files::RAW);
    let raw_before = std::fs::read(&raw).unwrap();
    let refused = |want: &str, file: &str| {
        let out = gonio()
            .arg("run")
            .arg(&cfg)
            .arg("--resume")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want) && err.contains(file), "{want}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(std::fs::read(&raw).unwrap(), raw_before, "{want}: measured");
    };
    // The campaign now names a plan file instead of the active planner.
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(d.path().join("p.txt"), "0\t0\t10\n").unwrap();
    let planner = "[campaign.planner]\nstrategy = \"active\"\nhours = 0.2\n";
    assert!(text.contains(planner), "{text}");
    std::fs::write(&cfg, text.replace(planner, "plan = \"p.txt\"\n")).unwrap();
    refused(
        "no longer has [campaign.planner] strategy = \"active\"",
        "c.toml",
    );
    std::fs::write(&cfg, &text).unwrap();
    // Round 2's plan removed, or planning a point twice (its own, or the seed's).
    let round2 = run.join(files::round_plan(2));
    let plan2 = std::fs::read_to_string(&round2).unwrap();
    std::fs::remove_file(&round2).unwrap();
    refused("missing", "plan-round-2.txt");
    let seed = std::fs::read_to_string(run.join(files::PLAN)).unwrap();
    let seed_line = seed.lines().find(|l| !l.starts_with('#')).unwrap();
    let own_line = plan2.lines().last().unwrap();
    for extra in [own_line, seed_line] {
        std::fs::write(&round2, format!("{plan2}{extra}\n")).unwrap();
        refused("planned twice", "plan-round-2.txt");
    }
    std::fs::write(&round2, &plan2).unwrap();
    // The state without its active record.
    let state = std::fs::read_to_string(run.join(files::STATE)).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&state).unwrap();
    v.as_object_mut().unwrap().remove("active").unwrap();
    std::fs::write(run.join(files::STATE), v.to_string()).unwrap();
    refused("no active record", "state.json");
    std::fs::write(run.join(files::STATE), &state).unwrap();
    // Restored, the run resumes and completes, every point once.
    run_ok(&cfg, &["--resume"]);
    assert_rounds_consistent(&run);
    assert_eq!(read_state(&run).unwrap().status, Status::Completed);
}

/// A device written from docs/protocol.md alone (tests/support), not the simulator, which
/// answers `SYST:TIME?` with 0 forever: the budget is counted from the plans' own time, so
/// the run still ends, and every journaled value is the device's. (Its misbehaviours —
/// doubled replies, floods, silence — are tests/driver_misbehaving.rs's; doubled replies
/// under a loaded machine make points unattributable, by design, which would fail a run
/// this long at random.)
#[test]
fn an_active_run_ends_on_a_device_that_reports_no_time() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dev = support::ScriptedDevice::new(support::Script::default());
    let (_slave, path) = dev.serve_on_pty(&rt);
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &format!("port = \"{}\"", path.display()),
        0.12,
        "",
    );
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = only_run(d.path());
    let state = read_state(&run).unwrap();
    let a = state.active.unwrap();
    assert!(
        state.instrument_secs < 10.0 && a.planned_secs > 100.0,
        "the device reports no time: {} s reported, {} s planned",
        state.instrument_secs,
        a.planned_secs
    );
    assert!(a.rounds.len() >= 2);
    assert!(a.planned_secs <= 0.12 * 3600.0 + 1.0);
    assert_eq!(a.stop, Some(Stop::BudgetSpent));
    assert_rounds_consistent(&run);
    for s in read_raw(&run.join(files::RAW), Layout::Paper).unwrap() {
        let want = support::truth([s.ti, s.phr, s.tr]);
        assert!((s.q / want - 1.0).abs() < 1e-5, "{s:?}: {want}");
    }
}

#[test]
fn bad_active_settings_are_refused_naming_the_key() {
    let d = tempfile::tempdir().unwrap();
    let cases = [
        (
            "strategy = \"adaptive\"\nhours = 1\ntarget = { rl30m = 0.05 }",
            "planner.target: only with strategy = \"active\"",
        ),
        (
            "strategy = \"active\"\nbudget = 500",
            "strategy active: needs hours",
        ),
        (
            "strategy = \"active\"\nhours = 1\ntarget = { rl30m = 5 }",
            "planner.target.rl30m: a relative uncertainty in (0, 1]",
        ),
        (
            "strategy = \"active\"\nhours = 1\ntarget = { rl = 0.05 }",
            "unknown field `rl`",
        ),
    ];
    for (planner, want) in cases {
        let text = format!(
            "output = \"runs\"\n[instruments.i]\nport = \"sim\"\n[[campaign]]\nname = \"c\"\nsample = \"s\"\n[campaign.planner]\n{planner}\n"
        );
        let cfg = d.path().join("c.toml");
        std::fs::write(&cfg, text).unwrap();
        let out = gonio().arg("run").arg(&cfg).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{planner}: {err}");
        assert!(
            err.contains(want) && err.contains("c.toml"),
            "{planner}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// The shipped closed-loop dry run (README) loads: an active planner with targets.
#[test]
fn the_shipped_active_config_is_valid() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = gonio::config::Config::load(&repo.join("config/dry-run-active.toml")).unwrap();
    let planner = cfg.campaigns[0].plan.planner().unwrap();
    assert_eq!(planner.strategy, gonio::plan::Strategy::Active);
    assert!(planner.hours.is_some());
    assert!(planner.target.is_some_and(|t| t.any()));
    let readme = std::fs::read_to_string(repo.join("README.md")).unwrap();
    assert!(readme.contains("config/dry-run-active.toml"));
}
