//! The searches over lobe shapes: the coarse grid over sigma_x, sigma_y and
//! alpha for a normal, the lobe search from a start, and the start from the
//! specular-lobe estimate.

#[allow(clippy::wildcard_imports)]
use super::*;

/// The lowest cost of the coarse search (lobe widths and angles on the grid,
/// albedos solved linearly) for the normal `normal`: how well a normal can
/// explain the observations, whatever the lobe.
#[must_use]
pub fn best_coarse_cost(obs: &[GreyObs], tangent: Vec3, normal: Vec3) -> f64 {
    coarse_search(obs, tangent, normal, 1)
        .first()
        .map_or(f64::INFINITY, |c| c.0)
}

pub(super) const SIGMA_GRID: [f32; 5] = [0.02, 0.05, 0.1, 0.2, 0.4];

pub(super) const ALPHA_GRID: [f32; 4] = [0.0, FRAC_PI_4, -FRAC_PI_2, -FRAC_PI_4];

/// The coarse search's Fresnel F0 (a_s absorbs the rest).
pub(super) const COARSE_F0: f32 = 0.05;

/// The steps of [`lobe_search`]'s one-dimensional searches, in units of its
/// step sizes.
pub(super) const SEARCH_STEPS: [f32; 7] = [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0];

/// The best of `eval` at `x0 + step * k` for k in [`SEARCH_STEPS`], refined by
/// the vertex of the parabola through the best and its neighbours; `current`
/// (the value at `x0`) where nothing is better. Returns the point and its value.
pub(super) fn line_search<T: Copy>(
    x0: f32,
    step: f32,
    current: (f64, T),
    eval: &dyn Fn(f32) -> (f64, T),
) -> (f32, (f64, T)) {
    let costs: Vec<(f64, T)> = SEARCH_STEPS
        .iter()
        .map(|&k| {
            if k == 0.0 {
                current
            } else {
                eval(x0 + step * k)
            }
        })
        .collect();
    let k = (0..costs.len())
        .min_by(|&i, &j| costs[i].0.total_cmp(&costs[j].0))
        .unwrap_or(0);
    let mut best = (x0 + step * SEARCH_STEPS[k], costs[k]);
    if k > 0 && k + 1 < costs.len() {
        let (c0, c1, c2) = (costs[k - 1].0, costs[k].0, costs[k + 1].0);
        let curvature = c0 - 2.0 * c1 + c2;
        if curvature > 0.0 {
            let x = best.0 + step * (0.5 * (c0 - c2) / curvature) as f32;
            let refined = eval(x);
            if refined.0 < best.1.0 {
                best = (x, refined);
            }
        }
    }
    best
}

/// A search over the lobe's size, aspect and orientation with its F0 and
/// normal kept: two rounds of one-dimensional searches ([`line_search`]) over
/// the log of both widths together (steps of 0.3, then 0.09), the log of their
/// ratio (0.2, 0.06) and the angle (0.12 rad, 0.036), with a_d and a_s solved
/// linearly at every point (within docs/model.md#parameter-maps's ranges): about 40 evaluations of
/// the linear cost for one preparation of the observations. Returns the best
/// lobe with its grey cost (`start`'s own widths and orientation where nothing
/// is better). The learned fit runs it on the network's lobe (and on the
/// Lambertian normal's, where the two normals disagree, to choose between
/// them), on a subset of the observations, before its LM polish ([`polish`]):
/// alone, on all observations,
/// it fixed most of the lobe's size and shape error (ln sigma MAE of the test
/// set's fabrics 0.5-0.6 -> 0.08-0.22; median MAD ratio 4.01 -> 2.70) at 40 %
/// (128^2) to 110 % (512^2) of the learned fit's time; before the polish it
/// brings the median from 1.23 to 1.14 (see `learned::infer::Refinement`).
/// (Searching the normal the same way, which needs a preparation per point,
/// halved the fabrics' normal error but doubled the learned fit's time; the
/// LM polish spends that time better.)
#[must_use]
pub fn lobe_search(obs: &[GreyObs], tangent: Vec3, start: &Lobe) -> (f64, Lobe) {
    let frame = LocalFrame::new(tangent, start.normal, start.alpha);
    let f0 = start.f0.clamp(0.001, 0.999);
    let (prepared, diffuse_sums) = prepare_linear(obs, &frame, f0);
    let scratch = std::cell::RefCell::new((Vec::new(), Vec::new()));
    // (ln size, ln aspect, angle) relative to the start.
    let eval = |t: f32, a: f32, d: f32| {
        let sx = (start.sigma_x * (t - a).exp()).clamp(SIGMA_MIN, SIGMA_MAX);
        let sy = (start.sigma_y * (t + a).exp()).clamp(SIGMA_MIN, SIGMA_MAX);
        let widths = LobeWidths::new(sx, sy);
        let (a_d, a_s, cost) = if d == 0.0 {
            linear_cost(
                &prepared,
                &prepared.u,
                &prepared.v,
                diffuse_sums,
                &widths,
                f0,
            )
        } else {
            let mut turned = scratch.borrow_mut();
            let (tu, tv) = &mut *turned;
            prepared.turned(d, tu, tv);
            linear_cost(&prepared, tu, tv, diffuse_sums, &widths, f0)
        };
        (
            cost,
            Lobe {
                a_d: a_d as f32,
                a_s: a_s as f32,
                sigma_x: sx,
                sigma_y: sy,
                alpha: start.alpha + d,
                ..*start
            },
        )
    };
    let (mut t, mut a, mut d) = (0.0f32, 0.0f32, 0.0f32);
    let mut best = eval(0.0, 0.0, 0.0);
    for scale in [1.0, 0.3] {
        (t, best) = line_search(t, 0.3 * scale, best, &|x| eval(x, a, d));
        (a, best) = line_search(a, 0.2 * scale, best, &|x| eval(t, x, d));
        (d, best) = line_search(d, 0.12 * scale, best, &|x| eval(t, a, x));
    }
    (best.0, canonical(best.1))
}

