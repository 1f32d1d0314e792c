//! Regression tests, as processes, of what adversarial testing broke (issue 20): a shutdown
//! while the instrument is silent, files whose numbers overflow the completion, config numbers
//! that panicked, a run directory used by two processes, leftovers of `kill -9`, counters lost
//! on failure, empty plans.

use crate::support;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gonio::rundir::{read_state, Status};

use crate::support::{gonio, quiet_run, run_ok};

/// A config in `dir` with one instrument (`instrument` is its TOML body) and one campaign.
fn config(dir: &Path, instrument: &str, campaign_extra: &str) -> PathBuf {
    // Enough viewing directions per lighting angle (12) for the completion to accept.
    let mut plan = String::from("# plan\n");
    for ti in [10, 30, 50] {
        for phr in [90, 180] {
            for tr in [5, 20, 35, 50, 65, 80] {
                plan.push_str(&format!("{ti}\t{phr}\t{tr}\n"));
            }
        }
    }
    std::fs::write(dir.join("plan.txt"), plan).unwrap();
    let text = format!(
        "output = \"runs\"\n[instruments.i]\n{instrument}\n[[campaign]]\nname = \"c\"\nsample = \"s\"\n{campaign_extra}\n"
    );
    let p = dir.join("c.toml");
    std::fs::write(&p, text).unwrap();
    p
}

const SIM: &str = "port = \"sim\"";
/// Points in the plan `config` writes.
const PLAN_POINTS: usize = 36;

