//! Readings of other instruments (RL 30 m, Qd, q at a geometry; [`crate::readings`]) fused into
//! a completed table as measured values of the surface, with their uncertainty (issue 30).
//!
//! Method. For each reading, in the order given:
//! 1. The table's value at the reading's geometry is read as the instrument reads the surface:
//!    averaged over its aperture (`readings::aperture_points`, by the table's trilinear
//!    lookup), or for Qd integrated as `road::qd` does. Its u, u_t, is read the same way (for
//!    Qd as `road::Indicators::uncertainty_of` does).
//! 2. The two are combined as two measurements of one ln value: the table moves by
//!    δ = κ·r, r = ln(reading / table), κ = u_t² / (u_t² + u_r²) (the Kalman gain, u_r the
//!    reading's relative u), and its u at the geometry becomes u_post = (u_t⁻² + u_r⁻²)^−½.
//!    When |r| exceeds [`CONFLICT`] combined standard uncertainties the reading contradicts the
//!    gonio data: it is still fused by weight, and a warning names both numbers.
//! 3. How the table moves:
//!    - **The lobe's gain toward grazing** when the retro lobe carries the value (at least
//!      [`LOBE_SHARE`] of it) and the reading lies past the measured lobe in the mean grazing
//!      variable t̄ (by at least [`MIN_SPAN`]): the lobe L is multiplied by e^{G·ρ(t̄)·η(α)},
//!      ρ rising smoothly (a smoothstep) from 0 at the largest t̄ of any measured node within
//!      the lobe's fit radius to 1 at the reading's t̄, and held at 1 beyond (to θi = 90°); η
//!      is 1 within the reading's reach in retro angle α (its α, its aperture and one table
//!      step) and falls to 0 one step further (`Spread`: past it one reading cannot tell the
//!      lobe's gain from a peak narrower than the retro hole). The lobe's shape and width are
//!      kept; G is solved so that the aperture-averaged table equals the target e^δ·before.
//!      Being a function of t̄ and the retro angle, the change is reciprocal, zero wherever the
//!      lobe was measured and past the reading's reach, and smooth: no spike at the reading.
//!    - **A local correction of ln q** otherwise (no lobe, a lobe too small there, or a
//!      reading inside the measured range): ln q += δ'·K, with K a reciprocal smooth bump —
//!      for a point 1 within the aperture plus one grid step, falling by a smoothstep to 0 at
//!      [`POINT_RADIUS`] from the reading (or its reciprocal geometry); for Qd a band
//!      K = 1 − (1 − w(θi))(1 − w(θr)), w = 1 within [`QD_CORE`] of θr = 87.71° and 0 beyond
//!      [`QD_BAND`], so every cell Qd reads moves alike. δ' is solved like G.
//! 4. The cells' u: where the change reaches with weight m, u² is never below (m·u_post)² and
//!    otherwise falls — for the local correction (m = K) by m²(u_t² − u_post²); for the lobe
//!    (m = η·ρ_u, ρ_u the ramp reaching 1 at the least t̄ of the nodes the reading's lookups
//!    read, since the reading decides their value together) by the factor
//!    1 − m²(1 − u_post²/u_t²). At the reading u = u_post, far from it u is unchanged.
//!    Where η < 1 the lobe's gain over the whole lobe (η = 1) fits the gonio data and the
//!    reading as well as the table does: with d the ln ratio of the two, u² gains d²/3 (the
//!    truth anywhere between: a rectangular spread).
//!
//! A reading beyond [`CONFLICT`] combined u widens the table's u_t to √(r² − u_r²) first
//! (the contradiction shows the table's error is at least that): the reading then decides,
//! and the warning says so.
//!
//! Limits: one reading fixes one number. The lobe's width toward grazing is not separately
//! fitted (a second reading at another observation angle would be needed to tell width from
//! gain; past the reading's reach the table keeps its lobe and widens its u instead; with
//! several readings each is fused in turn and a later one can pull an earlier one off: the
//! report gives every reading's final residual). A Qd correction rescales a band of the
//! table that includes measured nodes (at θr = 88, 89): what the reading says is that the
//! gonio's grazing observation reads off, which is a calibration matter the warning names.

