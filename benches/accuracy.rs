//! Accuracy versus time: method × grid × material → completion time and relative error on
//! held-out angles, looked up in the completed table by trilinear interpolation as lighting
//! software would. `cargo bench --bench accuracy` prints the table of docs/accuracy.md.
//!
//! Data: the simulator's models sampled like the paper (θi 0..80 step 10; θr 0..85 step 5 plus
//! 88, 89; φr 0..180 step 10 plus 2, 5), the 2.5° retro cone removed, 2 % multiplicative noise
//! (seeded). Regions of held-out angles:
//! - retro hole: within 2.5° of retroreflection, θi 5..80;
//! - grazing: θi 85..90, any φr, θr 0..89;
//! - RL 30 m: the road-marking geometry θi 88.76°, θr 87.71°, φr 0;
//! - interior: θi, θr ≤ 80, at least 5° from retroreflection.

use std::time::Instant;

#[path = "common/mod.rs"]
mod common;

use gonio::angles::retro_angle;
use gonio::complete::{complete, GridSpec, Method, Options};
use gonio::raw::Sample;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn paper_samples(m: &Model, noise: f64, seed: u64) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut v = Vec::new();
    for ti in (0..=8).map(|i| 10.0 * i as f64) {
        for phr in [0.0, 2.0, 5.0]
            .into_iter()
            .chain((1..=18).map(|i| 10.0 * i as f64))
        {
            for tr in (0..=17).map(|i| 5.0 * i as f64).chain([88.0, 89.0]) {
                if retro_angle(ti, phr, tr) < 2.5 {
                    continue;
                }
                let z: f64 = StandardNormal.sample(&mut rng);
                v.push(Sample {
                    ti,
                    phr,
                    tr,
                    q: m.q(ti, phr, tr) * (1.0 + noise * z).max(0.0),
                });
            }
        }
    }
    v
}

fn main() {
    // `cargo bench` passes --bench; a name filter is ignored.
    let regions = common::regions(2);
    let cases = [
        ("paper", Method::Paper, "measured", GridSpec::Measured),
        (
            "hemisphere",
            Method::Hemisphere,
            "measured",
            GridSpec::Measured,
        ),
        (
            "hemisphere",
            Method::Hemisphere,
            "adaptive",
            GridSpec::Adaptive,
        ),
        (
            "hemisphere",
            Method::Hemisphere,
            "1°",
            GridSpec::Uniform(1.0),
        ),
        ("smoothed", Method::Smoothed, "measured", GridSpec::Measured),
        ("smoothed", Method::Smoothed, "adaptive", GridSpec::Adaptive),
    ];
    let heads = common::heads(&regions, 1);
    println!(
        "| material | method | grid | cells | time (ms) | {} |",
        heads.join(" | ")
    );
    println!("|---|---|---|---|---|{}", "---|".repeat(heads.len()));
    for material in ["asphalt", "marking", "marking-cusp"] {
        let model = Model::preset(material).unwrap();
        let seed: u64 = std::env::var("GONIO_NOISE_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(1);
        let samples = paper_samples(&model, 0.02, seed);
        for (mname, method, gname, grid) in &cases {
            let opts = Options {
                method: *method,
                grid: grid.clone(),
            };
            let tab = tabulate(&samples);
            let mut best = f64::INFINITY;
            let mut table = None;
            for _ in 0..3 {
                let t = Instant::now();
                let c = complete(&tab, &opts).unwrap();
                best = best.min(t.elapsed().as_secs_f64());
                table = Some(c.table);
            }
            let table = table.unwrap();
            let cells = common::score(std::slice::from_ref(&table), &model, &regions);
            println!(
                "| {material} | {mname} | {gname} | {} | {:.1} | {} |",
                table.len(),
                best * 1e3,
                cells.join(" | ")
            );
        }
    }
}
