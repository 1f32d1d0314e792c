//! gonio's black-box tests, one binary (one link instead of one per file): each module is a
//! concern — the CLI, runs and their resumption, the daemon, the driver against misbehaving
//! devices, the exports other programs read, fuzzing of every parser — and `support` holds the
//! scripted device and the CLI helpers they share.

mod support;

mod active_run;
mod archive;
mod cli_complete;
mod cli_plan;
mod daemon;
mod driver_misbehaving;
mod fuzz_parsers;
mod hardening;
mod lighting_exports;
mod load;
mod logs;
mod paper_fidelity;
mod readings;
mod rtable_join;
mod run_campaign;
mod scene;
mod smoothing;
mod stress;
mod web;