use crate::angles::retro_angle;
use crate::complete::warning::{Unreached, Warning};
use crate::interp::lobe::{grazing_t, RetroLobe};
use crate::readings::{aperture_points, Kind, Reading};
use crate::road;
use crate::table::BrdfTable;

/// Combined standard uncertainties beyond which a reading contradicts the gonio data.
pub const CONFLICT: f64 = 3.0;
/// Least share of the table's value the lobe must carry at the reading for its gain to be
/// fitted; below it the local correction is used.
pub const LOBE_SHARE: f64 = 0.5;
/// Least span in t̄ between the measured lobe and the reading for the gain ramp.
pub const MIN_SPAN: f64 = 0.05;
/// Radius (degrees) of the local correction around a point reading.
pub const POINT_RADIUS: f64 = 6.0;
/// Qd's band: full weight within this of θr = 87.71° (covers the 87° and 88° rows of a 1°
/// grid, which Qd's lookups read)…
pub const QD_CORE: f64 = 1.5;
/// … and none beyond this.
pub const QD_BAND: f64 = 6.0;

/// How a reading was fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mechanism {
    /// The lobe's gain toward grazing.
    LobeGain,
    /// A local, smooth correction of ln q.
    Local,
}

impl Mechanism {
    /// Words for the report.
    pub fn describe(&self) -> &'static str {
        match self {
            Mechanism::LobeGain => "retro lobe's gain toward grazing",
            Mechanism::Local => "local correction of ln q",
        }
    }
}

/// A reading and what fusing it did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The reading.
    pub reading: Reading,
    /// The table's value at its geometry before (the reading's unit).
    pub before: f64,
    /// The table's relative u there before.
    pub u_before: f64,
    /// The table's value after all readings were fused.
    pub after: f64,
    /// The table's u there after.
    pub u_after: f64,
    /// ln(reading / before) in units of the combined u √(u_t² + u_r²).
    pub z_before: f64,
    /// ln(reading / after) in units of the reading's u.
    pub z_after: f64,
    /// How it was fused.
    pub mechanism: Mechanism,
}

/// 3x² − 2x³ of x held to [0, 1]: 0 below, 1 above, smooth between.
pub(super) fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The table's value (the reading's unit) and relative u at the reading's geometry, as the
/// instrument reads the surface (aperture-averaged; Qd integrated).
pub fn value_at(table: &BrdfTable, u: &BrdfTable, r: &Reading) -> (f64, f64) {
    read(table, u, r)
}

fn read(table: &BrdfTable, u: &BrdfTable, r: &Reading) -> (f64, f64) {
    match r.kind {
        Kind::Qd => {
            let q = |a, b, c| table.lookup(a, b, c);
            let shifted =
                |s: f64| move |a, b, c| table.lookup(a, b, c) * (s * u.lookup(a, b, c)).exp();
            let (hi, lo) = (road::qd(&shifted(1.0)), road::qd(&shifted(-1.0)));
            (road::qd(&q), 0.5 * (hi / lo).ln().abs())
        }
        _ => {
            let pts = aperture_points(r.ti, r.phr, r.tr, r.aperture);
            let n = pts.len() as f64;
            let q = pts.iter().map(|p| table.lookup(p.0, p.1, p.2)).sum::<f64>() / n;
            let uu = pts.iter().map(|p| u.lookup(p.0, p.1, p.2)).sum::<f64>() / n;
            (q * r.value / r.q(), uu)
        }
    }
}

/// The lobe's gain ramp ρ(t̄) from `t0` to `t1`.
#[derive(Clone, Copy)]
struct Ramp {
    t0: f64,
    t1: f64,
}

impl Ramp {
    fn at(&self, t_bar: f64) -> f64 {
        smoothstep((t_bar - self.t0) / (self.t1 - self.t0))
    }
}

