//! How the retro lobe's width and strength change with incidence, estimated per ring and
//! regularised across θi.
//!
//! The joint fit ([`super::fit`]) finds one law for the material: shape s, width w, amplitude
//! A and growth toward grazing b. Real surfaces need not follow it: a bead's retroreflection
//! narrows or widens and strengthens or weakens with incidence by laws of its own. So each
//! ring (the nodes around one slice's hole) is fitted again with the shape and growth held and
//! two factors free: a width factor f (w → w·f) and a gain g (A → A·g), by weighted least
//! squares with the ring's smooth background projected out as in the joint fit. Each ring's
//! choice minimises
//!
//!   residual / σ² + (ln f / τ_w)² + (ln g / τ_g)² + the joint fit's peak-height penalty
//!
//! (σ² the joint fit's noise unit, τ_w = 0.25, τ_g = 0.5): a ring that sees its lobe clearly follows its data, one
//! that cannot tell width from strength (it sees the lobe at one rim distance) stays near the
//! joint law. The per-ring (ln f, ln g) are then smoothed across θi (weights ¼, ½, ¼ between
//! neighbours in t) and stored as knots in the grazing variable t = −ln(cos θ + 0.01); between
//! knots they are linear in t̄ = (t(θi) + t(θr))/2; before the first they are held, past the
//! last the width is held and the gain is held or continues with its slope over the last
//! knots when it falls there, whichever predicts the top rings left out (never rising past the
//! data: see `slope_predicts_the_top`, `top_slope`).
//! Being a function of t̄ and α only, the modulated lobe stays exactly reciprocal.
//!
//! The modulation is kept only if it predicts the rings better than the joint law when each
//! ring's factors are interpolated from the other rings (leave one ring out); on the tuning
//! surfaces of a paper plan it mostly is not (docs/method.md).
//!
//! Limits: f is searched over e^±0.75 (0.47…2.1) and g over 0.1…10 (a ring may all but lose
//! its lobe, which is how "no lobe at this incidence" shows); the growth past the last ring is
//! the joint fit's b, tempered (never raised) by the gains' fall over the last rings: an
//! extrapolation all the same, whose doubt the uncertainty states (`GROWTH`).

use super::{grazing_t, power, RetroLobe, Ring, HOLE, PEAK_PENALTY};

/// Knots kept at most (rings are merged by t beyond it).
pub const MAX_KNOTS: usize = 24;
/// Width factors tried, log-spaced over e^±(3 τ_w).
const N_FACTORS: usize = 17;
/// Prior scale of ln f and ln g.
const TAU_WIDTH: f64 = 0.25;
const TAU_GAIN: f64 = 0.5;
/// Span in t̄ of the last knots whose slope the gain continues with past them. Chosen on the
/// tuning zoo when the slope was continued unconditionally: 0.5 let two noisy knots decide
/// (marking-cusp's RL 30 m on the paper plan, median of five draws, 3.5 → 11.8 %); 1.0 and 1.5
/// left every tuning row as it was.
const TOP_SPAN: f64 = 1.0;
/// The top rings left out to decide whether the gain's slope is continued: those within this
/// span in t of the topmost.
const TOP_HOLDOUT: f64 = 0.25;
/// Bounds of ln g.
const LN_GAIN_MAX: f64 = std::f64::consts::LN_10;

/// Per-incidence factors of the lobe's width and gain, as knots in t̄.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Modulation {
    n: usize,
    t: [f64; MAX_KNOTS],
    ln_width: [f64; MAX_KNOTS],
    ln_gain: [f64; MAX_KNOTS],
    /// d ln g / dt̄ past the last knot (≤ 0, see `top_slope`).
    top_slope: f64,
}

impl Modulation {
    /// No modulation: the joint law everywhere.
    pub const NONE: Modulation = Modulation {
        n: 0,
        t: [0.0; MAX_KNOTS],
        ln_width: [0.0; MAX_KNOTS],
        ln_gain: [0.0; MAX_KNOTS],
        top_slope: 0.0,
    };

