//! The fresh families (issue 29): terms written by a helper from published formulas, for the
//! [`Model::FRESH`](super::Model::FRESH) set that the method's developer scores without having
//! read it.
//!
//! Written from the author's knowledge of the papers (no source consulted during the writing);
//! where a constant or a departure is our choice, the doc comment says so. Every term is a
//! function of [`Geometry`] quantities that are symmetric in θi, θr bit for bit (products and
//! sums of the two cosines or sines, `min`/`max` of them, the half vector), so reciprocity holds
//! to the last bit, and each is finite on the closed domain 0…90 × 0…180 × 0…90.
//!
//! - [`TorranceSparrow`]: Torrance and Sparrow (1967), Beckmann facets, V-groove masking;
//! - [`AshikhminShirley`]: Ashikhmin and Shirley (2000), isotropic, with its coupled diffuse term;
//! - [`CosineLobe`]: one lobe of Lafortune et al. (1997), of which a preset sums several,
//!   a retroreflective one (Cxy = Cz > 0) among them;
//! - [`RoughDielectric`]: the reflection half of Walter et al. (2007) with GGX, the exact
//!   dielectric Fresnel factor and a large roughness, on a Fresnel-coupled diffuse base;
//! - [`BeadGaussian`]: an energy-normalised Gaussian lobe in the phase angle whose width grows
//!   toward grazing and whose energy is cut by mutual shadowing at grazing (a synthetic law).

use std::f64::consts::PI;

use super::microfacet::{beckmann_half, fresnel_dielectric};
use super::Geometry;

/// Torrance and Sparrow's off-specular reflection from V-groove microfacets (K. E. Torrance and
/// E. M. Sparrow 1967, "Theory for off-specular reflection from roughened surfaces", JOSA
/// 57(9), 1105), with the facet-slope distribution taken as Beckmann's (the paper used a
/// Gaussian in the facet angle; the substitution is the brief's) and the V-groove masking in
/// the closed form of Blinn (1977) and Cook and Torrance (1982):
///
/// q = ks · F(θd) · D(θh) · G / (4 cos θi cos θr),
/// G = min(1, 2 cos θh cos θr / cos θd, 2 cos θh cos θi / cos θd),
///
/// D = [`beckmann`](super::microfacet::beckmann) (RMS slope m), F = [`fresnel_dielectric`] (index n), θh the half vector's
/// angle from the normal, θd = α/2.
///
/// Evaluation: G/(cos θi cos θr) is computed as min(1/(cos θi cos θr), 2 cos θh /
/// (cos θd · max(cos θi, cos θr))), the two masking branches folded into one through the max;
/// it stays finite when one direction is grazing, and when both are, cos θh = 0 and D = 0.
/// Unlike Smith masking, the V-groove form lets the mirror peak grow as 1/cos²θ toward grazing
/// (q is large but finite there; ρ stays bounded because G ≤ 2 cos θh cos θi / cos θd).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorranceSparrow {
    /// Fraction of the surface covered by specular facets.
    pub ks: f64,
    /// RMS facet slope m of the Beckmann distribution.
    pub m: f64,
    /// The facets' relative refractive index.
    pub n: f64,
}

impl TorranceSparrow {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let Some((d, cos_h, cos_d)) = beckmann_half(g, self.m) else {
            return 0.0;
        };
        // D > 0 needs cos θh > 0, hence cos θi + cos θr > 0 and max > 0.
        let mx = g.ci.max(g.cr);
        let g_over = (1.0 / (g.ci * g.cr)).min(2.0 * cos_h / (cos_d * mx));
        self.ks * fresnel_dielectric(cos_d, self.n) * d * g_over / 4.0
    }
}

/// The isotropic case of Ashikhmin and Shirley's anisotropic Phong model (M. Ashikhmin and
/// P. Shirley 2000, "An anisotropic Phong BRDF model", Journal of Graphics Tools 5(2), 25),
/// nu = nv = n:
///
/// specular: Rs-lobe = (n + 1)/(8π) · cosⁿθh / (cos θd · max(cos θi, cos θr)) · F(cos θd),
/// F(c) = Rs + (1 − Rs)(1 − c)⁵ (Schlick),
///
/// diffuse: 28 Rd / (23π) · (1 − Rs) · (1 − (1 − cos θi / 2)⁵) · (1 − (1 − cos θr / 2)⁵).
///
/// The diffuse term is the model's own coupling: it darkens toward grazing where the specular
/// part takes the energy. Both parts are symmetric in θi, θr. The specular denominator vanishes
/// only with cos θh (both directions grazing), where cosⁿθh/max(…) → 0 for n > 1: we return the
/// diffuse part alone there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AshikhminShirley {
    /// Diffuse reflectance Rd.
    pub rd: f64,
    /// Specular reflectance at normal incidence Rs.
    pub rs: f64,
    /// Phong exponent n (> 1).
    pub n: f64,
}

