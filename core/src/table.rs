//! The completed BRDF table: q on a rectilinear (θi, φr, θr) grid, with lookup and checks.

use ndarray::Array3;
use rayon::prelude::*;

use crate::quantile;

/// q(θi, φr, θr) tabulated on the product of three increasing axes (degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct BrdfTable {
    /// θi axis.
    pub ti: Vec<f64>,
    /// φr axis.
    pub phr: Vec<f64>,
    /// θr axis.
    pub tr: Vec<f64>,
    /// Values indexed `[θi, φr, θr]`.
    pub q: Array3<f64>,
}

/// Bracketing cell and linear weight of `v` on an increasing axis, clamped at the ends.
fn bracket(axis: &[f64], v: f64) -> (usize, usize, f64) {
    let n = axis.len();
    if n == 1 || v <= axis[0] {
        return (0, 0, 0.0);
    }
    if v >= axis[n - 1] {
        return (n - 1, n - 1, 0.0);
    }
    let hi = axis.partition_point(|&a| a <= v).min(n - 1);
    let lo = hi - 1;
    (lo, hi, (v - axis[lo]) / (axis[hi] - axis[lo]))
}

impl BrdfTable {
    /// A table of zeros on the given axes.
    pub fn zeros(ti: Vec<f64>, phr: Vec<f64>, tr: Vec<f64>) -> Self {
        let q = Array3::zeros((ti.len(), phr.len(), tr.len()));
        BrdfTable { ti, phr, tr, q }
    }

    /// A table on the given axes with values `q`, θi-major then φr then θr.
    ///
    /// # Panics
    /// If `q` does not hold one value per cell.
    pub fn from_vec(ti: Vec<f64>, phr: Vec<f64>, tr: Vec<f64>, q: Vec<f64>) -> Self {
        let q =
            Array3::from_shape_vec((ti.len(), phr.len(), tr.len()), q).expect("one value per cell");
        BrdfTable { ti, phr, tr, q }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.q.len()
    }

    /// True for a table without cells.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }

    /// The cells `s` of this table (indices into its axes), as a table of their own.
    pub fn restricted(&self, s: &Subset) -> BrdfTable {
        let mut t = s.empty_table(&self.ti, &self.phr, &self.tr);
        for (a, &i) in s.ti.iter().enumerate() {
            for (b, &j) in s.phr.iter().enumerate() {
                for (c, &k) in s.tr.iter().enumerate() {
                    t.q[[a, b, c]] = self.q[[i, j, k]];
                }
            }
        }
        t
    }

    /// Trilinear interpolation, as lighting software reads a table; clamped to the grid.
    pub fn lookup(&self, ti: f64, phr: f64, tr: f64) -> f64 {
        self.lookup_with(ti, phr, tr, |_, _, _, q| q)
    }

    /// [`lookup`](Self::lookup) of the table with each cell's value replaced by
    /// `f(i, j, k, q)`: the same corners and weights, for a correction that is known per cell.
    #[inline]
    pub fn lookup_with(
        &self,
        ti: f64,
        phr: f64,
        tr: f64,
        f: impl Fn(usize, usize, usize, f64) -> f64,
    ) -> f64 {
        // The same arithmetic as before `lookup` was written through this (w·q summed in the
        // same order), so its values are unchanged to the bit.
        let (i0, i1, wi) = bracket(&self.ti, ti);
        let (j0, j1, wj) = bracket(&self.phr, phr);
        let (k0, k1, wk) = bracket(&self.tr, tr);
        let mut v = 0.0;
        for (i, a) in [(i0, 1.0 - wi), (i1, wi)] {
            for (j, b) in [(j0, 1.0 - wj), (j1, wj)] {
                for (k, c) in [(k0, 1.0 - wk), (k1, wk)] {
                    let w = a * b * c;
                    if w != 0.0 {
                        v += w * f(i, j, k, self.q[[i, j, k]]);
                    }
                }
            }
        }
        v
    }

