//! `gonio daemon` and `gonio status` as processes on the embedded simulator: scheduled
//! campaigns in turn with their tables, overlapping schedules queued, SIGTERM, kill -9 and
//! resume, SIGHUP, start-up validation.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use assert_cmd::cargo::CommandCargoExt;
use gonio::rundir::{read_state, runs, RunState, Status};

fn gonio() -> Command {
    Command::cargo_bin("gonio").unwrap()
}

fn plan() -> String {
    let mut s = String::from("# test plan\n");
    for ti in [0.0, 30.0, 60.0] {
        for phr in [0.0, 10.0, 90.0, 180.0] {
            for tr in [0.0, 15.0, 30.0, 45.0, 61.0, 75.0, 89.0] {
                s.push_str(&format!("{ti}\t{phr}\t{tr}\n"));
            }
        }
    }
    s
}

/// A config with campaigns `(name, schedule)` on one simulated instrument.
fn config(dir: &Path, speed: &str, campaigns: &[(&str, &str)]) -> PathBuf {
    std::fs::write(dir.join("plan.txt"), plan()).unwrap();
    let mut text = format!(
        "output = \"runs\"\n[instruments.sim]\nport = \"sim\"\n[instruments.sim.simulator]\n\
         speed = \"{speed}\"\nnoise = 0.0\n[instruments.sim.driver]\nmotion_timeout_secs = 5.0\n"
    );
    for (name, schedule) in campaigns {
        text.push_str(&format!(
            "[[campaign]]\nname = \"{name}\"\nsample = \"s\"\nplan = \"plan.txt\"\n\
             schedule = \"{schedule}\"\n[campaign.completion]\nmethod = \"paper\"\n\
             grid = \"measured\"\n"
        ));
    }
    let p = dir.join("campaigns.toml");
    std::fs::write(&p, text).unwrap();
    p
}

struct Daemon {
    child: Child,
    log: PathBuf,
}

impl Daemon {
    fn start(cfg: &Path) -> Daemon {
        let log = cfg.with_file_name(format!(
            "daemon-{}.log",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        let child = gonio()
            .arg("daemon")
            .arg(cfg)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        Daemon { child, log }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    fn signal(&self, sig: &str) {
        Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.child.id().to_string())
            .status()
            .unwrap();
    }

    /// SIGTERM; requires exit 0 within 10 s.
    fn stop(mut self) -> String {
        self.signal("TERM");
        let t = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(status.success(), "exit {status:?}\n{}", self.log());
                break;
            }
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "did not stop\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        self.log()
    }

    /// Waits until `done` holds of the output, failing after `secs` with the log.
    fn wait(&mut self, secs: u64, what: &str, mut done: impl FnMut() -> bool) {
        let t = Instant::now();
        while !done() {
            if let Some(status) = self.child.try_wait().unwrap() {
                panic!(
                    "daemon exited {status:?} waiting for {what}\n{}",
                    self.log()
                );
            }
            assert!(
                t.elapsed() < Duration::from_secs(secs),
                "timed out waiting for {what}\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

fn states(out: &Path, campaign: &str) -> Vec<(PathBuf, RunState)> {
    runs(&out.join(campaign))
        .into_iter()
        .filter_map(|d| read_state(&d).ok().map(|s| (d, s)))
        .collect()
}

fn completed(out: &Path, campaign: &str) -> usize {
    states(out, campaign)
        .iter()
        .filter(|(_, s)| s.status == Status::Completed)
        .count()
}

/// No two completed runs of the instrument overlap in time.
fn assert_disjoint(out: &Path, campaigns: &[&str]) {
    let mut spans: Vec<(jiff::Timestamp, jiff::Timestamp, String)> = campaigns
        .iter()
        .flat_map(|c| states(out, c))
        .filter_map(|(_, s)| s.finished.map(|f| (s.started, f, s.campaign.clone())))
        .collect();
    spans.sort();
    for w in spans.windows(2) {
        assert!(w[0].1 <= w[1].0, "runs overlap: {w:?}");
    }
}

fn assert_table(run: &Path) {
    for f in ["raw.txt", "table.bsdf", "table.tsv", "report.md"] {
        assert!(run.join(f).is_file(), "{}: missing {f}", run.display());
    }
    let t = gonio::formats::tsv::read(&run.join("table.tsv")).unwrap();
    assert_eq!(t.count_non_finite(), 0);
}

#[test]
fn two_campaigns_run_in_turn_with_tables_then_stop_on_sigterm() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        "instant",
        &[("night", "*/3 * * * * *"), ("weekend", "1-59/3 * * * * *")],
    );
    let out = d.path().join("runs");
    let mut daemon = Daemon::start(&cfg);
    daemon.wait(60, "a completed run of each campaign", || {
        completed(&out, "night") >= 1 && completed(&out, "weekend") >= 1
    });
    // Status works while the daemon runs.
    let status = gonio().arg("status").arg(&cfg).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success());
    assert!(text.contains("daemon: running"), "{text}");
    assert!(
        text.contains("campaign night") && text.contains("next 20"),
        "{text}"
    );
    assert!(text.contains("completed"), "{text}");
    let log = daemon.stop();
    assert!(log.contains("daemon stopped"), "{log}");
    for c in ["night", "weekend"] {
        for (dir, s) in states(&out, c) {
            // Completed with its table, or interrupted by the SIGTERM (resumable).
            match s.status {
                Status::Completed => assert_table(&dir),
                Status::Interrupted => {}
                other => panic!("{}: {other:?}\n{log}", dir.display()),
            }
        }
    }
    assert_disjoint(&out, &["night", "weekend"]);
    // And after it stopped.
    let text = String::from_utf8(gonio().arg("status").arg(&cfg).output().unwrap().stdout).unwrap();
    assert!(text.contains("daemon: not running"), "{text}");
}

/// A scheduled active campaign: the daemon runs its rounds (one log line each, with the
/// uncertainties) and `gonio status` shows the run's round and uncertainties, while the
/// daemon runs.
#[test]
fn the_daemon_runs_an_active_campaign_in_rounds_and_status_shows_them() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), "instant", &[("active", "*/2 * * * * *")]);
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "plan = \"plan.txt\"",
        "[campaign.planner]\nstrategy = \"active\"\nhours = 0.15",
    );
    // The planner table must come after the campaign's own keys.
    let text = text.replace(
        "[campaign.planner]\nstrategy = \"active\"\nhours = 0.15\nschedule = \"*/2 * * * * *\"",
        "schedule = \"*/2 * * * * *\"\n[campaign.planner]\nstrategy = \"active\"\nhours = 0.15",
    );
    std::fs::write(&cfg, text).unwrap();
    let out = d.path().join("runs");
    let mut daemon = Daemon::start(&cfg);
    daemon.wait(120, "a completed active run", || {
        completed(&out, "active") >= 1
    });
    let status = gonio().arg("status").arg(&cfg).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(text.contains("active: round "), "{text}");
    assert!(text.contains("RL 30 m ±"), "{text}");
    let log = daemon.stop();
    assert!(
        log.contains("round 1 done") && log.contains("round 2:"),
        "{log}"
    );
    let (dir, s) = states(&out, "active")
        .into_iter()
        .find(|(_, s)| s.status == Status::Completed)
        .unwrap();
    assert_table(&dir);
    assert!(s.active.unwrap().rounds.len() >= 2);
}

