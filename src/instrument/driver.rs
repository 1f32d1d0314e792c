//! The instrument as the acquisition sees it: move, wait, measure — with timeouts, bounded
//! retries, reconnection and re-homing underneath, so that a point either yields a value, is
//! declared unreachable or failed by the device, or the instrument is really gone.
//!
//! Recovery rules (docs/protocol.md, "Failure behaviour"):
//! - no reply or a garbled reply: the step is retried (bounded, with backoff); stale lines are
//!   drained before each query, and after a timeout the link is resynchronised (`*IDN?`, lines
//!   discarded up to the identity), so a late reply is never taken for the next one;
//! - a step's timeout is its expected duration (the move's time from the [`MotionProfile`], the
//!   integration time read from the device) times `1 + duration_slack`, plus the quick-query
//!   timeout, capped by the fixed ceilings: a lost reply costs about what the step itself costs;
//! - a measured value is journaled only if it is confirmed and can be attributed: `FETC?` (the
//!   last value again, without a new exposure) must repeat it digit for digit — a reply whose
//!   digits the line changed reads once, the true one at least twice — and the position query
//!   sent right after it must be answered next with the point's position and no unasked line
//!   in between; otherwise the point is measured again. A device without `FETC?` is detected
//!   once (no reply, `-113` queued), warned about, and measured unconfirmed. A value outside
//!   `[q_min, q_max]` is [`PointOutcome::Implausible`], never data;
//! - replies that decide something for the whole session (`*IDN?`, `GONI:LIM?`, `MEAS:INT?`)
//!   and the instrument time are read until two agree, for the same reason;
//! - EOF/EIO: the port is reopened with exponential backoff (bounded attempts), the device
//!   re-identified, re-homed if it lost its position, and the point repeated from its move; the
//!   reconnections one point may cost are bounded too, and so are the link losses in a row
//!   without a point measured (`losses_in_row`), so a link that comes back only to fail again
//!   ends the run with its cause within seconds instead of holding it for minutes;
//! - resynchronisation waits `timeout_secs` for the identity (the failed step's own timeout
//!   has already covered the motion), and a device that answers not even `*IDN?` twice in a
//!   row is given up at once rather than after every attempt's full timeout;
//! - error 110 (device reset): `*RST`, wait, repeat the point from its move;
//! - -222 / 101: the point is unreachable; 201 / 202: exposure failure (the caller decides);
//! - a line the protocol cannot carry is a host bug: fatal at once, never a disconnect;
//! - every wait (replies, resynchronisation, backoff pauses, writes) races the cancellation
//!   token, so a shutdown is acted on at once whatever the device does.

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite};
use tokio_util::sync::CancellationToken;

use super::connection::{Connection, LinkError};
use super::profile::MotionProfile;
use super::protocol::{
    self, Command, DeviceError, ErrorClass, Fetch, GoniAngl, GoniLim, Identity, Idn, Limits,
    MeasInt, MeasLum, Opc, Query, SystErr, SystTime,
};
use super::serial::{self, OpenError};
use crate::setting::SettingError;

/// Timeouts, retries and reconnection policy.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverSettings {
    /// Timeout of a quick query (s). Must exceed the device's longest stall; also the margin
    /// added to every step's expected duration.
    pub timeout_secs: f64,
    /// Ceiling of `*OPC?` after a move or homing (s).
    pub motion_timeout_secs: f64,
    /// Ceiling of a measurement once the axes are still (s).
    pub measure_timeout_secs: f64,
    /// How much slower than expected a move or an exposure may be before its reply counts as
    /// lost, as a fraction of the expected duration.
    pub duration_slack: f64,
    /// Attempts of one step before giving up.
    pub retries: u32,
    /// First pause between retries (s); doubles up to `retry_max_secs`.
    pub retry_initial_secs: f64,
    /// Longest pause between retries (s).
    pub retry_max_secs: f64,
    /// First pause before reopening a lost port (s); doubles up to `reconnect_max_secs`.
    pub reconnect_initial_secs: f64,
    /// Longest pause before reopening (s).
    pub reconnect_max_secs: f64,
    /// Reopening attempts before the instrument is declared gone; also the most reconnections
    /// one point may cost.
    pub reconnect_attempts: u32,
    /// Link losses in a row, without a point measured in between, before the run is given up
    /// as failed (a link that keeps coming back only to drop again).
    pub losses_in_row: u32,
    /// Smallest plausible luminance coefficient (sr⁻¹); below it a value is a failed exposure.
    pub q_min: f64,
    /// Largest plausible luminance coefficient (sr⁻¹); above it a value is a failed exposure.
    pub q_max: f64,
}

impl Default for DriverSettings {
    fn default() -> Self {
        DriverSettings {
            timeout_secs: 3.0,
            motion_timeout_secs: 120.0,
            measure_timeout_secs: 30.0,
            duration_slack: 0.25,
            retries: 6,
            retry_initial_secs: 0.05,
            retry_max_secs: 2.0,
            reconnect_initial_secs: 1.0,
            reconnect_max_secs: 60.0,
            reconnect_attempts: 10,
            losses_in_row: 5,
            // Road surfaces and markings read 1e-4 … 10 sr⁻¹; a glass-bead marking's
            // retroreflection peak stays below 1e3. 1e-8 … 1e4 leaves two decades either side
            // and still refuses a detector's garbage (9.8E37, 4.9E-324, 0).
            q_min: 1e-8,
            q_max: 1e4,
        }
    }
}

