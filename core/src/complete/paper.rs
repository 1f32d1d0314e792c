//! The founding paper's method, as Scilab runs it: per θi slice Renka's cubic Shepard on the
//! (φr, θr) plane in degrees with Scilab's parameters, then per (φr, θr) a not-a-knot spline
//! across θi whose end cubic is continued to θi = 90. Where Scilab would write silent zeros
//! (too few nodes, collinear nodes, a cell outside every weight radius) the slice falls back to
//! inverse-distance weighting, with a warning.

use std::sync::Arc;

use rayon::prelude::*;

use super::warning::Warning;
use crate::interp::shepard::{
    inverse_distance, CubicShepard, Params, ShepardError, ShepardGeometry, Stencils,
};
use crate::interp::spline::extrapolation_weights;
use crate::raw::Sample;
use crate::table::{Axes, BrdfTable};
use crate::tabulate;

/// A slice gridded: its index, its values on the grid and its warnings.
type Gridded = (usize, Vec<f64>, Vec<Warning>);

/// One θi slice's nodes on the (φr, θr) plane: positions and values.
struct SliceNodes {
    x: Vec<f64>,
    y: Vec<f64>,
    f: Vec<f64>,
}

impl SliceNodes {
    fn new(nodes: &[Sample]) -> SliceNodes {
        SliceNodes {
            x: nodes.iter().map(|s| s.phr).collect(),
            y: nodes.iter().map(|s| s.tr).collect(),
            f: nodes.iter().map(|s| s.q).collect(),
        }
    }

    /// Whether `other` holds its nodes at the same positions, to the bit: then one
    /// [`ShepardGeometry`] serves both (Scilab's parameters depend on the node count alone).
    fn same_positions(&self, other: &SliceNodes) -> bool {
        let bits = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits())
        };
        bits(&self.x, &other.x) && bits(&self.y, &other.y)
    }

    /// How many positions one of `self` and `other` holds and the other does not, counted
    /// by merging the nodes in their (φr, θr) order (tabulation sorts them so; out of order
    /// the count is only an estimate, which changes which geometry a slice takes fits from,
    /// never its values).
    fn differing(&self, other: &SliceNodes) -> usize {
        let at = |n: &SliceNodes, i: usize| (n.x[i], n.y[i]);
        let cmp = |a: (f64, f64), b: (f64, f64)| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1));
        let (na, nb) = (self.x.len(), other.x.len());
        let (mut i, mut j, mut shared) = (0, 0, 0);
        while i < na && j < nb {
            match cmp(at(self, i), at(other, j)) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    shared += 1;
                    i += 1;
                    j += 1;
                }
            }
        }
        na + nb - 2 * shared
    }

    /// Scilab's parameters for this slice.
    fn params(&self) -> Params {
        Params::scilab(self.x.len())
    }

    /// The geometry `cshep2d` builds (every node fitted, any failure failing it), for
    /// evaluation at `points`; nodal fits taken from `like` where they provably come out the
    /// same.
    fn geometry(
        &self,
        like: Option<&ShepardGeometry>,
        points: &[(f64, f64)],
    ) -> Result<Arc<ShepardGeometry>, ShepardError> {
        ShepardGeometry::new_at(&self.x, &self.y, self.params(), like, points)
    }
}

/// One θi slice of the data gridded on `(phr, tr)` by the paper's cubic Shepard, on the
/// geometry of its node positions (its own or a slice's with the same positions: the values
/// are the same to the bit, see [`CubicShepard::from_geometry`]).
fn paper_slice(
    ti: f64,
    nodes: &SliceNodes,
    geometry: &Result<(Arc<ShepardGeometry>, Stencils), ShepardError>,
    points: &[(f64, f64)],
    warnings: &mut Vec<Warning>,
) -> Vec<f64> {
    let SliceNodes { x, y, f } = nodes;
    let built = match geometry {
        Ok((g, stencils)) => CubicShepard::from_geometry(g, f).map(|s| (s, stencils)),
        Err(e) => Err(*e),
    };
    let shepard = match built {
        Ok(s) => Some(s),
        Err(e) => {
            warnings.push(Warning::CoarseSlice { ti, cause: e });
            None
        }
    };
    let mut outside = 0usize;
    let out: Vec<f64> = match shepard {
        Some((s, stencils)) => s
            .eval_stencils(stencils)
            .zip(points)
            .map(|(v, &(p, t))| {
                v.unwrap_or_else(|| {
                    outside += 1;
                    inverse_distance(x, y, f, p, t)
                })
            })
            .collect(),
        None => points
            .iter()
            .map(|&(p, t)| inverse_distance(x, y, f, p, t))
            .collect(),
    };
    if outside > 0 {
        warnings.push(Warning::OutsideShepardRadius { ti, cells: outside });
    }
    out
}

