//! Closed-loop acquisition (`strategy = "active"`): measure in rounds, each round's points
//! chosen where the completed table is still uncertain in the quantities the campaign is for,
//! until their uncertainty meets the targets or the instrument-time budget is spent.
//!
//! A round: complete what is measured so far with the campaign's method (the default when
//! that is `paper`, which states no u), with its per-cell standard uncertainty u of ln q
//! (`complete::hemisphere::uncertainty`), read the targeted
//! uncertainties from it ([`Uncertainties::of`]), and if a target is still open and time is
//! left, choose the next batch ([`next_batch`]).
//!
//! Method of the choice (a greedy design, not an optimal one):
//! - **Candidates**: on the seed plan's θi levels (the completion works per θi slice: a new
//!   level with a few points would be a poor slice of its own, which measurably worsened the
//!   interior), a reachable lattice (φr every 5° plus 2°; θr on those levels and the adaptive
//!   plan's θr, since a point's reciprocal mirror lands in the slice θi = θr: θr every 2.5°
//!   seeded sparse slices at 87.5°, 82.5° … that sent the extension to θi = 90 astray, grazing
//!   p95 up to 21 % on the tuning zoo, 3.8–9.4 % without), rings around the retroreflection
//!   direction (2.6…8° from it) and the specular one, minus everything already measured,
//!   failed or skipped, in either orientation: of a point and its reciprocal mirror (θi ↔ θr)
//!   only one is ever offered. At θi = 0 the azimuth means nothing (the completion averages
//!   it), so only φr = 0 is offered there.
//! - **Value of a point** for quantity Q: the reduction of the local variance a measurement of
//!   noise σ brings, u⁴ / (u² + σ²), times the point's relevance to Q, times (U_Q / target_Q)²,
//!   summed over the open quantities, divided by the point's time (integration, a detector
//!   step, and a θi move when the batch has no point at its θi yet). u² is the table's u² at
//!   the point, plus two terms the completion's u lacks: the gap to the nearest measured point
//!   of the same θi (0.3 % per degree) and, near the top θi level, a share of the u² at θi =
//!   90 along the same (φr, θr) (the extension's data come from there). σ is the noise read
//!   from the reciprocal pairs. The relevance is a kernel around the cells Q reads (the retro
//!   rim for the retro hole, the grazing corner near φr = 0 for RL 30 m, the observer's row
//!   θr = 89° for Q0 …), normalised to unit mass over the candidates so that a quantity
//!   reading few cells weighs as much as the whole table.
//! - **Greedy with diminishing returns**: after each pick, the u² of candidates near it
//!   (within ~4° in θi and in viewing direction) shrinks as the pick's own does, so the batch
//!   spreads instead of piling on one spot. The batch is then ordered for motor time
//!   ([`plan::order`]) and trimmed to the round's time.
//! - **Rounds**: the seed takes [`SEED_SHARE`] of the hours, each round [`ROUND_SHARE`] of
//!   what is left. The run stops when every target is met after two rounds in a row (one
//!   assessment alone can be optimistic), when less than [`MIN_ROUND_SECS`]
//!   is left, or (with targets) when no open target improved by [`STALL_GAIN`] over two rounds.
//!
//! Limits: the relevance kernels are fixed guesses of where information about a quantity
//! comes from, not derived from the completion's sensitivities; the targeted uncertainties are
//! the completion's own u (docs/method.md, step 8), so a run stops on its calibration, which
//! holds for RL 30 m on the held-out zoo and is optimistic in the retro hole of markings whose
//! lobe the completion's profiles do not fit (docs/accuracy.md); a region the completion
//! already states as noise-limited (u ≈ σ) is worth little here, so repeats are not planned.

use serde::{Deserialize, Serialize};

use crate::angles::{retro_angle, view_dir, RL30_PHR, RL30_TI, RL30_TR};
use crate::plan;
use crate::plan::{Limits, MotionProfile};
use crate::quantile::median;
use crate::raw::PlanPoint;
use crate::road::OBSERVER_TR;
use crate::table::BrdfTable;
use crate::tabulate;

