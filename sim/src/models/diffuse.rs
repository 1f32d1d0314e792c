//! Diffuse bases: Lambert, Oren–Nayar, Minnaert.

use std::f64::consts::PI;

use super::Geometry;

/// Lambert's law: q = ρ/π.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lambert {
    /// Albedo ρ.
    pub rho: f64,
}

impl Lambert {
    /// q (sr⁻¹).
    pub fn q(&self, _g: &Geometry) -> f64 {
        self.rho / PI
    }
}

/// Offset ε in Oren–Nayar's tan β = sin β / (cos β + ε), keeping q finite at θi = θr = 90°.
pub const OREN_NAYAR_OFFSET: f64 = 0.002;

/// Rough diffuse surface of V-cavities with Gaussian slopes, the qualitative model of Oren and
/// Nayar (1994, "Generalization of Lambert's reflectance model", SIGGRAPH 94, eq. 30):
///
/// q = (ρ/π) · [A + B · max(0, cos(φi − φr)) · sin a · tan b],
/// A = 1 − 0.5 σ²/(σ² + 0.33), B = 0.45 σ²/(σ² + 0.09), a = max(θi, θr), b = min(θi, θr),
///
/// σ the slope standard deviation in radians. In Oren–Nayar's azimuths φi − φr = 0 when light and
/// viewer are on the same side, which is gonio's φr = 0, so cos(φi − φr) = cos φr: the surface
/// backscatters (brighter toward the retro side), more so toward grazing. The formula is
/// symmetric in θi, θr through max/min, hence reciprocal; σ = 0 gives Lambert.
///
/// Departure from the paper: tan b is taken as sin b / (cos b + ε), ε = [`OREN_NAYAR_OFFSET`]
/// (under 1 % different while b < 78°), so that q stays finite at θi = θr = 90°.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrenNayar {
    /// Albedo ρ.
    pub rho: f64,
    /// Slope standard deviation σ (degrees).
    pub sigma: f64,
}

impl OrenNayar {
    /// Oren–Nayar's (A, B).
    pub fn ab(&self) -> (f64, f64) {
        let s2 = self.sigma.to_radians().powi(2);
        (1.0 - 0.5 * s2 / (s2 + 0.33), 0.45 * s2 / (s2 + 0.09))
    }

    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let (a, b) = self.ab();
        let cos_phi = g.phr.to_radians().cos().max(0.0);
        // a = max(θi, θr): sin a; b = min(θi, θr): tan b.
        let (sin_a, sin_b, cos_b) = if g.ti >= g.tr {
            (g.si, g.sr, g.cr)
        } else {
            (g.sr, g.si, g.ci)
        };
        self.rho / PI * (a + b * cos_phi * sin_a * sin_b / (cos_b + OREN_NAYAR_OFFSET))
    }
}

/// Offset c in Minnaert's cosines, keeping q finite at 90° when k < 1.
pub const MINNAERT_OFFSET: f64 = 0.005;

/// Minnaert's limb-darkening law (Minnaert 1941, "The reciprocity principle in lunar
/// photometry", ApJ 93, 403): a reciprocal generalisation of Lambert,
///
/// q = (ρn/π) · (cos θi · cos θr)^(k − 1),
///
/// k = 1 Lambert, k < 1 brighter toward grazing (flattened, dusty surfaces), k > 1 darker. The
/// cosines are offset, (cos θ + c)/(1 + c) with c = [`MINNAERT_OFFSET`], so q stays finite at 90°
/// for k < 1 (and the value at normal incidence is unchanged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Minnaert {
    /// Normal albedo ρn.
    pub rho: f64,
    /// Minnaert exponent k.
    pub k: f64,
}

impl Minnaert {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let c = MINNAERT_OFFSET;
        let mu = (g.ci + c) * (g.cr + c) / ((1.0 + c) * (1.0 + c));
        self.rho / PI * mu.powf(self.k - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn at(ti: f64, phr: f64, tr: f64) -> Geometry {
        Geometry::new(ti, phr, tr)
    }

    #[test]
    fn oren_nayar_with_smooth_facets_is_lambert() {
        let on = OrenNayar {
            rho: 0.3,
            sigma: 0.0,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..1000 {
            let g = at(
                rng.gen_range(0.0..=90.0),
                rng.gen_range(0.0..=180.0),
                rng.gen_range(0.0..=90.0),
            );
            assert_eq!(on.q(&g), 0.3 / PI);
        }
    }

    #[test]
    fn oren_nayar_follows_its_formula_and_backscatters() {
        let on = OrenNayar {
            rho: 0.2,
            sigma: 20.0,
        };
        let s2 = 20f64.to_radians().powi(2);
        let (a, b) = (1.0 - 0.5 * s2 / (s2 + 0.33), 0.45 * s2 / (s2 + 0.09));
        assert_eq!(on.ab(), (a, b));
        // θi = 50, θr = 30, φr = 40: a = 50°, b = 30° (far from the regularised range).
        let want = 0.2 / PI
            * (a + b
                * 40f64.to_radians().cos()
                * 50f64.to_radians().sin()
                * 30f64.to_radians().tan());
        assert!((on.q(&at(50.0, 40.0, 30.0)) / want - 1.0).abs() < 0.01);
        // The specular side (cos φr ≤ 0) sees the A term only.
        assert!((on.q(&at(50.0, 120.0, 30.0)) - 0.2 / PI * a).abs() < 1e-15);
        for t in [10.0, 45.0, 80.0] {
            assert!(on.q(&at(t, 0.0, t)) > on.q(&at(t, 180.0, t)));
        }
        assert!(on.q(&at(90.0, 0.0, 90.0)).is_finite());
    }

    #[test]
    fn minnaert_follows_its_cosine_law() {
        let lambert = Minnaert { rho: 0.4, k: 1.0 };
        assert_eq!(lambert.q(&at(70.0, 10.0, 20.0)), 0.4 / PI);
        let m = Minnaert { rho: 0.4, k: 0.8 };
        let c = MINNAERT_OFFSET;
        let mu = |t: f64| (t.to_radians().cos() + c) / (1.0 + c);
        let ratio = m.q(&at(80.0, 50.0, 60.0)) / m.q(&at(20.0, 50.0, 10.0));
        let want = (mu(80.0) * mu(60.0) / (mu(20.0) * mu(10.0))).powf(-0.2);
        assert!((ratio / want - 1.0).abs() < 1e-12);
        assert!((m.q(&at(0.0, 0.0, 0.0)) - 0.4 / PI).abs() < 1e-15);
        assert!(m.q(&at(90.0, 0.0, 90.0)).is_finite());
    }
}