impl AshikhminShirley {
    /// The diffuse part (sr⁻¹).
    pub fn diffuse(&self, g: &Geometry) -> f64 {
        let a = |c: f64| 1.0 - (1.0 - c / 2.0).powi(5);
        // The product of the two factors first, so that θi ↔ θr gives the same bits.
        28.0 * self.rd / (23.0 * PI) * (1.0 - self.rs) * (a(g.ci) * a(g.cr))
    }

    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let diffuse = self.diffuse(g);
        let Some((cos_h, cos_d)) = g.half() else {
            return diffuse;
        };
        let mx = g.ci.max(g.cr);
        if mx <= 0.0 || cos_h <= 0.0 {
            return diffuse;
        }
        let f = self.rs + (1.0 - self.rs) * (1.0 - cos_d).powi(5);
        diffuse + (self.n + 1.0) / (8.0 * PI) * cos_h.powf(self.n) / (cos_d * mx) * f
    }
}

/// One generalised cosine lobe of Lafortune, Foo, Torrance and Greenberg (1997, "Non-linear
/// approximation of reflectance functions", SIGGRAPH 97), isotropic (Cx = Cy = Cxy):
///
/// q = k · max(0, Cxy (ux vx + uy vy) + Cz uz vz)ⁿ,
///
/// u, v the unit vectors toward the light and the viewer in the surface frame, so ux vx + uy vy
/// = sin θi sin θr cos φr and uz vz = cos θi cos θr. Cxy = −Cz is a Phong lobe about the mirror
/// direction, Cxy < −Cz one whose peak moves off-specular toward grazing, Cxy = 0 a lobe about
/// the normal, and **Cxy = Cz > 0 a retroreflective lobe** cosⁿα about the light (Lafortune's
/// retro lobe); with Cxy slightly above Cz that lobe strengthens toward grazing as (Cxy/Cz)ⁿ.
/// (Lafortune folds the weight into the C's; k is kept apart here for legibility.)
///
/// Limits: the base is at most max(|Cxy|, |Cz|); with n in the thousands (a lobe a degree or
/// two wide) the C's must stay near 1 for q to remain in range, which the presets' tests check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CosineLobe {
    /// Weight k (sr⁻¹).
    pub k: f64,
    /// Cxy = Cx = Cy.
    pub cxy: f64,
    /// Cz.
    pub cz: f64,
    /// Exponent n.
    pub n: f64,
}

impl CosineLobe {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let cos_phi = g.phr.to_radians().cos();
        let base = self.cxy * ((g.si * g.sr) * cos_phi) + self.cz * (g.ci * g.cr);
        if base <= 0.0 {
            return 0.0;
        }
        self.k * base.powf(self.n)
    }
}

/// A rough dielectric interface over a diffuse substrate: the reflection part of Walter,
/// Marschner, Li and Torrance (2007, "Microfacet models for refraction through rough surfaces",
/// EGSR, eqs. 20, 33, 34) with GGX's distribution, its exact Smith masking and the exact
/// unpolarised dielectric Fresnel factor, plus a diffuse substrate seen through the interface:
///
/// q = F(θd) · D(θh) · G1(θi) · G1(θr) / (4 cos θi cos θr)
///   + (ρd/π) · (1 − F(cos θi)) · (1 − F(cos θr)),
///
/// D = a² / (π (cos²θh (a² − 1) + 1)²), G1(θ)/cos θ = 2 / (cos θ + √(a² + (1 − a²) cos²θ)),
/// F = [`fresnel_dielectric`] (index n). The substrate term (light transmitted in at the flat
/// mean surface, scattered diffusely, transmitted out; internal reflections neglected) is our
/// choice of a reciprocal coupling: it dims toward grazing as the Fresnel factor rises, so the
/// surface's glare grows toward grazing while its diffuse part falls — a water film on asphalt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoughDielectric {
    /// GGX roughness a (Walter et al.'s α); "large" means ≳ 0.3.
    pub roughness: f64,
    /// Relative refractive index n (1.33 water).
    pub n: f64,
    /// Albedo of the substrate ρd.
    pub rho_d: f64,
}

