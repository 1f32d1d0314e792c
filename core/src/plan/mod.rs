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

pub mod active;
mod grid;
mod limits;
pub mod motion;
mod order;
mod scene;

use crate::raw::PlanPoint;
use crate::ParseNameError;
pub(crate) use grid::around;
pub use grid::{adaptive, adaptive_levels, paper_grid};
pub use limits::Limits;
pub use motion::MotionProfile;
pub use order::{instrument_time, lower_bound, order};
pub use scene::for_scene;

/// How to choose the points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(try_from = "String")]
pub enum Strategy {
    /// The paper's uniform grid.
    Paper,
    /// [`adaptive`].
    #[default]
    Adaptive,
    /// Closed loop ([`active`]): a seed plan (the adaptive plan of a share of the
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
                Strategy::Active => SEED_SHARE,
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

/// Share of an active run's hours its seed plan (the adaptive plan) takes; the rounds
/// ([`active`]) share the rest. Chosen on the tuning zoo (planner harness, 1 h): 0.4
/// left the interior and grazing thinner than the one-shot plan of the same hours (interior
/// median up to 1.4 %, grazing p95 up to 21 %); 0.65 kept them near it (1.2 %, 14.5 %) with the
/// rounds' gain in RL 30 m and the retro hole.
pub const SEED_SHARE: f64 = 0.65;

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
            Budget::Hours(h) => Budget::Hours(h * SEED_SHARE),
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
    use crate::scene::Preset;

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
        let (rt, notes) = for_scene(Preset::RTable, &Limits::LAB);
        assert!(rt.iter().all(|q| Limits::LAB.reachable(q.ti, q.phr, q.tr)));
        // 29 × 20 directions at θr = 89 plus the 88 row, less what the limits exclude.
        assert!((900..=1160).contains(&rt.len()), "{}", rt.len());
        assert!(rt.iter().all(|q| q.tr >= 88.0 || q.ti >= 88.0));
        assert!(notes[0].contains("tan γ = 11.5, 12"), "{notes:?}");
        let (rl, notes) = for_scene(Preset::Rl30m, &Limits::LAB);
        assert!(rl.iter().all(|q| Limits::LAB.reachable(q.ti, q.phr, q.tr)));
        assert!(rl
            .iter()
            .any(|q| q.ti == 85.0 && q.tr == 87.71 && q.phr == 0.0));
        assert!(notes[0].contains("extrapolates θi from 85"), "{notes:?}");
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
