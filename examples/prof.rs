//! Times the paper completion of the fixture (a quick check beside `cargo bench`).
fn main() {
    let raw = std::path::Path::new("tests/fixtures/paper/raw.txt");
    let s = gonio::raw::read_raw(raw, gonio::raw::Layout::Paper).unwrap();
    for _ in 0..5 {
        let t = std::time::Instant::now();
        let c =
            gonio::complete::complete(&gonio::tabulate::tabulate(&s), &Default::default()).unwrap();
        println!("{:?} {}", t.elapsed(), c.table.len());
    }
}
