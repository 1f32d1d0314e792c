//! DIALux r-table file (`.RTB`, the "RTable.v1" text layout DIALux imports since version 4.6).
//!
//! Layout, one item per line (DIALux support article "R-tables in DIALux"):
//!
//! 1. `RTable.v1`
//! 2. the surface's name, as DIALux lists it
//! 3. the number of tan γ values, then the values, one per line
//! 4. the number of β values (degrees), then the values, one per line
//! 5. Q0 (sr⁻¹)
//! 6. the r values, tan γ fastest within each β: r(tan γ₁, β₁), r(tan γ₂, β₁), …,
//!    r(tan γₙ, β₁), r(tan γ₁, β₂), …
//!
//! For the standard 29 tan γ × 20 β table that is 1 + 1 + 30 + 21 + 1 + 580 = 634 lines, the
//! count the article gives.
//!
//! **Scale of r.** The article does not print a unit for r; it says the layout follows the
//! r-tables of EN 13201, and its example surface is the standard "CIE R3". Those standard
//! tables (EN 13201-2, CIE 144) print r multiplied by 10⁴ as integers and Q0 unscaled, so
//! gonio writes r·10⁴ rounded to integers — the same numbers as its `rtable.txt` — and Q0 in
//! sr⁻¹ unscaled, to four decimals as in the run report. Integers also keep r free of any
//! decimal-separator ambiguity in a localized importer. The rounding to 10⁻⁴ sr⁻¹ is the
//! standard tables' own precision; at large tan γ, where r·10⁴ falls below 1, it writes 0, as
//! the standard tables do.

use std::fmt::Write as _;
use std::path::Path;

use crate::road::RTable;

/// The file's first line, which DIALux requires unchanged.
pub const MAGIC: &str = "RTable.v1";

/// A surface name that cannot go on the file's second line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum NameError {
    /// Empty or blank.
    #[error("the surface name is empty")]
    Empty,
    /// It would not fit on one line.
    #[error(
        "the surface name '{}' contains a control character (it must fit on one line)",
        name.escape_default()
    )]
    Control {
        /// The name, trimmed.
        name: String,
    },
}

/// A surface name usable on the file's second line: one line of printable text.
fn check_name(name: &str) -> Result<&str, NameError> {
    let name = name.trim();
    if name.is_empty() {
        return Err(NameError::Empty);
    }
    if name.chars().any(char::is_control) {
        return Err(NameError::Control {
            name: name.to_string(),
        });
    }
    Ok(name)
}

/// The file's text for `table` (r·10⁴, as [`RTable::of`] stores it) and `q0` (sr⁻¹).
pub fn to_string(table: &RTable, q0: f64, name: &str) -> Result<String, NameError> {
    let name = check_name(name)?;
    let mut s = String::with_capacity(8 * (table.r.len() * table.beta.len() + 64));
    let _ = writeln!(s, "{MAGIC}\n{name}\n{}", table.tan_gamma.len());
    for t in &table.tan_gamma {
        let _ = writeln!(s, "{t}");
    }
    let _ = writeln!(s, "{}", table.beta.len());
    for b in &table.beta {
        let _ = writeln!(s, "{b}");
    }
    let _ = writeln!(s, "{q0:.4}");
    for col in 0..table.beta.len() {
        for row in &table.r {
            // Like `RTable::to_text`: r·10⁴ rounded; `+ 0.0` turns a rounded -0 into 0.
            let _ = writeln!(s, "{:.0}", row[col].round() + 0.0);
        }
    }
    Ok(s)
}

/// Writes the file atomically. An unusable surface name is an `InvalidInput` error.
pub fn write(path: &Path, table: &RTable, q0: f64, name: &str) -> std::io::Result<()> {
    let text = to_string(table, q0, name)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    crate::atomic::write(path, text.as_bytes())
}

/// The surface name for a file written from `table_path`: its file stem.
pub fn name_of(table_path: &Path) -> String {
    table_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.trim().is_empty())
        .unwrap_or_else(|| "gonio".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_of_a_lambertian_surface() {
        let q = |_: f64, _: f64, _: f64| 0.1;
        let t = RTable::of(&q);
        let text = to_string(&t, 0.1, "lambert 0.1").unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 634);
        assert_eq!(&lines[..3], ["RTable.v1", "lambert 0.1", "29"]);
        assert_eq!(lines[3], "0");
        assert_eq!(lines[31], "12");
        assert_eq!((lines[32], lines[33], lines[52]), ("20", "0", "180"));
        assert_eq!(lines[53], "0.1000");
        // r = q·cos³γ·10⁴: 1000 at tan γ = 0; the column repeats for every β.
        assert_eq!(lines[54], "1000");
        let cos3 = |t: f64| (1.0 / (1.0 + t * t)).powf(1.5);
        assert_eq!(lines[55], format!("{:.0}", 1000.0 * cos3(0.25)));
        assert_eq!(lines[54 + 29], "1000");
        assert_eq!(lines[633], format!("{:.0}", 1000.0 * cos3(12.0)));
    }

    #[test]
    fn names_must_fit_on_one_line() {
        let t = RTable::of(&|_: f64, _: f64, _: f64| 0.1);
        let e = to_string(&t, 0.1, "a\nb").unwrap_err();
        assert_eq!(
            e,
            NameError::Control {
                name: "a\nb".into()
            }
        );
        assert!(e.to_string().contains("control character"), "{e}");
        assert_eq!(to_string(&t, 0.1, "  ").unwrap_err(), NameError::Empty);
        assert_eq!(name_of(Path::new("/x/asphalt-A1.tsv")), "asphalt-A1");
    }
}
