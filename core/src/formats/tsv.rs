//! Flat TSV table: header `ti\tphr\ttr\tq`, one row per grid node, θi slowest, θr fastest.
//! A table with uncertainties has a fifth column `u`, the standard uncertainty of ln q
//! (k = 1): header `ti\tphr\ttr\tq\tu`. The reader takes either.

use std::path::Path;

use super::{format_err, parse_f64, push_value, read_text, FormatError};
use crate::table::BrdfTable;
use crate::tabulate;

/// The TSV text of a table. The axis values are formatted once (in full), q at
/// [`super::DIGITS`] significant digits, the θi blocks in parallel, in order (a 1° table has
/// 1.5 million rows).
pub fn to_string(t: &BrdfTable) -> String {
    String::from_utf8(to_bytes(t)).expect("the writer writes ASCII")
}

/// The table's bytes, as [`to_string`] (what [`write()`] writes).
pub fn to_bytes(t: &BrdfTable) -> Vec<u8> {
    to_bytes_with(t, None)
}

/// The bytes of a table with, if given, its uncertainty `u` (a table on the same axes) as a
/// fifth column.
///
/// # Panics
/// If `u` is not on `t`'s axes.
pub fn to_bytes_with(t: &BrdfTable, u: Option<&BrdfTable>) -> Vec<u8> {
    let rows = Rows::new(t, u);
    let size = t.len() * if u.is_some() { 34 } else { 22 } + 16;
    super::blocks_to_bytes(rows.head(), t.ti.len(), |i, b| rows.block(i, b), b"", size)
}

/// Writes a table atomically.
pub fn write(path: &Path, t: &BrdfTable) -> std::io::Result<()> {
    write_with(path, t, None)
}

/// Writes a table and, if given, its uncertainty column, atomically: the θi blocks formatted
/// in parallel and written as they are done, into a temporary file fsynced and renamed over
/// `path` at the end. The bytes are those of [`to_bytes_with`].
///
/// # Panics
/// If `u` is not on `t`'s axes.
pub fn write_with(path: &Path, t: &BrdfTable, u: Option<&BrdfTable>) -> std::io::Result<()> {
    let rows = Rows::new(t, u);
    super::write_blocks(path, rows.head(), t.ti.len(), |i, b| rows.block(i, b), b"")
}

/// The rows of a table, one θi block at a time.
struct Rows<'a> {
    t: &'a BrdfTable,
    u: Option<&'a BrdfTable>,
    /// The axes' values as written (in full).
    ti: Vec<String>,
    phr: Vec<String>,
    tr: Vec<String>,
}

impl<'a> Rows<'a> {
    fn new(t: &'a BrdfTable, u: Option<&'a BrdfTable>) -> Self {
        if let Some(u) = u {
            assert!(
                u.ti == t.ti && u.phr == t.phr && u.tr == t.tr,
                "the uncertainty is on the table's axes"
            );
        }
        let text = |a: &[f64]| a.iter().map(|v| v.to_string()).collect::<Vec<String>>();
        Rows {
            t,
            u,
            ti: text(&t.ti),
            phr: text(&t.phr),
            tr: text(&t.tr),
        }
    }

    fn head(&self) -> &'static [u8] {
        if self.u.is_some() {
            b"ti\tphr\ttr\tq\tu\n"
        } else {
            b"ti\tphr\ttr\tq\n"
        }
    }

    /// Appends the rows of θi block `i`, θr fastest.
    fn block(&self, i: usize, s: &mut Vec<u8>) {
        let t = self.t;
        s.reserve(t.phr.len() * t.tr.len() * if self.u.is_some() { 34 } else { 22 });
        let block = t.q.index_axis(ndarray::Axis(0), i);
        let u_block = self.u.map(|u| u.q.index_axis(ndarray::Axis(0), i));
        // `θi \t φr \t`, the same for a whole row of θr.
        let mut prefix = Vec::with_capacity(64);
        for (a, (p, row)) in self.phr.iter().zip(block.outer_iter()).enumerate() {
            prefix.clear();
            for field in [&self.ti[i], p] {
                prefix.extend_from_slice(field.as_bytes());
                prefix.push(b'\t');
            }
            for (c, (r, &v)) in self.tr.iter().zip(row.iter()).enumerate() {
                s.extend_from_slice(&prefix);
                s.extend_from_slice(r.as_bytes());
                s.push(b'\t');
                push_value(s, v);
                if let Some(ub) = &u_block {
                    s.push(b'\t');
                    push_value(s, ub[[a, c]]);
                }
                s.push(b'\n');
            }
        }
    }
}

