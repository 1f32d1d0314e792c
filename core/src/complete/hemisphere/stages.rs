//! The stages of [`super::complete_subset`] that stand on their own: which (θi, θr) pairs a
//! completion needs and how each θr column is made from the slices, the slices gridded, the
//! combination along θi, and the specular guide put back; and the stages' timing.

use rayon::prelude::*;

use super::combine::{theta_i_weights, Combine, MAX_GRAZING_SLOPE};
use super::fusion::smoothstep;
use super::leave_out::LeaveOut;
use super::slices::{
    finish_slice, prepare_slice, slice_reach, GriddedSlice, SliceGrid, SliceNodes,
};
use super::uncertainty;
use crate::complete::warning::Warning;
use crate::interp::halfvec;
use crate::interp::lobe::{grazing_t, RetroLobe};
use crate::interp::smooth::Smoother;
use crate::raw::Sample;

/// `--method smoothed` moves no node's ln S by more than this many noise σ: smoothing takes
/// out noise, and a change larger than noise could have made is the local quadratic's bias
/// (a steep Fresnel rise toward grazing, a narrow peak), which the node's own value avoids.
const SMOOTH_CLAMP: f64 = 2.0;
/// Retro angles (degrees) within which the combination along θi is made in ln S, not in the
/// guide's remainder ln R, and past which in ln R; a smoothstep between.
const PLAIN_FROM: f64 = 10.0;
const PLAIN_TO: f64 = 20.0;

/// The share of the combination in ln S at retro angle `alpha` ([`PLAIN_FROM`]).
fn plain_share(alpha: f64) -> f64 {
    smoothstep((PLAIN_TO - alpha) / (PLAIN_TO - PLAIN_FROM))
}

/// The (θi, θr) pairs whose ln S a completion needs, every φr of its output each.
pub(super) struct Needed {
    /// `slot[i · nθr + k]`: the pair's row in the completion's `ext`, if needed.
    pub(super) slot: Vec<Option<usize>>,
    /// The pairs (θi index, θr index) in row order.
    pub(super) pairs: Vec<(usize, usize)>,
    /// Per θr column, the θi asked for there.
    pub(super) by_tr: Vec<Vec<usize>>,
}

/// The output cells' pairs and their reciprocal partners (`ti_of_tr`, `tr_of_ti`: the index
/// of each θr on the θi axis and back); `nt` θr values.
pub(super) fn needed_pairs(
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
pub(super) struct Columns {
    /// The largest measured θr of any slice.
    pub(super) tr_top: f64,
    /// Per slice, the θr columns it must grid.
    pub(super) wanted: Vec<Vec<usize>>,
    /// Per θr column asked for: the covering slices (indices into the slices) and, for every
    /// θi, the combination of them.
    pub(super) combos: Vec<Option<(Vec<usize>, Vec<Combine>)>>,
}

pub(super) fn columns(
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
pub(super) struct SliceJob<'a> {
    pub(super) phr: &'a [f64],
    pub(super) tr: &'a [f64],
    /// The output's φr indices.
    pub(super) j_out: &'a [usize],
    /// The whole table (not a scene's subset).
    pub(super) whole: bool,
    pub(super) lobe: Option<&'a RetroLobe>,
    pub(super) guide: Option<&'a halfvec::Guide>,
    /// The largest measured θr.
    pub(super) tr_top: f64,
    /// `--method smoothed`: each slice's node values smoothed first.
    pub(super) smooth: bool,
    /// The relative measurement noise.
    pub(super) noise: f64,
}

/// Each slice that a column needs (`wanted[s]`: its θr columns), gridded: its nodes prepared
/// (the lobe and the guide taken out), grouped with the slices of the same geometry, which
/// share its neighbour searches and factorisations, optionally smoothed, and interpolated on
/// the output grid. Their warnings go to `warnings` in slice order.
pub(super) fn grid_slices(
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
pub(super) struct Along<'a> {
    pub(super) pairs: &'a [(usize, usize)],
    pub(super) combos: &'a [Option<(Vec<usize>, Vec<Combine>)>],
    pub(super) grids: &'a [Option<SliceGrid>],
    pub(super) j_out: &'a [usize],
    pub(super) phr: &'a [f64],
    pub(super) tr: &'a [f64],
    pub(super) leave_out: &'a LeaveOut,
    /// Per slice (as `grids`), the floor of u within it ([`LeaveOut::within_slice`]).
    pub(super) within: &'a [Option<Vec<f64>>],
}

impl Along<'_> {
    /// Slice `s`'s grid, which a column's combination uses.
    fn grid(&self, s: usize) -> &SliceGrid {
        self.grids[s]
            .as_ref()
            .expect("a slice the combination uses is gridded")
    }

    /// Slice `s`'s floor of u within it, θr row `k`.
    fn within_row(&self, s: usize, k: usize) -> &[f64] {
        let np = self.phr.len();
        &self.within[s]
            .as_ref()
            .expect("a slice the combination uses is gridded")[k * np..(k + 1) * np]
    }
}

