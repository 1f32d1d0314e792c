//! The retroreflective lobe, fitted jointly to the rings of data around the retro holes.
//!
//! Model: L(θi, φr, θr) = A · exp(b·(t(θi) + t(θr))/2) · exp(−(α/w)^s), with α the angle
//! between the lighting and viewing directions and t(θ) = −ln(cos θ + 0.01). Every factor is
//! symmetric in θi ↔ θr, so L is exactly reciprocal. The exponent s spans heavy-tailed
//! stretched exponentials (s = ½, ¾), cusp-like (s = 1) and Gaussian (s = 2) lobes; b is how
//! the lobe grows toward grazing (b = 1 is the 1/cos growth
//! of glass beads, per direction as a geometric mean); w its width in degrees.
//!
//! Fit: every slice whose data surround the retro direction (nodes on both sides of θr = θi
//! within 8°) contributes its ring, the nodes within 20° of retro. One (A, b, w, s) serves the
//! whole material, with a smooth background per ring (B0 + B1·dx + B2·ρ², dx the radial offset
//! from the retro point in the projected disk, ρ² the squared distance to it). For each
//! (s, w, b) on a grid the backgrounds are projected out ring by ring (weighted least squares on
//! relative errors) and A follows in closed form; the least total residual wins, in noise units,
//! plus a penalty of one unit per unit of (2.5°/w)^s — the log height of the peak over the
//! lobe's value at the rim — so that along a ridge of fits the data cannot tell apart the lower
//! peak wins. Fitting all
//! slices at once is what makes the lobe identifiable: on the paper's grid a slice sees it at
//! one or two rim distances only (3.2° and 5° at θi = 40), which cannot tell a narrow tall lobe
//! from a wide low one, nor a cusp from a Gaussian — but the slices see it at different
//! distances, and one smooth law in θ ties them together.
//!
//! No lobe is an outcome: the lobe is kept only if it lowers the residual clearly more than
//! noise would (by 2·sqrt(2/N) of the background-only residual, and ≥ 2 %) and, with three
//! rings or more, predicts each ring, from the fit to the other rings alone, better than the
//! ring's background does (leave-one-ring-out cross-validation, from per-ring sums of the
//! same search). The kept lobe's width and gain may then vary with incidence
//! ([`modulation`]), and the lobes whose residual is within [`INDISTINCT`] of the least are
//! reported with it ([`LobeFit::alternatives`]) for the uncertainty.
//!
//! Limits: widths below 1° are not tried (the hole is 2.5°: such a lobe is a spike the data
//! cannot see); b is searched in [0, 1.5]; the lobe is scaled down if it would exceed any
//! measurement ([`RetroLobe::capped`]).

use rayon::prelude::*;

pub mod modulation;
pub use modulation::Modulation;

use crate::angles::retro_angle;
use crate::interp::vexp;
use crate::raw::Sample;

/// Shape exponents tried.
/// Below 1 the lobe is heavy-tailed (a stretched exponential), as opposition peaks are.
const SHAPES: [f64; 7] = [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0];
/// Widths tried (degrees), log-spaced.
const W_MIN: f64 = 1.0;
const W_MAX: f64 = 12.0;
const N_W: usize = 40;
/// Radius of the retro hole the penalty refers to (degrees).
const HOLE: f64 = 2.5;
/// Weight of the peak-height penalty, in units of the noise χ².
const PEAK_PENALTY: f64 = 1.0;
/// Grazing slopes tried.
const N_B: usize = 13;
const _: () = assert!(N_B <= LANES);
const B_MAX: f64 = 1.5;
/// Nodes within this retro angle enter a ring.
pub const FIT_RADIUS: f64 = 20.0;
/// ε of the grazing variable t = −ln(cos θ + ε).
const GRAZING_EPS: f64 = 0.01;

/// The grazing variable t(θ) = −ln(cos θ + 0.01).
pub fn grazing_t(theta: f64) -> f64 {
    -(theta.to_radians().cos().max(0.0) + GRAZING_EPS).ln()
}

