//! The grey stage: the parameterisation that keeps every value in docs/model.md#parameter-maps's
//! ranges, the robust least-squares problem of a pixel's grey observations
//! (residuals, exact Jacobian, fused normal equations with their AVX2 twin) and
//! its Levenberg-Marquardt driver.

#[allow(clippy::wildcard_imports)]
use super::*;

pub(super) fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

pub(super) fn logit(p: f64) -> f64 {
    let p = p.clamp(1e-6, 1.0 - 1e-6);
    (p / (1.0 - p)).ln()
}

pub(super) const LN_SIGMA_MIN: f64 = -4.595; // ln(0.0101): just inside (0.01, 1]

/// The largest slope `n_x / n_z`, `n_y / n_z` of a fitted normal (zenith 87.1
/// degrees along an axis).
pub(super) const NORMAL_SLOPE_MAX: f64 = 20.0;

pub(super) fn project(p: &mut [f64; MAX_PARAMS]) {
    p[0] = p[0].clamp(0.0, 1.0);
    p[2] = p[2].clamp(-7.0, 7.0);
    // a_s F0 <= 1 (docs/model.md#parameter-maps): ln a_s <= -ln F0.
    p[1] = p[1].clamp(-14.0, -logistic(p[2]).ln());
    p[3] = p[3].clamp(LN_SIGMA_MIN, f64::from(SIGMA_MAX).ln());
    p[4] = p[4].clamp(LN_SIGMA_MIN, f64::from(SIGMA_MAX).ln());
    // Normal slopes up to 20 (87 degrees): a sphere's rim and a thread's flank
    // are normals, not outliers.
    p[6] = p[6].clamp(-NORMAL_SLOPE_MAX, NORMAL_SLOPE_MAX);
    p[7] = p[7].clamp(-NORMAL_SLOPE_MAX, NORMAL_SLOPE_MAX);
}

pub(super) fn to_params(l: &Lobe) -> [f64; MAX_PARAMS] {
    let n = l.normal;
    let nz = f64::from(n.z.max(0.05));
    let mut p = [0.0; MAX_PARAMS];
    p[0] = f64::from(l.a_d);
    p[1] = f64::from(l.a_s.max(1e-6)).ln();
    p[2] = logit(f64::from(l.f0));
    p[3] = f64::from(l.sigma_x.max(SIGMA_MIN)).ln();
    p[4] = f64::from(l.sigma_y.max(SIGMA_MIN)).ln();
    p[5] = f64::from(l.alpha);
    p[6] = f64::from(n.x) / nz;
    p[7] = f64::from(n.y) / nz;
    project(&mut p);
    p
}

pub(super) fn from_params(p: &[f64; MAX_PARAMS]) -> Lobe {
    Lobe {
        a_d: p[0] as f32,
        a_s: p[1].exp() as f32,
        f0: logistic(p[2]) as f32,
        sigma_x: p[3].exp() as f32,
        sigma_y: p[4].exp() as f32,
        alpha: p[5] as f32,
        normal: Vec3::new(p[6] as f32, p[7] as f32, 1.0).normalize(),
    }
}

/// Diffuse and specular basis values of an observation: the model is
/// `a_d * d + a_s * s`.
#[inline]
pub(super) fn basis(lobe: &Lobe, frame: &LocalFrame, l: Vec3, v: Vec3, norm: f32) -> (f32, f32) {
    let n_dot_l = frame.n.dot(l);
    if n_dot_l <= 0.0 {
        return (0.0, 0.0);
    }
    let (ll, vl) = (frame.to_local(l), frame.to_local(v));
    if ll.z <= 0.0 || vl.z <= 0.0 {
        return (0.0, 0.0);
    }
    let k = n_dot_l * norm;
    (
        k,
        PI * specular_lobe(lobe.f0, lobe.sigma_x, lobe.sigma_y, ll, vl) * k,
    )
}

