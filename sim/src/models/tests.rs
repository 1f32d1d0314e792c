//! Properties every preset must have, and the presets' magnitudes.

use std::collections::HashSet;
use std::f64::consts::PI;

use rand::{Rng, SeedableRng};

use super::*;

/// The RL 30 m geometry (EN 1436): illumination 1.24° and observation 2.29° above the surface.
const RL30: (f64, f64, f64) = (88.76, 0.0, 87.71);

fn presets() -> impl Iterator<Item = Model> {
    Model::PRESETS.iter().map(|n| Model::preset(n).unwrap())
}

fn rl30(m: &Model) -> f64 {
    m.q(RL30.0, RL30.1, RL30.2)
}

#[test]
fn the_lists_are_consistent() {
    let all: HashSet<_> = Model::PRESETS.iter().collect();
    assert_eq!(all.len(), Model::PRESETS.len(), "duplicate preset");
    for name in Model::PRESETS {
        assert_eq!(Model::preset(name).unwrap().name, name);
    }
    assert!(Model::preset("gravel").is_none());
    let tuning: HashSet<_> = Model::TUNING.iter().collect();
    let held: HashSet<_> = Model::HELD_OUT.iter().collect();
    assert!(tuning.is_subset(&all) && held.is_subset(&all));
    assert!(tuning.is_disjoint(&held));
    for old in ["asphalt", "marking", "marking-cusp"] {
        assert!(tuning.contains(&old));
    }
    assert!(Model::TUNING.len() >= 5);
    assert!(Model::HELD_OUT.len() >= 6);
    let families: HashSet<_> = Model::HELD_OUT
        .iter()
        .map(|n| Model::preset(n).unwrap().family)
        .collect();
    assert!(families.len() >= 4, "{families:?}");
    // The held-out families are not the one the completion method was designed on.
    assert!(!families.contains(Model::preset("asphalt").unwrap().family));
}

#[test]
fn every_preset_is_reciprocal_and_non_negative() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for m in presets() {
        let name = &m.name;
        let check = |ti: f64, phr: f64, tr: f64| {
            let (a, b) = (m.q(ti, phr, tr), m.q(tr, phr, ti));
            assert!(a >= 0.0 && a.is_finite(), "{name} q({ti},{phr},{tr}) = {a}");
            assert!(
                (a - b).abs() <= 1e-12 * a.abs().max(b.abs()),
                "{name} at ({ti},{phr},{tr}): {a} vs {b}"
            );
        };
        for _ in 0..20_000 {
            check(
                rng.gen_range(0.0..=90.0),
                rng.gen_range(0.0..=180.0),
                rng.gen_range(0.0..=90.0),
            );
        }
        // Exactly at grazing, at α = 0 and at the corners.
        for phr in [0.0, 1e-9, 30.0, 90.0, 179.0, 180.0] {
            for t in [0.0, 10.0, 60.0, 88.76, 89.999, 90.0] {
                check(90.0, phr, t);
                check(t, phr, t);
            }
        }
        check(0.0, 0.0, 0.0);
    }
}

#[test]
fn energy_is_conserved() {
    for m in presets() {
        for ti in [0.0, 30.0, 60.0, 80.0, 85.0, 89.0, 90.0] {
            let r = m.rho(ti);
            assert!(r > 0.0 && r <= 1.0, "{}: ρ({ti}) = {r}", m.name);
        }
    }
    let l = Model::preset("lambert").unwrap();
    assert!((l.rho(40.0) - 0.3).abs() < 1e-3);
}

#[test]
fn magnitudes_are_those_of_roads() {
    for m in presets() {
        let (q, r0) = (rl30(&m), m.rho(0.0));
        if m.name.starts_with("marking") {
            // Retroreflective markings: RL from ~50 to ~650 mcd·m⁻²·lx⁻¹.
            assert!((2.0..=30.0).contains(&q), "{}: q(RL30) = {q}", m.name);
            assert!((0.3..=0.7).contains(&r0), "{}: ρ(0) = {r0}", m.name);
        } else if m.name.ends_with("asphalt") {
            assert!(q < 1.5, "{}: q(RL30) = {q}", m.name);
            // Diffuse luminance coefficient away from lobes and grazing.
            let diffuse = m.q(20.0, 90.0, 30.0);
            assert!((0.015..=0.1).contains(&diffuse), "{}: {diffuse}", m.name);
        }
    }
}