#[test]
fn overlapping_schedules_on_one_instrument_queue() {
    let d = tempfile::tempdir().unwrap();
    // Both every second, each run longer than that (the plan at 300× real time).
    let cfg = config(
        d.path(),
        "300",
        &[("a", "* * * * * *"), ("b", "* * * * * *")],
    );
    let out = d.path().join("runs");
    let mut daemon = Daemon::start(&cfg);
    daemon.wait(90, "two completed runs of each", || {
        completed(&out, "a") >= 2 && completed(&out, "b") >= 2
    });
    // The instrument is never idle now: status shows the run in progress or the one waiting.
    let status = gonio().arg("status").arg(&cfg).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(
        text.contains("running: campaign") || text.contains("queued: campaign"),
        "{text}"
    );
    let log = daemon.stop();
    assert!(log.contains("is busy with campaign"), "{log}");
    assert!(log.contains("merges with the queued run"), "{log}");
    assert_disjoint(&out, &["a", "b"]);
}

#[test]
fn kill_9_mid_run_then_restart_resumes_and_completes() {
    let d = tempfile::tempdir().unwrap();
    // Every second at 40× real time: the first run is still measuring when it is killed.
    let cfg = config(d.path(), "40", &[("c", "* * * * * *")]);
    let out = d.path().join("runs");
    let mut daemon = Daemon::start(&cfg);
    let mut run = PathBuf::new();
    daemon.wait(60, "30 journaled points", || {
        if let Some((dir, _)) = states(&out, "c").into_iter().next() {
            let n = std::fs::read_to_string(dir.join("raw.txt"))
                .map(|t| t.lines().count())
                .unwrap_or(0);
            run = dir;
            n > 30
        } else {
            false
        }
    });
    daemon.child.kill().unwrap(); // SIGKILL
    daemon.child.wait().unwrap();
    let before = std::fs::read_to_string(run.join("raw.txt")).unwrap();
    assert_eq!(read_state(&run).unwrap().status, Status::Running);
    // `gonio status` does not take the state's word for it: the run's process died.
    let text = String::from_utf8(gonio().arg("status").arg(&cfg).output().unwrap().stdout).unwrap();
    assert!(
        text.contains(" stopped ") && text.contains("process running it died"),
        "{text}"
    );
    // Restart with a schedule that does not fire during the test: only the resume runs.
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("* * * * * *", "0 0 1 1 *");
    std::fs::write(&cfg, text).unwrap();
    let mut daemon = Daemon::start(&cfg);
    daemon.wait(60, "the resumed run to complete", || {
        read_state(&run).ok().map(|s| s.status) == Some(Status::Completed)
    });
    let log = daemon.stop();
    assert!(log.contains("resuming it first"), "{log}");
    assert_eq!(states(&out, "c").len(), 1, "no new run was started");
    let s = read_state(&run).unwrap();
    assert_eq!(s.sessions, 2);
    let after = std::fs::read_to_string(run.join("raw.txt")).unwrap();
    assert!(
        after.starts_with(&before),
        "the journal's prefix was altered"
    );
    // Every reachable point exactly once.
    let raw = gonio::raw::read_raw(&run.join("raw.txt"), gonio::raw::Layout::Paper).unwrap();
    let mut keys: Vec<String> = raw
        .iter()
        .map(|p| format!("{} {} {}", p.ti, p.phr, p.tr))
        .collect();
    let n = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), n, "a point was measured twice");
    assert_eq!(n, s.done);
    assert_eq!(s.done + s.failed + s.skipped, s.planned);
    assert_table(&run);
}

