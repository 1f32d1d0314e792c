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

use gonio::angles::retro_angle;
use gonio::complete::{complete, GridSpec, Method, Options};
use gonio::raw::Sample;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;
use rand::{Rng, SeedableRng};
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

struct Region {
    name: &'static str,
    points: Vec<(f64, f64, f64)>,
}

fn regions(seed: u64) -> Vec<Region> {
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

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    // `cargo bench` passes --bench; a name filter is ignored.
    let regions = regions(2);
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
    ];
    let heads: Vec<String> = regions
        .iter()
        .map(|r| {
            if r.points.len() == 1 {
                r.name.to_string()
            } else {
                format!("{} median / p95", r.name)
            }
        })
        .collect();
    println!(
        "| material | method | grid | cells | time (ms) | {} |",
        heads.join(" | ")
    );
    println!("|---|---|---|---|---|{}", "---|".repeat(heads.len()));
    for material in ["asphalt", "marking", "marking-cusp"] {
        let model = Model::preset(material).unwrap();
        let samples = paper_samples(&model, 0.02, 1);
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
            let mut cells = Vec::new();
            for r in &regions {
                let mut e: Vec<f64> = r
                    .points
                    .iter()
                    .map(|&(a, b, c)| {
                        let truth = model.q(a, b, c);
                        (table.lookup(a, b, c) - truth).abs() / truth
                    })
                    .collect();
                if e.len() == 1 {
                    cells.push(format!("{:.1} %", 100.0 * e[0]));
                } else {
                    let (m, p) = (quantile(&mut e, 0.5), quantile(&mut e, 0.95));
                    cells.push(format!("{:.1} / {:.1} %", 100.0 * m, 100.0 * p));
                }
            }
            println!(
                "| {material} | {mname} | {gname} | {} | {:.1} | {} |",
                table.len(),
                best * 1e3,
                cells.join(" | ")
            );
        }
    }
}
