//! Measurement plans: which angles to measure, in which order, and what that costs in
//! instrument time.
//!
//! Built so far: the paper's uniform grid (`--strategy paper`), reachable points only, and an
//! ordering that saves motor time. Ordering: the instrument's slowest axis is θi, so points are
//! grouped by θi; within a θi the detector sweeps θr back and forth (boustrophedon) while φr
//! steps, and the direction of each sweep continues where the previous one ended. A greedy
//! nearest-neighbour tour in true move time is also computed and the cheaper of the two is
//! kept. Time is the simulator's motor model (`gonio_sim::motion`, the lab instrument's
//! figures): per point the move (slowest axis of three trapezoids, then settling) and the
//! integration.

use gonio_sim::motion::MotorModel;

use crate::instrument::protocol::Limits;
use crate::raw::PlanPoint;

/// Where the axes start: home after `*RST` (the simulator's, which is the lab instrument's).
pub const HOME: [f64; 3] = gonio_sim::device::HOME;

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

fn at(p: &PlanPoint) -> [f64; 3] {
    [p.ti, p.phr, p.tr]
}

/// Instrument time (s) of measuring `points` in this order from [`HOME`], with `integration`
/// seconds per measurement.
pub fn instrument_time(points: &[PlanPoint], motors: &MotorModel, integration: f64) -> f64 {
    let mut from = HOME;
    let mut t = 0.0;
    for p in points {
        t += motors.move_time(from, at(p)) + integration;
        from = at(p);
    }
    t
}

/// The time no order can beat: every point still settles and integrates.
pub fn lower_bound(points: &[PlanPoint], motors: &MotorModel, integration: f64) -> f64 {
    points.len() as f64 * (motors.settle + integration)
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
fn nearest_neighbour(points: &[PlanPoint], motors: &MotorModel) -> Vec<PlanPoint> {
    let mut left: Vec<PlanPoint> = points.to_vec();
    let mut out = Vec::with_capacity(left.len());
    let mut from = HOME;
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
pub fn order(points: &[PlanPoint], motors: &MotorModel, integration: f64) -> Vec<PlanPoint> {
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

    #[test]
    fn paper_grid_is_reachable_and_about_3700_points() {
        let g = paper_grid(&Limits::LAB);
        assert!(g.iter().all(|p| Limits::LAB.reachable(p.ti, p.phr, p.tr)));
        assert!((3600..3780).contains(&g.len()), "{}", g.len());
    }

    #[test]
    fn ordering_keeps_every_point_and_saves_time() {
        let m = MotorModel::default();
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
    fn time_is_the_motor_arithmetic() {
        let m = MotorModel::default();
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
        let want = 1.0 + (10.0 / 8.0 + 8.0 / 16.0 + m.settle) + 1.0;
        assert!((instrument_time(&p, &m, 1.0) - want).abs() < 1e-12);
    }
}
