//! Which angles a plan measures: the paper's uniform grid and the adaptive plan, reachable
//! points only.

use super::Limits;
use crate::raw::PlanPoint;

/// The paper's grid: θi 0…80 step 10; φr 0…180 step 10 plus 2 and 5; θr 0…85 step 5 plus 88
/// and 89 — the points `limits` can reach, in that nested order.
pub fn paper_grid(limits: &Limits) -> Vec<PlanPoint> {
    let phr: Vec<f64> = [0.0, 2.0, 5.0]
        .into_iter()
        .chain((1..=18).map(|i| 10.0 * i as f64))
        .collect();
    let tr: Vec<f64> = (0..=17)
        .map(|i| 5.0 * i as f64)
        .chain([88.0, 89.0])
        .collect();
    let mut v = Vec::new();
    for ti in (0..=8).map(|i| 10.0 * i as f64) {
        for &p in &phr {
            for &t in &tr {
                if limits.reachable(ti, p, t) {
                    v.push(PlanPoint { ti, phr: p, tr: t });
                }
            }
        }
    }
    v
}

/// The direction at angle `alpha` (degrees) from the unit vector `c`, rotated by `psi` around it,
/// as (φr, θr) folded into φr ∈ [0, 180] (the mirror image across the lighting plane is the
/// same point of an isotropic sample).
pub(crate) fn around(c: [f64; 3], alpha: f64, psi: f64) -> Option<(f64, f64)> {
    // An orthonormal frame (c, u, v): v normal to c and the surface normal (or y if c is the
    // normal itself), u completing it.
    use crate::angles::{cross, dot, normalize};
    let v0 = cross(c, [0.0, 0.0, 1.0]);
    let v = if dot(v0, v0).sqrt() < 1e-9 {
        [0.0, 1.0, 0.0]
    } else {
        normalize(v0)
    };
    let u = cross(v, c);
    let (a, p) = (alpha.to_radians(), psi.to_radians());
    let d: Vec<f64> = (0..3)
        .map(|i| a.cos() * c[i] + a.sin() * (p.cos() * u[i] + p.sin() * v[i]))
        .collect();
    if d[2] < 0.0 {
        return None;
    }
    let tr = d[2].clamp(-1.0, 1.0).acos().to_degrees();
    let phr = d[1].atan2(d[0]).to_degrees().abs();
    Some((phr, tr))
}

/// The θi levels of [`adaptive`]: every 10° to 70°, then every 5° to the limit, and the limit.
pub fn adaptive_levels(limits: &Limits) -> Vec<f64> {
    let mut levels: Vec<f64> = [
        0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 75.0, 80.0, 85.0,
    ]
    .into_iter()
    .filter(|&t| t <= limits.ti_max)
    .collect();
    if limits.ti_max > 0.0 && !levels.contains(&limits.ti_max) {
        levels.push(limits.ti_max);
    }
    levels
}