pub use crate::plan::SEED_SHARE;
/// Share of the remaining budget a round schedules.
pub const ROUND_SHARE: f64 = 0.35;
/// A round shorter than this (s of instrument time) is not worth its completion: the run
/// stops when less is left.
pub const MIN_ROUND_SECS: f64 = 120.0;
/// The relative reduction of an open target's uncertainty over two rounds below which a run
/// with targets counts as stalled ([`Stop::Stalled`]).
pub const STALL_GAIN: f64 = 0.03;
/// Rounds at most, whatever the budget: a bound on the loop (the share rule gives ~8 rounds for
/// 1 h, ~29 for the largest budget a config accepts, 10 000 h).
pub const MAX_ROUNDS: usize = 60;
/// The target assumed for a quantity when no target is given (relative, k = 1): it only
/// weighs the quantities against each other; without targets the run spends its budget.
const DEFAULT_TARGET: f64 = 0.05;
/// Reach of one measurement's information (degrees, in θi and in viewing direction).
const REACH: f64 = 4.0;
/// Interpolation uncertainty per degree of gap to the nearest measured point of a slice (ln
/// q per degree): the completion's u has no term for the gaps inside a measured θi slice,
/// which is what the table's interior depends on. 10° of gap count as 3 %.
const GAP_SLOPE: f64 = 0.003;
/// How much of the u² at θi = 90 a point at the top θi level takes into its own (the
/// extension's data come from the top levels), and over how many degrees below the top.
const EXTENSION_WEIGHT: f64 = 0.5;
const EXTENSION_REACH: f64 = 5.0;
/// Candidates keep this far (degrees) outside the instrument's retro limit.
const RIM_MARGIN: f64 = 0.05;
/// Gaps are counted up to this angle (degrees).
const GAP_CAP: f64 = 30.0;

/// A quantity whose uncertainty a campaign can target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// RL at the 30 m geometry.
    Rl30m,
    /// Q0.
    Q0,
    /// S1.
    S1,
    /// The retroreflection hole (median over its cells).
    Retro,
    /// The whole table (median over its cells).
    Table,
}

impl Quantity {
    /// Every quantity, in the order reports list them.
    pub const ALL: [Quantity; 5] = [
        Quantity::Rl30m,
        Quantity::Q0,
        Quantity::S1,
        Quantity::Retro,
        Quantity::Table,
    ];

    /// Its name in reports and plots.
    pub fn label(self) -> &'static str {
        match self {
            Quantity::Rl30m => "RL 30 m",
            Quantity::Q0 => "Q0",
            Quantity::S1 => "S1",
            Quantity::Retro => "retro hole",
            Quantity::Table => "table",
        }
    }

    /// The name configs use.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Rl30m => "rl30m",
            Quantity::Q0 => "q0",
            Quantity::S1 => "s1",
            Quantity::Retro => "retro",
            Quantity::Table => "table",
        }
    }
}

/// Stopping targets: relative standard uncertainties (k = 1) the run stops at once all given
/// ones are met (`target = { rl30m = 0.05, retro = 0.05 }`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Targets {
    /// RL 30 m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rl30m: Option<f64>,
    /// Q0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q0: Option<f64>,
    /// S1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub s1: Option<f64>,
    /// The retroreflection hole.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retro: Option<f64>,
    /// The whole table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<f64>,
}

impl Targets {
    /// The target of `q`, if given.
    pub fn of(&self, q: Quantity) -> Option<f64> {
        match q {
            Quantity::Rl30m => self.rl30m,
            Quantity::Q0 => self.q0,
            Quantity::S1 => self.s1,
            Quantity::Retro => self.retro,
            Quantity::Table => self.table,
        }
    }

    /// Whether any target is given.
    pub fn any(&self) -> bool {
        Quantity::ALL.iter().any(|&q| self.of(q).is_some())
    }

    /// The first target that is not a usable fraction, as (key, value).
    pub fn invalid(&self) -> Option<(&'static str, f64)> {
        Quantity::ALL.iter().find_map(|&q| match self.of(q) {
            Some(v) if !(v.is_finite() && v > 0.0 && v <= 1.0) => Some((q.name(), v)),
            _ => None,
        })
    }

    /// Whether every given target is met by `u` (false when none is given: the run then
    /// spends its budget).
    pub fn met(&self, u: &Uncertainties) -> bool {
        self.any()
            && Quantity::ALL
                .iter()
                .all(|&q| self.of(q).is_none_or(|t| u.get(q) <= t))
    }

    /// Every given target's quantity with its weight (U / target)², met or not (the round
    /// that confirms targets met once).
    pub fn targeted(&self, u: &Uncertainties) -> Vec<(Quantity, f64)> {
        Quantity::ALL
            .iter()
            .filter_map(|&q| Some((q, weight(u.get(q), self.of(q)?))))
            .collect()
    }

    /// The quantities still to improve, with their weight (U / target)²: the given targets
    /// not yet met, or every quantity when none is given.
    pub fn open(&self, u: &Uncertainties) -> Vec<(Quantity, f64)> {
        Quantity::ALL
            .iter()
            .filter_map(|&q| {
                let t = match self.of(q) {
                    Some(t) if u.get(q) <= t => return None,
                    Some(t) => t,
                    None if self.any() => return None,
                    None => DEFAULT_TARGET,
                };
                Some((q, weight(u.get(q), t)))
            })
            .collect()
    }
}

/// A quantity's weight in the choice of a batch: (U / target)², large but finite when U is
/// unbounded.
fn weight(u: f64, target: f64) -> f64 {
    let ratio = u / target;
    if ratio.is_finite() {
        ratio * ratio
    } else {
        1e6
    }
}

