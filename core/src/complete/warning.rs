//! What a completion tells its user besides the table: the fallbacks it took, the values it
//! cannot vouch for, the readings it set aside or found in conflict with the data, and what
//! it noticed in its input.
//!
//! One variant per cause, with the numbers that cause carries, so a caller tells them apart by
//! matching (a test, the report, a run that refuses some) rather than by searching text.
//! `Display` gives the sentence the logs, `state.json` and report.md print.

use std::fmt;
use std::path::PathBuf;

use crate::interp::shepard::ShepardError;
use crate::readings::Reading;

/// Who set readings aside.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IgnoredBy {
    /// `--method paper`: it states no uncertainty to weigh a reading against.
    PaperMethod,
    /// A scene's partial table: it lacks the cells a reading is compared with.
    SceneTable,
}

/// Why a reading left the table as it was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unreached {
    /// The retro lobe's gain, the correction tried first, cannot bring the table to it.
    LobeGain,
    /// Neither the lobe nor a local correction around its geometry can.
    AnyCorrection,
}

/// One warning of a completion.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Warning {
    /// A θi slice whose nodes carry no surface (too few, duplicated or collinear): it is an
    /// inverse-distance blend of its values.
    CoarseSlice {
        /// The slice's θi (degrees).
        ti: f64,
        /// Why the cubic Shepard could not be built.
        cause: ShepardError,
    },
    /// `--method paper`: cells outside every Shepard weight radius (Scilab gives 0 there).
    OutsideShepardRadius {
        /// The slice's θi (degrees).
        ti: f64,
        /// How many cells.
        cells: usize,
    },
    /// No slice above θi = 80° carries a surface: the grazing rows are extrapolated.
    ExtrapolatedAbove {
        /// The highest θi with a surface (degrees).
        max_ti: f64,
    },
    /// `--method paper`: negative cells, kept as computed.
    NegativeCells {
        /// How many.
        negative: usize,
        /// Cells of the table.
        cells: usize,
    },
    /// The table reflects more light than it receives at one θi.
    ReflectanceAboveOne {
        /// θi (degrees).
        ti: f64,
        /// The hemispherical reflectance there.
        rho: f64,
    },
    /// Readings given, and not used.
    ReadingsIgnored {
        /// By what.
        by: IgnoredBy,
        /// Their names ([`Reading::name`]).
        names: Vec<String>,
    },
    /// A reading the table cannot be compared with (the table reads 0 or less there).
    ReadingUnusable {
        /// The reading.
        reading: Reading,
        /// The table's value at its geometry.
        table: f64,
    },
    /// A reading beyond the combined uncertainties from the gonio data: it is fused, and the
    /// table's u there widened, but the user should check the instruments.
    ReadingContradicts {
        /// The reading.
        reading: Reading,
        /// The table's value at its geometry before fusion.
        table: f64,
        /// The table's stated u there (relative).
        u_table: f64,
        /// |ln(reading / table)| in combined standard uncertainties.
        z: f64,
        /// The table's u there after widening (relative).
        u_widened: f64,
        /// The table's value at its geometry after fusion.
        after: f64,
    },
    /// A reading no correction could reach: the table is left as it was.
    ReadingUnreached {
        /// The reading.
        reading: Reading,
        /// Which corrections were tried.
        tried: Unreached,
    },
    /// Input: measurements of q = 0.
    ZeroValues {
        /// How many.
        zeros: usize,
        /// Measurements in the input.
        input: usize,
    },
    /// Input: the last line of the raw file has no newline.
    UnterminatedLine {
        /// The raw file.
        raw: PathBuf,
    },
    /// Input: repeated measurements of one direction that disagree beyond noise.
    RepeatsDisagree {
        /// The direction (θi, φr, θr), degrees.
        at: (f64, f64, f64),
        /// How many times it was measured.
        count: usize,
        /// The lowest and highest values.
        low: f64,
        /// The highest value.
        high: f64,
    },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::CoarseSlice { ti, cause } => write!(
                f,
                "θi = {ti}: {cause}; this slice is a coarse guess (inverse-distance weighting of \
                 its values), not a fitted surface"
            ),
            Warning::OutsideShepardRadius { ti, cells } => write!(
                f,
                "θi = {ti}: {cells} cells lie outside every Shepard weight radius (Scilab would \
                 give 0); filled by inverse-distance weighting"
            ),
            Warning::ExtrapolatedAbove { max_ti } => write!(
                f,
                "no measurement with light above θi = {max_ti}°: the table's rows from there to \
                 90° are extrapolated, not measured"
            ),
            Warning::NegativeCells { negative, cells } => write!(
                f,
                "{negative} of {cells} cells are negative (the paper's cubic Shepard and spline \
                 overshoot; kept as computed in paper mode)"
            ),
            Warning::ReflectanceAboveOne { ti, rho } => write!(
                f,
                "ρ(θi = {ti}) = {rho:.4} > 1: the table reflects more light than it receives"
            ),
            Warning::ReadingsIgnored { by, names } => {
                let (n, names) = (names.len(), names.join(", "));
                match by {
                    IgnoredBy::PaperMethod => write!(
                        f,
                        "--method paper ignores the {n} reading(s) given ({names}): the paper's \
                         method states no uncertainty to weigh them against; use the default \
                         method to fuse them"
                    ),
                    IgnoredBy::SceneTable => write!(
                        f,
                        "a scene's partial table ignores the {n} reading(s) given ({names}): \
                         complete the whole table to fuse them"
                    ),
                }
            }
            Warning::ReadingUnusable { reading: r, table } => write!(
                f,
                "reading {} = {} {} ignored: the table reads {table} there",
                r.name(),
                r.value,
                r.unit()
            ),
            Warning::ReadingContradicts {
                reading: r,
                table,
                u_table,
                z,
                u_widened,
                after,
            } => write!(
                f,
                "reading {} = {} {} ± {:.1} % contradicts the gonio data, which give {table:.4} ± \
                 {:.1} % there: a ratio of {:.3}, {z:.1} combined standard uncertainties. The \
                 table's u there is widened to {:.1} % and the table moves to {after:.4}; check \
                 the instrument, its calibration and that it read the same sample",
                r.name(),
                r.value,
                r.unit(),
                100.0 * r.u,
                100.0 * u_table,
                r.value / table,
                100.0 * u_widened,
            ),
            Warning::ReadingUnreached { reading: r, tried } => {
                let what = match tried {
                    Unreached::LobeGain => "the lobe cannot reach it",
                    Unreached::AnyCorrection => "no correction reaches it",
                };
                write!(
                    f,
                    "reading {} = {} {}: {what}; the table is left as it was",
                    r.name(),
                    r.value,
                    r.unit()
                )
            }
            Warning::ZeroValues { zeros, input } => write!(
                f,
                "{zeros} of {input} measurements read q = 0 (a dark reading, or a line cut \
                 short): the completion takes them as the floor, far below their neighbours"
            ),
            Warning::UnterminatedLine { raw } => write!(
                f,
                "{}: the last line has no newline; if this is the journal of a run that \
                 crashed, that line may be torn (`gonio run --resume` cuts it off)",
                raw.display()
            ),
            Warning::RepeatsDisagree {
                at: (ti, phr, tr),
                count,
                low,
                high,
            } => write!(
                f,
                "repeated measurements disagree: ({ti}, {phr}, {tr}), the widest, was measured \
                 {count} times with values from {low:e} to {high:e} ({}); averaged into one \
                 node, but a spread that wide is an outlier or a sample that changed, not noise",
                spread_ratio(*low, *high)
            ),
        }
    }
}

/// How `RepeatsDisagree` states the spread: the ratio of its values, or "from zero".
fn spread_ratio(low: f64, high: f64) -> String {
    if low > 0.0 {
        format!("×{:.3}", high / low)
    } else {
        "from zero".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_warning_names_its_numbers() {
        let w = Warning::OutsideShepardRadius {
            ti: 70.0,
            cells: 12,
        };
        assert_eq!(
            w.to_string(),
            "θi = 70: 12 cells lie outside every Shepard weight radius (Scilab would give 0); \
             filled by inverse-distance weighting"
        );
        let w = Warning::ReadingsIgnored {
            by: IgnoredBy::PaperMethod,
            names: vec!["RL 30 m".into(), "Qd".into()],
        };
        let text = w.to_string();
        assert!(
            text.contains("the 2 reading(s) given (RL 30 m, Qd)"),
            "{text}"
        );
        assert!(!text.contains("  "), "a run of spaces: {text}");
        let w = Warning::RepeatsDisagree {
            at: (60.0, 180.0, 60.0),
            count: 3,
            low: 0.0,
            high: 0.5,
        };
        assert!(w.to_string().contains("5e-1 (from zero)"), "{w}");
    }
}