fn run_dirs(dir: &Path) -> Vec<PathBuf> {
    gonio::rundir::runs(&dir.join("runs").join("c"))
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !ok() {
        assert!(t0.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `gonio run CFG` refused as an input error (exit 2): its stderr, for the caller to check
/// that it names the problem. `what` labels a failure.
fn refused_run(cfg: &Path, what: &str) -> String {
    let out = gonio().arg("run").arg(cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{what}: {err}");
    err
}

fn raw_lines(run: &Path) -> usize {
    std::fs::read_to_string(run.join("raw.txt"))
        .map(|t| {
            t.lines()
                .filter(|l| !l.starts_with('#') && !l.is_empty())
                .count()
        })
        .unwrap_or(0)
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([format!("-{name}"), child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{name}");
}

fn sigterm(child: &Child) {
    signal(child, "TERM");
}

fn wait_exit(child: &mut Child, limit: Duration) -> (std::process::ExitStatus, Duration) {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return (s, t0.elapsed());
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Item 2: a device on a real PTY that goes silent mid-run sends the driver into timeouts and
/// resynchronisation (up to the 120 s motion ceiling); SIGTERM must end the run within 5 s and
/// leave it interrupted. It used to be ignored for about two minutes.
#[test]
fn sigterm_acts_within_five_seconds_while_the_device_is_silent() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dev = support::ScriptedDevice::new(support::Script {
        silent_after: Some(2),
        ..Default::default()
    });
    let (_slave, path) = dev.serve_on_pty(&rt);
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &format!("port = \"{}\"", path.display()),
        "plan = \"plan.txt\"",
    );
    let mut child = quiet_run(&cfg, &[]).spawn().unwrap();
    wait_for("two journaled points", Duration::from_secs(60), || {
        run_dirs(d.path())
            .first()
            .is_some_and(|r| raw_lines(r) == 2)
    });
    // Past the measurement's timeout (1 s × 1.25 + 3 s): the driver is resynchronising.
    std::thread::sleep(Duration::from_secs(6));
    sigterm(&child);
    let (status, took) = wait_exit(&mut child, Duration::from_secs(60));
    assert!(took < Duration::from_secs(5), "SIGTERM took {took:?}");
    assert!(!status.success());
    let state = read_state(&run_dirs(d.path())[0]).unwrap();
    assert_eq!(state.status, Status::Interrupted);
    assert!(state.recovery.retries > 0, "{:?}", state.recovery);
}

/// Item 5: q values no luminance coefficient takes (a denormal, 1e308) made NaN and infinite
/// cells with exit 0 (and a panic with `--method smoothed`): now the file is refused, naming
/// the line.
#[test]
fn overflowing_values_are_refused_naming_the_line() {
    let fixture = std::fs::read_to_string("tests/fixtures/paper/raw.txt").unwrap();
    let d = tempfile::tempdir().unwrap();
    let edit = |f: &dyn Fn(usize, &str) -> String| -> String {
        fixture
            .lines()
            .enumerate()
            .map(|(i, l)| f(i + 1, l) + "\n")
            .collect()
    };
    let with_q = |l: &str, q: &str| {
        let mut c: Vec<&str> = l.split_whitespace().collect();
        c[3] = q;
        c.join("\t")
    };
    let tiny = edit(&|n, l| {
        if n == 1125 {
            with_q(l, "5e-324")
        } else {
            l.into()
        }
    });
    let huge = edit(&|n, l| if n > 1 { with_q(l, "1e308") } else { l.into() });
    for (name, text, line) in [("tiny.txt", tiny, 1125), ("huge.txt", huge, 2)] {
        let raw = d.path().join(name);
        std::fs::write(&raw, text).unwrap();
        for method in ["hemisphere", "smoothed", "paper"] {
            let out = gonio()
                .arg("complete")
                .arg(&raw)
                .args(["--method", method, "-o"])
                .arg(d.path().join("t.bsdf"))
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} {method}: {err}");
            assert!(
                err.contains(&format!("{name}:{line}:")),
                "{name} {method}: {err}"
            );
            assert!(!d.path().join("t.bsdf").exists());
        }
    }
}

/// Item 6: config numbers beyond what a `Duration` holds panicked (exit 101) or hung the run;
/// now they are config errors (exit 2) naming the key.
#[test]
fn out_of_range_config_numbers_are_errors_not_panics() {
    let d = tempfile::tempdir().unwrap();
    for (sim, key) in [
        ("faults = \"stall-secs=1e20\"", "faults"),
        ("faults = \"reconnect-secs=1e300\"", "faults"),
        ("speed = \"1e-300\"", "speed"),
    ] {
        let cfg = config(
            d.path(),
            &format!("{SIM}\n[instruments.i.simulator]\n{sim}"),
            "plan = \"plan.txt\"",
        );
        let err = refused_run(&cfg, sim);
        assert!(err.contains(key) && err.contains("c.toml"), "{sim}: {err}");
    }
    for (extra, key) in [
        ("[campaign.planner]\nhours = 0.0001", "hours"),
        ("plan = \"plan.txt\"\n[instruments.x]", "instruments"),
    ] {
        let cfg = config(d.path(), SIM, extra);
        let err = refused_run(&cfg, extra);
        assert!(err.contains(key), "{extra}: {err}");
    }
    let out = gonio()
        .args(["plan", "--hours", "0.001", "-o"])
        .arg(d.path().join("p.txt"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--hours") && err.contains("no point"), "{err}");
    assert!(!d.path().join("p.txt").exists());
}

/// Item 6: a SIGHUP with such a config killed the daemon's signal task, and the daemon then
/// exited 0. Now the new config is refused, the daemon keeps the old one, and still stops on
/// SIGTERM.
#[test]
fn a_bad_config_on_sighup_keeps_the_daemon_alive() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        SIM,
        "plan = \"plan.txt\"\nschedule = \"0 0 1 1 *\"",
    );
    let mut child = gonio()
        .arg("daemon")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lock = d.path().join("runs").join("daemon-state.json");
    wait_for("the daemon's state file", Duration::from_secs(30), || {
        lock.exists()
    });
    let good = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        good.replace("[instruments.i]\nport = \"sim\"", "[instruments.i]\nport = \"sim\"\n[instruments.i.simulator]\nfaults = \"stall-secs=1e20\""),
    )
    .unwrap();
    assert!(std::fs::read_to_string(&cfg).unwrap().contains("1e20"));
    signal(&child, "HUP");
    std::thread::sleep(Duration::from_millis(800));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the daemon died on SIGHUP"
    );
    sigterm(&child);
    let (status, _) = wait_exit(&mut child, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(
        err.contains("keeping the old configuration") && err.contains("stall-secs"),
        "{err}"
    );
}

/// Items 7 and 9: a run directory is locked for the run's life — a second process is refused
/// at once, naming the holder's pid — and a `kill -9` leaves nothing in the temporary
/// directory (the embedded simulator used to leave a directory with a dangling link).
#[test]
fn a_run_in_use_is_refused_and_kill_leaves_no_temporary_files() {
    let d = tempfile::tempdir().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &format!("{SIM}\n[instruments.i.simulator]\nspeed = \"20\""),
        "plan = \"plan.txt\"",
    );
    let mut child = quiet_run(&cfg, &[])
        .env("TMPDIR", tmp.path())
        .spawn()
        .unwrap();
    wait_for("a journaled point", Duration::from_secs(60), || {
        run_dirs(d.path())
            .first()
            .is_some_and(|r| raw_lines(r) >= 1)
    });
    // While it runs, a second process is refused at once.
    let t0 = Instant::now();
    let out = gonio()
        .arg("run")
        .arg(&cfg)
        .arg("--resume")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains(&format!("pid {}", child.id())), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(10));
    child.kill().unwrap();
    child.wait().unwrap();
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert!(left.is_empty(), "kill -9 left {left:?}");
    // Killed, the lock is free: the run resumes, and every plan point is journaled once.
    run_ok(&cfg, &["--resume"]);
    let run = &run_dirs(d.path())[0];
    assert_eq!(raw_lines(run), PLAN_POINTS);
    assert!(!run.join(".gonio-tmp").exists());
}

/// Item 9: a run that fails keeps what its driver had to overcome in `state.json` (the counters
/// stayed 0). The device goes silent after two points, so the run has journaled something (a
/// run that fails before its first point leaves no directory, issue 27).
#[test]
fn a_failed_run_keeps_its_recovery_counters() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dev = support::ScriptedDevice::new(support::Script {
        silent_after: Some(2),
        ..Default::default()
    });
    let (_slave, path) = dev.serve_on_pty(&rt);
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &format!(
            "port = \"{}\"\n[instruments.i.driver]\ntimeout_secs = 0.05\n\
             retry_initial_secs = 0.001\nretry_max_secs = 0.002\nmotion_timeout_secs = 0.1\n\
             measure_timeout_secs = 0.1\nreconnect_attempts = 1",
            path.display()
        ),
        "plan = \"plan.txt\"",
    );
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    assert!(!out.status.success());
    let run = &run_dirs(d.path())[0];
    assert_eq!(raw_lines(run), 2);
    let state = read_state(run).unwrap();
    assert_eq!(state.status, Status::Failed);
    assert!(state.recovery.retries > 0, "{:?}", state.recovery);
}

