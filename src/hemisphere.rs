//! gonio's default completion, `--method hemisphere`: log-q interpolation on the projected
//! hemisphere, a fitted retroreflective lobe, and constrained extension to grazing.
//!
//! Method (docs/method.md has the reasoning):
//! 1. The retro lobe L (see [`crate::interp::lobe`]) is fitted to the ring of data around the
//!    retro hole of every slice that surrounds it, with one shape for the whole material.
//! 2. What remains, S = q − L (floored at 5 % of q, so noise at the peak cannot make it
//!    negative), is smooth: it is interpolated in ln S, so values spanning decades keep their
//!    ratios and the result is positive.
//! 3. Per θi slice, ln S is gridded by cubic Shepard (each nodal cubic bounded by the data it
//!    was fitted to, see `CubicShepard::eval_bounded`) in the azimuthal-equidistant disk
//!    (x, y) = θr·(cos φr, sin φr), with every node mirrored across the lighting plane
//!    (φr → −φr) and the θr = 0 nodes merged into one (at θi = 0, where the azimuth means
//!    nothing either, the slice is averaged over φr): distances are angles on the hemisphere
//!    (up to the projection's scale), the retro point (θi, 0) is interior, not an edge. Values
//!    are clamped to the slice's own range (no overshoot). A slice only answers up to the
//!    largest θr it holds data for (reciprocal slices above 80° hold none near grazing).
//! 4. Slices are resampled to the output (φr, θr) by separable monotone cubics (PCHIP), then
//!    combined along θi linearly in ln S between the slices that cover that θr; beyond the last
//!    covering slice ln S is extended linearly in t = −ln(cos θi + 0.01) from the last two, with
//!    a bounded slope — the grazing corner and θi = 90 never swing like a free spline.
//! 5. ln S is averaged with its reciprocal partner wherever both cells are on the grid, then
//!    q = S + L. ρ(θi) > 1 is reported.

use rayon::prelude::*;

use crate::angles::retro_angle;
use crate::complete::Axes;
use crate::interp::lobe::{self, grazing_t, RetroLobe};
use crate::interp::pchip;
use crate::interp::shepard::{inverse_distance, CubicShepard, Params};
use crate::raw::Sample;
use crate::table::BrdfTable;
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
/// Largest |d ln S / dt| allowed when extending to grazing.
const MAX_GRAZING_SLOPE: f64 = 1.0;

/// One θi slice of the smooth part, resampled on the output (φr, θr) grid.
struct SliceGrid {
    ti: f64,
    /// Largest θr the slice answers for (infinite for the slices reaching the top).
    tr_max: f64,
    /// ln S on the output grid, φr-major; NaN where θr > tr_max.
    ln_s: Vec<f64>,
}

/// At θi = 0 the light is along the normal and the azimuth means nothing: every φr is the same
/// geometry, so each θr column takes its mean over φr.
fn azimuth_mean_at_normal(ti: f64, ln_s: &mut [f64], np: usize, nt: usize) {
    if ti != 0.0 {
        return;
    }
    for k in 0..nt {
        if ln_s[k].is_finite() {
            let mean = (0..np).map(|j| ln_s[j * nt + k]).sum::<f64>() / np as f64;
            for j in 0..np {
                ln_s[j * nt + k] = mean;
            }
        }
    }
}

