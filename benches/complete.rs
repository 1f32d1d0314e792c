//! Completion speed on the paper-grid fixture (3739 raw points → 21×21×20 cells).
//! `cargo bench --bench complete`

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use gonio::complete::{complete, Options};
use gonio::raw::{read_raw, Layout};
use gonio::tabulate::tabulate;

fn bench(c: &mut Criterion) {
    let raw = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper/raw.txt");
    let samples = read_raw(&raw, Layout::Paper).unwrap();
    c.bench_function("tabulate + paper completion (paper grid)", |b| {
        b.iter(|| complete(&tabulate(&samples), &Options::default()).unwrap())
    });
    c.bench_function("parse raw file", |b| {
        b.iter(|| read_raw(&raw, Layout::Paper).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
