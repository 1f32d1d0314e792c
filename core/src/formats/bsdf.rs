//! The paper's adapted Radiant Imaging / Zemax BSDF file.
//!
//! Keywords as in the Radiant/Zemax tabular BSDF format (`Source`, `Symmetry PlaneSymmetrical`,
//! `SpectralContent Monochrome`, `ScatterType BRDF`, `SampleRotation`, `AngleOfIncidence`,
//! `ScatterAzimuth`, `ScatterRadial`, `DataBegin`/`DataEnd`, one `TIS` line per incidence
//! block), adapted as the paper does: the angles are normal-based (θi, φr, θr of DESIGN.md),
//! not specular-centred. Each incidence block holds one line per azimuth φr with one value per
//! θr. TIS is the hemispherical reflectance ρ(θi) of the block.

use std::fmt::Write as _;
use std::path::Path;

use super::{format_err, parse_f64, push_line, push_value, read_text, FormatError};
use crate::table::BrdfTable;

/// The file's explanatory header (comment lines), in ASCII: the format is ASCII, and a
/// reader that opens it with its platform's default codec (cp1252 on Windows) fails on
/// UTF-8 bytes.
const HEADER: &str = "\
# gonio adapted Radiant BSDF (after Dumont et al., tabulation and completion of measured BRDF)
# Angles in degrees and NORMAL-BASED, not specular-centred:
#   AngleOfIncidence = thetai, lighting angle from the surface normal
#   ScatterAzimuth   = phir, angle between lighting and viewing half-planes; 0 = retroreflection
#                      side (viewer on the light's side), 180 = specular side
#   ScatterRadial    = thetar, viewing angle from the surface normal
# Values: luminance coefficient q = L/E in cd/m2/lx (= 1/sr, numerically the BRDF),
#   written to 8 significant digits.
# TIS = hemispherical reflectance rho(thetai) = integral of q cos(thetar) dw over the block.
# Data: one block per thetai, one line per phir, one value per thetar.
";

fn axis_line(s: &mut String, name: &str, axis: &[f64]) {
    let _ = writeln!(s, "{name} {}", axis.len());
    let vals: Vec<String> = axis.iter().map(|v| v.to_string()).collect();
    let _ = writeln!(s, "{}", vals.join(" "));
}

/// The file's text. `source` names where the data came from (e.g. `Measured`). Values (q and
/// TIS) at [`super::DIGITS`] significant digits, angles in full; θi blocks formatted in
/// parallel.
pub fn to_string(t: &BrdfTable, source: &str) -> String {
    String::from_utf8(to_bytes(t, source)).expect("the writer writes UTF-8")
}

/// The file's bytes, as [`to_string`] (what [`write()`] writes).
pub fn to_bytes(t: &BrdfTable, source: &str) -> Vec<u8> {
    to_bytes_with_tis(t, source, &t.rho_all())
}

/// [`to_bytes`] with the TIS of each θi block given: `tis` is [`BrdfTable::rho_all`], when
/// the caller has it already.
///
/// # Panics
/// If `tis` does not have one value per θi.
pub fn to_bytes_with_tis(t: &BrdfTable, source: &str, tis: &[f64]) -> Vec<u8> {
    let head = head(t, source);
    let size = head.len() + t.len() * 11 + t.ti.len() * 16 + TAIL.len();
    super::blocks_to_bytes(
        head.as_bytes(),
        t.ti.len(),
        block_writer(t, tis),
        TAIL,
        size,
    )
}

/// Writes the file atomically.
pub fn write(path: &Path, t: &BrdfTable, source: &str) -> std::io::Result<()> {
    write_with_tis(path, t, source, &t.rho_all())
}

/// [`write`] with the TIS of each θi block given (see [`to_bytes_with_tis`]). The θi blocks
/// are formatted in parallel and written as they are done, into a temporary file that is
/// fsynced and renamed over `path` at the end ([`crate::atomic::AtomicFile`]); the bytes are
/// those of [`to_bytes_with_tis`].
///
/// # Panics
/// If `tis` does not have one value per θi.
pub fn write_with_tis(
    path: &Path,
    t: &BrdfTable,
    source: &str,
    tis: &[f64],
) -> std::io::Result<()> {
    let head = head(t, source);
    super::write_blocks(
        path,
        head.as_bytes(),
        t.ti.len(),
        block_writer(t, tis),
        TAIL,
    )
}

