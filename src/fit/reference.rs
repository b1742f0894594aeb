//! The reference fit (SPEC 7): per-pixel weighted, robust nonlinear least squares
//! of the model of SPEC 3 to all valid point-lit observations, as vendor tools do.
//!
//! 1. Achromatic stage on the grey observations: grey a_d, grey a_s, F0, sigma_x,
//!    sigma_y, alpha and the normal, by Levenberg-Marquardt ([`super::lm`]), in a
//!    parameterisation that cannot leave SPEC 3.1's ranges: a_d clamped to [0, 1],
//!    ln a_s, logit F0, ln sigma clamped to [ln 0.01, 0], alpha free (wrapped modulo
//!    pi at the end), and the normal as `normalize(p, q, 1)` (no pole at the top).
//! 2. Colour stage: RGB a_d and a_s from the colour observations by linear least
//!    squares given the lobe (non-negative, a_d <= 1).
//!
//! Initialisation: normal and diffuse albedo from a Lambertian (photometric
//! stereo) solve on the darker 60 % of the lit observations, repeated on those the
//! normal sees lit (attached shadows out), then a coarse search over
//! sigma_x, sigma_y and alpha with a_d and a_s solved linearly for each candidate;
//! LM starts from the best few candidates (the cost is multimodal in alpha and in
//! the sigma_x/sigma_y swap) and the lowest final cost wins.
//!
//! Residuals are `sqrt(w) (model - measured) / s`, with `w` the confidence of
//! SPEC 3.4 and `s = 0.01 m + 0.002` the noise scale, passed through a Cauchy loss
//! (scale 3) so that remaining shadows and inter-reflections do not pull the lobe.

use super::lm::{self, LmSettings, LmWorkspace, MAX_PARAMS, Problem};
use super::lobe::LobeQuadratic;
use super::observations::{GreyObs, ObservationSource, PixelObs};
use crate::model::frame::LocalFrame;
use crate::model::ward::{
    LOBE_CUTOFF, LobeGeometry, LobeWidths, SIGMA_MAX, SIGMA_MIN, lobe_from_columns, specular_lobe,
    specular_lobe_gradient,
};
use crate::model::{SvbrdfMaps, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// Settings of the reference fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceSettings {
    /// LM starts from the best coarse candidates.
    pub starts: usize,
    /// LM iterations per start.
    pub max_iterations: usize,
    /// Cauchy loss scale in noise units.
    pub robust_scale: f64,
    /// Minimum usable grey observations for a pixel to be fitted.
    pub min_observations: usize,
    /// LM stops when an accepted step lowers the cost by less than this
    /// fraction.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Forward differences for every Jacobian column instead of the exact
    /// ones (slower; for comparison in `bench`).
    #[serde(default)]
    pub finite_differences: bool,
    /// Weight of the isotropy prior, a residual `w (ln sigma_x - ln sigma_y)` in
    /// noise units beside the observations' ([`default_isotropy`]); 0 turns it
    /// off.
    #[serde(default = "default_isotropy")]
    pub isotropy: f64,
    /// Where the best fit's residuals spread wider than twice the sensor noise
    /// (model error), refit once with the Cauchy scale times that spread.
    #[serde(default = "default_adaptive")]
    pub adaptive_scale: bool,
}

fn default_adaptive() -> bool {
    true
}

/// The isotropy prior's weight: two noise units per factor e between the
/// widths, applied only to pixels whose lobe fewer than [`LOBE_PARAMS`]
/// observations see ([`lobe_support`]). A narrow lobe that one or two LEDs see
/// (the onyx, sigma 0.02) fixes only its area and peak, and without a prior LM
/// drifts along that valley to the range's edge (0.010 x 0.045 for a true 0.02 x
/// 0.02). The prior is not free where the lobe is seen: it trades fit for
/// isotropy, which a fabric's thread lobes do not have. Measured (onyx ln sigma
/// MAE on test sets of seed 11 and 23; MAD(measured, fit) / MAD(measured, truth)
/// of `bench --fit`'s 512^2 plain weave): no prior 0.077 / 0.079 / 1.013; weight 3
/// on every pixel 0.041 / 0.041 / 1.116; gated as here, weight 1: 0.063 / - /
/// 1.031, weight 2: 0.049 / 0.050 / 1.064, weight 3: 0.041 / - / 1.100. No other
/// family's figures moved beyond the third digit.
fn default_isotropy() -> f64 {
    2.0
}

/// 1e-4 of the cost: on the simulated sets a tighter tolerance (1e-7 was the
/// default) spends 55 % more iterations without changing any accuracy figure of
/// `bench --fit` in its third digit; a looser one (1e-3) saves 10-40 % of the
/// iterations but stops early on narrow lobes (brushed metal: MAD to the
/// measurements 0.90 -> 2.26, ln sigma error 0.026 -> 0.070).
fn default_tolerance() -> f64 {
    1e-4
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        Self {
            starts: 2,
            max_iterations: 30,
            robust_scale: 3.0,
            min_observations: 12,
            tolerance: default_tolerance(),
            finite_differences: false,
            isotropy: default_isotropy(),
            adaptive_scale: default_adaptive(),
        }
    }
}

/// The achromatic parameters of one pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lobe {
    /// Grey diffuse albedo.
    pub a_d: f32,
    /// Grey specular albedo.
    pub a_s: f32,
    /// Fresnel F0.
    pub f0: f32,
    /// sigma_x.
    pub sigma_x: f32,
    /// sigma_y.
    pub sigma_y: f32,
    /// Anisotropy angle.
    pub alpha: f32,
    /// Shading normal.
    pub normal: Vec3,
}

/// Time and effort spent, summed over pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FitStats {
    /// Pixels fitted.
    pub pixels: u64,
    /// Pixels marked invalid (fewer than [`CONSTRAINED_MIN_OBSERVATIONS`]).
    pub invalid: u64,
    /// Pixels with fewer than `min_observations` but at least
    /// [`CONSTRAINED_MIN_OBSERVATIONS`]: given the constrained fit (a Lambertian
    /// normal and an isotropic lobe, no LM), validity [`CONSTRAINED_VALIDITY`].
    #[serde(default)]
    pub constrained: u64,
    /// The most usable observations any pixel had (what a capture offers).
    #[serde(default)]
    pub most_observations: u64,
    /// Pixels refitted with a Cauchy scale from their residuals' spread.
    #[serde(default)]
    pub adapted: u64,
    /// Learned fit: pixels whose refinement started from the Lambertian normal
    /// instead of the network's (it explained the observations better).
    #[serde(default)]
    pub lambertian_start: u64,
    /// LM iterations, all starts.
    pub iterations: u64,
    /// Seconds in initialisation (all threads).
    pub init_seconds: f64,
    /// Seconds in LM.
    pub lm_seconds: f64,
    /// Seconds in the colour stage.
    pub colour_seconds: f64,
    /// How often LM from the lowest-cost start (coarse candidate or lobe
    /// estimate) won over the later starts.
    pub first_start_won: u64,
    /// Pixels whose winning start was the closed-form lobe estimate.
    #[serde(default)]
    pub lobe_start_won: u64,
    /// Pixels where the lobe estimate was the lowest-cost start.
    #[serde(default)]
    pub lobe_start_first: u64,
    /// Pixels fitted with the isotropy prior (too few observations see the
    /// lobe to fix its shape).
    #[serde(default)]
    pub isotropy_prior: u64,
    /// Model evaluations (observations x residual calls) inside LM.
    pub lm_evaluations: u64,
    /// Sum over pixels of the final cost relative to the best coarse candidate's
    /// cost (how much LM improved on the initialisation).
    pub cost_ratio_sum: f64,
}