#[test]
fn sighup_reloads_and_keeps_the_old_config_when_the_new_is_bad() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), "instant", &[("c", "0 0 1 1 *")]);
    let out = d.path().join("runs");
    let mut daemon = Daemon::start(&cfg);
    daemon.wait(20, "the start", || daemon_log_has(&cfg, "next run at"));
    // A broken config: kept out, logged.
    let good = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, good.replace("0 0 1 1 *", "99 * * * *")).unwrap();
    daemon.signal("HUP");
    daemon.wait(20, "the reload error", || {
        daemon_log_has(&cfg, "keeping the old configuration")
    });
    // A good one: its schedule takes over.
    std::fs::write(&cfg, good.replace("0 0 1 1 *", "*/2 * * * * *")).unwrap();
    daemon.signal("HUP");
    daemon.wait(60, "a run on the new schedule", || {
        completed(&out, "c") >= 1
    });
    let log = daemon.stop();
    assert!(log.contains("schedule"), "{log}");
}

/// A reload is checked as a start is: a config without a schedule, or with an output that
/// cannot be written, is refused (logged) and the old one kept. A reload to a new output takes
/// the daemon's lock there, so a second daemon on that output is refused instead of running
/// every fire a second time, and the old output is free.
#[test]
fn sighup_runs_the_startup_checks_and_moves_the_daemon_lock() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), "instant", &[("c", "0 0 1 1 *")]);
    let good = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(d.path().join("not-a-dir"), "").unwrap();
    let mut daemon = Daemon::start(&cfg);
    daemon.wait(20, "the start", || daemon_log_has(&cfg, "next run at"));
    let refusals = || daemon_log_count(&cfg, "keeping the old configuration");
    for (i, bad) in [
        good.replace("schedule = \"0 0 1 1 *\"\n", ""),
        good.replace("output = \"runs\"", "output = \"not-a-dir/runs\""),
    ]
    .iter()
    .enumerate()
    {
        std::fs::write(&cfg, bad).unwrap();
        daemon.signal("HUP");
        daemon.wait(20, "the reload's refusal", || refusals() > i);
    }
    let runs2 = d.path().join("runs2");
    let moved = good
        .replace("output = \"runs\"", "output = \"runs2\"")
        .replace("0 0 1 1 *", "*/2 * * * * *");
    std::fs::write(&cfg, &moved).unwrap();
    daemon.signal("HUP");
    daemon.wait(60, "a run in the new output", || {
        completed(&runs2, "c") >= 1
    });
    assert!(
        gonio::daemon::running_daemon(&d.path().join("runs")).is_none(),
        "the old output's lock is let go"
    );
    // A second daemon on the new output (its config elsewhere, absolute paths) is refused.
    let elsewhere = d.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    let second = elsewhere.join("second.toml");
    let text = moved
        .replace(
            "output = \"runs2\"",
            &format!("output = \"{}\"", runs2.display()),
        )
        .replace(
            "plan = \"plan.txt\"",
            &format!("plan = \"{}\"", d.path().join("plan.txt").display()),
        );
    std::fs::write(&second, text).unwrap();
    let mut other = Daemon::start(&second);
    let t = Instant::now();
    let status = loop {
        if let Some(s) = other.child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > Duration::from_secs(10) {
            other.child.kill().unwrap();
            other.child.wait().unwrap();
            panic!(
                "a second daemon runs on {}\n{}",
                runs2.display(),
                other.log()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let err = other.log();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("another daemon already runs"), "{err}");
    let log = daemon.stop();
    assert!(log.contains("lock moves with it"), "{log}");
}

/// How many times the newest daemon log in the config's directory contains `s`.
fn daemon_log_count(cfg: &Path, s: &str) -> usize {
    newest_log(cfg)
        .map(|l| {
            std::fs::read_to_string(l)
                .unwrap_or_default()
                .matches(s)
                .count()
        })
        .unwrap_or(0)
}

fn newest_log(cfg: &Path) -> Option<PathBuf> {
    let dir = cfg.parent().unwrap();
    let mut logs: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "log"))
        .collect();
    logs.sort();
    logs.pop()
}

