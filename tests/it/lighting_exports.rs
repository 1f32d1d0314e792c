//! The files lighting software imports as they are — DIALux's r-table (.RTB) and the Zemax /
//! Radiant BSDF in its own specular-centred coordinates — read back by readers written here
//! from the formats' descriptions (not gonio's), mapped back to (θi, φr, θr) and compared with
//! the TSV table gonio wrote next to them; and the Radiance XML BSDF read by Radiance's own
//! programs (`checkBSDF`, `rtrace`, its BSDF library), beside Radiance's own converter.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use predicates::prelude::*;

use crate::support::shipped_dry_run;

fn gonio() -> Command {
    Command::cargo_bin("gonio").unwrap()
}

fn fixture_raw() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt")
}

// ---------------------------------------------------------------------------------------------
// The TSV table and its trilinear interpolation (what lighting software does with a table).

struct Tsv {
    ti: Vec<f64>,
    phr: Vec<f64>,
    tr: Vec<f64>,
    q: HashMap<(u64, u64, u64), f64>,
}

fn key(a: f64, b: f64, c: f64) -> (u64, u64, u64) {
    (a.to_bits(), b.to_bits(), c.to_bits())
}

fn read_tsv(path: &Path) -> Tsv {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    // The default method's table has a fifth column, u; the values are the first four.
    let header = lines.next();
    assert!(
        matches!(header, Some("ti\tphr\ttr\tq" | "ti\tphr\ttr\tq\tu")),
        "{header:?}"
    );
    let mut q = HashMap::new();
    let (mut ti, mut phr, mut tr) = (vec![], vec![], vec![]);
    for l in lines {
        let v: Vec<f64> = l.split('\t').map(|s| s.parse().unwrap()).collect();
        q.insert(key(v[0], v[1], v[2]), v[3]);
        ti.push(v[0]);
        phr.push(v[1]);
        tr.push(v[2]);
    }
    let axis = |mut a: Vec<f64>| {
        a.sort_by(f64::total_cmp);
        a.dedup();
        a
    };
    let t = Tsv {
        ti: axis(ti),
        phr: axis(phr),
        tr: axis(tr),
        q,
    };
    assert_eq!(t.q.len(), t.ti.len() * t.phr.len() * t.tr.len());
    t
}

/// Lower node and weight of `v` on `axis`, clamped to its ends.
fn locate(axis: &[f64], v: f64) -> (usize, f64) {
    if v <= axis[0] || axis.len() == 1 {
        return (0, 0.0);
    }
    if v >= axis[axis.len() - 1] {
        return (axis.len() - 2, 1.0);
    }
    let i = axis.iter().rposition(|&a| a <= v).unwrap();
    (i, (v - axis[i]) / (axis[i + 1] - axis[i]))
}

impl Tsv {
    fn at(&self, i: usize, j: usize, k: usize) -> f64 {
        self.q[&key(self.ti[i], self.phr[j], self.tr[k])]
    }

    fn interp(&self, ti: f64, phr: f64, tr: f64) -> f64 {
        let (i, wi) = locate(&self.ti, ti);
        let (j, wj) = locate(&self.phr, phr);
        let (k, wk) = locate(&self.tr, tr);
        let mut v = 0.0;
        for (di, a) in [(0, 1.0 - wi), (1, wi)] {
            for (dj, b) in [(0, 1.0 - wj), (1, wj)] {
                for (dk, c) in [(0, 1.0 - wk), (1, wk)] {
                    if a * b * c != 0.0 {
                        v += a * b * c * self.at(i + di, j + dj, k + dk);
                    }
                }
            }
        }
        v
    }
}

// ---------------------------------------------------------------------------------------------
// A reader of the Zemax / Radiant tabular BSDF file, from the format's description.

struct Zemax {
    aoi: Vec<f64>,
    azimuth: Vec<f64>,
    radial: Vec<f64>,
    tis: Vec<f64>,
    /// `data[aoi][azimuth][radial]`.
    data: Vec<Vec<Vec<f64>>>,
}

fn read_zemax(path: &Path) -> Zemax {
    let text = std::fs::read_to_string(path).unwrap();
    let mut l = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    let mut kw = |name: &str| -> Vec<String> {
        let line = l.next().unwrap();
        let mut f = line.split_whitespace();
        assert_eq!(f.next(), Some(name), "{line}");
        f.map(String::from).collect()
    };
    assert_eq!(kw("Source"), ["Measured"]);
    assert_eq!(kw("Symmetry"), ["PlaneSymmetrical"]);
    assert_eq!(kw("SpectralContent"), ["Monochrome"]);
    assert_eq!(kw("ScatterType"), ["BRDF"]);
    assert_eq!(kw("SampleRotation"), ["1"]);
    let nums = |s: &str| -> Vec<f64> { s.split_whitespace().map(|v| v.parse().unwrap()).collect() };
    let mut lines = l;
    assert_eq!(nums(lines.next().unwrap()), [0.0]);
    let mut axis = |name: &str| -> Vec<f64> {
        let line = lines.next().unwrap();
        let n: usize = line.strip_prefix(name).unwrap().trim().parse().unwrap();
        let v = nums(lines.next().unwrap());
        assert_eq!(v.len(), n, "{name}");
        v
    };
    let aoi = axis("AngleOfIncidence");
    let azimuth = axis("ScatterAzimuth");
    let radial = axis("ScatterRadial");
    assert_eq!(lines.next(), Some("Monochrome"));
    assert_eq!(lines.next(), Some("DataBegin"));
    let (mut tis, mut data) = (vec![], vec![]);
    for _ in &aoi {
        tis.push(
            lines
                .next()
                .unwrap()
                .strip_prefix("TIS ")
                .unwrap()
                .parse()
                .unwrap(),
        );
        let block: Vec<Vec<f64>> = azimuth
            .iter()
            .map(|_| nums(lines.next().unwrap()))
            .collect();
        assert!(block.iter().all(|r| r.len() == radial.len()));
        data.push(block);
    }
    assert_eq!(lines.next(), Some("DataEnd"));
    assert_eq!(lines.next(), None);
    Zemax {
        aoi,
        azimuth,
        radial,
        tis,
        data,
    }
}

