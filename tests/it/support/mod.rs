//! Shared by the black-box tests: the `gonio` binary as a process, and a scripted instrument.
//!
//! The scripted instrument speaks docs/protocol.md (written here from
//! the protocol page, sharing no code with `gonio-sim`) and misbehaves in the ways a script
//! asks — doubled replies, floods of unasked lines, implausible values, lost replies, silence,
//! hang-ups — so the driver is tested against devices other than the simulator.
#![allow(dead_code)]

use std::path::Path;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gonio::instrument::driver::Connector;
use gonio::instrument::profile::MotionProfile;
use gonio::instrument::serial::OpenError;
use tokio::io::{AsyncBufReadExt, AsyncRead, AsyncWrite, AsyncWriteExt, BufReader};

/// The `gonio` binary of this build.
pub fn gonio() -> Command {
    use assert_cmd::cargo::CommandCargoExt;
    Command::cargo_bin("gonio").unwrap()
}

/// Runs `gonio run CFG ARGS…` and requires success, showing its stderr otherwise.
pub fn run_ok(cfg: &Path, args: &[&str]) {
    let out = gonio().arg("run").arg(cfg).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The shipped dry run set up in `dir`: its plan copied there, and its config's text with the
/// output moved into `dir` (`runs/`), for the caller to edit and write.
pub fn shipped_dry_run(dir: &Path) -> String {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        repo.join("config/dry-run-plan.txt"),
        dir.join("dry-run-plan.txt"),
    )
    .unwrap();
    std::fs::read_to_string(repo.join("config/dry-run.toml"))
        .unwrap()
        .replace("output = \"../runs\"", "output = \"runs\"")
}

/// `gonio run CFG ARGS…` to be spawned in the background, its output discarded.
pub fn quiet_run(cfg: &Path, args: &[&str]) -> Command {
    let mut c = gonio();
    c.arg("run")
        .arg(cfg)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    c
}

/// The value the scripted device "measures" at a position: a smooth, known function.
pub fn truth(p: [f64; 3]) -> f64 {
    0.01 + 1e-4 * (p[0] + 2.0 * p[1] + 3.0 * p[2])
}

/// How the device misbehaves.
#[derive(Clone)]
pub struct Script {
    /// `*OPC?` answered twice, the second `1` 20 ms after the first.
    pub opc_twice: bool,
    /// After this many measurements, this many copies of a line are sent unasked, right after
    /// the measurement's reply.
    pub flood: Option<(usize, usize, &'static str)>,
    /// The `MEAS:LUM?` reply text at a position.
    pub lum: fn([f64; 3]) -> String,
    /// Replies wait for the instrument's pace (move time, integration) in tokio time.
    pub paced: bool,
    /// Which `*OPC?` replies (0-based, counted over the device's life) are never sent.
    pub drop_opc: Vec<usize>,
    /// After this many measurements the device answers nothing ever again.
    pub silent_after: Option<usize>,
    /// The link is hung up on every move command.
    pub hang_up_on_move: bool,
    /// The device knows `FETC?` (the last measurement's reply again); without it `FETC?` is an
    /// undefined header (-113, no reply), as on an instrument that predates it.
    pub fetch: bool,
    /// Once this many measurements were taken (0: from the start), every reply is line noise
    /// (printable, never parsing).
    pub garbage_after: Option<usize>,
    /// Once this many measurements were taken (0: from the start), replies are sent without
    /// their LF.
    pub no_newline_after: Option<usize>,
    /// `SYST:TIME?` counts 2 s per measurement (else it reports 0: a device without a time
    /// count); after this many it restarts from 0, as a device's power-on count does when it
    /// is power-cycled.
    pub power_cycle_after: Option<usize>,
}

impl Default for Script {
    fn default() -> Self {
        Script {
            opc_twice: false,
            flood: None,
            lum: |p| format!("{:.6E}", truth(p)),
            paced: false,
            drop_opc: Vec::new(),
            silent_after: None,
            hang_up_on_move: false,
            fetch: true,
            garbage_after: None,
            no_newline_after: None,
            power_cycle_after: None,
        }
    }
}

/// What the device saw.
#[derive(Debug, Default)]
pub struct Seen {
    /// Every line received, in order, over every connection.
    pub lines: Vec<String>,
    /// Connections opened.
    pub opens: u32,
    /// Measurements taken.
    pub measured: usize,
    /// `*OPC?` queries received.
    pub opc: usize,
}

pub struct State {
    pos: [f64; 3],
    /// When the current move ends (paced devices).
    move_done: Option<tokio::time::Instant>,
    errors: Vec<(i32, &'static str)>,
    silent: bool,
    /// The last `MEAS:LUM?` reply, for `FETC?`.
    last: Option<String>,
}

/// The device behind a connector: every `open` gives a fresh duplex link to the same device.
pub struct ScriptedDevice {
    pub script: Script,
    pub seen: Arc<Mutex<Seen>>,
    state: Arc<Mutex<State>>,
}

impl ScriptedDevice {
    pub fn new(script: Script) -> Self {
        ScriptedDevice {
            script,
            seen: Arc::default(),
            state: Arc::new(Mutex::new(State {
                pos: [0.0; 3],
                move_done: None,
                errors: Vec::new(),
                silent: false,
                last: None,
            })),
        }
    }

