//! gonio's default completion, `--method hemisphere`: log-q interpolation on the projected
//! hemisphere, a fitted retroreflective lobe, and constrained extension to grazing.
//!
//! Method (docs/method.md has the reasoning):
//! 1. The retro lobe L (see [`crate::interp::lobe`]) is fitted to the ring of data around the
//!    retro hole of every slice that surrounds it, with one profile for the whole material,
//!    its width and gain per incidence where leaving rings out shows that predicts better, and
//!    no lobe at all where the lobe does not predict the rings left out.
//! 2. What remains, S = q − L (floored at 5 % of q, so noise at the peak cannot make it
//!    negative), is smooth: it is interpolated in ln S, so values spanning decades keep their
//!    ratios and the result is positive.
//!    The specular guide G(θh, θd) ([`crate::interp::halfvec`]), a smooth surface in the
//!    half-vector angles fitted to every incidence at once and kept only where leaving points
//!    out shows it predicts better, is taken out first: the slices interpolate
//!    ln R = ln S − w·ln G, and w·ln G is added back at every output cell (step 4), near retro
//!    with the combination along θi made in ln S instead (`stages::PLAIN_FROM`).
//! 3. Per θi slice, ln S is gridded by cubic Shepard (each nodal cubic bounded by the data it
//!    was fitted to, and each value limited to those of the point's enclosing nodes, see
//!    `CubicShepard::eval_limited`) in the azimuthal-equidistant disk
//!    (x, y) = θr·(cos φr, sin φr), with every node within 45° (`MIRROR_BAND`) of the lighting
//!    plane mirrored across it (φr → −φr) and the θr = 0 nodes merged into one (at θi = 0, where the azimuth means
//!    nothing either, the slice is averaged over φr): distances are angles on the hemisphere
//!    (up to the projection's scale), the retro point (θi, 0) is interior, not an edge. Values
//!    are clamped to the slice's own range (no overshoot). A slice only answers up to the
//!    largest θr it holds data for (reciprocal slices above 80° hold none near grazing).
//! 4. Slices are resampled to the output (φr, θr) by separable monotone cubics (PCHIP), then
//!    combined along θi linearly in ln S between the slices that cover that θr (between the
//!    last two linearly in t = −ln(cos θi + 0.01)); beyond the last covering slice that line is
//!    continued, its slope bounded and taken over at least 0.4 in t — the grazing corner and
//!    θi = 90 never swing like a free spline.
//! 5. ln S is averaged with its reciprocal partner wherever both cells are on the grid, each
//!    weighted by the inverse of its variance, then q = S + L. ρ(θi) > 1 is reported.
//! 6. Every cell gets its standard uncertainty of ln q ([`uncertainty`]), across θi at least
//!    what the same rules miss when a measured slice is left out ([`leave_out`]).
//!
//! `--method smoothed` is the same with one step added between 2 and 3: per slice, ln S at each
//! node is replaced by a local quadratic regression over its neighbours
//! ([`crate::interp::smooth`]), which averages measurement noise instead of reproducing it.

use rayon::prelude::*;

use crate::angles::retro_angle;
use crate::complete::warning::Warning;
use crate::interp::halfvec;
use crate::interp::lobe::{self, grazing_t, RetroLobe};
use crate::interp::vexp;
use crate::raw::Sample;
use crate::table::Axes;
use crate::table::BrdfTable;
use crate::tabulate;

mod combine;
pub mod fusion;
mod leave_out;
mod reciprocity;
mod slices;
mod stages;
pub mod uncertainty;

use leave_out::LeaveOut;
use reciprocity::symmetrize;
use slices::LOBE_CUT;
use stages::{
    columns, combine_along_ti, grid_slices, needed_pairs, put_guide_back, Along, Columns, Needed,
    SliceJob, Stages, Trig,
};
use uncertainty::LobeDoubt;

/// Slices with fewer nodes are not gridded.
const MIN_SLICE_NODES: usize = 30;
/// The spread of the indistinguishable lobes is computed where the lobe exceeds this share of
/// the smooth part (farther out, where it is a percent of the value or less, they cannot move
/// ln q by much: the cost was a logarithm per lobe and cell over the whole table).
const ALT_SHARE: f64 = 0.01;

pub use crate::table::Subset;