/// The targeted quantities' relative standard uncertainties (k = 1, e^u − 1 of ln-space u).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Uncertainties {
    /// RL 30 m.
    pub rl30m: f64,
    /// Q0.
    pub q0: f64,
    /// S1.
    pub s1: f64,
    /// Median over the cells within 2.5° of retroreflection (θi ≤ 85°).
    pub retro: f64,
    /// Median over every cell.
    pub table: f64,
}

impl Uncertainties {
    /// Of table `t` with per-cell uncertainty `u` (same axes).
    pub fn of(t: &BrdfTable, u: &BrdfTable) -> Uncertainties {
        let ind = crate::road::Indicators::uncertainty_of(t, u);
        let rel = |x: f64| if x.is_finite() { x.exp_m1() } else { x };
        let mut retro = Vec::new();
        for (i, &ti) in u.ti.iter().enumerate() {
            if ti > 85.0 {
                continue;
            }
            for (j, &phr) in u.phr.iter().enumerate() {
                for (k, &tr) in u.tr.iter().enumerate() {
                    if retro_angle(ti, phr, tr) < 2.5 {
                        retro.push(u.q[[i, j, k]]);
                    }
                }
            }
        }
        let mut all: Vec<f64> = u.q.iter().copied().collect();
        Uncertainties {
            rl30m: rel(ind.rl),
            q0: rel(ind.q0),
            s1: rel(ind.s1),
            retro: rel(median(&mut retro).unwrap_or(0.0)),
            table: rel(median(&mut all).unwrap_or(0.0)),
        }
    }

    /// The uncertainty of `q`.
    pub fn get(&self, q: Quantity) -> f64 {
        match q {
            Quantity::Rl30m => self.rl30m,
            Quantity::Q0 => self.q0,
            Quantity::S1 => self.s1,
            Quantity::Retro => self.retro,
            Quantity::Table => self.table,
        }
    }
}

/// The seed plan of an active campaign of `hours`: what the planner makes for the active
/// strategy (the adaptive plan of [`SEED_SHARE`] of them, ordered for motor time), the very
/// plan a run starts with.
pub fn seed(
    limits: &Limits,
    hours: f64,
    motors: &MotionProfile,
    integration: f64,
) -> Vec<PlanPoint> {
    plan::make(
        plan::Strategy::Active,
        limits,
        plan::Budget::Hours(hours),
        motors,
        integration,
    )
}

/// The instrument time (s) the next round may schedule, with `remaining` seconds of budget
/// left; `None` when too little is left for a round.
pub fn round_secs(remaining: f64) -> Option<f64> {
    if remaining < MIN_ROUND_SECS {
        return None;
    }
    // The last round takes what is left rather than leaving a remainder too small for one.
    let share = remaining * ROUND_SHARE;
    Some(if remaining - share < MIN_ROUND_SECS {
        remaining
    } else {
        share.max(MIN_ROUND_SECS)
    })
}

/// What the choice of a batch needs besides the table.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The instrument's reach.
    pub limits: &'a Limits,
    /// Its pace.
    pub motors: &'a MotionProfile,
    /// Integration time per point (s).
    pub integration: f64,
}

/// A candidate point and what the greedy choice keeps of it.
struct Candidate {
    p: PlanPoint,
    dir: [f64; 3],
    /// The table's u² of ln q at the point, shrunk by the picks near it.
    u2: f64,
    /// Angle (degrees) to the nearest measured or picked point of the same θi.
    gap: f64,
    /// Σ over open quantities of weight × normalised relevance.
    relevance: f64,
}

impl Candidate {
    /// The u² a measurement here would reduce: the table's, plus the slice-gap term.
    fn u2(&self) -> f64 {
        self.u2 + (GAP_SLOPE * self.gap).powi(2)
    }
}

