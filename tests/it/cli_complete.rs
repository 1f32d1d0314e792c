//! `gonio complete` run as a process: outputs, and every bad-input case.

use std::path::Path;

use assert_cmd::Command;
use predicates::prelude::*;

fn gonio() -> Command {
    Command::cargo_bin("gonio").unwrap()
}

fn fixture_raw() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt")
}

#[test]
fn completes_the_fixture_into_bsdf_and_tsv() {
    let d = tempfile::tempdir().unwrap();
    let bsdf = d.path().join("out.bsdf");
    let tsv = d.path().join("out.tsv");
    gonio()
        .args(["complete", "--method", "paper", "--grid", "measured"])
        .arg(fixture_raw())
        .arg("-o")
        .arg(&bsdf)
        .arg("--table")
        .arg(&tsv)
        .assert()
        .success()
        .stdout(predicate::str::contains("21×21×20 = 8820 cells"))
        // The paper's file holds reciprocity-averaged values: no noise can be read from it.
        .stdout(predicate::str::contains(
            "the 756 reciprocal pairs measured both ways agree (robust spread below 0.01 %)",
        ));
    let table = gonio::formats::tsv::read(&tsv).unwrap();
    assert_eq!(table.len(), 8820);
    let file = gonio::formats::bsdf::read(&bsdf).unwrap();
    assert_eq!(file.table, table);
    assert_eq!(file.tis.len(), 21);
    assert!(
        file.tis.iter().all(|&r| r > 0.0 && r < 1.0),
        "{:?}",
        file.tis
    );
    // No temporary files left behind by the atomic writes.
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 2);
    // Written again over themselves (the old files held, then deleted behind the new ones):
    // the same bytes, still nothing else in the directory.
    let before = (std::fs::read(&bsdf).unwrap(), std::fs::read(&tsv).unwrap());
    gonio()
        .args(["complete", "--method", "paper", "--grid", "measured"])
        .arg(fixture_raw())
        .arg("-o")
        .arg(&bsdf)
        .arg("--table")
        .arg(&tsv)
        .assert()
        .success();
    assert!(before == (std::fs::read(&bsdf).unwrap(), std::fs::read(&tsv).unwrap()));
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 2);
}

#[test]
fn default_output_is_next_to_the_input() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("sample.txt");
    std::fs::copy(fixture_raw(), &raw).unwrap();
    gonio().arg("complete").arg(&raw).assert().success();
    assert!(d.path().join("sample.bsdf").exists());
}

#[test]
fn cie066_layout_is_converted() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_raw()).unwrap();
    let mut out = String::from("alpha beta gamma q\n");
    for l in text.lines().skip(1) {
        let v: Vec<f64> = l.split_whitespace().map(|s| s.parse().unwrap()).collect();
        out.push_str(&format!(
            "{} {} {} {}\n",
            90.0 - v[2],
            180.0 - v[1],
            v[0],
            v[3]
        ));
    }
    let raw = d.path().join("cie.txt");
    std::fs::write(&raw, out).unwrap();
    let a = d.path().join("a.tsv");
    let b = d.path().join("b.tsv");
    gonio()
        .arg("complete")
        .arg(&raw)
        .args(["--layout", "cie066", "--table"])
        .arg(&a)
        .assert()
        .success();
    gonio()
        .arg("complete")
        .arg(fixture_raw())
        .arg("--table")
        .arg(&b)
        .assert()
        .success();
    let (ta, tb) = (
        gonio::formats::tsv::read(&a).unwrap(),
        gonio::formats::tsv::read(&b).unwrap(),
    );
    assert_eq!(ta.ti, tb.ti);
    let max =
        ta.q.iter()
            .zip(tb.q.iter())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
    assert!(max < 1e-9, "{max}");
}