/// A model error `e` (prediction minus value) as the fits count it: a
/// clipped sample (docs/fitting.md#clipped-samples) is a lower bound, so a
/// prediction at or above its clip level costs nothing.
#[inline]
pub(super) fn one_sided(o: &GreyObs, e: f64) -> f64 {
    if o.clipped && e > 0.0 { 0.0 } else { e }
}

/// The residual of observation `o` whose (one-sided, [`one_sided`]) model
/// error is `e` in noise units, at Cauchy scale `c`: the Cauchy loss as a
/// residual for a measurement, `sign(e) sqrt(rho(e))` with
/// `rho(e) = c^2 ln(1 + e^2 / c^2)`, and `e` itself for a clipped sample below
/// its level. A bound is certain where a measurement may be an outlier (a
/// shadow the model lacks): under the Cauchy loss a highlight predicted far
/// below its clip level weighed least of all, and with a truth that is not
/// Ward the fits left 11-33 % of the clipped samples below their levels.
/// libm's `ln_1p` was a third of the whole fit's time; `ln(1 + q)` is as exact
/// except for small `q`, where the series takes over (its error there is
/// below q^4 / 4).
#[inline]
pub(super) fn observation_residual(o: &GreyObs, e: f64, c: f64) -> f64 {
    if o.clipped {
        return e;
    }
    let q = e * e / (c * c);
    let ln_1p = if q < 1e-3 {
        q * (1.0 - q * (0.5 - q / 3.0))
    } else if q > 1e30 {
        (1.0 + q).ln()
    } else {
        // Single precision (relative error ~1e-7, far below the solver's
        // tolerance of 1e-4 of the cost) at half the cost of f64's.
        f64::from((1.0 + q as f32).ln())
    };
    e.signum() * c * ln_1p.sqrt()
}

#[inline]
pub(super) fn noise_scale(m: f32) -> f64 {
    f64::from(0.01 * m.abs() + 0.002)
}

/// The achromatic stage's least-squares problem over the parameters of
/// [`to_params`]. The Jacobian is exact ([`specular_lobe_gradient`] for the
/// lobe's parameters and its local directions, [`LocalFrame::derivative`] for
/// the normal's) and comes with the residuals in one pass per trial point
/// ([`GreyProblem::exact_pass`]), instead of a residual pass plus the eight of a
/// forward-difference Jacobian.
pub(super) struct GreyProblem<'a> {
    pub(super) obs: &'a [GreyObs],
    pub(super) tangent: Vec3,
    /// Weight of the isotropy prior, the residual after the observations'.
    pub(super) isotropy: f64,
    /// Cauchy loss scale.
    pub(super) c: f64,
    /// Use forward differences for every column (kept for the bench and the
    /// test that checks the exact columns against them).
    pub(super) finite_differences: bool,
    /// Per observation `sqrt(weight / count) / noise_scale(value)`, which turns a
    /// model error into the robust loss's argument (fixed for the whole fit).
    pub(super) scales: Vec<f64>,
    /// Per observation `sqrt(count)`, the factor on its robust residual (1
    /// except in a subset, [`GreyObs::count`]).
    pub(super) root_counts: Vec<f64>,
}

impl<'a> GreyProblem<'a> {
    pub(super) fn new(
        obs: &'a [GreyObs],
        tangent: Vec3,
        c: f64,
        isotropy: f64,
        finite_differences: bool,
    ) -> Self {
        Self {
            obs,
            tangent,
            isotropy,
            c,
            finite_differences,
            scales: obs
                .iter()
                .map(|o| {
                    (f64::from(o.weight) / f64::from(o.count.max(1e-6))).sqrt()
                        / noise_scale(o.value)
                })
                .collect(),
            root_counts: obs.iter().map(|o| f64::from(o.count).sqrt()).collect(),
        }
    }

    /// Residuals: one per observation, then the isotropy prior's.
    pub(super) fn residual_count(&self) -> usize {
        self.obs.len() + 1
    }

