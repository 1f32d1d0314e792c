//! Analytic road-surface BRDFs: the simulator's ground truth.
//!
//! Angles in degrees, gonio's conventions (θi, θr from the normal; φr = 0 on the retro side).
//! Every model is a sum of terms that are each **reciprocal** (symmetric under θi ↔ θr at
//! fixed φr) and non-negative:
//!
//! - a Lambertian term ρd/π;
//! - a microfacet specular lobe, Walter et al. 2007 ("Microfacet models for refraction through
//!   rough surfaces", EGSR): GGX normal distribution D(θh), separable Smith masking G1(θi)G1(θr),
//!   Schlick's Fresnel F(θd), divided by 4 cos θi cos θr. Because G1(θ)/cos θ stays finite at
//!   grazing, the lobe grows toward grazing without diverging — the forward scattering of
//!   asphalt seen by a driver;
//! - a retroreflective lobe on the angle α between the lighting and viewing directions, of the
//!   kind used for beaded markings and retroreflective paints (a Phong-like lobe "adapted for
//!   retroreflectivity" in the founding paper; cf. the retroreflective BRDF of Belcour et al.
//!   2014): k · L(α) · h(θi, θr), with L Gaussian exp(−(α/w)²) or cusp exp(−α/w), and
//!   h = ((cos θi + c)(cos θr + c))^(−p/2) which strengthens the lobe toward grazing, as glass
//!   beads do (c keeps it finite at 90°).
//!
//! The presets land in the usual classes (tested): `asphalt` has Q0 ≈ 0.07 and S1 ≈ 0.9 (a
//! CIE R2/R3-like dry asphalt); `marking` (white beaded paint) has ρd = 0.5 and q ≈ 9 sr⁻¹ at
//! the RL 30 m geometry (RL ≈ 200 mcd·m⁻²·lx⁻¹).

use std::f64::consts::PI;

/// Shape of the retroreflective lobe as a function of the retro angle α.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RetroShape {
    /// exp(−(α/w)²).
    Gaussian,
    /// exp(−α/w): a cusp at α = 0, as some bead mixes show.
    Cusp,
}

/// A parametric reciprocal BRDF.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Preset name.
    pub name: String,
    /// Diffuse albedo ρd.
    pub rho_d: f64,
    /// Weight of the specular lobe.
    pub ks: f64,
    /// GGX roughness (α of Walter et al.).
    pub roughness: f64,
    /// Schlick F0.
    pub f0: f64,
    /// Retro lobe peak at normal incidence (sr⁻¹).
    pub kr: f64,
    /// Retro lobe width w (degrees).
    pub retro_width: f64,
    /// Retro lobe shape.
    pub retro_shape: RetroShape,
    /// Grazing growth exponent p of the retro lobe.
    pub retro_grazing: f64,
}

/// Offset c in the retro lobe's grazing factor, keeping it finite at θ = 90°.
const GRAZING_OFFSET: f64 = 0.005;

/// Unit vectors toward the light and the viewer.
fn dirs(ti: f64, phr: f64, tr: f64) -> ([f64; 3], [f64; 3]) {
    let (ti, phr, tr) = (ti.to_radians(), phr.to_radians(), tr.to_radians());
    (
        [ti.sin(), 0.0, ti.cos()],
        [tr.sin() * phr.cos(), tr.sin() * phr.sin(), tr.cos()],
    )
}

fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let cross = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    cross.atan2(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
}

/// Retro angle α (degrees) between lighting and viewing directions.
pub fn retro_angle(ti: f64, phr: f64, tr: f64) -> f64 {
    let (l, v) = dirs(ti, phr, tr);
    angle(l, v).to_degrees()
}

impl Model {
    /// A preset by name: `asphalt`, `marking`, `marking-cusp`, `lambert`.
    pub fn preset(name: &str) -> Option<Model> {
        let base = Model {
            name: name.to_string(),
            rho_d: 0.0,
            ks: 0.0,
            roughness: 0.4,
            f0: 0.05,
            kr: 0.0,
            retro_width: 3.0,
            retro_shape: RetroShape::Gaussian,
            retro_grazing: 1.0,
        };
        Some(match name {
            "asphalt" => Model {
                rho_d: 0.12,
                ks: 0.8,
                roughness: 0.5,
                kr: 0.03,
                retro_width: 5.0,
                retro_grazing: 0.5,
                ..base
            },
            "marking" => Model {
                rho_d: 0.5,
                ks: 0.3,
                roughness: 0.5,
                kr: 0.3,
                retro_width: 2.0,
                retro_grazing: 1.0,
                ..base
            },
            "marking-cusp" => Model {
                rho_d: 0.5,
                ks: 0.3,
                roughness: 0.5,
                kr: 0.4,
                retro_width: 1.5,
                retro_shape: RetroShape::Cusp,
                retro_grazing: 1.0,
                ..base
            },
            "lambert" => Model { rho_d: 0.3, ..base },
            _ => return None,
        })
    }

