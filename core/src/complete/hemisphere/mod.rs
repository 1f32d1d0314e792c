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
//!    with the combination along θi made in ln S instead ([`PLAIN_FROM`]).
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
use crate::interp::smooth::Smoother;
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
pub mod uncertainty;

use combine::{theta_i_weights, Combine, MAX_GRAZING_SLOPE};
use leave_out::LeaveOut;
use reciprocity::symmetrize;
use slices::{
    finish_slice, prepare_slice, slice_reach, GriddedSlice, SliceGrid, SliceNodes, LOBE_CUT,
};
use uncertainty::LobeDoubt;

/// Slices with fewer nodes are not gridded.
const MIN_SLICE_NODES: usize = 30;
/// The spread of the indistinguishable lobes is computed where the lobe exceeds this share of
/// the smooth part (farther out, where it is a percent of the value or less, they cannot move
/// ln q by much: the cost was a logarithm per lobe and cell over the whole table).
const ALT_SHARE: f64 = 0.01;
/// `--method smoothed` moves no node's ln S by more than this many noise σ: smoothing takes
/// out noise, and a change larger than noise could have made is the local quadratic's bias
/// (a steep Fresnel rise toward grazing, a narrow peak), which the node's own value avoids.
const SMOOTH_CLAMP: f64 = 2.0;
/// Retro angles (degrees) within which the combination along θi is made in ln S, not in the
/// guide's remainder ln R, and past which in ln R; a smoothstep between.
const PLAIN_FROM: f64 = 10.0;
const PLAIN_TO: f64 = 20.0;

pub use crate::table::Subset;

/// The share of the combination in ln S at retro angle `alpha` ([`PLAIN_FROM`]).
fn plain_share(alpha: f64) -> f64 {
    let s = ((PLAIN_TO - alpha) / (PLAIN_TO - PLAIN_FROM)).clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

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
    let along = Along {
        pairs: &pairs,
        combos: &combos,
        grids: &g,
        j_out,
        phr: &phr,
        tr: &tr,
        leave_out: &leave_out,
    };
    let (mut ext, mut across) = combine_along_ti(&along, &ti);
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

/// The (θi, θr) pairs whose ln S a completion needs, every φr of its output each.
struct Needed {
    /// `slot[i · nθr + k]`: the pair's row in the completion's `ext`, if needed.
    slot: Vec<Option<usize>>,
    /// The pairs (θi index, θr index) in row order.
    pairs: Vec<(usize, usize)>,
    /// Per θr column, the θi asked for there.
    by_tr: Vec<Vec<usize>>,
}

/// The output cells' pairs and their reciprocal partners (`ti_of_tr`, `tr_of_ti`: the index
/// of each θr on the θi axis and back); `nt` θr values.
fn needed_pairs(
    t_out: &[usize],
    k_out: &[usize],
    ti_of_tr: &[Option<usize>],
    tr_of_ti: &[Option<usize>],
    nt: usize,
) -> Needed {
    // `slot[i * nt + k]` is the pair's row in `ext`.
    let mut slot: Vec<Option<usize>> = vec![None; tr_of_ti.len() * nt];
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    let mut add = |i: usize, k: usize, pairs: &mut Vec<(usize, usize)>| {
        if slot[i * nt + k].is_none() {
            slot[i * nt + k] = Some(pairs.len());
            pairs.push((i, k));
        }
    };
    // The output cells first, in the table's block order (row io·nko + ko: each θi block of
    // `ext` then has the size and place of the table's), their partners after.
    for &i in t_out {
        for &k in k_out {
            add(i, k, &mut pairs);
        }
    }
    for &i in t_out {
        for &k in k_out {
            if let (Some(ik), Some(ki)) = (ti_of_tr[k], tr_of_ti[i]) {
                add(ik, ki, &mut pairs);
            }
        }
    }
    let mut by_tr: Vec<Vec<usize>> = vec![Vec::new(); nt];
    for &(i, k) in &pairs {
        by_tr[k].push(i);
    }
    Needed { slot, pairs, by_tr }
}

/// How each needed θr column is made along θi from the slices.
struct Columns {
    /// The largest measured θr of any slice.
    tr_top: f64,
    /// Per slice, the θr columns it must grid.
    wanted: Vec<Vec<usize>>,
    /// Per θr column asked for: the covering slices (indices into the slices) and, for every
    /// θi, the combination of them.
    combos: Vec<Option<(Vec<usize>, Vec<Combine>)>>,
}

fn columns(
    slices: &[(f64, &[Sample])],
    ti: &[f64],
    tr: &[f64],
    slot: &[Option<usize>],
    by_tr: &[Vec<usize>],
) -> Columns {
    let nt = tr.len();
    let tr_top = slices
        .iter()
        .flat_map(|(_, n)| n.iter())
        .map(|s| s.tr)
        .fold(0.0, f64::max);
    let reach: Vec<f64> = slices.iter().map(|(_, n)| slice_reach(n, tr_top)).collect();
    let slice_ti: Vec<f64> = slices.iter().map(|(t, _)| *t).collect();
    let mut wanted: Vec<Vec<usize>> = vec![Vec::new(); slices.len()];
    let mut combos: Vec<Option<(Vec<usize>, Vec<Combine>)>> = vec![None; nt];
    for k in (0..nt).filter(|&k| !by_tr[k].is_empty()) {
        let cover: Vec<usize> = (0..slices.len())
            .filter(|&s| reach[s] + 1e-9 >= tr[k])
            .collect();
        let cover_ti: Vec<f64> = cover.iter().map(|&s| slice_ti[s]).collect();
        let per_ti: Vec<Combine> = (0..ti.len())
            .map(|i| {
                if slot[i * nt + k].is_some() {
                    theta_i_weights(&cover_ti, ti[i])
                } else {
                    Combine::Constant(0)
                }
            })
            .collect();
        for &i in &by_tr[k] {
            let (a, b) = match per_ti[i] {
                Combine::Linear(a, b, _) | Combine::Grazing(a, b, _) => (a, Some(b)),
                Combine::Constant(a) => (a, None),
            };
            for s in std::iter::once(a).chain(b) {
                if wanted[cover[s]].last() != Some(&k) {
                    wanted[cover[s]].push(k);
                }
            }
        }
        combos[k] = Some((cover, per_ti));
    }
    Columns {
        tr_top,
        wanted,
        combos,
    }
}

/// What gridding the slices needs besides the slices themselves.
struct SliceJob<'a> {
    phr: &'a [f64],
    tr: &'a [f64],
    /// The output's φr indices.
    j_out: &'a [usize],
    /// The whole table (not a scene's subset).
    whole: bool,
    lobe: Option<&'a RetroLobe>,
    guide: Option<&'a halfvec::Guide>,
    /// The largest measured θr.
    tr_top: f64,
    /// `--method smoothed`: each slice's node values smoothed first.
    smooth: bool,
    /// The relative measurement noise.
    noise: f64,
}

