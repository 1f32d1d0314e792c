//! The `gonio` command line: parses arguments, sets up logging, calls into the library.

use std::io::IsTerminal;
use std::process::ExitCode;

use clap::Parser;
use gonio::commands;
use gonio::config::Config;
use gonio::run::RunOptions;

mod cli;
use cli::{init_logging, Cli, Command, LogFormat};

/// `print!` / `println!` / `eprintln!` that never panic. Rust ignores SIGPIPE, so a write to
/// a closed pipe (`gonio … | head`) fails with EPIPE, and the std macros panic on it: a
/// crash with exit 101 for output nobody reads any more. What could not be written is
/// dropped; the exit code stays the command's.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

fn fail(e: &dyn std::fmt::Display, input: bool) -> ExitCode {
    errln!("error: {e}");
    ExitCode::from(if input { 2 } else { 1 })
}

/// Prints what a command gave, or its error with exit code 2 when `input` says the user's
/// input is at fault (1 otherwise).
fn finish<T, E: std::fmt::Display>(
    result: Result<T, E>,
    input: impl Fn(&E) -> bool,
    print: impl FnOnce(T),
) -> ExitCode {
    match result {
        Ok(v) => {
            print(v);
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e, input(&e)),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.log_format);
    let input = commands::CommandError::is_input_error;
    match cli.command {
        Command::Complete(args) => match args.job() {
            Ok(job) => finish(commands::complete_file(&job), input, |s| {
                s.warnings.iter().for_each(|w| tracing::warn!("{w}"));
                s.lines.iter().for_each(|l| outln!("{l}"));
            }),
            Err(e) => fail(&e, true),
        },
        Command::Plan(args) => {
            let job = commands::PlanJob::from(args);
            finish(commands::plan_file(&job), input, |plan| {
                plan.notes.iter().for_each(|n| errln!("note: {n}"));
                match &job.output {
                    Some(p) => outln!("{}\nwrote {}", plan.summary, p.display()),
                    None => out!("{}", plan.text),
                }
            })
        }
        Command::Run {
            config,
            campaign,
            resume,
            fresh,
        } => {
            let loaded = Config::load(&config).and_then(|cfg| {
                let camp = cfg.campaign(campaign.as_deref())?.clone();
                cfg.check_outputs(Some(&camp.name))?;
                Ok((cfg, camp))
            });
            let (cfg, camp) = match loaded {
                Ok(c) => c,
                Err(e) => return fail(&e, true),
            };
            let bar = std::io::stderr().is_terminal() && cli.log_format == LogFormat::Text;
            let run = commands::run_campaign(&cfg, &camp, RunOptions { resume, fresh }, bar);
            finish(
                run,
                |e| e.is_input_error(),
                |out| outln!("{}", out.summary()),
            )
        }
        Command::Rtable {
            table,
            output,
            rtb,
            name,
        } => {
            let (output, rtb, name) = (output.as_deref(), rtb.as_deref(), name.as_deref());
            let done = commands::rtable_file(&table, output, rtb, name);
            finish(done, input, |text| out!("{text}"))
        }
        Command::Plot { table, raw, output } => {
            let done = commands::plot_file(&table, raw.as_deref(), &output);
            finish(done, input, |files| {
                files.iter().for_each(|f| outln!("{}", f.display()))
            })
        }
        Command::Daemon { config } => {
            let rt = tokio::runtime::Runtime::new().expect("tokio runtime");
            let served = rt.block_on(gonio::daemon::serve(&config));
            finish(
                served,
                |e| matches!(e, gonio::daemon::DaemonError::Config(_)),
                |()| {},
            )
        }
        Command::Runs(args) => finish(commands::runs(args.into()), input, |t| out!("{t}")),
        Command::Archive {
            action: cli::ArchiveAction::Rebuild { config },
        } => finish(commands::archive_rebuild(&config), input, |t| outln!("{t}")),
        Command::Status { config, last } => finish(
            Config::load(&config),
            |_| true,
            |cfg| out!("{}", gonio::daemon::status(&cfg, last)),
        ),
    }
}
