//! Issue 30: readings of other instruments (a retroreflectometer's RL 30 m, Qd, q at a
//! geometry) fused into the completion as measured points — in the library and through
//! `gonio complete`.

use std::path::Path;

use assert_cmd::Command;
use gonio::complete::{complete_with_readings, Method, Options, Warning};
use gonio::instrument::protocol::Limits;
use gonio::raw::Sample;
use gonio::readings::Reading;
use gonio::road::Indicators;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;
use predicates::prelude::*;

fn gonio() -> Command {
    Command::cargo_bin("gonio").unwrap()
}

/// The paper's plan measured on `model` with 2 % noise.
fn measured(model: &Model, seed: u64) -> Vec<Sample> {
    let plan = gonio::plan::paper_grid(&Limits::LAB);
    let at: Vec<(f64, f64, f64)> = plan.iter().map(|p| (p.ti, p.phr, p.tr)).collect();
    plan.iter()
        .zip(model.measure(&at, 0.02, seed))
        .map(|(p, q)| p.measured(q))
        .collect()
}

/// A tuning marking (the method's developer may look at it), completed without and with an RL
/// reading from the simulated retroreflectometer.
fn marking_with_and_without(
    reading: Reading,
) -> (
    gonio::complete::Completion,
    gonio::complete::Completion,
    Vec<gonio::hemisphere::fusion::Outcome>,
) {
    let model = Model::preset("marking").unwrap();
    let tab = tabulate(&measured(&model, 3));
    let opts = Options::default();
    let (plain, none) = complete_with_readings(&tab, &opts, None, &[]).unwrap();
    assert!(none.is_empty());
    let (fused, outcomes) = complete_with_readings(&tab, &opts, None, &[reading]).unwrap();
    (plain, fused, outcomes)
}

#[test]
fn the_fused_table_reproduces_the_reading_and_its_u() {
    let model = Model::preset("marking").unwrap();
    // A reading 40 % above the instrument's exact value: far from what the lobe guesses, so
    // the fusion has to move the table.
    let truth = model.retroreflectometer(0.0, 0);
    let reading = Reading::rl30m(1.4 * truth, 0.05);
    let (plain, fused, outcomes) = marking_with_and_without(reading);
    assert_eq!(outcomes.len(), 1);
    let o = outcomes[0];
    // The table's aperture-averaged value now agrees with the reading within its u (the
    // table's own u at RL weighs against it a little), and its u fell to about the reading's.
    assert!(o.z_after.abs() < 0.5, "{o:?}");
    // Its u fell (to about the reading's where the lobe's doubt was small; here the lobe's
    // extrapolation was doubted by 250 %, and the corners the aperture's lookups read lie
    // partly inside the ramp, so less).
    assert!(o.u_after < 0.6 * o.u_before, "{o:?}");
    // RL as the road numbers read it (one direction, not the aperture) follows.
    let rl = Indicators::of_table(&fused.table).rl;
    assert!(
        (rl / reading.value - 1.0).abs() < 0.08,
        "RL {rl} vs {reading:?}"
    );
    let u_rl = Indicators::uncertainty_of(&fused.table, fused.u.as_ref().unwrap()).rl;
    let u_plain = Indicators::uncertainty_of(&plain.table, plain.u.as_ref().unwrap()).rl;
    assert!(u_rl < 0.6 * u_plain, "u(RL) {u_plain} → {u_rl}");
    assert_eq!(
        o.mechanism,
        gonio::hemisphere::fusion::Mechanism::LobeGain,
        "a marking's RL is its lobe's"
    );
}

