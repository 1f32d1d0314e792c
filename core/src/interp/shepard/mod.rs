//! Renka's modified cubic Shepard interpolant (ACM TOMS 790, CSHEP2D), with the semantics
//! Scilab's `cshep2d` / `eval_cshep2d` give it.
//!
//! Method. C(x, y) = Σ Wk(x, y) Ck(x, y) / Σ Wk(x, y), where Ck is a cubic that takes the data
//! value at node k and fits its NC nearest neighbours by weighted least squares (weights
//! ((Rc − d)₊ / (Rc d))², with column scaling; solved through the normal equations by Cholesky —
//! Renka uses Givens QR, whose R is the Cholesky factor up to row signs, so the conditioning
//! test keeps its meaning — and Marquardt damping of the cubic terms when ill-conditioned), and Wk = ((Rk − d)₊ / (Rk d))³ with Rk the distance that
//! strictly contains the NW nearest neighbours of node k. C interpolates the data and is C².
//!
//! Limits. Outside every radius Rk no weight is positive: Renka's CS2VAL returns 0 there,
//! which [`CubicShepard::eval`] reports as `None` so callers can never take that 0 for data.
//! Cubic nodal functions overshoot near steep data and can go negative. Distances are plain
//! Euclidean in whatever coordinates the caller passes.
//!
//! Why written here rather than taken from a crate: no Rust crate implements CSHEP2D, and the
//! paper-faithful mode needs its exact neighbour, radius and conditioning rules to reproduce
//! Scilab node by node. Neighbours are found by sorting distances (ties by node index) instead
//! of Renka's cell search order (a cell grid still bounds the search); the selected sets are
//! the same because both rules include every node tied at the cut-off distance.

use std::sync::Arc;

mod cells;
mod fit;
mod reuse;

pub(crate) use cells::Cells;
use cells::PointBuckets;
use fit::{plan_node, select, solve, solve_is_finite};
use reuse::Reuse;

/// Shepard's original method, inverse-distance weighting with power 2 over all nodes: exact at
/// the nodes, bounded by their smallest and largest values, defined for any node set. The
/// completions' fallback where the cubic method cannot be built or does not reach.
pub fn inverse_distance(x: &[f64], y: &[f64], f: &[f64], px: f64, py: f64) -> f64 {
    let (mut sw, mut swf) = (0.0, 0.0);
    for i in 0..x.len() {
        let d2 = (px - x[i]).powi(2) + (py - y[i]).powi(2);
        if d2 == 0.0 {
            return f[i];
        }
        sw += 1.0 / d2;
        swf += f[i] / d2;
    }
    swf / sw
}

/// Parameters of the interpolant.
#[derive(Debug, Clone, Copy)]
pub struct Params {
    /// Nodes in each nodal least-squares fit (9 ≤ NC ≤ min(40, N − 1)).
    pub nc: usize,
    /// Nodes within each weight radius (1 ≤ NW ≤ min(40, N − 1)).
    pub nw: usize,
}

impl Params {
    /// Scilab's choice: NC = min(17, N − 1), NW = min(30, N − 1).
    pub fn scilab(n: usize) -> Self {
        Params {
            nc: 17.min(n.saturating_sub(1)),
            nw: 30.min(n.saturating_sub(1)),
        }
    }
}

/// Why the interpolant could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ShepardError {
    /// Fewer than 10 nodes, or NC / NW out of range.
    #[error("only {n} measured directions, and a smooth surface through them needs at least 10")]
    TooFewNodes {
        /// Node count.
        n: usize,
    },
    /// Two nodes at the same position.
    #[error("duplicate nodes")]
    DuplicateNodes,
    /// All nodes on a line: no unique cubic fit.
    #[error("all nodes are (nearly) collinear")]
    Collinear,
}

/// Largest neighbour list (Renka's LMX).
const MAX_NEIGHBOURS: usize = 40;
/// Relative change of squared distance below which two neighbours count as equidistant.
const TIE_TOLERANCE: f64 = 1e-5;
/// Conditioning threshold on min |diag(R)| · Rc.
const CONDITION_TOLERANCE: f64 = 0.01;

/// A built interpolant: a node geometry and the nodal cubics fitted to one set of values.
#[derive(Debug, Clone)]
pub struct CubicShepard {
    geometry: Arc<ShepardGeometry>,
    f: Vec<f64>,
    /// Nodal cubic coefficients, Renka's order: x³, x²y, xy², y³, x², xy, y², x, y.
    a: Vec<[f64; 9]>,
    /// Per node, the smallest and largest data value among the neighbours of its fit.
    local: Vec<(f64, f64)>,
}

/// Everything of a cubic Shepard interpolant that depends on the node positions alone (and on
/// the points it is built for): cells, weight radii, each nodal fit's neighbours and the
/// Cholesky factor of its normal matrix. The values enter only in
/// [`CubicShepard::from_geometry`], one triangular solve per node, so node sets at the same
/// positions (the reciprocal slices of a grid plan) pay for the neighbour searches and
/// factorisations once.
#[derive(Debug, Clone)]
pub struct ShepardGeometry {
    x: Vec<f64>,
    y: Vec<f64>,
    p: Params,
    /// Weight radius of each node.
    rw: Vec<f64>,
    /// How each node's nodal function is fitted.
    fits: Fits,
    /// Whether a node whose cubic cannot be fitted gets a constant nodal function (see
    /// [`CubicShepard::for_points`]) instead of failing the build.
    tolerant: bool,
    rmax: f64,
    cells: Cells,
    /// Per cell, the nodes whose weight disk meets it (see [`Cells::cover`]).
    cover_start: Vec<usize>,
    cover: Vec<u32>,
    /// For a geometry built for some evaluation points with every node fitted
    /// ([`ShepardGeometry::new_at`]), which nodes' weight disks reach one of them: the
    /// others' cubics are never evaluated, and their solves are skipped where they are known
    /// to succeed.
    reaching: Option<Vec<bool>>,
}