/// How far in retro angle the lobe's gain follows a reading: η(α) = 1 up to `a0`, falling by a
/// smoothstep to 0 at `a1`.
///
/// `a0` is the reading's own reach: α_r plus the entrance and observation half-widths (the
/// largest retro angle between two directions of its aperture) plus the table's step there
/// (the nodes its lookups read, whose values the reading decides together). `a1` is one step
/// further, so that the change falls over a cell rather than jumping. Why the change stops
/// there: a reading at one retro angle cannot tell a gain the whole lobe lacks from a peak
/// narrower than the retro hole (2.5°) — two surfaces identical at every reachable point
/// and at the reading differ by any factor past it (`twins_…` in tests/it/readings.rs) — and
/// carrying the gain over the whole lobe moved a marking's grazing cells 5–40° from retro by up
/// to 190 % (docs/accuracy.md). The cells past `a0` keep (some of) the table's value, and
/// their u takes the other end, the gain over the whole lobe, as a rectangular spread.
///
/// Chosen on the tuning markings against a0 without the step (retro-grazing median × 0.77–1.03
/// against × 0.82–1.03; the RL's u, which reads the node at α = 2°, then stayed above the
/// reading's).
#[derive(Clone, Copy)]
struct Spread {
    a0: f64,
    a1: f64,
}

impl Spread {
    /// For reading `r` on a table of θ step `step` at its geometry.
    fn of(r: &Reading, step: f64) -> Spread {
        let a = r.aperture.map_or(0.0, |a| a.entrance + a.observation);
        let a0 = retro_angle(r.ti, r.phr, r.tr) + a + step;
        Spread { a0, a1: a0 + step }
    }

    fn at(&self, alpha: f64) -> f64 {
        1.0 - smoothstep((alpha - self.a0) / (self.a1 - self.a0))
    }
}

/// The spacing of `axis` (ascending) around `v`: that of the interval holding it.
fn grid_step(axis: &[f64], v: f64) -> f64 {
    axis.windows(2)
        .find(|w| w[0] <= v && v <= w[1])
        .map_or(1.0, |w| w[1] - w[0])
}

/// The node of `axis` (ascending) at or below `v`.
fn node_below(axis: &[f64], v: f64) -> f64 {
    axis.iter()
        .copied()
        .filter(|&a| a <= v)
        .fold(axis[0], f64::max)
}

/// The local correction's weight K at a cell.
fn kernel(r: &Reading, ti: f64, phr: f64, tr: f64) -> f64 {
    match r.kind {
        Kind::Qd => {
            let w = |t: f64| 1.0 - smoothstep(((t - r.tr).abs() - QD_CORE) / (QD_BAND - QD_CORE));
            1.0 - (1.0 - w(ti)) * (1.0 - w(tr))
        }
        _ => {
            let (ea, oa) = r
                .aperture
                .map_or((0.0, 0.0), |a| (a.entrance, a.observation));
            let core = ea.max(oa) + 1.0;
            let s = r.ti.min(r.tr).to_radians().sin();
            let d = |a: f64, c: f64| {
                ((a - r.ti).powi(2) + (c - r.tr).powi(2) + ((phr - r.phr) * s).powi(2)).sqrt()
            };
            let k = |d: f64| 1.0 - smoothstep((d - core) / (POINT_RADIUS - core).max(1e-9));
            k(d(ti, tr)).max(k(d(tr, ti)))
        }
    }
}

/// The table's value at the reading (its unit) with each cell changed by `f`.
fn read_with(table: &BrdfTable, r: &Reading, f: &dyn Fn(usize, usize, usize, f64) -> f64) -> f64 {
    match r.kind {
        Kind::Qd => road::qd(&|a, b, c| table.lookup_with(a, b, c, f)),
        _ => {
            let pts = aperture_points(r.ti, r.phr, r.tr, r.aperture);
            let q = pts
                .iter()
                .map(|p| table.lookup_with(p.0, p.1, p.2, f))
                .sum::<f64>()
                / pts.len() as f64;
            q * r.value / r.q()
        }
    }
}