// ---- Issue 27 (hardening, round two) ----

/// A completed run in `d` (the 36-point plan on the embedded simulator), and its directory.
fn completed_run(d: &Path) -> (PathBuf, PathBuf) {
    let cfg = config(d, SIM, "plan = \"plan.txt\"");
    run_ok(&cfg, &[]);
    let run = run_dirs(d).pop().unwrap();
    assert_eq!(read_state(&run).unwrap().status, Status::Completed);
    (cfg, run)
}

/// Sets a run's status in its `state.json`, as a process killed at that stage leaves it.
fn set_status(run: &Path, status: &str) {
    let p = run.join("state.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    v["status"] = serde_json::Value::String(status.into());
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// Keeps the journal's header and first `n` points, as a run killed after `n` points left it.
fn keep_points(run: &Path, n: usize) {
    let p = run.join("raw.txt");
    let text = std::fs::read_to_string(&p).unwrap();
    let kept: String = text.lines().take(n + 1).map(|l| format!("{l}\n")).collect();
    std::fs::write(&p, kept).unwrap();
}

const OUTPUTS: [&str; 6] = [
    "table.bsdf",
    "table.tsv",
    "report.md",
    "rtable.txt",
    "rtable.rtb",
    "plots/rho.png",
];

fn assert_outputs(run: &Path) {
    for f in OUTPUTS {
        assert!(run.join(f).is_file(), "{f} missing in {}", run.display());
    }
}

/// Item 1: `completed` is written last. An output that cannot be written (here a directory
/// stands where `rtable.txt` goes) used to leave the run "completed" without it (the state was
/// written before the report, the r-tables and the plots), and no command would finish it. Now
/// the run stays unfinished, and the resume writes every output; a run marked completed with
/// an output missing is finished again on resume too.
#[test]
fn completed_is_written_last_and_missing_outputs_are_made_on_resume() {
    let d = tempfile::tempdir().unwrap();
    let (cfg, run) = completed_run(d.path());
    set_status(&run, "acquired");
    for f in OUTPUTS {
        std::fs::remove_file(run.join(f)).unwrap();
    }
    std::fs::create_dir(run.join("rtable.txt")).unwrap();
    let out = gonio()
        .arg("run")
        .arg(&cfg)
        .arg("--resume")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("rtable.txt"), "{err}");
    let state = read_state(&run).unwrap();
    assert_ne!(
        state.status,
        Status::Completed,
        "completed without rtable.txt"
    );
    std::fs::remove_dir(run.join("rtable.txt")).unwrap();
    run_ok(&cfg, &["--resume"]);
    assert_eq!(read_state(&run).unwrap().status, Status::Completed);
    assert_outputs(&run);
    // Completed, yet the report is gone: a plain run says the run is unfinished and why, and
    // the resume makes it again.
    std::fs::remove_file(run.join("report.md")).unwrap();
    let err = refused_run(&cfg, "refused");
    assert!(err.contains("report.md is missing"), "{err}");
    run_ok(&cfg, &["--resume"]);
    assert_outputs(&run);
    assert_eq!(run_dirs(d.path()).len(), 1);
}

/// Item 7: a run that fails before its first point (here a port that does not exist) leaves
/// no run directory; and `--resume` picks the run with work to finish, not merely the newest
/// unfinished one (a newer run that failed empty, as older versions left them, stranded an
/// interrupted one behind it).
#[test]
fn a_failed_start_leaves_nothing_and_resume_picks_the_run_with_work() {
    let d = tempfile::tempdir().unwrap();
    let bad = config(
        d.path(),
        "port = \"/dev/gonio-no-such-port\"",
        "plan = \"plan.txt\"",
    );
    let out = gonio().arg("run").arg(&bad).output().unwrap();
    assert!(!out.status.success());
    assert!(
        run_dirs(d.path()).is_empty(),
        "a failed start left {:?}",
        run_dirs(d.path())
    );
    let (cfg, run) = completed_run(d.path());
    keep_points(&run, 10);
    set_status(&run, "interrupted");
    // A newer run that failed before measuring, as older versions left one.
    let newer = run.with_file_name(format!("{}-2", run.file_name().unwrap().to_string_lossy()));
    std::fs::create_dir(&newer).unwrap();
    for f in ["plan.txt", "state.json"] {
        std::fs::copy(run.join(f), newer.join(f)).unwrap();
    }
    std::fs::write(newer.join("raw.txt"), "# journal\n").unwrap();
    std::fs::write(newer.join("failed.txt"), "# failed\n").unwrap();
    set_status(&newer, "failed");
    assert_eq!(run_dirs(d.path()).last(), Some(&newer));
    let out = gonio()
        .arg("run")
        .arg(&cfg)
        .arg("--resume")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains(&format!("resuming run {} (interrupted)", run.display())),
        "{err}"
    );
    assert_eq!(raw_lines(&run), PLAN_POINTS);
    assert_eq!(read_state(&run).unwrap().status, Status::Completed);
    assert_eq!(raw_lines(&newer), 0);
}

