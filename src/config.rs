//! Campaign configuration (TOML), validated before anything runs.
//!
//! ```toml
//! output = "runs"                 # run directories go below this (relative to the file)
//! timezone = "Europe/Paris"       # schedules are read in this zone (default UTC)
//!
//! [web]                           # the daemon's read-only page (optional)
//! listen = "127.0.0.1:8470"       # default; another address than loopback needs a token
//! # enabled = false               # no page
//! # token = "a-shared-secret-16+" # required off loopback: Authorization: Bearer, or ?token=
//!
//! [instruments.sim]
//! port = "sim"                    # "sim": the embedded simulator on a PTY; else a device path
//! # parity = "even"               # serial ports: "none" (8N1, default), "even", "odd"
//! [instruments.sim.simulator]     # only with port = "sim"
//! sample = "asphalt"              # preset on the simulated sample holder
//! speed = "instant"               # or a factor on real time
//! [instruments.sim.driver]        # optional: timeouts, retries, reconnection, q_min/q_max
//! [instruments.sim.profile]       # optional: axes' speed/accel, settle_secs, home_secs, home
//!
//! [[campaign]]
//! name = "dry-run"
//! instrument = "sim"              # a key of [instruments]
//! sample = "asphalt-A1"           # the physical sample's name
//! plan = "dry-run-plan.txt"       # plan file (relative to this file), or instead:
//! # [campaign.planner]            # plan when the run starts (saved in the run directory)
//! # strategy = "adaptive"         # or "paper"
//! # budget = 1500                 # points, or: hours = 2.0 (instrument time)
//! # limits = [85, 89, 2.5]        # θi max, θr max, min retro angle (default: the lab's)
//! schedule = "0 22 * * 1-5"       # for `gonio daemon`: cron, 5 fields or 6 with seconds
//! catch_up = false                # run once on start if a time was missed while down
//! output = "/srv/tables"          # optional: this campaign's runs go here instead
//! [campaign.completion]           # optional
//! method = "hemisphere"           # or "smoothed", "paper"
//! grid = "default"                # "measured", "adaptive", or a step in degrees
//! zemax = false                   # also table-zemax.bsdf (Zemax/Radiant, specular-centred)
//! radiance = false                # also table-radiance.xml (Radiance XML BSDF, tensor tree)
//! ```
//!
//! Unknown keys are errors; messages name the file and the key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::instrument::driver::DriverSettings;
use crate::instrument::profile::MotionProfile;

/// The embedded simulator's settings (`[instruments.NAME.simulator]`), defined with it.
pub use crate::embedded_sim::{SimSettings, SimulatorConfig};

