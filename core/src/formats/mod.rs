//! Output formats of a completed table: the paper's adapted Radiant BSDF file, the Zemax /
//! Radiant BSDF in its own specular-centred coordinates, a flat TSV, and DIALux's r-table.

pub mod bsdf;
pub mod rtb;
pub mod tsv;
pub mod zemax;

use std::fmt;
use std::path::{Path, PathBuf};

/// A table file that could not be read back.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub struct FormatError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line, when the problem is on a line.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.path.display(), l, self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

/// Reads a completed table, BSDF if the file name ends in `.bsdf`, else TSV.
pub fn read_table(path: &Path) -> Result<crate::table::BrdfTable, FormatError> {
    read_table_with_u(path).map(|(t, _)| t)
}

/// [`read_table`], with the TSV's uncertainty column `u` when it has one (a BSDF file holds
/// none).
pub fn read_table_with_u(
    path: &Path,
) -> Result<(crate::table::BrdfTable, Option<crate::table::BrdfTable>), FormatError> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bsdf"))
    {
        bsdf::read(path).map(|f| (f.table, None))
    } else {
        tsv::read_with_u(path)
    }
}

/// Significant digits of the q and TIS values written to the table files. Eight digits hold
/// every value to a relative 5·10⁻⁸ (half a unit in the 8th digit), far below the
/// instrument's ~2 % noise and the completion's own error, and halve the files against the 17
/// digits of a full round trip. Angles are written in full (they must find their grid node).
pub const DIGITS: u32 = 8;

/// Exact powers of ten representable in f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// `a · 10^p`, one rounding when |p| ≤ 22 (every q value of a table).
fn scale(a: f64, p: i32) -> f64 {
    match p.unsigned_abs() as usize {
        k if k < POW10.len() && p >= 0 => a * POW10[k],
        k if k < POW10.len() => a / POW10[k],
        _ => a * 10f64.powi(p),
    }
}

/// The text of `v` rounded to [`DIGITS`] significant digits, in the shortest decimal that
/// reads back as that rounded value: trailing zeros dropped, plain notation from 1e-5 to
/// 1e9, scientific (`1.2345e-7`) outside. A value that already has at most 8 significant
/// digits (`0.05`) reads back bit for bit. Written into `buf`; returns the length.
///
/// Hand-written rather than taken from a shortest-float crate: those (ryu, zmij) give the
/// shortest string that round-trips the full double, i.e. up to 17 digits; what the files
/// need is the shortest string at 8 digits, which is one scaled rounding to an integer
/// mantissa and its digits — no parsing, no allocation, no `fmt` machinery, so a core
/// formats a million cells in about 15 ms.
pub fn value_text(v: f64, buf: &mut [u8; 32]) -> usize {
    fn put(buf: &mut [u8; 32], len: usize, bytes: &[u8]) -> usize {
        buf[len..len + bytes.len()].copy_from_slice(bytes);
        len + bytes.len()
    }
    if v == 0.0 {
        buf[0] = b'0';
        return 1;
    }
    if !v.is_finite() {
        return put(buf, 0, v.to_string().as_bytes());
    }
    let mut len = 0;
    if v < 0.0 {
        buf[0] = b'-';
        len = 1;
    }
    let a = v.abs();
    if !(1e-280..=1e280).contains(&a) {
        // Far outside any q: the slow exact route (no power-of-ten table reaches there).
        let r: f64 = format!("{a:.7e}").parse().unwrap_or(a);
        return put(buf, len, format!("{r:e}").as_bytes());
    }
    /// 10^DIGITS.
    const TOP: u64 = 100_000_000;
    // floor(log10 a) is floor(e2·log10 2) or one more, e2 the binary exponent.
    let e2 = ((a.to_bits() >> 52) as i32) - 1023;
    let mut e = (e2 * 78_913) >> 18;
    // Rounded to the nearest integer, ties up (x ≥ 10^6 here, so adding ½ is exact enough;
    // `f64::round` is a library call on the baseline x86-64 target).
    let mantissa = |e: i32| (scale(a, DIGITS as i32 - 1 - e) + 0.5) as u64;
    let mut m = mantissa(e);
    // One decade up when the estimate was low or rounding carried to 10^DIGITS.
    if m >= TOP {
        e += 1;
        m = mantissa(e).min(TOP - 1);
    }
    // Eight digits in two-digit steps (a short dependency chain), then trailing zeros off.
    let mut digits = [b'0'; 8];
    let (hi, lo) = ((m / 10_000) as usize, (m % 10_000) as usize);
    for (at, pair) in [(0, hi / 100), (2, hi % 100), (4, lo / 100), (6, lo % 100)] {
        digits[at] = b'0' + (pair / 10) as u8;
        digits[at + 1] = b'0' + (pair % 10) as u8;
    }
    let mut n = DIGITS as usize;
    while n > 1 && digits[n - 1] == b'0' {
        n -= 1;
    }
    let digits = &digits[..n];
    if (-5..9).contains(&e) {
        if e < 0 {
            len = put(buf, len, &b"0.00000"[..(1 - e) as usize]);
            len = put(buf, len, digits);
        } else if n as i32 <= e + 1 {
            len = put(buf, len, digits);
            len = put(buf, len, &b"00000000"[..(e + 1 - n as i32) as usize]);
        } else {
            let (int, frac) = digits.split_at(e as usize + 1);
            len = put(buf, len, int);
            buf[len] = b'.';
            len = put(buf, len + 1, frac);
        }
    } else {
        buf[len] = digits[0];
        len += 1;
        if n > 1 {
            buf[len] = b'.';
            len = put(buf, len + 1, &digits[1..]);
        }
        buf[len] = b'e';
        len = put(buf, len + 1, e.to_string().as_bytes());
    }
    len
}

