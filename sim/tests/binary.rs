//! `gonio-sim --pty` as a process: prints its device path, keeps the link, serves, stops on
//! SIGTERM and removes the link.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// SIGTERM to the simulator, which must then exit 0.
fn stop(child: &mut std::process::Child) {
    Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(child.wait().unwrap().success());
}

#[test]
fn serves_on_a_pty_and_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("goni");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gonio-sim"))
        .args([
            "--pty", "--speed", "instant", "--sample", "marking", "--seed", "5", "--link",
        ])
        .arg(&link)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut path = String::new();
    out.read_line(&mut path).unwrap();
    let path = path.trim();
    assert!(path.starts_with("/dev/pts/"), "{path}");
    assert_eq!(std::fs::read_link(&link).unwrap().to_str().unwrap(), path);

    // A plain blocking client on the device path: the PTY is already raw.
    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .unwrap();
    port.write_all(b"*IDN?\n").unwrap();
    let mut reply = Vec::new();
    let mut byte = [0u8; 1];
    let start = Instant::now();
    while !reply.ends_with(b"\n") && start.elapsed() < Duration::from_secs(5) {
        if port.read(&mut byte).unwrap() == 1 {
            reply.push(byte[0]);
        }
    }
    assert_eq!(
        String::from_utf8(reply).unwrap(),
        "GONIO-SIM,G3A-1,SN000005,1.0.0\n"
    );
    drop(port);

    stop(&mut child);
    assert!(!link.exists(), "link removed on exit");
}

#[test]
fn bad_arguments_are_refused() {
    for args in [
        &["--pty", "--sample", "gravel"][..],
        &["--pty", "--faults", "drop=3"][..],
        &["--pty", "--speed", "fast"][..],
        &[][..],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_gonio-sim"))
            .args(args)
            .env("RUST_BACKTRACE", "1")
            .output()
            .unwrap();
        // Exit code 2 for bad arguments, as `gonio` gives; one line, no backtrace even with
        // RUST_BACKTRACE set.
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{err}"
        );
    }
}

#[test]
fn the_help_names_every_preset() {
    let out = Command::new(env!("CARGO_BIN_EXE_gonio-sim"))
        .arg("--help")
        .output()
        .unwrap();
    // clap rewraps the doc comment: compare without line breaks.
    let help = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    for name in gonio_sim::models::Model::PRESETS {
        assert!(help.contains(name), "--help misses {name}: {help}");
    }
}

/// `--link` only ever replaces a dangling symlink: a file there is kept and refused (it was
/// deleted), a live link is another simulator's, and a missing directory is named as such.
#[test]
fn the_link_never_replaces_what_is_not_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let refused = |link: &std::path::Path, says: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_gonio-sim"))
            .args(["--pty", "--speed", "instant", "--link"])
            .arg(link)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{link:?} accepted");
        assert!(err.contains(says), "{link:?}: {err}");
    };
    let file = dir.path().join("notes.txt");
    std::fs::write(&file, "important").unwrap();
    refused(&file, "a file or directory is there");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "important");
    let live = dir.path().join("live");
    std::os::unix::fs::symlink(&file, &live).unwrap();
    refused(&live, "another simulator");
    assert!(std::fs::symlink_metadata(&live)
        .unwrap()
        .file_type()
        .is_symlink());
    refused(&dir.path().join("no/such/dir/goni"), "does not exist");
    // A dangling link (a simulator killed before it could remove it) is taken over.
    let stale = dir.path().join("stale");
    std::os::unix::fs::symlink(dir.path().join("gone"), &stale).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gonio-sim"))
        .args(["--pty", "--speed", "instant", "--link"])
        .arg(&stale)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut path = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut path)
        .unwrap();
    assert_eq!(
        std::fs::read_link(&stale).unwrap().to_str().unwrap(),
        path.trim()
    );
    stop(&mut child);
}
