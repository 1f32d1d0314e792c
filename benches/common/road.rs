//! The numbers users take away, scored: a completed table's CIE r-table, Q0, S1 and RL 30 m
//! against the same quantities computed from the model itself (`gonio::road`'s code on
//! `Model::q`, never on a table of the model), and whether the default method's stated ±u for
//! Q0, S1 and RL holds.
//!
//! Method: the table is read as lighting software reads it, by trilinear lookup
//! (`RTable::of(&|a, b, c| table.lookup(a, b, c))`); the r-table is compared cell by cell on the
//! CIE 29 × 20 grid, over the cells whose true r·10⁴ is at least 1 (smaller values are rounded
//! to 0 in the r-table files and their relative error means nothing); the indicators use the
//! quadratures of `gonio::road` on both sides, so the quadrature error (≈ 1e-5) cancels to first
//! order. Coverage: the share of draws whose true value lies within ±u of the table's in ln
//! (u from `Indicators::uncertainty_of`, a relative standard uncertainty, k = 1; ~68 % is
//! ideal). An unbounded u covers trivially and shows as `inf` in the median u. The r-table is
//! also scored within the paper plan's reach (γ ≤ 80°, [`REACH_TAN_GAMMA`]), and its cells'
//! coverage is the share of scored cells whose truth lies within the cell's own ±u.

use gonio::road::{Indicators, RTable, OBSERVER_TR};
use gonio::table::BrdfTable;
use gonio_sim::models::Model;

use super::quantile;

/// Cells of the r-table whose true r·10⁴ is below this are not scored.
pub const R_FLOOR: f64 = 1.0;

/// The r-table rows within the paper plan's reach: γ ≤ 80° (tan γ ≤ 5.5; 80° is 5.67). Past
/// it the paper plan decides nothing (`tests/it/rtable_join.rs`, the paper-plan twins).
pub const REACH_TAN_GAMMA: f64 = 5.5;

/// The model's own r-table and indicators.
pub struct RoadTruth {
    rtable: RTable,
    ind: Indicators,
    /// Q0's part from incidences within the paper plan's reach (γ ≤ 80°).
    q0_reach: f64,
}

/// Q0's part from γ ≤ 80° (the rest is from 80° to 85.24°, tan γ 12).
fn q0_within_reach(q: &impl Fn(f64, f64, f64) -> f64) -> f64 {
    gonio::road::q0(&|a, b, c| if a <= 80.0 { q(a, b, c) } else { 0.0 })
}

impl RoadTruth {
    /// From `model.q` directly.
    pub fn of(model: &Model) -> RoadTruth {
        let q = |a: f64, b: f64, c: f64| model.q(a, b, c);
        RoadTruth {
            rtable: RTable::of(&q),
            ind: Indicators::of(&q),
            q0_reach: q0_within_reach(&q),
        }
    }
}

/// The indicators scored, in table order.
pub const INDICATORS: [&str; 3] = ["Q0", "S1", "RL 30 m"];

fn of_three(i: &Indicators) -> [f64; 3] {
    [i.q0, i.s1, i.rl]
}

/// Road numbers of one surface × plan × method over its completions (one per noise draw).
pub struct RoadScore {
    /// Relative errors of the scored r-table cells, pooled over the draws.
    pub rtable: Vec<f64>,
    /// The same for the cells within the paper plan's reach (γ ≤ 80°).
    pub rtable_reach: Vec<f64>,
    /// Scored r-table cells whose truth lies within the stated ±u, and the cells.
    pub rtable_covered: (usize, usize),
    /// The same for the cells past γ = 80° alone.
    pub rtable_covered_beyond: (usize, usize),
    /// The worst r-table cells over the draws, worst first: [`WorstCell`].
    pub worst_cells: Vec<WorstCell>,
    /// The cells farthest off in r·10⁴ itself (what Q0 weighs), farthest first.
    pub farthest_cells: Vec<WorstCell>,
    /// Per draw, Q0's signed relative error split into its parts from γ ≤ 80° and beyond.
    pub q0_split: Vec<(f64, f64)>,
    /// Relative error of Q0, S1, RL, one per draw.
    pub indicators: [Vec<f64>; 3],
    /// Draws whose truth lies within the stated ±u, and the draws, per indicator; `None` for a
    /// method that states no u.
    pub covered: Option<[(usize, usize); 3]>,
    /// The stated u (relative, e^u − 1), per indicator, one per draw.
    pub stated: [Vec<f64>; 3],
}

