//! Numerical stress: awkward inputs must give finite tables, positive ones for the default
//! method (and its smoothed variant), the data back at the data, and never a panic.

use gonio::complete::{complete, CompleteError, GridSpec, Method, Options};
use gonio::raw::Sample;
use gonio::table::BrdfTable;
use gonio::tabulate::tabulate;
use proptest::prelude::*;

/// φr values including both edges, θr values including the pole.
const PHR: [f64; 9] = [0.0, 2.0, 5.0, 30.0, 60.0, 90.0, 135.0, 175.0, 180.0];
const TR: [f64; 10] = [0.0, 5.0, 15.0, 30.0, 45.0, 60.0, 70.0, 80.0, 88.0, 89.0];
/// proptest's seed: CI judges the same cases on every run.
const SEED: u64 = 0x9e37_79b9;

#[derive(Debug, Clone)]
struct Case {
    samples: Vec<Sample>,
}

fn case() -> impl Strategy<Value = Case> {
    let slice = (
        prop::sample::select(vec![0.0, 10.0, 25.0, 40.0, 55.0, 70.0, 80.0, 85.0]),
        prop::collection::vec(
            (
                0usize..PHR.len(),
                0usize..TR.len(),
                -9.2f64..6.9,
                any::<bool>(),
            ),
            1..70,
        ),
    );
    (
        prop::collection::vec(slice, 1..5),
        any::<bool>(),
        0.0f64..0.05,
    )
        .prop_map(|(slices, flat, noise)| {
            let mut samples = Vec::new();
            for (ti, pts) in slices {
                for (i, (p, t, lnq, near_dup)) in pts.into_iter().enumerate() {
                    let q = if flat {
                        0.07
                    } else {
                        lnq.exp() * (1.0 + noise * ((i % 7) as f64 - 3.0) / 3.0)
                    };
                    let s = Sample {
                        ti,
                        phr: PHR[p],
                        tr: TR[t],
                        q,
                    };
                    samples.push(s);
                    if near_dup {
                        // A near-duplicate: the same point a hair away, another value.
                        samples.push(Sample {
                            phr: (s.phr + 1e-7).min(180.0),
                            q: q * 1.01,
                            ..s
                        });
                    }
                }
            }
            Case { samples }
        })
}

/// The most distinct viewing directions any θi slice has (θr = 0 is one direction whatever
/// φr says), counted here from the tabulated nodes.
fn densest_slice(samples: &[Sample]) -> usize {
    let mut by_ti: std::collections::BTreeMap<u64, std::collections::BTreeSet<(u64, u64)>> =
        Default::default();
    for s in samples {
        let dir = if s.tr == 0.0 {
            (0, 0)
        } else {
            (s.phr.to_bits(), s.tr.to_bits())
        };
        by_ti.entry(s.ti.to_bits()).or_default().insert(dir);
    }
    by_ti.values().map(|d| d.len()).max().unwrap_or(0)
}