    /// (ln f, ln g) at mean grazing variable `t_bar`.
    #[inline]
    pub fn at(&self, t_bar: f64) -> (f64, f64) {
        let n = self.n;
        if n == 0 {
            return (0.0, 0.0);
        }
        let t = &self.t[..n];
        if t_bar <= t[0] {
            return (self.ln_width[0], self.ln_gain[0]);
        }
        if t_bar >= t[n - 1] {
            let past = t_bar - t[n - 1];
            return (
                self.ln_width[n - 1],
                self.ln_gain[n - 1] + self.top_slope * past,
            );
        }
        let b = t.partition_point(|&v| v <= t_bar).clamp(1, n - 1);
        let a = b - 1;
        let w = (t_bar - t[a]) / (t[b] - t[a]);
        (
            self.ln_width[a] + w * (self.ln_width[b] - self.ln_width[a]),
            self.ln_gain[a] + w * (self.ln_gain[b] - self.ln_gain[a]),
        )
    }

    /// The largest ln f and ln g anywhere (at least 0): bounds for the lobe's reach and peak.
    pub fn max_factors(&self) -> (f64, f64) {
        let n = self.n;
        (
            self.ln_width[..n].iter().fold(0.0, |a: f64, &b| a.max(b)),
            // Past the last knot the gain only falls (`top_slope` ≤ 0): the knots bound it.
            self.ln_gain[..n].iter().fold(0.0, |a: f64, &b| a.max(b)),
        )
    }

    /// The smallest ln g anywhere up to θ = 90° (at most 0).
    pub fn min_gain(&self) -> f64 {
        let n = self.n;
        if n == 0 {
            return 0.0;
        }
        let top = self.ln_gain[n - 1] + self.top_slope * (grazing_t(90.0) - self.t[n - 1]).max(0.0);
        self.ln_gain[..n]
            .iter()
            .fold(top.min(0.0), |a, &b| a.min(b))
    }

    /// The knots: (t, ln f, ln g).
    pub fn knots(&self) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
        (0..self.n).map(|i| (self.t[i], self.ln_width[i], self.ln_gain[i]))
    }
}

/// Ring `r`'s weighted residual with the lobe's width scaled by e^`ln_f`, its gain free
/// (`None`: the best gain, returned with the residual) or given as `ln_g`, its background
/// projected out.
fn ring_residual(lobe: &RetroLobe, r: &Ring, ln_f: f64, ln_g: Option<f64>) -> (f64, f64) {
    let base: f64 = r.py.iter().map(|v| v * v).sum();
    let w = lobe.width * ln_f.exp();
    let (mut sgy, mut gg) = (0.0, 0.0);
    let mut xg = [0.0; 3];
    for (row, py) in r.rows.iter().zip(&r.py) {
        let alpha = row.2.exp();
        let g = row.1 * (lobe.grazing * row.3 - power(alpha / w, lobe.shape)).exp();
        sgy += g * py;
        gg += g * g;
        for (a, x) in xg.iter_mut().zip(row.0) {
            *a += x * g;
        }
    }
    let proj: f64 = (0..3)
        .map(|a| (0..3).map(|c| xg[a] * r.m[a][c] * xg[c]).sum::<f64>())
        .sum();
    let sgg = gg - proj;
    if !(sgy > 0.0 && sgg > 0.0) {
        return (base, -LN_GAIN_MAX);
    }
    let ln_g = ln_g
        .unwrap_or_else(|| ((sgy / sgg).ln() - lobe.ln_amplitude).clamp(-LN_GAIN_MAX, LN_GAIN_MAX));
    let a = (lobe.ln_amplitude + ln_g).exp();
    ((base - 2.0 * a * sgy + a * a * sgg).max(0.0), ln_g)
}

