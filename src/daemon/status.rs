//! `gonio status`: what the daemon is doing and what each campaign did, read from the files the
//! daemon and the runs write, so it answers with or without a daemon running.

use jiff::Timestamp;

use super::{lock::running_daemon, DaemonState, STATE_FILE};
use crate::config::Config;
use crate::rundir;

/// `gonio status CONFIG`: the daemon, each campaign's next fire time, its current run and its
/// last runs — read from the files, so it works with or without a daemon.
pub fn status(cfg: &Config, last: usize) -> String {
    let now = Timestamp::now();
    let tz = cfg.time_zone();
    let show = |t: Timestamp| crate::schedule::show_in(&tz, t);
    let mut out = String::new();
    match running_daemon(&cfg.output) {
        Some(i) => {
            out.push_str(&format!(
                "daemon: running (pid {}, since {}, config {})\n",
                i.pid,
                show(i.started),
                i.config.display()
            ));
            let state: DaemonState = std::fs::read_to_string(cfg.output.join(STATE_FILE))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or_default();
            for (inst, c, since) in &state.running {
                out.push_str(&format!(
                    "  running: campaign {c} on instrument {inst} since {}\n",
                    show(*since)
                ));
            }
            for (inst, c, why) in &state.queued {
                out.push_str(&format!(
                    "  queued: campaign {c} for instrument {inst} ({why})\n"
                ));
            }
            if state.running.is_empty() && state.queued.is_empty() {
                out.push_str("  idle: waiting for the next fire time\n");
            }
        }
        None => out.push_str("daemon: not running\n"),
    }
    for c in &cfg.campaigns {
        let (inst, _) = cfg.instrument_of(c);
        out.push_str(&format!(
            "\ncampaign {} (sample {}, instrument {inst})\n",
            c.name, c.sample
        ));
        match cfg.schedule_of(c) {
            Some(s) => {
                let next = s
                    .next_after(now)
                    .map(|t| s.show(t))
                    .unwrap_or_else(|| "never".into());
                out.push_str(&format!(
                    "  schedule: '{}' ({}), next {next}{}\n",
                    s.pattern(),
                    cfg.timezone,
                    if c.catch_up { ", catch-up on" } else { "" }
                ));
            }
            None => out.push_str("  schedule: none (run with `gonio run`)\n"),
        }
        let runs = rundir::runs(&cfg.campaign_dir(c));
        if runs.is_empty() {
            out.push_str("  no runs yet\n");
        }
        for dir in runs.iter().rev().take(last) {
            let id = dir.file_name().unwrap_or_default().to_string_lossy();
            match rundir::read_state(dir) {
                Ok(s) => {
                    let settled = s.done + s.failed + s.skipped;
                    let mut line = format!(
                        "  {id}  {:<11} {settled}/{} points ({} measured, {} failed, {} skipped)",
                        rundir::status_name(s.status),
                        s.planned,
                        s.done,
                        s.failed,
                        s.skipped
                    );
                    line.push_str(&match s.finished {
                        Some(f) => format!(", started {}, finished {}", show(s.started), show(f)),
                        None => format!(
                            ", started {}, last update {}",
                            show(s.started),
                            show(s.updated)
                        ),
                    });
                    if let Some(a) = &s.active {
                        line.push_str(&format!("\n      active: {}", a.summary()));
                    }
                    if let Some(m) = &s.message {
                        line.push_str(&format!("\n      {m}"));
                    }
                    out.push_str(&line);
                    out.push('\n');
                }
                Err(e) => out.push_str(&format!("  {id}  unreadable state: {e}\n")),
            }
        }
    }
    out
}
