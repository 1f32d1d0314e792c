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
//!      variable t̄ (by at least [`MIN_SPAN`]): the lobe L is multiplied by e^{G·ρ(t̄)}, ρ rising
//!      smoothly (a smoothstep) from 0 at the largest t̄ of any measured node within the lobe's
//!      fit radius to 1 at the reading's t̄, and held at 1 beyond (to θi = 90°). The lobe's
//!      shape and width are kept; G is solved so that the aperture-averaged table equals the
//!      target e^δ·before. Being a function of t̄ and the retro angle, the change is reciprocal,
//!      zero wherever the lobe was measured, and smooth: no spike at the reading.
//!    - **A local correction of ln q** otherwise (no lobe, a lobe too small there, or a
//!      reading inside the measured range): ln q += δ'·K, with K a reciprocal smooth bump —
//!      for a point 1 within the aperture plus one grid step, falling by a smoothstep to 0 at
//!      [`POINT_RADIUS`] from the reading (or its reciprocal geometry); for Qd a band
//!      K = 1 − (1 − w(θi))(1 − w(θr)), w = 1 within [`QD_CORE`] of θr = 87.71° and 0 beyond
//!      [`QD_BAND`], so every cell Qd reads moves alike. δ' is solved like G.
//! 4. The cells' u: where the change reaches with weight m (for the lobe ρ times
//!    exp(−((α − α_r)/w)²), α_r the reading's retro angle and w the lobe's
//!    width: one reading fixes the gain, not the width; K for the local correction), u² loses
//!    m²(u_t² − u_post²), and is never below (m·u_post)²: at the reading u = u_post, far from
//!    it u is unchanged.
//!
//! A reading beyond [`CONFLICT`] combined u widens the table's u_t to √(r² − u_r²) first
//! (the contradiction shows the table's error is at least that): the reading then decides,
//! and the warning says so.
//!
//! Limits: one reading fixes one number. The lobe's width toward grazing is not separately
//! fitted (a second reading at another observation angle would be needed to tell width from
//! gain; with several readings each is fused in turn and a later one can pull an earlier one
//! off: the report gives every reading's final residual). A Qd correction rescales a band of the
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

fn smoothstep(x: f64) -> f64 {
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
            let (ti, phr, tr) = (table.ti.clone(), table.phr.clone(), table.tr.clone());
            let delta = |i: usize, j: usize, k: usize, g: f64| {
                let rho = ramp.at(0.5 * (ti_t[i] + tr_t[k]));
                if rho == 0.0 {
                    0.0
                } else {
                    l.value(ti[i], phr[j], tr[k]) * (g * rho).exp_m1()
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
            // The reading fixes the lobe's gain at its own retro angle; one lobe width away
            // its width, which one reading cannot tell from its gain, is as unknown as
            // before: u is cut by the weight exp(−((α − α_r)/w)²).
            let alpha_r = retro_angle(r.ti, r.phr, r.tr);
            let width = l.width;
            for i in 0..ti.len() {
                for k in 0..tr.len() {
                    let rho = ramp.at(0.5 * (ti_t[i] + tr_t[k]));
                    if rho == 0.0 || (ti[i] - tr[k]).abs() > reach {
                        continue;
                    }
                    for j in 0..phr.len() {
                        if retro_angle(ti[i], phr[j], tr[k]) > reach {
                            continue;
                        }
                        let lv = l.value(ti[i], phr[j], tr[k]);
                        let q = table.q[[i, j, k]];
                        let new = q + lv * (g * rho).exp_m1();
                        table.q[[i, j, k]] = new;
                        let alpha = retro_angle(ti[i], phr[j], tr[k]);
                        let near = (-((alpha - alpha_r) / width).powi(2)).exp();
                        // The lobe's part of u already carries its share of q.
                        let m = near * rho;
                        let uc = &mut u.q[[i, j, k]];
                        *uc = (*uc * *uc - m * m * cut).max((m * u_post).powi(2)).sqrt();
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
