//! `--method paper --grid measured` against Scilab's own cshep2d + splin + interp("natural"),
//! on the fixture made by tests/fixtures/paper/make_reference.sce.

use std::path::Path;

use gonio::complete::{complete, GridSpec, Method, Options};
use gonio::formats::tsv;
use gonio::raw::{read_raw, Layout};
use gonio::tabulate::tabulate;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/paper")
        .join(name)
}

#[test]
fn paper_method_matches_scilab_node_by_node() {
    let samples = read_raw(&fixture("raw.txt"), Layout::Paper).unwrap();
    let ours = complete(
        &tabulate(&samples),
        &Options {
            method: Method::Paper,
            grid: GridSpec::Measured,
        },
    )
    .unwrap()
    .table;
    let scilab = tsv::read(&fixture("scilab.tsv")).unwrap();
    assert_eq!(ours.ti, scilab.ti);
    assert_eq!(ours.phr, scilab.phr);
    assert_eq!(ours.tr, scilab.tr);
    let mut rel: Vec<f64> = ours
        .q
        .iter()
        .zip(scilab.q.iter())
        .map(|(a, b)| (a - b).abs() / b.abs().max(1e-12))
        .collect();
    rel.sort_by(f64::total_cmp);
    let median = rel[rel.len() / 2];
    let p99 = rel[rel.len() * 99 / 100];
    let max = *rel.last().unwrap();
    eprintln!("relative difference to Scilab: median {median:.3e}, p99 {p99:.3e}, max {max:.3e}");
    // Same algorithm, same data: every node agrees to rounding (the median and p99 are printed
    // for the record; the bound on the largest difference holds them too).
    assert!(max <= 1e-9, "largest relative difference {max}");
}
