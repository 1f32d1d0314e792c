//! The nodal fits of the cubic Shepard build: CSHEP2's neighbour selection, the weighted
//! regression accumulated as normal equations and factored by Cholesky, and the solve that
//! brings in a node set's values.

use super::{Fits, Params, Regression, ShepardError, CONDITION_TOLERANCE, FACTOR, TIE_TOLERANCE};

/// The weight of a neighbour at offset (dx, dy) in a nodal fit of radius `rc`:
/// ((rc − d) / (rc d)), zero at d = 0 or d ≥ rc.
pub(super) fn row_weight(dx: f64, dy: f64, rc: f64) -> f64 {
    let d = (dx * dx + dy * dy).sqrt();
    if d <= 0.0 || d >= rc {
        return 0.0;
    }
    (rc - d) / rc / d
}

/// One row of the weighted regression for node k: cubic, quadratic, linear terms scaled by
/// s3, s2, s1, and the right-hand side, all times the weight `w` (see [`row_weight`]).
pub(super) fn regression_row(dx: f64, dy: f64, df: f64, s: (f64, f64, f64), w: f64) -> [f64; 10] {
    if w == 0.0 {
        return [0.0; 10];
    }
    let (w1, w2, w3) = (s.0 * w, s.1 * w, s.2 * w);
    [
        dx * dx * dx * w3,
        dx * dx * dy * w3,
        dx * dy * dy * w3,
        dy * dy * dy * w3,
        dx * dx * w2,
        dx * dy * w2,
        dy * dy * w2,
        dx * w1,
        dy * w1,
        df * w,
    ]
}

/// Adds the outer product of one augmented row to the upper triangle of `g`.
pub(super) fn accumulate(g: &mut [[f64; 10]; 10], row: &[f64; 10]) {
    for i in 0..10 {
        let ri = row[i];
        for j in i..10 {
            g[i][j] += ri * row[j];
        }
    }
}

/// Upper Cholesky factor R of the 9×9 normal matrix, with column 9 holding Rᵀ⁻¹(Aᵀb). A
/// non-positive pivot (rank deficiency) leaves a zero diagonal, which fails the conditioning
/// test like CSHEP2's zero diagonal of R does.
pub(super) fn cholesky(g: &[[f64; 10]; 10]) -> [[f64; 10]; 10] {
    let mut r = [[0.0f64; 10]; 10];
    for i in 0..9 {
        let d = g[i][i] - (0..i).map(|k| r[k][i] * r[k][i]).sum::<f64>();
        if d <= 0.0 {
            return r;
        }
        let rii = d.sqrt();
        r[i][i] = rii;
        for j in i + 1..10 {
            r[i][j] = (g[i][j] - (0..i).map(|k| r[k][i] * r[k][j]).sum::<f64>()) / rii;
        }
    }
    r
}

pub(super) fn min_abs_diag(r: &[[f64; 10]; 10], cols: std::ops::Range<usize>) -> f64 {
    cols.map(|i| r[i][i].abs()).fold(f64::INFINITY, f64::min)
}

/// Pass 1 of a nodal fit: how many neighbours, the squared weight and fit radii, the column
/// scale. Depends on the neighbour distances only, so the weight radius is known before (and
/// without) the regression.
pub(super) struct Selection {
    pub(super) rws: f64,
    pub(super) rc: f64,
    pub(super) neq: usize,
    pub(super) sfs: f64,
    pub(super) rs: f64,
    /// How many entries of the neighbour list it read.
    pub(super) read: usize,
}

/// Pass 1 for one node from its sorted neighbours `near`; `None` when `near` is shorter than
/// `lmax` and the selection needed more of them.
pub(super) fn select(
    near: &[(f64, usize)],
    p: Params,
    lmax: usize,
) -> Result<Option<Selection>, ShepardError> {
    let tied = |rs: f64, rsold: f64| (rs - rsold) / rs < TIE_TOLERANCE;
    let (mut rs, mut sum, mut rws, mut rc) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut lnp, mut neq, mut sfs) = (0usize, 0usize, 0.0);
    let ncw = p.nc.max(p.nw);
    loop {
        sum += rs;
        if lnp == lmax {
            if rws == 0.0 {
                rws = 1.1 * rs;
            }
            if rc == 0.0 {
                neq = lmax;
                rc = (1.1 * rs).sqrt();
                sfs = neq as f64 / sum;
            }
            break;
        }
        lnp += 1;
        if lnp > near.len() {
            return Ok(None);
        }
        let rsold = rs;
        rs = near[lnp - 1].0;
        if rs == 0.0 {
            return Err(ShepardError::DuplicateNodes);
        }
        if tied(rs, rsold) {
            continue;
        }
        if rws == 0.0 && lnp > p.nw {
            rws = rs;
        }
        if rc == 0.0 && lnp > p.nc {
            neq = lnp - 1;
            rc = rs.sqrt();
            sfs = neq as f64 / sum;
        }
        if lnp > ncw {
            break;
        }
    }
    Ok(Some(Selection {
        rws,
        rc,
        neq,
        sfs,
        rs,
        read: lnp,
    }))
}