impl RoughDielectric {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        // Each pair of θi, θr factors multiplied first: the same bits under θi ↔ θr.
        let base = self.rho_d / PI
            * ((1.0 - fresnel_dielectric(g.ci, self.n)) * (1.0 - fresnel_dielectric(g.cr, self.n)));
        let Some((cos_h, cos_d)) = g.half() else {
            return base;
        };
        let a2 = self.roughness * self.roughness;
        let d = a2 / (PI * (cos_h * cos_h * (a2 - 1.0) + 1.0).powi(2));
        let g1_over_cos = |c: f64| 2.0 / (c + (a2 + (1.0 - a2) * c * c).sqrt());
        base + fresnel_dielectric(cos_d, self.n) * d * (g1_over_cos(g.ci) * g1_over_cos(g.cr)) / 4.0
    }
}

/// A retroreflective lobe of glass beads as an energy-normalised Gaussian in the phase angle α
/// (synthetic; the shape is the brief's suggestion, the laws of width and energy are our
/// choice, motivated by beads whose lit cap and exit pupil shrink in projection toward grazing,
/// so the returned beam spreads, and which shadow one another at grazing):
///
/// q = η · T(x) · exp(−(α/w)²) / (π w²),
/// x = √(cos θi cos θr),  w = w0 · (1 + b (1 − x)),  T(x) = (1 − exp(−x/x0)) / x,
///
/// α and w in radians. For a narrow lobe ∫ exp(−(α/w)²) dω ≈ π w², so the lobe returns the
/// fraction η (1 − exp(−cos θi/x0)) of the incident flux: constant at moderate incidence, cut
/// by mutual shadowing below cos θi ≈ x0. T(x) → 1/x0 as x → 0 (evaluated with `exp_m1`), so q
/// is finite at grazing; the peak at θi = θr grows as 1/cos θi until shadowing takes over. The
/// width grows from w0 at normal incidence to w0 (1 + b) at grazing: a Gaussian, unlike the
/// zoo's Cauchy lobe with a width on the mean angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeadGaussian {
    /// Retroreflected fraction of the incident flux η (away from grazing).
    pub eta: f64,
    /// Width w0 at normal incidence (degrees).
    pub w0: f64,
    /// Relative growth b of the width toward grazing.
    pub b: f64,
    /// Shadowing scale x0 (a cosine).
    pub x0: f64,
}

impl BeadGaussian {
    /// The width w (degrees) at x = √(cos θi cos θr).
    pub fn width(&self, x: f64) -> f64 {
        self.w0 * (1.0 + self.b * (1.0 - x))
    }

    /// T(x) = (1 − exp(−x/x0)) / x, finite at x = 0.
    pub fn shadowing(&self, x: f64) -> f64 {
        if x < 1e-12 * self.x0 {
            1.0 / self.x0
        } else {
            -(-x / self.x0).exp_m1() / x
        }
    }

    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let x = (g.ci * g.cr).sqrt();
        let w = self.width(x).to_radians();
        let t = g.alpha / w;
        self.eta * self.shadowing(x) * (-t * t).exp() / (PI * w * w)
    }
}

#[cfg(test)]
mod tests {
    use super::super::microfacet::beckmann;
    use super::*;

    #[test]
    fn lafortune_retro_lobe_is_a_cosine_power_of_the_phase_angle() {
        let lobe = CosineLobe {
            k: 2.0,
            cxy: 1.0,
            cz: 1.0,
            n: 500.0,
        };
        for (ti, phr, tr) in [(30.0, 3.0, 31.0), (70.0, 0.0, 68.0), (85.0, 10.0, 86.0)] {
            let g = Geometry::new(ti, phr, tr);
            let want = 2.0 * g.cos_alpha().powf(500.0);
            assert!((lobe.q(&g) - want).abs() <= 1e-9 * want, "{ti} {phr} {tr}");
        }
        // Cxy = −Cz: a Phong lobe about the mirror direction, 1 there.
        let mirror = CosineLobe {
            k: 1.0,
            cxy: -1.0,
            cz: 1.0,
            n: 20.0,
        };
        assert!((mirror.q(&Geometry::new(40.0, 180.0, 40.0)) - 1.0).abs() < 1e-12);
        // On the retro side, 100° from the mirror direction: the base is negative, q = 0.
        assert_eq!(mirror.q(&Geometry::new(40.0, 0.0, 60.0)), 0.0);
    }

