//! The run archive through the CLI as a process: `gonio run` indexes each run, `gonio runs`
//! lists (filters, CSV, JSON), shows and compares them, a corrupt archive is rebuilt, and
//! `gonio archive rebuild` makes it anew from the run directories.

use std::path::{Path, PathBuf};

use crate::support::{gonio, run_ok};

/// A config in `dir` with two campaigns on the embedded simulator, a small measured-grid plan.
pub fn two_campaigns(dir: &Path) -> PathBuf {
    let mut plan = String::from("# plan\n");
    for ti in [0.0, 30.0, 60.0] {
        for phr in [0.0, 10.0, 90.0, 180.0] {
            for tr in [0.0, 15.0, 30.0, 45.0, 61.0, 75.0, 89.0] {
                plan.push_str(&format!("{ti}\t{phr}\t{tr}\n"));
            }
        }
    }
    std::fs::write(dir.join("plan.txt"), plan).unwrap();
    let text = r#"output = "runs"
[instruments.sim]
port = "sim"
[instruments.sim.simulator]
speed = "instant"
[[campaign]]
name = "a"
sample = "asphalt-1"
plan = "plan.txt"
[campaign.completion]
method = "hemisphere"
grid = "5"
[[campaign]]
name = "b"
sample = "concrete-2"
plan = "plan.txt"
[campaign.completion]
method = "paper"
grid = "measured"
"#;
    let p = dir.join("c.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn runs(args: &[&str]) -> (bool, String, String) {
    let out = gonio().arg("runs").args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn runs_are_indexed_listed_shown_compared_and_rebuilt() {
    let d = tempfile::tempdir().unwrap();
    let cfg = two_campaigns(d.path());
    run_ok(&cfg, &["--campaign", "a"]);
    run_ok(&cfg, &["--campaign", "a", "--fresh"]);
    run_ok(&cfg, &["--campaign", "b"]);
    let archive = d.path().join("runs/archive.sqlite");
    assert!(archive.is_file(), "gonio run writes the archive");
    let c = cfg.to_str().unwrap();

    let (ok, json, err) = runs(&["--config", c, "--json"]);
    assert!(ok, "{err}");
    let rows: Vec<serde_json::Value> = serde_json::from_str(&json).unwrap();
    assert_eq!(rows.len(), 3);
    for r in &rows {
        assert_eq!(r["state"], "completed");
        let dir = PathBuf::from(r["dir"].as_str().unwrap());
        let state = gonio::rundir::read_state(&dir).unwrap();
        assert_eq!(r["measured"], state.done as u64);
        assert_eq!(r["run_id"], state.run_id.as_str());
        assert!(r["road"]["q0"]["value"].as_f64().unwrap() > 0.0);
        let files = r["outputs"].as_array().unwrap();
        assert!(files.iter().any(|f| f == "table.tsv"), "{files:?}");
        // report.html: self-contained, the r-table as a table, every plot embedded.
        let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
        assert!(html.contains("<table class=\"rtable\""));
        let pngs = files
            .iter()
            .filter(|f| f.as_str().unwrap().ends_with(".png"))
            .count();
        assert!(pngs >= 3);
        assert_eq!(html.matches("src=\"data:image/png;base64,").count(), pngs);
        assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
    }
    // The default method states u, the paper's none.
    let a0 = rows.iter().find(|r| r["campaign"] == "a").unwrap();
    assert!(a0["road"]["q0"]["u"].as_f64().unwrap() > 0.0);
    let b0 = rows.iter().find(|r| r["campaign"] == "b").unwrap();
    assert!(b0["road"]["q0"]["u"].is_null());

    let (ok, text, _) = runs(&["--config", c, "--sample", "asphalt-1"]);
    assert!(ok);
    assert_eq!(text.lines().count(), 3, "header and two runs:\n{text}");
    let (_, csv, _) = runs(&["--config", c, "--campaign", "b", "--csv"]);
    assert_eq!(csv.lines().count(), 2, "{csv}");
    assert!(csv.starts_with("run_id,campaign,sample,state"));
    let (_, none, _) = runs(&["--config", c, "--since", "2999-01-01"]);
    assert_eq!(none, "no run matches\n");
    let (_, failed, _) = runs(&["--config", c, "--state", "failed", "--csv"]);
    assert_eq!(failed.lines().count(), 1);

    let ids: Vec<String> = rows
        .iter()
        .filter(|r| r["campaign"] == "a")
        .map(|r| format!("a/{}", r["run_id"].as_str().unwrap()))
        .collect();
    let (ok, show, err) = runs(&["--config", c, "show", &ids[0]]);
    assert!(ok, "{err}");
    assert!(
        show.contains("Q0:") && show.contains("rtable.txt"),
        "{show}"
    );
    let (ok, cmp, err) = runs(&["--config", c, "compare", &ids[0], &ids[1]]);
    assert!(ok, "{err}");
    assert!(
        cmp.contains("z (u)") && cmp.contains("r-table (r·10⁴, 580 cells)"),
        "{cmp}"
    );
    assert!(cmp.contains("the 15 largest |z| first"), "{cmp}");
    let (ok, all, _) = runs(&["--config", c, "compare", &ids[0], &ids[1], "--all"]);
    assert!(
        ok && all.contains("all 580, the largest |z| first"),
        "{all}"
    );
    // Header lines, road numbers, then one line per cell.
    assert!(all.lines().count() > 580, "{}", all.lines().count());

    // Bad input: named, exit 2.
    let out = gonio()
        .args(["runs", "--config", c, "--since", "yesterday"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--since \"yesterday\""));
    let out = gonio()
        .args(["runs", "--config", c, "show", "nope"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));

    // A corrupt archive is moved aside and rebuilt from the run directories.
    std::fs::write(&archive, vec![0x42u8; 4096]).unwrap();
    for ext in ["sqlite-wal", "sqlite-shm"] {
        let _ = std::fs::remove_file(archive.with_extension(ext));
    }
    let (ok, json2, err) = runs(&["--config", c, "--json"]);
    assert!(ok, "{err}");
    assert_eq!(
        json2, json,
        "the rebuilt archive says what the old one said"
    );
    // … and `gonio run` goes on with it, as with a missing one.
    std::fs::remove_file(&archive).unwrap();
    run_ok(&cfg, &["--campaign", "b", "--fresh"]);
    let (_, csv, _) = runs(&["--config", c, "--csv"]);
    assert_eq!(csv.lines().count(), 5, "rebuilt with every run: {csv}");

    let out = gonio().args(["archive", "rebuild", c]).output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("4 runs indexed"));
}