/// A configuration that cannot be used: the file, the key's path in it (when one key is at
/// fault, e.g. `instruments.sim.driver.timeout_secs`), and what is wrong.
#[derive(Debug, thiserror::Error)]
pub struct ConfigError {
    /// The config file.
    pub path: PathBuf,
    /// The offending key's path, when there is one.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl ConfigError {
    /// An error of the whole file (`key` = `None`) or of one key.
    pub fn new(path: &Path, key: Option<String>, message: impl Into<String>) -> ConfigError {
        ConfigError {
            path: path.to_path_buf(),
            key,
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.key {
            Some(k) => write!(f, "{}: {k}: {}", self.path.display(), self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

/// The configuration file as written: read into a [`Config`], which is checked and resolved.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    #[serde(default = "default_output")]
    output: PathBuf,
    instruments: BTreeMap<String, InstrumentFile>,
    #[serde(default = "default_timezone")]
    timezone: String,
    #[serde(rename = "campaign", default)]
    campaigns: Vec<CampaignFile>,
    #[serde(default)]
    web: WebConfig,
}

/// A configuration, checked and resolved: paths absolute, names looked up, patterns parsed.
/// Nothing in it is parsed again.
#[derive(Debug, Clone)]
pub struct Config {
    /// Where run directories are created (absolute).
    pub output: PathBuf,
    /// Instruments by name.
    pub instruments: BTreeMap<String, InstrumentConfig>,
    /// Time zone of the schedules (IANA name, as written).
    pub timezone: String,
    /// `timezone`, parsed (the daemon asks for it on every turn of its loop).
    zone: jiff::tz::TimeZone,
    /// Campaigns.
    pub campaigns: Vec<Campaign>,
    /// The daemon's read-only web page (`[web]`).
    pub web: WebConfig,
    /// The file this was read from.
    pub source: PathBuf,
}

/// `[web]`: the daemon's read-only page, on loopback unless told otherwise.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WebConfig {
    /// Serve it (default true).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Address and port (default `127.0.0.1:8470`). An address other than loopback needs a
    /// `token`.
    #[serde(default = "default_listen")]
    pub listen: String,
    /// A shared secret every request must carry (`Authorization: Bearer TOKEN`, or
    /// `?token=TOKEN`, which the page then keeps in its links); at least 16 characters.
    #[serde(default)]
    pub token: Option<String>,
    /// `listen`, parsed when the config is loaded.
    #[serde(skip)]
    pub addr: Option<std::net::SocketAddr>,
}

impl Default for WebConfig {
    fn default() -> Self {
        WebConfig {
            enabled: true,
            listen: default_listen(),
            token: None,
            addr: None,
        }
    }
}

fn yes() -> bool {
    true
}

fn default_listen() -> String {
    "127.0.0.1:8470".into()
}

impl WebConfig {
    /// Checks `listen` and the token rule; the error names the key under `[web]`.
    fn check(&mut self) -> Result<(), (String, String)> {
        let addr: std::net::SocketAddr = self.listen.parse().map_err(|_| {
            (
                "web.listen".to_string(),
                format!(
                    "'{}' is not an address and port (e.g. \"127.0.0.1:8470\", \"[::1]:8470\")",
                    self.listen
                ),
            )
        })?;
        if let Some(t) = &self.token {
            if t.chars().count() < 16 || t.chars().any(|c| c.is_whitespace() || c.is_control()) {
                return Err((
                    "web.token".into(),
                    "a token is at least 16 characters, without spaces".into(),
                ));
            }
        }
        if self.enabled && !addr.ip().is_loopback() && self.token.is_none() {
            return Err((
                "web.listen".into(),
                format!(
                    "{addr} is reachable from other machines: set web.token (every request must \
                     then carry it), or listen on 127.0.0.1"
                ),
            ));
        }
        self.addr = Some(addr);
        Ok(())
    }
}

fn default_output() -> PathBuf {
    PathBuf::from("runs")
}

fn default_timezone() -> String {
    "UTC".into()
}

/// One instrument as the file writes it (`[instruments.NAME]`); read into an
/// [`InstrumentConfig`], which holds only the combinations that mean something.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct InstrumentFile {
    /// `"sim"` or a serial device path.
    port: String,
    /// The serial line's parity (`"none"`, `"even"`, `"odd"`; serial ports only).
    #[serde(default)]
    parity: LineParity,
    /// The embedded simulator's settings (with `port = "sim"`).
    #[serde(default)]
    simulator: Option<SimulatorConfig>,
    /// Driver timeouts and retries.
    #[serde(default)]
    driver: DriverSettings,
    /// The pace of the axes the driver expects (default: the lab instrument's).
    #[serde(default)]
    profile: crate::instrument::profile::MotionProfile,
}

use crate::instrument::serial::LineParity;

/// Where an instrument is.
#[derive(Debug, Clone)]
pub enum Port {
    /// The embedded simulator (`port = "sim"`), with its settings.
    Sim(SimSettings),
    /// A serial device path (a real port, or a simulator's PTY link), and the line's parity.
    Serial {
        /// The device path.
        path: PathBuf,
        /// The parity bit.
        parity: LineParity,
    },
}

/// One instrument.
#[derive(Debug, Clone)]
pub struct InstrumentConfig {
    /// Where it is.
    pub port: Port,
    /// Driver timeouts and retries.
    pub driver: DriverSettings,
    /// The pace of the axes the driver expects (default: the lab instrument's).
    pub profile: crate::instrument::profile::MotionProfile,
}

impl InstrumentFile {
    /// The instrument, its settings checked; an error names the key below `[instruments.NAME]`.
    fn resolve(self) -> Result<InstrumentConfig, (String, String)> {
        let bad = |key: &str, message: &str| Err((key.to_string(), message.to_string()));
        let port = match (self.port.as_str(), self.simulator) {
            ("sim", _) if self.parity != LineParity::None => {
                return bad(
                    "parity",
                    "only for a serial port (the embedded simulator has no line)",
                )
            }
            ("sim", sim) => Port::Sim(
                crate::embedded_sim::resolve(&sim.unwrap_or_default())
                    .map_err(|e| (e.key, e.message))?,
            ),
            (_, Some(_)) => return bad("simulator", "only allowed with port = \"sim\""),
            ("", None) => return bad("port", "empty"),
            (path, None) => Port::Serial {
                path: PathBuf::from(path),
                parity: self.parity,
            },
        };
        self.driver
            .validate()
            .map_err(|e| (format!("driver.{}", e.key), e.message))?;
        self.profile
            .validate()
            .map_err(|e| (format!("profile.{}", e.key), e.message))?;
        Ok(InstrumentConfig {
            port,
            driver: self.driver,
            profile: self.profile,
        })
    }
}

impl InstrumentConfig {
    /// Whether this is the embedded simulator.
    pub fn is_sim(&self) -> bool {
        matches!(self.port, Port::Sim(_))
    }
}

/// One measurement campaign as the file writes it (`[[campaign]]`); resolved into a
/// [`Campaign`].
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignFile {
    name: String,
    #[serde(default)]
    instrument: Option<String>,
    sample: String,
    #[serde(default)]
    plan: Option<PathBuf>,
    #[serde(default)]
    planner: Option<PlannerConfig>,
    #[serde(default)]
    schedule: Option<String>,
    #[serde(default)]
    catch_up: bool,
    #[serde(default)]
    output: Option<PathBuf>,
    #[serde(default)]
    completion: CompletionConfig,
    #[serde(default)]
    readings: Option<ReadingsConfig>,
}

/// Where a campaign's plan comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanSource {
    /// A plan file (`plan = "…"`, absolute), measured as written.
    File(PathBuf),
    /// The planner, when a run starts (`[campaign.planner]`; the plan is saved in the run
    /// directory).
    Planner(PlannerConfig),
}

impl PlanSource {
    /// The planner's settings, if the plan is made by it.
    pub fn planner(&self) -> Option<&PlannerConfig> {
        match self {
            PlanSource::Planner(p) => Some(p),
            PlanSource::File(_) => None,
        }
    }
}

/// One measurement campaign, resolved.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// Name (a directory under `output`).
    pub name: String,
    /// Instrument key (a key of [`Config::instruments`]; the only one when the file names
    /// none).
    pub instrument: String,
    /// The physical sample's name.
    pub sample: String,
    /// Where the plan comes from.
    pub plan: PlanSource,
    /// When the daemon runs it (cron pattern in the config's time zone), parsed.
    pub schedule: Option<crate::schedule::Schedule>,
    /// Whether the daemon runs a time missed while it was down once on start.
    pub catch_up: bool,
    /// Where this campaign's run directories go (absolute), instead of the config's
    /// `output`.
    pub output: Option<PathBuf>,
    /// Completion settings.
    pub completion: CompletionConfig,
    /// Readings of other instruments fused into the completion (`[campaign.readings]`), each
    /// checked; `None` without that table (a run then takes a `readings.txt` put next to its
    /// journal by hand).
    pub readings: Option<Vec<crate::readings::Reading>>,
}