/// The axes' sines and cosines: (sin, cos) of each θi and θr, cos of each φr.
pub(super) struct Trig<'a> {
    pub(super) ti_sc: &'a [(f64, f64)],
    pub(super) tr_sc: &'a [(f64, f64)],
    pub(super) phr_cos: &'a [f64],
}

/// ln S along θi on the needed pairs, `ext[pair · nj + je]`, by each column's combination of
/// its slices ([`theta_i_weights`]); the uncertainty of that combination in the second
/// vector, the same layout; and in the third the slices' floors within them carried the same
/// way (weighted between two slices; past the last one, the last one's: the miss of a
/// surface between azimuths is much the same at neighbouring θi, and a continuation adds
/// back what it takes away).
pub(super) fn combine_along_ti(along: &Along<'_>, ti: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let Along {
        pairs,
        combos,
        j_out,
        phr,
        tr,
        leave_out,
        ..
    } = *along;
    let (nj, np) = (j_out.len(), phr.len());
    let grid = |s: usize| along.grid(s);
    // ln S along θi on the needed pairs: ext[pair * nj + je]; the uncertainty of that
    // combination in `across`, the same layout.
    let mut ext = vec![0.0; pairs.len() * nj];
    let mut across = vec![0.0; pairs.len() * nj];
    let mut within = vec![0.0; pairs.len() * nj];
    ext.par_chunks_mut(nj)
        .zip(across.par_chunks_mut(nj))
        .zip(within.par_chunks_mut(nj))
        .zip(pairs)
        .for_each(|(((row, u_row), w_row), &(i, k))| {
            let (cover, per_ti) = combos[k].as_ref().expect("a column asked for");
            // Slice s's θr row k, contiguous in φr.
            let at = |s: usize| &grid(cover[s]).ln_s[k * np..(k + 1) * np];
            let floor = |s: usize| along.within_row(cover[s], k);
            let picked = j_out
                .iter()
                .zip(row.iter_mut())
                .zip(u_row.iter_mut().zip(w_row.iter_mut()));
            match per_ti[i] {
                Combine::Linear(a, b, wa) => {
                    let (ra, rb) = (at(a), at(b));
                    let (fa, fb) = (floor(a), floor(b));
                    for ((&j, out), (u, w)) in picked {
                        *out = wa * ra[j] + (1.0 - wa) * rb[j];
                        *u = uncertainty::between(wa, ra[j], rb[j])
                            .max(leave_out.between(phr[j], tr[k], wa));
                        *w = wa * fa[j] + (1.0 - wa) * fb[j];
                    }
                }
                Combine::Grazing(a, b, dt_out) => {
                    let (ra, rb) = (at(a), at(b));
                    let fb = floor(b);
                    let dt = grazing_t(grid(cover[b]).ti) - grazing_t(grid(cover[a]).ti);
                    for ((&j, out), (u, w)) in picked {
                        let slope =
                            ((rb[j] - ra[j]) / dt).clamp(-MAX_GRAZING_SLOPE, MAX_GRAZING_SLOPE);
                        *out = rb[j] + slope * dt_out;
                        *u = uncertainty::beyond(slope, dt_out)
                            .max(leave_out.beyond(phr[j], tr[k], dt_out));
                        *w = fb[j];
                    }
                }
                Combine::Constant(a) => {
                    let (ra, fa) = (at(a), floor(a));
                    // Zero at the slice itself; below the first covering slice, how far.
                    let dt = grazing_t(ti[i]) - grazing_t(grid(cover[a]).ti);
                    for ((&j, out), (u, w)) in picked {
                        *out = ra[j];
                        *u = uncertainty::beyond(0.0, dt).max(leave_out.beyond(phr[j], tr[k], dt));
                        *w = fa[j];
                    }
                }
            }
        });
    (ext, across, within)
}

/// The specular guide put back at every needed cell of `ext` (ln R → ln S, rows of
/// `along.pairs`, `along.j_out` wide), and near retro the combination along θi made in ln S
/// instead, blended in (the comment at the call).
pub(super) fn put_guide_back(
    guide: &halfvec::Guide,
    along: &Along<'_>,
    trig: &Trig<'_>,
    ext: &mut [f64],
    across: &mut [f64],
) {
    let Along {
        pairs,
        combos,
        j_out,
        phr,
        tr,
        leave_out,
        ..
    } = *along;
    let Trig {
        ti_sc,
        tr_sc,
        phr_cos,
    } = *trig;
    let (nj, np) = (j_out.len(), phr.len());
    let grid = |s: usize| along.grid(s);
    let cos_to = PLAIN_TO.to_radians().cos();
    // Each gridded slice's sin θi and cos θi, once (a cell near retro reads two slices).
    let slice_sc: Vec<(f64, f64)> = along
        .grids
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

/// The time each stage of [`super::complete_subset`] takes, logged at debug level (`gonio complete
/// -v`): where a completion spends its time, on the user's own data.
pub(super) struct Stages(std::time::Instant);

impl Stages {
    pub(super) fn start() -> Stages {
        Stages(std::time::Instant::now())
    }

    pub(super) fn done(&mut self, what: &str) {
        let now = std::time::Instant::now();
        tracing::debug!("{what}: {:.1} ms", (now - self.0).as_secs_f64() * 1e3);
        self.0 = now;
    }
}