    /// Hemispherical reflectance ρ(θi) of incidence block `i`: ∫ q cos θr dω over the viewing
    /// hemisphere.
    ///
    /// Method: q is taken piecewise linear between table nodes (what a reader of the table
    /// assumes), and each piece is integrated exactly against the weight cos θr sin θr (product
    /// integration), so a constant q gives ρ = πq to rounding. φr pieces are integrated by the
    /// trapezoid rule, exact for linear q; the φr range [0, 180] counts twice (isotropy). Beyond
    /// the last θr node q is held constant up to 90°. A table whose φr axis does not span
    /// 0..180 is integrated over what it covers, scaled to the half circle.
    pub fn rho(&self, i: usize) -> f64 {
        let tr: Vec<f64> = self.tr.iter().map(|t| t.to_radians()).collect();
        // Weights of each θr node for ∫ q(θ) sinθ cosθ dθ with q linear per interval.
        let mut wt = vec![0.0; tr.len()];
        // Antiderivatives: ∫ sinθcosθ = sin²θ/2;  ∫ θ sinθcosθ = θ sin²θ/2 − (θ/4 − sin2θ/8).
        let f0 = |t: f64| 0.5 * t.sin().powi(2);
        let f1 = |t: f64| 0.5 * t * t.sin().powi(2) - (t / 4.0 - (2.0 * t).sin() / 8.0);
        for k in 0..tr.len().saturating_sub(1) {
            let (a, b) = (tr[k], tr[k + 1]);
            let h = b - a;
            let m0 = f0(b) - f0(a);
            let m1 = f1(b) - f1(a);
            // q(θ) = qa (b−θ)/h + qb (θ−a)/h.
            wt[k] += (b * m0 - m1) / h;
            wt[k + 1] += (m1 - a * m0) / h;
        }
        if let Some(&last) = tr.last() {
            let end = std::f64::consts::FRAC_PI_2;
            if last < end {
                *wt.last_mut().unwrap() += f0(end) - f0(last);
            }
        }
        let phr: Vec<f64> = self.phr.iter().map(|p| p.to_radians()).collect();
        let span = phr.last().unwrap_or(&0.0) - phr.first().unwrap_or(&0.0);
        // ∫ q sinθ cosθ dθ per φr, each row once.
        let slice = self.q.index_axis(ndarray::Axis(0), i);
        let along: Vec<f64> = slice
            .rows()
            .into_iter()
            .map(|row| match row.as_slice() {
                // Contiguous rows (every table gonio builds) as a plain slice: vectorised.
                Some(r) => r.iter().zip(&wt).map(|(q, w)| w * q).sum(),
                None => row.iter().zip(&wt).map(|(q, w)| w * q).sum(),
            })
            .collect();
        let integral_phi = if phr.len() < 2 || span <= 0.0 {
            along[0] * std::f64::consts::PI
        } else {
            let mut s = 0.0;
            for j in 0..phr.len() - 1 {
                s += 0.5 * (phr[j + 1] - phr[j]) * (along[j] + along[j + 1]);
            }
            s * std::f64::consts::PI / span
        };
        2.0 * integral_phi
    }

    /// ρ(θi) for every incidence block.
    pub fn rho_all(&self) -> Vec<f64> {
        (0..self.ti.len())
            .into_par_iter()
            .map(|i| self.rho(i))
            .collect()
    }

    /// The cells' values at `ranks` of the cells sorted by [`f64::total_cmp`] (rank 0 the
    /// least), without sorting them ([`quantile::values_at_ranks`]): quantiles of a table.
    ///
    /// # Panics
    /// If a rank is not below [`BrdfTable::len`].
    pub fn values_at_ranks(&self, ranks: &[usize]) -> Vec<f64> {
        match self.q.as_slice() {
            Some(q) => quantile::values_at_ranks(q, ranks),
            None => quantile::values_at_ranks(&self.q.iter().copied().collect::<Vec<f64>>(), ranks),
        }
    }

    /// Number of negative cells.
    pub fn count_negative(&self) -> usize {
        match self.q.as_slice() {
            Some(q) => q.iter().filter(|&&v| v < 0.0).count(),
            None => self.q.iter().filter(|&&v| v < 0.0).count(),
        }
    }

    /// Number of cells that are NaN or infinite.
    pub fn count_non_finite(&self) -> usize {
        self.q.iter().filter(|v| !v.is_finite()).count()
    }

