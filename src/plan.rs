//! Measurement plans: which angles to measure, in which order, and what that costs in
//! instrument time.
//!
//! Strategies: the paper's uniform grid (`--strategy paper`) and the adaptive plan, reachable
//! points only, with an ordering that saves motor time. Ordering: the instrument's slowest axis is θi, so points are
//! grouped by θi; within a θi the detector sweeps θr back and forth (boustrophedon) while φr
//! steps, and the direction of each sweep continues where the previous one ended. A greedy
//! nearest-neighbour tour in true move time is also computed and the cheaper of the two is
//! kept. Time is the instrument's motion profile as the host knows it
//! ([`MotionProfile`], the lab instrument's figures unless a config says otherwise): per point
//! the move (slowest axis of three trapezoids, then settling) and the integration.

use crate::instrument::profile::MotionProfile;

use crate::instrument::protocol::Limits;
use crate::raw::PlanPoint;
use crate::ParseNameError;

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

/// How to choose the points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(try_from = "String")]
pub enum Strategy {
    /// The paper's uniform grid.
    Paper,
    /// [`adaptive`].
    #[default]
    Adaptive,
    /// Closed loop ([`crate::active`]): a seed plan (the adaptive plan of a share of the
    /// hours), then rounds chosen from the completed table's uncertainty during the run.
    /// Needs an hour budget; as a plan alone it is the seed.
    Active,
}

impl std::fmt::Display for Strategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Strategy::Paper => "paper",
            Strategy::Adaptive => "adaptive",
            Strategy::Active => "active",
        })
    }
}

impl TryFrom<String> for Strategy {
    type Error = ParseNameError;
    fn try_from(s: String) -> Result<Strategy, ParseNameError> {
        s.parse()
    }
}

impl std::str::FromStr for Strategy {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Strategy, ParseNameError> {
        match s {
            "paper" => Ok(Strategy::Paper),
            "adaptive" => Ok(Strategy::Adaptive),
            "active" => Ok(Strategy::Active),
            _ => Err(ParseNameError {
                what: "strategy",
                value: s.to_string(),
                expected: "one of: paper, adaptive, active",
            }),
        }
    }
}

/// How much a plan may cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// No limit beyond the strategy's own point set.
    Full,
    /// At most this many points.
    Points(usize),
    /// At most this much instrument time (hours) in the plan's order.
    Hours(f64),
}

/// What a plan is asked to be, from the command line (`gonio plan`) or a config
/// (`[campaign.planner]`): one check for both, so they accept the same requests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// How to choose the points.
    pub strategy: Strategy,
    /// At most this many points.
    pub budget: Option<usize>,
    /// At most this much instrument time (hours).
    pub hours: Option<f64>,
    /// The instrument's reach.
    pub limits: Limits,
    /// Integration time per point (s).
    pub integration: f64,
}

/// A plan request that cannot be met; the message names the setting (without `--`, which the
/// command line adds).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RequestError {
    /// Both budgets given.
    #[error("budget and hours: give one of them")]
    BudgetAndHours,
    /// A budget of no point.
    #[error("budget: must be at least 1 point")]
    ZeroBudget,
    /// The active strategy without an hour budget.
    #[error("strategy active: needs hours (the instrument time the rounds may spend), not a point budget")]
    ActiveNeedsHours,
    /// Hours not a usable number.
    #[error("hours: must be a positive number of hours (at most 10000), got {0}")]
    Hours(f64),
    /// Hours too few for a single point.
    #[error("hours: {hours} h holds no point (the smallest plan takes {least:.1} s, {:.4} h)", least / 3600.0)]
    TooShort {
        /// Asked.
        hours: f64,
        /// The smallest plan's instrument time (s).
        least: f64,
    },
    /// Limits outside the hemisphere.
    #[error("limits: expected θi max, θr max, min retro angle in degrees (0 < θi, θr ≤ 90, 0 ≤ retro < 45), e.g. 85, 89, 2.5")]
    Limits,
    /// Integration time outside the protocol's range.
    #[error(
        "integration: must be {INTEGRATION_MIN} to {INTEGRATION_MAX} s (the instrument's range, \
         docs/protocol.md), got {0}"
    )]
    Integration(f64),
}

/// Shortest integration time the instrument takes (s, `MEASure:INTegration`, docs/protocol.md):
/// a plan timed with less (`1e-320`) would promise points the instrument cannot measure.
pub const INTEGRATION_MIN: f64 = 0.01;
/// Longest integration time the instrument takes (s).
pub const INTEGRATION_MAX: f64 = 10.0;

