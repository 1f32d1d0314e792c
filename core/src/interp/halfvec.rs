//! The specular guide: ln S, the smooth part of q (q less the retro lobe), as a smooth function
//! of the half-vector angles (θh, θd) alone, fitted to every measured point of every incidence
//! at once.
//!
//! Why: a specular lobe is narrow in the instrument's angles — toward grazing a rough
//! dielectric's q changes 18× over 10° of φr at θi = 80°, θr = 89° — but a smooth function of
//! the half-vector's angle from the normal θh and of the angle θd between the half-vector and
//! the light (microfacet models are products of a distribution in θh and a Fresnel and
//! shadowing factor in θd). The completion interpolates ln R = ln S − w·ln G in the
//! instrument's angles, R varying slowly where G holds the lobe, and adds w·ln G back at every
//! output cell; G is defined up to θd = 90°, so the extension beyond the last measured θi gets
//! the lobe's rise toward grazing from the incidences that did measure that θd.
//!
//! Method: G is bilinear on a fixed grid of nodes (θh dense near 0 where lobes are narrow, θd
//! dense toward 90° where Fresnel rises). Its node values minimise
//!   Σₙ (G(θhₙ, θdₙ) − ln Sₙ)² + λ·N·Σ (second differences of the node values)²,
//! differences taken in index space along θh, along θd and mixed: a penalised least-squares
//! surface (in the spirit of P-splines), whose normal equations are a banded SPD system solved
//! by banded Cholesky (written here: 320 unknowns, half-bandwidth 32; a banded solve is all
//! it needs, and it runs 31 times per completion, for the cross-validation). Nodes without
//! data follow the penalty: G continues linearly there. λ is chosen by 5-fold cross-validation over a fixed ladder.
//!
//! Whether G is used, and with which weight w ∈ {0, ½, 1}, is decided by the data: every point
//! with a measured neighbour on each side along θr, along φr and along θi is predicted by
//! linear interpolation of ln R between them, plus w·ln G at the point, G fitted without the
//! point's fold; the w with the smallest summed absolute error is kept (w = 0 is today's
//! interpolation of ln S). This linear leave-one-out is a proxy for the completion's own
//! interpolants (cubic Shepard, PCHIP), cheap enough to run on every completion.
//!
//! Limits: G has no dependence on the azimuth of the half-vector (φd): anisotropy about it, and
//! the retro lobe (which the lobe model holds), stay in the remainder. Beyond the measured θd
//! G is a linear continuation, no more than what the nearest data support.

use rayon::prelude::*;

use crate::angles::half_angles;
use crate::interp::lobe::RetroLobe;
use crate::raw::Sample;

/// θh nodes (degrees).
const TH: [f64; 20] = [
    0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 13.0, 16.0, 20.0, 25.0, 30.0, 36.0, 43.0, 50.0, 60.0,
    70.0, 80.0, 90.0,
];
/// θd nodes (degrees).
const TD: [f64; 16] = [
    0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 65.0, 70.0, 74.0, 78.0, 81.0, 84.0, 86.0, 88.0, 90.0,
];
const NH: usize = TH.len();
const ND: usize = TD.len();
const N: usize = NH * ND;
/// Half-bandwidth of the normal equations (θd fastest: a θh neighbour is ND away, a second
/// difference along θh spans 2·ND).
const BW: usize = 2 * ND;
/// The penalty weights tried (per data point).
const LAMBDAS: [f64; 6] = [1e-4, 1e-3, 1e-2, 0.1, 1.0, 10.0];
const FOLDS: usize = 5;
/// Weights of the guide tried by the gate.
const WEIGHTS: [f64; 3] = [0.0, 0.5, 1.0];
/// θd (degrees) below which the guide is held constant ([`Applied`]).
const RETRO_HOLD: f64 = 7.5;

/// Fewer points than this fit no guide.
const MIN_POINTS: usize = 60;
/// The smooth part is floored at this share of q, as in the slices (`slices::SMOOTH_FLOOR`).
const FLOOR: f64 = 0.05;

/// The fitted guide: w·ln G on the node grid.
#[derive(Debug, Clone)]
pub struct Guide {
    /// w·G at the nodes, θd fastest.
    values: Vec<f64>,
    /// The weight the gate chose (for the log and the report).
    pub weight: f64,
    /// The penalty cross-validation chose.
    pub lambda: f64,
}