/// Item 8: a `state.json` a power cut left empty, NUL-filled, torn or replaced made an intact
/// run unresumable. The state is rebuilt from the journals and the plan, which are the record,
/// and the run completes with every point journaled once.
#[test]
fn an_unreadable_state_is_rebuilt_from_the_journals() {
    let d = tempfile::tempdir().unwrap();
    let (cfg, run) = completed_run(d.path());
    let good = std::fs::read_to_string(run.join("state.json")).unwrap();
    for (what, bad) in [
        ("empty", String::new()),
        ("NUL-filled", "\0".repeat(good.len())),
        ("torn", good[..good.len() / 2].to_string()),
        ("other JSON", "{\"a\": 1}".to_string()),
    ] {
        keep_points(&run, 12);
        for f in OUTPUTS {
            let _ = std::fs::remove_file(run.join(f));
        }
        std::fs::write(run.join("state.json"), bad).unwrap();
        let out = gonio()
            .arg("run")
            .arg(&cfg)
            .arg("--resume")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{what}: {err}");
        assert!(err.contains("rebuilt from the journals"), "{what}: {err}");
        let state = read_state(&run).unwrap();
        assert_eq!(state.status, Status::Completed, "{what}");
        assert_eq!((state.done, state.planned), (PLAN_POINTS, PLAN_POINTS));
        assert_eq!(state.sample, "s");
        assert_eq!(raw_lines(&run), PLAN_POINTS, "{what}");
        assert_outputs(&run);
    }
}

