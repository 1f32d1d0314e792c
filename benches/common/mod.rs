//! What the accuracy and planner harnesses share: held-out angles by region, and their errors
//! read from a completed table by trilinear interpolation, as lighting software reads it; the
//! road numbers users take away ([`road`]).

use gonio::angles::retro_angle;
use gonio::raw::{PlanPoint, Sample};
use gonio::table::BrdfTable;
use gonio_sim::models::Model;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// The accuracy harness's road numbers; the planner includes this module too and does not use
// them.
#[allow(dead_code)]
pub mod road;

/// The plan's points "measured" on `m`: its values with multiplicative noise of relative
/// standard deviation `noise`, drawn from `seed` ([`Model::measure`]).
pub fn measure(points: &[PlanPoint], m: &Model, noise: f64, seed: u64) -> Vec<Sample> {
    let at: Vec<(f64, f64, f64)> = points.iter().map(|p| (p.ti, p.phr, p.tr)).collect();
    points
        .iter()
        .zip(m.measure(&at, noise, seed))
        .map(|(p, q)| p.measured(q))
        .collect()
}

/// A set of held-out angles.
pub struct Region {
    pub name: &'static str,
    pub points: Vec<(f64, f64, f64)>,
}

/// Retro hole (within 2.5° of retroreflection, θi 5…80), grazing (θi 85…90), the RL 30 m
/// geometry, interior (θi, θr ≤ 80, at least 5° from retro).
pub fn regions(seed: u64) -> Vec<Region> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut retro = Vec::new();
    while retro.len() < 400 {
        let ti: f64 = rng.gen_range(5.0..80.0);
        let (phr, tr) = (rng.gen_range(0.0..6.0), ti + rng.gen_range(-2.5..2.5));
        if retro_angle(ti, phr, tr) < 2.5 {
            retro.push((ti, phr, tr));
        }
    }
    let grazing = (0..400)
        .map(|_| {
            (
                rng.gen_range(85.0..90.0),
                rng.gen_range(0.0..180.0),
                rng.gen_range(0.0..89.0),
            )
        })
        .collect();
    let mut interior = Vec::new();
    while interior.len() < 1000 {
        let p = (
            rng.gen_range(0.0..80.0),
            rng.gen_range(0.0..180.0),
            rng.gen_range(0.0..80.0),
        );
        if retro_angle(p.0, p.1, p.2) >= 5.0 {
            interior.push(p);
        }
    }
    vec![
        Region {
            name: "retro hole",
            points: retro,
        },
        Region {
            name: "grazing",
            points: grazing,
        },
        Region {
            name: "RL 30 m",
            points: vec![(88.76, 0.0, 87.71)],
        },
        Region {
            name: "interior",
            points: interior,
        },
    ]
}

/// The `q`-quantile of `v` by nearest rank ([`gonio::quantile`]).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let rank = gonio::quantile::nearest_rank(v.len(), q);
    gonio::quantile::values_at_ranks(v, &[rank])[0]
}

/// Relative errors |table − truth| / truth of `tables` at region `r`'s points, pooled.
pub fn errors<'a>(
    tables: impl IntoIterator<Item = &'a BrdfTable>,
    model: &Model,
    r: &Region,
) -> Vec<f64> {
    tables
        .into_iter()
        .flat_map(|table| {
            r.points.iter().map(|&(a, b, c)| {
                let truth = model.q(a, b, c);
                (table.lookup(a, b, c) - truth).abs() / truth
            })
        })
        .collect()
}

/// A region's headline figure (docs/accuracy.md): the median of its errors, for grazing the
/// 95th percentile.
pub fn headline(region: &str, errors: &[f64]) -> f64 {
    quantile(errors, if region == "grazing" { 0.95 } else { 0.5 })
}

/// Median and 95th percentile of each region's errors, as table cells, pooled over `tables`
/// (completions of the same material from independent noise draws). A region of one point
/// gives its error, or with several tables the median and the worst of them.
pub fn score(tables: &[BrdfTable], model: &Model, regions: &[Region]) -> Vec<String> {
    regions
        .iter()
        .map(|r| {
            let e = errors(tables, model, r);
            if e.len() == 1 {
                format!("{:.1} %", 100.0 * e[0])
            } else {
                let single = r.points.len() == 1;
                let top = if single { 1.0 } else { 0.95 };
                let (m, p) = (quantile(&e, 0.5), quantile(&e, top));
                format!("{:.1} / {:.1} %", 100.0 * m, 100.0 * p)
            }
        })
        .collect()
}

/// The table header cells of the regions, for `tables` completions per row.
pub fn heads(regions: &[Region], tables: usize) -> Vec<String> {
    regions
        .iter()
        .map(|r| match (r.points.len(), tables) {
            (1, 1) => r.name.to_string(),
            (1, _) => format!("{} median / worst", r.name),
            _ => format!("{} median / p95", r.name),
        })
        .collect()
}