/// u^s, without a general power for the shapes fitted (quarters from 1/2 to 2): this runs per
/// table cell, and square roots cost a fraction of `powf` (the results agree to a few ulps).
fn power(u: f64, s: f64) -> f64 {
    if s == 0.5 {
        u.sqrt()
    } else if s == 0.75 {
        let r = u.sqrt();
        r * r.sqrt()
    } else if s == 1.0 {
        u
    } else if s == 2.0 {
        u * u
    } else if s == 1.5 {
        u * u.sqrt()
    } else if s == 1.25 {
        u * u.sqrt().sqrt()
    } else if s == 1.75 {
        let r = u.sqrt();
        u * r * r.sqrt()
    } else {
        u.powf(s)
    }
}

/// A fitted lobe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetroLobe {
    /// Shape exponent s.
    pub shape: f64,
    /// Width w (degrees).
    pub width: f64,
    /// ln A.
    pub ln_amplitude: f64,
    /// Growth toward grazing b.
    pub grazing: f64,
    /// How width and gain change with incidence ([`modulation`]).
    pub modulation: Modulation,
}

impl RetroLobe {
    /// The lobe at `(ti, phr, tr)`.
    pub fn value(&self, ti: f64, phr: f64, tr: f64) -> f64 {
        self.value_at(grazing_t(ti), grazing_t(tr), retro_angle(ti, phr, tr))
    }

    /// The lobe from the grazing variables of both angles and the retro angle `alpha`.
    pub fn value_at(&self, t_i: f64, t_r: f64, alpha: f64) -> f64 {
        self.ln_value_at(t_i, t_r, alpha).exp()
    }

    /// ln of [`value_at`](Self::value_at).
    pub fn ln_value_at(&self, t_i: f64, t_r: f64, alpha: f64) -> f64 {
        self.ln_value_at_mean_t(0.5 * (t_i + t_r), alpha)
    }

    /// ln of the lobe from the mean grazing variable t̄ = (t(θi) + t(θr))/2 and `alpha`.
    #[inline]
    pub fn ln_value_at_mean_t(&self, t_bar: f64, alpha: f64) -> f64 {
        let (ln_f, ln_g) = self.modulation.at(t_bar);
        let width = if ln_f == 0.0 {
            self.width
        } else {
            self.width * ln_f.exp()
        };
        self.ln_amplitude + ln_g + self.grazing * t_bar - power(alpha / width, self.shape)
    }

    /// Peak height (α = 0) at θi = θr = θ.
    pub fn peak(&self, theta: f64) -> f64 {
        self.ln_value_at_mean_t(grazing_t(theta), 0.0).exp()
    }

    /// The lobe scaled down, if needed, so that it exceeds none of `samples`: where it would,
    /// the smooth part left over would be negative and the completed table could not give the
    /// measurement back.
    pub fn capped(mut self, samples: &[Sample]) -> Self {
        // Only samples the lobe can exceed matter. Its value is below exp(top − (α/w)^s), top
        // its log peak over all θ (t̄ lies between t(0) and t(90)), and α ≥ |θr − θi|: beyond
        // the angle where that bound falls under the smallest measurement, no sample needs
        // its retro angle.
        let q_min = samples
            .iter()
            .map(|s| s.q)
            .filter(|&q| q > 0.0)
            .fold(f64::INFINITY, f64::min);
        let (ln_f, ln_g) = self.modulation.max_factors();
        let top = self.ln_amplitude
            + ln_g
            + (self.grazing * grazing_t(0.0)).max(self.grazing * grazing_t(90.0));
        if !(q_min.is_finite() && top > q_min.ln()) {
            return self;
        }
        let within =
            self.width * ln_f.exp() * (top - q_min.ln()).powf(1.0 / self.shape) * (1.0 + 1e-9);
        let over = samples
            .iter()
            .filter(|s| s.q > 0.0 && (s.tr - s.ti).abs() <= within)
            .map(|s| self.value(s.ti, s.phr, s.tr) / s.q)
            .fold(0.0, f64::max);
        if over > 1.0 {
            self.ln_amplitude -= over.ln();
        }
        self
    }

