//! Raw measurement files and plan files: strict parsing with errors that name file and line.
//!
//! A raw file is the instrument's own format: one comment line (any text), then one line per
//! measurement with 4 whitespace- or tab-separated numbers. More lines starting with `#` are
//! comments too; blank lines, CRLF endings, a missing final newline and a leading UTF-8 byte
//! order mark (which spreadsheet exports add) are accepted. Everything else is an error, named
//! with its line: CR-only line endings, invisible control bytes in a field, a plan point given
//! twice. gonio never guesses at a measurement.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::angles;

/// One measured point: the three angles (degrees) and the luminance coefficient q (sr⁻¹).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// θi, lighting angle from the normal.
    pub ti: f64,
    /// φr, azimuth between lighting and viewing half-planes (0 = retro side).
    pub phr: f64,
    /// θr, viewing angle from the normal.
    pub tr: f64,
    /// Luminance coefficient q = L/E.
    pub q: f64,
}

/// How the four columns of a raw file are to be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// `θi φr θr q`, gonio's and the paper's layout.
    #[default]
    Paper,
    /// `α β γ q` in the CIE 066 angle system (α = 90 − θr, β = 180 − φr, γ = θi).
    Cie066,
}

/// A raw or plan file that could not be read. Always names the file, and the line where
/// there is one (1-based, counting every line including comments).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub struct ParseError {
    /// The file being read.
    pub path: PathBuf,
    /// 1-based line number, when the problem is on a line.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.path.display(), l, self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

impl ParseError {
    /// An error in `path`, at `line` (1-based) when it is on a line.
    pub fn new(path: &Path, line: Option<usize>, message: impl Into<String>) -> ParseError {
        err(path, line, message)
    }
}

