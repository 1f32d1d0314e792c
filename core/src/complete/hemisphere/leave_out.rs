//! The completion's own rules along θi tried on the data, for the uncertainty: the top
//! measured slice predicted from the slices below it by the grazing extension, and each inner
//! slice from its two neighbours by the linear combination. What they miss there, on measured
//! cells, is a floor for the u of the cells that the same rules make elsewhere
//! (`uncertainty`): "at least the leave-out prediction error of the nearest comparable measured
//! cells".
//!
//! Method. The smooth remainder ln R (ln S less the specular guide: what the slices
//! interpolate) is gathered per measured direction (φr, θr) over θi. Where a direction has
//! three slices or more:
//! - extension: the last slice left out and predicted by [`theta_i_weights`]'s continuation
//!   from the slices below it; the error per unit of Δt (the grazing variable) it was carried;
//! - between: each inner slice predicted by linear interpolation of its neighbours; the error
//!   at that midpoint of a gap twice the real one, taken as 4× the real midpoint error (a
//!   linear interpolant's error grows as the gap squared).
//!
//! Each error has the noise of the three readings taken out in quadrature, and errors are
//! pooled as root mean squares over bins of (φr, θr): the retro side, the sides, the specular
//! side, and rings toward grazing. A bin with fewer than [`MIN_IN_BIN`] errors takes its
//! θr band's pooled value, or the whole table's.
//!
//! Limits: the floor is local to the bin, not the cell; a plan whose slices share no
//! directions (a scattered adaptive plan) gives few triples, and then only the rules' own u
//! (`uncertainty::beyond`, `between`) applies.

use super::combine::{theta_i_weights, Combine, MAX_GRAZING_SLOPE};
use crate::interp::halfvec::{self, Guide};
use crate::interp::lobe::{grazing_t, RetroLobe};
use crate::raw::Sample;
use crate::tabulate::key;

/// φr bin edges (degrees): retro side, near it, the sides, near specular, specular side.
const PHR_EDGES: [f64; 4] = [10.0, 45.0, 135.0, 170.0];
/// θr bin edges (degrees).
const TR_EDGES: [f64; 4] = [40.0, 70.0, 80.0, 86.0];
const NP: usize = PHR_EDGES.len() + 1;
const NT: usize = TR_EDGES.len() + 1;
/// Fewer errors than this in a bin: it takes its θr band's pooled value.
const MIN_IN_BIN: usize = 3;

/// A measured cell: its direction's key (φr, θr), θi, φr, θr, ln R.
type Cell = ((i64, i64), f64, f64, f64, f64);

/// The floors, per bin: u of ln q per unit Δt beyond the last slice, and u at the midpoint
/// between two slices.
#[derive(Debug, Clone)]
pub(super) struct LeaveOut {
    per_dt: [f64; NP * NT],
    midpoint: [f64; NP * NT],
}

fn bin(phr: f64, tr: f64) -> usize {
    let p = PHR_EDGES.partition_point(|&e| e <= phr);
    let t = TR_EDGES.partition_point(|&e| e <= tr);
    t * NP + p
}

/// Root mean squares per bin, sparse bins filled from their θr band, then from all.
fn pooled(errors: &[(usize, f64)]) -> [f64; NP * NT] {
    let mut sum = [0.0; NP * NT];
    let mut count = [0usize; NP * NT];
    for &(b, e) in errors {
        sum[b] += e * e;
        count[b] += 1;
    }
    let all_n: usize = count.iter().sum();
    let all = if all_n > 0 {
        (sum.iter().sum::<f64>() / all_n as f64).sqrt()
    } else {
        0.0
    };
    let mut out = [0.0; NP * NT];
    for t in 0..NT {
        let band = t * NP..(t + 1) * NP;
        let band_n: usize = count[band.clone()].iter().sum();
        let band_rms = if band_n >= MIN_IN_BIN {
            (sum[band.clone()].iter().sum::<f64>() / band_n as f64).sqrt()
        } else {
            all
        };
        for b in band {
            out[b] = if count[b] >= MIN_IN_BIN {
                (sum[b] / count[b] as f64).sqrt()
            } else {
                band_rms
            };
        }
    }
    out
}

