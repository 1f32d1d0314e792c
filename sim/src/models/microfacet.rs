//! Microfacet specular lobes: GGX with Schlick's Fresnel, Beckmann with the dielectric Fresnel.
//!
//! Both are f = D(θh) · F(θd) · G1(θi) · G1(θr) / (4 cos θi cos θr) with separable Smith
//! masking (Walter et al. 2007, "Microfacet models for refraction through rough surfaces",
//! EGSR, eqs. 20, 23), θh the half vector's angle from the normal and θd = α/2 its angle from
//! the light. Written with G1(θ)/cos θ, which stays finite at grazing, the lobe grows toward
//! grazing without diverging — the forward scattering a driver sees.

use std::f64::consts::PI;

use super::Geometry;

/// Walter et al.'s GGX lobe (eqs. 33, 34) with Schlick's Fresnel F0 + (1 − F0)(1 − cos θd)⁵:
/// D = a² / (π (cos²θh (a² − 1) + 1)²), G1(θ)/cos θ = 2 / (cos θ + √(a² + (1 − a²) cos²θ)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ggx {
    /// Weight of the lobe.
    pub ks: f64,
    /// GGX roughness (Walter et al.'s α).
    pub roughness: f64,
    /// Schlick F0.
    pub f0: f64,
}

impl Ggx {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let Some((cos_h, cos_d)) = g.half() else {
            return 0.0;
        };
        let a2 = self.roughness * self.roughness;
        let d = a2 / (PI * (cos_h * cos_h * (a2 - 1.0) + 1.0).powi(2));
        let g1_over_cos = |c: f64| 2.0 / (c + (a2 + (1.0 - a2) * c * c).sqrt());
        let f = self.f0 + (1.0 - self.f0) * (1.0 - cos_d).powi(5);
        self.ks * d * f * g1_over_cos(g.ci) * g1_over_cos(g.cr) / 4.0
    }
}

/// Fresnel reflectance of unpolarised light on a dielectric of relative index n > 1, in the
/// form of Cook and Torrance (1982, "A reflectance model for computer graphics", ACM TOG 1(1),
/// p. 22): with c = cos θd and g = √(n² − 1 + c²),
///
/// F = ½ · ((g − c)/(g + c))² · (1 + ((c(g + c) − 1)/(c(g − c) + 1))²).
///
/// F(c = 1) = ((n − 1)/(n + 1))², F(c = 0) = 1.
pub fn fresnel_dielectric(c: f64, n: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    let g = (n * n - 1.0 + c * c).sqrt();
    let r = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    0.5 * ((g - c) / (g + c)).powi(2) * (1.0 + r * r)
}

/// Beckmann's distribution of microfacet normals (Beckmann and Spizzichino 1963, as normalised
/// in Walter et al. 2007, eq. 25): D = exp(−tan²θh / m²) / (π m² cos⁴θh), ∫ D cos θh dω = 1.
pub fn beckmann(cos_h: f64, m: f64) -> f64 {
    if cos_h <= 0.0 {
        return 0.0;
    }
    let c2 = cos_h * cos_h;
    let t2 = (1.0 - c2) / c2 / (m * m);
    if t2 > 700.0 {
        return 0.0;
    }
    (-t2).exp() / (PI * m * m * c2 * c2)
}

/// [`beckmann`] at `g`'s half vector, with cos θh and cos θd: `(D, cos θh, cos θd)`, or `None`
/// where D vanishes (no half vector, or facets too steep for f64) so a lobe is 0.
pub fn beckmann_half(g: &Geometry, m: f64) -> Option<(f64, f64, f64)> {
    let (cos_h, cos_d) = g.half()?;
    let d = beckmann(cos_h, m);
    (d > 0.0).then_some((d, cos_h, cos_d))
}

/// Smith's masking for Beckmann, Walter et al.'s rational approximation (eq. 27), divided by
/// cos θ: with a = 1/(m tan θ), G1 = (3.535 a + 2.181 a²)/(1 + 2.276 a + 2.577 a²) for a < 1.6,
/// 1 above. Since a/cos θ = 1/(m sin θ), G1/cos θ is finite at θ = 90°.
pub fn beckmann_g1_over_cos(cos_t: f64, sin_t: f64, m: f64) -> f64 {
    if cos_t >= 1.6 * m * sin_t {
        return 1.0 / cos_t;
    }
    let a = cos_t / (m * sin_t);
    (3.535 + 2.181 * a) / (m * sin_t * (1.0 + 2.276 * a + 2.577 * a * a))
}

