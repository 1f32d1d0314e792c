//! `gonio run` as a process against the simulator over a real PTY: the dry run, crash safety
//! (kill -9, resume), disconnects, faults, signals, one port for one process.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gonio::raw::{read_plan, read_raw, Layout};
use gonio::rundir::{read_state, Status};

use crate::support::{gonio, quiet_run, run_ok, shipped_dry_run};

/// A config in `dir` running `plan` on the embedded simulator with `sim` settings.
fn config(dir: &Path, plan: &str, sim: &str, driver: &str) -> PathBuf {
    std::fs::write(dir.join("plan.txt"), plan).unwrap();
    let text = format!(
        r#"output = "runs"
[instruments.sim]
port = "sim"
[instruments.sim.simulator]
{sim}
[instruments.sim.driver]
{driver}
[[campaign]]
name = "c"
sample = "s"
plan = "plan.txt"
[campaign.completion]
method = "paper"
grid = "measured"
"#
    );
    let p = dir.join("c.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A plan of `n_ti` × `n_phr` × `n_tr` points over the instrument's range, some unreachable.
fn plan(tis: &[f64], phrs: &[f64], trs: &[f64]) -> String {
    let mut s = String::from("# test plan\n");
    for ti in tis {
        for phr in phrs {
            for tr in trs {
                s.push_str(&format!("{ti}\t{phr}\t{tr}\n"));
            }
        }
    }
    s
}

fn small_plan() -> String {
    plan(
        &[0.0, 30.0, 60.0],
        &[0.0, 10.0, 90.0, 180.0],
        &[0.0, 15.0, 30.0, 45.0, 61.0, 75.0, 89.0],
    )
}

const FAST_DRIVER: &str = "timeout_secs = 0.3\nmotion_timeout_secs = 1.0\nmeasure_timeout_secs = 1.0\nretry_initial_secs = 0.001\nreconnect_initial_secs = 0.05\nreconnect_max_secs = 0.5\nreconnect_attempts = 40";

/// The run directories of `campaign_dir`, without the hidden `.creating-*` staging directory
/// a run is written in before it is renamed into place.
fn run_dirs(campaign_dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(campaign_dir)
        .into_iter()
        .flatten()
        .map(|e| e.unwrap().path())
        .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect()
}

fn only_run(dir: &Path) -> PathBuf {
    let runs = run_dirs(&dir.join("runs/c"));
    assert_eq!(runs.len(), 1, "{runs:?}");
    runs.into_iter().next().unwrap()
}

/// Plan points the simulated instrument can reach (its limits are the lab's).
fn reachable(plan_file: &Path) -> Vec<(f64, f64, f64)> {
    read_plan(plan_file)
        .unwrap()
        .into_iter()
        .filter(|p| gonio::instrument::protocol::Limits::LAB.reachable(p.ti, p.phr, p.tr))
        .map(|p| (p.ti, p.phr, p.tr))
        .collect()
}

/// raw.txt holds every reachable point exactly once, and nothing else.
fn assert_exactly_once(run: &Path) {
    let raw = read_raw(&run.join("raw.txt"), Layout::Paper).unwrap();
    let mut got: Vec<(f64, f64, f64)> = raw.iter().map(|s| (s.ti, s.phr, s.tr)).collect();
    let mut want = reachable(&run.join("plan.txt"));
    got.sort_by(|a, b| a.partial_cmp(b).unwrap());
    want.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(got, want, "journal vs reachable plan");
}

fn assert_complete_table(run: &Path) {
    for f in [
        "plan.txt",
        "raw.txt",
        "failed.txt",
        "state.json",
        "table.bsdf",
        "table.tsv",
        "report.md",
        "rtable.txt",
        "plots/rho.png",
        "plots/rtable.png",
    ] {
        assert!(run.join(f).is_file(), "missing {f}");
    }
    let t = gonio::formats::tsv::read(&run.join("table.tsv")).unwrap();
    assert_eq!(t.count_non_finite(), 0, "the table has holes");
    assert!(t.ti.contains(&90.0));
    let b = gonio::formats::bsdf::read(&run.join("table.bsdf")).unwrap();
    assert_eq!(b.table, t);
    assert_eq!(read_state(run).unwrap().status, Status::Completed);
}

#[test]
fn dry_run_from_the_shipped_config() {
    let d = tempfile::tempdir().unwrap();
    // The shipped config, with its output moved into the temporary directory.
    std::fs::write(d.path().join("dry-run.toml"), shipped_dry_run(d.path())).unwrap();
    let out = gonio()
        .arg("run")
        .arg(d.path().join("dry-run.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("completed"), "{stdout}");
    let runs: Vec<PathBuf> = std::fs::read_dir(d.path().join("runs/dry-run"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let run = &runs[0];
    assert_complete_table(run);
    assert_exactly_once(run);
    let s = read_state(run).unwrap();
    assert!(s.instrument_secs > 100.0, "{}", s.instrument_secs);
    assert_eq!(s.done + s.skipped + s.failed, s.planned);
    // The road-lighting numbers of the simulated asphalt: its class, a dark surface.
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        report.contains("## Road lighting") && report.contains("| Q0"),
        "{report}"
    );
    let rtable = std::fs::read_to_string(run.join("rtable.txt")).unwrap();
    assert_eq!(rtable.lines().count(), 2 + 29, "{rtable}");
    assert!(run.join("plots/slice-ti-40.png").is_file());
}

/// stdout and stderr closed by their reader before the run starts (`gonio run … 2>&1 |
/// head -1`): the log lines and the summary are lost, the run is not. It used to panic on the
/// first log line ("failed printing to stderr"), exit 101, and leave a "running" run behind
/// that blocked the next one.
#[test]
fn a_closed_log_pipe_does_not_end_the_run() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), &small_plan(), "speed = \"instant\"", "");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .arg("run")
        .arg(&cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    let run = only_run(d.path());
    assert_complete_table(&run);
    assert_exactly_once(&run);
}

#[test]
fn kill_9_then_resume_loses_and_duplicates_nothing() {
    let d = tempfile::tempdir().unwrap();
    // ~100 points at 40× real time: about 0.05–0.3 s each, several seconds in all.
    let p = plan(
        &[10.0, 35.0, 60.0, 80.0],
        &[0.0, 3.0, 45.0, 120.0, 180.0],
        &[0.0, 12.0, 36.0, 59.0, 70.0, 82.0, 89.0],
    );
    let cfg = config(
        d.path(),
        &p,
        "speed = \"40\"\nnoise = 0.02",
        FAST_DRIVER
            .replace("motion_timeout_secs = 1.0", "motion_timeout_secs = 5.0")
            .as_str(),
    );
    let mut child = quiet_run(&cfg, &[]).spawn().unwrap();
    // Kill it once a good part of the plan is journaled.
    let started = Instant::now();
    let run = loop {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the run did not progress"
        );
        std::thread::sleep(Duration::from_millis(50));
        if let Ok(mut rd) = std::fs::read_dir(d.path().join("runs/c")) {
            if let Some(Ok(e)) = rd.next() {
                let raw = e.path().join("raw.txt");
                let lines = std::fs::read_to_string(&raw)
                    .map(|t| t.lines().count())
                    .unwrap_or(0);
                if lines > 30 {
                    break e.path();
                }
            }
        }
    };
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let before = read_raw(&run.join("raw.txt"), Layout::Paper).unwrap();
    assert!(
        before.len() < reachable(&run.join("plan.txt")).len(),
        "killed too late to test anything"
    );
    // Without --resume the unfinished run is reported, not silently duplicated.
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"));
    let out = gonio()
        .arg("run")
        .arg(&cfg)
        .arg("--resume")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(only_run(d.path()), run);
    assert_exactly_once(&run);
    // What was journaled before the crash is still there, unaltered.
    let after = read_raw(&run.join("raw.txt"), Layout::Paper).unwrap();
    assert_eq!(&after[..before.len()], &before[..]);
    assert_complete_table(&run);
    assert_eq!(read_state(&run).unwrap().sessions, 2);
}

#[test]
fn disconnects_mid_run_are_survived() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &small_plan(),
        "noise = 0.0\nfaults = \"disconnect=0.02,reconnect-secs=0.1\"\nseed = 4",
        FAST_DRIVER,
    );
    run_ok(&cfg, &[]);
    let run = only_run(d.path());
    assert_exactly_once(&run);
    assert_complete_table(&run);
    assert!(
        read_state(&run).unwrap().recovery.reconnects > 0,
        "no disconnect happened"
    );
}

