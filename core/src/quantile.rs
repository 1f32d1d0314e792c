//! Order statistics, one meaning each, for every part of gonio that needs them: the median
//! ([`median`], the mean of the two middle values of an even count), the value at a rank of
//! the sorted values ([`values_at_ranks`], found without sorting), and the nearest rank of a
//! quantile ([`nearest_rank`]: round((n − 1)·f), the rank the reports' percentiles use).

use rayon::prelude::*;

/// The median of `v` (reordered in place): the middle value, or for an even count the mean of
/// the two middle values; `None` when `v` is empty. NaN sorts above every number
/// ([`f64::total_cmp`]).
pub fn median(v: &mut [f64]) -> Option<f64> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    let (below, upper, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    Some(if n.is_multiple_of(2) {
        let lower = below.iter().copied().max_by(f64::total_cmp).expect("n ≥ 2");
        0.5 * (lower + *upper)
    } else {
        *upper
    })
}

/// The rank round((n − 1)·f) of the f-quantile among `n` sorted values (0 ≤ f ≤ 1; n ≥ 1).
pub fn nearest_rank(n: usize, f: f64) -> usize {
    debug_assert!(n > 0 && (0.0..=1.0).contains(&f), "n = {n}, f = {f}");
    ((n - 1) as f64 * f).round() as usize
}

/// The values `v` sorted by [`f64::total_cmp`] holds at `ranks` (each below `v.len()`),
/// without sorting it. The values' order keys (unsigned integers in `total_cmp` order) are
/// split into 2¹⁶ equal buckets between the least and the largest key; one pass counts the
/// values per bucket, which tells the bucket of each rank and its rank inside; a second pass
/// gathers the values of those buckets, and a selection among them gives the answer. Each
/// pass runs in parallel and none copies `v`.
///
/// # Panics
/// If a rank is not below `v.len()`.
pub fn values_at_ranks(v: &[f64], ranks: &[usize]) -> Vec<f64> {
    // Written here rather than a sort or a crate's selection because the reports ask it of
    // every table: about 5 ms for the 1.5 million cells of a 1° table, where sorting them took
    // 60 ms and a selection on a copy 7–10 (measured 2026-12).
    const BUCKETS: usize = 1 << 16;
    /// An unsigned key in the order of `total_cmp`: negatives (sign bit set) reversed, below
    /// the positives.
    fn key(x: f64) -> u64 {
        let b = x.to_bits();
        if b >> 63 == 1 {
            !b
        } else {
            b | 1 << 63
        }
    }
    for &r in ranks {
        assert!(r < v.len(), "rank {r} of {} values", v.len());
    }
    if ranks.is_empty() {
        return Vec::new();
    }
    // One piece per thread: a count per rayon split would zero and add up dozens of them.
    let piece = v.len().div_ceil(rayon::current_num_threads()).max(1 << 14);
    let (lo, hi) = v
        .par_chunks(piece)
        .map(|c| {
            c.iter().fold((u64::MAX, 0), |(lo, hi), &x| {
                (lo.min(key(x)), hi.max(key(x)))
            })
        })
        .reduce(|| (u64::MAX, 0), |a, b| (a.0.min(b.0), a.1.max(b.1)));
    // The least shift that brings the key range under BUCKETS.
    let shift = 64 - ((hi - lo) >> 16).leading_zeros();
    let bucket = |x: f64| ((key(x) - lo) >> shift) as usize;
    let counts = v
        .par_chunks(piece)
        .map(|c| {
            let mut h = vec![0usize; BUCKETS];
            c.iter().for_each(|&x| h[bucket(x)] += 1);
            h
        })
        .reduce_with(|mut a, b| {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
            a
        })
        .expect("v is not empty");
    // Bucket of each rank, and its rank among that bucket's values.
    let places: Vec<(usize, usize)> = ranks
        .iter()
        .map(|&r| {
            let mut below = 0;
            for (b, &c) in counts.iter().enumerate() {
                if r < below + c {
                    return (b, r - below);
                }
                below += c;
            }
            unreachable!("the counts add up to v.len()")
        })
        .collect();
    let wanted: Vec<usize> = places.iter().map(|p| p.0).collect();
    let gathered: Vec<f64> = v
        .par_chunks(piece)
        .map(|c| {
            c.iter()
                .copied()
                .filter(|&x| wanted.contains(&bucket(x)))
                .collect::<Vec<f64>>()
        })
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a
        });
    places
        .iter()
        .map(|&(b, inside)| {
            let mut in_bucket: Vec<f64> = gathered
                .iter()
                .copied()
                .filter(|&x| bucket(x) == b)
                .collect();
            *in_bucket.select_nth_unstable_by(inside, f64::total_cmp).1
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0]), Some(3.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0]), Some(3.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&mut [f64::NAN, 1.0, 2.0]), Some(2.0));
    }

    #[test]
    fn nearest_ranks_round_the_scaled_count() {
        assert_eq!(nearest_rank(1, 0.95), 0);
        assert_eq!(nearest_rank(101, 0.5), 50);
        assert_eq!(nearest_rank(100, 0.95), 94);
        assert_eq!(nearest_rank(100, 1.0), 99);
    }

    #[test]
    fn values_at_ranks_are_those_of_the_sorted_values() {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut v: Vec<f64> = (0..200_000)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let r = (x >> 11) as f64 / (1u64 << 53) as f64;
                match i % 7 {
                    0 => 0.0125,
                    1 => -r * 1e3,
                    2 => r * 1e-300,
                    3 => -0.0,
                    _ => r,
                }
            })
            .collect();
        let mut sorted = v.clone();
        sorted.sort_by(f64::total_cmp);
        let ranks: Vec<usize> = [0, 1, 2, 1000, 28_571, 100_000, 150_001, 190_000, 199_999]
            .into_iter()
            .collect();
        let got = values_at_ranks(&v, &ranks);
        for (r, g) in ranks.iter().zip(got) {
            assert_eq!(g.to_bits(), sorted[*r].to_bits(), "rank {r}");
        }
        v.truncate(1);
        assert_eq!(values_at_ranks(&v, &[0]), vec![0.0125]);
    }
}
