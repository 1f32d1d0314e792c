//! The cell search under the cubic Shepard build: nodes bucketed in a near-square grid, the
//! nearest neighbours of a node in distance order, which nodes' weight disks cover which cell,
//! and the evaluation points bucketed the same way.

/// Uniform cell grid over the nodes' bounding box, about 3 nodes per cell as Renka's STORE2
/// recommends, but with near-square cells (Renka uses NR × NR cells, which on the paper's
/// 180° × 90° slices are twice as wide as high and make square searches scan twice the nodes).
#[derive(Debug, Clone)]
pub(crate) struct Cells {
    x0: f64,
    y0: f64,
    pub(super) dx: f64,
    pub(super) dy: f64,
    pub(super) nx: usize,
    pub(super) ny: usize,
    /// Nodes of cell `c` are `idx[start[c]..start[c + 1]]`, cells row-major (y, then x).
    pub(super) start: Vec<usize>,
    pub(super) idx: Vec<usize>,
    /// Cell offsets (di, dj) sorted by the smallest distance between a point of cell (0, 0)
    /// and cell (di, dj), with that distance squared: the order of a nearest-node search.
    pub(super) spiral: Vec<(f64, i32, i32)>,
}

impl Cells {
    pub(crate) fn new(x: &[f64], y: &[f64]) -> Cells {
        let n = x.len();
        let range = |v: &[f64]| {
            v.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
                    (a.min(t), b.max(t))
                })
        };
        let ((x0, x1), (y0, y1)) = (range(x), range(y));
        let (w, h) = (x1 - x0, y1 - y0);
        let cells = (n as f64 / 3.0).max(1.0);
        let (nx, ny) = if w > 0.0 && h > 0.0 {
            let aspect = w / h;
            (
                ((cells * aspect).sqrt().round() as usize).clamp(1, n),
                ((cells / aspect).sqrt().round() as usize).clamp(1, n),
            )
        } else if w > 0.0 {
            ((cells as usize).max(1), 1)
        } else {
            (1, (cells as usize).max(1))
        };
        let size = |extent: f64, k: usize| if extent > 0.0 { extent / k as f64 } else { 1.0 };
        let mut c = Cells {
            x0,
            y0,
            dx: size(w, nx),
            dy: size(h, ny),
            nx,
            ny,
            start: Vec::new(),
            idx: Vec::new(),
            spiral: Vec::new(),
        };
        // One quadrant of offsets sorted, each then followed by its mirror images: a quarter of
        // the sorting (the visit order among cells at equal bound does not change what a
        // search finds, only which of them it scans first).
        let (dxc, dyc) = (c.dx, c.dy);
        let mut quadrant = Vec::with_capacity(nx * ny);
        for dj in 0..ny as i32 {
            for di in 0..nx as i32 {
                let gx = (di - 1).max(0) as f64 * dxc;
                let gy = (dj - 1).max(0) as f64 * dyc;
                quadrant.push((gx * gx + gy * gy, di, dj));
            }
        }
        quadrant.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        c.spiral.reserve((2 * nx - 1) * (2 * ny - 1));
        for (g, di, dj) in quadrant {
            c.spiral.push((g, di, dj));
            if di > 0 {
                c.spiral.push((g, -di, dj));
            }
            if dj > 0 {
                c.spiral.push((g, di, -dj));
                if di > 0 {
                    c.spiral.push((g, -di, -dj));
                }
            }
        }
        (c.start, c.idx) = c.bucket(x.iter().zip(y).map(|(&px, &py)| (px, py)));
        c
    }

    /// CSR lists of the points by cell: the points of cell `c` are
    /// `idx[start[c]..start[c + 1]]` (indices into the points, in their order).
    pub(super) fn bucket(
        &self,
        points: impl Iterator<Item = (f64, f64)>,
    ) -> (Vec<usize>, Vec<usize>) {
        let ncell = self.nx * self.ny;
        let cell: Vec<usize> = points
            .map(|(px, py)| self.cy(py) * self.nx + self.cx(px))
            .collect();
        let mut start = vec![0usize; ncell + 1];
        for &c in &cell {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut idx = vec![0usize; cell.len()];
        for (i, &c) in cell.iter().enumerate() {
            idx[fill[c]] = i;
            fill[c] += 1;
        }
        (start, idx)
    }

    // Truncation after clamping at 0 is the floor (and NaN goes to cell 0 as before); written
    // so because `f64::floor` is a libm call on the baseline x86-64 target.
    pub(super) fn cx(&self, v: f64) -> usize {
        (((v - self.x0) / self.dx).max(0.0) as usize).min(self.nx - 1)
    }

    pub(super) fn cy(&self, v: f64) -> usize {
        (((v - self.y0) / self.dy).max(0.0) as usize).min(self.ny - 1)
    }

    pub(super) fn nodes(&self, i: usize, j: usize) -> &[usize] {
        let c = j * self.nx + i;
        &self.idx[self.start[c]..self.start[c + 1]]
    }

    /// The node exactly at (`px`, `py`), if any: found among the few nodes of its cell.
    pub(super) fn node_at(&self, x: &[f64], y: &[f64], px: f64, py: f64) -> Option<usize> {
        self.nodes(self.cx(px), self.cy(py))
            .iter()
            .copied()
            .find(|&k| x[k] == px && y[k] == py)
    }

    /// Whether node `k`'s weight disk may reach a point, `closest(r)` giving the squared
    /// distance from k to the closest point strictly within `r` (∞ if none); cheaper than the
    /// neighbour search that gives the radius. The radius is at most √1.1 times the distance
    /// to the LMAX-th neighbour (see `select`), and that is at most the LMAX-th smallest
    /// distance to the nodes of any block of cells around k (the smallest block holding LMAX
    /// other nodes). Two bounds in turn: the block's farthest corner (from cell counts only),
    /// then whether LMAX of the block's nodes lie close enough to k to keep its disk short of
    /// the closest point (a count, not a selection); a margin covers the f32 ranking of
    /// neighbours in `nearest` and the rounding of these bounds.
    pub(super) fn may_reach(
        &self,
        x: &[f64],
        y: &[f64],
        k: usize,
        lmax: usize,
        closest: impl Fn(f64) -> f64,
    ) -> bool {
        let (px, py) = (x[k], y[k]);
        let Some(block) = self.block(self.cx(px), self.cy(py), lmax) else {
            return closest(f64::INFINITY) < f64::INFINITY;
        };
        let [i0, i1, j0, j1] = block;
        // Nodes in border cells may lie outside the cells' box only by rounding.
        let (xlo, xhi) = (
            self.x0 + i0 as f64 * self.dx,
            self.x0 + (i1 + 1) as f64 * self.dx,
        );
        let (ylo, yhi) = (
            self.y0 + j0 as f64 * self.dy,
            self.y0 + (j1 + 1) as f64 * self.dy,
        );
        let far_x = (px - xlo).abs().max((xhi - px).abs());
        let far_y = (py - ylo).abs().max((yhi - py).abs());
        let corner = radius_bound(far_x, far_y);
        let d2_point = closest(corner);
        if d2_point == f64::INFINITY {
            return false;
        }
        // The disk stops short of the point when LMAX other nodes lie within
        // √(d2_point / 1.1), with the same margin as the corner.
        let short = d2_point / (1.1 * (1.0 + 1e-6) * (1.0 + 1e-6)) * (1.0 - 1e-12);
        let mut close = 0usize;
        for j in j0..=j1 {
            let row = &self.idx[self.start[j * self.nx + i0]..self.start[j * self.nx + i1 + 1]];
            close += row
                .iter()
                .filter(|&&p| p != k && (x[p] - px).powi(2) + (y[p] - py).powi(2) <= short)
                .count();
        }
        close < lmax
    }

    /// The smallest square block of cells around cell (`ci`, `cj`) (clamped to the grid)
    /// holding more than `lmax` nodes, as [i0, i1, j0, j1]; `None` if the whole grid holds no
    /// more.
    pub(super) fn block(&self, ci: usize, cj: usize, lmax: usize) -> Option<[usize; 4]> {
        let mut r = 0usize;
        loop {
            let (i0, i1) = (ci.saturating_sub(r), (ci + r).min(self.nx - 1));
            let (j0, j1) = (cj.saturating_sub(r), (cj + r).min(self.ny - 1));
            let count: usize = (j0..=j1)
                .map(|j| self.start[j * self.nx + i1 + 1] - self.start[j * self.nx + i0])
                .sum();
            if count > lmax {
                return Some([i0, i1, j0, j1]);
            }
            if i0 == 0 && j0 == 0 && i1 == self.nx - 1 && j1 == self.ny - 1 {
                return None;
            }
            r += 1;
        }
    }

    /// Per cell, whether a node in it may pass [`may_reach`](Self::may_reach)'s first
    /// bound: whether some point lies within the largest corner distance of any place in the
    /// cell (a margin over the per-node bound covers rounding). One test per cell instead of
    /// one per node, where points are few and most cells far from them.
    pub(super) fn live_cells(
        &self,
        lmax: usize,
        buckets: &PointBuckets,
        points: &[(f64, f64)],
    ) -> Vec<bool> {
        let mut live = vec![false; self.nx * self.ny];
        for cj in 0..self.ny {
            for ci in 0..self.nx {
                let c = cj * self.nx + ci;
                if self.start[c] == self.start[c + 1] {
                    continue;
                }
                let rect = [
                    self.x0 + ci as f64 * self.dx,
                    self.x0 + (ci + 1) as f64 * self.dx,
                    self.y0 + cj as f64 * self.dy,
                    self.y0 + (cj + 1) as f64 * self.dy,
                ];
                live[c] = match self.block(ci, cj, lmax) {
                    None => !points.is_empty(),
                    Some([i0, i1, j0, j1]) => {
                        let far_x = (ci + 1 - i0).max(i1 + 1 - ci) as f64 * self.dx;
                        let far_y = (cj + 1 - j0).max(j1 + 1 - cj) as f64 * self.dy;
                        let bound = radius_bound(far_x, far_y) * (1.0 + 1e-9);
                        buckets.any_near(self, points, rect, bound)
                    }
                };
            }
        }
        live
    }

    /// The `m` nearest nodes to node `k` (excluding it), sorted by distance, ties by index.
    ///
    /// Cells are visited in order of their smallest possible distance (the precomputed spiral)
    /// until that distance exceeds the m-th best found. Candidates are gathered unsorted and cut
    /// back to the best m by selection whenever they reach 2m (which also tightens the bound),
    /// and only the final m are sorted: cheaper than keeping a sorted list through every
    /// insertion. Candidates are ranked on integer keys (distance² rounded to f32, then index):
    /// distances closer than f32's 1e-7 are ties for CSHEP2 anyway (its tie tolerance is 1e-5),
    /// and u64 comparisons keep this inner loop cheap.
    pub(crate) fn nearest(
        &self,
        x: &[f64],
        y: &[f64],
        k: usize,
        m: usize,
        keys: &mut Vec<u64>,
        out: &mut Vec<(f64, usize)>,
    ) {
        keys.clear();
        let (px, py) = (x[k], y[k]);
        let d2 = |p: usize| (x[p] - px).powi(2) + (y[p] - py).powi(2);
        let key_of = |p: usize| (((d2(p) as f32).to_bits() as u64) << 32) | p as u64;
        let (ci, cj) = (self.cx(px) as i32, self.cy(py) as i32);
        // The m-th best key so far and its exact distance²; none until m are found.
        let mut worst_key = u64::MAX;
        let mut worst = f64::INFINITY;
        // Keeps the best m keys (unordered) and updates the bound.
        let cut = |keys: &mut Vec<u64>, worst_key: &mut u64, worst: &mut f64| {
            keys.select_nth_unstable(m - 1);
            keys.truncate(m);
            *worst_key = *keys.iter().max().expect("m ≥ 1");
            *worst = d2((*worst_key & 0xffff_ffff) as usize);
        };
        for &(lb, di, dj) in &self.spiral {
            if lb > worst {
                break;
            }
            let (i, j) = (ci + di, cj + dj);
            if i < 0 || j < 0 || i >= self.nx as i32 || j >= self.ny as i32 {
                continue;
            }
            if worst < f64::INFINITY {
                // The exact gap from p to this cell, tighter than the spiral's bound.
                let xlo = self.x0 + i as f64 * self.dx;
                let ylo = self.y0 + j as f64 * self.dy;
                let gx = (xlo - px).max(0.0).max(px - xlo - self.dx);
                let gy = (ylo - py).max(0.0).max(py - ylo - self.dy);
                if gx * gx + gy * gy > worst {
                    continue;
                }
            }
            for &p in self.nodes(i as usize, j as usize) {
                if p == k {
                    continue;
                }
                let key = key_of(p);
                if key < worst_key {
                    keys.push(key);
                }
            }
            if keys.len() >= 2 * m || (worst_key == u64::MAX && keys.len() >= m) {
                cut(keys, &mut worst_key, &mut worst);
            }
        }
        if keys.len() > m {
            keys.select_nth_unstable(m - 1);
            keys.truncate(m);
        }
        keys.sort_unstable();
        out.clear();
        out.extend(keys.iter().map(|&key| {
            let p = (key & 0xffff_ffff) as usize;
            (d2(p), p)
        }));
    }

    /// For every cell, the nodes whose weight disk (radius `rw`) meets it, as CSR lists: an
    /// evaluation then scans only the list of the cell holding the point, instead of every
    /// node within the largest radius of all (Renka's CS2VAL search). With `only`, just the
    /// cells it marks get their lists (the others' are empty): a node's scan is cut to the
    /// box of the marked cells.
    pub(super) fn cover(
        &self,
        x: &[f64],
        y: &[f64],
        rw: &[f64],
        only: Option<&[bool]>,
    ) -> (Vec<usize>, Vec<u32>) {
        let ncell = self.nx * self.ny;
        // The box of the marked cells, [i0, i1, j0, j1] (empty: i0 > i1).
        let [bi0, bi1, bj0, bj1] = match only {
            None => [0, self.nx - 1, 0, self.ny - 1],
            Some(on) => (0..ncell).filter(|&c| on[c]).fold(
                [usize::MAX, 0, usize::MAX, 0],
                |[i0, i1, j0, j1], c| {
                    let (i, j) = (c % self.nx, c / self.nx);
                    [i0.min(i), i1.max(i), j0.min(j), j1.max(j)]
                },
            ),
        };
        let marked = |c: usize| only.is_none_or(|on| on[c]);
        // Border cells extend to infinity outward, since lookups clamp to them.
        let edge = |c: usize, n: usize, lo: f64, h: f64| {
            let a = if c == 0 {
                f64::NEG_INFINITY
            } else {
                lo + c as f64 * h
            };
            let b = if c + 1 == n {
                f64::INFINITY
            } else {
                lo + (c + 1) as f64 * h
            };
            (a, b)
        };
        // Two passes (count, then fill) build the lists without a vector per cell.
        let mut start = vec![0usize; ncell + 1];
        let mut flat = Vec::new();
        for pass in 0..2 {
            if pass == 1 {
                for c in 0..ncell {
                    start[c + 1] += start[c];
                }
                flat = vec![0u32; start[ncell]];
            }
            let mut fill = start.clone();
            for k in 0..x.len() {
                let r = rw[k];
                // A disk of no radius (a node a lazy build skipped) meets no cell.
                if r <= 0.0 {
                    continue;
                }
                for j in self.cy(y[k] - r).max(bj0)..=self.cy(y[k] + r).min(bj1) {
                    let (ylo, yhi) = edge(j, self.ny, self.y0, self.dy);
                    let ddy = (ylo - y[k]).max(0.0).max(y[k] - yhi);
                    for i in self.cx(x[k] - r).max(bi0)..=self.cx(x[k] + r).min(bi1) {
                        let (xlo, xhi) = edge(i, self.nx, self.x0, self.dx);
                        let ddx = (xlo - x[k]).max(0.0).max(x[k] - xhi);
                        let c = j * self.nx + i;
                        if marked(c) && ddx * ddx + ddy * ddy < r * r {
                            if pass == 0 {
                                start[c + 1] += 1;
                            } else {
                                flat[fill[c]] = k as u32;
                                fill[c] += 1;
                            }
                        }
                    }
                }
            }
        }
        (start, flat)
    }
}