/// A Cook–Torrance microfacet lobe (Cook and Torrance 1982) with Beckmann's distribution,
/// Smith masking (Walter et al. 2007) and the full unpolarised dielectric Fresnel factor:
///
/// q = ks · D(θh) · F(θd) · G1(θi) · G1(θr) / (4 cos θi cos θr)
///
/// with [`beckmann`], [`fresnel_dielectric`] and [`beckmann_g1_over_cos`]. No retro lobe at all;
/// the Fresnel factor rises from ((n−1)/(n+1))² toward 1 at grazing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CookTorrance {
    /// Weight of the lobe (1 for a clean dielectric interface).
    pub ks: f64,
    /// Beckmann's RMS slope m.
    pub m: f64,
    /// Relative refractive index n (1.33 water, ≈ 1.5 bitumen).
    pub n: f64,
}

impl CookTorrance {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let Some((d, _, cos_d)) = beckmann_half(g, self.m) else {
            return 0.0;
        };
        self.ks
            * d
            * fresnel_dielectric(cos_d, self.n)
            * beckmann_g1_over_cos(g.ci, g.si, self.m)
            * beckmann_g1_over_cos(g.cr, g.sr, self.m)
            / 4.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fresnel from Snell's law and the s and p amplitudes, averaged.
    fn fresnel_snell(cos_i: f64, n: f64) -> f64 {
        let sin_t = (1.0 - cos_i * cos_i).sqrt() / n;
        let cos_t = (1.0 - sin_t * sin_t).sqrt();
        let rs = (cos_i - n * cos_t) / (cos_i + n * cos_t);
        let rp = (n * cos_i - cos_t) / (n * cos_i + cos_t);
        (rs * rs + rp * rp) / 2.0
    }

    #[test]
    fn fresnel_is_the_dielectric_one() {
        for n in [1.33, 1.5] {
            assert!((fresnel_dielectric(1.0, n) - ((n - 1.0) / (n + 1.0)).powi(2)).abs() < 1e-15);
            assert!((fresnel_dielectric(0.0, n) - 1.0).abs() < 1e-15);
            for deg in [10.0, 30.0, 45.0, 60.0, 75.0, 85.0, 89.0] {
                let c = f64::to_radians(deg).cos();
                assert!((fresnel_dielectric(c, n) - fresnel_snell(c, n)).abs() < 1e-12);
            }
        }
        // Glass at 45°: Rs = 0.0920, Rp = 0.0085.
        assert!((fresnel_dielectric(0.5f64.sqrt(), 1.5) - 0.0502).abs() < 2e-4);
    }

    #[test]
    fn beckmann_is_normalised_and_its_masking_continuous() {
        for m in [0.15, 0.35] {
            let n = 20_000;
            let dt = (PI / 2.0) / n as f64;
            let s: f64 = (0..n)
                .map(|i| {
                    let t = (i as f64 + 0.5) * dt;
                    beckmann(t.cos(), m) * t.cos() * t.sin() * 2.0 * PI * dt
                })
                .sum();
            assert!((s - 1.0).abs() < 1e-6, "m = {m}: {s}");
            // The rational approximation meets 1 at a = 1.6.
            let t = (1.0 / (1.6 * m)).atan();
            let below = beckmann_g1_over_cos(t.cos() * (1.0 - 1e-12), t.sin(), m) * t.cos();
            assert!((below - 1.0).abs() < 1e-4);
            assert!(beckmann_g1_over_cos(0.0, 1.0, m).is_finite());
        }
    }

    #[test]
    fn the_mirror_peak_rises_toward_grazing() {
        let ct = CookTorrance {
            ks: 1.0,
            m: 0.2,
            n: 1.33,
        };
        let mut last = 0.0;
        for t in [0.0, 20.0, 40.0, 60.0, 75.0, 85.0, 89.0] {
            let q = ct.q(&Geometry::new(t, 180.0, t));
            assert!(q > last, "θ = {t}: {q} after {last}");
            last = q;
        }
        // At the mirror direction θh = 0, so q·4cos²θ/(D·G1²) is the Fresnel factor.
        let t = 70f64.to_radians();
        let g = Geometry::new(70.0, 180.0, 70.0);
        let f = ct.q(&g) * 4.0
            / (beckmann(1.0, 0.2) * beckmann_g1_over_cos(t.cos(), t.sin(), 0.2).powi(2));
        assert!((f - fresnel_dielectric(t.cos(), 1.33)).abs() < 1e-9);
        assert!(ct.q(&Geometry::new(90.0, 180.0, 90.0)).is_finite());
    }
}
