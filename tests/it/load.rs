//! Load and kill checks of the daemon with its archive and web page (issue 31), `#[ignore]`d
//! for their length (a minute each and more); run them with
//!
//! ```sh
//! cargo test --release --test it load_ -- --ignored --nocapture --test-threads 1
//! ```
//!
//! - `load_20_campaigns_on_4_instruments`: 20 campaigns on 4 simulated instruments for 60 s;
//!   meanwhile the dashboard, its JSON, the runs list, a run page and `/metrics` are requested
//!   in turn and timed (p95 overall and while a completion runs, 50 ms at most) and the
//!   daemon's RSS sampled (64 MB at most); after SIGTERM the archive holds exactly the runs on
//!   disk, with their states and counts.
//! - `load_kill_9_at_random_moments`: the daemon killed with SIGKILL at 20 random moments;
//!   each time the archive opens and passes SQLite's check, and the restarted daemon's sync
//!   counts exactly the runs on disk; after a last clean stop the archive agrees with every
//!   run directory.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};

use crate::support::gonio;
use crate::web::{free_port, get, try_get, wait_up};

/// `n_campaigns` campaigns spread over `n_instruments` simulated instruments, each due every
/// few seconds, on the 440-point dry-run plan.
fn config(dir: &Path, port: u16, n_instruments: usize, n_campaigns: usize, grid: &str) -> PathBuf {
    let plan = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dry-run-plan.txt");
    let mut t = format!("output = \"runs\"\n[web]\nlisten = \"127.0.0.1:{port}\"\n");
    for i in 0..n_instruments {
        t.push_str(&format!(
            "[instruments.sim{i}]\nport = \"sim\"\n[instruments.sim{i}.simulator]\nspeed = \
             \"instant\"\nseed = {i}\n"
        ));
    }
    for c in 0..n_campaigns {
        t.push_str(&format!(
            "[[campaign]]\nname = \"c{c:02}\"\ninstrument = \"sim{}\"\nsample = \"s{}\"\n\
             plan = \"{}\"\nschedule = \"*/{} * * * * *\"\n[campaign.completion]\ngrid = \
             \"{grid}\"\n",
            c % n_instruments,
            c % 5,
            plan.display(),
            3 + c % 4
        ));
    }
    let p = dir.join("load.toml");
    std::fs::write(&p, t).unwrap();
    p
}