/// The bound of `Cells::may_reach` on a weight radius, from the offsets to the farthest
/// corner of a block of cells holding LMAX other nodes: √1.1 times that distance (see
/// `select`), with a margin for the f32 ranking of neighbours in `nearest`.
pub(super) fn radius_bound(far_x: f64, far_y: f64) -> f64 {
    (1.1 * (far_x * far_x + far_y * far_y)).sqrt() * (1.0 + 1e-6)
}

/// Evaluation points bucketed in the node cells (CSR lists), to ask which points lie near a
/// node without scanning them all.
pub(super) struct PointBuckets {
    pub(super) start: Vec<usize>,
    pub(super) idx: Vec<usize>,
}

impl PointBuckets {
    pub(super) fn new(cells: &Cells, points: &[(f64, f64)]) -> PointBuckets {
        let (start, idx) = cells.bucket(points.iter().copied());
        PointBuckets { start, idx }
    }

    /// Whether some point lies closer than `r` to the rectangle `[xlo, xhi, ylo, yhi]`.
    pub(super) fn any_near(
        &self,
        cells: &Cells,
        points: &[(f64, f64)],
        rect: [f64; 4],
        r: f64,
    ) -> bool {
        let [xlo, xhi, ylo, yhi] = rect;
        let (i0, i1) = (cells.cx(xlo - r), cells.cx(xhi + r));
        let (j0, j1) = (cells.cy(ylo - r), cells.cy(yhi + r));
        (j0..=j1).any(|j| {
            self.idx[self.start[j * cells.nx + i0]..self.start[j * cells.nx + i1 + 1]]
                .iter()
                .any(|&p| {
                    let (px, py) = points[p];
                    let gx = (xlo - px).max(0.0).max(px - xhi);
                    let gy = (ylo - py).max(0.0).max(py - yhi);
                    gx * gx + gy * gy < r * r
                })
        })
    }

    /// The squared distance from (`qx`, `qy`) to the closest point strictly closer than `r`,
    /// ∞ if there is none. Points outside the cells' box are in the border cells (lookups
    /// clamp), which the clamped range visits.
    pub(super) fn closest_within(
        &self,
        cells: &Cells,
        points: &[(f64, f64)],
        qx: f64,
        qy: f64,
        r: f64,
    ) -> f64 {
        let mut best = f64::INFINITY;
        if points.is_empty() {
            return best;
        }
        let r2 = r * r;
        let (i0, i1) = (cells.cx(qx - r), cells.cx(qx + r));
        let (j0, j1) = (cells.cy(qy - r), cells.cy(qy + r));
        for j in j0..=j1 {
            let row = &self.idx[self.start[j * cells.nx + i0]..self.start[j * cells.nx + i1 + 1]];
            for &p in row {
                let (px, py) = points[p];
                let d2 = (px - qx).powi(2) + (py - qy).powi(2);
                if d2 < r2 && d2 < best {
                    best = d2;
                }
            }
        }
        best
    }
}
