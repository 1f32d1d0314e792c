//! Campaign configuration (TOML), validated before anything runs.
//!
//! ```toml
//! output = "runs"                 # run directories go below this (relative to the file)
//!
//! [instruments.sim]
//! port = "sim"                    # "sim": the embedded simulator on a PTY; else a device path
//! [instruments.sim.simulator]     # only with port = "sim"
//! sample = "asphalt"              # preset on the simulated sample holder
//! speed = "instant"               # or a factor on real time
//! [instruments.sim.driver]        # optional: timeouts, retries, reconnection
//!
//! [[campaign]]
//! name = "dry-run"
//! instrument = "sim"              # a key of [instruments]
//! sample = "asphalt-A1"           # the physical sample's name
//! plan = "dry-run-plan.txt"       # plan file (relative to this file)
//! [campaign.completion]           # optional
//! method = "hemisphere"           # or "paper"
//! grid = "default"                # "measured", "adaptive", or a step in degrees
//! ```
//!
//! Unknown keys are errors; messages name the file and the key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::instrument::driver::DriverSettings;

/// A configuration that cannot be used. The message names the file and the key.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ConfigError {
    /// The config file.
    pub path: PathBuf,
    /// What is wrong, naming the key.
    pub message: String,
}

/// The whole configuration file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Where run directories are created (absolute after loading).
    #[serde(default = "default_output")]
    pub output: PathBuf,
    /// Instruments by name.
    pub instruments: BTreeMap<String, InstrumentConfig>,
    /// Campaigns.
    #[serde(rename = "campaign", default)]
    pub campaigns: Vec<Campaign>,
    /// The file this was read from.
    #[serde(skip)]
    pub source: PathBuf,
}

fn default_output() -> PathBuf {
    PathBuf::from("runs")
}

/// One instrument.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstrumentConfig {
    /// `"sim"` or a serial device path.
    pub port: String,
    /// The embedded simulator's settings (with `port = "sim"`).
    #[serde(default)]
    pub simulator: Option<SimulatorConfig>,
    /// Driver timeouts and retries.
    #[serde(default)]
    pub driver: DriverSettings,
}

impl InstrumentConfig {
    /// Whether this is the embedded simulator.
    pub fn is_sim(&self) -> bool {
        self.port == "sim"
    }
}

/// Settings of the embedded simulator.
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

/// One measurement campaign.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Campaign {
    /// Name (a directory under `output`).
    pub name: String,
    /// Instrument key; may be omitted when there is only one.
    #[serde(default)]
    pub instrument: Option<String>,
    /// The physical sample's name.
    pub sample: String,
    /// Plan file (absolute after loading).
    pub plan: PathBuf,
    /// Completion settings.
    #[serde(default)]
    pub completion: CompletionConfig,
}

/// Completion after acquisition.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CompletionConfig {
    /// Method name.
    pub method: String,
    /// Grid name.
    pub grid: String,
}

impl Default for CompletionConfig {
    fn default() -> Self {
        CompletionConfig {
            method: "hemisphere".into(),
            grid: "default".into(),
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

/// Whether `name` can be used as one path component inside the output directory.
pub fn check_name(what: &str, name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 100
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{what} '{name}' must be 1–100 characters of letters, digits, '-', '_' or '.', not \
             starting with '.' (it names a directory inside the output directory)"
        ))
    }
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            path: path.to_path_buf(),
            message: format!("cannot read: {e}"),
        })?;
        Config::parse(&text, path)
    }

    /// Parses and validates config text; `path` locates relative paths and names errors.
    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let err = |message: String| ConfigError {
            path: path.to_path_buf(),
            message,
        };
        let mut cfg: Config =
            toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let base = if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base
        };
        let base = std::fs::canonicalize(&base).unwrap_or(base);
        cfg.source = path.to_path_buf();
        cfg.output = normalize(&base.join(&cfg.output));
        if cfg.instruments.is_empty() {
            return Err(err(
                "[instruments]: at least one instrument is needed".into()
            ));
        }
        for (name, inst) in &cfg.instruments {
            let key = format!("instruments.{name}");
            check_name(&key, name).map_err(&err)?;
            inst.driver
                .validate()
                .map_err(|m| err(format!("{key}.driver: {m}")))?;
            match (&inst.simulator, inst.is_sim()) {
                (Some(_), false) => {
                    return Err(err(format!(
                        "{key}.simulator: only allowed with port = \"sim\""
                    )))
                }
                (sim, true) => {
                    let sim = sim.clone().unwrap_or_default();
                    if gonio_sim::models::Model::preset(&sim.sample).is_none() {
                        return Err(err(format!(
                            "{key}.simulator.sample: unknown preset '{}' (one of {})",
                            sim.sample,
                            gonio_sim::models::Model::PRESETS.join(", ")
                        )));
                    }
                    sim.speed
                        .parse::<gonio_sim::server::Speed>()
                        .map_err(|m| err(format!("{key}.simulator.speed: {m}")))?;
                    if !(sim.noise.is_finite() && sim.noise >= 0.0 && sim.noise < 1.0) {
                        return Err(err(format!("{key}.simulator.noise: must be in [0, 1)")));
                    }
                    gonio_sim::faults::FaultSpec::parse(&sim.faults)
                        .map_err(|e| err(format!("{key}.simulator.faults: {e}")))?;
                }
                (None, false) => {
                    if inst.port.is_empty() {
                        return Err(err(format!("{key}.port: empty")));
                    }
                }
            }
        }
        let mut seen = std::collections::BTreeSet::new();
        let only = (cfg.instruments.len() == 1)
            .then(|| cfg.instruments.keys().next().cloned())
            .flatten();
        for (i, c) in cfg.campaigns.iter_mut().enumerate() {
            let key = format!("campaign[{i}] ('{}')", c.name);
            check_name(&format!("{key}.name"), &c.name).map_err(&err)?;
            check_name(&format!("{key}.sample"), &c.sample).map_err(&err)?;
            if !seen.insert(c.name.clone()) {
                return Err(err(format!(
                    "{key}.name: two campaigns are named '{}'",
                    c.name
                )));
            }
            match &c.instrument {
                Some(name) if !cfg.instruments.contains_key(name) => {
                    return Err(err(format!(
                        "{key}.instrument: '{name}' is not defined in [instruments]"
                    )))
                }
                Some(_) => {}
                None => match &only {
                    Some(name) => c.instrument = Some(name.clone()),
                    None => {
                        return Err(err(format!(
                            "{key}.instrument: required when there are several instruments"
                        )))
                    }
                },
            }
            c.plan = base.join(&c.plan);
            if !c.plan.is_file() {
                return Err(err(format!(
                    "{key}.plan: no such file {}",
                    c.plan.display()
                )));
            }
            crate::commands::parse_method(&c.completion.method)
                .map_err(|m| err(format!("{key}.completion.method: {m}")))?;
            crate::commands::parse_grid(&c.completion.grid)
                .map_err(|m| err(format!("{key}.completion.grid: {m}")))?;
        }
        Ok(cfg)
    }

    /// The campaign named `name`, or the only one.
    pub fn campaign(&self, name: Option<&str>) -> Result<&Campaign, ConfigError> {
        let err = |message: String| ConfigError {
            path: self.source.clone(),
            message,
        };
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

    /// The instrument a campaign runs on.
    pub fn instrument_of<'a>(&'a self, c: &'a Campaign) -> (&'a str, &'a InstrumentConfig) {
        let name = c.instrument.as_deref().expect("filled in by validation");
        (name, &self.instruments[name])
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
            std::fs::canonicalize(d.path()).unwrap().join("plan.txt")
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