#[test]
fn the_surfaces_without_a_lobe_have_no_retro_peak() {
    // q at the retro direction is not above all of its neighbours 5° away.
    let peaked = |m: &Model, t: f64| {
        let at = m.q(t, 0.0, t);
        let g = phr_at_alpha(t, 5.0);
        let around = [m.q(t, 0.0, t - 5.0), m.q(t, 0.0, t + 5.0), m.q(t, g, t)];
        around.iter().all(|&n| n < at)
    };
    for name in ["glossy-asphalt", "wet-asphalt"] {
        let m = Model::preset(name).unwrap();
        for t in [10.0, 30.0, 50.0, 70.0, 80.0] {
            assert!(!peaked(&m, t), "{name} at {t}");
        }
        // And it rises toward grazing on the specular side.
        assert!(m.q(85.0, 180.0, 85.0) > 5.0 * m.q(40.0, 180.0, 40.0));
    }
    // The test has teeth: the markings and the opposition surge peak there.
    for name in [
        "marking",
        "marking-beads",
        "marking-double",
        "hapke-asphalt",
    ] {
        let m = Model::preset(name).unwrap();
        for t in [30.0, 70.0] {
            assert!(peaked(&m, t), "{name} at {t}");
        }
    }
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
        let q = rl30(&m);
        assert!((5.0..=15.0).contains(&q), "{name}: q = {q}");
        // The retro lobe is narrow: a few degrees off, it has mostly gone.
        assert!(m.q(88.76, 0.0, 80.0) < 0.3 * q);
    }
    let m = Model::preset("marking").unwrap();
    assert_eq!(m.terms[0], Term::Lambert(diffuse::Lambert { rho: 0.5 }));
}

#[test]
fn the_geometry_is_the_vector_one() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..1000 {
        let (ti, phr, tr): (f64, f64, f64) = (
            rng.gen_range(0.0..=90.0),
            rng.gen_range(0.0..=180.0),
            rng.gen_range(0.0..=90.0),
        );
        let (a, b, p) = (ti.to_radians(), tr.to_radians(), phr.to_radians());
        let l = [a.sin(), 0.0, a.cos()];
        let v = [b.sin() * p.cos(), b.sin() * p.sin(), b.cos()];
        let dot = l[0] * v[0] + l[1] * v[1] + l[2] * v[2];
        let g = Geometry::new(ti, phr, tr);
        assert!((g.cos_alpha() - dot).abs() < 1e-12);
        assert!((g.d2 - (2.0 - 2.0 * dot)).abs() < 1e-12);
        assert!((g.p2 - (2.0 + 2.0 * dot)).abs() < 1e-12);
        if let Some((cos_h, cos_d)) = g.half() {
            let n = g.p2.sqrt();
            assert!((cos_h - (l[2] + v[2]) / n).abs() < 1e-9);
            assert!((cos_d - (g.alpha / 2.0).cos()).abs() < 1e-12);
        }
    }
    assert!(retro_angle(40.0, 0.0, 40.0).abs() < 1e-12);
    assert!((retro_angle(40.0, 180.0, 40.0) - 80.0).abs() < 1e-9);
    assert!((retro_angle(RL30.0, RL30.1, RL30.2) - 1.05).abs() < 1e-9);
}