/// Each slice that a column needs (`wanted[s]`: its θr columns), gridded: its nodes prepared
/// (the lobe and the guide taken out), grouped with the slices of the same geometry, which
/// share its neighbour searches and factorisations, optionally smoothed, and interpolated on
/// the output grid. Their warnings go to `warnings` in slice order.
fn grid_slices(
    job: &SliceJob<'_>,
    slices: &[(f64, &[Sample])],
    wanted: &[Vec<usize>],
    warnings: &mut Vec<Warning>,
    stage: &mut Stages,
) -> Vec<Option<SliceGrid>> {
    let mut prepared: Vec<Option<SliceNodes>> = slices
        .par_iter()
        .zip(wanted)
        .map(|((t, nodes), want_tr)| {
            if want_tr.is_empty() {
                return None;
            }
            // At θi = 0 the azimuth mean reads every φr.
            let all_phr;
            let want_phr = if *t == 0.0 && !job.whole {
                all_phr = (0..job.phr.len()).collect::<Vec<usize>>();
                &all_phr
            } else {
                job.j_out
            };
            Some(prepare_slice(
                *t, nodes, job.lobe, job.guide, job.phr, job.tr, job.tr_top, want_phr, want_tr,
            ))
        })
        .collect();
    // Slices of one geometry (the reciprocal slices of a grid plan hold their nodes at the
    // same angles) share its neighbour searches and factorisations: the slices are grouped
    // with the first slice like them, and each group builds its geometry once.
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, p) in prepared.iter().enumerate() {
        let Some(p) = p else { continue };
        match groups
            .iter_mut()
            .find(|g| prepared[g[0]].as_ref().is_some_and(|q| q.same_geometry(p)))
        {
            Some(g) => g.push(i),
            None => groups.push(vec![i]),
        }
    }
    if job.smooth {
        // One smoother per geometry, applied to each slice of the group.
        let smoothers: Vec<Smoother> = groups
            .par_iter()
            .map(|g| prepared[g[0]].as_ref().expect("grouped").smoother())
            .collect();
        let mut group_of = vec![None; prepared.len()];
        for (k, g) in groups.iter().enumerate() {
            for &i in g {
                group_of[i] = Some(k);
            }
        }
        prepared.par_iter_mut().zip(&group_of).for_each(|(p, g)| {
            if let (Some(p), Some(g)) = (p, g) {
                p.smooth_with(&smoothers[*g], SMOOTH_CLAMP * job.noise);
            }
        });
    }
    stage.done("the slices' nodes");
    let slice = |i: usize| prepared[i].as_ref().expect("grouped slices are prepared");
    let done: Vec<Vec<(usize, GriddedSlice)>> = groups
        .par_iter()
        .map(|members| {
            let geometry = slice(members[0]).geometry();
            members
                .par_iter()
                .map(|&i| (i, finish_slice(slice(i), &geometry, job.phr, job.tr)))
                .collect()
        })
        .collect();
    // The slice grids by slice, their warnings in slice order.
    let mut g: Vec<Option<SliceGrid>> = (0..prepared.len()).map(|_| None).collect();
    let mut slice_warnings: Vec<Option<Warning>> = vec![None; prepared.len()];
    for (i, (grid, warning)) in done.into_iter().flatten() {
        g[i] = Some(grid);
        slice_warnings[i] = warning;
    }
    warnings.extend(slice_warnings.into_iter().flatten());
    stage.done("the slices' grids");
    g
}

