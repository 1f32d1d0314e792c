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
