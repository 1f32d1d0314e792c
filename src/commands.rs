//! The work behind each CLI command, kept out of the binary so it is tested as a library too.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::complete::{self, Options, Warning};
use crate::formats::{bsdf, radiance, tsv, zemax};
use crate::raw::{self, Layout};
use crate::tabulate;

/// What `gonio complete` is asked to do.
#[derive(Debug, Clone)]
pub struct CompleteJob {
    /// The raw file.
    pub raw: PathBuf,
    /// Its column layout.
    pub layout: Layout,
    /// Method and grid.
    pub options: Options,
    /// Where to write the BSDF file.
    pub bsdf: Option<PathBuf>,
    /// Where to write the TSV table.
    pub tsv: Option<PathBuf>,
    /// Where to write the Zemax/Radiant BSDF in its own specular-centred coordinates.
    pub zemax: Option<PathBuf>,
    /// Where to write the Radiance XML BSDF (isotropic tensor tree).
    pub radiance: Option<PathBuf>,
    /// The material name in the Radiance file (default: [`surface_name`]'s).
    pub name: Option<String>,
    /// Compute only what this scene looks up.
    pub scene: Option<crate::scene::Scene>,
    /// Readings given on the command line (`--reading`), in the text form of
    /// [`crate::readings::parse`]; those of a `readings.txt` next to the raw file come first.
    pub readings: Vec<String>,
}

/// The readings of a completion ([`crate::readings::gather`]), as a command's error.
pub fn gather_readings(
    raw: &Path,
    flags: &[String],
) -> Result<Vec<crate::readings::Reading>, CommandError> {
    crate::readings::gather(raw, flags).map_err(|e| CommandError::Usage(e.to_string()))
}

/// Errors of a command. Input errors (bad files) are told apart so the binary exits with 2.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CommandError {
    /// The input file is unreadable or malformed.
    #[error(transparent)]
    Input(#[from] raw::ParseError),
    /// Completion failed.
    #[error(transparent)]
    Complete(#[from] complete::CompleteError),
    /// The options do not go together.
    #[error("{0}")]
    Usage(String),
    /// An output could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

impl CommandError {
    /// True when the user's input is at fault (exit code 2).
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            CommandError::Input(_)
                | CommandError::Usage(_)
                | CommandError::Complete(
                    complete::CompleteError::TooSparse { .. }
                        | complete::CompleteError::NoSignal { .. }
                )
        )
    }
}

/// The outcome of a completion, for the user.
#[derive(Debug, Clone)]
pub struct CompleteSummary {
    /// Lines to print.
    pub lines: Vec<String>,
    /// Warnings to log: the input's, then the completion's.
    pub warnings: Vec<Warning>,
}