/// Grids one slice's ln S on (phr_out, tr_out).
///
/// A slice answers up to the largest θr it has data for; a slice that reaches the largest θr
/// of all the data (`tr_top`) also answers beyond it, holding its last value (no slice has
/// data there, and q·cos θr vanishes at 90° anyway).
fn grid_slice(
    ti: f64,
    nodes: &[Sample],
    lobe: Option<&RetroLobe>,
    phr_out: &[f64],
    tr_out: &[f64],
    tr_top: f64,
) -> (SliceGrid, Option<String>) {
    // Smooth part at the nodes; the pole merged into one node.
    let mut pole: Vec<f64> = Vec::new();
    let (mut x, mut y, mut f) = (Vec::new(), Vec::new(), Vec::new());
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
    for s in nodes {
        let l = lobe.map_or(0.0, |l| l.value(ti, s.phr, s.tr));
        let smooth = (s.q - l).max(SMOOTH_FLOOR * s.q).max(floor);
        let v = smooth.ln();
        tr_max = tr_max.max(s.tr);
        if s.tr == 0.0 {
            pole.push(v);
            continue;
        }
        let (c, sn) = (s.phr.to_radians().cos(), s.phr.to_radians().sin());
        x.push(s.tr * c);
        y.push(s.tr * sn);
        f.push(v);
        // Mirrored across the lighting plane: the twins near φr = 0 and 180 are what surround
        // the retro point and the specular side; far from the plane they never reach a
        // neighbourhood that matters, and would only cost fitting time.
        if s.phr > 0.0 && s.phr < 180.0 && !(MIRROR_BAND..=180.0 - MIRROR_BAND).contains(&s.phr) {
            x.push(s.tr * c);
            y.push(-s.tr * sn);
            f.push(v);
        }
    }
    if !pole.is_empty() {
        x.push(0.0);
        y.push(0.0);
        f.push(pole.iter().sum::<f64>() / pole.len() as f64);
    }
    let (lo, hi) = f
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let n1 = x.len().saturating_sub(1);
    let params = Params {
        nc: FIT_NODES.min(n1),
        nw: WEIGHT_NODES.min(n1),
    };
    let shepard = CubicShepard::with_params(&x, &y, &f, params);
    let warning = shepard.as_ref().err().map(|e| {
        format!(
            "θi = {ti}: cubic Shepard impossible ({e}); slice filled by inverse-distance weighting"
        )
    });
    let reach = if tr_max >= tr_top - 1e-9 {
        f64::INFINITY
    } else {
        tr_max
    };
    let value = |p: f64, t: f64| {
        let t = t.min(tr_max);
        let (px, py) = (t * p.to_radians().cos(), t * p.to_radians().sin());
        let v = match &shepard {
            Ok(s) => s
                .eval_bounded(px, py)
                .unwrap_or_else(|| inverse_distance(&x, &y, &f, px, py)),
            Err(_) => inverse_distance(&x, &y, &f, px, py),
        };
        v.clamp(lo, hi)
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
    thetas.extend(nodes.iter().map(|s| s.tr));
    thetas.push(top);
    let thetas = tabulate::axis(thetas);
    let covered: Vec<f64> = tr_out
        .iter()
        .copied()
        .filter(|&t| t <= reach + 1e-9)
        .collect();
    let (na, nb, nc) = (phis.len(), thetas.len(), covered.len());
    let mut ln_s = vec![f64::NAN; phr_out.len() * tr_out.len()];
    if phr_out.len() * nc <= na * nb {
        // A coarse output grid (the paper's): evaluate on it directly, no resampling.
        for (j, &p) in phr_out.iter().enumerate() {
            for (k, &t) in tr_out
                .iter()
                .enumerate()
                .take_while(|(_, &t)| t <= reach + 1e-9)
            {
                ln_s[j * tr_out.len() + k] = value(p, t);
            }
        }
        azimuth_mean_at_normal(ti, &mut ln_s, phr_out.len(), tr_out.len());
        return (
            SliceGrid {
                ti,
                tr_max: reach,
                ln_s,
            },
            warning,
        );
    }
    let mut mid = vec![0.0; na * nb];
    for (a, &p) in phis.iter().enumerate() {
        for (b, &t) in thetas.iter().enumerate() {
            mid[a * nb + b] = value(p, t);
        }
    }
    // Along θr to the covered output θr, then along φr to the output φr.
    let mut along_tr = vec![0.0; na * nc];
    for a in 0..na {
        pchip::eval_many(
            &thetas,
            &mid[a * nb..(a + 1) * nb],
            &covered,
            &mut along_tr[a * nc..(a + 1) * nc],
        );
    }
    let mut column = vec![0.0; na];
    let mut out = vec![0.0; phr_out.len()];
    for (b, &t) in covered.iter().enumerate() {
        let k = tr_out
            .iter()
            .position(|&v| v == t)
            .expect("covered ⊂ tr_out");
        for a in 0..na {
            column[a] = along_tr[a * nc + b];
        }
        pchip::eval_many(&phis, &column, phr_out, &mut out);
        for (j, v) in out.iter().enumerate() {
            ln_s[j * tr_out.len() + k] = *v;
        }
    }
    azimuth_mean_at_normal(ti, &mut ln_s, phr_out.len(), tr_out.len());
    (
        SliceGrid {
            ti,
            tr_max: reach,
            ln_s,
        },
        warning,
    )
}

/// Completes tabulated samples on `axes` with the hemisphere method.
pub fn complete(samples: &[Sample], axes: Axes, warnings: &mut Vec<String>) -> BrdfTable {
    let Axes { ti, phr, tr } = axes;
    let slices = tabulate::slices(samples);
    let lobe = lobe::fit(&slices).map(|l| l.capped(samples));
    if let Some(l) = &lobe {
        tracing::debug!(
            "retro lobe: shape {}, width {:.2}°, peak {:.3} at 40°, grazing growth {:.2}",
            l.shape,
            l.width,
            l.peak(40.0),
            l.grazing
        );
    }

    let tr_top = samples.iter().map(|s| s.tr).fold(0.0, f64::max);
    let grids: Vec<(SliceGrid, Option<String>)> = slices
        .par_iter()
        .map(|(t, nodes)| grid_slice(*t, nodes, lobe.as_ref(), &phr, &tr, tr_top))
        .collect();
    let mut g: Vec<SliceGrid> = Vec::with_capacity(grids.len());
    for (s, w) in grids {
        warnings.extend(w);
        g.push(s);
    }
    let (np, nt) = (phr.len(), tr.len());
    let mut table = BrdfTable::zeros(ti.clone(), phr.clone(), tr.clone());
    // ln S along θi, written block by block (one θi per task) into the table.
    table
        .q
        .as_slice_mut()
        .expect("standard layout")
        .par_chunks_mut(np * nt)
        .zip(ti.par_iter())
        .for_each(|(block, &t)| {
            for (k, &r) in tr.iter().enumerate() {
                // Slices covering this θr.
                let cover: Vec<&SliceGrid> = g.iter().filter(|s| s.tr_max + 1e-9 >= r).collect();
                let weights = theta_i_weights(&cover, t);
                for j in 0..np {
                    let idx = j * nt + k;
                    block[idx] = match weights {
                        Combine::Linear(a, b, wa) => {
                            wa * cover[a].ln_s[idx] + (1.0 - wa) * cover[b].ln_s[idx]
                        }
                        Combine::Grazing(a, b, u) => {
                            let (va, vb) = (cover[a].ln_s[idx], cover[b].ln_s[idx]);
                            let slope = ((vb - va)
                                / (grazing_t(cover[b].ti) - grazing_t(cover[a].ti)))
                            .clamp(-MAX_GRAZING_SLOPE, MAX_GRAZING_SLOPE);
                            vb + slope * u
                        }
                        Combine::Constant(a) => cover[a].ln_s[idx],
                    };
                }
            }
        });
    symmetrize(&mut table);
    // q = S + L. The retro angle comes from precomputed sines and cosines of the axes (cos α
    // = sin θi sin θr cos φr + cos θi cos θr), and only cells within the lobe's reach pay for
    // an arc cosine.
    let trig =
        |a: &[f64]| -> Vec<(f64, f64)> { a.iter().map(|v| v.to_radians().sin_cos()).collect() };
    let (ti_sc, tr_sc) = (trig(&ti), trig(&tr));
    let phr_cos: Vec<f64> = phr.iter().map(|v| v.to_radians().cos()).collect();
    let (ti_t, tr_t): (Vec<f64>, Vec<f64>) = (
        ti.iter().map(|&v| grazing_t(v)).collect(),
        tr.iter().map(|&v| grazing_t(v)).collect(),
    );
    let reach = lobe.as_ref().map_or(0.0, |l| l.reach(1e-9));
    let cos_reach = reach.to_radians().cos();
    table
        .q
        .as_slice_mut()
        .expect("standard layout")
        .par_chunks_mut(np * nt)
        .enumerate()
        .for_each(|(i, block)| {
            let (si, ci) = ti_sc[i];
            for (j, row) in block.chunks_mut(nt).enumerate() {
                for (k, v) in row.iter_mut().enumerate() {
                    let mut q = v.exp();
                    if let Some(l) = &lobe {
                        let (sr, cr) = tr_sc[k];
                        let cos_a = si * sr * phr_cos[j] + ci * cr;
                        if cos_a > cos_reach {
                            let alpha = if cos_a > 0.9999 {
                                // Near 0 acos loses digits; the exact formula is cheap here.
                                retro_angle(ti[i], phr[j], tr[k])
                            } else {
                                cos_a.acos().to_degrees()
                            };
                            q += l.value_at(ti_t[i], tr_t[k], alpha);
                        }
                    }
                    *v = q;
                }
            }
        });
    table
}

/// How one output θi is obtained from the covering slices.
enum Combine {
    /// wa·a + (1 − wa)·b.
    Linear(usize, usize, f64),
    /// Extension beyond the last two slices a < b, by `u` in grazing variable.
    Grazing(usize, usize, f64),
    /// The one covering slice.
    Constant(usize),
}

fn theta_i_weights(cover: &[&SliceGrid], t: f64) -> Combine {
    let n = cover.len();
    // Never empty: the slices reaching the top θr cover every θr.
    if n == 1 || t <= cover[0].ti {
        return Combine::Constant(0);
    }
    if t >= cover[n - 1].ti {
        if t == cover[n - 1].ti {
            return Combine::Constant(n - 1);
        }
        return Combine::Grazing(n - 2, n - 1, grazing_t(t) - grazing_t(cover[n - 1].ti));
    }
    let b = cover.partition_point(|s| s.ti <= t);
    let a = b - 1;
    let wa = (cover[b].ti - t) / (cover[b].ti - cover[a].ti);
    Combine::Linear(a, b, wa)
}

/// Averages ln S with its reciprocal partner q(θr, φr, θi) where both are grid cells.
fn symmetrize(t: &mut BrdfTable) {
    let partner: Vec<Option<usize>> =
        t.tr.iter()
            .map(|&r| BrdfTable::node_index(&t.ti, r))
            .collect();
    let back: Vec<Option<usize>> =
        t.ti.iter()
            .map(|&i| BrdfTable::node_index(&t.tr, i))
            .collect();
    for (i, ki) in back.iter().enumerate() {
        let Some(ki) = *ki else { continue };
        for (k, ik) in partner.iter().enumerate() {
            let Some(ik) = *ik else { continue };
            if ik <= i {
                continue;
            }
            for j in 0..t.phr.len() {
                let m = 0.5 * (t.q[[i, j, k]] + t.q[[ik, j, ki]]);
                t.q[[i, j, k]] = m;
                t.q[[ik, j, ki]] = m;
            }
        }
    }
}