impl Guide {
    /// w·ln G at the direction pair `(ti, phr, tr)`.
    pub fn ln_at(&self, ti: f64, phr: f64, tr: f64) -> f64 {
        let ((si, ci), (sr, cr)) = (ti.to_radians().sin_cos(), tr.to_radians().sin_cos());
        self.ln_at_cosines(si * sr * phr.to_radians().cos() + ci * cr, ci + cr)
    }

    /// w·ln G from the cosine of the angle α between the light and the view and the sum of
    /// the cosines of θi and θr (the table fill has both from precomputed trigonometry):
    /// θd = α/2, and cos θh = (cos θi + cos θr) / |l + v| with |l + v|² = 2 + 2 cos α.
    #[inline]
    pub fn ln_at_cosines(&self, cos_alpha: f64, cos_sum: f64) -> f64 {
        let cos_alpha = cos_alpha.clamp(-1.0, 1.0);
        let norm = (2.0 + 2.0 * cos_alpha).sqrt();
        if norm < 1e-12 {
            return self.ln_at_half(90.0, 90.0);
        }
        let d = 0.5 * acos_deg(cos_alpha);
        let h = acos_deg(cos_sum / norm);
        self.ln_at_half(h, d)
    }

    fn ln_at_half(&self, h: f64, d: f64) -> f64 {
        Applied::at(h, d).value(&self.values)
    }
}

/// Where G is applied at a direction pair: at (θh, θd) with θd held at [`RETRO_HOLD`] or
/// above. The plane holds no data inside the retro hole (θd < 1.25°); within 2·RETRO_HOLD of
/// retro the guide is its value just outside, constant in the retro angle, and what varies
/// there is left to the retro lobe's model (the completion also combines along θi in ln S
/// there: `complete::hemisphere`'s `PLAIN_FROM`).
///
/// All of G is applied, its smooth trend with it: applying only the lobe, G(θh, θd) −
/// G(30°, θd), lost the rise toward grazing in θd that the diffuse part shares (the tuning
/// asphalt's r-table p95 on the paper plan: 5.4 % with all of G, 62 % with the lobe only).
#[derive(Debug, Clone, Copy)]
struct Applied {
    at: Basis,
}

impl Applied {
    fn at(h: f64, d: f64) -> Applied {
        Applied {
            at: Basis::at(h, d.max(RETRO_HOLD)),
        }
    }

    fn value(&self, values: &[f64]) -> f64 {
        eval(values, &self.at)
    }
}

/// A point's four bilinear basis functions: node indices and weights.
#[derive(Debug, Clone, Copy)]
struct Basis {
    idx: [usize; 4],
    w: [f64; 4],
}

impl Basis {
    fn at(th: f64, td: f64) -> Basis {
        let (a, u) = locate_fast(&TH, &TH_CELL, th);
        let (b, v) = locate_fast(&TD, &TD_CELL, td);
        let i = a * ND + b;
        Basis {
            idx: [i, i + 1, i + ND, i + ND + 1],
            w: [(1.0 - u) * (1.0 - v), (1.0 - u) * v, u * (1.0 - v), u * v],
        }
    }
}

/// The cell of `nodes` holding `x` (clamped to them) and the position within it.
#[cfg(test)]
fn locate(nodes: &[f64], x: f64) -> (usize, f64) {
    let last = nodes.len() - 1;
    let x = x.clamp(nodes[0], nodes[last]);
    let a = nodes
        .partition_point(|&n| n <= x)
        .saturating_sub(1)
        .min(last - 1);
    (a, (x - nodes[a]) / (nodes[a + 1] - nodes[a]))
}

/// Per whole degree 0…90, the cell of `nodes` (whole degrees, increasing, 0 and 90 among them)
/// that holds it: the table fill locates millions of angles, and a binary search there cost
/// more than the interpolation itself.
const fn cells_by_degree<const K: usize>(nodes: &[f64; K]) -> [u8; 91] {
    let mut out = [0u8; 91];
    let mut d = 0;
    while d < 91 {
        let mut a = 0;
        while a + 2 < K && nodes[a + 1] <= d as f64 {
            a += 1;
        }
        out[d] = a as u8;
        d += 1;
    }
    out
}