/// The x in [lo, hi] where the increasing `f` reaches `target` (bisection; `None` if the
/// bracket does not hold it).
fn solve(f: impl Fn(f64) -> f64, target: f64, lo: f64, hi: f64) -> Option<f64> {
    let (mut a, mut b) = (lo, hi);
    if !(f(a) <= target && f(b) >= target) {
        return None;
    }
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if f(m) < target {
            a = m;
        } else {
            b = m;
        }
    }
    Some(0.5 * (a + b))
}

/// Fuses `readings` into `table` and its `u` (see the module's comment); `lobe` and
/// `lobe_data_top` are the completion's (`Completed`). Warnings for conflicts go to `warnings`.
#[allow(clippy::needless_range_loop)] // cells indexed on three axes at once
pub fn fuse(
    table: &mut BrdfTable,
    u: &mut BrdfTable,
    lobe: Option<&RetroLobe>,
    lobe_data_top: f64,
    readings: &[Reading],
    warnings: &mut Vec<Warning>,
) -> Vec<Outcome> {
    let mut out = Vec::new();
    for r in readings {
        let (before, u_t) = read(table, u, r);
        let ur = r.u;
        let res = (r.value / before).ln();
        let comb = u_t.hypot(ur);
        let z_before = res / comb;
        if !res.is_finite() {
            warnings.push(Warning::ReadingUnusable {
                reading: *r,
                table: before,
            });
            continue;
        }
        // A table u the reading contradicts is widened to what the contradiction shows (the
        // prior's error is at least |r|, less the reading's own share): u_t² ← max(u_t²,
        // r² − u_r²). Within CONFLICT combined u nothing changes; beyond, the table's value
        // was a guess the data did not bound (a lobe extrapolated past every measured t̄),
        // and the reading, the only measurement there, decides.
        let u_stated = u_t;
        let u_t = if z_before.abs() > CONFLICT {
            u_t.max((res * res - ur * ur).max(0.0).sqrt())
        } else {
            u_t
        };
        let comb = u_t.hypot(ur);
        if z_before.abs() > CONFLICT {
            warnings.push(Warning::ReadingContradicts {
                reading: *r,
                table: before,
                u_table: u_stated,
                z: z_before.abs(),
                u_widened: u_t,
                after: before * (res * u_t * u_t / (comb * comb)).exp(),
            });
        }
        let kappa = u_t * u_t / (comb * comb);
        let target = before * (kappa * res).exp();
        let u_post = (u_t.powi(-2) + ur.powi(-2)).powf(-0.5);
        let cut = (u_t * u_t - u_post * u_post).max(0.0);
        // The share of the variance at the reading that fusing it removes, 1 − u_post²/u_t².
        let shrink = if u_t > 0.0 { cut / (u_t * u_t) } else { 0.0 };
        let t_read = 0.5 * (grazing_t(r.ti) + grazing_t(r.tr));
        let axes_t = |a: &[f64]| a.iter().map(|&v| grazing_t(v)).collect::<Vec<_>>();
        let (ti_t, tr_t) = (axes_t(&table.ti), axes_t(&table.tr));
        // The lobe's share of the value at the reading.
        let lobe_path = lobe.filter(|_| r.kind != Kind::Qd && t_read > lobe_data_top + MIN_SPAN);
        let lobe_path = lobe_path.filter(|l| {
            let (ti, phr, tr) = (&table.ti, &table.phr, &table.tr);
            let l_share = read_with(table, r, &|i, j, k, _| l.value(ti[i], phr[j], tr[k]));
            l_share >= LOBE_SHARE * before
        });
        let mechanism;
        if let Some(l) = lobe_path {
            let ramp = Ramp {
                t0: lobe_data_top,
                t1: t_read,
            };
            // The table's step at the reading: its lookups there read the nodes around it, whose
            // values the reading decides together (the local correction's core likewise).
            let step = grid_step(&table.ti, r.ti).max(grid_step(&table.tr, r.tr));
            let spread = Spread::of(r, step);
            let (ti, phr, tr) = (table.ti.clone(), table.phr.clone(), table.tr.clone());
            let delta = |i: usize, j: usize, k: usize, g: f64| {
                let rho = ramp.at(0.5 * (ti_t[i] + tr_t[k]));
                let eta = spread.at(retro_angle(ti[i], phr[j], tr[k]));
                if rho == 0.0 || eta == 0.0 {
                    0.0
                } else {
                    l.value(ti[i], phr[j], tr[k]) * (g * rho * eta).exp_m1()
                }
            };
            let at = |g: f64| read_with(table, r, &|i, j, k, q| q + delta(i, j, k, g));
            let Some(g) = solve(at, target, -12.0, 12.0) else {
                warnings.push(Warning::ReadingUnreached {
                    reading: *r,
                    tried: Unreached::LobeGain,
                });
                continue;
            };
            mechanism = Mechanism::LobeGain;
            let reach = l.reach(super::slices::LOBE_CUT).min(180.0);
            // The reading decides the value its lookups read as a whole, so the nodes they
            // read share the decision in full: the u cut's ramp reaches 1 at the least t̄ of
            // those nodes (the value's ramp ρ, at the reading's own t̄).
            let t_nodes = aperture_points(r.ti, r.phr, r.tr, r.aperture)
                .iter()
                .map(|p| 0.5 * (grazing_t(node_below(&ti, p.0)) + grazing_t(node_below(&tr, p.2))))
                .fold(t_read, f64::min);
            let ramp_u = Ramp {
                t0: lobe_data_top,
                t1: t_nodes.max(lobe_data_top + 0.5 * (t_read - lobe_data_top)),
            };
            for i in 0..ti.len() {
                for k in 0..tr.len() {
                    let rho = ramp.at(0.5 * (ti_t[i] + tr_t[k]));
                    if rho == 0.0 || (ti[i] - tr[k]).abs() > reach {
                        continue;
                    }
                    for j in 0..phr.len() {
                        let alpha = retro_angle(ti[i], phr[j], tr[k]);
                        if alpha > reach {
                            continue;
                        }
                        let lv = l.value(ti[i], phr[j], tr[k]);
                        let q = table.q[[i, j, k]];
                        let eta = spread.at(alpha);
                        let new = q + lv * (g * rho * eta).exp_m1();
                        table.q[[i, j, k]] = new;
                        // The reading decides the cell with weight m = η·ρ_u: its u² shrinks
                        // by the factor 1 − m²(1 − u_post²/u_t²), the Kalman shrink at the
                        // reading, and is never below (m·u_post)². A ratio, not a difference:
                        // the nodes the reading's lookups read hold priors above and below its
                        // averaged u_t, and a difference left the larger ones most of theirs
                        // (the RL's u stayed at 10–25 % against the reading's 5 %).
                        let m = eta * ramp_u.at(0.5 * (ti_t[i] + tr_t[k]));
                        let uc = &mut u.q[[i, j, k]];
                        let mut u2 = (*uc * *uc * (1.0 - m * m * shrink)).max((m * u_post).powi(2));
                        // What it does not decide: the gain spread over the whole lobe (η = 1)
                        // is as consistent with the gonio data and the reading as the table's
                        // (η), and the truth may lie anywhere between the two: a one-sided
                        // rectangular spread [0, d] about the table, whose root-mean-square
                        // is d/√3 (GUM 4.3.7), d = |ln(q_η=1 / q_table)|. The twins of
                        // tests/it/readings.rs (`twins_…`) are the two ends.
                        if eta < 1.0 {
                            let d = ((q + lv * (g * rho).exp_m1()) / new).ln();
                            if d.is_finite() {
                                u2 += d * d / 3.0;
                            }
                        }
                        *uc = u2.sqrt();
                    }
                }
            }
        } else {
            let (ti, phr, tr) = (table.ti.clone(), table.phr.clone(), table.tr.clone());
            let at = |d: f64| {
                read_with(table, r, &|i, j, k, q| {
                    q * (d * kernel(r, ti[i], phr[j], tr[k])).exp()
                })
            };
            let Some(d) = solve(at, target, -5.0, 5.0) else {
                warnings.push(Warning::ReadingUnreached {
                    reading: *r,
                    tried: Unreached::AnyCorrection,
                });
                continue;
            };
            mechanism = Mechanism::Local;
            for i in 0..ti.len() {
                for j in 0..phr.len() {
                    for k in 0..tr.len() {
                        let kk = kernel(r, ti[i], phr[j], tr[k]);
                        if kk == 0.0 {
                            continue;
                        }
                        table.q[[i, j, k]] *= (d * kk).exp();
                        let uc = &mut u.q[[i, j, k]];
                        *uc = (*uc * *uc - kk * kk * cut)
                            .max((kk * u_post).powi(2))
                            .sqrt();
                    }
                }
            }
        }
        out.push(Outcome {
            reading: *r,
            before,
            u_before: u_stated,
            after: f64::NAN,
            u_after: f64::NAN,
            z_before,
            z_after: f64::NAN,
            mechanism,
        });
    }
    // Every reading's final state, after all were fused.
    for o in &mut out {
        let (after, ua) = read(table, u, &o.reading);
        o.after = after;
        o.u_after = ua;
        o.z_after = (o.reading.value / after).ln() / o.reading.u;
    }
    out
}

