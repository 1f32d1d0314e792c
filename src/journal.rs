//! Append-only, fsynced journals of a run: nothing measured is ever lost.
//!
//! - `raw.txt`: the instrument's own 4-column format (one comment line, then `θi φr θr q`),
//!   one line appended and fsynced per measured point, before the instrument moves on.
//! - `failed.txt`: points that produced no value (`θi φr θr status reason`), same discipline,
//!   so that a resumed run does not try them again.
//!
//! On reopening, a last line without its newline (a crash mid-write) is a torn line: it is cut
//! off the journal, kept verbatim in `<journal>.torn`, and reported. A malformed line that is
//! not the last one is an error: gonio never rewrites what it cannot explain.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::raw::{self, Layout, PlanPoint, Sample};

/// A journal that cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JournalError {
    /// I/O on the journal.
    #[error("{path}: {source}")]
    Io {
        /// The journal.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line in the middle of the journal does not parse.
    #[error(transparent)]
    Corrupt(#[from] raw::ParseError),
}

/// An append-only journal file.
pub struct Journal {
    path: PathBuf,
    file: File,
}

/// What reopening a journal found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recovered {
    /// The data lines (comments and blank lines left out), each with its 1-based line number
    /// in the file, for errors that point at the right line.
    pub lines: Vec<(usize, String)>,
    /// A torn last line that was cut off (kept in `<journal>.torn`).
    pub torn: Option<String>,
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> JournalError + '_ {
    move |source| JournalError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl Journal {
    /// Creates a journal with its comment line, durably (file and directory fsynced).
    pub fn create(path: &Path, header: &str) -> Result<Journal, JournalError> {
        let e = io_err(path);
        let mut file = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(path)
            .map_err(&e)?;
        writeln!(file, "# {header}").map_err(&e)?;
        file.sync_all().map_err(&e)?;
        crate::atomic::sync_dir(path.parent().unwrap_or(Path::new("."))).map_err(&e)?;
        Ok(Journal {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Reopens a journal for appending, cutting off a torn last line.
    pub fn reopen(path: &Path) -> Result<(Journal, Recovered), JournalError> {
        let e = io_err(path);
        let bytes = std::fs::read(path).map_err(&e)?;
        let mut rec = Recovered::default();
        let good_len = match bytes.iter().rposition(|&b| b == b'\n') {
            Some(i) => i + 1,
            None => 0,
        };
        if good_len < bytes.len() {
            let torn = String::from_utf8_lossy(&bytes[good_len..]).into_owned();
            let keep = path.with_extension("txt.torn");
            let mut f = OpenOptions::new()
                .create(true)
                .append(true)
                .open(&keep)
                .map_err(&e)?;
            f.write_all(&bytes[good_len..]).map_err(&e)?;
            f.write_all(b"\n").map_err(&e)?;
            f.sync_all().map_err(&e)?;
            let file = OpenOptions::new().write(true).open(path).map_err(&e)?;
            file.set_len(good_len as u64).map_err(&e)?;
            file.sync_all().map_err(&e)?;
            rec.torn = Some(torn);
        }
        let text = String::from_utf8_lossy(&bytes[..good_len]);
        rec.lines = text
            .lines()
            .enumerate()
            .skip(1)
            .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'))
            .map(|(i, l)| (i + 1, l.to_string()))
            .collect();
        let file = OpenOptions::new().append(true).open(path).map_err(&e)?;
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
            },
            rec,
        ))
    }

    /// Appends one line and fsyncs it.
    pub fn append(&mut self, line: &str) -> Result<(), JournalError> {
        let e = io_err(&self.path);
        debug_assert!(!line.contains('\n'));
        // One write call per line: with O_APPEND a crash leaves at most the last line torn.
        self.file
            .write_all(format!("{line}\n").as_bytes())
            .map_err(&e)?;
        self.file.sync_data().map_err(e)
    }
}

/// Why a plan point has no value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoValue {
    /// The instrument cannot reach it.
    Skipped,
    /// The instrument could not measure it.
    Failed,
}

impl NoValue {
    fn as_str(self) -> &'static str {
        match self {
            NoValue::Skipped => "skipped",
            NoValue::Failed => "failed",
        }
    }
}