    /// [`observation_residual`] at this problem's Cauchy scale.
    #[inline]
    pub(super) fn residual(&self, o: &GreyObs, e: f64) -> f64 {
        observation_residual(o, e, self.c)
    }

    /// d residual / d e for [`Self::residual`], given `r` already computed.
    #[inline]
    pub(super) fn residual_slope(&self, o: &GreyObs, e: f64, r: f64) -> f64 {
        if o.clipped {
            1.0
        } else {
            self.robust_derivative(e, r)
        }
    }

    /// d residual / d e of a measurement's Cauchy residual `r` (from
    /// [`observation_residual`]).
    #[inline]
    pub(super) fn robust_derivative(&self, e: f64, r: f64) -> f64 {
        let q = e * e / (self.c * self.c);
        if q < 1e-6 {
            // sqrt(ln(1 + q)) = sqrt(q) (1 - q / 4 + ...): the slope is 1 - 3q/4.
            1.0 - 0.75 * q
        } else {
            e.abs() / ((1.0 + q) * r.abs())
        }
    }
}

impl Problem for GreyProblem<'_> {
    fn residuals(&mut self, p: &[f64; MAX_PARAMS], out: &mut [f64]) {
        let lobe = from_params(p);
        let frame = LocalFrame::new(self.tangent, lobe.normal, lobe.alpha);
        for (((o, r), &scale), &root_count) in self
            .obs
            .iter()
            .zip(out.iter_mut())
            .zip(&self.scales)
            .zip(&self.root_counts)
        {
            let (d, s) = basis(&lobe, &frame, o.l, o.v, o.norm);
            let e = one_sided(
                o,
                (f64::from(lobe.a_d * d + lobe.a_s * s) - f64::from(o.value)) * scale,
            );
            *r = self.residual(o, e) * root_count;
        }
        if let Some(r) = out.get_mut(self.obs.len()) {
            *r = self.isotropy * (p[3] - p[4]);
        }
    }

    fn jacobian(
        &mut self,
        p: &[f64; MAX_PARAMS],
        n: usize,
        r: &[f64],
        jac: &mut [f64],
        scratch: &mut [f64],
    ) -> usize {
        if self.finite_differences {
            return lm::forward_difference_jacobian(self, p, n, r, jac, scratch);
        }
        let mut rows = jac.chunks_exact_mut(n);
        self.exact_pass(p, |_, _, row, _| {
            if let Some(out) = rows.next() {
                out.copy_from_slice(&row[..out.len()]);
            }
        });
        // One pass over the observations, counted as one evaluation.
        1
    }

    fn residuals_and_normal_equations(
        &mut self,
        p: &[f64; MAX_PARAMS],
        n: usize,
        r: &mut [f64],
        jtj: &mut [[f64; MAX_PARAMS]; MAX_PARAMS],
        jtr: &mut [f64; MAX_PARAMS],
    ) -> bool {
        if self.finite_differences || n != GREY_PARAMS {
            return false;
        }
        crate::simd_dispatch!(
            self.normal_equations_avx2(p, r, jtj, jtr),
            self.normal_equations_body(p, r, jtj, jtr)
        );
        true
    }
}

/// The largest leverage an observation is given in the HC3 meat
/// ([`hc3_meat`]): an observation that alone fixes a parameter (h near 1)
/// counts at most 100 times its squared residual.
pub(super) const MAX_LEVERAGE: f64 = 0.9;

/// One observation's residual and exact Jacobian row.
pub(super) type ResidualRow = (f64, [f64; GREY_PARAMS]);

/// The grey sandwich's bread `J^T J` and the observations' residuals with
/// their rows ([`GreyProblem::bread_and_rows`]).
pub(super) type Sandwich = ([[f64; GREY_PARAMS]; GREY_PARAMS], Vec<ResidualRow>);

