//! Road-lighting outputs of a BRDF: the CIE reduced luminance coefficient table (r-table) with
//! its indicators Q0, S1, S2 and the surface's class, the luminance coefficient under diffuse
//! illumination Qd, and the road-marking retroreflection RL at the 30 m geometry.
//!
//! Conventions (CIE 144 / CIE 030-2): the observer looks at α = 1° above the road (θr = 89°);
//! γ is the angle of incidence (θi), β the angle between the vertical planes of incidence and
//! observation, β = 180° − φr (β = 0: the luminaire faces the observer). r = q·cos³γ, tabulated
//! on β × tan γ and, as road-lighting tools expect, stored multiplied by 10⁴.
//!
//! Every quantity is computed from a function q(θi, φr, θr), so the same code gives the
//! indicators of a completed table (through its trilinear lookup) and of an analytic model.

use crate::angles::{RL30_PHR, RL30_TI, RL30_TR};
use crate::table::BrdfTable;

/// The r-table's β values (degrees).
pub const BETA: [f64; 20] = [
    0.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 60.0, 75.0, 90.0, 105.0, 120.0,
    135.0, 150.0, 165.0, 180.0,
];

/// The r-table's tan γ values: 0…2 by 0.25, then 2.5…12 by 0.5.
pub fn tan_gamma() -> Vec<f64> {
    (0..=8)
        .map(|i| 0.25 * i as f64)
        .chain((5..=24).map(|i| 0.5 * i as f64))
        .collect()
}

/// The road observer's θr (α = 1°).
pub const OBSERVER_TR: f64 = 89.0;
/// The observer's θr for Qd (α = 2.29°, the 30 m geometry's observation angle).
pub const QD_TR: f64 = RL30_TR;
/// r is stored multiplied by this.
pub const R_SCALE: f64 = 1e4;

/// The CIE r-table.
#[derive(Debug, Clone, PartialEq)]
pub struct RTable {
    /// β (degrees), columns.
    pub beta: Vec<f64>,
    /// tan γ, rows.
    pub tan_gamma: Vec<f64>,
    /// r·10⁴, `r[row][column]`.
    pub r: Vec<Vec<f64>>,
}

/// Reduced luminance coefficient r = q·cos³γ at (β, tan γ) for the 1° observer.
pub fn r(q: &impl Fn(f64, f64, f64) -> f64, beta: f64, tan_gamma: f64) -> f64 {
    let g = tan_gamma.atan();
    q(g.to_degrees(), 180.0 - beta, OBSERVER_TR) * g.cos().powi(3)
}

impl RTable {
    /// The r-table of `q`.
    pub fn of(q: &impl Fn(f64, f64, f64) -> f64) -> RTable {
        let tg = tan_gamma();
        RTable {
            r: tg
                .iter()
                .map(|&t| BETA.iter().map(|&b| r(q, b, t) * R_SCALE).collect())
                .collect(),
            beta: BETA.to_vec(),
            tan_gamma: tg,
        }
    }

    /// Text: a header line of β, then one line per tan γ with r·10⁴ rounded to integers
    /// (`tan γ \t r(β0) \t r(β1) …`), tab separated.
    pub fn to_text(&self) -> String {
        let mut s = String::from("# CIE r-table: r = q*cos^3(gamma) x 10^4, observer at 1 deg (thetar = 89 deg); rows tan(gamma), columns beta (degrees)\ntan_gamma");
        for b in &self.beta {
            s.push_str(&format!("\t{b}"));
        }
        s.push('\n');
        for (t, row) in self.tan_gamma.iter().zip(&self.r) {
            s.push_str(&format!("{t}"));
            for v in row {
                s.push_str(&format!("\t{:.0}", v));
            }
            s.push('\n');
        }
        s
    }
}

/// Road-surface classes by the specular factor S1 (CIE 144): R1…R4, N1…N4 and C1, C2.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Classes {
    /// R system: S1 < 0.42, < 0.85, < 1.35, above.
    pub r: &'static str,
    /// N system: S1 < 0.28, < 0.60, < 1.30, above.
    pub n: &'static str,
    /// C system: S1 < 0.40, above.
    pub c: &'static str,
}

