//! `report.md`: what the run measured, how it was completed, its road-lighting numbers.

use super::*;

/// The report's section on an active run's rounds.
pub(super) fn active_report(a: &ActiveState) -> String {
    use crate::active::Quantity;
    let mut r = format!("\n## Rounds (active planner, {} h budget)\n\n", a.hours);
    if let Some(stop) = a.stop {
        r.push_str(&format!(
            "Stopped measuring after round {}: {stop}.\n\n",
            a.round
        ));
    }
    let targets: Vec<String> = Quantity::ALL
        .iter()
        .filter_map(|&q| {
            a.targets
                .of(q)
                .map(|t| format!("{} ≤ {:.1} %", q.label(), 100.0 * t))
        })
        .collect();
    if targets.is_empty() {
        r.push_str("No stopping target: the run spends its budget.\n\n");
    } else {
        r.push_str(&format!("Targets: {}.\n\n", targets.join(", ")));
    }
    r.push_str(&format!(
        "Relative standard uncertainties (k = 1) after each round, from the completion \
         of what was measured by then (plotted in `{}/{}`):\n\n",
        files::PLOTS,
        files::ROUNDS_PLOT
    ));
    r.push_str("| round | points | measured | instrument time (h) | compute (s) |");
    for q in Quantity::ALL {
        r.push_str(&format!(" {} |", q.label()));
    }
    r.push_str(&format!(
        "\n|---|---|---|---|---|{}\n",
        "---|".repeat(Quantity::ALL.len())
    ));
    for x in &a.rounds {
        r.push_str(&format!(
            "| {} | {} | {} | {:.2} | {:.2} |",
            x.round,
            x.points,
            x.measured,
            x.instrument_secs / 3600.0,
            x.compute_secs
        ));
        for q in Quantity::ALL {
            r.push_str(&format!(" {:.1} % |", 100.0 * x.u.get(q)));
        }
        r.push('\n');
    }
    r
}

pub(super) fn write_report(
    dir: &Path,
    s: &RunState,
    table: &BrdfTable,
    u: Option<&BrdfTable>,
) -> Result<(), RunError> {
    let mut r = String::new();
    r.push_str(&format!(
        "# Run {} of campaign {}\n\n",
        s.run_id, s.campaign
    ));
    r.push_str(&format!("- sample: {}\n", s.sample));
    if let Some(i) = &s.instrument {
        r.push_str(&format!("- instrument: {i}\n"));
    }
    r.push_str(&format!(
        "- points: {} planned, {} measured, {} failed, {} skipped (unreachable)\n",
        s.planned, s.done, s.failed, s.skipped
    ));
    r.push_str(&format!(
        "- instrument time: {:.0} s ({:.2} h); wall time: {:.1} s over {} session(s)\n",
        s.instrument_secs,
        s.instrument_secs / 3600.0,
        s.wall_secs,
        s.sessions
    ));
    r.push_str(&format!(
        "- recovered: {} retries, {} reconnections, {} re-homings\n",
        s.recovery.retries, s.recovery.reconnects, s.recovery.rehomes
    ));
    if let Some(a) = &s.active {
        r.push_str(&active_report(a));
    }
    if let Some(c) = &s.completion {
        r.push_str(&format!(
            "\n## Completion\n\nmethod `{}`, {} cells ({}×{}×{}) in {:.1} ms\n\n",
            c.method,
            c.cells,
            table.ti.len(),
            table.phr.len(),
            table.tr.len(),
            c.seconds * 1e3
        ));
        if let Some(n) = c.noise {
            r.push_str(&format!("{}\n\n", n.summary()));
        }
        if let Some(u) = u {
            r.push_str(&format!(
                "{} (column u of `{}`).\n\n",
                complete::uncertainty_summary(u),
                files::TSV
            ));
        }
        if !c.readings.is_empty() {
            r.push_str(&format!(
                "## Readings\n\nOther instruments' readings fused into the table as measured \
                 values (recorded in `{}`): the table's value at each reading's geometry \
                 (aperture-averaged) before and after, with its relative u, and the residual \
                 ln(reading / after) in units of the reading's u.\n\n| reading | table before | \
                 table after | residual | fused through |\n|---|---|---|---|---|\n",
                crate::readings::FILE_NAME
            ));
            for x in &c.readings {
                r.push_str(&format!(
                    "| `{}` | {:.4} ± {:.1} % | {:.4} ± {:.1} % | {:+.2} u | {} |\n",
                    x.reading,
                    x.before,
                    100.0 * x.u_before,
                    x.after,
                    100.0 * x.u_after,
                    x.residual_u,
                    x.through
                ));
            }
            r.push('\n');
        }
        r.push_str("| θi | ρ(θi) |\n|---|---|\n");
        for (ti, rho) in table.ti.iter().zip(table.rho_all()) {
            r.push_str(&format!("| {ti} | {rho:.4} |\n"));
        }
        r.push_str(&format!(
            "\n## Road lighting\n\n{}\nThe r-table is in `{}` (for DIALux: `{}`); plots in `{}/`.\n",
            crate::road::Indicators::of_table(table).to_markdown_with(
                u.map(|u| {
                    // RL 30 m is decided only by a fused retroreflectometer reading.
                    let rl_read = c.readings.iter().any(|x| {
                        crate::readings::parse(&x.reading, "state.json")
                            .is_ok_and(|r| r.kind == crate::readings::Kind::Rl30m)
                    });
                    crate::road::Indicators::uncertainty_of(table, u).with_rl_read(rl_read)
                })
                .as_ref()
            ),
            files::RTABLE,
            files::RTB,
            files::PLOTS
        ));
        if !c.warnings.is_empty() {
            r.push_str("\nWarnings:\n\n");
            for w in &c.warnings {
                r.push_str(&format!("- {w}\n"));
            }
        }
    }
    r.push_str(&format!(
        "\nFiles: `{}`, `{}`, `{}`, `{}`, `{}`, `{}`.\n",
        files::PLAN,
        files::RAW,
        files::FAILED,
        files::STATE,
        files::BSDF,
        files::TSV
    ));
    let path = dir.join(files::REPORT);
    crate::atomic::write(&path, r.as_bytes()).map_err(io(&path))
}