impl DriverSettings {
    /// Checks that every figure is usable; names the key that is not.
    pub fn validate(&self) -> Result<(), SettingError> {
        for (k, v) in [
            ("timeout_secs", self.timeout_secs),
            ("motion_timeout_secs", self.motion_timeout_secs),
            ("measure_timeout_secs", self.measure_timeout_secs),
            ("retry_initial_secs", self.retry_initial_secs),
            ("retry_max_secs", self.retry_max_secs),
            ("reconnect_initial_secs", self.reconnect_initial_secs),
            ("reconnect_max_secs", self.reconnect_max_secs),
        ] {
            // 1 ms at least: below it no serial reply can arrive, and a subnormal figure (1e-320)
            // made every query time out at once.
            if !(v.is_finite() && (1e-3..1e6).contains(&v)) {
                return Err(SettingError::new(
                    k,
                    format!("must be a number of seconds from 0.001 to 1e6, got {v}"),
                ));
            }
        }
        if !(self.duration_slack.is_finite() && (0.0..=10.0).contains(&self.duration_slack)) {
            return Err(SettingError::new(
                "duration_slack",
                format!(
                    "must be a fraction from 0 to 10, got {}",
                    self.duration_slack
                ),
            ));
        }
        if self.retries == 0 || self.retries > 1000 {
            return Err(SettingError::new(
                "retries",
                format!("must be 1 to 1000, got {}", self.retries),
            ));
        }
        for (k, v) in [
            ("reconnect_attempts", self.reconnect_attempts),
            ("losses_in_row", self.losses_in_row),
        ] {
            if v == 0 || v > 1000 {
                return Err(SettingError::new(k, format!("must be 1 to 1000, got {v}")));
            }
        }
        let q_ok = |v: f64| v.is_finite() && (0.0..1e30).contains(&v);
        if !(q_ok(self.q_min) && q_ok(self.q_max) && self.q_min < self.q_max) {
            let key = if q_ok(self.q_min) && !q_ok(self.q_max) {
                "q_max"
            } else {
                "q_min"
            };
            return Err(SettingError::new(
                key,
                format!(
                    "q_min and q_max must satisfy 0 ≤ q_min < q_max < 1e30 (sr⁻¹), got {} and {}",
                    self.q_min, self.q_max
                ),
            ));
        }
        Ok(())
    }

    /// The timeout of a step expected to take `expected` seconds, at most `ceiling`.
    fn step_timeout(&self, expected: f64, ceiling: f64) -> Duration {
        let t = expected * (1.0 + self.duration_slack) + self.timeout_secs;
        secs(t.min(ceiling))
    }
}

/// What the driver could not overcome.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    /// The port could not be opened (and waiting will not help, or did not).
    #[error(transparent)]
    Open(#[from] OpenError),
    /// The instrument stopped answering sensibly after every retry.
    #[error("instrument not responding to '{command}' after {attempts} attempts: {last}")]
    NoResponse {
        /// The step that failed.
        command: String,
        /// How many times it was tried.
        attempts: u32,
        /// The last failure.
        last: String,
    },
    /// The port stayed gone after every reconnection attempt.
    #[error("instrument link lost and not regained after {0} attempts")]
    Gone(u32),
    /// The link kept failing: regained every time, lost again before the step was done.
    #[error("'{command}': the link was lost {attempts} times while trying it; giving up")]
    Unstable {
        /// The step.
        command: String,
        /// Reconnections it cost.
        attempts: u32,
    },
    /// The link was lost `losses` times in a row without a point measured in between.
    #[error("instrument link lost {losses} times in a row without a point measured (last: {last}); giving up")]
    Failing {
        /// Losses in a row.
        losses: u32,
        /// The last cause.
        last: String,
    },
    /// A command the protocol cannot carry (a host bug; nothing was sent).
    #[error(transparent)]
    Unsendable(LinkError),
    /// Another instrument answered after a reconnect.
    #[error("a different instrument answered after reconnecting: was {was}, now {now}")]
    Replaced {
        /// Before.
        was: Box<Identity>,
        /// After.
        now: Box<Identity>,
    },
    /// Cancelled (shutdown requested).
    #[error("cancelled")]
    Cancelled,
}

/// How the driver (re)opens its link. `open` is called again after each disconnect.
pub trait Connector {
    /// The stream type.
    type Io: AsyncRead + AsyncWrite + Unpin + Send;
    /// Opens the link.
    fn open(&mut self) -> impl Future<Output = Result<Self::Io, OpenError>> + Send;
    /// What to call the link in messages.
    fn describe(&self) -> String;
}

/// A serial device path (a real port, or the simulator's PTY link).
#[derive(Debug, Clone)]
pub struct SerialConnector {
    /// The device path.
    pub path: PathBuf,
    /// The line's parity.
    pub parity: serial::LineParity,
}

impl Connector for SerialConnector {
    type Io = tokio_serial::SerialStream;

    async fn open(&mut self) -> Result<Self::Io, OpenError> {
        serial::open(&self.path, self.parity)
    }

    fn describe(&self) -> String {
        self.path.display().to_string()
    }
}

/// The result of measuring one point.
#[derive(Debug, Clone, PartialEq)]
pub enum PointOutcome {
    /// The luminance coefficient.
    Measured(f64),
    /// The device refused the position.
    Unreachable(DeviceError),
    /// The device could not expose the measurement.
    Exposure(DeviceError),
    /// The device answered a value outside the plausible range (`q_min`, `q_max`): a failed
    /// exposure that the device did not report as one.
    Implausible(f64),
}

