//! The completion pipeline: from tabulated samples to a complete table on a chosen grid.
//!
//! `--method paper` reproduces the founding paper (Scilab): per measured θi, Renka's cubic
//! Shepard over the (φr, θr) plane in degrees (the θr = 0 row holds one node per φr); then, at
//! each (φr, θr) of the grid, a not-a-knot cubic spline through the θi slices, continued past
//! the last slice for θi = 90 ("natural" extrapolation). Values at measured nodes stay as
//! measured (the interpolant reproduces them exactly).
//!
//! Where the paper's Scilab would silently write zeros, gonio falls back and says so:
//! - a slice with fewer than 10 distinct nodes, or with all nodes collinear (CSHEP2 IER = 3),
//!   is interpolated by inverse-distance weighting (Shepard's original method, power 2, all
//!   nodes of the slice): exact at the nodes, bounded by the slice's min and max;
//! - a grid cell outside every Shepard weight radius (where CS2VAL returns 0) takes the same
//!   inverse-distance value from its slice.
//!
//! Negative values, which the cubic Shepard can give in the grazing corner, are kept in paper
//! mode (faithfulness) and counted in a warning.

mod grid;
pub mod hemisphere;
mod paper;
mod warning;

use grid::grid_axes;
pub use grid::{adaptive_phr, GridError, GridSpec};
use paper::paper;
pub use warning::{IgnoredBy, Unreached, Warning};

use crate::raw::Sample;
use crate::table::BrdfTable;
use crate::tabulate::{self, Tabulated};
use crate::ParseNameError;

/// Completion method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(try_from = "String", into = "String")]
#[non_exhaustive]
pub enum Method {
    /// The founding paper's method, reproduced as Scilab runs it.
    Paper,
    /// gonio's default: log-q interpolation on the projected hemisphere, a fitted retro lobe,
    /// constrained extension to grazing, reciprocity enforced (see `hemisphere`).
    #[default]
    Hemisphere,
    /// The hemisphere method with each slice's node values first smoothed by local quadratic
    /// regression (`interp::smooth`): measurement noise is averaged, so the table no longer
    /// passes through the measured values.
    Smoothed,
}

/// Names as configs and the command line spell them (`FromStr` reads them back).
impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::Paper => "paper",
            Method::Hemisphere => "hemisphere",
            Method::Smoothed => "smoothed",
        })
    }
}

impl Method {
    /// The grid [`GridSpec::Default`] stands for with this method: the measured angles for
    /// the paper's, the adaptive grid for the hemisphere methods.
    pub fn default_grid(self) -> GridSpec {
        match self {
            Method::Paper => GridSpec::Measured,
            Method::Hemisphere | Method::Smoothed => GridSpec::Adaptive,
        }
    }
}

impl From<Method> for String {
    fn from(m: Method) -> String {
        m.to_string()
    }
}

impl TryFrom<String> for Method {
    type Error = ParseNameError;
    fn try_from(s: String) -> Result<Method, ParseNameError> {
        s.parse()
    }
}

impl std::str::FromStr for Method {
    type Err = ParseNameError;

    /// The method called `name` (CLI flag and config key).
    fn from_str(name: &str) -> Result<Method, ParseNameError> {
        match name {
            "paper" => Ok(Method::Paper),
            "hemisphere" => Ok(Method::Hemisphere),
            "smoothed" => Ok(Method::Smoothed),
            other => Err(ParseNameError {
                what: "completion method",
                value: other.to_string(),
                expected: "one of: hemisphere, smoothed, paper",
            }),
        }
    }
}

pub use crate::table::Axes;

/// Completion options.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// The method.
    pub method: Method,
    /// The output grid.
    pub grid: GridSpec,
}

/// A completed table with what the user must know about how it was obtained.
#[derive(Debug, Clone)]
pub struct Completion {
    /// The table.
    pub table: BrdfTable,
    /// The standard uncertainty of ln q of every cell, on the table's axes (k = 1; see
    /// [`hemisphere::uncertainty`]). `None` for the paper's method, which states none.
    pub u: Option<BrdfTable>,
    /// Warnings (fallbacks taken, negative values, energy conservation, readings set aside).
    pub warnings: Vec<Warning>,
}