/// Each bad file: exit code 2, a message naming file and line, no panic.
#[test]
fn bad_inputs_are_rejected_with_the_line() {
    let cases: &[(&str, &str, &str)] = &[
        ("columns", "# h\n0 0 10 0.1\n0 0 10\n", ":3:"),
        ("number", "# h\n0 0 10 0.1\n0 zero 10 0.1\n", ":3:"),
        ("nan", "# h\n0 0 10 NaN\n", ":2:"),
        ("inf", "# h\n0 0 10 0.1\n0 0 10 inf\n", ":3:"),
        ("negative", "# h\n0 0 10 -0.1\n", ":2:"),
        ("theta_i", "# h\n95 0 10 0.1\n", ":2:"),
        ("phi", "# h\n10 190 10 0.1\n", ":2:"),
        ("theta_r", "# h\n10 10 -1 0.1\n", ":2:"),
        ("empty", "", "no data lines"),
        ("only_header", "# header\n\n\n", "no data lines"),
    ];
    let d = tempfile::tempdir().unwrap();
    for (name, text, want) in cases {
        let p = d.path().join(format!("{name}.txt"));
        std::fs::write(&p, text).unwrap();
        gonio()
            .arg("complete")
            .arg(&p)
            .assert()
            .code(2)
            .stderr(predicate::str::contains(format!("{name}.txt")))
            .stderr(predicate::str::contains(*want))
            .stderr(predicate::str::contains("panicked").not());
    }
}

#[test]
fn missing_file_is_an_input_error() {
    gonio()
        .args(["complete", "/nonexistent/raw.txt"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("/nonexistent/raw.txt"));
}

#[test]
fn crlf_tabs_and_no_final_newline_are_fine() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_raw())
        .unwrap()
        .replace('\n', "\r\n");
    let p = d.path().join("crlf.txt");
    std::fs::write(&p, text.trim_end()).unwrap();
    gonio().arg("complete").arg(&p).assert().success();
}

#[test]
fn default_method_on_a_uniform_grid_is_positive_and_reciprocal() {
    let d = tempfile::tempdir().unwrap();
    let tsv = d.path().join("t.tsv");
    gonio()
        .arg("complete")
        .arg(fixture_raw())
        .args(["--grid", "5", "--table"])
        .arg(&tsv)
        .assert()
        .success()
        .stdout(predicate::str::contains("19×37×19"));
    let t = gonio::formats::tsv::read(&tsv).unwrap();
    assert!(t.q.iter().all(|&v| v > 0.0 && v.is_finite()));
    // Reciprocity holds wherever both cells are on the grid.
    for (i, &ti) in t.ti.iter().enumerate() {
        for (k, &tr) in t.tr.iter().enumerate() {
            let (Some(i2), Some(k2)) = (
                gonio::table::BrdfTable::node_index(&t.ti, tr),
                gonio::table::BrdfTable::node_index(&t.tr, ti),
            ) else {
                continue;
            };
            for j in 0..t.phr.len() {
                let (a, b) = (t.q[[i, j, k]], t.q[[i2, j, k2]]);
                assert!((a - b).abs() <= 1e-12 * a, "({ti}, {j}, {tr}): {a} vs {b}");
            }
        }
    }
}

#[test]
fn bad_method_or_grid_is_a_usage_error() {
    for args in [
        ["--method", "magic"],
        ["--grid", "0"],
        ["--grid", "fine"],
        // Finer than a table the machine can hold: refused before anything is read.
        ["--grid", "0.05"],
    ] {
        gonio()
            .arg("complete")
            .arg(fixture_raw())
            .args(args)
            .assert()
            .code(2)
            .stderr(predicate::str::contains(args[1]));
    }
}