// The format's geometry, set up here on its own: the light arrives from azimuth 0 of the
// surface (x > 0 in the x–z plane), so the specular ray of θi is s = (−sin θi, 0, cos θi).
// Radial = angle from s; azimuth 0 = from s toward the normal z, growing counter-clockwise
// (toward +y, as seen from above the surface), folded onto 0…180 by the plane symmetry.

type V3 = [f64; 3];

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// s, then the unit vectors of azimuth 0 and 90 at s.
fn specular_frame(ti: f64) -> (V3, V3, V3) {
    let t = ti.to_radians();
    let s = [-t.sin(), 0.0, t.cos()];
    // Toward the normal: z minus its part along s, normalised (the +x limit at θi = 0).
    let u0 = if ti == 0.0 {
        [1.0, 0.0, 0.0]
    } else {
        let c = dot([0.0, 0.0, 1.0], s);
        let w = [-c * s[0], -c * s[1], 1.0 - c * s[2]];
        let n = dot(w, w).sqrt();
        [w[0] / n, w[1] / n, w[2] / n]
    };
    // s × u0.
    let u90 = [
        s[1] * u0[2] - s[2] * u0[1],
        s[2] * u0[0] - s[0] * u0[2],
        s[0] * u0[1] - s[1] * u0[0],
    ];
    (s, u0, u90)
}

/// Direction of (azimuth, radial) about the specular ray of θi.
fn zemax_dir(ti: f64, azimuth: f64, radial: f64) -> V3 {
    let (s, u0, u90) = specular_frame(ti);
    let (r, a) = (radial.to_radians(), azimuth.to_radians());
    std::array::from_fn(|k| r.cos() * s[k] + r.sin() * (a.cos() * u0[k] + a.sin() * u90[k]))
}

/// (φr, θr) of a direction above the surface.
fn gonio_angles(d: V3) -> (f64, f64) {
    let h = d[0].hypot(d[1]);
    let tr = h.atan2(d[2]).to_degrees();
    let phr = if h < 1e-12 {
        0.0
    } else {
        d[1].abs().atan2(d[0]).to_degrees()
    };
    (phr, tr)
}