/// The nodal fits of a geometry, their lists concatenated.
#[derive(Debug, Clone, Default)]
struct Fits {
    /// Per node; `None` for the nodes a lazy build skips.
    node: Vec<Option<NodeFit>>,
    /// The fits' neighbour lists.
    near: Vec<u32>,
    regressions: Vec<Regression>,
    /// The regressions' row weights.
    weights: Vec<f64>,
    /// The regressions' Cholesky factors: upper R of the 9×9 normal matrix (damped where
    /// CSHEP2 damps), `FACTOR` entries each, row-major.
    factors: Vec<f64>,
}

impl Fits {
    /// Appends the first `m` neighbours of `order` to the lists; their range there.
    fn push_near(&mut self, order: &[(f64, usize)], m: usize) -> std::ops::Range<usize> {
        let start = self.near.len();
        self.near.extend(order[..m].iter().map(|&(_, i)| i as u32));
        start..self.near.len()
    }
}

/// A nodal fit from positions alone: ranges into its geometry's flat lists.
#[derive(Debug, Clone)]
struct NodeFit {
    /// The fit's neighbours, nearest first, in `Fits::near` (at least NC: the first
    /// NC give the local data range of [`CubicShepard::eval_bounded`]).
    near: std::ops::Range<usize>,
    /// The weighted regression (in `Fits::regressions`), or `None` for a constant
    /// nodal function.
    cubic: Option<usize>,
    /// How far the neighbour search that planned the fit reached: the squared distance of
    /// its last neighbour, rounded to f32 as `Cells::nearest` ranks them (see [`Reuse`]).
    reach: f32,
}

/// The normal equations of one nodal fit, factored: the right-hand side is all that a node's
/// values change.
#[derive(Debug, Clone)]
struct Regression {
    /// The row weights, one per neighbour from the first, in `Fits::weights`: rows
    /// added after an ill-conditioned first try keep the weights of their own radius, as in
    /// CSHEP2.
    weights: std::ops::Range<usize>,
    /// Column scales of the linear, quadratic and cubic terms.
    scale: (f64, f64, f64),
    /// How many entries of its neighbour list planning it read: the fit depends on those
    /// alone (see [`Reuse`]).
    read: usize,
    /// Γ of `fit::solve_bound`: whether a solve can be skipped.
    bound: f64,
}

/// Entries of a stored Cholesky factor: R of the 9×9 normal matrix, row-major.
const FACTOR: usize = 81;

/// [`NodeFit::reach`] of a fit whose planning read the first `read` entries of the
/// neighbour list `order`.
fn reach(order: &[(f64, usize)], read: usize) -> f32 {
    order[..read]
        .last()
        .map_or(f32::INFINITY, |&(d2, _)| d2 as f32)
}

impl CubicShepard {
    /// Builds the interpolant with Scilab's parameters.
    pub fn new(x: &[f64], y: &[f64], f: &[f64]) -> Result<Self, ShepardError> {
        Self::with_params(x, y, f, Params::scilab(x.len()))
    }

    /// Builds the interpolant. `x`, `y`, `f` have equal lengths.
    pub fn with_params(x: &[f64], y: &[f64], f: &[f64], p: Params) -> Result<Self, ShepardError> {
        Self::from_geometry(&ShepardGeometry::new(x, y, p)?, f)
    }

    /// Builds the interpolant for evaluation at `points` only: the weight radius of every node
    /// that could reach a point is found (it depends on neighbour distances alone), and a
    /// nodal cubic is fitted only when one of `points` lies inside its weight disk — exactly
    /// the nodes an evaluation there uses, so values at `points` are bit-identical to
    /// [`with_params`](Self::with_params)'s. One difference: a node whose cubic cannot be
    /// fitted (collinear neighbours even at the neighbour limit) gets a constant nodal
    /// function instead of failing the whole build, so that each node's treatment depends on
    /// its own neighbourhood only, whichever points are asked for. Elsewhere evaluation
    /// returns NaN or garbage.
    pub fn for_points(
        x: &[f64],
        y: &[f64],
        f: &[f64],
        p: Params,
        points: &[(f64, f64)],
    ) -> Result<Self, ShepardError> {
        Self::from_geometry(&ShepardGeometry::for_points(x, y, p, points)?, f)
    }

    /// Fits the values `f` (one per node of `geometry`) on a geometry built before: the same
    /// interpolant, to the bit, as building both at once.
    pub fn from_geometry(geometry: &Arc<ShepardGeometry>, f: &[f64]) -> Result<Self, ShepardError> {
        let g = geometry;
        let n = g.x.len();
        assert!(f.len() == n, "one value per node");
        let mut a = vec![[f64::NAN; 9]; n];
        let mut local = vec![(f64::NAN, f64::NAN); n];
        for (k, fit) in g.fits.node.iter().enumerate() {
            let Some(fit) = fit else { continue };
            let near = &g.fits.near[fit.near.clone()];
            if let (Some(reaching), Some(i)) = (&g.reaching, fit.cubic) {
                if !reaching[k] && solve_is_finite(k, f, near, &g.fits, i) {
                    continue;
                }
            }
            a[k] = match fit.cubic {
                Some(i) => match solve(k, &g.x, &g.y, f, near, &g.fits, i) {
                    Some(c) => c,
                    None if g.tolerant => [0.0; 9],
                    None => return Err(ShepardError::Collinear),
                },
                None => [0.0; 9],
            };
            local[k] = near[..g.p.nc].iter().fold((f[k], f[k]), |(lo, hi), &i| {
                (lo.min(f[i as usize]), hi.max(f[i as usize]))
            });
        }
        Ok(CubicShepard {
            geometry: Arc::clone(geometry),
            f: f.to_vec(),
            a,
            local,
        })
    }

    /// Largest weight radius.
    pub fn rmax(&self) -> f64 {
        self.geometry.rmax
    }

    /// Value at `(px, py)`; `None` where the point lies outside every weight radius (where
    /// Renka's CS2VAL and Scilab's `eval_cshep2d` silently return 0).
    pub fn eval(&self, px: f64, py: f64) -> Option<f64> {
        self.eval_with(px, py, Mode::Plain)
    }

    /// Like [`eval`](Self::eval), but each nodal cubic is clamped to the range of the data it
    /// was fitted to. Still exact at the nodes and continuous, no longer C²; it cannot
    /// overshoot the local data. Renka's nodal cubics, fitted to noisy values on nodes that
    /// are locally nearly collinear (two arcs of a polar grid), can take huge values a few
    /// degrees away — harmless in his tests, a factor of e^40 once the values are logarithms.
    pub fn eval_bounded(&self, px: f64, py: f64) -> Option<f64> {
        self.eval_with(px, py, Mode::Bounded)
    }