    /// Retro angle beyond which the lobe is below `rel` of its peak.
    pub fn reach(&self, rel: f64) -> f64 {
        // The modulation may widen the lobe and raise its peak above the joint law's: the
        // reach is taken for the widest, relative to the lowest peak it is compared with.
        let (ln_f, ln_g) = self.modulation.max_factors();
        let low = self.modulation.min_gain();
        self.width * ln_f.exp() * (-rel.ln() + ln_g - low).powf(1.0 / self.shape)
    }
}

fn invert3(a: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    if det.is_nan() || det.abs() <= 1e-300 {
        return None;
    }
    let mut r = [[0.0; 3]; 3];
    for (i, ri) in r.iter_mut().enumerate() {
        for (j, rij) in ri.iter_mut().enumerate() {
            let (i1, i2) = ((j + 1) % 3, (j + 2) % 3);
            let (j1, j2) = ((i + 1) % 3, (i + 2) % 3);
            *rij = (a[i1][j1] * a[i2][j2] - a[i1][j2] * a[i2][j1]) / det;
        }
    }
    Some(r)
}

/// One ring, weighted for relative errors (√w = 1/q): its slice's θi; per row the background
/// columns, √w, ln α and t̄; the background columns' inverse normal matrix; the data with the
/// background projected out.
#[derive(Debug)]
struct Ring {
    ti: f64,
    rows: Vec<([f64; 3], f64, f64, f64)>,
    m: [[f64; 3]; 3],
    py: Vec<f64>,
}

/// The ring of a slice, if its data surround the retro direction.
fn ring(ti: f64, nodes: &[Sample]) -> Option<Ring> {
    let (mut inside, mut outside) = (false, false);
    let mut rows = Vec::new();
    let mut q = Vec::new();
    for s in nodes {
        // The retro angle is at least |θr − θi|: most nodes are out of reach without it.
        if (s.tr - ti).abs() > FIT_RADIUS {
            continue;
        }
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
        let dx = x - ti;
        let sw = 1.0 / s.q;
        let t_bar = 0.5 * (grazing_t(ti) + grazing_t(s.tr));
        rows.push((
            [sw, dx * sw, (dx * dx + y * y) * sw],
            sw,
            alpha.max(1e-9).ln(),
            t_bar,
        ));
        q.push(s.q);
    }
    if !(inside && outside && rows.len() >= 8) {
        return None;
    }
    let mut g = [[0.0; 3]; 3];
    let mut xy = [0.0; 3];
    for ((x, sw, _, _), qi) in rows.iter().zip(&q) {
        for i in 0..3 {
            for j in 0..3 {
                g[i][j] += x[i] * x[j];
            }
            xy[i] += x[i] * qi * sw;
        }
    }
    let m = invert3(g)?;
    let beta: Vec<f64> = (0..3)
        .map(|i| (0..3).map(|j| m[i][j] * xy[j]).sum())
        .collect();
    let py = rows
        .iter()
        .zip(&q)
        .map(|((x, sw, _, _), qi)| qi * sw - (0..3).map(|i| x[i] * beta[i]).sum::<f64>())
        .collect();
    Some(Ring { ti, rows, m, py })
}

/// The fitted lobe and the lobes the data cannot tell from it.
#[derive(Debug)]
pub struct LobeFit {
    /// The lobe the table holds.
    pub lobe: RetroLobe,
    /// Lobes of the search grid whose residual is within [`INDISTINCT`] (noise χ² units) of
    /// the least: the extremes
    /// among them of peak height (at θ = 40°), width, shape and growth, each with the best's
    /// modulation. Their spread at a cell is the part of its uncertainty the rings cannot
    /// decide (what the peak inside the hole does).
    pub alternatives: Vec<RetroLobe>,
    /// The rings it was fitted to, for [`LobeFit::rim_fit`].
    rings: Vec<Ring>,
}

/// Residual difference (in noise χ² units) within which two lobes are taken as
/// indistinguishable by the data: about two standard deviations for one parameter.
pub const INDISTINCT: f64 = 4.0;

