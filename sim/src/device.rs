//! The simulated instrument's firmware: SCPI-style command handling, limits, noise,
//! exposure, motor timing and faults. Transport-free: it turns one received line into what
//! the instrument would send back and how long it would take (see `server` for the wire).
//! docs/protocol.md is the contract this implements.

use std::collections::VecDeque;
use std::time::Duration;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::faults::{FaultSpec, Faults, ReplyFate};
use crate::models::{retro_angle, Model};
use crate::motion::MotorModel;

/// Longest accepted line, terminator included (bytes).
pub const MAX_LINE: usize = 256;
/// Error queue capacity; the last slot becomes -350 on overflow.
pub const QUEUE_CAPACITY: usize = 16;
/// SCPI's "not a number", sent instead of a value that could not be measured.
pub const NAN_REPLY: &str = "9.91E37";

/// Geometric limits of the instrument.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest θi (degrees).
    pub ti_max: f64,
    /// Largest θr (degrees).
    pub tr_max: f64,
    /// Smallest angle between lighting and viewing directions (degrees).
    pub retro_min: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            ti_max: 85.0,
            tr_max: 89.0,
            retro_min: 2.5,
        }
    }
}

/// Everything that defines a simulated instrument.
#[derive(Debug, Clone)]
pub struct DeviceConfig {
    /// The sample's BRDF.
    pub model: Model,
    /// Multiplicative noise, relative standard deviation.
    pub noise: f64,
    /// Seed of noise and faults.
    pub seed: u64,
    /// Geometric limits.
    pub limits: Limits,
    /// Motor timing.
    pub motors: MotorModel,
    /// Faults to inject.
    pub faults: FaultSpec,
    /// Lowest detector signal q·t (sr⁻¹·s) before under-exposure.
    pub signal_min: f64,
    /// Highest detector signal q·t before over-exposure.
    pub signal_max: f64,
}

impl DeviceConfig {
    /// A device for `model` with the lab instrument's defaults: 2 % noise, no faults.
    pub fn new(model: Model) -> Self {
        DeviceConfig {
            model,
            noise: 0.02,
            seed: 1,
            limits: Limits::default(),
            motors: MotorModel::default(),
            faults: FaultSpec::none(),
            signal_min: 1e-4,
            signal_max: 100.0,
        }
    }
}

/// Integration time after power-on and `*RST`, seconds.
pub const DEFAULT_INTEGRATION: f64 = 1.0;
/// Where `*RST` parks the axes (θi, φr, θr): outside the retro cone.
pub const HOME: [f64; 3] = [0.0, 90.0, 45.0];

/// What the device does in answer to one line.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    /// Bytes to send back (one line with its LF), if any.
    pub reply: Option<Vec<u8>>,
    /// Instrument time the host waits before the reply (motion, settling, integration).
    pub busy: f64,
    /// Extra real-time delay before the reply (stall fault).
    pub stall: Duration,
    /// The link goes down after this line.
    pub disconnect: bool,
}

/// The instrument.
#[derive(Debug)]
pub struct Device {
    cfg: DeviceConfig,
    noise_rng: ChaCha8Rng,
    /// Fault generator (public for its counters).
    pub faults: Faults,
    clock: f64,
    busy_until: f64,
    pos: [f64; 3],
    homed: bool,
    integration: f64,
    errors: VecDeque<(i32, &'static str)>,
    measurements: u64,
    /// The last `MEAS:LUM?` reply as the device produced it (before any fault on the line),
    /// which `FETC?` repeats; gone at a reset.
    last_reading: Option<String>,
}

/// A parsed command.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cmd {
    Idn,
    Rst,
    Cls,
    Opc,
    Err,
    Time,
    Version,
    Limits,
    Angle,
    AngleQuery,
    Measure,
    Fetch,
    Integration,
    IntegrationQuery,
}

