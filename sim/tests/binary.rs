//! `gonio-sim --pty` as a process: prints its device path, keeps the link, serves, stops on
//! SIGTERM and removes the link.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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

    Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(child.wait().unwrap().success());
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
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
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