/// The sandwich's meat `sum r_i^2 / (1 - h_i)^2 j_i j_i^T` with
/// `h_i = j_i^T inverse j_i` each observation's leverage under the bread's
/// `inverse` (MacKinnon and White's HC3; `h_i` at most [`MAX_LEVERAGE`]; a
/// leverage that is not finite counts as 0).
#[must_use]
pub(super) fn hc3_meat(
    rows: &[ResidualRow],
    inverse: &[[f64; GREY_PARAMS]; GREY_PARAMS],
) -> [[f64; GREY_PARAMS]; GREY_PARAMS] {
    crate::simd_dispatch!(hc3_meat_avx2(rows, inverse), hc3_meat_body(rows, inverse))
}

/// [`hc3_meat`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn hc3_meat_avx2(
    rows: &[ResidualRow],
    inverse: &[[f64; GREY_PARAMS]; GREY_PARAMS],
) -> [[f64; GREY_PARAMS]; GREY_PARAMS] {
    hc3_meat_body(rows, inverse)
}

#[allow(clippy::inline_always, clippy::needless_range_loop)]
#[inline(always)]
fn hc3_meat_body(
    rows: &[ResidualRow],
    inverse: &[[f64; GREY_PARAMS]; GREY_PARAMS],
) -> [[f64; GREY_PARAMS]; GREY_PARAMS] {
    // Both the leverage and the outer product over the upper triangle only
    // (the bread's inverse and the meat are symmetric), mirrored at the end.
    let mut meat = [[0.0f64; GREY_PARAMS]; GREY_PARAMS];
    for (r, row) in rows {
        let mut h = 0.0;
        for j in 0..GREY_PARAMS {
            let mut t = 0.5 * inverse[j][j] * row[j];
            for k in j + 1..GREY_PARAMS {
                t += inverse[j][k] * row[k];
            }
            h += 2.0 * row[j] * t;
        }
        let h = if h.is_finite() {
            h.clamp(0.0, MAX_LEVERAGE)
        } else {
            0.0
        };
        let weight = r * r / ((1.0 - h) * (1.0 - h));
        for j in 0..GREY_PARAMS {
            let wj = weight * row[j];
            for k in j..GREY_PARAMS {
                meat[j][k] += wj * row[k];
            }
        }
    }
    for j in 0..GREY_PARAMS {
        for k in 0..j {
            meat[j][k] = meat[k][j];
        }
    }
    meat
}

/// Parameters of the achromatic stage: a_d, ln a_s, logit F0, ln sigma_x,
/// ln sigma_y, alpha and the normal's two slopes.
pub(super) const GREY_PARAMS: usize = 8;