/// Whether the newest daemon log in the config's directory contains `s`.
fn daemon_log_has(cfg: &Path, s: &str) -> bool {
    daemon_log_count(cfg, s) > 0
}

#[test]
fn bad_configs_are_refused_before_anything_runs() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), "instant", &[("c", "*/2 * * * * *")]);
    let good = std::fs::read_to_string(&cfg).unwrap();
    let file_in_the_way = d.path().join("not-a-dir");
    std::fs::write(&file_in_the_way, "").unwrap();
    let cases = [
        (good.replace("*/2 * * * * *", "every night"), "schedule"),
        (
            good.replace("noise = 0.0", "noise = 0.0\nsample = \"gravel\""),
            "simulator.sample",
        ),
        (
            good.replace("sample = \"s\"", "sample = \"s\"\ncolour = 1"),
            "colour",
        ),
        (
            format!("{good}[[campaign]]\nname = \"c\"\nsample = \"t\"\nplan = \"plan.txt\"\n"),
            "two campaigns",
        ),
        (
            good.replace("output = \"runs\"", "output = \"not-a-dir/runs\""),
            "output",
        ),
        (
            good.replace("schedule = \"*/2 * * * * *\"\n", ""),
            "no [[campaign]] has a schedule",
        ),
        (format!("timezone = \"Atlantis\"\n{good}"), "timezone"),
        (
            good.replace("*/2 * * * * *", "0 0 30 2 *"),
            "campaign[0] ('c').schedule: '0 0 30 2 *' has no fire time in the next 5 years",
        ),
    ];
    for (text, key) in cases {
        std::fs::write(&cfg, &text).unwrap();
        let t = Instant::now();
        let out = gonio().arg("daemon").arg(&cfg).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{key}: {err}");
        assert!(
            err.contains(key) && err.contains("campaigns.toml"),
            "{key}: {err}"
        );
        assert!(t.elapsed() < Duration::from_secs(5));
    }
    assert!(!d.path().join("runs").exists() || runs(&d.path().join("runs/c")).is_empty());
}

/// The shipped example loads: two scheduled campaigns sharing the simulated instrument, one
/// with a plan file, one planned at run time; and the systemd unit runs the daemon.
#[test]
fn the_shipped_campaigns_config_is_valid() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = gonio::config::Config::load(&repo.join("config/campaigns.toml")).unwrap();
    assert_eq!(cfg.campaigns.len(), 2);
    assert!(cfg.campaigns.iter().all(|c| c.schedule.is_some()));
    assert!(cfg
        .campaigns
        .iter()
        .any(|c| matches!(c.plan, gonio::config::PlanSource::File(_))));
    assert!(cfg.campaigns.iter().any(|c| c.plan.planner().is_some()));
    let names: std::collections::BTreeSet<&str> = cfg
        .campaigns
        .iter()
        .map(|c| cfg.instrument_of(c).0)
        .collect();
    assert_eq!(names.len(), 1, "one instrument: their runs queue");
    // The pty-simulator config names the port the README's gonio-sim command links.
    let pty = gonio::config::Config::load(&repo.join("config/pty-sim.toml")).unwrap();
    assert_eq!(pty.campaigns.len(), 1);
    let readme = std::fs::read_to_string(repo.join("README.md")).unwrap();
    assert!(readme.contains("--link /tmp/goni") && readme.contains("config/pty-sim.toml"));
    // The lab's config is a daemon config too: scheduled, in the lab's time zone.
    let lab = gonio::config::Config::load(&repo.join("config/lab.toml")).unwrap();
    assert!(lab.campaigns.iter().all(|c| c.schedule.is_some()));
    assert_eq!(lab.timezone, "Europe/Paris");
    let unit = std::fs::read_to_string(repo.join("config/gonio.service")).unwrap();
    assert!(unit.contains("ExecStart=") && unit.contains(" daemon ") && unit.contains("kill -HUP"));
}