fn err(path: &Path, line: Option<usize>, message: impl Into<String>) -> ParseError {
    ParseError {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// Splits `text` into numeric rows of exactly `N` columns, with their 1-based line numbers.
/// The first line is always a comment; later `#` lines and blank lines are skipped. A first
/// line that reads as a row of `N` numbers is refused: a file without its header would
/// otherwise lose its first measurement without a word.
fn parse_rows<const N: usize>(
    text: &str,
    path: &Path,
    what: &str,
) -> Result<Vec<(usize, [f64; N])>, ParseError> {
    // A byte order mark glued to the first line hid a data line there from the header check
    // below (`\u{FEFF}0` is no number), and the file lost its first measurement silently.
    let text = strip_bom(text);
    if let Some(line) = cr_only_line(text) {
        return Err(err(
            path,
            Some(line),
            "a carriage return (CR) ends a line without a line feed (LF): the file has CR-only \
             (old Mac) line endings; convert them to LF or CR LF",
        ));
    }
    let mut rows = Vec::new();
    for (idx, raw_line) in text.split('\n').enumerate() {
        let lineno = idx + 1;
        let line = raw_line.strip_suffix('\r').unwrap_or(raw_line);
        if idx == 0 {
            let fields: Vec<&str> = line.split_whitespace().collect();
            if fields.len() == N && fields.iter().all(|f| f.parse::<f64>().is_ok()) {
                return Err(err(
                    path,
                    Some(1),
                    format!(
                        "reads as a data line ({what}), but the first line is the file's \
                         header comment (any text): add one above the data"
                    ),
                ));
            }
            continue;
        }
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != N {
            return Err(err(
                path,
                Some(lineno),
                format!("expected {N} columns ({what}), found {}", fields.len()),
            ));
        }
        let mut values = [0.0; N];
        for (i, field) in fields.iter().enumerate() {
            let v: f64 = field.parse().map_err(|_| {
                let message = match invisible(field) {
                    Some(c) => format!(
                        "column {}: '{}' holds the invisible character U+{:04X}",
                        i + 1,
                        field.escape_debug(),
                        c as u32
                    ),
                    None => format!("column {}: '{field}' is not a number", i + 1),
                };
                err(path, Some(lineno), message)
            })?;
            if !v.is_finite() {
                return Err(err(
                    path,
                    Some(lineno),
                    format!("column {}: '{field}' is not a finite number", i + 1),
                ));
            }
            values[i] = v;
        }
        rows.push((lineno, values));
    }
    if rows.is_empty() {
        return Err(err(path, None, format!("no data lines ({what}) found")));
    }
    Ok(rows)
}

fn check_range(
    path: &Path,
    line: usize,
    name: &str,
    v: f64,
    lo: f64,
    hi: f64,
) -> Result<(), ParseError> {
    if v < lo || v > hi {
        return Err(err(
            path,
            Some(line),
            format!("{name} = {v} is outside {lo}..{hi} degrees"),
        ));
    }
    Ok(())
}

/// Checks gonio-convention angles of one line.
fn check_angles(path: &Path, line: usize, ti: f64, phr: f64, tr: f64) -> Result<(), ParseError> {
    check_range(path, line, "θi", ti, 0.0, 90.0)?;
    check_range(path, line, "φr", phr, 0.0, 180.0)?;
    check_range(path, line, "θr", tr, 0.0, 90.0)
}

/// Smallest non-zero q a raw file may hold (sr⁻¹). Far below any detector (a road surface reads
/// 1e-4 … 10); the bound keeps the completion's logarithms, floors and squares inside `f64`
/// (5e-324, a denormal, made ln(0) and NaN cells).
pub const Q_SMALLEST: f64 = 1e-30;
/// Largest q a raw file may hold (sr⁻¹): no reflecting surface comes near (ρ ≤ 1 allows 1e30
/// only within 1e-30 sr); 1e308 overflowed ρ to infinity.
pub const Q_LARGEST: f64 = 1e30;

/// Parses the text of a raw file. `path` is only used in error messages.
pub fn parse_raw(text: &str, path: &Path, layout: Layout) -> Result<Vec<Sample>, ParseError> {
    let what = match layout {
        Layout::Paper => "θi φr θr q",
        Layout::Cie066 => "α β γ q",
    };
    parse_rows::<4>(text, path, what)?
        .into_iter()
        .map(|(line, [a, b, c, q])| {
            let (ti, phr, tr) = match layout {
                Layout::Paper => (a, b, c),
                Layout::Cie066 => {
                    check_range(path, line, "α", a, 0.0, 90.0)?;
                    check_range(path, line, "β", b, 0.0, 180.0)?;
                    check_range(path, line, "γ", c, 0.0, 90.0)?;
                    angles::from_cie066(a, b, c)
                }
            };
            check_angles(path, line, ti, phr, tr)?;
            if q < 0.0 {
                return Err(err(
                    path,
                    Some(line),
                    format!("q = {q} is negative (a luminance coefficient is ≥ 0)"),
                ));
            }
            if q != 0.0 && !(Q_SMALLEST..=Q_LARGEST).contains(&q) {
                return Err(err(
                    path,
                    Some(line),
                    format!(
                        "q = {q:e} is no luminance coefficient (0, or {Q_SMALLEST:e} to \
                         {Q_LARGEST:e} sr⁻¹): a unit or instrument error"
                    ),
                ));
            }
            Ok(Sample { ti, phr, tr, q })
        })
        .collect()
}

/// Reads and parses a raw file.
pub fn read_raw(path: &Path, layout: Layout) -> Result<Vec<Sample>, ParseError> {
    let text = read_text(path)?;
    parse_raw(&text, path, layout)
}

/// One point of a measurement plan: where to put the axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanPoint {
    /// θi.
    pub ti: f64,
    /// φr.
    pub phr: f64,
    /// θr.
    pub tr: f64,
}

impl PlanPoint {
    /// The sample measured here: these angles and `q`.
    pub fn measured(self, q: f64) -> Sample {
        Sample {
            ti: self.ti,
            phr: self.phr,
            tr: self.tr,
            q,
        }
    }
}

/// Parses a plan file: the raw format without the q column. A point planned twice (the same
/// position at the 0.001° the instrument is sent) is refused, naming both lines: it would be
/// measured twice, and a run resumed between the two copies would count it once.
pub fn parse_plan(text: &str, path: &Path) -> Result<Vec<PlanPoint>, ParseError> {
    let mut first_at: std::collections::HashMap<[i64; 3], usize> = std::collections::HashMap::new();
    parse_rows::<3>(text, path, "θi φr θr")?
        .into_iter()
        .map(|(line, [ti, phr, tr])| {
            check_angles(path, line, ti, phr, tr)?;
            let at = [ti, phr, tr].map(|a| (a * 1000.0).round() as i64);
            if let Some(first) = first_at.insert(at, line) {
                return Err(err(
                    path,
                    Some(line),
                    format!(
                        "the point ({ti}, {phr}, {tr}) is planned twice (also at line {first}): \
                         remove one"
                    ),
                ));
            }
            Ok(PlanPoint { ti, phr, tr })
        })
        .collect()
}

/// `text` without a leading UTF-8 byte order mark.
pub fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{FEFF}').unwrap_or(text)
}