/// Counters of what the driver had to overcome, for the run's state and report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RecoveryCounts {
    /// Queries or steps retried after a timeout or garbled reply.
    pub retries: u64,
    /// Reconnections after a lost link.
    pub reconnects: u64,
    /// Re-homings after a device reset.
    pub rehomes: u64,
}

impl std::ops::Add for RecoveryCounts {
    type Output = RecoveryCounts;
    fn add(self, o: RecoveryCounts) -> RecoveryCounts {
        RecoveryCounts {
            retries: self.retries + o.retries,
            reconnects: self.reconnects + o.reconnects,
            rehomes: self.rehomes + o.rehomes,
        }
    }
}

/// A step failed in a way worth retrying, or the link went down (with the system's error).
enum StepError {
    Retry(String),
    Link(std::io::Error),
    Fatal(DriverError),
}

impl From<LinkError> for StepError {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::Disconnected(why) => StepError::Link(why),
            e @ LinkError::Unsendable(_) => StepError::Fatal(DriverError::Unsendable(e)),
            other => StepError::Retry(other.to_string()),
        }
    }
}

/// Runs `fut` unless `cancel` fires first.
async fn guarded<T>(
    cancel: &CancellationToken,
    fut: impl Future<Output = T>,
) -> Result<T, StepError> {
    tokio::select! {
        _ = cancel.cancelled() => Err(StepError::Fatal(DriverError::Cancelled)),
        v = fut => Ok(v),
    }
}

/// The instrument behind a connector.
pub struct Instrument<C: Connector> {
    connector: C,
    conn: Option<Connection<C::Io>>,
    settings: DriverSettings,
    profile: MotionProfile,
    cancel: CancellationToken,
    identity: Option<Identity>,
    /// Where the axes were last sent (`None`: unknown, e.g. not homed yet).
    position: Option<[f64; 3]>,
    /// The device's integration time (s), read at connection, 1 s after `*RST`.
    integration: f64,
    /// Whether the device answers `FETC?` (`None`: not known yet).
    fetch: Option<bool>,
    /// Link losses since the last point measured.
    losses: u32,
    /// What had to be overcome so far.
    pub recovery: RecoveryCounts,
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s.clamp(0.0, 1e9))
}

/// SCPI's "Data corrupt or stale": `FETC?` with no reading to repeat (none yet, or lost in a
/// reset).
const NO_DATA: i32 = -230;

/// `*RST` sets the integration time back to this (docs/protocol.md).
const RESET_INTEGRATION: f64 = 1.0;

impl<C: Connector> Instrument<C> {
    /// A driver that has not opened its link yet, expecting the lab instrument's pace.
    pub fn new(connector: C, settings: DriverSettings, cancel: CancellationToken) -> Self {
        Instrument {
            connector,
            conn: None,
            settings,
            profile: MotionProfile::default(),
            cancel,
            identity: None,
            position: None,
            integration: RESET_INTEGRATION,
            fetch: None,
            losses: 0,
            recovery: RecoveryCounts::default(),
        }
    }

    /// Expects this pace of the axes instead of the lab instrument's.
    pub fn with_profile(mut self, profile: MotionProfile) -> Self {
        self.profile = profile;
        self
    }

    /// The identity read at connection.
    pub fn identity(&self) -> Option<&Identity> {
        self.identity.as_ref()
    }

    async fn pause(&self, d: Duration) -> Result<(), DriverError> {
        tokio::select! {
            _ = self.cancel.cancelled() => Err(DriverError::Cancelled),
            _ = tokio::time::sleep(d) => Ok(()),
        }
    }

    /// Opens the link (a port that is busy or missing fails at once; one that opens but does
    /// not answer is retried like a reconnect), identifies the device, clears its queue and
    /// homes it if needed.
    pub async fn connect(&mut self) -> Result<Identity, DriverError> {
        self.reopen(true).await?;
        self.identity.clone().ok_or(DriverError::Gone(0))
    }

    /// Opens the port with backoff, then identifies and prepares the device.
    async fn reopen(&mut self, first: bool) -> Result<(), DriverError> {
        self.conn = None;
        let mut wait = secs(self.settings.reconnect_initial_secs);
        let mut attempt = 0;
        loop {
            if !first || attempt > 0 {
                self.pause(wait).await?;
                wait = (wait * 2).min(secs(self.settings.reconnect_max_secs));
            }
            attempt += 1;
            let opened = tokio::select! {
                _ = self.cancel.cancelled() => return Err(DriverError::Cancelled),
                r = self.connector.open() => r,
            };
            match opened {
                Ok(io) => {
                    self.conn = Some(Connection::new(io));
                    match self.prepare().await {
                        Ok(()) => return Ok(()),
                        Err(StepError::Fatal(e)) => return Err(e),
                        Err(e @ (StepError::Link(_) | StepError::Retry(_))) => {
                            let why = match e {
                                StepError::Link(io) => io.to_string(),
                                StepError::Retry(why) => why,
                                StepError::Fatal(_) => unreachable!("matched above"),
                            };
                            tracing::warn!(
                                "{}: link unusable after opening ({why})",
                                self.connector.describe()
                            );
                            self.conn = None;
                            self.lost(why)?;
                        }
                    }
                }
                // A busy port never frees itself; at the very first attempt a missing one is a
                // wrong path or an unplugged adapter, which the user must hear about now, not
                // after minutes of backoff. Once it has opened, a vanished port is waited for.
                Err(e) if (first && attempt == 1) || !e.is_transient() => return Err(e.into()),
                Err(e) => tracing::warn!("{e}; retrying"),
            }
            if attempt >= self.settings.reconnect_attempts {
                return Err(DriverError::Gone(attempt));
            }
        }
    }