/// One ring's penalised best (ln f, ln g), and the ring's t.
fn ring_factors(lobe: &RetroLobe, r: &Ring, sigma2: f64) -> Option<(f64, f64, f64)> {
    let nearest = r
        .rows
        .iter()
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .map(|row| row.3)?;
    let mut best: Option<(f64, f64, f64)> = None;
    for i in 0..N_FACTORS {
        let ln_f = TAU_WIDTH * 3.0 * (2.0 * i as f64 / (N_FACTORS - 1) as f64 - 1.0);
        let (res, ln_g) = ring_residual(lobe, r, ln_f, None);
        // The joint fit's peak-height penalty too: a ring that sees its lobe at one rim
        // distance cannot tell a narrow tall lobe from a wide low one, and the lower wins.
        let peak = PEAK_PENALTY * power(HOLE / (lobe.width * ln_f.exp()), lobe.shape);
        let score = res / sigma2 + (ln_f / TAU_WIDTH).powi(2) + (ln_g / TAU_GAIN).powi(2) + peak;
        if best.is_none_or(|b| score < b.0) {
            best = Some((score, ln_f, ln_g));
        }
    }
    best.map(|(_, f, g)| (nearest, f, g))
}

/// Linear interpolation in t of the per-ring factors `per` (sorted by t) at `t`, leaving out
/// entry `skip`; held beyond the ends.
fn interpolate_without(per: &[(f64, f64, f64)], skip: usize, t: f64) -> (f64, f64) {
    let below = (0..per.len()).rev().find(|&i| i != skip && per[i].0 <= t);
    let above = (0..per.len()).find(|&i| i != skip && per[i].0 > t);
    match (below, above) {
        (Some(a), Some(b)) => {
            let w = (t - per[a].0) / (per[b].0 - per[a].0);
            (
                per[a].1 + w * (per[b].1 - per[a].1),
                per[a].2 + w * (per[b].2 - per[a].2),
            )
        }
        (Some(a), None) | (None, Some(a)) => (per[a].1, per[a].2),
        (None, None) => (0.0, 0.0),
    }
}

/// The modulation of `lobe` that the rings support (see the module's comment), or none when
/// it does not predict the rings better than the joint law: each ring is predicted with the
/// factors interpolated from the other rings (leave one ring out), and the summed residual
/// must beat the joint law's on the same rings.
pub(super) fn fit(lobe: &RetroLobe, rings: &[Ring], sigma2: f64) -> Modulation {
    let mut per: Vec<(f64, f64, f64, usize)> = rings
        .iter()
        .enumerate()
        .filter_map(|(k, r)| ring_factors(lobe, r, sigma2).map(|(t, f, g)| (t, f, g, k)))
        .collect();
    if per.len() < 3 {
        return Modulation::NONE;
    }
    per.sort_by(|a, b| a.0.total_cmp(&b.0));
    let factors: Vec<(f64, f64, f64)> = per.iter().map(|p| (p.0, p.1, p.2)).collect();
    let (mut joint, mut modulated) = (0.0, 0.0);
    for (i, p) in per.iter().enumerate() {
        let r = &rings[p.3];
        joint += ring_residual(lobe, r, 0.0, Some(0.0)).0;
        let (f, g) = interpolate_without(&factors, i, p.0);
        modulated += ring_residual(lobe, r, f, Some(g)).0;
    }
    if modulated >= joint {
        return Modulation::NONE;
    }
    // Rings at (nearly) one t are one knot: bins of equal span in t, at most MAX_KNOTS.
    let (t0, t1) = (factors[0].0, factors[factors.len() - 1].0);
    let span = ((t1 - t0) / (MAX_KNOTS - 1) as f64).max(0.02);
    let mut bins = [(0.0, 0.0, 0.0, 0.0); MAX_KNOTS];
    for (t, f, g) in factors {
        let b = (((t - t0) / span).round() as usize).min(MAX_KNOTS - 1);
        bins[b].0 += t;
        bins[b].1 += f;
        bins[b].2 += g;
        bins[b].3 += 1.0;
    }
    let mean: Vec<(f64, f64, f64)> = bins
        .iter()
        .filter(|k| k.3 > 0.0)
        .map(|k| (k.0 / k.3, k.1 / k.3, k.2 / k.3))
        .collect();
    let n = mean.len();
    let mut m = Modulation::NONE;
    m.n = n;
    for i in 0..n {
        let (lo, hi) = (i.saturating_sub(1), (i + 1).min(n - 1));
        m.t[i] = mean[i].0;
        m.ln_width[i] = 0.25 * mean[lo].1 + 0.5 * mean[i].1 + 0.25 * mean[hi].1;
        m.ln_gain[i] = 0.25 * mean[lo].2 + 0.5 * mean[i].2 + 0.25 * mean[hi].2;
    }
    if slope_predicts_the_top(lobe, rings, &per) {
        m.top_slope = top_slope(&m, lobe.grazing);
    }
    m
}