    /// The weighted blend of the nodal functions at (`px`, `py`), as `mode` asks. The sums are
    /// the same in every mode (the limited mode only also notes each quadrant's nearest node),
    /// so `eval` stays Scilab's to the bit.
    fn eval_with(&self, px: f64, py: f64, mode: Mode) -> Option<f64> {
        let (mut sw, mut swc) = (0.0, 0.0);
        let bounded = mode != Mode::Plain;
        // Per quadrant: squared distance and value of the nearest node (limited mode).
        let mut nearest = [(f64::INFINITY, 0.0); 4];
        let visited = self.geometry.terms(px, py, |k, dx, dy, w| {
            sw += w;
            swc += w * self.nodal(k, dx, dy, bounded);
            if mode == Mode::Limited {
                // dx, dy run from the node to the point: the node lies at (−dx, −dy).
                let q = usize::from(dx <= 0.0) + 2 * usize::from(dy <= 0.0);
                let d2 = dx * dx + dy * dy;
                if d2 < nearest[q].0 {
                    nearest[q] = (d2, self.f[k]);
                }
            }
        });
        match visited {
            Err(k) => Some(self.f[k]),
            Ok(()) => (sw > 0.0).then(|| {
                let v = swc / sw;
                let found = nearest.iter().filter(|n| n.0.is_finite());
                if found.clone().count() < 2 {
                    return v;
                }
                let (lo, hi) = found.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), n| {
                    (lo.min(n.1), hi.max(n.1))
                });
                v.max(lo).min(hi)
            }),
        }
    }

    /// Like [`eval_bounded`](Self::eval_bounded), the result then limited to the range of the
    /// values of the point's enclosing nodes: in each quadrant around the point, the nearest
    /// node whose weight disk holds it. Each nodal cubic is bounded by the data it was fitted
    /// to, but where the nodes are sparse those data reach far (a specular peak 15° of
    /// azimuth away), and the blend of such cubics can exceed every node around the point by
    /// a factor of ten in a gap of the plan; between its enclosing nodes the interpolant now
    /// stays within their values, a limiter in the sense of monotone schemes. Still exact at
    /// the nodes and continuous; an extremum between nodes is cut to the largest (smallest)
    /// enclosing value. Where fewer than two quadrants hold a node (the edge of the data), the
    /// value is left as it is.
    pub fn eval_limited(&self, px: f64, py: f64) -> Option<f64> {
        self.eval_with(px, py, Mode::Limited)
    }

    /// Node `k`'s nodal function at offset (`dx`, `dy`) from it.
    fn nodal(&self, k: usize, dx: f64, dy: f64, bounded: bool) -> f64 {
        let a = &self.a[k];
        let value = ((a[0] * dx + a[1] * dy + a[4]) * dx + (a[2] * dy + a[5]) * dy + a[7]) * dx
            + ((a[3] * dy + a[6]) * dy + a[8]) * dy
            + self.f[k];
        if bounded {
            // Not `clamp`: it panics on a NaN bound; equal to it for ordered bounds.
            value.max(self.local[k].0).min(self.local[k].1)
        } else {
            value
        }
    }

    /// [`eval`](Self::eval) at every point of `stencils` (made by [`ShepardGeometry::stencils`]
    /// on this interpolant's geometry), to the bit, in their order: only the nodal functions
    /// are evaluated, the weights having been computed once for every value set.
    pub fn eval_stencils<'a>(
        &'a self,
        stencils: &'a Stencils,
    ) -> impl Iterator<Item = Option<f64>> + 'a {
        stencils.point.iter().map(move |s| match *s {
            Stencil::Node(k) => Some(self.f[k]),
            Stencil::Weighted { ref terms, sw } => {
                let mut swc = 0.0;
                for &(k, dx, dy, w) in &stencils.terms[terms.clone()] {
                    swc += w * self.nodal(k as usize, dx, dy, false);
                }
                (sw > 0.0).then(|| swc / sw)
            }
        })
    }
}

/// How [`CubicShepard`] evaluates: Renka's plain blend, each nodal cubic bounded by its data,
/// or that bounded blend limited to the enclosing nodes' values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Plain,
    Bounded,
    Limited,
}

/// The weights of evaluations at some points, from positions alone: what the slices of one
/// geometry share when they are evaluated at the same points (see
/// [`CubicShepard::eval_stencils`]).
#[derive(Debug, Clone)]
pub struct Stencils {
    point: Vec<Stencil>,
    /// The weighted nodes of all points: node, offset from it, weight.
    terms: Vec<(u32, f64, f64, f64)>,
}

/// How one point is answered.
#[derive(Debug, Clone)]
enum Stencil {
    /// By the value of the node there.
    Node(usize),
    /// By the weighted nodal functions `terms` (a range of `Stencils::terms`), their weights
    /// summing to `sw`.
    Weighted {
        terms: std::ops::Range<usize>,
        sw: f64,
    },
}

impl ShepardGeometry {
    /// The weighted nodes of an evaluation at (`px`, `py`), in the order the sums take them:
    /// `visit(k, dx, dy, w)` for each node whose weight disk holds the point; `Err(k)` when the
    /// point is node `k` (answered by its value). A grid point that is a node (most of the
    /// paper's measured grid) is found among the few nodes of its own cell, before any weight
    /// is computed.
    fn terms(
        &self,
        px: f64,
        py: f64,
        mut visit: impl FnMut(usize, f64, f64, f64),
    ) -> Result<(), usize> {
        if let Some(k) = self.cells.node_at(&self.x, &self.y, px, py) {
            return Err(k);
        }
        let c = self.cells.cy(py) * self.cells.nx + self.cells.cx(px);
        for &k in &self.cover[self.cover_start[c]..self.cover_start[c + 1]] {
            let k = k as usize;
            let (dx, dy) = (px - self.x[k], py - self.y[k]);
            let d = (dx * dx + dy * dy).sqrt();
            let r = self.rw[k];
            if d >= r {
                continue;
            }
            if d == 0.0 {
                return Err(k);
            }
            visit(k, dx, dy, (1.0 / d - 1.0 / r).powi(3));
        }
        Ok(())
    }

