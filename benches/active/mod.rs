//! The closed-loop (`strategy = "active"`) part of the planner harness: active campaigns run
//! in-process (the same `gonio::active` rounds a run makes, the instrument replaced by the
//! model and its seeded noise, instrument time from the motion profile), against the one-shot
//! adaptive plan of the same hours and the paper's plan.
//!
//! `GONIO_SET=held-out|tuning` (default held-out) picks the surfaces; five noise draws pooled.
//! `GONIO_METHOD=smoothed` completes every row (the fixed plans, the rounds' assessments and the
//! active runs' tables) with the noise-aware method instead of the default.

use super::common::{self, errors, headline, quantile, Region};
use gonio::active::{self, Context, Stop, Targets, Uncertainties};
use gonio::complete::{complete, Method, Options};
use gonio::instrument::profile::MotionProfile;
use gonio::instrument::protocol::Limits;
use gonio::plan;
use gonio::raw::{PlanPoint, Sample};
use gonio::table::BrdfTable;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;

const DRAWS: u64 = 5;

/// The completion method of every row: `GONIO_METHOD` (default: the default method).
pub fn method() -> Method {
    match std::env::var("GONIO_METHOD") {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|e| panic!("GONIO_METHOD={v}: {e}")),
        Err(_) => Method::default(),
    }
}

/// [`Options`] of [`method`] on the default grid.
fn options() -> Options {
    Options {
        method: method(),
        ..Options::default()
    }
}

/// One simulated active campaign.
pub struct Outcome {
    pub table: BrdfTable,
    pub u: BrdfTable,
    pub points: usize,
    pub hours: f64,
    pub rounds: usize,
    pub stop: Stop,
    /// The targeted uncertainties after the last round.
    pub last: Uncertainties,
    /// Worst ratio of a round's compute (assessment and choice) to the instrument time it
    /// scheduled.
    pub compute_share: f64,
}

/// Runs an active campaign of `hours` on `model` (noise `noise`, draw `seed`).
pub fn run(model: &Model, noise: f64, seed: u64, hours: f64, targets: &Targets) -> Outcome {
    let limits = Limits::LAB;
    let motors = MotionProfile::default();
    let ctx = Context {
        limits: &limits,
        motors: &motors,
        integration: 1.0,
    };
    let mut batch = active::seed(&limits, hours, &motors, 1.0);
    let mut samples: Vec<Sample> = Vec::new();
    let mut planned: Vec<PlanPoint> = Vec::new();
    // The run's own round state machine (`ActiveState::close_round`), with the simulator's
    // model measuring instead of an instrument: what is benchmarked is what runs.
    let mut state = active::ActiveState {
        hours,
        targets: *targets,
        round: 1,
        planned_secs: plan::instrument_time(&batch, &motors, 1.0),
        rounds: Vec::new(),
        stop: None,
    };
    let mut compute_share: f64 = 0.0;
    let stop = loop {
        samples.extend(common::measure(
            &batch,
            model,
            noise,
            seed * 1000 + state.round as u64,
        ));
        planned.extend(&batch);
        let decision = state
            .close_round(
                &ctx,
                method(),
                &samples,
                &planned,
                0.0,
                samples.len(),
                planned.len(),
            )
            .unwrap();
        match decision {
            Ok(next) => {
                let secs = plan::instrument_time(&next, &motors, 1.0);
                let compute = state.latest().expect("recorded").compute_secs;
                compute_share = compute_share.max(compute / secs);
                state.begin_round(secs);
                batch = next;
            }
            Err(stop) => {
                state.stop_with(stop);
                break stop;
            }
        }
    };
    let (rounds, spent, last) = (state.round, state.planned_secs, state.latest().unwrap().u);
    let done = complete(&tabulate(&samples), &options()).unwrap();
    Outcome {
        table: done.table,
        u: done.u.unwrap(),
        points: samples.len(),
        hours: spent / 3600.0,
        rounds,
        stop,
        last,
        compute_share,
    }
}