/// Why completion failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CompleteError {
    /// Nothing to complete.
    #[error("no samples to complete")]
    Empty,
    /// Every measured value is 0: there is no reflection to complete (a dark or unpowered
    /// detector, or a unit error), and a table of floors would read as data.
    #[error(
        "every one of the {input} measured values is q = 0: no reflection was measured (a dark \
         or unpowered detector?); no table is written"
    )]
    NoSignal {
        /// Points in the input.
        input: usize,
    },
    /// A requested grid axis is empty or not increasing.
    #[error(transparent)]
    BadGrid(#[from] GridError),
    /// The computation produced non-finite values; nothing is written.
    #[error(
        "the completion produced {count} non-finite value(s), first at (θi, φr, θr) = \
         ({ti}, {phr}, {tr}); no table is written (the data's range or a method bug)"
    )]
    NonFinite {
        /// How many cells (and reflectances).
        count: usize,
        /// First bad cell.
        ti: f64,
        /// First bad cell.
        phr: f64,
        /// First bad cell.
        tr: f64,
    },
    /// No lighting angle has enough measured directions to carry a surface: every value of
    /// a table would be invented, so none is written.
    #[error(
        "too few measurements for a table: {input} points measured, {directions} distinct \
         directions (with reciprocity) over {angles} lighting angle(s), and no lighting angle \
         has the {need} measured viewing directions a surface needs (the most is {best} at \
         θi = {best_ti}°); every value of the table would be invented. Measure more points \
         (a plan from `gonio plan` covers the hemisphere)"
    )]
    TooSparse {
        /// Points in the input.
        input: usize,
        /// Distinct directions after reciprocity.
        directions: usize,
        /// Lighting angles (θi slices).
        angles: usize,
        /// Viewing directions a slice needs.
        need: usize,
        /// The densest slice's viewing directions.
        best: usize,
        /// Its lighting angle.
        best_ti: f64,
    },
}

/// Viewing directions a θi slice needs before a surface can be fitted through it (the cubic
/// Shepard's minimum; below it a slice is only an inverse-distance blend of its few values).
pub const MIN_SLICE_DIRECTIONS: usize = 10;

/// Distinct viewing directions of a slice's nodes: the θr = 0 nodes (one per φr) are one.
fn directions(nodes: &[Sample]) -> usize {
    let normal = nodes.iter().filter(|s| s.tr == 0.0).count();
    nodes.len() - normal + usize::from(normal > 0)
}

/// Refuses data that no slice can carry, and says, in the user's terms, which lighting angles
/// are only guessed (too few directions) and how far the table reaches past the data in θi.
fn check_support(tab: &Tabulated, warnings: &mut Vec<Warning>) -> Result<(), CompleteError> {
    let slices = tabulate::slices(&tab.samples);
    let per_slice: Vec<(f64, usize)> = slices.iter().map(|(t, n)| (*t, directions(n))).collect();
    let (best_ti, best) = per_slice
        .iter()
        .copied()
        .max_by_key(|s| s.1)
        .unwrap_or((0.0, 0));
    if tab.samples.iter().all(|s| s.q == 0.0) {
        return Err(CompleteError::NoSignal { input: tab.n_input });
    }
    if best < MIN_SLICE_DIRECTIONS {
        return Err(CompleteError::TooSparse {
            input: tab.n_input,
            directions: tab.samples.len(),
            angles: per_slice.len(),
            need: MIN_SLICE_DIRECTIONS,
            best,
            best_ti,
        });
    }
    // The highest lighting angle whose slice can carry a surface: the reciprocal images of a
    // few points (θi = θr of measurements at normal light, one direction each) carry none.
    let max_ti = per_slice
        .iter()
        .filter(|s| s.1 >= MIN_SLICE_DIRECTIONS)
        .map(|s| s.0)
        .fold(0.0, f64::max);
    if max_ti < 80.0 {
        warnings.push(Warning::ExtrapolatedAbove { max_ti });
    }
    Ok(())
}

