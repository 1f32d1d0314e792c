//! The retroreflective lobe, fitted to the ring of data around the retro hole.
//!
//! Model: L(θi, φr, θr) = K(θm) · exp(−(α / w(θm))^s), with α the angle between lighting and
//! viewing directions and θm = (θi + θr)/2. Both are symmetric in θi ↔ θr, so L is exactly
//! reciprocal. The exponent s spans cusp-like (s = 1) to Gaussian (s = 2) lobes.
//!
//! Fit: in every slice whose data surround the retro direction (nodes on both sides of θr = θi
//! within 8°), q ≈ B0 + B1·dx + B2·ρ² + K·g(α/w) is fitted by weighted linear least squares
//! (relative errors) on the nodes within 20° of retro, for each w on a log grid and each s; the
//! background terms (dx the radial offset from the retro point in the projected disk, ρ² the
//! squared distance to it) absorb the smooth surroundings. The shape s and width w are chosen
//! once for all slices (least total residual): a material has one lobe, and the one or two rim
//! distances a slice sees cannot tell a narrow tall lobe from a wide low one, nor a cusp from a
//! Gaussian, while all slices together can. Only K is per slice; between fitted slices ln K is
//! interpolated linearly in θm and held below the first. From 40° on, ln K is replaced by a
//! line in t = −ln(cos θm + 0.01) fitted to those slices (slope clamped to [0, 1.5]), which also
//! extends it beyond the last slice; with fewer than three informative slices spanning 40–60°
//! and more, the slope is the prior 1 (glass beads grow toward grazing roughly like 1/cos).
//! A ring informs the height only if its nearest node sees at least 2 % of the fitted peak:
//! on the paper's grid most slices' nearest nodes are 5° away, where a 2°-wide Gaussian lobe
//! has vanished into the noise; those slices fit the background but not K.
//!
//! Limits: a lobe narrower than 1° (w) cannot be told apart from a spike inside the 2.5° hole
//! and is not fitted; a lobe weaker than 3 % of the background at the rim is ignored.

use crate::angles::retro_angle;
use crate::raw::Sample;

/// Shape exponents tried.
const SHAPES: [f64; 5] = [1.0, 1.25, 1.5, 1.75, 2.0];
/// Widths tried (degrees), log-spaced.
const W_MIN: f64 = 1.0;
const W_MAX: f64 = 12.0;
const N_FINE: usize = 64;
/// Nodes within this retro angle enter a slice's fit.
const FIT_RADIUS: f64 = 20.0;
/// ε of the grazing variable t = −ln(cos θ + ε).
const GRAZING_EPS: f64 = 0.01;
/// A ring informs the lobe height only if its nearest node sees this fraction of the peak.
const INFORMATIVE: f64 = 0.02;
/// d ln K / dt assumed when the data cannot tell (too few informative slices above 40°): the
/// 1/cos growth of retroreflection by beads toward grazing.
const PRIOR_GRAZING_SLOPE: f64 = 1.0;

/// A fitted lobe.
#[derive(Debug, Clone, PartialEq)]
pub struct RetroLobe {
    /// Shape exponent s.
    pub shape: f64,
    /// Fitted slices: (θ, ln K, w), increasing θ.
    pub knots: Vec<(f64, f64, f64)>,
    /// d ln K / dt beyond the last knot.
    pub grazing_slope: f64,
}

fn grazing_t(theta: f64) -> f64 {
    -(theta.to_radians().cos().max(0.0) + GRAZING_EPS).ln()
}

impl RetroLobe {
    /// (ln K, w) at mean angle `theta_m`.
    pub fn params(&self, theta_m: f64) -> (f64, f64) {
        let k = &self.knots;
        let first = k[0];
        let last = k[k.len() - 1];
        if theta_m <= first.0 {
            return (first.1, first.2);
        }
        if theta_m >= last.0 {
            let lnk = last.1 + self.grazing_slope * (grazing_t(theta_m) - grazing_t(last.0));
            return (lnk, last.2);
        }
        let i = k.partition_point(|p| p.0 <= theta_m) - 1;
        let (a, b) = (k[i], k[i + 1]);
        let f = (theta_m - a.0) / (b.0 - a.0);
        (a.1 + f * (b.1 - a.1), a.2 + f * (b.2 - a.2))
    }

    /// The lobe at `(ti, phr, tr)`.
    pub fn value(&self, ti: f64, phr: f64, tr: f64) -> f64 {
        self.value_at(0.5 * (ti + tr), retro_angle(ti, phr, tr))
    }