/// The extremes of `close` in peak height, width, shape and growth.
fn representatives(close: &[&Candidate]) -> Vec<RetroLobe> {
    let t40 = grazing_t(40.0);
    let keys: [&dyn Fn(&RetroLobe) -> f64; 4] = [
        &|l| l.ln_amplitude + l.grazing * t40,
        &|l| l.width,
        &|l| l.shape,
        &|l| l.grazing,
    ];
    let mut out: Vec<RetroLobe> = Vec::new();
    for key in keys {
        for pick in [
            close
                .iter()
                .min_by(|a, b| key(&a.lobe).total_cmp(&key(&b.lobe))),
            close
                .iter()
                .max_by(|a, b| key(&a.lobe).total_cmp(&key(&b.lobe))),
        ]
        .into_iter()
        .flatten()
        {
            if !out.contains(&pick.lobe) {
                out.push(pick.lobe);
            }
        }
    }
    out
}

/// Fits the lobe to tabulated slices `(θi, nodes)`; `None` when the data show none.
pub fn fit(slices: &[(f64, &[Sample])]) -> Option<LobeFit> {
    let rings: Vec<Ring> = slices
        .par_iter()
        .filter_map(|(ti, n)| ring(*ti, n))
        .collect();
    if rings.is_empty() {
        return None;
    }
    let base: f64 = rings.iter().flat_map(|r| r.py.iter()).map(|v| v * v).sum();
    let n_rows: usize = rings.iter().map(|r| r.rows.len()).sum();
    let slopes: Vec<f64> = (0..N_B)
        .map(|i| B_MAX * i as f64 / (N_B - 1) as f64)
        .collect();
    let rows = Rows::new(&rings, &slopes);
    // Every (shape, width, slope) with its residual, (shape, width) pairs in parallel; the
    // collected order is the grid's, so ties resolve the same way on any number of threads.
    let pairs: Vec<(usize, usize)> = (0..SHAPES.len())
        .flat_map(|s| (0..N_W).map(move |i| (s, i)))
        .collect();
    let all: Vec<Candidate> = pairs
        .par_iter()
        .flat_map_iter(|&(s, i)| fits_for(s, i, &rings, &rows, &slopes, base))
        .collect();
    let res_min = all.iter().map(|c| c.res).fold(f64::INFINITY, f64::min);
    if !res_min.is_finite() {
        return None;
    }
    // Residuals in units of the noise (estimated from the best fit), plus a penalty on how far
    // the peak rises above the lobe's value at the rim of the hole: along a ridge of fits the
    // data cannot tell apart, the lower peak wins. On noiseless data the penalty vanishes.
    let sigma2 = (res_min / n_rows as f64).max(base * 1e-12);
    let best = all
        .iter()
        .min_by(|a, b| a.score(a.res, sigma2).total_cmp(&b.score(b.res, sigma2)))
        .expect("finite candidates exist");
    let needed = base * (2.0 * (2.0 / n_rows as f64).sqrt()).max(0.02);
    if base - best.res < needed {
        return None;
    }
    // "No lobe" is a real outcome: with three rings or more, the lobe is kept only if it
    // predicts the rings it was not fitted to better than their backgrounds alone do.
    if rings.len() >= 3 {
        let base_k: Vec<f64> = rings
            .iter()
            .map(|r| r.py.iter().map(|v| v * v).sum())
            .collect();
        if cross_validated(&all, &base_k, base, sigma2) >= base {
            return None;
        }
    }
    let mut lobe = best.lobe;
    lobe.modulation = modulation::fit(&lobe, &rings, sigma2);
    // Indistinguishable by the data: the residual alone (the peak penalty is a preference
    // among such lobes, not evidence against the taller ones).
    let close: Vec<&Candidate> = all
        .iter()
        .filter(|c| (c.res - res_min) / sigma2 <= INDISTINCT)
        .collect();
    let alternatives = representatives(&close)
        .into_iter()
        .filter(|l| *l != best.lobe)
        .map(|mut l| {
            l.modulation = lobe.modulation;
            l
        })
        .collect();
    Some(LobeFit {
        lobe,
        alternatives,
        rings,
    })
}

