//! Noise smoothing of scattered node values: local quadratic regression (LOESS of degree 2)
//! evaluated at the nodes themselves.
//!
//! Method: node i's value is replaced by the value at node i of the quadratic
//! c₀ + c₁u + c₂v + c₃u² + c₄uv + c₅v² fitted by weighted least squares to node i and its
//! `NEIGHBOURS` nearest nodes, in coordinates (u, v) = (x − xᵢ, y − yᵢ) / R scaled by R, 1.05 ×
//! the distance to the farthest of them, with weights (1 − d/R)² (node i itself weight 1). The
//! new value is c₀. It is linear in the values, and exact for any quadratic: the smoothing
//! adds no error where the surface is locally quadratic, and averages independent noise of
//! standard deviation σ down to about σ·√(leverage): 0.59σ on scattered nodes (`tests`).
//!
//! Limits: a feature narrower than a neighbourhood (a peak seen by two or three nodes) is
//! flattened toward the quadratic of its surroundings; a neighbourhood whose normal matrix is
//! singular or badly conditioned (nodes on one line, or fewer than six distinct positions)
//! falls back to a linear fit, then to the node's own value. Values are not clamped: the
//! callers bound what they grid.
//!
//! Written here rather than taken from a crate: the nearest-node search is the Shepard build's
//! own (`shepard::Cells`), and the 6 × 6 normal equations are solved in fixed-size arrays.

use crate::interp::shepard::Cells;

/// Nearest nodes (besides the node itself) in each local fit. With 20 the held-out error of
/// smooth regions drops by about a third at 2 % noise (accuracy harness: interior and
/// grazing medians 0.7–1.0 % → 0.5–0.7 %) while the noise-free error stays where it was; 30
/// smooths more but lets the grazing corner's noise-free p95 double on adaptive plans.
pub const NEIGHBOURS: usize = 20;

/// Relative size, against the largest diagonal entry, below which a Cholesky pivot counts as
/// zero: the fit is then not determined by its nodes.
const PIVOT_TOLERANCE: f64 = 1e-10;

/// The smoothed values of the nodes `at` (indices into `x`, `y`, `f`), one per entry, each
/// fitted over the nearest of all the nodes. Slices with too few nodes for a quadratic keep
/// their values.
pub fn smoothed_at(x: &[f64], y: &[f64], f: &[f64], at: &[usize]) -> Vec<f64> {
    let n = x.len();
    if n < 7 {
        return at.iter().map(|&i| f[i]).collect();
    }
    let m = NEIGHBOURS.min(n - 1);
    let cells = Cells::new(x, y);
    let (mut keys, mut near) = (Vec::new(), Vec::new());
    at.iter()
        .map(|&i| {
            cells.nearest(x, y, i, m, &mut keys, &mut near);
            let r = 1.05 * near.last().map_or(0.0, |&(d2, _)| d2.sqrt());
            if r <= 0.0 {
                return f[i];
            }
            local_fit(x, y, f, i, &near, r).unwrap_or(f[i])
        })
        .collect()
}