/// The paper's method on the given axes.
pub(super) fn paper(samples: &[Sample], axes: Axes, warnings: &mut Vec<Warning>) -> BrdfTable {
    let Axes { ti, phr, tr } = axes;
    // Slices of the data by θi (samples are sorted by θi).
    let slices = tabulate::slices(samples);
    let nodes: Vec<SliceNodes> = slices.iter().map(|(_, n)| SliceNodes::new(n)).collect();
    // Slices whose nodes lie at the same positions (the reciprocal slices of a grid plan,
    // θi = 5, 15, … 89 on the paper's) share one geometry: its neighbour searches and
    // factorisations are made once, and each slice pays one solve per node. Grouped with the
    // first slice like them.
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, n) in nodes.iter().enumerate() {
        match groups.iter_mut().find(|g| nodes[g[0]].same_positions(n)) {
            Some(g) => g.push(i),
            None => groups.push(vec![i]),
        }
    }
    // Geometries that differ by a few nodes (the measured slices, each with its own retro
    // hole) take over each other's nodal fits away from the differences: families of groups,
    // the first (the largest) built afresh and the others from it.
    let mut families: Vec<Vec<usize>> = Vec::new();
    let mut by_size: Vec<usize> = (0..groups.len()).collect();
    by_size.sort_by_key(|&g| std::cmp::Reverse(nodes[groups[g][0]].x.len()));
    for g in by_size {
        let n = &nodes[groups[g][0]];
        let closest = families
            .iter_mut()
            .map(|f| (nodes[groups[f[0]][0]].differing(n), f))
            .filter(|(d, _)| *d <= n.x.len() / 4)
            .min_by_key(|(d, _)| *d);
        match closest {
            Some((_, f)) => f.push(g),
            None => families.push(vec![g]),
        }
    }
    let points: Vec<(f64, f64)> = phr
        .iter()
        .flat_map(|&p| tr.iter().map(move |&t| (p, t)))
        .collect();
    // One task per family, then per group, then per slice (rayon balances the nesting);
    // warnings gathered in slice order.
    let grid = |g: usize, geometry: &Result<Arc<ShepardGeometry>, ShepardError>| {
        // The evaluation weights too depend on the geometry alone: computed once for its
        // slices.
        let geometry = match geometry {
            Ok(g) => Ok((Arc::clone(g), g.stencils(&points))),
            Err(e) => Err(*e),
        };
        groups[g]
            .par_iter()
            .map(|&s| {
                let mut w = Vec::new();
                let v = paper_slice(slices[s].0, &nodes[s], &geometry, &points, &mut w);
                (s, v, w)
            })
            .collect::<Vec<_>>()
    };
    let done: Vec<Vec<Vec<Gridded>>> = families
        .par_iter()
        .map(|family| {
            let base = nodes[groups[family[0]][0]].geometry(None, &points);
            family
                .par_iter()
                .map(|&g| {
                    if g == family[0] {
                        return grid(g, &base);
                    }
                    let n = &nodes[groups[g][0]];
                    let own = n.geometry(base.as_deref().ok(), &points);
                    grid(g, &own)
                })
                .collect()
        })
        .collect();
    let mut by_slice: Vec<Option<(Vec<f64>, Vec<Warning>)>> = vec![None; slices.len()];
    for (s, v, w) in done.into_iter().flatten().flatten() {
        by_slice[s] = Some((v, w));
    }
    let (gridded, slice_warnings): (Vec<Vec<f64>>, Vec<Vec<Warning>>) = by_slice
        .into_iter()
        .map(|d| d.expect("every slice is in a group"))
        .unzip();
    warnings.extend(slice_warnings.into_iter().flatten());
    let knots: Vec<f64> = slices.iter().map(|s| s.0).collect();
    let ncell = phr.len() * tr.len();
    let mut table = BrdfTable::zeros(ti, phr, tr);
    for (i, &t) in table.ti.clone().iter().enumerate() {
        let mut block = table.q.index_axis_mut(ndarray::Axis(0), i);
        let block = block.as_slice_mut().expect("standard layout");
        if let Some(s) = knots.iter().position(|&k| (k - t).abs() < 1e-9) {
            block.copy_from_slice(&gridded[s]);
            continue;
        }
        // Spline through the slices at every (φr, θr), as weights on the slices.
        let w = extrapolation_weights(&knots, t);
        for (c, out) in block.iter_mut().enumerate().take(ncell) {
            *out = w.iter().zip(&gridded).map(|(w, g)| w * g[c]).sum();
        }
    }
    table
}
