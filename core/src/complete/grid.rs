//! The output grids: the axes a completed table is written on — the measured angles, the
//! adaptive grid (the default of the hemisphere methods), a uniform step, or explicit axes.

use crate::table::Axes;
use crate::tabulate::{self, Tabulated};
use crate::ParseNameError;

/// The finest uniform step (degrees) a table may be asked for: 0.25° is 361 × 721 × 357 = 93 M
/// cells, about 1.5 GB of memory while it is completed (11 s on the project's 2-core machine)
/// and 4.4 GB of files for a run (BSDF and TSV); each halving of the step multiplies all of it
/// by eight, and 0.05° would need ~90 GB of memory — refused when the flag or config is read,
/// not after a night of measuring.
pub const MIN_STEP: f64 = 0.25;
/// The coarsest uniform step (degrees).
pub const MAX_STEP: f64 = 45.0;

/// Which grid the completed table is written on.
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
#[serde(try_from = "String")]
#[non_exhaustive]
pub enum GridSpec {
    /// The method's own default: `Measured` for the paper's method, `Adaptive` otherwise.
    #[default]
    Default,
    /// The paper's grid: every θi after reciprocity plus 90; φr and θr: every value present
    /// after reciprocity.
    Measured,
    /// Uniform steps (degrees): θi 0..90, φr 0..180, θr 0..89.
    Uniform(f64),
    /// 1° in θi and θr (0..90; a retro lobe a few degrees wide lies along their diagonal, so
    /// linear interpolation needs that step everywhere), φr every 0.5° near the retro side,
    /// every 1° near the specular side, 5° between.
    Adaptive,
    /// Explicit axes.
    Axes(Axes),
}

impl std::fmt::Display for GridSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GridSpec::Default => f.write_str("default"),
            GridSpec::Measured => f.write_str("measured"),
            GridSpec::Adaptive => f.write_str("adaptive"),
            GridSpec::Uniform(step) => write!(f, "{step}"),
            GridSpec::Axes(a) => write!(
                f,
                "explicit axes ({}×{}×{})",
                a.ti.len(),
                a.phr.len(),
                a.tr.len()
            ),
        }
    }
}

impl TryFrom<String> for GridSpec {
    type Error = ParseNameError;
    fn try_from(s: String) -> Result<GridSpec, ParseNameError> {
        s.parse()
    }
}

impl std::str::FromStr for GridSpec {
    type Err = ParseNameError;

    /// The grid called `name` (CLI flag and config key): a name, or a step in degrees.
    fn from_str(name: &str) -> Result<GridSpec, ParseNameError> {
        match name {
            "default" => Ok(GridSpec::Default),
            "measured" => Ok(GridSpec::Measured),
            "adaptive" => Ok(GridSpec::Adaptive),
            step => match step.parse::<f64>() {
                Ok(s) if s.is_finite() && (MIN_STEP..=MAX_STEP).contains(&s) => {
                    Ok(GridSpec::Uniform(s))
                }
                _ => Err(ParseNameError {
                    what: "grid",
                    value: step.to_string(),
                    expected: "measured, adaptive, default, or a step in degrees from 0.25 \
                               (a 93 M-cell table; finer would need tens of GB) to 45",
                }),
            },
        }
    }
}

/// A grid axis that is empty or not strictly increasing (or a uniform step out of range).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("grid axis {axis} is empty or not strictly increasing")]
pub struct GridError {
    /// The axis (`ti`, `phr`, `tr`), or `step`.
    pub axis: &'static str,
}

/// The adaptive grid's φr axis.
pub fn adaptive_phr() -> Vec<f64> {
    let mut v: Vec<f64> = (0..=10).map(|i| 0.5 * i as f64).collect();
    v.extend((6..=10).map(f64::from));
    v.extend((6..=10).map(|i| 2.0 * i as f64));
    v.extend((5..=31).map(|i| 5.0 * i as f64));
    v.extend((80..=85).map(|i| 2.0 * i as f64));
    v.extend((171..=180).map(f64::from));
    tabulate::axis(v)
}

fn steps(to: f64, step: f64) -> Vec<f64> {
    let n = (to / step + 1e-9).floor() as usize;
    let mut v: Vec<f64> = (0..=n).map(|i| (i as f64 * step).min(to)).collect();
    if (v[v.len() - 1] - to).abs() > 1e-9 {
        v.push(to);
    }
    v
}

/// The axes of grid `g` for the tabulated samples; [`GridSpec::Default`] stands for `default`,
/// the completion method's own grid.
pub(super) fn grid_axes(
    tab: &Tabulated,
    g: &GridSpec,
    default: &GridSpec,
) -> Result<Axes, GridError> {
    let s = &tab.samples;
    match g {
        GridSpec::Default => grid_axes(tab, default, &GridSpec::Adaptive),
        GridSpec::Uniform(step) => {
            if !(step.is_finite() && *step >= MIN_STEP && *step <= MAX_STEP) {
                return Err(GridError { axis: "step" });
            }
            Ok(Axes {
                ti: steps(90.0, *step),
                phr: steps(180.0, *step),
                tr: steps(89.0, *step),
            })
        }
        GridSpec::Adaptive => Ok(Axes {
            ti: steps(90.0, 1.0),
            phr: adaptive_phr(),
            tr: steps(90.0, 1.0),
        }),
        GridSpec::Measured => Ok(Axes {
            ti: tabulate::axis(s.iter().map(|p| p.ti).chain([90.0])),
            phr: tabulate::axis(s.iter().map(|p| p.phr)),
            tr: tabulate::axis(s.iter().map(|p| p.tr)),
        }),
        GridSpec::Axes(a) => {
            for (name, v) in [("ti", &a.ti), ("phr", &a.phr), ("tr", &a.tr)] {
                if v.is_empty() || !v.windows(2).all(|w| w[0] < w[1]) {
                    return Err(GridError { axis: name });
                }
            }
            Ok(a.clone())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_finer_than_the_machine_can_hold_is_refused_when_named() {
        assert_eq!("0.25".parse::<GridSpec>(), Ok(GridSpec::Uniform(0.25)));
        assert_eq!("45".parse::<GridSpec>(), Ok(GridSpec::Uniform(45.0)));
        for bad in ["0.05", "0.2", "0", "-1", "46", "nan", "inf"] {
            let e = bad.parse::<GridSpec>().unwrap_err();
            assert!(e.to_string().contains("0.25"), "{bad}: {e}");
        }
    }
}