    /// After opening: identify, clear errors, read the integration time, home if the device
    /// lost its position.
    async fn prepare(&mut self) -> Result<(), StepError> {
        let quick = secs(self.settings.timeout_secs);
        let reply = self.ask_confirmed::<Idn>(quick).await?;
        if let Some(was) = &self.identity {
            if *was != reply {
                return Err(StepError::Fatal(DriverError::Replaced {
                    was: Box::new(was.clone()),
                    now: Box::new(reply),
                }));
            }
        } else {
            tracing::info!("connected to {reply} on {}", self.connector.describe());
        }
        self.identity = Some(reply);
        self.send(Command::Cls).await?;
        let integration = self.ask_confirmed::<MeasInt>(quick).await?;
        self.integration = integration;
        let pos = self.ask::<GoniAngl>(quick).await?;
        self.position = pos;
        if pos.is_none() {
            self.home().await?;
        }
        Ok(())
    }

    fn conn_mut(&mut self) -> Result<&mut Connection<C::Io>, StepError> {
        self.conn.as_mut().ok_or_else(|| {
            StepError::Link(std::io::Error::new(
                std::io::ErrorKind::NotConnected,
                "not connected",
            ))
        })
    }

    /// Sends a command (no reply expected), abandoned on cancellation.
    async fn send(&mut self, command: Command) -> Result<(), StepError> {
        let cancel = self.cancel.clone();
        let conn = self.conn_mut()?;
        guarded(&cancel, conn.send(&command.line())).await??;
        Ok(())
    }

    /// Query `Q`, retried on timeouts and garbage (see [`Instrument::ask_retrying`]).
    async fn ask<Q: Query>(&mut self, wait: Duration) -> Result<Q::Reply, StepError> {
        self.ask_retrying(Q::TEXT, wait, Q::parse).await
    }

    /// A query whose reply must parse, retried on timeouts and garbage (not across a lost link).
    /// After a timeout or a reply that does not parse the link is resynchronised before the
    /// next attempt, so a late reply is never taken for a later query's.
    async fn ask_retrying<T>(
        &mut self,
        query: &str,
        wait: Duration,
        parse: impl Fn(&str) -> Result<T, protocol::ReplyError>,
    ) -> Result<T, StepError> {
        let mut pause = secs(self.settings.retry_initial_secs);
        let mut last = String::new();
        let mut out_of_step = false;
        // Attempts in a row in which the device said nothing at all, neither to the query nor
        // to the resynchronisation after it. After the first, the step's own time has passed
        // (its motion is over), so the next attempts wait only `timeout_secs`; after the third
        // the device is taken for silent — a dropped reply now and then does not do that
        // (three drops of query and identity in a row: p⁶), a dead device does it in seconds.
        let mut silent = 0;
        let mut heard = self.conn.as_ref().map_or(0, Connection::heard);
        for attempt in 1..=self.settings.retries {
            if attempt > 1 {
                self.recovery.retries += 1;
                tracing::info!("retrying '{query}' ({last})");
                self.pause(pause).await.map_err(StepError::Fatal)?;
                pause = (pause * 2).min(secs(self.settings.retry_max_secs));
            }
            if std::mem::take(&mut out_of_step) {
                if let Err(e) = self.resync().await? {
                    out_of_step = true;
                    last = format!("resynchronising: {e}");
                    if let LinkError::Disconnected(why) = e {
                        return Err(StepError::Link(why));
                    }
                }
                let now = self.conn.as_ref().map_or(0, Connection::heard);
                silent = if now == heard { silent + 1 } else { 0 };
                heard = now;
                if silent >= 3 {
                    return Err(StepError::Fatal(DriverError::NoResponse {
                        command: query.to_string(),
                        attempts: attempt,
                        last: format!(
                            "{last}; the device said nothing at all {silent} times in a row"
                        ),
                    }));
                }
                if out_of_step {
                    continue;
                }
            }
            let wait = if silent > 0 {
                wait.min(secs(self.settings.timeout_secs))
            } else {
                wait
            };
            let cancel = self.cancel.clone();
            let conn = self.conn_mut()?;
            // A shutdown abandons the wait (a long move may take minutes): the point is then
            // simply not journaled, and the device finishes its motion on its own.
            match guarded(&cancel, conn.query(query, wait)).await? {
                Ok(r) => match parse(&r) {
                    Ok(v) => return Ok(v),
                    // Maybe another query's line (a doubled or late reply): this query's own
                    // may still be on its way, so realign before asking again.
                    Err(e) => {
                        out_of_step = true;
                        last = e.to_string();
                    }
                },
                Err(e @ (LinkError::Disconnected(_) | LinkError::Unsendable(_))) => {
                    return Err(e.into())
                }
                Err(e @ LinkError::Timeout(_)) => {
                    out_of_step = true;
                    last = e.to_string();
                }
                Err(e) => last = e.to_string(),
            }
        }
        Err(StepError::Fatal(DriverError::NoResponse {
            command: query.to_string(),
            attempts: self.settings.retries,
            last,
        }))
    }