/// `[campaign.readings]`: `rl30m = { value = 312, u = 0.05 }` (mcd·m⁻²·lx⁻¹, relative
/// standard uncertainty), `qd = { … }`, and any geometry as `[[campaign.readings.point]]`
/// `ti, phr, tr, q` (sr⁻¹), `u`, optional `aperture = [entrance, observation]` (half-widths,
/// degrees).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReadingsConfig {
    /// RL 30 m.
    #[serde(default)]
    pub rl30m: Option<ValueU>,
    /// Qd.
    #[serde(default)]
    pub qd: Option<ValueU>,
    /// q at other geometries.
    #[serde(default)]
    pub point: Vec<PointReading>,
}

/// A value and its relative standard uncertainty.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ValueU {
    /// The value (mcd·m⁻²·lx⁻¹).
    pub value: f64,
    /// Relative standard uncertainty (0.05 = 5 %).
    pub u: f64,
}

/// q read at one geometry.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PointReading {
    /// θi (degrees).
    pub ti: f64,
    /// φr (degrees).
    pub phr: f64,
    /// θr (degrees).
    pub tr: f64,
    /// q (sr⁻¹).
    pub q: f64,
    /// Relative standard uncertainty.
    pub u: f64,
    /// Entrance and observation half-widths (degrees).
    #[serde(default)]
    pub aperture: Option<[f64; 2]>,
}

