//! `--method smoothed` against the simulator's analytic models: on noisy measurements it is
//! closer to the truth than the default method where the surface is smooth, on noise-free ones
//! it is as close, and it is what the command line runs.

use assert_cmd::Command;
use gonio::angles::retro_angle;
use gonio::complete::{complete, Method, Options};
use gonio::instrument::protocol::Limits;
use gonio::raw::Sample;
use gonio::table::BrdfTable;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The paper's plan measured on `model` with multiplicative noise `noise` (seeded).
fn measured(model: &Model, noise: f64, seed: u64) -> Vec<Sample> {
    let plan = gonio::plan::paper_grid(&Limits::LAB);
    let at: Vec<(f64, f64, f64)> = plan.iter().map(|p| (p.ti, p.phr, p.tr)).collect();
    plan.iter()
        .zip(model.measure(&at, noise, seed))
        .map(|(p, q)| p.measured(q))
        .collect()
}

/// Median relative error at 600 held-out directions with θi, θr ≤ 80 at least 5° from retro.
fn interior_median(table: &BrdfTable, model: &Model) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut e = Vec::new();
    while e.len() < 600 {
        let (ti, phr, tr) = (
            rng.gen_range(0.0..80.0),
            rng.gen_range(0.0..180.0),
            rng.gen_range(0.0..80.0),
        );
        if retro_angle(ti, phr, tr) >= 5.0 {
            let truth = model.q(ti, phr, tr);
            e.push((table.lookup(ti, phr, tr) - truth).abs() / truth);
        }
    }
    e.sort_by(f64::total_cmp);
    e[e.len() / 2]
}

fn both(samples: &[Sample]) -> (BrdfTable, BrdfTable) {
    let tab = tabulate(samples);
    let run = |method| {
        complete(
            &tab,
            &Options {
                method,
                ..Options::default()
            },
        )
        .unwrap()
        .table
    };
    (run(Method::Hemisphere), run(Method::Smoothed))
}

/// Interior medians of the default and the smoothed completion, per material.
fn interior_medians(noise: f64) -> Vec<(&'static str, f64, f64)> {
    ["asphalt", "marking"]
        .into_iter()
        .map(|name| {
            let model = Model::preset(name).unwrap();
            let (plain, smoothed) = both(&measured(&model, noise, 1));
            (
                name,
                interior_median(&plain, &model),
                interior_median(&smoothed, &model),
            )
        })
        .collect()
}

#[test]
fn noise_is_averaged_where_the_surface_is_smooth() {
    // Measured here: 0.72 % → 0.50–0.52 %.
    for (name, a, b) in interior_medians(0.02) {
        assert!(
            b < 0.85 * a,
            "{name}: interior median {b} smoothed against {a}"
        );
    }
}

#[test]
fn without_noise_the_smoothing_costs_nothing_measurable() {
    // Measured here: 0.022 % → 0.024 % (asphalt), 0.0023 % → 0.0025 % (marking).
    for (name, a, b) in interior_medians(0.0) {
        assert!(
            b < a + 0.0005,
            "{name}: interior median {b} smoothed against {a}"
        );
    }
}

#[test]
fn the_command_line_runs_the_smoothed_method() {
    let d = tempfile::tempdir().unwrap();
    let model = Model::preset("asphalt").unwrap();
    let mut text = String::from("# simulated asphalt, 2 % noise\n");
    let samples = measured(&model, 0.02, 2);
    for s in &samples {
        text.push_str(&format!("{} {} {} {}\n", s.ti, s.phr, s.tr, s.q));
    }
    let raw = d.path().join("raw.txt");
    std::fs::write(&raw, text).unwrap();
    // The noise read from the reciprocal pairs, and the hint where it applies.
    let noise_line = "measurement noise ≈ 2.";
    let hint = "--method smoothed averages it";
    let table = |method: &str| {
        let out = d.path().join(format!("{method}.tsv"));
        let told = Command::cargo_bin("gonio")
            .unwrap()
            .args(["complete", raw.to_str().unwrap(), "--grid", "measured"])
            .args(["--method", method, "--table", out.to_str().unwrap()])
            .assert()
            .success()
            .stdout(predicates::str::contains(noise_line));
        let hinted = String::from_utf8_lossy(&told.get_output().stdout).contains(hint);
        assert_eq!(hinted, method == "hemisphere", "{method}");
        std::fs::read_to_string(out).unwrap()
    };
    let (plain, smoothed) = (table("hemisphere"), table("smoothed"));
    assert_eq!(plain.lines().count(), smoothed.lines().count());
    assert_ne!(plain, smoothed);
    // The same values as the library's on the same grid, as written at 8 digits.
    let lib = complete(
        &tabulate(&samples),
        &Options {
            method: Method::Smoothed,
            grid: gonio::complete::GridSpec::Measured,
        },
    )
    .unwrap()
    .table;
    for line in smoothed.lines().skip(1).step_by(97) {
        let v: Vec<f64> = line.split('\t').map(|v| v.parse().unwrap()).collect();
        let at = |axis: &[f64], x: f64| BrdfTable::node_index(axis, x).unwrap();
        let q = lib.q[[at(&lib.ti, v[0]), at(&lib.phr, v[1]), at(&lib.tr, v[2])]];
        // The same up to the files' documented precision (8 significant digits).
        assert!(((v[3] - q) / q).abs() <= 5.000001e-8, "{line}: library {q}");
        assert_eq!(
            line.split('\t').nth(3),
            Some(gonio::formats::format_value(q).as_str())
        );
    }
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["complete", raw.to_str().unwrap(), "--method", "smoothe"])
        .assert()
        .failure()
        .stderr(predicates::str::contains("smoothed"));
}
