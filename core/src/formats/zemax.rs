//! The Zemax / Radiant tabular BSDF file in the format's own, specular-centred coordinates, as
//! OpticStudio's tabular BSDF scattering model and Radiant's tools read it (unlike
//! [`super::bsdf`], the paper's normal-based adaptation).
//!
//! The format (Radiant Imaging's "BSDF Data Interchange File Format", now Zemax's "Tabular
//! BSDF data file format"): keywords `Source`, `Symmetry`, `SpectralContent`, `ScatterType`,
//! `SampleRotation`, `AngleOfIncidence`, `ScatterAzimuth`, `ScatterRadial`, then per angle of
//! incidence a `TIS` line and one line per azimuth with one value per radial angle. The scatter
//! angles are polar coordinates about the specular ray: radial 0 is the specular direction and
//! grows outward; azimuth 0 points from the specular direction toward the sample normal and
//! grows counter-clockwise. `PlaneSymmetrical` data are symmetric about the plane of incidence,
//! so the azimuth runs over 0…180 only.
//!
//! **Geometry.** In gonio's frame (the light in the x–z half-plane, x > 0; [`crate::angles`])
//! the specular ray of θi is s = (−sin θi, 0, cos θi). The azimuth-0 axis is the unit tangent at
//! s toward the normal, u₀ = (cos θi, 0, sin θi) (at θi = 0 it is +x, the limit, pointing to the
//! light's side), and u₉₀ = s × u₀ = (0, 1, 0). The direction of radial ρ and azimuth α is
//! d = cos ρ·s + sin ρ·(cos α·u₀ + sin α·u₉₀): its θr = angle(d, z) and φr = atan2(|d_y|, d_x)
//! (isotropy folds the two sides of the plane together). Azimuth 0 at radial θi is the normal,
//! at 2θi the retroreflection direction; azimuth 180 at 90 − θi is the specular-side horizon.
//!
//! **Resampling.** Each value is the table's trilinear lookup (what a reader of the table
//! assumes) at that direction, at the table's own θi nodes, so the file adds no interpolation
//! in θi. On the scatter grid ([`AZIMUTH_STEP`] × [`RADIAL_STEP`]) the error is that of sampling
//! the piecewise-linear table and reading it back bilinearly in (azimuth, radial): second order
//! in the steps where q is smooth, up to a cell's variation across sharp features (the retro
//! and specular peaks of a 1° table). The radial axis runs to 90° + the largest θi, so every
//! direction of the viewing hemisphere is on the grid; the rest of the rectangle points below
//! the surface, where the file holds 0 (no light is scattered there). A reader interpolating
//! across the horizon therefore sees q fall to 0 within one radial step of it.
//!
//! **TIS** of each incidence block is the table's hemispherical reflectance ρ(θi) =
//! ∫ q cos θr dω ([`BrdfTable::rho`]), the fraction of the incident flux that is scattered.

use std::fmt::Write as _;
use std::path::Path;

use crate::angles::{angle_between, dot, Vec3};
use crate::table::BrdfTable;

/// Step of the azimuth axis (degrees, 0…180).
pub const AZIMUTH_STEP: f64 = 2.0;
/// Step of the radial axis (degrees, 0…90 + the largest θi).
pub const RADIAL_STEP: f64 = 1.0;
/// First line of every file gonio writes in this format; the adapted reader refuses it.
pub const MARKER: &str = "# gonio Zemax/Radiant tabular BSDF, specular-centred coordinates";

const HEADER: &str = "\
# Angles in degrees. AngleOfIncidence = thetai (from the normal; also the specular angle).
# ScatterRadial = angle from the specular ray; ScatterAzimuth = angle about the specular ray,
#   0 pointing from the specular direction toward the sample normal (then on to the
#   retroreflection side), 180 away from it; PlaneSymmetrical: 0...180 only.
# Values: luminance coefficient q = L/E in cd/m2/lx (= 1/sr, numerically the BRDF),
#   written to 8 significant digits; 0 where the direction points below the surface.
# TIS = hemispherical reflectance rho(thetai) = integral of q cos(thetar) dw over the block.
";

/// The specular ray s and the azimuth axes u₀, u₉₀ of incidence `ti` (degrees).
pub fn frame(ti: f64) -> (Vec3, Vec3, Vec3) {
    let (sin, cos) = ti.to_radians().sin_cos();
    ([-sin, 0.0, cos], [cos, 0.0, sin], [0.0, 1.0, 0.0])
}

/// The gonio angles (φr, θr) of the direction at `azimuth`, `radial` (degrees) about the
/// specular ray of `ti`, or `None` when it points below the surface.
pub fn to_gonio(ti: f64, azimuth: f64, radial: f64) -> Option<(f64, f64)> {
    let (s, u0, u90) = frame(ti);
    let (sr, cr) = radial.to_radians().sin_cos();
    let (sa, ca) = azimuth.to_radians().sin_cos();
    let d: Vec3 = std::array::from_fn(|k| cr * s[k] + sr * (ca * u0[k] + sa * u90[k]));
    // Rounding puts directions on the horizon a few ulps either side of it.
    if d[2] < -1e-9 {
        return None;
    }
    let horizontal = d[0].hypot(d[1]);
    let tr = horizontal.atan2(d[2].max(0.0)).to_degrees();
    let phr = if horizontal < 1e-12 {
        0.0
    } else {
        d[1].abs().atan2(d[0]).to_degrees()
    };
    Some((phr, tr))
}

