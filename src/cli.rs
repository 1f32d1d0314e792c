//! The `gonio` command line's arguments (clap): what each command takes, with its help text.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use gonio::complete::{GridSpec, Method};
use gonio::plan::Strategy;

#[derive(Parser)]
#[command(
    name = "gonio",
    version,
    about = "Gonioreflectometer acquisition and BRDF completion"
)]
pub struct Cli {
    /// Log format on stderr.
    #[arg(long, value_enum, default_value = "text", global = true)]
    pub log_format: LogFormat,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum LayoutArg {
    /// θi φr θr q
    Paper,
    /// α β γ q (CIE 066)
    Cie066,
}

#[derive(Subcommand)]
pub enum Command {
    /// Complete a raw measurement file into a full table (BSDF and/or TSV).
    Complete(CompleteArgs),
    /// Write a measurement plan (reachable points, ordered to save motor time).
    Plan(PlanArgs),
    /// Run one acquisition campaign: measure the plan, journal every point, complete the table.
    Run {
        /// Campaign configuration (TOML).
        config: PathBuf,
        /// Which campaign (needed when the file has several).
        #[arg(long)]
        campaign: Option<String>,
        /// Continue the newest unfinished run of the campaign.
        #[arg(long, conflicts_with = "fresh")]
        resume: bool,
        /// Start a new run even if an unfinished one exists.
        #[arg(long)]
        fresh: bool,
    },
    /// Road-lighting numbers of a completed table: the CIE r-table, Q0, S1, S2, class, Qd, RL.
    Rtable {
        /// Completed table (`.bsdf`, else TSV).
        table: PathBuf,
        /// Write the r-table (r·10⁴, β × tan γ) to this file too.
        #[arg(short = 'o', long = "output")]
        output: Option<PathBuf>,
        /// Write the r-table as a DIALux r-table file (.RTB, "RTable.v1"), r·10⁴ and Q0.
        #[arg(long)]
        rtb: Option<PathBuf>,
        /// The surface name in the .RTB file (default: the run's sample when TABLE is in a run
        /// directory, else the table file's name without extension).
        #[arg(long, requires = "rtb")]
        name: Option<String>,
    },
    /// PNG plots of a completed table: θi slices (with raw points), ρ(θi), the r-table.
    Plot {
        /// Completed table (`.bsdf`, else TSV).
        table: PathBuf,
        /// The raw measurements, drawn over the slices.
        #[arg(long)]
        raw: Option<PathBuf>,
        /// Directory for the PNG files.
        #[arg(short = 'o', long = "output", default_value = "plots")]
        output: PathBuf,
    },
    /// Run the config's scheduled campaigns until SIGTERM (SIGHUP reloads the config).
    Daemon {
        /// Campaign configuration (TOML) with `schedule` keys.
        config: PathBuf,
    },
    /// List the archive's runs (filters combine), show one, or compare two.
    Runs(RunsArgs),
    /// The run archive: `gonio archive rebuild CONFIG` makes it anew from the run directories.
    Archive {
        #[command(subcommand)]
        action: ArchiveAction,
    },
    /// Show the daemon, each campaign's next run and its last runs.
    Status {
        /// Campaign configuration (TOML).
        config: PathBuf,
        /// How many past runs to show per campaign.
        #[arg(long, default_value_t = 5)]
        last: usize,
    },
}

/// `gonio archive`'s actions.
#[derive(Subcommand)]
pub enum ArchiveAction {
    /// Recreate `<output>/archive.sqlite` from the run directories of CONFIG.
    Rebuild {
        /// Campaign configuration (TOML): its output directory and campaigns.
        config: PathBuf,
    },
}

/// `gonio runs`' arguments.
#[derive(Args)]
pub struct RunsArgs {
    /// `show RUN` or `compare RUN RUN` (a run id, `campaign/run-id` or a run directory);
    /// without it, the list.
    #[command(subcommand)]
    pub action: Option<RunsAction>,
    /// The config whose archive to read (its `output`).
    #[arg(long, global = true, conflicts_with = "output")]
    pub config: Option<PathBuf>,
    /// The output directory holding `archive.sqlite` (default `runs`).
    #[arg(long, global = true)]
    pub output: Option<PathBuf>,
    /// Only this sample.
    #[arg(long)]
    pub sample: Option<String>,
    /// Only this campaign.
    #[arg(long)]
    pub campaign: Option<String>,
    /// Only runs started on or after this date (`2026-12-01`) or time (`2026-12-01T08:00Z`).
    #[arg(long)]
    pub since: Option<String>,
    /// Only runs in this state: running, interrupted, acquired, completed, failed.
    #[arg(long, value_parser = ["running", "interrupted", "acquired", "completed", "failed"])]
    pub state: Option<String>,
    /// Comma-separated values, a header line first.
    #[arg(long, conflicts_with = "json")]
    pub csv: bool,
    /// A JSON array of the archive's rows.
    #[arg(long)]
    pub json: bool,
}

/// `gonio runs show|compare`.
#[derive(Subcommand)]
pub enum RunsAction {
    /// One run in full: counts, times, road numbers with u, its files.
    Show {
        /// Run id, `campaign/run-id` or run directory.
        run: String,
    },
    /// Two runs side by side: road numbers and the r-table, differences in units of u.
    Compare {
        /// The first run.
        a: String,
        /// The second run.
        b: String,
        /// Every r-table cell (default: the 15 that differ most).
        #[arg(long)]
        all: bool,
    },
}

impl From<RunsArgs> for gonio::commands::RunsJob {
    fn from(a: RunsArgs) -> Self {
        use gonio::archive::query::Format;
        gonio::commands::RunsJob {
            config: a.config,
            output: a.output,
            filter: (a.sample, a.campaign, a.since, a.state),
            format: match (a.csv, a.json) {
                (true, _) => Format::Csv,
                (_, true) => Format::Json,
                _ => Format::Text,
            },
            action: match a.action {
                None => gonio::commands::RunsAction::List,
                Some(RunsAction::Show { run }) => gonio::commands::RunsAction::Show(run),
                Some(RunsAction::Compare { a, b, all }) => {
                    gonio::commands::RunsAction::Compare(a, b, all)
                }
            },
        }
    }
}

/// `gonio complete`'s arguments.
#[derive(Args)]
pub struct CompleteArgs {
    /// Raw file: one comment line, then `θi φr θr q` per line.
    pub raw: PathBuf,
    /// Column layout of the raw file.
    #[arg(long, value_enum, default_value = "paper")]
    pub layout: LayoutArg,
    /// Completion method: `hemisphere` (gonio's default), `smoothed` (hemisphere with the
    /// measurement noise averaged: the table no longer passes through the measured values)
    /// or `paper` (the founding paper's Scilab method, reproduced).
    #[arg(long, default_value = "hemisphere", value_parser = str::parse::<Method>)]
    pub method: Method,
    /// Output grid: `measured` (every angle present after reciprocity, plus θi = 90),
    /// `adaptive`, or a uniform step in degrees from 0.25 to 45 (e.g. `1`). Without it: the
    /// method's own (`measured` for paper, `adaptive` for hemisphere and smoothed).
    #[arg(long, value_name = "GRID", value_parser = str::parse::<GridSpec>)]
    pub grid: Option<GridSpec>,
    /// Adapted Radiant BSDF output (default: RAW with extension .bsdf when no output is given).
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// TSV table output (`ti phr tr q u`: u the standard uncertainty of ln q; the paper's
    /// method, which states none, writes the first four).
    #[arg(long)]
    pub table: Option<PathBuf>,
    /// Zemax/Radiant BSDF output in the format's own coordinates (angles about the specular
    /// ray, as OpticStudio and Radiant's tools read it); -o stays the paper's adapted file.
    #[arg(long)]
    pub zemax: Option<PathBuf>,
    /// Radiance XML BSDF output (an isotropic tensor tree, for `void BSDF road 6 0 FILE.xml 0 1
    /// 0 . 0 0`).
    #[arg(long, value_name = "FILE.xml")]
    pub radiance: Option<PathBuf>,
    /// The material name in the Radiance file (default: the run's sample when RAW is in a run
    /// directory, else RAW's file name without extension).
    #[arg(long, requires = "radiance")]
    pub name: Option<String>,
    /// Compute only the cells a scene looks up: `rtable`, `rl30m` or a scene file (TOML);
    /// the partial table goes to --table.
    #[arg(long)]
    pub scene: Option<String>,
    /// A reading of another instrument fused into the table as a measured value, with its
    /// relative (`±5%`) or absolute (`±15`) standard uncertainty: `rl30m=312±5%` (RL 30 m,
    /// mcd·m⁻²·lx⁻¹), `qd=130±5%` (mcd·m⁻²·lx⁻¹) or `point=θi,φr,θr:q±u%[@entrance,observation]`
    /// (q in sr⁻¹, aperture half-widths in degrees). Repeatable; added to those of a
    /// `readings.txt` next to RAW.
    #[arg(long = "reading", value_name = "READING")]
    pub readings: Vec<String>,
}

impl CompleteArgs {
    /// The job these arguments ask for (the scene file, if any, read now).
    pub fn job(self) -> Result<gonio::commands::CompleteJob, gonio::scene::SceneError> {
        let scene = self
            .scene
            .map(|s| gonio::scene::Scene::load(&s))
            .transpose()?;
        Ok(gonio::commands::CompleteJob {
            raw: self.raw,
            layout: match self.layout {
                LayoutArg::Paper => gonio::raw::Layout::Paper,
                LayoutArg::Cie066 => gonio::raw::Layout::Cie066,
            },
            options: gonio::complete::Options {
                method: self.method,
                grid: self.grid.unwrap_or_default(),
            },
            bsdf: self.output,
            tsv: self.table,
            zemax: self.zemax,
            radiance: self.radiance,
            name: self.name,
            scene,
            readings: self.readings,
        })
    }
}

/// `gonio plan`'s arguments.
#[derive(Args)]
pub struct PlanArgs {
    /// Instrument limits: max θi, max θr, min angle from retroreflection.
    #[arg(long, default_value = "85,89,2.5")]
    pub limits: String,
    /// Strategy: `adaptive` (dense at the retro rim, specular and grazing) or `paper` (the
    /// founding paper's uniform grid).
    #[arg(long, default_value = "adaptive", value_parser = str::parse::<Strategy>)]
    pub strategy: Strategy,
    /// At most this many points.
    #[arg(long, conflicts_with = "hours")]
    pub budget: Option<usize>,
    /// At most this much instrument time (hours).
    #[arg(long)]
    pub hours: Option<f64>,
    /// Plan only what a scene needs: `rtable` (the CIE r-table observer) or `rl30m` (the
    /// road-marking RL 30 m geometry and the Qd observer).
    #[arg(long, conflicts_with_all = ["budget", "hours"], value_parser = ["rtable", "rl30m"])]
    pub scene: Option<String>,
    /// Integration time per point (s, 0.01 to 10), for the instrument-time estimate.
    #[arg(long, default_value_t = 1.0)]
    pub integration: f64,
    /// Plan file to write (default: standard output).
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
}

impl From<PlanArgs> for gonio::commands::PlanJob {
    fn from(a: PlanArgs) -> Self {
        gonio::commands::PlanJob {
            limits: a.limits,
            strategy: a.strategy,
            budget: a.budget,
            hours: a.hours,
            scene: a.scene,
            integration: a.integration,
            output: a.output,
        }
    }
}

/// Colour on stderr only when it is a terminal and `NO_COLOR` is unset or empty
/// (<https://no-color.org> convention).
fn colour_wanted(stderr_is_terminal: bool, no_color: Option<std::ffi::OsString>) -> bool {
    stderr_is_terminal && no_color.is_none_or(|v| v.is_empty())
}

/// Logs to stderr through the progress bar's writer: text (UTC time to the microsecond, no
/// target) or JSON, at
/// `info` unless `RUST_LOG` says otherwise.
pub fn init_logging(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let ansi = colour_wanted(
        std::io::IsTerminal::is_terminal(&std::io::stderr()),
        std::env::var_os("NO_COLOR"),
    );
    // Log lines go through the progress bar's writer, which lifts the bar off the terminal
    // for the line (no stale bar left above the log).
    let builder = tracing_subscriber::fmt()
        .with_writer(gonio::progress::StderrWriter)
        .with_ansi(ansi)
        .with_env_filter(filter);
    match format {
        LogFormat::Json => builder.json().init(),
        LogFormat::Text => builder.with_target(false).init(),
    }
}
