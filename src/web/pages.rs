//! The page's HTML: the dashboard (its live parts filled by a script polling `/api/status`
//! every second), the runs list with a sample's history chart (inline SVG, drawn here), and a
//! run's page. No external resource: styles inline, the one script inline.

use std::fmt::Write as _;

use crate::archive::{RunEntry, Valued};
use crate::report_html::{escape, STYLE};

fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\
         <style>{STYLE} nav a{{margin-right:1em}} .live{{font-weight:bold}} td,th{{text-align:left}}</style></head>\
         <body><nav><a href=\"/\">dashboard</a><a href=\"/runs\">runs</a>\
         <a href=\"/metrics\">metrics</a><a href=\"/api/status\">api</a></nav>\n<h1>{}</h1>\n\
         {body}</body></html>\n",
        escape(title),
        escape(title)
    )
}

/// The dashboard: static frame, filled and refreshed by the script.
pub fn dashboard() -> String {
    let body = r#"<p>Updated <span id="now">…</span>; daemon since <span id="since">…</span>.</p>
<h2>Current runs</h2><div id="running"><p>none</p></div>
<h2>Instruments</h2><table id="instruments"></table>
<h2>Queue</h2><table id="queue"></table>
<h2>Next runs</h2><table id="campaigns"></table>
<script>
const esc = s => String(s ?? '').replace(/[&<>"']/g, c => ({'&':'&amp;','<':'&lt;','>':'&gt;','"':'&quot;',"'":'&#39;'}[c]));
const dur = s => s == null ? '–' : s < 90 ? `${Math.round(s)} s` : s < 5400 ? `${Math.round(s/60)} min` : `${(s/3600).toFixed(1)} h`;
function rows(id, head, list, cells) {
  document.getElementById(id).innerHTML = '<tr>' + head.map(h => `<th>${h}</th>`).join('') + '</tr>' +
    (list.length ? list.map(x => '<tr>' + cells(x).map(c => `<td>${c}</td>`).join('') + '</tr>').join('')
                 : `<tr><td colspan="${head.length}">none</td></tr>`);
}
async function tick() {
  try {
    const s = await (await fetch('/api/status', {cache: 'no-store'})).json();
    document.getElementById('now').textContent = s.now;
    document.getElementById('since').textContent = s.daemon_since ?? 'not running';
    const run = document.getElementById('running');
    run.innerHTML = s.running.length ? s.running.map(r => `<div class="run" data-campaign="${esc(r.campaign)}">
      <p><a href="/runs/${esc(r.campaign)}/${esc(r.run_id)}">${esc(r.campaign)} / ${esc(r.run_id)}</a> (sample ${esc(r.sample)})${r.completing ? ' — completing' : ''}</p>
      <p>points <span class="points live">${r.done}</span> measured of ${r.planned} (${r.failed} failed, ${r.skipped} skipped);
      ETA ${dur(r.eta_secs)}; retries <span class="retries">${r.retries}</span>, reconnects ${r.reconnects}</p>
      <progress max="${r.planned}" value="${r.done + r.failed + r.skipped}"></progress>
      ${r.active ? `<p class="active">active: ${esc(r.active)}</p>` : ''}</div>`).join('') : '<p>none</p>';
    rows('instruments', ['instrument', 'port', 'running'], s.instruments, i => [esc(i.name), esc(i.port), esc(i.busy ?? 'idle')]);
    rows('queue', ['instrument', 'campaign', 'why'], s.queue, q => [esc(q.instrument), esc(q.campaign), esc(q.why)]);
    rows('campaigns', ['campaign', 'sample', 'instrument', 'schedule', 'next run (' + esc(s.campaigns[0]?.timezone ?? '') + ')'], s.campaigns,
      c => [`<a href="/runs?campaign=${encodeURIComponent(c.name)}">${esc(c.name)}</a>`, `<a href="/runs?sample=${encodeURIComponent(c.sample)}">${esc(c.sample)}</a>`, esc(c.instrument), esc(c.schedule ?? '–'), esc(c.next ?? '–')]);
  } catch (e) { document.getElementById('now').textContent = 'no answer (' + e + ')'; }
}
tick(); setInterval(tick, 1000);
</script>"#;
    page("gonio", body)
}

fn with_u(v: Option<Valued>, d: usize) -> String {
    match v {
        Some(Valued { value, u: Some(u) }) => format!("{value:.d$} ± {:.1} %", 100.0 * u),
        Some(Valued { value, u: None }) => format!("{value:.d$}"),
        None => "–".into(),
    }
}

/// A sample's history of one quantity (value ± u over time) as an inline SVG.
fn history_svg(title: &str, points: &[(f64, f64, Option<f64>)]) -> String {
    let (w, h, ml, mb, mt) = (640.0, 170.0, 60.0, 24.0, 20.0);
    let t0 = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let t1 = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let lo = points
        .iter()
        .map(|p| p.1 * (1.0 - p.2.unwrap_or(0.0)))
        .fold(f64::INFINITY, f64::min);
    let hi = points
        .iter()
        .map(|p| p.1 * (1.0 + p.2.unwrap_or(0.0)))
        .fold(f64::NEG_INFINITY, f64::max);
    let pad = ((hi - lo) * 0.1).max(hi.abs() * 0.01).max(1e-12);
    let (lo, hi) = (lo - pad, hi + pad);
    let x = |t: f64| ml + (w - ml - 10.0) * if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.5 };
    let y = |v: f64| mt + (h - mt - mb) * (1.0 - (v - lo) / (hi - lo));
    let mut s = format!(
        "<svg class=\"history\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
         xmlns=\"http://www.w3.org/2000/svg\"><rect x=\"{ml}\" y=\"{mt}\" width=\"{}\" \
         height=\"{}\" fill=\"none\" stroke=\"#999\"/><text x=\"{ml}\" y=\"14\" \
         font-size=\"13\">{}</text>",
        w - ml - 10.0,
        h - mt - mb,
        escape(title)
    );
    for v in [lo + pad, (lo + hi) / 2.0, hi - pad] {
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"end\">{}</text>",
            ml - 6.0,
            y(v) + 4.0,
            crate::plot::tick_label(v.max(1e-30).log10())
        );
    }
    let path: Vec<String> = points
        .iter()
        .map(|p| format!("{:.1},{:.1}", x(p.0), y(p.1)))
        .collect();
    let _ = write!(
        s,
        "<polyline fill=\"none\" stroke=\"#0072b2\" points=\"{}\"/>",
        path.join(" ")
    );
    for p in points {
        if let Some(u) = p.2 {
            let _ = write!(
                s,
                "<line x1=\"{0:.1}\" x2=\"{0:.1}\" y1=\"{1:.1}\" y2=\"{2:.1}\" stroke=\"#0072b2\"/>",
                x(p.0),
                y(p.1 * (1.0 + u)),
                y(p.1 * (1.0 - u))
            );
        }
        let _ = write!(
            s,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"#0072b2\"/>",
            x(p.0),
            y(p.1)
        );
    }
    // One time label when the runs are within the same minute (two would overlap).
    let ends: &[(f64, &str)] = if t1 - t0 < 60.0 {
        &[(t0, "middle")]
    } else {
        &[(t0, "start"), (t1, "end")]
    };
    for &(t, anchor) in ends {
        let label = jiff::Timestamp::from_millisecond((t * 1e3) as i64)
            .map(|t| t.strftime("%Y-%m-%d %H:%M").to_string())
            .unwrap_or_default();
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"{anchor}\">{label} UTC</text>",
            x(t),
            h - 6.0
        );
    }
    s.push_str("</svg>");
    s
}