/// How well a fitted lobe explains the data closest to the hole, and how far its law is
/// carried past them: what the uncertainty of the completed retro hole is built from
/// (`complete::hemisphere::uncertainty`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimFit {
    /// Root-mean-square relative residual of the fit (lobe and each ring's background) at the
    /// ring nodes within [`RIM_ALPHA`] of retro: noise and misfit together.
    pub rms: f64,
    /// Nodes it was read from.
    pub nodes: usize,
    /// The smallest retro angle of any ring node (degrees): inside it the lobe is extrapolated.
    pub alpha_min: f64,
    /// The largest grazing variable t(θi) of a ring: beyond it the lobe's growth toward grazing
    /// is extrapolated.
    pub t_top: f64,
}

/// Ring nodes within this retro angle (degrees) tell the rim misfit.
pub const RIM_ALPHA: f64 = 6.0;

impl LobeFit {
    /// The misfit of `lobe` (this fit's lobe, capped or not) at the rims of the holes, on the
    /// rings the fit used: per ring, the weighted least-squares residual of the data once the
    /// lobe and the ring's best smooth background are taken out, relative to q.
    pub fn rim_fit(&self, lobe: &RetroLobe) -> Option<RimFit> {
        rim_fit(&self.rings, lobe)
    }
}

/// [`LobeFit::rim_fit`] on `rings`; `None` when no ring node lies within [`RIM_ALPHA`].
fn rim_fit(rings: &[Ring], lobe: &RetroLobe) -> Option<RimFit> {
    let (mut sum, mut nodes) = (0.0, 0usize);
    let mut alpha_min = f64::INFINITY;
    let mut t_top = f64::NEG_INFINITY;
    for r in rings {
        t_top = t_top.max(grazing_t(r.ti));
        // g = √w · L per row, then its part the background cannot take up.
        let g: Vec<f64> = r
            .rows
            .iter()
            .map(|row| {
                let alpha = row.2.exp();
                row.1 * lobe.ln_value_at_mean_t(row.3, alpha).exp()
            })
            .collect();
        let mut xg = [0.0; 3];
        for (row, gi) in r.rows.iter().zip(&g) {
            for (a, x) in xg.iter_mut().zip(row.0) {
                *a += x * gi;
            }
        }
        let c: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| r.m[i][j] * xg[j]).sum())
            .collect();
        for ((row, gi), py) in r.rows.iter().zip(&g).zip(&r.py) {
            let alpha = row.2.exp();
            alpha_min = alpha_min.min(alpha);
            if alpha > RIM_ALPHA {
                continue;
            }
            let g_perp = gi - (0..3).map(|i| row.0[i] * c[i]).sum::<f64>();
            let res = py - g_perp;
            sum += res * res;
            nodes += 1;
        }
    }
    (nodes > 0).then(|| RimFit {
        rms: (sum / nodes as f64).sqrt(),
        nodes,
        alpha_min,
        t_top,
    })
}

/// Slopes per row in the fit's inner loop: N_B padded to a multiple of any SIMD width.
const LANES: usize = 16;

/// Every ring's rows, concatenated, in the layout the fit's inner loop streams.
struct Rows {
    /// Ring k's rows are `start[k]..start[k + 1]`.
    start: Vec<usize>,
    /// Per row: the data with the background projected out, then the background columns.
    x: Vec<[f64; 4]>,
    /// Per row, √w.
    sw: Vec<f64>,
    /// Per row, e^{b·t̄} for every slope b (zero in the padding lanes).
    growth: Vec<[f64; LANES]>,
    /// Per shape, per row, α^s: each width then costs one exponential per row, since
    /// exp(−(α/w)^s) = exp(−α^s · w^−s).
    powed: Vec<Vec<f64>>,
}

impl Rows {
    fn new(rings: &[Ring], slopes: &[f64]) -> Rows {
        // The exponentials (a dozen per row) ring by ring in parallel, then concatenated.
        type Exps = (Vec<[f64; LANES]>, Vec<Vec<f64>>);
        let per_ring: Vec<Exps> = rings
            .par_iter()
            .map(|r| {
                let growth = r
                    .rows
                    .iter()
                    .map(|row| {
                        let mut e = [0.0; LANES];
                        for (e, b) in e.iter_mut().zip(slopes) {
                            *e = (b * row.3).exp();
                        }
                        e
                    })
                    .collect();
                let powed = SHAPES
                    .iter()
                    .map(|&shape| r.rows.iter().map(|row| (shape * row.2).exp()).collect())
                    .collect();
                (growth, powed)
            })
            .collect();
        let mut start = vec![0];
        let (mut x, mut sw, mut growth) = (Vec::new(), Vec::new(), Vec::new());
        let mut powed: Vec<Vec<f64>> = vec![Vec::new(); SHAPES.len()];
        for (r, (g, p)) in rings.iter().zip(per_ring) {
            for (i, row) in r.rows.iter().enumerate() {
                let [c0, c1, c2] = row.0;
                x.push([r.py[i], c0, c1, c2]);
                sw.push(row.1);
            }
            growth.extend(g);
            for (all, ring) in powed.iter_mut().zip(p) {
                all.extend(ring);
            }
            start.push(x.len());
        }
        Rows {
            start,
            x,
            sw,
            growth,
            powed,
        }
    }
}