#[test]
fn dropped_garbled_and_reset_faults_leave_values_exact() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &small_plan(),
        "noise = 0.0\nfaults = \"drop=0.03,garble=0.03,reset=0.01\"\nseed = 9",
        FAST_DRIVER,
    );
    run_ok(&cfg, &[]);
    let run = only_run(d.path());
    assert_exactly_once(&run);
    let model = gonio_sim::models::Model::preset("asphalt").unwrap();
    for s in read_raw(&run.join("raw.txt"), Layout::Paper).unwrap() {
        let truth = model.q(s.ti, s.phr, s.tr);
        assert!(
            (s.q / truth - 1.0).abs() < 1e-5,
            "({}, {}, {}): {} vs {truth}",
            s.ti,
            s.phr,
            s.tr,
            s.q
        );
    }
    let r = read_state(&run).unwrap().recovery;
    assert!(r.retries > 0 && r.rehomes > 0, "{r:?}");
    assert_complete_table(&run);
}

#[test]
fn noisy_values_are_within_the_noise() {
    let d = tempfile::tempdir().unwrap();
    // θr on the θi levels too: 12 reciprocal pairs measured both ways.
    let pairs_plan = plan(
        &[0.0, 30.0, 60.0],
        &[0.0, 10.0, 90.0, 180.0],
        &[0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 89.0],
    );
    let cfg = config(
        d.path(),
        &pairs_plan,
        "noise = 0.02\nsample = \"marking\"",
        FAST_DRIVER,
    );
    run_ok(&cfg, &[]);
    // The report reads the noise from the pairs (12 of them: a rough estimate).
    let run = only_run(d.path());
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("state.json")).unwrap()).unwrap();
    let noise = &state["completion"]["noise"];
    assert_eq!(noise["pairs"], 12, "{state}");
    let sigma = noise["sigma"].as_f64().unwrap();
    assert!((0.005..0.06).contains(&sigma), "{sigma}");
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(report.contains("measurement noise ≈"), "{report}");
    let model = gonio_sim::models::Model::preset("marking").unwrap();
    let raw = read_raw(&only_run(d.path()).join("raw.txt"), Layout::Paper).unwrap();
    let rel: Vec<f64> = raw
        .iter()
        .map(|s| s.q / model.q(s.ti, s.phr, s.tr) - 1.0)
        .collect();
    assert!(rel.iter().all(|r| r.abs() < 0.1), "beyond 5σ");
    let sd = (rel.iter().map(|r| r * r).sum::<f64>() / rel.len() as f64).sqrt();
    assert!((0.01..0.03).contains(&sd), "noise sd {sd}");
}

