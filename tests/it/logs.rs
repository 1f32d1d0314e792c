//! Text logs as a person reads them: each line timestamped, each retry at info with its cause.

use crate::support::gonio;

#[test]
fn text_logs_are_timestamped_and_say_why_each_retry() {
    let d = tempfile::tempdir().unwrap();
    let mut plan = String::from("# plan\n");
    for ti in [0.0, 40.0] {
        for tr in [0.0, 15.0, 30.0, 45.0, 61.0, 75.0] {
            for phr in [10.0, 180.0] {
                plan.push_str(&format!("{ti}\t{phr}\t{tr}\n"));
            }
        }
    }
    std::fs::write(d.path().join("plan.txt"), plan).unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(
        &cfg,
        "output = \"runs\"\n[instruments.sim]\nport = \"sim\"\n[instruments.sim.simulator]\n\
         seed = 3\nfaults = \"garble=0.15\"\n[instruments.sim.driver]\n\
         timeout_secs = 0.1\nretry_initial_secs = 0.001\n[[campaign]]\nname = \"c\"\n\
         sample = \"s\"\nplan = \"plan.txt\"\n[campaign.completion]\nmethod = \"paper\"\n\
         grid = \"measured\"\n",
    )
    .unwrap();
    let out = gonio().arg("run").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains(" INFO ")).collect();
    assert!(!lines.is_empty(), "{err}");
    for l in &lines {
        // `2026-12-20T01:05:28.988864Z  INFO …`
        let stamp = l.split_whitespace().next().unwrap();
        assert!(
            stamp.parse::<jiff::Timestamp>().is_ok(),
            "no timestamp on {l:?}"
        );
    }
    let retries: Vec<&&str> = lines.iter().filter(|l| l.contains("retry")).collect();
    assert!(
        !retries.is_empty(),
        "15 % garbled replies, no retry logged:\n{err}"
    );
    let state =
        gonio::rundir::read_state(&gonio::rundir::runs(&d.path().join("runs/c"))[0]).unwrap();
    assert!(state.recovery.retries > 0);
}
