//! Readings of other instruments taken in as measured values of the surface (issue 30): a
//! portable retroreflectometer's RL at the 30 m geometry (EN 1436, ASTM E1710), Qd under
//! diffuse illumination, or q at any geometry, each with its relative standard uncertainty
//! and, optionally, the aperture the instrument averages over.
//!
//! This module holds the type, its parsing (`rl30m=312±5%`, the same syntax in a readings
//! file, one per line) and its checks; the fusion into the completion is
//! [`crate::complete::hemisphere::fusion`].
//!
//! Units: RL and Qd in mcd·m⁻²·lx⁻¹ (as the instruments read them), a point's q in sr⁻¹
//! (= cd·m⁻²·lx⁻¹, the table's unit); u is relative (a fraction; `5%` in the text forms). RL
//! relates to q by RL = 1000·q·cos θi at θi = 88.76° (about 21.6 × q).

use crate::angles::{RL30_PHR, RL30_TI, RL30_TR};

/// What a reading measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// RL at the 30 m geometry (mcd·m⁻²·lx⁻¹).
    Rl30m,
    /// Qd: diffuse illumination, observer at θr = 87.71° (mcd·m⁻²·lx⁻¹).
    Qd,
    /// q at one geometry (sr⁻¹).
    Point,
}

/// The half-widths (degrees) of the cones of entrance (lighting) and observation directions an
/// instrument averages over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aperture {
    /// Entrance half-width (degrees).
    pub entrance: f64,
    /// Observation half-width (degrees).
    pub observation: f64,
}

impl Aperture {
    /// The 30 m geometry's apertures: EN 1436 and ASTM E1710 allow angular apertures of
    /// 0.33° for both the source and the receiver (as we read the standards), i.e. half-widths
    /// of 0.165°.
    pub const RL30: Aperture = Aperture {
        entrance: 0.165,
        observation: 0.165,
    };
}

/// One reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// What it measures.
    pub kind: Kind,
    /// The geometry (degrees): RL's and Qd's observer are fixed, a point's its own. For Qd θi
    /// and φr are meaningless (the illumination is the whole sky) and held at 0.
    pub ti: f64,
    /// φr (degrees).
    pub phr: f64,
    /// θr (degrees).
    pub tr: f64,
    /// The value in the reading's unit ([`Reading::unit`]).
    pub value: f64,
    /// Relative standard uncertainty (k = 1).
    pub u: f64,
    /// The aperture averaged over (none: the exact direction).
    pub aperture: Option<Aperture>,
}

/// A reading refused, with where it came from and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}: {message}")]
pub struct ReadingError {
    /// The file and line, the config key, or `--reading`.
    pub origin: String,
    /// What is wrong, the expected range and unit named.
    pub message: String,
}

