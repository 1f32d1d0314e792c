//! Retroreflective lobes on the phase (retro) angle α between the lighting and viewing
//! directions.
//!
//! Beaded road markings send light back toward the source in a peak a degree or a few wide,
//! stronger toward grazing; measurements (Belcour, Pacanowski, Delahaie, Laville-Geay and
//! Eupherte 2014, "Bidirectional reflectance distribution function measurements and analysis of
//! retroreflective materials", JOSA A 31(12), 2561; Spieringhs, Audenaert, Smet, Heynderickx and
//! Hanselaer 2023, "Road marking BRDF model applicable for a wide range of incident illumination
//! conditions", JOSA A 40(3), 590) show peaks whose shape and width differ from material to
//! material and change with incidence. The lobes below are functions of α and of symmetric
//! functions of θi and θr, hence reciprocal. Except for [`CoherentBackscatter`] and
//! [`HgBackscatter`], whose profiles are published formulas, the incidence laws are synthetic:
//! chosen to be plausible and unlike the exponential lobe the completion method assumes.

use std::f64::consts::PI;

use super::Geometry;

/// Offset c in the grazing gain, keeping it finite at 90°.
pub const GRAZING_OFFSET: f64 = 0.005;

/// The grazing gain ((1 + c)² / ((cos θi + c)(cos θr + c)))^(p/2): 1 at normal incidence and
/// viewing, growing toward grazing as bead retroreflection does (c = [`GRAZING_OFFSET`]).
pub fn grazing_gain(g: &Geometry, p: f64) -> f64 {
    let c = GRAZING_OFFSET;
    ((1.0 + c) * (1.0 + c) / ((g.ci + c) * (g.cr + c))).powf(p / 2.0)
}

/// Shape of [`RetroLobe`] as a function of α.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RetroShape {
    /// exp(−(α/w)²).
    Gaussian,
    /// exp(−α/w): a cusp at α = 0, as some bead mixes show.
    Cusp,
}

/// The lobe the completion method was designed on: k · L(α) · [`grazing_gain`] with L Gaussian
/// exp(−(α/w)²) or cusp exp(−α/w) of fixed width w — a Phong-like lobe "adapted for
/// retroreflectivity" (cf. the retroreflective lobes of Belcour et al. 2014).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetroLobe {
    /// Peak at normal incidence (sr⁻¹).
    pub kr: f64,
    /// Width w (degrees).
    pub width: f64,
    /// Shape.
    pub shape: RetroShape,
    /// Grazing exponent p.
    pub grazing: f64,
}

impl RetroLobe {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let x = g.alpha_deg() / self.width;
        let lobe = match self.shape {
            RetroShape::Gaussian => (-x * x).exp(),
            RetroShape::Cusp => (-x).exp(),
        };
        self.kr * lobe * grazing_gain(g, self.grazing)
    }
}

/// A generalised Cauchy (Student-t-like) retro lobe whose width and strength both change with
/// the mean incidence m = (θi + θr)/2 (a synthetic law, motivated by beads partly embedded in
/// paint: the lit cap and the exit pupil of each bead change with incidence, so the peak widens
/// toward grazing and its efficiency peaks in between):
///
/// q = S(m) · (1 + (α/w(m))²)^(−n),
/// w(m) = w0 + (w90 − w0) sin²m,
/// S(m) = k · ((1 + c)/(cos m + c))^p · (1 + b · exp(−((m − m0)/s)²)),
///
/// c = [`GRAZING_OFFSET`]. n = 1 is a Lorentzian; the tails fall as α^(−2n), much heavier than
/// the exponential lobe's. m is symmetric in θi, θr, so the lobe is reciprocal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VaryingRetro {
    /// Strength k at normal incidence without the bump (sr⁻¹).
    pub k: f64,
    /// Cauchy exponent n.
    pub n: f64,
    /// Width at normal incidence w0 (degrees).
    pub w0: f64,
    /// Width at grazing w90 (degrees).
    pub w90: f64,
    /// Grazing exponent p.
    pub p: f64,
    /// Height b of the mid-incidence bump in strength.
    pub bump: f64,
    /// Mean incidence m0 of the bump (degrees).
    pub bump_at: f64,
    /// Width s of the bump (degrees).
    pub bump_width: f64,
}

impl VaryingRetro {
    /// The width w(m) (degrees) at mean incidence `m` (degrees).
    pub fn width(&self, m: f64) -> f64 {
        self.w0 + (self.w90 - self.w0) * m.to_radians().sin().powi(2)
    }

