//! The host side of the instrument (docs/protocol.md).
//!
//! - [`protocol`]: commands, replies and error codes, typed.
//! - [`connection`]: one framed link over any `AsyncRead + AsyncWrite`, queries with timeouts.
//! - [`serial`]: opening the real port (or the simulator's PTY), exclusively.
//! - [`driver`]: retries, reconnection, re-homing: move, wait, measure.

pub mod connection;
pub mod driver;
pub mod protocol;
pub mod serial;
