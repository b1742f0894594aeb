//! The reference fit (docs/fitting.md#reference-fit): per-pixel weighted, robust nonlinear least squares
//! of the model of docs/model.md to all valid point-lit observations, as vendor tools do.
//!
//! 1. Achromatic stage on the grey observations: grey a_d, grey a_s, F0, sigma_x,
//!    sigma_y, alpha and the normal, by Levenberg-Marquardt ([`super::lm`]), in a
//!    parameterisation that cannot leave docs/model.md#parameter-maps's ranges: a_d clamped to [0, 1],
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
//! docs/model.md#measurement-model and `s = 0.01 m + 0.002` the noise scale, passed through a Cauchy loss
//! (scale 3) so that remaining shadows and inter-reflections do not pull the lobe.
//!
//! Here: the settings, the lobe, the statistics and one pixel's fit
//! ([`fit_pixel`]); `init` the Lambertian start, `linear` the linear solves,
//! `search` the coarse and lobe searches, `grey` the grey stage's problem and
//! LM, `colour` the colour stage, `driver` the whole source.

use super::lm::{self, LmSettings, LmWorkspace, MAX_PARAMS, Problem};
use super::lobe::LobeQuadratic;
use super::observations::{GreyObs, ObservationSource, PixelObs};
use crate::model::frame::LocalFrame;
use crate::model::maps::ParamSigma;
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

mod colour;
mod cost;
mod driver;
mod grey;
mod init;
mod linear;
mod search;
pub mod uncertainty;

