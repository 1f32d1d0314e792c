//! The standard uncertainty u of ln q of every completed cell (k = 1, in the GUM's sense):
//! what the data leave undecided about the value the table holds there.
//!
//! Model. The table's value is the measured data's smooth part S, carried across θi, plus the
//! fitted lobe L. Its error has three sources, taken as independent and added in quadrature:
//!
//! 1. **Noise.** A cell's value is made of noisy nodes: u_noise = [`NOISE_SHARE`] · σ
//!    ([`SMOOTHED_NOISE_SHARE`] · σ for `--method smoothed`), σ the
//!    relative noise read from the reciprocal pairs (`tabulate::NoiseEstimate`), or
//!    [`ASSUMED_NOISE`] when the data hold too few pairs to read it.
//! 2. **Across θi.** Between two slices ln S is linear; its error grows with how much the two
//!    slices differ and peaks midway: u = [`BETWEEN`] · 4·w(1 − w) · |ln Sa − ln Sb|. Beyond
//!    the last covering slice (the grazing extension, or the one slice below the first) the
//!    slope is continued but not known: u = [`SLOPE`] · |slope| · Δt + [`REACH`] · Δt, Δt the
//!    distance in the grazing variable t = −ln(cos θi + 0.01) from the last slice — the
//!    both-grazing corner of a plan that stops at θi = 80° gets a large u, not a confident
//!    number. Reciprocal partners are combined weighted by the inverse of their variance
//!    (`reciprocity::symmetrize`), and their u by the same weights (their errors are not
//!    independent).
//! 3. **The lobe.** Where the lobe is a share f = L / (S + L) of the value, its error is f times:
//!    the misfit at the holes' rims (the rings' residual within 6° of retro, noise taken out),
//!    plus [`SHAPE`] per unit of ln L the lobe rises inside the smallest retro angle any ring
//!    saw (the peak is extrapolated from its flanks: a wrong shape errs in proportion to that
//!    rise), plus [`GROWTH`] per unit of t̄ past the last ring's θi (the growth toward grazing
//!    is extrapolated too: RL 30 m at θi = 88.76° from rings up to 80°); and, in quadrature,
//!    the largest change of ln q among the lobes whose residual the data cannot tell from the
//!    best's (`lobe::LobeFit::alternatives`), where the lobe is over 1 % of the smooth part.
//!
//! 4. **Within a slice.** Between its measured azimuths and rings, what linear interpolation
//!    misses there on the data (`leave_out::LeaveOut::within_slice`), and, with the specular
//!    guide, half its bend between a measured ring's measured azimuths (what the guide alone
//!    puts there), in quadrature.
//!
//! The factors are calibrated, never fitted per table: on the tuning surfaces of the
//! simulator zoo (`gonio_sim::models::Model::TUNING`), so that the true values at the
//! harness's test angles of each region fall within ±u 58–76 % of the time (68 % is ideal);
//! `cargo bench --bench accuracy` reports the coverage on the held-out surfaces, which were not
//! used (there it is 58–79 % in the interior and at grazing, 33–63 % in the retro hole and at
//! RL 30 m: see docs/accuracy.md).
//!
//! Limits: u is a local, per-cell figure: the errors of neighbouring cells are correlated
//! (they share nodes and the lobe), so an integral of the table (Q0, Qd) is no better known
//! than its cells are (see `road::Indicators::uncertainty_of`). A feature the data never
//! sampled at all (a second, narrower lobe inside the hole) is outside the model; its u is
//! the model's, not the truth's.

use crate::interp::lobe::RimFit;

/// Share of the single-reading noise σ a completed cell keeps.
pub const NOISE_SHARE: f64 = 0.6;
/// The same for `--method smoothed`, whose nodes keep less of it (local regression averages
/// it: 0.59σ at the nodes, `interp::smooth`).
pub const SMOOTHED_NOISE_SHARE: f64 = 0.4;
/// The relative noise assumed when the reciprocal pairs cannot tell it.
pub const ASSUMED_NOISE: f64 = 0.02;
/// Linear interpolation across θi: u per unit |ln Sa − ln Sb| at the midpoint.
pub const BETWEEN: f64 = 0.15;
/// Extension past the last slice: u per unit of |slope · Δt|.
pub const SLOPE: f64 = 0.1;
/// Extension past the last slice: u per unit of Δt, whatever the slope.
pub const REACH: f64 = 0.02;
/// The lobe inside the rim: u per unit of ln L risen.
pub const SHAPE: f64 = 0.08;
/// The lobe past the last ring: u per unit of t̄.
pub const GROWTH: f64 = 0.07;

/// u of linear interpolation between two slices with weight `wa` on `a`.
pub(super) fn between(wa: f64, a: f64, b: f64) -> f64 {
    BETWEEN * 4.0 * wa * (1.0 - wa) * (a - b).abs()
}

/// u of continuing a slope `slope` (ln S per unit t) by `dt` past the last slice.
pub(super) fn beyond(slope: f64, dt: f64) -> f64 {
    let dt = dt.abs();
    SLOPE * (slope * dt).abs() + REACH * dt
}

/// What the lobe's uncertainty is computed from: its rim misfit with the noise taken out, the
/// retro angle inside which it is extrapolated, the grazing variable past which its growth is.
#[derive(Debug, Clone, Copy)]
pub(super) struct LobeDoubt {
    misfit: f64,
    alpha_min: f64,
    t_top: f64,
}

impl LobeDoubt {
    /// From the rim fit and the noise σ.
    pub(super) fn new(rim: &RimFit, sigma: f64) -> LobeDoubt {
        LobeDoubt {
            misfit: (rim.rms * rim.rms - sigma * sigma).max(0.0).sqrt(),
            alpha_min: rim.alpha_min,
            t_top: rim.t_top,
        }
    }

    /// u of ln q from the lobe at a cell where the lobe is `share` of q, has risen by `rise`
    /// (ln L here − ln L at the smallest ring angle, when positive) and is at mean grazing
    /// variable `t_bar`.
    pub(super) fn at(&self, share: f64, rise: f64, t_bar: f64) -> f64 {
        share * (self.misfit + SHAPE * rise.max(0.0) + GROWTH * (t_bar - self.t_top).max(0.0))
    }

    /// The smallest retro angle any ring saw.
    pub(super) fn alpha_min(&self) -> f64 {
        self.alpha_min
    }
}

/// The cell's total u from its parts.
pub(super) fn total(noise: f64, across: f64, lobe: f64) -> f64 {
    (noise * noise + across * across + lobe * lobe).sqrt()
}