impl Reading {
    /// The unit of [`Reading::value`].
    pub fn unit(&self) -> &'static str {
        match self.kind {
            Kind::Rl30m | Kind::Qd => "mcd·m⁻²·lx⁻¹",
            Kind::Point => "sr⁻¹",
        }
    }

    /// A short name: `RL 30 m`, `Qd`, `q(θi, φr, θr)`.
    pub fn name(&self) -> String {
        match self.kind {
            Kind::Rl30m => "RL 30 m".into(),
            Kind::Qd => "Qd".into(),
            Kind::Point => format!("q({}, {}, {})", self.ti, self.phr, self.tr),
        }
    }

    /// An RL 30 m reading (mcd·m⁻²·lx⁻¹, relative u), with the standard's aperture.
    pub fn rl30m(value: f64, u: f64) -> Reading {
        Reading {
            kind: Kind::Rl30m,
            ti: RL30_TI,
            phr: RL30_PHR,
            tr: RL30_TR,
            value,
            u,
            aperture: Some(Aperture::RL30),
        }
    }

    /// A Qd reading (mcd·m⁻²·lx⁻¹, relative u).
    pub fn qd(value: f64, u: f64) -> Reading {
        Reading {
            kind: Kind::Qd,
            ti: 0.0,
            phr: 0.0,
            tr: RL30_TR,
            value,
            u,
            aperture: None,
        }
    }

    /// A reading of q (sr⁻¹) at one geometry.
    pub fn point(ti: f64, phr: f64, tr: f64, q: f64, u: f64, aperture: Option<Aperture>) -> Self {
        Reading {
            kind: Kind::Point,
            ti,
            phr,
            tr,
            value: q,
            u,
            aperture,
        }
    }

    /// The value as q (sr⁻¹) at the geometry: RL / (1000 cos θi); Qd is an integral and has
    /// no single q (its value / 1000, the mean q it stands for, see `road::qd`).
    pub fn q(&self) -> f64 {
        match self.kind {
            Kind::Rl30m => self.value / (1e3 * self.ti.to_radians().cos()),
            Kind::Qd => self.value / 1e3,
            Kind::Point => self.value,
        }
    }

    /// Checks the reading like any input: a finite positive value in a plausible range for its
    /// unit, u a fraction in (0, 0.5], angles in range, apertures of at most 2°.
    pub fn check(self, origin: &str) -> Result<Reading, ReadingError> {
        let err = |message: String| ReadingError {
            origin: origin.to_string(),
            message,
        };
        let (lo, hi) = match self.kind {
            // RL of markings: tens to a few thousand mcd; Qd of road surfaces and markings:
            // tens to a few hundred. The bounds only catch unit slips (cd for mcd, ×1000).
            Kind::Rl30m => (1.0, 1e5),
            Kind::Qd => (0.1, 1e4),
            Kind::Point => (1e-9, 1e4),
        };
        if !(self.value.is_finite() && self.value >= lo && self.value <= hi) {
            return Err(err(format!(
                "{} = {} is out of range: expected {lo} to {hi} {} ",
                self.name(),
                self.value,
                self.unit()
            )
            .trim_end()
            .to_string()));
        }
        if !(self.u.is_finite() && self.u > 0.0 && self.u <= 0.5) {
            return Err(err(format!(
                "the uncertainty of {} is {}: expected a relative standard uncertainty above 0 \
                 and at most 50 % (0.5, or `±5%`)",
                self.name(),
                self.u
            )));
        }
        let angle = |v: f64, what: &str, max: f64| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(err(format!("{what} = {v}: expected 0 to {max} degrees")))
            }
        };
        angle(self.ti, "ti (θi)", 90.0)?;
        angle(self.phr, "phr (φr)", 180.0)?;
        angle(self.tr, "tr (θr)", 90.0)?;
        if let Some(a) = self.aperture {
            angle(a.entrance, "the entrance aperture half-width", 2.0)?;
            angle(a.observation, "the observation aperture half-width", 2.0)?;
        }
        Ok(self)
    }

    /// The reading in the text form [`parse`] reads (`rl30m=312±5%`).
    pub fn to_text(&self) -> String {
        let u = format!("±{}%", 100.0 * self.u);
        match self.kind {
            Kind::Rl30m => format!("rl30m={}{u}", self.value),
            Kind::Qd => format!("qd={}{u}", self.value),
            Kind::Point => {
                let ap = self
                    .aperture
                    .map(|a| format!("@{},{}", a.entrance, a.observation))
                    .unwrap_or_default();
                format!(
                    "point={},{},{}:{}{u}{ap}",
                    self.ti, self.phr, self.tr, self.value
                )
            }
        }
    }
}

/// `VALUE±U%` (relative) or `VALUE±U` (absolute, in the value's unit), `+-` for `±`.
fn value_and_u(s: &str) -> Result<(f64, f64), String> {
    let s = s.trim().replace("+-", "±").replace("+/-", "±");
    let (v, u) = s.split_once('±').ok_or_else(|| {
        format!("'{s}' has no uncertainty: write VALUE±U% (relative) or VALUE±U (absolute)")
    })?;
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("'{}' is not a number", v.trim()))?;
    let u = u.trim();
    let rel = if let Some(p) = u.strip_suffix('%') {
        p.trim()
            .parse::<f64>()
            .map_err(|_| format!("'{u}' is not a percentage"))?
            / 100.0
    } else {
        u.parse::<f64>()
            .map_err(|_| format!("'{u}' is not a number"))?
            / v
    };
    Ok((v, rel))
}

