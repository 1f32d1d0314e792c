//! The order a plan is measured in, and what it costs in instrument time: points grouped by θi
//! (the slowest axis), θr swept back and forth while φr steps (boustrophedon), against a greedy
//! nearest-neighbour tour in true move time; the cheaper is kept.

use super::MotionProfile;
use crate::raw::PlanPoint;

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
