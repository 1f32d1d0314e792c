//! Across θi: how each output θi is made from the gridded slices that cover it — linear
//! between two (in θi; between the last two in the grazing variable), the one slice, or the
//! bounded extension in the grazing variable past the last two, which continues the last
//! interval's line (a continuous slope where the measured θi end).

use crate::interp::lobe::grazing_t;

/// Largest |d ln S / dt| allowed when extending to grazing.
pub(super) const MAX_GRAZING_SLOPE: f64 = 1.0;

/// Smallest distance in the grazing variable t over which the extension's slope is taken
/// (t(80°) − t(70°) = 0.65: the paper's last two slices are far enough apart).
const SLOPE_BASE: f64 = 0.4;

/// How one output θi is obtained from the covering slices.
#[derive(Debug, Clone, Copy)]
pub(super) enum Combine {
    /// wa·a + (1 − wa)·b.
    Linear(usize, usize, f64),
    /// Extension beyond the last slice b, by `u` in grazing variable, with the slope from
    /// slice a < b (the nearest at least `SLOPE_BASE` below b in t).
    Grazing(usize, usize, f64),
    /// The one covering slice.
    Constant(usize),
}

/// How θi = `t` combines the covering slices, whose θi are `cover` (increasing).
pub(super) fn theta_i_weights(cover: &[f64], t: f64) -> Combine {
    let n = cover.len();
    // Never empty: the slices reaching the top θr cover every θr.
    if n == 1 || t <= cover[0] {
        return Combine::Constant(0);
    }
    if t >= cover[n - 1] {
        if t == cover[n - 1] {
            return Combine::Constant(n - 1);
        }
        // The slope is taken over at least SLOPE_BASE in t: from two slices a few degrees
        // apart (a dense plan's 77.5 and 80°) a difference of noisy values, divided by their
        // small distance, would swing the whole extension by the noise times Δt_out / Δt.
        let top = grazing_t(cover[n - 1]);
        let a = (0..n - 1)
            .rev()
            .find(|&a| top - grazing_t(cover[a]) >= SLOPE_BASE)
            .unwrap_or(0);
        return Combine::Grazing(a, n - 1, grazing_t(t) - top);
    }
    let b = cover.partition_point(|&s| s <= t);
    let a = b - 1;
    // Linear in θi, but between the last two slices linear in the grazing variable: the
    // extension beyond the last slice continues that same line, so the slope does not jump
    // where measured θi end (a kink there showed as a bump in the r-table).
    let wa = if b == n - 1 {
        (grazing_t(cover[b]) - grazing_t(t)) / (grazing_t(cover[b]) - grazing_t(cover[a]))
    } else {
        (cover[b] - t) / (cover[b] - cover[a])
    };
    Combine::Linear(a, b, wa)
}
