//! Opening the instrument's serial port: 115200 baud, 8 data bits, 1 stop bit, no parity by
//! default (8E1 or 8O1 on request: the UART then drops a byte with one flipped bit, which the
//! host sees as a garbled line), exclusive.
//!
//! Exclusivity is the serial crate's: TIOCEXCL plus an exclusive `flock` on the device, so a
//! second gonio (even as root, where TIOCEXCL alone does not stop it) is refused at once.

use std::path::{Path, PathBuf};

use tokio_serial::{DataBits, FlowControl, Parity, SerialPortBuilderExt, SerialStream, StopBits};

/// Why the port could not be opened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OpenError {
    /// Another process holds the port.
    #[error("serial port {0} is in use by another process (it is locked exclusively); is another gonio running on this instrument?")]
    Busy(PathBuf),
    /// The device path does not exist (unplugged, or not up yet).
    #[error("serial port {0} does not exist")]
    Missing(PathBuf),
    /// Anything else.
    #[error("cannot open serial port {path}: {why}")]
    Other {
        /// The port.
        path: PathBuf,
        /// The system's reason.
        why: String,
    },
}

impl OpenError {
    /// Whether waiting may help (the port may come back); a busy port will not free itself.
    pub fn is_transient(&self) -> bool {
        !matches!(self, OpenError::Busy(_))
    }
}

/// The serial line's parity bit (`parity = "none" | "even" | "odd"` in an instrument's config).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LineParity {
    /// 8N1, the protocol's default.
    #[default]
    None,
    /// 8E1.
    Even,
    /// 8O1.
    Odd,
}

/// Opens `path` for the instrument.
pub fn open(path: &Path, parity: LineParity) -> Result<SerialStream, OpenError> {
    if !path.exists() {
        return Err(OpenError::Missing(path.to_path_buf()));
    }
    tokio_serial::new(path.to_string_lossy(), 115_200)
        .data_bits(DataBits::Eight)
        .parity(match parity {
            LineParity::None => Parity::None,
            LineParity::Even => Parity::Even,
            LineParity::Odd => Parity::Odd,
        })
        .stop_bits(StopBits::One)
        .flow_control(FlowControl::None)
        .open_native_async()
        .map_err(|e| {
            if e.description.contains("exclusive lock") {
                OpenError::Busy(path.to_path_buf())
            } else if matches!(e.kind, tokio_serial::ErrorKind::NoDevice) || !path.exists() {
                OpenError::Missing(path.to_path_buf())
            } else {
                OpenError::Other {
                    path: path.to_path_buf(),
                    why: e.to_string(),
                }
            }
        })
}
