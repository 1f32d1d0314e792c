//! The instrument's SCPI-style protocol as the host speaks it (docs/protocol.md): commands,
//! reply parsing and the error codes, typed.
//!
//! Each query is a type implementing [`Query`]: its wire text and its reply type, parsed by its
//! own parser, so the driver cannot send one query and read its reply with another's parser;
//! the commands without reply are [`Command`]s.

use std::fmt;

/// Longest line either side may send, LF included.
pub const MAX_LINE: usize = 256;

/// SCPI's not-a-number: the instrument's reply for a value it could not produce.
pub const SCPI_NAN: f64 = 9.91e37;

/// SCPI's "Undefined header": also what a device without an optional query (`FETC?`) queues.
pub const UNDEFINED_HEADER: i32 = -113;

/// An entry of the instrument's error queue.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceError {
    /// SCPI (negative) or device-specific (positive) code.
    pub code: i32,
    /// The instrument's message.
    pub message: String,
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},\"{}\"", self.code, self.message)
    }
}

/// A reply line that is not what its query answers (line noise, another query's line, a
/// device off the protocol): what was expected, and the line as received.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("not {expected}: '{reply}'")]
pub struct ReplyError {
    /// What the query answers, e.g. "a number".
    pub expected: &'static str,
    /// The line received.
    pub reply: String,
}

fn bad(expected: &'static str, reply: &str) -> ReplyError {
    ReplyError {
        expected,
        reply: reply.to_string(),
    }
}

/// What an error code means to the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorClass {
    /// The position cannot be reached (limits, retro cone): skip the point.
    Unreachable,
    /// Over- or under-exposure: retry once, then record as failed.
    Exposure,
    /// The device reset and lost its position: re-home and repeat.
    NotHomed,
    /// The host sent something the device did not understand: a bug or line noise.
    Command,
    /// Errors were lost (queue overflow) or the input overran.
    Lost,
}

impl DeviceError {
    /// The class of this error.
    pub fn class(&self) -> ErrorClass {
        match self.code {
            -222 | 101 => ErrorClass::Unreachable,
            201 | 202 => ErrorClass::Exposure,
            110 => ErrorClass::NotHomed,
            -350 | -363 => ErrorClass::Lost,
            _ => ErrorClass::Command,
        }
    }
}

/// Parses a `SYST:ERR?` reply: `code,"message"`. `Ok(None)` for `0,"No error"`.
pub fn parse_error(reply: &str) -> Result<Option<DeviceError>, ReplyError> {
    let (code, msg) = reply
        .split_once(',')
        .ok_or_else(|| bad("an error-queue reply", reply))?;
    let code: i32 = code
        .trim()
        .parse()
        .map_err(|_| bad("an error-queue reply (its code)", reply))?;
    let msg = msg.trim();
    let message = msg
        .strip_prefix('"')
        .and_then(|m| m.strip_suffix('"'))
        .ok_or_else(|| bad("an error-queue reply (a quoted message)", reply))?;
    Ok((code != 0).then(|| DeviceError {
        code,
        message: message.to_string(),
    }))
}

/// Parses a number reply; `None` for SCPI's not-a-number.
pub fn parse_number(reply: &str) -> Result<Option<f64>, ReplyError> {
    let v: f64 = reply.trim().parse().map_err(|_| bad("a number", reply))?;
    if !v.is_finite() {
        return Err(bad("a finite number", reply));
    }
    Ok((v < SCPI_NAN * 0.99).then_some(v))
}

/// The instrument's identity from `*IDN?`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Identity {
    /// Maker.
    pub maker: String,
    /// Model.
    pub model: String,
    /// Serial number.
    pub serial: String,
    /// Firmware version.
    pub firmware: String,
}

impl fmt::Display for Identity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} s/n {} fw {}",
            self.maker, self.model, self.serial, self.firmware
        )
    }
}

/// Parses `*IDN?`: four comma-separated fields.
pub fn parse_identity(reply: &str) -> Result<Identity, ReplyError> {
    let f: Vec<&str> = reply.split(',').map(str::trim).collect();
    match f[..] {
        [maker, model, serial, firmware] if !maker.is_empty() => Ok(Identity {
            maker: maker.into(),
            model: model.into(),
            serial: serial.into(),
            firmware: firmware.into(),
        }),
        _ => Err(bad("an identity", reply)),
    }
}