impl ReadingsConfig {
    /// The readings, each checked; errors name `key` and the reading's own key.
    pub fn readings(&self, key: &str) -> Result<Vec<crate::readings::Reading>, ConfigError> {
        use crate::readings::{Aperture, Reading};
        let mut out = Vec::new();
        let mut push = |r: Reading, k: String| {
            r.check(&k)
                .map(|r| out.push(r))
                .map_err(|e| ConfigError::new(Path::new(""), Some(e.origin), e.message))
        };
        if let Some(v) = self.rl30m {
            push(Reading::rl30m(v.value, v.u), format!("{key}.rl30m"))?;
        }
        if let Some(v) = self.qd {
            push(Reading::qd(v.value, v.u), format!("{key}.qd"))?;
        }
        for (n, p) in self.point.iter().enumerate() {
            let aperture = p.aperture.map(|[entrance, observation]| Aperture {
                entrance,
                observation,
            });
            push(
                Reading::point(p.ti, p.phr, p.tr, p.q, p.u, aperture),
                format!("{key}.point[{n}]"),
            )?;
        }
        Ok(out)
    }
}

/// A plan made by the planner (`gonio plan`'s options).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// `paper` or `adaptive` (default).
    #[serde(default)]
    pub strategy: crate::plan::Strategy,
    /// At most this many points.
    #[serde(default)]
    pub budget: Option<usize>,
    /// At most this much instrument time (hours).
    #[serde(default)]
    pub hours: Option<f64>,
    /// θi max, θr max, min retro angle (degrees).
    #[serde(default = "default_limits")]
    pub limits: [f64; 3],
    /// Integration time per point (s), for the hour budget.
    #[serde(default = "default_integration")]
    pub integration: f64,
    /// `strategy = "active"` only: stop once these relative standard uncertainties are met
    /// (`target = { rl30m = 0.05, retro = 0.05 }`); without it the run spends its hours.
    #[serde(default)]
    pub target: Option<crate::active::Targets>,
}

fn default_limits() -> [f64; 3] {
    let l = crate::instrument::protocol::Limits::LAB;
    [l.ti_max, l.tr_max, l.retro_min]
}

fn default_integration() -> f64 {
    1.0
}

impl PlannerConfig {
    /// The plan request these settings make.
    pub fn request(&self) -> crate::plan::Request {
        crate::plan::Request {
            strategy: self.strategy,
            budget: self.budget,
            hours: self.hours,
            limits: self.limits(),
            integration: self.integration,
        }
    }