/// Parses one reading: `rl30m=312±5%`, `qd=130±5%`, or `point=θi,φr,θr:q±u%` with an
/// optional `@entrance,observation` aperture (half-widths in degrees), e.g.
/// `point=88.76,0,88.95:14.4±5%@0.165,0.165`. `origin` names where it came from in errors.
pub fn parse(spec: &str, origin: &str) -> Result<Reading, ReadingError> {
    let err = |message: String| ReadingError {
        origin: origin.to_string(),
        message,
    };
    let (key, rest) = spec
        .split_once('=')
        .ok_or_else(|| err(format!("'{spec}': expected rl30m=…, qd=… or point=…")))?;
    let reading = match key.trim() {
        "rl30m" => {
            let (v, u) = value_and_u(rest).map_err(err)?;
            Reading::rl30m(v, u)
        }
        "qd" => {
            let (v, u) = value_and_u(rest).map_err(err)?;
            Reading::qd(v, u)
        }
        "point" => {
            let (angles, value) = rest.split_once(':').ok_or_else(|| {
                err(format!(
                    "'{rest}': expected θi,φr,θr:q±u% (degrees; q in sr⁻¹)"
                ))
            })?;
            let a: Vec<f64> = angles
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| err(format!("'{angles}': expected three angles θi,φr,θr")))?;
            if a.len() != 3 {
                return Err(err(format!("'{angles}': expected three angles θi,φr,θr")));
            }
            let (value, aperture) = match value.split_once('@') {
                Some((v, ap)) => {
                    let h: Vec<f64> = ap
                        .split(',')
                        .map(|v| v.trim().parse::<f64>())
                        .collect::<Result<_, _>>()
                        .map_err(|_| err(format!("aperture '{ap}': expected entrance,observation half-widths in degrees")))?;
                    if h.len() != 2 {
                        return Err(err(format!(
                            "aperture '{ap}': expected entrance,observation half-widths in degrees"
                        )));
                    }
                    (
                        v,
                        Some(Aperture {
                            entrance: h[0],
                            observation: h[1],
                        }),
                    )
                }
                None => (value, None),
            };
            let (v, u) = value_and_u(value).map_err(err)?;
            Reading::point(a[0], a[1], a[2], v, u, aperture)
        }
        other => {
            return Err(err(format!(
                "unknown reading '{other}' (one of: rl30m, qd, point)"
            )))
        }
    };
    reading.check(origin)
}

/// The name of the readings file next to a raw file.
pub const FILE_NAME: &str = "readings.txt";

/// Parses a readings file: one reading per line in [`parse`]'s syntax; `#` starts a comment,
/// blank lines are skipped. Errors name the file and line.
pub fn parse_file(text: &str, path: &std::path::Path) -> Result<Vec<Reading>, ReadingError> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        out.push(parse(line, &format!("{}:{}", path.display(), n + 1))?);
    }
    Ok(out)
}

/// The readings of a completion: a `readings.txt` next to the raw file (a run directory
/// records its readings there), then `flags` (`--reading`); each checked, errors naming the
/// file and line or `--reading`.
pub fn gather(raw: &std::path::Path, flags: &[String]) -> Result<Vec<Reading>, ReadingError> {
    let file = raw.with_file_name(FILE_NAME);
    let mut out = match std::fs::read_to_string(&file) {
        Ok(text) => parse_file(&text, &file)?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => {
            return Err(ReadingError {
                origin: file.display().to_string(),
                message: format!("cannot read: {e}"),
            })
        }
    };
    for f in flags {
        out.push(parse(f, "--reading")?);
    }
    Ok(out)
}

/// The readings as a file [`parse_file`] reads back.
pub fn to_file(readings: &[Reading]) -> String {
    let mut s = String::from(
        "# readings fused into the completion: rl30m and qd in mcd·m⁻²·lx⁻¹, \
         point q in sr⁻¹, ± relative standard uncertainty\n",
    );
    for r in readings {
        s.push_str(&r.to_text());
        s.push('\n');
    }
    s
}

