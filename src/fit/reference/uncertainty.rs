//! How sure the grey stage is of each parameter: the covariance of the
//! parameters at the final Levenberg-Marquardt point, as a sandwich
//! `(J^T J)^-1 (sum r_i^2 j_i j_i^T / (1 - h_i)^2) (J^T J)^-1` (HC3, `h_i` each
//! observation's leverage), with `J` the exact
//! Jacobian of the robust (Cauchy) residuals in sensor-noise units (so the
//! robust weights are in it). The plain `s^2 (J^T J)^-1` assumes the weights are
//! inverse variances, which the confidence weights are not; the sandwich holds
//! either way and widens where model error or outliers remain. Mapped by the
//! delta method to the quantities a scientist reads (`ParamSigma`).

use super::cost::solved_value;
#[allow(clippy::wildcard_imports)]
use super::*;

/// Ridge added to the diagonal of `J^T J` relative to its trace, so that a
/// parameter the data does not constrain gets a huge (capped) sigma instead of
/// a failed inversion.
const RIDGE: f64 = 1e-12;

/// The standard deviations of `lobe`'s grey parameters given the observations
/// it was fitted to (`c` the Cauchy scale and `isotropy` the prior's weight the
/// fit used); values the data does not constrain are capped
/// ([`ParamSigma::capped`]).
#[must_use]
pub fn grey_uncertainty(
    lobe: &Lobe,
    obs: &[GreyObs],
    tangent: Vec3,
    c: f64,
    isotropy: f64,
) -> ParamSigma {
    let p = to_params(lobe);
    let problem = GreyProblem::new(obs, tangent, c, isotropy, false);
    // The bread J^T J (with the isotropy prior), then the meat
    // sum r_i^2 j_i j_i^T / (1 - h_i)^2 over the observations with h_i their
    // leverage under the bread's inverse: the sandwich (MacKinnon and White's
    // HC3), right whatever the weights and the residuals' spread (the
    // confidence weights are not inverse variances, and model error or a
    // leftover outlier widens the residuals). HC3 rather than White's HC0
    // with n / (n - p): a parameter that few observations fix (F0, by the
    // grazing ones) is fitted to them, so their residuals understate its
    // spread; HC0 made F0 overconfident (54 / 85 % within 1 / 2 sd on Ward
    // truth).
    let (bread, rows) = problem.bread_and_rows(&p);
    let mut jtj = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    for a in 0..GREY_PARAMS {
        jtj[a][..GREY_PARAMS].copy_from_slice(&bread[a]);
    }
    let trace: f64 = (0..GREY_PARAMS).map(|a| jtj[a][a]).sum();
    for (a, row) in jtj.iter_mut().enumerate().take(GREY_PARAMS) {
        row[a] += RIDGE * trace.max(1e-300);
    }
    // The bread's inverse, column by column (a column that does not solve
    // leaves its parameters unconstrained: infinite, then capped).
    let mut inv = [[f64::NAN; MAX_PARAMS]; MAX_PARAMS];
    for k in 0..GREY_PARAMS {
        let mut e = [0.0f64; MAX_PARAMS];
        e[k] = 1.0;
        if let Some(x) = lm::cholesky_solve(&jtj, &e, GREY_PARAMS) {
            for (a, v) in x.iter().enumerate().take(GREY_PARAMS) {
                inv[a][k] = *v;
            }
        }
    }
    let mut inv_small = [[0.0f64; GREY_PARAMS]; GREY_PARAMS];
    for a in 0..GREY_PARAMS {
        inv_small[a].copy_from_slice(&inv[a][..GREY_PARAMS]);
    }
    let meat_small = grey::hc3_meat(&rows, &inv_small);
    let mut meat = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    for a in 0..GREY_PARAMS {
        meat[a][..GREY_PARAMS].copy_from_slice(&meat_small[a]);
    }
    // inv meat inv, in two products.
    let mut half = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    for a in 0..GREY_PARAMS {
        for y in 0..GREY_PARAMS {
            half[a][y] = (0..GREY_PARAMS).map(|x| inv[a][x] * meat[x][y]).sum();
        }
    }
    let mut cov = [[f64::INFINITY; MAX_PARAMS]; MAX_PARAMS];
    for a in 0..GREY_PARAMS {
        for b in 0..GREY_PARAMS {
            let v: f64 = (0..GREY_PARAMS).map(|y| half[a][y] * inv[y][b]).sum();
            cov[a][b] = if v.is_finite() { v } else { f64::INFINITY };
        }
    }
    sigmas_of(&p, &cov)
}