/// The candidate lattice (see the module's doc), reachable, one orientation of each
/// reciprocal pair, without the `settled` keys.
fn candidates(
    limits: &Limits,
    levels: &[f64],
    settled: &std::collections::HashSet<tabulate::Key>,
) -> Vec<PlanPoint> {
    let mut phr: Vec<f64> = vec![2.0];
    phr.extend((0..=36).map(|i| 5.0 * i as f64));
    // θr on the levels and the adaptive plan's own θr: a point's reciprocal mirror lands in
    // the slice θi = its θr, and a θr no other point has would seed a sparse slice there.
    let mut tr: Vec<f64> = levels.to_vec();
    tr.extend([65.0, 84.0, 87.0, 89.0]);
    tr.sort_by(f64::total_cmp);
    tr.dedup();
    let mut raw = Vec::new();
    for &ti in levels {
        for &p in &phr {
            if ti == 0.0 && p != 0.0 {
                continue;
            }
            for &t in &tr {
                raw.push(PlanPoint { ti, phr: p, tr: t });
            }
        }
        if ti == 0.0 {
            continue;
        }
        let l = crate::angles::light_dir(ti);
        let mirror = [-l[0], -l[1], l[2]];
        for alpha in [limits.retro_min + 0.1, 3.0, 3.5, 4.0, 5.0, 6.5, 8.0] {
            for psi in (0..12).map(|k| 30.0 * k as f64) {
                if let Some((p, t)) = plan::around(l, alpha, psi) {
                    raw.push(PlanPoint { ti, phr: p, tr: t });
                }
            }
        }
        for sigma in [0.0, 2.0, 4.0, 7.0, 10.0, 15.0] {
            for psi in (0..8).map(|k| 45.0 * k as f64) {
                if let Some((p, t)) = plan::around(mirror, sigma, psi) {
                    raw.push(PlanPoint { ti, phr: p, tr: t });
                }
            }
        }
    }
    let round = |v: f64| (v * 100.0).round() / 100.0;
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for p in raw {
        let p = PlanPoint {
            ti: round(p.ti),
            phr: round(p.phr).min(180.0),
            tr: round(p.tr).min(limits.tr_max),
        };
        // Of a point and its mirror, the reachable one with θi ≥ θr (or the only reachable).
        let mirror = PlanPoint {
            ti: p.tr,
            phr: p.phr,
            tr: p.ti,
        };
        let on_level = levels.iter().any(|&l| (l - mirror.ti).abs() < 1e-9);
        let p = if p.tr > p.ti && on_level && limits.reachable(mirror.ti, mirror.phr, mirror.tr) {
            mirror
        } else {
            p
        };
        // Not on the rim itself: a device may round the retro angle the other way.
        if !limits.reachable(p.ti, p.phr, p.tr)
            || retro_angle(p.ti, p.phr, p.tr) < limits.retro_min + RIM_MARGIN
        {
            continue;
        }
        let k = tabulate::key(p.ti, p.phr, p.tr);
        let m = tabulate::key(p.tr, p.phr, p.ti);
        if settled.contains(&k) || settled.contains(&m) || !seen.insert(k) {
            continue;
        }
        seen.insert(m);
        out.push(p);
    }
    out
}

/// How relevant a measurement at `p` is to quantity `q` (an unnormalised kernel around the
/// cells `q` reads; see the module's doc).
fn relevance(q: Quantity, p: &PlanPoint) -> f64 {
    let g = |d2: f64| (-0.5 * d2).exp();
    match q {
        Quantity::Table => 1.0,
        Quantity::Retro => {
            let a = retro_angle(p.ti, p.phr, p.tr);
            g((a / 3.0).powi(2))
        }
        Quantity::Rl30m => g(((p.ti - RL30_TI) / 8.0).powi(2)
            + ((p.tr - RL30_TR) / 5.0).powi(2)
            + ((p.phr - RL30_PHR) / 15.0).powi(2)),
        Quantity::Q0 => g(((p.tr - OBSERVER_TR) / 4.0).powi(2)),
        Quantity::S1 => {
            // r(β = 0, tan γ = 2) / r(0, 0): θi = 63.43°, φr = 180°, and θi = 0, both at the
            // observer's θr.
            let obs = ((p.tr - OBSERVER_TR) / 4.0).powi(2);
            g(((p.ti - 63.43) / 5.0).powi(2) + ((p.phr - 180.0) / 20.0).powi(2) + obs)
                + g((p.ti / 5.0).powi(2) + obs)
        }
    }
}

