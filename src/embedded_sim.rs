//! The embedded simulated instrument behind `port = "sim"`: a `gonio-sim` device served on a
//! pseudo-terminal, opened by the driver through the real serial stack like any port.
//!
//! The driver finds the current PTY through the simulator's own path channel rather than a
//! symbolic link in a temporary directory: a link had to be cleaned up by the process that made
//! it, and every `kill -9` left one dangling behind. Nothing is created on disk here.
//!
//! Behind the default cargo feature `sim`: a build without it refuses `port = "sim"` when the
//! config is checked.

use std::path::PathBuf;

use serde::Deserialize;
use tokio::sync::watch;

use crate::instrument::driver::Connector;
use crate::instrument::serial::{self, OpenError};
use crate::setting::SettingError;

/// Settings of the embedded simulator as the config writes them
/// (`[instruments.NAME.simulator]`); [`resolve`] checks and parses them into [`SimSettings`].
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimulatorConfig {
    /// Sample preset (`asphalt`, `marking`, `marking-cusp`, `lambert`).
    pub sample: String,
    /// `"instant"` or a real-time factor (`"1"` = real time, `"20"` = 20× faster).
    pub speed: String,
    /// Seed of noise and faults.
    pub seed: u64,
    /// Relative noise.
    pub noise: f64,
    /// Fault spec (see gonio-sim).
    pub faults: String,
}

impl Default for SimulatorConfig {
    fn default() -> Self {
        SimulatorConfig {
            sample: "asphalt".into(),
            speed: "instant".into(),
            seed: 1,
            noise: 0.02,
            faults: String::new(),
        }
    }
}

/// The embedded simulator's settings, checked and parsed once when the config is loaded.
#[cfg(feature = "sim")]
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    /// The sample preset's name.
    pub sample: String,
    /// Its model.
    pub model: gonio_sim::models::Model,
    /// Pace against real time.
    pub speed: gonio_sim::server::Speed,
    /// Seed of noise and faults.
    pub seed: u64,
    /// Relative noise.
    pub noise: f64,
    /// Faults injected.
    pub faults: gonio_sim::faults::FaultSpec,
}

/// No value of this type exists in a build without the simulator: [`resolve`] refuses.
#[cfg(not(feature = "sim"))]
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings(std::convert::Infallible);

/// Checks and parses a config's simulator settings; the message names the key below the
/// instrument's.
pub fn resolve(s: &SimulatorConfig) -> Result<SimSettings, SettingError> {
    #[cfg(feature = "sim")]
    {
        use gonio_sim::models::Model;
        let model = Model::preset(&s.sample).ok_or_else(|| {
            SettingError::new(
                "simulator.sample",
                format!(
                    "unknown preset '{}' (one of {})",
                    s.sample,
                    Model::PRESETS.join(", ")
                ),
            )
        })?;
        let speed = s
            .speed
            .parse::<gonio_sim::server::Speed>()
            .map_err(|e| SettingError::new("simulator.speed", e.to_string()))?;
        if !(s.noise.is_finite() && s.noise >= 0.0 && s.noise < 1.0) {
            return Err(SettingError::new("simulator.noise", "must be in [0, 1)"));
        }
        let faults = gonio_sim::faults::FaultSpec::parse(&s.faults)
            .map_err(|e| SettingError::new("simulator.faults", e.to_string()))?;
        Ok(SimSettings {
            sample: s.sample.clone(),
            model,
            speed,
            seed: s.seed,
            noise: s.noise,
            faults,
        })
    }
    #[cfg(not(feature = "sim"))]
    {
        let _ = s;
        Err(SettingError::new(
            "port",
            "\"sim\" needs the embedded simulator, which this gonio was built without (cargo \
             feature `sim`)",
        ))
    }
}

/// A running embedded simulator.
pub struct EmbeddedSim {
    #[cfg(feature = "sim")]
    sim: gonio_sim::server::PtySim,
    #[cfg(not(feature = "sim"))]
    sim: NoSim,
}

/// Stands in for the simulator in a build without it (never constructed: [`check`] refuses).
#[cfg(not(feature = "sim"))]
struct NoSim(std::convert::Infallible);

#[cfg(not(feature = "sim"))]
impl EmbeddedSim {
    /// Fails: this build has no simulator.
    pub async fn start(_: &SimSettings) -> std::io::Result<EmbeddedSim> {
        Err(std::io::Error::other(
            "this gonio was built without the embedded simulator (cargo feature `sim`)",
        ))
    }

    /// Never called (no value of this type exists in such a build).
    pub fn connector(&self) -> SimConnector {
        match self.sim.0 {}
    }

    /// Never called.
    pub async fn stop(self) -> std::io::Result<()> {
        match self.sim.0 {}
    }
}

#[cfg(feature = "sim")]
impl EmbeddedSim {
    /// Starts the simulator a config describes.
    pub async fn start(s: &SimSettings) -> std::io::Result<EmbeddedSim> {
        use gonio_sim::device::{Device, DeviceConfig};
        let mut dc = DeviceConfig::new(s.model.clone());
        dc.seed = s.seed;
        dc.noise = s.noise;
        dc.faults = s.faults.clone();
        let sim = gonio_sim::server::PtySim::start(Device::new(dc), s.speed, None).await?;
        // The driver names the device it opens; the PTY behind it is a detail.
        tracing::info!("embedded simulator started (sample {})", s.sample);
        tracing::debug!(
            "embedded simulator on {}",
            sim.path().unwrap_or_default().display()
        );
        Ok(EmbeddedSim { sim })
    }

    /// A connector that opens whichever PTY the simulator serves now.
    pub fn connector(&self) -> SimConnector {
        SimConnector {
            path: self.sim.watch_path(),
        }
    }

    /// Stops serving.
    pub async fn stop(self) -> std::io::Result<()> {
        self.sim.stop().await
    }
}

/// Opens the embedded simulator's current PTY as a serial port.
pub struct SimConnector {
    path: watch::Receiver<Option<PathBuf>>,
}

impl Connector for SimConnector {
    type Io = tokio_serial::SerialStream;

    async fn open(&mut self) -> Result<Self::Io, OpenError> {
        if self.path.has_changed().is_err() {
            return Err(OpenError::Other {
                path: PathBuf::from("sim"),
                why: "the embedded simulator has stopped".into(),
            });
        }
        // `None` while a simulated disconnect lasts: a vanished port, waited for by the driver.
        let current = self.path.borrow_and_update().clone();
        match current {
            Some(p) => serial::open(&p, serial::LineParity::None),
            None => Err(OpenError::Missing(PathBuf::from("sim"))),
        }
    }

    fn describe(&self) -> String {
        match &*self.path.borrow() {
            Some(p) => format!("embedded simulator ({})", p.display()),
            None => "embedded simulator".into(),
        }
    }
}