impl RoadScore {
    /// Scores `done`, completions (table, optional u table) of the surface whose truth is `t`.
    pub fn of(done: &[(BrdfTable, Option<BrdfTable>)], t: &RoadTruth) -> RoadScore {
        let mut s = RoadScore {
            rtable: Vec::new(),
            rtable_reach: Vec::new(),
            rtable_covered: (0, 0),
            rtable_covered_beyond: (0, 0),
            worst_cells: Vec::new(),
            farthest_cells: Vec::new(),
            q0_split: Vec::new(),
            indicators: Default::default(),
            covered: None,
            stated: Default::default(),
        };
        let truth = of_three(&t.ind);
        let mut cov = [(0, 0); 3];
        let mut any_u = false;
        for (table, u) in done {
            let read = |a: f64, b: f64, c: f64| table.lookup(a, b, c);
            let got_r = RTable::of(&read);
            for ((want_row, got_row), &tg) in
                t.rtable.r.iter().zip(&got_r.r).zip(&t.rtable.tan_gamma)
            {
                for ((&want, &got), &beta) in want_row.iter().zip(got_row).zip(&t.rtable.beta) {
                    if want < R_FLOOR {
                        continue;
                    }
                    let e = (got - want).abs() / want;
                    s.rtable.push(e);
                    let u_cell = u
                        .as_ref()
                        .map(|u| u.lookup(tg.atan().to_degrees(), 180.0 - beta, OBSERVER_TR));
                    s.worst_cells.push(WorstCell {
                        beta,
                        tan_gamma: tg,
                        got,
                        want,
                        u: u_cell,
                    });
                    if tg <= REACH_TAN_GAMMA {
                        s.rtable_reach.push(e);
                    }
                    // u of ln q at the cell, read as `Indicators::uncertainty_of` reads it.
                    if let Some(cell_u) = u_cell {
                        let inside = got > 0.0 && (got / want).ln().abs() <= cell_u;
                        s.rtable_covered.1 += 1;
                        s.rtable_covered.0 += usize::from(inside);
                        if tg > REACH_TAN_GAMMA {
                            s.rtable_covered_beyond.1 += 1;
                            s.rtable_covered_beyond.0 += usize::from(inside);
                        }
                    }
                }
            }
            let got = of_three(&Indicators::of(&read));
            let reach = q0_within_reach(&read) - t.q0_reach;
            s.q0_split
                .push((reach / truth[0], (got[0] - truth[0] - reach) / truth[0]));
            for k in 0..3 {
                s.indicators[k].push((got[k] - truth[k]).abs() / truth[k]);
            }
            if let Some(u) = u {
                any_u = true;
                let u = Indicators::uncertainty_of(table, u);
                for (k, &uk) in [u.q0, u.s1, u.rl].iter().enumerate() {
                    cov[k].1 += 1;
                    if got[k] > 0.0 && (got[k] / truth[k]).ln().abs() <= uk {
                        cov[k].0 += 1;
                    }
                    s.stated[k].push(uk.exp_m1());
                }
            }
        }
        s.covered = any_u.then_some(cov);
        let far = |c: &WorstCell| (c.got - c.want).abs();
        let mut by_far: Vec<&WorstCell> = s.worst_cells.iter().collect();
        by_far.sort_by(|a, b| far(b).total_cmp(&far(a)));
        s.farthest_cells = by_far.into_iter().take(WORST_KEPT).copied().collect();
        let err = |c: &WorstCell| (c.got - c.want).abs() / c.want;
        s.worst_cells.sort_by(|a, b| err(b).total_cmp(&err(a)));
        s.worst_cells.truncate(WORST_KEPT);
        s
    }