    /// The lobe at mean angle `theta_m` and retro angle `alpha`.
    pub fn value_at(&self, theta_m: f64, alpha: f64) -> f64 {
        let (lnk, w) = self.params(theta_m);
        (lnk - (alpha / w).powf(self.shape)).exp()
    }

    /// Retro angle beyond which the lobe is below `rel` of its peak everywhere.
    pub fn reach(&self, rel: f64) -> f64 {
        let wmax = self.knots.iter().map(|k| k.2).fold(0.0, f64::max);
        wmax * (-rel.ln()).powf(1.0 / self.shape)
    }
}

/// Solves the small symmetric system `a x = b` by Gaussian elimination with partial pivoting;
/// `None` if singular.
fn solve<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for c in 0..N {
        let p = (c..N).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let pivot = a[c];
        for r in c + 1..N {
            let m = a[r][c] / pivot[c];
            for (ark, &ack) in a[r].iter_mut().zip(&pivot).skip(c) {
                *ark -= m * ack;
            }
            b[r] -= m * b[c];
        }
    }
    let mut x = [0.0; N];
    for r in (0..N).rev() {
        let s: f64 = (r + 1..N).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// One slice's ring: per node the background regressors, the retro angle and q.
struct Ring {
    ti: f64,
    rows: Vec<([f64; 3], f64, f64)>,
    /// The smallest retro angle among the nodes.
    alpha_min: f64,
}

/// Weighted LS of q ≈ B·regressors + K·g; returns (relative residual², K, B0).
fn fit_ring(ring: &Ring, shape: f64, w: f64) -> Option<(f64, f64, f64)> {
    let mut a = [[0.0; 4]; 4];
    let mut b = [0.0; 4];
    let row = |r: &([f64; 3], f64, f64)| [r.0[0], r.0[1], r.0[2], (-(r.1 / w).powf(shape)).exp()];
    for r in &ring.rows {
        let v = row(r);
        let wt = 1.0 / (r.2 * r.2).max(1e-300);
        for i in 0..4 {
            for j in 0..4 {
                a[i][j] += wt * v[i] * v[j];
            }
            b[i] += wt * v[i] * r.2;
        }
    }
    let mut x = solve(a, b)?;
    if x[3] < 0.0 {
        // No lobe: refit the background alone.
        let a3 = [
            [a[0][0], a[0][1], a[0][2]],
            [a[1][0], a[1][1], a[1][2]],
            [a[2][0], a[2][1], a[2][2]],
        ];
        let y = solve(a3, [b[0], b[1], b[2]])?;
        x = [y[0], y[1], y[2], 0.0];
    }
    let res: f64 = ring
        .rows
        .iter()
        .map(|r| {
            let v = row(r);
            let m: f64 = (0..4).map(|i| x[i] * v[i]).sum();
            ((m - r.2) / r.2.max(1e-300)).powi(2)
        })
        .sum();
    Some((res, x[3], x[0]))
}

/// Builds the ring of a slice, if its data surround the retro direction.
fn ring(ti: f64, nodes: &[Sample]) -> Option<Ring> {
    let (rx, ry) = (ti, 0.0);
    let mut rows = Vec::new();
    let (mut inside, mut outside) = (false, false);
    for s in nodes {
        let alpha = retro_angle(ti, s.phr, s.tr);
        if alpha > FIT_RADIUS || s.q <= 0.0 {
            continue;
        }
        if alpha < 8.0 {
            inside |= s.tr < ti;
            outside |= s.tr > ti;
        }
        let (x, y) = (
            s.tr * s.phr.to_radians().cos(),
            s.tr * s.phr.to_radians().sin(),
        );
        let dx = x - rx;
        rows.push(([1.0, dx, dx * dx + (y - ry).powi(2)], alpha, s.q));
    }
    let alpha_min = rows.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    (inside && outside && rows.len() >= 8).then_some(Ring {
        ti,
        rows,
        alpha_min,
    })
}

/// Fits the lobe to tabulated slices `(θi, nodes)`; `None` when no slice shows one.
pub fn fit(slices: &[(f64, &[Sample])]) -> Option<RetroLobe> {
    let rings: Vec<Ring> = slices.iter().filter_map(|(ti, n)| ring(*ti, n)).collect();
    if rings.is_empty() {
        return None;
    }
    // One shape and one width for the material: least total residual over every ring, by a
    // grid search on ln w refined by golden section.
    let total = |shape: f64, w: f64| -> f64 {
        rings
            .iter()
            .map(|r| fit_ring(r, shape, w).map_or(f64::INFINITY, |f| f.0))
            .sum()
    };
    // Score every (shape, width) on a fine grid of ln w (steps of 4 %) and keep the best.
    let best = SHAPES
        .iter()
        .flat_map(|&shape| {
            (0..N_FINE).map(move |i| {
                (
                    shape,
                    W_MIN * (W_MAX / W_MIN).powf(i as f64 / (N_FINE - 1) as f64),
                )
            })
        })
        .map(|(shape, w)| (total(shape, w), shape, w))
        .filter(|g| g.0.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    let (_, shape, w) = best;
    let mut knots: Vec<(f64, f64, f64)> = rings
        .iter()
        .filter_map(|r| {
            // A ring whose nearest node sees less than 2 % of the lobe cannot measure its height.
            if (-(r.alpha_min / w).powf(shape)).exp() < INFORMATIVE {
                return None;
            }
            let (_, k, b0) = fit_ring(r, shape, w)?;
            // Significant at the rim of the hole, relative to the background.
            let rim = k * (-(2.5 / w).powf(shape)).exp();
            (k > 0.0 && b0 > 0.0 && rim > 0.03 * b0).then_some((r.ti, k.ln(), w))
        })
        .collect();
    if knots.is_empty() {
        return None;
    }
    knots.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Toward grazing, ln K follows a line in t: fitted on the slices above 40°, it replaces their
    // individual values (which the rings' growing asymmetry near grazing bias) and extends them.
    let upper: Vec<(f64, f64)> = knots
        .iter()
        .filter(|k| k.0 >= 40.0)
        .map(|k| (grazing_t(k.0), k.1))
        .collect();
    let mut grazing_slope = PRIOR_GRAZING_SLOPE;
    let spread = upper.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
        - upper.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    if upper.len() >= 3 && spread > grazing_t(60.0) - grazing_t(40.0) {
        let n = upper.len() as f64;
        let (mt, mk) = (
            upper.iter().map(|p| p.0).sum::<f64>() / n,
            upper.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let (sxy, sxx) = upper.iter().fold((0.0, 0.0), |(a, b), p| {
            (a + (p.0 - mt) * (p.1 - mk), b + (p.0 - mt).powi(2))
        });
        if sxx > 0.0 {
            grazing_slope = (sxy / sxx).clamp(0.0, 1.5);
            for k in knots.iter_mut().filter(|k| k.0 >= 40.0) {
                k.1 = mk + grazing_slope * (grazing_t(k.0) - mt);
            }
        }
    }
    Some(RetroLobe {
        shape,
        knots,
        grazing_slope,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_slices(q: impl Fn(f64, f64, f64) -> f64) -> Vec<(f64, Vec<Sample>)> {
        (0..=8)
            .map(|i| {
                let ti = 10.0 * i as f64;
                let mut v = Vec::new();
                for phr in [0.0, 2.0, 5.0]
                    .into_iter()
                    .chain((1..=18).map(|j| 10.0 * j as f64))
                {
                    for tr in (0..=17).map(|j| 5.0 * j as f64).chain([88.0, 89.0]) {
                        if retro_angle(ti, phr, tr) >= 2.5 {
                            v.push(Sample {
                                ti,
                                phr,
                                tr,
                                q: q(ti, phr, tr),
                            });
                        }
                    }
                }
                (ti, v)
            })
            .collect()
    }

    #[test]
    fn recovers_a_gaussian_lobe_peak() {
        let truth = |ti: f64, phr: f64, tr: f64| {
            0.1 + 0.5 * (-(retro_angle(ti, phr, tr) / 3.0).powi(2)).exp()
        };
        let s = sample_slices(truth);
        let refs: Vec<(f64, &[Sample])> = s.iter().map(|(t, v)| (*t, v.as_slice())).collect();
        let lobe = fit(&refs).expect("a lobe");
        for ti in [30.0, 50.0, 70.0] {
            let peak = 0.1 + lobe.value(ti, 0.0, ti);
            assert!(
                (peak / 0.6 - 1.0).abs() < 0.15,
                "θi {ti}: peak {peak} (shape {})",
                lobe.shape
            );
        }
    }

    #[test]
    fn no_lobe_no_fit() {
        let s = sample_slices(|_, _, tr| 0.05 + 0.01 * tr / 90.0);
        let refs: Vec<(f64, &[Sample])> = s.iter().map(|(t, v)| (*t, v.as_slice())).collect();
        assert!(fit(&refs).is_none());
    }
}