/// An output named like an input, or two outputs named alike, is refused before anything is
/// written: the raw measurements are never overwritten (the default output of a raw file
/// named `*.bsdf` is that file itself).
#[test]
fn an_output_over_an_input_or_another_output_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("raw.bsdf");
    std::fs::copy(fixture_raw(), &raw).unwrap();
    let before = std::fs::read(&raw).unwrap();
    let cases: [&[&str]; 3] = [
        &[],
        &["-o", "raw.bsdf"],
        &["-o", "out.bsdf", "--table", "./out.bsdf"],
    ];
    for args in cases {
        gonio()
            .current_dir(d.path())
            .args(["complete", "raw.bsdf"])
            .args(args)
            .assert()
            .code(2)
            .stderr(
                predicate::str::contains("raw.bsdf is an input").or(predicate::str::contains(
                    "out.bsdf is named for two outputs",
                )),
            );
        assert_eq!(std::fs::read(&raw).unwrap(), before, "{args:?}");
    }
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    // Another name for the same file (a hard link): refused as well.
    std::fs::hard_link(&raw, d.path().join("alias.bsdf")).unwrap();
    gonio()
        .current_dir(d.path())
        .args(["complete", "raw.bsdf", "-o", "alias.bsdf"])
        .assert()
        .code(2);
    assert_eq!(std::fs::read(&raw).unwrap(), before);
    std::fs::remove_file(d.path().join("alias.bsdf")).unwrap();
    // rtable: the r-table over the table it reads.
    let tsv = d.path().join("t.tsv");
    std::fs::write(&tsv, "ti\tphr\ttr\tq\n").unwrap();
    gonio()
        .args(["rtable"])
        .arg(&tsv)
        .arg("-o")
        .arg(&tsv)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("is an input"));
    assert_eq!(std::fs::read(&tsv).unwrap(), b"ti\tphr\ttr\tq\n");
}

/// `gonio rtable` and `gonio plot` on a table completed from the paper's fixture.
#[test]
fn rtable_and_plots_of_a_completed_table() {
    let d = tempfile::tempdir().unwrap();
    let raw = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt");
    let table = d.path().join("t.tsv");
    Command::cargo_bin("gonio")
        .unwrap()
        .args(["complete", "--grid", "5"])
        .arg(&raw)
        .arg("--table")
        .arg(&table)
        .arg("-o")
        .arg(d.path().join("t.bsdf"))
        .assert()
        .success();
    let out = d.path().join("r.txt");
    let a = Command::cargo_bin("gonio")
        .unwrap()
        .arg("rtable")
        .arg(&table)
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&a.get_output().stdout).into_owned();
    for key in ["Q0", "S1", "S2", "class", "Qd", "RL", "tan_gamma"] {
        assert!(stdout.contains(key), "{key}: {stdout}");
    }
    let text = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<&str> = text.lines().skip(2).collect();
    assert_eq!(rows.len(), 29);
    assert!(rows.iter().all(|r| r.split('\t').count() == 21));
    // The BSDF file gives the same numbers as the TSV, without the uncertainties it does not
    // hold (the TSV's column u gives the indicators their "± x %").
    let b = Command::cargo_bin("gonio")
        .unwrap()
        .arg("rtable")
        .arg(d.path().join("t.bsdf"))
        .assert()
        .success();
    let without_u = |s: &str| {
        // The list of road numbers the data do not decide needs the u too.
        let s = match s.find("\nRoad numbers the data do not decide") {
            Some(a) => {
                let b = a + s[a..].find("\n# CIE").expect("the r-table after the flags");
                format!("{}{}", &s[..a], &s[b..])
            }
            None => s.to_string(),
        };
        let mut out = String::new();
        let mut rest = s.as_str();
        while let Some(i) = rest.find(" ± ") {
            out.push_str(&rest[..i]);
            let tail = &rest[i..];
            rest = &tail[tail.find(" %").expect("a percentage") + 2..];
        }
        out + rest
    };
    assert!(stdout.contains(" ± "), "{stdout}");
    let from_bsdf = String::from_utf8_lossy(&b.get_output().stdout).into_owned();
    assert!(!from_bsdf.contains(" ± "), "{from_bsdf}");
    assert_eq!(from_bsdf, without_u(&stdout));
    let plots = d.path().join("plots");
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("plot")
        .arg(&table)
        .arg("--raw")
        .arg(&raw)
        .arg("-o")
        .arg(&plots)
        .assert()
        .success()
        .stdout(predicate::str::contains("slice-ti-80.png"));
    for f in ["slice-ti-0.png", "slice-ti-40.png", "rho.png", "rtable.png"] {
        let bytes = std::fs::read(plots.join(f)).unwrap();
        let info = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap()
            .info()
            .clone();
        assert!(info.width >= 700 && info.height == 450, "{f}");
    }
    Command::cargo_bin("gonio")
        .unwrap()
        .arg("rtable")
        .arg(d.path().join("missing.tsv"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("missing.tsv"));
}

