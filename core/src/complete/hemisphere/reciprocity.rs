//! Helmholtz reciprocity on the completed grid: each cell's ln S averaged with its partner's
//! q(θr, φr, θi) where both were computed, weighted by how well each is known.

/// Averages ln S (`ext`) with its reciprocal partner q(θr, φr, θi) where both are grid cells
/// and both were computed (`ext` rows of `pairs`, found through `slot`, `nj` φr each), and
/// their uncertainties (`across`) alike. Where one side's θi is a sparse slice that was not
/// gridded (`sparse`), the other side — gridded, and holding the measurement itself — is
/// copied instead. Each pair is handled once, whatever the order: the partner map is an
/// involution.
///
/// The two are estimates of one value made in different ways (the cell's by the slices that
/// cover its θi, the partner's by those that cover its own), so they are weighted by the
/// inverse of their variance `u² + floor²`: where one is a short step from measured slices
/// and the other a long extrapolation (just past the last measured θi, whose partner lies
/// near θi = 90), the mean follows the short step — equal weights made a bump in the r-table
/// there. The combined u is the weighted mean of the two (their errors are not independent).
#[allow(clippy::too_many_arguments)]
pub(super) fn symmetrize(
    ext: &mut [f64],
    across: &mut [f64],
    floor: f64,
    pairs: &[(usize, usize)],
    slot: &[Option<usize>],
    nt: usize,
    nj: usize,
    ti_of_tr: &[Option<usize>],
    tr_of_ti: &[Option<usize>],
    sparse: &[bool],
) {
    let floor2 = (floor * floor).max(1e-12);
    for (row, &(i, k)) in pairs.iter().enumerate() {
        let (Some(ik), Some(ki)) = (ti_of_tr[k], tr_of_ti[i]) else {
            continue;
        };
        if ik <= i {
            continue;
        }
        let Some(other) = slot[ik * nt + ki] else {
            continue;
        };
        for je in 0..nj {
            let (a, b) = (row * nj + je, other * nj + je);
            let (v, u) = match (sparse[i], sparse[ik]) {
                (true, false) => (ext[b], across[b]),
                (false, true) => (ext[a], across[a]),
                _ => {
                    let wa = 1.0 / (across[a] * across[a] + floor2);
                    let wb = 1.0 / (across[b] * across[b] + floor2);
                    let w = wa / (wa + wb);
                    (
                        w * ext[a] + (1.0 - w) * ext[b],
                        w * across[a] + (1.0 - w) * across[b],
                    )
                }
            };
            ext[a] = v;
            ext[b] = v;
            across[a] = u;
            across[b] = u;
        }
    }
}
