//! One θi slice of the hemisphere method: its nodes on the azimuthal-equidistant disk (mirrored
//! near the lighting plane, the pole merged, the lobe subtracted, ln S floored), the cubic
//! Shepard through them, and its evaluation and PCHIP resampling onto the output (φr, θr) grid.

use std::sync::Arc;

use crate::angles::{angle_between, light_dir, view_dir_trig};
use crate::complete::warning::Warning;
use crate::interp::halfvec::Guide;
use crate::interp::lobe::{grazing_t, RetroLobe};
use crate::interp::pchip;
use crate::interp::shepard::{
    inverse_distance, CubicShepard, Params, ShepardError, ShepardGeometry,
};
use crate::interp::smooth::Smoother;
use crate::raw::Sample;
use crate::tabulate;

/// S = q − L is kept above this fraction of q (noise at a lobe's peak must not make ln S
/// undefined).
const SMOOTH_FLOOR: f64 = 0.05;
/// Nodes within this azimuth (degrees) of the lighting plane are mirrored across it.
const MIRROR_BAND: f64 = 45.0;
/// Nodes per nodal fit and per weight radius. Smaller than Scilab's 17 and 30: ln S is smooth
/// once the lobe is out, the mirrored disks are dense, and the fits are most of the run time.
const FIT_NODES: usize = 13;
const WEIGHT_NODES: usize = 20;
/// At θi = 0 each measured ring's mean is set at this many azimuths round the disk.
const RING_AZIMUTHS: usize = 36;
/// The lobe is left out (at the nodes and in the table) beyond the retro angle where it falls
/// below this fraction of its peak.
pub(super) const LOBE_CUT: f64 = 1e-9;

/// A gridded slice and the warning its gridding gave, if any.
pub(super) type GriddedSlice = (SliceGrid, Option<Warning>);

/// One θi slice of the smooth part, resampled on the output (φr, θr) grid.
pub(super) struct SliceGrid {
    pub(super) ti: f64,
    /// ln S on the output grid, θr-major (index k·nφ + j: a θr row is contiguous in φr, as
    /// the combination along θi reads it); NaN where θr > tr_max.
    pub(super) ln_s: Vec<f64>,
}

/// The smallest and largest of `f`.
fn value_range(f: &[f64]) -> (f64, f64) {
    f.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        })
}

/// At θi = 0 the light is along the normal and the azimuth means nothing: every φr is the same
/// geometry, so each θr column takes its mean over φr.
fn azimuth_mean_at_normal(ti: f64, ln_s: &mut [f64], np: usize, nt: usize) {
    if ti != 0.0 {
        return;
    }
    for k in 0..nt {
        let row = &mut ln_s[k * np..(k + 1) * np];
        if row[0].is_finite() {
            let mean = row.iter().sum::<f64>() / np as f64;
            row.fill(mean);
        }
    }
}

/// The largest θr a slice answers for: its own data's largest θr, or every θr when its data
/// reach the top of all the data (`tr_top`).
pub(super) fn slice_reach(nodes: &[Sample], tr_top: f64) -> f64 {
    let tr_max = nodes.iter().map(|s| s.tr).fold(0.0, f64::max);
    if tr_max >= tr_top - 1e-9 {
        f64::INFINITY
    } else {
        tr_max
    }
}

/// One slice's smooth part at its nodes, in disk coordinates, and the points where the
/// interpolant is evaluated to grid it (see [`prepare_slice`]).
pub(super) struct SliceNodes {
    pub(super) ti: f64,
    pub(super) x: Vec<f64>,
    pub(super) y: Vec<f64>,
    /// ln S at the nodes, and its range.
    pub(super) f: Vec<f64>,
    pub(super) lo: f64,
    pub(super) hi: f64,
    /// Indices of the mirrored twins in x, y, f; each comes right after its original (at
    /// θi = 0, after its original or another twin of it: a ring set all round the disk).
    pub(super) twins: Vec<usize>,
    pub(super) params: Params,
    /// Where the interpolant is evaluated, in disk coordinates (θr clamped to the slice's
    /// largest), in the order `finish_slice` evaluates them.
    pub(super) points: Vec<(f64, f64)>,
    /// Evaluated on the output grid itself; otherwise on the intermediate grid `phis` ×
    /// `thetas` (at the entries `mid_needed`), then resampled.
    pub(super) direct: bool,
    pub(super) phis: Vec<f64>,
    pub(super) thetas: Vec<f64>,
    pub(super) mid_needed: Vec<bool>,
    /// Output columns asked for (φr), and the asked θr columns this slice covers.
    pub(super) want_phr: Vec<usize>,
    pub(super) want_tr: Vec<usize>,
}

