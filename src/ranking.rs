//! Automatic failure ranking: where, per material and per region, the learned
//! fit departs from the reference (re-rendered under the measured geometry, and
//! in its parameters), or both fits miss the measurement.
//!
//! Per pixel, over every `stride`-th valid observation: the departure
//! `|learned - reference|` and the miss `min(|meas - reference|, |meas -
//! learned|)`, each a mean normalised by docs/metrics.md#mad-and-rmse's N (the reference's largest
//! diffuse albedo), so they read like Figure 2's MAD. A region's score is its
//! mean departure plus its mean miss; a material's score is that of its worst
//! region. Parameter differences (ln sigma, normal angle, a_d) are reported per
//! region beside it, to say *why*.
//!
//! Where the truth is known ([`rank_material_over`] with a ground truth), the
//! miss is relative to the noise floor: per pixel the mean `|meas - truth|`
//! (what noise, shadows and clipping leave, docs/metrics.md#held-out-split) is
//! taken off it (never below 0), so fits that miss the measurements only by
//! the measurements' own error score their departure alone.

use crate::io::images::{MeasuredImage, observations};
use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::metrics::angle_diff_mod_pi;
use crate::model::SvbrdfMaps;
use rayon::prelude::*;

/// One region of a material.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// Grid cell (column, row).
    pub cell: (usize, usize),
    /// Pixel rectangle: x0, y0, x1, y1 (exclusive).
    pub rect: (usize, usize, usize, usize),
    /// Mean normalised |learned - reference| over observations.
    pub departure: f64,
    /// Mean normalised min(|meas - ref|, |meas - learned|).
    pub miss: f64,
    /// Mean |ln sigma_x| + |ln sigma_y| difference between the fits.
    pub log_sigma: f64,
    /// Mean normal angle between the fits, degrees.
    pub normal_deg: f64,
    /// Mean max-channel a_d difference.
    pub diffuse: f64,
    /// Mean alpha difference modulo pi, degrees.
    pub alpha_deg: f64,
    /// departure + miss (the miss less the noise floor where it is known).
    pub score: f64,
    /// Mean normalised |meas - truth| where the truth is known: the noise
    /// floor taken off the score.
    pub noise_floor: Option<f64>,
    /// Where the reference carries an uncertainty (docs/fitting.md#uncertainty):
    /// the fraction of the region's pixels where the fits' normals and lobe
    /// widths agree within [`WITHIN`] combined standard deviations. A region
    /// mostly within them is no failure of OURS, however far the renderings
    /// depart.
    pub within_error: Option<f64>,
    /// The fraction of its pixels where the reference itself is unsure
    /// ([`REF_UNSURE_NORMAL_DEG`], [`REF_UNSURE_LN_SIGMA`]).
    pub ref_unsure: Option<f64>,
}

/// Combined standard deviations within which two fits agree.
pub const WITHIN: f32 = 2.0;
/// A reference normal less sure than this (degrees, sd) is unsure.
pub const REF_UNSURE_NORMAL_DEG: f32 = 5.0;
/// A reference lobe width less sure than this (sd of ln sigma) is unsure.
pub const REF_UNSURE_LN_SIGMA: f32 = 0.5;

impl Region {
    /// Most of it within the fits' error bars: not an OURS failure.
    #[must_use]
    pub fn explained_by_error(&self) -> bool {
        self.within_error.is_some_and(|f| f >= 0.5)
    }

    /// Most of it where the reference is unsure: its own category.
    #[must_use]
    pub fn ref_unsure(&self) -> bool {
        self.ref_unsure.is_some_and(|f| f >= 0.5)
    }
}