/// The 1-based line of the first CR that no LF follows, if any.
fn cr_only_line(text: &str) -> Option<usize> {
    let b = text.as_bytes();
    let i = (0..b.len()).find(|&i| b[i] == b'\r' && b.get(i + 1) != Some(&b'\n'))?;
    // A CR as the file's very last byte (a CRLF file cut after it) is the torn-line case.
    if i + 1 == b.len() {
        return None;
    }
    Some(1 + b[..i].iter().filter(|&&c| c == b'\n').count())
}

/// The first character of `field` that shows as nothing: a control character, a byte order
/// mark or a zero-width space.
fn invisible(field: &str) -> Option<char> {
    field.chars().find(|c| {
        c.is_control()
            || matches!(
                c,
                '\u{FEFF}' | '\u{200B}' | '\u{200C}' | '\u{200D}' | '\u{2060}'
            )
    })
}

/// Reads and parses a plan file.
pub fn read_plan(path: &Path) -> Result<Vec<PlanPoint>, ParseError> {
    let text = read_text(path)?;
    parse_plan(&text, path)
}

/// Whether `text` ends in a data line without its newline (what a journal cut by a crash ends
/// in): the text after the last newline holds something other than blanks or a comment.
pub fn ends_in_unterminated_line(text: &str) -> bool {
    let last = text.rsplit('\n').next().unwrap_or("").trim();
    !last.is_empty() && !last.starts_with('#')
}

/// A text file's contents, refused (naming the line) when it is not UTF-8.
pub fn read_text(path: &Path) -> Result<String, ParseError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, None, format!("cannot read: {e}")))?;
    String::from_utf8(bytes).map_err(|e| {
        let line = 1 + e.as_bytes()[..e.utf8_error().valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        err(path, Some(line), "not valid UTF-8 text")
    })
}