    /// Names of the presets.
    pub const PRESETS: [&'static str; 4] = ["asphalt", "marking", "marking-cusp", "lambert"];

    /// The luminance coefficient q (sr⁻¹) at `(ti, phr, tr)` in degrees.
    pub fn q(&self, ti: f64, phr: f64, tr: f64) -> f64 {
        let (l, v) = dirs(ti, phr, tr);
        let (ci, cr) = (l[2].max(0.0), v[2].max(0.0));
        let mut q = self.rho_d / PI;
        if self.ks > 0.0 {
            q += self.ks * self.specular(l, v, ci, cr);
        }
        if self.kr > 0.0 {
            let alpha = angle(l, v).to_degrees();
            let lobe = match self.retro_shape {
                RetroShape::Gaussian => (-(alpha / self.retro_width).powi(2)).exp(),
                RetroShape::Cusp => (-alpha / self.retro_width).exp(),
            };
            let norm =
                ((1.0 + GRAZING_OFFSET) * (1.0 + GRAZING_OFFSET)).powf(self.retro_grazing / 2.0);
            let h = norm
                / ((ci + GRAZING_OFFSET) * (cr + GRAZING_OFFSET)).powf(self.retro_grazing / 2.0);
            q += self.kr * lobe * h;
        }
        q
    }

    /// GGX microfacet lobe (without its weight).
    fn specular(&self, l: [f64; 3], v: [f64; 3], ci: f64, cr: f64) -> f64 {
        let a2 = self.roughness * self.roughness;
        let h = [l[0] + v[0], l[1] + v[1], l[2] + v[2]];
        let hn = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
        if hn < 1e-12 {
            return 0.0;
        }
        let cos_h = h[2] / hn;
        let cos_d = ((l[0] * h[0] + l[1] * h[1] + l[2] * h[2]) / hn).clamp(0.0, 1.0);
        let d = a2 / (PI * (cos_h * cos_h * (a2 - 1.0) + 1.0).powi(2));
        // Smith G1 for GGX written as G1(θ)/cos θ = 2 / (cos θ + sqrt(a² + (1 − a²) cos² θ)),
        // finite at cos θ = 0.
        let g1_over_cos = |c: f64| 2.0 / (c + (a2 + (1.0 - a2) * c * c).sqrt());
        let f = self.f0 + (1.0 - self.f0) * (1.0 - cos_d).powi(5);
        d * f * g1_over_cos(ci) * g1_over_cos(cr) / 4.0
    }

    /// q "measured" at each (θi, φr, θr) of `points` with multiplicative Gaussian noise of
    /// relative standard deviation `noise`: q·max(0, 1 + noise·z), one standard normal z per
    /// point in order from a ChaCha8 generator seeded with `seed` — the synthetic measurements of
    /// the tests and harnesses, without the instrument's protocol and timing.
    pub fn measure(&self, points: &[(f64, f64, f64)], noise: f64, seed: u64) -> Vec<f64> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        points
            .iter()
            .map(|&(ti, phr, tr)| {
                let z: f64 = StandardNormal.sample(&mut rng);
                self.q(ti, phr, tr) * (1.0 + noise * z).max(0.0)
            })
            .collect()
    }

    /// Hemispherical reflectance ρ(θi) = ∫ q cos θr dω, by the midpoint rule on a fine
    /// (θr, φr) grid (0.25° × 1°), refined near the retro direction where the lobe is narrow.
    pub fn rho(&self, ti: f64) -> f64 {
        let (nt, np) = (360, 180);
        let (dt, dp) = (90.0 / nt as f64, 180.0 / np as f64);
        let mut s = 0.0;
        for i in 0..nt {
            let tr = (i as f64 + 0.5) * dt;
            let w =
                tr.to_radians().cos() * tr.to_radians().sin() * dt.to_radians() * dp.to_radians();
            for j in 0..np {
                let phr = (j as f64 + 0.5) * dp;
                s += self.q(ti, phr, tr) * w;
            }
        }
        2.0 * s
    }
}

