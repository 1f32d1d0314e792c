//! Flat TSV table: header `ti\tphr\ttr\tq`, one row per grid node, θi slowest, θr fastest.
//! A table with uncertainties has a fifth column `u`, the standard uncertainty of ln q
//! (k = 1): header `ti\tphr\ttr\tq\tu`. The reader takes either.

use rayon::prelude::*;
use std::path::Path;

use super::{format_err, parse_f64, push_value, read_text, FormatError};
use crate::table::BrdfTable;
use crate::tabulate;

/// The TSV text of a table. The axis values are formatted once (in full), q at
/// [`super::DIGITS`] significant digits, the θi blocks in parallel, then joined in order (a
/// 1° table has 1.5 million rows).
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
    if let Some(u) = u {
        assert!(
            u.ti == t.ti && u.phr == t.phr && u.tr == t.tr,
            "the uncertainty is on the table's axes"
        );
    }
    let text = |a: &[f64]| a.iter().map(|v| v.to_string()).collect::<Vec<String>>();
    let (ti, phr, tr) = (text(&t.ti), text(&t.phr), text(&t.tr));
    let blocks: Vec<Vec<u8>> = (0..t.ti.len())
        .into_par_iter()
        .map(|i| {
            let mut s = Vec::with_capacity(t.phr.len() * t.tr.len() * 24);
            let block = t.q.index_axis(ndarray::Axis(0), i);
            let u_block = u.map(|u| u.q.index_axis(ndarray::Axis(0), i));
            for (a, (p, row)) in phr.iter().zip(block.outer_iter()).enumerate() {
                for (c, (r, &v)) in tr.iter().zip(row.iter()).enumerate() {
                    for field in [&ti[i], p, r] {
                        s.extend_from_slice(field.as_bytes());
                        s.push(b'\t');
                    }
                    push_value(&mut s, v);
                    if let Some(ub) = &u_block {
                        s.push(b'\t');
                        push_value(&mut s, ub[[a, c]]);
                    }
                    s.push(b'\n');
                }
            }
            s
        })
        .collect();
    let mut s = Vec::with_capacity(blocks.iter().map(Vec::len).sum::<usize>() + 16);
    s.extend_from_slice(if u.is_some() {
        b"ti\tphr\ttr\tq\tu\n".as_slice()
    } else {
        b"ti\tphr\ttr\tq\n".as_slice()
    });
    blocks.iter().for_each(|b| s.extend_from_slice(b));
    s
}

/// Writes a table atomically.
pub fn write(path: &Path, t: &BrdfTable) -> std::io::Result<()> {
    crate::atomic::write(path, &to_bytes(t))
}

/// Writes a table and, if given, its uncertainty column, atomically.
pub fn write_with(path: &Path, t: &BrdfTable, u: Option<&BrdfTable>) -> std::io::Result<()> {
    crate::atomic::write(path, &to_bytes_with(t, u))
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
            "expected a completed table (header 'ti\\tphr\\ttr\\tq'), found what looks like raw \
             measurements (θi φr θr q per line): complete them first, e.g. \
             `gonio complete {} --table table.tsv`, then use table.tsv",
            path.display()
        )
    } else {
        "expected header 'ti\\tphr\\ttr\\tq' (a table written by `gonio complete --table`)"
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
        rows.push((lineno, v));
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
