//! The wire: serves a [`Device`] over any `AsyncRead + AsyncWrite` (in-process tests), or on a
//! pseudo-terminal so the host opens a real serial device path (tests, dry runs, `gonio-sim`).
//!
//! Framing: bytes up to LF form a line (a CR before the LF is dropped). A line longer than
//! [`MAX_LINE`] is discarded up to its LF and queues -363; the session goes on.
//!
//! Time: the device accounts instrument time; `Speed` maps it to real time. At
//! `Speed::Factor(x)` a reply that costs t instrument seconds is sent after t/x real seconds;
//! `Speed::Instant` sends it at once (the instrument time is still accounted).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::watch;
use tokio_util::sync::CancellationToken;

use crate::device::{Device, MAX_LINE};

/// How instrument time maps to real time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// No waiting at all.
    Instant,
    /// Real time divided by this factor (1 = real time).
    Factor(f64),
}

/// A speed that is neither `instant` nor a factor in range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("speed '{value}' is neither 'instant' nor a factor from {MIN_SPEED} to {MAX_SPEED:e}")]
pub struct SpeedError {
    /// The speed as written.
    pub value: String,
}

impl std::str::FromStr for Speed {
    type Err = SpeedError;
    fn from_str(s: &str) -> Result<Self, SpeedError> {
        if s == "instant" {
            return Ok(Speed::Instant);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && (MIN_SPEED..=MAX_SPEED).contains(&x) => Ok(Speed::Factor(x)),
            _ => Err(SpeedError {
                value: s.to_string(),
            }),
        }
    }
}

/// Slowest real-time factor: a thousand times slower than the instrument (one move an hour or
/// so); anything slower is a typo, and would overflow a `Duration`.
pub const MIN_SPEED: f64 = 1e-3;
/// Fastest real-time factor other than `instant`.
pub const MAX_SPEED: f64 = 1e6;

impl Speed {
    fn real(&self, instrument_secs: f64) -> Duration {
        match self {
            Speed::Instant => Duration::ZERO,
            // Saturating: a factor built without `from_str` cannot panic the server either.
            Speed::Factor(x) => {
                Duration::try_from_secs_f64((instrument_secs / x).max(0.0)).unwrap_or(Duration::MAX)
            }
        }
    }
}

/// Why a session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The peer closed the stream.
    Closed,
    /// A disconnect fault: the transport must go down.
    Disconnect,
    /// Cancelled from outside.
    Cancelled,
}

/// The device shared between the PTY supervisor and whoever inspects it.
pub type SharedDevice = Arc<Mutex<Device>>;

/// Serves `device` on `io` until EOF, a disconnect fault, or cancellation.
pub async fn serve<T>(
    device: &SharedDevice,
    mut io: T,
    speed: Speed,
    cancel: &CancellationToken,
) -> std::io::Result<Ending>
where
    T: AsyncRead + AsyncWrite + Unpin,
{
    let mut buf: Vec<u8> = Vec::with_capacity(MAX_LINE);
    let mut overrun = false;
    let mut chunk = [0u8; 512];
    loop {
        let n = tokio::select! {
            _ = cancel.cancelled() => return Ok(Ending::Cancelled),
            r = io.read(&mut chunk) => match r {
                Ok(0) => return Ok(Ending::Closed),
                Ok(n) => n,
                // A PTY whose other side hung up reads as EIO.
                Err(e) if e.raw_os_error() == Some(5) => return Ok(Ending::Closed),
                Err(e) => return Err(e),
            },
        };
        for &b in &chunk[..n] {
            if b != b'\n' {
                if overrun {
                    continue;
                }
                buf.push(b);
                if buf.len() >= MAX_LINE {
                    overrun = true;
                    buf.clear();
                }
                continue;
            }
            if std::mem::take(&mut overrun) {
                device.lock().expect("device lock").input_overrun();
                continue;
            }
            if buf.last() == Some(&b'\r') {
                buf.pop();
            }
            let resp = device.lock().expect("device lock").handle(&buf);
            buf.clear();
            let wait = speed.real(resp.busy) + resp.stall;
            if !wait.is_zero() {
                tokio::select! {
                    _ = cancel.cancelled() => return Ok(Ending::Cancelled),
                    _ = tokio::time::sleep(wait) => {}
                }
            }
            if let Some(reply) = resp.reply {
                io.write_all(&reply).await?;
                io.flush().await?;
            }
            if resp.disconnect {
                return Ok(Ending::Disconnect);
            }
        }
    }
}