    #[test]
    fn torrance_sparrow_at_the_mirror_direction() {
        let ts = TorranceSparrow {
            ks: 1.0,
            m: 0.3,
            n: 1.5,
        };
        // At the mirror direction θh = 0 and θd = θ: G = min(1, 2 cos θ / cos θ) = 1.
        for t in [10.0f64, 45.0, 80.0] {
            let c = t.to_radians().cos();
            let want = fresnel_dielectric(c, 1.5) * beckmann(1.0, 0.3) / (4.0 * c * c);
            let got = ts.q(&Geometry::new(t, 180.0, t));
            assert!((got - want).abs() <= 1e-12 * want, "{t}: {got} vs {want}");
        }
        // Off the mirror, where masking binds (θr = 85°, θi = 20° forward), G < 1.
        let g = Geometry::new(20.0, 180.0, 85.0);
        let (ch, cd) = g.half().unwrap();
        let unmasked = fresnel_dielectric(cd, 1.5) * beckmann(ch, 0.3) / (4.0 * g.ci * g.cr);
        assert!(ts.q(&g) < unmasked);
    }

    #[test]
    fn ashikhmin_shirley_diffuse_at_normal_incidence() {
        let a = AshikhminShirley {
            rd: 0.2,
            rs: 0.05,
            n: 10.0,
        };
        let g = Geometry::new(0.0, 0.0, 0.0);
        let want = 28.0 * 0.2 / (23.0 * PI) * 0.95 * (1.0 - 0.5f64.powi(5)).powi(2);
        assert!((a.diffuse(&g) - want).abs() < 1e-15);
        // And the specular part at normal incidence is (n + 1)/(8π) · Rs.
        assert!((a.q(&g) - want - 11.0 / (8.0 * PI) * 0.05).abs() < 1e-12);
    }

    #[test]
    fn the_bead_lobe_returns_the_stated_fraction() {
        let b = BeadGaussian {
            eta: 0.01,
            w0: 1.5,
            b: 1.0,
            x0: 0.05,
        };
        // ∫ q cos θr dω over a cap of 12° about the retro direction at θi = 40°, by the
        // midpoint rule in (α, azimuth about the light) — a frame where the lobe is narrow.
        let ti = 40f64.to_radians();
        let l = [ti.sin(), 0.0, ti.cos()];
        // An orthonormal frame (e1, e2) perpendicular to l.
        let e1 = [ti.cos(), 0.0, -ti.sin()];
        let e2 = [0.0, 1.0, 0.0];
        let (na, nz) = (400, 180);
        let (da, dz) = (12f64.to_radians() / na as f64, 2.0 * PI / nz as f64);
        let mut s = 0.0;
        for i in 0..na {
            let a = (i as f64 + 0.5) * da;
            for j in 0..nz {
                let z = (j as f64 + 0.5) * dz;
                let v: Vec<f64> = (0..3)
                    .map(|k| a.cos() * l[k] + a.sin() * (z.cos() * e1[k] + z.sin() * e2[k]))
                    .collect();
                let tr = v[2].acos().to_degrees();
                let phr = v[1].atan2(v[0]).to_degrees().abs();
                s += b.q(&Geometry::new(40.0, phr, tr)) * v[2] * a.sin() * da * dz;
            }
        }
        let want = 0.01 * -(-ti.cos() / 0.05).exp_m1();
        assert!((s / want - 1.0).abs() < 0.03, "{s} vs {want}");
        // Finite at grazing, wider there.
        assert!(b.q(&Geometry::new(90.0, 0.0, 90.0)).is_finite());
        assert!((b.width(0.0) / b.width(1.0) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn the_dielectric_base_dims_toward_grazing_as_its_glare_rises() {
        let d = RoughDielectric {
            roughness: 0.4,
            n: 1.33,
            rho_d: 0.2,
        };
        // Away from the specular side, at φr = 90: the base dominates and falls.
        let lo = d.q(&Geometry::new(20.0, 90.0, 30.0));
        let hi = d.q(&Geometry::new(85.0, 90.0, 30.0));
        assert!(hi < lo, "{hi} vs {lo}");
        // On the mirror: rises.
        let a = d.q(&Geometry::new(40.0, 180.0, 40.0));
        let b = d.q(&Geometry::new(85.0, 180.0, 85.0));
        assert!(b > 3.0 * a, "{b} vs {a}");
    }
}