/// Appends `v` as [`value_text`] writes it.
pub fn push_value(out: &mut Vec<u8>, v: f64) {
    let mut buf = [0u8; 32];
    let n = value_text(v, &mut buf);
    out.extend_from_slice(&buf[..n]);
}

/// `v` as [`value_text`] writes it.
pub fn format_value(v: f64) -> String {
    let mut buf = [0u8; 32];
    let n = value_text(v, &mut buf);
    String::from_utf8_lossy(&buf[..n]).into_owned()
}

pub(crate) fn format_err(
    path: &Path,
    line: Option<usize>,
    message: impl Into<String>,
) -> FormatError {
    FormatError {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

pub(crate) fn read_text(path: &Path) -> Result<String, FormatError> {
    std::fs::read_to_string(path).map_err(|e| format_err(path, None, format!("cannot read: {e}")))
}

pub(crate) fn parse_f64(path: &Path, line: usize, s: &str) -> Result<f64, FormatError> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format_err(path, Some(line), format!("'{s}' is not a finite number")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The value rounded to 8 significant digits the slow, obvious way: Rust's own exact
    /// formatting in scientific notation, parsed back.
    fn reference(v: f64) -> f64 {
        format!("{v:.7e}").parse().unwrap()
    }

    #[test]
    fn values_read_back_at_eight_significant_digits() {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        for i in 0..200_000 {
            // xorshift: values over 30 decades, both signs.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mant = 1.0 + (x >> 11) as f64 / (1u64 << 53) as f64 * 9.0;
            let v = mant * 10f64.powi((i % 31) - 20) * if i % 5 == 0 { -1.0 } else { 1.0 };
            let s = format_value(v);
            let back: f64 = s.parse().unwrap();
            let rel = ((back - v) / v).abs();
            assert!(rel <= 5.000001e-8, "{v:e} → {s}: {rel:e}");
            // Correctly rounded but for exact ties, which the scaling may break either way.
            let r = reference(v);
            assert!(
                back == r || ((back - r) / r).abs() < 1.1e-7,
                "{v:e} → {s} vs {r:e}"
            );
            // Shortest: no trailing zero in a fraction, at most 8 digits.
            let mantissa = s.split('e').next().unwrap();
            assert!(!(mantissa.contains('.') && mantissa.ends_with('0')), "{s}");
            let digits = mantissa
                .trim_start_matches(['-', '0', '.'])
                .replace('.', "");
            assert!(digits.trim_end_matches('0').len() <= 8, "{s}");
            // Formatting what was read back gives the same text.
            assert_eq!(format_value(back), s);
        }
    }

    #[test]
    fn short_values_are_exact_and_plain() {
        for (v, want) in [
            (0.05, "0.05"),
            (0.0, "0"),
            (1.0, "1"),
            (120.0, "120"),
            (0.30000000000000004, "0.3"),
            (0.123456789, "0.12345679"),
            (99999999.7, "100000000"),
            (2.5e9, "2.5e9"),
            (1.5e-7, "1.5e-7"),
            (-0.0125, "-0.0125"),
            (0.00001, "0.00001"),
            (123456789.0, "123456790"),
        ] {
            let s = format_value(v);
            assert_eq!(s, want, "{v}");
        }
        for v in [0.05, 0.1234, 3.75e-3, 42.0] {
            assert_eq!(format_value(v).parse::<f64>().unwrap(), v);
        }
    }
}