    /// The weights of evaluations at `points` by any interpolant on this geometry.
    pub fn stencils(&self, points: &[(f64, f64)]) -> Stencils {
        let mut terms = Vec::new();
        let point = points
            .iter()
            .map(|&(px, py)| {
                let start = terms.len();
                let mut sw = 0.0;
                let visited = self.terms(px, py, |k, dx, dy, w| {
                    sw += w;
                    terms.push((k as u32, dx, dy, w));
                });
                match visited {
                    Err(k) => {
                        terms.truncate(start);
                        Stencil::Node(k)
                    }
                    Ok(()) => Stencil::Weighted {
                        terms: start..terms.len(),
                        sw,
                    },
                }
            })
            .collect();
        Stencils { point, terms }
    }

    /// The geometry of [`CubicShepard::with_params`]: every node fitted, and a node whose
    /// cubic cannot be fitted fails the build.
    pub fn new(x: &[f64], y: &[f64], p: Params) -> Result<Arc<Self>, ShepardError> {
        Ok(Arc::new(Self::build(x, y, p, None, false, None, None)?))
    }

    /// The geometry [`new`](Self::new) builds (every node fitted, the same errors), for
    /// evaluation at `points` only: the lists of which weight disks meet which cell are made
    /// for the cells of the points that are not nodes alone. Elsewhere evaluation returns
    /// garbage. With `like` (another geometry built by `new` or this), every nodal fit that
    /// provably comes out the same is taken from it: that of a node at the same position whose
    /// neighbour search cannot have seen any node the two sets do not share (see [`Reuse`]).
    /// Slices of a grid plan that differ by the few nodes of their retro holes then plan only
    /// the fits around those holes.
    pub fn new_at(
        x: &[f64],
        y: &[f64],
        p: Params,
        like: Option<&ShepardGeometry>,
        points: &[(f64, f64)],
    ) -> Result<Arc<Self>, ShepardError> {
        Ok(Arc::new(Self::build(
            x,
            y,
            p,
            None,
            false,
            like,
            Some(points),
        )?))
    }

    /// The geometry of [`CubicShepard::for_points`]: built for evaluation at `points` only,
    /// a node whose cubic cannot be fitted getting a constant nodal function.
    pub fn for_points(
        x: &[f64],
        y: &[f64],
        p: Params,
        points: &[(f64, f64)],
    ) -> Result<Arc<Self>, ShepardError> {
        Ok(Arc::new(Self::build(
            x,
            y,
            p,
            Some(points),
            true,
            None,
            None,
        )?))
    }

    fn build(
        x: &[f64],
        y: &[f64],
        p: Params,
        points: Option<&[(f64, f64)]>,
        tolerant: bool,
        like: Option<&ShepardGeometry>,
        eval_at: Option<&[(f64, f64)]>,
    ) -> Result<Self, ShepardError> {
        let n = x.len();
        assert!(y.len() == n, "x, y lengths differ");
        let lmax = MAX_NEIGHBOURS.min(n.saturating_sub(1));
        if n < 10 || p.nc < 9 || p.nw < 1 || p.nc.max(p.nw) > lmax {
            return Err(ShepardError::TooFewNodes { n });
        }
        let mut rw = vec![0.0; n];
        let mut fits = Fits {
            node: vec![None; n],
            ..Fits::default()
        };
        if points.is_none() {
            // Every node is fitted: the lists' sizes are known but for the few fits that
            // take more rows, so they are not grown (and copied) along the way.
            let rows = n * (p.nc.max(p.nw) + 4);
            fits.regressions.reserve(n);
            fits.factors.reserve(n * FACTOR);
            fits.weights.reserve(rows);
            fits.near.reserve(rows);
        }
        let cells = Cells::new(x, y);
        let mut order: Vec<(f64, usize)> = Vec::with_capacity(lmax);
        let mut keys: Vec<u64> = Vec::with_capacity(8 * lmax);
        // Most fits stop a few neighbours past max(NC, NW); fetch that many first and the
        // full LMAX only for the fits that need more (an ill-conditioned neighbourhood).
        let want = (p.nc.max(p.nw) + 8).min(lmax);
        // `order` may already hold k's nearest `want` (or LMAX) neighbours from pass 1: they
        // are a prefix of any longer list (neighbours rank on unique keys), so the fit is the
        // same as with a fresh search.
        // A planned node's regression is the last of `fits.regressions`.
        let plan = |k: usize,
                    order: &mut Vec<(f64, usize)>,
                    keys: &mut Vec<u64>,
                    fits: &mut Fits,
                    searched: bool|
         -> Result<f64, ShepardError> {
            if !searched {
                cells.nearest(x, y, k, want, keys, order);
            }
            Ok(match plan_node(k, x, y, order, p, lmax, fits)? {
                Some(rw) => rw,
                None => {
                    cells.nearest(x, y, k, lmax, keys, order);
                    plan_node(k, x, y, order, p, lmax, fits)?.expect("all LMAX neighbours given")
                }
            })
        };
        let mut pre_cover = None;
        // Pass 1's neighbour lists, kept for the fits of the nodes the points need.
        let mut searched: Vec<Option<Vec<(f64, usize)>>> = vec![None; n];
        let needed: Vec<bool> = match points {
            None => vec![true; n],
            Some(points) => {
                // A point that is a node is answered with the node's value before any weight
                // is computed (`eval_with`): no fit is needed for it.
                let points: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|&&(px, py)| cells.node_at(x, y, px, py).is_none())
                    .copied()
                    .collect();
                let buckets = PointBuckets::new(&cells, &points);
                // Pass 1 only, for the weight radii — and not even that for a node provably
                // too far from every point for its disk to reach one.
                let live = cells.live_cells(lmax, &buckets, &points);
                for (k, rwk) in rw.iter_mut().enumerate() {
                    if !live[cells.cy(y[k]) * cells.nx + cells.cx(x[k])] {
                        continue;
                    }
                    let closest = |r: f64| buckets.closest_within(&cells, &points, x[k], y[k], r);
                    if !cells.may_reach(x, y, k, lmax, closest) {
                        continue;
                    }
                    cells.nearest(x, y, k, want, &mut keys, &mut order);
                    let sel = match select(&order, p, lmax)? {
                        Some(s) => s,
                        None => {
                            cells.nearest(x, y, k, lmax, &mut keys, &mut order);
                            select(&order, p, lmax)?.expect("all LMAX neighbours given")
                        }
                    };
                    *rwk = sel.rws.sqrt();
                    searched[k] = Some(order.clone());
                }
                let (start, cover) = cells.cover(x, y, &rw, None);
                let needed = reaching(&cells, &start, &cover, x, y, &rw, &points);
                // A fit gives back the weight radius of pass 1, so these lists stay right.
                pre_cover = Some((start, cover));
                needed
            }
        };
        let reuse = like.and_then(|base| Reuse::new(base, x, y, p));
        for k in (0..n).filter(|&k| needed[k]) {
            if let Some(rwk) = reuse
                .as_ref()
                .and_then(|r| r.copy_fit(k, x[k], y[k], &mut fits))
            {
                rw[k] = rwk;
                continue;
            }
            let have = match searched[k].take() {
                Some(list) => {
                    order = list;
                    true
                }
                None => false,
            };
            let (rwk, fit) = match plan(k, &mut order, &mut keys, &mut fits, have) {
                Ok(rwk) => {
                    let i = fits.regressions.len() - 1;
                    let (rows, read) =
                        (fits.regressions[i].weights.len(), fits.regressions[i].read);
                    let near = fits.push_near(&order, rows.max(p.nc));
                    (
                        rwk,
                        NodeFit {
                            near,
                            cubic: Some(i),
                            reach: reach(&order, read),
                        },
                    )
                }
                Err(ShepardError::Collinear) if tolerant => {
                    // A constant nodal function; the radius from pass 1 on the full list.
                    cells.nearest(x, y, k, lmax, &mut keys, &mut order);
                    let sel = select(&order, p, lmax)?.expect("all LMAX neighbours given");
                    let near = fits.push_near(&order, p.nc);
                    let reach = reach(&order, order.len());
                    (
                        sel.rws.sqrt(),
                        NodeFit {
                            near,
                            cubic: None,
                            reach,
                        },
                    )
                }
                Err(e) => return Err(e),
            };
            rw[k] = rwk;
            fits.node[k] = Some(fit);
        }
        let rmax = rw.iter().copied().fold(0.0, f64::max);
        let mut reach = None;
        let (cover_start, cover) = match (pre_cover, eval_at) {
            (Some(c), _) => c,
            (None, None) => cells.cover(x, y, &rw, None),
            (None, Some(points)) => {
                // Only the cells of the points that are not nodes are ever looked up.
                let points: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|&&(px, py)| cells.node_at(x, y, px, py).is_none())
                    .copied()
                    .collect();
                let mut on = vec![false; cells.nx * cells.ny];
                for &(px, py) in &points {
                    on[cells.cy(py) * cells.nx + cells.cx(px)] = true;
                }
                let (start, cover) = cells.cover(x, y, &rw, Some(&on));
                reach = Some(reaching(&cells, &start, &cover, x, y, &rw, &points));
                (start, cover)
            }
        };
        Ok(ShepardGeometry {
            x: x.to_vec(),
            y: y.to_vec(),
            p,
            rw,
            fits,
            tolerant,
            rmax,
            cells,
            cover_start,
            cover,
            reaching: reach,
        })
    }
}