/// Plans the nodal cubic of node `k` from its neighbours `near` (sorted by distance, at most
/// `lmax` long): returns its weight radius and its factored regression, or `None` if `near` is
/// shorter than `lmax` and the selection needed more of them. Follows CSHEP2's selection:
/// the fit takes every node strictly inside Rc, the distance of the first neighbour beyond the
/// NC-th that is not tied with its predecessor; when the fit is ill-conditioned, equations are
/// added one distance-group at a time (earlier rows keep their weights, as in CSHEP2), and at
/// the neighbour limit the cubic terms are damped toward a quadratic. All of this depends on
/// positions only; [`solve`] brings in the values.
pub(super) fn plan_node(
    k: usize,
    x: &[f64],
    y: &[f64],
    near: &[(f64, usize)],
    p: Params,
    lmax: usize,
    fits: &mut Fits,
) -> Result<Option<f64>, ShepardError> {
    let tied = |rs: f64, rsold: f64| (rs - rsold) / rs < TIE_TOLERANCE;
    let Some(Selection {
        rws,
        mut rc,
        mut neq,
        sfs,
        mut rs,
        mut read,
    }) = select(near, p, lmax)?
    else {
        return Ok(None);
    };
    let rw = rws.sqrt();
    let sf = sfs.sqrt();
    let scale = (sf, sfs, sf * sfs);

    // Pass 2: the weighted regression, accumulated as normal equations G = AᵀA (the
    // right-hand side is left to `solve`). Its Cholesky factor is CSHEP2's Givens R up to row
    // signs, so the conditioning test on |diag R| and the incremental row additions keep their
    // meaning; accumulating is several times faster than rotating each row in, and after
    // Renka's column scaling the system is well enough conditioned that squaring it costs
    // ~1e-12 relative (checked against Scilab).
    let (xk, yk) = (x[k], y[k]);
    let mut g = [[0.0f64; 10]; 10];
    // This node's row weights go after the earlier nodes'; dropped again if it fails.
    let weights = &mut fits.weights;
    let start = weights.len();
    let rows = |weights: &Vec<f64>| weights.len() - start;
    let mut chol;
    // Σ |row_i| w over the rows and the largest w, for `solve_bound`.
    let (mut alpha, mut wmax) = ([0.0f64; 9], 0.0f64);
    loop {
        while rows(weights) < neq {
            let np = near[rows(weights)].1;
            let (dx, dy) = (x[np] - xk, y[np] - yk);
            let w = row_weight(dx, dy, rc);
            let row = regression_row(dx, dy, 0.0, scale, w);
            accumulate(&mut g, &row);
            for (a, r) in alpha.iter_mut().zip(&row) {
                *a += r.abs() * w;
            }
            wmax = wmax.max(w);
            weights.push(w);
        }
        chol = cholesky(&g);
        if min_abs_diag(&chol, 0..9) * rc >= CONDITION_TOLERANCE {
            break;
        }
        if neq == lmax {
            // Damp the third partials: add the equations STF·a_j = 0 for the cubic terms.
            let stf = 1.0 / rc;
            for (j, gj) in g.iter_mut().enumerate().take(4) {
                gj[j] += stf * stf;
            }
            chol = cholesky(&g);
            if min_abs_diag(&chol, 4..9) * rc < CONDITION_TOLERANCE {
                weights.truncate(start);
                return Err(ShepardError::Collinear);
            }
            break;
        }
        // Add the next group of equidistant neighbours with a larger radius.
        loop {
            let rsold = rs;
            neq += 1;
            if neq == lmax {
                rc = (1.1 * rs).sqrt();
                break;
            }
            if neq >= near.len() {
                weights.truncate(start);
                return Ok(None);
            }
            rs = near[neq].0;
            read = read.max(neq + 1);
            if !tied(rs, rsold) {
                rc = rs.sqrt();
                break;
            }
        }
    }
    // The rows read the first `neq` entries, within what the selection read.
    read = read.max(neq);
    fits.regressions.push(Regression {
        weights: start..weights.len(),
        scale,
        read,
        bound: solve_bound(&chol, &alpha, wmax, scale),
    });
    for row in &chol[..9] {
        fits.factors.extend_from_slice(&row[..9]);
    }
    Ok(Some(rw))
}