/// CIE road-surface indicators from a BRDF (CIE 144 / CIE 066): observer at α = 1° (θr = 89°).
pub mod cie {
    use super::Model;

    /// Reduced luminance coefficient r = q·cos³γ at CIE angles (β, tan γ), observer at 1°.
    pub fn r(m: &Model, beta: f64, tan_gamma: f64) -> f64 {
        let gamma = tan_gamma.atan();
        m.q(gamma.to_degrees(), 180.0 - beta, 89.0) * gamma.cos().powi(3)
    }

    /// Average luminance coefficient Q0: q averaged over the lighting solid angle Ω0
    /// (γ up to arctan 12, β over both sides), observer at 1°.
    pub fn q0(m: &Model) -> f64 {
        let gmax = 12f64.atan();
        let (ng, nb) = (400, 180);
        let (dg, db) = (gmax / ng as f64, std::f64::consts::PI / nb as f64);
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..ng {
            let g = (i as f64 + 0.5) * dg;
            let w = g.sin() * dg * db;
            for j in 0..nb {
                let beta = ((j as f64 + 0.5) * db).to_degrees();
                num += m.q(g.to_degrees(), 180.0 - beta, 89.0) * w;
                den += w;
            }
        }
        num / den
    }

    /// Specular factor S1 = r(β = 0, tan γ = 2) / r(0, 0).
    pub fn s1(m: &Model) -> f64 {
        r(m, 0.0, 2.0) / r(m, 0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn every_preset_is_reciprocal_and_non_negative() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for name in Model::PRESETS {
            let m = Model::preset(name).unwrap();
            for _ in 0..20_000 {
                let (ti, phr, tr) = (
                    rng.gen_range(0.0..90.0),
                    rng.gen_range(0.0..180.0),
                    rng.gen_range(0.0..90.0),
                );
                let (a, b) = (m.q(ti, phr, tr), m.q(tr, phr, ti));
                assert!(a >= 0.0 && a.is_finite(), "{name} q({ti},{phr},{tr}) = {a}");
                assert!((a - b).abs() <= 1e-12 * a.max(1.0), "{name}: {a} vs {b}");
            }
            // Exactly at grazing and at the retro direction too.
            assert!(m.q(90.0, 0.0, 90.0).is_finite());
            assert!((m.q(90.0, 30.0, 10.0) - m.q(10.0, 30.0, 90.0)).abs() < 1e-12);
        }
    }

    #[test]
    fn energy_is_conserved() {
        for name in Model::PRESETS {
            let m = Model::preset(name).unwrap();
            for ti in [0.0, 30.0, 60.0, 80.0, 85.0, 89.0] {
                let r = m.rho(ti);
                assert!(r > 0.0 && r <= 1.0, "{name}: ρ({ti}) = {r}");
            }
        }
        let l = Model::preset("lambert").unwrap();
        assert!((l.rho(40.0) - 0.3).abs() < 1e-3);
    }

    #[test]
    fn asphalt_lands_in_plausible_cie_classes() {
        let m = Model::preset("asphalt").unwrap();
        let (q0, s1) = (cie::q0(&m), cie::s1(&m));
        assert!((0.05..=0.10).contains(&q0), "Q0 = {q0}");
        assert!((0.3..=1.5).contains(&s1), "S1 = {s1}");
        // A Lambertian surface: S1 = cos³(arctan 2), Q0 = ρ/π.
        let l = Model::preset("lambert").unwrap();
        assert!((cie::s1(&l) - (2f64.atan().cos().powi(3))).abs() < 1e-12);
        assert!((cie::q0(&l) - 0.3 / PI).abs() < 1e-9);
    }

    #[test]
    fn marking_at_the_30m_geometry() {
        for name in ["marking", "marking-cusp"] {
            let m = Model::preset(name).unwrap();
            let q = m.q(88.76, 0.0, 87.71);
            assert!((5.0..=15.0).contains(&q), "{name}: q = {q}");
            // The retro lobe is narrow: a few degrees off, it has mostly gone.
            assert!(m.q(88.76, 0.0, 80.0) < 0.3 * q);
        }
        let m = Model::preset("marking").unwrap();
        assert!((0.4..=0.6).contains(&m.rho_d));
    }
}