/// Headers in SCPI notation: upper case is the short form, the whole word the long form.
const COMMANDS: &[(&str, bool, Cmd)] = &[
    ("*IDN", true, Cmd::Idn),
    ("*RST", false, Cmd::Rst),
    ("*CLS", false, Cmd::Cls),
    ("*OPC", true, Cmd::Opc),
    ("SYSTem:ERRor", true, Cmd::Err),
    ("SYSTem:ERRor:NEXT", true, Cmd::Err),
    ("SYSTem:TIME", true, Cmd::Time),
    ("SYSTem:VERSion", true, Cmd::Version),
    ("GONIometer:LIMits", true, Cmd::Limits),
    ("GONIometer:ANGLe", false, Cmd::Angle),
    ("GONIometer:ANGLe", true, Cmd::AngleQuery),
    ("MEASure:LUMinance", true, Cmd::Measure),
    ("FETCh", true, Cmd::Fetch),
    ("FETCh:LUMinance", true, Cmd::Fetch),
    ("MEASure:INTegration", false, Cmd::Integration),
    ("MEASure:INTegration", true, Cmd::IntegrationQuery),
];

/// Does one received header keyword match a pattern keyword (short or long form)?
fn keyword_matches(got: &str, pattern: &str) -> bool {
    let short: String = pattern
        .chars()
        .filter(|c| !c.is_ascii_lowercase())
        .collect();
    got.eq_ignore_ascii_case(&short) || got.eq_ignore_ascii_case(pattern)
}

fn header_matches(got: &str, pattern: &str) -> bool {
    let got = got.strip_prefix(':').unwrap_or(got);
    let (g, p): (Vec<&str>, Vec<&str>) = (got.split(':').collect(), pattern.split(':').collect());
    g.len() == p.len() && g.iter().zip(&p).all(|(a, b)| keyword_matches(a, b))
}

fn nan3() -> String {
    format!("{NAN_REPLY},{NAN_REPLY},{NAN_REPLY}")
}

