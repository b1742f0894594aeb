//! A small dense Levenberg-Marquardt solver for per-pixel problems of up to
//! [`MAX_PARAMS`] parameters, with fixed-size arrays and no allocation per
//! iteration (the residual buffers are reused). Jacobians by forward differences
//! unless the problem supplies its own ([`Problem::jacobian`]), or one pass that
//! returns the residuals with the normal equations at each trial point
//! ([`Problem::residuals_and_normal_equations`]), which the reference fit uses:
//! there an accepted step costs one pass over the observations, not two.
//!
//! A maintained crate (`levenberg-marquardt` on nalgebra) was the alternative; its
//! generic matrix types allocate per problem, its residual trait returns a whole
//! Jacobian matrix per evaluation and it solves each step by a QR decomposition
//! of that 388 x 8 matrix (MINPACK's method). Measured on one problem for both
//! (8 parameters, 388 residuals, the same exact Jacobian, the same starts; a probe
//! program outside this crate, one thread, 4000 pixels): `levenberg-marquardt`
//! 0.14 took 1363 us per pixel, this solver 379 us (3.6x less), both to the same
//! mean cost (1.3791e-3), where one pass of the model with its Jacobian costs
//! 9 us. The crate also cannot take the fused residuals-and-normal-equations pass
//! below. This solver keeps the inner loop in one place where the numbers can be
//! measured (see `bench`).

/// The most parameters a problem may have.
pub const MAX_PARAMS: usize = 9;

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmSettings {
    /// Maximum iterations (accepted or rejected steps).
    pub max_iterations: usize,
    /// Stop when the relative cost decrease of an accepted step falls below this.
    pub tolerance: f64,
    /// Initial damping.
    pub lambda0: f64,
    /// The largest change of each parameter in one step (a step that would move
    /// one further is shortened as a whole), or `None` for no limit. Keeps a
    /// nearly singular first step from jumping into a far basin.
    pub max_step: Option<[f64; MAX_PARAMS]>,
}

impl Default for LmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 40,
            tolerance: 1e-7,
            lambda0: 1e-3,
            max_step: None,
        }
    }
}

/// What the solver reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmReport {
    /// Iterations used.
    pub iterations: usize,
    /// Final cost (sum of squared residuals).
    pub cost: f64,
    /// Cost at the start.
    pub initial_cost: f64,
    /// Calls of the residual function (each evaluates all residuals).
    pub residual_calls: usize,
}

/// Reusable buffers of one solver instance (one per thread).
#[derive(Clone, Debug, Default)]
pub struct LmWorkspace {
    r: Vec<f64>,
    r_trial: Vec<f64>,
    jac: Vec<f64>,
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// A least-squares problem: residuals, and optionally their Jacobian.
pub trait Problem {
    /// Fills `out` with the residuals at `params`.
    fn residuals(&mut self, params: &[f64; MAX_PARAMS], out: &mut [f64]);

    /// Fills `jac` (row-major, `out.len()` rows of `n`) with the Jacobian at
    /// `params`, where `r` holds the residuals there; `scratch` has the length
    /// of `r`. Returns the residual evaluations spent. The default is forward
    /// differences, column by column (`n` evaluations).
    /// Residuals at `params` into `r` together with the normal equations
    /// `J^T J` and `J^T r` of the Jacobian there, in one pass, for problems whose
    /// exact Jacobian shares most of its work with the residuals. Returns false
    /// (the default) where the problem does not offer it; the solver then calls
    /// [`Problem::residuals`] and [`Problem::jacobian`] separately. With it,
    /// every trial point costs one such pass and an accepted step needs no
    /// second pass for its Jacobian.
    fn residuals_and_normal_equations(
        &mut self,
        _params: &[f64; MAX_PARAMS],
        _n: usize,
        _r: &mut [f64],
        _jtj: &mut [[f64; MAX_PARAMS]; MAX_PARAMS],
        _jtr: &mut [f64; MAX_PARAMS],
    ) -> bool {
        false
    }