impl GreyProblem<'_> {
    /// [`Problem::residuals_and_normal_equations`] compiled with AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn normal_equations_avx2(
        &self,
        p: &[f64; MAX_PARAMS],
        r: &mut [f64],
        jtj: &mut [[f64; MAX_PARAMS]; MAX_PARAMS],
        jtr: &mut [f64; MAX_PARAMS],
    ) {
        self.normal_equations_body(p, r, jtj, jtr);
    }

    // Inlined into the AVX2 twin so that it is compiled with those features.
    #[allow(clippy::inline_always, clippy::needless_range_loop)]
    #[inline(always)]
    pub(super) fn normal_equations_body(
        &self,
        p: &[f64; MAX_PARAMS],
        r: &mut [f64],
        jtj: &mut [[f64; MAX_PARAMS]; MAX_PARAMS],
        jtr: &mut [f64; MAX_PARAMS],
    ) {
        let mut a = [[0.0f64; GREY_PARAMS]; GREY_PARAMS];
        let mut g = [0.0f64; GREY_PARAMS];
        self.exact_pass(p, |i, ri, row, dense| {
            r[i] = ri;
            if dense {
                // The whole square (not the triangle): fixed-length rows the
                // compiler turns into vector multiply-adds.
                for j in 0..GREY_PARAMS {
                    g[j] += row[j] * ri;
                    for k in 0..GREY_PARAMS {
                        a[j][k] += row[j] * row[k];
                    }
                }
            } else {
                // Only a_d and the normal's columns (0, 6, 7) can be non-zero.
                for (x, &j) in [0usize, 6, 7].iter().enumerate() {
                    g[j] += row[j] * ri;
                    for &k in &[0usize, 6, 7][x..] {
                        a[j][k] += row[j] * row[k];
                    }
                }
            }
        });
        for j in 0..GREY_PARAMS {
            jtr[j] = g[j];
            for k in j..GREY_PARAMS {
                jtj[j][k] = a[j][k];
                jtj[k][j] = a[j][k];
            }
        }
    }

    /// The sandwich covariance's bread at `p` and what its meat is made of, in
    /// one pass of the exact Jacobian
    /// ([`super::uncertainty::grey_uncertainty`]): the bread `J^T J` over
    /// every residual (the isotropy prior's included), and each
    /// observation's residual with its Jacobian row (the meat weighs them by
    /// their leverage, which needs the bread's inverse first:
    /// [`hc3_meat`]).
    pub(super) fn bread_and_rows(&self, p: &[f64; MAX_PARAMS]) -> Sandwich {
        crate::simd_dispatch!(self.bread_and_rows_avx2(p), self.bread_and_rows_body(p))
    }

    /// [`Self::bread_and_rows`] compiled with AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn bread_and_rows_avx2(&self, p: &[f64; MAX_PARAMS]) -> Sandwich {
        self.bread_and_rows_body(p)
    }

    #[allow(clippy::inline_always, clippy::needless_range_loop)]
    #[inline(always)]
    fn bread_and_rows_body(&self, p: &[f64; MAX_PARAMS]) -> Sandwich {
        let observations = self.obs.len();
        let mut bread = [[0.0f64; GREY_PARAMS]; GREY_PARAMS];
        let mut rows = Vec::with_capacity(observations);
        self.exact_pass(p, |i, r, row, _| {
            // The whole square: fixed-length rows the compiler vectorises.
            for j in 0..GREY_PARAMS {
                for k in 0..GREY_PARAMS {
                    bread[j][k] += row[j] * row[k];
                }
            }
            if i < observations {
                rows.push((r, *row));
            }
        });
        (bread, rows)
    }

    /// One pass over the observations at `p`: `visit(i, r_i, row_i, dense)` with each
    /// residual (as [`Problem::residuals`] computes it) and its exact Jacobian
    /// row ([`specular_lobe_gradient`] for the lobe's parameters and its local
    /// directions, [`LocalFrame::derivative`] for the normal's); `dense` is false
    /// where only the columns of a_d and the normal can be non-zero.
    #[allow(clippy::inline_always)]
    #[inline(always)]
    pub(super) fn exact_pass(
        &self,
        p: &[f64; MAX_PARAMS],
        mut visit: impl FnMut(usize, f64, &[f64; GREY_PARAMS], bool),
    ) {
        let lobe = from_params(p);
        let frame = LocalFrame::new(self.tangent, lobe.normal, lobe.alpha);
        // The normal is normalize(p, q, 1): dn/dp = (x - n n_x) / |u|, likewise q.
        let u_len = (p[6] * p[6] + p[7] * p[7] + 1.0).sqrt() as f32;
        let nn = lobe.normal;
        let d_frame = [
            Vec3::new(1.0, 0.0, 0.0) - nn * nn.x,
            Vec3::new(0.0, 1.0, 0.0) - nn * nn.y,
        ]
        .map(|dn| LocalFrame::derivative(self.tangent, nn, lobe.alpha, dn * (1.0 / u_len)));
        let (a_d, a_s, f0) = (f64::from(lobe.a_d), f64::from(lobe.a_s), f64::from(lobe.f0));
        let widths = LobeWidths::new(lobe.sigma_x, lobe.sigma_y);
        for (i, ((o, &scale), &root_count)) in self
            .obs
            .iter()
            .zip(&self.scales)
            .zip(&self.root_counts)
            .enumerate()
        {
            // A subset's observation stands for `count` of them: its residual
            // and row scale by sqrt(count) (1 almost always: no work then).
            let mut visit = |i: usize, r: f64, row: &[f64; GREY_PARAMS], dense: bool| {
                if root_count == 1.0 {
                    visit(i, r, row, dense);
                } else {
                    visit(i, r * root_count, &row.map(|x| x * root_count), dense);
                }
            };
            let mut row = [0.0f64; GREY_PARAMS];
            let n_dot_l = frame.n.dot(o.l);
            let (ll, vl) = (frame.to_local(o.l), frame.to_local(o.v));
            if n_dot_l <= 0.0 || ll.z <= 0.0 || vl.z <= 0.0 {
                visit(
                    i,
                    self.residual(o, -f64::from(o.value) * scale),
                    &row,
                    false,
                );
                continue;
            }
            let k = f64::from(n_dot_l * o.norm);
            let h = ll + vl;
            if -(h.x * h.x * widths.inv_x2 + h.y * h.y * widths.inv_y2) < LOBE_CUTOFF * h.z * h.z {
                // The lobe is exactly zero here (`LobeGeometry::lobe_with`), so
                // are its derivatives: only the diffuse term and n . l move.
                let e = (a_d * k - f64::from(o.value)) * scale;
                if one_sided(o, e) == 0.0 && o.clipped {
                    // At or above a clipped sample's level: no residual, no slope.
                    visit(i, 0.0, &row, false);
                    continue;
                }
                let r = self.residual(o, e);
                let dm = self.residual_slope(o, e, r) * scale;
                row[0] = dm * k;
                for (slot, df) in row[6..8].iter_mut().zip(&d_frame) {
                    *slot = dm * a_d * f64::from(o.l.dot(df.n) * o.norm);
                }
                visit(i, r, &row, false);
                continue;
            }
            let g = specular_lobe_gradient(lobe.f0, lobe.sigma_x, lobe.sigma_y, ll, vl);
            let s = std::f64::consts::PI * f64::from(g.value) * k;
            let e = (a_d * k + a_s * s - f64::from(o.value)) * scale;
            if one_sided(o, e) == 0.0 && o.clipped {
                visit(i, 0.0, &row, false);
                continue;
            }
            let r = self.residual(o, e);
            let dm = self.residual_slope(o, e, r) * scale;
            let spec = dm * a_s * s;
            row[0] = dm * k;
            row[1] = spec;
            row[2] = spec * f64::from(g.d_f0) * f0 * (1.0 - f0);
            row[3] = spec * f64::from(g.d_ln_sigma_x);
            row[4] = spec * f64::from(g.d_ln_sigma_y);
            row[5] = spec * f64::from(g.d_alpha);
            // The normal moves the frame: the local directions and n . l change.
            // m = (a_d + a_s pi lobe) k, so dm = (a_d + a_s pi lobe) dk + a_s s dln(lobe).
            let through_k = dm * (a_d + a_s * std::f64::consts::PI * f64::from(g.value));
            for (slot, df) in row[6..8].iter_mut().zip(&d_frame) {
                let dll = Vec3::new(o.l.dot(df.t), o.l.dot(df.b), o.l.dot(df.n));
                let dvl = Vec3::new(o.v.dot(df.t), o.v.dot(df.b), o.v.dot(df.n));
                let dk = f64::from(dll.z * o.norm);
                let dln = f64::from(g.d_l.dot(dll) + g.d_v.dot(dvl));
                *slot = through_k * dk + spec * dln;
            }
            visit(i, r, &row, true);
        }
        // The isotropy prior, dense so that the solver sees its two columns.
        let mut row = [0.0f64; GREY_PARAMS];
        row[3] = self.isotropy;
        row[4] = -self.isotropy;
        visit(self.obs.len(), self.isotropy * (p[3] - p[4]), &row, true);
    }
}