/// The next batch: about `secs` of instrument time of the candidates (not in `measured`, the
/// points measured, failed or skipped so far, in either orientation) whose
/// measurement reduces the `open` quantities' uncertainty most per second, ordered for motor
/// time and trimmed to fit `secs`. `u` is the completion's per-cell uncertainty of ln q,
/// `noise` the relative measurement noise (σ). Empty when no candidate is left.
pub fn next_batch(
    ctx: &Context,
    measured: &[PlanPoint],
    u: &BrdfTable,
    noise: f64,
    open: &[(Quantity, f64)],
    levels: &[f64],
    secs: f64,
) -> Vec<PlanPoint> {
    let sigma2 = {
        let s = if noise.is_finite() && noise > 0.0 {
            noise
        } else {
            crate::hemisphere::uncertainty::ASSUMED_NOISE
        };
        s * s
    };
    let points = candidates(ctx.limits, levels, &keys(measured));
    if points.is_empty() || open.is_empty() {
        return Vec::new();
    }
    // Relevance normalised to unit mass per quantity, then weighted.
    let mut rel = vec![0.0; points.len()];
    for &(q, w) in open {
        let r: Vec<f64> = points.iter().map(|p| relevance(q, p)).collect();
        let mass: f64 = r.iter().sum();
        if mass > 0.0 {
            for (acc, v) in rel.iter_mut().zip(r) {
                *acc += w * v / mass;
            }
        }
    }
    // The measured viewing directions of each level, both orientations of every point.
    let mut seen_at: std::collections::HashMap<i64, Vec<[f64; 3]>> = Default::default();
    let level_key = |ti: f64| (ti * 100.0).round() as i64;
    for p in measured {
        seen_at
            .entry(level_key(p.ti))
            .or_default()
            .push(view_dir(p.phr, p.tr));
        seen_at
            .entry(level_key(p.tr))
            .or_default()
            .push(view_dir(p.phr, p.ti));
    }
    let angle = |a: [f64; 3], b: [f64; 3]| {
        crate::angles::dot(a, b)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    };
    let mut cands: Vec<Candidate> = points
        .into_iter()
        .zip(rel)
        .map(|(p, relevance)| {
            let lu = u.lookup(p.ti, p.phr, p.tr);
            // Near the top θi level a point also informs the extension to θi = 90 along its
            // (φr, θr): the cells there count, the less the farther the point is below it.
            let ext = {
                let below = (ctx.limits.ti_max - p.ti) / EXTENSION_REACH;
                let ue = u.lookup(90.0, p.phr, p.tr);
                if below < 3.0 && ue.is_finite() {
                    EXTENSION_WEIGHT * (-0.5 * below * below).exp() * ue * ue
                } else {
                    0.0
                }
            };
            let dir = view_dir(p.phr, p.tr);
            let gap = seen_at.get(&level_key(p.ti)).map_or(GAP_CAP, |dirs| {
                dirs.iter().map(|&d| angle(d, dir)).fold(GAP_CAP, f64::min)
            });
            Candidate {
                p,
                dir,
                u2: if lu.is_finite() { lu * lu + ext } else { 1.0 },
                gap,
                relevance,
            }
        })
        .collect();
    cands.sort_by(|a, b| a.p.ti.total_cmp(&b.p.ti));
    let m = ctx.motors;
    let step = m.move_time([0.0, 0.0, 0.0], [0.0, 5.0, 5.0]);
    let level_move = m.move_time([0.0, 0.0, 0.0], [5.0, 0.0, 0.0]);
    let mut visited: Vec<f64> = Vec::new();
    let mut chosen: Vec<PlanPoint> = Vec::new();
    let mut taken = vec![false; cands.len()];
    let mut spent = 0.0;
    while spent < secs {
        let cost = |c: &Candidate, visited: &[f64]| {
            ctx.integration
                + step
                + if visited.contains(&c.p.ti) {
                    0.0
                } else {
                    level_move
                }
        };
        let best = cands
            .iter()
            .enumerate()
            .filter(|(i, _)| !taken[*i])
            .map(|(i, c)| {
                let u2 = c.u2();
                let gain = u2 * u2 / (u2 + sigma2);
                (i, c.relevance * gain / cost(c, &visited))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((i, value)) = best else { break };
        if value <= 0.0 {
            break;
        }
        taken[i] = true;
        spent += cost(&cands[i], &visited);
        let (p, dir, u2) = (cands[i].p, cands[i].dir, cands[i].u2());
        if !visited.contains(&p.ti) {
            visited.push(p.ti);
        }
        chosen.push(p);
        // Diminishing returns near the pick: its own u² falls to u²σ²/(u²+σ²); a neighbour's
        // by the same share, weighted by a Gaussian of the distance. Candidates are sorted by
        // θi: only those within 3 reaches of the pick's are visited.
        let share = u2 / (u2 + sigma2);
        let lo = cands.partition_point(|c| c.p.ti < p.ti - 3.0 * REACH);
        let hi = cands.partition_point(|c| c.p.ti <= p.ti + 3.0 * REACH);
        for c in &mut cands[lo..hi] {
            let dti = c.p.ti - p.ti;
            let da = angle(c.dir, dir);
            if dti == 0.0 {
                c.gap = c.gap.min(da);
            }
            let d2 = (dti * dti + da * da) / (REACH * REACH);
            if d2 < 9.0 {
                c.u2 *= 1.0 - share * (-0.5 * d2).exp();
            }
        }
    }
    let mut batch = plan::order(&chosen, ctx.motors, ctx.integration);
    // The estimate above is per point; the ordered tour's true time decides. Drop the last
    // picks (the least valuable) until it fits.
    while !batch.is_empty() && plan::instrument_time(&batch, ctx.motors, ctx.integration) > secs {
        let drop = (batch.len() / 20).max(1);
        chosen.truncate(chosen.len().saturating_sub(drop));
        batch = plan::order(&chosen, ctx.motors, ctx.integration);
    }
    batch
}

/// What a round reads from the data measured so far.
#[derive(Debug, Clone)]
pub struct Assessment {
    /// The targeted uncertainties.
    pub u: Uncertainties,
    /// The relative measurement noise the completion assumed (`complete::noise_of`: read from
    /// the reciprocal pairs when they tell it).
    pub noise: f64,
    /// The completion's per-cell u of ln q (adaptive grid).
    pub cells: BrdfTable,
}

/// Completes `samples` on the adaptive grid (the grid the hemisphere methods are fastest on,
/// ~40 ms for a paper-sized set) and reads the targeted uncertainties. The method is the
/// campaign's when it states a u (`hemisphere`, `smoothed`), so that a run stops on the table
/// it will write; `paper` states none, and its rounds are decided on the default's u.
pub fn assess(
    samples: &[crate::raw::Sample],
    method: crate::complete::Method,
) -> Result<Assessment, crate::complete::CompleteError> {
    let tab = tabulate::tabulate(samples);
    let method = match method {
        crate::complete::Method::Paper => crate::complete::Method::Hemisphere,
        m => m,
    };
    let opts = crate::complete::Options {
        method,
        grid: crate::complete::GridSpec::Adaptive,
    };
    let done = crate::complete::complete(&tab, &opts)?;
    let cells = done.u.expect("the hemisphere methods state u");
    let u = Uncertainties::of(&done.table, &cells);
    Ok(Assessment {
        u,
        noise: crate::complete::noise_of(&tab),
        cells,
    })
}

/// Why an active run stops measuring.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stop {
    /// Every given target is met.
    TargetsMet,
    /// Less than a round's worth of the budget is left.
    BudgetSpent,
    /// No reachable point is left that would reduce an open uncertainty.
    NothingLeft,
    /// [`MAX_ROUNDS`] rounds done.
    RoundLimit,
    /// No open target improved by [`STALL_GAIN`] over the last two rounds: what is left of
    /// their uncertainty is not the kind more points reduce (e.g. the retro peak inside the
    /// unreachable cone), and the rest of the budget would buy nothing.
    Stalled,
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stop::TargetsMet => "every target met",
            Stop::BudgetSpent => "the instrument-time budget is spent",
            Stop::NothingLeft => "no reachable point left that would help",
            Stop::RoundLimit => "the most rounds a run may have",
            Stop::Stalled => "the open targets stopped improving with more points (the data cannot decide them better)",
        })
    }
}