/// The directions an instrument of aperture `a` averages over around (θi, φr, θr): the centre
/// and, for each of the lighting and viewing directions, four points at 0.7 of its half-width
/// (up, down, left, right on the sphere), every lighting offset with every viewing offset
/// (25 directions, equal weights: a uniform disk's mean to second order). φr offsets are
/// the angular offset over sin θ; a φr that would fall below 0 is reflected (isotropy).
pub fn aperture_points(ti: f64, phr: f64, tr: f64, a: Option<Aperture>) -> Vec<(f64, f64, f64)> {
    let Some(a) = a else {
        return vec![(ti, phr, tr)];
    };
    // Offsets (elevation, azimuth) in units of the half-width.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let offs = [(0.0, 0.0), (s, 0.0), (-s, 0.0), (0.0, s), (0.0, -s)];
    let mut out = Vec::with_capacity(25);
    for (ei, ai) in offs {
        for (er, ar) in offs {
            let t_i = (ti + ei * a.entrance).clamp(0.0, 90.0);
            let t_r = (tr + er * a.observation).clamp(0.0, 90.0);
            // Azimuths of the two directions move φr by their difference.
            let sin = |t: f64| t.to_radians().sin().max(1e-3);
            let dphi = ar * a.observation / sin(t_r) - ai * a.entrance / sin(t_i);
            let p = (phr + dphi).abs();
            let p = if p > 180.0 { 360.0 - p } else { p };
            out.push((t_i, p, t_r));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_forms_and_reads_them_back() {
        let r = parse("rl30m=312±5%", "--reading").unwrap();
        assert_eq!(r.kind, Kind::Rl30m);
        assert_eq!(r.value, 312.0);
        assert!((r.u - 0.05).abs() < 1e-12);
        assert!((r.q() - 312.0 / (1e3 * 88.76f64.to_radians().cos())).abs() < 1e-12);
        let a = parse("rl30m = 300 +- 15", "x").unwrap();
        assert!((a.u - 0.05).abs() < 1e-12);
        let p = parse("point=80,1,81:2.5±4%@0.2,0.3", "x").unwrap();
        assert_eq!((p.ti, p.phr, p.tr, p.value), (80.0, 1.0, 81.0, 2.5));
        assert_eq!(p.aperture.unwrap().observation, 0.3);
        for r in [r, a, p, parse("qd=130±5%", "x").unwrap()] {
            let back = parse(&r.to_text(), "x").unwrap();
            assert_eq!(back.kind, r.kind);
            assert!((back.value - r.value).abs() < 1e-9 && (back.u - r.u).abs() < 1e-12);
        }
    }

    #[test]
    fn refuses_bad_readings_naming_the_unit_and_origin() {
        for (spec, want) in [
            ("rl30m=-3±5%", "mcd·m⁻²·lx⁻¹"),
            ("rl30m=0.312±5%", "1 to"),
            ("rl30m=312000000±5%", "mcd·m⁻²·lx⁻¹"),
            ("rl30m=312", "no uncertainty"),
            ("rl30m=312±0%", "uncertainty"),
            ("rl30m=312±80%", "50 %"),
            ("qd=abc±5%", "not a number"),
            ("point=95,0,80:1±5%", "ti (θi) = 95"),
            ("point=80,0:1±5%", "three angles"),
            ("point=80,0,80:1±5%@4,0.1", "aperture"),
            ("rl=312±5%", "unknown reading"),
        ] {
            let e = parse(spec, "here:3").unwrap_err();
            assert_eq!(e.origin, "here:3");
            assert!(e.to_string().contains(want), "{spec}: {e}");
        }
        let e = parse_file("# ok\nrl30m=312±5%\nqd=nan±5%\n", "r.txt".as_ref()).unwrap_err();
        assert!(e.to_string().starts_with("r.txt:3:"), "{e}");
    }

    #[test]
    fn aperture_points_surround_the_geometry() {
        let p = aperture_points(88.76, 0.0, 87.71, Some(Aperture::RL30));
        assert_eq!(p.len(), 25);
        let mean = |f: fn(&(f64, f64, f64)) -> f64| p.iter().map(f).sum::<f64>() / 25.0;
        assert!((mean(|x| x.0) - 88.76).abs() < 1e-9);
        assert!((mean(|x| x.2) - 87.71).abs() < 1e-9);
        assert!(p.iter().all(|x| x.1 >= 0.0 && x.1 < 0.5));
    }
}