    /// See [`Connection::resync`]; waits `timeout_secs`: `*IDN?` is answered at once, and the
    /// step that timed out has already waited as long as its motion or exposure may take (a
    /// 120 s wait here made one lost identity reply cost two minutes). The outer `Result` is
    /// the cancellation.
    async fn resync(&mut self) -> Result<Result<(), LinkError>, StepError> {
        let known = self.identity.clone();
        let wait = secs(self.settings.timeout_secs);
        let cancel = self.cancel.clone();
        let conn = self.conn_mut()?;
        let n = guarded(
            &cancel,
            conn.resync(
                |line| match (&known, Idn::parse(line)) {
                    (Some(k), Ok(id)) => *k == id,
                    (None, r) => r.is_ok(),
                    _ => false,
                },
                wait,
            ),
        )
        .await?;
        Ok(n.map(|n| {
            if n > 0 {
                tracing::debug!("resynchronised, {n} late line(s) discarded");
            }
        }))
    }

    /// Drains the device's error queue.
    async fn errors(&mut self) -> Result<Vec<DeviceError>, StepError> {
        let mut out = Vec::new();
        loop {
            let e = self
                .ask::<SystErr>(secs(self.settings.timeout_secs))
                .await?;
            match e {
                None => return Ok(out),
                Some(e) => {
                    out.push(e);
                    if out.len() > 64 {
                        return Ok(out);
                    }
                }
            }
        }
    }

    /// Waits for the motion expected to take `expected` seconds.
    async fn wait_motion(&mut self, expected: f64) -> Result<(), StepError> {
        let wait = self
            .settings
            .step_timeout(expected, self.settings.motion_timeout_secs);
        self.ask::<Opc>(wait).await
    }

    async fn home(&mut self) -> Result<(), StepError> {
        tracing::info!("homing the axes");
        let expected = match self.position {
            Some(p) => self.profile.move_time(p, self.profile.home),
            None => self.profile.home_secs,
        };
        self.position = None;
        self.send(Command::Rst).await?;
        self.integration = RESET_INTEGRATION;
        self.wait_motion(expected.max(self.profile.home_secs))
            .await?;
        // Where homing parks the axes is the device's business: read it back.
        self.position = self
            .ask::<GoniAngl>(secs(self.settings.timeout_secs))
            .await?;
        Ok(())
    }

    /// A quick query that survives a lost link: reconnects (a bounded number of times) and
    /// asks again.
    async fn ask_recovering<Q: Query>(&mut self) -> Result<Q::Reply, DriverError> {
        let mut links = 0;
        loop {
            let wait = secs(self.settings.timeout_secs);
            match self.ask_confirmed::<Q>(wait).await {
                Ok(v) => return Ok(v),
                Err(e) => {
                    links += 1;
                    self.recover(e, Q::TEXT, links).await?
                }
            }
        }
    }

    /// The device's limits (read until two replies agree: one digit changed on the line would
    /// skip or try points wrongly for the whole session).
    pub async fn limits(&mut self) -> Result<Limits, DriverError> {
        self.ask_recovering::<GoniLim>().await
    }

    /// Instrument time the device accounted so far (s), if it reports one (read until two
    /// replies agree).
    pub async fn instrument_time(&mut self) -> Result<Option<f64>, DriverError> {
        self.ask_recovering::<SystTime>().await
    }

    /// A query read until two replies agree to the character (at most `retries` extra
    /// readings): the link has no checksum, and a flipped digit still parses.
    async fn ask_confirmed<Q: Query>(&mut self, wait: Duration) -> Result<Q::Reply, StepError> {
        let query = Q::TEXT;
        let text = |r: &str| Q::parse(r).map(|_| r.trim().to_string());
        let mut seen: Vec<String> = Vec::new();
        for _ in 0..=self.settings.retries {
            let r = self.ask_retrying(query, wait, text).await?;
            if seen.contains(&r) {
                return Q::parse(&r).map_err(|e| StepError::Retry(e.to_string()));
            }
            if !seen.is_empty() {
                self.recovery.retries += 1;
                tracing::info!("'{query}': replies {seen:?} and '{r}' differ; reading again");
            }
            seen.push(r);
        }
        Err(StepError::Retry(format!(
            "'{query}': no two of the replies {seen:?} agree"
        )))
    }

    /// One more link lost without a point measured since the last: an error once there were
    /// more than `losses_in_row`.
    fn lost(&mut self, why: String) -> Result<(), DriverError> {
        self.losses += 1;
        if self.losses > self.settings.losses_in_row {
            return Err(DriverError::Failing {
                losses: self.losses,
                last: why,
            });
        }
        Ok(())
    }

    /// Handles a failed step: a lost link is reopened, unless `step` has already cost more
    /// reconnections than `reconnect_attempts` (a success does not reset that count, so a link
    /// that comes back only to fail again cannot hold one step forever); anything else is final.
    async fn recover(&mut self, e: StepError, step: &str, links: u32) -> Result<(), DriverError> {
        match e {
            StepError::Fatal(e) => Err(e),
            StepError::Retry(why) => Err(DriverError::NoResponse {
                command: step.into(),
                attempts: self.settings.retries,
                last: why,
            }),
            StepError::Link(_) if links > self.settings.reconnect_attempts => {
                Err(DriverError::Unstable {
                    command: step.into(),
                    attempts: links - 1,
                })
            }
            StepError::Link(why) => {
                tracing::warn!(
                    "{}: link lost ({why}); reconnecting",
                    self.connector.describe()
                );
                self.lost(why.to_string())?;
                self.recovery.reconnects += 1;
                self.position = None;
                self.reopen(false).await
            }
        }
    }