/// Γ, a bound from positions alone on every magnitude [`solve`] computes, per unit of the
/// largest |f[np] − f[k]| over the rows: if that largest difference M is finite and Γ·M ≤
/// [`FINITE_WITHIN`], nothing can overflow, so `solve` returns coefficients (`Some`) whatever
/// the values — which a build for some evaluation points uses to skip the solves of the nodes
/// they do not reach, while failing exactly where a full build fails. With row values a_ri
/// (weight included) and row weights w_r, the right-hand side is Σ_r a_ri·(Δf_r·w_r), at most
/// α_i·M with α_i = Σ_r |a_ri| w_r (`alpha`; every partial sum and product too); the forward
/// substitution's numerators are at most N_i = α_i + Σ_m |r_mi| ζ_m and its results
/// ζ_i = N_i / |r_ii| (times M); the back substitution's likewise from the ζ, and the scaled
/// coefficients from those. All are non-negative, so their sum bounds each, and a NaN or ∞
/// among them (a zero pivot) makes it non-finite: ∞, never skipped. Rounding (here and in
/// `solve`) is a relative (1 + 2⁻⁵³)^K with K ≈ rows + 40, far inside the margins.
fn solve_bound(r: &[[f64; 10]; 10], alpha: &[f64; 9], wmax: f64, s: (f64, f64, f64)) -> f64 {
    let inv: [f64; 9] = std::array::from_fn(|i| 1.0 / r[i][i].abs());
    let mut total = wmax;
    let mut zeta = [0.0f64; 9];
    for i in 0..9 {
        let n = alpha[i] + (0..i).map(|m| r[m][i].abs() * zeta[m]).sum::<f64>();
        zeta[i] = n * inv[i];
        total += alpha[i] + n + zeta[i];
    }
    let mut gamma = [0.0f64; 9];
    for row in (0..9).rev() {
        let n = zeta[row]
            + (row + 1..9)
                .map(|j| r[row][j].abs() * gamma[j])
                .sum::<f64>();
        gamma[row] = n * inv[row];
        let scale = match row {
            0..=3 => s.2,
            4..=6 => s.1,
            _ => s.0,
        };
        total += n + gamma[row] * (1.0 + scale.abs());
    }
    if total.is_finite() {
        total * (1.0 + 1e-9)
    } else {
        f64::INFINITY
    }
}

/// How large Γ·M may be for [`solve`] to be known finite: far below f64::MAX (1.8e308).
pub(super) const FINITE_WITHIN: f64 = 1e300;

/// Whether [`solve`] for node `k` with the values `f` is known to return `Some` without
/// running it (see [`solve_bound`]): a few subtractions instead of the solve.
pub(super) fn solve_is_finite(
    k: usize,
    f: &[f64],
    near: &[u32],
    fits: &Fits,
    regression: usize,
) -> bool {
    let reg = &fits.regressions[regression];
    let fk = f[k];
    let mut most = 0.0f64;
    for &np in near.iter().take(reg.weights.len()) {
        // The difference `solve` forms.
        let df = (f[np as usize] - fk).abs();
        if !df.is_finite() {
            return false;
        }
        most = most.max(df);
    }
    reg.bound * most <= FINITE_WITHIN
}

/// The coefficients of node `k`'s cubic for the values `f`, from its planned regression:
/// the right-hand side Aᵀb accumulated row by row, Rᵀ⁻¹(Aᵀb) and R a = that, then the column
/// scaling undone; `None` when they are not finite. The operations and their order are those
/// of one Cholesky factorisation of the augmented [A b]ᵀ[A b] (its last column), so the result
/// does not depend on whether the factor was computed with these values or shared.
pub(super) fn solve(
    k: usize,
    x: &[f64],
    y: &[f64],
    f: &[f64],
    near: &[u32],
    fits: &Fits,
    regression: usize,
) -> Option<[f64; 9]> {
    let reg = &fits.regressions[regression];
    let factor: &[f64; FACTOR] = fits.factors[regression * FACTOR..(regression + 1) * FACTOR]
        .try_into()
        .expect("FACTOR entries per regression");
    let (xk, yk, fk) = (x[k], y[k], f[k]);
    let mut atb = [0.0f64; 9];
    for (&np, &w) in near.iter().zip(&fits.weights[reg.weights.clone()]) {
        let np = np as usize;
        let row = regression_row(x[np] - xk, y[np] - yk, f[np] - fk, reg.scale, w);
        for (s, &v) in atb.iter_mut().zip(&row[..9]) {
            *s += v * row[9];
        }
    }
    let r = |i: usize, j: usize| factor[i * 9 + j];
    let mut z = [0.0f64; 9];
    for i in 0..9 {
        z[i] = (atb[i] - (0..i).map(|m| r(m, i) * z[m]).sum::<f64>()) / r(i, i);
    }
    let mut c = [0.0; 9];
    for row in (0..9).rev() {
        let t: f64 = (row + 1..9).map(|j| r(row, j) * c[j]).sum();
        c[row] = (z[row] - t) / r(row, row);
    }
    for v in &mut c[0..4] {
        *v *= reg.scale.2;
    }
    for v in &mut c[4..7] {
        *v *= reg.scale.1;
    }
    for v in &mut c[7..9] {
        *v *= reg.scale.0;
    }
    c.iter().all(|v| v.is_finite()).then_some(c)
}
