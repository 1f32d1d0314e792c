//! Error versus instrument time of measurement plans: for each simulator material, the paper's
//! plan against adaptive plans of 25, 40, 60 and 100 % of its point count, each "measured" with
//! the simulator's model and noise (2 %, seeded; `GONIO_NOISE=0.005` for another level),
//! completed with the default method and grid, scored on the held-out regions of the accuracy
//! harness. `cargo bench --bench planner`. First the closed-loop campaigns (benches/active:
//! `strategy = "active"` against the one-shot plan of the same hours, on the held-out zoo).
//!
//! Every plan is measured with `NOISE_DRAWS` independent noise draws and the errors pooled: a
//! single draw moves the retro-hole and RL 30 m errors of the markings by several times (the
//! paper plan's RL 30 m on the marking read 38 % to 395 % over five draws), which would decide
//! a comparison by luck.

#[path = "common/mod.rs"]
mod common;

#[path = "active/mod.rs"]
mod active;

use gonio::complete::{complete, Method, Options};
use gonio::instrument::profile::MotionProfile;
use gonio::instrument::protocol::Limits;
use gonio::plan;
use gonio::raw::PlanPoint;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Independent noise draws per plan (seeds 1 …).
const NOISE_DRAWS: u64 = 5;

/// Instrument time of ordered, nested-loop and random orders against the lower bound.
fn ordering_table(motors: &MotionProfile) {
    use rand::seq::SliceRandom;
    println!("\n| plan | points | ordered (s) | nested loops (s) | random (s) | lower bound (s) | ordered / bound |");
    println!("|---|---|---|---|---|---|---|");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let plans: Vec<(String, Vec<PlanPoint>)> = vec![
        ("paper".into(), plan::paper_grid(&Limits::LAB)),
        ("adaptive 1500".into(), plan::adaptive(&Limits::LAB, 1500)),
        (
            "scene rtable".into(),
            plan::for_scene(gonio::scene::Preset::RTable, &Limits::LAB).0,
        ),
        (
            "scene rl30m".into(),
            plan::for_scene(gonio::scene::Preset::Rl30m, &Limits::LAB).0,
        ),
    ];
    for (name, points) in plans {
        let ordered = plan::order(&points, motors, 1.0);
        let mut nested = points.clone();
        nested.sort_by(|a, b| {
            a.ti.total_cmp(&b.ti)
                .then(a.phr.total_cmp(&b.phr))
                .then(a.tr.total_cmp(&b.tr))
        });
        let mut random = points.clone();
        random.shuffle(&mut rng);
        let t = |p: &[PlanPoint]| plan::instrument_time(p, motors, 1.0);
        let bound = plan::lower_bound(&ordered, motors, 1.0);
        println!(
            "| {name} | {} | {:.0} | {:.0} | {:.0} | {bound:.0} | {:.2} |",
            points.len(),
            t(&ordered),
            t(&nested),
            t(&random),
            t(&ordered) / bound
        );
    }
}

fn main() {
    let regions = common::regions(2);
    let motors = MotionProfile::default();
    let paper = plan::paper_grid(&Limits::LAB);
    // Relative noise of the synthetic measurements: GONIO_NOISE (default 0.02, the simulator's).
    let noise: f64 = match std::env::var("GONIO_NOISE") {
        Ok(v) => match v.parse::<f64>() {
            Ok(n) if n.is_finite() && n >= 0.0 => n,
            _ => {
                eprintln!("GONIO_NOISE={v}: not a non-negative number");
                std::process::exit(2);
            }
        },
        Err(_) => 0.02,
    };
    println!("noise {:.1} %, {NOISE_DRAWS} draws per plan", 100.0 * noise);
    // GONIO_PART=active: only the closed-loop tables; =plans: only the fixed plans'.
    let part = std::env::var("GONIO_PART").unwrap_or_default();
    if part != "plans" {
        active::tables(noise);
    }
    if part == "active" {
        return;
    }
    // The default method on every budget; then `--method smoothed` (noise averaged, the table
    // no longer through the measurements) on the budgets the target compares.
    let runs: [(&str, Method, &[usize]); 2] = [
        ("hemisphere", Method::Hemisphere, &[25, 40, 60, 100]),
        ("smoothed", Method::Smoothed, &[40, 60]),
    ];
    for (label, method, budgets) in runs {
        println!("\n`--method {label}`:\n");
        println!(
            "| material | plan | points | instrument time (h) | {} |",
            common::heads(&regions, NOISE_DRAWS as usize).join(" | ")
        );
        println!("|---|---|---|---|{}", "---|".repeat(regions.len()));
        for material in ["asphalt", "marking", "marking-cusp"] {
            let model = Model::preset(material).unwrap();
            let mut plans: Vec<(String, Vec<PlanPoint>)> = vec![("paper".into(), paper.clone())];
            for pct in budgets {
                plans.push((
                    format!("adaptive {pct} %"),
                    plan::adaptive(&Limits::LAB, paper.len() * pct / 100),
                ));
            }
            for (name, points) in plans {
                let ordered = plan::order(&points, &motors, 1.0);
                let hours = plan::instrument_time(&ordered, &motors, 1.0) / 3600.0;
                let opts = Options {
                    method,
                    ..Options::default()
                };
                let tables: Vec<_> = (1..=NOISE_DRAWS)
                    .map(|seed| {
                        complete(
                            &tabulate(&common::measure(&ordered, &model, noise, seed)),
                            &opts,
                        )
                        .unwrap()
                        .table
                    })
                    .collect();
                println!(
                    "| {material} | {name} | {} | {hours:.2} | {} |",
                    points.len(),
                    common::score(&tables, &model, &regions).join(" | ")
                );
            }
        }
    }
    ordering_table(&motors);
}