/// Prints the active-campaign tables.
pub fn tables(noise: f64) {
    let regions = common::regions(2);
    let set = std::env::var("GONIO_SET").unwrap_or_else(|_| "held-out".into());
    let names: &[&str] = if set == "tuning" {
        Model::TUNING
    } else {
        Model::HELD_OUT
    };
    let hours = 1.0;
    let motors = MotionProfile::default();
    let one_shot = plan::make(
        plan::Strategy::Adaptive,
        &Limits::LAB,
        plan::Budget::Hours(hours),
        &motors,
        1.0,
    );
    let paper = plan::order(&plan::paper_grid(&Limits::LAB), &motors, 1.0);
    println!(
        "\n### Active campaigns, {set} surfaces, {hours} h, {} % noise, {DRAWS} draws pooled, method {}\n",
        100.0 * noise,
        method()
    );
    println!(
        "| surface | plan | points | hours | rounds | {} |",
        common::heads(&regions, DRAWS as usize).join(" | ")
    );
    println!("|---|---|---|---|---|{}", "---|".repeat(regions.len()));
    let labels = ["paper plan", "adaptive 1 h", "active 1 h"];
    let mut worst = vec![vec![0.0f64; regions.len()]; labels.len()];
    let mut compute_share: f64 = 0.0;
    for name in names {
        let model = Model::preset(name).unwrap();
        let fixed = |points: &[PlanPoint]| -> Vec<BrdfTable> {
            (1..=DRAWS)
                .map(|seed| {
                    complete(
                        &tabulate(&common::measure(points, &model, noise, seed)),
                        &options(),
                    )
                    .unwrap()
                    .table
                })
                .collect()
        };
        let runs: Vec<Outcome> = (1..=DRAWS)
            .map(|seed| run(&model, noise, seed, hours, &Targets::default()))
            .collect();
        compute_share = runs
            .iter()
            .map(|o| o.compute_share)
            .fold(compute_share, f64::max);
        let rows: [(Vec<BrdfTable>, usize, f64, String); 3] = [
            (
                fixed(&paper),
                paper.len(),
                plan::instrument_time(&paper, &motors, 1.0) / 3600.0,
                "1".into(),
            ),
            (
                fixed(&one_shot),
                one_shot.len(),
                plan::instrument_time(&one_shot, &motors, 1.0) / 3600.0,
                "1".into(),
            ),
            (
                runs.iter().map(|o| o.table.clone()).collect(),
                runs.iter().map(|o| o.points).sum::<usize>() / runs.len(),
                runs.iter().map(|o| o.hours).sum::<f64>() / runs.len() as f64,
                format!(
                    "{}–{}",
                    runs.iter().map(|o| o.rounds).min().unwrap(),
                    runs.iter().map(|o| o.rounds).max().unwrap()
                ),
            ),
        ];
        for (l, (tables, points, h, rounds)) in rows.iter().enumerate() {
            let refs: Vec<&BrdfTable> = tables.iter().collect();
            let cells: Vec<String> = regions
                .iter()
                .enumerate()
                .map(|(r, region)| {
                    let e = errors(refs.iter().copied(), &model, region);
                    worst[l][r] = worst[l][r].max(headline(region.name, &e));
                    let top = if region.points.len() == 1 { 1.0 } else { 0.95 };
                    format!(
                        "{:.1} / {:.1} %",
                        100.0 * quantile(&e, 0.5),
                        100.0 * quantile(&e, top)
                    )
                })
                .collect();
            println!(
                "| {name} | {} | {points} | {h:.2} | {rounds} | {} |",
                labels[l],
                cells.join(" | ")
            );
        }
    }
    println!("\nWorst surface (grazing: p95; others: median):\n");
    println!(
        "| plan | {} |",
        regions
            .iter()
            .map(|r| r.name)
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|{}", "---|".repeat(regions.len()));
    for (l, label) in labels.iter().enumerate() {
        println!(
            "| {label} | {} |",
            worst[l]
                .iter()
                .map(|v| format!("{:.1} %", 100.0 * v))
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
    println!(
        "\nWorst round: compute {:.3} % of the instrument time it scheduled.",
        100.0 * compute_share
    );
    if std::env::var("GONIO_TARGETED").map_or(true, |v| v != "0") {
        targeted(names, noise, &regions);
    }
}

/// With stopping targets (RL 30 m and the retro hole to 5 %): when each run stops, how its
/// targeted quantities compare with the one-shot adaptive plan of the hours it used, and
/// whether its stated uncertainty covers their true error.
fn targeted(names: &[&str], noise: f64, regions: &[Region]) {
    let targets = Targets {
        rl30m: Some(0.05),
        retro: Some(0.05),
        ..Default::default()
    };
    let hours = 1.0;
    let motors = MotionProfile::default();
    println!(
        "\n### Targets RL 30 m and retro hole ≤ 5 % within {hours} h ({DRAWS} draws pooled)\n"
    );
    println!("| surface | hours used | stops | stated u RL / retro (last round) | RL error: active / one-shot of the same hours | retro median: active / one-shot | covered: RL / retro points |");
    println!("|---|---|---|---|---|---|---|");
    let (rl_region, retro_region) = (&regions[2], &regions[0]);
    let (mut rl_in, mut rl_n, mut re_in, mut re_n) = (0, 0, 0, 0);
    for name in names {
        let model = Model::preset(name).unwrap();
        let runs: Vec<Outcome> = (1..=DRAWS)
            .map(|seed| run(&model, noise, seed, hours, &targets))
            .collect();
        let one_shots: Vec<BrdfTable> = runs
            .iter()
            .zip(1..)
            .map(|(o, seed)| {
                let p = plan::make(
                    plan::Strategy::Adaptive,
                    &Limits::LAB,
                    plan::Budget::Hours(o.hours),
                    &motors,
                    1.0,
                );
                complete(
                    &tabulate(&common::measure(&p, &model, noise, seed)),
                    &options(),
                )
                .unwrap()
                .table
            })
            .collect();
        let covered = |t: &BrdfTable, u: &BrdfTable, r: &Region| {
            let mut inside = 0;
            for &(a, b, c) in &r.points {
                let (got, truth) = (t.lookup(a, b, c), model.q(a, b, c));
                if (got.ln() - truth.ln()).abs() <= u.lookup(a, b, c) {
                    inside += 1;
                }
            }
            (inside, r.points.len())
        };
        let (mut ri, mut rn, mut ei, mut en) = (0, 0, 0, 0);
        for o in &runs {
            let (i, n) = covered(&o.table, &o.u, rl_region);
            (ri, rn) = (ri + i, rn + n);
            let (i, n) = covered(&o.table, &o.u, retro_region);
            (ei, en) = (ei + i, en + n);
        }
        (rl_in, rl_n, re_in, re_n) = (rl_in + ri, rl_n + rn, re_in + ei, re_n + en);
        let act: Vec<&BrdfTable> = runs.iter().map(|o| &o.table).collect();
        let one: Vec<&BrdfTable> = one_shots.iter().collect();
        let med =
            |t: &[&BrdfTable], r: &Region| quantile(&errors(t.iter().copied(), &model, r), 0.5);
        let mut stops: Vec<String> = runs.iter().map(|o| format!("{:?}", o.stop)).collect();
        stops.dedup();
        println!(
            "| {name} | {} | {} | {} | {:.1} / {:.1} % | {:.1} / {:.1} % | {ri}/{rn}, {:.0} % |",
            runs.iter()
                .map(|o| format!("{:.2}", o.hours))
                .collect::<Vec<_>>()
                .join(", "),
            stops.join(", "),
            runs.iter()
                .map(|o| format!("{:.0}/{:.0} %", 100.0 * o.last.rl30m, 100.0 * o.last.retro))
                .collect::<Vec<_>>()
                .join(", "),
            100.0 * med(&act, rl_region),
            100.0 * med(&one, rl_region),
            100.0 * med(&act, retro_region),
            100.0 * med(&one, retro_region),
            100.0 * ei as f64 / en.max(1) as f64
        );
    }
    println!(
        "\nPooled coverage of ±u: RL 30 m {rl_in}/{rl_n} ({:.0} %), retro hole {:.0} % of {re_n} points.",
        100.0 * rl_in as f64 / rl_n.max(1) as f64,
        100.0 * re_in as f64 / re_n.max(1) as f64
    );
}
