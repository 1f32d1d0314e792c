//! The `gonio` command line: parses arguments, sets up logging, calls into the library.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use gonio::commands::{self, CompleteJob};
use gonio::complete::{GridSpec, Method, Options};
use gonio::raw::Layout;

#[derive(Parser)]
#[command(
    name = "gonio",
    version,
    about = "Gonioreflectometer acquisition and BRDF completion"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum LayoutArg {
    /// θi φr θr q
    Paper,
    /// α β γ q (CIE 066)
    Cie066,
}

#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    /// The founding paper's Scilab method (cubic Shepard per θi, spline to 90°).
    Paper,
}

#[derive(Subcommand)]
enum Command {
    /// Complete a raw measurement file into a full table (BSDF and/or TSV).
    Complete {
        /// Raw file: one comment line, then `θi φr θr q` per line.
        raw: PathBuf,
        /// Column layout of the raw file.
        #[arg(long, value_enum, default_value = "paper")]
        layout: LayoutArg,
        /// Completion method.
        #[arg(long, value_enum, default_value = "paper")]
        method: MethodArg,
        /// Output grid: `measured` (every angle present after reciprocity, plus θi = 90).
        #[arg(long, default_value = "measured", value_parser = ["measured"])]
        grid: String,
        /// Adapted Radiant BSDF output (default: RAW with extension .bsdf when no output is given).
        #[arg(short = 'o', long = "output")]
        output: Option<PathBuf>,
        /// TSV table output (`ti phr tr q`).
        #[arg(long)]
        table: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .without_time()
        .with_target(false)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Complete {
            raw,
            layout,
            method,
            grid: _,
            output,
            table,
        } => {
            let job = CompleteJob {
                raw,
                layout: match layout {
                    LayoutArg::Paper => Layout::Paper,
                    LayoutArg::Cie066 => Layout::Cie066,
                },
                options: Options {
                    method: match method {
                        MethodArg::Paper => Method::Paper,
                    },
                    grid: GridSpec::Measured,
                },
                bsdf: output,
                tsv: table,
            };
            match commands::complete_file(&job) {
                Ok(summary) => {
                    for w in &summary.warnings {
                        tracing::warn!("{w}");
                    }
                    for l in &summary.lines {
                        println!("{l}");
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(if e.is_input_error() { 2 } else { 1 })
                }
            }
        }
    }
}