/// The last line.
const TAIL: &[u8] = b"DataEnd\n";

/// Everything before the first θi block.
fn head(t: &BrdfTable, source: &str) -> String {
    let mut s = String::with_capacity(2048);
    s.push_str(HEADER);
    let _ = writeln!(s, "Source {source}");
    s.push_str("Symmetry PlaneSymmetrical\nSpectralContent Monochrome\nScatterType BRDF\n");
    s.push_str("SampleRotation 1\n0\n");
    axis_line(&mut s, "AngleOfIncidence", &t.ti);
    axis_line(&mut s, "ScatterAzimuth", &t.phr);
    axis_line(&mut s, "ScatterRadial", &t.tr);
    s.push_str("Monochrome\nDataBegin\n");
    s
}

/// What appends θi block `i` to a buffer: its TIS line, then one line per φr.
fn block_writer<'a>(t: &'a BrdfTable, tis: &'a [f64]) -> impl Fn(usize, &mut Vec<u8>) + Sync + 'a {
    assert_eq!(tis.len(), t.ti.len(), "one TIS per θi");
    move |i, b| {
        b.reserve(t.phr.len() * t.tr.len() * 12 + 32);
        b.extend_from_slice(b"TIS ");
        push_value(b, tis[i]);
        b.push(b'\n');
        let block = t.q.index_axis(ndarray::Axis(0), i);
        for row in block.outer_iter() {
            match row.as_slice() {
                // Contiguous rows (every table gonio builds): one line at once.
                Some(row) => push_line(b, row, b' ', b'\n'),
                None => push_line(b, &row.to_vec(), b' ', b'\n'),
            }
        }
    }
}

/// A BSDF file read back: the table and the TIS of each block as written.
#[derive(Debug, Clone)]
pub struct BsdfFile {
    /// The table.
    pub table: BrdfTable,
    /// TIS per θi block.
    pub tis: Vec<f64>,
    /// The `Source` keyword's value.
    pub source: String,
}

/// Line cursor skipping comments and blank lines.
struct Lines<'a> {
    it: std::iter::Enumerate<std::str::Lines<'a>>,
    path: &'a Path,
    last: usize,
}

impl<'a> Lines<'a> {
    fn next(&mut self) -> Result<(usize, &'a str), FormatError> {
        for (i, l) in self.it.by_ref() {
            let l = l.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            self.last = i + 1;
            return Ok((i + 1, l));
        }
        Err(format_err(
            self.path,
            Some(self.last),
            "unexpected end of file",
        ))
    }

    fn keyword(&mut self, kw: &str) -> Result<(usize, Vec<&'a str>), FormatError> {
        let (n, l) = self.next()?;
        let mut f = l.split_whitespace();
        if f.next() != Some(kw) {
            return Err(format_err(self.path, Some(n), format!("expected '{kw}'")));
        }
        Ok((n, f.collect()))
    }

    fn numbers(&mut self, count: usize) -> Result<Vec<f64>, FormatError> {
        let (n, l) = self.next()?;
        let v: Vec<f64> = l
            .split_whitespace()
            .map(|s| parse_f64(self.path, n, s))
            .collect::<Result<_, _>>()?;
        if v.len() != count {
            return Err(format_err(
                self.path,
                Some(n),
                format!("expected {count} numbers, found {}", v.len()),
            ));
        }
        Ok(v)
    }

    fn axis(&mut self, kw: &str) -> Result<Vec<f64>, FormatError> {
        let (n, f) = self.keyword(kw)?;
        let count: usize = f
            .first()
            .and_then(|s| s.parse().ok())
            .filter(|&c| c > 0)
            .ok_or_else(|| {
                format_err(self.path, Some(n), format!("'{kw}' needs a positive count"))
            })?;
        let v = self.numbers(count)?;
        if !v.windows(2).all(|w| w[0] < w[1]) {
            return Err(format_err(
                self.path,
                Some(n + 1),
                format!("{kw} values must increase"),
            ));
        }
        Ok(v)
    }
}