#[test]
fn a_reading_changes_nothing_far_from_its_geometry_and_no_spike_near_it() {
    let model = Model::preset("marking").unwrap();
    let reading = Reading::rl30m(1.4 * model.retroreflectometer(0.0, 0), 0.05);
    let (plain, fused, _) = marking_with_and_without(reading);
    let (a, b) = (&plain.table, &fused.table);
    let mut changed = 0;
    for (i, &ti) in a.ti.iter().enumerate() {
        for (j, &phr) in a.phr.iter().enumerate() {
            for (k, &tr) in a.tr.iter().enumerate() {
                let (x, y) = (a.q[[i, j, k]], b.q[[i, j, k]]);
                let alpha = gonio::angles::retro_angle(ti, phr, tr);
                if x != y {
                    changed += 1;
                    // Only near grazing on both sides, and within the reading's reach (α_r
                    // 1.05° + the aperture's 0.33° + the 1° step) and one step more: the
                    // reading cannot tell a gain of the whole lobe from a peak narrower than
                    // the retro hole (the twins below), so what lies past it keeps its value
                    // (it did not before: a marking's grazing cells 5–40° from retro moved by
                    // up to 190 %).
                    assert!(ti >= 80.0 && tr >= 80.0, "({ti}, {phr}, {tr}): {x} → {y}");
                    assert!(alpha < 3.4, "({ti}, {phr}, {tr}) α = {alpha}: {x} → {y}");
                }
                // Past that the u is not cut: what the reading leaves undecided stays so.
                let (ua, ub) = (
                    plain.u.as_ref().unwrap().q[[i, j, k]],
                    fused.u.as_ref().unwrap().q[[i, j, k]],
                );
                if alpha >= 3.4 {
                    assert!(ub >= ua, "({ti}, {phr}, {tr}) α = {alpha}: u {ua} → {ub}");
                }
            }
        }
    }
    assert!(changed > 0);
    // Along the retro diagonal the change sets in smoothly toward grazing and holds past the
    // reading: the ratio fused / plain is monotone from 1 (where the lobe was measured) to
    // its value at the reading, and stays there to θ = 90° — no spike, no overshoot.
    let ratio: Vec<f64> = (80..=90)
        .map(|t| {
            let t = f64::from(t);
            b.lookup(t, 0.0, t) / a.lookup(t, 0.0, t)
        })
        .collect();
    let up = ratio[10] > 1.0;
    assert!((ratio[0] - 1.0).abs() < 1e-12, "{ratio:?}");
    for w in ratio.windows(2) {
        assert!(
            if up {
                w[1] >= w[0] - 1e-9
            } else {
                w[1] <= w[0] + 1e-9
            },
            "{ratio:?}"
        );
    }
    assert!((ratio[10] / ratio[9] - 1.0).abs() < 0.05, "{ratio:?}");
}

#[test]
fn a_conflicting_qd_warns_with_both_numbers() {
    let model = Model::preset("marking").unwrap();
    let tab = tabulate(&measured(&model, 1));
    let opts = Options::default();
    let (plain, _) = complete_with_readings(&tab, &opts, None, &[]).unwrap();
    let qd = Indicators::of_table(&plain.table).qd;
    let low = 0.7 * qd;
    let (fused, outcomes) =
        complete_with_readings(&tab, &opts, None, &[Reading::qd(low, 0.05)]).unwrap();
    let w = fused
        .warnings
        .iter()
        .find(|w| matches!(w, Warning::ReadingContradicts { .. }))
        .unwrap_or_else(|| panic!("no conflict warning: {:?}", fused.warnings))
        .to_string();
    assert!(w.contains(&format!("{low}")), "{w}");
    assert!(w.contains(&format!("{qd:.4}")), "{w}");
    assert!(outcomes[0].z_before < -3.0, "{:?}", outcomes[0]);
    // And an agreeing Qd does not warn.
    let (ok, _) =
        complete_with_readings(&tab, &opts, None, &[Reading::qd(1.02 * qd, 0.05)]).unwrap();
    assert!(
        !ok.warnings
            .iter()
            .any(|w| matches!(w, Warning::ReadingContradicts { .. })),
        "{:?}",
        ok.warnings
    );
}

#[test]
fn the_paper_method_ignores_readings_and_says_so() {
    let model = Model::preset("marking").unwrap();
    let tab = tabulate(&measured(&model, 1));
    let opts = Options {
        method: Method::Paper,
        ..Options::default()
    };
    let reading = Reading::rl30m(300.0, 0.05);
    let (c, outcomes) = complete_with_readings(&tab, &opts, None, &[reading]).unwrap();
    assert!(outcomes.is_empty());
    assert!(
        c.warnings
            .iter()
            .any(|w| w.to_string().contains("--method paper ignores")),
        "{:?}",
        c.warnings
    );
    let (plain, _) = complete_with_readings(&tab, &opts, None, &[]).unwrap();
    assert_eq!(plain.table, c.table);
}

fn fixture_raw() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt")
}

#[test]
fn bad_readings_are_refused_with_exit_2() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("t.bsdf");
    for (spec, want) in [
        ("rl30m=-312±5%", "mcd·m⁻²·lx⁻¹"),
        ("rl30m=312", "no uncertainty"),
        ("qd=130±90%", "50 %"),
        ("point=91,0,80:1±5%", "ti (θi) = 91"),
    ] {
        gonio()
            .arg("complete")
            .arg(fixture_raw())
            .arg("-o")
            .arg(&out)
            .args(["--reading", spec])
            .assert()
            .code(2)
            .stderr(predicate::str::contains("--reading"))
            .stderr(predicate::str::contains(want));
    }
    assert!(!out.exists());
    // A readings file next to the raw file: its line is named.
    let raw = d.path().join("raw.txt");
    std::fs::copy(fixture_raw(), &raw).unwrap();
    std::fs::write(
        d.path().join("readings.txt"),
        "# RL\nrl30m=312±5%\nqd=-4±5%\n",
    )
    .unwrap();
    gonio()
        .arg("complete")
        .arg(&raw)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("readings.txt:3"))
        .stderr(predicate::str::contains("mcd·m⁻²·lx⁻¹"));
}