pub use gonio_core::plan::Limits;

/// Parses `GONI:LIM?`.
pub fn parse_limits(reply: &str) -> Result<Limits, ReplyError> {
    let v: Vec<f64> = reply
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad("limits", reply))?;
    match v[..] {
        [ti_max, tr_max, retro_min] if v.iter().all(|x| x.is_finite()) => Ok(Limits {
            ti_max,
            tr_max,
            retro_min,
        }),
        _ => Err(bad("limits", reply)),
    }
}

/// Parses `GONI:ANGL?`: the commanded position, or `None` when the device is not homed
/// (it answers not-a-number).
pub fn parse_position(reply: &str) -> Result<Option<[f64; 3]>, ReplyError> {
    let v: Vec<Option<f64>> = reply
        .split(',')
        .map(parse_number)
        .collect::<Result<_, _>>()?;
    match v[..] {
        [Some(a), Some(b), Some(c)] => Ok(Some([a, b, c])),
        [_, _, _] => Ok(None),
        _ => Err(bad("a position", reply)),
    }
}

/// Decimals of the angles the host sends, as the device reports them (docs/protocol.md).
pub const ANGLE_DECIMALS: usize = 3;

/// An angle at the resolution the host sends it (0.001°).
pub fn round_angle(a: f64) -> f64 {
    let scale = 10f64.powi(ANGLE_DECIMALS as i32);
    (a * scale).round() / scale
}

/// The move command for a position, angles at [`ANGLE_DECIMALS`] decimals: the line length is
/// bounded whatever the plan says (`1e-308` is sent as `0.000`, not as 300 digits) and the
/// position the device reports back can be compared with what was sent.
pub fn move_command(ti: f64, phr: f64, tr: f64) -> String {
    let d = ANGLE_DECIMALS;
    format!("GONI:ANGL {ti:.d$},{phr:.d$},{tr:.d$}")
}

const LUMINANCE: &str = "a luminance (scientific notation)";

/// Parses a `MEAS:LUM?` reply: a number in scientific notation (the protocol's `%.6E`, any
/// case and precision), `None` for SCPI's not-a-number.
///
/// Stricter than [`parse_number`] on purpose: a stray line such as `*OPC?`'s `1` read in the
/// place of a measurement must not parse as q = 1.
pub fn parse_luminance(reply: &str) -> Result<Option<f64>, ReplyError> {
    let t = reply.trim();
    let (mantissa, exponent) = t
        .split_once(['E', 'e'])
        .ok_or_else(|| bad(LUMINANCE, reply))?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let m = mantissa.strip_prefix(['+', '-']).unwrap_or(mantissa);
    let mantissa_ok = match m.split_once('.') {
        Some((a, b)) => (digits(a) || a.is_empty()) && (digits(b) || b.is_empty()) && m.len() > 1,
        None => digits(m),
    };
    let e = exponent.strip_prefix(['+', '-']).unwrap_or(exponent);
    if !mantissa_ok || !digits(e) {
        return Err(bad(LUMINANCE, reply));
    }
    parse_number(t)
}

/// A query of the protocol (docs/protocol.md, "Commands"): the line sent, and what its one
/// reply line means.
pub trait Query {
    /// The line sent.
    const TEXT: &'static str;
    /// What a reply means.
    type Reply;
    /// Reads the reply line.
    fn parse(reply: &str) -> Result<Self::Reply, ReplyError>;
}

/// A reading as the line carried it and as a value: confirmations (`FETC?`) compare the text,
/// digit for digit.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// The reply, trimmed.
    pub text: String,
    /// q (sr⁻¹), `None` for SCPI's not-a-number (a failed exposure).
    pub value: Option<f64>,
}

fn reading(reply: &str) -> Result<Reading, ReplyError> {
    Ok(Reading {
        value: parse_luminance(reply)?,
        text: reply.trim().to_string(),
    })
}