/// Whether the fits' diffuse albedos agree within [`WITHIN`] combined
/// standard deviations in every channel, where the reference's colour solve
/// has error bars ([`SvbrdfMaps::colour_uncertainty`]; true where it has
/// none: nothing to say). Without this, an OURS with the right normal and
/// lobe but half the albedo would count as within its error bars.
fn albedos_within(a: &SvbrdfMaps, b: &SvbrdfMaps, i: usize) -> bool {
    let Some(ca) = a.colour_uncertainty.as_ref().map(|u| u[i]) else {
        return true;
    };
    let cb = b.colour_uncertainty.as_ref().map(|u| u[i]);
    (0..3).all(|c| {
        let comb = (ca[c] * ca[c] + cb.map_or(0.0, |s| s[c] * s[c]))
            .sqrt()
            .max(1e-6);
        (a.diffuse[i][c] - b.diffuse[i][c]).abs() <= WITHIN * comb
    })
}

/// Per pixel: whether the fits agree within their error bars, and whether the
/// reference is unsure there (`None` where the reference has no uncertainty).
fn error_bars(a: &SvbrdfMaps, b: &SvbrdfMaps, i: usize) -> Option<(bool, bool)> {
    let sa = a.uncertainty.as_ref()?[i];
    let sb = b.uncertainty.as_ref().map(|u| u[i]);
    let comb = |x: f32, y: Option<f32>| (x * x + y.map_or(0.0, |y| y * y)).sqrt().max(1e-6);
    let (na, nb) = (a.normal[i], b.normal[i]);
    let dot = (na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2]).clamp(-1.0, 1.0);
    let within = dot.acos().to_degrees() <= WITHIN * comb(sa.normal_deg, sb.map(|s| s.normal_deg))
        && (a.sigma[i][0].ln() - b.sigma[i][0].ln()).abs()
            <= WITHIN * comb(sa.ln_sigma_x, sb.map(|s| s.ln_sigma_x))
        && (a.sigma[i][1].ln() - b.sigma[i][1].ln()).abs()
            <= WITHIN * comb(sa.ln_sigma_y, sb.map(|s| s.ln_sigma_y))
        && albedos_within(a, b, i);
    let unsure = sa.normal_deg > REF_UNSURE_NORMAL_DEG
        || sa.ln_sigma_x.max(sa.ln_sigma_y) > REF_UNSURE_LN_SIGMA;
    Some((within, unsure))
}

/// A material's ranking.
#[derive(Clone, Debug, PartialEq)]
pub struct Ranking {
    /// Regions, worst first.
    pub regions: Vec<Region>,
    /// Per pixel departure + miss (row-major), for the heat map; -1 where a
    /// fit is invalid or nothing was observed.
    pub heat: Vec<f32>,
    /// Width and height.
    pub size: (usize, usize),
}

impl Ranking {
    /// The worst region's score (0 for none), over the regions that may be
    /// failures of OURS: a region within the fits' error bars, or where the
    /// reference itself is unsure, is not one.
    #[must_use]
    pub fn score(&self) -> f64 {
        self.regions
            .iter()
            .find(|r| !r.explained_by_error() && !r.ref_unsure())
            .map_or(0.0, |r| r.score)
    }

    /// How many regions are "REF unsure".
    #[must_use]
    pub fn ref_unsure_regions(&self) -> usize {
        self.regions.iter().filter(|r| r.ref_unsure()).count()
    }
}

/// A pixel's score: departure plus miss, the miss (how far both fits are
/// from the measurement, which holds the noise) less the noise floor `f`
/// where it is known (never below 0). The departure of OURS from REF is a
/// difference of fits, not of measurements, and is kept whole.
fn relative(departure: f64, miss: f64, floor: Option<f64>) -> f64 {
    match floor {
        Some(f) => departure + (miss - f).max(0.0),
        None => departure + miss,
    }
}

/// Ranks one material's regions (a `grid` x `grid` partition) by how far the
/// learned fit departs from the reference or both miss the measurement, over
/// every `stride`-th point-lit observation.
#[must_use]
pub fn rank_material(
    material: &Material,
    reference: &SvbrdfMaps,
    learned: &SvbrdfMaps,
    grid: usize,
    stride: usize,
) -> Ranking {
    rank_with(material, reference, learned, Floor::None, grid, stride)
}