/// The report's table of readings (markdown).
pub fn to_markdown(outcomes: &[Outcome]) -> String {
    let mut s = String::from(
        "| reading | value | table before | table after | residual before (combined u) | \
         residual after (reading's u) | fused through |\n|---|---|---|---|---|---|---|\n",
    );
    for o in outcomes {
        let r = &o.reading;
        s.push_str(&format!(
            "| {} | {:.4} ± {:.1} % {} | {:.4} ± {:.1} % | {:.4} ± {:.1} % | {:+.2} u | {:+.2} u | {} |\n",
            r.name(),
            r.value,
            100.0 * r.u,
            r.unit(),
            o.before,
            100.0 * o.u_before,
            o.after,
            100.0 * o.u_after,
            o.z_before,
            o.z_after,
            o.mechanism.describe()
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The RL reading's gain acts in full on the nodes its lookups read (α up to 2° on a 1°
    /// grid), falls over one step, and is gone past it: the measured rim and the grazing cells
    /// far from retro keep their values.
    #[test]
    fn the_gain_follows_the_reading_to_its_reach_and_one_step_more() {
        let axis: Vec<f64> = (0..=90).map(f64::from).collect();
        assert_eq!(grid_step(&axis, 88.76), 1.0);
        let fine: Vec<f64> = (0..=180).map(|i| 0.5 * f64::from(i)).collect();
        assert_eq!(grid_step(&fine, 87.71), 0.5);
        let r = Reading::rl30m(200.0, 0.05);
        let s = Spread::of(&r, 1.0);
        let reach = retro_angle(r.ti, r.phr, r.tr) + 0.33 + 1.0;
        assert!((s.a0 - reach).abs() < 1e-9, "{}", s.a0);
        for a in [0.0, 1.0, 1.05, 2.0, reach] {
            assert_eq!(s.at(a), 1.0, "α = {a}");
        }
        let mut last = 1.0;
        for i in 0..=40 {
            let a = reach + 0.025 * f64::from(i);
            let e = s.at(a);
            assert!(e <= last && (0.0..=1.0).contains(&e), "α = {a}: {e}");
            last = e;
        }
        for a in [reach + 1.0, 5.0, 20.0, 90.0] {
            assert_eq!(s.at(a), 0.0, "α = {a}");
        }
        // On a finer grid the reach shrinks with the step.
        assert!(Spread::of(&r, 0.5).a1 < s.a1);
    }
}