impl SliceNodes {
    /// Whether the interpolant of `other` has this one's geometry: the same nodes (to the
    /// bit), parameters and evaluation points. Then one [`ShepardGeometry`] serves both.
    pub(super) fn same_geometry(&self, other: &SliceNodes) -> bool {
        let bits = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits())
        };
        let point_bits = |a: &[(f64, f64)], b: &[(f64, f64)]| {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(u, v)| u.0.to_bits() == v.0.to_bits() && u.1.to_bits() == v.1.to_bits())
        };
        self.params.nc == other.params.nc
            && self.params.nw == other.params.nw
            && bits(&self.x, &other.x)
            && bits(&self.y, &other.y)
            && self.twins == other.twins
            && point_bits(&self.points, &other.points)
    }

    /// The smoother of this slice's nodes but the mirrored twins (`--method smoothed`), which
    /// slices of the same geometry share.
    pub(super) fn smoother(&self) -> Smoother {
        let mut is_twin = vec![false; self.x.len()];
        for &t in &self.twins {
            is_twin[t] = true;
        }
        let originals: Vec<usize> = (0..self.x.len()).filter(|&i| !is_twin[i]).collect();
        Smoother::new(&self.x, &self.y, &originals)
    }

    /// ln S at the nodes smoothed by `smoother` (this slice's, or one of the same geometry):
    /// each original node over its neighbours, twins included, moved by at most `max_change`;
    /// each twin then takes its original's value. The range is that of the smoothed values.
    pub(super) fn smooth_with(&mut self, smoother: &Smoother, max_change: f64) {
        let smoothed = smoother.apply(&self.f);
        for (&i, v) in smoother.nodes().iter().zip(smoothed) {
            self.f[i] += (v - self.f[i]).clamp(-max_change, max_change);
        }
        for &t in &self.twins {
            self.f[t] = self.f[t - 1];
        }
        (self.lo, self.hi) = value_range(&self.f);
    }

    /// The interpolant's node geometry, which slices of the same geometry share.
    pub(super) fn geometry(&self) -> Result<Arc<ShepardGeometry>, ShepardError> {
        ShepardGeometry::for_points(&self.x, &self.y, self.params, &self.points)
    }
}

/// The cosine and sine of the last azimuth asked for, kept for the next ask: loops over
/// directions sorted by φr pay for one pair per azimuth (the same values as computing each).
#[derive(Default)]
struct AzimuthTrig {
    pub(super) last: Option<(f64, (f64, f64))>,
}

impl AzimuthTrig {
    pub(super) fn of(&mut self, phr: f64) -> (f64, f64) {
        match self.last {
            Some((p, cs)) if p.to_bits() == phr.to_bits() => cs,
            _ => {
                let cs = (phr.to_radians().cos(), phr.to_radians().sin());
                self.last = Some((phr, cs));
                cs
            }
        }
    }
}

/// sin θr, cos θr and the grazing variable t(θr) of each distinct θr of a slice's nodes,
/// computed once each (the values `angles::view_dir` and `lobe::grazing_t` compute).
struct PolarTrig {
    pub(super) tr: Vec<f64>,
    pub(super) values: Vec<(f64, f64, f64)>,
}

impl PolarTrig {
    pub(super) fn new(nodes: &[Sample]) -> PolarTrig {
        let mut tr: Vec<f64> = nodes.iter().map(|s| s.tr).collect();
        tr.sort_by(f64::total_cmp);
        tr.dedup_by(|a, b| a.to_bits() == b.to_bits());
        let values = tr
            .iter()
            .map(|&t| {
                let r = t.to_radians();
                (r.sin(), r.cos(), grazing_t(t))
            })
            .collect();
        PolarTrig { tr, values }
    }

