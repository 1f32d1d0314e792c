use super::*;
use crate::rundir::{files, RunState, Status};

/// A run directory with a state (and, when completed, a report's road table).
fn make_run(campaign_dir: &Path, id: &str, status: Status) -> PathBuf {
    let dir = campaign_dir.join(id);
    std::fs::create_dir_all(dir.join(files::PLOTS)).unwrap();
    let now = jiff::Timestamp::from_second(1_800_000_000).unwrap();
    let campaign = campaign_dir.file_name().unwrap().to_string_lossy();
    let mut s = RunState::new(&campaign, "asphalt", id, 10, now);
    s.status = status;
    s.done = 9;
    s.failed = 1;
    rundir::write_state(&dir, &s, true).unwrap();
    std::fs::write(
        dir.join(files::PLAN),
        format!("# plan of campaign {campaign} (10 points, from plan.txt)\n"),
    )
    .unwrap();
    if status == Status::Completed {
        std::fs::write(
            dir.join(files::REPORT),
            "| Q0 (average luminance coefficient, sr⁻¹) | 0.0712 ± 3.1 % |\n",
        )
        .unwrap();
        std::fs::write(dir.join(files::PLOTS).join("rho.png"), b"png").unwrap();
    }
    dir
}

#[test]
fn migrations_are_versioned_and_rerun_safely() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join(FILE_NAME);
    drop(Archive::open(&p).unwrap());
    let a = Archive::open(&p).unwrap();
    let v: i64 = a
        .conn
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .unwrap();
    assert_eq!(v, MIGRATIONS.len() as i64);
    let mode: String = a
        .conn
        .pragma_query_value(None, "journal_mode", |r| r.get(0))
        .unwrap();
    assert_eq!(mode, "wal");
    a.conn
        .pragma_update(None, "user_version", 99)
        .expect("set a future version");
    drop(a);
    assert!(matches!(
        Archive::open(&p),
        Err(ArchiveError::Newer { found: 99, .. })
    ));
}

#[test]
fn sync_indexes_exactly_the_runs_on_disk() {
    let d = tempfile::tempdir().unwrap();
    let camp = d.path().join("c1");
    let done = make_run(&camp, "20270115T080000Z", Status::Completed);
    let gone = make_run(&camp, "20270115T090000Z", Status::Interrupted);
    let roots = vec![camp.clone()];
    let (mut a, built) = Archive::open_or_rebuild(&d.path().join(FILE_NAME), &roots).unwrap();
    assert!(built, "a missing archive is built from the run directories");
    assert_eq!(a.list(&Default::default()).unwrap().len(), 2);
    let e = a.get_dir(&done).unwrap().expect("indexed");
    assert_eq!(e.state, "completed");
    assert_eq!(e.measured, 9);
    assert_eq!(e.plan_source.as_deref(), Some("from plan.txt"));
    assert_eq!(e.road.q0.unwrap().value, 0.0712);
    assert!(
        e.outputs.contains(&"plots/rho.png".to_string()),
        "{:?}",
        e.outputs
    );
    assert!(!e.outputs.iter().any(|f| f == files::LOCK));
    std::fs::remove_dir_all(&gone).unwrap();
    assert_eq!(a.sync(&roots).unwrap(), 1);
    assert!(a.get_dir(&gone).unwrap().is_none());
    let only = a
        .list(&query::Filter {
            state: Some("interrupted".into()),
            ..Default::default()
        })
        .unwrap();
    assert!(only.is_empty());
}

#[test]
fn a_corrupt_archive_is_moved_aside_and_rebuilt() {
    let d = tempfile::tempdir().unwrap();
    let camp = d.path().join("c1");
    let run = make_run(&camp, "20270115T080000Z", Status::Completed);
    let p = d.path().join(FILE_NAME);
    std::fs::write(&p, vec![0x5a; 8192]).unwrap();
    let (a, built) = Archive::open_or_rebuild(&p, std::slice::from_ref(&camp)).unwrap();
    assert!(built);
    assert!(a.get_dir(&run).unwrap().is_some());
    let aside: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains("corrupt-"))
        .collect();
    assert_eq!(aside.len(), 1, "the bad file is kept, renamed");
    // `record` on an archive that cannot even be created logs and returns: the run goes on.
    let state = rundir::read_state(&run).unwrap();
    record(
        &d.path().join("no/such/dir/a.sqlite"),
        &[camp],
        &run,
        &state,
    );
}
