//! The colour stage: RGB a_d and a_s given the grey lobe, by box-constrained
//! linear least squares (non-negative, a_d <= 1).

use super::cost::solved_value;
#[allow(clippy::wildcard_imports)]
use super::*;

/// The colour stage: RGB a_d and a_s given the lobe, by one linear least-squares
/// solve over all six albedos and every observation: a colour observation's
/// channel `c` is `a_d[c] d + a_s[c] s`, a grey one the weighted sum
/// `sum_c w_c (a_d[c] d + a_s[c] s)` with its image's RGB-to-grey weights. The
/// grey images (most of them, and most of those that see the lobe) thus pin the
/// albedos' luminance, the colour images their chroma. A narrow lobe is often
/// seen by no colour image, or by one or two whose value a small error of the
/// lobe's width changes by a factor: a weak ridge ([`COLOUR_RIDGE`]) towards the
/// grey stage's albedos (white) keeps what the colour images cannot tell.
/// Bounds: `0 <= a_d <= 1`, `0 <= a_s F0 <= 1` (docs/model.md#parameter-maps).
///
/// A clipped sample (docs/fitting.md#clipped-samples) is a lower bound: the
/// solve leaves it out, and takes it in (as the mean reading of a sample that
/// clips at a truth at its level, [`CLIP_TAKE_IN_SIGMAS`](super::CLIP_TAKE_IN_SIGMAS)) where the albedos
/// predict it darker than its level, until none is (at most [`CLIP_ROUNDS`]
/// solves).
#[must_use]
pub fn colour_stage(lobe: &Lobe, px: &PixelObs) -> ([f32; 3], [f32; 3]) {
    let (d, s, _) = colour_stage_with_sd(lobe, px);
    (d, s)
}

/// [`colour_stage`] and the standard deviations of its albedos (a_d R, G, B,
/// then a_s F0 R, G, B): the sandwich covariance of the final linear solve
/// over the observations it used (docs/fitting.md#uncertainty), capped at 1.
/// Without colour observations the grey albedos and the cap.
#[must_use]
pub fn colour_stage_with_sd(lobe: &Lobe, px: &PixelObs) -> ([f32; 3], [f32; 3], [f32; 6]) {
    let (d, s, sd) = colour_stage_inner(lobe, px, true);
    (d, s, sd.unwrap_or([1.0; 6]))
}

/// [`colour_stage`] without its error bars (their cost measured by
/// `bench --fit`).
#[must_use]
pub fn colour_stage_without_sd(lobe: &Lobe, px: &PixelObs) -> ([f32; 3], [f32; 3]) {
    let (d, s, _) = colour_stage_inner(lobe, px, false);
    (d, s)
}

fn colour_stage_inner(
    lobe: &Lobe,
    px: &PixelObs,
    with_sd: bool,
) -> ([f32; 3], [f32; 3], Option<[f32; 6]>) {
    if px.colour.is_empty() {
        return ([lobe.a_d; 3], [lobe.a_s; 3], None);
    }
    let frame = LocalFrame::new(px.tangent, lobe.normal, lobe.alpha);
    // Each observation's diffuse and specular basis, evaluated once for the
    // solves, the clipped rounds and the error bars.
    let bases = Bases {
        grey: px
            .grey
            .iter()
            .map(|o| basis(lobe, &frame, o.l, o.v, o.norm))
            .collect(),
        colour: px
            .colour
            .iter()
            .map(|o| basis(lobe, &frame, o.l, o.v, o.norm))
            .collect(),
    };
    let clipped =
        px.grey.iter().any(|o| o.clipped) || px.colour.iter().any(|o| o.clipped.contains(&true));
    let (mut grey_on, mut colour_on) = (Vec::new(), Vec::new());
    let (x, m) = if clipped {
        grey_on = px.grey.iter().map(|o| !o.clipped).collect();
        colour_on = px.colour.iter().map(|o| o.clipped.map(|c| !c)).collect();
        let mut solved = solve_albedos(lobe, &bases, px, &grey_on, &colour_on);
        for _ in 1..CLIP_ROUNDS {
            if !take_in_violated(&bases, px, &solved.0, &mut grey_on, &mut colour_on) {
                break;
            }
            solved = solve_albedos(lobe, &bases, px, &grey_on, &colour_on);
        }
        solved
    } else {
        solve_albedos(lobe, &bases, px, &[], &[])
    };
    let sd = with_sd.then(|| {
        super::uncertainty::albedo_sd(
            &bases.grey,
            &bases.colour,
            f64::from(lobe.f0),
            px,
            (&grey_on, &colour_on),
            &x,
            &m,
        )
    });
    let f = |i: usize| x[i] as f32;
    ([f(0), f(1), f(2)], [f(3), f(4), f(5)], sd)
}

