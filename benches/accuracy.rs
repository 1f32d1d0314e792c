//! Accuracy of the completion on surfaces it was not built on, and whether its stated
//! uncertainty holds. `cargo bench --bench accuracy` prints the tables of docs/accuracy.md.
//!
//! Discipline: the simulator's zoo is split (`Model::TUNING`, `Model::HELD_OUT`, and the fresh
//! held-out `Model::FRESH`). Methods and their constants (the uncertainty's calibration
//! included) may be tuned on the tuning set only; the headline numbers are the held-out sets',
//! which no choice was made on.
//!
//! Data: each surface "measured" (its model, 2 % multiplicative noise) on the paper's plan
//! (θi 0…80 step 10; θr 0…85 step 5 plus 88, 89; φr 0…180 step 10 plus 2, 5; the 2.5° retro
//! cone removed) and on the adaptive plan of 40 % of its points, each with five noise draws
//! (seeds 1–5) whose errors are pooled. Each completed with `--method paper` and the default.
//! Regions of held-out angles (benches/common): retro hole, grazing, RL 30 m, interior.
//! Errors |table − truth| / truth, the table read by trilinear interpolation as lighting
//! software reads it. Coverage: the share of held-out points whose true ln q lies within ±u of
//! the table's (u read from the uncertainty table the same way; 68 % is ideal).
//!
//! Road numbers (benches/common/road.rs): after each set's summary, per surface × plan and for
//! the paper's method and the default, what users take away — the CIE r-table read from the
//! completed table by trilinear lookup against the model's own (median, p95 and max relative
//! error over the cells with true r·10⁴ ≥ 1, pooled over the draws), Q0, S1 and RL 30 m
//! (relative error: median over the draws and the worst draw), and the coverage of the default
//! method's stated ±u for each (the share of draws whose truth lies within it, in ln); then the
//! worst surface per plan × method, coverage pooled.
//!
//! Environment: `GONIO_SET=tuning|held-out|fresh|blind|all` (default all = held-out and
//! tuning; the fresh and the blind sets — `Model::FRESH` and `Model::BLIND`, each written by a
//! helper and not read by the method's developer before it was scored — only when asked for
//! by name), `GONIO_DENSE=1` adds the dense plan (θi every 2.5°, θr every
//! 1°, φr every 2.5°: ~230 k points, one draw) on the tuning, the fresh or else the held-out
//! set, `GONIO_TIMING=1` the method × grid timing table on the tuning materials, `GONIO_WORST=1`
//! the six worst r-table cells of each surface × plan × method and Q0's error split into its
//! parts from γ ≤ 80° and beyond (on stderr), `GONIO_ONLY=a,b` only the surfaces named,
//! `GONIO_DRYRUN=1` (alone) the shipped dry run's plan over 20 noise draws with its Q0, S1 and
//! RL against their stated u.

use std::time::Instant;

#[path = "common/mod.rs"]
mod common;

use common::road::{RoadScore, RoadSummary, RoadTruth};
use common::{quantile, Region};
use gonio::angles::retro_angle;
use gonio::complete::{complete, GridSpec, Method, Options};
use gonio::instrument::protocol::Limits;
use gonio::plan;
use gonio::raw::PlanPoint;
use gonio::road::Indicators;
use gonio::table::BrdfTable;
use gonio::tabulate::tabulate;
use gonio_sim::models::Model;

/// Noise draws per plan (seeds 1 …).
const DRAWS: u64 = 5;
const NOISE: f64 = 0.02;

/// Errors and coverage of one region over several completions.
struct RegionScore {
    errors: Vec<f64>,
    /// The stated u at each point (relative, e^u − 1), for methods that state one.
    stated: Vec<f64>,
    covered: Option<(usize, usize)>,
}

impl RegionScore {
    fn of(done: &[(BrdfTable, Option<BrdfTable>)], model: &Model, r: &Region) -> RegionScore {
        let mut errors = Vec::new();
        let mut stated = Vec::new();
        let (mut inside, mut total) = (0, 0);
        for (t, u) in done {
            for &(a, b, c) in &r.points {
                let truth = model.q(a, b, c);
                let got = t.lookup(a, b, c);
                errors.push((got - truth).abs() / truth);
                if let Some(u) = u {
                    total += 1;
                    let u = u.lookup(a, b, c);
                    stated.push(u.exp_m1());
                    if got > 0.0 && (got.ln() - truth.ln()).abs() <= u {
                        inside += 1;
                    }
                }
            }
        }
        RegionScore {
            errors,
            stated,
            covered: (total > 0).then_some((inside, total)),
        }
    }

