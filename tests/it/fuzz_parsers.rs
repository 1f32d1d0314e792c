//! Fuzzing of the four parsers that take outside input: raw files, plan files, configs and the
//! device's replies (line framing, reply parsers, and the driver fed random reply lines).
//!
//! Property-based (proptest) mutation of valid seeds — bytes replaced, inserted and deleted,
//! lines doubled and dropped, numbers swapped for awkward tokens — so most cases are near-valid
//! and reach deep into the parsers. Properties: no panic; an error names the file and, for
//! line errors, a line that exists; whatever is accepted is usable (finite, in range, and a
//! validated config never panics where the code relies on its validation).
//!
//! CI runs the default case counts (44 400 inputs, about 8 s in a debug build here). A longer run:
//! `PROPTEST_CASES=20000 cargo test --release --test fuzz_parsers` (see the README).

use std::path::Path;
use std::time::Duration;

use bytes::BytesMut;
use gonio::config::Config;
use gonio::instrument::connection::LineCodec;
use gonio::instrument::driver::{DriverSettings, Instrument, PointOutcome};
use gonio::instrument::protocol;
use gonio::raw::{parse_plan, parse_raw, Layout};
use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestRng, TestRunner};
use tokio_util::codec::Decoder;

/// Tokens that have broken parsers elsewhere.
const AWKWARD: &[&str] = &[
    "",
    " ",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "1e309",
    "5e-324",
    "-0",
    "0x10",
    "1,5",
    "1e-308",
    "+",
    "-",
    ".",
    "e",
    "٣",
    "\u{feff}1",
    "99999999999999999999999",
    "1e20",
    "1e-300",
    "\"",
    "=",
    "[",
    "]",
    "#",
    "\t",
    "\r",
    "\0",
    "ÿ",
    "*/61",
    "1e6",
];

/// One edit of a text.
#[derive(Debug, Clone)]
enum Edit {
    Byte(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    DoubleLine(usize),
    DropLine(usize),
    Token(usize, usize),
    /// A UTF-8 byte order mark in front (spreadsheet exports).
    Bom,
    /// Every LF turned into a CR (old Mac line endings).
    CrOnly,
    /// An invisible control byte inserted.
    Control(usize, u8),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let edit = prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Byte(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::DoubleLine),
        any::<usize>().prop_map(Edit::DropLine),
        (any::<usize>(), 0..AWKWARD.len()).prop_map(|(i, t)| Edit::Token(i, t)),
        Just(Edit::Bom),
        Just(Edit::CrOnly),
        (any::<usize>(), 0u8..0x20).prop_map(|(i, b)| Edit::Control(i, b)),
    ];
    prop::collection::vec(edit, 1..6)
}

/// Applies edits to text (as bytes; the result may not be UTF-8, parsers get it lossily or as
/// bytes where they read bytes).
fn mutate(seed: &str, edits: &[Edit]) -> Vec<u8> {
    let mut b = seed.as_bytes().to_vec();
    for e in edits {
        let n = b.len().max(1);
        match *e {
            Edit::Byte(i, v) => {
                if !b.is_empty() {
                    b[i % n] = v;
                }
            }
            Edit::Insert(i, v) | Edit::Control(i, v) => b.insert(i % (b.len() + 1), v),
            Edit::Bom => b.splice(0..0, "\u{FEFF}".bytes()).for_each(drop),
            Edit::CrOnly => b
                .iter_mut()
                .filter(|c| **c == b'\n')
                .for_each(|c| *c = b'\r'),
            Edit::Delete(i) => {
                if !b.is_empty() {
                    b.remove(i % n);
                }
            }
            Edit::DoubleLine(i) | Edit::DropLine(i) => {
                let text = String::from_utf8_lossy(&b).into_owned();
                let mut lines: Vec<&str> = text.split('\n').collect();
                let k = i % lines.len();
                if matches!(e, Edit::DoubleLine(_)) {
                    lines.insert(k, lines[k]);
                } else {
                    lines.remove(k);
                }
                b = lines.join("\n").into_bytes();
            }
            Edit::Token(i, t) => {
                // Replace the i-th whitespace- or punctuation-separated token.
                let text = String::from_utf8_lossy(&b).into_owned();
                let spans: Vec<(usize, usize)> = token_spans(&text);
                if !spans.is_empty() {
                    let (s, e) = spans[i % spans.len()];
                    let mut t2 = text[..s].to_string();
                    t2.push_str(AWKWARD[t]);
                    t2.push_str(&text[e..]);
                    b = t2.into_bytes();
                }
            }
        }
    }
    b
}

fn token_spans(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, c) in text.char_indices() {
        let sep = c.is_whitespace() || matches!(c, ',' | '=' | '"' | '[' | ']');
        match (start, sep) {
            (None, false) => start = Some(i),
            (Some(s), true) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, text.len()));
    }
    out
}