/// A completed table and the standard uncertainty of ln q of each of its cells
/// ([`uncertainty`]), on the same axes.
#[derive(Debug, Clone)]
pub struct Completed {
    /// q.
    pub table: BrdfTable,
    /// u of ln q (k = 1).
    pub u: BrdfTable,
    /// The retro lobe the table holds (capped), if any: readings fused later adjust its gain
    /// toward grazing ([`fusion`]).
    pub lobe: Option<RetroLobe>,
    /// The largest mean grazing variable t̄ of any measured node within the lobe's fit radius
    /// of retro: past it the lobe's growth is extrapolated, not measured.
    pub lobe_data_top: f64,
}

/// Completes tabulated samples on `axes` with the hemisphere method; `noise` is the relative
/// measurement noise σ (for the uncertainty).
pub fn complete(
    samples: &[Sample],
    axes: Axes,
    noise: f64,
    warnings: &mut Vec<Warning>,
) -> Completed {
    complete_subset(samples, axes, None, false, noise, warnings)
}

/// Completes only the cells `only` of the grid `axes` (all of them with `None`): the table
/// returned has the subset's axes, and its values equal the full completion's to the bit.
///
/// What is computed: the lobe fit (always: it uses every slice), then only the slices that
/// the asked cells combine along θi, and in each only the columns asked for (plus the cells'
/// reciprocal partners, which the averaging of step 5 reads), with nodal fits only where those
/// columns are evaluated. The cost grows with the cells asked for, plus the lobe fit.
///
/// With `smooth`, each gridded slice's ln S at the nodes is first smoothed by local quadratic
/// regression ([`crate::interp::smooth`]; `--method smoothed`): every node of every slice the
/// cells need, so that a subset still equals the full completion.
///
/// Every cell gets its uncertainty too ([`uncertainty`]), `noise` being the relative
/// measurement noise σ.
pub fn complete_subset(
    samples: &[Sample],
    axes: Axes,
    only: Option<&Subset>,
    smooth: bool,
    noise: f64,
    warnings: &mut Vec<Warning>,
) -> Completed {
    let Axes { ti, phr, tr } = axes;
    let all = |n: usize| (0..n).collect::<Vec<usize>>();
    let out = match only {
        Some(s) => s.clone(),
        None => Subset {
            ti: all(ti.len()),
            phr: all(phr.len()),
            tr: all(tr.len()),
        },
    };
    let (t_out, j_out, k_out) = (&out.ti, &out.phr, &out.tr);
    let whole = only.is_none();
    let mut stage = Stages::start();
    let mut slices = tabulate::slices(samples);
    let fitted = lobe::fit(&slices);
    stage.done("the retro lobe's fit");
    let lobe = fitted.as_ref().map(|f| f.lobe.capped(samples));
    // The lobes the data cannot tell from it, capped the same way (for the uncertainty).
    let alternatives: Vec<RetroLobe> = fitted
        .iter()
        .flat_map(|f| f.alternatives.iter().map(|l| l.capped(samples)))
        .collect();
    // The specular guide in half-vector angles, where leaving points out shows it predicts
    // better ([`halfvec`]): the slices interpolate what it does not hold.
    let guide = halfvec::fit(samples, lobe.as_ref());
    stage.done("the specular guide's fit");
    if let Some(g) = &guide {
        tracing::debug!("specular guide: weight {}, λ {}", g.weight, g.lambda);
    }
    let doubt = fitted
        .as_ref()
        .zip(lobe.as_ref())
        .and_then(|(f, l)| f.rim_fit(l))
        .map(|r| LobeDoubt::new(&r, noise));
    let u_noise = if smooth {
        uncertainty::SMOOTHED_NOISE_SHARE
    } else {
        uncertainty::NOISE_SHARE
    } * noise;
    // Slices too sparse to carry a surface of their own (typically the reciprocal images of a
    // few scattered points) are left out: their θi is interpolated from the dense slices
    // around it, and their data come back through reciprocity from the slices where they were
    // measured. Without a dense slice at all, every slice is kept.
    let dropped_ti: Vec<f64> = if slices.iter().any(|(_, n)| n.len() >= MIN_SLICE_NODES) {
        let d = slices
            .iter()
            .filter(|(_, n)| n.len() < MIN_SLICE_NODES)
            .map(|(t, _)| *t)
            .collect();
        slices.retain(|(_, n)| n.len() >= MIN_SLICE_NODES);
        d
    } else {
        Vec::new()
    };
    // The rules along θi tried on the data: floors for the u of what they make.
    let leave_out = LeaveOut::assess(&slices, lobe.as_ref(), guide.as_ref(), noise);
    stage.done("the leave-out floors");
    if let Some(l) = &lobe {
        tracing::debug!(
            "retro lobe: shape {}, width {:.2}°, peak {:.3} at 40°, grazing growth {:.2}",
            l.shape,
            l.width,
            l.peak(40.0),
            l.grazing
        );
    }
    // Reciprocal partners on the grid: θr index k ↔ θi index, θi index i ↔ θr index.
    let ti_of_tr: Vec<Option<usize>> = tr.iter().map(|&r| BrdfTable::node_index(&ti, r)).collect();
    let tr_of_ti: Vec<Option<usize>> = ti.iter().map(|&i| BrdfTable::node_index(&tr, i)).collect();
    let nt = tr.len();
    let Needed { slot, pairs, by_tr } = needed_pairs(t_out, k_out, &ti_of_tr, &tr_of_ti, nt);
    let Columns {
        tr_top,
        wanted,
        combos,
    } = columns(&slices, &ti, &tr, &slot, &by_tr);
    let job = SliceJob {
        phr: &phr,
        tr: &tr,
        j_out,
        whole,
        lobe: lobe.as_ref(),
        guide: guide.as_ref(),
        tr_top,
        smooth,
        noise,
    };
    let g = grid_slices(&job, &slices, &wanted, warnings, &mut stage);
    let within: Vec<Option<Vec<f64>>> = slices
        .par_iter()
        .zip(&g)
        .map(|((t, nodes), grid)| {
            grid.as_ref()
                .map(|_| leave_out.within_slice(*t, nodes, &phr, &tr, guide.as_ref()))
        })
        .collect();
    stage.done("the floors within slices");
    let along = Along {
        pairs: &pairs,
        combos: &combos,
        grids: &g,
        j_out,
        phr: &phr,
        tr: &tr,
        leave_out: &leave_out,
        within: &within,
    };
    let (mut ext, mut across, within_u) = combine_along_ti(&along, &ti);
    let nj = j_out.len();
    stage.done("the combination along θi");
    // The axes' sines and cosines, for the guide's pass below and the table fill's retro angle.
    let trig =
        |a: &[f64]| -> Vec<(f64, f64)> { a.iter().map(|v| v.to_radians().sin_cos()).collect() };
    let (ti_sc, tr_sc) = (trig(&ti), trig(&tr));
    let phr_cos: Vec<f64> = phr.iter().map(|v| v.to_radians().cos()).collect();
    // The guide back at every needed cell: ln S = ln R + w·ln G, its angles from the axes'
    // sines and cosines. Near retro the combination along θi is made in ln S itself instead
    // (each slice's ln R plus the guide at that slice's θi), blended into the guided one
    // between PLAIN_FROM and PLAIN_TO of retro angle: there the guide is a continuation
    // toward the both-grazing corner, and its slope in θh, taken into the remainder's slope
    // along θi, swung the extension (the tuning concrete's RL 30 m: 17 % without the guide,
    // 46 % with it combined in ln R; the same 17 % with this). (Choosing ln S's continuation
    // everywhere past the last slice when leaving the top slices out showed it missed less
    // toward grazing chose it on the tuning concrete's paper plan, and doubled its r-table's
    // p95, 9.3 → 17.2 %: not kept.)
    if let Some(guide) = &guide {
        let trig = Trig {
            ti_sc: &ti_sc,
            tr_sc: &tr_sc,
            phr_cos: &phr_cos,
        };
        put_guide_back(guide, &along, &trig, &mut ext, &mut across);
    }
    stage.done("the guide put back");
    // What the slices' surfaces miss between their measured azimuths and rings, in
    // quadrature with what the combination along θi misses (independent sources).
    // (The square root of the sum rather than `hypot`, whose care against overflow cost 3 %
    // of the completion here; u is far from overflow. Most cells lie on a measured azimuth
    // and ring, where the floor is zero and u stays as it was.)
    for (u, &f) in across.iter_mut().zip(&within_u) {
        if f > 0.0 {
            *u = (*u * *u + f * f).sqrt();
        }
    }
    let sparse: Vec<bool> = ti
        .iter()
        .map(|&t| dropped_ti.iter().any(|&d| (d - t).abs() < 1e-6))
        .collect();
    symmetrize(
        &mut ext,
        &mut across,
        u_noise,
        &pairs,
        &slot,
        nt,
        nj,
        &ti_of_tr,
        &tr_of_ti,
        &sparse,
    );
    stage.done("reciprocity");
    // q = S + L on the output cells. The retro angle comes from the axes' sines and cosines
    // (cos α = sin θi sin θr cos φr + cos θi cos θr), and only cells within the lobe's reach
    // pay for an arc cosine.
    let (ti_t, tr_t): (Vec<f64>, Vec<f64>) = (
        ti.iter().map(|&v| grazing_t(v)).collect(),
        tr.iter().map(|&v| grazing_t(v)).collect(),
    );
    let lobe_reach = lobe.as_ref().map_or(0.0, |l| l.reach(LOBE_CUT));
    // A heavy-tailed lobe can reach past 180° (exp(−(α/w)^½) falls to 1e-9 at α = 430·w):
    // then every cell is within it, as every node is in `prepare_slice` (a cosine of the
    // reach itself would wrap around and leave the lobe out of cells it was taken from).
    let cos_reach = if lobe_reach >= 180.0 {
        f64::NEG_INFINITY
    } else {
        lobe_reach.to_radians().cos()
    };
    // The table is written over the output rows of `ext` (the first n_out·nj values), one θi
    // block at a time through a copy: no second table-sized buffer to allocate and fault in.
    let nko = k_out.len();
    ext.truncate(t_out.len() * nko * nj);
    across.truncate(t_out.len() * nko * nj);
    ext.par_chunks_mut(nj * nko)
        .zip(across.par_chunks_mut(nj * nko))
        .enumerate()
        .for_each(|(io, (block, u_block))| {
            let rows = block.to_vec();
            let u_rows = u_block.to_vec();
            let i = t_out[io];
            let (si, ci) = ti_sc[i];
            let mut smooth = vec![0.0; nj];
            let mut u_lobe = vec![0.0; nj];
            let (mut lobe_at, mut lobe_ln, mut lobe_q) = (Vec::new(), Vec::new(), Vec::new());
            let mut lobe_rise = Vec::new();
            let (mut lobe_alpha, mut alt_at, mut alt_ln, mut alt_q) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let mut spread = Vec::new();
            // Per θr, the pair's row (in the block's copy) is contiguous in φr; the block (≤ one
            // θi of the table) stays in cache for the strided writes.
            for (ko, &k) in k_out.iter().enumerate() {
                debug_assert_eq!(slot[i * nt + k], Some(io * nko + ko));
                vexp::exp_into(&rows[ko * nj..(ko + 1) * nj], &mut smooth);
                u_lobe.fill(0.0);
                if let Some(l) = &lobe {
                    // The lobe where it reaches, its exponentials in one call.
                    let (sr, cr) = tr_sc[k];
                    lobe_at.clear();
                    lobe_ln.clear();
                    lobe_rise.clear();
                    lobe_alpha.clear();
                    for (je, &j) in j_out.iter().enumerate() {
                        let cos_a = si * sr * phr_cos[j] + ci * cr;
                        if cos_a > cos_reach {
                            let alpha = if cos_a > 0.9999 {
                                // Near 0 acos loses digits; the exact formula is cheap here.
                                retro_angle(ti[i], phr[j], tr[k])
                            } else {
                                cos_a.acos().to_degrees()
                            };
                            lobe_at.push(je);
                            lobe_alpha.push(alpha);
                            let ln_l = l.ln_value_at(ti_t[i], tr_t[k], alpha);
                            lobe_ln.push(ln_l);
                            if let Some(d) = &doubt {
                                let rim = d.alpha_min();
                                lobe_rise.push(if alpha < rim {
                                    ln_l - l.ln_value_at(ti_t[i], tr_t[k], rim)
                                } else {
                                    0.0
                                });
                            }
                        }
                    }
                    lobe_q.resize(lobe_ln.len(), 0.0);
                    vexp::exp_into(&lobe_ln, &mut lobe_q);
                    let t_bar = 0.5 * (ti_t[i] + tr_t[k]);
                    // The lobes the data cannot tell apart, where the lobe is more than
                    // ALT_SHARE of the smooth part: how far they move ln q from the table's.
                    alt_at.clear();
                    alt_ln.clear();
                    if !alternatives.is_empty() {
                        for (n, (&je, v)) in lobe_at.iter().zip(&lobe_q).enumerate() {
                            if *v > ALT_SHARE * smooth[je] {
                                alt_at.push(n);
                                for a in &alternatives {
                                    alt_ln.push(a.ln_value_at(ti_t[i], tr_t[k], lobe_alpha[n]));
                                }
                            }
                        }
                        alt_q.resize(alt_ln.len(), 0.0);
                        vexp::exp_into(&alt_ln, &mut alt_q);
                    }
                    spread.clear();
                    spread.resize(lobe_at.len(), 0.0);
                    for (&n, alts) in alt_at.iter().zip(alt_q.chunks(alternatives.len().max(1))) {
                        // ln((S + La) / (S + L)) is monotone in La: its extremes are at the
                        // least and the largest La (two logarithms, not one per lobe).
                        let (s, v) = (smooth[lobe_at[n]], lobe_q[n]);
                        let (lo, hi) = alts
                            .iter()
                            .fold((v, v), |(lo, hi), &a| (lo.min(a), hi.max(a)));
                        spread[n] = ((hi - v) / (s + v))
                            .ln_1p()
                            .max(-((lo - v) / (s + v)).ln_1p());
                    }
                    for (n, (&je, v)) in lobe_at.iter().zip(&lobe_q).enumerate() {
                        let share = v / (smooth[je] + v);
                        let fit = doubt
                            .as_ref()
                            .map_or(0.0, |d| d.at(share, lobe_rise[n], t_bar));
                        u_lobe[je] = fit.hypot(spread[n]);
                        smooth[je] += v;
                    }
                }
                let u_row = &u_rows[ko * nj..(ko + 1) * nj];
                for (je, q) in smooth.iter().enumerate() {
                    block[je * nko + ko] = *q;
                    u_block[je * nko + ko] = uncertainty::total(u_noise, u_row[je], u_lobe[je]);
                }
            }
        });
    stage.done("the lobe added and the table written");
    let (ti_out, phr_out, tr_out) = out.axes(&ti, &phr, &tr);
    let lobe_data_top = samples
        .iter()
        .filter(|s| {
            (s.tr - s.ti).abs() <= lobe::FIT_RADIUS
                && retro_angle(s.ti, s.phr, s.tr) <= lobe::FIT_RADIUS
        })
        .map(|s| 0.5 * (grazing_t(s.ti) + grazing_t(s.tr)))
        .fold(f64::NEG_INFINITY, f64::max);
    Completed {
        table: BrdfTable::from_vec(ti_out.clone(), phr_out.clone(), tr_out.clone(), ext),
        u: BrdfTable::from_vec(ti_out, phr_out, tr_out, across),
        lobe,
        lobe_data_top,
    }
}

