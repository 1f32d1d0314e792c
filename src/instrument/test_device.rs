//! The simulated instrument on an in-memory duplex, for the library's unit tests (the driver's
//! and the run loop's): one connector instead of a copy in each.

use std::sync::{Arc, Mutex};

use gonio_sim::device::Device;
use gonio_sim::server::{serve, Speed};
use tokio_util::sync::CancellationToken;

use super::driver::Connector;
use super::serial::OpenError;

/// Each `open` serves the same simulated device on a fresh in-memory duplex, at once
/// (`Speed::Instant`).
pub struct DuplexSim {
    /// The device, shared by every link.
    pub device: Arc<Mutex<Device>>,
    /// Links opened so far.
    pub opens: u32,
}

impl Connector for DuplexSim {
    type Io = tokio::io::DuplexStream;

    async fn open(&mut self) -> Result<Self::Io, OpenError> {
        self.opens += 1;
        let (host, dev) = tokio::io::duplex(4096);
        let device = self.device.clone();
        tokio::spawn(async move {
            let _ = serve(&device, dev, Speed::Instant, &CancellationToken::new()).await;
        });
        Ok(host)
    }

    fn describe(&self) -> String {
        "duplex".into()
    }
}
