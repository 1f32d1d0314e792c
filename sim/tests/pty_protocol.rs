//! The simulator driven over a real pseudo-terminal with a plain line client: every command
//! and error code of docs/protocol.md, recovery after bad input, limits, timing, disconnects.

use std::path::Path;
use std::time::Duration;

use gonio_sim::device::{Device, DeviceConfig, HOME, QUEUE_CAPACITY};
use gonio_sim::faults::FaultSpec;
use gonio_sim::models::Model;
use gonio_sim::motion::MotorModel;
use gonio_sim::server::{PtySim, Speed};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio_serial::SerialPortBuilderExt;

/// A bare line client: writes lines, reads lines, nothing else.
struct Client {
    io: BufReader<tokio_serial::SerialStream>,
}

impl Client {
    fn open(path: &Path) -> Client {
        let port = tokio_serial::new(path.to_string_lossy(), 115_200)
            .open_native_async()
            .expect("open the simulator's PTY");
        Client {
            io: BufReader::new(port),
        }
    }

    async fn send(&mut self, line: &[u8]) {
        self.io.get_mut().write_all(line).await.unwrap();
        self.io.get_mut().write_all(b"\n").await.unwrap();
    }

    async fn read(&mut self, wait: Duration) -> Option<Vec<u8>> {
        let mut buf = Vec::new();
        match tokio::time::timeout(wait, self.io.read_until(b'\n', &mut buf)).await {
            Ok(Ok(n)) if n > 0 => {
                buf.pop();
                Some(buf)
            }
            _ => None,
        }
    }

    async fn ask(&mut self, line: &str) -> String {
        self.send(line.as_bytes()).await;
        let r = self
            .read(Duration::from_secs(5))
            .await
            .unwrap_or_else(|| panic!("no reply to {line}"));
        String::from_utf8(r).unwrap()
    }

    /// Sends a command and returns the error it queued.
    async fn error_of(&mut self, line: &[u8]) -> i32 {
        self.send(line).await;
        let e = self.ask("SYST:ERR?").await;
        e.split(',').next().unwrap().parse().unwrap()
    }
}

fn config(sample: &str) -> DeviceConfig {
    let mut c = DeviceConfig::new(Model::preset(sample).unwrap());
    c.noise = 0.0;
    c
}

async fn start(cfg: DeviceConfig) -> (PtySim, Client) {
    let sim = PtySim::start(Device::new(cfg), Speed::Instant, None)
        .await
        .unwrap();
    let client = Client::open(&sim.path().unwrap());
    (sim, client)
}

#[tokio::test]
async fn every_command_answers() {
    let (sim, mut c) = start(config("asphalt")).await;
    let idn = c.ask("*IDN?").await;
    assert_eq!(idn.split(',').count(), 4, "{idn}");
    assert!(idn.starts_with("GONIO-SIM,G3A-1,"));
    assert_eq!(c.ask("GONI:LIM?").await, "85,89,2.5");
    assert_eq!(c.ask("SYST:VERS?").await, "1999.0");
    assert_eq!(c.ask("*OPC?").await, "1");
    c.send(b"*RST").await;
    c.send(b"*CLS").await;
    assert_eq!(c.ask("SYST:ERR?").await, "0,\"No error\"");
    c.send(b"GONI:ANGL 20,180,20").await;
    assert_eq!(c.ask("*OPC?").await, "1");
    assert_eq!(c.ask("GONI:ANGL?").await, "20.000,180.000,20.000");
    c.send(b"MEAS:INT 0.5").await;
    assert_eq!(c.ask("MEAS:INT?").await, "0.5");
    let q: f64 = c.ask("MEAS:LUM?").await.parse().unwrap();
    let truth = Model::preset("asphalt").unwrap().q(20.0, 180.0, 20.0);
    assert!((q / truth - 1.0).abs() < 1e-6, "{q} vs {truth}");
    let t: f64 = c.ask("SYST:TIME?").await.parse().unwrap();
    assert!(t > 0.5);
    // CR LF and lower case are fine.
    c.send(b"syst:err?\r").await;
    assert_eq!(
        c.read(Duration::from_secs(5)).await.unwrap(),
        b"0,\"No error\""
    );
    sim.stop().await.unwrap();
}