/// The share of pixels whose reference-fit residual sets the noise floor
/// estimated without a truth ([`rank_material_over`]): the best fifth.
pub const ESTIMATE_QUANTILE: f64 = 0.2;

/// [`rank_material`], relative to the noise floor: that of `truth` where it
/// is given (a simulated set's ground truth, of the material's size), else
/// one estimated from the measurement itself: the mean `|meas - REF|` of the
/// reference fit's best pixels (the [`ESTIMATE_QUANTILE`] of its per-pixel
/// residuals), which a fit of the right model reaches only by the noise. It
/// is taken off every pixel's miss; being the best pixels' residual it
/// underestimates the floor where noise is larger, so it hides no failure.
#[must_use]
pub fn rank_material_over(
    material: &Material,
    reference: &SvbrdfMaps,
    learned: &SvbrdfMaps,
    truth: Option<&SvbrdfMaps>,
    grid: usize,
    stride: usize,
) -> Ranking {
    let floor = truth.map_or(Floor::Estimated, Floor::Truth);
    rank_with(material, reference, learned, floor, grid, stride)
}

/// A pixel's means over the observations: departure, miss, the truth's
/// floor, and the reference fit's own miss (`None` where not compared).
type PixelMeans = Option<(f64, f64, Option<f64>, f64)>;

/// Where a ranking's noise floor comes from.
#[derive(Clone, Copy)]
enum Floor<'a> {
    /// No floor: the raw miss.
    None,
    /// The truth's per-pixel `|meas - truth|`.
    Truth(&'a SvbrdfMaps),
    /// Estimated from the reference fit's best pixels.
    Estimated,
}

/// The per-pixel floor estimated from the reference fit's residuals
/// (`ref_miss`, per pixel where valid): their [`ESTIMATE_QUANTILE`].
fn estimated_floor(ref_miss: &[Option<f64>]) -> Option<f64> {
    let mut v: Vec<f64> = ref_miss.iter().flatten().copied().collect();
    if v.is_empty() {
        return None;
    }
    let k = ((v.len() - 1) as f64 * ESTIMATE_QUANTILE).round() as usize;
    Some(*v.select_nth_unstable_by(k, f64::total_cmp).1)
}