/// The delta method from the covariance of [`to_params`]'s parameters to
/// [`ParamSigma`].
fn sigmas_of(p: &[f64; MAX_PARAMS], cov: &[[f64; MAX_PARAMS]; MAX_PARAMS]) -> ParamSigma {
    let sd = |v: f64| {
        if v.is_finite() && v >= 0.0 {
            v.sqrt()
        } else {
            f64::INFINITY
        }
    };
    let f0 = logistic(p[2]);
    // ln(a_s F0) = ln a_s + ln F0, d ln F0 / d logit F0 = 1 - F0.
    let g = 1.0 - f0;
    let var_ln_spec = cov[1][1] + g * g * cov[2][2] + 2.0 * g * cov[1][2];
    let spec = p[1].exp() * f0;
    // The normal normalize(p, q, 1): its angular displacement per unit of the
    // slopes is A = [dn/dp, dn/dq]; the cone's larger axis is the largest
    // eigenvalue of A^T A times the slopes' covariance.
    let (sp, sq) = (p[6], p[7]);
    let u2 = sp * sp + sq * sq + 1.0;
    let u = u2.sqrt();
    let n = [sp / u, sq / u, 1.0 / u];
    let dn = |axis: usize| -> [f64; 3] {
        let mut e = [0.0; 3];
        e[axis] = 1.0;
        [0, 1, 2].map(|j| (e[j] - n[j] * n[axis]) / u)
    };
    let (a, b) = (dn(0), dn(1));
    let dot = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    let ata = [[dot(a, a), dot(a, b)], [dot(a, b), dot(b, b)]];
    let s = [[cov[6][6], cov[6][7]], [cov[7][6], cov[7][7]]];
    let m = [
        [
            ata[0][0] * s[0][0] + ata[0][1] * s[1][0],
            ata[0][0] * s[0][1] + ata[0][1] * s[1][1],
        ],
        [
            ata[1][0] * s[0][0] + ata[1][1] * s[1][0],
            ata[1][0] * s[0][1] + ata[1][1] * s[1][1],
        ],
    ];
    let tr = m[0][0] + m[1][1];
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let largest = tr / 2.0 + (tr * tr / 4.0 - det).max(0.0).sqrt();
    // The anisotropy angle means something only where the lobe is
    // anisotropic beyond its own error: a lobe round within two standard
    // deviations of ln(sigma_y / sigma_x) has any angle (capped), which the
    // linearisation would not say.
    let var_aspect = cov[3][3] + cov[4][4] - 2.0 * cov[3][4];
    let round = (p[4] - p[3]).abs() < 2.0 * sd(var_aspect);
    let alpha_deg = if round {
        f64::INFINITY
    } else {
        sd(cov[5][5]).to_degrees()
    };
    ParamSigma {
        normal_deg: (sd(largest).to_degrees()) as f32,
        ln_sigma_x: sd(cov[3][3]) as f32,
        ln_sigma_y: sd(cov[4][4]) as f32,
        specular: (spec * sd(var_ln_spec)) as f32,
        diffuse: sd(cov[0][0]) as f32,
        f0: (f0 * (1.0 - f0) * sd(cov[2][2])) as f32,
        alpha_deg: alpha_deg as f32,
    }
    .capped()
}

/// The standard deviations of the colour stage's six albedos (a_d R, G, B,
/// then a_s F0 R, G, B) at its solution `x` with normal matrix `m`: the
/// sandwich `M^-1 (sum_i W_i^2 r_i^2 a_i a_i^T) M^-1` over the observations
/// the solve used (`on`: grey, colour per channel; empty: all), scaled by
/// `N / (N - 6)`; each capped at 1 (no constraint). Observations are weighted
/// as in the solve (confidence over the noise variance), so the residuals'
/// own spread, not the noise model, sets the error bars.
#[allow(clippy::too_many_arguments)]
pub(super) fn albedo_sd(
    grey_basis: &[(f32, f32)],
    colour_basis: &[(f32, f32)],
    f0: f64,
    px: &PixelObs,
    (grey_on, colour_on): (&[bool], &[[bool; 3]]),
    x: &[f64; 6],
    m: &[[f64; MAX_PARAMS]; MAX_PARAMS],
) -> [f32; 6] {
    let mut b = [[0.0f64; 6]; 6];
    let mut count = 0usize;
    let mut add = |a: [f64; 6], value: f64, w: f64| {
        let pred: f64 = a.iter().zip(x).map(|(a, x)| a * x).sum();
        let wr = w * (pred - value);
        for i in 0..6 {
            for j in 0..6 {
                b[i][j] += wr * wr * a[i] * a[j];
            }
        }
        count += 1;
    };
    for (k, (o, &(d, s))) in px.grey.iter().zip(grey_basis).enumerate() {
        if grey_on.get(k) == Some(&false) || o.weight <= 0.0 {
            continue;
        }
        let (d, s) = (f64::from(d), f64::from(s));
        let wt = o.weights.map(f64::from);
        let ns = noise_scale(o.value);
        add(
            [
                wt[0] * d,
                wt[1] * d,
                wt[2] * d,
                wt[0] * s,
                wt[1] * s,
                wt[2] * s,
            ],
            solved_value(o.value, o.clipped),
            f64::from(o.weight) / (ns * ns),
        );
    }
    for (k, (o, &(d, s))) in px.colour.iter().zip(colour_basis).enumerate() {
        for c in 0..3 {
            if o.weight[c] <= 0.0 || colour_on.get(k).is_some_and(|on| !on[c]) {
                continue;
            }
            let mut a = [0.0; 6];
            a[c] = f64::from(d);
            a[3 + c] = f64::from(s);
            let ns = noise_scale(o.rgb[c]);
            add(
                a,
                solved_value(o.rgb[c], o.clipped[c]),
                f64::from(o.weight[c]) / (ns * ns),
            );
        }
    }
    let mut sd = [1.0f32; 6];
    if count <= 6 {
        return sd;
    }
    // M^-1 column by column.
    let mut inv = [[0.0f64; 6]; 6];
    for (j, col) in inv.iter_mut().enumerate() {
        let mut e = [0.0f64; MAX_PARAMS];
        e[j] = 1.0;
        let Some(c) = lm::cholesky_solve(m, &e, 6) else {
            return sd;
        };
        col.copy_from_slice(&c[..6]);
    }
    let correction = count as f64 / (count - 6) as f64;
    for (i, out) in sd.iter_mut().enumerate() {
        // (M^-1 B M^-1)_ii; M^-1 is symmetric, inv[j] its column j.
        let mut v = 0.0;
        for j in 0..6 {
            for k in 0..6 {
                v += inv[j][i] * b[j][k] * inv[k][i];
            }
        }
        let scale = if i < 3 { 1.0 } else { f0 };
        let s = (v * correction).max(0.0).sqrt() * scale;
        if s.is_finite() {
            *out = (s as f32).min(1.0);
        }
    }
    sd
}
