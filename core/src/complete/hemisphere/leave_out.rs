//! The completion's own rules along θi tried on the data, for the uncertainty: the top
//! measured slice predicted from the slices below it by the grazing extension, and each inner
//! slice from its two neighbours by the linear combination. What they miss there, on measured
//! cells, is a floor for the u of the cells that the same rules make elsewhere
//! (`uncertainty`): "at least the leave-out prediction error of the nearest comparable measured
//! cells".
//!
//! Method. The smooth remainder ln R (ln S less the specular guide: what the slices
//! interpolate) is gathered per measured direction (φr, θr) over θi. Where a direction has
//! three slices or more:
//! - extension: the last slice left out and predicted by [`theta_i_weights`]'s continuation
//!   from the slices below it; the error per unit of Δt (the grazing variable) it was carried;
//! - between: each inner slice predicted by linear interpolation of its neighbours; the error
//!   at that midpoint of a gap twice the real one, taken as 4× the real midpoint error (a
//!   linear interpolant's error grows as the gap squared).
//!
//! - within a slice: each measured node predicted by linear interpolation of its neighbours
//!   along φr (same θr) and along θr (same φr), the midpoint error of the gap twice as wide
//!   taken as a quarter of the miss, as between slices. What the slices' surfaces make between
//!   the measured azimuths and rings had no floor before: the rules' own u is across θi only.
//!   A lobe narrower than the step between measured azimuths is not seen by any measured node
//!   and so not by this floor either (the held-out wet asphalt, docs/accuracy.md).
//! - the guide's departure: on a measured ring, between its measured azimuths, how far the
//!   specular guide's w·ln G bends away from the line between its values there — what the
//!   guide alone puts between measured values ([`LeaveOut::within_slice`]).
//!
//! Each error has the noise of the three readings taken out in quadrature, and errors are
//! pooled as root mean squares over bins of (φr, θr): the retro side, the sides, the specular
//! side, and rings toward grazing. A bin with fewer than [`MIN_IN_BIN`] errors takes its
//! θr band's pooled value, or the whole table's.
//!
//! Limits: the floor is local to the bin, not the cell; a plan whose slices share no
//! directions (a scattered adaptive plan) gives few triples, and then only the rules' own u
//! (`uncertainty::beyond`, `between`) applies. Within a slice the cells' place in the gaps is
//! read from the slice's own measured azimuths at the two measured θr rows around the cell
//! and its measured θr (any azimuth), so a scattered slice, whose rows hold few azimuths,
//! counts its cells as mid-gap more often than a grid's; the slices' cubic Shepard, not
//! linear, makes the cells, and is usually closer than the linear prediction this floor
//! assumes (a floor that errs high rather than low).

use std::collections::HashMap;

use super::combine::{theta_i_weights, Combine, MAX_GRAZING_SLOPE};
use crate::interp::halfvec::{self, Guide};
use crate::interp::lobe::{grazing_t, RetroLobe};
use crate::raw::Sample;
use crate::tabulate::key;

/// φr bin edges (degrees): retro side, near it, the sides, near specular, specular side.
const PHR_EDGES: [f64; 4] = [10.0, 45.0, 135.0, 170.0];
/// θr bin edges (degrees).
const TR_EDGES: [f64; 4] = [40.0, 70.0, 80.0, 86.0];
const NP: usize = PHR_EDGES.len() + 1;
const NT: usize = TR_EDGES.len() + 1;
/// Fewer errors than this in a bin: it takes its θr band's pooled value.
const MIN_IN_BIN: usize = 3;
/// The share of the guide's departure from the line across a gap that enters the floor
/// within a slice ([`LeaveOut::within_slice`]). Chosen on the tuning set: ½ and 1 cover its
/// r-table cells alike (61 / 57 % and 62 / 58 % on the paper / 40 % plan), but with 1 the
/// glossy asphalt's Q0 on the 40 % plan states u = 305 % where it is 1.2 % off (½: 35 %).
const DEPARTURE: f64 = 0.5;