/// What to say about a first line that is not the table header: a raw measurement file (a
/// comment line, then lines of numbers) is the likeliest mistake, and `gonio complete` is
/// the step it is missing.
fn header_error(path: &Path, text: &str) -> String {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let first = lines.next().unwrap_or("");
    let numbers = |l: &str| {
        let f: Vec<&str> = l.split_whitespace().collect();
        (3..=4).contains(&f.len()) && f.iter().all(|v| v.parse::<f64>().is_ok())
    };
    let looks_raw = numbers(first) || (first.starts_with('#') && lines.next().is_some_and(numbers));
    if looks_raw {
        format!(
            "expected a completed table (header 'ti\\tphr\\ttr\\tq', then '\\tu' if it states \
             its uncertainty), found what looks like raw \
             measurements (θi φr θr q per line): complete them first, e.g. \
             `gonio complete {} --table table.tsv`, then use table.tsv",
            path.display()
        )
    } else {
        "expected header 'ti\\tphr\\ttr\\tq' or 'ti\\tphr\\ttr\\tq\\tu' (a table written by \
         `gonio complete --table`)"
            .to_string()
    }
}

/// Reads a TSV table; rows may come in any order but must fill the full grid exactly once.
/// A `u` column, if any, is read and dropped (see [`read_with_u`]).
pub fn read(path: &Path) -> Result<BrdfTable, FormatError> {
    read_with_u(path).map(|(t, _)| t)
}

/// Reads a TSV table and its `u` column if it has one (on the same axes).
pub fn read_with_u(path: &Path) -> Result<(BrdfTable, Option<BrdfTable>), FormatError> {
    let text = read_text(path)?;
    let mut rows = Vec::new();
    let mut columns = 4;
    for (idx, line) in text.lines().enumerate() {
        let lineno = idx + 1;
        if idx == 0 {
            columns = match line.split('\t').collect::<Vec<_>>()[..] {
                ["ti", "phr", "tr", "q"] => 4,
                ["ti", "phr", "tr", "q", "u"] => 5,
                _ => return Err(format_err(path, Some(1), header_error(path, &text))),
            };
            continue;
        }
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != columns {
            return Err(format_err(
                path,
                Some(lineno),
                format!("expected {columns} columns, found {}", f.len()),
            ));
        }
        let v: Vec<f64> = f
            .iter()
            .map(|s| parse_f64(path, lineno, s.trim()))
            .collect::<Result<_, _>>()?;
        super::check_value(path, Some(lineno), v[3])?;
        if let Some(&u) = v.get(4) {
            super::check_u(path, Some(lineno), u)?;
        }
        rows.push((lineno, v));
    }
    // gonio ends every table with a newline: a last row without one was cut (mid-number,
    // perhaps: `0.0123` cut to `0.01` still reads as a number).
    if !text.is_empty() && !text.ends_with('\n') {
        return Err(format_err(
            path,
            Some(text.lines().count()),
            "the last row has no line end: the file was cut short (a copy or a write that did \
             not finish)",
        ));
    }
    if rows.is_empty() {
        return Err(format_err(path, None, "no rows"));
    }
    let ti = tabulate::axis(rows.iter().map(|r| r.1[0]));
    let phr = tabulate::axis(rows.iter().map(|r| r.1[1]));
    let tr = tabulate::axis(rows.iter().map(|r| r.1[2]));
    let mut t = BrdfTable::zeros(ti, phr, tr);
    let mut u = (columns == 5).then(|| t.clone());
    if rows.len() != t.len() {
        return Err(format_err(
            path,
            None,
            format!(
                "{} rows do not fill the {}×{}×{} grid",
                rows.len(),
                t.ti.len(),
                t.phr.len(),
                t.tr.len()
            ),
        ));
    }
    let mut seen = ndarray::Array3::from_elem(t.q.dim(), false);
    for (lineno, v) in rows {
        let idx = [
            BrdfTable::node_index(&t.ti, v[0]),
            BrdfTable::node_index(&t.phr, v[1]),
            BrdfTable::node_index(&t.tr, v[2]),
        ];
        let [Some(i), Some(j), Some(k)] = idx else {
            return Err(format_err(path, Some(lineno), "angles off the grid"));
        };
        if std::mem::replace(&mut seen[[i, j, k]], true) {
            return Err(format_err(path, Some(lineno), "grid node given twice"));
        }
        t.q[[i, j, k]] = v[3];
        if let Some(u) = &mut u {
            u.q[[i, j, k]] = v[4];
        }
    }
    Ok((t, u))
}