impl Request {
    /// The budget this request means, once every setting is checked (an hour budget against
    /// `motors`, the pace of the instrument the plan is for).
    pub fn check(&self, motors: &MotionProfile) -> Result<Budget, RequestError> {
        let budget = match (self.budget, self.hours) {
            (Some(_), Some(_)) => return Err(RequestError::BudgetAndHours),
            (Some(0), _) => return Err(RequestError::ZeroBudget),
            (Some(n), _) => Budget::Points(n),
            (_, Some(h)) if !(h.is_finite() && h > 0.0 && h <= 1e4) => {
                return Err(RequestError::Hours(h))
            }
            (_, Some(h)) => Budget::Hours(h),
            (None, None) => Budget::Full,
        };
        if self.strategy == Strategy::Active && !matches!(budget, Budget::Hours(_)) {
            return Err(RequestError::ActiveNeedsHours);
        }
        let l = &self.limits;
        let degrees = |v: f64| v > 0.0 && v <= 90.0;
        if !(degrees(l.ti_max) && degrees(l.tr_max) && (0.0..45.0).contains(&l.retro_min)) {
            return Err(RequestError::Limits);
        }
        let t = self.integration;
        if !(INTEGRATION_MIN..=INTEGRATION_MAX).contains(&t) {
            return Err(RequestError::Integration(t));
        }
        if let Budget::Hours(hours) = budget {
            // An active run's seed takes a share of the hours.
            let share = match self.strategy {
                Strategy::Active => crate::active::SEED_SHARE,
                _ => 1.0,
            };
            let least = smallest_plan_secs(self.strategy, l, motors, t) / share;
            if hours * 3600.0 < least {
                return Err(RequestError::TooShort { hours, least });
            }
        }
        Ok(budget)
    }

    /// The ordered plan (after [`Request::check`]).
    pub fn make(&self, motors: &MotionProfile) -> Result<Vec<PlanPoint>, RequestError> {
        let budget = self.check(motors)?;
        Ok(make(
            self.strategy,
            &self.limits,
            budget,
            motors,
            self.integration,
        ))
    }
}

/// A plan by `strategy` within `limits` and `budget`, ordered to save motor time.
///
/// A point budget thins the adaptive plan (see [`adaptive`]) or keeps an even subset of the
/// paper grid; an hour budget finds, by bisection, the largest point budget whose ordered plan
/// fits the hours.
pub fn make(
    strategy: Strategy,
    limits: &Limits,
    budget: Budget,
    motors: &MotionProfile,
    integration: f64,
) -> Vec<PlanPoint> {
    if strategy == Strategy::Active {
        // The seed of a closed-loop run; its later rounds are chosen while it runs.
        let seed = match budget {
            Budget::Hours(h) => Budget::Hours(h * crate::active::SEED_SHARE),
            other => other,
        };
        return make(Strategy::Adaptive, limits, seed, motors, integration);
    }
    let by_points = |n: usize| -> Vec<PlanPoint> {
        let points = match strategy {
            Strategy::Adaptive | Strategy::Active => adaptive(limits, n),
            Strategy::Paper => {
                let g = paper_grid(limits);
                let keep = n.min(g.len());
                (0..keep).map(|i| g[i * g.len() / keep]).collect()
            }
        };
        order(&points, motors, integration)
    };
    let most = match strategy {
        Strategy::Adaptive | Strategy::Active => adaptive(limits, usize::MAX).len(),
        Strategy::Paper => paper_grid(limits).len(),
    };
    match budget {
        Budget::Full => by_points(most),
        Budget::Points(n) => by_points(n.min(most)),
        Budget::Hours(h) => {
            let fits = |p: &[PlanPoint]| instrument_time(p, motors, integration) <= h * 3600.0;
            let full = by_points(most);
            if fits(&full) {
                return full;
            }
            let (mut lo, mut hi) = (0usize, most);
            let mut best = Vec::new();
            while lo + 1 < hi {
                let mid = (lo + hi) / 2;
                let p = by_points(mid);
                if fits(&p) {
                    lo = mid;
                    best = p;
                } else {
                    hi = mid;
                }
            }
            best
        }
    }
}

