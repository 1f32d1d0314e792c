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
            for r in &state.running {
                out.push_str(&format!(
                    "  running: campaign {} on instrument {} since {}\n",
                    r.campaign,
                    r.instrument,
                    show(r.since)
                ));
            }
            let tz = cfg.time_zone();
            for q in &state.queued {
                out.push_str(&format!(
                    "  queued: campaign {} for instrument {} ({})\n",
                    q.campaign,
                    q.instrument,
                    q.why.describe(&tz)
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
        match &c.schedule {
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
                    // `running` is what the process wrote; a kill -9 or a power cut leaves it
                    // there. The run's lock, which the kernel lets go when the process dies,
                    // tells the two apart.
                    let died = s.status == rundir::Status::Running
                        && !crate::lockfile::is_held(&dir.join(rundir::files::LOCK));
                    let shown = if died {
                        "stopped"
                    } else {
                        rundir::status_name(s.status)
                    };
                    let mut line = format!(
                        "  {id}  {shown:<11} {settled}/{} points ({} measured, {} failed, {} skipped)",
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
                    if died {
                        line.push_str(
                            "\n      the process running it died (its lock is free): it resumes \
                             on the daemon's next start or with `gonio run --resume`",
                        );
                    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A run left `running` by a process that died shows as stopped; while a process holds its
    /// lock it shows as running.
    #[test]
    fn a_run_whose_process_died_is_not_shown_running() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("plan.txt"), "# plan\n10 180 10\n").unwrap();
        let path = d.path().join("c.toml");
        std::fs::write(
            &path,
            "[instruments.sim]\nport = \"sim\"\n[[campaign]]\nname = \"a\"\nsample = \"s\"\n\
             plan = \"plan.txt\"\n",
        )
        .unwrap();
        let cfg = Config::load(&path).unwrap();
        let id = "20261213T000000Z";
        let dir = cfg.output.join("a").join(id);
        std::fs::create_dir_all(&dir).unwrap();
        let state = rundir::RunState::new("a", "s", id, 1, Timestamp::now());
        rundir::write_state(&dir, &state, true).unwrap();
        let line = |text: &str| text.lines().find(|l| l.contains(id)).unwrap().to_string();

        let text = status(&cfg, 5);
        assert!(line(&text).contains(" stopped "), "{text}");
        assert!(text.contains("process running it died"), "{text}");
        assert!(text.contains("gonio run --resume"), "{text}");

        let _held = rundir::lock(&dir).unwrap();
        let text = status(&cfg, 5);
        assert!(line(&text).contains(" running "), "{text}");
        assert!(!text.contains("died"), "{text}");
    }
}