/// A measured cell: its direction's key (φr, θr), θi, φr, θr, ln R.
type Cell = ((i64, i64), f64, f64, f64, f64);

/// The floors, per bin: u of ln q per unit Δt beyond the last slice, and u at the midpoint
/// between two slices.
#[derive(Debug, Clone)]
pub(super) struct LeaveOut {
    per_dt: [f64; NP * NT],
    midpoint: [f64; NP * NT],
    /// Within a slice: the midpoint floor along φr and along θr.
    azimuth: [f64; NP * NT],
    polar: [f64; NP * NT],
}

/// Midpoint floors of linear interpolation along a run of (x, ln R, bin) sorted in x, with
/// the three readings' noise `var` taken out: a quarter of the miss at each inner point, in
/// that point's bin.
fn midpoint_misses(run: &[(f64, f64, usize)], var: f64, out: &mut Vec<(usize, f64)>) {
    for w in run.windows(3) {
        let (x0, x1, x2) = (w[0].0, w[1].0, w[2].0);
        if x2 <= x0 {
            continue;
        }
        let u = (x1 - x0) / (x2 - x0);
        let e = w[1].1 - ((1.0 - u) * w[0].1 + u * w[2].1);
        let noise = var * (1.0 + (1.0 - u).powi(2) + u * u);
        out.push((w[1].2, 0.25 * (e * e - noise).max(0.0).sqrt()));
    }
}

/// The midpoint misses along lines within each slice: `cells` grouped by θi's key (as the
/// tabulation keys slices: measured angles that jitter in their last digits stay one slice)
/// and by `line`, the direction key held fixed along the line, ordered by `x`; lines whose
/// first cell `skip` names are left out.
fn within_slices(
    cells: &mut [Cell],
    line: impl Fn(&Cell) -> i64,
    x: impl Fn(&Cell) -> f64,
    skip: impl Fn(&Cell) -> bool,
    var: f64,
    out: &mut Vec<(usize, f64)>,
) {
    let ti_key = |c: &Cell| key(c.1, 0.0, 0.0).0;
    cells.sort_by(|a, b| {
        ti_key(a)
            .cmp(&ti_key(b))
            .then(line(a).cmp(&line(b)))
            .then(x(a).total_cmp(&x(b)))
    });
    for run in cells.chunk_by(|a, b| ti_key(a) == ti_key(b) && line(a) == line(b)) {
        if skip(&run[0]) {
            continue;
        }
        let xs: Vec<(f64, f64, usize)> = run.iter().map(|c| (x(c), c.4, bin(c.2, c.3))).collect();
        midpoint_misses(&xs, var, out);
    }
}

/// Where each of `out` (ascending) lies in the gaps of `measured` (ascending): the two
/// measured values around it and its place w between them (w = 0 on a measured value), or
/// None outside their range. A merge walk, O(n + m).
fn gap_brackets(measured: &[f64], out: &[f64]) -> Vec<Option<(f64, f64, f64)>> {
    let mut i = 0;
    out.iter()
        .map(|&x| {
            while i + 1 < measured.len() && measured[i + 1] <= x {
                i += 1;
            }
            match (measured.get(i), measured.get(i + 1)) {
                (Some(&a), _) if (x - a).abs() < 1e-9 => Some((a, a, 0.0)),
                (Some(&a), Some(&b)) if a <= x && x <= b && b > a => {
                    Some((a, b, (x - a) / (b - a)))
                }
                _ => None,
            }
        })
        .collect()
}

/// 4w(1 − w) of each of `out` (ascending) in the gaps of `measured` (ascending): 0 on a
/// measured value, 1 midway between two, and 1 outside their range (no neighbour on one side:
/// the cell is as undecided as a midpoint).
fn gap_weights(measured: &[f64], out: &[f64]) -> Vec<f64> {
    gap_brackets(measured, out)
        .into_iter()
        .map(|g| g.map_or(1.0, |(_, _, w)| 4.0 * w * (1.0 - w)))
        .collect()
}