impl Classes {
    /// The classes of a surface with specular factor `s1`; none when S1 is not a number ≥ 0
    /// (a table zero or negative where S1 is read: `NaN` used to fall into R1 / N1 / C1).
    pub fn of(s1: f64) -> Option<Classes> {
        if !(s1.is_finite() && s1 >= 0.0) {
            return None;
        }
        let pick = |limits: &[f64], names: &[&'static str]| {
            names[limits.iter().take_while(|&&l| s1 >= l).count()]
        };
        Some(Classes {
            r: pick(&[0.42, 0.85, 1.35], &["R1", "R2", "R3", "R4"]),
            n: pick(&[0.28, 0.60, 1.30], &["N1", "N2", "N3", "N4"]),
            c: pick(&[0.40], &["C1", "C2"]),
        })
    }
}

/// The numbers road-lighting people use.
#[derive(Debug, Clone, PartialEq)]
pub struct Indicators {
    /// Average luminance coefficient (sr⁻¹): q averaged over the solid angle Ω0 of lighting
    /// directions with tan γ ≤ 12, observer at 1°.
    pub q0: f64,
    /// Specular factor r(0, 2) / r(0, 0).
    pub s1: f64,
    /// Q0 / r(0, 0).
    pub s2: f64,
    /// The surface's classes by S1 (none when S1 is undefined).
    pub classes: Option<Classes>,
    /// Luminance coefficient under diffuse illumination, observer at 2.29° (mcd·m⁻²·lx⁻¹).
    pub qd: f64,
    /// Retroreflected luminance coefficient at the 30 m geometry (illumination 1.24°,
    /// observation 2.29°, one vertical plane), RL = q·cos θi (mcd·m⁻²·lx⁻¹).
    pub rl: f64,
}

/// Relative standard uncertainties (k = 1) of [`Indicators`], from a table's per-cell
/// uncertainty ([`Indicators::uncertainty_of`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IndicatorUncertainty {
    /// Of Q0.
    pub q0: f64,
    /// Of S1.
    pub s1: f64,
    /// Of Qd.
    pub qd: f64,
    /// Of RL at 30 m.
    pub rl: f64,
    /// Whether a retroreflectometer's RL 30 m reading was fused into the table. Without one,
    /// RL 30 m is not decided by the data whatever `rl` says: its geometry is beyond every
    /// point a gonioreflectometer reaches (`tests/it/readings.rs`, the twins), and `rl` holds
    /// only what the completion's rules know of their own extrapolation (on the shipped dry
    /// run's plan, 5.6–14.4 % over 20 noise draws against a value 60–68 % low:
    /// docs/accuracy.md).
    pub rl_read: bool,
}

/// A road number whose stated u is above this share is flagged in reports, with what would
/// decide it ([`IndicatorUncertainty::undecided`]).
pub const UNDECIDED_U: f64 = 0.10;

impl IndicatorUncertainty {
    /// The same with [`IndicatorUncertainty::rl_read`] set: `read` when a retroreflectometer's
    /// RL 30 m reading was fused into the table.
    pub fn with_rl_read(self, read: bool) -> IndicatorUncertainty {
        IndicatorUncertainty {
            rl_read: read,
            ..self
        }
    }

