//! `report.html`: a run's report as one self-contained page — no file beside it is needed to
//! read it, so it can be mailed or archived alone, and the daemon's web page serves it as is.
//!
//! It holds what `report.md` says (the run, its completion, the road-lighting numbers with u),
//! the r-table as an HTML table shaded as a heat map (log r, the plots' colour ramp), and every
//! PNG of the run's `plots/` embedded as a base64 data URL (the slices with their u contours,
//! the u maps, ρ(θi), the r-table, the rounds). No script, no external style sheet or font.

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;

use crate::road::{IndicatorUncertainty, Indicators, RTable};
use crate::rundir::{files, RunState};

/// Escapes text for HTML element content and (double-quoted) attribute values; characters
/// outside printable ASCII become numeric references.
pub fn escape(s: &str) -> String {
    crate::formats::radiance::xml_text(s)
}

/// The page's style sheet (inline).
pub const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;color:#222;max-width:1200px}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;\
text-align:right}th{background:#f3f3f3}table.rtable td{font-size:11px;padding:1px 3px}\
img{max-width:100%;border:1px solid #ddd;margin:4px 0}h2{border-bottom:1px solid #ddd}\
.note{color:#555}";

/// The r-table as an HTML table (rows tan γ, columns β, r·10⁴), each cell shaded by log r on
/// the plots' colour ramp, light text on the dark end.
pub fn rtable_html(rt: &RTable) -> String {
    let logs: Vec<f64> =
        rt.r.iter()
            .flatten()
            .filter(|v| **v > 0.0)
            .map(|v| v.log10())
            .collect();
    let lo = logs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = (hi - lo).max(1e-9);
    let mut s = String::from("<table class=\"rtable\" id=\"rtable\"><tr><th>tan γ \\ β</th>");
    for b in &rt.beta {
        let _ = write!(s, "<th>{b}</th>");
    }
    s.push_str("</tr>\n");
    for (t, row) in rt.tan_gamma.iter().zip(&rt.r) {
        let _ = write!(s, "<tr><th>{t}</th>");
        for &v in row {
            let x = if v > 0.0 {
                (v.log10() - lo) / span
            } else {
                0.0
            };
            let c = crate::plot::ramp_rgb(x);
            let fg = if x < 0.55 { "#fff" } else { "#000" };
            let _ = write!(
                s,
                "<td style=\"background:rgb({},{},{});color:{fg}\">{v:.0}</td>",
                c.0, c.1, c.2
            );
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
    s
}

/// An `<img>` holding `png` as a data URL.
pub fn img(png: &[u8], alt: &str) -> String {
    format!(
        "<img alt=\"{}\" src=\"data:image/png;base64,{}\">",
        escape(alt),
        base64::engine::general_purpose::STANDARD.encode(png)
    )
}

/// The road numbers as an HTML table.
fn indicators_html(ind: &Indicators, u: Option<&IndicatorUncertainty>) -> String {
    let pm = |x: Option<f64>| match x {
        Some(v) if v.is_finite() => format!(" ± {:.1} %", 100.0 * v),
        Some(_) => " (uncertainty unbounded)".into(),
        None => String::new(),
    };
    let rows = [
        (
            "Q0 (average luminance coefficient, sr⁻¹)",
            format!("{:.4}{}", ind.q0, pm(u.map(|u| u.q0))),
        ),
        (
            "S1 (specular factor)",
            format!("{:.3}{}", ind.s1, pm(u.map(|u| u.s1))),
        ),
        ("S2 (Q0 / r(0,0))", format!("{:.3}", ind.s2)),
        (
            "class (R / N / C)",
            ind.classes.as_ref().map_or("undefined".into(), |c| {
                format!("{} / {} / {}", c.r, c.n, c.c)
            }),
        ),
        (
            "Qd (mcd·m⁻²·lx⁻¹)",
            format!("{:.1}{}", ind.qd, pm(u.map(|u| u.qd))),
        ),
        (
            "RL 30 m (mcd·m⁻²·lx⁻¹)",
            format!("{:.1}{}", ind.rl, pm(u.map(|u| u.rl))),
        ),
    ];
    let mut s = String::from("<table id=\"road\"><tr><th>indicator</th><th>value</th></tr>\n");
    for (k, v) in rows {
        let _ = writeln!(
            s,
            "<tr><td style=\"text-align:left\">{}</td><td>{}</td></tr>",
            escape(k),
            escape(&v)
        );
    }
    s.push_str("</table>\n");
    s
}

/// What the page is made from.
pub struct ReportInput<'a> {
    /// The run's state (completion recorded).
    pub state: &'a RunState,
    /// Road numbers of the completed table.
    pub indicators: &'a Indicators,
    /// Their u, when the method states one.
    pub indicators_u: Option<&'a IndicatorUncertainty>,
    /// The r-table.
    pub rtable: &'a RTable,
    /// ρ(θi) per θi.
    pub rho: &'a [(f64, f64)],
    /// The run directory (its `plots/` are embedded).
    pub dir: &'a Path,
}

/// The page.
pub fn render(r: &ReportInput) -> String {
    let s = r.state;
    let mut h = String::new();
    let title = format!("Run {} of campaign {}", s.run_id, s.campaign);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\
         <style>{STYLE}</style></head><body>\n<h1>{}</h1>\n",
        escape(&title),
        escape(&title)
    );
    let mut facts = vec![
        ("sample", s.sample.clone()),
        (
            "instrument",
            s.instrument.as_ref().map_or("-".into(), |i| i.to_string()),
        ),
        ("started", s.started.to_string()),
        // Written just before the run is marked completed.
        ("completed", jiff::Timestamp::now().to_string()),
        (
            "points",
            format!(
                "{} planned, {} measured, {} failed, {} skipped",
                s.planned, s.done, s.failed, s.skipped
            ),
        ),
        (
            "instrument time",
            format!(
                "{:.0} s ({:.2} h); wall {:.1} s over {} session(s)",
                s.instrument_secs,
                s.instrument_secs / 3600.0,
                s.wall_secs,
                s.sessions
            ),
        ),
        (
            "recovered",
            format!(
                "{} retries, {} reconnections, {} re-homings",
                s.recovery.retries, s.recovery.reconnects, s.recovery.rehomes
            ),
        ),
    ];
    if let Some(c) = &s.completion {
        facts.push((
            "completion",
            format!(
                "method {}, {} cells in {:.2} s",
                c.method, c.cells, c.seconds
            ),
        ));
        if let Some(n) = c.noise {
            facts.push(("noise", n.summary()));
        }
    }
    if let Some(a) = &s.active {
        facts.push(("active", a.summary()));
    }
    h.push_str("<table id=\"facts\">\n");
    for (k, v) in facts {
        let _ = writeln!(
            h,
            "<tr><th style=\"text-align:left\">{}</th><td style=\"text-align:left\">{}</td></tr>",
            escape(k),
            escape(&v)
        );
    }
    h.push_str("</table>\n<h2>Road lighting</h2>\n");
    h.push_str(&indicators_html(r.indicators, r.indicators_u));
    h.push_str(
        "<h2>CIE r-table</h2>\n<p class=\"note\">r·10⁴ at the 1° observer (θr = 89°), rows tan \
         γ, columns β (°); shaded by log r.</p>\n",
    );
    h.push_str(&rtable_html(r.rtable));
    h.push_str("<h2>Hemispherical reflectance</h2>\n<table><tr><th>θi</th><th>ρ(θi)</th></tr>");
    // Every 5° (a 1° grid has 91 rows; the ρ(θi) plot below has them all).
    for (ti, rho) in r.rho.iter().filter(|(ti, _)| (ti % 5.0).abs() < 1e-9) {
        let _ = write!(h, "<tr><td>{ti}</td><td>{rho:.4}</td></tr>");
    }
    h.push_str("</table>\n");
    if let Some(c) = s.completion.as_ref().filter(|c| !c.warnings.is_empty()) {
        h.push_str("<h2>Warnings</h2><ul>");
        for w in &c.warnings {
            let _ = write!(h, "<li>{}</li>", escape(w));
        }
        h.push_str("</ul>\n");
    }
    // Plots: the slices with their u maps beside, then the rest, in name order.
    let plots = r.dir.join(files::PLOTS);
    let mut names: Vec<String> = std::fs::read_dir(&plots)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort_by_key(|n| {
        let rank = if n.starts_with("slice-") {
            0
        } else if n.starts_with("u-") {
            1
        } else {
            2
        };
        let ti: f64 = n
            .trim_start_matches("slice-ti-")
            .trim_start_matches("u-ti-")
            .trim_end_matches(".png")
            .parse()
            .unwrap_or(0.0);
        (rank, (ti * 1000.0) as i64, n.clone())
    });
    h.push_str(
        "<h2>Plots</h2>\n<p class=\"note\">Slices: q over the projected hemisphere \
         (one log scale for the run; red: the retro hole; stippled: farther than 10° from any \
         measured direction; white lines: u = 10 %, 30 %) and the lighting plane. u maps: the \
         relative standard uncertainty of the table.</p>\n",
    );
    for n in names {
        if let Ok(png) = std::fs::read(plots.join(&n)) {
            let _ = writeln!(
                h,
                "<figure>{}<figcaption>{}</figcaption></figure>",
                img(&png, &n),
                escape(&n)
            );
        }
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_and_images_are_inline() {
        assert_eq!(
            escape("<a href=\"x\">&é"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#233;"
        );
        let tag = img(b"\x89PNG", "a<b");
        assert!(tag.starts_with("<img alt=\"a&lt;b\" src=\"data:image/png;base64,iVBORw==\""));
    }

    #[test]
    fn the_rtable_is_a_table_of_every_cell() {
        let rt = RTable::of(&|_, _, _| 0.05);
        let h = rtable_html(&rt);
        assert_eq!(
            h.matches("<td ").count(),
            rt.beta.len() * rt.tan_gamma.len()
        );
        assert_eq!(h.matches("<tr>").count(), rt.tan_gamma.len() + 1);
    }
}