/// The largest change per LM step of each parameter of [`to_params`]: a_d,
/// ln a_s, logit F0, ln sigma_x, ln sigma_y, alpha, and the normal's slopes.
pub(super) const MAX_STEP: [f64; MAX_PARAMS] = [0.5, 2.0, 2.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.0];

pub(super) fn lm_fit(
    start: &Lobe,
    obs: &[GreyObs],
    tangent: Vec3,
    settings: &ReferenceSettings,
    isotropy: f64,
    ws: &mut LmWorkspace,
) -> (Lobe, lm::LmReport) {
    let mut p = to_params(start);
    let mut problem = GreyProblem::new(
        obs,
        tangent,
        settings.robust_scale,
        isotropy,
        settings.finite_differences,
    );
    let report = lm::solve_problem(
        &mut p,
        GREY_PARAMS,
        problem.residual_count(),
        ws,
        &LmSettings {
            max_iterations: settings.max_iterations,
            tolerance: settings.tolerance,
            max_step: Some(MAX_STEP),
            ..LmSettings::default()
        },
        &mut problem,
        project,
    );
    (from_params(&p), report)
}

/// Swaps sigma_x and sigma_y (turning alpha by pi/2) so that sigma_x <= sigma_y,
/// and wraps alpha into [-pi/2, pi/2).
#[must_use]
pub fn canonical(mut l: Lobe) -> Lobe {
    if l.sigma_x > l.sigma_y {
        std::mem::swap(&mut l.sigma_x, &mut l.sigma_y);
        l.alpha += FRAC_PI_2;
    }
    l.alpha = crate::model::frame::wrap_alpha(l.alpha);
    l
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The HC3 meat over the upper triangles equals the plain formula:
    /// h = j^T A j with the full matrix, the weight r^2 / (1 - h)^2, the full
    /// outer product; a leverage above the cap counts as the cap.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn the_hc3_meat_is_the_leverage_weighted_outer_product() {
        let mut a = [[0.0f64; GREY_PARAMS]; GREY_PARAMS];
        for j in 0..GREY_PARAMS {
            for k in 0..GREY_PARAMS {
                a[j][k] = if j == k {
                    0.05 + 0.01 * j as f64
                } else {
                    0.002 * ((j + k) % 3) as f64
                };
            }
        }
        let rows: Vec<ResidualRow> = (0..5)
            .map(|i| {
                let row = std::array::from_fn(|k| ((i * 7 + k * 3) % 5) as f64 * 0.4 - 0.7);
                (0.3 + 0.2 * i as f64, row)
            })
            .chain([(1.0, [3.0; GREY_PARAMS])])
            .collect();
        let got = hc3_meat(&rows, &a);
        let mut want = [[0.0f64; GREY_PARAMS]; GREY_PARAMS];
        for (r, row) in &rows {
            let mut h = 0.0;
            for j in 0..GREY_PARAMS {
                for k in 0..GREY_PARAMS {
                    h += row[j] * a[j][k] * row[k];
                }
            }
            let h = h.clamp(0.0, MAX_LEVERAGE);
            for j in 0..GREY_PARAMS {
                for k in 0..GREY_PARAMS {
                    want[j][k] += r * r / ((1.0 - h) * (1.0 - h)) * row[j] * row[k];
                }
            }
        }
        for j in 0..GREY_PARAMS {
            for k in 0..GREY_PARAMS {
                assert!(
                    (got[j][k] - want[j][k]).abs() <= 1e-12 * (1.0 + want[j][k].abs()),
                    "{j} {k}: {} vs {}",
                    got[j][k],
                    want[j][k]
                );
            }
        }
        // The last row's leverage (9 x 0.6 at least) is over the cap: weight 100.
        assert!(want[0][0] > 100.0 * 9.0 * 0.99);
    }
}