fn measured(method: Method) -> Options {
    Options {
        method,
        grid: GridSpec::Measured,
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 96,
        rng_seed: proptest::test_runner::RngSeed::Fixed(SEED),
        ..ProptestConfig::default()
    })]

    #[test]
    fn tables_are_finite_and_the_default_is_positive(c in case()) {
        let tab = tabulate(&c.samples);
        // Data no slice can carry is refused, and only such data.
        let dense = densest_slice(&tab.samples) >= 10;
        for method in [Method::Hemisphere, Method::Smoothed, Method::Paper] {
            let (t, u) = match (complete(&tab, &measured(method)), dense) {
                (Err(CompleteError::TooSparse { .. }), false) => continue,
                (r, _) => {
                    prop_assert!(dense, "data no slice can carry was completed ({:?})", method);
                    let c = r.unwrap();
                    (c.table, c.u)
                }
            };
            prop_assert_eq!(t.count_non_finite(), 0, "{:?}", method);
            if method != Method::Paper {
                prop_assert_eq!(t.count_negative(), 0);
                prop_assert!(t.q.iter().all(|&v| v > 0.0));
                // Every cell states its uncertainty: finite, positive, on the table's axes.
                let u = u.expect("the hemisphere methods state an uncertainty");
                prop_assert_eq!((&u.ti, &u.phr, &u.tr), (&t.ti, &t.phr, &t.tr));
                prop_assert!(u.q.iter().all(|&v| v.is_finite() && v > 0.0), "{:?}", method);
            } else {
                prop_assert!(u.is_none());
            }
        }
    }

    #[test]
    fn the_default_gives_the_data_back(c in case()) {
        let tab = tabulate(&c.samples);
        if densest_slice(&tab.samples) < 10 {
            prop_assert!(complete(&tab, &measured(Method::Hemisphere)).is_err());
            return Ok(());
        }
        let t = complete(&tab, &measured(Method::Hemisphere)).unwrap().table;
        // At θi = 0 or θr = 0 the azimuth means nothing: all φr are one direction there, and
        // its value is the mean of what was measured at it (tested below), not each reading.
        // Slices of fewer than 30 nodes are not gridded when a denser one exists (their θi is
        // interpolated, docs/method.md): their data are not asked back.
        let slices = gonio::tabulate::slices(&tab.samples);
        let count = |t: f64| slices.iter().find(|(u, _)| *u == t).map_or(0, |(_, n)| n.len());
        let any_dense = slices.iter().any(|(_, n)| n.len() >= 30);
        let gridded = |t: f64| !any_dense || count(t) >= 30;
        for s in tab.samples.iter().filter(|s| s.tr > 0.0 && s.ti > 0.0 && gridded(s.ti)) {
            let i = BrdfTable::node_index(&t.ti, s.ti).unwrap();
            let j = BrdfTable::node_index(&t.phr, s.phr).unwrap();
            let k = BrdfTable::node_index(&t.tr, s.tr).unwrap();
            let v = t.q[[i, j, k]];
            // Exact, but where the retro lobe reached the data and the smooth part was floored
            // (at 5 % of q): within that.
            prop_assert!((v / s.q - 1.0).abs() < 0.05 + 1e-6, "({}, {}, {}): {} vs {}", s.ti, s.phr, s.tr, v, s.q);
        }
    }
}

#[test]
fn huge_dynamic_range_stays_positive_and_bounded() {
    let mut samples = Vec::new();
    for ti in [0.0, 20.0, 40.0, 60.0, 80.0] {
        for phr in PHR {
            for tr in TR {
                // Six decades across the hemisphere, a spike at specular.
                let spec = gonio::angles::specular_angle(ti, phr, tr);
                let q = 1e-4 * 10f64.powf(6.0 * (-spec / 20.0).exp());
                samples.push(Sample { ti, phr, tr, q });
            }
        }
    }
    let c = complete(
        &tabulate(&samples),
        &Options {
            method: Method::Hemisphere,
            grid: GridSpec::Uniform(5.0),
        },
    )
    .unwrap();
    let t = c.table;
    // Six decades do not make the uncertainty overflow or vanish; where nothing was measured
    // (beyond θi = 80) it is larger than inside.
    let u = c.u.unwrap();
    assert!(u.q.iter().all(|&v| v.is_finite() && v > 0.0));
    let i85 = BrdfTable::node_index(&u.ti, 85.0).unwrap();
    let i40 = BrdfTable::node_index(&u.ti, 40.0).unwrap();
    let mean = |i: usize| u.q.index_axis(ndarray::Axis(0), i).mean().unwrap();
    assert!(
        mean(i85) > mean(i40),
        "u at 85°: {}, at 40°: {}",
        mean(i85),
        mean(i40)
    );
    let (lo, hi) =
        t.q.iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(lo > 0.0 && hi.is_finite(), "{lo} {hi}");
    // Inside the measured θi, interpolation stays within the data's range (1e-4 … 1e2); the
    // extension to grazing may leave it, by a bounded factor, not a spline's swing.
    assert!(hi <= 1e2 * 100.0 && lo >= 1e-4 / 100.0, "{lo} {hi}");
    let i80 = BrdfTable::node_index(&t.ti, 80.0).unwrap();
    let inner = t.q.slice(ndarray::s![..=i80, .., ..]);
    let (lo80, hi80) = inner
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(
        lo80 >= 1e-4 / 1.5 && hi80 <= 1e2 * 1.5,
        "inside the measured θi: {lo80} {hi80}"
    );
}