/// Item 10: SIGTERM during the completion (seconds long on a fine grid) was ignored until it
/// ended, then the run read "completed", exit 0. Now the run is interrupted within 2 s, and
/// `--resume` completes it.
#[test]
fn sigterm_during_the_completion_interrupts_within_two_seconds() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        SIM,
        "plan = \"plan.txt\"\n[campaign.completion]\ngrid = \"0.5\"",
    );
    let mut child = quiet_run(&cfg, &[]).spawn().unwrap();
    wait_for("the completion to start", Duration::from_secs(120), || {
        run_dirs(d.path())
            .first()
            .and_then(|r| read_state(r).ok())
            .is_some_and(|s| s.status == Status::Acquired)
    });
    sigterm(&child);
    let (status, took) = wait_exit(&mut child, Duration::from_secs(120));
    assert!(took < Duration::from_secs(2), "SIGTERM took {took:?}");
    assert!(!status.success());
    let run = run_dirs(d.path()).pop().unwrap();
    let state = read_state(&run).unwrap();
    assert_eq!(state.status, Status::Interrupted);
    assert!(!run.join("report.md").exists());
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, text.replace("grid = \"0.5\"", "grid = \"default\"")).unwrap();
    run_ok(&cfg, &["--resume"]);
    assert_eq!(read_state(&run).unwrap().status, Status::Completed);
    assert_outputs(&run);
}

/// Item 2: `parity = "even"` opens the serial line 8E1 (here a PTY, whose line discipline
/// takes the setting) and the run completes; with the embedded simulator, which has no line,
/// the key is refused by name.
#[test]
fn parity_is_configurable_for_serial_ports_only() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dev = support::ScriptedDevice::new(support::Script::default());
    let (_slave, path) = dev.serve_on_pty(&rt);
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &format!("port = \"{}\"\nparity = \"even\"", path.display()),
        "plan = \"plan.txt\"",
    );
    run_ok(&cfg, &[]);
    let run = &run_dirs(d.path())[0];
    assert_eq!(raw_lines(run), PLAN_POINTS);
    let fetches = dev
        .seen
        .lock()
        .unwrap()
        .lines
        .iter()
        .filter(|l| *l == "FETC?")
        .count();
    assert!(fetches >= PLAN_POINTS, "every value confirmed: {fetches}");
    let e = tempfile::tempdir().unwrap();
    let cfg = config(
        e.path(),
        &format!("{SIM}\nparity = \"even\""),
        "plan = \"plan.txt\"",
    );
    let err = refused_run(&cfg, "refused");
    assert!(
        err.contains("instruments.i") && err.contains("parity: only for a serial port"),
        "{err}"
    );
}