impl LeaveOut {
    /// From the slices the completion grids (θi increasing), its lobe and guide, and the
    /// relative noise σ.
    pub(super) fn assess(
        slices: &[(f64, &[Sample])],
        lobe: Option<&RetroLobe>,
        guide: Option<&Guide>,
        sigma: f64,
    ) -> LeaveOut {
        // (direction key, θi, φr, θr, ln R), sorted by direction then θi.
        let mut cells: Vec<Cell> = slices
            .iter()
            .flat_map(|(_, nodes)| nodes.iter())
            .filter(|s| s.q > 0.0)
            .map(|s| {
                let k = key(s.ti, s.phr, s.tr);
                let r =
                    halfvec::ln_smooth(s, lobe) - guide.map_or(0.0, |g| g.ln_at(s.ti, s.phr, s.tr));
                ((k.1, k.2), s.ti, s.phr, s.tr, r)
            })
            .collect();
        cells.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let var = sigma * sigma;
        let (mut ext, mut mid) = (Vec::new(), Vec::new());
        for run in cells.chunk_by(|a, b| a.0 == b.0) {
            if run.len() < 3 {
                continue;
            }
            let (phr, tr) = (run[0].2, run[0].3);
            let b = bin(phr, tr);
            let ti: Vec<f64> = run.iter().map(|c| c.1).collect();
            let r: Vec<f64> = run.iter().map(|c| c.4).collect();
            let n = run.len();
            // The last slice from those below it, by the completion's own continuation.
            if let Combine::Grazing(a, c, dt) = theta_i_weights(&ti[..n - 1], ti[n - 1]) {
                let base = grazing_t(ti[c]) - grazing_t(ti[a]);
                if dt > 0.0 && base > 0.0 {
                    let slope = ((r[c] - r[a]) / base).clamp(-MAX_GRAZING_SLOPE, MAX_GRAZING_SLOPE);
                    let e = r[n - 1] - (r[c] + slope * dt);
                    let k = dt / base;
                    let noise = var * (1.0 + (1.0 + k).powi(2) + k * k);
                    ext.push((b, (e * e - noise).max(0.0).sqrt() / dt));
                }
            }
            for w in 1..n - 1 {
                let u = (ti[w] - ti[w - 1]) / (ti[w + 1] - ti[w - 1]);
                let e = r[w] - ((1.0 - u) * r[w - 1] + u * r[w + 1]);
                let noise = var * (1.0 + (1.0 - u).powi(2) + u * u);
                mid.push((b, 0.25 * (e * e - noise).max(0.0).sqrt()));
            }
        }
        LeaveOut {
            per_dt: pooled(&ext),
            midpoint: pooled(&mid),
        }
    }

    /// The floor of u for a cell `dt` beyond the last slice, at `(phr, tr)`.
    pub(super) fn beyond(&self, phr: f64, tr: f64, dt: f64) -> f64 {
        self.per_dt[bin(phr, tr)] * dt.abs()
    }

    /// The floor of u between two slices, weight `wa` on the lower, at `(phr, tr)`.
    pub(super) fn between(&self, phr: f64, tr: f64, wa: f64) -> f64 {
        self.midpoint[bin(phr, tr)] * 4.0 * wa * (1.0 - wa)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slices_of(q: impl Fn(f64, f64, f64) -> f64) -> Vec<Sample> {
        let mut out = Vec::new();
        for i in 0..=8 {
            let ti = 10.0 * i as f64;
            for j in 0..=18 {
                for k in 0..=17 {
                    let (phr, tr) = (10.0 * j as f64, 5.0 * k as f64);
                    out.push(Sample {
                        ti,
                        phr,
                        tr,
                        q: q(ti, phr, tr),
                    });
                }
            }
        }
        out
    }

    fn assess(samples: &[Sample]) -> LeaveOut {
        let slices = crate::tabulate::slices(samples);
        LeaveOut::assess(&slices, None, None, 0.0)
    }

    #[test]
    fn a_surface_linear_in_the_grazing_variable_leaves_no_floor_and_a_rise_does() {
        // ln q linear in t(θi): the continuation is exact.
        let flat = assess(&slices_of(|ti, _, tr| {
            0.05 * (0.3 * grazing_t(ti) + tr / 300.0).exp()
        }));
        assert!(flat.beyond(90.0, 60.0, 1.0) < 1e-9);
        // A rise steepening toward grazing: the top slice is under-predicted.
        let rising = assess(&slices_of(|ti, _, _| {
            0.05 * (1.0 + 4.0 * (ti / 80.0).powi(8))
        }));
        assert!(rising.beyond(90.0, 60.0, 1.0) > 0.05, "{rising:?}");
        assert!(rising.between(90.0, 60.0, 0.5) > 0.0);
    }
}