/// Instrument time (s) of the smallest plan `strategy` makes (its first point, from home):
/// an hour budget below it gives an empty plan.
pub fn smallest_plan_secs(
    strategy: Strategy,
    limits: &Limits,
    motors: &MotionProfile,
    integration: f64,
) -> f64 {
    let one = make(strategy, limits, Budget::Points(1), motors, integration);
    instrument_time(&one, motors, integration)
}

/// A plan for what a built-in scene needs (`rtable` or `rl30m`, see [`crate::scene`]), and
/// the lines saying what the completion will have to extrapolate; `None` for another name.
///
/// - `rtable`: the r-table's own directions, observer at θr = 89° — every tan γ (θi = atan tan γ)
///   and every β (φr = 180 − β) — where the limits reach them directly or through
///   reciprocity (θi ↔ θr); the θr = 88° row too, so that the completion sees the slope toward
///   grazing.
/// - `rl30m`: the closest reachable points to the RL 30 m geometry (θi at its limit, θr 86–89°,
///   φr near 0) and the Qd observer's row (θr = 87.71°, every θi, φr every 15°).
pub fn for_scene(name: &str, limits: &Limits) -> Option<(Vec<PlanPoint>, Vec<String>)> {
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
    match name {
        "rtable" => {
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
        "rl30m" => {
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
        _ => return None,
    }
    // Unique points (reciprocity may map two directions onto one).
    points.sort_by(|a, b| {
        a.ti.total_cmp(&b.ti)
            .then(a.phr.total_cmp(&b.phr))
            .then(a.tr.total_cmp(&b.tr))
    });
    points.dedup();
    Some((points, notes))
}

fn at(p: &PlanPoint) -> [f64; 3] {
    [p.ti, p.phr, p.tr]
}

/// Instrument time (s) of measuring `points` in this order from home (`motors.home`), with `integration`
/// seconds per measurement.
pub fn instrument_time(points: &[PlanPoint], motors: &MotionProfile, integration: f64) -> f64 {
    let mut from = motors.home;
    let mut t = 0.0;
    for p in points {
        t += motors.move_time(from, at(p)) + integration;
        from = at(p);
    }
    t
}

/// A time no order can beat: in any order every point is reached by one move, from home or
/// from another point of the plan, so each point costs at least its integration plus the
/// cheapest move into it from any of those (settling included). Much tighter than counting
/// settle and integration alone, since on a plan's grid the cheapest move still turns an axis
/// by a grid step. O(n²) move-time evaluations.
pub fn lower_bound(points: &[PlanPoint], motors: &MotionProfile, integration: f64) -> f64 {
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let cheapest = points
                .iter()
                .enumerate()
                .filter(|&(j, q)| j != i && at(q) != at(p))
                .map(|(_, q)| motors.move_time(at(q), at(p)))
                .fold(motors.move_time(motors.home, at(p)), f64::min);
            cheapest + integration
        })
        .sum()
}

/// Groups by θi, then sweeps θr back and forth while φr steps (alternating too).
fn boustrophedon(points: &[PlanPoint]) -> Vec<PlanPoint> {
    let mut v = points.to_vec();
    v.sort_by(|a, b| {
        a.ti.total_cmp(&b.ti)
            .then(a.phr.total_cmp(&b.phr))
            .then(a.tr.total_cmp(&b.tr))
    });
    let mut out = Vec::with_capacity(v.len());
    let mut forward_phr = true;
    let mut forward_tr = true;
    let mut i = 0;
    while i < v.len() {
        let ti = v[i].ti;
        let j = i + v[i..].iter().take_while(|p| p.ti == ti).count();
        let mut block = v[i..j].to_vec();
        // Rows of equal φr within the θi block.
        let mut rows: Vec<Vec<PlanPoint>> = Vec::new();
        for p in block.drain(..) {
            match rows.last_mut() {
                Some(r) if r[0].phr == p.phr => r.push(p),
                _ => rows.push(vec![p]),
            }
        }
        if !forward_phr {
            rows.reverse();
        }
        for mut row in rows {
            if !forward_tr {
                row.reverse();
            }
            out.extend(row);
            forward_tr = !forward_tr;
        }
        forward_phr = !forward_phr;
        i = j;
    }
    out
}

/// Greedy tour: from the current position, always the unvisited point of cheapest move.
fn nearest_neighbour(points: &[PlanPoint], motors: &MotionProfile) -> Vec<PlanPoint> {
    let mut left: Vec<PlanPoint> = points.to_vec();
    let mut out = Vec::with_capacity(left.len());
    let mut from = motors.home;
    while !left.is_empty() {
        let (k, _) = left
            .iter()
            .enumerate()
            .map(|(k, p)| (k, motors.move_time(from, at(p))))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("not empty");
        let p = left.swap_remove(k);
        from = at(&p);
        out.push(p);
    }
    out
}

