//! Tabulation, step 1 of the paper: reciprocity augmentation, duplicate averaging, sorting.
//!
//! Helmholtz reciprocity gives q(θi, φr, θr) = q(θr, φr, θi), so every point with θi ≠ θr
//! yields a second one for free. Points that then coincide (measured twice, or measured both
//! ways) are averaged. Coincidence is decided on angles rounded to 1e-6°, far below any
//! instrument's resolution, so that decimal noise in a file does not split a node in two.
//!
//! In the paper's (φr, θr) plane the θr = 0 row holds one node per φr, as Scilab treats them;
//! methods working on the hemisphere merge them (see `complete`).

use std::collections::BTreeMap;

use crate::raw::Sample;

/// Angles rounded to this many steps per degree form a node's identity.
const KEY_STEPS_PER_DEGREE: f64 = 1e6;

/// Integer key of a node, for exact grouping.
pub type Key = (i64, i64, i64);

/// The identity of `(ti, phr, tr)` after rounding.
pub fn key(ti: f64, phr: f64, tr: f64) -> Key {
    let k = |v: f64| (v * KEY_STEPS_PER_DEGREE).round() as i64;
    (k(ti), k(phr), k(tr))
}

/// The largest disagreement between a measured point and its measured reciprocal partner.
#[derive(Debug, Clone, Copy)]
pub struct ReciprocityMismatch {
    /// |q1 − q2| / mean(q1, q2).
    pub relative: f64,
    /// One of the two points (θi < θr).
    pub a: Sample,
    /// Its partner.
    pub b: Sample,
}

/// Tabulated data: sorted unique nodes with their averaged values.
#[derive(Debug, Clone)]
pub struct Tabulated {
    /// Nodes sorted by θi, then φr, then θr.
    pub samples: Vec<Sample>,
    /// How many points the input had.
    pub n_input: usize,
    /// How many points reciprocity added before averaging.
    pub n_reciprocal: usize,
    /// How many points were merged into another by averaging.
    pub n_merged: usize,
    /// The worst reciprocity disagreement among points measured both ways, if any.
    pub worst_reciprocity: Option<ReciprocityMismatch>,
}

/// Averages points with identical angles. Returns the merged nodes (sorted) and how many
/// points were folded into another.
pub fn average_duplicates(points: impl IntoIterator<Item = Sample>) -> (Vec<Sample>, usize) {
    // Sort by key, then average runs: several times faster than a map for thousands of points.
    let mut keyed: Vec<(Key, Sample)> = points
        .into_iter()
        .map(|s| (key(s.ti, s.phr, s.tr), s))
        .collect();
    keyed.sort_unstable_by_key(|(k, _)| *k);
    let total = keyed.len();
    let mut samples: Vec<Sample> = Vec::with_capacity(total);
    let mut i = 0;
    while i < total {
        let mut j = i + 1;
        let mut sum = keyed[i].1.q;
        while j < total && keyed[j].0 == keyed[i].0 {
            sum += keyed[j].1.q;
            j += 1;
        }
        samples.push(Sample {
            q: sum / (j - i) as f64,
            ..keyed[i].1
        });
        i = j;
    }
    let merged = total - samples.len();
    (samples, merged)
}

/// The paper's tabulation: reciprocity, then duplicate averaging, then sorting.
pub fn tabulate(input: &[Sample]) -> Tabulated {
    let (measured, _) = average_duplicates(input.iter().copied());
    let worst_reciprocity = worst_reciprocity(&measured);
    let mut all = input.to_vec();
    let mut n_reciprocal = 0;
    for s in input {
        if key(s.ti, 0.0, 0.0) != key(s.tr, 0.0, 0.0) {
            all.push(Sample {
                ti: s.tr,
                tr: s.ti,
                ..*s
            });
            n_reciprocal += 1;
        }
    }
    let (samples, n_merged) = average_duplicates(all);
    Tabulated {
        samples,
        n_input: input.len(),
        n_reciprocal,
        n_merged,
        worst_reciprocity,
    }
}

/// `measured` is sorted by key with unique keys (as `average_duplicates` returns it), so a
/// partner is found by binary search.
fn worst_reciprocity(measured: &[Sample]) -> Option<ReciprocityMismatch> {
    let keys: Vec<Key> = measured.iter().map(|s| key(s.ti, s.phr, s.tr)).collect();
    debug_assert!(keys.windows(2).all(|w| w[0] < w[1]), "sorted unique keys");
    let mut worst: Option<ReciprocityMismatch> = None;
    for a in measured.iter().filter(|s| s.ti < s.tr) {
        if let Ok(at) = keys.binary_search(&key(a.tr, a.phr, a.ti)) {
            let b = &measured[at];
            let mean = 0.5 * (a.q + b.q);
            let relative = if mean > 0.0 {
                (a.q - b.q).abs() / mean
            } else {
                0.0
            };
            if worst.is_none_or(|w| relative > w.relative) {
                worst = Some(ReciprocityMismatch {
                    relative,
                    a: *a,
                    b: *b,
                });
            }
        }
    }
    worst
}

/// The θi slices of sorted samples: `(θi, its samples)` in increasing θi.
pub fn slices(samples: &[Sample]) -> Vec<(f64, &[Sample])> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=samples.len() {
        if i == samples.len() || key(samples[i].ti, 0.0, 0.0) != key(samples[start].ti, 0.0, 0.0) {
            out.push((samples[start].ti, &samples[start..i]));
            start = i;
        }
    }
    out
}

/// Sorted distinct values of one coordinate (rounded like node keys).
pub fn axis(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut m: BTreeMap<i64, f64> = BTreeMap::new();
    for v in values {
        m.entry((v * KEY_STEPS_PER_DEGREE).round() as i64)
            .or_insert(v);
    }
    m.into_values().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(ti: f64, phr: f64, tr: f64, q: f64) -> Sample {
        Sample { ti, phr, tr, q }
    }

    #[test]
    fn reciprocity_adds_and_duplicates_average() {
        let t = tabulate(&[
            s(10.0, 0.0, 30.0, 1.0),
            s(30.0, 0.0, 10.0, 3.0),
            s(20.0, 5.0, 20.0, 2.0),
            s(20.0, 5.0, 20.0, 4.0),
        ]);
        assert_eq!(t.n_input, 4);
        assert_eq!(t.n_reciprocal, 2);
        assert_eq!(t.samples.len(), 3);
        // Sorted by θi, φr, θr.
        assert_eq!(t.samples[0], s(10.0, 0.0, 30.0, 2.0));
        assert_eq!(t.samples[1], s(20.0, 5.0, 20.0, 3.0));
        assert_eq!(t.samples[2], s(30.0, 0.0, 10.0, 2.0));
        let w = t.worst_reciprocity.unwrap();
        assert!((w.relative - 1.0).abs() < 1e-12);
    }

    #[test]
    fn axis_is_sorted_unique() {
        assert_eq!(axis([5.0, 0.0, 5.0000000001, 2.0]), vec![0.0, 2.0, 5.0]);
    }
}