    /// The row's cells: r-table median / p95 / max, each indicator's median / worst draw, the
    /// coverage of each (with the median stated u in brackets).
    pub fn cells(&self) -> Vec<String> {
        let pct = |v: f64| format!("{:.1}", 100.0 * v);
        let mut c = vec![if self.rtable.is_empty() {
            "–".to_string()
        } else {
            format!(
                "{} / {} / {} %",
                pct(quantile(&self.rtable, 0.5)),
                pct(quantile(&self.rtable, 0.95)),
                pct(quantile(&self.rtable, 1.0))
            )
        }];
        c.push(if self.rtable_reach.is_empty() {
            "–".to_string()
        } else {
            format!(
                "{} / {} %",
                pct(quantile(&self.rtable_reach, 0.95)),
                pct(quantile(&self.rtable_reach, 1.0))
            )
        });
        for e in &self.indicators {
            c.push(format!(
                "{} / {} %",
                pct(quantile(e, 0.5)),
                pct(quantile(e, 1.0))
            ));
        }
        c.push(match self.covered {
            None => "– / – / – / –".into(),
            Some(cov) => std::iter::once(format!(
                "{:.0}",
                100.0 * self.rtable_covered.0 as f64 / self.rtable_covered.1.max(1) as f64
            ))
            .chain(cov.iter().zip(&self.stated).map(|(&(i, n), u)| {
                format!(
                    "{:.0} ({})",
                    100.0 * i as f64 / n as f64,
                    pct(quantile(u, 0.5))
                )
            }))
            .collect::<Vec<_>>()
            .join(" / "),
        });
        c
    }
}

/// How many of the worst r-table cells a score keeps.
pub const WORST_KEPT: usize = 6;

/// One r-table cell of one draw: where, the table's r·10⁴ and the truth's, and the stated u
/// of ln q there (when the method states one).
#[derive(Clone, Copy)]
pub struct WorstCell {
    pub beta: f64,
    pub tan_gamma: f64,
    pub got: f64,
    pub want: f64,
    pub u: Option<f64>,
}

impl std::fmt::Display for WorstCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "β {} tan γ {} (θi {:.1}): {:.1} against {:.1} ({:+.0} %)",
            self.beta,
            self.tan_gamma,
            self.tan_gamma.atan().to_degrees(),
            self.got,
            self.want,
            100.0 * (self.got / self.want - 1.0)
        )?;
        match self.u {
            Some(u) => write!(f, ", u {:.1} %", 100.0 * u.exp_m1()),
            None => Ok(()),
        }
    }
}

/// The road table's header and separator lines.
pub fn head() -> [String; 2] {
    let ind: Vec<String> = INDICATORS
        .iter()
        .map(|n| format!("{n} median / worst"))
        .collect();
    [
        format!(
            "| surface | plan | method | r-table median / p95 / max | r-table γ ≤ 80° p95 / max | {} | coverage % of ±u (median u %): r-table cells / {} |",
            ind.join(" | "),
            INDICATORS.join(" / ")
        ),
        format!("|---|---|---|---|---|{}---|", "---|".repeat(INDICATORS.len())),
    ]
}

/// Per plan × method: the worst surface's r-table p95 and indicator medians, and the coverage
/// pooled over surfaces.
#[derive(Default)]
pub struct RoadSummary {
    /// r-table p95, its p95 within γ ≤ 80°, then the medians of Q0, S1, RL: the worst
    /// surface's.
    pub worst: [f64; 5],
    /// Pooled (covered, draws): the r-table's cells, then per indicator.
    pub pooled: Option<[(usize, usize); 4]>,
}

impl RoadSummary {
    /// Takes in one surface's score.
    pub fn add(&mut self, s: &RoadScore) {
        if !s.rtable.is_empty() {
            self.worst[0] = self.worst[0].max(quantile(&s.rtable, 0.95));
        }
        if !s.rtable_reach.is_empty() {
            self.worst[1] = self.worst[1].max(quantile(&s.rtable_reach, 0.95));
        }
        for k in 0..3 {
            self.worst[k + 2] = self.worst[k + 2].max(quantile(&s.indicators[k], 0.5));
        }
        if let Some(c) = s.covered {
            let p = self.pooled.get_or_insert([(0, 0); 4]);
            for (k, ck) in std::iter::once(s.rtable_covered).chain(c).enumerate() {
                p[k].0 += ck.0;
                p[k].1 += ck.1;
            }
        }
    }

    /// The summary row's cells after plan and method.
    pub fn cells(&self) -> Vec<String> {
        let mut c: Vec<String> = self
            .worst
            .iter()
            .map(|v| format!("{:.1} %", 100.0 * v))
            .collect();
        c.push(match self.pooled {
            None => "–".into(),
            Some(p) => p
                .iter()
                .map(|&(i, n)| format!("{:.0} %", 100.0 * i as f64 / n.max(1) as f64))
                .collect::<Vec<_>>()
                .join(" / "),
        });
        c
    }
}