/// c₀ of the weighted quadratic (else linear) fit around node `i` over itself and `near`
/// ((distance², index) pairs), or `None` when neither is determined.
fn local_fit(
    x: &[f64],
    y: &[f64],
    f: &[f64],
    i: usize,
    near: &[(f64, usize)],
    r: f64,
) -> Option<f64> {
    let mut g = [[0.0; 6]; 6];
    let mut b = [0.0; 6];
    let mut add = |row: [f64; 6], w: f64, v: f64| {
        for p in 0..6 {
            b[p] += w * row[p] * v;
            for q in 0..=p {
                g[p][q] += w * row[p] * row[q];
            }
        }
    };
    add([1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0, f[i]);
    for &(d2, j) in near {
        let (u, v) = ((x[j] - x[i]) / r, (y[j] - y[i]) / r);
        let w = (1.0 - d2.sqrt() / r).powi(2);
        add([1.0, u, v, u * u, u * v, v * v], w, f[j]);
    }
    solve_c0(&g, &b, 6).or_else(|| solve_c0(&g, &b, 3))
}

/// The first unknown of the `dim` × `dim` leading block of the symmetric system `g c = b`
/// (lower triangle given), by Cholesky; `None` if a pivot is negligible.
fn solve_c0(g: &[[f64; 6]; 6], b: &[f64; 6], dim: usize) -> Option<f64> {
    let scale = (0..dim).map(|p| g[p][p]).fold(0.0, f64::max);
    let mut l = [[0.0; 6]; 6];
    for p in 0..dim {
        for q in 0..=p {
            let s = g[p][q] - (0..q).map(|k| l[p][k] * l[q][k]).sum::<f64>();
            if p == q {
                if s <= PIVOT_TOLERANCE * scale {
                    return None;
                }
                l[p][p] = s.sqrt();
            } else {
                l[p][q] = s / l[q][q];
            }
        }
    }
    // L z = b, then Lᵀ c = z; only c₀ is wanted but it comes last in the back substitution.
    let mut z = [0.0; 6];
    for p in 0..dim {
        z[p] = (b[p] - (0..p).map(|k| l[p][k] * z[k]).sum::<f64>()) / l[p][p];
    }
    let mut c = [0.0; 6];
    for p in (0..dim).rev() {
        c[p] = (z[p] - (p + 1..dim).map(|k| l[k][p] * c[k]).sum::<f64>()) / l[p][p];
    }
    c[0].is_finite().then_some(c[0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Scattered nodes in the unit square.
    fn scattered(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| (rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0)))
            .unzip()
    }

    #[test]
    fn quadratics_are_kept_exactly() {
        let (x, y) = scattered(300, 1);
        let q = |x: f64, y: f64| 0.3 - 1.2 * x + 0.7 * y + 2.0 * x * x - 1.5 * x * y + 0.4 * y * y;
        let f: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| q(a, b)).collect();
        let all: Vec<usize> = (0..x.len()).collect();
        let s = smoothed_at(&x, &y, &f, &all);
        for (i, v) in s.iter().enumerate() {
            assert!((v - f[i]).abs() < 1e-11, "node {i}: {v} against {}", f[i]);
        }
    }

    #[test]
    fn noise_on_a_smooth_surface_is_reduced_by_a_third_or_more() {
        let (x, y) = scattered(2000, 2);
        let truth: Vec<f64> = x
            .iter()
            .zip(&y)
            .map(|(&a, &b)| (3.0 * a).sin() + (2.0 * b).cos())
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let sigma = 0.02;
        let noisy: Vec<f64> = truth
            .iter()
            .map(|t| {
                let z: f64 =
                    rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng);
                t + sigma * z
            })
            .collect();
        let all: Vec<usize> = (0..x.len()).collect();
        let s = smoothed_at(&x, &y, &noisy, &all);
        let rms = |v: &[f64]| {
            (v.iter()
                .zip(&truth)
                .map(|(a, t)| (a - t).powi(2))
                .sum::<f64>()
                / v.len() as f64)
                .sqrt()
        };
        let (before, after) = (rms(&noisy), rms(&s));
        assert!((0.9 * sigma..1.1 * sigma).contains(&before), "{before}");
        assert!(
            after < 0.67 * before,
            "rms {after} after against {before} before"
        );
        assert!(
            after > 0.2 * before,
            "smoother than a quadratic fit can be: {after}"
        );
    }

    #[test]
    fn degenerate_neighbourhoods_keep_finite_values() {
        // Nodes on one line: neither the quadratic nor the linear fit is determined across
        // it, so each node keeps its value.
        let x: Vec<f64> = (0..40).map(|i| i as f64 * 0.1).collect();
        let y = vec![0.5; 40];
        let f: Vec<f64> = x.iter().map(|v| 1.0 + 2.0 * v).collect();
        let all: Vec<usize> = (0..40).collect();
        let s = smoothed_at(&x, &y, &f, &all);
        assert_eq!(s, f);
        // Fewer nodes than a quadratic needs: unchanged.
        let s = smoothed_at(&x[..5], &y[..5], &f[..5], &[0, 4]);
        assert_eq!(s, vec![f[0], f[4]]);
        // Nodes at one position: no radius, unchanged.
        let same = vec![0.3; 10];
        let fv: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!(smoothed_at(&same, &same, &fv, &[2]), vec![2.0]);
    }
}