/// A mirrored azimuth (−φr or 360° − φr, as [`LeaveOut::within_slice`] lists them) back on
/// 0…180°: the guide depends on φr through its cosine only, so it is the same direction.
fn unmirrored(phr: f64) -> f64 {
    if phr < 0.0 {
        -phr
    } else if phr > 180.0 {
        360.0 - phr
    } else {
        phr
    }
}

/// The guide's departure at each output azimuth `phr` of the measured ring θr = `t` of the
/// slice at θi = `ti`, whose measured azimuths (mirrored, ascending) are `azimuths`: |w·ln G
/// at the cell − the line between its values at the measured azimuths around it|, or, where
/// the cell's azimuth was measured on rings above and below it (`columns`: the measured θr
/// per φr key), the smaller of that and the same along θr (the data beside the cell in
/// either direction show what the guide puts there); 0 on a measured azimuth and outside
/// the measured ones.
fn guide_departure(
    g: &Guide,
    ti: f64,
    t: f64,
    azimuths: &[f64],
    columns: &HashMap<i64, Vec<f64>>,
    phr: &[f64],
) -> Vec<f64> {
    gap_brackets(azimuths, phr)
        .iter()
        .zip(phr)
        .map(|(b, &p)| match *b {
            Some((a, b, w)) if w > 0.0 => {
                let here = g.ln_at(ti, p, t);
                let line =
                    (1.0 - w) * g.ln_at(ti, unmirrored(a), t) + w * g.ln_at(ti, unmirrored(b), t);
                let along_phr = (here - line).abs();
                let along_tr = columns
                    .get(&key(0.0, p, 0.0).1)
                    .and_then(|c| gap_brackets(c, &[t])[0])
                    .filter(|b| b.2 > 0.0)
                    .map(|(a, b, w)| {
                        let line = (1.0 - w) * g.ln_at(ti, p, a) + w * g.ln_at(ti, p, b);
                        (here - line).abs()
                    });
                along_tr.map_or(along_phr, |d| d.min(along_phr))
            }
            _ => 0.0,
        })
        .collect()
}

fn bin(phr: f64, tr: f64) -> usize {
    let p = PHR_EDGES.partition_point(|&e| e <= phr);
    let t = TR_EDGES.partition_point(|&e| e <= tr);
    t * NP + p
}

/// Root mean squares per bin, sparse bins filled from their θr band, then from all.
fn pooled(errors: &[(usize, f64)]) -> [f64; NP * NT] {
    let mut sum = [0.0; NP * NT];
    let mut count = [0usize; NP * NT];
    for &(b, e) in errors {
        sum[b] += e * e;
        count[b] += 1;
    }
    let all_n: usize = count.iter().sum();
    let all = if all_n > 0 {
        (sum.iter().sum::<f64>() / all_n as f64).sqrt()
    } else {
        0.0
    };
    let mut out = [0.0; NP * NT];
    for t in 0..NT {
        let band = t * NP..(t + 1) * NP;
        let band_n: usize = count[band.clone()].iter().sum();
        let band_rms = if band_n >= MIN_IN_BIN {
            (sum[band.clone()].iter().sum::<f64>() / band_n as f64).sqrt()
        } else {
            all
        };
        for b in band {
            out[b] = if count[b] >= MIN_IN_BIN {
                (sum[b] / count[b] as f64).sqrt()
            } else {
                band_rms
            };
        }
    }
    out
}

