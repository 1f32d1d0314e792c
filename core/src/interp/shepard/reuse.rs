//! Nodal fits taken over from another geometry of nearly the same nodes.
//!
//! A nodal fit depends on its node's position and on the neighbour list `Cells::nearest`
//! gives it: the nodes of the `m` smallest keys (distance² rounded to f32, then index), of
//! which the plan reads a prefix. Take two node sets `A` (a built geometry) and `B` that differ
//! by a set `D` of positions held by one of them only (the retro holes of two θi slices), and
//! whose shared nodes come in the same index order. For a node of `B` at the position of a node
//! of `A`, let `reach` be the f32 distance² of the last neighbour the planning of `A`'s fit
//! read (whether it read into the longer LMAX list or not, `B`'s reads the same). If every
//! position of `D` lies strictly farther (in f32) than `reach`, it ranks after that neighbour
//! whatever its index, in both sets; the shared nodes keep their ranks among themselves (the
//! same distances, ties by an index order that is the same); so `B`'s search returns the same
//! positions in the same order, with the same distances to the bit, and planning the fit would
//! repeat `A`'s operations on the same numbers. Its weights, factor and weight radius are copied
//! instead, and its neighbours renumbered. Written here because the proof rests on this
//! module's own search and planning rules (f32 ranking, ties by index, the entries a plan
//! reads): no interpolation crate exposes them.

use super::{Fits, NodeFit, Params, Regression, ShepardGeometry, FACTOR, MAX_NEIGHBOURS};

/// How a geometry being built for nodes `x`, `y` takes fits from a built one.
pub(super) struct Reuse<'a> {
    base: &'a ShepardGeometry,
    /// Per node being built, the base node at its position (same bits).
    to_base: Vec<Option<usize>>,
    /// Per base node, the node being built at its position.
    from_base: Vec<Option<u32>>,
    /// The positions only one of the two sets holds.
    differ: Vec<(f64, f64)>,
}

impl<'a> Reuse<'a> {
    /// `None` when nothing can be taken over: other parameters or neighbour limit, a base
    /// built for some points only (its fits are not all there, and may be constant), shared
    /// nodes in another order, or so many differing positions that checking them would cost
    /// about what planning does.
    pub(super) fn new(
        base: &'a ShepardGeometry,
        x: &[f64],
        y: &[f64],
        p: Params,
    ) -> Option<Reuse<'a>> {
        let n = x.len();
        let lmax = |n: usize| MAX_NEIGHBOURS.min(n.saturating_sub(1));
        if base.tolerant || base.p.nc != p.nc || base.p.nw != p.nw || lmax(base.x.len()) != lmax(n)
        {
            return None;
        }
        let mut to_base = vec![None; n];
        let mut from_base = vec![None; base.x.len()];
        let mut differ = Vec::new();
        let mut last: Option<usize> = None;
        for k in 0..n {
            // `node_at` compares with `==`: a signed zero is told apart by its bits here.
            let found = base
                .cells
                .node_at(&base.x, &base.y, x[k], y[k])
                .filter(|&b| {
                    base.x[b].to_bits() == x[k].to_bits() && base.y[b].to_bits() == y[k].to_bits()
                });
            match found {
                Some(b) => {
                    // Ties rank by index: the shared nodes must come in the same order (this
                    // also refuses two nodes at one position).
                    if last.is_some_and(|l| b <= l) {
                        return None;
                    }
                    last = Some(b);
                    to_base[k] = Some(b);
                    from_base[b] = Some(k as u32);
                }
                None => differ.push((x[k], y[k])),
            }
        }
        differ.extend(
            (0..base.x.len())
                .filter(|&b| from_base[b].is_none())
                .map(|b| (base.x[b], base.y[b])),
        );
        if differ.len() > n / 4 {
            return None;
        }
        Some(Reuse {
            base,
            to_base,
            from_base,
            differ,
        })
    }

    /// Appends to `fits` the base's fit for node `k` at (`px`, `py`) and gives its weight
    /// radius, when it provably equals the fit planned afresh; `None` (nothing appended)
    /// otherwise.
    pub(super) fn copy_fit(&self, k: usize, px: f64, py: f64, fits: &mut Fits) -> Option<f64> {
        let b = self.to_base[k]?;
        let fit = self.base.fits.node[b].as_ref()?;
        let i = fit.cubic?;
        // The distance² `Cells::nearest` ranks on, and its f32 key (non-negative, so the
        // bits order as the values).
        let reach = fit.reach.to_bits();
        let unseen = self.differ.iter().all(|&(qx, qy)| {
            let d2 = (qx - px).powi(2) + (qy - py).powi(2);
            (d2 as f32).to_bits() > reach
        });
        if !unseen {
            return None;
        }
        let from = &self.base.fits;
        let reg = &from.regressions[i];
        let start = fits.weights.len();
        fits.weights
            .extend_from_slice(&from.weights[reg.weights.clone()]);
        fits.regressions.push(Regression {
            weights: start..fits.weights.len(),
            scale: reg.scale,
            read: reg.read,
            bound: reg.bound,
        });
        fits.factors
            .extend_from_slice(&from.factors[i * FACTOR..(i + 1) * FACTOR]);
        let near = fits.near.len();
        // Every neighbour ranks before `reach`, so it is a shared node.
        fits.near.extend(
            from.near[fit.near.clone()]
                .iter()
                .map(|&q| self.from_base[q as usize].expect("a shared node")),
        );
        fits.node[k] = Some(NodeFit {
            near: near..fits.near.len(),
            cubic: Some(fits.regressions.len() - 1),
            reach: fit.reach,
        });
        Some(self.base.rw[b])
    }
}