#[test]
#[ignore = "prints the preset table"]
fn print_presets() {
    for m in presets() {
        let list = if Model::TUNING.contains(&m.name.as_str()) {
            "tuning"
        } else if Model::HELD_OUT.contains(&m.name.as_str()) {
            "held-out"
        } else if Model::FRESH.contains(&m.name.as_str()) {
            "fresh"
        } else if Model::BLIND.contains(&m.name.as_str()) {
            "blind"
        } else {
            "-"
        };
        let rho_max = (0..=90).map(|t| m.rho(t as f64)).fold(0.0, f64::max);
        println!(
            "{:16} {:9} {:34} q(RL30) = {:8.4}  RL = {:6.1}  ρ(0) = {:.3}  ρ(85) = {:.3}  ρ(89) = {:.3}  ρ(90) = {:.3}  max ρ = {:.3}  q(20,90,30) = {:.4}  Q0 = {:.4}  S1 = {:.3}",
            m.name,
            list,
            m.family,
            rl30(&m),
            1e3 * rl30(&m) * RL30.0.to_radians().cos(),
            m.rho(0.0),
            m.rho(85.0),
            m.rho(89.0),
            m.rho(90.0),
            rho_max,
            m.q(20.0, 90.0, 30.0),
            cie::q0(&m),
            cie::s1(&m)
        );
    }
}

/// `marking-double`'s narrow peak (0.8° wide) lies inside the 2.5° retro cone that no plan may
/// enter. Its twin without that peak differs from it, on every point a plan can reach (θi to
/// 85°, θr to 89°, a 1° × 2.5° mesh), by far less than the 2 % noise of the harnesses (at most
/// 0.06 %), yet at the RL 30 m geometry (α = 1.05°) the twin reads q = 3.80 sr⁻¹ against
/// 10.02. No completion of measured data can tell the two apart, and whatever value a table
/// holds there is at least 45 % off on one of them (5.51, the value equally far from both).
/// The twin is the family the default method was designed on (an exponential lobe on a
/// Lambert base). This is the measurement behind the RL 30 m rows of docs/accuracy.md for
/// this surface.
#[test]
fn marking_double_is_its_broad_lobe_alone_wherever_a_plan_reaches() {
    let double = Model::preset("marking-double").unwrap();
    let mut twin = double.clone();
    let mut narrow = 0;
    for t in &mut twin.terms {
        if let Term::TwoScaleRetro(r) = t {
            r.k_narrow = 0.0;
            narrow += 1;
        }
    }
    assert_eq!(narrow, 1, "marking-double has one two-scale lobe");
    let mut worst: f64 = 0.0;
    for i in 0..=34 {
        let ti = 2.5 * i as f64;
        for j in 0..=72 {
            let phr = 2.5 * j as f64;
            for tr in 0..=89 {
                let tr = tr as f64;
                if Geometry::new(ti, phr, tr).alpha_deg() < 2.5 {
                    continue;
                }
                worst = worst.max(double.q(ti, phr, tr) / twin.q(ti, phr, tr) - 1.0);
            }
        }
    }
    assert!(
        worst < 1e-3,
        "the twins differ by {worst} somewhere reachable"
    );
    let (a, b) = (rl30(&double), rl30(&twin));
    assert!(b < 0.5 * a, "RL 30 m: {a} and twin {b}");
}

// --- The fresh held-out set (issue 29). ---

fn fresh() -> impl Iterator<Item = Model> {
    Model::FRESH.iter().map(|n| Model::preset(n).unwrap())
}

/// The kind of a term (its variant), to tell the families' building blocks apart.
fn kind(t: &Term) -> std::mem::Discriminant<Term> {
    std::mem::discriminant(t)
}

