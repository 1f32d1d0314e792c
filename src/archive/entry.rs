//! One run's archive row, read from what its directory holds: `state.json` (identity, counts,
//! times, state and cause, method), the first line of `plan.txt` (where the plan came from),
//! the road-lighting table of `report.md` (Q0, S1, S2, class, Qd, RL and their u, as the report
//! prints them: 4, 3 and 1 decimals, u to 0.1 %) and the directory's file list.
//!
//! The report is parsed rather than the table recomputed: a rebuild reads a few kB per run
//! instead of a 17 MB table; the numbers are the report's, which is what a person reads.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::rundir::{self, files, RunState};

/// A value with its relative standard uncertainty (k = 1; a fraction: 0.031 is 3.1 %), when
/// the report states one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Valued {
    /// The value.
    pub value: f64,
    /// Its relative u (absent for `--method paper`, which states none, and for S2).
    pub u: Option<f64>,
}

/// The road-lighting numbers of a completed run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Road {
    /// Average luminance coefficient (sr⁻¹).
    pub q0: Option<Valued>,
    /// Specular factor.
    pub s1: Option<Valued>,
    /// Q0 / r(0,0).
    pub s2: Option<Valued>,
    /// R / N / C classes, as the report writes them (`R3 / N2 / C2`).
    pub class: Option<String>,
    /// Qd (mcd·m⁻²·lx⁻¹).
    pub qd: Option<Valued>,
    /// RL at 30 m (mcd·m⁻²·lx⁻¹).
    pub rl: Option<Valued>,
}

/// One run as the archive indexes it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunEntry {
    /// Run id (the directory name).
    pub run_id: String,
    /// Campaign.
    pub campaign: String,
    /// Sample.
    pub sample: String,
    /// The instrument's identity, once connected.
    pub instrument: Option<String>,
    /// Where the plan came from (`from plans/x.txt`, `made by the adaptive planner`).
    pub plan_source: Option<String>,
    /// Start (RFC 3339, UTC).
    pub started: String,
    /// Last update of the state.
    pub updated: String,
    /// End, once completed.
    pub finished: Option<String>,
    /// `running`, `interrupted`, `acquired`, `completed` or `failed`.
    pub state: String,
    /// Why it failed or was interrupted.
    pub cause: Option<String>,
    /// Points planned.
    pub planned: u64,
    /// Points measured.
    pub measured: u64,
    /// Points without a value.
    pub failed: u64,
    /// Points out of reach.
    pub skipped: u64,
    /// Instrument time (s).
    pub instrument_secs: f64,
    /// Wall time acquiring (s).
    pub wall_secs: f64,
    /// Driver retries.
    pub retries: u64,
    /// Reconnections.
    pub reconnects: u64,
    /// Completion method, once completed.
    pub method: Option<String>,
    /// Road-lighting numbers, once completed.
    pub road: Road,
    /// The run directory (absolute).
    pub dir: PathBuf,
    /// Every file of the run, relative to its directory (`plots/rho.png`), sorted.
    pub outputs: Vec<String>,
}

/// Why a directory gives no entry.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", dir.display())]
pub struct EntryError {
    /// The run directory.
    pub dir: PathBuf,
    /// Why its state could not be read.
    pub source: std::io::Error,
}

impl RunEntry {
    /// Reads the run in `dir`.
    pub fn read(dir: &Path) -> Result<RunEntry, EntryError> {
        let state = rundir::read_state(dir).map_err(|source| EntryError {
            dir: dir.to_path_buf(),
            source,
        })?;
        Ok(RunEntry::of(dir, &state))
    }

    /// The entry of the run in `dir` whose state is `state`.
    pub fn of(dir: &Path, s: &RunState) -> RunEntry {
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        let road = std::fs::read_to_string(dir.join(files::REPORT))
            .map(|t| parse_road(&t))
            .unwrap_or_default();
        RunEntry {
            run_id: s.run_id.clone(),
            campaign: s.campaign.clone(),
            sample: s.sample.clone(),
            instrument: s.instrument.as_ref().map(|i| i.to_string()),
            plan_source: plan_source(&dir.join(files::PLAN)),
            started: s.started.to_string(),
            updated: s.updated.to_string(),
            finished: s.finished.map(|t| t.to_string()),
            state: rundir::status_name(s.status).to_string(),
            cause: s.message.clone(),
            planned: s.planned as u64,
            measured: s.done as u64,
            failed: s.failed as u64,
            skipped: s.skipped as u64,
            instrument_secs: s.instrument_secs,
            wall_secs: s.wall_secs,
            retries: s.recovery.retries,
            reconnects: s.recovery.reconnects,
            method: s.completion.as_ref().map(|c| c.method.to_string()),
            road,
            outputs: list_files(&dir),
            dir,
        }
    }
}

