//! gonio-sim: a simulated 3-angle gonioreflectometer.
//!
//! It plays the lab instrument: the same limits, the SCPI-style protocol of docs/protocol.md,
//! measurement noise, exposure limits, motor timing and injectable faults, answering from
//! analytic road-surface BRDFs whose values are known exactly. It shares no code with gonio's
//! driver: both implement the protocol document, which is what catches a misread contract.
//!
//! - [`models`]: the ground-truth BRDFs and their CIE indicators.
//! - [`motion`]: trapezoidal motor timing.
//! - [`faults`]: seeded fault injection.
//! - [`device`]: the firmware (command handling).
//! - [`pty`]: pseudo-terminals as tokio streams.
//! - [`server`]: serving a device on a stream or a pseudo-terminal.
#![deny(missing_docs)]

pub mod device;
pub mod faults;
pub mod models;
pub mod motion;
pub mod pty;
pub mod server;