pub use colour::{colour_stage, colour_stage_with_sd};
pub use cost::{CLIP_TAKE_IN_SIGMAS, grey_cost, robust_grey_cost};
pub use driver::{FIT_TILE, FitProgress, TileResult, check_init, fit_source};
pub use grey::canonical;
pub use init::lambertian_init;
pub use search::{best_coarse_cost, lobe_search};
#[allow(clippy::wildcard_imports)]
use {grey::*, linear::*, search::*};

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
    /// Compute each pixel's error bars (docs/fitting.md#uncertainty); off
    /// only to measure their cost (`bench --fit`), which leaves every bar
    /// at its cap.
    #[serde(default = "default_adaptive")]
    pub uncertainty: bool,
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
            uncertainty: true,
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
    /// Learned fit: pixels whose network and Lambertian normals disagreed
    /// enough to compare them (see `lambertian_start`).
    #[serde(default)]
    pub restart_checks: u64,
    /// LM iterations, all starts.
    pub iterations: u64,
    /// Seconds in initialisation (all threads).
    pub init_seconds: f64,
    /// Seconds in LM.
    pub lm_seconds: f64,
    /// Seconds in the colour stage.
    pub colour_seconds: f64,
    /// Seconds computing the parameters' uncertainty (the sandwich
    /// covariance at the final point).
    #[serde(default)]
    pub uncertainty_seconds: f64,
    /// Seconds gathering the observations (values, directions, visibility).
    #[serde(default)]
    pub gather_seconds: f64,
    /// Learned fit: seconds in the lobe search (and choosing its subset).
    #[serde(default)]
    pub search_seconds: f64,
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
    /// Learned fit: pixels its polish left unexplained that got the
    /// reference fit's full search instead (and kept it where it explained
    /// them better).
    #[serde(default)]
    pub reference_fallback: u64,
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
        self.restart_checks += o.restart_checks;
        self.most_observations = self.most_observations.max(o.most_observations);
        self.iterations += o.iterations;
        self.init_seconds += o.init_seconds;
        self.lm_seconds += o.lm_seconds;
        self.colour_seconds += o.colour_seconds;
        self.uncertainty_seconds += o.uncertainty_seconds;
        self.gather_seconds += o.gather_seconds;
        self.search_seconds += o.search_seconds;
        self.first_start_won += o.first_start_won;
        self.lobe_start_won += o.lobe_start_won;
        self.lobe_start_first += o.lobe_start_first;
        self.isotropy_prior += o.isotropy_prior;
        self.cost_ratio_sum += o.cost_ratio_sum;
        self.lm_evaluations += o.lm_evaluations;
        self.reference_fallback += o.reference_fallback;
        self
    }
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
    /// How sure the grey stage is of each parameter ([`ParamSigma::CAP`]
    /// where it is not: invalid and constrained pixels).
    pub sigma: ParamSigma,
    /// How sure the colour solve is of each albedo (a_d R, G, B, a_s F0 R,
    /// G, B; 1 where it is not).
    pub colour_sigma: [f32; 6],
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
            one_sided(
                o,
                (f64::from(lobe.a_d * d + lobe.a_s * s) - f64::from(o.value))
                    / noise_scale(o.value),
            )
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
        sigma: ParamSigma::CAP,
        colour_sigma: [1.0; 6],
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
            sigma: ParamSigma::CAP,
            colour_sigma: [1.0; 6],
        };
    }
    let t0 = Instant::now();
    // The starts come from the measured values alone; the LM then takes the
    // clipped samples as lower bounds.
    let unclipped = px.unclipped_grey();
    let start_obs: &[GreyObs] = &unclipped;
    let mut starts: Vec<(f64, Lobe)> = if let Some(l) = init {
        vec![(grey_cost(l, px.tangent, &px.grey), *l)]
    } else {
        coarse_search(
            start_obs,
            px.tangent,
            lambertian_init(start_obs),
            settings.starts.max(1),
        )
    };

    let mut lobe_start = None;
    if init.is_none()
        && let Some(start) = lobe_estimate_start(start_obs, px.tangent, &starts[0].1)
    {
        let at = starts.partition_point(|(c, _)| *c <= start.0);
        starts.insert(at, start);
        lobe_start = Some(at);
        stats.lobe_start_first += u64::from(at == 0);
    }
    // The isotropy prior only where too few observations see the lobe to fix
    // its shape.
    let isotropy = if lobe_support(start_obs, px.tangent, &starts[0].1) < LOBE_PARAMS {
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
    let mut robust_scale = settings.robust_scale;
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
            robust_scale = wide.robust_scale;
        }
    }
    let lobe = canonical(lobe);
    let t_sigma = Instant::now();
    let sigma = if settings.uncertainty {
        uncertainty::grey_uncertainty(&lobe, &px.grey, px.tangent, robust_scale, isotropy)
    } else {
        ParamSigma::CAP
    };
    stats.uncertainty_seconds += t_sigma.elapsed().as_secs_f64();
    if winner == 0 {
        stats.first_start_won += 1;
    }
    if lobe_start == Some(winner) {
        stats.lobe_start_won += 1;
    }
    let init_cost = starts[0].0.max(1e-30);
    stats.cost_ratio_sum += grey_cost(&lobe, px.tangent, &px.grey) / init_cost;
    let t2 = Instant::now();
    let (diffuse, specular, colour_sigma) = if settings.uncertainty {
        let (d, s, mut sd) = colour::colour_stage_with_sd(&lobe, px);
        with_lobe_sigma(&mut sd, &sigma, &lobe, s);
        (d, s, sd)
    } else {
        let (d, s) = colour::colour_stage_without_sd(&lobe, px);
        (d, s, [1.0; 6])
    };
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
        sigma,
        colour_sigma,
    }
}

/// Adds to the colour solve's error bars of a_s F0 (`colour_sigma[3..]`,
/// which hold the lobe and F0 fixed) the grey stage's error bar of a_s F0
/// (`sigma.specular`: the lobe's and F0's with their correlation), each channel
/// in proportion to its albedo; capped at 1.
pub fn with_lobe_sigma(
    colour_sigma: &mut [f32; 6],
    sigma: &ParamSigma,
    lobe: &Lobe,
    specular: [f32; 3],
) {
    for c in 0..3 {
        let from_lobe = sigma.specular * specular[c] / lobe.a_s.max(1e-6);
        colour_sigma[3 + c] = colour_sigma[3 + c].hypot(from_lobe).min(1.0);
    }
}