/// (azimuth, radial) of gonio's viewing direction (φr, θr) at θi.
fn zemax_angles(ti: f64, phr: f64, tr: f64) -> (f64, f64) {
    let (p, t) = (phr.to_radians(), tr.to_radians());
    let v = [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()];
    let (s, u0, u90) = specular_frame(ti);
    let radial = dot(v, s).clamp(-1.0, 1.0).acos().to_degrees();
    let (a, b) = (dot(v, u0), dot(v, u90));
    let azimuth = if a.hypot(b) < 1e-12 {
        0.0
    } else {
        b.abs().atan2(a).to_degrees()
    };
    (azimuth, radial)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Completes the paper fixture with the default method into a TSV and a Zemax file.
fn complete_fixture(dir: &Path) -> (PathBuf, PathBuf) {
    let (tsv, zmx) = (dir.join("t.tsv"), dir.join("t-zemax.bsdf"));
    gonio()
        .arg("complete")
        .arg(fixture_raw())
        .arg("--table")
        .arg(&tsv)
        .arg("--zemax")
        .arg(&zmx)
        .assert()
        .success()
        .stdout(predicate::str::contains("Zemax, specular-centred"));
    // Only the two files asked for (the adapted BSDF is the default only when none is named).
    assert_eq!(std::fs::read_dir(dir).unwrap().count(), 2);
    (tsv, zmx)
}

/// The Zemax file read back and mapped to gonio's angles holds, at every direction above the
/// surface, the TSV table's trilinear value there (the resampling is a lookup of the table, so
/// nothing but the printed digits may differ), and 0 below the surface.
#[test]
fn zemax_nodes_are_the_table_at_their_directions() {
    let d = tempfile::tempdir().unwrap();
    let (tsv, zmx) = complete_fixture(d.path());
    let (t, z) = (read_tsv(&tsv), read_zemax(&zmx));
    assert_eq!(z.aoi, t.ti, "one incidence block per θi node");
    assert_eq!((z.azimuth[0], *z.azimuth.last().unwrap()), (0.0, 180.0));
    assert_eq!(z.radial[0], 0.0);
    let ti_max = t.ti.iter().copied().fold(0.0, f64::max);
    assert!(*z.radial.last().unwrap() >= (90.0 + ti_max).min(180.0));
    let (mut worst, mut above, mut below) = (0.0f64, 0, 0);
    for (i, &ti) in z.aoi.iter().enumerate() {
        for (j, &a) in z.azimuth.iter().enumerate() {
            for (k, &r) in z.radial.iter().enumerate() {
                let v = z.data[i][j][k];
                let dir = zemax_dir(ti, a, r);
                if dir[2] < -1e-9 {
                    assert_eq!(v, 0.0, "below the surface: θi {ti} az {a} rad {r}");
                    below += 1;
                    continue;
                }
                let (phr, tr) = gonio_angles(dir);
                let want = t.interp(ti, phr, tr.min(90.0));
                worst = worst.max((v - want).abs() / want.abs().max(1e-300));
                above += 1;
            }
        }
    }
    println!(
        "{above} nodes above the surface, {below} below; largest relative difference {worst:.2e}"
    );
    assert!(above > below / 4 && below > 0);
    // Both files hold 8 significant digits (each value within 5e-8 of the table's, relative),
    // so a Zemax value and the TSV interpolated at its direction differ by at most 1e-7: any
    // coordinate error would show as a difference of the size of the surface's variation.
    assert!(worst < 1e-7, "{worst}");
}

/// The other way round: every TSV node, mapped to (azimuth, radial), read from the Zemax file
/// by bilinear interpolation (as a reader of the file would) matches the node's value within
/// the resampling error.
///
/// The stated bound: the Zemax grid samples the piecewise-linear table every 2° of azimuth and
/// 1° of radial angle, so bilinear reading is off by at most the table's variation across one
/// Zemax cell — bounded here per node by the spread (max − min) of the cell's four corners plus
/// the node's own deviation from that range: a node can be a local extremum of the table that
/// the corners straddle. We require |error| ≤ spread of the corners for all but 1 % of the
/// nodes (those extrema), a median relative error below 1 %, and a maximum below 25 % (the
/// sharpest features, the retroreflective and specular peaks, sit on in-plane nodes that the
/// Zemax grid holds exactly). Cells reaching below the surface (where the file holds 0) are
/// left out: a reader there interpolates toward 0 by design.
#[test]
fn tsv_nodes_read_from_the_zemax_file() {
    let d = tempfile::tempdir().unwrap();
    let (tsv, zmx) = complete_fixture(d.path());
    let (t, z) = (read_tsv(&tsv), read_zemax(&zmx));
    let (mut rel, mut outside, mut skipped) = (vec![], 0usize, 0usize);
    let mut worst = (0.0, (0.0, 0.0, 0.0));
    for (i, &ti) in t.ti.iter().enumerate() {
        for &phr in &t.phr {
            for &tr in &t.tr {
                let q = t.q[&key(ti, phr, tr)];
                let (a, r) = zemax_angles(ti, phr, tr);
                let (j, wa) = locate(&z.azimuth, a);
                let (k, wr) = locate(&z.radial, r);
                let corners = [(j, k), (j + 1, k), (j, k + 1), (j + 1, k + 1)];
                if corners
                    .iter()
                    .any(|&(jj, kk)| zemax_dir(ti, z.azimuth[jj], z.radial[kk])[2] < 1e-9)
                {
                    skipped += 1;
                    continue;
                }
                let c: Vec<f64> = corners.iter().map(|&(jj, kk)| z.data[i][jj][kk]).collect();
                let v = (1.0 - wa) * ((1.0 - wr) * c[0] + wr * c[2])
                    + wa * ((1.0 - wr) * c[1] + wr * c[3]);
                let spread = c.iter().copied().fold(f64::MIN, f64::max)
                    - c.iter().copied().fold(f64::MAX, f64::min);
                if (v - q).abs() > spread + 1e-7 * q.abs() {
                    outside += 1;
                }
                let e = (v - q).abs() / q.abs();
                if e > worst.0 {
                    worst = (e, (ti, phr, tr));
                }
                rel.push(e);
            }
        }
    }
    let n = rel.len();
    let med = median(rel);
    println!(
        "{n} TSV nodes compared ({skipped} next to the horizon left out): relative difference \
         median {:.3} %, max {:.2} % at (θi, φr, θr) = {:?}; {outside} outside their cell's spread",
        100.0 * med,
        100.0 * worst.0,
        worst.1
    );
    assert!(n > 10_000, "{n}");
    assert!(outside * 100 <= n, "{outside} of {n}");
    assert!(med < 0.01, "{med}");
    assert!(worst.0 < 0.25, "{worst:?}");
}

/// The TIS of each block is the reflectance the file's own data give: ∫ q cos θr dω over the
/// scatter grid in its coordinates (dω = sin ρ dρ dα, both halves of the azimuth), by the
/// trapezoid rule on the 2° × 1° grid; within 0.5 % of it (the quadrature and the cut at the
/// horizon, where cos θr vanishes), for every θi below 85° (toward grazing the specular horizon
/// nears the specular ray and the cut takes a larger share).
#[test]
fn zemax_tis_is_the_reflectance_of_its_data() {
    let d = tempfile::tempdir().unwrap();
    let (_, zmx) = complete_fixture(d.path());
    let z = read_zemax(&zmx);
    let trap = |x: &[f64], y: &[f64]| -> f64 {
        x.windows(2)
            .zip(y.windows(2))
            .map(|(x, y)| 0.5 * (x[1] - x[0]) * (y[0] + y[1]))
            .sum()
    };
    let rad: Vec<f64> = z.radial.iter().map(|r| r.to_radians()).collect();
    let az: Vec<f64> = z.azimuth.iter().map(|a| a.to_radians()).collect();
    let mut worst = 0.0f64;
    for (i, &ti) in z.aoi.iter().enumerate().filter(|(_, &ti)| ti < 85.0) {
        let per_azimuth: Vec<f64> = z
            .azimuth
            .iter()
            .enumerate()
            .map(|(j, &a)| {
                let f: Vec<f64> = z
                    .radial
                    .iter()
                    .enumerate()
                    .map(|(k, &r)| {
                        let cos_tr = zemax_dir(ti, a, r)[2].max(0.0);
                        z.data[i][j][k] * cos_tr * r.to_radians().sin()
                    })
                    .collect();
                trap(&rad, &f)
            })
            .collect();
        let tis = 2.0 * trap(&az, &per_azimuth);
        worst = worst.max((tis / z.tis[i] - 1.0).abs());
        assert!(
            (tis / z.tis[i] - 1.0).abs() < 0.005,
            "θi {ti}: integrated {tis} vs TIS {}",
            z.tis[i]
        );
    }
    println!("TIS vs its data integrated, θi < 85°: largest relative difference {worst:.2e}");
}

// ---------------------------------------------------------------------------------------------
// DIALux's r-table, read from the layout DIALux's documentation gives.

struct Rtb {
    name: String,
    tan_gamma: Vec<f64>,
    beta: Vec<f64>,
    q0: String,
    /// `r[β][tan γ]`, as the file orders them.
    r: Vec<Vec<f64>>,
}

fn read_rtb(path: &Path) -> Rtb {
    let text = std::fs::read_to_string(path).unwrap();
    let mut l = text.lines();
    assert_eq!(l.next(), Some("RTable.v1"));
    let name = l.next().unwrap().to_string();
    let list = |l: &mut std::str::Lines| -> Vec<f64> {
        let n: usize = l.next().unwrap().parse().unwrap();
        (0..n).map(|_| l.next().unwrap().parse().unwrap()).collect()
    };
    let tan_gamma = list(&mut l);
    let beta = list(&mut l);
    let q0 = l.next().unwrap().to_string();
    let r = beta
        .iter()
        .map(|_| {
            tan_gamma
                .iter()
                .map(|_| l.next().unwrap().parse().unwrap())
                .collect()
        })
        .collect();
    assert_eq!(l.next(), None, "nothing after the last r");
    Rtb {
        name,
        tan_gamma,
        beta,
        q0,
        r,
    }
}

/// The standard axes, written out here: tan γ 0…2 by 0.25 then 2.5…12 by 0.5; β in degrees.
fn standard_axes() -> (Vec<f64>, Vec<f64>) {
    let tg = [
        0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0,
        6.5, 7.0, 7.5, 8.0, 8.5, 9.0, 9.5, 10.0, 10.5, 11.0, 11.5, 12.0,
    ];
    let beta = [
        0.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 60.0, 75.0, 90.0, 105.0,
        120.0, 135.0, 150.0, 165.0, 180.0,
    ];
    (tg.to_vec(), beta.to_vec())
}

/// rtable.txt: a comment, a header of β, then per tan γ its r·10⁴ values.
fn read_rtable_txt(path: &Path) -> (Vec<f64>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut l = text.lines().filter(|l| !l.starts_with('#'));
    let beta: Vec<f64> = l
        .next()
        .unwrap()
        .split('\t')
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect();
    let rows: Vec<Vec<f64>> = l
        .map(|row| row.split('\t').map(|v| v.parse().unwrap()).collect())
        .collect();
    (beta, rows)
}

/// Checks an .RTB against the TSV it was made from: r·10⁴ = q(γ, 180 − β, 89)·cos³γ·10⁴
/// rounded, γ = atan(tan γ), q interpolated trilinearly in the TSV (as gonio's r-table is).
fn assert_rtb_matches_tsv(rtb: &Rtb, tsv: &Tsv) {
    for (b, col) in rtb.beta.iter().zip(&rtb.r) {
        for (tg, &r) in rtb.tan_gamma.iter().zip(col) {
            let g = tg.atan();
            let want = tsv.interp(g.to_degrees(), 180.0 - b, 89.0) * g.cos().powi(3) * 1e4;
            assert!(
                (r - want).abs() <= 0.5 + 1e-9,
                "β {b}, tan γ {tg}: file {r}, table {want}"
            );
            assert_eq!(r.fract(), 0.0, "r·10⁴ is written as an integer");
        }
    }
}

/// Issue 29: the dry run's Q0, S1 and RL 30 m, as its report prints them with their u, hold
/// the simulated surface's true values (`Indicators::of` on the model itself) within ±2u
/// (k = 2, in ln; the printed digits' rounding allowed), or the report says that number is
/// not decided by the data. k = 2, not 1: one draw of a k = 1 interval misses a third of the
/// time; the numbers (printed with --nocapture) are in docs/accuracy.md.
fn road_numbers_hold_the_truth_within_their_u(report: &str, config: &str) {
    let sample = config
        .lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("sample = \"")
                .filter(|v| !v.starts_with("asphalt-sim"))
        })
        .and_then(|v| v.split('"').next())
        .expect("the simulator's sample");
    let model = gonio_sim::models::Model::preset(sample).expect("a preset");
    let truth = gonio::road::Indicators::of(&|a: f64, b: f64, c: f64| model.q(a, b, c));
    let printed = |row: &str| -> (f64, f64, f64) {
        let cell = report
            .lines()
            .find(|l| l.starts_with(row))
            .and_then(|l| l.rsplit('|').nth(1))
            .unwrap_or_else(|| panic!("no row {row} in the report"))
            .trim();
        let (v, u) = cell
            .split_once(" ± ")
            .unwrap_or_else(|| panic!("{row}: {cell}"));
        let decimals = v.split_once('.').map_or(0, |(_, f)| f.len());
        let v: f64 = v.parse().unwrap();
        let u: f64 = u.trim_end_matches(" %").parse::<f64>().unwrap() / 100.0;
        (v, u, 0.5 * 10f64.powi(-(decimals as i32)) / v)
    };
    for (row, name, t) in [
        ("| Q0", "Q0", truth.q0),
        ("| S1", "S1", truth.s1),
        ("| RL", "RL 30 m", truth.rl),
    ] {
        let (v, u, rounding) = printed(row);
        let off = (v / t).ln().abs();
        println!(
            "dry run {name}: {v} ± {:.1} % against {t:.4} ({:+.1} %)",
            100.0 * u,
            100.0 * (v / t - 1.0)
        );
        let flagged = report.contains(&format!("- {name} ± "));
        assert!(
            off <= 2.0 * u + rounding + 0.0005 || flagged,
            "{name}: the report reads {v} ± {:.1} %, the surface's truth is {t:.4} ({:+.1} %)",
            100.0 * u,
            100.0 * (v / t - 1.0)
        );
    }
}