    fn jacobian(
        &mut self,
        params: &[f64; MAX_PARAMS],
        n: usize,
        r: &[f64],
        jac: &mut [f64],
        scratch: &mut [f64],
    ) -> usize {
        forward_difference_jacobian(self, params, n, r, jac, scratch)
    }
}

/// The whole Jacobian by forward differences ([`Problem::jacobian`]'s default);
/// returns the `n` evaluations spent.
pub fn forward_difference_jacobian<P: Problem + ?Sized>(
    problem: &mut P,
    params: &[f64; MAX_PARAMS],
    n: usize,
    r: &[f64],
    jac: &mut [f64],
    scratch: &mut [f64],
) -> usize {
    for j in 0..n {
        forward_difference_column(problem, params, j, n, r, jac, scratch);
    }
    n
}

/// Column `j` of the Jacobian by a forward difference (one evaluation), for
/// [`Problem::jacobian`] implementations that know the other columns exactly.
pub fn forward_difference_column<P: Problem + ?Sized>(
    problem: &mut P,
    params: &[f64; MAX_PARAMS],
    j: usize,
    n: usize,
    r: &[f64],
    jac: &mut [f64],
    scratch: &mut [f64],
) {
    // About the square root of f32's epsilon: the models here evaluate in single
    // precision, where a smaller step differences rounding, not the function.
    let h = 3e-4 * params[j].abs().max(1.0);
    let mut p = *params;
    p[j] += h;
    problem.residuals(&p, scratch);
    for (i, (t, r)) in scratch.iter().zip(r).enumerate() {
        jac[i * n + j] = (t - r) / h;
    }
}

struct Closure<F>(F);

impl<F: FnMut(&[f64; MAX_PARAMS], &mut [f64])> Problem for Closure<F> {
    fn residuals(&mut self, params: &[f64; MAX_PARAMS], out: &mut [f64]) {
        (self.0)(params, out);
    }
}

/// Solves `n`-parameter least squares in place with a forward-difference
/// Jacobian. `residuals(params, out)` fills `out` (`count` values);
/// `project(params)` maps a trial point back into the feasible set (bounds).
pub fn solve(
    params: &mut [f64; MAX_PARAMS],
    n: usize,
    count: usize,
    ws: &mut LmWorkspace,
    settings: &LmSettings,
    residuals: impl FnMut(&[f64; MAX_PARAMS], &mut [f64]),
    project: impl Fn(&mut [f64; MAX_PARAMS]),
) -> LmReport {
    solve_problem(
        params,
        n,
        count,
        ws,
        settings,
        &mut Closure(residuals),
        project,
    )
}

// Dense linear algebra on fixed-size arrays reads best with explicit indices.
#[allow(clippy::needless_range_loop)]
/// Solves `problem` in place (see [`solve`]); its own Jacobian is used.
pub fn solve_problem<P: Problem + ?Sized>(
    params: &mut [f64; MAX_PARAMS],
    n: usize,
    count: usize,
    ws: &mut LmWorkspace,
    settings: &LmSettings,
    problem: &mut P,
    project: impl Fn(&mut [f64; MAX_PARAMS]),
) -> LmReport {
    ws.r.resize(count, 0.0);
    ws.r_trial.resize(count, 0.0);
    ws.jac.resize(count * n, 0.0);
    project(params);
    let mut calls = 1;
    let (mut jtj, mut jtr) = ([[0.0f64; MAX_PARAMS]; MAX_PARAMS], [0.0f64; MAX_PARAMS]);
    let fused = problem.residuals_and_normal_equations(params, n, &mut ws.r, &mut jtj, &mut jtr);
    if !fused {
        problem.residuals(params, &mut ws.r);
    }
    let (mut trial_jtj, mut trial_jtr) = (jtj, jtr);
    let mut c = cost(&ws.r);
    let initial_cost = c;
    let mut lambda = settings.lambda0;
    let mut iterations = 0;
    while iterations < settings.max_iterations {
        iterations += 1;
        if !fused {
            calls += problem.jacobian(params, n, &ws.r, &mut ws.jac, &mut ws.r_trial);
            (jtj, jtr) = normal_equations(&ws.jac, &ws.r, n);
        }
        // Try steps with increasing damping until one lowers the cost.
        let mut accepted = false;
        for _ in 0..10 {
            let mut m = jtj;
            for (a, row) in m.iter_mut().enumerate().take(n) {
                row[a] += lambda * (jtj[a][a] + 1e-9);
            }
            let Some(delta) = cholesky_solve(&m, &jtr, n) else {
                lambda *= 10.0;
                continue;
            };
            let shrink = settings.max_step.map_or(1.0, |m| {
                (0..n).fold(1.0f64, |k, a| {
                    if delta[a].abs() > m[a] {
                        k.min(m[a] / delta[a].abs())
                    } else {
                        k
                    }
                })
            });
            let mut trial = *params;
            for a in 0..n {
                trial[a] -= shrink * delta[a];
            }
            project(&mut trial);
            if fused {
                problem.residuals_and_normal_equations(
                    &trial,
                    n,
                    &mut ws.r_trial,
                    &mut trial_jtj,
                    &mut trial_jtr,
                );
            } else {
                problem.residuals(&trial, &mut ws.r_trial);
            }
            calls += 1;
            let ct = cost(&ws.r_trial);
            if ct.is_finite() && ct < c {
                let rel = (c - ct) / c.max(1e-300);
                *params = trial;
                std::mem::swap(&mut ws.r, &mut ws.r_trial);
                if fused {
                    jtj = trial_jtj;
                    jtr = trial_jtr;
                }
                c = ct;
                lambda = (lambda * 0.3).max(1e-9);
                accepted = true;
                if rel < settings.tolerance {
                    return LmReport {
                        iterations,
                        cost: c,
                        initial_cost,
                        residual_calls: calls,
                    };
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    LmReport {
        iterations,
        cost: c,
        initial_cost,
        residual_calls: calls,
    }
}

/// The normal equations `J^T J` and `J^T r` of a row-major Jacobian with `n`
/// columns.
#[allow(clippy::needless_range_loop)]
fn normal_equations(
    jac: &[f64],
    r: &[f64],
    n: usize,
) -> ([[f64; MAX_PARAMS]; MAX_PARAMS], [f64; MAX_PARAMS]) {
    let mut jtj = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    let mut jtr = [0.0f64; MAX_PARAMS];
    for (row, &ri) in jac.chunks_exact(n).zip(r) {
        for a in 0..n {
            jtr[a] += row[a] * ri;
            for b in a..n {
                jtj[a][b] += row[a] * row[b];
            }
        }
    }
    for a in 0..n {
        for b in 0..a {
            jtj[a][b] = jtj[b][a];
        }
    }
    (jtj, jtr)
}

#[allow(clippy::needless_range_loop)]
/// Solves `m x = b` for symmetric positive definite `m` (upper `n` x `n` block).
#[must_use]
pub fn cholesky_solve(
    m: &[[f64; MAX_PARAMS]; MAX_PARAMS],
    b: &[f64; MAX_PARAMS],
    n: usize,
) -> Option<[f64; MAX_PARAMS]> {
    let mut l = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    for i in 0..n {
        for j in 0..=i {
            let mut s = m[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0f64; MAX_PARAMS];
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = [0.0f64; MAX_PARAMS];
    for i in (0..n).rev() {
        let mut s = y[i];
        for k in i + 1..n {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_an_exponential_decay() {
        // y = 2.5 exp(-1.3 t) + 0.4 sampled without noise.
        let t: Vec<f64> = (0..30).map(|i| f64::from(i) * 0.1).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.5 * (-1.3 * t).exp() + 0.4).collect();
        let mut p = [0.0; MAX_PARAMS];
        p[0] = 1.0;
        p[1] = 0.5;
        p[2] = 0.0;
        let mut ws = LmWorkspace::default();
        let rep = solve(
            &mut p,
            3,
            t.len(),
            &mut ws,
            &LmSettings::default(),
            |p, out| {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = p[0] * (-p[1] * t[i]).exp() + p[2] - y[i];
                }
            },
            |_| {},
        );
        assert!(
            (p[0] - 2.5).abs() < 1e-5 && (p[1] - 1.3).abs() < 1e-5 && (p[2] - 0.4).abs() < 1e-5,
            "{p:?} {rep:?}"
        );
        assert!(rep.cost < 1e-12 && rep.initial_cost > 1.0);
    }

    #[test]
    fn respects_projection() {
        let mut p = [0.0; MAX_PARAMS];
        p[0] = 0.5;
        let mut ws = LmWorkspace::default();
        solve(
            &mut p,
            1,
            1,
            &mut ws,
            &LmSettings::default(),
            |p, out| out[0] = p[0] + 3.0,
            |p| p[0] = p[0].max(0.0),
        );
        assert_eq!(p[0], 0.0);
    }
}