const TH_CELL: [u8; 91] = cells_by_degree(&TH);
const TD_CELL: [u8; 91] = cells_by_degree(&TD);

/// The cell of `nodes` holding `x` (clamped to 0…90°) and the position within it, by the
/// tables above.
#[inline]
fn locate_fast(nodes: &[f64], cells: &[u8; 91], x: f64) -> (usize, f64) {
    let x = x.clamp(0.0, 90.0);
    let a = cells[x as usize] as usize;
    (a, (x - nodes[a]) / (nodes[a + 1] - nodes[a]))
}

/// acos in degrees, to about 1e-6°: Abramowitz & Stegun 4.4.46, acos x = √(1 − x)·P(x) on
/// [0, 1] (|error| ≤ 2·10⁻⁸ rad), and acos x = 180° − acos(−x) below. The table fill takes two
/// per cell; the library's was a fifth of the completion's time.
#[inline]
pub(crate) fn acos_deg(x: f64) -> f64 {
    const A: [f64; 8] = [
        1.570_796_305_0,
        -0.214_598_801_6,
        0.088_978_987_4,
        -0.050_174_304_6,
        0.030_891_881_0,
        -0.017_088_125_6,
        0.006_670_090_1,
        -0.001_262_491_1,
    ];
    let x = x.clamp(-1.0, 1.0);
    let y = x.abs();
    let p = A.iter().rev().fold(0.0, |acc, &c| acc * y + c);
    let r = (1.0 - y).sqrt() * p;
    let r = if x < 0.0 { std::f64::consts::PI - r } else { r };
    r.to_degrees()
}

fn eval(values: &[f64], b: &Basis) -> f64 {
    (0..4).map(|r| b.w[r] * values[b.idx[r]]).sum()
}

/// A symmetric band matrix: `a[i * (BW + 1) + d]` holds entry (i, i − d).
#[derive(Clone)]
struct Band {
    a: Vec<f64>,
}

impl Band {
    fn zero() -> Band {
        Band {
            a: vec![0.0; N * (BW + 1)],
        }
    }

    fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        self.a[i * (BW + 1) + (i - j)] += v;
    }

    /// `self + k·other`.
    fn plus(&self, other: &Band, k: f64) -> Band {
        Band {
            a: self
                .a
                .iter()
                .zip(&other.a)
                .map(|(x, y)| x + k * y)
                .collect(),
        }
    }

    /// Solves self·x = rhs by banded Cholesky; `None` if the matrix is not positive definite.
    fn solve(mut self, rhs: &[f64]) -> Option<Vec<f64>> {
        let w = BW + 1;
        for i in 0..N {
            let j0 = i.saturating_sub(BW);
            for j in j0..=i {
                // Σ_k L[i][k]·L[j][k] over k in k0..j: row i holds L[i][k] at i·w + (i − k),
                // row j at j·w + (j − k), both contiguous (backwards in k), so the sum is a dot
                // product of two slices (by index, with bounds checks, it cost the fit's
                // largest share).
                let k0 = j0.max(j.saturating_sub(BW));
                let n = j - k0;
                let row_i = &self.a[i * w + (i - j) + 1..i * w + (i - j) + 1 + n];
                let row_j = &self.a[j * w + 1..j * w + 1 + n];
                let dot = dot(row_i, row_j);
                let s = self.a[i * w + (i - j)] - dot;
                if j == i {
                    if s <= 0.0 || !s.is_finite() {
                        return None;
                    }
                    self.a[i * w] = s.sqrt();
                } else {
                    self.a[i * w + (i - j)] = s / self.a[j * w];
                }
            }
        }
        let mut x = rhs.to_vec();
        for i in 0..N {
            let k0 = i.saturating_sub(BW);
            let s = x[i]
                - (k0..i)
                    .zip(&x[k0..i])
                    .map(|(k, xk)| self.a[i * w + (i - k)] * xk)
                    .sum::<f64>();
            x[i] = s / self.a[i * w];
        }
        for i in (0..N).rev() {
            let k1 = N.min(i + BW + 1);
            let s = x[i]
                - (i + 1..k1)
                    .zip(&x[i + 1..k1])
                    .map(|(k, xk)| self.a[k * w + (k - i)] * xk)
                    .sum::<f64>();
            x[i] = s / self.a[i * w];
        }
        Some(x)
    }
}