    /// The peak value S(m) (sr⁻¹) at mean incidence `m` (degrees).
    pub fn strength(&self, m: f64) -> f64 {
        let c = GRAZING_OFFSET;
        let gain = ((1.0 + c) / (m.to_radians().cos().max(0.0) + c)).powf(self.p);
        let x = (m - self.bump_at) / self.bump_width;
        self.k * gain * (1.0 + self.bump * (-x * x).exp())
    }

    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let m = (g.ti + g.tr) / 2.0;
        let x = g.alpha_deg() / self.width(m);
        self.strength(m) * (1.0 + x * x).powf(-self.n)
    }
}

/// A narrow Gaussian retro peak over a broad exponential one (synthetic: two bead populations,
/// or beads over a retroreflective binder), each with its own grazing gain:
///
/// q = kn · exp(−(α/wn)²) · G(pn) + kb · exp(−α/wb) · G(pb),
///
/// G = [`grazing_gain`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoScaleRetro {
    /// Narrow peak at normal incidence (sr⁻¹).
    pub k_narrow: f64,
    /// Narrow width wn (degrees).
    pub w_narrow: f64,
    /// Narrow grazing exponent.
    pub p_narrow: f64,
    /// Broad peak at normal incidence (sr⁻¹).
    pub k_broad: f64,
    /// Broad width wb (degrees).
    pub w_broad: f64,
    /// Broad grazing exponent.
    pub p_broad: f64,
}

impl TwoScaleRetro {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        let a = g.alpha_deg();
        let xn = a / self.w_narrow;
        self.k_narrow * (-xn * xn).exp() * grazing_gain(g, self.p_narrow)
            + self.k_broad * (-a / self.w_broad).exp() * grazing_gain(g, self.p_broad)
    }
}

/// The coherent-backscatter opposition peak (Akkermans, Wolf, Maynard and Maret 1988,
/// "Theoretical study of the coherent backscattering of light by disordered media", J. Phys.
/// France 49, 77; in the form of Hapke 2002, "Bidirectional reflectance spectroscopy 5. The
/// coherent backscatter opposition effect and anisotropic scattering", Icarus 157, 523): with
/// ζ = tan(α/2)/hc,
///
/// B_C(α) = (1 + (1 − e^(−ζ))/ζ) / (2 (1 + ζ)²),
///
/// B_C(0) = 1, a cusp at α = 0 and a ζ⁻² tail. Here q = k · B_C(α) · [`grazing_gain`] (the gain is
/// our addition, so that a marking's retroreflection grows toward grazing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoherentBackscatter {
    /// Peak at normal incidence (sr⁻¹).
    pub k: f64,
    /// Angular width hc.
    pub hc: f64,
    /// Grazing exponent p.
    pub p: f64,
}

/// B_C as a function of ζ = tan(α/2)/hc (see [`CoherentBackscatter`]).
pub fn coherent_backscatter(zeta: f64) -> f64 {
    if !zeta.is_finite() {
        return 0.0;
    }
    // (1 − e^(−ζ))/ζ → 1 at ζ = 0; exp_m1 keeps the digits there.
    let f = if zeta < 1e-12 {
        1.0
    } else {
        -(-zeta).exp_m1() / zeta
    };
    (1.0 + f) / (2.0 * (1.0 + zeta) * (1.0 + zeta))
}

impl CoherentBackscatter {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        self.k * coherent_backscatter(g.tan_half_alpha() / self.hc) * grazing_gain(g, self.p)
    }
}

/// A Henyey–Greenstein lobe in the phase angle (Henyey and Greenstein 1941, "Diffuse radiation
/// in the galaxy", ApJ 93, 70) with backward asymmetry ξ < 0, as a BRDF term:
///
/// q = k · (1 − ξ²) / (4π (1 + 2ξ cos α + ξ²)^(3/2)),
///
/// the phase function normalised over the sphere, so the term adds at most k to ρ(θi). A broad
/// backscatter with no width parameter but ξ: the weak retroreflection of a rough asphalt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HgBackscatter {
    /// Weight k.
    pub k: f64,
    /// Asymmetry ξ (< 0 backward).
    pub xi: f64,
}

