//! What `gonio runs` prints: the archive's runs filtered (text, CSV or JSON), one run in full,
//! and two runs compared.
//!
//! Differences are given in units of u: for a quantity with relative standard uncertainties
//! u₁ and u₂ (k = 1, the two runs independent), z = ln(v₂ / v₁) / √(u₁² + u₂²); |z| > 2 is a
//! change the uncertainties do not explain. The r-table's per-cell u is the completed table's
//! `u` column (the uncertainty of ln q) looked up at the cell's geometry — r = q·cos³γ shares
//! q's relative u; without a `u` column (`--method paper`) only the relative difference is
//! given.

use std::fmt::Write as _;
use std::path::Path;

use super::entry::{RunEntry, Valued};
use crate::rundir::files;

/// Which runs to list.
#[derive(Debug, Clone, Default)]
pub struct Filter {
    /// Only this sample.
    pub sample: Option<String>,
    /// Only this campaign.
    pub campaign: Option<String>,
    /// Only runs started at or after this time.
    pub since: Option<jiff::Timestamp>,
    /// Only runs in this state (`completed`, `failed`, …).
    pub state: Option<String>,
}

/// How to print a list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Aligned columns for a person.
    Text,
    /// Comma separated, a header line, RFC 4180 quoting.
    Csv,
    /// A JSON array of the archive's rows.
    Json,
}

/// Reads `--since`: a date (`2026-12-01`, midnight UTC) or a timestamp (`2026-12-01T08:00Z`).
pub fn parse_since(text: &str) -> Result<jiff::Timestamp, String> {
    if let Ok(t) = text.parse::<jiff::Timestamp>() {
        return Ok(t);
    }
    text.parse::<jiff::civil::Date>()
        .ok()
        .and_then(|d| {
            jiff::tz::TimeZone::UTC
                .to_timestamp(d.to_datetime(jiff::civil::Time::midnight()))
                .ok()
        })
        .ok_or_else(|| {
            format!(
                "--since {text:?}: not a date (2026-12-01) nor a timestamp (2026-12-01T08:00:00Z)"
            )
        })
}

/// The state for a person: `running` as written, unless the run's lock is free — the process
/// that wrote it died (kill -9, power cut) — which shows as `stopped (died)`.
pub fn shown_state(r: &RunEntry) -> String {
    if r.state == "running" && !crate::lockfile::is_held(&r.dir.join(files::LOCK)) {
        "stopped (died)".into()
    } else {
        r.state.clone()
    }
}

fn with_u(v: Option<Valued>, digits: usize) -> String {
    match v {
        Some(Valued { value, u: Some(u) }) => format!("{value:.digits$}±{:.1}%", 100.0 * u),
        Some(Valued { value, u: None }) => format!("{value:.digits$}"),
        None => "-".into(),
    }
}

/// The list in `format`.
pub fn format_list(runs: &[RunEntry], format: Format) -> String {
    match format {
        Format::Json => serde_json::to_string_pretty(runs).unwrap_or_default() + "\n",
        Format::Csv => {
            let mut s = String::from(
                "run_id,campaign,sample,state,started,finished,measured,failed,skipped,\
                 instrument_secs,retries,method,q0,q0_u,s1,s1_u,s2,class,qd,qd_u,rl,rl_u,dir\n",
            );
            let num = |v: Option<Valued>| (v.map(|v| v.value), v.and_then(|v| v.u));
            // Rounded at 1e-9: the report's u (0.1 %) read as a fraction prints as 0.018, not
            // 0.018000000000000002.
            let opt = |x: Option<f64>| {
                x.map(|x| ((x * 1e9).round() / 1e9).to_string())
                    .unwrap_or_default()
            };
            for r in runs {
                let (q0, q0u) = num(r.road.q0);
                let (s1, s1u) = num(r.road.s1);
                let (qd, qdu) = num(r.road.qd);
                let (rl, rlu) = num(r.road.rl);
                let fields = [
                    r.run_id.clone(),
                    r.campaign.clone(),
                    r.sample.clone(),
                    r.state.clone(),
                    r.started.clone(),
                    r.finished.clone().unwrap_or_default(),
                    r.measured.to_string(),
                    r.failed.to_string(),
                    r.skipped.to_string(),
                    r.instrument_secs.to_string(),
                    r.retries.to_string(),
                    r.method.clone().unwrap_or_default(),
                    opt(q0),
                    opt(q0u),
                    opt(s1),
                    opt(s1u),
                    opt(r.road.s2.map(|v| v.value)),
                    r.road.class.clone().unwrap_or_default(),
                    opt(qd),
                    opt(qdu),
                    opt(rl),
                    opt(rlu),
                    r.dir.display().to_string(),
                ];
                let quoted: Vec<String> = fields.iter().map(|f| csv_field(f)).collect();
                s.push_str(&quoted.join(","));
                s.push('\n');
            }
            s
        }
        Format::Text => {
            if runs.is_empty() {
                return "no run matches\n".into();
            }
            let mut rows = vec![[
                "run".to_string(),
                "campaign".into(),
                "sample".into(),
                "state".into(),
                "points".into(),
                "Q0".into(),
                "S1".into(),
                "RL".into(),
                "class".into(),
            ]];
            for r in runs {
                rows.push([
                    r.run_id.clone(),
                    r.campaign.clone(),
                    r.sample.clone(),
                    shown_state(r),
                    format!("{}/{}", r.measured, r.planned),
                    with_u(r.road.q0, 4),
                    with_u(r.road.s1, 3),
                    with_u(r.road.rl, 1),
                    r.road.class.clone().unwrap_or_else(|| "-".into()),
                ]);
            }
            let widths: Vec<usize> = (0..9)
                .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
                .collect();
            let mut s = String::new();
            for r in &rows {
                let line: Vec<String> = r
                    .iter()
                    .zip(&widths)
                    .map(|(c, w)| format!("{c:<w$}"))
                    .collect();
                s.push_str(line.join("  ").trim_end());
                s.push('\n');
            }
            s
        }
    }
}