impl LeaveOut {
    /// From the slices the completion grids (θi increasing), its lobe and guide, and the
    /// relative noise σ.
    pub(super) fn assess(
        slices: &[(f64, &[Sample])],
        lobe: Option<&RetroLobe>,
        guide: Option<&Guide>,
        sigma: f64,
    ) -> LeaveOut {
        // (direction key, θi, φr, θr, ln R), sorted by direction then θi.
        let mut cells: Vec<Cell> = slices
            .iter()
            .flat_map(|(_, nodes)| nodes.iter())
            .filter(|s| s.q > 0.0)
            .map(|s| {
                let k = key(s.ti, s.phr, s.tr);
                let r =
                    halfvec::ln_smooth(s, lobe) - guide.map_or(0.0, |g| g.ln_at(s.ti, s.phr, s.tr));
                ((k.1, k.2), s.ti, s.phr, s.tr, r)
            })
            .collect();
        cells.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let var = sigma * sigma;
        let (mut ext, mut mid) = (Vec::new(), Vec::new());
        // Within each slice: lines along φr at one θr (θr = 0 and θi = 0, where the azimuth
        // means nothing, left out), then along θr at one φr.
        let (mut az, mut po) = (Vec::new(), Vec::new());
        let mut by_slice = cells.clone();
        within_slices(
            &mut by_slice,
            |c| c.0 .1,
            |c| c.2,
            |c| c.0 .1 == 0 || c.1 == 0.0,
            var,
            &mut az,
        );
        within_slices(&mut by_slice, |c| c.0 .0, |c| c.3, |_| false, var, &mut po);
        for run in cells.chunk_by(|a, b| a.0 == b.0) {
            if run.len() < 3 {
                continue;
            }
            let (phr, tr) = (run[0].2, run[0].3);
            let b = bin(phr, tr);
            let ti: Vec<f64> = run.iter().map(|c| c.1).collect();
            let r: Vec<f64> = run.iter().map(|c| c.4).collect();
            let n = run.len();
            // The last slice from those below it, by the completion's own continuation.
            if let Combine::Grazing(a, c, dt) = theta_i_weights(&ti[..n - 1], ti[n - 1]) {
                let base = grazing_t(ti[c]) - grazing_t(ti[a]);
                if dt > 0.0 && base > 0.0 {
                    let slope = ((r[c] - r[a]) / base).clamp(-MAX_GRAZING_SLOPE, MAX_GRAZING_SLOPE);
                    let e = r[n - 1] - (r[c] + slope * dt);
                    let k = dt / base;
                    let noise = var * (1.0 + (1.0 + k).powi(2) + k * k);
                    ext.push((b, (e * e - noise).max(0.0).sqrt() / dt));
                }
            }
            let along: Vec<(f64, f64, usize)> =
                ti.iter().zip(&r).map(|(&t, &v)| (t, v, b)).collect();
            midpoint_misses(&along, var, &mut mid);
        }
        LeaveOut {
            per_dt: pooled(&ext),
            midpoint: pooled(&mid),
            azimuth: pooled(&az),
            polar: pooled(&po),
        }
    }