    /// The headline figure: the median, or for grazing the 95th percentile.
    fn headline(&self, region: &str) -> f64 {
        common::headline(region, &self.errors)
    }

    /// "median / p95", or "median / worst" for a region of one point per draw.
    fn cell(&self) -> String {
        let top = if self.errors.len() <= DRAWS as usize {
            1.0
        } else {
            0.95
        };
        format!(
            "{:.1} / {:.1} %",
            100.0 * quantile(&self.errors, 0.5),
            100.0 * quantile(&self.errors, top)
        )
    }
}

/// One surface × plan × method: its completions over the draws.
fn completions(
    model: &Model,
    points: &[PlanPoint],
    method: Method,
) -> (Vec<(BrdfTable, Option<BrdfTable>)>, f64) {
    let opts = Options {
        method,
        grid: GridSpec::Default,
    };
    let mut secs = 0.0;
    let done = (1..=DRAWS)
        .map(|seed| {
            let tab = tabulate(&common::measure(points, model, NOISE, seed));
            let t = Instant::now();
            let c = complete(&tab, &opts).unwrap();
            secs += t.elapsed().as_secs_f64();
            (c.table, c.u)
        })
        .collect();
    (done, secs / DRAWS as f64)
}

/// The per-surface table of a set, and its pooled summary.
fn zoo_table(set: &str, names: &[&str], regions: &[Region]) {
    let paper = plan::paper_grid(&Limits::LAB);
    let plans: Vec<(&str, Vec<PlanPoint>)> = vec![
        ("paper", paper.clone()),
        (
            "adaptive 40 %",
            plan::adaptive(&Limits::LAB, paper.len() * 40 / 100),
        ),
    ];
    // The excess and coverage rows of the summary compare the default (index 1) with the
    // paper's method (index 0); `smoothed` is the noise-aware variant of the default.
    let methods = [
        ("paper", Method::Paper),
        ("default", Method::Hemisphere),
        ("smoothed", Method::Smoothed),
    ];
    println!("\n### {set} surfaces ({} draws pooled, 2 % noise)\n", DRAWS);
    let heads: Vec<String> = regions
        .iter()
        .map(|r| {
            if r.points.len() == 1 {
                format!("{} median / worst", r.name)
            } else {
                format!("{} median / p95", r.name)
            }
        })
        .collect();
    println!(
        "| surface | plan | method | ms | {} | coverage % (median u %): retro / grazing / RL / interior |",
        heads.join(" | ")
    );
    println!("|---|---|---|---|{}---|", "---|".repeat(regions.len()));
    // Per plan × method: the worst surface's headline figure per region; per plan, the worst
    // excess of the default over the paper's method; pooled coverage counts.
    let mut worst = vec![vec![vec![0.0f64; regions.len()]; methods.len()]; plans.len()];
    let mut excess = vec![vec![f64::NEG_INFINITY; regions.len()]; plans.len()];
    let mut pooled = vec![vec![(0usize, 0usize); regions.len()]; plans.len()];
    // The road numbers of the paper's method and the default, from the same completions,
    // printed after the summary.
    let mut road_rows = Vec::new();
    let mut road_summary: Vec<Vec<RoadSummary>> = plans
        .iter()
        .map(|_| methods.iter().map(|_| RoadSummary::default()).collect())
        .collect();
    // GONIO_ONLY=a,b: only these surfaces of the set (a diagnosis, not a table to publish).
    let only = std::env::var("GONIO_ONLY").ok();
    let names = names
        .iter()
        .filter(|n| only.as_ref().is_none_or(|o| o.split(',').any(|x| x == **n)));
    for name in names {
        let model = Model::preset(name).unwrap();
        let truth = RoadTruth::of(&model);
        for (p, (pname, points)) in plans.iter().enumerate() {
            let mut headline = vec![vec![0.0; regions.len()]; methods.len()];
            for (m, (mname, method)) in methods.iter().enumerate() {
                let (done, secs) = completions(&model, points, *method);
                if matches!(method, Method::Paper | Method::Hemisphere) {
                    let road = RoadScore::of(&done, &truth);
                    road_summary[p][m].add(&road);
                    road_rows.push(format!(
                        "| {name} | {pname} | {mname} | {} |",
                        road.cells().join(" | ")
                    ));
                    if std::env::var("GONIO_WORST").is_ok_and(|v| v == "1") {
                        for c in &road.worst_cells {
                            eprintln!("worst r-table cell, {name}, {pname}, {mname}: {c}");
                        }
                        for c in &road.farthest_cells {
                            eprintln!("farthest r-table cell, {name}, {pname}, {mname}: {c}");
                        }
                        let split: Vec<String> = road
                            .q0_split
                            .iter()
                            .map(|(a, b)| format!("{:+.1} / {:+.1} %", 100.0 * a, 100.0 * b))
                            .collect();
                        eprintln!(
                            "Q0 error from γ ≤ 80° / beyond, per draw, {name}, {pname}, {mname}: {}",
                            split.join(", ")
                        );
                        let (a, n) = road.rtable_covered;
                        let (b, m) = road.rtable_covered_beyond;
                        eprintln!(
                            "r-table cells covered within γ ≤ 80° / beyond, {name}, {pname}, {mname}: {} of {} / {b} of {m}",
                            a - b,
                            n - m
                        );
                    }
                }
                let scores: Vec<RegionScore> = regions
                    .iter()
                    .map(|r| RegionScore::of(&done, &model, r))
                    .collect();
                let cov: Vec<String> = scores
                    .iter()
                    .zip(&mut pooled[p])
                    .map(|(s, pool)| match s.covered {
                        Some((i, t)) => {
                            if *method == Method::Hemisphere {
                                pool.0 += i;
                                pool.1 += t;
                            }
                            format!(
                                "{:.0} ({:.1})",
                                100.0 * i as f64 / t as f64,
                                100.0 * quantile(&s.stated, 0.5)
                            )
                        }
                        None => "–".into(),
                    })
                    .collect();
                for (r, s) in regions
                    .iter()
                    .zip(&scores)
                    .enumerate()
                    .map(|(i, x)| (i, x.1))
                {
                    headline[m][r] = s.headline(regions[r].name);
                    worst[p][m][r] = worst[p][m][r].max(headline[m][r]);
                }
                println!(
                    "| {name} | {pname} | {mname} | {:.1} | {} | {} |",
                    secs * 1e3,
                    scores
                        .iter()
                        .map(RegionScore::cell)
                        .collect::<Vec<_>>()
                        .join(" | "),
                    cov.join(" / ")
                );
            }
            for r in 0..regions.len() {
                excess[p][r] = excess[p][r].max(headline[1][r] - headline[0][r]);
            }
        }
    }
    println!("\nSummary of the {set} set (worst surface; grazing: p95, others: median):\n");
    println!(
        "| plan | method | {} |",
        regions
            .iter()
            .map(|r| r.name)
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|---|{}", "---|".repeat(regions.len()));
    for (p, (pname, _)) in plans.iter().enumerate() {
        for (m, (mname, _)) in methods.iter().enumerate() {
            println!(
                "| {pname} | {mname} | {} |",
                worst[p][m]
                    .iter()
                    .map(|v| format!("{:.1} %", 100.0 * v))
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
        println!(
            "| {pname} | default − paper, worst surface | {} |",
            excess[p]
                .iter()
                .map(|v| format!("{:+.1} pp", 100.0 * v))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        println!(
            "| {pname} | coverage of ±u, pooled | {} |",
            pooled[p]
                .iter()
                .map(|(i, t)| format!("{:.0} %", 100.0 * *i as f64 / (*t).max(1) as f64))
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
    road_table(set, &road_rows, &plans, &methods, &road_summary);
}

/// The road numbers of a set (benches/common/road.rs): per surface × plan × method, then the
/// worst surface per plan × method with the coverage pooled.
fn road_table(
    set: &str,
    rows: &[String],
    plans: &[(&str, Vec<PlanPoint>)],
    methods: &[(&str, Method)],
    summary: &[Vec<RoadSummary>],
) {
    println!(
        "\n### {set} surfaces: the road numbers ({DRAWS} draws, 2 % noise; r-table cells with true r·10⁴ ≥ {})\n",
        common::road::R_FLOOR
    );
    for line in common::road::head() {
        println!("{line}");
    }
    for row in rows {
        println!("{row}");
    }
    println!("\nSummary of the {set} set's road numbers (worst surface; coverage pooled):\n");
    println!(
        "| plan | method | r-table p95 | r-table γ ≤ 80° p95 | {} median | coverage of ±u: r-table cells / {} |",
        common::road::INDICATORS.join(" median | "),
        common::road::INDICATORS.join(" / ")
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (p, (pname, _)) in plans.iter().enumerate() {
        for (m, (mname, method)) in methods.iter().enumerate() {
            if matches!(method, Method::Paper | Method::Hemisphere) {
                println!(
                    "| {pname} | {mname} | {} |",
                    summary[p][m].cells().join(" | ")
                );
            }
        }
    }
}

/// The dense plan of the consistency check: θi every 2.5° (0…80), θr every 1° (0…89), φr
/// every 2.5°, outside the retro cone.
fn dense_plan() -> Vec<PlanPoint> {
    let mut v = Vec::new();
    for i in 0..=32 {
        let ti = 2.5 * i as f64;
        for j in 0..=72 {
            let phr = 2.5 * j as f64;
            for tr in 0..=89 {
                let tr = tr as f64;
                if retro_angle(ti, phr, tr) >= Limits::LAB.retro_min {
                    v.push(PlanPoint { ti, phr, tr });
                }
            }
        }
    }
    v
}

fn dense(names: &[&str], regions: &[Region]) {
    let points = dense_plan();
    println!(
        "\n### Dense plan ({} points, one draw, default method)\n",
        points.len()
    );
    println!(
        "| surface | completion (ms) | retro hole median / p95 | RL 30 m | coverage retro / RL |"
    );
    println!("|---|---|---|---|---|");
    for name in names {
        let model = Model::preset(name).unwrap();
        let tab = tabulate(&common::measure(&points, &model, NOISE, 1));
        let t = Instant::now();
        let c = complete(&tab, &Options::default()).unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let done = [(c.table, c.u)];
        let retro = RegionScore::of(&done, &model, &regions[0]);
        let rl = RegionScore::of(&done, &model, &regions[2]);
        let cov = |s: &RegionScore| {
            s.covered.map_or("–".into(), |(i, t)| {
                format!("{:.0} %", 100.0 * i as f64 / t as f64)
            })
        };
        println!(
            "| {name} | {ms:.0} | {} | {:.1} % | {} / {} |",
            retro.cell(),
            100.0 * rl.errors[0],
            cov(&retro),
            cov(&rl)
        );
    }
}

/// Method × grid timing and error on the tuning materials, one draw (seed 1).
fn timing(regions: &[Region]) {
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
    println!("\n### Method × grid (seed 1, best of three)\n");
    println!(
        "| material | method | grid | cells | time (ms) | {} |",
        common::heads(regions, 1).join(" | ")
    );
    println!("|---|---|---|---|---|{}", "---|".repeat(regions.len()));
    let paper = plan::paper_grid(&Limits::LAB);
    for material in ["asphalt", "marking", "marking-cusp"] {
        let model = Model::preset(material).unwrap();
        let tab = tabulate(&common::measure(&paper, &model, NOISE, 1));
        for (mname, method, gname, grid) in &cases {
            let opts = Options {
                method: *method,
                grid: grid.clone(),
            };
            let mut best = f64::INFINITY;
            let mut table = None;
            for _ in 0..3 {
                let t = Instant::now();
                let c = complete(&tab, &opts).unwrap();
                best = best.min(t.elapsed().as_secs_f64());
                table = Some(c.table);
            }
            let table = table.unwrap();
            println!(
                "| {material} | {mname} | {gname} | {} | {:.1} | {} |",
                table.len(),
                best * 1e3,
                common::score(std::slice::from_ref(&table), &model, regions).join(" | ")
            );
        }
    }
}

/// Issue 30: the held-out markings completed without and with a simulated RL 30 m reading
/// (`Model::retroreflectometer`, 5 % noise, its own seed per draw), paper plan and 40 % plan,
/// default method, five draws. Per surface × plan: RL 30 m (median error, worst |ln error| in
/// units of the stated u), the retro-grazing region (θi, θr ≥ 80°, within 5° of retro: median,
/// and with the reading the ratio to without), each other region's headline change, and the
/// coverage of ±u at RL and in the retro-grazing region.
fn readings(regions: &[Region]) {
    use gonio::complete::complete_with_readings;
    use gonio::readings::Reading;
    const READING_NOISE: f64 = 0.05;
    let mut rng_pts = Vec::new();
    {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(30);
        while rng_pts.len() < 400 {
            let ti: f64 = rng.gen_range(80.0..89.5);
            let tr: f64 = (ti + rng.gen_range(-5.0..5.0)).clamp(80.0, 89.5);
            let phr: f64 = rng.gen_range(0.0..20.0);
            if tr >= 80.0 && retro_angle(ti, phr, tr) < 5.0 {
                rng_pts.push((ti, phr, tr));
            }
        }
    }
    let rg = Region {
        name: "retro-grazing",
        points: rng_pts,
    };
    let paper = plan::paper_grid(&Limits::LAB);
    let plans: Vec<(&str, Vec<PlanPoint>)> = vec![
        ("paper", paper.clone()),
        (
            "adaptive 40 %",
            plan::adaptive(&Limits::LAB, paper.len() * 40 / 100),
        ),
    ];
    println!("\n### Held-out markings with a simulated RL 30 m reading ({DRAWS} draws, 2 % gonio noise, 5 % reading noise)\n");
    println!("| surface | plan | readings | RL 30 m median / worst | RL worst |ln err| / u | retro-grazing median / p95 | {} | coverage RL / retro-grazing |", regions.iter().filter(|r| r.name != "RL 30 m").map(|r| format!("{} (headline)", r.name)).collect::<Vec<_>>().join(" | "));
    println!(
        "|---|---|---|---|---|---|{}---|",
        "---|".repeat(regions.len() - 1)
    );
    let opts = Options::default();
    let names: &[&str] = if std::env::var("GONIO_SET").is_ok_and(|v| v == "tuning") {
        &[
            "marking",
            "marking-cusp",
            "marking-lorentz",
            "marking-narrowing",
        ]
    } else {
        &["marking-beads", "marking-double", "marking-worn"]
    };
    println!(
        "({} set)",
        if names.len() == 4 {
            "tuning"
        } else {
            "held-out"
        }
    );
    let mut parts = Vec::new();
    for &name in names {
        let model = Model::preset(name).unwrap();
        for (pname, points) in &plans {
            let mut rows: Vec<Vec<(BrdfTable, Option<BrdfTable>)>> = vec![Vec::new(), Vec::new()];
            for seed in 1..=DRAWS {
                let tab = tabulate(&common::measure(points, &model, NOISE, seed));
                let rl = model.retroreflectometer(READING_NOISE, 1000 + seed);
                for (w, rd) in [vec![], vec![Reading::rl30m(rl, READING_NOISE)]]
                    .iter()
                    .enumerate()
                {
                    let (c, _) = complete_with_readings(&tab, &opts, None, rd).unwrap();
                    rows[w].push((c.table, c.u));
                }
            }
            // The region's parts by what decides them (tests/it/readings.rs, `twins_…`).
            let mut medians = Vec::new();
            for part in 0..4 {
                let at: Vec<(f64, f64, f64)> = rg
                    .points
                    .iter()
                    .copied()
                    .filter(|&(a, b, c)| rg_part(a, b, c) == part)
                    .collect();
                let m = |w: usize| {
                    let r = Region {
                        name: "part",
                        points: at.clone(),
                    };
                    quantile(&RegionScore::of(&rows[w], &model, &r).errors, 0.5)
                };
                medians.push(format!(
                    "{:.1} → {:.1} % ({})",
                    100.0 * m(0),
                    100.0 * m(1),
                    at.len()
                ));
            }
            parts.push(format!("| {name} | {pname} | {} |", medians.join(" | ")));
            let mut base = Vec::new();
            for (w, done) in rows.iter().enumerate() {
                let rl = RegionScore::of(done, &model, &regions[2]);
                let rgs = RegionScore::of(done, &model, &rg);
                let truth = model.q(88.76, 0.0, 87.71);
                let worst_z = done
                    .iter()
                    .map(|(t, u)| {
                        let u = u.as_ref().unwrap().lookup(88.76, 0.0, 87.71);
                        (t.lookup(88.76, 0.0, 87.71) / truth).ln().abs() / u
                    })
                    .fold(0.0, f64::max);
                let others: Vec<f64> = regions
                    .iter()
                    .filter(|r| r.name != "RL 30 m")
                    .map(|r| RegionScore::of(done, &model, r).headline(r.name))
                    .collect();
                let cov =
                    |s: &RegionScore| s.covered.map_or(0.0, |(i, t)| 100.0 * i as f64 / t as f64);
                let rg_med = quantile(&rgs.errors, 0.5);
                let others_cell: Vec<String> = others
                    .iter()
                    .enumerate()
                    .map(|(i, v)| {
                        if w == 0 {
                            format!("{:.2} %", 100.0 * v)
                        } else {
                            let b: &Vec<f64> = &base;
                            format!("{:.2} % ({:+.2} pp)", 100.0 * v, 100.0 * (v - b[i + 1]))
                        }
                    })
                    .collect();
                let rg_cell = if w == 0 {
                    format!(
                        "{:.1} / {:.1} %",
                        100.0 * rg_med,
                        100.0 * quantile(&rgs.errors, 0.95)
                    )
                } else {
                    format!(
                        "{:.1} / {:.1} % (× {:.2})",
                        100.0 * rg_med,
                        100.0 * quantile(&rgs.errors, 0.95),
                        rg_med / base[0]
                    )
                };
                println!(
                    "| {name} | {pname} | {} | {} | {:.2} | {rg_cell} | {} | {:.0} / {:.0} % |",
                    if w == 0 { "none" } else { "RL 5 %" },
                    rl.cell(),
                    worst_z,
                    others_cell.join(" | "),
                    cov(&rl),
                    cov(&rgs)
                );
                if w == 0 {
                    base = std::iter::once(rg_med).chain(others).collect();
                }
            }
        }
    }
    println!("\nThe retro-grazing region by part, median error without → with the reading (points per draw):\n");
    println!("| surface | plan | measurable (α ≥ 2.5°, an angle ≤ 85°) | retro hole, an angle ≤ 85° | both > 85°, α < 2.4° (the reading's reach) | both > 85°, α ≥ 2.4° |");
    println!("|---|---|---|---|---|---|");
    for p in parts {
        println!("{p}");
    }
}

/// The part of the retro-grazing region a point is in: 0 what a plan can measure (outside the
/// 2.5° cone, an angle ≤ 85°), 1 the cone at an angle ≤ 85°, 2 both angles past every plan
/// and within the RL reading's reach on a 1° table (α_r 1.05° + aperture 0.33° + the step),
/// 3 both past every plan and beyond that reach.
fn rg_part(ti: f64, phr: f64, tr: f64) -> usize {
    let alpha = retro_angle(ti, phr, tr);
    match (ti.min(tr) > 85.0, alpha) {
        (false, a) if a >= 2.5 => 0,
        (false, _) => 1,
        (true, a) if a < 2.4 => 2,
        _ => 3,
    }
}

/// The shipped dry run's numbers over noise draws: its plan (`config/dry-run-plan.txt`, 440
/// points) on the simulator's asphalt at its 2 % noise, completed by the default, Q0, S1 and
/// RL 30 m against the model's own, and how often the stated ±u (k = 1) holds. One dry run is
/// one draw: within u about two times in three is what a calibrated u promises, so the target
/// "within u" is read over draws.
fn dry_run_draws() {
    const SEEDS: u64 = 20;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/dry-run-plan.txt");
    let points = gonio::raw::read_plan(std::path::Path::new(path)).unwrap();
    let model = Model::preset("asphalt").unwrap();
    let truth = Indicators::of(&|a, b, c| model.q(a, b, c));
    let want = [truth.q0, truth.s1, truth.rl];
    println!(
        "\n### The dry run's plan over {SEEDS} noise draws ({} points, asphalt, 2 % noise, default)\n",
        points.len()
    );
    println!("| draw | Q0 error (u) | S1 error (u) | RL 30 m error (u) |");
    println!("|---|---|---|---|");
    let mut covered = [0usize; 3];
    let mut within_2u = [0usize; 3];
    for seed in 1..=SEEDS {
        let tab = tabulate(&common::measure(&points, &model, NOISE, seed));
        let c = complete(&tab, &Options::default()).unwrap();
        let got = Indicators::of_table(&c.table);
        let u = Indicators::uncertainty_of(&c.table, c.u.as_ref().expect("the default states u"));
        let (g, us) = ([got.q0, got.s1, got.rl], [u.q0, u.s1, u.rl]);
        let mut cells = Vec::new();
        for k in 0..3 {
            let z = (g[k] / want[k]).ln().abs();
            covered[k] += usize::from(z <= us[k]);
            within_2u[k] += usize::from(z <= 2.0 * us[k]);
            cells.push(format!(
                "{:+.1} % ({:.1} %)",
                100.0 * (g[k] / want[k] - 1.0),
                100.0 * us[k].exp_m1()
            ));
        }
        println!("| {seed} | {} |", cells.join(" | "));
    }
    println!(
        "\nWithin ±u: Q0 {} / S1 {} / RL 30 m {} of {SEEDS} draws; within ±2u: {} / {} / {}.",
        covered[0], covered[1], covered[2], within_2u[0], within_2u[1], within_2u[2]
    );
}

/// `GONIO_PROBE=surface:plan:ti:tr` (plan `paper` or `40`): one slice of the first draw's
/// default completion along φr, beside the model's truth, the stated u and the plan's points
/// within 1° of it (a diagnosis of one region, not a table to publish).
fn probe(spec: &str) {
    const FORM: &str =
        "GONIO_PROBE=surface:plan:ti:tr, plan `paper` or `40`, e.g. aged-asphalt:40:80:89";
    let f: Vec<&str> = spec.split(':').collect();
    let [name, plan_name, ti, tr] = f[..] else {
        panic!("{FORM}, not {spec:?}");
    };
    let model = Model::preset(name).unwrap_or_else(|| panic!("{FORM}: no surface {name:?}"));
    let paper = plan::paper_grid(&Limits::LAB);
    let points = match plan_name {
        "paper" => paper.clone(),
        "40" => plan::adaptive(&Limits::LAB, paper.len() * 40 / 100),
        other => panic!("{FORM}: no plan {other:?}"),
    };
    let angle = |v: &str| -> f64 {
        v.parse()
            .unwrap_or_else(|_| panic!("{FORM}: {v:?} is no angle"))
    };
    let (ti, tr) = (angle(ti), angle(tr));
    let (done, _) = completions(&model, &points, Method::Hemisphere);
    let (t, u) = &done[0];
    println!("phr | truth | table | err % | u %");
    for k in 0..=60 {
        let phr = 120.0 + k as f64;
        let truth = model.q(ti, phr, tr);
        let got = t.lookup(ti, phr, tr);
        let uu = u
            .as_ref()
            .map_or(0.0, |u| u.lookup(ti, phr, tr).exp_m1() * 100.0);
        println!(
            "{phr} | {truth:.4} | {got:.4} | {:+.1} | {uu:.1}",
            (got / truth - 1.0) * 100.0
        );
    }
    println!("points within 1°:");
    for p in &points {
        let near = |a: f64, b: f64| (a - b).abs() <= 1.0;
        if (near(p.ti, ti) && near(p.tr, tr)) || (near(p.ti, tr) && near(p.tr, ti)) {
            println!(
                "  ({}, {}, {}) truth {:.4}",
                p.ti,
                p.phr,
                p.tr,
                model.q(p.ti, p.phr, p.tr)
            );
        }
    }
}

fn main() {
    // `cargo bench` passes --bench; a name filter is ignored.
    let regions = common::regions(2);
    let set = std::env::var("GONIO_SET").unwrap_or_else(|_| "all".into());
    let on = |k: &str| std::env::var(k).is_ok_and(|v| v == "1");
    if on("GONIO_READINGS") {
        readings(&regions);
        return;
    }
    if on("GONIO_DRYRUN") {
        dry_run_draws();
        return;
    }
    if let Ok(spec) = std::env::var("GONIO_PROBE") {
        probe(&spec);
        return;
    }
    if set == "all" || set == "held-out" {
        zoo_table("Held-out", Model::HELD_OUT, &regions);
    }
    if set == "all" || set == "tuning" {
        zoo_table("Tuning", Model::TUNING, &regions);
    }
    // Not in `all`: regenerating docs/accuracy.md does not print the fresh set before it is
    // scored.
    if set == "fresh" {
        zoo_table("Fresh", Model::FRESH, &regions);
    }
    if set == "blind" {
        zoo_table("Blind", Model::BLIND, &regions);
    }
    if on("GONIO_DENSE") {
        dense(
            match set.as_str() {
                "tuning" => Model::TUNING,
                "fresh" => Model::FRESH,
                "blind" => Model::BLIND,
                _ => Model::HELD_OUT,
            },
            &regions,
        );
    }
    if on("GONIO_TIMING") {
        timing(&regions);
    }
}