/// Points `link` at `target` atomically (a new symlink renamed over the old one).
fn relink(link: &Path, target: &Path) -> std::io::Result<()> {
    let tmp = link.with_extension(format!("tmp{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp)?;
    std::fs::rename(&tmp, link)
}

/// A simulator served on pseudo-terminals, recreated after each disconnect fault.
pub struct PtySim {
    /// The device (inspect counters, instrument time).
    pub device: SharedDevice,
    path: watch::Receiver<Option<PathBuf>>,
    cancel: CancellationToken,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl PtySim {
    /// Starts serving on a new PTY; `link`, if given, always points at the current one.
    /// Must be called inside a tokio runtime.
    pub async fn start(
        device: Device,
        speed: Speed,
        link: Option<PathBuf>,
    ) -> std::io::Result<PtySim> {
        let device = Arc::new(Mutex::new(device));
        let (tx, mut rx) = watch::channel(None);
        let cancel = CancellationToken::new();
        let task = tokio::spawn(supervise(device.clone(), speed, link, tx, cancel.clone()));
        // Wait for the first PTY (or the supervisor's failure).
        if rx.wait_for(|p| p.is_some()).await.is_err() {
            return match task.await {
                Ok(Err(e)) => Err(e),
                _ => Err(std::io::Error::other(
                    "simulator stopped before its PTY was up",
                )),
            };
        }
        Ok(PtySim {
            device,
            path: rx,
            cancel,
            task,
        })
    }

    /// The device path the host should open now (`None` while the link is down).
    pub fn path(&self) -> Option<PathBuf> {
        self.path.borrow().clone()
    }

    /// A receiver that sees every new PTY path.
    pub fn watch_path(&self) -> watch::Receiver<Option<PathBuf>> {
        self.path.clone()
    }

    /// Stops serving and waits for the PTY to close.
    pub async fn stop(self) -> std::io::Result<()> {
        self.cancel.cancel();
        self.task.await.map_err(std::io::Error::other)?
    }
}

async fn supervise(
    device: SharedDevice,
    speed: Speed,
    link: Option<PathBuf>,
    path_tx: watch::Sender<Option<PathBuf>>,
    cancel: CancellationToken,
) -> std::io::Result<()> {
    loop {
        // The slave end stays open here, so the host may close and reopen the port without the
        // master seeing a hang-up.
        let (mut master, slave, name) = crate::pty::open_pty()?;
        if let Some(l) = &link {
            relink(l, &name)?;
        }
        path_tx.send_replace(Some(name));
        let ending = serve(&device, &mut master, speed, &cancel).await?;
        if ending == Ending::Disconnect {
            // Let the last reply reach the host before the line drops: a hang-up discards
            // whatever the host has not read yet.
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        drop(master);
        drop(slave);
        path_tx.send_replace(None);
        // The device path disappears while the link is down, as an unplugged adapter's does.
        if let Some(l) = &link {
            let _ = std::fs::remove_file(l);
        }
        match ending {
            Ending::Cancelled => return Ok(()),
            Ending::Closed | Ending::Disconnect => {
                let pause = device
                    .lock()
                    .expect("device lock")
                    .faults
                    .spec
                    .reconnect_time;
                tokio::select! {
                    _ = cancel.cancelled() => return Ok(()),
                    _ = tokio::time::sleep(pause) => {}
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_factors_are_bounded() {
        assert_eq!("instant".parse::<Speed>(), Ok(Speed::Instant));
        assert_eq!("20".parse::<Speed>(), Ok(Speed::Factor(20.0)));
        for bad in ["1e-300", "0", "-1", "1e7", "inf", "NaN", "fast"] {
            assert!(bad.parse::<Speed>().is_err(), "{bad}");
        }
        // Even a factor made directly never panics when turned into a wait.
        assert_eq!(Speed::Factor(1e-300).real(10.0), Duration::MAX);
    }
}