/// Slopes per pass over the rows in [`slope_sums_generic`].
const CHUNK: usize = 8;
const _: () = assert!(LANES.is_multiple_of(CHUNK));

/// Per slope b, over rows with v = g·e_b: Σ v·py, Σ v², Σ c₀v, Σ c₁v, Σ c₂v. The slopes are
/// the inner loop, fixed-length arrays the compiler keeps in SIMD registers; CHUNK slopes per
/// pass over the rows, because all LANES at once need 5 × 4 accumulators of four lanes, more
/// than the 16 AVX2 registers, and spill to memory on every row. Each sum runs over the rows
/// in order, so the result is the same on every run and machine, whatever the chunking.
#[inline(always)]
fn slope_sums_generic(g: &[f64], x: &[[f64; 4]], growth: &[[f64; LANES]]) -> [[f64; LANES]; 5] {
    let mut out = [[0.0f64; LANES]; 5];
    for first in (0..LANES).step_by(CHUNK) {
        let mut acc = [[0.0f64; CHUNK]; 5];
        for ((&gi, xi), e) in g.iter().zip(x).zip(growth) {
            let e = &e[first..first + CHUNK];
            for b in 0..CHUNK {
                let v = gi * e[b];
                acc[0][b] += v * xi[0];
                acc[1][b] += v * v;
                acc[2][b] += v * xi[1];
                acc[3][b] += v * xi[2];
                acc[4][b] += v * xi[3];
            }
        }
        for (o, a) in out.iter_mut().zip(&acc) {
            o[first..first + CHUNK].copy_from_slice(a);
        }
    }
    out
}

/// [`slope_sums_generic`] compiled for AVX2: twice the lanes per instruction, the same
/// operations in the same order (Rust never fuses a multiply and an add on its own), so the
/// same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn slope_sums_avx2(g: &[f64], x: &[[f64; 4]], growth: &[[f64; LANES]]) -> [[f64; LANES]; 5] {
    slope_sums_generic(g, x, growth)
}

fn slope_sums(g: &[f64], x: &[[f64; 4]], growth: &[[f64; LANES]]) -> [[f64; LANES]; 5] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU was just found to support AVX2.
        return unsafe { slope_sums_avx2(g, x, growth) };
    }
    slope_sums_generic(g, x, growth)
}

