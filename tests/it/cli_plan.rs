//! `gonio plan` as a process: the plan file parses, every point is reachable, the summary
//! names the instrument time; bad limits are a usage error.

use assert_cmd::Command;
use predicates::prelude::*;

#[test]
fn paper_plan_is_reachable_and_ordered() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("plan.txt");
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["plan", "--strategy", "paper", "-o"])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("instrument time"));
    let plan = gonio::raw::read_plan(&out).unwrap();
    assert!((3600..3780).contains(&plan.len()), "{}", plan.len());
    let lab = gonio::instrument::protocol::Limits::LAB;
    assert!(plan.iter().all(|p| lab.reachable(p.ti, p.phr, p.tr)));
    // Tighter limits give fewer points, all within them.
    let small = d.path().join("small.txt");
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["plan", "--limits", "60,80,5", "-o"])
        .arg(&small)
        .assert()
        .success();
    let tight = gonio::instrument::protocol::Limits {
        ti_max: 60.0,
        tr_max: 80.0,
        retro_min: 5.0,
    };
    let plan2 = gonio::raw::read_plan(&small).unwrap();
    assert!(plan2.len() < plan.len() && plan2.iter().all(|p| tight.reachable(p.ti, p.phr, p.tr)));
}

#[test]
fn bad_limits_are_refused() {
    for bad in ["85,89", "x,89,2.5", "-1,89,2.5"] {
        Command::cargo_bin("gonio")
            .unwrap()
            .arg("plan")
            .arg(format!("--limits={bad}"))
            .assert()
            .code(2)
            .stderr(predicate::str::contains("--limits"));
    }
}

#[test]
fn adaptive_plans_meet_point_and_hour_budgets() {
    let d = tempfile::tempdir().unwrap();
    let lab = gonio::instrument::protocol::Limits::LAB;
    let out = d.path().join("budget.txt");
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["plan", "--budget", "600", "-o"])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("lower bound"));
    let plan = gonio::raw::read_plan(&out).unwrap();
    assert!((500..=600).contains(&plan.len()), "{}", plan.len());
    assert!(plan.iter().all(|p| lab.reachable(p.ti, p.phr, p.tr)));
    // More than the plan has candidates: all of them, and a note saying so.
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["plan", "--budget", "100000", "-o"])
        .arg(&out)
        .assert()
        .success()
        .stderr(predicate::str::contains("fewer than the 100000 asked for"));
    let all = gonio::raw::read_plan(&out).unwrap();
    assert!(
        all.len() > plan.len() && all.len() < 100000,
        "{}",
        all.len()
    );
    // To stdout through its device name, into a pipe: written in place (a rename over the
    // file behind it used to fail, or to replace a file the shell opened to append to).
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["plan", "--budget", "50", "-o", "/dev/stdout"])
        .assert()
        .success()
        .stdout(predicate::str::contains("# adaptive plan: 50 points"));
    let out = d.path().join("hours.txt");
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["plan", "--hours", "0.25", "-o"])
        .arg(&out)
        .assert()
        .success();
    let plan = gonio::raw::read_plan(&out).unwrap();
    let m = gonio::instrument::profile::MotionProfile::default();
    let t = gonio::plan::instrument_time(&plan, &m, 1.0);
    assert!(t <= 900.0 && t > 700.0, "{t} s");
    for bad in [
        &["--budget", "0"][..],
        &["--hours", "-1"],
        &["--budget", "5", "--hours", "1"],
    ] {
        Command::cargo_bin("gonio")
            .unwrap()
            .arg("plan")
            .args(bad)
            .assert()
            .code(2);
    }
}

#[test]
fn scene_plans_name_what_the_completion_extrapolates() {
    let d = tempfile::tempdir().unwrap();
    let lab = gonio::instrument::protocol::Limits::LAB;
    for (scene, says) in [("rtable", "tan γ = 11.5, 12"), ("rl30m", "88.76")] {
        let out = d.path().join(format!("{scene}.txt"));
        Command::cargo_bin("gonio")
            .unwrap()
            .args(["plan", "--scene", scene, "-o"])
            .arg(&out)
            .assert()
            .success()
            .stderr(predicate::str::contains(says));
        let plan = gonio::raw::read_plan(&out).unwrap();
        assert!(plan.iter().all(|p| lab.reachable(p.ti, p.phr, p.tr)));
        assert!(plan.len() > 100, "{scene}: {}", plan.len());
    }
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["plan", "--scene", "rtable", "--budget", "10"])
        .assert()
        .code(2);
}