    /// Serves the device on `io` until the peer closes it or the script hangs up.
    pub async fn serve<T: AsyncRead + AsyncWrite + Send + 'static>(
        script: Script,
        seen: Arc<Mutex<Seen>>,
        state: Arc<Mutex<State>>,
        io: T,
    ) {
        let (rd, wr) = tokio::io::split(io);
        let wr = Arc::new(tokio::sync::Mutex::new(wr));
        let mut lines = BufReader::new(rd).lines();
        let profile = MotionProfile::default();
        let measured = {
            let seen = seen.clone();
            move || seen.lock().unwrap().measured
        };
        let send = |text: String, delay: Duration| {
            let wr = wr.clone();
            let n = measured();
            let garbage = script.garbage_after.is_some_and(|k| n >= k);
            let newline = script.no_newline_after.is_none_or(|k| n < k);
            async move {
                if !delay.is_zero() {
                    tokio::time::sleep(delay).await;
                }
                let text = if garbage {
                    "#?!~ noise ~!?#".to_string()
                } else {
                    text
                };
                let end = if newline { "\n" } else { "" };
                let mut w = wr.lock().await;
                let _ = w.write_all(format!("{text}{end}").as_bytes()).await;
                let _ = w.flush().await;
            }
        };
        while let Ok(Some(line)) = lines.next_line().await {
            let line = line.trim_end_matches('\r').to_string();
            seen.lock().unwrap().lines.push(line.clone());
            if state.lock().unwrap().silent {
                continue;
            }
            let (header, args) = line.split_once(' ').unwrap_or((&line, ""));
            let header = header.to_ascii_uppercase();
            // Lines sent unasked right after the reply.
            let mut extra: Vec<String> = Vec::new();
            let reply: Option<String> = match header.as_str() {
                "*IDN?" => Some("SCRIPTED,DEV-1,SN42,0.1".into()),
                "*RST" => {
                    state.lock().unwrap().pos = [0.0; 3];
                    None
                }
                "*CLS" => {
                    state.lock().unwrap().errors.clear();
                    None
                }
                "SYST:ERR?" => {
                    let mut st = state.lock().unwrap();
                    Some(if st.errors.is_empty() {
                        "0,\"No error\"".into()
                    } else {
                        let (c, m) = st.errors.remove(0);
                        format!("{c},\"{m}\"")
                    })
                }
                // No instrument time (0), unless the script counts one.
                "SYST:TIME?" => {
                    let n = seen.lock().unwrap().measured;
                    let since = match script.power_cycle_after {
                        Some(k) if n > k => n - k,
                        Some(_) => n,
                        None => 0,
                    };
                    Some(format!("{:.3}", 2.0 * since as f64))
                }
                "GONI:LIM?" => Some("85,89,2.5".into()),
                "MEAS:INT?" => Some("1".into()),
                "GONI:ANGL?" => {
                    let p = state.lock().unwrap().pos;
                    Some(format!("{:.3},{:.3},{:.3}", p[0], p[1], p[2]))
                }
                "GONI:ANGL" => {
                    if script.hang_up_on_move {
                        return;
                    }
                    let v: Vec<f64> = args
                        .split(',')
                        .filter_map(|a| a.trim().parse().ok())
                        .collect();
                    let mut st = state.lock().unwrap();
                    match v[..] {
                        [a, b, c] => {
                            let from = st.pos;
                            st.pos = [a, b, c];
                            if script.paced {
                                // The move runs in the background; *OPC? waits for it.
                                let t = profile.move_time(from, [a, b, c]);
                                st.move_done =
                                    Some(tokio::time::Instant::now() + Duration::from_secs_f64(t));
                            }
                        }
                        _ => st.errors.push((-109, "Missing parameter")),
                    }
                    None
                }
                "*OPC?" => {
                    let n = {
                        let mut s = seen.lock().unwrap();
                        s.opc += 1;
                        s.opc - 1
                    };
                    if script.paced {
                        let done = state.lock().unwrap().move_done.take();
                        if let Some(t) = done {
                            tokio::time::sleep_until(t).await;
                        }
                    }
                    if script.drop_opc.contains(&n) {
                        None
                    } else {
                        if script.opc_twice {
                            tokio::spawn(send("1".into(), Duration::from_millis(20)));
                        }
                        Some("1".into())
                    }
                }
                "MEAS:LUM?" => {
                    if script.paced {
                        tokio::time::sleep(Duration::from_secs(1)).await;
                    }
                    let n = {
                        let mut s = seen.lock().unwrap();
                        s.measured += 1;
                        s.measured
                    };
                    if let Some((after, count, text)) = script.flood {
                        if n == after {
                            extra = vec![text.to_string(); count];
                        }
                    }
                    if script.silent_after.is_some_and(|k| n > k) {
                        state.lock().unwrap().silent = true;
                        None
                    } else {
                        let mut st = state.lock().unwrap();
                        let r = (script.lum)(st.pos);
                        st.last = Some(r.clone());
                        Some(r)
                    }
                }
                "FETC?" if script.fetch => state.lock().unwrap().last.clone(),
                _ => {
                    state
                        .lock()
                        .unwrap()
                        .errors
                        .push((-113, "Undefined header"));
                    None
                }
            };
            if let Some(r) = reply {
                send(r, Duration::ZERO).await;
            }
            for line in extra {
                send(line, Duration::ZERO).await;
            }
        }
    }
}

impl ScriptedDevice {
    /// Serves this device on a new pseudo-terminal, in a task of `rt`; returns the slave end
    /// (keep it open while the device is used) and the device path a config names.
    pub fn serve_on_pty(
        &self,
        rt: &tokio::runtime::Runtime,
    ) -> (std::os::fd::OwnedFd, std::path::PathBuf) {
        rt.block_on(async {
            let (master, slave, path) = gonio_sim::pty::open_pty().unwrap();
            self.spawn_on(master);
            (slave, path)
        })
    }

    /// Serves this device on `io` (e.g. a PTY's master side) in a task of its own.
    pub fn spawn_on<T: AsyncRead + AsyncWrite + Send + 'static>(&self, io: T) {
        tokio::spawn(ScriptedDevice::serve(
            self.script.clone(),
            self.seen.clone(),
            self.state.clone(),
            io,
        ));
    }
}

impl Connector for ScriptedDevice {
    type Io = tokio::io::DuplexStream;

    async fn open(&mut self) -> Result<Self::Io, OpenError> {
        self.seen.lock().unwrap().opens += 1;
        let (host, dev) = tokio::io::duplex(1 << 16);
        tokio::spawn(ScriptedDevice::serve(
            self.script.clone(),
            self.seen.clone(),
            self.state.clone(),
            dev,
        ));
        Ok(host)
    }

    fn describe(&self) -> String {
        "scripted device".into()
    }
}