/// The mean weighted squared residual of `lobe` over `px`'s grey
/// observations, in sensor-noise units (about 1 where it explains them to the
/// noise).
#[must_use]
pub fn mean_grey_cost(lobe: &Lobe, px: &PixelObs) -> f64 {
    let weight: f64 = px.grey.iter().map(|o| f64::from(o.weight)).sum();
    grey_cost(lobe, px.tangent, &px.grey) / weight.max(1e-12)
}

/// The robust costs ([`robust_grey_cost`]) of two fits of one pixel, at the
/// Cauchy scale the reference fit would give the one that explains the pixel
/// better ([`ReferenceSettings::adaptive_scale`]: its scale times the smaller
/// of the two fits' residual spreads, where above [`ADAPT_ABOVE`]). Where
/// the model explains most observations to the noise and a few not at all (a
/// cast shadow, light from a neighbouring thread), the scale stays narrow and
/// those few weigh little; where the model's error is spread over all of them
/// (a truth that is not Ward), the scale widens with it and the comparison
/// comes close to the squared cost's.
#[must_use]
pub fn robust_costs(lobes: [&Lobe; 2], px: &PixelObs, settings: &ReferenceSettings) -> [f64; 2] {
    let mut c = settings.robust_scale;
    if settings.adaptive_scale {
        let spread = lobes
            .map(|l| residual_spread(l, px.tangent, &px.grey))
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        if spread > ADAPT_ABOVE {
            c *= spread;
        }
    }
    lobes.map(|l| robust_grey_cost(l, px.tangent, &px.grey, c))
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

/// The uncertainty of a [`polish`]ed lobe (the same sandwich as the reference
/// fit's, [`uncertainty::grey_uncertainty`], with the polish's Cauchy scale and
/// isotropy prior), on the observations it was polished on: for a subset, the
/// subset's (wider) error bars, which is what the polish knows.
#[must_use]
pub fn polish_uncertainty(px: &PixelObs, lobe: &Lobe) -> ParamSigma {
    let settings = ReferenceSettings::default();
    if px.grey.len() < settings.min_observations {
        return ParamSigma::CAP;
    }
    let isotropy = if lobe_support(&px.grey, px.tangent, lobe) < LOBE_PARAMS {
        settings.isotropy
    } else {
        0.0
    };
    uncertainty::grey_uncertainty(lobe, &px.grey, px.tangent, settings.robust_scale, isotropy)
}

#[cfg(test)]
mod tests {
    use super::colour::box_least_squares;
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
                    clipped: false,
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

    /// A clipped sample (a lower bound) costs nothing where the prediction
    /// reaches its level and below it the plain squared error, not the Cauchy
    /// loss of a measurement (a bound is certain; a measurement far off may
    /// be a shadow), in the plain residuals, the exact Jacobian and the fused
    /// (AVX2) normal equations alike.
    #[test]
    fn a_clipped_sample_is_one_sided_in_every_pass() {
        let (mut obs, lobe) = synthetic_pixel(0.05);
        let plain = obs.clone();
        for (k, o) in obs.iter_mut().enumerate() {
            if k % 3 == 0 {
                // Levels both above and below what the start predicts.
                o.value *= if k % 2 == 0 { 0.5 } else { 1.5 };
                o.clipped = true;
            }
        }
        let unclipped: Vec<GreyObs> = obs
            .iter()
            .map(|o| GreyObs {
                clipped: false,
                ..*o
            })
            .collect();
        let tangent = Vec3::new(1.0, 0.0, 0.05).normalize();
        let p = to_params(&rough_start(&lobe));
        let (m, n) = (obs.len() + 1, GREY_PARAMS);
        let mut problem = GreyProblem::new(&obs, tangent, 3.0, 1.0, false);
        let mut two_sided = GreyProblem::new(&unclipped, tangent, 3.0, 1.0, false);
        // At a Cauchy scale of 1e9 the loss is the plain squared error.
        let mut squared = GreyProblem::new(&unclipped, tangent, 1e9, 1.0, false);
        let (mut r, mut r2, mut rq) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        problem.residuals(&p, &mut r);
        two_sided.residuals(&p, &mut r2);
        squared.residuals(&p, &mut rq);
        let mut scratch = vec![0.0; m];
        let (mut jac, mut jac2, mut jacq) = (vec![0.0; m * n], vec![0.0; m * n], vec![0.0; m * n]);
        problem.jacobian(&p, n, &r, &mut jac, &mut scratch);
        two_sided.jacobian(&p, n, &r2, &mut jac2, &mut scratch);
        squared.jacobian(&p, n, &rq, &mut jacq, &mut scratch);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        let (mut above, mut below, mut not_robust) = (0, 0, 0);
        for (i, o) in obs.iter().enumerate() {
            let rows = |j: &[f64]| j[i * n..(i + 1) * n].to_vec();
            let (row, row2, rowq) = (rows(&jac), rows(&jac2), rows(&jacq));
            if o.clipped && r2[i] > 0.0 {
                above += 1;
                assert!(
                    r[i] == 0.0 && row.iter().all(|&x| x == 0.0),
                    "observation {i}"
                );
            } else if o.clipped {
                below += 1;
                assert!(close(r[i], rq[i]), "observation {i}: {} vs {}", r[i], rq[i]);
                assert!(row.iter().zip(&rowq).all(|(a, b)| close(*a, *b)), "{i}");
                not_robust += usize::from(r[i].abs() > 1.5 * r2[i].abs());
            } else {
                assert!(r[i] == r2[i] && row == row2, "observation {i}");
            }
        }
        assert!(
            above > 0 && below > 0 && not_robust > 0,
            "{above} {below} {not_robust}"
        );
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
        }
        // The unclipped samples are what they were.
        assert!(
            plain
                .iter()
                .zip(&obs)
                .enumerate()
                .all(|(k, (a, b))| k % 3 == 0 || a == b)
        );
    }

    /// Two fits of a pixel whose brightest observations lie in a cast shadow
    /// (read as 0): the squared cost prefers the lobe fitted to every
    /// observation by least squares, which spreads the shadow's error over
    /// all of them; [`robust_costs`] prefers the truth, which explains the
    /// rest to the noise. A clipped sample below its level counts its plain
    /// squared error in it.
    #[test]
    fn the_robust_cost_prefers_the_fit_that_explains_all_but_a_shadow() {
        let (mut obs, truth) = synthetic_pixel(0.0);
        let tangent = Vec3::new(1.0, 0.0, 0.05).normalize();
        let mut by_value: Vec<usize> = (0..obs.len()).collect();
        by_value.sort_by(|&a, &b| obs[b].value.total_cmp(&obs[a].value));
        for &k in &by_value[..4] {
            obs[k].value = 0.0;
        }
        let squared = ReferenceSettings {
            robust_scale: 1e9,
            ..ReferenceSettings::default()
        };
        let (spread, _) = lm_fit(
            &truth,
            &obs,
            tangent,
            &squared,
            0.0,
            &mut LmWorkspace::default(),
        );
        assert!(grey_cost(&spread, tangent, &obs) < grey_cost(&truth, tangent, &obs));
        let px = PixelObs {
            grey: obs.clone(),
            colour: Vec::new(),
            tangent,
            height_mm: 0.0,
        };
        let [t, s] = robust_costs([&truth, &spread], &px, &ReferenceSettings::default());
        assert!(t < s, "truth {t} vs least squares {s}");
        // A clipped sample predicted at half its level: its squared error.
        let mut o = obs[by_value[10]];
        let frame = LocalFrame::new(tangent, truth.normal, truth.alpha);
        let (d, sp) = basis(&truth, &frame, o.l, o.v, o.norm);
        let predicted = truth.a_d * d + truth.a_s * sp;
        o.value = 2.0 * predicted;
        o.clipped = true;
        let e = f64::from(predicted - o.value) / noise_scale(o.value);
        let cost = robust_grey_cost(&truth, tangent, &[o], 3.0);
        assert!(
            (cost - f64::from(o.weight) * e * e).abs() < 1e-6 * cost,
            "{cost}"
        );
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