/// After a round: stop, or the next batch. `spent` is the instrument time used so far (s) of
/// `hours`; `earlier` the targeted uncertainties after each earlier round; `settled` every
/// point measured, failed or skipped so far.
pub fn decide(
    ctx: &Context,
    targets: &Targets,
    (hours, spent): (f64, f64),
    earlier: &[Uncertainties],
    a: &Assessment,
    settled: &[PlanPoint],
) -> Result<Vec<PlanPoint>, Stop> {
    // Met twice in a row: one assessment alone can be optimistic (a lobe the seed did not yet
    // reveal: on the tuning `marking` the seed states RL 30 m ± 5.6 %, the next round ± 188 %),
    // so a run whose targets are met for the first time measures one round more, aimed at
    // them, and stops only if they still hold.
    let met_now = targets.met(&a.u);
    if met_now && earlier.last().is_some_and(|e| targets.met(e)) {
        return Err(Stop::TargetsMet);
    }
    if earlier.len() + 1 >= MAX_ROUNDS {
        return Err(Stop::RoundLimit);
    }
    if targets.any() && !met_now && earlier.len() >= 2 {
        let before = &earlier[earlier.len() - 2];
        let improving = targets.open(&a.u).iter().any(|&(q, _)| {
            let (was, now) = (before.get(q), a.u.get(q));
            !(was.is_finite() && now.is_finite()) || was - now > STALL_GAIN * was
        });
        if !improving {
            return Err(Stop::Stalled);
        }
    }
    let secs = round_secs(hours * 3600.0 - spent).ok_or(Stop::BudgetSpent)?;
    let open = if met_now {
        targets.targeted(&a.u)
    } else {
        targets.open(&a.u)
    };
    let batch = next_batch(
        ctx,
        settled,
        &a.cells,
        a.noise,
        &open,
        &plan::adaptive_levels(ctx.limits),
        secs,
    );
    if batch.is_empty() {
        Err(Stop::NothingLeft)
    } else {
        Ok(batch)
    }
}

/// An active run's rounds, in `state.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActiveState {
    /// The instrument-time budget (h).
    pub hours: f64,
    /// The stopping targets.
    #[serde(default)]
    pub targets: Targets,
    /// The round being measured (1 = the seed).
    pub round: usize,
    /// Instrument time the rounds' plans take by the motion profile (s): the budget's
    /// measure when the instrument does not report its time, or reports less.
    pub planned_secs: f64,
    /// What each finished round left.
    pub rounds: Vec<RoundRecord>,
    /// Why the run stopped measuring, once it has.
    pub stop: Option<Stop>,
}

impl ActiveState {
    /// Instrument time spent (s), of `reported` by the instrument: the larger of it and the
    /// plans' own time, so that an instrument reporting no time still ends the run.
    pub fn spent(&self, reported: f64) -> f64 {
        reported.max(self.planned_secs)
    }

