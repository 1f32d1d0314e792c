//! Completion speed on the paper-grid fixture (3739 raw points).
//! `cargo bench --bench complete`

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use gonio::complete::{complete, complete_for, GridSpec, Method, Options};
use gonio::raw::{read_raw, Layout};
use gonio::tabulate::tabulate;

fn bench(c: &mut Criterion) {
    let raw = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt");
    let samples = read_raw(&raw, Layout::Paper).unwrap();
    let cases = [
        ("paper, measured grid", Method::Paper, GridSpec::Measured),
        (
            "hemisphere, measured grid",
            Method::Hemisphere,
            GridSpec::Measured,
        ),
        (
            "hemisphere, adaptive grid",
            Method::Hemisphere,
            GridSpec::Adaptive,
        ),
        (
            "hemisphere, uniform 1°",
            Method::Hemisphere,
            GridSpec::Uniform(1.0),
        ),
    ];
    for (name, method, grid) in cases {
        let opts = Options { method, grid };
        c.bench_function(name, |b| {
            b.iter(|| complete(&tabulate(&samples), &opts).unwrap())
        });
    }
    // The same grid with ten points failed (every 374th): the reciprocal slices then differ
    // by a node or two and no longer share one geometry (docs/method.md).
    let failed: Vec<_> = samples
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 374 != 187)
        .map(|(_, s)| *s)
        .collect();
    let opts = Options {
        method: Method::Hemisphere,
        grid: GridSpec::Measured,
    };
    c.bench_function("hemisphere, measured grid, 10 points failed", |b| {
        b.iter(|| complete(&tabulate(&failed), &opts).unwrap())
    });
    // Scenes: only the cells their lookups read (the default method and grid).
    let opts = Options::default();
    let tab = tabulate(&samples);
    for name in gonio::scene::PRESETS {
        let scene = gonio::scene::Scene::preset(name).unwrap();
        c.bench_function(&format!("hemisphere, adaptive grid, scene {name}"), |b| {
            b.iter(|| complete_for(&tabulate(&samples), &opts, Some(&scene)).unwrap())
        });
    }
    c.bench_function("hemisphere, adaptive grid, tabulated once", |b| {
        b.iter(|| complete(&tab, &opts).unwrap())
    });
    // The phases every completion pays for, scene or not.
    c.bench_function("tabulate (reciprocity, duplicates)", |b| {
        b.iter(|| tabulate(&samples))
    });
    let slices = gonio::tabulate::slices(&tab.samples);
    c.bench_function("retro lobe fit", |b| {
        b.iter(|| gonio::interp::lobe::fit(&slices))
    });
    c.bench_function("parse raw file", |b| {
        b.iter(|| read_raw(&raw, Layout::Paper).unwrap())
    });
    // What `gonio complete --grid 1 -o t.bsdf` does after the completion: the summary's
    // ρ(θi) and uncertainty quantiles, then the file (8 significant digits, θi blocks
    // formatted in parallel and streamed to a temporary file, fsynced, renamed). The whole
    // process is measured with hyperfine (docs/method.md, "Output speed").
    let done = complete(
        &tab,
        &Options {
            method: Method::Hemisphere,
            grid: GridSpec::Uniform(1.0),
        },
    )
    .unwrap();
    let (one, u) = (&done.table, done.u.as_ref().unwrap());
    c.bench_function("rho of every θi, uniform 1°", |b| {
        b.iter(|| one.rho_all())
    });
    c.bench_function("uncertainty summary (quantiles of u), uniform 1°", |b| {
        b.iter(|| gonio::complete::uncertainty_summary(u))
    });
    c.bench_function("BSDF text, uniform 1°", |b| {
        b.iter(|| gonio::formats::bsdf::to_string(one, "Measured"))
    });
    let dir = tempfile::tempdir().unwrap();
    let rho = one.rho_all();
    c.bench_function("BSDF file, uniform 1° (format, write, fsync)", |b| {
        let p = dir.path().join("t.bsdf");
        b.iter(|| gonio::formats::bsdf::write_with_tis(&p, one, "Measured", &rho).unwrap())
    });
    c.bench_function("TSV file with u, uniform 1° (format, write, fsync)", |b| {
        let p = dir.path().join("t.tsv");
        b.iter(|| gonio::formats::tsv::write_with(&p, one, Some(u)).unwrap())
    });
    c.bench_function("one value text ×1000", |b| {
        let vals: Vec<f64> = one.q.iter().take(1000).copied().collect();
        b.iter(|| {
            let mut buf = [0u8; 32];
            vals.iter()
                .map(|&v| gonio::formats::value_text(v, &mut buf))
                .sum::<usize>()
        })
    });
    c.bench_function("TSV text, uniform 1°", |b| {
        b.iter(|| gonio::formats::tsv::to_string(one))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