    /// One line per road number whose u exceeds [`UNDECIDED_U`] (or is unbounded), and RL 30 m
    /// whenever no reading decided it: its u and what would decide it — which points to
    /// measure, or a retroreflectometer reading. The geometry named is the one the number
    /// reads (`core/src/road.rs`).
    pub fn undecided(&self) -> Vec<String> {
        // NaN counts as over: a u that is not a number decides nothing.
        let over = |u: f64| u.is_nan() || u > UNDECIDED_U;
        let said = |u: f64| {
            if u.is_finite() {
                format!("± {:.1} %", 100.0 * u)
            } else {
                "unbounded".to_string()
            }
        };
        let mut out = Vec::new();
        if over(self.q0) {
            out.push(format!(
                "Q0 {} is not decided by the data: Q0 weighs the observer's row (θr = 89°) over \
                 θi up to 85°; measuring θi 80–85° at θr 85–89° (every φr) would decide it",
                said(self.q0)
            ));
        }
        if over(self.s1) {
            out.push(format!(
                "S1 {} is not decided by the data: it reads r at tan γ = 2 (θi = 63.4°, φr = 180°, \
                 θr = 89°) and at θi = 0 (θr = 89°); measuring those two points would decide it",
                said(self.s1)
            ));
        }
        if over(self.qd) {
            out.push(format!(
                "Qd {} is not decided by the data: it integrates the observer at 2.29° \
                 (θr = 87.71°) over every incidence; measuring θr 85–89° at θi 60–85° would \
                 decide it, or a Qd reading (`[campaign.readings] qd`)",
                said(self.qd)
            ));
        }
        if over(self.rl) || !self.rl_read {
            // Below the threshold its u is the completion's own guess at its extrapolation,
            // which a surface can defeat by any factor there (the twins): said as such.
            let which = if over(self.rl) {
                String::new()
            } else {
                " (its u is only what the completion's rules know of their own extrapolation \
                 there; a surface can hide any retroreflection at that geometry)"
                    .to_string()
            };
            out.push(format!(
                "RL 30 m {} is not decided by the data: its geometry (θi = 88.76°, 1.05° from \
                 retro) is beyond every point the gonioreflectometer reaches{which}; a \
                 retroreflectometer reading decides it (`[campaign.readings] rl30m`, or \
                 `gonio complete RAW --reading rl30m=VALUE±U%`)",
                said(self.rl)
            ));
        }
        out
    }
}

/// Midpoint-rule cells in γ and in β (or φ) for the integrals: q is piecewise trilinear in a
/// table, so a fine midpoint rule converges as h²; 300 × 180 cells put the quadrature error
/// near 1e-5 relative, far below any table's own error.
const N_POLAR: usize = 300;
const N_AZIMUTH: usize = 180;

/// Q0 = ∫Ω0 q dω / Ω0, both sides of the lighting plane (q is even in β).
pub fn q0(q: &impl Fn(f64, f64, f64) -> f64) -> f64 {
    let gmax = 12f64.atan();
    let (dg, db) = (gmax / N_POLAR as f64, 180.0 / N_AZIMUTH as f64);
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..N_POLAR {
        let g = (i as f64 + 0.5) * dg;
        let w = g.sin();
        let mut row = 0.0;
        for j in 0..N_AZIMUTH {
            let beta = (j as f64 + 0.5) * db;
            row += q(g.to_degrees(), 180.0 - beta, OBSERVER_TR);
        }
        num += w * row;
        den += w * N_AZIMUTH as f64;
    }
    num / den
}

/// Qd = (1/π) ∫ q(θi, φ, θr = 87.71°) cos θi dω over the hemisphere of illumination, in
/// mcd·m⁻²·lx⁻¹ (a uniform sky of luminance L gives E = πL).
pub fn qd(q: &impl Fn(f64, f64, f64) -> f64) -> f64 {
    // cos θ dω = ½ d(sin²θ) dφ: midpoints in u = sin²θ weigh every cell equally.
    let (du, dp) = (1.0 / N_POLAR as f64, 180.0 / N_AZIMUTH as f64);
    let mut sum = 0.0;
    for i in 0..N_POLAR {
        let t = ((i as f64 + 0.5) * du).sqrt().asin().to_degrees();
        for j in 0..N_AZIMUTH {
            sum += q(t, (j as f64 + 0.5) * dp, QD_TR);
        }
    }
    // (1/π) · ½ · 2π (both halves of the azimuth) · mean = the mean value of q.
    sum / (N_POLAR * N_AZIMUTH) as f64 * 1e3
}

/// RL at the 30 m geometry (mcd·m⁻²·lx⁻¹): q relates luminance to the illuminance on the road,
/// RL to the illuminance normal to the light, which is 1/cos θi larger.
pub fn rl30(q: &impl Fn(f64, f64, f64) -> f64) -> f64 {
    q(RL30_TI, RL30_PHR, RL30_TR) * RL30_TI.to_radians().cos() * 1e3
}