fn rank_with(
    material: &Material,
    reference: &SvbrdfMaps,
    learned: &SvbrdfMaps,
    floor_from: Floor<'_>,
    grid: usize,
    stride: usize,
) -> Ranking {
    let truth = match floor_from {
        Floor::Truth(t) => Some(t),
        _ => None,
    }
    .filter(|t| (t.width, t.height) == (material.width, material.height));
    let (w, h) = (material.width, material.height);
    let grid = grid.max(1);
    let obs: Vec<_> = observations(material)
        .into_iter()
        .step_by(stride.max(1))
        .collect();
    let n = f64::from(reference.max_diffuse()).max(1e-6);
    // Per pixel: (departure, miss, floor, REF's own miss) means, or None.
    let measured: Vec<PixelMeans> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            if !reference.is_valid(i) || !learned.is_valid(i) {
                return None;
            }
            let (col, row) = (i % w, i / w);
            let (sr, sl) = (reference.surface(i), learned.surface(i));
            let st = truth.filter(|t| t.is_valid(i)).map(|t| t.surface(i));
            let p = material.xyz_mm[i];
            let (mut dep, mut miss, mut floor, mut count) = (0.0f64, 0.0f64, 0.0f64, 0usize);
            let mut ref_miss = 0.0f64;
            for MeasuredImage {
                stack,
                index: k,
                geometry: o,
                ..
            } in &obs
            {
                let m = stack.of(material).get(*k, col, row);
                if !is_valid(m) {
                    continue;
                }
                let m = f64::from(m.to_f32());
                let r = f64::from(o.predict(&sr, p));
                let l = f64::from(o.predict(&sl, p));
                dep += (l - r).abs();
                miss += (m - r).abs().min((m - l).abs());
                ref_miss += (m - r).abs();
                if let Some(st) = &st {
                    floor += (m - f64::from(o.predict(st, p))).abs();
                }
                count += 1;
            }
            let k = 1.0 / count as f64 / n;
            (count > 0).then(|| (dep * k, miss * k, st.map(|_| floor * k), ref_miss * k))
        })
        .collect();
    let estimate = match floor_from {
        Floor::Estimated => {
            estimated_floor(&measured.iter().map(|p| p.map(|q| q.3)).collect::<Vec<_>>())
        }
        _ => None,
    };
    let per_pixel: Vec<Option<(f64, f64, Option<f64>)>> = measured
        .iter()
        .map(|p| p.map(|(d, m, f, _)| (d, m, f.or(estimate))))
        .collect();
    let heat = per_pixel
        .iter()
        .map(|p| p.map_or(-1.0, |(d, m, f)| relative(d, m, f) as f32))
        .collect();
    let mut regions = Vec::with_capacity(grid * grid);
    for gy in 0..grid {
        for gx in 0..grid {
            let (x0, x1) = (gx * w / grid, (gx + 1) * w / grid);
            let (y0, y1) = (gy * h / grid, (gy + 1) * h / grid);
            let mut sums = [0.0f64; 6];
            let (mut score, mut floor, mut floored) = (0.0f64, 0.0f64, 0usize);
            let mut count = 0usize;
            let (mut within, mut unsure, mut bars) = (0usize, 0usize, 0usize);
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = y * w + x;
                    let Some((d, m, f)) = per_pixel[i] else {
                        continue;
                    };
                    score += relative(d, m, f);
                    if let Some(f) = f {
                        floor += f;
                        floored += 1;
                    }
                    let (a, b) = (reference, learned);
                    if let Some((w_in, u)) = error_bars(a, b, i) {
                        bars += 1;
                        within += usize::from(w_in);
                        unsure += usize::from(u);
                    }
                    let ls = (a.sigma[i][0].ln() - b.sigma[i][0].ln()).abs()
                        + (a.sigma[i][1].ln() - b.sigma[i][1].ln()).abs();
                    let (na, nb) = (a.normal[i], b.normal[i]);
                    let dot = (na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2]).clamp(-1.0, 1.0);
                    let ad = (0..3)
                        .map(|c| (a.diffuse[i][c] - b.diffuse[i][c]).abs())
                        .fold(0.0f32, f32::max);
                    let al = angle_diff_mod_pi(a.alpha[i], b.alpha[i]).to_degrees();
                    for (s, v) in sums.iter_mut().zip([
                        d,
                        m,
                        f64::from(ls),
                        f64::from(dot.acos().to_degrees()),
                        f64::from(ad),
                        f64::from(al),
                    ]) {
                        *s += v;
                    }
                    count += 1;
                }
            }
            if count == 0 {
                continue;
            }
            let k = 1.0 / count as f64;
            regions.push(Region {
                cell: (gx, gy),
                rect: (x0, y0, x1, y1),
                departure: sums[0] * k,
                miss: sums[1] * k,
                log_sigma: sums[2] * k,
                normal_deg: sums[3] * k,
                diffuse: sums[4] * k,
                alpha_deg: sums[5] * k,
                score: score * k,
                noise_floor: (floored > 0).then(|| floor / floored as f64),
                within_error: (bars > 0).then(|| within as f64 / bars as f64),
                ref_unsure: (bars > 0).then(|| unsure as f64 / bars as f64),
            });
        }
    }
    regions.sort_by(|a, b| b.score.total_cmp(&a.score));
    Ranking {
        regions,
        heat,
        size: (w, h),
    }
}