    /// The instrument limits the plan respects.
    pub fn limits(&self) -> crate::instrument::protocol::Limits {
        crate::instrument::protocol::Limits {
            ti_max: self.limits[0],
            tr_max: self.limits[1],
            retro_min: self.limits[2],
        }
    }

    /// Makes the plan (ordered, timed with the instrument's `profile`).
    pub fn make(
        &self,
        profile: &MotionProfile,
    ) -> Result<Vec<crate::raw::PlanPoint>, crate::plan::RequestError> {
        self.request().make(profile)
    }
}

/// Completion after acquisition.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CompletionConfig {
    /// The completion method (`hemisphere`, `smoothed`, `paper`).
    pub method: crate::complete::Method,
    /// The output grid (`default`, `measured`, `adaptive`, or a step in degrees).
    pub grid: crate::complete::GridSpec,
    /// Also write the Zemax/Radiant BSDF in its own specular-centred coordinates
    /// (`table-zemax.bsdf`).
    pub zemax: bool,
    /// Also write the Radiance XML BSDF, an isotropic tensor tree (`table-radiance.xml`).
    pub radiance: bool,
}

impl Default for CompletionConfig {
    fn default() -> Self {
        CompletionConfig {
            method: crate::complete::Method::Hemisphere,
            grid: crate::complete::GridSpec::Default,
            zemax: false,
            radiance: false,
        }
    }
}

/// Removes `.` and `name/..` pairs lexically, so that messages show plain paths.
fn normalize(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir if out.file_name().is_some() => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// A name that cannot be used as one path component inside the output directory.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "'{name}' must be 1–100 characters of letters, digits, '-', '_' or '.', not starting with \
     '.' (it names a directory inside the output directory)"
)]
pub struct NameError {
    /// The name as written.
    pub name: String,
}