#[cfg(test)]
mod tests {
    use super::slices::{finish_slice, prepare_slice, SliceGrid, SliceNodes};
    use super::*;

    /// A reciprocal-like slice of a grid plan: nodes on rings θr = 0, 10 … 80 at φr every
    /// 10°, values from `q`.
    fn grid_slice_nodes(ti: f64, q: impl Fn(f64, f64) -> f64) -> Vec<Sample> {
        let mut nodes = Vec::new();
        for i in 0..=18 {
            let phr = 10.0 * i as f64;
            for j in 0..=8 {
                let tr = 10.0 * j as f64;
                nodes.push(Sample {
                    ti,
                    phr,
                    tr,
                    q: q(phr, tr),
                });
            }
        }
        nodes
    }

    /// Output axes: φr every 5°, θr every 1°.
    fn output_axes() -> (Vec<f64>, Vec<f64>) {
        (
            (0..=36).map(|i| 5.0 * i as f64).collect(),
            (0..=89).map(f64::from).collect(),
        )
    }

    /// A slice prepared for every cell of the output axes, without a lobe.
    fn prepare_on(phr_out: &[f64], tr_out: &[f64], ti: f64, nodes: &[Sample]) -> SliceNodes {
        let (all_phr, all_tr): (Vec<usize>, Vec<usize>) =
            ((0..phr_out.len()).collect(), (0..tr_out.len()).collect());
        prepare_slice(
            ti, nodes, None, None, phr_out, tr_out, 89.0, &all_phr, &all_tr,
        )
    }