#[tokio::test]
async fn every_error_code_and_recovery() {
    let (sim, mut c) = start(config("asphalt")).await;
    assert_eq!(c.error_of(b"GONI:ANGL 10,\xff,30").await, -102);
    assert_eq!(c.error_of(b"GONI:ANGL ten,20,30").await, -104);
    assert_eq!(c.error_of(b"MEAS:INT 1,2").await, -108);
    assert_eq!(c.error_of(b"GONI:ANGL 10,20").await, -109);
    assert_eq!(c.error_of(b"GONI:ANGL 10,,30").await, -109);
    assert_eq!(c.error_of(b"FOO:BAR?").await, -113);
    assert_eq!(c.error_of(b"MEAS:INT 99").await, -222);
    // Limits: θi > 85, θr > 89, φr > 180, and the retro cone.
    assert_eq!(c.error_of(b"GONI:ANGL 86,0,30").await, -222);
    assert_eq!(c.error_of(b"GONI:ANGL 30,0,89.5").await, -222);
    assert_eq!(c.error_of(b"GONI:ANGL 30,181,30").await, -222);
    assert_eq!(c.error_of(b"GONI:ANGL 40,0,41").await, 101);
    assert_eq!(
        c.error_of(b"GONI:ANGL 40,0,43").await,
        0,
        "3° from retro is reachable"
    );
    // An overlong line is dropped whole, then the session goes on.
    let long = vec![b'A'; 300];
    assert_eq!(c.error_of(&long).await, -363);
    // A bad command does not break the next good one.
    c.send(b"GARBAGE").await;
    assert_eq!(c.ask("GONI:LIM?").await, "85,89,2.5");
    assert_eq!(c.ask("SYST:ERR?").await, "-113,\"Undefined header\"");
    // Queue overflow.
    for _ in 0..QUEUE_CAPACITY + 3 {
        c.send(b"NOPE").await;
    }
    let mut last = String::new();
    for _ in 0..QUEUE_CAPACITY {
        last = c.ask("SYST:ERR?").await;
    }
    assert_eq!(last, "-350,\"Queue overflow\"");
    assert_eq!(c.ask("SYST:ERR?").await, "0,\"No error\"");
    // A reset device refuses to move or measure until homed.
    sim.device.lock().unwrap().spontaneous_reset();
    assert_eq!(c.error_of(b"GONI:ANGL 20,90,20").await, 110);
    assert_eq!(c.ask("GONI:ANGL?").await, "9.91E37,9.91E37,9.91E37");
    assert_eq!(c.ask("MEAS:LUM?").await, "9.91E37");
    assert_eq!(c.ask("SYST:ERR?").await.split(',').next(), Some("110"));
    c.send(b"*RST").await;
    assert_eq!(c.error_of(b"GONI:ANGL 20,90,20").await, 0);
    sim.stop().await.unwrap();
}

#[tokio::test]
async fn exposure_errors() {
    let mut cfg = config("asphalt");
    cfg.signal_max = 0.01;
    let (sim, mut c) = start(cfg).await;
    assert_eq!(c.ask("MEAS:LUM?").await, "9.91E37");
    assert_eq!(c.ask("SYST:ERR?").await, "201,\"Over-exposure\"");
    sim.stop().await.unwrap();
    let mut cfg = config("asphalt");
    cfg.signal_min = 10.0;
    let (sim, mut c) = start(cfg).await;
    assert_eq!(c.ask("MEAS:LUM?").await, "9.91E37");
    assert_eq!(c.ask("SYST:ERR?").await, "202,\"Under-exposure\"");
    sim.stop().await.unwrap();
}