/// Whether `name` can be used as one path component inside the output directory.
pub fn check_name(name: &str) -> Result<(), NameError> {
    let ok = !name.is_empty()
        && name.len() <= 100
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(NameError {
            name: name.to_string(),
        })
    }
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::new(path, None, format!("cannot read: {e}")))?;
        Config::parse(crate::raw::strip_bom(&text), path)
    }

    /// Parses and validates config text; `path` locates relative paths and names errors.
    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let at = |key: String, message: String| ConfigError::new(path, Some(key), message);
        // The path to the offending key comes first (`campaign[0].completion.method: …`), then
        // the TOML parser's own message with the line and the value.
        let file: ConfigFile = serde_path_to_error::deserialize(toml::Deserializer::new(text))
            .map_err(|e| {
                let at = e.path().to_string();
                let inner = e.into_inner().to_string();
                let inner = inner.trim_end();
                let key = (at != "." && !at.is_empty()).then_some(at);
                ConfigError::new(path, key, inner)
            })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let base = if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base
        };
        let base = std::fs::canonicalize(&base).unwrap_or(base);
        let tz = crate::schedule::time_zone(&file.timezone)
            .map_err(|e| at("timezone".into(), e.to_string()))?;
        let mut web = file.web;
        web.check().map_err(|(k, m)| at(k, m))?;
        if file.instruments.is_empty() {
            return Err(at(
                "instruments".into(),
                "at least one instrument is needed".into(),
            ));
        }
        let mut instruments = BTreeMap::new();
        for (name, inst) in file.instruments {
            let key = format!("instruments.{name}");
            check_name(&name).map_err(|e| at(key.clone(), e.to_string()))?;
            let inst = inst
                .resolve()
                .map_err(|(k, message)| at(format!("{key}.{k}"), message))?;
            instruments.insert(name, inst);
        }
        let mut seen = std::collections::BTreeSet::new();
        let mut campaigns = Vec::with_capacity(file.campaigns.len());
        for (i, c) in file.campaigns.into_iter().enumerate() {
            let key = format!("campaign[{i}] ('{}')", c.name);
            check_name(&c.name).map_err(|e| at(format!("{key}.name"), e.to_string()))?;
            check_name(&c.sample).map_err(|e| at(format!("{key}.sample"), e.to_string()))?;
            let readings = match &c.readings {
                Some(r) => Some(
                    r.readings(&format!("{key}.readings"))
                        .map_err(|e| at(e.key.clone().unwrap_or_default(), e.message.clone()))?,
                ),
                None => None,
            };
            if !seen.insert(c.name.clone()) {
                return Err(at(
                    format!("{key}.name"),
                    format!("two campaigns are named '{}'", c.name),
                ));
            }
            let instrument = match c.instrument {
                Some(name) if !instruments.contains_key(&name) => {
                    return Err(at(
                        format!("{key}.instrument"),
                        format!("'{name}' is not defined in [instruments]"),
                    ))
                }
                Some(name) => name,
                None if instruments.len() == 1 => {
                    instruments.keys().next().expect("one instrument").clone()
                }
                None => {
                    return Err(at(
                        format!("{key}.instrument"),
                        "required when there are several instruments".into(),
                    ))
                }
            };
            let plan = match (c.plan, c.planner) {
                (Some(plan), None) => {
                    let plan = base.join(plan);
                    if !plan.is_file() {
                        return Err(at(
                            format!("{key}.plan"),
                            format!("no such file {}", plan.display()),
                        ));
                    }
                    PlanSource::File(plan)
                }
                (None, Some(planner)) => {
                    planner
                        .request()
                        .check(&instruments[&instrument].profile)
                        .map_err(|e| at(format!("{key}.planner"), e.to_string()))?;
                    if let Some(t) = &planner.target {
                        if planner.strategy != crate::plan::Strategy::Active {
                            return Err(at(
                                format!("{key}.planner.target"),
                                "only with strategy = \"active\"".into(),
                            ));
                        }
                        if let Some((name, v)) = t.invalid() {
                            return Err(at(
                                format!("{key}.planner.target.{name}"),
                                format!(
                                    "a relative uncertainty in (0, 1], e.g. 0.05 for 5 %, got {v}"
                                ),
                            ));
                        }
                    }
                    PlanSource::Planner(planner)
                }
                (Some(_), Some(_)) => {
                    return Err(at(
                        key,
                        "give either plan (a file) or [campaign.planner], not both".into(),
                    ))
                }
                (None, None) => {
                    return Err(at(
                        format!("{key}.plan"),
                        "missing (a plan file, or a [campaign.planner] table)".into(),
                    ))
                }
            };
            let schedule = match &c.schedule {
                None => None,
                Some(pattern) => {
                    let s = crate::schedule::Schedule::parse(pattern, tz.clone())
                        .map_err(|e| at(format!("{key}.schedule"), e.to_string()))?;
                    if s.next_within_horizon(jiff::Timestamp::now()).is_none() {
                        return Err(at(
                            format!("{key}.schedule"),
                            format!(
                                "'{pattern}' has no fire time in the next {} years (a date no \
                                 month has?): the daemon would never run this campaign",
                                crate::schedule::HORIZON_DAYS / 366
                            ),
                        ));
                    }
                    Some(s)
                }
            };
            campaigns.push(Campaign {
                name: c.name,
                instrument,
                sample: c.sample,
                plan,
                schedule,
                catch_up: c.catch_up,
                output: c.output.map(|out| normalize(&base.join(out))),
                completion: c.completion,
                readings,
            });
        }
        Ok(Config {
            output: normalize(&base.join(&file.output)),
            instruments,
            timezone: file.timezone,
            zone: tz,
            campaigns,
            web,
            source: path.to_path_buf(),
        })
    }

    /// The campaign named `name`, or the only one.
    pub fn campaign(&self, name: Option<&str>) -> Result<&Campaign, ConfigError> {
        let err = |message: String| ConfigError::new(&self.source, None, message);
        let names = || {
            self.campaigns
                .iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        match name {
            Some(n) => self
                .campaigns
                .iter()
                .find(|c| c.name == n)
                .ok_or_else(|| err(format!("no campaign named '{n}' (have: {})", names()))),
            None => match &self.campaigns[..] {
                [only] => Ok(only),
                [] => Err(err("no [[campaign]] defined".into())),
                _ => Err(err(format!(
                    "several campaigns; choose one with --campaign ({})",
                    names()
                ))),
            },
        }
    }

    /// The directory holding a campaign's runs: `<output>/<name>`, with the campaign's own
    /// `output` if it has one.
    pub fn campaign_dir(&self, c: &Campaign) -> PathBuf {
        c.output.as_ref().unwrap_or(&self.output).join(&c.name)
    }

    /// Checks that the output directories can be written (created if missing): of campaign
    /// `only`, or of every campaign. Errors name the config file and the key, before any run
    /// directory is made.
    pub fn check_outputs(&self, only: Option<&str>) -> Result<(), ConfigError> {
        let writable = |dir: &Path| {
            std::fs::create_dir_all(dir).and_then(|_| tempfile::tempfile_in(dir).map(drop))
        };
        let at = |key: String, dir: &Path, e: std::io::Error| {
            ConfigError::new(
                &self.source,
                Some(key),
                format!("cannot write in {}: {e}", dir.display()),
            )
        };
        let chosen = |c: &Campaign| only.is_none_or(|n| n == c.name);
        if self
            .campaigns
            .iter()
            .any(|c| chosen(c) && c.output.is_none())
        {
            writable(&self.output).map_err(|e| at("output".into(), &self.output, e))?;
        }
        for (i, c) in self.campaigns.iter().enumerate() {
            if let Some(out) = c.output.as_ref().filter(|_| chosen(c)) {
                writable(out)
                    .map_err(|e| at(format!("campaign[{i}] ('{}').output", c.name), out, e))?;
            }
            // The campaign's own directory below it, named after the campaign.
            let dir = self.campaign_dir(c);
            let problem = if !chosen(c) {
                None
            } else if dir.exists() && !dir.is_dir() {
                Some(format!(
                    "the campaign's run directory {} is a file, not a directory",
                    dir.display()
                ))
            } else if !dir.exists() && dir.is_symlink() {
                // `create_dir_all` says only "File exists" of a link that leads nowhere.
                let to = std::fs::read_link(&dir)
                    .map(|t| t.display().to_string())
                    .unwrap_or_default();
                Some(format!(
                    "the campaign's run directory {} is a symbolic link to {to}, which does not \
                     exist or loops: create the directory it names, or remove the link",
                    dir.display()
                ))
            } else {
                None
            };
            if let Some(why) = problem {
                return Err(ConfigError::new(
                    &self.source,
                    Some(format!("campaign[{i}] ('{}').name", c.name)),
                    why,
                ));
            }
        }
        Ok(())
    }

    /// The time zone of the schedules.
    pub fn time_zone(&self) -> jiff::tz::TimeZone {
        self.zone.clone()
    }

    /// The instrument a campaign runs on.
    pub fn instrument_of<'a>(&'a self, c: &'a Campaign) -> (&'a str, &'a InstrumentConfig) {
        (&c.instrument, &self.instruments[&c.instrument])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, text: &str) -> PathBuf {
        std::fs::write(dir.join("plan.txt"), "# plan\n10 180 10\n").unwrap();
        let p = dir.join("c.toml");
        std::fs::write(&p, text).unwrap();
        p
    }

    const GOOD: &str = r#"
