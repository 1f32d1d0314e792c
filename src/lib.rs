//! gonio: acquisition and completion of luminance-coefficient (BRDF) data measured with a
//! 3-angle gonioreflectometer, for road lighting.
//!
//! Two halves. Processing — raw files to complete tables and road-lighting numbers — is the
//! `gonio-core` crate, re-exported here under its module names: [`angles`], [`raw`],
//! [`tabulate`], [`interp`], [`complete`], [`hemisphere`], [`table`], [`scene`], [`road`],
//! [`formats`], [`atomic`]. Acquisition, in data-flow order:
//! - [`instrument`]: the driver: protocol, framed link, serial port, motion profile, retries
//!   and reconnects.
//! - [`plan`]: measurement plans, their order and instrument time.
//! - [`active`]: closed-loop acquisition: the next round's points from the table's uncertainty.
//! - [`config`]: campaign configuration (TOML), validated; [`setting`]: a bad setting.
//! - [`embedded_sim`]: the simulated instrument behind `port = "sim"`, on a PTY.
//! - [`run`]: one acquisition run: plan, journals, completion, report (one file per concern).
//! - [`journal`]: append-only fsynced journals, torn-line recovery.
//! - [`rundir`]: run directories, their lock and their state file.
//! - [`archive`]: the run archive (SQLite), an index of every run directory.
//! - [`lockfile`]: flock'd lock files naming their holder (daemon, run directories).
//! - [`progress`]: progress bar or log lines.
//! - [`report_html`]: `report.html`, the self-contained report page.
//! - [`plot`]: PNG plots: θi slices with raw points, ρ(θi), the r-table.
//! - [`schedule`]: cron schedules in a time zone.
//! - [`daemon`]: scheduled campaigns, one run at a time per instrument; `gonio status`.
//! - [`web`]: the daemon's read-only web page (dashboard, runs, metrics, JSON).
//! - [`commands`]: the work behind each CLI command.
#![deny(missing_docs)]

// The processing core, under the paths the rest of gonio (and its users) know.
/// Closed-loop acquisition (the planner's rounds), at the path the acquisition side knows.
pub use gonio_core::plan::active;
pub use gonio_core::{
    angles, atomic, complete, formats, hemisphere, interp, plan, quantile, raw, readings, road,
    scene, setting, table, tabulate, ParseNameError,
};

pub mod archive;
pub mod commands;
pub mod config;
pub mod daemon;
pub mod embedded_sim;
pub mod instrument;
pub mod journal;
pub mod lockfile;
pub mod plot;
pub mod progress;
pub mod report_html;
pub mod run;
pub mod rundir;
pub mod schedule;
pub mod web;