/// The dry run from the shipped config (with `zemax = true`): its run directory holds
/// `rtable.rtb`, named after the sample, with the standard axes, report.md's Q0 and, at every
/// (β, tan γ), rtable.txt's r·10⁴ — and the Zemax file, which `gonio rtable` refuses to read
/// as a table.
#[test]
fn dry_run_directory_has_the_dialux_rtable() {
    let d = tempfile::tempdir().unwrap();
    let text =
        shipped_dry_run(d.path()).replace("grid = \"default\"", "grid = \"default\"\nzemax = true");
    assert!(text.contains("zemax = true"));
    std::fs::write(d.path().join("dry-run.toml"), &text).unwrap();
    gonio()
        .arg("run")
        .arg(d.path().join("dry-run.toml"))
        .assert()
        .success();
    let run = std::fs::read_dir(d.path().join("runs/dry-run"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let rtb = read_rtb(&run.join("rtable.rtb"));
    let sample = text
        .lines()
        .find_map(|l| l.strip_prefix("sample = \"").filter(|_| !l.contains('#')))
        .map(|s| s.split('"').next().unwrap().to_string())
        .unwrap();
    assert_eq!(rtb.name, sample);
    let (tg, beta) = standard_axes();
    assert_eq!(
        (rtb.tan_gamma.clone(), rtb.beta.clone()),
        (tg, beta.clone())
    );
    // Q0 as the report prints it (before its uncertainty, `± u %`, which the RTB has no
    // field for).
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    let q0 = report
        .lines()
        .find(|l| l.starts_with("| Q0"))
        .and_then(|l| l.rsplit('|').nth(1))
        .unwrap()
        .trim()
        .to_string();
    // "0.0712 ± 3.1 %": the value, then its uncertainty from the table's column u.
    let (q0, u) = q0.split_once(" ± ").expect("Q0 with its uncertainty");
    assert!(u.ends_with('%'), "{u}");
    assert_eq!(rtb.q0, q0);
    assert!(report.contains("rtable.rtb"));
    // Every r equal to rtable.txt's (which has rows tan γ, columns β).
    let (txt_beta, rows) = read_rtable_txt(&run.join("rtable.txt"));
    assert_eq!(txt_beta, beta);
    assert_eq!(rows.len(), 29);
    for (c, col) in rtb.r.iter().enumerate() {
        for (t, &r) in col.iter().enumerate() {
            assert_eq!(rows[t][0], rtb.tan_gamma[t]);
            assert_eq!(
                r,
                rows[t][c + 1],
                "β {}, tan γ {}",
                rtb.beta[c],
                rtb.tan_gamma[t]
            );
        }
    }
    assert_rtb_matches_tsv(&rtb, &read_tsv(&run.join("table.tsv")));
    road_numbers_hold_the_truth_within_their_u(&report, &text);
    println!(
        "dry run {}: {} tan γ values {}…{}, {} β values {}…{}, Q0 {} (report {q0}), r(0,0) = {}",
        run.display(),
        rtb.tan_gamma.len(),
        rtb.tan_gamma[0],
        rtb.tan_gamma[28],
        rtb.beta.len(),
        rtb.beta[0],
        rtb.beta[19],
        rtb.q0,
        rtb.r[0][0]
    );
    // The Zemax file is there, and is not taken for a table.
    let zmx = run.join("table-zemax.bsdf");
    assert_eq!(read_zemax(&zmx).aoi, read_tsv(&run.join("table.tsv")).ti);
    gonio()
        .arg("rtable")
        .arg(&zmx)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("specular-centred"));
}

/// `gonio rtable TABLE --rtb FILE`: named after the table by default or by --name; a name that
/// does not fit on one line is refused (exit 2) and nothing is written.
#[test]
fn rtable_command_writes_the_rtb() {
    let d = tempfile::tempdir().unwrap();
    let tsv = d.path().join("asphalt-A1.tsv");
    gonio()
        .args(["complete", "--method", "paper", "--grid", "measured"])
        .arg(fixture_raw())
        .arg("--table")
        .arg(&tsv)
        .assert()
        .success();
    let rtb = d.path().join("a.RTB");
    gonio()
        .arg("rtable")
        .arg(&tsv)
        .arg("--rtb")
        .arg(&rtb)
        .assert()
        .success();
    let file = read_rtb(&rtb);
    assert_eq!(file.name, "asphalt-A1");
    assert_eq!((file.tan_gamma.len(), file.beta.len()), (29, 20));
    assert_rtb_matches_tsv(&file, &read_tsv(&tsv));
    let q0: f64 = file.q0.parse().unwrap();
    assert!(q0 > 0.0 && q0 < 1.0, "{q0}");
    gonio()
        .arg("rtable")
        .arg(&tsv)
        .args(["--rtb"])
        .arg(d.path().join("b.RTB"))
        .args(["--name", "Road surface B"])
        .assert()
        .success();
    assert_eq!(read_rtb(&d.path().join("b.RTB")).name, "Road surface B");
    gonio()
        .arg("rtable")
        .arg(&tsv)
        .arg("--rtb")
        .arg(d.path().join("c.RTB"))
        .args(["--name", "two\nlines"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("control character"));
    assert!(!d.path().join("c.RTB").exists());
}

#[test]
fn zemax_with_a_scene_is_refused() {
    let d = tempfile::tempdir().unwrap();
    gonio()
        .arg("complete")
        .arg(fixture_raw())
        .args(["--scene", "rtable", "--table"])
        .arg(d.path().join("t.tsv"))
        .arg("--zemax")
        .arg(d.path().join("z.bsdf"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--scene"));
}

#[test]
fn zemax_config_key_is_checked() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("plan.txt"), "# plan\n10 180 10\n").unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[instruments.sim]\nport = \"sim\"\n[[campaign]]\nname = \"a\"\nsample = \"s\"\n\
         plan = \"plan.txt\"\n[campaign.completion]\nzemax = \"yes\"\n",
    )
    .unwrap();
    let e = gonio::config::Config::load(&cfg).unwrap_err().to_string();
    assert!(e.contains("c.toml") && e.contains("zemax"), "{e}");
    std::fs::write(
        &cfg,
        std::fs::read_to_string(&cfg)
            .unwrap()
            .replace("\"yes\"", "true"),
    )
    .unwrap();
    let c = gonio::config::Config::load(&cfg).unwrap();
    assert!(c.campaigns[0].completion.zemax);
}

// ---------------------------------------------------------------------------------------------
// Radiance: the XML BSDF (`gonio complete --radiance`) read by Radiance's own programs, the
// binaries of the Python package `pyradiance` (`.ci/run` installs it).

/// Whether this is CI (`CI` set, not `false`/`0`): there a missing Radiance fails the tests
/// instead of skipping them.
fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// Radiance's binaries and library folder (`RAYPATH`).
struct Radiance {
    bin: PathBuf,
    lib: PathBuf,
}

impl Radiance {
    /// The binaries pyradiance ships, found by asking Python where the package is; `None`
    /// (with the reason printed) when it is not installed, except in CI, where that panics.
    fn find() -> Option<Radiance> {
        let script = "import os, pyradiance; d = os.path.dirname(pyradiance.__file__); \
                      print(os.path.join(d, 'bin')); print(os.path.join(d, 'lib'))";
        let found = std::process::Command::new("python3")
            .args(["-c", script])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .and_then(|o| {
                let text = String::from_utf8(o.stdout).ok()?;
                let mut l = text.lines();
                let (bin, lib) = (PathBuf::from(l.next()?), PathBuf::from(l.next()?));
                bin.join("rtrace").exists().then_some(Radiance { bin, lib })
            });
        if found.is_none() {
            let why = "Radiance's binaries not found (python3 -m pip install pyradiance)";
            assert!(!in_ci(), "{why}: CI must run the Radiance round trip");
            eprintln!("skipped: {why}");
        }
        found
    }

    /// Runs `prog` with `args`, `input` on its standard input; its standard output (text).
    fn run(&self, prog: &str, args: &[&str], input: &str) -> String {
        String::from_utf8(self.run_bytes(prog, args, input)).unwrap()
    }

    /// [`Radiance::run`], the output as bytes.
    fn run_bytes(&self, prog: &str, args: &[&str], input: &str) -> Vec<u8> {
        use std::io::Write as _;
        let path = format!(
            "{}:{}",
            self.bin.display(),
            std::env::var("PATH").unwrap_or_default()
        );
        let mut child = std::process::Command::new(self.bin.join(prog))
            .args(args)
            .env("PATH", path)
            .env("RAYPATH", format!(".:{}", self.lib.display()))
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{prog}: {e}"));
        child
            .stdin
            .take()
            .unwrap()
            .write_all(input.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{prog} {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        out.stdout
    }

    /// q = L/E that `rtrace` returns for the BSDF file `xml` on a horizontal plane
    /// (`void BSDF road 6 0 FILE 0 1 0 . 0 0`) lit by a distant source at θi (azimuth 0)
    /// and seen from (θr, φr) (φr = 0 the light's side): the plane's radiance toward the
    /// viewer over the irradiance `rtrace -I` finds there, direct light only (`-ab 0`), the
    /// source sampled at its centre (`-dj 0`) and the BSDF at the ray (`-ss 0`: no jitter).
    fn rtrace_q(&self, dir: &Path, xml: &Path, geometries: &[(f64, f64, f64)]) -> Vec<f64> {
        let mut q = vec![f64::NAN; geometries.len()];
        let mut incidences: Vec<f64> = geometries.iter().map(|g| g.0).collect();
        incidences.sort_by(f64::total_cmp);
        incidences.dedup();
        for ti in incidences {
            let (s, c) = ti.to_radians().sin_cos();
            let scene = format!(
                "void BSDF road\n6 0 {} 0 1 0 .\n0\n0\n\
                 road polygon plane\n0\n0\n12 -100 -100 0 100 -100 0 100 100 0 -100 100 0\n\
                 void light lamp\n0\n0\n3 1000 1000 1000\n\
                 lamp source sun\n0\n0\n4 {s} 0 {c} 0.5\n",
                xml.display()
            );
            let rad = dir.join("scene.rad");
            std::fs::write(&rad, scene).unwrap();
            let oct = self.run_bytes("oconv", &[rad.to_str().unwrap()], "");
            let oct_path = dir.join("scene.oct");
            std::fs::write(&oct_path, oct).unwrap();
            let oct = oct_path.to_str().unwrap();
            let e: f64 = self
                .run(
                    "rtrace",
                    &["-h", "-w", "-I", "-ab", "0", "-dj", "0", "-ov", oct],
                    "0 0 0.001 0 0 1\n",
                )
                .split_whitespace()
                .next()
                .unwrap()
                .parse()
                .unwrap();
            let mine: Vec<usize> = (0..geometries.len())
                .filter(|&i| geometries[i].0 == ti)
                .collect();
            let rays: String = mine
                .iter()
                .map(|&i| {
                    let (_, phr, tr) = geometries[i];
                    let v = gonio::angles::view_dir(phr, tr);
                    format!(
                        "{:.9} {:.9} {:.9} {:.9} {:.9} {:.9}\n",
                        10.0 * v[0],
                        10.0 * v[1],
                        10.0 * v[2],
                        -v[0],
                        -v[1],
                        -v[2]
                    )
                })
                .collect();
            let out = self.run(
                "rtrace",
                &["-h", "-w", "-ab", "0", "-dj", "0", "-ss", "0", "-ov", oct],
                &rays,
            );
            for (&i, line) in mine.iter().zip(out.lines()) {
                let l: f64 = line.split_whitespace().next().unwrap().parse().unwrap();
                q[i] = l / e;
            }
        }
        q
    }

    /// ρ(θi) of the BSDF file at each of `incidences`, from Radiance's BSDF library
    /// (`SDdirectHemi`, through pyradiance's binding): the sum over the tree's cells of value
    /// × projected solid angle, its Lambertian part included.
    fn rho(&self, xml: &Path, incidences: &[f64]) -> Vec<f64> {
        let script = "import sys, pyradiance.bsdf as b\n\
                      sd = b.load_file(sys.argv[1])\n\
                      print(' '.join(str(b.direct_hemi(sd, float(t), 0.0, b.SAMPLE_ALL)) \
                      for t in sys.argv[2:]))";
        let mut args = vec![
            "-c".to_string(),
            script.to_string(),
            xml.display().to_string(),
        ];
        args.extend(incidences.iter().map(|t| t.to_string()));
        let out = std::process::Command::new("python3")
            .args(&args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout)
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect()
    }
}

/// The geometries the round trip checks, (θi, φr, θr), by kind.
const GEOMETRIES: [(&str, (f64, f64, f64)); 22] = [
    ("specular", (30.0, 180.0, 30.0)),
    ("specular", (60.0, 180.0, 60.0)),
    ("near specular", (60.0, 175.0, 62.0)),
    ("specular", (75.0, 180.0, 75.0)),
    ("near specular", (45.0, 170.0, 45.0)),
    ("retro rim", (30.0, 0.0, 32.5)),
    ("retro rim", (60.0, 0.0, 57.5)),
    ("retro rim", (60.0, 0.0, 62.5)),
    ("retro rim", (45.0, 3.5, 45.0)),
    ("retro rim", (75.0, 0.0, 72.5)),
    ("grazing light", (85.0, 90.0, 40.0)),
    ("grazing light", (80.0, 180.0, 60.0)),
    ("grazing view", (30.0, 45.0, 85.0)),
    ("grazing light", (85.0, 0.0, 60.0)),
    ("grazing view", (60.0, 120.0, 88.0)),
    ("grazing light", (86.0, 150.0, 20.0)),
    ("interior", (10.0, 90.0, 20.0)),
    ("interior", (20.0, 45.0, 50.0)),
    ("interior", (40.0, 120.0, 30.0)),
    ("interior", (50.0, 60.0, 15.0)),
    ("interior", (0.0, 0.0, 45.0)),
    ("interior", (35.0, 135.0, 70.0)),
];

/// The incidences whose ρ is compared.
const RHO_INCIDENCES: [f64; 10] = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 85.0];

/// ρ(θi) at the table's θi nodes, as the adapted BSDF's TIS lines give them.
fn tis_of(bsdf: &Path) -> (Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(bsdf).unwrap();
    let mut l = text
        .lines()
        .skip_while(|l| !l.starts_with("AngleOfIncidence"));
    l.next();
    let ti: Vec<f64> = l
        .next()
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    let tis: Vec<f64> = text
        .lines()
        .filter_map(|l| l.strip_prefix("TIS "))
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(ti.len(), tis.len());
    (ti, tis)
}

/// gonio's pab-opto files of a raw file, one per θi, for `pabopto2bsdf`: the measurements as
/// they are (no reciprocity, no completion), mirrored to φ = 360 − φr (the sample is
/// isotropic: the other half of the hemisphere), the light at azimuth 0.
fn pabopto_files(raw: &Path, dir: &Path) -> Vec<PathBuf> {
    let text = std::fs::read_to_string(raw).unwrap();
    let mut by_ti: Vec<(f64, String)> = Vec::new();
    for l in text.lines().skip(1).filter(|l| !l.starts_with('#')) {
        let v: Vec<f64> = l.split_whitespace().map(|s| s.parse().unwrap()).collect();
        let [ti, phr, tr, q] = v[..] else { continue };
        let at = match by_ti.iter().position(|b| b.0 == ti) {
            Some(i) => i,
            None => {
                by_ti.push((ti, String::new()));
                by_ti.len() - 1
            }
        };
        let s = &mut by_ti[at].1;
        s.push_str(&format!("{tr} {phr} {q}\n"));
        if phr > 0.0 && phr < 180.0 {
            s.push_str(&format!("{tr} {} {q}\n", 360.0 - phr));
        }
    }
    by_ti
        .iter()
        .map(|(ti, data)| {
            let p = dir.join(format!("pab-{ti}.txt"));
            std::fs::write(
                &p,
                format!("#sample_name \"gonio\"\n#format: theta phi BSDF\n#incident_angle {ti} 0\n{data}"),
            )
            .unwrap();
            p
        })
        .collect()
}

/// The Radiance round trip of one table: `checkBSDF` accepts the file and its maximum
/// hemispherical reflectance, Radiance's ρ(θi) at [`RHO_INCIDENCES`] and `rtrace`'s q at
/// [`GEOMETRIES`] agree with gonio's within 2 % and 3 %; then the same geometries through
/// `pabopto2bsdf` + `bsdf2ttree -g 7` from the raw data, printed beside them (no bound: that
/// is what the comparison measures).
fn radiance_round_trip(r: &Radiance, what: &str, raw: &Path, tsv: &Path, bsdf: &Path, xml: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let check = r.run("checkBSDF", &[xml.to_str().unwrap()], "");
    assert!(check.contains("Type: Isotropic_Tensor_Tree"), "{check}");
    let (ti, tis) = tis_of(bsdf);
    let rho_max = tis.iter().copied().fold(0.0, f64::max);
    // "Interior Refl\t 9.4  9.4  9.4\t\t 12.2%\t\t0.11 deg": the front (+Z) reflection.
    let interior = check
        .lines()
        .find(|l| l.starts_with("Interior Refl") && l.contains('%'))
        .unwrap();
    let max_tot: f64 = interior
        .split('\t')
        .find_map(|f| f.trim().strip_suffix('%'))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    println!(
        "{what}: checkBSDF: {} (gonio's ρ from {:.4} to {rho_max:.4})",
        interior.replace('\t', " "),
        tis.iter().copied().fold(f64::INFINITY, f64::min)
    );
    // Its maximum over bands of incidence 1/32 of the square wide (the last one from 61° to
    // 90°, so the band's mean, not ρ(90°)), printed to 0.1 %: within gonio's range of ρ.
    let rho_min = tis.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        max_tot / 100.0 >= 0.98 * rho_min - 0.0005 && max_tot / 100.0 <= 1.02 * rho_max + 0.0005,
        "{what}: checkBSDF's maximum {max_tot} % outside gonio's ρ {rho_min}…{rho_max}"
    );
    let rho = r.rho(xml, &RHO_INCIDENCES);
    println!("{what}: θi  gonio ρ  Radiance ρ  diff");
    for (&t, &rr) in RHO_INCIDENCES.iter().zip(&rho) {
        let g = tis[ti.iter().position(|&x| x == t).unwrap()];
        println!(
            "{what}: {t:4}  {g:.5}  {rr:.5}  {:+.2} %",
            100.0 * (rr / g - 1.0)
        );
        assert!((rr / g - 1.0).abs() < 0.02, "{what}: ρ({t}) {rr} vs {g}");
    }
    let table = read_tsv(tsv);
    let geometries: Vec<(f64, f64, f64)> = GEOMETRIES.iter().map(|g| g.1).collect();
    let got = r.rtrace_q(dir.path(), xml, &geometries);
    // Radiance's own fit of the raw measurements, for comparison.
    let files = pabopto_files(raw, dir.path());
    let mut args: Vec<&str> = files.iter().map(|p| p.to_str().unwrap()).collect();
    args.insert(0, "-n");
    args.insert(1, "2");
    let sir = dir.path().join("fit.sir");
    std::fs::write(&sir, r.run_bytes("pabopto2bsdf", &args, "")).unwrap();
    let pab = dir.path().join("pabopto.xml");
    std::fs::write(
        &pab,
        r.run_bytes("bsdf2ttree", &["-g", "7", sir.to_str().unwrap()], ""),
    )
    .unwrap();
    let theirs = r.rtrace_q(dir.path(), &pab, &geometries);
    println!("{what}: kind  θi φr θr  table q  rtrace(gonio)  diff  rtrace(pabopto2bsdf)  diff");
    let mut worst: f64 = 0.0;
    for ((kind, g), (&q, &p)) in GEOMETRIES.iter().zip(got.iter().zip(&theirs)) {
        let want = table.interp(g.0, g.1, g.2);
        println!(
            "{what}: {kind:14} {:4} {:5} {:5}  {want:.5}  {q:.5}  {:+.2} %  {p:.5}  {:+.1} %",
            g.0,
            g.1,
            g.2,
            100.0 * (q / want - 1.0),
            100.0 * (p / want - 1.0)
        );
        worst = worst.max((q / want - 1.0).abs());
    }
    println!(
        "{what}: {} ({} bytes), largest difference {:.2} %; pabopto2bsdf + bsdf2ttree -g 7: {} bytes",
        xml.display(),
        std::fs::metadata(xml).unwrap().len(),
        100.0 * worst,
        std::fs::metadata(&pab).unwrap().len()
    );
    assert!(
        worst < 0.03,
        "{what}: rtrace {:.2} % off the table",
        100.0 * worst
    );
    // The peaks on their own sides: at θi = 60° the table's specular value is half again its
    // retro value, and so are Radiance's.
    let at = |g: (f64, f64, f64)| got[geometries.iter().position(|&x| x == g).unwrap()];
    let (spec, retro) = (at((60.0, 180.0, 60.0)), at((60.0, 0.0, 62.5)));
    let (t_spec, t_retro) = (
        table.interp(60.0, 180.0, 60.0),
        table.interp(60.0, 0.0, 62.5),
    );
    assert_eq!(spec > retro, t_spec > t_retro, "{spec} {retro}");
}

/// The paper fixture's default table through Radiance.
#[test]
fn radiance_reads_the_paper_fixture_as_the_table() {
    let Some(r) = Radiance::find() else { return };
    let d = tempfile::tempdir().unwrap();
    let (tsv, bsdf, xml) = (
        d.path().join("t.tsv"),
        d.path().join("t.bsdf"),
        d.path().join("road.xml"),
    );
    gonio()
        .arg("complete")
        .arg(fixture_raw())
        .arg("--table")
        .arg(&tsv)
        .arg("-o")
        .arg(&bsdf)
        .arg("--radiance")
        .arg(&xml)
        .args(["--name", "paper fixture"])
        .assert()
        .success()
        .stdout(predicate::str::contains("Radiance XML BSDF"));
    let text = std::fs::read_to_string(&xml).unwrap();
    assert!(text.contains("<Name>paper fixture</Name>"));
    radiance_round_trip(&r, "paper fixture", &fixture_raw(), &tsv, &bsdf, &xml);
}

/// A dry run of a road marking on the embedded simulator with `radiance = true`: its run
/// directory's `table-radiance.xml`, named after the sample, through Radiance.
#[test]
fn radiance_reads_a_dry_run_marking_as_the_table() {
    let Some(r) = Radiance::find() else { return };
    let d = tempfile::tempdir().unwrap();
    let text = shipped_dry_run(d.path())
        .replace("sample = \"asphalt\"", "sample = \"marking\"")
        .replace("sample = \"asphalt-sim\"", "sample = \"marking-sim\"")
        .replace("grid = \"default\"", "grid = \"default\"\nradiance = true");
    assert!(text.contains("radiance = true") && text.contains("\"marking\""));
    std::fs::write(d.path().join("dry-run.toml"), &text).unwrap();
    gonio()
        .arg("run")
        .arg(d.path().join("dry-run.toml"))
        .assert()
        .success();
    let run = std::fs::read_dir(d.path().join("runs/dry-run"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let xml = run.join("table-radiance.xml");
    assert!(std::fs::read_to_string(&xml)
        .unwrap()
        .contains("<Name>marking-sim</Name>"));
    // `gonio rtable` on the run's table names the .RTB after the run's sample too.
    gonio()
        .arg("rtable")
        .arg(run.join("table.tsv"))
        .arg("--rtb")
        .arg(d.path().join("m.RTB"))
        .assert()
        .success();
    assert_eq!(read_rtb(&d.path().join("m.RTB")).name, "marking-sim");
    radiance_round_trip(
        &r,
        "dry-run marking",
        &run.join("raw.txt"),
        &run.join("table.tsv"),
        &run.join("table.bsdf"),
        &xml,
    );
}

/// Every file gonio writes for other programs is ASCII, as their formats are (a reader that
/// opens them with the platform's default codec, cp1252 on Windows, fails on UTF-8 bytes):
/// the adapted BSDF, the Zemax BSDF, the TSV, the r-table text, the DIALux .RTB and the
/// Radiance XML.
#[test]
fn every_output_for_other_programs_is_ascii() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n);
    gonio()
        .arg("complete")
        .arg(fixture_raw())
        .arg("-o")
        .arg(p("t.bsdf"))
        .arg("--table")
        .arg(p("t.tsv"))
        .arg("--zemax")
        .arg(p("t-zemax.bsdf"))
        .arg("--radiance")
        .arg(p("t.xml"))
        .assert()
        .success();
    gonio()
        .arg("rtable")
        .arg(p("t.tsv"))
        .arg("-o")
        .arg(p("rtable.txt"))
        .arg("--rtb")
        .arg(p("t.RTB"))
        .assert()
        .success();
    for f in [
        "t.bsdf",
        "t-zemax.bsdf",
        "t.tsv",
        "rtable.txt",
        "t.RTB",
        "t.xml",
    ] {
        let bytes = std::fs::read(p(f)).unwrap();
        let bad = bytes.iter().position(|b| !b.is_ascii());
        assert!(
            bad.is_none(),
            "{f}: byte {:#x} at {}",
            bytes[bad.unwrap_or(0)],
            bad.unwrap_or(0)
        );
        println!("{f}: {} bytes, ASCII", bytes.len());
    }
    // The Zemax file's values at 8 significant digits, like the other tables.
    let zemax = std::fs::read_to_string(p("t-zemax.bsdf")).unwrap();
    let longest = zemax
        .lines()
        .skip_while(|l| *l != "DataBegin")
        .flat_map(|l| l.split(' '))
        .filter_map(|v| {
            v.parse::<f64>()
                .ok()
                .map(|_| v.trim_start_matches("0.").len())
        })
        .max()
        .unwrap();
    assert!(longest <= 12, "a value of {longest} characters");
}
