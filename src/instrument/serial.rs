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
        .map_err(|e| classify(path, path.exists(), &e))
}

/// What an open error means. The serial crate reports EBUSY (another program holding the port
/// with TIOCEXCL) as `NoDevice`, with the system's "Device or resource busy" as its text: a
/// port that is there but busy must not read as missing (and be waited for as if it would come
/// back), so the text decides before the kind does.
fn classify(path: &Path, exists: bool, e: &tokio_serial::Error) -> OpenError {
    let text = e.description.to_ascii_lowercase();
    if text.contains("exclusive lock") || (exists && text.contains("busy")) {
        OpenError::Busy(path.to_path_buf())
    } else if matches!(e.kind, tokio_serial::ErrorKind::NoDevice) || !exists {
        OpenError::Missing(path.to_path_buf())
    } else {
        OpenError::Other {
            path: path.to_path_buf(),
            why: e.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 28: EBUSY came back as `NoDevice` and read as "does not exist" (retried as
    /// transient); only "exclusive lock" was recognised as busy.
    #[test]
    fn a_busy_port_is_not_reported_missing() {
        let p = Path::new("/dev/ttyUSB0");
        let busy =
            tokio_serial::Error::new(tokio_serial::ErrorKind::NoDevice, "Device or resource busy");
        assert!(matches!(classify(p, true, &busy), OpenError::Busy(_)));
        assert!(!classify(p, true, &busy).is_transient());
        let gone = tokio_serial::Error::new(tokio_serial::ErrorKind::NoDevice, "No such device");
        assert!(matches!(classify(p, false, &gone), OpenError::Missing(_)));
    }
}