    /// The values for `tr`, one of the nodes' θr.
    pub(super) fn of(&self, tr: f64) -> (f64, f64, f64) {
        let i = self
            .tr
            .binary_search_by(|v| v.total_cmp(&tr))
            .expect("a θr of the slice's nodes");
        self.values[i]
    }
}

/// Prepares one slice for gridding its ln S on the output columns `want_phr` × `want_tr`
/// (indices into the full output axes `phr_out`, `tr_out`): the smooth part at the nodes and
/// the evaluation points. [`finish_slice`] grids it.
///
/// A slice answers up to the largest θr it has data for; a slice that reaches the largest θr
/// of all the data (`tr_top`) also answers beyond it, holding its last value (no slice has
/// data there, and q·cos θr vanishes at 90° anyway).
///
/// Every choice (the intermediate grid, direct evaluation or resampling) depends on the full
/// axes only, and the values asked for are computed from exactly the data and nodal fits the
/// full grid would use for them (PCHIP stencils, `CubicShepard::for_points`), so a restricted
/// grid's values are bit-identical to the full grid's.
#[allow(clippy::too_many_arguments)]
pub(super) fn prepare_slice(
    ti: f64,
    nodes: &[Sample],
    lobe: Option<&RetroLobe>,
    guide: Option<&Guide>,
    phr_out: &[f64],
    tr_out: &[f64],
    tr_top: f64,
    want_phr: &[usize],
    want_tr: &[usize],
) -> SliceNodes {
    // Smooth part at the nodes; the pole merged into one node.
    let mut pole: Vec<f64> = Vec::new();
    // At θi = 0: (θr key, θr, value) of each node off the pole.
    let mut rings: Vec<(i64, f64, f64)> = Vec::new();
    let (mut x, mut y, mut f) = (Vec::new(), Vec::new(), Vec::new());
    // Indices of the mirrored twins in x, y, f.
    let mut twins: Vec<usize> = Vec::new();
    let floor = nodes
        .iter()
        .map(|s| s.q)
        .filter(|&q| q > 0.0)
        .fold(f64::INFINITY, f64::min);
    let floor = if floor.is_finite() {
        floor * SMOOTH_FLOOR
    } else {
        1e-9
    };
    let mut tr_max: f64 = 0.0;
    // The lobe is left out beyond its reach (`LOBE_CUT`), as in the table fill; the retro
    // angle is at least |θr − θi|, so most nodes need no trigonometry.
    let lobe_reach = lobe.map_or(0.0, |l| l.reach(LOBE_CUT));
    // Nodes come sorted by φr: its cosine and sine are computed once per azimuth, those of
    // θr (with the grazing variable) once per distinct θr.
    let mut trig = AzimuthTrig::default();
    let polar = PolarTrig::new(nodes);
    let (light, t_i) = (light_dir(ti), grazing_t(ti));
    for s in nodes {
        let l = match lobe {
            Some(l) if (s.tr - ti).abs() <= lobe_reach => {
                // `RetroLobe::value(ti, φr, θr)`, its trigonometry from the caches.
                let ((cp, sp), (st, ct, t_r)) = (trig.of(s.phr), polar.of(s.tr));
                let view = view_dir_trig((st, ct), (cp, sp));
                l.value_at(t_i, t_r, angle_between(light, view))
            }
            _ => 0.0,
        };
        let smooth = (s.q - l).max(SMOOTH_FLOOR * s.q).max(floor);
        // The remainder ln R = ln S − w·ln G: what the specular guide does not hold.
        let v = smooth.ln() - guide.map_or(0.0, |g| g.ln_at(ti, s.phr, s.tr));
        tr_max = tr_max.max(s.tr);
        if s.tr == 0.0 {
            pole.push(v);
            continue;
        }
        if ti == 0.0 {
            rings.push((tabulate::key(s.tr, 0.0, 0.0).0, s.tr, v));
            continue;
        }
        let (c, sn) = trig.of(s.phr);
        x.push(s.tr * c);
        y.push(s.tr * sn);
        f.push(v);
        // Mirrored across the lighting plane: the twins near φr = 0 and 180 are what surround
        // the retro point and the specular side; far from the plane they never reach a
        // neighbourhood that matters, and would only cost fitting time.
        if s.phr > 0.0 && s.phr < 180.0 && !(MIRROR_BAND..=180.0 - MIRROR_BAND).contains(&s.phr) {
            twins.push(x.len());
            x.push(s.tr * c);
            y.push(-s.tr * sn);
            f.push(v);
        }
    }
    // At θi = 0 every azimuth is one geometry: each ring's nodes averaged and set all round
    // the disk, so that no part of it is far from a measured ring (a plan that measured a
    // ring at two azimuths left the far side of the disk to the rings below: the 40 % plan's
    // (0, ·, 89) read the θr = 88 value, +73 % on a surface darkening toward grazing).
    rings.sort_by_key(|r| r.0);
    for ring in rings.chunk_by(|a, b| a.0 == b.0) {
        let n = ring.len() as f64;
        let (t, v) = (ring[0].1, ring.iter().map(|r| r.2).sum::<f64>() / n);
        for a in 0..RING_AZIMUTHS {
            if a > 0 {
                twins.push(x.len());
            }
            let phi = (360.0 * a as f64 / RING_AZIMUTHS as f64).to_radians();
            x.push(t * phi.cos());
            y.push(t * phi.sin());
            f.push(v);
        }
    }
    if !pole.is_empty() {
        x.push(0.0);
        y.push(0.0);
        f.push(pole.iter().sum::<f64>() / pole.len() as f64);
    }
    let (lo, hi) = value_range(&f);
    let n1 = x.len().saturating_sub(1);
    let params = Params {
        nc: FIT_NODES.min(n1),
        nw: WEIGHT_NODES.min(n1),
    };
    let reach = slice_reach(nodes, tr_top);
    // Where the interpolant is evaluated, in disk coordinates.
    // The disk coordinates of the direction (φr, θr), θr clamped to the slice's largest.
    let mut point = |p: f64, t: f64| {
        let t = t.min(tr_max);
        let (c, sn) = trig.of(p);
        (t * c, t * sn)
    };
    // Intermediate grid, where the interpolant is evaluated: φr every 10° and finer near the
    // lighting plane, θr every 5°, both plus the data's own values; PCHIP resamples
    // it to the output grid (ln S is smooth: the narrow retro lobe is not in it).
    let mut phis: Vec<f64> = (0..=18).map(|i| 10.0 * i as f64).collect();
    phis.extend([
        1.0, 2.0, 3.0, 4.0, 5.0, 7.5, 15.0, 165.0, 172.5, 175.0, 176.0, 177.0, 178.0, 179.0,
    ]);
    phis.extend(
        phr_out
            .iter()
            .copied()
            .filter(|&p| !(1.0..=179.0).contains(&p)),
    );
    // The slice's own azimuths too, so that measured values come back where they were measured.
    phis.extend(nodes.iter().map(|s| s.phr));
    let phis = tabulate::axis(phis);
    let top = if reach.is_finite() { tr_max } else { tr_top };
    let mut thetas: Vec<f64> = (0..=18)
        .map(|i| 5.0 * i as f64)
        .filter(|&t| t <= top)
        .collect();
    // The nodes' own θr: their distinct values are enough, unless two of them round to one
    // key (then the axis keeps whichever the nodes give first).
    let key = |t: f64| tabulate::key(t, 0.0, 0.0).0;
    if polar.tr.windows(2).all(|w| key(w[0]) != key(w[1])) {
        thetas.extend(&polar.tr);
    } else {
        thetas.extend(nodes.iter().map(|s| s.tr));
    }
    thetas.push(top);
    let thetas = tabulate::axis(thetas);
    let n_covered = tr_out.iter().filter(|&&t| t <= reach + 1e-9).count();
    // The output columns asked for that this slice covers.
    let want_tr: Vec<usize> = want_tr
        .iter()
        .copied()
        .filter(|&k| tr_out[k] <= reach + 1e-9)
        .collect();
    let (na, nb) = (phis.len(), thetas.len());
    let direct = phr_out.len() * n_covered <= na * nb;
    // The evaluation points, to fit only the nodal cubics they use.
    let mut mid_needed = vec![false; na * nb];
    let mut points: Vec<(f64, f64)> = Vec::new();
    if direct {
        for &j in want_phr {
            for &k in &want_tr {
                points.push(point(phr_out[j], tr_out[k]));
            }
        }
    } else {
        let mut rows = vec![false; na];
        let mut cols = vec![false; nb];
        for &j in want_phr {
            pchip::stencil(&phis, phr_out[j], |a| rows[a] = true);
        }
        for &k in &want_tr {
            pchip::stencil(&thetas, tr_out[k], |b| cols[b] = true);
        }
        for a in (0..na).filter(|&a| rows[a]) {
            for b in (0..nb).filter(|&b| cols[b]) {
                mid_needed[a * nb + b] = true;
                points.push(point(phis[a], thetas[b]));
            }
        }
    }
    SliceNodes {
        ti,
        x,
        y,
        f,
        lo,
        hi,
        twins,
        params,
        points,
        direct,
        phis,
        thetas,
        mid_needed,
        want_phr: want_phr.to_vec(),
        want_tr,
    }
}