    #[test]
    fn slices_of_one_geometry_grid_the_same_shared_or_not() {
        let (phr_out, tr_out) = output_axes();
        let prepare = |ti: f64, nodes: &[Sample]| prepare_on(&phr_out, &tr_out, ti, nodes);
        let a = prepare(
            15.0,
            &grid_slice_nodes(15.0, |p, t| 0.1 + 0.02 * (p / 40.0).cos() + t / 900.0),
        );
        let b = prepare(
            25.0,
            &grid_slice_nodes(25.0, |p, t| 0.3 * (-t / 50.0).exp() + p / 2000.0),
        );
        assert!(a.same_geometry(&b));
        let shared = a.geometry();
        let own = b.geometry();
        let (via_a, _) = finish_slice(&b, &shared, &phr_out, &tr_out);
        let (via_b, _) = finish_slice(&b, &own, &phr_out, &tr_out);
        let bits = |g: &SliceGrid| g.ln_s.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&via_a), bits(&via_b));
        // And the values are b's, not a's.
        let (of_a, _) = finish_slice(&a, &shared, &phr_out, &tr_out);
        assert_ne!(bits(&of_a), bits(&via_b));
        // One node fewer (a failed point) is another geometry.
        let mut failed = grid_slice_nodes(25.0, |_, _| 0.2);
        failed.remove(40);
        assert!(!a.same_geometry(&prepare(25.0, &failed)));
    }

    #[test]
    fn smoothing_moves_no_node_by_more_than_its_bound() {
        let (phr_out, tr_out) = output_axes();
        // A steep rise toward grazing on a smooth base: the local quadratic cannot follow it.
        let q = |p: f64, t: f64| 0.1 + 0.02 * (p / 40.0).cos() + 5.0 * (t / 80.0).powi(12);
        let nodes = grid_slice_nodes(45.0, q);
        let prepare = || prepare_on(&phr_out, &tr_out, 45.0, &nodes);
        let original = prepare();
        let change = |bound: f64| {
            let mut p = prepare();
            p.smooth_with(&original.smoother(), bound);
            p.f.iter()
                .zip(&original.f)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        let free = change(f64::INFINITY);
        assert!(
            free > 0.04,
            "the unbounded smoothing moves the rise by {free}"
        );
        let bounded = change(0.02);
        assert!(bounded <= 0.02 + 1e-15, "moved by {bounded}");
        assert!(bounded > 0.0199, "the bound is reached: {bounded}");
    }

    #[test]
    fn at_normal_incidence_a_ring_measured_at_two_azimuths_holds_all_round() {
        // Radially symmetric (θi = 0), darkening toward grazing as a marking's binder does:
        // rings at three azimuths, the last (θr = 89) at two only, as the 40 % plan has it.
        let q = |tr: f64| 0.1 * tr.to_radians().cos().powf(0.8) + 1e-4;
        let mut nodes = Vec::new();
        for tr in [
            0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 84.0, 87.0, 89.0,
        ] {
            let phis: &[f64] = if tr == 89.0 {
                &[0.0, 90.0]
            } else {
                &[0.0, 90.0, 180.0]
            };
            nodes.extend(phis.iter().map(|&phr| Sample {
                ti: 0.0,
                phr,
                tr,
                q: q(tr),
            }));
        }
        let (phr_out, tr_out) = output_axes();
        let prepared = prepare_on(&phr_out, &tr_out, 0.0, &nodes);
        let (grid, warning) = finish_slice(&prepared, &prepared.geometry(), &phr_out, &tr_out);
        assert!(warning.is_none());
        let np = phr_out.len();
        for &t in &[87.0, 89.0] {
            let k = tr_out.iter().position(|&v| v == t).unwrap();
            for (j, &p) in phr_out.iter().enumerate() {
                let got = grid.ln_s[k * np + j].exp();
                let err = got / q(t) - 1.0;
                assert!(
                    err.abs() < 0.01,
                    "(0, {p}, {t}): {got} against {} ({err:+.3})",
                    q(t)
                );
            }
        }
    }
}