/// A line of `failed.txt`.
pub fn failed_line(p: &PlanPoint, status: NoValue, reason: &str) -> String {
    let reason: String = reason
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    format!(
        "{}\t{}\t{}\t{}\t{}",
        p.ti,
        p.phr,
        p.tr,
        status.as_str(),
        reason
    )
}

/// Parses `raw.txt` lines recovered from a journal (errors name each line's own number).
pub fn parse_samples(path: &Path, lines: &[(usize, String)]) -> Result<Vec<Sample>, JournalError> {
    let mut out = Vec::with_capacity(lines.len());
    for (n, l) in lines {
        let one = raw::parse_raw(&format!("#\n{l}\n"), path, Layout::Paper)
            .map_err(|e| raw::ParseError::new(path, e.line.map(|_| *n), e.message))?;
        out.extend(one);
    }
    Ok(out)
}

/// Parses `failed.txt` lines: the points and their status.
pub fn parse_failed(
    path: &Path,
    lines: &[(usize, String)],
) -> Result<Vec<(PlanPoint, NoValue)>, JournalError> {
    lines
        .iter()
        .map(|(n, l)| {
            let f: Vec<&str> = l.splitn(5, '\t').collect();
            let bad =
                || raw::ParseError::new(path, Some(*n), format!("not a failed-point line: '{l}'"));
            if f.len() < 4 {
                return Err(bad().into());
            }
            let num = |s: &str| s.parse::<f64>().map_err(|_| bad());
            let status = match f[3] {
                "skipped" => NoValue::Skipped,
                "failed" => NoValue::Failed,
                _ => return Err(bad().into()),
            };
            Ok((
                PlanPoint {
                    ti: num(f[0])?,
                    phr: num(f[1])?,
                    tr: num(f[2])?,
                },
                status,
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torn_line_is_cut_and_kept() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("raw.txt");
        let mut j = Journal::create(&p, "test").unwrap();
        j.append("10\t0\t20\t1e-2").unwrap();
        drop(j);
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"20\t0\t3").unwrap();
        drop(f);
        let (mut j, rec) = Journal::reopen(&p).unwrap();
        assert_eq!(rec.lines, vec![(2, "10\t0\t20\t1e-2".to_string())]);
        assert_eq!(rec.torn.as_deref(), Some("20\t0\t3"));
        assert_eq!(
            std::fs::read_to_string(d.path().join("raw.txt.torn")).unwrap(),
            "20\t0\t3\n"
        );
        j.append("20\t0\t30\t2e-2").unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text, "# test\n10\t0\t20\t1e-2\n20\t0\t30\t2e-2\n");
        let s = parse_samples(&p, &Journal::reopen(&p).unwrap().1.lines).unwrap();
        assert_eq!(s.len(), 2);
    }

    #[test]
    fn failed_lines_round_trip() {
        let p = PlanPoint {
            ti: 40.0,
            phr: 0.0,
            tr: 41.0,
        };
        let l = failed_line(
            &p,
            NoValue::Skipped,
            "101,\"Position inside the retroreflection cone\"",
        );
        let back = parse_failed(Path::new("f"), &[(2, l)]).unwrap();
        assert_eq!(back, vec![(p, NoValue::Skipped)]);
        assert!(parse_failed(Path::new("f"), &[(2, "x".into())]).is_err());
    }

    /// Issue 28: errors named the line counted among data lines only (comment and blank lines
    /// left out), so a bad line after a comment was pointed at one line too early.
    #[test]
    fn errors_name_the_journal_line_past_comments_and_blanks() {
        let d = tempfile::tempdir().unwrap();
        for (name, body) in [
            (
                "raw.txt",
                "# raw\n10\t0\t20\t1e-2\n# a note\n\n20\t0\t30\tx\n",
            ),
            (
                "failed.txt",
                "# failed\n10\t0\t20\tskipped\twhy\n# a note\n\nbad line\n",
            ),
        ] {
            let p = d.path().join(name);
            std::fs::write(&p, body).unwrap();
            let (_, rec) = Journal::reopen(&p).unwrap();
            let e = if name == "raw.txt" {
                parse_samples(&p, &rec.lines).unwrap_err()
            } else {
                parse_failed(&p, &rec.lines).unwrap_err()
            };
            assert!(e.to_string().contains(&format!("{name}:5:")), "{e}");
        }
    }
}