    /// The floor of u within the slice at θi = `ti` holding `nodes`, at every cell of the
    /// output axes `phr` × `tr`, θr-major (index k·nφ + j, as a slice grid's): the azimuth
    /// floor times the cell's place in the gap between the measured azimuths of the two
    /// measured θr rows around it (the larger of the two; the row itself on a measured θr),
    /// and the θr floor times its place between the measured rows, in quadrature. Azimuths
    /// are mirrored across the lighting plane (φr → −φr, 360° − φr) and rings across the
    /// normal (θr → −θr), as the slices' surfaces are.
    ///
    /// With a specular `guide`, on a measured ring, its departure from the line between the
    /// ring's measured azimuths around the cell is added in quadrature ([`DEPARTURE`] of it):
    /// the guide's w·ln G at the cell less what linear interpolation of it between those two
    /// azimuths gives — or, where the cell's azimuth was measured on rings above and below,
    /// the smaller of that and the same departure along θr between them. The completion with
    /// the guide and the one without it (w = 0, ln S interpolated alone) both hold every
    /// measured value, and between measured values they differ by about this much: what the
    /// guide puts there the data beside the cell do not show. The case: a lobe narrower than
    /// the step between measured azimuths at grazing, where (θh, θd) sweep θh from 4.5° to
    /// 54° between φr = 180° and 165° at θi = 80°, θr = 89°, and G there is the penalty's
    /// continuation from other θd (the fresh aged asphalt on the 40 % plan: +40 % at
    /// φr = 176° with u 1.4 %, now 47 %). The leave-out misses above cannot see it: they are
    /// taken at measured nodes, where the guide was fitted. Off the measured rings the θr
    /// floor holds; a departure there from rows that do not hold the cell's azimuth put
    /// u = 55–165 % on S1 of the tuning asphalts on the 40 % plan, whose S1 is within 3 %.
    pub(super) fn within_slice(
        &self,
        ti: f64,
        nodes: &[Sample],
        phr: &[f64],
        tr: &[f64],
        guide: Option<&Guide>,
    ) -> Vec<f64> {
        // Per measured θr row: its key, θr, mirrored azimuths and its cells' gap weights.
        let mut rows: Vec<(i64, f64, Vec<f64>, Vec<f64>)> = Vec::new();
        let mut keyed: Vec<(i64, f64, f64)> = nodes
            .iter()
            .map(|s| (key(s.ti, s.phr, s.tr).2, s.tr, s.phr))
            .collect();
        keyed.sort_by(|a, b| a.0.cmp(&b.0).then(a.2.total_cmp(&b.2)));
        for run in keyed.chunk_by(|a, b| a.0 == b.0) {
            let p: Vec<f64> = run.iter().map(|c| c.2).collect();
            let mut m: Vec<f64> = p
                .iter()
                .map(|&x| -x)
                .chain(p.iter().copied())
                .chain(p.iter().map(|&x| 360.0 - x))
                .collect();
            m.sort_by(f64::total_cmp);
            m.dedup_by(|a, b| a.to_bits() == b.to_bits());
            // θi = 0 and the θr = 0 row: the azimuth means nothing there.
            let azimuth_free = ti == 0.0 || run[0].0 == 0;
            let g = if azimuth_free {
                vec![0.0; phr.len()]
            } else {
                gap_weights(&m, phr)
            };
            if azimuth_free {
                m.clear();
            }
            rows.push((run[0].0, run[0].1, m, g));
        }
        let mut rings: Vec<f64> = rows.iter().flat_map(|r| [-r.1, r.1]).collect();
        rings.sort_by(f64::total_cmp);
        rings.dedup_by(|a, b| a.to_bits() == b.to_bits());
        let g_tr = gap_weights(&rings, tr);
        let np = phr.len();
        let guide = guide.filter(|g| g.weight > 0.0);
        // The measured θr at each measured azimuth (by φr's key), ascending.
        let mut columns: HashMap<i64, Vec<f64>> = HashMap::new();
        if guide.is_some() {
            for s in nodes {
                columns
                    .entry(key(s.ti, s.phr, s.tr).1)
                    .or_default()
                    .push(s.tr);
            }
            for c in columns.values_mut() {
                c.sort_by(f64::total_cmp);
            }
        }
        let mut out = vec![0.0; tr.len() * np];
        for (k, (&t, row)) in tr.iter().zip(out.chunks_mut(np)).enumerate() {
            // The measured rows around this θr: itself alone if it is one.
            let above = rows.partition_point(|r| r.1 < t - 1e-9);
            let around: Vec<usize> = if rows.get(above).is_some_and(|r| r.1 <= t + 1e-9) {
                vec![above]
            } else {
                [above.checked_sub(1), (above < rows.len()).then_some(above)]
                    .into_iter()
                    .flatten()
                    .collect()
            };
            // The guide's departure, on a measured ring only.
            let on_row = match around[..] {
                [r] if guide.is_some() => Some(r),
                _ => None,
            };
            let departure = match (guide, on_row) {
                (Some(g), Some(r)) => guide_departure(g, ti, t, &rows[r].2, &columns, phr),
                _ => Vec::new(),
            };
            for (j, (&p, cell)) in phr.iter().zip(row.iter_mut()).enumerate() {
                let g_phr = around.iter().map(|&r| rows[r].3[j]).fold(0.0, f64::max);
                let b = bin(p, t);
                let (a, p) = (self.azimuth[b] * g_phr, self.polar[b] * g_tr[k]);
                let d = departure.get(j).map_or(0.0, |d| DEPARTURE * d);
                *cell = (a * a + p * p + d * d).sqrt();
            }
        }
        out
    }