/// Σ aᵢ·bᵢ with four partial sums, which the compiler keeps in vector lanes (one running sum
/// is a chain of dependent additions it may not reorder).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The roughness penalty: squared second differences along θh and θd, and mixed ones.
fn penalty() -> Band {
    let mut p = Band::zero();
    let mut stencil = |terms: &[(usize, f64)]| {
        for &(i, ci) in terms {
            for &(j, cj) in terms {
                if i >= j {
                    p.add(i, j, ci * cj);
                }
            }
        }
    };
    for a in 0..NH {
        for b in 0..ND {
            let i = a * ND + b;
            if a >= 1 && a + 1 < NH {
                stencil(&[(i - ND, 1.0), (i, -2.0), (i + ND, 1.0)]);
            }
            if b >= 1 && b + 1 < ND {
                stencil(&[(i - 1, 1.0), (i, -2.0), (i + 1, 1.0)]);
            }
            if a + 1 < NH && b + 1 < ND {
                stencil(&[(i, 1.0), (i + 1, -1.0), (i + ND, -1.0), (i + ND + 1, 1.0)]);
            }
        }
    }
    // A trace of ridge keeps the system definite however few cells the data touch.
    for i in 0..N {
        p.add(i, i, 1e-9);
    }
    p
}

/// One point of the fit: where, its ln S, its fold.
struct Point {
    basis: Basis,
    y: f64,
    fold: usize,
    /// What of the guide is applied to it.
    applied: Applied,
}

/// The normal equations' data part (BᵀB and Bᵀy) of the points of one fold.
struct Normal {
    m: Band,
    rhs: Vec<f64>,
    count: usize,
}

impl Normal {
    fn of<'a>(points: impl Iterator<Item = &'a Point>) -> Normal {
        let mut m = Band::zero();
        let mut rhs = vec![0.0; N];
        let mut count = 0;
        for p in points {
            count += 1;
            let b = &p.basis;
            for r in 0..4 {
                rhs[b.idx[r]] += b.w[r] * p.y;
                for s in 0..4 {
                    if b.idx[s] <= b.idx[r] {
                        m.add(b.idx[r], b.idx[s], b.w[r] * b.w[s]);
                    }
                }
            }
        }
        Normal { m, rhs, count }
    }
}

/// ln S at a sample: q less the retro lobe, floored like the slices' smooth part.
pub(crate) fn ln_smooth(s: &Sample, lobe: Option<&RetroLobe>) -> f64 {
    let l = lobe.map_or(0.0, |l| l.value(s.ti, s.phr, s.tr));
    (s.q - l).max(FLOOR * s.q).max(1e-300).ln()
}

/// Fits the guide to the tabulated samples (sorted by θi, φr, θr), `lobe` the retro lobe the
/// completion takes out first. `None` when there are too few points or the gate keeps none.
pub fn fit(samples: &[Sample], lobe: Option<&RetroLobe>) -> Option<Guide> {
    let usable: Vec<&Sample> = samples.iter().filter(|s| s.q > 0.0).collect();
    if usable.len() < MIN_POINTS {
        return None;
    }
    let angles: Vec<(f64, f64)> = usable
        .iter()
        .map(|s| half_angles(s.ti, s.phr, s.tr))
        .collect();
    let points: Vec<Point> = usable
        .iter()
        .zip(&angles)
        .enumerate()
        .map(|(n, (s, &(h, d)))| {
            Point {
                basis: Basis::at(h, d),
                y: ln_smooth(s, lobe),
                // Interleaved folds: every fold samples every slice and ring.
                fold: (n * 7) % FOLDS,
                applied: Applied::at(h, d),
            }
        })
        .collect();
    let pen = penalty();
    let folds: Vec<Normal> = (0..FOLDS)
        .map(|f| Normal::of(points.iter().filter(|p| p.fold == f)))
        .collect();
    let mut total = Band::zero();
    let mut rhs_total = vec![0.0; N];
    for f in &folds {
        total = total.plus(&f.m, 1.0);
        for (t, r) in rhs_total.iter_mut().zip(&f.rhs) {
            *t += r;
        }
    }
    let without = |f: usize, lambda: f64| -> Option<Vec<f64>> {
        let m = total.plus(&folds[f].m, -1.0);
        let count = points.len() - folds[f].count;
        let rhs: Vec<f64> = rhs_total
            .iter()
            .zip(&folds[f].rhs)
            .map(|(t, r)| t - r)
            .collect();
        m.plus(&pen, lambda * count as f64).solve(&rhs)
    };
    // λ by cross-validation: the summed squared error of each fold predicted without it.
    let tried: Vec<(f64, f64, Vec<Vec<f64>>)> = LAMBDAS
        .par_iter()
        .filter_map(|&lambda| {
            let fits = (0..FOLDS)
                .map(|f| without(f, lambda))
                .collect::<Option<Vec<_>>>()?;
            let sse: f64 = points
                .iter()
                .map(|p| (eval(&fits[p.fold], &p.basis) - p.y).powi(2))
                .sum();
            Some((sse, lambda, fits))
        })
        .collect();
    // The smallest error, the first of equals (the order of the ladder, not of the threads).
    let (_, lambda, fits) = tried
        .into_iter()
        .reduce(|a, b| if b.0 < a.0 { b } else { a })?;
    let weight = gate(&usable, &points, &fits);
    if weight == 0.0 {
        return None;
    }
    let whole = total
        .plus(&pen, lambda * points.len() as f64)
        .solve(&rhs_total)?;
    Some(Guide {
        values: whole.iter().map(|v| weight * v).collect(),
        weight,
        lambda,
    })
}