    /// Moves to a point and measures it.
    pub async fn measure(
        &mut self,
        ti: f64,
        phr: f64,
        tr: f64,
    ) -> Result<PointOutcome, DriverError> {
        let command = protocol::move_command(ti, phr, tr);
        let mut rehomes = 0;
        let mut repeats = 0;
        let mut links = 0;
        loop {
            if self.cancel.is_cancelled() {
                return Err(DriverError::Cancelled);
            }
            match self.try_measure(ti, phr, tr).await {
                Ok(Some(outcome)) => {
                    self.losses = 0;
                    return Ok(outcome);
                }
                // The device reset: home and repeat the point from its move.
                Ok(None) => {
                    rehomes += 1;
                    self.recovery.rehomes += 1;
                    if rehomes >= self.settings.retries {
                        return Err(DriverError::NoResponse {
                            command,
                            attempts: rehomes,
                            last: "device keeps resetting".into(),
                        });
                    }
                    tracing::warn!("device reset; re-homing and repeating ({ti}, {phr}, {tr})");
                    if let Err(e) = self.home().await {
                        links += 1;
                        self.recover(e, &command, links).await?;
                    }
                }
                Err(StepError::Retry(why)) => {
                    repeats += 1;
                    self.recovery.retries += 1;
                    if repeats >= self.settings.retries {
                        return Err(DriverError::NoResponse {
                            command,
                            attempts: repeats,
                            last: why,
                        });
                    }
                    tracing::info!("retry: repeating ({ti}, {phr}, {tr}) after {why}");
                }
                Err(e) => {
                    links += 1;
                    self.recover(e, &command, links).await?
                }
            }
        }
    }

    /// One attempt at a point: `Ok(None)` when the device turned out not homed.
    ///
    /// Whether the move was accepted is read back from `GONI:ANGL?` rather than inferred from
    /// an empty error queue: `SYST:ERR?` removes the entry it reports, so a lost reply would
    /// lose the refusal with it, and the next value would be taken at the old position.
    async fn try_measure(
        &mut self,
        ti: f64,
        phr: f64,
        tr: f64,
    ) -> Result<Option<PointOutcome>, StepError> {
        let target = [ti, phr, tr].map(protocol::round_angle);
        let at_target = |p: &[f64; 3]| p.iter().zip(&target).all(|(a, b)| (a - b).abs() <= 1.5e-3);
        let from = self.position;
        self.send(Command::Move(ti, phr, tr)).await?;
        let at = self
            .ask::<GoniAngl>(secs(self.settings.timeout_secs))
            .await?;
        let accepted = match at {
            None => {
                self.position = None;
                return Ok(None);
            }
            Some(p) => at_target(&p),
        };
        if !accepted {
            let errors = self.errors().await?;
            if let Some(e) = errors.iter().find(|e| e.class() == ErrorClass::Unreachable) {
                return Ok(Some(PointOutcome::Unreachable(e.clone())));
            }
            if errors.iter().any(|e| e.class() == ErrorClass::NotHomed) {
                self.position = None;
                return Ok(None);
            }
            // The command was mangled on the way or its refusal lost: send it again.
            return Err(StepError::Retry(format!(
                "move to ({ti}, {phr}, {tr}) not taken: {errors:?}"
            )));
        }
        self.position = Some(target);
        // Unknown start (after a reconnect): the ceiling, as before the profile was known.
        let expected = match from {
            Some(f) => self.profile.move_time(f, target),
            None => self.settings.motion_timeout_secs,
        };
        self.wait_motion(expected).await?;
        let wait = self
            .settings
            .step_timeout(self.integration, self.settings.measure_timeout_secs);
        let protocol::Reading { text, value } = self.ask::<MeasLum>(wait).await?;
        match value {
            Some(first) => {
                // Unasked lines from here to the position's reply (read by FETC?'s drain too)
                // make the value unattributable.
                let mark = self.conn.as_ref().map_or(0, Connection::unsolicited);
                let Some(q) = self.confirmed(&text).await? else {
                    return Err(StepError::Retry(format!(
                        "value {first:e} at ({ti}, {phr}, {tr}) not confirmed by FETC?"
                    )));
                };
                if !self.attributed(&at_target, mark).await? {
                    return Err(StepError::Retry(format!(
                        "value {q:e} at ({ti}, {phr}, {tr}) cannot be attributed to its query \
                         (the device sent lines it was not asked for)"
                    )));
                }
                let s = &self.settings;
                if q.is_finite() && (s.q_min..=s.q_max).contains(&q) {
                    Ok(Some(PointOutcome::Measured(q)))
                } else {
                    Ok(Some(PointOutcome::Implausible(q)))
                }
            }
            None => {
                let errors = self.errors().await?;
                if errors.iter().any(|e| e.class() == ErrorClass::NotHomed) {
                    self.position = None;
                    return Ok(None);
                }
                match errors
                    .into_iter()
                    .find(|e| e.class() == ErrorClass::Exposure)
                {
                    Some(e) => Ok(Some(PointOutcome::Exposure(e))),
                    None => Err(StepError::Retry("no value and no reason".into())),
                }
            }
        }
    }