/// The (azimuth, radial) of gonio's (θi, φr, θr), the inverse of [`to_gonio`].
pub fn from_gonio(ti: f64, phr: f64, tr: f64) -> (f64, f64) {
    let (s, u0, u90) = frame(ti);
    let v = crate::angles::view_dir(phr, tr);
    let radial = angle_between(v, s);
    let (a, b) = (dot(v, u0), dot(v, u90));
    let azimuth = if a.hypot(b) < 1e-12 {
        0.0
    } else {
        b.abs().atan2(a).to_degrees()
    };
    (azimuth, radial)
}

/// `0, step, 2·step, …` up to `end` included (`end` is a multiple of `step`).
fn axis(end: f64, step: f64) -> Vec<f64> {
    let n = (end / step).round() as usize;
    (0..=n).map(|i| i as f64 * step).collect()
}

/// The scatter axes of a table: azimuth 0…180, radial 0…90 + max θi (at most 180).
pub fn scatter_axes(t: &BrdfTable) -> (Vec<f64>, Vec<f64>) {
    let ti_max = t.ti.iter().copied().fold(0.0, f64::max);
    let radial_end = ((90.0 + ti_max) / RADIAL_STEP).ceil() * RADIAL_STEP;
    (
        axis(180.0, AZIMUTH_STEP),
        axis(radial_end.min(180.0), RADIAL_STEP),
    )
}

fn axis_line(s: &mut String, name: &str, axis: &[f64]) {
    let _ = writeln!(s, "{name} {}", axis.len());
    let vals: Vec<String> = axis.iter().map(|v| v.to_string()).collect();
    let _ = writeln!(s, "{}", vals.join(" "));
}

/// The file's text. `source` is the `Source` keyword's value (the format knows `Measured`).
pub fn to_string(t: &BrdfTable, source: &str) -> String {
    String::from_utf8(to_bytes_with_tis(t, source, &t.rho_all())).expect("the writer writes UTF-8")
}

/// The file's bytes, as [`to_string`], with the TIS of each θi block given: `tis` is
/// [`BrdfTable::rho_all`], when the caller has it already.
///
/// # Panics
/// If `tis` does not have one value per θi.
pub fn to_bytes_with_tis(t: &BrdfTable, source: &str, tis: &[f64]) -> Vec<u8> {
    let (azimuth, radial) = scatter_axes(t);
    let head = head(t, source, &azimuth, &radial);
    let size = t.ti.len() * azimuth.len() * radial.len() * 12 + head.len() + 16;
    let block = block_writer(t, tis, &azimuth, &radial);
    super::blocks_to_bytes(head.as_bytes(), t.ti.len(), block, TAIL, size)
}

/// Writes the file atomically.
pub fn write(path: &Path, t: &BrdfTable, source: &str) -> std::io::Result<()> {
    write_with_tis(path, t, source, &t.rho_all())
}

/// [`write`] with the TIS of each θi block given (see [`to_bytes_with_tis`]): the blocks
/// formatted in parallel and written as they are done, into a temporary file fsynced and
/// renamed over `path` at the end.
///
/// # Panics
/// If `tis` does not have one value per θi.
pub fn write_with_tis(
    path: &Path,
    t: &BrdfTable,
    source: &str,
    tis: &[f64],
) -> std::io::Result<()> {
    let (azimuth, radial) = scatter_axes(t);
    let head = head(t, source, &azimuth, &radial);
    let block = block_writer(t, tis, &azimuth, &radial);
    super::write_blocks(path, head.as_bytes(), t.ti.len(), block, TAIL)
}

/// The last line.
const TAIL: &[u8] = b"DataEnd\n";

/// Everything before the first incidence block.
fn head(t: &BrdfTable, source: &str, azimuth: &[f64], radial: &[f64]) -> String {
    let mut s = String::with_capacity(4096);
    let _ = writeln!(s, "{MARKER}");
    s.push_str(HEADER);
    let _ = writeln!(s, "Source {source}");
    s.push_str("Symmetry PlaneSymmetrical\nSpectralContent Monochrome\nScatterType BRDF\n");
    s.push_str("SampleRotation 1\n0\n");
    axis_line(&mut s, "AngleOfIncidence", &t.ti);
    axis_line(&mut s, "ScatterAzimuth", azimuth);
    axis_line(&mut s, "ScatterRadial", radial);
    s.push_str("\nMonochrome\nDataBegin\n");
    s
}