fn runner(cases: u32) -> TestRunner {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    // A fixed seed: CI judges the same inputs on every run; a longer run explores more.
    TestRunner::new_with_rng(
        PtConfig {
            cases,
            failure_persistence: None,
            ..PtConfig::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
    )
}

/// An error names the file, and a line error a line the input has.
fn check_error(msg: &str, path: &Path, lines: usize) {
    let prefix = format!("{}:", path.display());
    assert!(msg.starts_with(&prefix), "error without the file: {msg}");
    let rest = &msg[prefix.len()..];
    if let Some((n, _)) = rest.split_once(':') {
        if let Ok(n) = n.parse::<usize>() {
            assert!(n >= 1 && n <= lines + 1, "line {n} of {lines}: {msg}");
        }
    }
}

fn seed_raw() -> String {
    let fixture = std::fs::read_to_string("tests/fixtures/paper/raw.txt").unwrap();
    fixture.lines().take(40).map(|l| format!("{l}\n")).collect()
}

#[test]
fn raw_and_plan_files() {
    let raw = seed_raw();
    let plan: String = raw
        .lines()
        .map(|l| match l.rsplit_once(char::is_whitespace) {
            Some((head, _)) if !l.starts_with('#') => format!("{head}\n"),
            _ => format!("{l}\n"),
        })
        .collect();
    let path = Path::new("fuzz/raw.txt");
    runner(20_000)
        .run(&(edits(), any::<bool>()), |(e, cie)| {
            let bytes = mutate(&raw, &e);
            let text = String::from_utf8_lossy(&bytes);
            let lines = text.lines().count();
            let layout = if cie { Layout::Cie066 } else { Layout::Paper };
            // Every line after the header that is not blank or a comment is a sample: a file is
            // read whole or refused, never with a line silently left out.
            let data_lines = text
                .strip_prefix('\u{FEFF}')
                .unwrap_or(&text)
                .split('\n')
                .skip(1)
                .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
                .count();
            match parse_raw(&text, path, layout) {
                Ok(samples) => {
                    assert_eq!(samples.len(), data_lines, "{text:?}");
                    for s in samples {
                        assert!(s.ti.is_finite() && (0.0..=90.0).contains(&s.ti), "{s:?}");
                        assert!((0.0..=180.0).contains(&s.phr) && (0.0..=90.0).contains(&s.tr));
                        assert!(s.q == 0.0 || (1e-30..=1e30).contains(&s.q), "{s:?}");
                    }
                }
                Err(err) => check_error(&err.to_string(), path, lines),
            }
            let bytes = mutate(&plan, &e);
            let text = String::from_utf8_lossy(&bytes);
            match parse_plan(&text, path) {
                Ok(points) => {
                    // No point twice: it would be measured twice.
                    let mut at = std::collections::HashSet::new();
                    for p in &points {
                        let k = [p.ti, p.phr, p.tr].map(|a| (a * 1000.0).round() as i64);
                        assert!(at.insert(k), "planned twice: {p:?} in {text:?}");
                    }
                    for p in points {
                        assert!(p.ti.is_finite() && p.phr.is_finite() && p.tr.is_finite());
                        // Whatever a plan holds can be sent to the instrument.
                        assert!(
                            protocol::move_command(p.ti, p.phr, p.tr).len() < protocol::MAX_LINE
                        );
                    }
                }
                Err(err) => check_error(&err.to_string(), path, text.lines().count()),
            }
            Ok(())
        })
        .unwrap();
}

const SEED_CONFIG: &str = r#"output = "runs"
timezone = "Europe/Paris"
[instruments.sim]
port = "sim"
[instruments.sim.simulator]
sample = "asphalt"
speed = "20"
seed = 3
noise = 0.02
faults = "drop=0.01,stall=0.01,stall-secs=2,reconnect-secs=0.5"
[instruments.sim.driver]
timeout_secs = 3.0
retries = 6
q_min = 1e-8
[instruments.sim.profile]
settle_secs = 0.5
[[campaign]]
name = "a"
sample = "s1"
schedule = "*/15 8-18 * * 1-5"
[campaign.planner]
strategy = "adaptive"
hours = 0.5
integration = 1.0
[campaign.completion]
method = "smoothed"
grid = "2"
"#;

#[test]
fn config_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.toml");
    assert!(
        Config::parse(SEED_CONFIG, &path).is_ok(),
        "the seed is valid"
    );
    runner(4_000)
        .run(&edits(), |e| {
            let bytes = mutate(SEED_CONFIG, &e);
            let text = String::from_utf8_lossy(&bytes);
            match Config::parse(&text, &path) {
                Ok(cfg) => {
                    // What loading promised: every campaign's instrument is defined (the
                    // settings themselves are parsed types, nothing is parsed again).
                    for c in &cfg.campaigns {
                        let _ = cfg.instrument_of(c);
                    }
                }
                Err(err) => assert!(err.to_string().starts_with(&path.display().to_string())),
            }
            Ok(())
        })
        .unwrap();
}

