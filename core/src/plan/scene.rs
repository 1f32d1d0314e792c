//! Plans for what a built-in scene needs, with what the completion will have to extrapolate.

use super::Limits;
use crate::raw::PlanPoint;
use crate::scene::Preset;

/// A plan for what a built-in scene needs (`rtable` or `rl30m`, see [`crate::scene`]), and
/// the lines saying what the completion will have to extrapolate.
///
/// - `rtable`: the r-table's own directions, observer at θr = 89° — every tan γ (θi = atan tan γ)
///   and every β (φr = 180 − β) — where the limits reach them directly or through
///   reciprocity (θi ↔ θr); the θr = 88° row too, so that the completion sees the slope toward
///   grazing.
/// - `rl30m`: the closest reachable points to the RL 30 m geometry (θi at its limit, θr 86–89°,
///   φr near 0) and the Qd observer's row (θr = 87.71°, every θi, φr every 15°).
pub fn for_scene(scene: Preset, limits: &Limits) -> (Vec<PlanPoint>, Vec<String>) {
    let mut points = Vec::new();
    let mut notes = Vec::new();
    let push = |ti: f64, phr: f64, tr: f64, points: &mut Vec<PlanPoint>| -> bool {
        let r = |v: f64| (v * 100.0).round() / 100.0;
        let (ti, phr, tr) = (r(ti), r(phr), r(tr));
        if limits.reachable(ti, phr, tr) {
            points.push(PlanPoint { ti, phr, tr });
            true
        } else if limits.reachable(tr, phr, ti) {
            points.push(PlanPoint {
                ti: tr,
                phr,
                tr: ti,
            });
            true
        } else {
            false
        }
    };
    match scene {
        Preset::RTable => {
            let mut missing = Vec::new();
            for t in crate::road::tan_gamma() {
                let gamma = t.atan().to_degrees();
                for b in crate::road::BETA {
                    if !push(gamma, 180.0 - b, crate::road::OBSERVER_TR, &mut points) {
                        missing.push((t, b));
                    }
                    push(gamma, 180.0 - b, 88.0, &mut points);
                }
            }
            if !missing.is_empty() {
                let rows: std::collections::BTreeSet<String> =
                    missing.iter().map(|(t, _)| format!("{t}")).collect();
                notes.push(format!(
                    "{} r-table directions are beyond the limits even through reciprocity \
                     (tan γ = {}): the completion extrapolates them from θi = {}",
                    missing.len(),
                    rows.into_iter().collect::<Vec<_>>().join(", "),
                    limits.ti_max
                ));
            }
        }
        Preset::Rl30m => {
            let top = limits.ti_max;
            for tr in [86.0, 86.5, 87.0, 87.71, 88.0, 88.5, 89.0] {
                for phr in [0.0, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0] {
                    push(top, phr, tr, &mut points);
                }
            }
            for ti in (0..=17).map(|i| 5.0 * i as f64).filter(|&t| t <= top) {
                for phr in (0..=12).map(|i| 15.0 * i as f64) {
                    push(ti, phr, crate::road::QD_TR, &mut points);
                }
            }
            if crate::angles::RL30_TI > top {
                notes.push(format!(
                    "the RL 30 m geometry (θi {}, θr {}, φr 0) is beyond θi ≤ {top} directly and \
                     through reciprocity: the completion extrapolates θi from {top} to {} along \
                     the measured θr 86–89 rows",
                    crate::angles::RL30_TI,
                    crate::angles::RL30_TR,
                    crate::angles::RL30_TI
                ));
            }
        }
    }
    // Unique points (reciprocity may map two directions onto one).
    points.sort_by(|a, b| {
        a.ti.total_cmp(&b.ti)
            .then(a.phr.total_cmp(&b.phr))
            .then(a.tr.total_cmp(&b.tr))
    });
    points.dedup();
    (points, notes)
}