/// The runs list (filters as a form), and the history charts of Q0, S1 and RL ± u when the
/// list is one sample's.
pub fn runs(list: &[RunEntry], filter: &crate::archive::query::Filter) -> String {
    let v = |o: &Option<String>| escape(o.as_deref().unwrap_or(""));
    let mut b = format!(
        "<form method=\"get\" action=\"/runs\">sample <input name=\"sample\" value=\"{}\"> \
         campaign <input name=\"campaign\" value=\"{}\"> state <input name=\"state\" \
         value=\"{}\"> since <input name=\"since\" placeholder=\"2026-12-01\" value=\"{}\"> \
         <button>filter</button></form>\n",
        v(&filter.sample),
        v(&filter.campaign),
        v(&filter.state),
        filter.since.map(|t| t.to_string()).unwrap_or_default()
    );
    let samples: std::collections::BTreeSet<&str> =
        list.iter().map(|r| r.sample.as_str()).collect();
    if samples.len() == 1 {
        let sample = samples.iter().next().expect("one");
        let when = |r: &RunEntry| {
            r.started
                .parse::<jiff::Timestamp>()
                .map(|t| t.as_millisecond() as f64 / 1e3)
                .ok()
        };
        let _ = write!(b, "<h2>History of sample {}</h2>", escape(sample));
        for (name, get) in [
            (
                "Q0 (sr⁻¹)",
                (|r: &RunEntry| r.road.q0) as fn(&RunEntry) -> Option<Valued>,
            ),
            ("S1", |r: &RunEntry| r.road.s1),
            ("RL 30 m (mcd·m⁻²·lx⁻¹)", |r: &RunEntry| r.road.rl),
        ] {
            let pts: Vec<(f64, f64, Option<f64>)> = list
                .iter()
                .filter_map(|r| Some((when(r)?, get(r)?)))
                .map(|(t, v)| (t, v.value, v.u))
                .collect();
            if !pts.is_empty() {
                b.push_str(&history_svg(&format!("{name} ± u"), &pts));
                b.push('\n');
            }
        }
    }
    let _ = writeln!(
        b,
        "<h2>{} runs</h2><table id=\"runs\"><tr><th>campaign</th><th>run</th><th>sample</th>\
         <th>state</th><th>started</th><th>points</th><th>Q0</th><th>S1</th><th>RL</th>\
         <th>class</th></tr>",
        list.len()
    );
    for r in list.iter().rev() {
        let _ = writeln!(
            b,
            "<tr><td>{c}</td><td><a href=\"/runs/{c}/{id}\">{id}</a></td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}/{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&r.sample),
            escape(&crate::archive::query::shown_state(r)),
            escape(
                &r.started
                    .parse::<jiff::Timestamp>()
                    .map(|t| t.strftime("%Y-%m-%d %H:%M:%S UTC").to_string())
                    .unwrap_or_else(|_| r.started.clone())
            ),
            r.measured,
            r.planned,
            escape(&with_u(r.road.q0, 4)),
            escape(&with_u(r.road.s1, 3)),
            escape(&with_u(r.road.rl, 1)),
            escape(r.road.class.as_deref().unwrap_or("–")),
            c = escape(&r.campaign),
            id = escape(&r.run_id),
        );
    }
    b.push_str("</table>\n");
    page("Runs", &b)
}