/// Replies a device may send: the protocol's, broken ones, and noise.
fn reply_line() -> impl Strategy<Value = Vec<u8>> {
    let good = prop::sample::select(vec![
        "1",
        "0,\"No error\"",
        "101,\"Position inside the retroreflection cone\"",
        "110,\"Axes not homed\"",
        "201,\"Over-exposure\"",
        "85,89,2.5",
        "1.234567E-02",
        "9.91E37",
        "9.91E37,9.91E37,9.91E37",
        "20.000,180.000,30.000",
        "A,B,C,D",
        "GONIO-SIM,G3A-1,SN000001,1.0.0",
        "1",
        "0.000",
    ]);
    prop_oneof![
        3 => (good, edits()).prop_map(|(g, e)| mutate(g, &e)),
        1 => prop::collection::vec(any::<u8>(), 0..300),
    ]
}

#[test]
fn device_replies() {
    runner(20_000)
        .run(&prop::collection::vec(reply_line(), 1..8), |lines| {
            // Framing: any bytes, any chunking, never an error, never a line over the limit.
            let mut codec = LineCodec::default();
            let mut buf = BytesMut::new();
            for l in &lines {
                buf.extend_from_slice(l);
                buf.extend_from_slice(b"\n");
                while let Some(line) = codec.decode(&mut buf).unwrap() {
                    if let gonio::instrument::connection::Line::Text(t) = line {
                        assert!(t.len() < protocol::MAX_LINE);
                        // Every reply parser: no panic, and what parses is usable.
                        if let Ok(Some(v)) = protocol::parse_number(&t) {
                            assert!(v.is_finite());
                        }
                        if let Ok(Some(v)) = protocol::parse_luminance(&t) {
                            assert!(v.is_finite());
                        }
                        if let Ok(Some(p)) = protocol::parse_position(&t) {
                            assert!(p.iter().all(|a| a.is_finite()));
                        }
                        if let Ok(l) = protocol::parse_limits(&t) {
                            assert!(l.ti_max.is_finite());
                        }
                        let _ = protocol::parse_error(&t);
                        let _ = protocol::parse_identity(&t);
                    }
                }
            }
            Ok(())
        })
        .unwrap();
}

/// The driver fed random reply lines: it ends (bounded retries, bounded time), never panics,
/// and a value it calls measured is in the plausible range.
#[test]
fn driver_on_random_replies() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .unwrap();
    runner(400)
        .run(&prop::collection::vec(reply_line(), 1..40), |replies| {
            rt.block_on(async {
                let dev = RandomReplies { replies, next: 0 };
                let settings = DriverSettings::default();
                let (lo, hi) = (settings.q_min, settings.q_max);
                let mut inst = Instrument::new(dev, settings, Default::default());
                let run = async {
                    if inst.connect().await.is_ok() {
                        for p in [[10.0, 180.0, 10.0], [30.0, 90.0, 45.0]] {
                            match inst.measure(p[0], p[1], p[2]).await {
                                Ok(PointOutcome::Measured(q)) => assert!((lo..=hi).contains(&q)),
                                Ok(_) => {}
                                Err(_) => break,
                            }
                        }
                    }
                };
                tokio::time::timeout(Duration::from_secs(24 * 3600), run)
                    .await
                    .expect("the driver gives up in bounded time");
            });
            Ok(())
        })
        .unwrap();
}

/// A device that answers every line with the next of a list of replies (cycling), whatever it
/// was asked: the worst a link can do short of silence.
struct RandomReplies {
    replies: Vec<Vec<u8>>,
    next: usize,
}

impl gonio::instrument::driver::Connector for RandomReplies {
    type Io = tokio::io::DuplexStream;

    async fn open(&mut self) -> Result<Self::Io, gonio::instrument::serial::OpenError> {
        use tokio::io::{AsyncBufReadExt, AsyncWriteExt};
        let (host, dev) = tokio::io::duplex(1 << 16);
        let replies = self.replies.clone();
        let start = self.next;
        self.next += 1;
        tokio::spawn(async move {
            let (rd, mut wr) = tokio::io::split(dev);
            let mut lines = tokio::io::BufReader::new(rd).split(b'\n');
            let mut i = start;
            while let Ok(Some(_)) = lines.next_segment().await {
                let r = &replies[i % replies.len()];
                i += 1;
                if wr.write_all(r).await.is_err() || wr.write_all(b"\n").await.is_err() {
                    return;
                }
            }
        });
        Ok(host)
    }

    fn describe(&self) -> String {
        "random replies".into()
    }
}