/// What appends incidence block `i` to a buffer: its TIS line, then one line per azimuth of
/// the table's lookups, at [`super::DIGITS`] significant digits like the other tables (in
/// full, 17 digits, the paper fixture's file was 16.7 MB; at 8 it is about half).
fn block_writer<'a>(
    t: &'a BrdfTable,
    tis: &'a [f64],
    azimuth: &'a [f64],
    radial: &'a [f64],
) -> impl Fn(usize, &mut Vec<u8>) + Sync + 'a {
    assert_eq!(tis.len(), t.ti.len(), "one TIS per θi");
    move |i, b| {
        let ti = t.ti[i];
        b.reserve(azimuth.len() * radial.len() * 12 + 32);
        b.extend_from_slice(b"TIS ");
        super::push_value(b, tis[i]);
        b.push(b'\n');
        let mut line = Vec::with_capacity(radial.len());
        for &a in azimuth {
            line.clear();
            line.extend(radial.iter().map(|&r| match to_gonio(ti, a, r) {
                Some((phr, tr)) => t.lookup(ti, phr, tr),
                None => 0.0,
            }));
            super::push_line(b, &line, b' ', b'\n');
        }
    }
}

/// Whether `text` is a file written by [`write()`] (its first line is [`MARKER`]).
pub fn is_zemax(text: &str) -> bool {
    text.lines().next().is_some_and(|l| l.trim_end() == MARKER)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn landmarks_of_the_specular_frame() {
        let close =
            |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9;
        // Radial 0: the specular direction (φr = 180, θr = θi).
        assert!(close(to_gonio(30.0, 77.0, 0.0).unwrap(), (180.0, 30.0)));
        // Azimuth 0: the normal at radial θi, retroreflection at 2θi.
        assert!((to_gonio(30.0, 0.0, 30.0).unwrap().1).abs() < 1e-9);
        assert!(close(to_gonio(30.0, 0.0, 60.0).unwrap(), (0.0, 30.0)));
        // Azimuth 180: the specular-side horizon at 90 − θi, below it beyond.
        assert!(close(to_gonio(30.0, 180.0, 60.0).unwrap(), (180.0, 90.0)));
        assert!(to_gonio(30.0, 180.0, 61.0).is_none());
        // Azimuth 90 leaves the plane of incidence.
        let (phr, tr) = to_gonio(30.0, 90.0, 20.0).unwrap();
        assert!(phr > 90.0 && phr < 180.0 && tr > 30.0, "{phr} {tr}");
    }

    #[test]
    fn the_two_mappings_are_inverse() {
        for ti in [0.0, 1.0, 30.0, 60.0, 85.0, 89.0] {
            for phr in [0.0, 2.5, 45.0, 90.0, 135.0, 179.0, 180.0] {
                for tr in [1.0, 10.0, 45.0, 80.0, 89.0] {
                    let (a, r) = from_gonio(ti, phr, tr);
                    let (p2, t2) = to_gonio(ti, a, r).unwrap();
                    assert!(
                        (p2 - phr).abs() < 1e-7 && (t2 - tr).abs() < 1e-7,
                        "({ti}, {phr}, {tr}) -> ({a}, {r}) -> ({p2}, {t2})"
                    );
                }
            }
        }
    }

    #[test]
    fn lambertian_table_is_flat_above_the_horizon() {
        let ti = vec![0.0, 45.0, 80.0];
        let phr: Vec<f64> = (0..=18).map(|i| i as f64 * 10.0).collect();
        let tr: Vec<f64> = (0..=9).map(|i| i as f64 * 10.0).collect();
        let mut t = BrdfTable::zeros(ti, phr, tr);
        t.q.fill(0.25 / std::f64::consts::PI);
        let text = to_string(&t, "Measured");
        assert!(is_zemax(&text));
        let (az, rad) = scatter_axes(&t);
        assert_eq!((az.len(), rad.len(), rad[rad.len() - 1]), (91, 171, 170.0));
        let data: Vec<&str> = text
            .lines()
            .skip_while(|l| *l != "DataBegin")
            .skip(1)
            .collect();
        let q = 0.25 / std::f64::consts::PI;
        for (i, &ti) in t.ti.iter().enumerate() {
            let block = &data[i * (az.len() + 1)..(i + 1) * (az.len() + 1)];
            let tis: f64 = block[0].strip_prefix("TIS ").unwrap().parse().unwrap();
            assert!((tis - 0.25).abs() < 1e-12, "{tis}");
            for (j, line) in block[1..].iter().enumerate() {
                for (k, v) in line.split(' ').enumerate() {
                    let v: f64 = v.parse().unwrap();
                    let above = to_gonio(ti, az[j], rad[k]).is_some();
                    let want = if above { q } else { 0.0 };
                    // Written to 8 significant digits: within half a unit of the 8th.
                    assert!(
                        (v - want).abs() <= 5e-8 * want,
                        "θi {ti} az {} rad {}: {v}",
                        az[j],
                        rad[k]
                    );
                }
            }
        }
        assert_eq!(data.last(), Some(&"DataEnd"));
    }
}