/// A run's page: its facts, the road numbers, the r-table heat map, the plots, every file.
pub fn run(r: &RunEntry, rtable: Option<&crate::road::RTable>) -> String {
    let base = format!("/runs/{}/{}/files", escape(&r.campaign), escape(&r.run_id));
    let mut b = String::new();
    let opt = |o: &Option<String>| escape(o.as_deref().unwrap_or("–"));
    let _ = writeln!(
        b,
        "<table id=\"facts\"><tr><th>sample</th><td>{}</td></tr><tr><th>state</th><td>{}{}</td>\
         </tr><tr><th>started</th><td>{}</td></tr><tr><th>finished</th><td>{}</td></tr>\
         <tr><th>points</th><td>{} planned, {} measured, {} failed, {} skipped</td></tr>\
         <tr><th>instrument</th><td>{}</td></tr><tr><th>plan</th><td>{}</td></tr>\
         <tr><th>retries / reconnects</th><td>{} / {}</td></tr><tr><th>method</th><td>{}</td>\
         </tr></table>",
        escape(&r.sample),
        escape(&crate::archive::query::shown_state(r)),
        r.cause
            .as_ref()
            .map(|c| format!(" ({})", escape(c)))
            .unwrap_or_default(),
        escape(&r.started),
        opt(&r.finished),
        r.planned,
        r.measured,
        r.failed,
        r.skipped,
        opt(&r.instrument),
        opt(&r.plan_source),
        r.retries,
        r.reconnects,
        opt(&r.method),
    );
    if r.outputs
        .iter()
        .any(|f| f == crate::rundir::files::REPORT_HTML)
    {
        let _ = write!(
            b,
            "<p><a id=\"report\" href=\"{base}/report.html\">the full report (report.html)</a></p>"
        );
    }
    let _ = writeln!(
        b,
        "<h2>Road lighting</h2><table id=\"road\"><tr><th>Q0</th><td>{}</td></tr><tr><th>S1</th>\
         <td>{}</td></tr><tr><th>S2</th><td>{}</td></tr><tr><th>Qd</th><td>{}</td></tr>\
         <tr><th>RL</th><td>{}</td></tr><tr><th>class</th><td>{}</td></tr></table>",
        escape(&with_u(r.road.q0, 4)),
        escape(&with_u(r.road.s1, 3)),
        escape(&with_u(r.road.s2, 3)),
        escape(&with_u(r.road.qd, 1)),
        escape(&with_u(r.road.rl, 1)),
        opt(&r.road.class),
    );
    if let Some(rt) = rtable {
        b.push_str("<h2>r-table (r·10⁴)</h2>\n");
        b.push_str(&crate::report_html::rtable_html(rt));
    }
    let pngs: Vec<&String> = r.outputs.iter().filter(|f| f.ends_with(".png")).collect();
    if !pngs.is_empty() {
        b.push_str("<h2>Plots</h2>\n");
        for p in pngs {
            let _ = writeln!(
                b,
                "<figure><img class=\"plot\" alt=\"{0}\" src=\"{base}/{0}\"><figcaption>{0}\
                 </figcaption></figure>",
                escape(p)
            );
        }
    }
    b.push_str("<h2>Files</h2><ul id=\"downloads\">\n");
    for f in &r.outputs {
        let size = std::fs::metadata(r.dir.join(f))
            .map(|m| m.len())
            .unwrap_or(0);
        let _ = writeln!(
            b,
            "<li><a class=\"download\" href=\"{base}/{0}\" download>{0}</a> ({size} bytes)</li>",
            escape(f)
        );
    }
    b.push_str("</ul>\n");
    page(&format!("Run {} / {}", r.campaign, r.run_id), &b)
}