/// Whether continuing the gain's slope past the last rings predicts them better than holding
/// it: the rings within [`TOP_HOLDOUT`] in t of the topmost are left out, and each rule,
/// applied to the per-ring factors `per` (sorted by t) of the rings below them, predicts
/// their gain (the width held at the last one's); the summed residuals of the left-out rings
/// decide. This is the choice "hold or continue" made on the data, as the issue asks of the
/// extension beyond the last measured θi; with fewer than two rings below, the gain is held.
fn slope_predicts_the_top(
    lobe: &RetroLobe,
    rings: &[Ring],
    per: &[(f64, f64, f64, usize)],
) -> bool {
    let top = per[per.len() - 1].0;
    let split = per.partition_point(|p| p.0 < top - TOP_HOLDOUT);
    if split < 2 {
        return false;
    }
    let below: Vec<(f64, f64)> = per[..split].iter().map(|p| (p.0, p.2)).collect();
    let (t_last, f_last, g_last) = (per[split - 1].0, per[split - 1].1, per[split - 1].2);
    let slope = gain_slope(&below, lobe.grazing);
    if slope == 0.0 {
        return false;
    }
    let (mut held, mut continued) = (0.0, 0.0);
    for p in &per[split..] {
        let r = &rings[p.3];
        held += ring_residual(lobe, r, f_last, Some(g_last)).0;
        let g = g_last + slope * (p.0 - t_last);
        continued += ring_residual(lobe, r, f_last, Some(g)).0;
    }
    continued < held
}

/// How the gain goes on past the last knot: its least-squares slope in t̄ over the knots
/// within [`TOP_SPAN`] of the last (two at least), bounded to [−b, 0], b the joint law's
/// growth. The joint b is one growth for every θi; where the gains fall toward the last rings
/// the lobe grows more slowly there than b says, and continuing b alone past them (to RL 30
/// m at θi = 88.76°, a long way in t̄ past rings that end at 80°) would carry the overstated
/// growth the whole way. A rising gain is held, not continued: past the data nothing bounds
/// it, and the lobe then grows by b alone. Used only where [`slope_predicts_the_top`] says so.
fn top_slope(m: &Modulation, b: f64) -> f64 {
    let knots: Vec<(f64, f64)> = (0..m.n).map(|i| (m.t[i], m.ln_gain[i])).collect();
    gain_slope(&knots, b)
}

