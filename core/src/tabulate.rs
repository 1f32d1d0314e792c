//! Tabulation, step 1 of the paper: reciprocity augmentation, duplicate averaging, sorting.
//!
//! Helmholtz reciprocity gives q(θi, φr, θr) = q(θr, φr, θi), so every point with θi ≠ θr
//! yields a second one for free. Points that then coincide (measured twice, or measured both
//! ways) are averaged. Coincidence is decided on angles rounded to 1e-6°, far below any
//! instrument's resolution, so that decimal noise in a file does not split a node in two.
//!
//! In the paper's (φr, θr) plane the θr = 0 row holds one node per φr, as Scilab treats them;
//! methods working on the hemisphere merge them (see `complete`).

use crate::raw::Sample;

/// Angles rounded to this many steps per degree form a node's identity.
const KEY_STEPS_PER_DEGREE: f64 = 1e6;

/// Integer key of a node, for exact grouping.
pub type Key = (i64, i64, i64);

/// The identity of `(ti, phr, tr)` after rounding.
pub fn key(ti: f64, phr: f64, tr: f64) -> Key {
    (steps(ti), steps(phr), steps(tr))
}

/// `(v · KEY_STEPS_PER_DEGREE).round() as i64`, to the bit, without the libm call that
/// `f64::round` is on the baseline x86-64 target (three per node key, thousands of keys per
/// completion). Below 2⁵² the fraction v − trunc(v) is exact (Sterbenz), so comparing it with
/// ±0.5 rounds half away from zero as `round` does; above, every f64 is an integer already,
/// and NaN goes to 0 either way.
fn steps(v: f64) -> i64 {
    let v = v * KEY_STEPS_PER_DEGREE;
    if v.is_nan() || v.abs() >= 4_503_599_627_370_496.0 {
        return v as i64;
    }
    let t = v as i64;
    let frac = v - t as f64;
    if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    }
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

/// The widest spread among the values of one point measured more than once (in the same
/// orientation), which averaging merges into one node.
#[derive(Debug, Clone, Copy)]
pub struct DuplicateSpread {
    /// (largest − smallest) / mean of the values.
    pub relative: f64,
    /// The point, with the smallest value.
    pub low: Sample,
    /// Its largest value.
    pub high: f64,
    /// How many times it was measured.
    pub count: usize,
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
    /// The widest spread among repeated measurements of one point, if any was repeated.
    pub worst_duplicate: Option<DuplicateSpread>,
    /// The measurement noise read from the points measured both ways, if there are enough.
    pub noise: Option<NoiseEstimate>,
}

/// The relative noise of single measurements, estimated from the reciprocal pairs.
///
/// Method: a point and its partner measure the same q (Helmholtz reciprocity), so the log ratio
/// of their means, divided by √(1/na + 1/nb) for na and nb readings, is the noise alone: a
/// sample of N(0, σ²) for multiplicative noise q·(1 + σz), σ small. σ is 1.4826 × the median of
/// its absolute values (the normal distribution's MAD scale), which a few pairs spoiled by a
/// real anisotropy or a bad reading cannot move much. Limits: it reads the noise where pairs
/// were measured (for the paper's plan, θi and θr both on its θi levels), and a sample that is
/// not reciprocal reads as noisier than it is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseEstimate {
    /// σ, relative (0.02 for 2 %).
    pub sigma: f64,
    /// Pairs it was read from.
    pub pairs: usize,
}

impl NoiseEstimate {
    /// The standard error of `sigma` for normal noise: the median absolute deviation has 37 %
    /// of the standard deviation's efficiency, so σ̂ scatters by about 1.16 σ / √pairs.
    pub fn standard_error(&self) -> f64 {
        1.16 * self.sigma / (self.pairs as f64).sqrt()
    }

    /// Whether the pairs agree too well to tell any noise (robust spread below 0.01 %): the
    /// input was most likely averaged over reciprocity before it was written.
    pub fn exact(&self) -> bool {
        self.sigma < 1e-4
    }