impl Indicators {
    /// The indicators of `q`.
    pub fn of(q: &impl Fn(f64, f64, f64) -> f64) -> Indicators {
        let r00 = r(q, 0.0, 0.0);
        let q0 = q0(q);
        let s1 = r(q, 0.0, 2.0) / r00;
        Indicators {
            q0,
            s1,
            s2: q0 / r00,
            classes: Classes::of(s1),
            qd: qd(q),
            rl: rl30(q),
        }
    }

    /// Of a completed table, through its trilinear lookup.
    pub fn of_table(t: &BrdfTable) -> Indicators {
        Indicators::of(&|ti, phr, tr| t.lookup(ti, phr, tr))
    }

    /// The relative standard uncertainties of the indicators of table `t`, whose cells have
    /// the standard uncertainty of ln q `u` (a table on the same axes; see
    /// `complete::hemisphere::uncertainty`).
    ///
    /// Method: Q0, Qd and RL are read as if the errors of the cells they use were fully
    /// correlated (a table whose every cell is off by +u or by −u; neighbouring cells share
    /// nodes and the lobe, so their errors do not average out): u = ln(X₊ / X₋) / 2 with X±
    /// the indicator of q·e^{±u}. S1 is a ratio of two lookups in distinct parts of the table
    /// (the specular direction at tan γ = 2 and the normal), taken as independent: their u in
    /// quadrature.
    pub fn uncertainty_of(t: &BrdfTable, u: &BrdfTable) -> IndicatorUncertainty {
        let shifted = |sign: f64| {
            move |ti: f64, phr: f64, tr: f64| {
                t.lookup(ti, phr, tr) * (sign * u.lookup(ti, phr, tr)).exp()
            }
        };
        let (hi, lo) = (shifted(1.0), shifted(-1.0));
        let half_log = |a: f64, b: f64| {
            if a > 0.0 && b > 0.0 {
                0.5 * (a / b).ln().abs()
            } else {
                f64::INFINITY
            }
        };
        let u_at = |beta: f64, tan_gamma: f64| {
            let g = tan_gamma.atan().to_degrees();
            u.lookup(g, 180.0 - beta, OBSERVER_TR)
        };
        IndicatorUncertainty {
            q0: half_log(q0(&hi), q0(&lo)),
            s1: u_at(0.0, 2.0).hypot(u_at(0.0, 0.0)),
            qd: half_log(qd(&hi), qd(&lo)),
            rl: half_log(rl30(&hi), rl30(&lo)),
            rl_read: false,
        }
    }

    /// Markdown lines for a report, each value with its relative standard uncertainty when
    /// `u` is given.
    pub fn to_markdown_with(&self, u: Option<&IndicatorUncertainty>) -> String {
        let pm = |x: Option<f64>| match x {
            Some(v) if v.is_finite() => format!(" ± {:.1} %", 100.0 * v),
            Some(_) => " (uncertainty unbounded)".to_string(),
            None => String::new(),
        };
        let flags: String = u
            .map(|u| u.undecided())
            .filter(|f| !f.is_empty())
            .map(|f| {
                let lines: String = f.iter().map(|l| format!("- {l}\n")).collect();
                format!(
                    "\nRoad numbers the data do not decide (u above {:.0} %, or RL 30 m without a \
                     retroreflectometer reading):\n\n{lines}",
                    100.0 * UNDECIDED_U
                )
            })
            .unwrap_or_default();
        let table = format!(
            "| indicator | value |\n|---|---|\n\
             | Q0 (average luminance coefficient, sr⁻¹) | {:.4}{} |\n\
             | S1 (specular factor) | {:.3}{} |\n\
             | S2 (Q0 / r(0,0)) | {:.3} |\n\
             | class (R / N / C systems) | {} |\n\
             | Qd (diffuse, observer 2.29°, mcd·m⁻²·lx⁻¹) | {:.1}{} |\n\
             | RL (30 m geometry, mcd·m⁻²·lx⁻¹) | {:.1}{} |\n",
            self.q0,
            pm(u.map(|u| u.q0)),
            self.s1,
            pm(u.map(|u| u.s1)),
            self.s2,
            self.classes.as_ref().map_or_else(
                || "undefined (S1 is not a number)".to_string(),
                |c| format!("{} / {} / {}", c.r, c.n, c.c)
            ),
            self.qd,
            pm(u.map(|u| u.qd)),
            self.rl,
            pm(u.map(|u| u.rl)),
        );
        table + &flags
    }