/// The needed rows of ln S along θi and what they are made of.
struct Along<'a> {
    pairs: &'a [(usize, usize)],
    combos: &'a [Option<(Vec<usize>, Vec<Combine>)>],
    grids: &'a [Option<SliceGrid>],
    j_out: &'a [usize],
    phr: &'a [f64],
    tr: &'a [f64],
    leave_out: &'a LeaveOut,
}

/// The axes' sines and cosines: (sin, cos) of each θi and θr, cos of each φr.
struct Trig<'a> {
    ti_sc: &'a [(f64, f64)],
    tr_sc: &'a [(f64, f64)],
    phr_cos: &'a [f64],
}

/// ln S along θi on the needed pairs, `ext[pair · nj + je]`, by each column's combination of
/// its slices ([`theta_i_weights`]); the uncertainty of that combination in the second
/// vector, the same layout.
fn combine_along_ti(along: &Along<'_>, ti: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let Along {
        pairs,
        combos,
        grids,
        j_out,
        phr,
        tr,
        leave_out,
    } = *along;
    let (nj, np) = (j_out.len(), phr.len());
    let grid = |s: usize| {
        grids[s]
            .as_ref()
            .expect("a slice the combination uses is gridded")
    };
    // ln S along θi on the needed pairs: ext[pair * nj + je]; the uncertainty of that
    // combination in `across`, the same layout.
    let mut ext = vec![0.0; pairs.len() * nj];
    let mut across = vec![0.0; pairs.len() * nj];
    ext.par_chunks_mut(nj)
        .zip(across.par_chunks_mut(nj))
        .zip(pairs)
        .for_each(|((row, u_row), &(i, k))| {
            let (cover, per_ti) = combos[k].as_ref().expect("a column asked for");
            // Slice s's θr row k, contiguous in φr.
            let at = |s: usize| &grid(cover[s]).ln_s[k * np..(k + 1) * np];
            let picked = j_out.iter().zip(row.iter_mut()).zip(u_row.iter_mut());
            match per_ti[i] {
                Combine::Linear(a, b, wa) => {
                    let (ra, rb) = (at(a), at(b));
                    for ((&j, out), u) in picked {
                        *out = wa * ra[j] + (1.0 - wa) * rb[j];
                        *u = uncertainty::between(wa, ra[j], rb[j])
                            .max(leave_out.between(phr[j], tr[k], wa));
                    }
                }
                Combine::Grazing(a, b, dt_out) => {
                    let (ra, rb) = (at(a), at(b));
                    let dt = grazing_t(grid(cover[b]).ti) - grazing_t(grid(cover[a]).ti);
                    for ((&j, out), u) in picked {
                        let slope =
                            ((rb[j] - ra[j]) / dt).clamp(-MAX_GRAZING_SLOPE, MAX_GRAZING_SLOPE);
                        *out = rb[j] + slope * dt_out;
                        *u = uncertainty::beyond(slope, dt_out)
                            .max(leave_out.beyond(phr[j], tr[k], dt_out));
                    }
                }
                Combine::Constant(a) => {
                    let ra = at(a);
                    // Zero at the slice itself; below the first covering slice, how far.
                    let dt = grazing_t(ti[i]) - grazing_t(grid(cover[a]).ti);
                    for ((&j, out), u) in picked {
                        *out = ra[j];
                        *u = uncertainty::beyond(0.0, dt).max(leave_out.beyond(phr[j], tr[k], dt));
                    }
                }
            }
        });
    (ext, across)
}