fn csv_field(f: &str) -> String {
    if f.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", f.replace('"', "\"\""))
    } else {
        f.to_string()
    }
}

/// One run in full, as `gonio runs show` prints it.
pub fn format_show(r: &RunEntry) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "run {} of campaign {}", r.run_id, r.campaign);
    let _ = writeln!(s, "  sample:      {}", r.sample);
    let _ = writeln!(s, "  directory:   {}", r.dir.display());
    let opt = |o: &Option<String>| o.clone().unwrap_or_else(|| "-".into());
    let _ = writeln!(s, "  instrument:  {}", opt(&r.instrument));
    let _ = writeln!(s, "  plan:        {}", opt(&r.plan_source));
    let _ = writeln!(s, "  started:     {}", r.started);
    let _ = writeln!(s, "  finished:    {}", opt(&r.finished));
    let state = match &r.cause {
        Some(c) => format!("{} ({c})", shown_state(r)),
        None => shown_state(r),
    };
    let _ = writeln!(s, "  state:       {state}");
    let _ = writeln!(
        s,
        "  points:      {} planned, {} measured, {} failed, {} skipped",
        r.planned, r.measured, r.failed, r.skipped
    );
    let _ = writeln!(
        s,
        "  instrument:  {:.0} s; wall {:.1} s; {} retries, {} reconnections",
        r.instrument_secs, r.wall_secs, r.retries, r.reconnects
    );
    let _ = writeln!(s, "  method:      {}", opt(&r.method));
    let road = &r.road;
    for (name, v, d) in [
        ("Q0", road.q0, 4),
        ("S1", road.s1, 3),
        ("S2", road.s2, 3),
        ("Qd", road.qd, 1),
        ("RL", road.rl, 1),
    ] {
        let _ = writeln!(s, "  {name}:          {}", with_u(v, d));
    }
    let _ = writeln!(s, "  class:       {}", opt(&road.class));
    let _ = writeln!(s, "  files:");
    for f in &r.outputs {
        let _ = writeln!(s, "    {f}");
    }
    s
}

/// z = ln(b / a) / √(u_a² + u_b²), when both have a u and the values are positive.
pub fn z_score(a: f64, ua: Option<f64>, b: f64, ub: Option<f64>) -> Option<f64> {
    let (ua, ub) = (ua?, ub?);
    let s = (ua * ua + ub * ub).sqrt();
    (a > 0.0 && b > 0.0 && s > 0.0).then(|| (b / a).ln() / s)
}

/// "the 15" or "all 580, the".
fn shown_count(n: usize, shown: usize) -> String {
    if shown >= n {
        format!("all {n}, the")
    } else {
        format!("the {shown}")
    }
}

/// An r-table read back from `rtable.txt` (r·10⁴ as written, integers).
#[derive(Debug, Clone, PartialEq)]
pub struct RTableText {
    /// β (degrees).
    pub beta: Vec<f64>,
    /// tan γ per row.
    pub tan_gamma: Vec<f64>,
    /// r·10⁴, `r[row][column]`.
    pub r: Vec<Vec<f64>>,
}

/// Reads `rtable.txt` (the layout of [`crate::road::RTable::to_text`]); an error names the
/// file and line.
pub fn read_rtable(path: &Path) -> Result<RTableText, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut t = RTableText {
        beta: Vec::new(),
        tan_gamma: Vec::new(),
        r: Vec::new(),
    };
    for (i, line) in text.lines().enumerate() {
        let bad = |what: &str| format!("{}:{}: {what}", path.display(), i + 1);
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let mut f = line.split('\t');
        let head = f.next().unwrap_or("");
        let nums: Result<Vec<f64>, _> = f.map(str::parse::<f64>).collect();
        let nums = nums.map_err(|_| bad("not a number"))?;
        if head == "tan_gamma" {
            t.beta = nums;
        } else {
            t.tan_gamma
                .push(head.parse().map_err(|_| bad("tan γ is not a number"))?);
            if nums.len() != t.beta.len() {
                return Err(bad("not one value per β"));
            }
            t.r.push(nums);
        }
    }
    if t.beta.is_empty() || t.r.is_empty() {
        return Err(format!("{}: no r-table in it", path.display()));
    }
    Ok(t)
}