/// The weight of the guide that predicts left-out points best (module docs).
fn gate(samples: &[&Sample], points: &[Point], fits: &[Vec<f64>]) -> f64 {
    // Neighbour triples (before, point, after) along θr, φr and θi: indices into `samples`.
    let mut triples: Vec<[usize; 3]> = Vec::new();
    let mut lines = |key: &dyn Fn(&Sample) -> (i64, i64, i64)| {
        let mut order: Vec<usize> = (0..samples.len()).collect();
        // Each key once (a stable sort like `sort_by_key`, which computed it twice per
        // comparison: half the fit's time).
        order.sort_by_cached_key(|&i| key(samples[i]));
        for w in order.windows(3) {
            let (a, b, c) = (key(samples[w[0]]), key(samples[w[1]]), key(samples[w[2]]));
            if (a.0, a.1) == (b.0, b.1) && (b.0, b.1) == (c.0, c.1) {
                triples.push([w[0], w[1], w[2]]);
            }
        }
    };
    let k = |v: f64| (v * 1000.0).round() as i64;
    lines(&|s: &Sample| (k(s.ti), k(s.phr), k(s.tr)));
    lines(&|s: &Sample| (k(s.ti), k(s.tr), k(s.phr)));
    lines(&|s: &Sample| (k(s.phr), k(s.tr), k(s.ti)));
    let coord = |t: &[usize; 3], s: usize| -> f64 {
        let (a, b) = (samples[t[0]], samples[t[1]]);
        // The coordinate that varies along the triple.
        if a.tr != b.tr && a.ti == b.ti && a.phr == b.phr {
            samples[s].tr
        } else if a.phr != b.phr {
            samples[s].phr
        } else {
            samples[s].ti
        }
    };
    let mut best = (f64::INFINITY, 0.0);
    for &w in &WEIGHTS {
        let err: f64 = triples
            .iter()
            .map(|t| {
                let g = &fits[points[t[1]].fold];
                let guide = |i: usize| w * points[i].applied.value(g);
                let r = |i: usize| points[i].y - guide(i);
                let (x0, x1, x2) = (coord(t, t[0]), coord(t, t[1]), coord(t, t[2]));
                let u = (x1 - x0) / (x2 - x0);
                let pred = (1.0 - u) * r(t[0]) + u * r(t[2]) + guide(t[1]);
                (pred - points[t[1]].y).abs()
            })
            .sum();
        if err < best.0 {
            best = (err, w);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(q: impl Fn(f64, f64, f64) -> f64) -> Vec<Sample> {
        let mut out = Vec::new();
        for i in 0..=8 {
            let ti = 10.0 * i as f64;
            for j in 0..=18 {
                let phr = 10.0 * j as f64;
                for k in 0..=17 {
                    let tr = 5.0 * k as f64;
                    out.push(Sample {
                        ti,
                        phr,
                        tr,
                        q: q(ti, phr, tr),
                    });
                }
            }
        }
        out
    }

    #[test]
    fn a_specular_lobe_in_half_angles_is_kept_and_followed() {
        // A Gaussian lobe in θh with a Fresnel-like rise in θd on a Lambertian base.
        let truth = |ti: f64, phr: f64, tr: f64| {
            let (h, d) = half_angles(ti, phr, tr);
            0.02 + 0.5 * (-(h / 6.0).powi(2)).exp() * (1.0 + 4.0 * (d / 90.0).powi(6))
        };
        let data = samples(truth);
        let g = fit(&data, None).expect("the lobe predicts left-out points");
        assert!(g.weight >= 0.5, "weight {}", g.weight);
        // Between the measured azimuths, across the lobe: the guide's change from the lobe's
        // flank to near its peak is ln q's, within a few percent.
        for (ti, tr) in [(40.0, 42.5), (60.0, 58.0), (30.0, 33.0)] {
            let (peak, flank) = (176.0, 150.0);
            let got = (g.ln_at(ti, peak, tr) - g.ln_at(ti, flank, tr)) / g.weight;
            let want = (truth(ti, peak, tr) / truth(ti, flank, tr)).ln();
            let e = (got - want).abs();
            assert!(e < 0.15, "({ti}, {tr}): {got} against {want}");
        }
    }

    #[test]
    fn a_surface_that_is_not_a_function_of_half_angles_gets_no_guide_or_a_weak_one() {
        // Backscatter in the azimuth alone: (θh, θd) cannot hold it.
        let data = samples(|ti, phr, tr| {
            0.05 * (1.0 + ((180.0 - phr) / 180.0) * (ti * tr / 4000.0)) * (1.0 + tr / 300.0)
        });
        assert!(fit(&data, None).is_none_or(|g| g.weight < 1.0));
    }

    #[test]
    fn the_fast_lookups_agree_with_the_library() {
        for i in 0..=20_000 {
            let x = -1.0 + i as f64 / 10_000.0;
            let e = (acos_deg(x) - x.acos().to_degrees()).abs();
            assert!(e < 2e-6, "acos({x}): {e}°");
        }
        for i in 0..=9000 {
            let x = i as f64 / 100.0;
            assert_eq!(locate_fast(&TH, &TH_CELL, x), locate(&TH, x), "θh {x}");
            assert_eq!(locate_fast(&TD, &TD_CELL, x), locate(&TD, x), "θd {x}");
        }
        // ln_at (from the angles) is ln_at_cosines (from the table fill's cosines), and the
        // half-vector angles are the microfacet ones.
        let data = samples(|ti, phr, tr| {
            let (h, _) = half_angles(ti, phr, tr);
            0.02 + 0.5 * (-(h / 6.0).powi(2)).exp()
        });
        let g = fit(&data, None).expect("a lobe in θh");
        for (ti, phr, tr) in [(50.0, 170.0, 63.0), (80.0, 178.0, 89.0), (10.0, 90.0, 30.0)] {
            let (h, d) = half_angles(ti, phr, tr);
            let e = (g.ln_at(ti, phr, tr) - g.ln_at_half(h, d)).abs();
            assert!(e < 1e-6, "({ti}, {phr}, {tr}): {e}");
        }
    }

    #[test]
    fn the_band_solver_solves() {
        // A diagonally dominant band system with a known solution.
        let mut m = Band::zero();
        for i in 0..N {
            m.add(i, i, 4.0);
            if i >= 1 {
                m.add(i, i - 1, -1.0);
            }
            if i >= BW {
                m.add(i, i - BW, 0.5);
            }
        }
        let x: Vec<f64> = (0..N).map(|i| (i as f64 * 0.37).sin()).collect();
        let entry = |i: usize, j: usize| {
            let (a, b) = if i >= j { (i, j) } else { (j, i) };
            if a - b <= BW {
                m.a[a * (BW + 1) + (a - b)]
            } else {
                0.0
            }
        };
        let rhs: Vec<f64> = (0..N)
            .map(|i| x.iter().enumerate().map(|(j, xj)| entry(i, j) * xj).sum())
            .collect();
        let got = m.solve(&rhs).expect("definite");
        for (g, t) in got.iter().zip(&x) {
            assert!((g - t).abs() < 1e-10);
        }
    }
}