/// Reads a file written by [`write()`] (or any file of the same layout with one rotation).
pub fn read(path: &Path) -> Result<BsdfFile, FormatError> {
    let text = read_text(path)?;
    if super::zemax::is_zemax(&text) {
        return Err(format_err(
            path,
            Some(1),
            "a Zemax BSDF in specular-centred coordinates (gonio complete --zemax) is not a \
             table gonio reads back: give the TSV or the adapted BSDF",
        ));
    }
    let mut l = Lines {
        it: text.lines().enumerate(),
        path,
        last: 0,
    };
    let (_, src) = l.keyword("Source")?;
    let source = src.join(" ");
    for (kw, want) in [
        ("Symmetry", "PlaneSymmetrical"),
        ("SpectralContent", "Monochrome"),
        ("ScatterType", "BRDF"),
    ] {
        let (n, f) = l.keyword(kw)?;
        if f != [want] {
            return Err(format_err(
                path,
                Some(n),
                format!("only '{kw} {want}' is supported"),
            ));
        }
    }
    let (n, f) = l.keyword("SampleRotation")?;
    if f != ["1"] {
        return Err(format_err(
            path,
            Some(n),
            "only one sample rotation is supported",
        ));
    }
    l.numbers(1)?;
    let ti = l.axis("AngleOfIncidence")?;
    let phr = l.axis("ScatterAzimuth")?;
    let tr = l.axis("ScatterRadial")?;
    l.keyword("Monochrome")?;
    l.keyword("DataBegin")?;
    let mut table = BrdfTable::zeros(ti, phr, tr);
    let mut tis = Vec::with_capacity(table.ti.len());
    for i in 0..table.ti.len() {
        let (n, f) = l.keyword("TIS")?;
        let [v] = f[..] else {
            return Err(format_err(path, Some(n), "TIS needs one value"));
        };
        tis.push(parse_f64(path, n, v)?);
        for j in 0..table.phr.len() {
            for (k, v) in l.numbers(table.tr.len())?.into_iter().enumerate() {
                table.q[[i, j, k]] = v;
            }
        }
    }
    l.keyword("DataEnd")?;
    Ok(BsdfFile { table, tis, source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact_to_eight_digits() {
        let mut t = BrdfTable::zeros(
            vec![0.0, 45.0, 90.0],
            vec![0.0, 2.5, 180.0],
            vec![0.0, 30.0, 89.0],
        );
        for ((i, j, k), v) in t.q.indexed_iter_mut() {
            *v = 0.01 + (i * 9 + j * 3 + k) as f64 / 7.0;
        }
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.bsdf");
        write(&p, &t, "Measured").unwrap();
        let back = read(&p).unwrap();
        let close = |a: f64, b: f64| a == b || ((a - b) / b).abs() <= 5.000001e-8;
        assert_eq!(
            (&back.table.ti, &back.table.phr, &back.table.tr),
            (&t.ti, &t.phr, &t.tr)
        );
        assert!(back.table.q.iter().zip(&t.q).all(|(a, b)| close(*a, *b)));
        // Values read back from the file are written back to the same text.
        assert_eq!(
            to_string(&back.table, "Measured").lines().last(),
            Some("DataEnd")
        );
        assert_eq!(
            super::super::tsv::to_string(&back.table),
            super::super::tsv::to_string(&t)
        );
        assert_eq!(back.source, "Measured");
        assert!(back.tis.iter().zip(t.rho_all()).all(|(a, b)| close(*a, b)));
        let tsv = d.path().join("t.tsv");
        super::super::tsv::write(&tsv, &t).unwrap();
        assert_eq!(super::super::tsv::read(&tsv).unwrap(), back.table);
    }

    #[test]
    fn truncated_file_names_a_line() {
        let t = BrdfTable::zeros(vec![0.0], vec![0.0, 180.0], vec![0.0, 45.0]);
        let text = to_string(&t, "Measured");
        let cut = &text[..text.len() - 12];
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.bsdf");
        std::fs::write(&p, cut).unwrap();
        let e = read(&p).unwrap_err();
        assert!(e.line.is_some(), "{e}");
    }
}