/// Per-cell relative u of a run's r-table, from its `table.tsv`'s u column (None without one).
fn rtable_u(dir: &Path, t: &RTableText) -> Option<Vec<Vec<f64>>> {
    let (_, u) = crate::formats::tsv::read_with_u(&dir.join(files::TSV)).ok()?;
    let u = u?;
    Some(
        t.tan_gamma
            .iter()
            .map(|&tg| {
                t.beta
                    .iter()
                    .map(|&b| {
                        let g = f64::atan(tg).to_degrees();
                        u.lookup(g, 180.0 - b, crate::road::OBSERVER_TR)
                    })
                    .collect()
            })
            .collect(),
    )
}

/// `gonio runs compare A B`: the road numbers side by side with z, then the r-table cells
/// (r·10⁴ of A and B, the relative difference, z when both tables state u), largest |z| (or
/// difference) first, the first `cells` of them, and how many differ by more than 2 u.
pub fn format_compare(a: &RunEntry, b: &RunEntry, cells_shown: usize) -> Result<String, String> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "A: {} / {} ({}, {})\nB: {} / {} ({}, {})\n",
        a.campaign, a.run_id, a.sample, a.state, b.campaign, b.run_id, b.sample, b.state
    );
    let _ = writeln!(
        s,
        "{:<4} {:>16} {:>16} {:>9} {:>8}",
        "", "A", "B", "B/A-1", "z (u)"
    );
    for (name, va, vb, d) in [
        ("Q0", a.road.q0, b.road.q0, 4),
        ("S1", a.road.s1, b.road.s1, 3),
        ("S2", a.road.s2, b.road.s2, 3),
        ("Qd", a.road.qd, b.road.qd, 1),
        ("RL", a.road.rl, b.road.rl, 1),
    ] {
        let (rel, z) = match (va, vb) {
            (Some(x), Some(y)) => (
                format!("{:+.1}%", 100.0 * (y.value / x.value - 1.0)),
                z_score(x.value, x.u, y.value, y.u).map_or("-".into(), |z| format!("{z:+.2}")),
            ),
            _ => ("-".into(), "-".into()),
        };
        let _ = writeln!(
            s,
            "{name:<4} {:>16} {:>16} {rel:>9} {z:>8}",
            with_u(va, d),
            with_u(vb, d)
        );
    }
    let _ = writeln!(
        s,
        "{:<4} {:>16} {:>16}",
        "class",
        a.road.class.as_deref().unwrap_or("-"),
        b.road.class.as_deref().unwrap_or("-")
    );
    let (ta, tb) = (
        read_rtable(&a.dir.join(files::RTABLE))?,
        read_rtable(&b.dir.join(files::RTABLE))?,
    );
    if ta.beta != tb.beta || ta.tan_gamma != tb.tan_gamma {
        return Err("the two r-tables are not on the same β × tan γ grid".into());
    }
    let (ua, ub) = (rtable_u(&a.dir, &ta), rtable_u(&b.dir, &tb));
    let mut cells = Vec::new();
    for (i, &tg) in ta.tan_gamma.iter().enumerate() {
        for (j, &beta) in ta.beta.iter().enumerate() {
            let (ra, rb) = (ta.r[i][j], tb.r[i][j]);
            let z = match (&ua, &ub) {
                (Some(ua), Some(ub)) => z_score(ra, Some(ua[i][j]), rb, Some(ub[i][j])),
                _ => None,
            };
            let rel = if ra > 0.0 { rb / ra - 1.0 } else { f64::NAN };
            cells.push((beta, tg, ra, rb, rel, z));
        }
    }
    let key = |c: &(f64, f64, f64, f64, f64, Option<f64>)| {
        c.5.map(f64::abs)
            .unwrap_or_else(|| if c.4.is_nan() { 0.0 } else { c.4.abs() })
    };
    cells.sort_by(|x, y| key(y).total_cmp(&key(x)));
    let beyond = cells
        .iter()
        .filter(|c| c.5.is_some_and(|z| z.abs() > 2.0))
        .count();
    let _ = writeln!(
        s,
        "\nr-table (r·10⁴, {} cells): {}",
        cells.len(),
        if ua.is_some() && ub.is_some() {
            format!(
                "{beyond} differ by more than 2 u; {} largest |z| first",
                shown_count(cells.len(), cells_shown)
            )
        } else {
            format!(
                "no u column in a table: {} largest relative differences first",
                shown_count(cells.len(), cells_shown)
            )
        }
    );
    let _ = writeln!(
        s,
        "{:>6} {:>6} {:>8} {:>8} {:>9} {:>8}",
        "β", "tan γ", "A", "B", "B/A-1", "z (u)"
    );
    for c in cells.iter().take(cells_shown) {
        let _ = writeln!(
            s,
            "{:>6} {:>6} {:>8} {:>8} {:>9} {:>8}",
            c.0,
            c.1,
            c.2,
            c.3,
            if c.4.is_nan() {
                "-".into()
            } else {
                format!("{:+.1}%", 100.0 * c.4)
            },
            c.5.map_or("-".into(), |z| format!("{z:+.2}"))
        );
    }
    Ok(s)
}