/// Item 11: `gonio rtable` took non-physical tables: one cell at 1e308 gave Qd = inf, 5e-324
/// everywhere a class R1 surface, 1e200 everywhere 200-digit numbers, a negated `u` column or a
/// row cut mid-number were read. Each is now refused naming the file (and the line), exit 2.
#[test]
fn rtable_refuses_tables_no_surface_has() {
    let d = tempfile::tempdir().unwrap();
    let good = d.path().join("good.tsv");
    let out = gonio()
        .arg("complete")
        .arg("tests/fixtures/paper/raw.txt")
        .arg("-o")
        .arg(d.path().join("t.bsdf"))
        .arg("--table")
        .arg(&good)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&good).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    let with = |f: &dyn Fn(usize, Vec<String>) -> Vec<String>| -> String {
        rows.iter()
            .enumerate()
            .map(|(i, l)| {
                if i == 0 {
                    format!("{l}\n")
                } else {
                    let c: Vec<String> = l.split('\t').map(str::to_string).collect();
                    format!("{}\n", f(i, c).join("\t"))
                }
            })
            .collect()
    };
    let set = |col: usize, v: &'static str| {
        move |_: usize, mut c: Vec<String>| {
            c[col] = v.to_string();
            c
        }
    };
    let one_huge = with(&|i, mut c: Vec<String>| {
        if i == 1000 {
            c[3] = "1e308".into();
        }
        c
    });
    let cut = {
        let t = text.trim_end_matches('\n');
        t[..t.len() - 2].to_string()
    };
    for (name, body, needle) in [
        ("one-huge.tsv", one_huge, "1e308"),
        (
            "denormal.tsv",
            with(&set(3, "5e-324")),
            "no luminance coefficient",
        ),
        (
            "huge.tsv",
            with(&set(3, "1e200")),
            "no luminance coefficient",
        ),
        (
            "negated-u.tsv",
            with(&|_, mut c: Vec<String>| {
                c[4] = format!("-{}", c[4]);
                c
            }),
            "no standard uncertainty",
        ),
        ("cut.tsv", cut, "cut short"),
    ] {
        let p = d.path().join(name);
        std::fs::write(&p, body).unwrap();
        let out = gonio().arg("rtable").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(name) && err.contains(needle), "{name}: {err}");
    }
    let out = gonio().arg("rtable").arg(&good).output().unwrap();
    assert!(out.status.success());
}

/// A run directory near its end, in a fresh directory: the 36-point run of `template`'s
/// campaign with only its first `kept` points journaled, marked interrupted, no outputs.
fn near_the_end(template: &Path, kept: usize) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        SIM,
        "plan = \"plan.txt\"\nschedule = \"0 0 1 1 *\"",
    );
    let run = d
        .path()
        .join("runs")
        .join("c")
        .join(template.file_name().unwrap());
    std::fs::create_dir_all(&run).unwrap();
    for f in ["plan.txt", "raw.txt", "failed.txt", "state.json"] {
        std::fs::copy(template.join(f), run.join(f)).unwrap();
    }
    keep_points(&run, kept);
    set_status(&run, "interrupted");
    (d, cfg, run)
}

/// Item 1's harness: `kill -9` swept across the end of a run — the last points, `acquired`,
/// the completion, every output, `completed` — of `gonio run --resume` and of the daemon
/// (which resumes the run at start-up), `GONIO_KILLS` kills in all (24 by default; the closing
/// note's figure is from `GONIO_KILLS=240`). After each kill the run is either completed with
/// every output, or resumable to that; and its journal holds each point once.
#[test]
fn kill_9_across_the_end_of_a_run_leaves_it_complete_or_resumable() {
    let kills: usize = std::env::var("GONIO_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(24);
    let t = tempfile::tempdir().unwrap();
    let (_, template) = completed_run(t.path());
    // The span to sweep: a whole resume of the last 6 points, unkilled, as a process.
    let (_d, cfg, _) = near_the_end(&template, PLAN_POINTS - 6);
    let t0 = Instant::now();
    run_ok(&cfg, &["--resume"]);
    let span = t0.elapsed();
    let (mut completed_at_kill, mut resumed) = (0, 0);
    for i in 0..kills {
        let daemon = i % 2 == 1;
        let (d, cfg, run) = near_the_end(&template, PLAN_POINTS - 6);
        let mut cmd = if daemon {
            let mut c = gonio();
            c.arg("daemon").arg(&cfg);
            c
        } else {
            quiet_run(&cfg, &["--resume"])
        };
        let mut child = cmd
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Swept over 1.3 × the span (the daemon starts a little later than a plain run).
        let at = span.mul_f64(1.3 * (i / 2) as f64 / (kills / 2).max(1) as f64);
        std::thread::sleep(at);
        child.kill().unwrap();
        child.wait().unwrap();
        let state = read_state(&run).ok();
        if state
            .as_ref()
            .is_some_and(|s| s.status == Status::Completed)
        {
            completed_at_kill += 1;
        } else {
            resumed += 1;
            run_ok(&cfg, &["--resume"]);
        }
        let state = read_state(&run).unwrap();
        assert_eq!(state.status, Status::Completed, "kill {i} at {at:?}");
        assert_outputs(&run);
        assert_eq!(raw_lines(&run), PLAN_POINTS, "kill {i} at {at:?}");
        drop(d);
    }
    eprintln!(
        "{kills} kills over {span:?}: {completed_at_kill} found completed (every output \
         there), {resumed} resumed to completion"
    );
    assert!(resumed > 0, "no kill landed before the end");
}

/// Item 12: an output in a directory that does not exist failed after the whole work, exit 1,
/// naming a `.gonio-tmp-…` file; now it is refused at once, exit 2, naming the output and its
/// directory.
#[test]
fn an_output_in_a_missing_directory_is_refused_up_front() {
    let d = tempfile::tempdir().unwrap();
    let missing = d.path().join("no-such-dir");
    for args in [
        vec![
            "complete".to_string(),
            "tests/fixtures/paper/raw.txt".into(),
            "-o".into(),
            missing.join("t.bsdf").display().to_string(),
        ],
        vec![
            "plan".into(),
            "--budget".into(),
            "100".into(),
            "-o".into(),
            missing.join("p.txt").display().to_string(),
        ],
    ] {
        let out = gonio().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("does not exist")
                && err.contains("no-such-dir")
                && !err.contains("gonio-tmp"),
            "{args:?}: {err}"
        );
    }
}