    /// The value of a `MEAS:LUM?` reply `first`, confirmed by `FETC?`: the readings are
    /// compared as text, and a value is taken once two of them agree digit for digit (a digit
    /// flipped on the line makes a reading that occurs once; the true one comes back). `None`
    /// when no two of `retries` + 1 readings agree (the point is then measured again).
    ///
    /// What it cannot catch: the same digit flipped the same way in two replies, about
    /// p² / 25 per point for a flip rate p per reply (1.6·10⁻⁵ at a 2 % rate; a real line's
    /// rate is orders of magnitude lower, and parity catches single-bit flips before this).
    /// A device without `FETC?` (no reply and `-113` queued, found at the first try) is
    /// warned about once and its values are taken unconfirmed.
    async fn confirmed(&mut self, first: &str) -> Result<Option<f64>, StepError> {
        let value = |t: &str| MeasLum::parse(t).ok().and_then(|r| r.value);
        if self.fetch == Some(false) {
            return Ok(value(first));
        }
        let quick = secs(self.settings.timeout_secs);
        let mut seen = vec![first.to_string()];
        for _ in 0..self.settings.retries {
            let cancel = self.cancel.clone();
            let conn = self.conn_mut()?;
            match guarded(&cancel, conn.query(Fetch::TEXT, quick)).await? {
                Ok(r) => {
                    self.fetch = Some(true);
                    let r = r.trim().to_string();
                    if Fetch::parse(&r).is_err() {
                        // Noise, or another query's line: realign, read again.
                        tracing::info!("retry: FETC? answered '{r}', not a value; reading again");
                        if let Err(LinkError::Disconnected(why)) = self.resync().await? {
                            return Err(StepError::Link(why));
                        }
                    } else if seen.contains(&r) {
                        return Ok(value(&r));
                    } else {
                        tracing::info!("FETC? reads '{r}' after {seen:?}: reading again");
                        seen.push(r);
                    }
                }
                Err(e @ (LinkError::Disconnected(_) | LinkError::Unsendable(_))) => {
                    return Err(e.into())
                }
                Err(e) => {
                    let errors = self.errors().await?;
                    if self.fetch.is_some() {
                        tracing::info!("retry: FETC? got no reply ({e}); reading again");
                    }
                    if self.fetch.is_none()
                        && errors.iter().any(|e| e.code == protocol::UNDEFINED_HEADER)
                    {
                        self.fetch = Some(false);
                        tracing::warn!(
                            "{}: the instrument does not know FETC?; its values are journaled \
                             unconfirmed (a digit changed on the line would go unnoticed: \
                             consider parity = \"even\")",
                            self.connector.describe()
                        );
                        return Ok(value(first));
                    }
                    // No reading to repeat (the device reset, or lost it): measure again.
                    if errors
                        .iter()
                        .any(|e| e.code == NO_DATA || e.class() == ErrorClass::NotHomed)
                    {
                        return Ok(None);
                    }
                    if let Err(LinkError::Disconnected(why)) = self.resync().await? {
                        return Err(StepError::Link(why));
                    }
                }
            }
            self.recovery.retries += 1;
        }
        Ok(None)
    }