/// The diffuse and specular basis `(d, s)` of each grey and colour
/// observation of a pixel under one lobe.
struct Bases {
    grey: Vec<(f32, f32)>,
    colour: Vec<(f32, f32)>,
}

/// The most solves of the colour stage where samples clipped.
pub const CLIP_ROUNDS: usize = 4;

/// Takes in every clipped sample left out that `x` predicts below its clip
/// level; true if any was.
fn take_in_violated(
    bases: &Bases,
    px: &PixelObs,
    x: &[f64; 6],
    grey_on: &mut [bool],
    colour_on: &mut [[bool; 3]],
) -> bool {
    let mut any = false;
    for ((o, on), &(d, s)) in px.grey.iter().zip(grey_on.iter_mut()).zip(&bases.grey) {
        if *on {
            continue;
        }
        let pred: f64 = (0..3)
            .map(|c| f64::from(o.weights[c]) * (x[c] * f64::from(d) + x[3 + c] * f64::from(s)))
            .sum();
        if pred < f64::from(o.value) {
            *on = true;
            any = true;
        }
    }
    for ((o, on), &(d, s)) in px
        .colour
        .iter()
        .zip(colour_on.iter_mut())
        .zip(&bases.colour)
    {
        if on.iter().all(|&x| x) {
            continue;
        }
        for c in 0..3 {
            if !on[c] && x[c] * f64::from(d) + x[3 + c] * f64::from(s) < f64::from(o.rgb[c]) {
                on[c] = true;
                any = true;
            }
        }
    }
    any
}

/// One box-constrained solve of the six albedos over the observations that
/// are on (`grey_on`, `colour_on` per channel; empty: all), with the normal
/// matrix it solved (its ridge included).
fn solve_albedos(
    lobe: &Lobe,
    bases: &Bases,
    px: &PixelObs,
    grey_on: &[bool],
    colour_on: &[[bool; 3]],
) -> ([f64; 6], [[f64; MAX_PARAMS]; MAX_PARAMS]) {
    // Each row is (d, s) times the image's weights (grey) or one channel's
    // unit vector (colour), so the normal equations are sums of 2 x 2 blocks
    // `[dd ds; ds ss]` (and `[dm; sm]`) times fixed 3 x 3 patterns: the sums are
    // gathered per distinct weight vector and per channel, then expanded once.
    // Grey images: in practice one weight vector (luminance), a few at most.
    let mut groups: Vec<([f32; 3], Sums)> = Vec::with_capacity(2);
    for (j, o) in px.grey.iter().enumerate() {
        if grey_on.get(j) == Some(&false) {
            continue;
        }
        let (d, s) = bases.grey[j];
        let ns = noise_scale(o.value);
        let w = f64::from(o.weight) / (ns * ns);
        let k = if let Some(k) = groups.iter().position(|(g, _)| *g == o.weights) {
            k
        } else {
            groups.push((o.weights, Sums::default()));
            groups.len() - 1
        };
        let target = solved_value(o.value, o.clipped);
        groups[k].1.add(f64::from(d), f64::from(s), target, w);
    }
    let mut channels = [Sums::default(); 3];
    for (j, o) in px.colour.iter().enumerate() {
        let (d, s) = bases.colour[j];
        for (c, sums) in channels.iter_mut().enumerate() {
            if o.weight[c] <= 0.0 || colour_on.get(j).is_some_and(|on| !on[c]) {
                continue;
            }
            let ns = noise_scale(o.rgb[c]);
            let w = f64::from(o.weight[c]) / (ns * ns);
            let target = solved_value(o.rgb[c], o.clipped[c]);
            sums.add(f64::from(d), f64::from(s), target, w);
        }
    }
    let mut m = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    let mut b = [0.0f64; MAX_PARAMS];
    for (weights, g) in &groups {
        let wt = weights.map(f64::from);
        for i in 0..3 {
            b[i] += wt[i] * g.dm;
            b[3 + i] += wt[i] * g.sm;
            for j in 0..3 {
                let ww = wt[i] * wt[j];
                m[i][j] += ww * g.dd;
                m[i][3 + j] += ww * g.ds;
                m[3 + i][j] += ww * g.ds;
                m[3 + i][3 + j] += ww * g.ss;
            }
        }
    }
    for (c, g) in channels.iter().enumerate() {
        m[c][c] += g.dd;
        m[c][3 + c] += g.ds;
        m[3 + c][c] += g.ds;
        m[3 + c][3 + c] += g.ss;
        b[c] += g.dm;
        b[3 + c] += g.sm;
    }
    let prior = [
        f64::from(lobe.a_d),
        f64::from(lobe.a_d),
        f64::from(lobe.a_d),
        f64::from(lobe.a_s),
        f64::from(lobe.a_s),
        f64::from(lobe.a_s),
    ];
    // The diffuse albedo is seen by every colour image: its ridge only keeps
    // the system definite.
    for (block, strength) in [(0, 1e-6), (3, COLOUR_RIDGE)] {
        let scale = (0..3).map(|c| m[block + c][block + c]).sum::<f64>() / 3.0;
        let ridge = strength * scale + 1e-12;
        for c in block..block + 3 {
            m[c][c] += ridge;
            b[c] += ridge * prior[c];
        }
    }
    let upper = [
        1.0,
        1.0,
        1.0,
        1.0 / f64::from(lobe.f0.max(1e-3)),
        1.0 / f64::from(lobe.f0.max(1e-3)),
        1.0 / f64::from(lobe.f0.max(1e-3)),
    ];
    (box_least_squares(&m, &b, &upper).unwrap_or(prior), m)
}