/// The specular guide put back at every needed cell of `ext` (ln R → ln S, rows of
/// `along.pairs`, `along.j_out` wide), and near retro the combination along θi made in ln S
/// instead, blended in (the comment at the call).
fn put_guide_back(
    guide: &halfvec::Guide,
    along: &Along<'_>,
    trig: &Trig<'_>,
    ext: &mut [f64],
    across: &mut [f64],
) {
    let Along {
        pairs,
        combos,
        grids,
        j_out,
        phr,
        tr,
        leave_out,
    } = *along;
    let Trig {
        ti_sc,
        tr_sc,
        phr_cos,
    } = *trig;
    let (nj, np) = (j_out.len(), phr.len());
    let grid = |s: usize| {
        grids[s]
            .as_ref()
            .expect("a slice the combination uses is gridded")
    };
    let cos_to = PLAIN_TO.to_radians().cos();
    // Each gridded slice's sin θi and cos θi, once (a cell near retro reads two slices).
    let slice_sc: Vec<(f64, f64)> = grids
        .iter()
        .map(|s| {
            s.as_ref()
                .map_or((0.0, 1.0), |s| s.ti.to_radians().sin_cos())
        })
        .collect();
    ext.par_chunks_mut(nj)
        .zip(across.par_chunks_mut(nj))
        .zip(pairs)
        .for_each(|((row, u_row), &(i, k))| {
            let ((si, ci), (sr, cr)) = (ti_sc[i], tr_sc[k]);
            let (cover, per_ti) = combos[k].as_ref().expect("a column asked for");
            let cells = j_out.iter().zip(row.iter_mut().zip(u_row.iter_mut()));
            for (&j, (out, u)) in cells {
                let c = phr_cos[j];
                let cos_a = si * sr * c + ci * cr;
                let guided = *out + guide.ln_at_cosines(cos_a, ci + cr);
                if cos_a < cos_to {
                    *out = guided;
                    continue;
                }
                let share = plain_share(cos_a.clamp(-1.0, 1.0).acos().to_degrees());
                // Slice s's ln S at this cell's (φr, θr).
                let ln_s = |s: usize| {
                    let (ss, cs) = slice_sc[cover[s]];
                    grid(cover[s]).ln_s[k * np + j]
                        + guide.ln_at_cosines(ss * sr * c + cs * cr, cs + cr)
                };
                let (plain, u_plain) = match per_ti[i] {
                    Combine::Linear(a, b, wa) => {
                        let (sa, sb) = (ln_s(a), ln_s(b));
                        (
                            wa * sa + (1.0 - wa) * sb,
                            uncertainty::between(wa, sa, sb)
                                .max(leave_out.between(phr[j], tr[k], wa)),
                        )
                    }
                    Combine::Grazing(a, b, dt_out) => {
                        let (sa, sb) = (ln_s(a), ln_s(b));
                        let dt = grazing_t(grid(cover[b]).ti) - grazing_t(grid(cover[a]).ti);
                        let slope = ((sb - sa) / dt).clamp(-MAX_GRAZING_SLOPE, MAX_GRAZING_SLOPE);
                        (
                            sb + slope * dt_out,
                            uncertainty::beyond(slope, dt_out)
                                .max(leave_out.beyond(phr[j], tr[k], dt_out)),
                        )
                    }
                    Combine::Constant(a) => (ln_s(a), *u),
                };
                *out = share * plain + (1.0 - share) * guided;
                *u = share * u_plain + (1.0 - share) * *u;
            }
        });
}

/// The time each stage of [`complete_subset`] takes, logged at debug level (`gonio complete
/// -v`): where a completion spends its time, on the user's own data.
struct Stages(std::time::Instant);

impl Stages {
    fn start() -> Stages {
        Stages(std::time::Instant::now())
    }

    fn done(&mut self, what: &str) {
        let now = std::time::Instant::now();
        tracing::debug!("{what}: {:.1} ms", (now - self.0).as_secs_f64() * 1e3);
        self.0 = now;
    }
}

#[cfg(test)]
mod tests {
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
}
