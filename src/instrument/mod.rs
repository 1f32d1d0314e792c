//! The host side of the instrument (docs/protocol.md).
//!
//! - [`protocol`]: commands, replies and error codes, typed.
//! - [`connection`]: one framed link over any `AsyncRead + AsyncWrite`, queries with timeouts.
//! - [`serial`]: opening the real port (or the simulator's PTY), exclusively.
//! - [`profile`]: the pace the host expects of the axes, for timeouts that fit each step.
//! - [`driver`]: retries, reconnection, re-homing: move, wait, measure.

pub mod connection;
pub mod driver;
/// The host's model of the axes' pace (planning data, in `gonio-core`).
pub use gonio_core::plan::motion as profile;
pub mod protocol;
pub mod serial;
#[cfg(test)]
pub(crate) mod test_device;