    /// One sentence for the user, as `gonio complete` and the run report give it.
    pub fn summary(&self) -> String {
        if self.exact() {
            format!(
                "the {} reciprocal pairs measured both ways agree (robust spread below 0.01 %): \
                 the noise cannot be read from them (already averaged over reciprocity?)",
                self.pairs
            )
        } else {
            format!(
                "measurement noise ≈ {:.1} ± {:.1} %, from {} reciprocal pairs measured both ways",
                100.0 * self.sigma,
                100.0 * self.standard_error(),
                self.pairs
            )
        }
    }
}

/// Fewer pairs than this give no estimate.
const MIN_NOISE_PAIRS: usize = 10;

/// The indices of `keys` sorted by key, equal keys in index order. Each key and its index
/// are packed into one u128 (components offset into 32 bits each), so the sort compares
/// integers and moves 16 bytes; keys beyond ±2³¹ steps (±2147°, no real angle) take a stable
/// sort of the tuples instead, with the same order.
fn key_order(keys: &[Key]) -> Vec<usize> {
    let small = |v: i64| i32::try_from(v).is_ok();
    if keys.len() > u32::MAX as usize
        || !keys.iter().all(|k| small(k.0) && small(k.1) && small(k.2))
    {
        let mut idx: Vec<usize> = (0..keys.len()).collect();
        idx.sort_by_key(|&i| keys[i]);
        return idx;
    }
    let offset = |v: i64| (v - i64::from(i32::MIN)) as u128;
    let mut packed: Vec<u128> = keys
        .iter()
        .enumerate()
        .map(|(i, k)| (offset(k.0) << 96) | (offset(k.1) << 64) | (offset(k.2) << 32) | i as u128)
        .collect();
    packed.sort_unstable();
    packed.into_iter().map(|p| (p as u32) as usize).collect()
}

