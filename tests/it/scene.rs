//! Scene completion equals the full completion on every cell it computes, bit for bit, for the
//! built-in scenes and a road layout, on the paper's fixture and on a simulated adaptive plan;
//! `gonio complete --scene` as a process.

use std::path::Path;

use assert_cmd::Command;
use gonio::complete::{complete, complete_for, Options};
use gonio::instrument::protocol::Limits;
use gonio::raw::{read_raw, Layout, Sample};
use gonio::scene::Scene;
use gonio::table::BrdfTable;
use gonio::tabulate::tabulate;
use predicates::prelude::*;

fn fixture() -> Vec<Sample> {
    let raw = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt");
    read_raw(&raw, Layout::Paper).unwrap()
}

/// The simulated marking measured on an adaptive plan (noise-free: the point is equality).
fn simulated() -> Vec<Sample> {
    let m = gonio_sim::models::Model::preset("marking").unwrap();
    gonio::plan::adaptive(&Limits::LAB, 1500)
        .into_iter()
        .map(|p| Sample {
            ti: p.ti,
            phr: p.phr,
            tr: p.tr,
            q: m.q(p.ti, p.phr, p.tr),
        })
        .collect()
}

fn road() -> Scene {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("road.toml");
    std::fs::write(
        &p,
        "name = \"two-lane road\"\n[[road]]\nobserver = [-60, 1.5, 1.5]\n\
         luminaires = [[0, -1, 10], [35, -1, 10], [70, 8, 10]]\nx = [0, 100]\ny = [0, 7]\n\
         step = [5, 1]\n[[geometry]]\nti = 30\nphr = 150\ntr = 60\n",
    )
    .unwrap();
    Scene::load(p.to_str().unwrap()).unwrap()
}

/// Every cell of `part` is the same f64 as the full table's at the same angles.
fn assert_same_cells(full: &BrdfTable, part: &BrdfTable) {
    let index = |axis: &[f64], v: f64| axis.iter().position(|&a| a == v).expect("a full node");
    for (a, &ti) in part.ti.iter().enumerate() {
        let i = index(&full.ti, ti);
        for (b, &phr) in part.phr.iter().enumerate() {
            let j = index(&full.phr, phr);
            for (c, &tr) in part.tr.iter().enumerate() {
                let k = index(&full.tr, tr);
                assert_eq!(
                    part.q[[a, b, c]].to_bits(),
                    full.q[[i, j, k]].to_bits(),
                    "({ti}, {phr}, {tr}): {} vs {}",
                    part.q[[a, b, c]],
                    full.q[[i, j, k]]
                );
            }
        }
    }
}

#[test]
fn scene_cells_equal_the_full_table() {
    for samples in [fixture(), simulated()] {
        let tab = tabulate(&samples);
        let opts = Options::default();
        let done = complete(&tab, &opts).unwrap();
        let (full, full_u) = (done.table, done.u.unwrap());
        for scene in [
            Scene::preset("rtable").unwrap(),
            Scene::preset("rl30m").unwrap(),
            road(),
        ] {
            let done = complete_for(&tab, &opts, Some(&scene)).unwrap();
            let part = done.table;
            // The scene's cells state the full table's uncertainty, to the bit.
            assert_same_cells(&full_u, &done.u.unwrap());
            assert!(
                part.len() * 5 < full.len(),
                "{}: {} cells",
                scene.name,
                part.len()
            );
            assert_same_cells(&full, &part);
            // Lookups at the scene's own directions read only computed cells: the same
            // values as in the full table.
            for (ti, phr, tr) in scene.directions().into_iter().take(500) {
                assert_eq!(part.lookup(ti, phr, tr), full.lookup(ti, phr, tr));
            }
        }
        // The indicators of the r-table scene's table equal the full table's.
        let part = complete_for(&tab, &opts, Some(&Scene::preset("rtable").unwrap()))
            .unwrap()
            .table;
        let r = |t: &BrdfTable| gonio::road::RTable::of(&|a, b, c| t.lookup(a, b, c));
        assert_eq!(r(&part), r(&full));
    }
}

#[test]
fn smoothed_scene_cells_equal_the_full_smoothed_table() {
    // The smoothing reads every node of a slice: a scene must smooth the slices it grids
    // exactly as the full completion does.
    let tab = tabulate(&fixture());
    let opts = Options {
        method: gonio::complete::Method::Smoothed,
        ..Options::default()
    };
    let full = complete(&tab, &opts).unwrap().table;
    let plain = complete(&tab, &Options::default()).unwrap().table;
    assert_ne!(full.q, plain.q, "the smoothing changed nothing");
    for scene in [Scene::preset("rtable").unwrap(), road()] {
        let part = complete_for(&tab, &opts, Some(&scene)).unwrap().table;
        assert_same_cells(&full, &part);
    }
}

#[test]
fn complete_with_a_scene_as_a_process() {
    let d = tempfile::tempdir().unwrap();
    let raw = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt");
    let out = d.path().join("rtable.tsv");
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("complete")
        .arg(&raw)
        .args(["--scene", "rtable", "--table"])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("(scene rtable)"));
    let t = gonio::formats::tsv::read(&out).unwrap();
    assert_eq!(t.tr, [89.0]);
    // A partial table is not written as BSDF (its TIS would be wrong), and bad scenes are
    // refused naming the problem.
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("complete")
        .arg(&raw)
        .args(["--scene", "rtable", "-o"])
        .arg(d.path().join("x.bsdf"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--table"));
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("complete")
        .arg(&raw)
        .args(["--scene", "motorway", "--table"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("motorway").and(predicate::str::contains("rtable")));
}

/// A scene's partial table is refused by `gonio plot` (its hemisphere would be its edge
/// values) and labelled by `gonio rtable`, which says which numbers it does not hold; one
/// lacking the r-table's cells is refused by `rtable` too.
#[test]
fn plot_refuses_and_rtable_labels_a_partial_table() {
    let d = tempfile::tempdir().unwrap();
    let raw = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt");
    let (rt, rl) = (d.path().join("rt.tsv"), d.path().join("rl.tsv"));
    for (scene, out) in [("rtable", &rt), ("rl30m", &rl)] {
        Command::cargo_bin("gonio")
            .unwrap()
            .args([
                "complete",
                raw.to_str().unwrap(),
                "--scene",
                scene,
                "--table",
            ])
            .arg(out)
            .assert()
            .success();
    }
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("plot")
        .arg(&rt)
        .arg("-o")
        .arg(d.path().join("plots"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains(
            "a partial table (θi 0–86°, φr 0–180°, θr 89–89°)",
        ));
    assert!(!d.path().join("plots").exists());
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("rtable")
        .arg(&rt)
        .assert()
        .success()
        .stdout(predicate::str::starts_with("note: "))
        .stdout(predicate::str::contains("Qd and RL are NOT"));
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("rtable")
        .arg(&rl)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("lacks cells of the r-table"));
}