/// Issue 28: the instrument time was lost after a device power cycle (`SYST:TIME?` counts from
/// power-on, and `(t - t0).max(0)` then read the new, small count as the whole run's).
#[test]
fn instrument_time_survives_a_device_power_cycle() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dev = support::ScriptedDevice::new(support::Script {
        power_cycle_after: Some(20),
        ..Default::default()
    });
    let (_slave, path) = dev.serve_on_pty(&rt);
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &format!("port = \"{}\"", path.display()),
        "plan = \"plan.txt\"",
    );
    run_ok(&cfg, &[]);
    let state = read_state(&run_dirs(d.path())[0]).unwrap();
    // 2 s per measurement: 72 s in all, of which at most the ten points between the last
    // reading before the cycle and the cycle go unseen.
    assert!(
        (2.0 * 26.0..=72.0).contains(&state.instrument_secs),
        "{}",
        state.instrument_secs
    );
}

/// Item 12: a campaign directory that is a symbolic link leading nowhere (dangling, or a loop)
/// read "File exists"; a driver timeout of 1e-320 s was accepted (every query then timed out at
/// once). Both are config errors naming the key, exit 2.
#[test]
fn a_dangling_campaign_link_and_a_subnormal_timeout_are_named() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), SIM, "plan = \"plan.txt\"");
    std::fs::create_dir_all(d.path().join("runs")).unwrap();
    std::os::unix::fs::symlink(d.path().join("gone"), d.path().join("runs").join("c")).unwrap();
    let err = refused_run(&cfg, "refused");
    assert!(
        err.contains("symbolic link") && err.contains("gone") && !err.contains("File exists"),
        "{err}"
    );
    let e = tempfile::tempdir().unwrap();
    let cfg = config(
        e.path(),
        &format!("{SIM}\n[instruments.i.driver]\ntimeout_secs = 1e-320"),
        "plan = \"plan.txt\"",
    );
    let err = refused_run(&cfg, "refused");
    assert!(
        err.contains("timeout_secs") && err.contains("0.001"),
        "{err}"
    );
}

/// Item 12: a full disk (here a 1 MB tmpfs as the output directory: the journals fit, the
/// tables do not) named the run directory rather than the file that could not be written, and
/// left state.json "running". Needs root to mount the tmpfs; skipped (said) otherwise.
#[test]
fn a_full_disk_names_the_file_and_marks_the_run_failed() {
    let d = tempfile::tempdir().unwrap();
    let runs = d.path().join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
        .arg(&runs)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (not root?)");
        return;
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _unmount = Unmount(runs.clone());
    let cfg = config(d.path(), SIM, "plan = \"plan.txt\"");
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    let run = &run_dirs(d.path())[0];
    assert!(
        err.contains(&run.join("table.bsdf").display().to_string())
            || err.contains(&run.join("table.tsv").display().to_string()),
        "names the file: {err}"
    );
    assert_eq!(read_state(run).unwrap().status, Status::Failed);
    assert_eq!(raw_lines(run), PLAN_POINTS, "the measurements are kept");
}