impl Device {
    /// A powered-on, homed instrument at the home position.
    pub fn new(cfg: DeviceConfig) -> Device {
        let faults = Faults::new(cfg.faults.clone(), cfg.seed);
        Device {
            noise_rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            faults,
            clock: 0.0,
            busy_until: 0.0,
            pos: HOME,
            homed: true,
            integration: DEFAULT_INTEGRATION,
            errors: VecDeque::new(),
            measurements: 0,
            last_reading: None,
            cfg,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &DeviceConfig {
        &self.cfg
    }

    /// Instrument time spent so far (s): motion, settling, integration, homing.
    pub fn instrument_time(&self) -> f64 {
        self.clock
    }

    /// Measurements taken so far.
    pub fn measurements(&self) -> u64 {
        self.measurements
    }

    fn push_error(&mut self, code: i32, msg: &'static str) {
        if self.errors.len() >= QUEUE_CAPACITY {
            *self.errors.back_mut().expect("capacity > 0") = (-350, "Queue overflow");
        } else {
            self.errors.push_back((code, msg));
        }
    }

    /// Records an input overrun (a line longer than [`MAX_LINE`]); called by the transport.
    pub fn input_overrun(&mut self) {
        self.push_error(-363, "Input buffer overrun");
    }

    /// Handles one line (without its terminator) and applies faults to the outcome.
    pub fn handle(&mut self, line: &[u8]) -> Response {
        let before = self.clock;
        let reply = self.execute(line);
        let busy = self.clock - before;
        let mut resp = Response {
            reply: None,
            busy,
            stall: Duration::ZERO,
            disconnect: false,
        };
        if let Some(text) = reply {
            let mut bytes = text.into_bytes();
            bytes.push(b'\n');
            match self.faults.reply() {
                ReplyFate::Deliver => resp.reply = Some(bytes),
                ReplyFate::Drop => {}
                ReplyFate::Garble => {
                    self.faults.garble(&mut bytes);
                    resp.reply = Some(bytes);
                }
                ReplyFate::Flip => {
                    self.faults.flip(&mut bytes);
                    resp.reply = Some(bytes);
                }
                ReplyFate::Stall => {
                    resp.stall = self.faults.spec.stall_time;
                    resp.reply = Some(bytes);
                }
            }
        }
        if self.faults.reset() {
            self.spontaneous_reset();
        }
        resp.disconnect = self.faults.disconnect();
        resp
    }

    /// A power glitch: the motors lose their position, volatile state is lost.
    pub fn spontaneous_reset(&mut self) {
        self.homed = false;
        self.errors.clear();
        self.integration = DEFAULT_INTEGRATION;
        self.busy_until = self.clock;
        self.last_reading = None;
    }

    /// Parses and runs one line; returns the reply text for queries that succeed.
    fn execute(&mut self, line: &[u8]) -> Option<String> {
        if line
            .iter()
            .any(|&b| !(b == b'\t' || (0x20..0x7f).contains(&b)))
        {
            self.push_error(-102, "Syntax error");
            return None;
        }
        let text = std::str::from_utf8(line)
            .expect("ASCII checked above")
            .trim();
        if text.is_empty() {
            return None;
        }
        let (head, args) = match text.split_once(|c: char| c.is_ascii_whitespace()) {
            Some((h, a)) => (h, a.trim()),
            None => (text, ""),
        };
        let (head, query) = match head.strip_suffix('?') {
            Some(h) => (h, true),
            None => (head, false),
        };
        let Some(&(_, _, cmd)) = COMMANDS
            .iter()
            .find(|(p, q, _)| *q == query && header_matches(head, p))
        else {
            self.push_error(-113, "Undefined header");
            return None;
        };
        let params: Vec<&str> = if args.is_empty() {
            Vec::new()
        } else {
            args.split(',').map(str::trim).collect()
        };
        let takes = match cmd {
            Cmd::Angle => 3,
            Cmd::Integration => 1,
            _ => 0,
        };
        if params.len() > takes {
            self.push_error(-108, "Parameter not allowed");
            return None;
        }
        if params.len() < takes || params.iter().any(|p| p.is_empty()) {
            self.push_error(-109, "Missing parameter");
            return None;
        }
        let mut nums = [0.0; 3];
        for (i, p) in params.iter().enumerate() {
            match p.parse::<f64>() {
                Ok(v) if v.is_finite() => nums[i] = v,
                _ => {
                    self.push_error(-104, "Data type error");
                    return None;
                }
            }
        }
        match cmd {
            Cmd::Idn => Some(format!(
                "GONIO-SIM,G3A-1,SN{:06},1.0.0",
                self.cfg.seed % 1_000_000
            )),
            Cmd::Rst => {
                self.home();
                None
            }
            Cmd::Cls => {
                self.errors.clear();
                None
            }
            Cmd::Opc => {
                self.clock = self.clock.max(self.busy_until);
                Some("1".into())
            }
            Cmd::Err => Some(match self.errors.pop_front() {
                Some((code, msg)) => format!("{code},\"{msg}\""),
                None => "0,\"No error\"".into(),
            }),
            Cmd::Time => Some(format!("{:.3}", self.clock)),
            Cmd::Version => Some("1999.0".into()),
            Cmd::Limits => {
                let l = self.cfg.limits;
                Some(format!("{},{},{}", l.ti_max, l.tr_max, l.retro_min))
            }
            Cmd::Angle => {
                self.start_move(nums);
                None
            }
            Cmd::AngleQuery => Some(if self.homed {
                format!("{:.3},{:.3},{:.3}", self.pos[0], self.pos[1], self.pos[2])
            } else {
                nan3()
            }),
            Cmd::Measure => {
                let r = self.measure();
                self.last_reading = Some(r.clone());
                Some(r)
            }
            Cmd::Fetch => match &self.last_reading {
                Some(r) => Some(r.clone()),
                None => {
                    self.push_error(-230, "Data corrupt or stale");
                    None
                }
            },
            Cmd::Integration => {
                if (0.01..=10.0).contains(&nums[0]) {
                    self.integration = nums[0];
                } else {
                    self.push_error(-222, "Data out of range");
                }
                None
            }
            Cmd::IntegrationQuery => Some(format!("{}", self.integration)),
        }
    }

    fn home(&mut self) {
        let start = self.clock.max(self.busy_until);
        let t = if self.homed {
            self.cfg.motors.move_time(self.pos, HOME)
        } else {
            self.cfg.motors.home
        };
        self.busy_until = start + t;
        self.pos = HOME;
        self.homed = true;
        self.integration = DEFAULT_INTEGRATION;
    }

    fn start_move(&mut self, to: [f64; 3]) {
        if !self.homed {
            self.push_error(110, "Axes not homed (device was reset; send *RST)");
            return;
        }
        let l = self.cfg.limits;
        let [ti, phr, tr] = to;
        if !(0.0..=l.ti_max).contains(&ti)
            || !(0.0..=180.0).contains(&phr)
            || !(0.0..=l.tr_max).contains(&tr)
        {
            self.push_error(-222, "Data out of range");
            return;
        }
        if retro_angle(ti, phr, tr) < l.retro_min {
            self.push_error(101, "Position inside the retroreflection cone");
            return;
        }
        let start = self.clock.max(self.busy_until);
        self.busy_until = start + self.cfg.motors.move_time(self.pos, to);
        self.pos = to;
    }

    fn measure(&mut self) -> String {
        if !self.homed {
            self.push_error(110, "Axes not homed (device was reset; send *RST)");
            return NAN_REPLY.into();
        }
        self.clock = self.clock.max(self.busy_until) + self.integration;
        self.busy_until = self.clock;
        self.measurements += 1;
        let [ti, phr, tr] = self.pos;
        let truth = self.cfg.model.q(ti, phr, tr);
        let z: f64 = StandardNormal.sample(&mut self.noise_rng);
        let signal = truth * self.integration;
        if self.faults.exposure() {
            // An injected failure: over-exposure if the signal is in the upper half of the
            // range (log scale), under-exposure otherwise.
            let mid = (self.cfg.signal_min * self.cfg.signal_max).sqrt();
            if signal > mid {
                self.push_error(201, "Over-exposure");
            } else {
                self.push_error(202, "Under-exposure");
            }
            return NAN_REPLY.into();
        }
        if signal > self.cfg.signal_max {
            self.push_error(201, "Over-exposure");
            return NAN_REPLY.into();
        }
        if signal < self.cfg.signal_min {
            self.push_error(202, "Under-exposure");
            return NAN_REPLY.into();
        }
        let q = truth * (1.0 + self.cfg.noise * z).max(0.0);
        format!("{q:.6E}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> Device {
        let mut c = DeviceConfig::new(Model::preset("asphalt").unwrap());
        c.noise = 0.0;
        Device::new(c)
    }

    fn ask(d: &mut Device, line: &str) -> Option<String> {
        d.handle(line.as_bytes())
            .reply
            .map(|b| String::from_utf8(b).unwrap().trim_end().to_string())
    }

    #[test]
    fn long_and_short_forms() {
        let mut d = dev();
        assert_eq!(ask(&mut d, "syst:err?").as_deref(), Some("0,\"No error\""));
        assert_eq!(
            ask(&mut d, ":SYSTem:ERRor:NEXT?").as_deref(),
            Some("0,\"No error\"")
        );
        assert_eq!(
            ask(&mut d, "GONIOMETER:LIMITS?").as_deref(),
            Some("85,89,2.5")
        );
        assert_eq!(ask(&mut d, "GONIOM:LIM?"), None);
        assert_eq!(
            ask(&mut d, "SYST:ERR?").as_deref(),
            Some("-113,\"Undefined header\"")
        );
    }

    #[test]
    fn measures_the_model_without_noise() {
        let mut d = dev();
        d.handle(b"GONI:ANGL 30,180,30");
        let q: f64 = ask(&mut d, "MEAS:LUM?").unwrap().parse().unwrap();
        let truth = d.config().model.q(30.0, 180.0, 30.0);
        assert!((q - truth).abs() <= 1e-6 * truth);
        assert_eq!(
            ask(&mut d, "GONI:ANGL?").as_deref(),
            Some("30.000,180.000,30.000")
        );
    }

    #[test]
    fn queue_overflows_into_350() {
        let mut d = dev();
        for _ in 0..QUEUE_CAPACITY + 5 {
            d.handle(b"BOGUS");
        }
        let mut seen = Vec::new();
        loop {
            let r = ask(&mut d, "SYST:ERR?").unwrap();
            if r.starts_with("0,") {
                break;
            }
            seen.push(r);
        }
        assert_eq!(seen.len(), QUEUE_CAPACITY);
        assert_eq!(seen.last().unwrap(), "-350,\"Queue overflow\"");
    }
}