    /// The latest targeted uncertainties, once a round is done.
    pub fn latest(&self) -> Option<&RoundRecord> {
        self.rounds.last()
    }

    /// Closes the round being measured — the round state machine's one step, the same for a
    /// run (`gonio run`, the daemon) and the planner harness: `samples` (all measured so far)
    /// are assessed with `method`, the round is recorded (once: a round a resumed run had
    /// recorded already is not recorded twice), and the next round's batch is chosen from
    /// `planned` (every point planned so far), or why the run stops.
    ///
    /// `reported` is the instrument time the device reported (s), `measured` and
    /// `planned_points` the run's counts. The caller makes the record durable before it acts on
    /// the decision ([`ActiveState::begin_round`] or [`ActiveState::stop_with`]), so that a
    /// crash between the two leaves no round without its record.
    #[allow(clippy::too_many_arguments)]
    pub fn close_round(
        &mut self,
        ctx: &Context,
        method: crate::complete::Method,
        samples: &[crate::raw::Sample],
        planned: &[PlanPoint],
        reported: f64,
        measured: usize,
        planned_points: usize,
    ) -> Result<Result<Vec<PlanPoint>, Stop>, crate::complete::CompleteError> {
        let started = std::time::Instant::now();
        let assessed = assess(samples, method)?;
        let spent = self.spent(reported);
        let earlier: Vec<Uncertainties> = self
            .rounds
            .iter()
            .filter(|r| r.round < self.round)
            .map(|r| r.u)
            .collect();
        let decision = decide(
            ctx,
            &self.targets,
            (self.hours, spent),
            &earlier,
            &assessed,
            planned,
        );
        let round_points = planned_points - self.rounds.iter().map(|r| r.points).sum::<usize>();
        if self.rounds.last().is_none_or(|r| r.round < self.round) {
            self.rounds.push(RoundRecord {
                round: self.round,
                points: round_points,
                measured,
                instrument_secs: spent,
                compute_secs: started.elapsed().as_secs_f64(),
                u: assessed.u,
            });
        }
        Ok(decision)
    }

    /// The next round begins: its batch takes `secs` of instrument time by the motion profile.
    pub fn begin_round(&mut self, secs: f64) {
        self.round += 1;
        self.planned_secs += secs;
    }

    /// The run stops measuring, for `stop`.
    pub fn stop_with(&mut self, stop: Stop) {
        self.stop = Some(stop);
    }

    /// One line for `gonio status` and logs: round, stop and the targeted uncertainties.
    pub fn summary(&self) -> String {
        let mut s = format!("round {}", self.round);
        if let Some(stop) = self.stop {
            s.push_str(&format!(" (stopped: {stop})"));
        }
        if let Some(r) = self.latest() {
            s.push_str(&format!(
                ", after round {}: {}",
                r.round,
                r.u.describe(&self.targets)
            ));
        }
        s
    }
}

/// What a finished round left.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// Its number (1 = the seed).
    pub round: usize,
    /// Points its plan had.
    pub points: usize,
    /// Points measured in the run so far.
    pub measured: usize,
    /// Instrument time spent in the run so far (s).
    pub instrument_secs: f64,
    /// Compute time of its assessment and of the next round's choice (s).
    pub compute_secs: f64,
    /// The targeted uncertainties after it.
    pub u: Uncertainties,
}

