//! `gonio-sim --pty`: serves a simulated gonioreflectometer on a pseudo-terminal and prints
//! its device path on stdout (again after every simulated reconnect).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Parser;
use gonio_sim::device::{Device, DeviceConfig};
use gonio_sim::faults::FaultSpec;
use gonio_sim::models::Model;
use gonio_sim::server::{PtySim, Speed};

#[derive(Parser)]
#[command(
    name = "gonio-sim",
    version,
    about = "Simulated 3-angle gonioreflectometer"
)]
struct Args {
    /// Serve on a pseudo-terminal (the only transport of the binary).
    #[arg(long)]
    pty: bool,
    /// Keep a symlink here pointing at the current PTY.
    #[arg(long)]
    link: Option<PathBuf>,
    /// Sample preset: asphalt, marking, marking-cusp, lambert, glossy-asphalt, concrete,
    /// marking-lorentz, marking-narrowing, wet-asphalt, hapke-asphalt, hg-asphalt, marking-beads, marking-double,
    /// marking-worn, ts-asphalt, aged-asphalt, damp-asphalt, concrete-slab, marking-thermo,
    /// marking-spray, porous-asphalt, polished-asphalt, sma-asphalt, brushed-concrete,
    /// marking-agglomerate, marking-tape, marking-profiled (gonio_sim::models::Model::PRESETS;
    /// wet-asphalt to marking-worn are held out from tuning, ts-asphalt to marking-spray are the
    /// fresh held-out set, porous-asphalt to marking-profiled the blind one).
    #[arg(long, default_value = "asphalt")]
    sample: String,
    /// Speed: `instant`, or a factor on real time (1 = real time).
    #[arg(long, default_value = "1")]
    speed: Speed,
    /// Seed of the noise and faults.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Relative measurement noise (standard deviation).
    #[arg(long, default_value_t = 0.02)]
    noise: f64,
    /// Faults, e.g. `drop=0.01,garble=0.01,reset=0.001,disconnect=0.001`.
    #[arg(long, default_value = "")]
    faults: String,
    /// Instead of serving: print what a portable retroreflectometer reads on the sample, RL 30 m
    /// in mcd·m⁻²·lx⁻¹ (the standard's apertures), with this relative noise (seeded by --seed).
    #[arg(long, value_name = "NOISE")]
    retroreflectometer: Option<f64>,
}

/// Exit codes as `gonio`'s: 2 when the arguments are at fault, 1 when serving failed. The
/// error is printed as one line (with its causes), never with a backtrace.
fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let served = check_args(&args).map_err(|e| (e, 2)).and_then(|cfg| {
        tokio::runtime::Runtime::new()
            .context("cannot start the runtime")
            .and_then(|rt| rt.block_on(serve(&args, cfg)))
            .map_err(|e| (e, 1))
    });
    match served {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err((e, code)) => {
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            std::process::ExitCode::from(code)
        }
    }
}

/// The device configuration the arguments ask for, or what is wrong with them (the `--link`
/// path included).
fn check_args(args: &Args) -> anyhow::Result<DeviceConfig> {
    if let Some(noise) = args.retroreflectometer {
        let Some(model) = Model::preset(&args.sample) else {
            bail!("unknown sample '{}'", args.sample);
        };
        if !(noise.is_finite() && (0.0..1.0).contains(&noise)) {
            bail!("--retroreflectometer takes a relative noise from 0 to 1");
        }
        println!("{:.1}", model.retroreflectometer(noise, args.seed));
        std::process::exit(0);
    }
    if !args.pty {
        bail!("nothing to serve on: pass --pty");
    }
    let Some(model) = Model::preset(&args.sample) else {
        bail!(
            "unknown sample '{}' (one of {})",
            args.sample,
            Model::PRESETS.join(", ")
        );
    };
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise must be a non-negative number");
    }
    let mut cfg = DeviceConfig::new(model);
    cfg.seed = args.seed;
    cfg.noise = args.noise;
    cfg.faults = FaultSpec::parse(&args.faults)?;
    if let Some(l) = &args.link {
        check_link(l)?;
    }
    Ok(cfg)
}

/// Serves until SIGTERM or SIGINT.
async fn serve(args: &Args, cfg: DeviceConfig) -> anyhow::Result<()> {
    // The stop signals are caught from before the device path is printed: whoever reads the
    // path may send SIGTERM at once, which must not find the default action (death, link left).
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate())?;
    let mut interrupt = signal(SignalKind::interrupt())?;
    let sim = PtySim::start(Device::new(cfg), args.speed, args.link.clone())
        .await
        .context("cannot open a pseudo-terminal")?;
    let mut paths = sim.watch_path();
    let print = |p: &Option<PathBuf>| {
        if let Some(p) = p {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{}", p.display());
            let _ = out.flush();
        }
    };
    print(&paths.borrow_and_update());
    loop {
        tokio::select! {
            _ = interrupt.recv() => break,
            _ = term.recv() => break,
            changed = paths.changed() => {
                if changed.is_err() {
                    break;
                }
                print(&paths.borrow_and_update());
            }
        }
    }
    sim.stop().await?;
    if let Some(l) = &args.link {
        let _ = std::fs::remove_file(l);
    }
    Ok(())
}

/// Refuses a `--link` path the simulator must not take: anything but a symlink there (it
/// would be deleted), a symlink to a device that exists (another simulator's live link), or a
/// directory that does not exist (the error would otherwise blame the pseudo-terminal). A
/// dangling symlink — left by a simulator that was killed — is replaced.
fn check_link(link: &std::path::Path) -> anyhow::Result<()> {
    match std::fs::symlink_metadata(link) {
        Ok(m) if !m.file_type().is_symlink() => {
            bail!(
                "--link {}: a file or directory is there; the simulator only replaces its own \
                 symlink",
                link.display()
            )
        }
        Ok(_) if link.exists() => bail!(
            "--link {}: the symlink points at {} (another simulator's pseudo-terminal?); remove \
             it if that simulator has ended",
            link.display(),
            std::fs::read_link(link).map_or_else(|_| "?".into(), |t| t.display().to_string())
        ),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let dir = match link.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => std::path::Path::new("."),
            };
            if dir.is_dir() {
                Ok(())
            } else {
                bail!(
                    "--link {}: directory {} does not exist",
                    link.display(),
                    dir.display()
                )
            }
        }
        Err(e) => bail!("--link {}: {e}", link.display()),
    }
}