fn wait_for_lines(raw: &Path, n: usize, child: &mut Child) {
    let started = Instant::now();
    while std::fs::read_to_string(raw)
        .map(|t| t.lines().count())
        .unwrap_or(0)
        < n
    {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(started.elapsed() < Duration::from_secs(60), "no progress");
        std::thread::sleep(Duration::from_millis(30));
    }
}

#[test]
fn sigterm_marks_the_run_interrupted_and_it_resumes() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(
        d.path(),
        &small_plan(),
        "speed = \"30\"\nnoise = 0.0",
        &FAST_DRIVER.replace("motion_timeout_secs = 1.0", "motion_timeout_secs = 5.0"),
    );
    let mut child = gonio()
        .arg("run")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let runs = d.path().join("runs/c");
    let started = Instant::now();
    while run_dirs(&runs).is_empty() {
        assert!(started.elapsed() < Duration::from_secs(30));
        std::thread::sleep(Duration::from_millis(20));
    }
    let run = only_run(d.path());
    wait_for_lines(&run.join("raw.txt"), 8, &mut child);
    Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status()
        .unwrap();
    let t = Instant::now();
    let status = child.wait().unwrap();
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "took {:?} to stop",
        t.elapsed()
    );
    assert!(!status.success());
    let s = read_state(&run).unwrap();
    assert_eq!(s.status, Status::Interrupted);
    // The resume hint names the config actually used, in state.json and on stderr, which is
    // not a terminal here and so carries no colour codes.
    let hint = format!("gonio run {} --campaign c --resume", cfg.display());
    let message = s.message.clone().unwrap_or_default();
    assert!(message.contains(&hint), "{message}");
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert!(stderr.contains(&hint), "{stderr}");
    assert!(!stderr.contains("CONFIG"), "{stderr}");
    assert!(!stderr.contains('\x1b'), "ANSI codes on a pipe: {stderr:?}");
    assert!(stderr.contains("abandoning the current point"), "{stderr}");
    // The journal is consistent: every line parses, none is torn.
    let text = std::fs::read_to_string(run.join("raw.txt")).unwrap();
    assert!(text.ends_with('\n'));
    assert_eq!(
        read_raw(&run.join("raw.txt"), Layout::Paper).unwrap().len(),
        s.done
    );
    let out = gonio()
        .arg("run")
        .arg(&cfg)
        .arg("--resume")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_exactly_once(&run);
    assert_complete_table(&run);
}