/// Formats one sample as a raw-file line (no trailing newline). Uses the shortest decimal that
/// reads back to the same `f64`, so a journal round-trips exactly.
pub fn format_sample(s: &Sample) -> String {
    format!("{}\t{}\t{}\t{:e}", s.ti, s.phr, s.tr, s.q)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("t.txt")
    }

    /// Issue 27, item 3: a byte order mark hid a header-less file's first data line from the
    /// header check (3738 of 3739 samples read, exit 0); CR-only endings and invisible bytes
    /// in a field must be named.
    #[test]
    fn a_bom_cr_endings_and_invisible_bytes_are_handled_by_name() {
        let with_header = "\u{FEFF}# header\n0 0 5 0.1\n10 0 5 0.2\n";
        assert_eq!(parse_raw(with_header, p(), Layout::Paper).unwrap().len(), 2);
        let headerless = "\u{FEFF}0 0 5 0.1\n10 0 5 0.2\n";
        let e = parse_raw(headerless, p(), Layout::Paper).unwrap_err();
        assert_eq!(e.line, Some(1));
        assert!(e.message.contains("reads as a data line"), "{e}");
        let e = parse_plan("\u{FEFF}0 0 5\n10 0 5\n", p()).unwrap_err();
        assert_eq!(e.line, Some(1), "{e}");
        let e = parse_raw("# h\r0 0 5 0.1\r10 0 5 0.2\r", p(), Layout::Paper).unwrap_err();
        assert_eq!(e.line, Some(1));
        assert!(e.message.contains("CR-only"), "{e}");
        let e = parse_raw("# h\n0 0 5 0.1\n10\u{7} 0 5 0.2\n", p(), Layout::Paper).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(e.message.contains("U+0007"), "{e}");
        let e = parse_raw("# h\n0 0 5 0.1\u{200B}\n", p(), Layout::Paper).unwrap_err();
        assert!(e.message.contains("U+200B"), "{e}");
    }

    /// Issue 27, item 4: a plan point given twice was measured twice, without a word.
    #[test]
    fn a_plan_point_given_twice_is_refused_naming_both_lines() {
        let e = parse_plan("# plan\n10 90 30\n20 90 30\n10.0000 90 30.0001\n", p()).unwrap_err();
        assert_eq!(e.line, Some(4));
        assert!(e.message.contains("planned twice (also at line 2)"), "{e}");
        assert_eq!(
            parse_plan("# plan\n10 90 30\n10 90 30.001\n", p())
                .unwrap()
                .len(),
            2
        );
    }

    #[test]
    fn an_unterminated_last_line_is_told_only_when_it_is_data() {
        assert!(ends_in_unterminated_line("# h\n0 0 5 0.1\n0 2 75 0."));
        assert!(ends_in_unterminated_line("# h\r\n0 0 5 0.1\r"));
        for ended in [
            "# h\n0 0 5 0.1\n",
            "# h\n0 0 5 0.1\r\n",
            "# h\n0 0 5 0.1\n# end",
            "# h\n1 2 3 4\n  ",
            "",
        ] {
            assert!(!ends_in_unterminated_line(ended), "{ended:?}");
        }
    }

    #[test]
    fn accepts_tabs_crlf_comments_and_no_final_newline() {
        let text = "header line\r\n# more\r\n0\t10 20  0.05\r\n\r\n10 0 30 1e-2";
        let s = parse_raw(text, p(), Layout::Paper).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(
            s[1],
            Sample {
                ti: 10.0,
                phr: 0.0,
                tr: 30.0,
                q: 0.01
            }
        );
    }

    #[test]
    fn names_the_line() {
        let e = parse_raw("h\n0 0 0 1\n0 0 x 1\n", p(), Layout::Paper).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(e.to_string().contains("t.txt:3"), "{e}");
    }

    #[test]
    fn rejects_bad_values() {
        for bad in [
            "0 0 0 NaN",
            "0 0 0 inf",
            "0 0 0 -1",
            "91 0 0 1",
            "0 181 0 1",
            "0 0 0",
        ] {
            let text = format!("h\n{bad}\n");
            assert!(parse_raw(&text, p(), Layout::Paper).is_err(), "{bad}");
        }
        assert!(parse_raw("h\n\n", p(), Layout::Paper).is_err());
    }

    #[test]
    fn cie066_is_converted() {
        let s = parse_raw("h\n1 150 60 0.5\n", p(), Layout::Cie066).unwrap();
        assert_eq!((s[0].ti, s[0].phr, s[0].tr), (60.0, 30.0, 89.0));
    }

    #[test]
    fn format_round_trips() {
        let s = Sample {
            ti: 12.5,
            phr: 2.0,
            tr: 88.0,
            q: 0.123456789012345,
        };
        let back = parse_raw(&format!("h\n{}\n", format_sample(&s)), p(), Layout::Paper).unwrap();
        assert_eq!(back[0], s);
    }
}
