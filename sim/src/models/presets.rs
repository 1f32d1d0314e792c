//! The preset surfaces: name → (family, terms).
//!
//! Magnitudes aim at road photometry: diffuse asphalt q ≈ 0.02–0.1 sr⁻¹ away from the lobes,
//! markings with ρ ≈ 0.4–0.5 and q ≈ 2–30 sr⁻¹ at the RL 30 m geometry (θi = 88.76°, φr = 0,
//! θr = 87.71°), weakly retroreflective asphalts below 1 sr⁻¹ there.

use super::blind::{BackVectorRetro, BeadRetro, Clearcoat, KaasalainenLs, Sheen, WardGmd};
use super::diffuse::{Lambert, Minnaert, OrenNayar};
use super::fresh::{AshikhminShirley, BeadGaussian, CosineLobe, RoughDielectric, TorranceSparrow};
use super::hapke::Hapke;
use super::microfacet::{CookTorrance, Ggx};
use super::retro::{
    CoherentBackscatter, HgBackscatter, RetroLobe, RetroShape, TwoScaleRetro, VaryingRetro,
};
use super::Term;

/// The original family: Lambert + GGX + exponential retro lobe of fixed width.
const ORIGINAL: &str = "lambert+ggx+exp-retro";

fn lambert(rho: f64) -> Term {
    Term::Lambert(Lambert { rho })
}

fn oren_nayar(rho: f64, sigma: f64) -> Term {
    Term::OrenNayar(OrenNayar { rho, sigma })
}

fn ggx(ks: f64, roughness: f64, f0: f64) -> Term {
    Term::Ggx(Ggx { ks, roughness, f0 })
}

fn lobe(k: f64, cxy: f64, cz: f64, n: f64) -> Term {
    Term::CosineLobe(CosineLobe { k, cxy, cz, n })
}

fn retro(kr: f64, width: f64, shape: RetroShape, grazing: f64) -> Term {
    Term::Retro(RetroLobe {
        kr,
        width,
        shape,
        grazing,
    })
}