fn rss_kb(pid: u32, key: &str) -> Option<u64> {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

fn p95(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[(v.len() * 95 / 100).min(v.len() - 1)]
}

/// Every run directory under the output, with readable state.
fn runs_on_disk(out: &Path) -> Vec<(PathBuf, gonio::rundir::RunState)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(out).unwrap().flatten() {
        if e.file_type().unwrap().is_dir() {
            for d in gonio::rundir::runs(&e.path()) {
                if let Ok(s) = gonio::rundir::read_state(&d) {
                    v.push((std::path::absolute(&d).unwrap(), s));
                }
            }
        }
    }
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// The archive holds exactly the runs on disk, with their states and counts.
fn assert_archive_agrees(out: &Path) -> usize {
    let a = gonio::archive::Archive::open(&out.join("archive.sqlite")).unwrap();
    a.check().unwrap();
    let rows = a.list(&Default::default()).unwrap();
    let disk = runs_on_disk(out);
    let mut got: Vec<(PathBuf, String, u64)> = rows
        .iter()
        .map(|r| (r.dir.clone(), r.state.clone(), r.measured))
        .collect();
    got.sort();
    let want: Vec<(PathBuf, String, u64)> = disk
        .iter()
        .map(|(d, s)| {
            (
                d.clone(),
                gonio::rundir::status_name(s.status).to_string(),
                s.done as u64,
            )
        })
        .collect();
    assert_eq!(got, want, "archive against the run directories");
    want.len()
}

fn stop(mut child: Child) {
    let _ = std::process::Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(60) {
        if child.try_wait().unwrap().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!("the daemon did not stop on SIGTERM");
}

#[test]
#[ignore = "60 s of load; see the module's doc for the command"]
fn load_20_campaigns_on_4_instruments() {
    let d = tempfile::tempdir().unwrap();
    let port = free_port();
    let grid = std::env::var("GONIO_LOAD_GRID").unwrap_or_else(|_| "default".into());
    let cfg = config(d.path(), port, 4, 20, &grid);
    let log = std::fs::File::create(d.path().join("daemon.log")).unwrap();
    let daemon = gonio()
        .arg("daemon")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let pid = daemon.id();
    wait_up(port, "/api/status", Duration::from_secs(30));
    let started = Instant::now();
    let (mut all, mut during, mut per): (
        Vec<f64>,
        Vec<f64>,
        std::collections::BTreeMap<&str, Vec<f64>>,
    ) = Default::default();
    let mut rss_max = 0;
    let mut run_page: Option<String> = None;
    let mut completing = false;
    while started.elapsed() < Duration::from_secs(60) {
        let mut urls = vec!["/", "/api/status", "/runs", "/metrics"];
        if let Some(p) = run_page.as_deref() {
            urls.push(p);
        }
        for url in urls {
            let t = Instant::now();
            let (status, body) = try_get(port, url, &[]).unwrap();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            assert_eq!(status, 200, "{url}");
            let key = if url.starts_with("/runs/") {
                "run page"
            } else {
                url
            };
            let key: &str = Box::leak(key.to_string().into_boxed_str());
            per.entry(key).or_default().push(ms);
            all.push(ms);
            if completing {
                during.push(ms);
            }
            if url == "/api/status" {
                let s: serde_json::Value = serde_json::from_slice(&body).unwrap();
                completing = s["running"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|r| r["completing"] == true);
            }
        }
        if run_page.is_none() {
            let (_, body) = get(port, "/api/runs?state=completed");
            let runs: Vec<serde_json::Value> = serde_json::from_slice(&body).unwrap();
            if let Some(r) = runs.first() {
                run_page = Some(format!(
                    "/runs/{}/{}",
                    r["campaign"].as_str().unwrap(),
                    r["run_id"].as_str().unwrap()
                ));
            }
        }
        rss_max = rss_max.max(rss_kb(pid, "VmRSS:").unwrap_or(0));
        std::thread::sleep(Duration::from_millis(20));
    }
    let hwm = rss_kb(pid, "VmHWM:").unwrap_or(0);
    stop(daemon);
    let n = assert_archive_agrees(&d.path().join("runs"));
    let completed = runs_on_disk(&d.path().join("runs"))
        .iter()
        .filter(|r| r.1.status == gonio::rundir::Status::Completed)
        .count();
    let (n_all, n_during) = (all.len(), during.len());
    let (p_all, p_during) = (p95(&mut all), p95(&mut during));
    eprintln!(
        "load (grid {grid}): {n} runs on disk ({completed} completed), all in the archive; \
         {n_all} requests, p95 {p_all:.1} ms; {n_during} while a completion ran, p95 \
         {p_during:.1} ms; RSS max sampled {:.1} MB, peak (VmHWM) {:.1} MB",
        rss_max as f64 / 1024.0,
        hwm as f64 / 1024.0
    );
    for (k, v) in per.iter_mut() {
        eprintln!("  {k}: {} requests, p95 {:.1} ms", v.len(), p95(v));
    }
    assert!(completed >= 4, "only {completed} runs completed in 60 s");
    assert!(n_during > 0, "no request while a completion ran");
    assert!(p_during <= 50.0 && p_all <= 50.0, "p95 over 50 ms");
    assert!(hwm < 64 * 1024, "daemon RSS peaked at {} kB", hwm);
}

#[test]
#[ignore = "20 kills and restarts; see the module's doc for the command"]
fn load_kill_9_at_random_moments() {
    let d = tempfile::tempdir().unwrap();
    let port = free_port();
    let cfg = config(d.path(), port, 2, 4, "5");
    let out = d.path().join("runs");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let (mut lagging, mut rebuilt) = (0, 0);
    for kill in 0..20 {
        let log_path = d.path().join(format!("daemon-{kill}.log"));
        let log = std::fs::File::create(&log_path).unwrap();
        let on_disk = if out.exists() {
            runs_on_disk(&out).len()
        } else {
            0
        };
        let mut child = gonio()
            .arg("daemon")
            .arg(&cfg)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        // The start-up sync counts exactly the runs the last kill left on disk.
        let t = Instant::now();
        let synced = loop {
            let text = std::fs::read_to_string(&log_path).unwrap();
            if let Some(l) = text.lines().find(|l| l.contains("archive.sqlite: ")) {
                break l
                    .rsplit(": ")
                    .next()
                    .unwrap()
                    .trim_end_matches(" runs")
                    .parse::<usize>()
                    .unwrap();
            }
            assert!(
                t.elapsed() < Duration::from_secs(30),
                "no sync line:\n{text}"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        assert_eq!(synced, on_disk, "start-up sync after kill {kill}");
        if std::fs::read_to_string(&log_path)
            .unwrap()
            .contains("rebuilt from the run directories")
        {
            rebuilt += 1;
        }
        std::thread::sleep(Duration::from_millis(rng.gen_range(300..6000)));
        child.kill().unwrap();
        child.wait().unwrap();
        // Killed: the archive opens, passes SQLite's check, and lags the run directories by
        // at most the runs that were changing state (one per instrument).
        let a = gonio::archive::Archive::open(&out.join("archive.sqlite")).unwrap();
        a.check().unwrap();
        let rows = a.list(&Default::default()).unwrap();
        let disk = runs_on_disk(&out);
        let differ = disk
            .iter()
            .filter(|(dir, s)| {
                !rows
                    .iter()
                    .any(|r| &r.dir == dir && r.state == gonio::rundir::status_name(s.status))
            })
            .count();
        assert!(differ <= 2, "kill {kill}: {differ} runs differ");
        lagging += usize::from(differ > 0);
    }
    // A last clean start and stop: exactly the runs on disk.
    let child = gonio()
        .arg("daemon")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_up(port, "/api/status", Duration::from_secs(30));
    stop(child);
    let n = assert_archive_agrees(&out);
    eprintln!(
        "kill -9 ×20: the archive opened and passed quick_check every time; {lagging} kills \
         left it a state change behind (synced at the next start), {rebuilt} rebuilds; {n} runs \
         at the end, archive = run directories"
    );
}