/// The origin in the plan's comment line, `# plan of campaign C (N points, ORIGIN)`.
fn plan_source(plan: &Path) -> Option<String> {
    use std::io::BufRead;
    let f = std::fs::File::open(plan).ok()?;
    let mut line = String::new();
    std::io::BufReader::new(f).read_line(&mut line).ok()?;
    let inner = line.trim().strip_suffix(')')?;
    let (_, rest) = inner.split_once(" points, ")?;
    Some(rest.to_string())
}

/// Every regular file below `dir`, relative, sorted; the lock and temporary files left out.
pub fn list_files(dir: &Path) -> Vec<String> {
    fn walk(base: &Path, rel: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(base.join(rel))
            .into_iter()
            .flatten()
            .flatten()
        {
            let name = e.file_name().to_string_lossy().into_owned();
            if name == files::LOCK || name.starts_with('.') {
                continue;
            }
            let path = rel.join(&name);
            match e.file_type() {
                Ok(t) if t.is_dir() => walk(base, &path, out),
                Ok(t) if t.is_file() => out.push(path.to_string_lossy().into_owned()),
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, Path::new(""), &mut out);
    out.sort();
    out
}

/// The road-lighting table of a report (`| Q0 (…) | 0.0712 ± 3.1 % |` rows).
pub fn parse_road(report: &str) -> Road {
    let mut road = Road::default();
    for line in report.lines() {
        let cells: Vec<&str> = line.trim().trim_matches('|').split('|').collect();
        let [name, value] = cells[..] else { continue };
        let (name, value) = (name.trim(), value.trim());
        let slot = match name.split_whitespace().next() {
            Some("Q0") => &mut road.q0,
            Some("S1") => &mut road.s1,
            Some("S2") => &mut road.s2,
            Some("Qd") => &mut road.qd,
            Some("RL") => &mut road.rl,
            Some("class") => {
                if !value.starts_with("undefined") {
                    road.class = Some(value.to_string());
                }
                continue;
            }
            _ => continue,
        };
        *slot = parse_valued(value);
    }
    road
}

fn parse_valued(text: &str) -> Option<Valued> {
    let (v, u) = match text.split_once('±') {
        Some((v, u)) => (v, u.trim().strip_suffix('%').map(str::trim)),
        None => (text.split_whitespace().next().unwrap_or(""), None),
    };
    Some(Valued {
        value: v.trim().parse().ok()?,
        u: u.and_then(|u| u.parse::<f64>().ok()).map(|p| p / 100.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_road_table_reads_back() {
        let t = "| indicator | value |\n|---|---|\n\
             | Q0 (average luminance coefficient, sr⁻¹) | 0.0712 ± 3.1 % |\n\
             | S1 (specular factor) | 0.512 ± 4.0 % |\n\
             | S2 (Q0 / r(0,0)) | 1.234 |\n\
             | class (R / N / C systems) | R2 / N2 / C1 |\n\
             | Qd (diffuse, observer 2.29°, mcd·m⁻²·lx⁻¹) | 81.5 (uncertainty unbounded) |\n\
             | RL (30 m geometry, mcd·m⁻²·lx⁻¹) | 20.1 ± 12.5 % |\n";
        let r = parse_road(t);
        assert_eq!(
            r.q0,
            Some(Valued {
                value: 0.0712,
                u: Some(0.031)
            })
        );
        assert_eq!(r.s2.unwrap().u, None);
        assert_eq!(r.class.as_deref(), Some("R2 / N2 / C1"));
        assert_eq!(r.qd.unwrap().value, 81.5);
        assert_eq!(r.qd.unwrap().u, None);
        assert!((r.rl.unwrap().u.unwrap() - 0.125).abs() < 1e-12);
        assert_eq!(r.s1.unwrap().value, 0.512);
    }

    #[test]
    fn the_plan_origin_is_read_from_its_comment() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("plan.txt");
        std::fs::write(
            &p,
            "# plan of campaign a (12 points, from /x/plan (v2).txt)\n0 0 0\n",
        )
        .unwrap();
        assert_eq!(plan_source(&p).as_deref(), Some("from /x/plan (v2).txt"));
    }
}