/// The preset `name`'s family and terms, `None` for an unknown name.
pub(super) fn build(name: &str) -> Option<(&'static str, Vec<Term>)> {
    Some(match name {
        // --- The original presets (Lambert + GGX + exponential lobe). ---
        // A CIE R2/R3-like dry asphalt: Q0 ≈ 0.07, S1 ≈ 0.9.
        "asphalt" => (
            ORIGINAL,
            vec![
                lambert(0.12),
                ggx(0.8, 0.5, 0.05),
                retro(0.03, 5.0, RetroShape::Gaussian, 0.5),
            ],
        ),
        // White beaded paint, RL ≈ 200 mcd·m⁻²·lx⁻¹.
        "marking" => (
            ORIGINAL,
            vec![
                lambert(0.5),
                ggx(0.3, 0.5, 0.05),
                retro(0.3, 2.0, RetroShape::Gaussian, 1.0),
            ],
        ),
        "marking-cusp" => (
            ORIGINAL,
            vec![
                lambert(0.5),
                ggx(0.3, 0.5, 0.05),
                retro(0.4, 1.5, RetroShape::Cusp, 1.0),
            ],
        ),
        "lambert" => ("lambert", vec![lambert(0.3)]),

        // --- New presets a method may be tuned on. ---
        // Dry polished asphalt: bitumen (n = 1.5) facets of RMS slope 0.35, no retro lobe.
        "glossy-asphalt" => (
            "lambert+cook-torrance",
            vec![
                lambert(0.08),
                Term::CookTorrance(CookTorrance {
                    ks: 1.0,
                    m: 0.35,
                    n: 1.5,
                }),
            ],
        ),
        // Cement concrete: bright rough diffuse (σ = 25°) with a weak sheen.
        "concrete" => (
            "oren-nayar+ggx",
            vec![
                Term::OrenNayar(OrenNayar {
                    rho: 0.3,
                    sigma: 25.0,
                }),
                ggx(0.3, 0.6, 0.04),
            ],
        ),
        // A marking whose lobe is a Lorentzian of fixed width (2°) and plain grazing gain.
        "marking-lorentz" => (
            "lambert+ggx+varying-retro",
            vec![
                lambert(0.5),
                ggx(0.3, 0.5, 0.05),
                Term::VaryingRetro(VaryingRetro {
                    k: 0.4,
                    n: 1.0,
                    w0: 2.0,
                    w90: 2.0,
                    p: 1.0,
                    bump: 0.0,
                    bump_at: 45.0,
                    bump_width: 20.0,
                }),
            ],
        ),
        // A tuning surface whose lobe changes with incidence (added by the completion's
        // developers to have one such case to tune on): it narrows toward grazing, 3° at
        // normal to 1.2° at grazing, with a Cauchy exponent 2 and a strength rise near 70°.
        "marking-narrowing" => (
            "lambert+ggx+varying-retro",
            vec![
                lambert(0.45),
                ggx(0.3, 0.5, 0.05),
                Term::VaryingRetro(VaryingRetro {
                    k: 0.3,
                    n: 2.0,
                    w0: 3.0,
                    w90: 1.2,
                    p: 1.2,
                    bump: 1.0,
                    bump_at: 70.0,
                    bump_width: 15.0,
                }),
            ],
        ),

        // --- Held-out presets, never to be tuned on. ---
        // Wet asphalt: a water film (n = 1.33) on a smoothed texture, no retro lobe, a strong
        // Fresnel rise toward grazing.
        "wet-asphalt" => (
            "lambert+cook-torrance",
            vec![
                lambert(0.05),
                Term::CookTorrance(CookTorrance {
                    ks: 1.0,
                    m: 0.15,
                    n: 1.33,
                }),
            ],
        ),
        // Hapke particulate asphalt: heavy-tailed shadow-hiding opposition peak (HWHM ≈ 3.4°).
        "hapke-asphalt" => (
            "hapke",
            vec![Term::Hapke(Hapke {
                w: 0.35,
                xi: -0.15,
                b0: 1.0,
                h: 0.03,
            })],
        ),
        // Weakly retroreflective rough asphalt: Oren–Nayar + sheen + Henyey–Greenstein backscatter.
        "hg-asphalt" => (
            "oren-nayar+ggx+henyey-greenstein",
            vec![
                Term::OrenNayar(OrenNayar {
                    rho: 0.08,
                    sigma: 30.0,
                }),
                ggx(0.5, 0.5, 0.05),
                Term::HgBackscatter(HgBackscatter { k: 0.15, xi: -0.6 }),
            ],
        ),
        // Beads partly embedded in a rough paint: a generalised Cauchy lobe (n = 1.5) from 1° wide
        // at normal incidence to 3.5° at grazing, its strength bumped ×2.5 at mid incidence.
        "marking-beads" => (
            "oren-nayar+varying-retro",
            vec![
                Term::OrenNayar(OrenNayar {
                    rho: 0.5,
                    sigma: 15.0,
                }),
                Term::VaryingRetro(VaryingRetro {
                    k: 0.6,
                    n: 1.5,
                    w0: 1.0,
                    w90: 3.5,
                    p: 0.8,
                    bump: 1.5,
                    bump_at: 55.0,
                    bump_width: 20.0,
                }),
            ],
        ),
        // A 0.8° Gaussian peak over a 6° exponential one on a white diffuse paint.
        "marking-double" => (
            "lambert+two-scale-retro",
            vec![
                lambert(0.45),
                Term::TwoScaleRetro(TwoScaleRetro {
                    k_narrow: 1.2,
                    w_narrow: 0.8,
                    p_narrow: 1.0,
                    k_broad: 0.15,
                    w_broad: 6.0,
                    p_broad: 1.0,
                }),
            ],
        ),
        // A worn marking: a Minnaert base (k = 0.9, brighter toward grazing) and a
        // coherent-backscatter cusp.
        "marking-worn" => (
            "minnaert+coherent-backscatter",
            vec![
                Term::Minnaert(Minnaert { rho: 0.4, k: 0.9 }),
                Term::CoherentBackscatter(CoherentBackscatter {
                    k: 0.3,
                    hc: 0.02,
                    p: 1.0,
                }),
            ],
        ),

        // --- The fresh set (issue 29), written by a helper from published formulas; not to be
        // read by the method's developer before it is scored. ---
        // Dry dense asphalt: a dark binder with bitumen-like V-groove facets.
        "ts-asphalt" => (
            "lambert+torrance-sparrow",
            vec![
                lambert(0.10),
                Term::TorranceSparrow(TorranceSparrow {
                    ks: 0.35,
                    m: 0.5,
                    n: 1.5,
                }),
            ],
        ),
        // Aged, polished asphalt: Ashikhmin–Shirley with a low exponent over a matte fraction
        // (the model's own diffuse part goes dark toward a grazing observer).
        "aged-asphalt" => (
            "lambert+ashikhmin-shirley",
            vec![
                lambert(0.09),
                Term::AshikhminShirley(AshikhminShirley {
                    rd: 0.12,
                    rs: 0.035,
                    n: 4.0,
                }),
            ],
        ),
        // Damp asphalt: a rough water film over a dark substrate, with dry matte patches.
        "damp-asphalt" => (
            "lambert+walter-dielectric",
            vec![
                lambert(0.06),
                Term::RoughDielectric(RoughDielectric {
                    roughness: 0.4,
                    n: 1.33,
                    rho_d: 0.12,
                }),
            ],
        ),
        // Brushed cement concrete: Lafortune lobes (diffuse, off-specular forward, weak retro).
        "concrete-slab" => (
            "lambert+lafortune",
            vec![
                lambert(0.28),
                lobe(0.1, -1.0, 0.9, 4.0),
                lobe(0.05, 1.0, 1.0, 30.0),
            ],
        ),
        // Thermoplastic marking: Lafortune lobes only, a narrow retro lobe strengthening
        // toward grazing (Cxy a little above Cz).
        "marking-thermo" => (
            "lafortune",
            vec![
                lobe(0.16, 0.0, 1.0, 0.1),
                lobe(0.15, -1.0, 1.0, 8.0),
                lobe(4.0, 1.0008, 1.0, 1500.0),
            ],
        ),
        // Spray paint with drop-on beads: Ashikhmin–Shirley paint, a Gaussian bead lobe.
        "marking-spray" => (
            "ashikhmin-shirley+bead-gaussian",
            vec![
                Term::AshikhminShirley(AshikhminShirley {
                    rd: 0.55,
                    rs: 0.05,
                    n: 6.0,
                }),
                Term::BeadGaussian(BeadGaussian {
                    eta: 0.009,
                    w0: 1.0,
                    b: 2.0,
                    x0: 0.05,
                }),
            ],
        ),

        // --- The blind set, written by a helper from published formulas; scored before the
        // method's developer read it. ---
        // Porous asphalt: a dark, dusty open texture as a Lommel–Seeliger + Lambert medium with
        // an opposition surge and phase darkening.
        "porous-asphalt" => (
            "kaasalainen-ls",
            vec![Term::KaasalainenLs(KaasalainenLs {
                w: 0.5,
                c: 0.3,
                a0: 0.6,
                d: 0.08,
                k: -0.25,
            })],
        ),
        // Polished asphalt: worn, smoothed aggregate tops (a Ward lobe without Fresnel or
        // masking) over a dark matte binder.
        "polished-asphalt" => (
            "lambert+ward-gmd",
            vec![
                lambert(0.09),
                Term::WardGmd(WardGmd {
                    rho_s: 0.08,
                    a: 0.08,
                }),
            ],
        ),
        // Stone mastic asphalt: a rough diffuse mastic with a thin binder film (clearcoat).
        "sma-asphalt" => (
            "oren-nayar+clearcoat",
            vec![
                oren_nayar(0.11, 25.0),
                Term::Clearcoat(Clearcoat {
                    weight: 1.0,
                    gloss: 0.3,
                }),
            ],
        ),
        // Brushed cement concrete: rough diffuse with a fibre-like sheen of the brushed ridges.
        "brushed-concrete" => (
            "oren-nayar+sheen",
            vec![
                oren_nayar(0.2, 30.0),
                Term::Sheen(Sheen { k: 0.1, r: 0.35 }),
            ],
        ),
        // Structured agglomerate marking: rough white binder, drop-on glass beads.
        "marking-agglomerate" => (
            "oren-nayar+bead-retro",
            vec![oren_nayar(0.5, 20.0), Term::BeadRetro(BeadRetro { k: 0.6 })],
        ),
        // Preformed tape: white polymer under a glossy top coat, retroreflecting facets.
        "marking-tape" => (
            "lambert+clearcoat+back-vector-retro",
            vec![
                lambert(0.5),
                Term::Clearcoat(Clearcoat {
                    weight: 0.5,
                    gloss: 0.7,
                }),
                Term::BackVectorRetro(BackVectorRetro {
                    rho_b: 0.006,
                    a: 0.2,
                }),
            ],
        ),
        // Profiled marking: rough paint ribs with beads on their flanks and facet retroreflection.
        "marking-profiled" => (
            "oren-nayar+bead-retro+back-vector-retro",
            vec![
                oren_nayar(0.45, 25.0),
                Term::BeadRetro(BeadRetro { k: 0.25 }),
                Term::BackVectorRetro(BackVectorRetro {
                    rho_b: 0.004,
                    a: 0.3,
                }),
            ],
        ),
        _ => return None,
    })
}