/// Completes tabulated samples.
pub fn complete(tab: &Tabulated, opts: &Options) -> Result<Completion, CompleteError> {
    complete_for(tab, opts, None)
}

/// Completes only what `scene` looks up: the cells of the grid its directions read by linear
/// interpolation, in a table with those axes. With the hemisphere method only those cells are
/// computed, and they equal the full table's to the bit; the paper's method (whose spline runs
/// across every θi) computes the full table and keeps the scene's cells.
pub fn complete_for(
    tab: &Tabulated,
    opts: &Options,
    scene: Option<&crate::scene::Scene>,
) -> Result<Completion, CompleteError> {
    complete_inner(tab, opts, scene).map(|(c, _)| c)
}

/// [`complete_for`], with `readings` of other instruments (RL 30 m, Qd, q at a geometry)
/// fused into the table as measured values ([`hemisphere::fusion`]); also returns what each
/// reading did. The paper's method ignores readings (it states no uncertainty to weigh them
/// against) and says so in a warning; so does a scene's partial table, which does not hold
/// the cells a reading is compared with. Without readings this is [`complete_for`], to the bit.
pub fn complete_with_readings(
    tab: &Tabulated,
    opts: &Options,
    scene: Option<&crate::scene::Scene>,
    readings: &[crate::readings::Reading],
) -> Result<(Completion, Vec<hemisphere::fusion::Outcome>), CompleteError> {
    let (mut c, lobe) = complete_inner(tab, opts, scene)?;
    if readings.is_empty() {
        return Ok((c, Vec::new()));
    }
    let ignored_by = if opts.method == Method::Paper {
        Some(IgnoredBy::PaperMethod)
    } else if scene.is_some() {
        Some(IgnoredBy::SceneTable)
    } else {
        None
    };
    if let Some(by) = ignored_by {
        let names = readings.iter().map(|r| r.name()).collect();
        c.warnings.push(Warning::ReadingsIgnored { by, names });
        return Ok((c, Vec::new()));
    }
    let (l, top) = lobe.expect("the hemisphere methods report their lobe");
    let u = c.u.as_mut().expect("the hemisphere methods state u");
    let outcomes =
        hemisphere::fusion::fuse(&mut c.table, u, l.as_ref(), top, readings, &mut c.warnings);
    Ok((c, outcomes))
}

/// The lobe of a hemisphere completion and the top of its measured t̄.
type LobeInfo = (Option<crate::interp::lobe::RetroLobe>, f64);

fn complete_inner(
    tab: &Tabulated,
    opts: &Options,
    scene: Option<&crate::scene::Scene>,
) -> Result<(Completion, Option<LobeInfo>), CompleteError> {
    if tab.samples.is_empty() {
        return Err(CompleteError::Empty);
    }
    let axes = grid_axes(tab, &opts.grid, &opts.method.default_grid())?;
    let subset = scene.map(|s| s.subset(&axes));
    let mut warnings = Vec::new();
    check_support(tab, &mut warnings)?;
    let mut lobe_info = None;
    let (table, u) = match opts.method {
        Method::Paper => {
            let full = paper(&tab.samples, axes, &mut warnings);
            let table = match &subset {
                Some(s) => full.restricted(s),
                None => full,
            };
            (table, None)
        }
        Method::Hemisphere | Method::Smoothed => {
            let done = hemisphere::complete_subset(
                &tab.samples,
                axes,
                subset.as_ref(),
                opts.method == Method::Smoothed,
                noise_of(tab),
                &mut warnings,
            );
            lobe_info = Some((done.lobe, done.lobe_data_top));
            (done.table, Some(done.u))
        }
    };
    let negative = table.count_negative();
    if negative > 0 {
        warnings.push(Warning::NegativeCells {
            negative,
            cells: table.len(),
        });
        debug_assert_eq!(
            opts.method,
            Method::Paper,
            "only the paper's method can go negative"
        );
    }
    // ρ(θi) needs the whole viewing hemisphere, which a scene's table does not hold.
    let rho = if scene.is_none() {
        table.rho_all()
    } else {
        Vec::new()
    };
    // The last guard: a table is never written with a non-finite cell, whatever went wrong.
    let bad = table.q.iter().filter(|v| !v.is_finite()).count()
        + rho.iter().filter(|v| !v.is_finite()).count()
        + u.as_ref()
            .map_or(0, |u| u.q.iter().filter(|v| !v.is_finite()).count());
    if bad > 0 {
        let first = table
            .q
            .indexed_iter()
            .find(|(_, v)| !v.is_finite())
            .map(|(i, _)| i);
        let (ti, phr, tr) = first.map_or((f64::NAN, f64::NAN, f64::NAN), |(i, j, k)| {
            (table.ti[i], table.phr[j], table.tr[k])
        });
        return Err(CompleteError::NonFinite {
            count: bad,
            ti,
            phr,
            tr,
        });
    }
    for (i, rho) in rho.into_iter().enumerate() {
        if rho > 1.0 {
            warnings.push(Warning::ReflectanceAboveOne {
                ti: table.ti[i],
                rho,
            });
        }
    }
    Ok((Completion { table, u, warnings }, lobe_info))
}