    /// Markdown lines for a report.
    pub fn to_markdown(&self) -> String {
        self.to_markdown_with(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indicator_uncertainties_follow_the_cells() {
        // A table whose every cell is known to ±u: the integrals and RL (read as fully
        // correlated) are known to u, S1 (two independent lookups) to u·√2.
        let axis = |n: usize, to: f64| (0..n).map(|i| to * i as f64 / (n - 1) as f64).collect();
        let t = BrdfTable::from_vec(axis(19, 90.0), axis(19, 180.0), axis(19, 90.0), {
            let mut v = Vec::new();
            for i in 0..19 {
                for j in 0..19 {
                    for k in 0..19 {
                        v.push(0.05 + 0.001 * (i + j + k) as f64);
                    }
                }
            }
            v
        });
        let mut u = t.clone();
        u.q.fill(0.1);
        let got = Indicators::uncertainty_of(&t, &u);
        for (name, v) in [("Q0", got.q0), ("Qd", got.qd), ("RL", got.rl)] {
            assert!((v - 0.1).abs() < 1e-12, "{name}: {v}");
        }
        assert!((got.s1 - 0.1 * 2f64.sqrt()).abs() < 1e-12, "S1: {}", got.s1);
        // Uncertain only near grazing incidence: RL (θi = 88.76°) is, Q0 barely.
        for (i, &ti) in u.ti.clone().iter().enumerate() {
            u.q.index_axis_mut(ndarray::Axis(0), i)
                .fill(if ti >= 85.0 { 0.5 } else { 0.01 });
        }
        let got = Indicators::uncertainty_of(&t, &u);
        assert!(got.rl > 0.4 && got.q0 < 0.1, "{got:?}");
        let md = Indicators::of_table(&t).to_markdown_with(Some(&got));
        assert!(md.contains(" ± "), "{md}");
        assert!(!Indicators::of_table(&t).to_markdown().contains(" ± "));
    }

    #[test]
    fn lambertian_surface() {
        let rho = 0.3;
        let q = |_: f64, _: f64, _: f64| rho / std::f64::consts::PI;
        let i = Indicators::of(&q);
        assert!(
            (i.q0 - rho / std::f64::consts::PI).abs() < 1e-12,
            "{}",
            i.q0
        );
        let want = (2f64.atan().cos()).powi(3);
        assert!((i.s1 - want).abs() < 1e-12, "{} vs {want}", i.s1);
        assert!((i.s2 - 1.0).abs() < 1e-12);
        // S1 = cos³(atan 2) = 0.089: below every system's first limit (CIE 144: R 0.42,
        // N 0.28, C 0.40).
        let c = i.classes.unwrap();
        assert_eq!((c.r, c.n, c.c), ("R1", "N1", "C1"));
        // Qd of a Lambertian surface is ρ/π, in mcd.
        assert!((i.qd - rho / std::f64::consts::PI * 1e3).abs() < 1e-9 * i.qd);
        let t = RTable::of(&q);
        assert_eq!((t.r.len(), t.r[0].len()), (29, 20));
        assert!((t.r[0][0] - rho / std::f64::consts::PI * 1e4).abs() < 1e-9);
        // r falls as cos³γ down every column.
        assert!(t.r.windows(2).all(|w| w[1][5] < w[0][5]));
    }

    #[test]
    fn class_limits() {
        for (s1, r, n, c) in [
            (0.2, "R1", "N1", "C1"),
            (0.42, "R2", "N2", "C2"),
            (0.7, "R2", "N3", "C2"),
            (0.85, "R3", "N3", "C2"),
            (1.31, "R3", "N4", "C2"),
            (2.0, "R4", "N4", "C2"),
        ] {
            assert_eq!(Classes::of(s1), Some(Classes { r, n, c }), "S1 = {s1}");
        }
        // Issue 28: NaN read as R1 / N1 / C1.
        for s1 in [f64::NAN, f64::INFINITY, -0.5] {
            assert_eq!(Classes::of(s1), None, "S1 = {s1}");
        }
    }

    /// The simulator's analytic models, computed by gonio's code and by the simulator's own
    /// (independent) helpers: the two agree, and the presets land in their classes.
    #[test]
    fn simulator_presets() {
        use gonio_sim::models::{cie, Model};
        let asphalt = Model::preset("asphalt").unwrap();
        let q = |a: f64, b: f64, c: f64| asphalt.q(a, b, c);
        let i = Indicators::of(&q);
        assert!((i.q0 / cie::q0(&asphalt) - 1.0).abs() < 1e-3, "{i:?}");
        assert!((i.s1 / cie::s1(&asphalt) - 1.0).abs() < 1e-12);
        // The asphalt preset is a moderately specular dry asphalt: its S1 (the simulator's own
        // helper) lies in R3 (0.85–1.35), N3 (0.60–1.30) and C2 (≥ 0.40) by CIE 144's limits.
        let s1 = cie::s1(&asphalt);
        assert!(
            (0.85..1.35).contains(&s1) && (0.60..1.30).contains(&s1),
            "S1 = {s1}"
        );
        let c = i.classes.unwrap();
        assert_eq!((c.r, c.n, c.c), ("R3", "N3", "C2"));
        assert!((0.05..0.10).contains(&i.q0));
        // The beaded marking retroreflects: RL far above the plain asphalt's.
        let marking = Model::preset("marking").unwrap();
        let m = Indicators::of(&|a: f64, b: f64, c: f64| marking.q(a, b, c));
        assert!(
            (m.rl - 6.78 * RL30_TI.to_radians().cos() * 1e3).abs() < 2.0,
            "{}",
            m.rl
        );
        assert!(
            m.rl > 100.0 && i.rl < 20.0,
            "marking {} vs asphalt {}",
            m.rl,
            i.rl
        );
        assert!(m.qd > 0.0 && m.qd.is_finite());
    }

    #[test]
    fn road_numbers_with_a_u_above_ten_percent_and_rl_without_a_reading_are_flagged() {
        let u = IndicatorUncertainty {
            q0: 0.02,
            s1: 0.099,
            qd: f64::INFINITY,
            rl: 0.4,
            rl_read: false,
        };
        let flags = u.undecided();
        assert_eq!(flags.len(), 2, "{flags:?}");
        assert!(flags[0].starts_with("Qd unbounded") && flags[0].contains("Qd reading"));
        assert!(
            flags[1].starts_with("RL 30 m ± 40.0 %") && flags[1].contains("retroreflectometer")
        );
        let asphalt = gonio_sim::models::Model::preset("asphalt").unwrap();
        let i = Indicators::of(&|a: f64, b: f64, c: f64| asphalt.q(a, b, c));
        let md = i.to_markdown_with(Some(&u));
        assert!(md.contains("do not decide (u above 10 %, or RL 30 m") && md.contains("- RL 30 m"));
        // A small u at RL 30 m is still not a decision without a reading: its geometry is out
        // of the gonio's reach.
        let small = IndicatorUncertainty {
            rl: 0.05,
            qd: 0.05,
            ..u
        };
        let flags = small.undecided();
        assert_eq!(flags.len(), 1, "{flags:?}");
        assert!(flags[0].starts_with("RL 30 m ± 5.0 %") && flags[0].contains("hide any"));
        let quiet = small.with_rl_read(true);
        assert!(!i.to_markdown_with(Some(&quiet)).contains("do not decide"));
        // Read, and yet over 10 %: still listed.
        assert_eq!(u.with_rl_read(true).undecided().len(), 2);
    }
}
