//! Hapke's bidirectional reflectance with the shadow-hiding opposition effect.

use std::f64::consts::PI;

use super::Geometry;

/// Offset ε added to cos θi + cos θr in the Lommel–Seeliger factor, keeping q finite at
/// θi = θr = 90°.
pub const LS_OFFSET: f64 = 0.002;

/// The Henyey–Greenstein phase function (Henyey and Greenstein 1941, "Diffuse radiation in the
/// galaxy", ApJ 93, 70) in the phase angle g, normalised to ∫ P dω = 4π:
///
/// P(g) = (1 − ξ²) / (1 + 2ξ cos g + ξ²)^(3/2),
///
/// (the scattering angle is π − g), ξ < 0 scattering backward (peak at g = 0), ξ > 0 forward.
pub fn hg_phase(cos_g: f64, xi: f64) -> f64 {
    (1.0 - xi * xi) / (1.0 + 2.0 * xi * cos_g + xi * xi).powf(1.5)
}

/// Hapke's shadow-hiding opposition effect (Hapke 1986, "Bidirectional reflectance spectroscopy
/// 4. The extinction coefficient and the opposition effect", Icarus 67, 264):
///
/// B(g) = B0 / (1 + tan(g/2)/h),
///
/// written here as B0·h/(h + tan(g/2)) with tan(g/2) = √`d2`/√`p2` (`d2`, `p2` as in
/// [`Geometry`]), finite up to g = 180°. A peak at g = 0 of height B0 and half width at half
/// maximum 2·atan h, with a heavy 1/g tail: neither Gaussian nor exponential.
pub fn shoe(d2: f64, p2: f64, b0: f64, h: f64) -> f64 {
    let (s, c) = (d2.sqrt(), p2.sqrt());
    b0 * h * c / (h * c + s)
}

/// Chandrasekhar's H function for isotropic multiple scattering, Hapke's approximation (Hapke
/// 1981, "Bidirectional reflectance spectroscopy 1. Theory", JGR 86, 3039, eq. 13):
/// H(x) = (1 + 2x)/(1 + 2γx), γ = √(1 − w).
pub fn chandrasekhar_h(x: f64, w: f64) -> f64 {
    (1.0 + 2.0 * x) / (1.0 + 2.0 * (1.0 - w).sqrt() * x)
}

/// Hapke's bidirectional reflectance (Hapke 1981, eq. 16, with the opposition term of Hapke
/// 1986) divided by cos θi to make a BRDF: with μ0 = cos θi, μ = cos θr and g the phase angle
/// (gonio's retro angle α),
///
/// q = (w/4π) · 1/(μ0 + μ) · [(1 + B(g)) P(g) + H(μ0) H(μ) − 1],
///
/// a Lommel–Seeliger single-scattering term on a particulate medium of single-scattering albedo
/// w, with the Henyey–Greenstein [`hg_phase`] P, the opposition surge [`shoe`] B and the
/// multiple-scattering [`chandrasekhar_h`]. Symmetric in μ0, μ, hence reciprocal. Departure:
/// μ0 + μ is offset by [`LS_OFFSET`] so q is finite at θi = θr = 90°. No macroscopic roughness
/// correction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hapke {
    /// Single-scattering albedo w.
    pub w: f64,
    /// Henyey–Greenstein asymmetry ξ (< 0 backward).
    pub xi: f64,
    /// Opposition amplitude B0 (0..1 for shadow hiding).
    pub b0: f64,
    /// Opposition width h.
    pub h: f64,
}

impl Hapke {
    /// The single-scattering factor (w/4π)/(μ0 + μ + ε) · P(g), which the opposition effect
    /// multiplies by 1 + B(g).
    pub fn single(&self, g: &Geometry) -> f64 {
        self.w / (4.0 * PI) / (g.ci + g.cr + LS_OFFSET) * hg_phase(g.cos_alpha(), self.xi)
    }

    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let b = shoe(g.d2, g.p2, self.b0, self.h);
        let multiple = chandrasekhar_h(g.ci, self.w) * chandrasekhar_h(g.cr, self.w) - 1.0;
        self.single(g) * (1.0 + b)
            + self.w / (4.0 * PI) / (g.ci + g.cr + LS_OFFSET) * multiple.max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_opposition_peak_is_hapkes() {
        let b = |g: f64| {
            let t = (g.to_radians() / 2.0).tan();
            shoe(4.0 * t * t / (1.0 + t * t), 4.0 / (1.0 + t * t), 0.8, 0.03)
        };
        assert_eq!(b(0.0), 0.8);
        for g in [0.5f64, 2.0, 5.0, 20.0, 60.0, 150.0] {
            let want = 0.8 / (1.0 + (g.to_radians() / 2.0).tan() / 0.03);
            assert!((b(g) / want - 1.0).abs() < 1e-12, "g = {g}");
        }
        // Half maximum at tan(g/2) = h; a 1/g tail: twice the angle, about half the surge.
        assert!((b(2.0 * 0.03f64.atan().to_degrees()) - 0.4).abs() < 1e-12);
        assert!((b(20.0) / b(40.0) - 2.0).abs() < 0.15);
        assert_eq!(shoe(4.0, 0.0, 0.8, 0.03), 0.0);
    }

    #[test]
    fn the_model_carries_the_surge_on_single_scattering() {
        let with = Hapke {
            w: 0.4,
            xi: -0.2,
            b0: 1.0,
            h: 0.04,
        };
        let without = Hapke { b0: 0.0, ..with };
        for (ti, phr, tr) in [(30.0, 0.0, 30.0), (60.0, 10.0, 55.0), (80.0, 90.0, 20.0)] {
            let g = Geometry::new(ti, phr, tr);
            let surge = with.q(&g) - without.q(&g);
            let want = with.single(&g) / (1.0 + g.tan_half_alpha() / 0.04);
            assert!((surge / want - 1.0).abs() < 1e-9, "{ti} {phr} {tr}");
        }
        // At exact retroreflection the single scattering doubles (B0 = 1).
        let g = Geometry::new(40.0, 0.0, 40.0);
        assert!((with.q(&g) - without.q(&g) - with.single(&g)).abs() < 1e-15);
        // H = 1 without scattering; the phase function is normalised over the sphere.
        assert_eq!(chandrasekhar_h(0.7, 0.0), 1.0);
        let n = 100_000;
        let s: f64 = (0..n)
            .map(|i| {
                let g = (i as f64 + 0.5) * PI / n as f64;
                hg_phase(g.cos(), -0.4) * g.sin() * 2.0 * PI * PI / n as f64
            })
            .sum();
        assert!((s / (4.0 * PI) - 1.0).abs() < 1e-6);
        assert!(with.q(&Geometry::new(90.0, 0.0, 90.0)).is_finite());
    }
}