/// `set` (named `label`) is new: its presets unique, among [`Model::PRESETS`] and in none of
/// `others`, six to eight of them, built from at least four kinds of term that no preset
/// outside it uses (every one of its presets holding at least one), and its families not
/// those of `others`.
fn assert_set_is_new(label: &str, set: &[&str], others: &[&[&str]]) {
    let models = || set.iter().map(|n| Model::preset(n).unwrap());
    let all: HashSet<_> = Model::PRESETS.iter().collect();
    let names: HashSet<_> = set.iter().collect();
    assert_eq!(names.len(), set.len(), "duplicate {label} preset");
    assert!(names.is_subset(&all));
    for other in others {
        assert!(other.iter().all(|n| !names.contains(n)), "{other:?}");
    }
    assert!((6..=8).contains(&set.len()));
    let old: HashSet<_> = Model::PRESETS
        .iter()
        .filter(|n| !names.contains(n))
        .flat_map(|n| Model::preset(n).unwrap().terms)
        .map(|t| kind(&t))
        .collect();
    let mut new = HashSet::new();
    for m in models() {
        let own: Vec<_> = m
            .terms
            .iter()
            .map(kind)
            .filter(|k| !old.contains(k))
            .collect();
        assert!(!own.is_empty(), "{} has no new term", m.name);
        new.extend(own);
    }
    assert!(new.len() >= 4, "{} new kinds of term", new.len());
    let old_families: HashSet<_> = others
        .iter()
        .flat_map(|o| o.iter())
        .map(|n| Model::preset(n).unwrap().family)
        .collect();
    for m in models() {
        assert!(!old_families.contains(m.family), "{}: {}", m.name, m.family);
    }
}

#[test]
fn the_fresh_set_is_new() {
    assert_set_is_new("fresh", Model::FRESH, &[Model::TUNING, Model::HELD_OUT]);
}

/// Every fresh term and preset: q(θi, φr, θr) and q(θr, φr, θi) are the same bits, ≥ 0 and
/// finite, at random angles and on a grid of the domain's edges (θ = 0, 90 and just inside,
/// φr = 0, 180 and just inside, the RL 30 m angles), at exact retroreflection and exactly on
/// the mirror direction.
#[test]
fn the_fresh_surfaces_are_reciprocal_to_the_bit_and_finite() {
    assert_reciprocal_to_the_bit(fresh(), 29);
}

/// ρ(θi) ≤ 1 (and > 0) from normal incidence to grazing, on a step of 5° and close to 90°.
#[test]
fn the_fresh_surfaces_conserve_energy() {
    assert_conserve_energy(fresh());
}

/// The check of [`the_fresh_surfaces_are_reciprocal_to_the_bit_and_finite`] on `models`, the
/// random angles drawn from a ChaCha8 generator seeded with `seed`.
fn assert_reciprocal_to_the_bit(models: impl Iterator<Item = Model>, seed: u64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let edges = [
        0.0,
        1e-9,
        0.5,
        45.0,
        87.71,
        88.76,
        89.999,
        90.0 - 1e-9,
        90.0,
    ];
    let phis = [0.0, 1e-9, 1.0, 90.0, 179.0, 180.0 - 1e-9, 180.0];
    for m in models {
        let check = |ti: f64, phr: f64, tr: f64| {
            let (a, b) = (m.q(ti, phr, tr), m.q(tr, phr, ti));
            assert!(
                a.is_finite() && a >= 0.0,
                "{} q({ti},{phr},{tr}) = {a}",
                m.name
            );
            assert_eq!(a.to_bits(), b.to_bits(), "{} at ({ti},{phr},{tr})", m.name);
            for t in &m.terms {
                let (ga, gb) = (Geometry::new(ti, phr, tr), Geometry::new(tr, phr, ti));
                let (x, y) = (t.q(&ga), t.q(&gb));
                assert!(x.is_finite() && x >= 0.0, "{} {t:?}: {x}", m.name);
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "{} {t:?} at ({ti},{phr},{tr})",
                    m.name
                );
            }
        };
        for _ in 0..20_000 {
            check(
                rng.gen_range(0.0..=90.0),
                rng.gen_range(0.0..=180.0),
                rng.gen_range(0.0..=90.0),
            );
        }
        for &ti in &edges {
            for &phr in &phis {
                for &tr in &edges {
                    check(ti, phr, tr);
                }
            }
        }
        for i in 0..=180 {
            let t = 0.5 * i as f64;
            check(t, 0.0, t);
            check(t, 180.0, t);
        }
    }
}