impl Uncertainties {
    /// "RL 30 m ± 6.1 % (target 5 %), Q0 ± 1.2 %, …".
    pub fn describe(&self, targets: &Targets) -> String {
        Quantity::ALL
            .iter()
            .map(|&q| {
                let label = q.label();
                let t = targets
                    .of(q)
                    .map(|t| format!(" (target {:.1} %)", 100.0 * t))
                    .unwrap_or_default();
                format!("{label} ± {:.1} %{t}", 100.0 * self.get(q))
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The keys of `points`, as the tabulation rounds them.
pub fn keys<'a>(
    points: impl IntoIterator<Item = &'a PlanPoint>,
) -> std::collections::HashSet<tabulate::Key> {
    points
        .into_iter()
        .map(|p| tabulate::key(p.ti, p.phr, p.tr))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEVELS: [f64; 11] = [
        0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 75.0, 80.0, 85.0,
    ];

    /// [`next_batch`] on the lab's instrument, 2 % noise, one quantity open.
    fn batch(measured: &[PlanPoint], u: &BrdfTable, q: Quantity, secs: f64) -> Vec<PlanPoint> {
        let motors = MotionProfile::default();
        let ctx = Context {
            limits: &Limits::LAB,
            motors: &motors,
            integration: 1.0,
        };
        next_batch(&ctx, measured, u, 0.02, &[(q, 1.0)], &LEVELS, secs)
    }

    fn uniform_u(value: f64) -> BrdfTable {
        let mut t = BrdfTable::zeros(
            (0..=18).map(|i| 5.0 * i as f64).collect(),
            (0..=36).map(|i| 5.0 * i as f64).collect(),
            (0..=18).map(|i| 5.0 * i as f64).collect(),
        );
        t.q.fill(value);
        t
    }

    #[test]
    fn targets_are_met_only_when_every_given_one_is() {
        let t = Targets {
            rl30m: Some(0.05),
            retro: Some(0.1),
            ..Default::default()
        };
        let mut u = Uncertainties {
            rl30m: 0.04,
            retro: 0.2,
            table: 1.0,
            ..Default::default()
        };
        assert!(!t.met(&u));
        assert_eq!(t.open(&u).len(), 1);
        assert_eq!(t.open(&u)[0].0, Quantity::Retro);
        u.retro = 0.09;
        assert!(t.met(&u));
        assert!(t.open(&u).is_empty());
        // No target: never met, everything open.
        assert!(!Targets::default().met(&u));
        assert_eq!(Targets::default().open(&u).len(), 5);
    }

    #[test]
    fn a_batch_avoids_what_is_settled_and_its_mirror_and_fits_its_time() {
        let u = uniform_u(0.1);
        let first = batch(&[], &u, Quantity::Table, 300.0);
        assert!(!first.is_empty());
        assert!(plan::instrument_time(&first, &MotionProfile::default(), 1.0) <= 300.0);
        for p in &first {
            assert!(Limits::LAB.reachable(p.ti, p.phr, p.tr), "{p:?}");
        }
        // Settle the first batch mirrored: none of it comes back.
        let mirrored: Vec<PlanPoint> = first
            .iter()
            .map(|p| PlanPoint {
                ti: p.tr,
                phr: p.phr,
                tr: p.ti,
            })
            .collect();
        let second = batch(&mirrored, &u, Quantity::Table, 300.0);
        let firsts = keys(&first);
        for p in &second {
            assert!(
                !firsts.contains(&tabulate::key(p.ti, p.phr, p.tr)),
                "{p:?} again"
            );
        }
    }

    #[test]
    fn the_rl_target_draws_points_to_the_grazing_retro_corner_and_retro_to_the_rim() {
        let u = uniform_u(0.1);
        let rl = batch(&[], &u, Quantity::Rl30m, 200.0);
        let near_rl = rl
            .iter()
            .filter(|p| p.ti >= 75.0 && p.tr >= 80.0 && p.phr <= 30.0)
            .count();
        assert!(
            near_rl * 2 > rl.len(),
            "{near_rl} of {} near the RL geometry",
            rl.len()
        );
        let retro = batch(&[], &u, Quantity::Retro, 200.0);
        let rim = retro
            .iter()
            .filter(|p| retro_angle(p.ti, p.phr, p.tr) < 9.0)
            .count();
        assert!(
            rim * 2 > retro.len(),
            "{rim} of {} near the rim",
            retro.len()
        );
    }

    #[test]
    fn where_u_is_already_at_the_noise_nothing_much_is_gained_but_the_uncertain_part_is_sought() {
        // u small everywhere but large for θi ≥ 60.
        let mut u = uniform_u(0.005);
        for (i, &ti) in u.ti.clone().iter().enumerate() {
            if ti >= 60.0 {
                u.q.index_axis_mut(ndarray::Axis(0), i).fill(0.3);
            }
        }
        let b = batch(&[], &u, Quantity::Table, 300.0);
        let high = b.iter().filter(|p| p.ti >= 55.0 || p.tr >= 55.0).count();
        assert!(high * 10 >= b.len() * 9, "{high} of {}", b.len());
    }

    /// Targets met once ask for one more round aimed at them; met twice, the run stops.
    #[test]
    fn targets_met_once_are_confirmed_by_a_round_before_the_stop() {
        let motors = MotionProfile::default();
        let ctx = Context {
            limits: &Limits::LAB,
            motors: &motors,
            integration: 1.0,
        };
        let targets = Targets {
            table: Some(0.5),
            ..Default::default()
        };
        let u = Uncertainties {
            table: 0.1,
            ..Default::default()
        };
        let a = Assessment {
            u,
            noise: 0.02,
            cells: uniform_u(0.1),
        };
        let first = decide(&ctx, &targets, (1.0, 0.0), &[], &a, &[]);
        assert!(first.as_ref().is_ok_and(|b| !b.is_empty()), "{first:?}");
        let second = decide(&ctx, &targets, (1.0, 600.0), &[u], &a, &[]);
        assert_eq!(second, Err(Stop::TargetsMet));
    }

    #[test]
    fn rounds_take_a_share_of_what_is_left_and_stop_below_the_minimum() {
        assert_eq!(round_secs(100.0), None);
        assert_eq!(round_secs(150.0), Some(150.0));
        let r = round_secs(3600.0).unwrap();
        assert!((r - 3600.0 * ROUND_SHARE).abs() < 1e-9);
    }
}