[instruments.sim]
port = "sim"
[[campaign]]
name = "a"
sample = "s1"
plan = "plan.txt"
"#;

    #[test]
    fn loads_and_resolves_paths() {
        let d = tempfile::tempdir().unwrap();
        let c = Config::load(&write(d.path(), GOOD)).unwrap();
        assert_eq!(
            c.output,
            std::fs::canonicalize(d.path()).unwrap().join("runs")
        );
        let camp = c.campaign(None).unwrap();
        assert_eq!(
            camp.plan,
            PlanSource::File(std::fs::canonicalize(d.path()).unwrap().join("plan.txt"))
        );
        assert_eq!(c.instrument_of(camp).0, "sim");
    }

    #[test]
    fn errors_name_the_key() {
        let d = tempfile::tempdir().unwrap();
        let cases = [
            (
                GOOD.replace("name = \"a\"", "name = \"a\"\ncolour = 1"),
                "colour",
            ),
            (GOOD.replace("name = \"a\"", "name = \"../x\""), "name"),
            (
                GOOD.replace("sample = \"s1\"", "sample = \"a/b\""),
                "sample",
            ),
            (GOOD.replace("plan.txt", "nope.txt"), "plan"),
            (GOOD.replace("plan = \"plan.txt\"", ""), "plan: missing"),
            (
                format!("{GOOD}[campaign.planner]\nstrategy = \"adaptive\"\n"),
                "not both",
            ),
            (
                GOOD.replace(
                    "plan = \"plan.txt\"",
                    "[campaign.planner]\nstrategy = \"spiral\"",
                ),
                "planner.strategy",
            ),
            (
                GOOD.replace(
                    "plan = \"plan.txt\"",
                    "[campaign.planner]\nbudget = 10\nhours = 1.0",
                ),
                "planner: budget and hours",
            ),
            (
                GOOD.replace(
                    "plan = \"plan.txt\"",
                    "plan = \"plan.txt\"\nschedule = \"61 * * * *\"",
                ),
                "schedule",
            ),
            (
                GOOD.replace(
                    "plan = \"plan.txt\"",
                    "plan = \"plan.txt\"\nschedule = \"0 0 30 2 *\"",
                ),
                "campaign[0] ('a').schedule: '0 0 30 2 *' has no fire time in the next 5 years",
            ),
            (
                GOOD.replace(
                    "plan = \"plan.txt\"",
                    "[campaign.planner]\nstrategy = \"adaptive\"\nintegration = 1e-320",
                ),
                "campaign[0] ('a').planner: integration: must be 0.01 to 10 s",
            ),
            (
                GOOD.replace(
                    "port = \"sim\"",
                    "port = \"sim\"\n[instruments.sim.simulator]\nfaults = \"drop=0.1,drop=0.2\"",
                ),
                "instruments.sim.simulator.faults: fault spec 'drop=0.1,drop=0.2': 'drop' is given twice",
            ),
            (
                GOOD.replace(
                    "port = \"sim\"",
                    "port = \"sim\"\n[instruments.sim.simulator]\nfaults = \"stall=0.1,stall-secs=1e-320\"",
                ),
                "simulator.faults: fault spec 'stall=0.1,stall-secs=1e-320': 'stall-secs' of 1e-320 s is below 0.001 s",
            ),
            (format!("timezone = \"Mars/Olympus\"\n{GOOD}"), "timezone"),
            (
                GOOD.replace(
                    "port = \"sim\"",
                    "port = \"sim\"\n[instruments.sim.simulator]\nsample = \"gravel\"",
                ),
                "simulator.sample",
            ),
            (
                GOOD.replace(
                    "port = \"sim\"",
                    "port = \"sim\"\n[instruments.sim.driver]\ntimeout_secs = -1",
                ),
                "timeout_secs",
            ),
            (
                format!(
                    "{GOOD}\n[[campaign]]\nname = \"a\"\nsample = \"s\"\nplan = \"plan.txt\"\n"
                ),
                "two campaigns",
            ),
            (
                GOOD.replace("[[campaign]]", "[[campaign]]\ninstrument = \"other\""),
                "instrument",
            ),
            (
                GOOD.replace(
                    "sample = \"s1\"",
                    "sample = \"s1\"\n[campaign.completion]\nmethod = \"magic\"",
                ),
                "method",
            ),
        ];
        for (text, key) in cases {
            let e = Config::load(&write(d.path(), &text))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("c.toml"), "{key}: {e}");
        }
    }
}
