//! The r-table just past the last measured θi: the extension continues the measured slices.
//! Issue 19 found a bump there in the dry run (β = 0, tan γ 5.5 / 6 / 6.5 / 7: r·10⁴ = 100 /
//! 124 / 131 / 112 against a truth that falls): each cell just past θi = 80 was averaged, by
//! reciprocity, with a partner extrapolated all the way to θi ≈ 89.

use gonio::complete::{complete, Options};
use gonio::raw::{read_plan, Sample};
use gonio::road;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;

#[test]
fn the_rtable_falls_smoothly_past_the_last_measured_incidence() {
    let plan = read_plan(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/dry-run-plan.txt"
    )))
    .unwrap();
    let m = Model::preset("asphalt").unwrap();
    let at: Vec<(f64, f64, f64)> = plan.iter().map(|p| (p.ti, p.phr, p.tr)).collect();
    let samples: Vec<Sample> = plan
        .iter()
        .zip(m.measure(&at, 0.0, 1))
        .map(|(p, q)| p.measured(q))
        .collect();
    let c = complete(&tabulate(&samples), &Options::default()).unwrap();
    // θi from 79.7° (tan γ 5.5) to 83.7° (tan γ 9): the plan's last θi is 80°.
    let tan_gamma = [5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 9.0];
    let got: Vec<f64> = tan_gamma
        .iter()
        .map(|&g| road::r(&|a, b, c2| c.table.lookup(a, b, c2), 0.0, g))
        .collect();
    let truth: Vec<f64> = tan_gamma
        .iter()
        .map(|&g| road::r(&|a, b, c2| m.q(a, b, c2), 0.0, g))
        .collect();
    for w in got.windows(2) {
        assert!(w[1] < w[0], "r rises past the last measured θi: {got:?}");
    }
    for ((g, r), t) in tan_gamma.iter().zip(&got).zip(&truth) {
        // Within 8 % to tan γ 6.5 (θi 81.3°), 25 % beyond. Issue 29's specular guide moved
        // this plan's β = 0 row at tan γ 7 from within 8 % to +9.6 % (7.5–9: +13 to +22 %),
        // while the tuning asphalt's r-table p95 on the paper plan fell 36.7 → 5.4 %
        // (docs/accuracy.md); the bump of issue 19 (a rise) stays refused above.
        let limit = if *g <= 6.5 { 0.08 } else { 0.25 };
        assert!(
            (r / t - 1.0).abs() < limit,
            "tan γ {g}: r {r} against {t} (all: {got:?} / {truth:?})"
        );
    }
}

/// Twins that the paper's plan cannot tell apart, and what they leave undecided in the
/// r-table. The paper's plan stops at θi = 80°. Take a surface A and its twin
/// B = A · (1 + b(θi)·b(θr)), b a smoothstep from 0 at 80° to 1 at 82°: B is reciprocal when A
/// is, positive, smooth, and equal to A to the bit at every point of the plan and at its
/// reciprocal (b = 0 exactly there). Yet the r-table's observer looks from θr = 89°, so every
/// cell past γ = 80° (tan γ ≥ 6: 13 of its 29 rows) reads B up to twice A, and ×1.5 or more
/// from γ = 81° (tan γ ≥ 6.5). For any table, a
/// cell where B ≥ 1.5 A is at least 20 % off for one of the two (the best single value,
/// 2AB/(A + B), is (B − A)/(A + B) off both); so where more than a tenth of the cells scored are
/// such cells, one twin's r-table p95 is at least 20 %; its max is at least 1/3 on any surface. Q0, which
/// averages the same cells, and RL 30 m (θi 88.76°) are undecided the same way. This bounds
/// issue 29's paper-plan targets (p95 ≤ 5 %, max ≤ 25 %, Q0 within 2 %): they hold for what
/// the plan measures; past θi = 80° only a u that covers both twins is honest. The 40 %
/// adaptive plan measures to θi = 85° and leaves only the row tan γ = 12 (γ = 85.24°).
#[test]
fn paper_plan_twins_agree_at_every_point_yet_differ_in_the_grazing_rtable() {
    let smooth = |x: f64| {
        let x = x.clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    };
    let b = |t: f64| smooth((t - 80.0) / 2.0);
    for name in ["asphalt", "wet-asphalt", "marking-beads"] {
        let a = Model::preset(name).unwrap();
        let qa = |ti: f64, phr: f64, tr: f64| a.q(ti, phr, tr);
        let qb = |ti: f64, phr: f64, tr: f64| a.q(ti, phr, tr) * (1.0 + b(ti) * b(tr));
        for p in gonio::plan::paper_grid(&gonio::plan::Limits::LAB) {
            assert_eq!(qa(p.ti, p.phr, p.tr), qb(p.ti, p.phr, p.tr), "{name} {p:?}");
            assert_eq!(qa(p.tr, p.phr, p.ti), qb(p.tr, p.phr, p.ti), "{name} {p:?}");
        }
        // B reflects no more than it receives: its hemispherical reflectance at grazing
        // incidence (midpoint rule, 1° × 2°, both halves of the azimuth) stays below 1.
        let albedo: f64 = (0..90)
            .flat_map(|i| (0..90).map(move |j| (i as f64 + 0.5, 2.0 * j as f64 + 1.0)))
            .map(|(tr, phr)| {
                let t = tr.to_radians();
                qb(89.0, phr, tr) * t.cos() * t.sin() * 1f64.to_radians() * 2f64.to_radians()
            })
            .sum::<f64>()
            * 2.0;
        assert!(albedo < 1.0, "{name}: twin's albedo {albedo}");
        let (ra, rb) = (road::RTable::of(&qa), road::RTable::of(&qb));
        let cells: Vec<(f64, f64)> =
            ra.r.iter()
                .flatten()
                .zip(rb.r.iter().flatten())
                .filter(|(x, _)| **x >= 1.0)
                .map(|(x, y)| (*x, *y))
                .collect();
        let apart = cells.iter().filter(|(x, y)| y / x >= 1.5).count();
        let widest = cells.iter().map(|(x, y)| y / x).fold(1.0, f64::max);
        let (q0a, q0b) = (road::q0(&qa), road::q0(&qb));
        let (s1a, s1b) = (road::Indicators::of(&qa).s1, road::Indicators::of(&qb).s1);
        println!(
            "{name}: {apart} of {} scored cells ×1.5 or more apart (widest ×{widest:.2}); \
             Q0 {q0a:.5} / {q0b:.5} (×{:.3}); S1 {s1a:.4} / {s1b:.4}",
            cells.len(),
            q0b / q0a
        );
        // The p95 bound needs the grazing cells to be more than a tenth of those scored: so
        // on the asphalts (not on the wet one, whose off-specular grazing cells fall below
        // r·10⁴ = 1: 24 of 330 there, which bounds its max and Q0, not its p95).
        if name != "wet-asphalt" {
            assert!(
                apart * 10 > cells.len(),
                "{name}: {apart} of {}",
                cells.len()
            );
        }
        assert!(widest > 1.9, "{name}: {widest}");
        // Q0 apart by more than 4 %: one twin's Q0 is more than 2 % off whatever a table says.
        assert!(q0b / q0a > 1.04, "{name}: Q0 {q0a} / {q0b}");
        // S1 (γ = 63.4°) is measured: the twins agree on it.
        assert_eq!(s1a, s1b, "{name}");
    }
}