    /// Index of `v` on `axis` if it is a node: within half the 1e-6° that tabulation uses to
    /// tell nodes apart.
    pub fn node_index(axis: &[f64], v: f64) -> Option<usize> {
        axis.iter().position(|&a| (a - v).abs() < 5e-7)
    }
}

/// The three axes of a grid, each strictly increasing, in degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct Axes {
    /// θi values.
    pub ti: Vec<f64>,
    /// φr values.
    pub phr: Vec<f64>,
    /// θr values.
    pub tr: Vec<f64>,
}

/// Cells of a grid to compute: increasing index lists into its three axes (their product).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Subset {
    /// θi indices.
    pub ti: Vec<usize>,
    /// φr indices.
    pub phr: Vec<usize>,
    /// θr indices.
    pub tr: Vec<usize>,
}

impl Subset {
    /// This subset's values of the axes `ti`, `phr`, `tr`.
    pub fn axes(&self, ti: &[f64], phr: &[f64], tr: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let pick = |a: &[f64], idx: &[usize]| idx.iter().map(|&i| a[i]).collect::<Vec<f64>>();
        (pick(ti, &self.ti), pick(phr, &self.phr), pick(tr, &self.tr))
    }

    /// A zero table on this subset of the axes `ti`, `phr`, `tr`.
    pub fn empty_table(&self, ti: &[f64], phr: &[f64], tr: &[f64]) -> BrdfTable {
        let (ti, phr, tr) = self.axes(ti, phr, tr);
        BrdfTable::zeros(ti, phr, tr)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lambert(rho: f64, ti: Vec<f64>, phr: Vec<f64>, tr: Vec<f64>) -> BrdfTable {
        let mut t = BrdfTable::zeros(ti, phr, tr);
        t.q.fill(rho / std::f64::consts::PI);
        t
    }

    #[test]
    fn lambertian_rho_is_recovered() {
        let tr: Vec<f64> = (0..=17)
            .map(|i| i as f64 * 5.0)
            .chain([88.0, 89.0])
            .collect();
        let phr: Vec<f64> = [0.0, 2.0, 5.0]
            .into_iter()
            .chain((1..=18).map(|i| i as f64 * 10.0))
            .collect();
        let t = lambert(0.3, vec![0.0, 40.0], phr, tr);
        for r in t.rho_all() {
            assert!((r - 0.3).abs() < 1e-3, "{r}");
            assert!((r - 0.3).abs() < 1e-12, "product integration is exact: {r}");
        }
    }

    #[test]
    fn rho_of_a_cos_lobe_matches_the_analytic_value() {
        // q = c·cos θr: ρ = 2π c ∫ cos²θ sinθ dθ = 2π c / 3. Linear pieces on a 1° grid are
        // within 1e-4 of it.
        let tr: Vec<f64> = (0..=89).map(|i| i as f64).collect();
        let phr: Vec<f64> = (0..=18).map(|i| i as f64 * 10.0).collect();
        let mut t = BrdfTable::zeros(vec![0.0], phr, tr.clone());
        for j in 0..t.phr.len() {
            for (k, &v) in tr.iter().enumerate() {
                t.q[[0, j, k]] = 0.1 * v.to_radians().cos();
            }
        }
        let want = 2.0 * std::f64::consts::PI * 0.1 / 3.0;
        assert!(
            (t.rho(0) - want).abs() / want < 1e-4,
            "{} vs {want}",
            t.rho(0)
        );
    }

    #[test]
    fn lookup_is_trilinear_and_clamped() {
        let mut t = BrdfTable::zeros(vec![0.0, 10.0], vec![0.0, 180.0], vec![0.0, 10.0]);
        for ((i, j, k), v) in t.q.indexed_iter_mut() {
            *v = i as f64 + 2.0 * j as f64 + 4.0 * k as f64;
        }
        assert!((t.lookup(5.0, 90.0, 2.5) - (0.5 + 1.0 + 1.0)).abs() < 1e-12);
        assert_eq!(t.lookup(20.0, 200.0, 20.0), 7.0);
    }
}