    /// Whether the reply just read answered the query it was taken for: the device answers in
    /// order, one line per query, so the next query's reply must come next — with no line in
    /// between, and being what that query answers here (the position the axes were sent to).
    /// An extra line anywhere before it (a doubled reply, a flood, a late answer) is caught.
    /// Not caught: an unasked line standing in for a reply that was itself lost, two faults at
    /// once on the same query.
    async fn attributed(
        &mut self,
        at_target: &impl Fn(&[f64; 3]) -> bool,
        mark: u64,
    ) -> Result<bool, StepError> {
        let quick = secs(self.settings.timeout_secs);
        let cancel = self.cancel.clone();
        let conn = self.conn_mut()?;
        let reply = guarded(&cancel, conn.query(GoniAngl::TEXT, quick)).await?;
        let clean = conn.unsolicited() == mark;
        match reply {
            Ok(r) => Ok(clean && matches!(GoniAngl::parse(&r), Ok(Some(p)) if at_target(&p))),
            Err(e @ (LinkError::Disconnected(_) | LinkError::Unsendable(_))) => Err(e.into()),
            Err(_) => {
                // Out of step: realign before the point is repeated.
                if let Err(LinkError::Disconnected(why)) = self.resync().await? {
                    return Err(StepError::Link(why));
                }
                Ok(false)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_sim::device::{Device, DeviceConfig};
    use gonio_sim::faults::FaultSpec;
    use gonio_sim::models::Model;
    use std::sync::{Arc, Mutex};

    use super::super::test_device::DuplexSim;

    fn sim(faults: &str) -> DuplexSim {
        let mut cfg = DeviceConfig::new(Model::preset("asphalt").unwrap());
        cfg.noise = 0.0;
        cfg.faults = FaultSpec::parse(faults).unwrap();
        cfg.seed = 3;
        DuplexSim {
            device: Arc::new(Mutex::new(Device::new(cfg))),
            opens: 0,
        }
    }

    fn fast() -> DriverSettings {
        DriverSettings {
            timeout_secs: 0.2,
            motion_timeout_secs: 0.5,
            measure_timeout_secs: 0.5,
            reconnect_initial_secs: 0.01,
            retry_initial_secs: 0.001,
            ..Default::default()
        }
    }

    #[tokio::test]
    async fn measures_skips_and_reports_limits() {
        let mut inst = Instrument::new(sim(""), fast(), CancellationToken::new());
        inst.connect().await.unwrap();
        assert_eq!(inst.limits().await.unwrap(), Limits::LAB);
        let truth = Model::preset("asphalt").unwrap().q(30.0, 150.0, 45.0);
        match inst.measure(30.0, 150.0, 45.0).await.unwrap() {
            PointOutcome::Measured(q) => assert!((q / truth - 1.0).abs() < 1e-6),
            other => panic!("{other:?}"),
        }
        assert!(
            matches!(inst.measure(30.0, 0.0, 31.0).await.unwrap(), PointOutcome::Unreachable(e) if e.code == 101)
        );
        assert!(
            matches!(inst.measure(86.0, 0.0, 31.0).await.unwrap(), PointOutcome::Unreachable(e) if e.code == -222)
        );
    }

    /// Drops, garbage and resets at high rates: every value still equals the truth.
    ///
    /// At these rates a reply fails one time in five, so six attempts all fail once in ~16 000
    /// queries, a few per cent of this test's runs: ten attempts make that ~1e-7, the test being
    /// about exactness under faults, not about the retry budget.
    #[tokio::test]
    async fn survives_faults_with_exact_values() {
        let mut inst = Instrument::new(
            sim("drop=0.1,garble=0.1,reset=0.05,disconnect=0.02"),
            DriverSettings {
                retries: 10,
                // At a 2 % disconnect rate per line, on top of drops and resets that break the
                // reconnection's own queries, several losses in a row are routine here.
                losses_in_row: 100,
                ..fast()
            },
            CancellationToken::new(),
        );
        inst.connect().await.unwrap();
        let m = Model::preset("asphalt").unwrap();
        for (i, tr) in (0..60).map(|i| (i, 1.0 + i as f64)) {
            let phr = (i * 3) as f64;
            match inst.measure(20.0, phr, tr).await.unwrap() {
                PointOutcome::Measured(q) => {
                    let truth = m.q(20.0, phr, tr);
                    assert!(
                        (q / truth - 1.0).abs() < 1e-6,
                        "({phr}, {tr}): {q} vs {truth}"
                    );
                }
                PointOutcome::Unreachable(_) => {
                    assert!(crate::angles::retro_angle(20.0, phr, tr) < 2.5)
                }
                other => panic!("{other:?}"),
            }
        }
        let r = inst.recovery;
        assert!(r.retries > 0 && r.rehomes > 0 && r.reconnects > 0, "{r:?}");
    }

    #[tokio::test]
    async fn a_silent_device_is_reported_not_waited_for_forever() {
        let mut inst = Instrument::new(sim("drop=1"), fast(), CancellationToken::new());
        let e = inst.connect().await.unwrap_err();
        assert!(matches!(e, DriverError::NoResponse { .. }), "{e}");
    }

    /// Issue 27, item 2: a device that flips one digit of one reply in 50 (the line stays
    /// well-formed: `3.085873E-02` may read `3.085873E-03`) had every flip journaled. With
    /// `FETC?` confirming each value, none of more than 2000 values is wrong.
    #[tokio::test]
    async fn flipped_digits_are_never_journaled() {
        let dev = sim("flip=0.02");
        let device = dev.device.clone();
        let mut inst = Instrument::new(dev, fast(), CancellationToken::new());
        inst.connect().await.unwrap();
        let m = Model::preset("asphalt").unwrap();
        let mut measured = 0;
        for ti in (0..=80).step_by(10) {
            for phr in (0..=180).step_by(15) {
                for tr in (0..=85).step_by(5) {
                    let (ti, phr, tr) = (ti as f64, phr as f64, tr as f64);
                    match inst.measure(ti, phr, tr).await.unwrap() {
                        PointOutcome::Measured(q) => {
                            let truth = m.q(ti, phr, tr);
                            assert!(
                                (q / truth - 1.0).abs() < 1e-6,
                                "({ti}, {phr}, {tr}): {q} journaled against {truth}"
                            );
                            measured += 1;
                        }
                        PointOutcome::Unreachable(_) => {}
                        other => panic!("{other:?}"),
                    }
                }
            }
        }
        let flipped = device.lock().unwrap().faults.counts.flipped;
        eprintln!("{measured} values journaled, all exact; {flipped} replies had a digit flipped");
        assert!(measured >= 2000, "{measured}");
        assert!(flipped > 200, "only {flipped} flips");
    }

    /// Issue 27, item 9: under the default settings, a device that answers nothing at
    /// connection is given up within 60 s (it took 605 s: every attempt's resynchronisation
    /// waited the 120 s motion ceiling); one garbled reply in 20 costs seconds, not minutes;
    /// a link that drops every other line fails the run with its cause within 60 s.
    #[tokio::test(start_paused = true)]
    async fn hostile_devices_end_within_a_minute_under_default_settings() {
        let defaults = || DriverSettings::default();
        let t0 = tokio::time::Instant::now();
        let mut inst = Instrument::new(sim("drop=1"), defaults(), CancellationToken::new());
        let e = inst.connect().await.unwrap_err();
        assert!(matches!(e, DriverError::NoResponse { .. }), "{e}");
        assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", t0.elapsed());

        let t0 = tokio::time::Instant::now();
        let mut inst = Instrument::new(sim("garble=0.05"), defaults(), CancellationToken::new());
        inst.connect().await.unwrap();
        for i in 0..100 {
            let o = inst
                .measure(30.0, (i % 18 * 10) as f64, 50.0)
                .await
                .unwrap();
            assert!(matches!(o, PointOutcome::Measured(_)), "{o:?}");
        }
        assert!(inst.recovery.retries > 10, "{:?}", inst.recovery);
        assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", t0.elapsed());

        let t0 = tokio::time::Instant::now();
        let mut inst = Instrument::new(sim("disconnect=0.5"), defaults(), CancellationToken::new());
        let mut ended = None;
        match inst.connect().await {
            Err(e) => ended = Some(e),
            Ok(_) => {
                for i in 0..1000 {
                    if let Err(e) = inst.measure(30.0, (i % 18 * 10) as f64, 50.0).await {
                        ended = Some(e);
                        break;
                    }
                }
            }
        }
        let e = ended.expect("the run ends");
        assert!(
            matches!(e, DriverError::Failing { .. }),
            "ends for its cause: {e}"
        );
        assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", t0.elapsed());
    }
}