    /// The floor of u for a cell `dt` beyond the last slice, at `(phr, tr)`.
    pub(super) fn beyond(&self, phr: f64, tr: f64, dt: f64) -> f64 {
        self.per_dt[bin(phr, tr)] * dt.abs()
    }

    /// The floor of u between two slices, weight `wa` on the lower, at `(phr, tr)`.
    pub(super) fn between(&self, phr: f64, tr: f64, wa: f64) -> f64 {
        self.midpoint[bin(phr, tr)] * 4.0 * wa * (1.0 - wa)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slices_of(q: impl Fn(f64, f64, f64) -> f64) -> Vec<Sample> {
        let mut out = Vec::new();
        for i in 0..=8 {
            let ti = 10.0 * i as f64;
            for j in 0..=18 {
                for k in 0..=17 {
                    let (phr, tr) = (10.0 * j as f64, 5.0 * k as f64);
                    out.push(Sample {
                        ti,
                        phr,
                        tr,
                        q: q(ti, phr, tr),
                    });
                }
            }
        }
        out
    }

    fn assess(samples: &[Sample]) -> LeaveOut {
        let slices = crate::tabulate::slices(samples);
        LeaveOut::assess(&slices, None, None, 0.0)
    }

    #[test]
    fn a_surface_linear_in_the_grazing_variable_leaves_no_floor_and_a_rise_does() {
        // ln q linear in t(θi): the continuation is exact.
        let flat = assess(&slices_of(|ti, _, tr| {
            0.05 * (0.3 * grazing_t(ti) + tr / 300.0).exp()
        }));
        assert!(flat.beyond(90.0, 60.0, 1.0) < 1e-9);
        // A rise steepening toward grazing: the top slice is under-predicted.
        let rising = assess(&slices_of(|ti, _, _| {
            0.05 * (1.0 + 4.0 * (ti / 80.0).powi(8))
        }));
        assert!(rising.beyond(90.0, 60.0, 1.0) > 0.05, "{rising:?}");
        assert!(rising.between(90.0, 60.0, 0.5) > 0.0);
    }

    #[test]
    fn a_surface_curved_in_azimuth_gets_a_floor_between_its_measured_azimuths_only() {
        // ln q linear in φr and θr within each slice: linear interpolation is exact, no floor.
        let linear =
            |ti: f64, phr: f64, tr: f64| 0.05 * (ti / 200.0 + phr / 300.0 + tr / 400.0).exp();
        // A ridge toward the specular side, curved in φr: the floor appears between azimuths.
        let ridge = |ti: f64, phr: f64, tr: f64| {
            0.05 * (1.0 + 3.0 * (-((180.0 - phr) / 15.0).powi(2)).exp() * (tr / 85.0).powi(2))
                * (1.0 + ti / 400.0)
        };
        let (phr, tr) = ([170.0, 175.0, 180.0], [60.0, 62.5, 65.0]);
        for (q, curved) in [
            (&linear as &dyn Fn(f64, f64, f64) -> f64, false),
            (&ridge, true),
        ] {
            let samples = slices_of(q);
            let l = assess(&samples);
            let slice: Vec<Sample> = samples.iter().filter(|s| s.ti == 40.0).copied().collect();
            let f = l.within_slice(40.0, &slice, &phr, &tr, None);
            // Measured azimuth on a measured ring: no floor, curved or not.
            assert_eq!(f[0], 0.0);
            assert_eq!(f[2], 0.0);
            // Mid-gap in φr (175°) on a measured ring, and mid-gap in θr (62.5°).
            if curved {
                assert!(f[1] > 0.01, "{f:?}");
                assert!(f[3] > 0.0, "{f:?}");
            } else {
                assert!(f.iter().all(|&v| v < 1e-9), "{f:?}");
            }
        }
        // θi read with jitter in its last digits (a measured angle): the same slices.
        let exact = assess(&slices_of(ridge));
        let jittered: Vec<Sample> = slices_of(ridge)
            .into_iter()
            .enumerate()
            .map(|(n, s)| Sample {
                // Along each row of azimuths (18 θr per φr in `slices_of`).
                ti: s.ti + 1e-7 * ((n / 18) % 3) as f64,
                ..s
            })
            .collect();
        let j = assess(&jittered);
        // (Equal to a per cent: the jitter moves the values by parts in 10⁷; a slice split in
        // three by it would leave runs of every third azimuth, gaps three times as wide.)
        for (a, b) in j.azimuth.iter().zip(&exact.azimuth) {
            assert!(
                (a - b).abs() <= 0.01 * b.abs(),
                "{:?} / {:?}",
                j.azimuth,
                exact.azimuth
            );
        }
        assert!(exact.azimuth.iter().any(|&v| v > 0.0));
        // θi = 0: the azimuth means nothing, only the θr gaps count.
        let samples = slices_of(ridge);
        let l = assess(&samples);
        let normal: Vec<Sample> = samples.iter().filter(|s| s.ti == 0.0).copied().collect();
        let f = l.within_slice(0.0, &normal, &phr, &tr, None);
        assert_eq!(f[1], 0.0, "{f:?}");
    }

    #[test]
    fn gap_weights_are_zero_on_measured_values_one_midway_and_outside() {
        let g = gap_weights(&[0.0, 10.0, 20.0], &[-5.0, 0.0, 2.5, 5.0, 10.0, 20.0, 25.0]);
        assert_eq!(g, vec![1.0, 0.0, 0.75, 1.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn the_guide_bending_between_measured_azimuths_raises_the_floor_there_only() {
        // A specular lobe narrow in θh (3°) on a diffuse base, on the grid of `slices_of`:
        // at θi = θr = 80° it falls from its peak at φr = 180° to nothing at 170°.
        let q = |ti: f64, phr: f64, tr: f64| {
            let (h, _) = crate::angles::half_angles(ti, phr, tr);
            0.02 + 50.0 * (-(h / 3.0).powi(2)).exp()
        };
        let samples = slices_of(q);
        let guide = crate::interp::halfvec::fit(&samples, None).expect("a guide fits");
        assert!(
            guide.weight > 0.0,
            "the gate keeps the guide on a lobe of θh alone"
        );
        let l = LeaveOut::assess(&crate::tabulate::slices(&samples), None, Some(&guide), 0.0);
        let slice: Vec<Sample> = samples.iter().filter(|s| s.ti == 80.0).copied().collect();
        let (phr, tr) = ([170.0, 175.0, 180.0], [80.0]);
        let with = l.within_slice(80.0, &slice, &phr, &tr, Some(&guide));
        let without = l.within_slice(80.0, &slice, &phr, &tr, None);
        // On the measured azimuths of the measured ring: nothing, guide or not.
        for f in [&with, &without] {
            assert_eq!((f[0], f[2]), (0.0, 0.0), "{f:?}");
        }
        // Between them the guide rises by ln 50-odd toward the peak: half its bend is added.
        assert!(with[1] > without[1] + 0.5, "{with:?} against {without:?}");
    }
}