/// A plan of about `budget` reachable points, denser where the completion needs data: on the
/// rim of the retroreflection cone (several distances and azimuths around it, so the lobe's
/// shape can be told), around the specular direction, toward grazing (θi up to the limit, θr
/// up to 89°), near the road-marking 30 m geometry, and a coarse background elsewhere.
/// Reciprocity is used: of a point and its mirror (θi ↔ θr) on the plan's θi levels, only one is
/// kept; at θi = 0 or θr = 0 three azimuths (the azimuth means nothing there: the plan used to
/// spend 166 of the 40 % plan's 1495 points on thirteen repeats of each direction at θi = 0,
/// now 55). With a budget below the full candidate set, each kind of point is thinned evenly,
/// the background least.
pub fn adaptive(limits: &Limits, budget: usize) -> Vec<PlanPoint> {
    let levels = adaptive_levels(limits);
    // (priority, point): 3 rim and RL, 2 specular, 1 background.
    let mut cand: Vec<(u8, PlanPoint)> = Vec::new();
    for &ti in &levels {
        let l = crate::angles::light_dir(ti);
        let mirror = [-l[0], -l[1], l[2]];
        for alpha in [limits.retro_min + 0.1, 3.0, 3.5, 4.5, 6.0, 8.0, 11.0] {
            for psi in [0.0, 45.0, 90.0, 135.0, 180.0] {
                if let Some((phr, tr)) = around(l, alpha, psi) {
                    cand.push((3, PlanPoint { ti, phr, tr }));
                }
            }
        }
        for sigma in [0.0, 3.0, 6.0, 10.0, 15.0, 22.0, 30.0] {
            for psi in [0.0, 60.0, 120.0, 180.0] {
                if let Some((phr, tr)) = around(mirror, sigma, psi) {
                    cand.push((2, PlanPoint { ti, phr, tr }));
                }
            }
        }
        for phr in [
            0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0, 150.0, 165.0, 180.0,
        ] {
            for tr in [
                0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 65.0, 70.0, 75.0, 80.0, 84.0, 87.0, 89.0,
            ] {
                cand.push((1, PlanPoint { ti, phr, tr }));
            }
        }
    }
    // Closest reachable points to the 30 m road-marking geometry.
    let top = levels.last().copied().unwrap_or(0.0);
    for tr in [86.0, 87.0, 88.0, 89.0] {
        for phr in [0.0, 3.0, 6.0, 10.0, 20.0] {
            cand.push((3, PlanPoint { ti: top, phr, tr }));
        }
    }
    // Reachable, rounded to 0.01°, unique; of two reciprocal points, the one with θi ≥ θr.
    let mut seen = std::collections::BTreeSet::new();
    let round = |v: f64| (v * 100.0).round() / 100.0;
    let mut groups: [Vec<PlanPoint>; 3] = Default::default();
    for (prio, p) in cand {
        let mut p = PlanPoint {
            ti: round(p.ti),
            phr: round(p.phr).min(180.0),
            tr: round(p.tr).min(limits.tr_max),
        };
        // With the light or the detector along the normal the azimuth means nothing: every φr
        // is the same geometry (the completion averages them at θi = 0). Three azimuths are
        // kept, folded onto 0, 90 and 180, rather than one, so that such a slice still spans
        // two dimensions for the per-θi interpolants of (φr, θr).
        if p.ti == 0.0 || p.tr == 0.0 {
            p.phr = (p.phr / 90.0).round() * 90.0;
        }
        if !limits.reachable(p.ti, p.phr, p.tr) {
            continue;
        }
        let k =
            |a: f64, b: f64, c: f64| ((a * 100.0) as i64, (b * 100.0) as i64, (c * 100.0) as i64);
        let partner_on_plan = levels.iter().any(|&l| (l - p.tr).abs() < 1e-9);
        let key = if partner_on_plan && p.tr > p.ti {
            k(p.tr, p.phr, p.ti)
        } else {
            k(p.ti, p.phr, p.tr)
        };
        if seen.insert(key) {
            groups[(prio - 1) as usize].push(p);
        }
    }
    // Thin to the budget: keep fractions f, f^1.5, f^1.5 of background, specular and rim, with
    // f found by bisection so that the total meets the budget. The rim and specular groups
    // are thinned faster: at 25 % of the paper's count they still see the lobes (planner
    // harness), while the background carries the interior and the grazing corner.
    let kept = |f: f64| -> [usize; 3] {
        let share = [f, f.powf(1.5), f.powf(1.5)];
        [0, 1, 2]
            .map(|i| ((groups[i].len() as f64 * share[i]).round() as usize).min(groups[i].len()))
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if kept(mid).iter().sum::<usize>() <= budget {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let mut out = Vec::new();
    for (g, keep) in groups.iter().zip(kept(lo)) {
        out.extend((0..keep).map(|i| g[i * g.len() / keep.max(1)]));
    }
    out
}
