//! Progress of an acquisition: a bar with ETA on a terminal, plain log lines otherwise.

use std::io::Write;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::rundir::RunState;

/// Receives progress of a run.
pub trait Progress: Send {
    /// The run starts (or resumes) with `already` of `total` points settled.
    fn begin(&mut self, total: u64, already: u64);
    /// After every point.
    fn update(&mut self, state: &RunState);
    /// Acquisition over.
    fn end(&mut self);
}

/// Nothing shown.
pub struct Silent;

impl Progress for Silent {
    fn begin(&mut self, _: u64, _: u64) {}
    fn update(&mut self, _: &RunState) {}
    fn end(&mut self) {}
}

/// The bar on screen, if any: log lines are written around it (see [`StderrWriter`]).
static ACTIVE: Mutex<Option<indicatif::ProgressBar>> = Mutex::new(None);

/// A `tracing` writer for stderr that lifts the progress bar (when one is shown) off the
/// terminal while a log line is written and redraws it below, so no stale bar line is left
/// among the log lines. Each log event arrives as one `write`, so a line is never split.
///
/// A line that cannot be written (stderr a closed pipe: `gonio run … 2>&1 | head`) is
/// dropped and reported written: on an error `tracing-subscriber` prints a complaint with
/// `eprintln!`, which panics on the same closed pipe and would end the acquisition. The run
/// goes on without its log; its journal, state and report are files, not stderr.
#[derive(Debug, Clone, Copy, Default)]
pub struct StderrWriter;

impl Write for StderrWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let bar = ACTIVE.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let _ = match bar {
            Some(b) if !b.is_finished() => b.suspend(|| std::io::stderr().write_all(buf)),
            _ => std::io::stderr().write_all(buf),
        };
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let _ = std::io::stderr().flush();
        Ok(())
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for StderrWriter {
    type Writer = StderrWriter;

    fn make_writer(&'a self) -> Self::Writer {
        StderrWriter
    }
}

/// An indicatif bar: points, ETA, instrument time. Hidden until the run begins, cleared when
/// the acquisition ends.
pub struct Bar(indicatif::ProgressBar);

impl Bar {
    /// A bar on stderr.
    pub fn new() -> Self {
        let bar = indicatif::ProgressBar::hidden();
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} points, ETA {eta} {msg}",
            )
            .expect("valid template"),
        );
        Bar(bar)
    }
}

impl Default for Bar {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress for Bar {
    fn begin(&mut self, total: u64, already: u64) {
        self.0.set_length(total);
        self.0.set_position(already);
        self.0.reset_eta();
        self.0
            .set_draw_target(indicatif::ProgressDrawTarget::stderr());
        *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = Some(self.0.clone());
    }

    fn update(&mut self, s: &RunState) {
        self.0.set_position((s.done + s.failed + s.skipped) as u64);
        self.0.set_message(format!(
            "(failed {}, skipped {}, instrument {:.0} s)",
            s.failed, s.skipped, s.instrument_secs
        ));
    }

    fn end(&mut self) {
        self.0.finish_and_clear();
        ACTIVE.lock().unwrap_or_else(|e| e.into_inner()).take();
    }
}

/// Log lines every 10 % or 30 s.
pub struct Log {
    total: u64,
    last: Instant,
    last_pct: u64,
}

impl Log {
    /// A logger.
    pub fn new() -> Self {
        Log {
            total: 0,
            last: Instant::now(),
            last_pct: 0,
        }
    }
}

impl Default for Log {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress for Log {
    fn begin(&mut self, total: u64, already: u64) {
        self.total = total;
        tracing::info!(total, already, "acquisition starts");
    }

    fn update(&mut self, s: &RunState) {
        let n = (s.done + s.failed + s.skipped) as u64;
        let pct = (n * 100).checked_div(self.total).unwrap_or(100);
        if pct >= self.last_pct + 10 || self.last.elapsed() > Duration::from_secs(30) {
            self.last_pct = pct - pct % 10;
            self.last = Instant::now();
            tracing::info!(
                points = n,
                total = self.total,
                failed = s.failed,
                skipped = s.skipped,
                instrument_secs = format!("{:.0}", s.instrument_secs),
                "progress {pct} %"
            );
        }
    }

    fn end(&mut self) {}
}