/// The paper's tabulation: reciprocity, then duplicate averaging, then sorting.
///
/// One sort serves both the averaging and the reciprocity check: each node's run holds the
/// points measured there (in input order) and then the reciprocal images of the points
/// measured at its partner (in their input order), so the means of the two groups are what
/// averaging either set of measurements alone would give.
pub fn tabulate(input: &[Sample]) -> Tabulated {
    let n_input = input.len();
    let mut all = input.to_vec();
    for s in input {
        if key(s.ti, 0.0, 0.0) != key(s.tr, 0.0, 0.0) {
            all.push(Sample {
                ti: s.tr,
                tr: s.ti,
                ..*s
            });
        }
    }
    let n_reciprocal = all.len() - n_input;
    let keys: Vec<Key> = all.iter().map(|s| key(s.ti, s.phr, s.tr)).collect();
    let order = key_order(&keys);
    let total = all.len();
    let mut samples: Vec<Sample> = Vec::with_capacity(total);
    let mut worst: Option<ReciprocityMismatch> = None;
    let mut worst_duplicate: Option<DuplicateSpread> = None;
    // Per pair measured both ways: ln(qa / qb) / √(1/na + 1/nb).
    let mut pair_noise: Vec<f64> = Vec::new();
    let mut i = 0;
    while i < total {
        let first = order[i];
        let mut j = i + 1;
        while j < total && keys[order[j]] == keys[first] {
            j += 1;
        }
        let run = &order[i..j];
        // Summed from the first value on, as a running sum in order.
        let mean = |g: &[usize]| {
            g[1..].iter().fold(all[g[0]].q, |acc, &m| acc + all[m].q) / g.len() as f64
        };
        samples.push(Sample {
            q: mean(run),
            ..all[first]
        });
        // Measured here and measured at the partner: their means, compared once per pair,
        // from the side with θi < θr.
        let (direct, images) = run.split_at(run.partition_point(|&m| m < n_input));
        if direct.len() > 1 {
            let (lo, hi) = direct
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &m| {
                    (l.min(all[m].q), h.max(all[m].q))
                });
            let m = mean(direct);
            let relative = if m > 0.0 { (hi - lo) / m } else { 0.0 };
            if worst_duplicate.is_none_or(|w| relative > w.relative) {
                let low = direct
                    .iter()
                    .map(|&k| all[k])
                    .find(|s| s.q == lo)
                    .expect("the smallest is one of them");
                worst_duplicate = Some(DuplicateSpread {
                    relative,
                    low,
                    high: hi,
                    count: direct.len(),
                });
            }
        }
        if let Some(&a0) = direct.first() {
            let a = Sample {
                q: mean(direct),
                ..all[a0]
            };
            let b = match images.first() {
                // The partner as measured: the image's angles swapped back.
                Some(&b0) => Some(Sample {
                    ti: all[b0].tr,
                    tr: all[b0].ti,
                    q: mean(images),
                    ..all[b0]
                }),
                // θi and θr closer than the key's rounding: the point is its
                // own partner.
                None if keys[a0] == (keys[a0].2, keys[a0].1, keys[a0].0) => Some(a),
                None => None,
            };
            if let Some(b) = b.filter(|_| a.ti < a.tr) {
                if a.q > 0.0 && b.q > 0.0 && !images.is_empty() {
                    let spread = (1.0 / direct.len() as f64 + 1.0 / images.len() as f64).sqrt();
                    pair_noise.push((a.q / b.q).ln().abs() / spread);
                }
                let mean = 0.5 * (a.q + b.q);
                let relative = if mean > 0.0 {
                    (a.q - b.q).abs() / mean
                } else {
                    0.0
                };
                if worst.is_none_or(|w| relative > w.relative) {
                    worst = Some(ReciprocityMismatch { relative, a, b });
                }
            }
        }
        i = j;
    }
    let noise = (pair_noise.len() >= MIN_NOISE_PAIRS).then(|| NoiseEstimate {
        sigma: 1.4826 * crate::quantile::median(&mut pair_noise).expect("enough pairs"),
        pairs: pair_noise.len(),
    });
    Tabulated {
        n_merged: total - samples.len(),
        samples,
        n_input,
        n_reciprocal,
        worst_reciprocity: worst,
        worst_duplicate,
        noise,
    }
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
/// The first value given of each key is kept.
pub fn axis(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut values: Vec<f64> = values.into_iter().collect();
    // Runs of one value (the φr of sorted nodes) need one entry: the first stays.
    values.dedup_by(|a, b| a.to_bits() == b.to_bits());
    // Key and index packed into one integer (the key offset to unsigned): sorted, equal keys
    // are in input order, and the dedup keeps the first.
    let mut packed: Vec<u128> = values
        .iter()
        .enumerate()
        .map(|(i, &v)| ((steps(v) as u64 ^ (1 << 63)) as u128) << 64 | i as u128)
        .collect();
    packed.sort_unstable();
    packed.dedup_by_key(|p| *p >> 64);
    packed
        .into_iter()
        .map(|p| values[p as u64 as usize])
        .collect()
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
    fn key_steps_round_as_f64_round_does() {
        let mut values = vec![
            0.0,
            -0.0,
            2.5e-7,
            -2.5e-7,
            f64::from_bits(0.5e-6f64.to_bits() - 1),
            1.5e-6,
            -1.5e-6,
            89.9999995,
            -179.0000005,
            1e300,
            -1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            4_503_599_627.370_496,
        ];
        // Scattered decimal angles and their neighbours one ulp away.
        for i in 0..20_000 {
            let v = (i as f64 * 0.618_033_988_749_895).fract() * 360.0 - 90.0;
            values.extend([
                v,
                f64::from_bits(v.to_bits() + 1),
                f64::from_bits(v.to_bits() - 1),
            ]);
            let half = (i as f64 + 0.5) / KEY_STEPS_PER_DEGREE;
            values.extend([half, -half]);
        }
        for v in values {
            assert_eq!(steps(v), (v * KEY_STEPS_PER_DEGREE).round() as i64, "{v:e}");
        }
    }

    /// The reciprocity check by its definition: measured points averaged per node (values
    /// summed in input order), then each node with θi < θr against its partner's node.
    fn worst_by_definition(input: &[Sample]) -> Option<(u64, Sample, Sample)> {
        let mut nodes: std::collections::BTreeMap<Key, (Sample, f64, usize)> = Default::default();
        for p in input {
            let e = nodes.entry(key(p.ti, p.phr, p.tr)).or_insert((*p, 0.0, 0));
            e.1 = if e.2 == 0 { p.q } else { e.1 + p.q };
            e.2 += 1;
        }
        let averaged = |(s, sum, n): &(Sample, f64, usize)| Sample {
            q: sum / *n as f64,
            ..*s
        };
        let mut worst: Option<(u64, Sample, Sample)> = None;
        for (k, e) in &nodes {
            let a = averaged(e);
            let Some(f) = nodes.get(&(k.2, k.1, k.0)).filter(|_| a.ti < a.tr) else {
                continue;
            };
            let b = averaged(f);
            let mean = 0.5 * (a.q + b.q);
            let rel = if mean > 0.0 {
                (a.q - b.q).abs() / mean
            } else {
                0.0
            };
            if worst.is_none_or(|w| rel > f64::from_bits(w.0)) {
                worst = Some((rel.to_bits(), a, b));
            }
        }
        worst
    }

    #[test]
    fn reciprocity_check_equals_its_definition() {
        // Pairs measured both ways with noise, some several times, some one way only, some
        // on the diagonal, one a hair off it (its own partner after rounding).
        let mut input = Vec::new();
        for i in 0..400u64 {
            let h = |m: u64| ((i * m + 7) % 1009) as f64 / 1009.0;
            let (ti, tr, phr) = (
                5.0 * (i % 7) as f64,
                5.0 * (i % 11) as f64,
                10.0 * (i % 5) as f64,
            );
            input.push(s(ti, phr, tr, 1.0 + h(31)));
            if i % 3 != 0 {
                input.push(s(tr, phr, ti, 1.0 + h(57)));
            }
        }
        input.push(s(20.0, 0.0, 20.0 + 2e-7, 2.0));
        let t = tabulate(&input);
        let w = t.worst_reciprocity.expect("pairs measured both ways");
        let (rel, a, b) = worst_by_definition(&input).unwrap();
        assert_eq!((w.relative.to_bits(), w.a, w.b), (rel, a, b));
        assert!(w.relative > 0.1, "noise shows: {}", w.relative);
        // The hair-off-diagonal point alone: compared with itself.
        let own = tabulate(&[s(20.0, 0.0, 20.0 + 2e-7, 2.0), s(10.0, 0.0, 30.0, 1.0)]);
        let w = own.worst_reciprocity.unwrap();
        assert_eq!((w.relative, w.a, w.b), (0.0, w.a, w.a));
        assert_eq!(
            worst_by_definition(&[s(20.0, 0.0, 20.0 + 2e-7, 2.0)])
                .unwrap()
                .1,
            w.a
        );
    }

    #[test]
    fn noise_is_read_from_the_reciprocal_pairs() {
        // The paper's grid on the simulated asphalt, 2 % multiplicative noise: 756 pairs, so
        // the estimate's standard error is ~6 %; it must land within 15 % (here 2.19 %, and
        // 1.99 % measured twice over, the duplicates averaged first).
        let m = gonio_sim::models::Model::preset("asphalt").unwrap();
        // The paper's grid as the lab instrument reaches it (gonio's `plan::paper_grid`).
        let phrs = [0.0, 2.0, 5.0]
            .into_iter()
            .chain((1..=18).map(|i| 10.0 * i as f64));
        let trs: Vec<f64> = (0..=17)
            .map(|i| 5.0 * i as f64)
            .chain([88.0, 89.0])
            .collect();
        let at: Vec<(f64, f64, f64)> = (0..=8)
            .map(|i| 10.0 * i as f64)
            .flat_map(|ti| phrs.clone().map(move |p| (ti, p)))
            .flat_map(|(ti, p)| trs.iter().map(move |&t| (ti, p, t)))
            .filter(|&(ti, p, t)| crate::angles::retro_angle(ti, p, t) >= 2.5)
            .collect();
        let measured = |noise: f64, seed: u64| -> Vec<Sample> {
            at.iter()
                .zip(m.measure(&at, noise, seed))
                .map(|(&(ti, phr, tr), q)| s(ti, phr, tr, q))
                .collect()
        };
        let once = tabulate(&measured(0.02, 1)).noise.unwrap();
        assert!((0.017..0.023).contains(&once.sigma), "{once:?}");
        assert!(once.pairs > 500, "{once:?}");
        let mut twice = measured(0.02, 2);
        twice.extend(measured(0.02, 3));
        let twice = tabulate(&twice).noise.unwrap();
        assert!((0.017..0.023).contains(&twice.sigma), "{twice:?}");
        // Noise-free: the pairs agree (the model is reciprocal).
        assert!(tabulate(&measured(0.0, 1)).noise.unwrap().sigma < 1e-9);
        // Its standard error as stated: 400 draws of 50 pairs each scatter by 1.16 σ / √50.
        let pairs: Vec<(f64, f64, f64)> = (0..50).map(|k| (10.0, 3.6 * k as f64, 30.0)).collect();
        let both: Vec<(f64, f64, f64)> = pairs
            .iter()
            .flat_map(|&(a, p, b)| [(a, p, b), (b, p, a)])
            .collect();
        let draws: Vec<NoiseEstimate> = (0..400)
            .map(|seed| {
                let v: Vec<Sample> = both
                    .iter()
                    .zip(m.measure(&both, 0.02, 100 + seed))
                    .map(|(&(ti, phr, tr), q)| s(ti, phr, tr, q))
                    .collect();
                tabulate(&v).noise.unwrap()
            })
            .collect();
        let mean = draws.iter().map(|d| d.sigma).sum::<f64>() / 400.0;
        let sd = (draws.iter().map(|d| (d.sigma - mean).powi(2)).sum::<f64>() / 399.0).sqrt();
        let stated = draws[0].standard_error() * 0.02 / draws[0].sigma;
        assert!(
            (0.8 * stated..1.25 * stated).contains(&sd),
            "sd {sd}, stated {stated}"
        );
        assert!((0.019..0.021).contains(&mean), "mean {mean}");
        // Without pairs measured both ways, or too few, no estimate.
        let one_way: Vec<Sample> = measured(0.02, 1)
            .into_iter()
            .filter(|p| p.ti >= p.tr)
            .collect();
        assert_eq!(tabulate(&one_way).noise, None);
        assert_eq!(
            tabulate(&[s(10.0, 0.0, 30.0, 1.0), s(30.0, 0.0, 10.0, 1.1)]).noise,
            None
        );
    }

    #[test]
    fn key_order_is_the_stable_order_of_the_keys() {
        let keys: Vec<Key> = (0..500i64)
            .map(|i| ((i * 7919) % 13 - 6, (i * 104_729) % 5, -(i % 3) * 1_000_000))
            .collect();
        let mut stable: Vec<usize> = (0..keys.len()).collect();
        stable.sort_by_key(|&i| keys[i]);
        assert_eq!(key_order(&keys), stable);
        // Out of the packed range: the tuple sort, same order.
        let mut wide = keys.clone();
        wide.push((i64::from(i32::MAX) + 1, 0, 0));
        wide.push((i64::MIN, 3, 0));
        let mut stable: Vec<usize> = (0..wide.len()).collect();
        stable.sort_by_key(|&i| wide[i]);
        assert_eq!(key_order(&wide), stable);
    }

    #[test]
    fn axis_is_sorted_unique() {
        assert_eq!(axis([5.0, 0.0, 5.0000000001, 2.0]), vec![0.0, 2.0, 5.0]);
        // Of values with one key the first given stays, not the smallest.
        assert_eq!(
            axis([5.0000000001, 5.0, 5.0, -1.0]),
            vec![-1.0, 5.0000000001]
        );
    }
}