#[test]
fn gonio_complete_fuses_the_readings_file_and_the_flag() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("raw.txt");
    std::fs::copy(fixture_raw(), &raw).unwrap();
    // Without readings: no readings section.
    gonio()
        .arg("complete")
        .arg(&raw)
        .assert()
        .success()
        .stdout(predicate::str::contains("reading").not());
    std::fs::write(d.path().join("readings.txt"), "rl30m=2.0±10%\n").unwrap();
    gonio()
        .arg("complete")
        .arg(&raw)
        .assert()
        .success()
        .stdout(predicate::str::contains("| RL 30 m | 2.0000 ± 10.0 %"));
    // The flag adds to the file's; the paper's method says it ignores both.
    gonio()
        .arg("complete")
        .arg(&raw)
        .args(["--method", "paper", "--reading", "qd=20±5%"])
        .assert()
        .success()
        .stderr(predicate::str::contains(
            "--method paper ignores the 2 reading(s)",
        ));
}

/// RL 30 m is out of the gonio's reach: `gonio rtable` lists it as not decided by the data
/// unless a retroreflectometer reading beside the table was fused into it, whatever its u.
#[test]
fn rl_is_listed_as_undecided_unless_a_reading_decided_it() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("raw.txt");
    std::fs::copy(fixture_raw(), &raw).unwrap();
    let table = d.path().join("t.tsv");
    let listed = |out: &assert_cmd::assert::Assert| {
        String::from_utf8_lossy(&out.get_output().stdout).contains("\n- RL 30 m ± ")
    };
    let complete = || {
        gonio()
            .arg("complete")
            .arg(&raw)
            .arg("--table")
            .arg(&table)
            .assert()
            .success();
    };
    complete();
    let plain = gonio().arg("rtable").arg(&table).assert().success();
    assert!(listed(&plain), "RL without a reading is not listed");
    std::fs::write(d.path().join("readings.txt"), "rl30m=2.0±5%\n").unwrap();
    complete();
    let read = gonio().arg("rtable").arg(&table).assert().success();
    assert!(
        !listed(&read),
        "RL fused from a 5 % reading is still listed"
    );
}

/// `[campaign.readings]` in a config file: a bad reading is refused before anything runs,
/// with the file, the key and the unit in the error (exit 2), and no run directory made.
#[test]
fn bad_readings_in_a_config_are_refused_naming_the_key() {
    let d = tempfile::tempdir().unwrap();
    let base = crate::support::shipped_dry_run(d.path());
    for (readings, want) in [
        ("rl30m = { value = -218.0, u = 0.05 }", "mcd·m⁻²·lx⁻¹"),
        ("rl30m = { value = 218.0, u = 0.9 }", "50 %"),
        ("rl30 = { value = 218.0, u = 0.05 }", "rl30"),
    ] {
        let cfg = d.path().join("c.toml");
        std::fs::write(&cfg, format!("{base}\n[campaign.readings]\n{readings}\n")).unwrap();
        let out = gonio().arg("run").arg(&cfg).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{readings}: {err}");
        assert!(
            err.contains("c.toml") && err.contains("readings") && err.contains(want),
            "{readings}: {err}"
        );
        assert!(
            !d.path().join("runs/dry-run").exists(),
            "{readings}: a run began"
        );
    }
}