/// Weighted sums of one 2 x 2 block of the colour stage's normal equations.
#[derive(Clone, Copy, Default)]
pub(super) struct Sums {
    pub(super) dd: f64,
    pub(super) ds: f64,
    pub(super) ss: f64,
    pub(super) dm: f64,
    pub(super) sm: f64,
}

impl Sums {
    #[inline]
    pub(super) fn add(&mut self, d: f64, s: f64, m: f64, w: f64) {
        self.dd += w * d * d;
        self.ds += w * d * s;
        self.ss += w * s * s;
        self.dm += w * d * m;
        self.sm += w * s * m;
    }
}

/// Strength of the colour stage's ridge on the specular albedo, as a fraction of
/// the mean diagonal of its block of the normal equations.
pub(super) const COLOUR_RIDGE: f64 = 1e-3;

/// Minimises `x^T M x / 2 - b^T x` (M positive definite, 6 x 6) over the box
/// `0 <= x <= upper` by a primal active-set method: from a feasible point, solve
/// for the free variables with the others on their bounds; step towards that
/// solution as far as the box allows (fixing the variable that stops the step),
/// and when the free solution is inside, release the bound variable whose
/// gradient points most into the box, until none does.
pub(super) fn box_least_squares(
    m: &[[f64; MAX_PARAMS]; MAX_PARAMS],
    b: &[f64; MAX_PARAMS],
    upper: &[f64; 6],
) -> Option<[f64; 6]> {
    const N: usize = 6;
    // Start from the unconstrained solution clamped into the box, with the
    // clamped variables on their bounds.
    let full = lm::cholesky_solve(m, b, N)?;
    let mut x = [0.0f64; N];
    let mut free = [true; N];
    for i in 0..N {
        if !full[i].is_finite() {
            return None;
        }
        x[i] = full[i].clamp(0.0, upper[i]);
        free[i] = x[i] == full[i];
    }
    for _ in 0..8 * N {
        let idx: Vec<usize> = (0..N).filter(|&i| free[i]).collect();
        let mut mr = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
        let mut br = [0.0f64; MAX_PARAMS];
        for (a, &i) in idx.iter().enumerate() {
            br[a] = b[i];
            for j in (0..N).filter(|&j| !free[j]) {
                br[a] -= m[i][j] * x[j];
            }
            for (c, &j) in idx.iter().enumerate() {
                mr[a][c] = m[i][j];
            }
        }
        let sol = lm::cholesky_solve(&mr, &br, idx.len())?;
        // The longest step towards the free solution that stays in the box.
        let mut t = 1.0f64;
        let mut stop = None;
        for (a, &i) in idx.iter().enumerate() {
            let d = sol[a] - x[i];
            let limit = if d < 0.0 {
                x[i] / -d
            } else if d > 0.0 {
                (upper[i] - x[i]) / d
            } else {
                f64::INFINITY
            };
            if limit < t {
                t = limit;
                stop = Some(i);
            }
        }
        for (a, &i) in idx.iter().enumerate() {
            x[i] += t * (sol[a] - x[i]);
        }
        if let Some(i) = stop {
            x[i] = if sol[idx.iter().position(|&j| j == i)?] < x[i] {
                0.0
            } else {
                upper[i]
            };
            x[i] = x[i].clamp(0.0, upper[i]);
            free[i] = false;
            continue;
        }
        // Inside: release the bound variable that most wants to move inwards.
        let mut release: Option<(usize, f64)> = None;
        for i in (0..N).filter(|&i| !free[i]) {
            let g: f64 = (0..N).map(|j| m[i][j] * x[j]).sum::<f64>() - b[i];
            let inwards = if x[i] <= 0.0 { -g } else { g };
            if inwards > 1e-12 * (1.0 + b[i].abs()) && release.is_none_or(|(_, r)| inwards > r) {
                release = Some((i, inwards));
            }
        }
        match release {
            Some((i, _)) => free[i] = true,
            None => break,
        }
    }
    Some(x)
}