#[tokio::test]
async fn instrument_time_is_the_profile_arithmetic() {
    let (sim, mut c) = start(config("asphalt")).await;
    let m = MotorModel::default();
    let moves = [
        [10.0, 180.0, 10.0],
        [10.0, 170.0, 30.0],
        [60.0, 0.0, 30.0],
        [60.0, 0.0, 30.0],
    ];
    let mut want = 0.0;
    let mut at = HOME;
    for p in moves {
        c.send(format!("GONI:ANGL {},{},{}", p[0], p[1], p[2]).as_bytes())
            .await;
        c.ask("MEAS:LUM?").await;
        want += m.move_time(at, p) + 1.0;
        at = p;
    }
    c.send(b"MEAS:INT 2.5").await;
    c.ask("MEAS:LUM?").await;
    want += 2.5;
    let got: f64 = c.ask("SYST:TIME?").await.parse().unwrap();
    assert!((got - want).abs() < 1e-3, "{got} vs {want}");
    // By hand: the third move is bound by φr, 170° at 20°/s with 40°/s², plus settle.
    assert!((m.move_time(moves[1], moves[2]) - (170.0 / 20.0 + 20.0 / 40.0 + 0.5)).abs() < 1e-12);
    assert_eq!(sim.device.lock().unwrap().measurements(), 5);
    sim.stop().await.unwrap();
}

#[tokio::test]
async fn disconnect_closes_the_pty_and_a_new_one_appears() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("gonio");
    let mut cfg = config("asphalt");
    cfg.faults = FaultSpec::parse("disconnect=1,reconnect-secs=0.2").unwrap();
    let sim = PtySim::start(Device::new(cfg), Speed::Instant, Some(link.clone()))
        .await
        .unwrap();
    let first = std::fs::read_link(&link).unwrap();
    let mut c = Client::open(&link);
    // The reply comes, then the link goes down.
    assert_eq!(c.ask("GONI:LIM?").await, "85,89,2.5");
    assert_eq!(
        c.read(Duration::from_secs(2)).await,
        None,
        "EOF or EIO after the disconnect"
    );
    let mut paths = sim.watch_path();
    tokio::time::timeout(
        Duration::from_secs(5),
        paths.wait_for(|p| p.as_ref().is_some_and(|p| *p != first)),
    )
    .await
    .expect("a new PTY")
    .unwrap();
    drop(paths);
    let second = std::fs::read_link(&link).unwrap();
    assert_ne!(first, second);
    let mut c = Client::open(&link);
    assert_eq!(c.ask("GONI:LIM?").await, "85,89,2.5");
    assert!(sim.device.lock().unwrap().faults.counts.disconnects >= 2);
    sim.stop().await.unwrap();
}

/// Dropped replies over the wire: exactly the ones the device counted, at about the rate.
#[tokio::test]
async fn dropped_replies_match_the_rate() {
    let mut cfg = config("asphalt");
    cfg.faults = FaultSpec::parse("drop=0.2").unwrap();
    cfg.seed = 11;
    let (sim, mut c) = start(cfg).await;
    let n = 150;
    let mut missing = 0;
    for _ in 0..n {
        c.send(b"GONI:LIM?").await;
        if c.read(Duration::from_millis(150)).await.is_none() {
            missing += 1;
        }
    }
    let counted = sim.device.lock().unwrap().faults.counts.dropped;
    assert_eq!(missing, counted);
    let (mean, sd) = (n as f64 * 0.2, (n as f64 * 0.2 * 0.8).sqrt());
    assert!((missing as f64 - mean).abs() < 4.0 * sd, "{missing} of {n}");
    sim.stop().await.unwrap();
}

/// Garbled replies arrive as one bad line; the next reply is clean.
#[tokio::test]
async fn garbled_replies_are_one_bad_line() {
    let mut cfg = config("asphalt");
    cfg.faults = FaultSpec::parse("garble=0.5").unwrap();
    let (sim, mut c) = start(cfg).await;
    let (mut bad, mut good) = (0, 0);
    for _ in 0..60 {
        c.send(b"GONI:LIM?").await;
        let r = c.read(Duration::from_secs(5)).await.unwrap();
        if r == b"85,89,2.5" {
            good += 1;
        } else {
            bad += 1;
        }
    }
    assert_eq!(bad as u64, sim.device.lock().unwrap().faults.counts.garbled);
    assert!(bad > 10 && good > 10, "{bad} garbled, {good} clean");
    sim.stop().await.unwrap();
}