/// The least-squares slope of (t, ln g) over the points within [`TOP_SPAN`] in t of the last
/// (two at least), bounded to [−b, 0]; 0 with fewer than two points.
fn gain_slope(points: &[(f64, f64)], b: f64) -> f64 {
    let n = points.len();
    if n < 2 {
        return 0.0;
    }
    let last = points[n - 1].0;
    let from = (0..n - 1)
        .rev()
        .take_while(|&i| i == n - 2 || last - points[i].0 <= TOP_SPAN)
        .last()
        .unwrap_or(n - 2);
    let near = &points[from..];
    let count = near.len() as f64;
    let mt = near.iter().map(|p| p.0).sum::<f64>() / count;
    let mg = near.iter().map(|p| p.1).sum::<f64>() / count;
    let (sxy, sxx) = near.iter().fold((0.0, 0.0), |(a, c), &(t, g)| {
        (a + (t - mt) * (g - mg), c + (t - mt) * (t - mt))
    });
    if sxx <= 0.0 {
        return 0.0;
    }
    (sxy / sxx).clamp(-b.max(0.0), 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interp::lobe::grazing_t as t_of;

    #[test]
    fn knots_interpolate_linearly_and_hold_at_the_ends() {
        let mut m = Modulation::NONE;
        m.n = 2;
        m.t[..2].copy_from_slice(&[t_of(20.0), t_of(60.0)]);
        m.ln_width[..2].copy_from_slice(&[0.0, 0.4]);
        m.ln_gain[..2].copy_from_slice(&[-0.2, 0.2]);
        assert_eq!(m.at(t_of(0.0)), (0.0, -0.2));
        assert_eq!(m.at(t_of(89.0)), (0.4, 0.2));
        let mid = 0.5 * (t_of(20.0) + t_of(60.0));
        let (f, g) = m.at(mid);
        assert!((f - 0.2).abs() < 1e-12 && g.abs() < 1e-12);
        assert_eq!(m.max_factors(), (0.4, 0.2));
        assert_eq!(Modulation::NONE.at(1.0), (0.0, 0.0));
    }

    #[test]
    fn past_the_last_knot_a_falling_gain_goes_on_falling_and_a_rising_one_is_held() {
        let knots = |gains: [f64; 4]| {
            let mut m = Modulation::NONE;
            m.n = 4;
            m.t[..4].copy_from_slice(&[0.4, 0.8, 1.2, 1.6]);
            m.ln_gain[..4].copy_from_slice(&gains);
            m
        };
        // Falling by 0.5 per unit t over the last span: continued.
        let mut m = knots([0.6, 0.4, 0.2, 0.0]);
        m.top_slope = top_slope(&m, 1.5);
        assert!((m.top_slope + 0.5).abs() < 1e-12, "{}", m.top_slope);
        let (_, g) = m.at(2.6);
        assert!((g + 0.5).abs() < 1e-12, "{g}");
        assert!((m.min_gain() - (-0.5 * (t_of(90.0) - 1.6))).abs() < 1e-12);
        // Never faster than the joint growth b: the lobe does not shrink past the data.
        m.top_slope = top_slope(&m, 0.3);
        assert_eq!(m.top_slope, -0.3);
        // Rising: held at the last knot's.
        let mut m = knots([0.0, 0.2, 0.4, 0.6]);
        m.top_slope = top_slope(&m, 1.5);
        assert_eq!(m.top_slope, 0.0);
        assert_eq!(m.at(3.0), (0.0, 0.6));
        assert_eq!(m.max_factors(), (0.0, 0.6));
    }

    /// Rings of a paper-like plan around `lobe` (width 3°) whose gain over the joint law is
    /// `gain(t̄)`, on a flat background.
    fn rings_of(lobe: &RetroLobe, gain: impl Fn(f64) -> f64) -> Vec<Ring> {
        let q = |ti: f64, phr: f64, tr: f64| {
            let t_bar = 0.5 * (t_of(ti) + t_of(tr));
            0.1 + lobe.value(ti, phr, tr) * gain(t_bar).exp()
        };
        super::super::tests::sample_slices(q)
            .into_iter()
            .filter_map(|(ti, nodes)| super::super::ring(ti, &nodes))
            .collect()
    }

    #[test]
    fn the_gain_is_continued_past_the_top_only_where_that_predicts_the_top_rings() {
        let lobe = RetroLobe {
            shape: 2.0,
            width: 3.0,
            ln_amplitude: (0.5f64).ln(),
            grazing: 1.0,
            modulation: Modulation::NONE,
        };
        let decide = |gain: &dyn Fn(f64) -> f64| {
            let rings = rings_of(&lobe, gain);
            let mut per: Vec<(f64, f64, f64, usize)> = rings
                .iter()
                .enumerate()
                .filter_map(|(k, r)| ring_factors(&lobe, r, 1e-6).map(|(t, f, g)| (t, f, g, k)))
                .collect();
            per.sort_by(|a, b| a.0.total_cmp(&b.0));
            assert!(per.len() >= 5, "{} rings", per.len());
            slope_predicts_the_top(&lobe, &rings, &per)
        };
        // The gain falls steadily over the upper rings: continuing it predicts the top.
        assert!(decide(&|t: f64| -0.8 * (t - 0.3).max(0.0)));
        // It rises there: nothing is continued (the slope is bounded to ≤ 0).
        assert!(!decide(&|t: f64| 0.8 * (t - 0.3).max(0.0)));
        // It falls in the middle and levels off at the top: held.
        assert!(!decide(&|t: f64| -0.8 * (t.min(0.6) - 0.3).max(0.0)));
    }
}