/// What an RL reading cannot decide: two surfaces, identical at every point a plan can reach
/// and at the retroreflectometer's aperture, that differ by up to ×2 in the retro-grazing
/// region of docs/accuracy.md (θi, θr ≥ 80°, within 5° of retro).
///
/// Twin A is `marking-double`; twin B = A · (1 + s(α, m)), m = min(θi, θr), with s = 0 for
/// α ≤ 1.6° (the reading's aperture reaches α ≤ 1.05 + 0.33°), rising to 1 by α = 2°, and then
/// either falling back to 0 by the hole's rim α = 2.5° (a ring inside the retro cone, at every
/// incidence) or, where both angles pass 85° (beyond every plan: θi ≤ 85° and, by
/// reciprocity, θr ≤ 85° there), held to α = 5° and gone by 6°. s depends on α and m only, so
/// B is reciprocal like A. Every measured value of B, with the same noise, is bit for bit A's,
/// and so is its reading: any completion, with or without the reading, returns one table for
/// both. At the region's points where B/A ≥ 1.5 every value is at least 20 % off one twin
/// ((r − 1)/(r + 1) at r = 1.5), whatever the method.
///
/// This is why the fusion's change stops at the reading's reach (`fusion::Spread`) and why
/// the cells past it take the other end into their u. And it bounds the target for
/// the region: the reading decides the cells its lookups read; the ring inside the hole and
/// the grazing corner past it are decided by neither instrument.
#[test]
fn twins_agree_at_every_reachable_point_and_the_reading_yet_differ_near_retro_at_grazing() {
    use gonio::angles::retro_angle;
    use gonio::readings::{aperture_points, Aperture};
    use rand::{Rng, SeedableRng};
    let smooth = |x: f64| {
        let x = x.clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    };
    let s = |ti: f64, phr: f64, tr: f64| {
        let a = retro_angle(ti, phr, tr);
        let corner = smooth(ti.min(tr) - 85.0) * (1.0 - smooth(a - 5.0));
        smooth((a - 1.6) / 0.4) * (1.0 - smooth((a - 2.0) / 0.5)).max(corner)
    };
    let a = Model::preset("marking-double").unwrap();
    // Every plan point (the paper's, the 40 % adaptive plan's) and a dense reachable mesh
    // (θi to 85°, θr to 89°, outside the 2.5° cone): s = 0 exactly, so B's values are A's.
    let paper = gonio::plan::paper_grid(&Limits::LAB);
    let adaptive = gonio::plan::adaptive(&Limits::LAB, paper.len() * 40 / 100);
    for p in paper.iter().chain(&adaptive) {
        assert_eq!(s(p.ti, p.phr, p.tr), 0.0, "plan point {p:?}");
        assert_eq!(s(p.tr, p.phr, p.ti), 0.0, "its reciprocal {p:?}");
    }
    let mut mesh = 0;
    for i in 0..=170 {
        let ti = 0.5 * f64::from(i);
        for j in 0..=360 {
            let phr = 0.5 * f64::from(j);
            for k in 0..=178 {
                let tr = 0.5 * f64::from(k);
                if retro_angle(ti, phr, tr) >= 2.5 {
                    assert_eq!(s(ti, phr, tr), 0.0, "reachable ({ti}, {phr}, {tr})");
                    assert_eq!(s(tr, phr, ti), 0.0, "reciprocal of ({ti}, {phr}, {tr})");
                    mesh += 1;
                }
            }
        }
    }
    assert!(mesh > 5_000_000, "{mesh}");
    // The reading: its aperture's directions (the fusion's) and a finer box holding the
    // simulated instrument's cones (half-width 0.165° about each direction) see none either.
    for p in aperture_points(88.76, 0.0, 87.71, Some(Aperture::RL30)) {
        assert_eq!(s(p.0, p.1, p.2), 0.0, "aperture point {p:?}");
    }
    for i in -9..=9 {
        for k in -9..=9 {
            for j in 0..=12 {
                let (ti, tr) = (88.76 + 0.0185 * f64::from(i), 87.71 + 0.0185 * f64::from(k));
                assert_eq!(s(ti, 0.025 * f64::from(j), tr), 0.0, "({ti}, {tr})");
            }
        }
    }
    // The region of benches/accuracy.rs (same draw).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(30);
    let mut region = Vec::new();
    while region.len() < 400 {
        let ti: f64 = rng.gen_range(80.0..89.5);
        let tr: f64 = (ti + rng.gen_range(-5.0..5.0)).clamp(80.0, 89.5);
        let phr: f64 = rng.gen_range(0.0..20.0);
        if tr >= 80.0 && retro_angle(ti, phr, tr) < 5.0 {
            region.push((ti, phr, tr));
        }
    }
    let apart = region
        .iter()
        .filter(|&&(ti, phr, tr)| s(ti, phr, tr) >= 0.5)
        .count();
    // The reachable part, which the gonio decides: outside the cone with an angle ≤ 85°.
    let reachable = region
        .iter()
        .filter(|&&(ti, phr, tr)| retro_angle(ti, phr, tr) >= 2.5 && ti.min(tr) <= 85.0)
        .count();
    assert!(
        apart * 4 > region.len(),
        "{apart} of {} points ≥ 20 % off one twin",
        region.len()
    );
    assert!(
        reachable * 2 < region.len() && reachable * 3 > region.len(),
        "{reachable}"
    );
    // And the twins are surfaces: positive, and B stays below A's ×2.
    for &(ti, phr, tr) in &region {
        let (qa, f) = (a.q(ti, phr, tr), 1.0 + s(ti, phr, tr));
        assert!(qa > 0.0 && (1.0..=2.0).contains(&f));
    }
    println!(
        "{apart} of {} retro-grazing points: the twins differ by ×1.5 or more; {reachable} \
         reachable",
        region.len()
    );
}