/// One sentence on a table's per-cell uncertainty u (ln q): its median, 95th percentile and
/// largest value, as `gonio complete` and the run report give it.
pub fn uncertainty_summary(u: &BrdfTable) -> String {
    let Some(last) = u.len().checked_sub(1) else {
        return "no cells, no uncertainty".to_string();
    };
    // Nearest ranks of the sorted cells, found without sorting them (a 1° table has 1.5
    // million: sorting took 60 ms, `values_at_ranks` about 5).
    let rank = |f: f64| crate::quantile::nearest_rank(u.len(), f);
    let at = u.values_at_ranks(&[rank(0.5), rank(0.95), last]);
    format!(
        "standard uncertainty of the cells (of ln q, k = 1): median {:.1} %, 95th percentile \
         {:.1} %, largest {:.1} %",
        100.0 * at[0],
        100.0 * at[1],
        100.0 * at[2]
    )
}

/// The relative noise the uncertainty assumes: read from the reciprocal pairs when they tell
/// it, else [`hemisphere::uncertainty::ASSUMED_NOISE`].
pub fn noise_of(tab: &Tabulated) -> f64 {
    tab.noise
        .filter(|n| !n.exact())
        .map_or(hemisphere::uncertainty::ASSUMED_NOISE, |n| n.sigma)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interp::shepard::ShepardError;

    fn paper_opts() -> Options {
        Options {
            method: Method::Paper,
            grid: GridSpec::Measured,
        }
    }

    fn synth(f: impl Fn(f64, f64, f64) -> f64) -> Vec<Sample> {
        let mut v = Vec::new();
        for ti in (0..=8).map(|i| i as f64 * 10.0) {
            for phr in [0.0, 2.0, 5.0]
                .into_iter()
                .chain((1..=18).map(|i| i as f64 * 10.0))
            {
                for tr in (0..=17).map(|i| i as f64 * 5.0).chain([88.0, 89.0]) {
                    if crate::angles::retro_angle(ti, phr, tr) < 2.5 {
                        continue;
                    }
                    v.push(Sample {
                        ti,
                        phr,
                        tr,
                        q: f(ti, phr, tr),
                    });
                }
            }
        }
        v
    }

    #[test]
    fn paper_keeps_measured_values_and_fills_the_grid() {
        let data = synth(|ti, phr, tr| 0.05 + 0.01 * (ti + tr) / 90.0 + 0.001 * phr / 180.0);
        let tab = tabulate::tabulate(&data);
        let c = complete(&tab, &paper_opts()).unwrap();
        let t = &c.table;
        assert_eq!((t.ti.len(), t.phr.len(), t.tr.len()), (21, 21, 20));
        assert_eq!(t.count_non_finite(), 0);
        for s in &tab.samples {
            let i = BrdfTable::node_index(&t.ti, s.ti).unwrap();
            let j = BrdfTable::node_index(&t.phr, s.phr).unwrap();
            let k = BrdfTable::node_index(&t.tr, s.tr).unwrap();
            assert_eq!(t.q[[i, j, k]], s.q);
        }
        // A smooth linear-ish BRDF is reproduced well at θi = 90 and in the retro hole.
        let want =
            |ti: f64, phr: f64, tr: f64| 0.05 + 0.01 * (ti + tr) / 90.0 + 0.001 * phr / 180.0;
        assert!((t.lookup(90.0, 40.0, 30.0) - want(90.0, 40.0, 30.0)).abs() < 1e-6);
        assert!((t.lookup(40.0, 0.0, 40.0) - want(40.0, 0.0, 40.0)).abs() < 1e-6);
    }

    #[test]
    fn tiny_slice_falls_back_with_a_warning() {
        let mut data = synth(|_, _, _| 0.1);
        data.retain(|s| s.ti != 80.0);
        data.extend((0..4).map(|i| Sample {
            ti: 87.0,
            phr: 30.0 * i as f64,
            tr: 87.0,
            q: 0.2,
        }));
        let tab = tabulate::tabulate(&data);
        let c = complete(&tab, &paper_opts()).unwrap();
        assert!(
            c.warnings
                .iter()
                .any(|w| matches!(w, Warning::CoarseSlice { ti, cause: ShepardError::TooFewNodes { n: 4 } } if *ti == 87.0)),
            "{:?}",
            c.warnings
        );
        assert_eq!(c.table.count_non_finite(), 0);
    }

    #[test]
    fn collinear_slice_and_far_cells_fall_back_with_warnings() {
        // θi = 50 only on the φr = 90 line: collinear in the (φr, θr) plane.
        let mut data: Vec<Sample> = synth(|_, _, _| 0.1);
        data.retain(|s| s.ti != 50.0 && s.tr != 50.0);
        data.extend((0..12).map(|i| Sample {
            ti: 50.0,
            phr: 90.0,
            tr: 5.0 * i as f64,
            q: 0.1 + 0.01 * i as f64,
        }));
        let c = complete(&tabulate::tabulate(&data), &paper_opts()).unwrap();
        assert!(
            c.warnings
                .iter()
                .any(|w| matches!(w, Warning::CoarseSlice { ti, cause: ShepardError::Collinear } if *ti == 50.0)),
            "{:?}",
            c.warnings
        );
        assert_eq!(c.table.count_non_finite(), 0);
        // A slice clustered in one corner leaves far cells outside every radius.
        let mut data: Vec<Sample> = synth(|_, _, _| 0.1);
        data.retain(|s| s.ti != 70.0 && s.tr != 70.0);
        for i in 0..6 {
            for j in 0..6 {
                data.push(Sample {
                    ti: 70.0,
                    phr: 150.0 + 5.0 * i as f64,
                    tr: 60.0 + 5.0 * j as f64,
                    q: 0.2,
                });
            }
        }
        let c = complete(&tabulate::tabulate(&data), &paper_opts()).unwrap();
        assert!(
            c.warnings.iter().any(
                |w| matches!(w, Warning::OutsideShepardRadius { ti, cells } if *ti == 70.0 && *cells > 0)
            ),
            "{:?}",
            c.warnings
        );
        let i = BrdfTable::node_index(&c.table.ti, 70.0).unwrap();
        // Constant data: both the Shepard cells and the fallback cells hold the constant, no zeros.
        assert!(c
            .table
            .q
            .index_axis(ndarray::Axis(0), i)
            .iter()
            .all(|&v| (v - 0.2).abs() < 1e-9));
    }

    #[test]
    fn energy_above_one_is_reported() {
        let data = synth(|_, _, _| 0.5);
        let c = complete(&tabulate::tabulate(&data), &paper_opts()).unwrap();
        assert!(
            c.warnings
                .iter()
                .any(|w| matches!(w, Warning::ReflectanceAboveOne { rho, .. } if *rho > 1.0)),
            "{:?}",
            c.warnings
        );
    }
}