impl FitStats {
    /// The sum of two records.
    #[must_use]
    pub fn merge(mut self, o: &Self) -> Self {
        self.pixels += o.pixels;
        self.invalid += o.invalid;
        self.constrained += o.constrained;
        self.adapted += o.adapted;
        self.lambertian_start += o.lambertian_start;
        self.most_observations = self.most_observations.max(o.most_observations);
        self.iterations += o.iterations;
        self.init_seconds += o.init_seconds;
        self.lm_seconds += o.lm_seconds;
        self.colour_seconds += o.colour_seconds;
        self.first_start_won += o.first_start_won;
        self.lobe_start_won += o.lobe_start_won;
        self.lobe_start_first += o.lobe_start_first;
        self.isotropy_prior += o.isotropy_prior;
        self.cost_ratio_sum += o.cost_ratio_sum;
        self.lm_evaluations += o.lm_evaluations;
        self
    }
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn logit(p: f64) -> f64 {
    let p = p.clamp(1e-6, 1.0 - 1e-6);
    (p / (1.0 - p)).ln()
}

const LN_SIGMA_MIN: f64 = -4.595; // ln(0.0101): just inside (0.01, 1]

/// The largest slope `n_x / n_z`, `n_y / n_z` of a fitted normal (zenith 87.1
/// degrees along an axis).
const NORMAL_SLOPE_MAX: f64 = 20.0;

fn project(p: &mut [f64; MAX_PARAMS]) {
    p[0] = p[0].clamp(0.0, 1.0);
    p[2] = p[2].clamp(-7.0, 7.0);
    // a_s F0 <= 1 (SPEC 3.1): ln a_s <= -ln F0.
    p[1] = p[1].clamp(-14.0, -logistic(p[2]).ln());
    p[3] = p[3].clamp(LN_SIGMA_MIN, f64::from(SIGMA_MAX).ln());
    p[4] = p[4].clamp(LN_SIGMA_MIN, f64::from(SIGMA_MAX).ln());
    // Normal slopes up to 20 (87 degrees): a sphere's rim and a thread's flank
    // are normals, not outliers.
    p[6] = p[6].clamp(-NORMAL_SLOPE_MAX, NORMAL_SLOPE_MAX);
    p[7] = p[7].clamp(-NORMAL_SLOPE_MAX, NORMAL_SLOPE_MAX);
}

fn to_params(l: &Lobe) -> [f64; MAX_PARAMS] {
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

fn from_params(p: &[f64; MAX_PARAMS]) -> Lobe {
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
fn basis(lobe: &Lobe, frame: &LocalFrame, l: Vec3, v: Vec3, norm: f32) -> (f32, f32) {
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

#[inline]
fn noise_scale(m: f32) -> f64 {
    f64::from(0.01 * m.abs() + 0.002)
}

/// Solves `min sum w (a d_k + b s_k - m_k)^2` over the box `0 <= a <= 1`,
/// `0 <= b <= b_max` (the convex quadratic's minimum lies at the interior
/// solution or on an edge: every candidate is tried). Also returns the specular
/// basis energy `sum w s^2`, so callers can tell an unobserved lobe, and the
/// cost at the solution.
fn two_term_nnls(
    rows: impl Iterator<Item = (f64, f64, f64, f64)>,
    b_max: f64,
) -> (f64, f64, f64, f64) {
    let mut sums = NnlsSums::default();
    for (d, s, m, w) in rows {
        sums.add_diffuse(d, m, w);
        sums.add_specular(d, s, m, w);
    }
    sums.solve(b_max)
}

/// The weighted sums [`two_term_nnls`] needs. The diffuse ones do not depend on
/// the lobe, so a search over many lobes adds them once and only the specular
/// ones per lobe, and only where the lobe is not zero.
#[derive(Clone, Copy, Debug, Default)]
struct NnlsSums {
    dd: f64,
    ds: f64,
    ss: f64,
    dm: f64,
    sm: f64,
    mm: f64,
}

impl NnlsSums {
    #[inline]
    fn add_diffuse(&mut self, d: f64, m: f64, w: f64) {
        self.dd += w * d * d;
        self.dm += w * d * m;
        self.mm += w * m * m;
    }

    #[inline]
    fn add_specular(&mut self, d: f64, s: f64, m: f64, w: f64) {
        self.ds += w * d * s;
        self.ss += w * s * s;
        self.sm += w * s * m;
    }

    /// [`two_term_nnls`] from the sums.
    fn solve(&self, b_max: f64) -> (f64, f64, f64, f64) {
        let NnlsSums {
            dd,
            ds,
            ss,
            dm,
            sm,
            mm,
        } = *self;
        let det = dd * ss - ds * ds;
        let mut best = (0.0, 0.0);
        let mut best_cost = f64::INFINITY;
        let mut consider = |a: f64, b: f64| {
            if !a.is_finite() || !b.is_finite() {
                return;
            }
            let (a, b) = (a.clamp(0.0, 1.0), b.clamp(0.0, b_max));
            let c = a * a * dd + 2.0 * a * b * ds + b * b * ss - 2.0 * (a * dm + b * sm);
            if c < best_cost {
                best_cost = c;
                best = (a, b);
            }
        };
        if det > 1e-12 * dd.max(1e-30) * ss.max(1e-30) {
            consider((dm * ss - sm * ds) / det, (sm * dd - dm * ds) / det);
        }
        for a in [0.0, 1.0] {
            if ss > 0.0 {
                consider(a, (sm - a * ds) / ss);
            }
            consider(a, 0.0);
            consider(a, b_max);
        }
        if dd > 0.0 {
            consider(dm / dd, 0.0);
            consider((dm - b_max * ds) / dd, b_max);
        }
        (best.0, best.1, ss, (best_cost + mm).max(0.0))
    }
}

/// The lowest cost of the coarse search (lobe widths and angles on the grid,
/// albedos solved linearly) for the normal `normal`: how well a normal can
/// explain the observations, whatever the lobe.
#[must_use]
pub fn best_coarse_cost(obs: &[GreyObs], tangent: Vec3, normal: Vec3) -> f64 {
    coarse_search(obs, tangent, normal, 1)
        .first()
        .map_or(f64::INFINITY, |c| c.0)
}

/// The grey stage's weighted squared cost (noise units) of `lobe` on `obs`.
#[must_use]
pub fn grey_cost(lobe: &Lobe, tangent: Vec3, obs: &[GreyObs]) -> f64 {
    let frame = LocalFrame::new(tangent, lobe.normal, lobe.alpha);
    obs.iter()
        .map(|o| {
            let (d, s) = basis(lobe, &frame, o.l, o.v, o.norm);
            let r = (f64::from(lobe.a_d * d + lobe.a_s * s) - f64::from(o.value))
                / noise_scale(o.value);
            f64::from(o.weight) * r * r
        })
        .sum()
}

/// The normal from Lambertian photometric stereo that shadows and highlights
/// cannot fool: a first solve on the darker 60 % of the lit observations (above
/// 5 % of the upper quartile), then three solves on the darker 60 % of those the
/// current solution sees lit (`n . l > 0.05`: at a grazing normal the lights
/// behind it, whose zeros pull a plain solve towards the camera, drop out) and
/// does not predict 2.5 times brighter than measured (cast shadows drop out).
#[must_use]
pub fn lambertian_init(obs: &[GreyObs]) -> Vec3 {
    let usable: Vec<&GreyObs> = obs.iter().filter(|o| o.weight > 0.0).collect();
    if usable.is_empty() {
        return Vec3::Z;
    }
    // Shadowed observations hold noise about zero; the floor is a fraction of
    // the upper quartile (not of the brightest, which a narrow highlight can
    // make a hundred times the diffuse level).
    let mut values: Vec<f32> = usable.iter().map(|o| o.value / o.norm).collect();
    let q = (values.len() * 3 / 4).min(values.len() - 1);
    values.select_nth_unstable_by(q, f32::total_cmp);
    let floor = 0.05 * values[q];
    let lit: Vec<&GreyObs> = usable
        .iter()
        .copied()
        .filter(|o| o.value / o.norm > floor)
        .collect();
    let first = if lit.len() >= 3 { &lit } else { &usable };
    let Some(mut b) = lambertian_solve(first) else {
        return Vec3::Z;
    };
    for _ in 0..3 {
        // Seen lit by the current solution, and not much darker than it
        // predicts: a cast shadow (a neighbouring thread between the light and
        // the pixel) keeps only what inter-reflection brings.
        let n = b * (1.0 / b.length());
        let seen: Vec<&GreyObs> = usable
            .iter()
            .copied()
            .filter(|o| {
                let y = o.value / o.norm;
                n.dot(o.l) > 0.05 && y > floor && y >= 0.4 * b.dot(o.l)
            })
            .collect();
        if seen.len() < 3 {
            break;
        }
        match lambertian_solve(&seen) {
            Some(m) => b = m,
            None => break,
        }
    }
    let n = b * (1.0 / b.length());
    if n.z < 0.05 {
        Vec3::new(n.x, n.y, 0.05).normalize()
    } else {
        n
    }
}

/// Least squares `b = a_d n` on the darker 60 % of `obs` (highlights out);
/// `b` itself (its length is the albedo).
fn lambertian_solve(obs: &[&GreyObs]) -> Option<Vec3> {
    let mut usable: Vec<&GreyObs> = obs.to_vec();
    let keep = (usable.len() * 6 / 10).max(usable.len().min(6));
    if keep > 0 && keep < usable.len() {
        usable.select_nth_unstable_by(keep - 1, |a, b| {
            (a.value / a.norm).total_cmp(&(b.value / b.norm))
        });
    }
    let mut ata = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    let mut atb = [0.0f64; MAX_PARAMS];
    for o in &usable[..keep] {
        let l = [f64::from(o.l.x), f64::from(o.l.y), f64::from(o.l.z)];
        let y = f64::from(o.value / o.norm);
        let w = f64::from(o.weight);
        for a in 0..3 {
            atb[a] += w * l[a] * y;
            for b in 0..3 {
                ata[a][b] += w * l[a] * l[b];
            }
        }
    }
    for (a, row) in ata.iter_mut().enumerate().take(3) {
        row[a] += 1e-9;
    }
    match lm::cholesky_solve(&ata, &atb, 3) {
        Some(b) if b[2] > 0.0 => Some(Vec3::new(b[0] as f32, b[1] as f32, b[2] as f32)),
        _ => None,
    }
}

const SIGMA_GRID: [f32; 5] = [0.02, 0.05, 0.1, 0.2, 0.4];
const ALPHA_GRID: [f32; 4] = [0.0, FRAC_PI_4, -FRAC_PI_2, -FRAC_PI_4];

/// The coarse search's Fresnel F0 (a_s absorbs the rest).
const COARSE_F0: f32 = 0.05;

/// A pixel's observations prepared for the linear (a_d, a_s) solves of the
/// coarse search and the lobe search, as columns so that the lobe's sums
/// vectorise ([`linear_cost`]).
#[derive(Default)]
struct Prepared {
    /// The lobe's geometry ([`LobeGeometry`]) in the frame it was prepared in;
    /// the coarse search prepares at alpha = 0, and turning the frame by alpha
    /// about the normal turns the half vector's slopes (u, v) by -alpha and
    /// leaves the rest as it is.
    scale: Vec<f32>,
    u: Vec<f32>,
    v: Vec<f32>,
    /// Diffuse basis `(n . l) norm` (the specular one is `pi lobe` times it).
    d: Vec<f64>,
    /// Weight over the squared noise scale, times d and times the measurement.
    wd: Vec<f64>,
    w: Vec<f64>,
    wm: Vec<f64>,
}

impl Prepared {
    /// The slopes turned by `-angle` (the frame turned by `angle`) into `u`, `v`.
    fn turned(&self, angle: f32, u: &mut Vec<f32>, v: &mut Vec<f32>) {
        let (sin, cos) = angle.sin_cos();
        u.clear();
        v.clear();
        u.extend(self.u.iter().zip(&self.v).map(|(&a, &b)| a * cos + b * sin));
        v.extend(self.u.iter().zip(&self.v).map(|(&a, &b)| b * cos - a * sin));
    }
}

/// Prepares `obs` in `frame` with Fresnel `f0`, and the diffuse sums of the
/// two-term NNLS (the same for every lobe).
fn prepare_linear(obs: &[GreyObs], frame: &LocalFrame, f0: f32) -> (Prepared, NnlsSums) {
    let mut p = Prepared::default();
    let mut diffuse_sums = NnlsSums::default();
    for o in obs {
        let n_dot_l = frame.n.dot(o.l);
        let (ll, vl) = (frame.to_local(o.l), frame.to_local(o.v));
        let visible = n_dot_l > 0.0 && ll.z > 0.0 && vl.z > 0.0;
        let ns = noise_scale(o.value);
        let g = if visible {
            LobeGeometry::of(f0, ll, vl)
        } else {
            LobeGeometry::default()
        };
        let d = if visible {
            f64::from(n_dot_l * o.norm)
        } else {
            0.0
        };
        let (m, w) = (f64::from(o.value), f64::from(o.weight) / (ns * ns));
        diffuse_sums.add_diffuse(d, m, w);
        p.scale.push(g.scale);
        p.u.push(g.u);
        p.v.push(g.v);
        p.d.push(d);
        p.wd.push(w * d);
        p.w.push(w);
        p.wm.push(w * m);
    }
    (p, diffuse_sums)
}

/// The best grey a_d, a_s (a_s F0 <= 1) for a lobe of `widths` whose slopes
/// per observation are `u`, `v` (with `prepared`'s scales), and the cost there
/// (the sum of `grey_cost`).
fn linear_cost(
    prepared: &Prepared,
    u: &[f32],
    v: &[f32],
    diffuse_sums: NnlsSums,
    widths: &LobeWidths,
    f0: f32,
) -> (f64, f64, f64) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA (checked just above), the only
        // requirement of calling a function compiled for them.
        #[allow(unsafe_code)]
        return unsafe { linear_cost_avx2(prepared, u, v, diffuse_sums, widths, f0) };
    }
    linear_cost_body(prepared, u, v, diffuse_sums, widths, f0)
}

/// [`linear_cost`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn linear_cost_avx2(
    prepared: &Prepared,
    u: &[f32],
    v: &[f32],
    diffuse_sums: NnlsSums,
    widths: &LobeWidths,
    f0: f32,
) -> (f64, f64, f64) {
    linear_cost_body(prepared, u, v, diffuse_sums, widths, f0)
}

// Inlined into the AVX2 twin so that it is compiled with those features.
#[allow(clippy::inline_always)]
#[inline(always)]
fn linear_cost_body(
    prepared: &Prepared,
    u: &[f32],
    v: &[f32],
    diffuse_sums: NnlsSums,
    widths: &LobeWidths,
    f0: f32,
) -> (f64, f64, f64) {
    // Eight lanes of sums, added up at the end: the loop has no branch and no
    // library call, so it vectorises.
    const LANES: usize = 8;
    let n = prepared.d.len().min(u.len()).min(v.len());
    let (mut ds, mut ss, mut sm) = ([0.0f64; LANES], [0.0f64; LANES], [0.0f64; LANES]);
    let p = prepared;
    // Whole chunks of LANES observations (fixed trip counts vectorise), then
    // the rest in the first lanes.
    let whole = n / LANES * LANES;
    for start in (0..whole).step_by(LANES) {
        lobe_sums::<LANES>(p, u, v, widths, start, LANES, [&mut ds, &mut ss, &mut sm]);
    }
    lobe_sums::<LANES>(
        p,
        u,
        v,
        widths,
        whole,
        n - whole,
        [&mut ds, &mut ss, &mut sm],
    );
    let mut sums = diffuse_sums;
    sums.ds += ds.iter().sum::<f64>();
    sums.ss += ss.iter().sum::<f64>();
    sums.sm += sm.iter().sum::<f64>();
    let (a, b, _, cost) = sums.solve(1.0 / f64::from(f0));
    (a, b, cost)
}

/// Adds observations `start..start + len` (`len <= L`) of the lobe's sums
/// (d s, s s, s m, weighted) to the lanes `sums`.
#[allow(clippy::inline_always)]
#[inline(always)]
fn lobe_sums<const L: usize>(
    p: &Prepared,
    u: &[f32],
    v: &[f32],
    widths: &LobeWidths,
    start: usize,
    len: usize,
    sums: [&mut [f64; L]; 3],
) {
    let [ds, ss, sm] = sums;
    let r = start..start + len;
    let (scale, u, v) = (&p.scale[r.clone()], &u[r.clone()], &v[r.clone()]);
    let (d, wd, w, wm) = (&p.d[r.clone()], &p.wd[r.clone()], &p.w[r.clone()], &p.wm[r]);
    let mut lobe = [0.0f32; L];
    for (((l, &sc), &u), &v) in lobe.iter_mut().zip(scale).zip(u).zip(v) {
        *l = lobe_from_columns(sc, u, v, widths);
    }
    for k in 0..len.min(L) {
        let s = f64::from(PI * lobe[k]) * d[k];
        ds[k] += wd[k] * s;
        ss[k] += w[k] * s * s;
        sm[k] += wm[k] * s;
    }
}

/// The steps of [`lobe_search`]'s one-dimensional searches, in units of its
/// step sizes.
const SEARCH_STEPS: [f32; 7] = [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0];

/// The best of `eval` at `x0 + step * k` for k in [`SEARCH_STEPS`], refined by
/// the vertex of the parabola through the best and its neighbours; `current`
/// (the value at `x0`) where nothing is better. Returns the point and its value.
fn line_search<T: Copy>(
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
/// linearly at every point (within SPEC 3.1's ranges): about 40 evaluations of
/// the linear cost for one preparation of the observations. Returns the best
/// lobe with its grey cost (`start`'s own widths and orientation where nothing
/// is better). The learned fit runs it on the network's lobe, on a subset of the
/// observations, before its LM polish ([`polish`]): alone, on all observations,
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
fn coarse_search(obs: &[GreyObs], tangent: Vec3, normal: Vec3, keep: usize) -> Vec<(f64, Lobe)> {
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
const LOBE_PARAMS: usize = 4;

/// Observations brighter than `start`'s diffuse term by more than three noise
/// units: those that see the lobe.
fn lobe_support(obs: &[GreyObs], tangent: Vec3, start: &Lobe) -> usize {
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
fn lobe_estimate_start(obs: &[GreyObs], tangent: Vec3, coarse: &Lobe) -> Option<(f64, Lobe)> {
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

/// The achromatic stage's least-squares problem over the parameters of
/// [`to_params`]. The Jacobian is exact ([`specular_lobe_gradient`] for the
/// lobe's parameters and its local directions, [`LocalFrame::derivative`] for
/// the normal's) and comes with the residuals in one pass per trial point
/// ([`GreyProblem::exact_pass`]), instead of a residual pass plus the eight of a
/// forward-difference Jacobian.
struct GreyProblem<'a> {
    obs: &'a [GreyObs],
    tangent: Vec3,
    /// Weight of the isotropy prior, the residual after the observations'.
    isotropy: f64,
    /// Cauchy loss scale.
    c: f64,
    /// Use forward differences for every column (kept for the bench and the
    /// test that checks the exact columns against them).
    finite_differences: bool,
    /// Per observation `sqrt(weight / count) / noise_scale(value)`, which turns a
    /// model error into the robust loss's argument (fixed for the whole fit).
    scales: Vec<f64>,
    /// Per observation `sqrt(count)`, the factor on its robust residual (1
    /// except in a subset, [`GreyObs::count`]).
    root_counts: Vec<f64>,
}

impl<'a> GreyProblem<'a> {
    fn new(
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
    fn residual_count(&self) -> usize {
        self.obs.len() + 1
    }

    /// Cauchy loss as a residual, `sign(e) sqrt(rho(e))` with
    /// `rho(e) = c^2 ln(1 + e^2 / c^2)`. libm's `ln_1p` was a third of the whole
    /// fit's time; `ln(1 + q)` is as exact except for small `q`, where the
    /// series takes over (its error there is below q^4 / 4).
    #[inline]
    fn robust(&self, e: f64) -> f64 {
        let c = self.c;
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

    /// d robust / d e, given the residual `r = robust(e)` already computed.
    #[inline]
    fn robust_derivative(&self, e: f64, r: f64) -> f64 {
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
            let e = (f64::from(lobe.a_d * d + lobe.a_s * s) - f64::from(o.value)) * scale;
            *r = self.robust(e) * root_count;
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
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has AVX2 and FMA (checked just above), the only
            // requirement of calling a function compiled for them.
            #[allow(unsafe_code)]
            unsafe {
                self.normal_equations_avx2(p, r, jtj, jtr);
            }
            return true;
        }
        self.normal_equations_body(p, r, jtj, jtr);
        true
    }
}

/// Parameters of the achromatic stage: a_d, ln a_s, logit F0, ln sigma_x,
/// ln sigma_y, alpha and the normal's two slopes.
const GREY_PARAMS: usize = 8;

impl GreyProblem<'_> {
    /// [`Problem::residuals_and_normal_equations`] compiled with AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn normal_equations_avx2(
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
    fn normal_equations_body(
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

    /// One pass over the observations at `p`: `visit(i, r_i, row_i, dense)` with each
    /// residual (as [`Problem::residuals`] computes it) and its exact Jacobian
    /// row ([`specular_lobe_gradient`] for the lobe's parameters and its local
    /// directions, [`LocalFrame::derivative`] for the normal's); `dense` is false
    /// where only the columns of a_d and the normal can be non-zero.
    #[allow(clippy::inline_always)]
    #[inline(always)]
    fn exact_pass(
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
                visit(i, self.robust(-f64::from(o.value) * scale), &row, false);
                continue;
            }
            let k = f64::from(n_dot_l * o.norm);
            let h = ll + vl;
            if -(h.x * h.x * widths.inv_x2 + h.y * h.y * widths.inv_y2) < LOBE_CUTOFF * h.z * h.z {
                // The lobe is exactly zero here (`LobeGeometry::lobe_with`), so
                // are its derivatives: only the diffuse term and n . l move.
                let e = (a_d * k - f64::from(o.value)) * scale;
                let r = self.robust(e);
                let dm = self.robust_derivative(e, r) * scale;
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
            let r = self.robust(e);
            let dm = self.robust_derivative(e, r) * scale;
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
const MAX_STEP: [f64; MAX_PARAMS] = [0.5, 2.0, 2.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.0];

fn lm_fit(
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

/// The colour stage: RGB a_d and a_s given the lobe, by one linear least-squares
/// solve over all six albedos and every observation: a colour observation's
/// channel `c` is `a_d[c] d + a_s[c] s`, a grey one the weighted sum
/// `sum_c w_c (a_d[c] d + a_s[c] s)` with its image's RGB-to-grey weights. The
/// grey images (most of them, and most of those that see the lobe) thus pin the
/// albedos' luminance, the colour images their chroma. A narrow lobe is often
/// seen by no colour image, or by one or two whose value a small error of the
/// lobe's width changes by a factor: a weak ridge ([`COLOUR_RIDGE`]) towards the
/// grey stage's albedos (white) keeps what the colour images cannot tell.
/// Bounds: `0 <= a_d <= 1`, `0 <= a_s F0 <= 1` (SPEC 3.1).
#[must_use]
pub fn colour_stage(lobe: &Lobe, px: &PixelObs) -> ([f32; 3], [f32; 3]) {
    if px.colour.is_empty() {
        return ([lobe.a_d; 3], [lobe.a_s; 3]);
    }
    let frame = LocalFrame::new(px.tangent, lobe.normal, lobe.alpha);
    // Each row is (d, s) times the image's weights (grey) or one channel's
    // unit vector (colour), so the normal equations are sums of 2 x 2 blocks
    // `[dd ds; ds ss]` (and `[dm; sm]`) times fixed 3 x 3 patterns: the sums are
    // gathered per distinct weight vector and per channel, then expanded once.
    // Grey images: in practice one weight vector (luminance), a few at most.
    let mut groups: Vec<([f32; 3], Sums)> = Vec::with_capacity(2);
    for o in &px.grey {
        let (d, s) = basis(lobe, &frame, o.l, o.v, o.norm);
        let ns = noise_scale(o.value);
        let w = f64::from(o.weight) / (ns * ns);
        let k = if let Some(k) = groups.iter().position(|(g, _)| *g == o.weights) {
            k
        } else {
            groups.push((o.weights, Sums::default()));
            groups.len() - 1
        };
        groups[k]
            .1
            .add(f64::from(d), f64::from(s), f64::from(o.value), w);
    }
    let mut channels = [Sums::default(); 3];
    for o in &px.colour {
        let (d, s) = basis(lobe, &frame, o.l, o.v, o.norm);
        for (c, sums) in channels.iter_mut().enumerate() {
            if o.weight[c] <= 0.0 {
                continue;
            }
            let ns = noise_scale(o.rgb[c]);
            let w = f64::from(o.weight[c]) / (ns * ns);
            sums.add(f64::from(d), f64::from(s), f64::from(o.rgb[c]), w);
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
    let x = box_least_squares(&m, &b, &upper).unwrap_or(prior);
    let f = |i: usize| x[i] as f32;
    ([f(0), f(1), f(2)], [f(3), f(4), f(5)])
}

/// Weighted sums of one 2 x 2 block of the colour stage's normal equations.
#[derive(Clone, Copy, Default)]
struct Sums {
    dd: f64,
    ds: f64,
    ss: f64,
    dm: f64,
    sm: f64,
}

impl Sums {
    #[inline]
    fn add(&mut self, d: f64, s: f64, m: f64, w: f64) {
        self.dd += w * d * d;
        self.ds += w * d * s;
        self.ss += w * s * s;
        self.dm += w * d * m;
        self.sm += w * s * m;
    }
}

/// Strength of the colour stage's ridge on the specular albedo, as a fraction of
/// the mean diagonal of its block of the normal equations.
const COLOUR_RIDGE: f64 = 1e-3;

/// Minimises `x^T M x / 2 - b^T x` (M positive definite, 6 x 6) over the box
/// `0 <= x <= upper` by a primal active-set method: from a feasible point, solve
/// for the free variables with the others on their bounds; step towards that
/// solution as far as the box allows (fixing the variable that stops the step),
/// and when the free solution is inside, release the bound variable whose
/// gradient points most into the box, until none does.
fn box_least_squares(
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

/// The fit of one pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelFit {
    /// Achromatic parameters (canonical).
    pub lobe: Lobe,
    /// RGB diffuse albedo.
    pub diffuse: [f32; 3],
    /// RGB specular albedo.
    pub specular: [f32; 3],
    /// False if the pixel had too few observations.
    pub valid: bool,
    /// True if it had too few for the full fit and got the constrained one.
    pub constrained: bool,
}

/// Fewest usable observations for the constrained fit (three determine a
/// Lambertian normal); below it a pixel is invalid.
pub const CONSTRAINED_MIN_OBSERVATIONS: usize = 3;

/// The residual spread (in noise units) above which a pixel's Cauchy scale
/// follows its residuals ([`ReferenceSettings::adaptive_scale`]).
const ADAPT_ABOVE: f64 = 2.0;

/// A robust spread of a lobe's residuals in noise units: 1.4826 times the median
/// absolute normalised residual (the standard deviation for Gaussian noise).
fn residual_spread(lobe: &Lobe, tangent: Vec3, obs: &[GreyObs]) -> f64 {
    let frame = LocalFrame::new(tangent, lobe.normal, lobe.alpha);
    let mut r: Vec<f64> = obs
        .iter()
        .filter(|o| o.weight > 0.0)
        .map(|o| {
            let (d, s) = basis(lobe, &frame, o.l, o.v, o.norm);
            ((f64::from(lobe.a_d * d + lobe.a_s * s) - f64::from(o.value)) / noise_scale(o.value))
                .abs()
        })
        .collect();
    if r.is_empty() {
        return 0.0;
    }
    let mid = r.len() / 2;
    r.select_nth_unstable_by(mid, f64::total_cmp);
    1.4826 * r[mid]
}

/// The validity of a pixel given the constrained fit: valid (above 0.5), and
/// told apart from a full fit (1).
pub const CONSTRAINED_VALIDITY: f32 = 0.75;

/// The fit of a pixel with too few observations for the full model: the
/// Lambertian normal (attached shadows out), and of the coarse search's
/// candidates the best isotropic lobe no narrower than 0.1 (a prior: a few
/// observations cannot tell a narrow lobe from noise), albedos solved linearly.
fn constrained_fit(px: &PixelObs) -> PixelFit {
    let normal = lambertian_init(&px.grey);
    let candidates = coarse_search(&px.grey, px.tangent, normal, usize::MAX);
    let lobe = candidates
        .iter()
        .find(|(_, l)| l.sigma_x == l.sigma_y && l.sigma_x >= 0.1)
        .map_or(
            Lobe {
                a_d: 0.0,
                a_s: 0.0,
                f0: COARSE_F0,
                sigma_x: 0.3,
                sigma_y: 0.3,
                alpha: 0.0,
                normal,
            },
            |(_, l)| *l,
        );
    let lobe = canonical(lobe);
    let (diffuse, specular) = colour_stage(&lobe, px);
    PixelFit {
        lobe,
        diffuse,
        specular,
        valid: true,
        constrained: true,
    }
}

/// Fits one pixel; `init` replaces the initialisation (warm start).
pub fn fit_pixel(
    px: &PixelObs,
    init: Option<&Lobe>,
    settings: &ReferenceSettings,
    ws: &mut LmWorkspace,
    stats: &mut FitStats,
) -> PixelFit {
    let usable = px.grey.iter().filter(|o| o.weight > 0.0).count();
    stats.pixels += 1;
    stats.most_observations = stats.most_observations.max(usable as u64);
    if usable < settings.min_observations && usable >= CONSTRAINED_MIN_OBSERVATIONS {
        stats.constrained += 1;
        return constrained_fit(px);
    }
    if usable < settings.min_observations {
        stats.invalid += 1;
        let lobe = Lobe {
            a_d: 0.0,
            a_s: 0.0,
            f0: 0.04,
            sigma_x: 0.3,
            sigma_y: 0.3,
            alpha: 0.0,
            normal: Vec3::Z,
        };
        return PixelFit {
            lobe,
            diffuse: [0.0; 3],
            specular: [0.0; 3],
            valid: false,
            constrained: false,
        };
    }
    let t0 = Instant::now();
    let mut starts: Vec<(f64, Lobe)> = if let Some(l) = init {
        vec![(grey_cost(l, px.tangent, &px.grey), *l)]
    } else {
        coarse_search(
            &px.grey,
            px.tangent,
            lambertian_init(&px.grey),
            settings.starts.max(1),
        )
    };

    let mut lobe_start = None;
    if init.is_none()
        && let Some(start) = lobe_estimate_start(&px.grey, px.tangent, &starts[0].1)
    {
        let at = starts.partition_point(|(c, _)| *c <= start.0);
        starts.insert(at, start);
        lobe_start = Some(at);
        stats.lobe_start_first += u64::from(at == 0);
    }
    // The isotropy prior only where too few observations see the lobe to fix
    // its shape.
    let isotropy = if lobe_support(&px.grey, px.tangent, &starts[0].1) < LOBE_PARAMS {
        stats.isotropy_prior += 1;
        settings.isotropy
    } else {
        0.0
    };
    let t1 = Instant::now();
    let mut best: Option<(f64, Lobe, usize)> = None;
    for (k, (_, start)) in starts.iter().enumerate() {
        let (lobe, rep) = lm_fit(start, &px.grey, px.tangent, settings, isotropy, ws);
        stats.iterations += rep.iterations as u64;
        stats.lm_evaluations += (rep.residual_calls * px.grey.len()) as u64;
        if best.as_ref().is_none_or(|b| rep.cost < b.0) {
            best = Some((rep.cost, lobe, k));
        }
        // A start that explains the data to the noise level (mean squared
        // normalised residual below 2) needs no rival.
        if rep.cost < 2.0 * usable as f64 {
            break;
        }
    }
    let (_, mut lobe, winner) = best.unwrap_or((0.0, starts[0].1, 0));
    // The Cauchy scale is in sensor-noise units; where the model cannot
    // explain the pixel to the noise (a real material is not the Ward model),
    // the residuals' own robust spread sets it, so that model error is fitted
    // and only what lies far beyond it (shadows, inter-reflections) loses
    // weight. One more LM from the winner at the wider scale.
    if settings.adaptive_scale {
        let spread = residual_spread(&lobe, px.tangent, &px.grey);
        if spread > ADAPT_ABOVE {
            stats.adapted += 1;
            let wide = ReferenceSettings {
                robust_scale: settings.robust_scale * spread,
                ..settings.clone()
            };
            let (l, rep) = lm_fit(&lobe, &px.grey, px.tangent, &wide, isotropy, ws);
            stats.iterations += rep.iterations as u64;
            stats.lm_evaluations += (rep.residual_calls * px.grey.len()) as u64;
            lobe = l;
        }
    }
    let lobe = canonical(lobe);
    if winner == 0 {
        stats.first_start_won += 1;
    }
    if lobe_start == Some(winner) {
        stats.lobe_start_won += 1;
    }
    let init_cost = starts[0].0.max(1e-30);
    stats.cost_ratio_sum += grey_cost(&lobe, px.tangent, &px.grey) / init_cost;
    let t2 = Instant::now();
    let (diffuse, specular) = colour_stage(&lobe, px);
    let t3 = Instant::now();
    stats.init_seconds += (t1 - t0).as_secs_f64();
    stats.lm_seconds += (t2 - t1).as_secs_f64();
    stats.colour_seconds += (t3 - t2).as_secs_f64();
    PixelFit {
        lobe,
        diffuse,
        specular,
        valid: true,
        constrained: false,
    }
}

/// At most `max_iterations` of the grey stage's Levenberg-Marquardt from
/// `start` (one start, no coarse search; the isotropy prior gated as in
/// [`fit_pixel`]), returned in canonical form (sigma_x <= sigma_y). The learned
/// fit polishes the network's lobe and normal with it on a subset of the
/// observations ([`PixelObs::subsample_into`]); `stats` counts pixels,
/// iterations and LM seconds.
pub fn polish(
    px: &PixelObs,
    start: &Lobe,
    max_iterations: usize,
    ws: &mut LmWorkspace,
    stats: &mut FitStats,
) -> Lobe {
    let settings = ReferenceSettings {
        starts: 1,
        max_iterations,
        ..ReferenceSettings::default()
    };
    stats.pixels += 1;
    if max_iterations == 0 || px.grey.len() < settings.min_observations {
        return *start;
    }
    let t = Instant::now();
    let isotropy = if lobe_support(&px.grey, px.tangent, start) < LOBE_PARAMS {
        stats.isotropy_prior += 1;
        settings.isotropy
    } else {
        0.0
    };
    let (lobe, rep) = lm_fit(start, &px.grey, px.tangent, &settings, isotropy, ws);
    stats.iterations += rep.iterations as u64;
    stats.lm_evaluations += (rep.residual_calls * px.grey.len()) as u64;
    stats.lm_seconds += t.elapsed().as_secs_f64();
    canonical(lobe)
}

/// Progress of a running fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FitProgress {
    /// Pixels done.
    pub done: usize,
    /// Pixels in all.
    pub total: usize,
}

/// A finished tile, for showing a fit while it runs.
#[derive(Clone, Debug, PartialEq)]
pub struct TileResult {
    /// Tile origin (column, row) in pixels.
    pub origin: (usize, usize),
    /// Tile size (width, height).
    pub size: (usize, usize),
    /// The pixel fits, row-major within the tile.
    pub pixels: Vec<PixelFit>,
}

impl TileResult {
    /// Writes this tile's pixels into `maps` (and marks them valid or not).
    pub fn apply_to(&self, maps: &mut SvbrdfMaps) {
        let w = maps.width;
        for (k, p) in self.pixels.iter().enumerate() {
            let i = (self.origin.1 + k / self.size.0) * w + self.origin.0 + k % self.size.0;
            maps.diffuse[i] = p.diffuse;
            maps.specular[i] = p.specular;
            maps.f0[i] = p.lobe.f0;
            maps.sigma[i] = [p.lobe.sigma_x, p.lobe.sigma_y];
            maps.normal[i] = p.lobe.normal.to_array();
            maps.alpha[i] = p.lobe.alpha;
            if let Some(v) = &mut maps.validity {
                v[i] = match (p.valid, p.constrained) {
                    (true, false) => 1.0,
                    (true, true) => CONSTRAINED_VALIDITY,
                    (false, _) => 0.0,
                };
            }
        }
    }
}

/// Tile edge of the fit's work units.
pub const FIT_TILE: usize = 16;

/// Fits a whole material. `init` (same size) warm-starts every pixel;
/// `progress` returns false to cancel (then `None` is returned); `on_tile` sees
/// each finished tile.
pub fn fit_source(
    source: &dyn ObservationSource,
    init: Option<&SvbrdfMaps>,
    settings: &ReferenceSettings,
    progress: &(dyn Fn(FitProgress) -> bool + Sync),
    on_tile: &(dyn Fn(&TileResult) + Sync),
) -> Option<(SvbrdfMaps, FitStats)> {
    let (w, h) = (source.width(), source.height());
    let (tx, ty) = (w.div_ceil(FIT_TILE), h.div_ceil(FIT_TILE));
    let done = AtomicUsize::new(0);
    let cancelled = AtomicBool::new(false);
    let total = w * h;
    let tiles: Vec<(TileResult, FitStats)> = (0..tx * ty)
        .into_par_iter()
        .map_init(
            || (LmWorkspace::default(), PixelObs::default()),
            |(ws, px), t| {
                let (x0, y0) = ((t % tx) * FIT_TILE, (t / tx) * FIT_TILE);
                let (tw, th) = (FIT_TILE.min(w - x0), FIT_TILE.min(h - y0));
                let mut stats = FitStats::default();
                let mut pixels = Vec::with_capacity(tw * th);
                if cancelled.load(Ordering::Relaxed) {
                    return (
                        TileResult {
                            origin: (x0, y0),
                            size: (0, 0),
                            pixels,
                        },
                        stats,
                    );
                }
                for r in 0..th {
                    // Check for cancellation every row, so a cancel takes effect
                    // within a row of pixels rather than a whole tile.
                    if cancelled.load(Ordering::Relaxed)
                        || (r > 0
                            && !progress(FitProgress {
                                done: done.load(Ordering::Relaxed),
                                total,
                            }))
                    {
                        cancelled.store(true, Ordering::Relaxed);
                        break;
                    }
                    for c in 0..tw {
                        let (col, row) = (x0 + c, y0 + r);
                        source.gather(col, row, px);
                        // Zero-confidence observations (shadowed, grazing) carry no
                        // information; dropping them saves their evaluations.
                        px.grey.retain(|o| o.weight > 0.0);
                        let start = init.map(|m| {
                            let i = row * w + col;
                            let lum = |x: [f32; 3]| 0.2126 * x[0] + 0.7152 * x[1] + 0.0722 * x[2];
                            Lobe {
                                a_d: lum(m.diffuse[i]),
                                a_s: lum(m.specular[i]),
                                f0: m.f0[i],
                                sigma_x: m.sigma[i][0],
                                sigma_y: m.sigma[i][1],
                                alpha: m.alpha[i],
                                normal: Vec3::from_array(m.normal[i]).normalize(),
                            }
                        });
                        pixels.push(fit_pixel(px, start.as_ref(), settings, ws, &mut stats));
                    }
                }
                let tile = TileResult {
                    origin: (x0, y0),
                    size: (tw, th),
                    pixels,
                };
                on_tile(&tile);
                let d = done.fetch_add(tw * th, Ordering::Relaxed) + tw * th;
                if !progress(FitProgress { done: d, total }) {
                    cancelled.store(true, Ordering::Relaxed);
                }
                (tile, stats)
            },
        )
        .collect();
    if cancelled.load(Ordering::Relaxed) {
        return None;
    }
    let (width_mm, height_mm) = source.size_mm();
    let mut maps = SvbrdfMaps::unfitted(w, h, width_mm, height_mm);
    maps.height_map_mm = source.height_map_mm();
    let mut stats = FitStats::default();
    for (tile, s) in &tiles {
        stats = stats.merge(s);
        tile.apply_to(&mut maps);
    }
    let validity = maps.validity.take().unwrap_or_default();
    // Kept where any pixel is invalid or constrained.
    maps.validity = validity.iter().any(|&v| v < 1.0).then_some(validity);
    Some((maps, stats))
}

/// Checks that a warm-start fit (read from `path`) matches the source's size.
pub fn check_init(
    path: &std::path::Path,
    init: &SvbrdfMaps,
    source: &dyn ObservationSource,
) -> Result<(), crate::io::FormatError> {
    if (init.width, init.height) == (source.width(), source.height()) {
        Ok(())
    } else {
        Err(crate::io::FormatError::SizeMismatch {
            path: path.into(),
            what: "the --init fit".into(),
            found_width: init.width,
            found_height: init.height,
            expected_width: source.width(),
            expected_height: source.height(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The six-albedo solve meets the box's optimality (KKT) conditions: the
    /// gradient vanishes at free variables and points outwards at bound ones.
    #[test]
    fn six_albedo_box_solve_meets_the_optimality_conditions() {
        let mut rng = 0x2545_f491_u64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..200 {
            // M = A^T A + eps I from random rows; b from a target outside the box
            // in some coordinates.
            let mut m = [[0.0; MAX_PARAMS]; MAX_PARAMS];
            let mut b = [0.0; MAX_PARAMS];
            let target: Vec<f64> = (0..6).map(|_| 3.0 * next() - 1.0).collect();
            for _ in 0..10 {
                let row: Vec<f64> = (0..6).map(|_| next() - 0.3).collect();
                let y: f64 = row.iter().zip(&target).map(|(a, t)| a * t).sum();
                for i in 0..6 {
                    b[i] += row[i] * y;
                    for j in 0..6 {
                        m[i][j] += row[i] * row[j];
                    }
                }
            }
            for (i, row) in m.iter_mut().enumerate().take(6) {
                row[i] += 1e-3;
            }
            let upper = [1.0, 1.0, 1.0, 1.5, 1.5, 1.5];
            let x = box_least_squares(&m, &b, &upper).unwrap();
            for i in 0..6 {
                let g: f64 = (0..6).map(|j| m[i][j] * x[j]).sum::<f64>() - b[i];
                assert!((0.0..=upper[i]).contains(&x[i]), "{x:?}");
                let tol = 1e-6 * (1.0 + b.iter().map(|v| v.abs()).sum::<f64>());
                if x[i] <= 0.0 {
                    assert!(g >= -tol, "lower bound {i}: gradient {g}");
                } else if x[i] >= upper[i] {
                    assert!(g <= tol, "upper bound {i}: gradient {g}");
                } else {
                    assert!(g.abs() <= tol, "free {i}: gradient {g} at {x:?}");
                }
            }
        }
    }

    #[test]
    fn box_least_squares_respects_bounds_and_finds_the_interior() {
        // Exact data a = 0.3, b = 2: the interior solution.
        let rows: Vec<(f64, f64, f64, f64)> = (0..10)
            .map(|k| {
                let (d, s) = (0.5 + 0.05 * f64::from(k), 0.1 * f64::from(k % 3));
                (d, s, 0.3 * d + 2.0 * s, 1.0)
            })
            .collect();
        let (a, b, e, cost) = two_term_nnls(rows.iter().copied(), 10.0);
        assert!((a - 0.3).abs() < 1e-9 && (b - 2.0).abs() < 1e-9 && e > 0.0);
        assert!(cost < 1e-12, "exact data, cost {cost}");
        // The same data with b capped at 1: b sits on the bound, a compensates;
        // the reported cost is the sum of squares at that solution.
        let (a, b, _, cost) = two_term_nnls(rows.iter().copied(), 1.0);
        assert_eq!(b, 1.0);
        let direct: f64 = rows
            .iter()
            .map(|&(d, s, m, w)| w * (a * d + b * s - m).powi(2))
            .sum();
        assert!(
            (cost - direct).abs() < 1e-9 * direct.max(1.0),
            "{cost} vs {direct}"
        );
        // A lobe no observation sees: zero energy reported, b stays bounded.
        let (a, b, e, _) = two_term_nnls(rows.iter().map(|&(d, _, m, w)| (d, 1e-30, m, w)), 25.0);
        assert!(e < 1e-9 && b <= 25.0 && (0.0..=1.0).contains(&a));
    }

    /// Observations of a tilted, anisotropic pixel over a hemisphere of lights
    /// and views, some below the horizon, with a little model mismatch so the
    /// Cauchy loss is away from its quadratic core.
    fn synthetic_pixel(mismatch: f32) -> (Vec<GreyObs>, Lobe) {
        let lobe = Lobe {
            a_d: 0.3,
            a_s: 2.0,
            f0: 0.08,
            sigma_x: 0.12,
            sigma_y: 0.3,
            alpha: 0.4,
            normal: Vec3::new(0.1, -0.05, 1.0).normalize(),
        };
        let frame = LocalFrame::new(
            Vec3::new(1.0, 0.0, 0.05).normalize(),
            lobe.normal,
            lobe.alpha,
        );
        let dir = |t: f32, p: f32| Vec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos());
        let mut obs = Vec::new();
        for i in 0..12 {
            for j in 0..6 {
                let l = dir(0.1 + 0.13 * i as f32, 0.7 * i as f32);
                let v = dir(0.05 + 0.2 * j as f32, 3.0 + 1.1 * j as f32);
                let norm = 1.0 / l.z.max(0.1);
                let (d, s) = basis(&lobe, &frame, l, v, norm);
                let value = (lobe.a_d * d + lobe.a_s * s) * (1.0 + mismatch * ((i * j) % 5) as f32);
                obs.push(GreyObs {
                    l,
                    v,
                    weights: [0.2, 0.7, 0.1],
                    value,
                    weight: 0.5 + 0.1 * (j as f32),
                    count: 1.0,
                    norm,
                });
            }
        }
        (obs, lobe)
    }

    /// The lobe search moves a start with the right normal and F0 but widths
    /// off by factors 1.8 and 1.26 and the angle by 0.25 rad most of the way to
    /// the truth (measured: ln sigma error 0.41 -> 0.105, angle error 0.25 ->
    /// 0.03; coordinate searches zigzag along the size-aspect valley), and
    /// does not move a start that is right.
    #[test]
    fn lobe_search_recovers_size_aspect_and_angle() {
        let (obs, truth) = synthetic_pixel(0.0);
        let tangent = Vec3::new(1.0, 0.0, 0.05).normalize();
        let ln_err = |l: &Lobe| {
            let l = canonical(*l);
            0.5 * ((l.sigma_x / truth.sigma_x).ln().abs() + (l.sigma_y / truth.sigma_y).ln().abs())
        };
        let start = Lobe {
            sigma_x: truth.sigma_x * 1.8,
            sigma_y: truth.sigma_y * 0.7 * 1.8,
            alpha: truth.alpha + 0.25,
            a_d: 0.5,
            a_s: 1.0,
            ..truth
        };
        let (cost, found) = lobe_search(&obs, tangent, &start);
        let start_cost = grey_cost(&start, tangent, &obs);
        println!(
            "ln sigma error {:.3} -> {:.3}, alpha {:.3} -> {:.3} (truth {:.3}), cost {start_cost:.1} -> {cost:.3}",
            ln_err(&start),
            ln_err(&found),
            start.alpha,
            found.alpha,
            truth.alpha
        );
        assert!(ln_err(&found) < 0.3 * ln_err(&start), "{found:?}");
        assert!(
            crate::metrics::angle_diff_mod_pi(found.alpha, truth.alpha) < 0.05,
            "{found:?}"
        );
        assert!((found.a_d - truth.a_d).abs() < 0.01, "{found:?}");
        assert!(cost < 1e-2 * start_cost);
        // The reported cost is the lobe's cost.
        let direct = grey_cost(&found, tangent, &obs);
        assert!(
            (cost - direct).abs() < 1e-3 * direct.max(1.0),
            "{cost} vs {direct}"
        );
        let (_, same) = lobe_search(&obs, tangent, &truth);
        assert!(ln_err(&same) < 0.01, "{same:?}");
    }

    /// A poor start for `lobe`'s data: isotropic, flat, the wrong a_s.
    fn rough_start(lobe: &Lobe) -> Lobe {
        Lobe {
            sigma_x: 0.2,
            sigma_y: 0.2,
            alpha: 0.0,
            a_s: 1.0,
            normal: Vec3::Z,
            ..*lobe
        }
    }

    #[test]
    fn exact_jacobian_matches_central_differences() {
        let (obs, lobe) = synthetic_pixel(0.05);
        // The observations' residuals and the isotropy prior's.
        let m = obs.len() + 1;
        // Away from the data's own parameters, and at the start of the fit test.
        let starts = [
            Lobe {
                sigma_x: 0.15,
                sigma_y: 0.25,
                alpha: 0.3,
                f0: 0.1,
                ..lobe
            },
            rough_start(&lobe),
            // Narrow: most observations lie beyond the lobe's cutoff, where the
            // pass skips the lobe's gradient.
            Lobe {
                sigma_x: 0.06,
                sigma_y: 0.12,
                ..lobe
            },
        ];
        let tangent = Vec3::new(1.0, 0.0, 0.05).normalize();
        for start in starts {
            let p = to_params(&start);
            let jac = |fd: bool| {
                let mut problem = GreyProblem::new(&obs, tangent, 3.0, 1.0, fd);
                let mut r = vec![0.0; m];
                let mut scratch = r.clone();
                let mut jac = vec![0.0; m * 8];
                problem.residuals(&p, &mut r);
                let calls = problem.jacobian(&p, 8, &r, &mut jac, &mut scratch);
                (jac, calls)
            };
            let ((exact, exact_calls), (_, fd_calls)) = (jac(false), jac(true));
            assert_eq!((exact_calls, fd_calls), (1, 8));
            // Central differences (second-order accurate, unlike the solver's
            // forward ones) of the single-precision model carry noise of about
            // 1e-4 of the Jacobian's largest entries (visible where a column is
            // truly zero, e.g. alpha's of an isotropic lobe).
            let mut problem = GreyProblem::new(&obs, tangent, 3.0, 1.0, true);
            let mut fd = vec![0.0; m * 8];
            let (mut plus, mut minus) = (vec![0.0; m], vec![0.0; m]);
            for j in 0..8 {
                // Small: a grazing light (n . l = 0.007) makes the residual
                // strongly curved in the normal (h = 1e-3 is off by 5 % there).
                let h = 2e-4;
                let (mut pp, mut pm) = (p, p);
                pp[j] += h;
                pm[j] -= h;
                problem.residuals(&pp, &mut plus);
                problem.residuals(&pm, &mut minus);
                for i in 0..m {
                    fd[i * 8 + j] = (plus[i] - minus[i]) / (2.0 * h);
                }
            }
            let overall = fd.iter().map(|x| x.abs()).fold(0.0, f64::max);
            for j in 0..8 {
                let col = |m: &[f64]| m.iter().skip(j).step_by(8).copied().collect::<Vec<_>>();
                let (e, f) = (col(&exact), col(&fd));
                let scale = f.iter().map(|x| x.abs()).fold(0.0, f64::max);
                assert!(
                    scale > 1e-2 * overall || start.sigma_x == start.sigma_y,
                    "column {j} is all zero"
                );
                let worst = e
                    .iter()
                    .zip(&f)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    worst <= 2e-2 * scale + 1e-3 * overall,
                    "column {j} at {start:?}: exact and central differences differ by {worst} \
                     (scale {scale})"
                );
            }
        }
    }

    /// The fused pass returns the residuals of `residuals` and the normal
    /// equations of the Jacobian of `jacobian`.
    #[test]
    fn fused_pass_matches_residuals_and_jacobian() {
        let (obs, lobe) = synthetic_pixel(0.05);
        // The observations' residuals and the isotropy prior's.
        let m = obs.len() + 1;
        let tangent = Vec3::new(1.0, 0.0, 0.05).normalize();
        let mut problem = GreyProblem::new(&obs, tangent, 3.0, 1.0, false);
        let p = to_params(&rough_start(&lobe));
        let n = GREY_PARAMS;
        let mut r = vec![0.0; m];
        problem.residuals(&p, &mut r);
        let mut jac = vec![0.0; m * n];
        let mut scratch = vec![0.0; m];
        problem.jacobian(&p, n, &r, &mut jac, &mut scratch);
        let mut fused_r = vec![0.0; m];
        let mut jtj = [[0.0; MAX_PARAMS]; MAX_PARAMS];
        let mut jtr = [0.0; MAX_PARAMS];
        assert!(problem.residuals_and_normal_equations(&p, n, &mut fused_r, &mut jtj, &mut jtr));
        for (a, b) in r.iter().zip(&fused_r) {
            assert!((a - b).abs() <= 1e-5 * a.abs().max(1.0), "{a} vs {b}");
        }
        for a in 0..n {
            let g: f64 = jac
                .chunks_exact(n)
                .zip(&r)
                .map(|(row, ri)| row[a] * ri)
                .sum();
            assert!(
                (g - jtr[a]).abs() <= 1e-5 * g.abs().max(1.0),
                "J^T r {a}: {g} vs {}",
                jtr[a]
            );
            for b in 0..n {
                let m: f64 = jac.chunks_exact(n).map(|row| row[a] * row[b]).sum();
                assert!(
                    (m - jtj[a][b]).abs() <= 1e-5 * m.abs().max(1.0),
                    "J^T J {a} {b}: {m} vs {}",
                    jtj[a][b]
                );
            }
        }
        // The forward-difference mode does not offer the fused pass.
        problem.finite_differences = true;
        assert!(!problem.residuals_and_normal_equations(&p, n, &mut fused_r, &mut jtj, &mut jtr));
    }

    /// An observation that stands for `count` of them (a subset's) weighs in
    /// the robust cost and the normal equations exactly as that many copies.
    #[test]
    fn a_counted_observation_equals_its_copies() {
        let (obs, lobe) = synthetic_pixel(0.05);
        let tangent = Vec3::new(1.0, 0.0, 0.05).normalize();
        // Every third observation tripled, against three copies of it.
        let mut counted = Vec::new();
        let mut copies = Vec::new();
        for (i, o) in obs.iter().enumerate() {
            if i % 3 == 0 {
                counted.push(GreyObs {
                    weight: o.weight * 3.0,
                    count: 3.0,
                    ..*o
                });
                copies.extend([*o; 3]);
            } else {
                counted.push(*o);
                copies.push(*o);
            }
        }
        let p = to_params(&rough_start(&lobe));
        let normal_equations = |obs: &[GreyObs]| {
            let mut problem = GreyProblem::new(obs, tangent, 3.0, 1.0, false);
            let mut r = vec![0.0; obs.len() + 1];
            let mut jtj = [[0.0; MAX_PARAMS]; MAX_PARAMS];
            let mut jtr = [0.0; MAX_PARAMS];
            assert!(problem.residuals_and_normal_equations(
                &p,
                GREY_PARAMS,
                &mut r,
                &mut jtj,
                &mut jtr
            ));
            let mut plain = vec![0.0; obs.len() + 1];
            problem.residuals(&p, &mut plain);
            let cost: f64 = plain.iter().map(|x| x * x).sum();
            (cost, jtj, jtr)
        };
        let (c1, a1, g1) = normal_equations(&counted);
        let (c2, a2, g2) = normal_equations(&copies);
        assert!((c1 - c2).abs() <= 1e-7 * c2, "{c1} vs {c2}");
        for j in 0..GREY_PARAMS {
            assert!((g1[j] - g2[j]).abs() <= 1e-7 * g2[j].abs().max(1.0));
            for k in 0..GREY_PARAMS {
                assert!(
                    (a1[j][k] - a2[j][k]).abs() <= 1e-6 * a2[j][k].abs().max(1.0),
                    "J^T J {j} {k}: {} vs {}",
                    a1[j][k],
                    a2[j][k]
                );
            }
        }
        // The weighted sums see the same (`weight` already holds the count).
        let (w1, w2) = (
            grey_cost(&lobe, tangent, &counted),
            grey_cost(&lobe, tangent, &copies),
        );
        assert!((w1 - w2).abs() <= 1e-6 * w2.max(1.0), "{w1} vs {w2}");
    }

    #[test]
    fn exact_and_finite_difference_fits_agree() {
        // Data the model explains exactly: both solvers must find the lobe.
        let (obs, lobe) = synthetic_pixel(0.0);
        let start = rough_start(&lobe);
        let px = PixelObs {
            tangent: Vec3::new(1.0, 0.0, 0.05).normalize(),
            grey: obs,
            colour: Vec::new(),
            height_mm: 0.0,
        };
        let fit = |fd: bool, isotropy: f64| {
            let settings = ReferenceSettings {
                finite_differences: fd,
                max_iterations: 200,
                // Exact data: no prior, so that the data's own minimum is found.
                isotropy,
                ..ReferenceSettings::default()
            };
            lm_fit(
                &start,
                &px.grey,
                px.tangent,
                &settings,
                settings.isotropy,
                &mut LmWorkspace::default(),
            )
        };
        let ((a, ra), (b, rb)) = (fit(false, 0.0), fit(true, 0.0));
        for (fit, rep) in [(canonical(a), ra), (canonical(b), rb)] {
            assert!(rep.cost < 1e-3 * rep.initial_cost, "{rep:?}");
            assert!(
                (fit.sigma_x - lobe.sigma_x).abs() < 2e-3
                    && (fit.sigma_y - lobe.sigma_y).abs() < 2e-3
                    && (fit.alpha - lobe.alpha).abs() < 1e-2
                    && (fit.normal.dot(lobe.normal) - 1.0).abs() < 1e-5,
                "{fit:?} vs {lobe:?}"
            );
        }
        assert!(ra.residual_calls < rb.residual_calls, "{ra:?} vs {rb:?}");
        // The default isotropy prior moves a lobe that the images see (0.12 x
        // 0.3 here) by little.
        let (c, _) = fit(false, ReferenceSettings::default().isotropy);
        let c = canonical(c);
        let moved =
            ((c.sigma_x / lobe.sigma_x).ln().abs()).max((c.sigma_y / lobe.sigma_y).ln().abs());
        println!("isotropy prior: {c:?} vs {lobe:?}, ln sigma moved {moved:.4}");
        assert!(moved < 0.02, "{c:?} vs {lobe:?}");
    }
}