fn write_with(path: &Path, f: impl FnOnce() -> std::io::Result<()>) -> Result<(), CommandError> {
    f().map_err(|source| CommandError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Whether `a` and `b` name the same file: the same device and inode where both exist (hard
/// links and symlinks included), else the canonical parent directory and the file name (an
/// output not written yet).
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    let (a, b) = (&crate::atomic::resolve(a), &crate::atomic::resolve(b));
    if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        return x.dev() == y.dev() && x.ino() == y.ino();
    }
    let key = |p: &Path| {
        p.canonicalize().ok().or_else(|| {
            let parent = match p.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => Path::new("."),
            };
            Some(parent.canonicalize().ok()?.join(p.file_name()?))
        })
    };
    match (key(a), key(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// Refuses outputs that would overwrite an input or one another: a completion written over
/// its raw measurements would lose them.
fn distinct_outputs(inputs: &[&Path], outputs: &[&Path]) -> Result<(), CommandError> {
    // A missing input is named first, by its reader.
    if inputs.iter().all(|p| p.exists()) {
        outputs_have_a_directory(outputs)?;
    }
    // An input that is missing is the reader's error to name; an output that is no regular
    // file (`/dev/null`, a pipe, `/dev/stdout`) is written in place and replaces nothing.
    let inputs: Vec<&Path> = inputs.iter().copied().filter(|p| p.exists()).collect();
    let outputs: Vec<&Path> = outputs
        .iter()
        .copied()
        .filter(|p| std::fs::metadata(p).map_or(true, |m| m.is_file()))
        .collect();
    for (i, o) in outputs.iter().enumerate() {
        if let Some(input) = inputs.iter().find(|p| same_file(p, o)) {
            return Err(CommandError::Usage(format!(
                "{} is an input of this command: writing an output there would overwrite it \
                 (name another output file)",
                input.display()
            )));
        }
        if let Some(other) = outputs[..i].iter().find(|p| same_file(p, o)) {
            return Err(CommandError::Usage(format!(
                "{} is named for two outputs (give each its own file)",
                other.display()
            )));
        }
    }
    Ok(())
}

/// Every output's directory must exist, checked before anything is computed: the write would
/// fail only after the whole work (exit 1, naming a temporary file), where a wrong path is the
/// user's to mend (exit 2).
fn outputs_have_a_directory(outputs: &[&Path]) -> Result<(), CommandError> {
    for o in outputs {
        let dir = match o.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if !dir.is_dir() {
            return Err(CommandError::Usage(format!(
                "cannot write {}: the directory {} does not exist",
                o.display(),
                dir.display()
            )));
        }
    }
    Ok(())
}

/// Repeated measurements of one point further apart than this (relative to their mean) are
/// warned about: ten times the 2 % noise of a good instrument.
const DUPLICATE_WARNING: f64 = 0.2;

/// Logs at debug level how long a step took (`RUST_LOG=debug`: where the time of a command
/// goes).
fn debug_time(what: &str, since: Instant) {
    tracing::debug!("{what} in {:.1} ms", since.elapsed().as_secs_f64() * 1e3);
}

/// Runs `gonio complete`.
pub fn complete_file(job: &CompleteJob) -> Result<CompleteSummary, CommandError> {
    if job.scene.is_some()
        && (job.bsdf.is_some()
            || job.zemax.is_some()
            || job.radiance.is_some()
            || job.tsv.is_none())
    {
        return Err(CommandError::Usage(
            "--scene writes a partial table: give it as --table FILE.tsv (a BSDF file's TIS \
             needs the whole hemisphere)"
                .into(),
        ));
    }
    let bsdf_path = bsdf_output(job);
    let outputs: Vec<&Path> = [&bsdf_path, &job.tsv, &job.zemax, &job.radiance]
        .into_iter()
        .flatten()
        .map(PathBuf::as_path)
        .collect();
    distinct_outputs(&[&job.raw], &outputs)?;
    let read = Instant::now();
    let text = raw::read_text(&job.raw)?;
    let samples = raw::parse_raw(&text, &job.raw, job.layout)?;
    debug_time("read the raw file", read);
    let mut input_warnings = Vec::new();
    let zeros = samples.iter().filter(|s| s.q == 0.0).count();
    if zeros > 0 && zeros < samples.len() {
        input_warnings.push(Warning::ZeroValues {
            zeros,
            input: samples.len(),
        });
    }
    if raw::ends_in_unterminated_line(&text) {
        input_warnings.push(Warning::UnterminatedLine {
            raw: job.raw.clone(),
        });
    }
    let readings = gather_readings(&job.raw, &job.readings)?;
    let started = Instant::now();
    let tab = tabulate::tabulate(&samples);
    let (done, fused) =
        complete::complete_with_readings(&tab, &job.options, job.scene.as_ref(), &readings)?;
    let elapsed = started.elapsed();
    let t = &done.table;
    let mut lines = vec![
        format!(
            "read {} samples from {} ({} added by reciprocity, {} merged as duplicates → {} nodes)",
            tab.n_input,
            job.raw.display(),
            tab.n_reciprocal,
            tab.n_merged,
            tab.samples.len()
        ),
        format!(
            "completed {}×{}×{} = {} cells{} in {:.2} ms",
            t.ti.len(),
            t.phr.len(),
            t.tr.len(),
            t.len(),
            job.scene
                .as_ref()
                .map(|s| format!(" (scene {})", s.name))
                .unwrap_or_default(),
            elapsed.as_secs_f64() * 1e3
        ),
    ];
    if !fused.is_empty() {
        lines.push(format!(
            "readings fused as measured values (table before and after, residual in units of \
             u):\n{}",
            crate::hemisphere::fusion::to_markdown(&fused).trim_end()
        ));
    }
    let summary = Instant::now();
    if let Some(w) = tab.worst_reciprocity {
        lines.push(format!(
            "largest reciprocity mismatch of the input: {:.1} % between ({}, {}, {}) and ({}, {}, {})",
            100.0 * w.relative,
            w.a.ti,
            w.a.phr,
            w.a.tr,
            w.b.ti,
            w.b.phr,
            w.b.tr
        ));
    }
    if let Some(d) = tab
        .worst_duplicate
        .filter(|d| d.relative > DUPLICATE_WARNING)
    {
        input_warnings.push(Warning::RepeatsDisagree {
            at: (d.low.ti, d.low.phr, d.low.tr),
            count: d.count,
            low: d.low.q,
            high: d.high,
        });
    }
    if let Some(n) = tab.noise {
        let hint = if n.sigma >= 0.005 && job.options.method == complete::Method::Hemisphere {
            " (--method smoothed averages it instead of reproducing it)"
        } else {
            ""
        };
        lines.push(format!("{}{hint}", n.summary()));
    }
    // ρ(θi), once: for the summary's line and the TIS of the BSDF and Zemax files.
    let rho_all = if job.scene.is_none() {
        t.rho_all()
    } else {
        Vec::new()
    };
    // The files first, then the uncertainty's line (it goes after the noise's): the files
    // they replace are held (atomic::hold) and deleted on threads of their own meanwhile, a
    // wait on the disk rather than work (12 ms for an 18 MB file here).
    let u_at = lines.len();
    std::thread::scope(|scope| {
        let release = |held: crate::atomic::Held| {
            scope.spawn(move || drop(held));
        };
        write_outputs(job, t, done.u.as_ref(), &rho_all, &mut lines, &release)?;
        if let Some(u) = &done.u {
            let line = format!(
                "{}{}",
                complete::uncertainty_summary(u),
                if job.tsv.is_some() {
                    " (the TSV's column u)"
                } else {
                    " (write it with --table)"
                }
            );
            lines.insert(u_at, line);
        }
        Ok::<(), CommandError>(())
    })?;
    debug_time("the summary and the files", summary);
    Ok(CompleteSummary {
        lines,
        warnings: input_warnings.into_iter().chain(done.warnings).collect(),
    })
}

/// The BSDF file `gonio complete` writes: the one named, or with no output named at all the raw
/// file's name with extension `.bsdf`.
fn bsdf_output(job: &CompleteJob) -> Option<PathBuf> {
    match (&job.bsdf, &job.tsv, &job.zemax, &job.radiance) {
        (None, None, None, None) => Some(job.raw.with_extension("bsdf")),
        (b, ..) => b.clone(),
    }
}

/// The summary's ρ(θi) line, then the files `gonio complete` writes, each with its `wrote`
/// line.
fn write_outputs(
    job: &CompleteJob,
    t: &crate::table::BrdfTable,
    u: Option<&crate::table::BrdfTable>,
    rho_all: &[f64],
    lines: &mut Vec<String>,
    release: &dyn Fn(crate::atomic::Held),
) -> Result<(), CommandError> {
    // Each file: the one it replaces held, written, the held one handed to `release`.
    let write = |p: &Path, f: &dyn Fn() -> std::io::Result<()>| {
        let written = Instant::now();
        let held = crate::atomic::hold(p);
        write_with(p, f)?;
        if let Some(h) = held {
            release(h);
        }
        debug_time(&format!("wrote {}", p.display()), written);
        Ok::<(), CommandError>(())
    };
    // At most about 20 values on the line (every k-th θi, and the last); the BSDF has them
    // all.
    if job.scene.is_none() {
        let step = t.ti.len().div_ceil(20).max(1);
        let rho: Vec<String> = (0..t.ti.len())
            .filter(|&i| i % step == 0 || i + 1 == t.ti.len())
            .map(|i| format!("{}: {:.4}", t.ti[i], rho_all[i]))
            .collect();
        lines.push(format!("ρ(θi): {}", rho.join(", ")));
    }
    if let Some(p) = &bsdf_output(job) {
        write(p, &|| bsdf::write_with_tis(p, t, "Measured", rho_all))?;
        lines.push(format!("wrote {}", p.display()));
    }
    if let Some(p) = &job.tsv {
        write(p, &|| tsv::write_with(p, t, u))?;
        lines.push(format!("wrote {}", p.display()));
    }
    if let Some(p) = &job.zemax {
        write(p, &|| zemax::write_with_tis(p, t, "Measured", rho_all))?;
        lines.push(format!("wrote {} (Zemax, specular-centred)", p.display()));
    }
    if let Some(p) = &job.radiance {
        let name = surface_name(&job.raw, job.name.as_deref());
        write(p, &|| radiance::write(p, t, &name))?;
        lines.push(format!(
            "wrote {} (Radiance XML BSDF, tensor tree)",
            p.display()
        ));
    }
    Ok(())
}

/// What `gonio plan` is asked to do, as given on the command line.
#[derive(Debug, Clone)]
pub struct PlanJob {
    /// `TI_MAX,TR_MAX,RETRO_MIN`.
    pub limits: String,
    /// `adaptive` or `paper`.
    pub strategy: crate::plan::Strategy,
    /// At most this many points.
    pub budget: Option<usize>,
    /// At most this much instrument time (hours).
    pub hours: Option<f64>,
    /// A built-in scene's needs instead of a strategy (`rtable`, `rl30m`).
    pub scene: Option<String>,
    /// Integration time per point (s).
    pub integration: f64,
    /// Where to write the plan (`None`: the caller prints [`PlanOutput::text`]).
    pub output: Option<PathBuf>,
}

/// A plan made by [`plan_file`].
#[derive(Debug, Clone)]
pub struct PlanOutput {
    /// Points, instrument time ordered and in nested-loop order, and the lower bound.
    pub summary: String,
    /// The plan file's text.
    pub text: String,
    /// What the completion will extrapolate (scene plans).
    pub notes: Vec<String>,
}

/// Runs `gonio plan`: checks the request, makes the ordered plan (timed with the lab
/// instrument's motion profile) and writes it if asked.
pub fn plan_file(job: &PlanJob) -> Result<PlanOutput, CommandError> {
    use crate::plan::{self, Strategy};
    let usage = |m: String| CommandError::Usage(m);
    outputs_have_a_directory(&job.output.iter().map(PathBuf::as_path).collect::<Vec<_>>())?;
    // The syntax here; the ranges in `plan::Request::check`.
    let limits = match crate::instrument::protocol::parse_limits(&job.limits) {
        Ok(l) => l,
        Err(_) => {
            return Err(usage(format!(
                "--limits '{}': expected TI_MAX,TR_MAX,RETRO_MIN",
                job.limits
            )))
        }
    };
    let integration = job.integration;
    let motors = crate::instrument::profile::MotionProfile::default();
    let request = plan::Request {
        strategy: job.strategy,
        budget: job.budget,
        hours: job.hours,
        limits,
        integration,
    };
    // The config's planner settings pass the same check.
    let budget = request
        .check(&motors)
        .map_err(|e| usage(format!("--{e}")))?;
    let (ordered, name, notes) = match &job.scene {
        Some(sc) => {
            let preset: crate::scene::Preset =
                sc.parse().map_err(|e| usage(format!("--scene: {e}")))?;
            let (points, notes) = plan::for_scene(preset, &limits);
            let ordered = plan::order(&points, &motors, integration);
            (ordered, format!("scene {sc}"), notes)
        }
        None => {
            let name = match job.strategy {
                Strategy::Paper => "paper",
                Strategy::Adaptive => "adaptive",
                Strategy::Active => "active: the seed only (its rounds are chosen while it runs)",
            };
            let ordered = plan::make(job.strategy, &limits, budget, &motors, integration);
            let mut notes = Vec::new();
            if let plan::Budget::Points(n) = budget {
                if job.strategy == Strategy::Adaptive && n > ordered.len() {
                    notes.push(format!(
                        "the adaptive plan has {} candidate points in these limits, all of \
                         them planned: fewer than the {n} asked for",
                        ordered.len()
                    ));
                }
            }
            (ordered, name.to_string(), notes)
        }
    };
    if ordered.is_empty() {
        return Err(usage("the plan has no point".into()));
    }
    // The naive order: the plan's points sorted as nested loops θi, φr, θr.
    let mut naive = ordered.clone();
    naive.sort_by(|a, b| {
        a.ti.total_cmp(&b.ti)
            .then(a.phr.total_cmp(&b.phr))
            .then(a.tr.total_cmp(&b.tr))
    });
    let t = |p: &[raw::PlanPoint]| plan::instrument_time(p, &motors, integration);
    let summary = format!(
        "{} points; instrument time {:.0} s ({:.2} h) ordered, {:.0} s in nested-loop order, \
         lower bound {:.0} s",
        ordered.len(),
        t(&ordered),
        t(&ordered) / 3600.0,
        t(&naive),
        plan::lower_bound(&ordered, &motors, integration)
    );
    let text = plan::to_text(&ordered, &format!("{name} plan: {summary}"));
    if let Some(p) = &job.output {
        write_with(p, || crate::atomic::write(p, text.as_bytes()))?;
    }
    Ok(PlanOutput {
        summary,
        text,
        notes,
    })
}

/// The surface's name in a file made from `input` (a run's raw file or table): `name` when
/// given, else the sample of the run whose directory holds `input` (its `state.json`), else
/// `input`'s file name without extension.
pub fn surface_name(input: &Path, name: Option<&str>) -> String {
    if let Some(n) = name {
        return n.to_string();
    }
    input
        .parent()
        .and_then(|dir| crate::rundir::read_state(dir).ok())
        .map(|s| s.sample)
        .filter(|s| !s.trim().is_empty())
        .unwrap_or_else(|| crate::formats::rtb::name_of(input))
}

/// What a table's axes span, when they do not cover the whole hemisphere (θi from ≤ 5° to
/// ≥ 80°, φr from ≤ 5° to ≥ 175°, θr from ≤ 5° to ≥ 80°): a scene's partial table
/// (`complete --scene`), whose lookups outside its axes would return its edge values.
/// Method and limit: the axes alone decide (a table is a full grid of its axes); a full table
/// on a grid that stops short of those bounds is taken for a partial one too.
pub fn partial_span(t: &crate::table::BrdfTable) -> Option<String> {
    let span = |a: &[f64]| {
        (
            a.first().copied().unwrap_or(0.0),
            a.last().copied().unwrap_or(0.0),
        )
    };
    let (ti, phr, tr) = (span(&t.ti), span(&t.phr), span(&t.tr));
    let full = ti.0 <= 5.0
        && ti.1 >= 80.0
        && phr.0 <= 5.0
        && phr.1 >= 175.0
        && tr.0 <= 5.0
        && tr.1 >= 80.0;
    (!full).then(|| {
        format!(
            "θi {}–{}°, φr {}–{}°, θr {}–{}°",
            ti.0, ti.1, phr.0, phr.1, tr.0, tr.1
        )
    })
}

/// Runs `gonio rtable`: the road-lighting numbers of a completed table (returned as text for
/// the terminal), and the r-table as text (`output`) and as a DIALux file (`rtb`, the surface
/// named `name`, by default after the table file).
pub fn rtable_file(
    table: &Path,
    output: Option<&Path>,
    rtb: Option<&Path>,
    name: Option<&str>,
) -> Result<String, CommandError> {
    let outputs: Vec<&Path> = [output, rtb].into_iter().flatten().collect();
    distinct_outputs(&[table], &outputs)?;
    let (t, u) =
        crate::formats::read_table_with_u(table).map_err(|e| CommandError::Usage(e.to_string()))?;
    // A scene's partial table: its r-table holds only where the table has the observer's
    // cells (θr = 89°, every φr, θi up to the r-table's last tan γ); otherwise it is refused,
    // and the output says what it is.
    let mut partial_note = String::new();
    if let Some(span) = partial_span(&t) {
        let covers = |a: &[f64], lo: f64, hi: f64| {
            a.first().is_some_and(|&f| f <= lo + 1e-9) && a.last().is_some_and(|&l| l >= hi - 1e-9)
        };
        let last_gamma = crate::road::tan_gamma()
            .last()
            .map_or(85.0, |g| g.atan().to_degrees());
        let obs = crate::road::OBSERVER_TR;
        if !(covers(&t.tr, obs, obs)
            && covers(&t.phr, 0.0, 180.0)
            && covers(&t.ti, 0.0, last_gamma))
        {
            return Err(CommandError::Usage(format!(
                "{}: a partial table ({span}) that lacks cells of the r-table (θr = {obs}°, φr \
                 0–180°, θi 0–{last_gamma:.1}°): its road numbers would be its edge values",
                table.display()
            )));
        }
        let rl_ok = covers(&t.ti, 88.76, 88.76) && covers(&t.tr, 87.71, 87.71);
        partial_note = format!(
            "note: {} is a partial table ({span}), as `complete --scene` writes: the r-table, \
             Q0, S1 and S2 are read from its cells{}\n\n",
            table.display(),
            if rl_ok {
                ""
            } else {
                "; Qd and RL are NOT (their geometry, θr = 87.71°, is outside it: the values \
                 shown are its edge values)"
            }
        );
        tracing::warn!("{}", partial_note.trim_end());
    }
    let rt = crate::road::RTable::of(&|a, b, c| t.lookup(a, b, c));
    // A table whose values where the road numbers read them are negative or not finite (an
    // edited file, or the paper method's spline swinging below zero at grazing) gives no
    // road numbers: a negative Q0 and a class would go into the lighting software.
    let bad: Vec<(f64, f64, f64)> = rt
        .tan_gamma
        .iter()
        .zip(&rt.r)
        .flat_map(|(&tg, row)| rt.beta.iter().zip(row).map(move |(&b, &r)| (b, tg, r)))
        .filter(|&(_, _, r)| !(r.is_finite() && r >= 0.0))
        .collect();
    if let Some(&(beta, tan_gamma, r)) = bad.first() {
        return Err(CommandError::Usage(format!(
            "{}: {} of the r-table's values are negative or not finite (first r·10⁴ = {r:.4} at \
             β = {beta}°, tan γ = {tan_gamma}): the table is no reflectance there, and no road \
             numbers are computed from it (a table completed by the default method has none)",
            table.display(),
            bad.len()
        )));
    }
    let ind = crate::road::Indicators::of_table(&t);
    if !(ind.q0 > 0.0 && ind.s1.is_finite() && ind.s2.is_finite()) {
        return Err(CommandError::Usage(format!(
            "{}: the table is zero where the road numbers read it (Q0 = {}, r(0, 0)·10⁴ = {}): \
             no specular factor or class can be computed from it",
            table.display(),
            ind.q0,
            rt.r[0][0]
        )));
    }
    // RL 30 m is decided only by a retroreflectometer's reading fused into the table: one in
    // the readings.txt beside it (a run directory's). A reading given to `gonio complete` only
    // as `--reading` leaves no file: RL is then listed as undecided here, the safe side.
    let readings = gather_readings(table, &[])?;
    let rl_read = readings
        .iter()
        .any(|r| r.kind == crate::readings::Kind::Rl30m);
    let ind_u = u
        .as_ref()
        .map(|u| crate::road::Indicators::uncertainty_of(&t, u).with_rl_read(rl_read));
    if let Some(p) = output {
        write_with(p, || crate::atomic::write(p, rt.to_text().as_bytes()))?;
    }
    if let Some(p) = rtb {
        let name = surface_name(table, name);
        crate::formats::rtb::write(p, &rt, ind.q0, &name).map_err(|e| {
            if e.kind() == std::io::ErrorKind::InvalidInput {
                CommandError::Usage(format!("cannot write {}: {e}", p.display()))
            } else {
                CommandError::Write {
                    path: p.to_path_buf(),
                    source: e,
                }
            }
        })?;
    }
    Ok(format!(
        "{partial_note}{}\n{}{}",
        ind.to_markdown_with(ind_u.as_ref()),
        rt.to_text(),
        readings_section(table, &t, u.as_ref(), &readings)
    ))
}

/// `gonio rtable`'s section on the readings of a `readings.txt` next to the table: each
/// reading, the table's value at its geometry (and, in a run directory whose `state.json`
/// recorded the fusion, the value before it), and the residual in units of the reading's u.
fn readings_section(
    table_path: &Path,
    t: &crate::table::BrdfTable,
    u: Option<&crate::table::BrdfTable>,
    readings: &[crate::readings::Reading],
) -> String {
    let Some(u) = u.filter(|_| !readings.is_empty()) else {
        return String::new();
    };
    let records: Vec<crate::rundir::ReadingRecord> = table_path
        .parent()
        .and_then(|d| crate::rundir::read_state(d).ok())
        .and_then(|s| s.completion)
        .map(|c| c.readings)
        .unwrap_or_default();
    let mut s = String::from(
        "\nReadings (readings.txt): the table's value at each geometry, aperture-averaged\n\
         | reading | table before fusion | table | residual (reading's u) |\n|---|---|---|---|\n",
    );
    for r in readings {
        let (v, uv) = crate::hemisphere::fusion::value_at(t, u, r);
        let before = records
            .iter()
            .find(|x| x.reading == r.to_text())
            .map_or("–".to_string(), |x| {
                format!("{:.4} ± {:.1} %", x.before, 100.0 * x.u_before)
            });
        s.push_str(&format!(
            "| `{}` | {before} | {v:.4} ± {:.1} % | {:+.2} u |\n",
            r.to_text(),
            100.0 * uv,
            (r.value / v).ln() / r.u
        ));
    }
    s
}

/// Runs `gonio plot`: the PNG plots of a completed table, with the raw measurements drawn over
/// the slices when given; returns the files written.
pub fn plot_file(
    table: &Path,
    raw_file: Option<&Path>,
    output: &Path,
) -> Result<Vec<PathBuf>, CommandError> {
    let (t, u) =
        crate::formats::read_table_with_u(table).map_err(|e| CommandError::Usage(e.to_string()))?;
    if let Some(span) = partial_span(&t) {
        return Err(CommandError::Usage(format!(
            "{}: a partial table ({span}), as `complete --scene` writes: plots of the whole \
             hemisphere and of ρ(θi) would read its missing cells as its edge values; plot the \
             full table instead",
            table.display()
        )));
    }
    let samples = match raw_file {
        Some(r) => raw::read_raw(r, Layout::Paper)?,
        None => Vec::new(),
    };
    crate::plot::write_all_with(output, &t, u.as_ref(), &samples).map_err(|e| CommandError::Write {
        path: output.to_path_buf(),
        source: std::io::Error::other(e),
    })
}

/// Runs `gonio run`: one campaign of a loaded config on a tokio runtime of its own, SIGINT and
/// SIGTERM caught before the run starts (they abandon the current point and mark the run
/// interrupted), progress as a bar when `bar`, else as log lines.
pub fn run_campaign(
    cfg: &crate::config::Config,
    campaign: &crate::config::Campaign,
    opts: crate::run::RunOptions,
    bar: bool,
) -> Result<crate::run::RunOutcome, crate::run::RunError> {
    let rt = tokio::runtime::Runtime::new().map_err(|source| crate::run::RunError::Io {
        path: PathBuf::from("tokio runtime"),
        source,
    })?;
    rt.block_on(async {
        use tokio::signal::unix::{signal, SignalKind};
        let cancel = tokio_util::sync::CancellationToken::new();
        let on_signal = cancel.clone();
        // Caught from here, not from whenever the task below first runs.
        let caught =
            signal(SignalKind::terminate()).and_then(|t| Ok((t, signal(SignalKind::interrupt())?)));
        let (mut term, mut int) = caught.map_err(|source| crate::run::RunError::Io {
            path: PathBuf::from("signal handlers"),
            source,
        })?;
        tokio::spawn(async move {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
            tracing::warn!(
                "signal received: abandoning the current point (the journal keeps every \
                 finished one), then stopping"
            );
            on_signal.cancel();
        });
        let mut progress: Box<dyn crate::progress::Progress> = if bar {
            Box::new(crate::progress::Bar::new())
        } else {
            Box::new(crate::progress::Log::new())
        };
        crate::run::run(cfg, campaign, opts, cancel, progress.as_mut()).await
    })
}

/// What `gonio runs` does.
#[derive(Debug, Clone)]
pub enum RunsAction {
    /// The filtered list.
    List,
    /// One run in full.
    Show(String),
    /// Two runs compared (every r-table cell when the flag is set).
    Compare(String, String, bool),
}

/// `gonio runs`: where the archive is, the filter (sample, campaign, since, state), the format
/// and the action.
#[derive(Debug, Clone)]
pub struct RunsJob {
    /// The config whose archive to read.
    pub config: Option<PathBuf>,
    /// Or the output directory holding it (default `runs`).
    pub output: Option<PathBuf>,
    /// Sample, campaign, since (as typed), state.
    pub filter: (
        Option<String>,
        Option<String>,
        Option<String>,
        Option<String>,
    ),
    /// How to print a list.
    pub format: crate::archive::query::Format,
    /// What to do.
    pub action: RunsAction,
}

/// The archive `gonio runs` reads: a config's, or the one in an output directory (rebuilt from
/// the directories below it when missing or unusable).
fn open_archive(
    config: Option<&Path>,
    output: Option<&Path>,
) -> Result<crate::archive::Archive, CommandError> {
    use crate::archive;
    let (path, roots) = match config {
        Some(c) => {
            let cfg =
                crate::config::Config::load(c).map_err(|e| CommandError::Usage(e.to_string()))?;
            (archive::path_of(&cfg), archive::roots_of(&cfg))
        }
        None => {
            let out = output.unwrap_or(Path::new("runs"));
            if !out.is_dir() {
                return Err(CommandError::Usage(format!(
                    "{}: no such output directory (give --output DIR or --config FILE)",
                    out.display()
                )));
            }
            let roots = std::fs::read_dir(out)
                .into_iter()
                .flatten()
                .flatten()
                .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
                .map(|e| e.path())
                .collect();
            (out.join(archive::FILE_NAME), roots)
        }
    };
    archive::Archive::open_or_rebuild(&path, &roots)
        .map(|(a, _)| a)
        .map_err(|e| CommandError::Usage(e.to_string()))
}

/// Finds a run by id (unique across campaigns), `campaign/run-id` or directory.
fn find_run(
    a: &crate::archive::Archive,
    what: &str,
) -> Result<crate::archive::RunEntry, CommandError> {
    let all = a
        .list(&Default::default())
        .map_err(|e| CommandError::Usage(e.to_string()))?;
    let wanted = std::path::absolute(what).ok();
    let hits: Vec<_> = all
        .into_iter()
        .filter(|r| {
            r.run_id == what
                || format!("{}/{}", r.campaign, r.run_id) == what
                || wanted.as_ref() == Some(&r.dir)
        })
        .collect();
    match hits.len() {
        1 => Ok(hits.into_iter().next().expect("one")),
        0 => Err(CommandError::Usage(format!(
            "no run {what:?} in the archive (`gonio runs` lists them)"
        ))),
        _ => Err(CommandError::Usage(format!(
            "run id {what:?} is in several campaigns: say which, e.g. {}/{what}",
            hits[0].campaign
        ))),
    }
}

/// Runs `gonio runs`: the text to print.
pub fn runs(job: RunsJob) -> Result<String, CommandError> {
    let archive = open_archive(job.config.as_deref(), job.output.as_deref())?;
    match job.action {
        RunsAction::List => {
            let (sample, campaign, since, state) = job.filter;
            let since = since
                .map(|s| crate::archive::query::parse_since(&s))
                .transpose()
                .map_err(CommandError::Usage)?;
            let filter = crate::archive::query::Filter {
                sample,
                campaign,
                since,
                state,
            };
            let runs = archive
                .list(&filter)
                .map_err(|e| CommandError::Usage(e.to_string()))?;
            Ok(crate::archive::query::format_list(&runs, job.format))
        }
        RunsAction::Show(run) => {
            let r = find_run(&archive, &run)?;
            Ok(match job.format {
                crate::archive::query::Format::Json => {
                    serde_json::to_string_pretty(&r).unwrap_or_default() + "\n"
                }
                _ => crate::archive::query::format_show(&r),
            })
        }
        RunsAction::Compare(a, b, all) => {
            let (a, b) = (find_run(&archive, &a)?, find_run(&archive, &b)?);
            let cells = if all { usize::MAX } else { 15 };
            crate::archive::query::format_compare(&a, &b, cells).map_err(CommandError::Usage)
        }
    }
}

/// Runs `gonio archive rebuild CONFIG`: a line saying what it holds.
pub fn archive_rebuild(config: &Path) -> Result<String, CommandError> {
    let cfg =
        crate::config::Config::load(config).map_err(|e| CommandError::Usage(e.to_string()))?;
    let (path, n) = crate::archive::rebuild(&cfg).map_err(|e| CommandError::Write {
        path: crate::archive::path_of(&cfg),
        source: std::io::Error::other(e.to_string()),
    })?;
    Ok(format!("{}: {n} runs indexed", path.display()))
}