#[test]
fn the_pole_takes_the_mean_of_its_readings() {
    let mut samples = Vec::new();
    for phr in PHR {
        for tr in TR {
            samples.push(Sample {
                ti: 30.0,
                phr,
                tr,
                q: if tr == 0.0 {
                    0.1 + 0.01 * phr / 180.0
                } else {
                    0.1
                },
            });
        }
    }
    let t = complete(&tabulate(&samples), &measured(Method::Hemisphere))
        .unwrap()
        .table;
    let i = BrdfTable::node_index(&t.ti, 30.0).unwrap();
    // One direction, one value: the mean of the readings' logarithms (the method interpolates
    // ln q), i.e. their geometric mean — not merely a value between the lowest and highest.
    let pole: Vec<f64> = (0..t.phr.len()).map(|j| t.q[[i, j, 0]]).collect();
    assert!(
        pole.iter().all(|&v| (v - pole[0]).abs() < 1e-12),
        "{pole:?}"
    );
    let readings: Vec<f64> = PHR.iter().map(|&phr| 0.1 + 0.01 * phr / 180.0).collect();
    let geometric = (readings.iter().map(|q| q.ln()).sum::<f64>() / readings.len() as f64).exp();
    let arithmetic = readings.iter().sum::<f64>() / readings.len() as f64;
    assert!(
        (pole[0] / geometric - 1.0).abs() < 1e-9,
        "pole {} against the geometric mean {geometric} (arithmetic {arithmetic})",
        pole[0]
    );
}

/// A heavy-tailed lobe (the Hapke opposition surge fits exp(−(α/w)^½), which falls to the
/// table's cut only hundreds of degrees out) must be taken from the nodes and given back to
/// the cells over the same retro angles: the table holds the data at the data. A reach past
/// 180° once wrapped around in the table fill, and the interior read 4–6 % low on some noise
/// draws (median over the nodes −5.7 %).
#[test]
fn a_lobe_reaching_past_the_hemisphere_gives_the_data_back() {
    let model = gonio_sim::models::Model::preset("hapke-asphalt").unwrap();
    let plan = gonio::plan::order(
        &gonio::plan::paper_grid(&gonio::instrument::protocol::Limits::LAB),
        &gonio::instrument::profile::MotionProfile::default(),
        1.0,
    );
    let at: Vec<(f64, f64, f64)> = plan.iter().map(|p| (p.ti, p.phr, p.tr)).collect();
    for seed in 1..=5 {
        let samples: Vec<Sample> = plan
            .iter()
            .zip(model.measure(&at, 0.02, seed))
            .map(|(p, q)| p.measured(q))
            .collect();
        let tab = tabulate(&samples);
        let t = complete(&tab, &measured(Method::Hemisphere)).unwrap().table;
        let mut off: Vec<f64> = tab
            .samples
            .iter()
            .filter(|s| s.ti > 0.0 && s.tr > 0.0 && s.ti <= 80.0 && s.tr <= 80.0)
            .map(|s| (t.lookup(s.ti, s.phr, s.tr) / s.q - 1.0).abs())
            .collect();
        off.sort_by(f64::total_cmp);
        let (median, p95) = (off[off.len() / 2], off[off.len() * 19 / 20]);
        assert!(
            median < 1e-9 && p95 < 1e-9,
            "draw {seed}: the table is off its own data by {median} (median), {p95} (p95)"
        );
    }
}