/// Grids a prepared slice on its interpolant's geometry (built by [`SliceNodes::geometry`],
/// possibly for another slice of the same geometry); the entries of the slice grid not asked
/// for stay NaN.
pub(super) fn finish_slice(
    s: &SliceNodes,
    geometry: &Result<Arc<ShepardGeometry>, ShepardError>,
    phr_out: &[f64],
    tr_out: &[f64],
) -> GriddedSlice {
    let SliceNodes {
        ti,
        ref x,
        ref y,
        ref f,
        lo,
        hi,
        direct,
        ref phis,
        ref thetas,
        ref mid_needed,
        ref want_phr,
        ref want_tr,
        ..
    } = *s;
    let shepard = match geometry {
        Ok(g) => CubicShepard::from_geometry(g, f),
        Err(e) => Err(*e),
    };
    let warning = shepard
        .as_ref()
        .err()
        .map(|&cause| Warning::CoarseSlice { ti, cause });
    // The evaluation points, in the order `prepare_slice` listed them.
    let mut points = s.points.iter().copied();
    let mut next_point = || points.next().expect("one point per evaluation");
    let (na, nb) = (phis.len(), thetas.len());
    let value = |(px, py): (f64, f64)| {
        let v = match &shepard {
            Ok(s) => s
                .eval_limited(px, py)
                .unwrap_or_else(|| inverse_distance(x, y, f, px, py)),
            Err(_) => inverse_distance(x, y, f, px, py),
        };
        v.clamp(lo, hi)
    };
    let (np, nt) = (phr_out.len(), tr_out.len());
    let mut ln_s = vec![f64::NAN; phr_out.len() * nt];
    if direct {
        // A coarse output grid (the paper's): evaluate on it directly, no resampling.
        for &j in want_phr {
            for &k in want_tr {
                ln_s[k * np + j] = value(next_point());
            }
        }
    } else {
        let mut mid = vec![0.0; na * nb];
        for (i, m) in mid.iter_mut().enumerate() {
            if mid_needed[i] {
                *m = value(next_point());
            }
        }
        // Along θr to the covered output θr asked for, then along φr to the output φr (entries
        // outside the stencils are never read).
        let covered: Vec<f64> = want_tr.iter().map(|&k| tr_out[k]).collect();
        let nc = covered.len();
        let mut along_tr = vec![0.0; na * nc];
        for a in 0..na {
            pchip::eval_many(
                thetas,
                &mid[a * nb..(a + 1) * nb],
                &covered,
                &mut along_tr[a * nc..(a + 1) * nc],
            );
        }
        let phr_want: Vec<f64> = want_phr.iter().map(|&j| phr_out[j]).collect();
        let mut column = vec![0.0; na];
        let mut out = vec![0.0; phr_want.len()];
        for (b, &k) in want_tr.iter().enumerate() {
            for a in 0..na {
                column[a] = along_tr[a * nc + b];
            }
            pchip::eval_many(phis, &column, &phr_want, &mut out);
            for (&j, v) in want_phr.iter().zip(&out) {
                ln_s[k * np + j] = *v;
            }
        }
    }
    azimuth_mean_at_normal(ti, &mut ln_s, phr_out.len(), nt);
    (SliceGrid { ti, ln_s }, warning)
}