/// Every (residual, lobe) for shape `SHAPES[s]` and the `i`-th width, over the grid of slopes.
fn fits_for(
    s: usize,
    i: usize,
    rings: &[Ring],
    rows: &Rows,
    slopes: &[f64],
    base: f64,
) -> Vec<Candidate> {
    let shape = SHAPES[s];
    let w = W_MIN * (W_MAX / W_MIN).powf(i as f64 / (N_W - 1) as f64);
    let w_s = w.powf(-shape);
    // g = √w · exp(−α^s · w^−s), the exponentials in one vectorised call.
    let arg: Vec<f64> = rows.powed[s].iter().map(|a_s| -a_s * w_s).collect();
    let mut g = vec![0.0; arg.len()];
    vexp::exp_into(&arg, &mut g);
    for (g, sw) in g.iter_mut().zip(&rows.sw) {
        *g *= sw;
    }
    let (mut sgy, mut sgg) = ([0.0f64; LANES], [0.0f64; LANES]);
    // Per slope, per ring: its share of both sums (for the cross-validation over rings).
    let mut per_ring: Vec<Vec<[f64; 2]>> = vec![Vec::with_capacity(rings.len()); slopes.len()];
    for (k, r) in rings.iter().enumerate() {
        let span = rows.start[k]..rows.start[k + 1];
        let sums = slope_sums(&g[span.clone()], &rows.x[span.clone()], &rows.growth[span]);
        for b in 0..slopes.len() {
            let xg = [sums[2][b], sums[3][b], sums[4][b]];
            let proj: f64 = (0..3)
                .map(|a| (0..3).map(|c| xg[a] * r.m[a][c] * xg[c]).sum::<f64>())
                .sum();
            let gg = (sums[1][b] - proj).max(0.0);
            sgy[b] += sums[0][b];
            sgg[b] += gg;
            per_ring[b].push([sums[0][b], gg]);
        }
    }
    let penalty = PEAK_PENALTY * (HOLE / w).powf(shape);
    let mut fits = Vec::with_capacity(slopes.len());
    for ((b, &slope), per_ring) in slopes.iter().enumerate().zip(per_ring) {
        let (sgy, sgg) = (sgy[b], sgg[b]);
        if sgg <= 0.0 || sgy <= 0.0 {
            continue;
        }
        fits.push(Candidate {
            res: base - sgy * sgy / sgg,
            penalty,
            sums: [sgy, sgg],
            per_ring,
            lobe: RetroLobe {
                shape,
                width: w,
                ln_amplitude: (sgy / sgg).ln(),
                grazing: slope,
                modulation: Modulation::NONE,
            },
        });
    }
    fits
}

/// One lobe of the search grid and what it leaves of the data.
struct Candidate {
    /// Total weighted residual.
    res: f64,
    /// The peak-height penalty of its (shape, width): computed once, read per ring in the
    /// cross-validation.
    penalty: f64,
    /// Σ g·py and Σ g⊥² over every ring.
    sums: [f64; 2],
    /// The same per ring.
    per_ring: Vec<[f64; 2]>,
    lobe: RetroLobe,
}

impl Candidate {
    /// The selection score: residual in noise units plus the peak-height penalty.
    fn score(&self, res: f64, sigma2: f64) -> f64 {
        res / sigma2 + self.penalty
    }
}

