//! gonio-core: the processing half of gonio, standing alone — from a raw measurement file to
//! a complete table of the luminance coefficient q(θi, φr, θr) and what road lighting reads
//! from it. Numerics only: no async runtime, no serial port, no scheduler.
//!
//! Modules in data-flow order:
//! - [`angles`]: conventions (degrees, φr = 0 on the retro side), geometry, CIE 066 angles.
//! - [`raw`]: the instrument's raw files and plan files, strictly parsed.
//! - [`tabulate`]: reciprocity augmentation, duplicate averaging, axes, the noise estimate.
//! - [`interp`]: the kernels — Renka's cubic Shepard (CSHEP2D), not-a-knot spline, PCHIP,
//!   local quadratic smoothing, the retro-lobe fit, a vectorised exponential.
//! - [`complete`]: the completion pipeline; `complete::grid`, the output grids
//!   ([`complete::GridSpec`]); `complete::paper`, the paper's method; [`complete::hemisphere`],
//!   the default (log q on the hemisphere, retro lobe), in slices, their combination across
//!   θi, and reciprocity.
//! - [`quantile`]: the median and quantiles, one meaning each.
//! - [`table`]: the completed table, its axes and subsets, trilinear lookup, ρ(θi).
//! - [`scene`]: scenes (ranges, geometries, road layouts) and the cells they need.
//! - [`readings`]: other instruments' readings (RL 30 m, Qd, q at a geometry) fused as measured points.
//! - [`road`]: road-lighting outputs: CIE r-table, Q0, S1, S2, classes, Qd, RL.
//! - [`formats`]: adapted Radiant BSDF, Zemax BSDF, TSV, DIALux r-table, Radiance XML BSDF.
//! - [`atomic`]: atomic, fsynced file writes (every output goes through it).
#![deny(missing_docs)]

pub mod angles;
pub mod atomic;
pub mod complete;
pub mod formats;
/// The default completion method, at its old path (it lives in [`complete::hemisphere`]).
pub use complete::hemisphere;
pub mod interp;
pub mod plan;
pub mod quantile;
pub mod raw;
pub mod readings;
pub mod road;
pub mod scene;
pub mod setting;
pub mod table;
pub mod tabulate;

/// A name that is none of those a setting or flag accepts (a completion method, a grid, a
/// planning strategy…): `unknown {what} '{value}' ({expected})`. The `FromStr` (and serde
/// `try_from`) error of gonio's named enums, so the CLI and the config say it alike.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} '{value}' ({expected})")]
pub struct ParseNameError {
    /// What was being named, e.g. `completion method`.
    pub what: &'static str,
    /// The name given.
    pub value: String,
    /// What would have been accepted, e.g. `one of: hemisphere, smoothed, paper`.
    pub expected: &'static str,
}