impl HgBackscatter {
    /// q (sr⁻¹).
    pub fn q(&self, g: &Geometry) -> f64 {
        self.k * super::hapke::hg_phase(g.cos_alpha(), self.xi) / (4.0 * PI)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The geometry at θi = θr = θ with retro angle `alpha` (degrees), reached by turning φr.
    fn at_alpha(theta: f64, alpha: f64) -> Geometry {
        Geometry::new(theta, super::super::phr_at_alpha(theta, alpha), theta)
    }

    #[test]
    fn at_alpha_reaches_the_angle() {
        for (t, a) in [(30.0, 2.0), (85.0, 0.5), (60.0, 15.0)] {
            assert!((at_alpha(t, a).alpha_deg() - a).abs() < 1e-9);
        }
    }

    #[test]
    fn the_varying_lobe_widens_and_changes_strength_with_incidence() {
        let v = VaryingRetro {
            k: 0.6,
            n: 1.5,
            w0: 1.0,
            w90: 3.5,
            p: 0.8,
            bump: 1.5,
            bump_at: 55.0,
            bump_width: 20.0,
        };
        // The half width at half maximum, found by bisection on α at θi = θr (so m is fixed),
        // matches w(m) √(2^(1/n) − 1).
        let hwhm = |theta: f64| {
            let peak = v.q(&at_alpha(theta, 0.0));
            let (mut lo, mut hi) = (0.0, 30.0);
            for _ in 0..60 {
                let mid = (lo + hi) / 2.0;
                if v.q(&at_alpha(theta, mid)) > peak / 2.0 {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            lo
        };
        let (h30, h85) = (hwhm(30.0), hwhm(85.0));
        let factor = (2f64.powf(1.0 / 1.5) - 1.0).sqrt();
        assert!((h30 - v.width(30.0) * factor).abs() < 1e-6);
        assert!((h85 - v.width(85.0) * factor).abs() < 1e-6);
        assert!(h85 > 2.0 * h30, "{h30} {h85}");
        // The strength relative to the plain grazing gain peaks at m0.
        let rel = |m: f64| v.strength(m) / VaryingRetro { bump: 0.0, ..v }.strength(m);
        assert!(rel(55.0) > rel(30.0) && rel(55.0) > rel(85.0));
        assert!((rel(55.0) - 2.5).abs() < 1e-12);
        // A Lorentzian tail: far out, doubling α divides the lobe by 2^(2n).
        let tail = v.q(&at_alpha(30.0, 20.0)) / v.q(&at_alpha(30.0, 40.0));
        assert!((tail / 2f64.powf(3.0) - 1.0).abs() < 0.05, "{tail}");
    }

    #[test]
    fn the_double_lobe_has_two_scales() {
        let d = TwoScaleRetro {
            k_narrow: 1.2,
            w_narrow: 0.8,
            p_narrow: 1.0,
            k_broad: 0.15,
            w_broad: 6.0,
            p_broad: 1.0,
        };
        let l = |a: f64| d.q(&at_alpha(60.0, a));
        // Steep near α = 0: one Gaussian or exponential this steep (a drop of 3× within 2°) would
        // have fallen by ≥ e^3.3 ≈ 27× between 4° and 10°; the broad lobe falls by e = 2.7.
        assert!(l(0.0) / l(2.0) > 3.0);
        let far = l(4.0) / l(10.0);
        assert!(far < 4.0 && far > 2.0, "{far}");
        // At α = 0 the two peaks add.
        let gain = grazing_gain(&at_alpha(60.0, 0.0), 1.0);
        assert!((l(0.0) - 1.35 * gain).abs() < 1e-12);
    }

    #[test]
    fn the_coherent_peak_is_akkermans() {
        assert_eq!(coherent_backscatter(0.0), 1.0);
        let z: f64 = 0.7;
        let want = (1.0 + (1.0 - (-z).exp()) / z) / (2.0 * (1.0 + z).powi(2));
        assert!((coherent_backscatter(z) - want).abs() < 1e-15);
        let mut last = 1.0;
        for z in [1e-9, 0.01, 0.1, 1.0, 10.0, 1e6] {
            let b = coherent_backscatter(z);
            assert!(b < last && b > 0.0);
            last = b;
        }
        // The ζ⁻² tail.
        assert!((coherent_backscatter(1e3) * 2e6 - 1.0).abs() < 0.01);
        assert_eq!(coherent_backscatter(f64::INFINITY), 0.0);
    }

    #[test]
    fn the_hg_lobe_peaks_backward_by_its_formula() {
        let h = HgBackscatter { k: 0.3, xi: -0.5 };
        let back = h.q(&at_alpha(40.0, 0.0));
        assert!((back - 0.3 * 0.75 / (4.0 * PI * 0.125)).abs() < 1e-12);
        let fwd = h.q(&Geometry::new(80.0, 180.0, 80.0));
        let cos_g = (160f64).to_radians().cos();
        let want = 0.3 * 0.75 / (4.0 * PI * (1.25 - cos_g).powf(1.5));
        assert!((fwd - want).abs() < 1e-12 && fwd < back / 10.0);
    }
}