/// A raw file of `points` (θi φr θr q), one comment line first.
fn write_raw(dir: &Path, name: &str, points: &[(f64, f64, f64, f64)]) -> std::path::PathBuf {
    let mut text = String::from("# test data\n");
    for (a, b, c, q) in points {
        text.push_str(&format!("{a}\t{b}\t{c}\t{q}\n"));
    }
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn too_few_points_are_refused_in_the_users_terms() {
    let d = tempfile::tempdir().unwrap();
    let raw = write_raw(
        d.path(),
        "three.txt",
        &[
            (0.0, 0.0, 10.0, 0.05),
            (20.0, 90.0, 30.0, 0.04),
            (40.0, 180.0, 40.0, 0.2),
        ],
    );
    let out = d.path().join("t.bsdf");
    let a = gonio()
        .arg("complete")
        .arg(&raw)
        .arg("-o")
        .arg(&out)
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&a.get_output().stderr).into_owned();
    assert!(err.contains("too few measurements"), "{err}");
    assert!(err.contains("3 points measured"), "{err}");
    assert!(err.contains("invented"), "{err}");
    // No Scilab parameter names, no panic, no table.
    assert!(!err.contains("NC") && !err.contains("panicked"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_thin_slice_is_marked_as_a_guess_and_stderr_has_no_colour_on_a_pipe() {
    let d = tempfile::tempdir().unwrap();
    // θi = 30 well covered, θi = 60 with four directions only.
    let mut pts = Vec::new();
    for phr in [0.0, 45.0, 90.0, 135.0, 180.0] {
        for tr in [10.0, 30.0, 50.0, 70.0] {
            pts.push((30.0, phr, tr, 0.05 + 0.0001 * tr));
        }
    }
    pts.extend([(60.0, 90.0, 20.0, 0.05), (60.0, 90.0, 40.0, 0.05)]);
    pts.extend([(60.0, 180.0, 20.0, 0.06), (60.0, 180.0, 40.0, 0.07)]);
    let raw = write_raw(d.path(), "thin.txt", &pts);
    let a = gonio()
        .args(["complete", "--method", "paper", "--grid", "measured"])
        .arg(&raw)
        .arg("-o")
        .arg(d.path().join("t.bsdf"))
        .env_remove("NO_COLOR")
        .assert()
        .success();
    let err = String::from_utf8_lossy(&a.get_output().stderr).into_owned();
    assert!(err.contains("θi = 60"), "{err}");
    assert!(err.contains("coarse guess"), "{err}");
    assert!(err.contains("extrapolated"), "{err}");
    assert!(!err.contains('\x1b'), "ANSI codes on a pipe: {err:?}");
}

#[test]
fn rtable_of_a_raw_file_points_to_complete() {
    gonio()
        .arg("rtable")
        .arg(fixture_raw())
        .assert()
        .code(2)
        .stderr(predicate::str::contains("raw.txt:1:"))
        .stderr(predicate::str::contains("gonio complete"))
        .stderr(predicate::str::contains("panicked").not());
}

#[test]
fn grid_help_shows_no_placeholder_default() {
    gonio()
        .args(["complete", "--help"])
        .assert()
        .success()
        .stdout(predicate::str::contains("--grid <GRID>"))
        .stdout(predicate::str::contains("[default: default]").not());
}

#[test]
fn the_default_table_states_each_cells_uncertainty() {
    let d = tempfile::tempdir().unwrap();
    let tsv = d.path().join("t.tsv");
    gonio()
        .args(["complete", "--grid", "measured"])
        .arg(fixture_raw())
        .arg("-o")
        .arg(d.path().join("t.bsdf"))
        .arg("--table")
        .arg(&tsv)
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "standard uncertainty of the cells (of ln q, k = 1): median",
        ));
    let text = std::fs::read_to_string(&tsv).unwrap();
    assert!(text.starts_with("ti\tphr\ttr\tq\tu\n"), "{}", &text[..40]);
    let (t, u) = gonio::formats::tsv::read_with_u(&tsv).unwrap();
    let u = u.expect("a u column");
    assert_eq!(u.q.dim(), t.q.dim());
    assert!(u.q.iter().all(|&v| v.is_finite() && v > 0.0));
    // θi = 90 is extrapolated from the last measured slices: less certain than θi = 40,
    // which was measured.
    let mean = |ti: f64| {
        let i = gonio::table::BrdfTable::node_index(&u.ti, ti).unwrap();
        u.q.index_axis(ndarray::Axis(0), i).mean().unwrap()
    };
    assert!(
        mean(90.0) > 2.0 * mean(40.0),
        "{} vs {}",
        mean(90.0),
        mean(40.0)
    );
    // `gonio rtable` reads the column back and gives the indicators with their uncertainty.
    gonio().arg("rtable").arg(&tsv).assert().success().stdout(
        predicate::str::is_match(r"RL \(30 m geometry, mcd·m⁻²·lx⁻¹\) \| [0-9.]+ ± [0-9.]+ %")
            .unwrap(),
    );
    // The paper's method states none: four columns, as the paper writes them.
    let paper = d.path().join("p.tsv");
    gonio()
        .args(["complete", "--method", "paper"])
        .arg(fixture_raw())
        .arg("-o")
        .arg(d.path().join("p.bsdf"))
        .arg("--table")
        .arg(&paper)
        .assert()
        .success();
    assert!(std::fs::read_to_string(&paper)
        .unwrap()
        .starts_with("ti\tphr\ttr\tq\n"));
}

/// The inputs that used to complete silently: a file without its header line (its first
/// measurement was dropped as the header), readings of q = 0 and a last line without a newline
/// (what a crashed run's journal ends in), a file of zeros only (a table of floors), and data
/// at normal light only (a full table invented from one lighting angle).
#[test]
fn inputs_that_lose_or_invent_data_are_refused_or_warned_about() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_raw()).unwrap();
    let data: Vec<&str> = text.lines().skip(1).collect();
    let out = d.path().join("out.bsdf");
    // No header: refused at line 1.
    let headless = d.path().join("headless.txt");
    std::fs::write(&headless, data.join("\n") + "\n").unwrap();
    gonio()
        .arg("complete")
        .arg(&headless)
        .arg("-o")
        .arg(&out)
        .assert()
        .code(2)
        .stderr(
            predicate::str::contains("headless.txt:1:").and(predicate::str::contains("header")),
        );
    // One q = 0 and no final newline: completed, both warned about.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let last = lines.len() - 1;
    let cut: Vec<&str> = lines[last].split_whitespace().take(3).collect();
    lines[last] = format!("{} 0.", cut.join(" "));
    let torn = d.path().join("torn.txt");
    std::fs::write(&torn, lines.join("\n")).unwrap();
    gonio()
        .arg("complete")
        .arg(&torn)
        .arg("-o")
        .arg(&out)
        .assert()
        .success()
        .stderr(
            predicate::str::contains("1 of 3739 measurements read q = 0")
                .and(predicate::str::contains("the last line has no newline")),
        );
    // Zeros only: refused, nothing written.
    let zeros: Vec<String> = data
        .iter()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().take(3).collect();
            format!("{} 0", f.join(" "))
        })
        .collect();
    let dark = d.path().join("dark.txt");
    std::fs::write(&dark, format!("# dark\n{}\n", zeros.join("\n"))).unwrap();
    let dark_out = d.path().join("dark.bsdf");
    gonio()
        .arg("complete")
        .arg(&dark)
        .arg("-o")
        .arg(&dark_out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains(
            "every one of the 3739 measured values is q = 0",
        ));
    assert!(!dark_out.exists());
    // Normal light only: the rows above θi = 0 are said to be extrapolated.
    let normal: Vec<&str> = data
        .iter()
        .copied()
        .filter(|l| l.split_whitespace().next() == Some("0"))
        .collect();
    let at_normal = d.path().join("normal.txt");
    std::fs::write(
        &at_normal,
        format!("# normal light\n{}\n", normal.join("\n")),
    )
    .unwrap();
    gonio()
        .arg("complete")
        .arg(&at_normal)
        .arg("-o")
        .arg(&out)
        .assert()
        .success()
        .stderr(predicate::str::contains(
            "no measurement with light above θi = 0°",
        ));
}