/// Coarse candidates, best first. For each alpha the lobe geometry of every
/// observation is computed once ([`LobeGeometry`]), and each (sigma_x, sigma_y)
/// then costs one exponential per observation; a_d and a_s are solved linearly
/// for each candidate by [`two_term_nnls`], whose value at the solution is the
/// candidate's cost (the sum of `grey_cost`).
pub(super) fn coarse_search(
    obs: &[GreyObs],
    tangent: Vec3,
    normal: Vec3,
    keep: usize,
) -> Vec<(f64, Lobe)> {
    let frame = LocalFrame::new(tangent, normal, 0.0);
    let (prepared, diffuse_sums) = prepare_linear(obs, &frame, COARSE_F0);
    let (mut u, mut v) = (Vec::with_capacity(obs.len()), Vec::with_capacity(obs.len()));
    let mut cands: Vec<(f64, Lobe)> = Vec::new();
    for (ai, &alpha) in ALPHA_GRID.iter().enumerate() {
        prepared.turned(alpha, &mut u, &mut v);
        for (i, &sx) in SIGMA_GRID.iter().enumerate() {
            for &sy in &SIGMA_GRID[i..] {
                // An isotropic lobe does not depend on alpha.
                if sx == sy && ai > 0 {
                    continue;
                }
                let (a, b, cost) = linear_cost(
                    &prepared,
                    &u,
                    &v,
                    diffuse_sums,
                    &LobeWidths::new(sx, sy),
                    COARSE_F0,
                );
                cands.push((
                    cost,
                    Lobe {
                        a_d: a as f32,
                        a_s: b as f32,
                        f0: COARSE_F0,
                        sigma_x: sx,
                        sigma_y: sy,
                        alpha,
                        normal,
                    },
                ));
            }
        }
    }
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Keep distinct candidates: different sigma pairs or alphas.
    let mut out: Vec<(f64, Lobe)> = Vec::new();
    for c in cands {
        if out.iter().all(|(_, o)| {
            o.sigma_x != c.1.sigma_x || o.sigma_y != c.1.sigma_y || o.alpha != c.1.alpha
        }) {
            out.push(c);
        }
        if out.len() >= keep {
            break;
        }
    }
    out
}

/// Parameters of the lobe's height and shape (a_s, sigma_x, sigma_y, alpha):
/// with fewer observations above the diffuse term than this, the lobe is not
/// determined by them.
pub(super) const LOBE_PARAMS: usize = 4;

/// Observations brighter than `start`'s diffuse term by more than three noise
/// units: those that see the lobe.
pub(super) fn lobe_support(obs: &[GreyObs], tangent: Vec3, start: &Lobe) -> usize {
    let frame = LocalFrame::new(tangent, start.normal, start.alpha);
    obs.iter()
        .filter(|o| {
            let (d, _) = basis(start, &frame, o.l, o.v, o.norm);
            f64::from(o.value - start.a_d * d) > 3.0 * noise_scale(o.value)
        })
        .count()
}

/// A start from the closed-form lobe estimate ([`LobeQuadratic`]) given the best
/// coarse candidate's albedo and normal: the lobe's widths and orientation as the
/// quadratic implies them (any alpha, any anisotropy, where the grid has four
/// alphas and five widths), the normal moved to the lobe's centre, and a_d, a_s
/// solved for that lobe; with its cost, or `None` where no lobe is implied.
pub(super) fn lobe_estimate_start(
    obs: &[GreyObs],
    tangent: Vec3,
    coarse: &Lobe,
) -> Option<(f64, Lobe)> {
    let n = coarse.normal;
    let q = LobeQuadratic::fit(
        obs,
        |o| (o.l, o.v, o.value / o.norm),
        coarse.a_d,
        n,
        tangent,
    )?;
    let [_, ln_sx, ln_sy, cos2, sin2, p0, q0, _] = q.features();
    let frame = LocalFrame::new(tangent, n, 0.0);
    let normal = (frame.t * p0 + frame.b * q0 + n).normalize();
    if normal.z <= 0.05 {
        return None;
    }
    let mut lobe = Lobe {
        a_d: coarse.a_d,
        a_s: 1.0,
        f0: COARSE_F0,
        sigma_x: ln_sx.exp(),
        sigma_y: ln_sy.exp(),
        alpha: 0.5 * sin2.atan2(cos2),
        normal,
    };
    let frame = LocalFrame::new(tangent, normal, lobe.alpha);
    let rows = obs.iter().map(|o| {
        let (d, s) = basis(&lobe, &frame, o.l, o.v, o.norm);
        let ns = noise_scale(o.value);
        let w = f64::from(o.weight) / (ns * ns);
        (f64::from(d), f64::from(s), f64::from(o.value), w)
    });
    let (a, b, _, cost) = two_term_nnls(rows, 1.0 / f64::from(COARSE_F0));
    lobe.a_d = a as f32;
    lobe.a_s = b as f32;
    Some((cost, lobe))
}