/// Leave-one-ring-out cross-validation of the lobe against no lobe: each ring is predicted by
/// the lobe chosen (shape, width, growth and amplitude) on the other rings alone, its residual
/// summed over the rings. No lobe predicts each ring by its background alone, whose residual
/// is the ring's own `base`. Returns the lobe's summed predictive residual.
fn cross_validated(all: &[Candidate], base_k: &[f64], base: f64, sigma2: f64) -> f64 {
    let mut total = 0.0;
    for (k, &bk) in base_k.iter().enumerate() {
        let mut best: Option<(f64, f64, usize)> = None;
        for (c, cand) in all.iter().enumerate() {
            let [ry, rg] = cand.per_ring[k];
            let (sy, sg) = (cand.sums[0] - ry, cand.sums[1] - rg);
            if sy <= 0.0 || sg <= 0.0 {
                continue;
            }
            let score = cand.score((base - bk) - sy * sy / sg, sigma2);
            if best.is_none_or(|b| score < b.0) {
                best = Some((score, sy / sg, c));
            }
        }
        total += match best {
            Some((_, a, c)) => {
                let [ry, rg] = all[c].per_ring[k];
                (bk - 2.0 * a * ry + a * a * rg).max(0.0)
            }
            None => bk,
        };
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slices θi = 0, 10 … 80 of a paper-like plan (the retro cone left out), values from `q`.
    pub(super) fn sample_slices(q: impl Fn(f64, f64, f64) -> f64) -> Vec<(f64, Vec<Sample>)> {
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

    fn fit_of(q: impl Fn(f64, f64, f64) -> f64) -> Option<RetroLobe> {
        let s = sample_slices(q);
        let refs: Vec<(f64, &[Sample])> = s.iter().map(|(t, v)| (*t, v.as_slice())).collect();
        fit(&refs).map(|f| f.lobe)
    }

    #[test]
    fn recovers_gaussian_and_cusp_lobes() {
        let gauss = |ti: f64, phr: f64, tr: f64| {
            0.1 + 0.5 * (-(retro_angle(ti, phr, tr) / 3.0).powi(2)).exp()
        };
        let l = fit_of(gauss).expect("a lobe");
        assert_eq!(l.shape, 2.0);
        for ti in [30.0, 50.0, 70.0] {
            assert!((l.peak(ti) / 0.5 - 1.0).abs() < 0.15, "θi {ti}: {l:?}");
        }
        let cusp = |ti: f64, phr: f64, tr: f64| 0.1 + 0.5 * (-retro_angle(ti, phr, tr) / 2.0).exp();
        let l = fit_of(cusp).expect("a lobe");
        assert_eq!(l.shape, 1.0, "{l:?}");
        assert!((l.peak(40.0) / 0.5 - 1.0).abs() < 0.15, "{l:?}");
    }

    #[test]
    fn no_lobe_no_fit() {
        assert!(fit_of(|_, _, tr| 0.05 + 0.01 * tr / 90.0).is_none());
    }

    #[test]
    fn power_agrees_with_powf() {
        for s in SHAPES.into_iter().chain([1.1, 3.0]) {
            for u in [0.0, 1e-6, 0.3, 1.0, 2.7, 40.0] {
                let (a, b) = (power(u, s), u.powf(s));
                assert!(
                    (a - b).abs() <= 4.0 * f64::EPSILON * b,
                    "{u}^{s}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn capping_reads_only_samples_it_can_exceed() {
        let brute = |l: RetroLobe, samples: &[Sample]| {
            let over = samples
                .iter()
                .filter(|s| s.q > 0.0)
                .map(|s| l.value(s.ti, s.phr, s.tr) / s.q)
                .fold(0.0, f64::max);
            if over > 1.0 {
                l.ln_amplitude - over.ln()
            } else {
                l.ln_amplitude
            }
        };
        let samples: Vec<Sample> =
            sample_slices(|ti, phr, tr| 0.01 + 0.001 * (ti + tr) / 90.0 + 1e-4 * (phr / 180.0))
                .into_iter()
                .flat_map(|(_, v)| v)
                .collect();
        for (ln_a, b, w, s) in [
            (-6.0, 0.0, 2.0, 2.0),
            (-3.0, 1.0, 3.0, 1.0),
            (0.0, 1.5, 8.0, 1.75),
            (-4.5, -0.5, 5.0, 1.25),
            (-12.0, 1.0, 2.0, 1.5),
        ] {
            let l = RetroLobe {
                shape: s,
                width: w,
                ln_amplitude: ln_a,
                grazing: b,
                modulation: Modulation::NONE,
            };
            assert_eq!(l.capped(&samples).ln_amplitude, brute(l, &samples), "{l:?}");
        }
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_slope_sums_give_the_same_bits() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let n = 37;
        let g: Vec<f64> = (0..n).map(|i| 0.3 + 0.01 * i as f64).collect();
        let x: Vec<[f64; 4]> = (0..n)
            .map(|i| {
                [
                    i as f64 * 0.1,
                    1.0 / (1.0 + i as f64),
                    -0.5,
                    0.25 * i as f64,
                ]
            })
            .collect();
        let e: Vec<[f64; LANES]> = (0..n)
            .map(|i| std::array::from_fn(|b| (0.01 * (i * b) as f64).exp()))
            .collect();
        let a = slope_sums_generic(&g, &x, &e);
        // SAFETY: AVX2 was just detected.
        let b = unsafe { slope_sums_avx2(&g, &x, &e) };
        assert!(a
            .iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(u, v)| u.to_bits() == v.to_bits()));
    }

    #[test]
    fn reciprocal() {
        let l = RetroLobe {
            shape: 1.5,
            width: 2.0,
            ln_amplitude: -1.0,
            grazing: 1.0,
            modulation: Modulation::NONE,
        };
        for (a, p, b) in [(10.0, 3.0, 12.0), (80.0, 0.0, 85.0), (88.0, 1.0, 87.0)] {
            assert!(
                (l.value(a, p, b) - l.value(b, p, a)).abs() < 1e-15 * l.value(a, p, b).max(1.0)
            );
        }
    }
}