/// The check of [`the_fresh_surfaces_conserve_energy`] on `models`.
fn assert_conserve_energy(models: impl Iterator<Item = Model>) {
    let models: Vec<_> = models.collect();
    let angles = (0..=17)
        .map(|i| 5.0 * i as f64)
        .chain([87.0, 88.76, 89.5, 89.9, 90.0]);
    for ti in angles {
        for m in &models {
            let r = m.rho(ti);
            assert!(r > 0.0 && r <= 1.0, "{}: ρ({ti}) = {r}", m.name);
        }
    }
}

/// The stated road ranges: dry and damp asphalts Q0 0.05–0.12 sr⁻¹ and S1 0.2–3; the concrete
/// bright and little specular (Q0 0.06–0.15, S1 below C2's 0.4); the markings RL 30 m 50–600
/// mcd·m⁻²·lx⁻¹, far above every fresh road surface's.
#[test]
fn the_fresh_presets_are_in_their_road_ranges() {
    let mut markings = 0;
    let mut roads_rl: f64 = 0.0;
    for m in fresh() {
        let (q0, s1) = (cie::q0(&m), cie::s1(&m));
        let rl = 1e3 * rl30(&m) * RL30.0.to_radians().cos();
        if m.name.ends_with("asphalt") {
            assert!((0.05..=0.12).contains(&q0), "{}: Q0 = {q0}", m.name);
            assert!((0.2..=3.0).contains(&s1), "{}: S1 = {s1}", m.name);
            roads_rl = roads_rl.max(rl);
        } else if m.name.starts_with("concrete") {
            assert!((0.06..=0.15).contains(&q0), "{}: Q0 = {q0}", m.name);
            assert!(s1 < 0.4, "{}: S1 = {s1}", m.name);
            roads_rl = roads_rl.max(rl);
        } else {
            assert!(m.name.starts_with("marking"), "{}: unclassified", m.name);
            assert!((50.0..=600.0).contains(&rl), "{}: RL = {rl}", m.name);
            markings += 1;
        }
    }
    assert!(markings >= 2);
    assert!(
        roads_rl < 20.0,
        "a road surface retroreflects: RL = {roads_rl}"
    );
    // At least two asphalts.
    assert!(
        Model::FRESH
            .iter()
            .filter(|n| n.ends_with("asphalt"))
            .count()
            >= 2
    );
}