/// Two processes on one serial port: the second is refused at once with a clear message.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_run_on_the_same_port_fails_fast() {
    use gonio_sim::device::{Device, DeviceConfig};
    use gonio_sim::server::{PtySim, Speed};
    let d = tempfile::tempdir().unwrap();
    let link = d.path().join("tty-goni");
    let sim = PtySim::start(
        Device::new(DeviceConfig::new(
            gonio_sim::models::Model::preset("asphalt").unwrap(),
        )),
        Speed::Factor(5.0),
        Some(link.clone()),
    )
    .await
    .unwrap();
    std::fs::write(d.path().join("plan.txt"), small_plan()).unwrap();
    let text = format!(
        "output = \"runs\"\n[instruments.lab]\nport = \"{}\"\n[[campaign]]\nname = \"a\"\nsample = \"s\"\nplan = \"plan.txt\"\n[[campaign]]\nname = \"b\"\nsample = \"s\"\nplan = \"plan.txt\"\n",
        link.display()
    );
    let cfg = d.path().join("lab.toml");
    std::fs::write(&cfg, text).unwrap();
    let mut first = quiet_run(&cfg, &["--campaign", "a"]).spawn().unwrap();
    // Wait until the first holds the port (it has journaled a point).
    let runs = d.path().join("runs/a");
    let started = Instant::now();
    loop {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "first run never started measuring"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
        let lines = std::fs::read_dir(&runs)
            .ok()
            .and_then(|mut r| r.next())
            .and_then(|e| std::fs::read_to_string(e.unwrap().path().join("raw.txt")).ok())
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if lines >= 2 {
            break;
        }
    }
    let t = Instant::now();
    let out = gonio()
        .arg("run")
        .arg(&cfg)
        .args(["--campaign", "b"])
        .output()
        .unwrap();
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "refusal took {:?}",
        t.elapsed()
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("in use by another process"), "{err}");
    first.kill().unwrap();
    first.wait().unwrap();
    sim.stop().await.unwrap();
}

#[test]
fn a_missing_port_fails_at_once_with_its_name() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("plan.txt"), small_plan()).unwrap();
    let text = "output = \"runs\"\n[instruments.lab]\nport = \"/dev/ttyNOPE7\"\n[[campaign]]\nname = \"a\"\nsample = \"s\"\nplan = \"plan.txt\"\n";
    std::fs::write(d.path().join("lab.toml"), text).unwrap();
    let t = Instant::now();
    let out = gonio()
        .arg("run")
        .arg(d.path().join("lab.toml"))
        .output()
        .unwrap();
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "took {:?}",
        t.elapsed()
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/dev/ttyNOPE7 does not exist"));
    // A run that failed before its first point leaves no directory (issue 27): the next plain
    // run is not blocked by it, and fails for the same cause.
    assert!(run_dirs(&d.path().join("runs").join("a")).is_empty());
    let out = gonio()
        .arg("run")
        .arg(d.path().join("lab.toml"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("/dev/ttyNOPE7 does not exist"), "{err}");
    assert!(!err.contains("unfinished"), "{err}");
}

#[test]
fn bad_configs_are_refused_naming_the_key() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), &small_plan(), "speed = \"warp\"", "");
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("c.toml") && err.contains("simulator.speed"),
        "{err}"
    );
    std::fs::write(d.path().join("plan.txt"), "# plan\n10 0 400\n").unwrap();
    let cfg = config(d.path(), "# plan\n10 0 400\n", "", "");
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("plan.txt:2"));
    // An output that is a file: refused naming the config and the key, no run begun.
    let cfg = config(d.path(), &small_plan(), "", "");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(d.path().join("a-file"), "").unwrap();
    std::fs::write(
        &cfg,
        text.replace("output = \"runs\"", "output = \"a-file\""),
    )
    .unwrap();
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("c.toml: output: cannot write in"), "{err}");
    // The campaign's own directory a file: refused naming the campaign.
    std::fs::write(&cfg, &text).unwrap();
    let _ = std::fs::remove_dir_all(d.path().join("runs/c"));
    std::fs::create_dir_all(d.path().join("runs")).unwrap();
    std::fs::write(d.path().join("runs/c"), "").unwrap();
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("('c').name") && err.contains("is a file"),
        "{err}"
    );
}

#[test]
fn a_planner_campaign_plans_first_and_saves_the_plan() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config(d.path(), &small_plan(), "noise = 0.02", "");
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "plan = \"plan.txt\"",
        "[campaign.planner]\nstrategy = \"adaptive\"\nbudget = 300",
    );
    std::fs::write(&cfg, text).unwrap();
    run_ok(&cfg, &[]);
    let run = only_run(d.path());
    let plan = read_plan(&run.join("plan.txt")).unwrap();
    assert!((250..=300).contains(&plan.len()), "{}", plan.len());
    let header = std::fs::read_to_string(run.join("plan.txt")).unwrap();
    assert!(header.starts_with("# plan of campaign c (") && header.contains("adaptive planner"));
    assert_exactly_once(&run);
    assert_complete_table(&run);
}