/// Which nodes' weight disks (radii `rw`, lists `start`, `cover` of [`Cells::cover`]) hold
/// one of `points` (none of them a node) strictly inside: the nodes an evaluation at the
/// points uses, by the test `eval_with` makes, to the bit.
fn reaching(
    cells: &Cells,
    start: &[usize],
    cover: &[u32],
    x: &[f64],
    y: &[f64],
    rw: &[f64],
    points: &[(f64, f64)],
) -> Vec<bool> {
    let mut needed = vec![false; x.len()];
    for &(px, py) in points {
        let c = cells.cy(py) * cells.nx + cells.cx(px);
        for &k in &cover[start[c]..start[c + 1]] {
            let k = k as usize;
            if needed[k] {
                continue;
            }
            let (dx, dy) = (px - x[k], py - y[k]);
            if (dx * dx + dy * dy).sqrt() < rw[k] {
                needed[k] = true;
            }
        }
    }
    needed
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scattered but deterministic point set in the unit square (Halton 2, 3).
    fn halton(n: usize) -> (Vec<f64>, Vec<f64>) {
        let h = |mut i: usize, b: usize| {
            let (mut f, mut r) = (1.0, 0.0);
            while i > 0 {
                f /= b as f64;
                r += f * (i % b) as f64;
                i /= b;
            }
            r
        };
        (
            (1..=n).map(|i| h(i, 2)).collect(),
            (1..=n).map(|i| h(i, 3)).collect(),
        )
    }

    fn franke(x: f64, y: f64) -> f64 {
        0.75 * (-((9.0 * x - 2.0).powi(2) + (9.0 * y - 2.0).powi(2)) / 4.0).exp()
            + 0.75 * (-(9.0 * x + 1.0).powi(2) / 49.0 - (9.0 * y + 1.0) / 10.0).exp()
            + 0.5 * (-((9.0 * x - 7.0).powi(2) + (9.0 * y - 3.0).powi(2)) / 4.0).exp()
            - 0.2 * (-(9.0 * x - 4.0).powi(2) - (9.0 * y - 7.0).powi(2)).exp()
    }

    /// Nodes on arcs of a polar plan (radius 60…85 every 5) at azimuths that leave a 15° gap
    /// (150 → 165) below a sharp ridge at 180 (values are a log-scale specular peak rising
    /// 4 over its last 15°), mirrored across the plane as the slices are.
    fn ridge() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (mut x, mut y, mut f) = (Vec::new(), Vec::new(), Vec::new());
        for phi in [
            105.0, 120.0, 135.0, 150.0, 165.0, 170.0, 174.0, 177.0, 180.0, 183.0, 186.0, 190.0,
            195.0,
        ] {
            for r in [60.0, 65.0, 70.0, 75.0, 80.0, 85.0] {
                let p: f64 = f64::to_radians(phi);
                x.push(r * p.cos());
                y.push(r * p.sin());
                let off: f64 = (180.0f64 - phi).abs();
                f.push(-4.0 + 4.0 * (-(off / 9.0).powi(2)).exp() + 0.02 * (r - 60.0));
            }
        }
        (x, y, f)
    }

    /// In the gap the nodal cubics of the ridge's flank, bounded only by the data they were
    /// fitted to (which reach the ridge), carry the blend far above every node around the gap;
    /// the limited evaluation stays within the enclosing nodes and near the truth.
    #[test]
    fn the_limited_evaluation_does_not_overshoot_a_gap_below_a_ridge() {
        let (x, y, f) = ridge();
        let s = CubicShepard::new(&x, &y, &f).unwrap();
        // The largest value on the arcs that bound the gap (φ = 150 and 165).
        let bound = -4.0 + 4.0 * (-(15.0f64 / 9.0).powi(2)).exp() + 0.02 * 25.0;
        let mut overshoot: f64 = 0.0;
        for phi in [157.5f64, 160.0] {
            for r in [62.5, 67.5, 72.5, 77.5, 82.5] {
                let p = phi.to_radians();
                let (px, py) = (r * p.cos(), r * p.sin());
                let truth = -4.0 + 4.0 * (-((180.0 - phi) / 9.0).powi(2)).exp() + 0.02 * (r - 60.0);
                let b = s.eval_bounded(px, py).unwrap();
                let l = s.eval_limited(px, py).unwrap();
                overshoot = overshoot.max(b - bound);
                assert!(l <= bound + 1e-12, "φ {phi}, r {r}: {l} above {bound}");
                assert!((l - truth).abs() < 0.3, "φ {phi}, r {r}: {l} vs {truth}");
            }
        }
        assert!(
            overshoot > 0.8,
            "the bounded cubics overshoot by only {overshoot}"
        );
    }

    /// Exact at the nodes, and on smooth, evenly scattered data the limiter rarely acts.
    #[test]
    fn the_limited_evaluation_is_exact_at_nodes_and_leaves_smooth_data_alone() {
        let (x, y) = halton(120);
        let f: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| franke(a, b)).collect();
        let s = CubicShepard::new(&x, &y, &f).unwrap();
        for k in 0..x.len() {
            assert_eq!(s.eval_limited(x[k], y[k]), Some(f[k]));
        }
        let (mut same, mut total) = (0, 0);
        for i in 1..40 {
            for j in 1..40 {
                let (px, py) = (i as f64 / 40.0, j as f64 / 40.0);
                let (b, l) = (s.eval_bounded(px, py), s.eval_limited(px, py));
                total += 1;
                same += usize::from(b == l);
            }
        }
        assert!(
            same * 10 >= total * 8,
            "the limiter acted at {} of {total} points",
            total - same
        );
    }

    #[test]
    fn reproduces_data_at_nodes() {
        let (x, y) = halton(100);
        let f: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| franke(a, b)).collect();
        let s = CubicShepard::new(&x, &y, &f).unwrap();
        for i in 0..x.len() {
            assert_eq!(s.eval(x[i], y[i]), Some(f[i]));
        }
    }

    #[test]
    fn exact_for_cubics() {
        let (x, y) = halton(60);
        let cubic = |x: f64, y: f64| 1.0 + 2.0 * x - y + x * y + 0.5 * x * x * y - y * y * y;
        let f: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| cubic(a, b)).collect();
        let s = CubicShepard::new(&x, &y, &f).unwrap();
        for &(px, py) in &[(0.31, 0.77), (0.5, 0.5), (0.9, 0.12), (0.05, 0.95)] {
            let v = s.eval(px, py).unwrap();
            assert!((v - cubic(px, py)).abs() < 1e-9, "{v} vs {}", cubic(px, py));
        }
    }

    #[test]
    fn franke_error_in_renka_range() {
        // Renka (TOMS 790) reports max errors of order 1e-2 for Franke's function on 100
        // scattered nodes; we check max ≤ 0.05 and mean ≤ 0.005 on a 33×33 grid.
        let (x, y) = halton(100);
        let f: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| franke(a, b)).collect();
        let s = CubicShepard::new(&x, &y, &f).unwrap();
        let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0);
        for i in 0..33 {
            for j in 0..33 {
                let (px, py) = (0.05 + 0.9 * i as f64 / 32.0, 0.05 + 0.9 * j as f64 / 32.0);
                let e = (s.eval(px, py).unwrap() - franke(px, py)).abs();
                max = max.max(e);
                sum += e;
                n += 1;
            }
        }
        assert!(max < 0.05, "max error {max}");
        assert!(sum / (n as f64) < 0.005, "mean error {}", sum / n as f64);
    }

    #[test]
    fn errors_and_no_silent_zero() {
        let x: Vec<f64> = (0..12).map(|i| i as f64).collect();
        assert_eq!(
            CubicShepard::new(&x, &x, &x).unwrap_err(),
            ShepardError::Collinear
        );
        assert!(matches!(
            CubicShepard::new(&x[..9], &x[..9], &x[..9]),
            Err(ShepardError::TooFewNodes { n: 9 })
        ));
        let (mut hx, mut hy) = halton(30);
        hx[0] = hx[7];
        hy[0] = hy[7];
        assert_eq!(
            CubicShepard::new(&hx, &hy, &hx).unwrap_err(),
            ShepardError::DuplicateNodes
        );
        let (hx, hy) = halton(50);
        let s = CubicShepard::new(&hx, &hy, &hx).unwrap();
        assert_eq!(s.eval(100.0, 100.0), None);
    }

    #[test]
    fn fitting_only_for_some_points_gives_the_same_values_there() {
        let (x, y) = halton(300);
        let f: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| franke(a, b)).collect();
        let p = Params { nc: 13, nw: 20 };
        let full = CubicShepard::with_params(&x, &y, &f, p).unwrap();
        // A small corner of the square, some of its points on nodes.
        let mut pts: Vec<(f64, f64)> = (0..50)
            .map(|i| (0.8 + 0.004 * i as f64, 0.1 + 0.003 * (i % 7) as f64))
            .collect();
        pts.push((x[3], y[3]));
        // And a few on and beyond the nodes' box, where the border cells answer.
        pts.extend([(1.02, 0.5), (-0.01, -0.02), (0.3, 1.0), (0.0, 0.7)]);
        let lazy = CubicShepard::for_points(&x, &y, &f, p, &pts).unwrap();
        for &(a, b) in &pts {
            assert_eq!(
                full.eval_bounded(a, b).map(f64::to_bits),
                lazy.eval_bounded(a, b).map(f64::to_bits)
            );
            assert_eq!(
                full.eval(a, b).map(f64::to_bits),
                lazy.eval(a, b).map(f64::to_bits)
            );
        }
        // Far fewer fits were made.
        let fitted = lazy.a.iter().filter(|c| c[0].is_finite()).count();
        assert!(fitted < 100, "{fitted} of 300 fitted");
        // Weight radii are exact where computed (zero where provably out of reach).
        let computed = lazy.geometry.rw.iter().filter(|&&r| r > 0.0).count();
        assert!(computed < 300, "{computed}");
        for (a, b) in lazy.geometry.rw.iter().zip(&full.geometry.rw) {
            assert!(*a == 0.0 || a == b);
        }
    }

    #[test]
    fn a_shared_geometry_fits_any_values_as_a_fresh_build_does() {
        // One geometry, on a polar grid like a reciprocal slice's (collinear rings, so that
        // some fits need extra rows or damping), fitted to two unrelated value sets.
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for r in [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 85.0] {
            for i in 0..19 {
                let t = (10.0 * i as f64).to_radians();
                x.push(r * t.cos());
                y.push(r * t.sin());
            }
        }
        x.push(0.0);
        y.push(0.0);
        let p = Params { nc: 13, nw: 20 };
        let pts: Vec<(f64, f64)> = (0..40)
            .map(|i| (-70.0 + 3.5 * i as f64, 5.0 + 2.0 * (i % 9) as f64))
            .collect();
        let geometry = ShepardGeometry::for_points(&x, &y, p, &pts).unwrap();
        let values = [
            x.iter()
                .zip(&y)
                .map(|(&a, &b)| franke(a / 90.0 + 0.5, b / 90.0))
                .collect::<Vec<_>>(),
            x.iter()
                .zip(&y)
                .map(|(&a, &b)| (0.03 * a).sin() * b.abs().ln_1p())
                .collect(),
        ];
        for f in &values {
            let shared = CubicShepard::from_geometry(&geometry, f).unwrap();
            let fresh = CubicShepard::for_points(&x, &y, f, p, &pts).unwrap();
            let full = CubicShepard::with_params(&x, &y, f, p).unwrap();
            for &(a, b) in &pts {
                let v = shared.eval_bounded(a, b).map(f64::to_bits);
                assert!(v.is_some(), "({a}, {b}) out of reach");
                assert_eq!(v, fresh.eval_bounded(a, b).map(f64::to_bits));
                assert_eq!(v, full.eval_bounded(a, b).map(f64::to_bits));
                assert_eq!(
                    shared.eval(a, b).map(f64::to_bits),
                    full.eval(a, b).map(f64::to_bits)
                );
            }
        }
    }

    /// A (φr, θr) grid like a measured slice's of the paper's plan, without the nodes within
    /// 6° of (0, `hole`): columns dense near φr = 0, rows every 5°.
    fn paper_like_slice(hole: f64) -> (Vec<f64>, Vec<f64>) {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        let columns = [
            0.0, 2.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0, 90.0, 120.0, 150.0, 180.0,
        ];
        for p in columns {
            for t in (1..=17).map(|i| 5.0 * i as f64) {
                if (p * p + (t - hole) * (t - hole)).sqrt() > 6.0 {
                    x.push(p);
                    y.push(t);
                }
            }
        }
        (x, y)
    }

    #[test]
    fn a_geometry_for_points_taking_fits_from_another_equals_a_fresh_build() {
        let p = Params::scilab(200);
        let (ax, ay) = paper_like_slice(40.0);
        let (bx, by) = paper_like_slice(55.0);
        let base = ShepardGeometry::new(&ax, &ay, p).unwrap();
        // Every output cell of a grid, most of them nodes; and a few scattered points.
        let mut points: Vec<(f64, f64)> = [0.0, 2.0, 5.0, 10.0, 20.0, 30.0, 45.0, 90.0, 180.0]
            .iter()
            .flat_map(|&u| (1..=17).map(move |i| (u, 5.0 * i as f64)))
            .collect();
        points.extend([(1.0, 52.0), (3.0, 57.5), (70.0, 33.0)]);
        let reuse = Reuse::new(&base, &bx, &by, p).expect("few differing nodes");
        let mut scratch = Fits {
            node: vec![None; bx.len()],
            ..Fits::default()
        };
        let copied = (0..bx.len())
            .filter(|&k| reuse.copy_fit(k, bx[k], by[k], &mut scratch).is_some())
            .count();
        assert!(
            copied > bx.len() / 2,
            "{copied} of {} fits taken over",
            bx.len()
        );
        assert!(copied < bx.len(), "the fits around the holes are planned");
        let derived = ShepardGeometry::new_at(&bx, &by, p, Some(&base), &points).unwrap();
        let fresh = ShepardGeometry::new(&bx, &by, p).unwrap();
        assert_eq!(
            derived.rw.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
            fresh.rw.iter().map(|r| r.to_bits()).collect::<Vec<_>>()
        );
        let skipped =
            |g: &ShepardGeometry| g.reaching.as_ref().unwrap().iter().filter(|r| !**r).count();
        assert!(
            skipped(&derived) > bx.len() / 2,
            "most nodes reach no point"
        );
        for f in [
            bx.iter()
                .zip(&by)
                .map(|(&a, &b)| franke(a / 180.0, b / 90.0))
                .collect::<Vec<_>>(),
            bx.iter()
                .zip(&by)
                .map(|(&a, &b)| (0.03 * a).cos() / (1.0 + b))
                .collect(),
        ] {
            let own = CubicShepard::from_geometry(&derived, &f).unwrap();
            let full = CubicShepard::from_geometry(&fresh, &f).unwrap();
            for &(u, v) in &points {
                assert_eq!(
                    own.eval(u, v).map(f64::to_bits),
                    full.eval(u, v).map(f64::to_bits),
                    "({u}, {v})"
                );
            }
        }
    }

    #[test]
    fn a_geometry_for_points_fails_where_a_full_build_fails() {
        // Values no solve can hold, at a node far from every point: its solve is not skipped.
        let p = Params::scilab(200);
        let (x, y) = paper_like_slice(40.0);
        let points = [(1.0, 41.0), (3.0, 38.0)];
        let g = ShepardGeometry::new_at(&x, &y, p, None, &points).unwrap();
        let far = (0..x.len())
            .find(|&k| x[k] == 180.0 && y[k] == 50.0)
            .unwrap();
        assert!(!g.reaching.as_ref().unwrap()[far]);
        let finite: Vec<f64> = x
            .iter()
            .zip(&y)
            .map(|(&a, &b)| franke(a / 180.0, b / 90.0))
            .collect();
        assert!(CubicShepard::from_geometry(&g, &finite).is_ok());
        for bad in [f64::NAN, f64::INFINITY, f64::MAX] {
            let mut f = finite.clone();
            f[far] = bad;
            f[far - 1] = -bad;
            let full = CubicShepard::with_params(&x, &y, &f, p).map(|_| ());
            assert_eq!(full, Err(ShepardError::Collinear), "{bad}");
            assert_eq!(
                CubicShepard::from_geometry(&g, &f).map(|_| ()),
                full,
                "{bad}"
            );
        }
    }

    #[test]
    fn points_on_nodes_need_no_fit() {
        let (x, y) = halton(200);
        let f: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| franke(a, b)).collect();
        let p = Params { nc: 13, nw: 20 };
        let pts: Vec<(f64, f64)> = x.iter().zip(&y).map(|(&a, &b)| (a, b)).collect();
        let lazy = CubicShepard::for_points(&x, &y, &f, p, &pts).unwrap();
        assert!(lazy.a.iter().all(|c| c[0].is_nan()), "a fit was made");
        for (k, &(a, b)) in pts.iter().enumerate() {
            assert_eq!(lazy.eval_bounded(a, b), Some(f[k]));
        }
        // One point off the nodes: only the nodes whose disks hold it are fitted.
        let full = CubicShepard::with_params(&x, &y, &f, p).unwrap();
        let lazy = CubicShepard::for_points(&x, &y, &f, p, &[(0.51, 0.49)]).unwrap();
        let fitted = lazy.a.iter().filter(|c| c[0].is_finite()).count();
        let reach = (0..200)
            .filter(|&k| {
                ((0.51 - x[k]).powi(2) + (0.49 - y[k]).powi(2)).sqrt() < full.geometry.rw[k]
            })
            .count();
        assert_eq!(fitted, reach);
        assert_eq!(
            lazy.eval_bounded(0.51, 0.49).map(f64::to_bits),
            full.eval_bounded(0.51, 0.49).map(f64::to_bits)
        );
    }

    #[test]
    fn nearest_equals_a_sorted_scan() {
        // Scattered nodes, and a polar grid full of exact ties.
        let (hx, hy) = halton(300);
        let mut gx = Vec::new();
        let mut gy = Vec::new();
        for r in 1..=12 {
            for a in 0..24 {
                let t = (a as f64 * 15.0).to_radians();
                gx.push(r as f64 * 5.0 * t.cos());
                gy.push(r as f64 * 5.0 * t.sin());
            }
        }
        for (x, y) in [(hx, hy), (gx, gy)] {
            let cells = Cells::new(&x, &y);
            let (mut keys, mut out) = (Vec::new(), Vec::new());
            for k in (0..x.len()).step_by(7) {
                for m in [1, 13, 28, 40] {
                    cells.nearest(&x, &y, k, m, &mut keys, &mut out);
                    let d2 = |p: usize| (x[p] - x[k]).powi(2) + (y[p] - y[k]).powi(2);
                    let mut all: Vec<(u64, usize)> = (0..x.len())
                        .filter(|&p| p != k)
                        .map(|p| ((((d2(p) as f32).to_bits() as u64) << 32) | p as u64, p))
                        .collect();
                    all.sort_unstable();
                    let want: Vec<(f64, usize)> =
                        all.iter().take(m).map(|&(_, p)| (d2(p), p)).collect();
                    assert_eq!(out, want, "node {k}, m = {m}");
                }
            }
        }
    }

    #[test]
    fn cell_lookup_equals_a_scan_of_every_node() {
        let (x, y) = halton(80);
        let (x, y): (Vec<f64>, Vec<f64>) = (
            x.iter().map(|v| v * 180.0).collect(),
            y.iter().map(|v| v * 90.0).collect(),
        );
        let f: Vec<f64> = x
            .iter()
            .zip(&y)
            .map(|(&a, &b)| franke(a / 180.0, b / 90.0))
            .collect();
        let s = CubicShepard::new(&x, &y, &f).unwrap();
        let brute = |px: f64, py: f64| {
            let (mut sw, mut swc) = (0.0, 0.0);
            for k in 0..x.len() {
                let (dx, dy) = (px - x[k], py - y[k]);
                let d = (dx * dx + dy * dy).sqrt();
                if d < s.geometry.rw[k] && d > 0.0 {
                    let w = (1.0 / d - 1.0 / s.geometry.rw[k]).powi(3);
                    let a = &s.a[k];
                    let v = ((a[0] * dx + a[1] * dy + a[4]) * dx + (a[2] * dy + a[5]) * dy + a[7])
                        * dx
                        + ((a[3] * dy + a[6]) * dy + a[8]) * dy
                        + f[k];
                    sw += w;
                    swc += w * v;
                }
            }
            (sw > 0.0).then(|| swc / sw)
        };
        for i in -10..=47 {
            for j in -10..=26 {
                let (px, py) = (i as f64 * 4.3, j as f64 * 4.1);
                match (s.eval(px, py), brute(px, py)) {
                    (Some(a), Some(b)) => {
                        assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "({px}, {py})")
                    }
                    (a, b) => assert_eq!(a.is_some(), b.is_some(), "({px}, {py})"),
                }
            }
        }
    }
}