macro_rules! query {
    ($(#[$doc:meta])* $name:ident, $text:literal, $reply:ty, $parse:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy)]
        pub struct $name;
        impl Query for $name {
            const TEXT: &'static str = $text;
            type Reply = $reply;
            fn parse(reply: &str) -> Result<$reply, ReplyError> {
                $parse(reply)
            }
        }
    };
}

query!(
    /// `*IDN?`: who the device is.
    Idn, "*IDN?", Identity, parse_identity
);
query!(
    /// `*OPC?`: `1` once all motion has finished.
    Opc, "*OPC?", (), |r: &str| {
        (r.trim() == "1")
            .then_some(())
            .ok_or_else(|| bad("*OPC?'s 1", r))
    }
);
query!(
    /// `SYST:ERR?`: the oldest queued error, `None` when the queue is empty.
    SystErr, "SYST:ERR?", Option<DeviceError>, parse_error
);
query!(
    /// `SYST:TIME?`: instrument time since power-on (s).
    SystTime, "SYST:TIME?", Option<f64>, parse_number
);
query!(
    /// `GONI:LIM?`: the reach.
    GoniLim, "GONI:LIM?", Limits, parse_limits
);
query!(
    /// `GONI:ANGL?`: the commanded position, `None` when not homed.
    GoniAngl, "GONI:ANGL?", Option<[f64; 3]>, parse_position
);
query!(
    /// `MEAS:INT?`: the integration time (s), positive.
    MeasInt, "MEAS:INT?", f64, |r: &str| match parse_number(r)? {
        Some(t) if t > 0.0 => Ok(t),
        _ => Err(bad("an integration time", r)),
    }
);
query!(
    /// `MEAS:LUM?`: expose and read q.
    MeasLum, "MEAS:LUM?", Reading, reading
);
query!(
    /// `FETC?`: the last reading again, without a new exposure.
    Fetch, "FETC?", Reading, reading
);

/// The commands without reply the host sends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// `*RST`: home the axes, integration time back to 1 s.
    Rst,
    /// `*CLS`: clear the error queue.
    Cls,
    /// `GONI:ANGL θi,φr,θr`: start a move ([`move_command`]).
    Move(f64, f64, f64),
}

impl Command {
    /// The line sent.
    pub fn line(&self) -> String {
        match *self {
            Command::Rst => "*RST".into(),
            Command::Cls => "*CLS".into(),
            Command::Move(ti, phr, tr) => move_command(ti, phr, tr),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_replies() {
        assert_eq!(parse_error("0,\"No error\"").unwrap(), None);
        let e = parse_error("101,\"Position inside the retroreflection cone\"")
            .unwrap()
            .unwrap();
        assert_eq!(e.class(), ErrorClass::Unreachable);
        assert!(parse_error("garbage").is_err());
        assert_eq!(parse_number("1.234500E-02").unwrap(), Some(0.012345));
        assert_eq!(parse_number("9.91E37").unwrap(), None);
        assert!(parse_number("x").is_err());
        assert_eq!(parse_luminance("1.234500E-02").unwrap(), Some(0.012345));
        assert_eq!(parse_luminance("5e-3").unwrap(), Some(0.005));
        assert_eq!(parse_luminance("9.91E37").unwrap(), None);
        for stray in [
            "1",
            "0.777",
            "E5",
            "1.2E",
            "1.2E+",
            ".E3",
            "1,2E3",
            "20.000,1.000,3.000",
        ] {
            assert!(parse_luminance(stray).is_err(), "{stray}");
        }
        assert_eq!(
            move_command(60.0, 1e-308, 10.0),
            "GONI:ANGL 60.000,0.000,10.000"
        );
        assert!(move_command(90.0, 180.0, 90.0).len() < MAX_LINE);
        assert_eq!(round_angle(12.34567), 12.346);
        assert_eq!(parse_limits("85,89,2.5").unwrap(), Limits::LAB);
        assert!(parse_limits("85,89").is_err());
        assert_eq!(parse_identity("A,B,C,D").unwrap().serial, "C");
        assert!(parse_identity("A,B,C").is_err());
        assert!(Limits::LAB.reachable(40.0, 0.0, 43.0));
        assert!(!Limits::LAB.reachable(40.0, 0.0, 41.0));
        assert!(!Limits::LAB.reachable(86.0, 90.0, 40.0));
    }
}