/// The cheaper of the two orders, in instrument time.
pub fn order(points: &[PlanPoint], motors: &MotionProfile, integration: f64) -> Vec<PlanPoint> {
    let a = boustrophedon(points);
    let b = nearest_neighbour(points, motors);
    if instrument_time(&a, motors, integration) <= instrument_time(&b, motors, integration) {
        a
    } else {
        b
    }
}

/// A plan file's text: one comment line, then `θi φr θr` per line.
pub fn to_text(points: &[PlanPoint], comment: &str) -> String {
    let mut s = format!("# {comment}\n");
    for p in points {
        s.push_str(&format!("{}\t{}\t{}\n", p.ti, p.phr, p.tr));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With the light (θi = 0) or the detector (θr = 0) along the normal every azimuth is
    /// the same geometry: the adaptive plan keeps three of them (0, 90, 180), not thirteen.
    #[test]
    fn the_adaptive_plan_does_not_repeat_azimuths_along_the_normal() {
        let plan = adaptive(&Limits::LAB, 1495);
        let along_normal: Vec<&PlanPoint> =
            plan.iter().filter(|p| p.ti == 0.0 || p.tr == 0.0).collect();
        assert!(!along_normal.is_empty());
        for p in &along_normal {
            assert!([0.0, 90.0, 180.0].contains(&p.phr), "{p:?}");
        }
        let at_normal = plan.iter().filter(|p| p.ti == 0.0).count();
        assert!(at_normal < 70, "{at_normal} points at θi = 0 (was 166)");
    }

    /// One check for the command line and the config: each bad setting is named, a good
    /// request gives its budget.
    #[test]
    fn requests_are_checked_once_for_both_sides() {
        let m = MotionProfile::default();
        let good = Request {
            strategy: Strategy::Adaptive,
            budget: None,
            hours: Some(0.5),
            limits: Limits::LAB,
            integration: 1.0,
        };
        assert_eq!(good.check(&m), Ok(Budget::Hours(0.5)));
        let with = |f: &dyn Fn(&mut Request)| {
            let mut r = good;
            f(&mut r);
            r.check(&m).unwrap_err()
        };
        assert_eq!(with(&|r| r.budget = Some(10)), RequestError::BudgetAndHours);
        assert_eq!(
            with(&|r| {
                r.hours = None;
                r.budget = Some(0)
            }),
            RequestError::ZeroBudget
        );
        assert!(matches!(
            with(&|r| r.hours = Some(f64::NAN)),
            RequestError::Hours(_)
        ));
        assert!(matches!(
            with(&|r| r.hours = Some(1e-4)),
            RequestError::TooShort { .. }
        ));
        assert_eq!(with(&|r| r.limits.ti_max = 95.0), RequestError::Limits);
        assert_eq!(with(&|r| r.limits.retro_min = -1.0), RequestError::Limits);
        for t in [0.0, 1e-320, 0.009, 10.5, f64::NAN] {
            let e = with(&|r| r.integration = t);
            assert!(matches!(e, RequestError::Integration(_)), "{t}: {e}");
            assert!(e.to_string().contains("0.01 to 10 s"), "{e}");
        }
        for t in [0.01, 10.0] {
            let mut r = good;
            r.integration = t;
            r.check(&m).unwrap();
        }
        assert!(with(&|r| r.hours = Some(1e-4))
            .to_string()
            .starts_with("hours: "));
    }

    #[test]
    fn paper_grid_is_reachable_and_about_3700_points() {
        let g = paper_grid(&Limits::LAB);
        assert!(g.iter().all(|p| Limits::LAB.reachable(p.ti, p.phr, p.tr)));
        assert!((3600..3780).contains(&g.len()), "{}", g.len());
    }

    #[test]
    fn ordering_keeps_every_point_and_saves_time() {
        let m = MotionProfile::default();
        let g = paper_grid(&Limits::LAB);
        let o = order(&g, &m, 1.0);
        let key = |p: &PlanPoint| (p.ti.to_bits(), p.phr.to_bits(), p.tr.to_bits());
        let mut a: Vec<_> = g.iter().map(key).collect();
        let mut b: Vec<_> = o.iter().map(key).collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "the same points");
        let (naive, ordered, bound) = (
            instrument_time(&g, &m, 1.0),
            instrument_time(&o, &m, 1.0),
            lower_bound(&g, &m, 1.0),
        );
        assert!(ordered < naive, "{ordered} vs naive {naive}");
        assert!(ordered >= bound);
    }

    #[test]
    fn adaptive_plans_are_reachable_and_fit_the_budget() {
        for budget in [500, 1500, 3000, 100_000] {
            let p = adaptive(&Limits::LAB, budget);
            assert!(p.iter().all(|q| Limits::LAB.reachable(q.ti, q.phr, q.tr)));
            assert!(p.len() <= budget, "{} > {budget}", p.len());
            assert!(!p.is_empty());
        }
        // The rim is sampled at several retro angles in a slice.
        let p = adaptive(&Limits::LAB, 100_000);
        let mut alphas: Vec<i64> = p
            .iter()
            .filter(|q| q.ti == 40.0)
            .map(|q| crate::angles::retro_angle(q.ti, q.phr, q.tr))
            .filter(|&a| a < 9.0)
            .map(|a| (a * 2.0).round() as i64)
            .collect();
        alphas.sort();
        alphas.dedup();
        assert!(alphas.len() >= 5, "{alphas:?}");
    }

    #[test]
    fn scene_plans_are_reachable_and_say_what_is_extrapolated() {
        let (rt, notes) = for_scene("rtable", &Limits::LAB).unwrap();
        assert!(rt.iter().all(|q| Limits::LAB.reachable(q.ti, q.phr, q.tr)));
        // 29 × 20 directions at θr = 89 plus the 88 row, less what the limits exclude.
        assert!((900..=1160).contains(&rt.len()), "{}", rt.len());
        assert!(rt.iter().all(|q| q.tr >= 88.0 || q.ti >= 88.0));
        assert!(notes[0].contains("tan γ = 11.5, 12"), "{notes:?}");
        let (rl, notes) = for_scene("rl30m", &Limits::LAB).unwrap();
        assert!(rl.iter().all(|q| Limits::LAB.reachable(q.ti, q.phr, q.tr)));
        assert!(rl
            .iter()
            .any(|q| q.ti == 85.0 && q.tr == 87.71 && q.phr == 0.0));
        assert!(notes[0].contains("extrapolates θi from 85"), "{notes:?}");
        assert!(for_scene("tunnel", &Limits::LAB).is_none());
    }

    #[test]
    fn ordered_plans_are_close_to_the_lower_bound() {
        let m = MotionProfile::default();
        for p in [paper_grid(&Limits::LAB), adaptive(&Limits::LAB, 1500)] {
            let o = order(&p, &m, 1.0);
            let (t, lb) = (instrument_time(&o, &m, 1.0), lower_bound(&o, &m, 1.0));
            assert!(t >= lb && t <= 1.3 * lb, "{t} vs bound {lb}");
        }
    }

    #[test]
    fn budgets_are_met() {
        let m = MotionProfile::default();
        for strategy in [Strategy::Paper, Strategy::Adaptive] {
            let p = make(strategy, &Limits::LAB, Budget::Points(400), &m, 1.0);
            assert!(p.len() <= 400 && p.len() > 350, "{strategy:?}: {}", p.len());
            let h = make(strategy, &Limits::LAB, Budget::Hours(0.5), &m, 1.0);
            let t = instrument_time(&h, &m, 1.0);
            assert!(t <= 1800.0 && t > 1500.0, "{strategy:?}: {t} s");
            assert!(h.iter().all(|q| Limits::LAB.reachable(q.ti, q.phr, q.tr)));
        }
        assert_eq!(
            make(Strategy::Paper, &Limits::LAB, Budget::Full, &m, 1.0).len(),
            paper_grid(&Limits::LAB).len()
        );
        assert!("grid".parse::<Strategy>().is_err());
    }

    #[test]
    fn time_is_the_motor_arithmetic() {
        let m = MotionProfile::default();
        let p = [
            PlanPoint {
                ti: 0.0,
                phr: 90.0,
                tr: 45.0,
            },
            PlanPoint {
                ti: 10.0,
                phr: 90.0,
                tr: 45.0,
            },
        ];
        // Home → first: no move, only integration; first → second: θi 10° at 8°/s, 16°/s².
        let want = 1.0 + (10.0 / 8.0 + 8.0 / 16.0 + m.settle_secs) + 1.0;
        assert!((instrument_time(&p, &m, 1.0) - want).abs() < 1e-12);
    }
}