/// The Lafortune marking's retro lobe: a peak at retroreflection that strengthens toward
/// grazing, and the bead marking's lobe widening toward grazing (its half width at half
/// maximum at θi = θr, found by bisection in α).
#[test]
fn the_fresh_markings_retroreflect_as_designed() {
    let hwhm = |m: &Model, t: f64| {
        let peak = m.q(t, 0.0, t);
        let (mut lo, mut hi) = (0.0, 20.0);
        for _ in 0..50 {
            let mid = (lo + hi) / 2.0;
            if m.q(t, phr_at_alpha(t, mid), t) > peak / 2.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    for m in fresh().filter(|m| m.name.starts_with("marking")) {
        for t in [20.0, 50.0, 80.0] {
            let at = m.q(t, 0.0, t);
            assert!(
                at > 3.0 * m.q(t, phr_at_alpha(t, 6.0), t),
                "{} at {t}",
                m.name
            );
        }
        assert!(m.q(85.0, 0.0, 85.0) > m.q(30.0, 0.0, 30.0), "{}", m.name);
    }
    let spray = Model::preset("marking-spray").unwrap();
    assert!(hwhm(&spray, 80.0) > 1.5 * hwhm(&spray, 10.0));
}

// --- The blind held-out set: a third, scored before the method's developer read it. ---

fn blind() -> impl Iterator<Item = Model> {
    Model::BLIND.iter().map(|n| Model::preset(n).unwrap())
}

fn is_road(m: &Model) -> bool {
    m.name.ends_with("asphalt") || m.name.ends_with("concrete")
}

#[test]
fn the_blind_set_is_new() {
    assert_set_is_new(
        "blind",
        Model::BLIND,
        &[Model::TUNING, Model::HELD_OUT, Model::FRESH],
    );
}

/// As [`the_fresh_surfaces_are_reciprocal_to_the_bit_and_finite`], on the blind set.
#[test]
fn the_blind_surfaces_are_reciprocal_to_the_bit_and_finite() {
    assert_reciprocal_to_the_bit(blind(), 31);
}

/// As [`the_fresh_surfaces_conserve_energy`], on the blind set.
#[test]
fn the_blind_surfaces_conserve_energy() {
    assert_conserve_energy(blind());
}

/// The stated ranges: road surfaces (asphalts, concrete) Q0 0.04–0.12 sr⁻¹ and far from a
/// marking's retroreflection; markings of diffuse albedo 0.3–0.7 whose portable
/// retroreflectometer reads RL 30 m 100–600 mcd·m⁻²·lx⁻¹. At least three road surfaces and two
/// markings.
#[test]
fn the_blind_presets_are_in_their_road_ranges() {
    let (mut roads, mut markings) = (0, 0);
    for m in blind() {
        let rl = m.retroreflectometer(0.0, 0);
        let rl_point = 1e3 * rl30(&m) * RL30.0.to_radians().cos();
        if is_road(&m) {
            let q0 = cie::q0(&m);
            assert!((0.04..=0.12).contains(&q0), "{}: Q0 = {q0}", m.name);
            assert!(rl < 30.0 && rl_point < 30.0, "{}: RL = {rl}", m.name);
            roads += 1;
        } else {
            assert!(m.name.starts_with("marking"), "{}: unclassified", m.name);
            let r0 = m.rho(0.0);
            assert!((0.3..=0.7).contains(&r0), "{}: ρ(0) = {r0}", m.name);
            assert!((100.0..=600.0).contains(&rl), "{}: RL = {rl}", m.name);
            assert!(
                (100.0..=600.0).contains(&rl_point),
                "{}: RL = {rl_point}",
                m.name
            );
            markings += 1;
        }
    }
    assert!(
        roads >= 3 && markings >= 2,
        "{roads} roads, {markings} markings"
    );
}

/// The kinds the brief asked for are there (which preset is which is left unsaid): a road
/// with a strong specular rise toward grazing whose lobe is a few degrees wide in azimuth
/// there, a mostly diffuse road, a road with a weak retro peak, and markings that
/// retroreflect (twice their surroundings 5° away in azimuth) and more so toward grazing.
#[test]
fn the_blind_set_has_the_kinds_asked_for() {
    let roads: Vec<_> = blind().filter(is_road).collect();
    let diffuse = |m: &Model, t: f64| m.q(t, 90.0, t);
    assert!(roads.iter().any(|m| {
        let peak = m.q(80.0, 180.0, 80.0);
        m.q(85.0, 180.0, 85.0) > 10.0 * m.q(40.0, 180.0, 40.0)
            && peak > 10.0 * diffuse(m, 80.0)
            && m.q(80.0, 175.0, 80.0) < 0.1 * peak
    }));
    assert!(roads.iter().any(|m| {
        [20.0, 40.0, 60.0].iter().all(|&t| {
            let (d, s, r) = (diffuse(m, t), m.q(t, 180.0, t), m.q(t, 0.0, t));
            s < 2.0 * d && r < 2.0 * d
        })
    }));
    let peaked = |m: &Model, t: f64| {
        let at = m.q(t, 0.0, t);
        let g = phr_at_alpha(t, 5.0);
        [m.q(t, 0.0, t - 5.0), m.q(t, 0.0, t + 5.0), m.q(t, g, t)]
            .iter()
            .all(|&n| n < at)
    };
    assert!(roads
        .iter()
        .any(|m| [30.0, 60.0, 80.0].iter().all(|&t| peaked(m, t))));
    for m in blind().filter(|m| !is_road(m)) {
        let at = m.q(80.0, 0.0, 80.0);
        assert!(
            at > 2.0 * m.q(80.0, phr_at_alpha(80.0, 5.0), 80.0),
            "{}",
            m.name
        );
        assert!(m.q(85.0, 0.0, 85.0) > m.q(30.0, 0.0, 30.0), "{}", m.name);
    }
}