/// `gonio rtable` on a table that is no reflectance where the road numbers read it (negative
/// values on the observer's row θr = 89°): refused, naming the file, not turned into a
/// negative Q0 and a road class.
#[test]
fn rtable_refuses_a_table_with_negative_values_where_it_reads() {
    let d = tempfile::tempdir().unwrap();
    let tsv = d.path().join("t.tsv");
    gonio()
        .args(["complete", "--method", "paper", "--grid", "measured"])
        .arg(fixture_raw())
        .arg("--table")
        .arg(&tsv)
        .assert()
        .success();
    gonio().arg("rtable").arg(&tsv).assert().success();
    let text = std::fs::read_to_string(&tsv).unwrap();
    let edited: Vec<String> = text
        .lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split('\t').collect();
            if f.len() >= 4 && f[2] == "89" {
                f[3] = "-0.5";
            }
            f.join("\t")
        })
        .collect();
    let bad = d.path().join("negative.tsv");
    std::fs::write(&bad, edited.join("\n") + "\n").unwrap();
    gonio().arg("rtable").arg(&bad).assert().code(2).stderr(
        predicate::str::contains("negative.tsv")
            .and(predicate::str::contains("negative or not finite")),
    );
    // Zero everywhere: no specular factor, no class (it printed S1 NaN and class R1).
    let zeros: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let mut f: Vec<&str> = l.split('\t').collect();
            if i > 0 {
                f[3] = "0";
            }
            f.join("\t")
        })
        .collect();
    let zero = d.path().join("zero.tsv");
    std::fs::write(&zero, zeros.join("\n") + "\n").unwrap();
    gonio()
        .arg("rtable")
        .arg(&zero)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("zero.tsv: the table is zero"));
}

/// A point measured twice with values 1000× apart is averaged (the paper's duplicate rule) but
/// named in a warning; ordinary repeats within the noise are not.
#[test]
fn a_wildly_conflicting_repeat_is_warned_about() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_raw()).unwrap();
    let line = text.lines().nth(100).unwrap().to_string();
    let f: Vec<&str> = line.split_whitespace().collect();
    let q: f64 = f[3].parse().unwrap();
    let within = format!("{} {} {} {}", f[0], f[1], f[2], q * 1.02);
    let outlier = format!("{} {} {} {}", f[0], f[1], f[2], q * 1000.0);
    let out = d.path().join("out.bsdf");
    for (extra, warned) in [(within, false), (outlier, true)] {
        let raw = d.path().join("repeat.txt");
        std::fs::write(&raw, format!("{text}{extra}\n")).unwrap();
        let a = gonio()
            .arg("complete")
            .arg(&raw)
            .arg("-o")
            .arg(&out)
            .assert()
            .success();
        let err = String::from_utf8_lossy(&a.get_output().stderr).into_owned();
        let at = format!(
            "({}, {}, {}), the widest, was measured 2 times",
            f[0], f[1], f[2]
        );
        assert_eq!(err.contains(&at), warned, "{err}");
    }
}
