//! A region's numbers as the window's region panel shows them
//! (docs/metrics.md#regions): per source (MEAS, each fit re-rendered, and the
//! error images |MEAS - fit|) under the current observation its statistics
//! and histogram, the pairs' MAD and RMSE there, and the pairs over every
//! observation.

use super::region::{Histogram, Rect, RegionStats, region_stats};
use crate::io::images::{MeasuredImage, Stack};
use crate::io::ubofab::Material;
use crate::model::SvbrdfMaps;

/// A pixel is in the specular peak of an observation where the angle between
/// the half vector and the reference fit's normal is below this (degrees).
pub const SPECULAR_PEAK_DEG: f32 = 10.0;

/// Bins of the region panel's histograms.
pub const HISTOGRAM_BINS: usize = 48;

/// One source over the region.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceStats {
    /// As the panels title it (MEAS, REF, |MEAS - REF|, ...).
    pub title: String,
    /// Its statistics.
    pub stats: RegionStats,
    /// Its values' histogram (values and errors each on their own shared range).
    pub histogram: Histogram,
    /// Whether it is an error image.
    pub error: bool,
}

/// The region under one observation.
#[derive(Clone, Debug, PartialEq)]
pub struct RegionObservation {
    /// The region.
    pub rect: Rect,
    /// MEAS, each fit, then each |MEAS - fit|.
    pub sources: Vec<SourceStats>,
    /// Per pair (MEAS vs each fit, and the first two fits against each other):
    /// its title, MAD and RMSE over the region's pixels both have, normalised
    /// by `normaliser`, and how many pixels.
    pub pairs: Vec<(String, f64, f64, usize)>,
    /// Valid pixels in the specular peak ([`SPECULAR_PEAK_DEG`] from the first
    /// fit's normal; `None` under a linear light source or without a fit).
    pub specular_peak: Option<usize>,
    /// Mean FLIP over the region per pair (title, mean; `None` where no
    /// pixel has both), filled by whoever knows the exposure shown (empty
    /// here).
    pub flip: Vec<(String, Option<f64>)>,
    /// Per pixel of the region (row-major within it): [`CLIPPED`],
    /// [`MASKED`] and [`PEAK`] bits, for the panels' overlays.
    pub flags: Vec<u8>,
}

/// A region pixel whose measurement clipped (a lower bound).
pub const CLIPPED: u8 = 1;
/// A region pixel without a measurement that did not clip.
pub const MASKED: u8 = 2;
/// A region pixel in the specular peak of the observation.
pub const PEAK: u8 = 4;

/// Which measurements of `image` clipped, as a row-major mask.
fn clipped_mask(material: &Material, image: &MeasuredImage) -> Option<Vec<bool>> {
    let record = match image.stack {
        Stack::Pan => &material.pan_clipped,
        Stack::Poly => &material.poly_clipped,
        Stack::Lls => return None,
    };
    if record.count() == 0 {
        return None;
    }
    let w = material.width;
    Some(
        (0..w * material.height)
            .map(|i| record.level(image.index, i % w, i / w).is_some())
            .collect(),
    )
}

/// The values of `image` re-rendered from `maps` over `rect` only (-1
/// elsewhere and where the fit has no value).
fn render_in(
    material: &Material,
    maps: &SvbrdfMaps,
    image: &MeasuredImage,
    rect: Rect,
) -> Vec<f32> {
    let w = material.width;
    let mut out = vec![-1.0f32; w * material.height];
    for i in rect.pixels(w) {
        if maps.is_valid(i) {
            out[i] = image.geometry.predict(&maps.surface(i), material.xyz_mm[i]);
        }
    }
    out
}

/// MAD, RMSE (normalised by `n`) and the count over `rect`'s pixels where both
/// images have a value.
fn pair_in(a: &[f32], b: &[f32], rect: Rect, width: usize, n: f64) -> (f64, f64, usize) {
    let (mut abs, mut sq, mut count) = (0.0, 0.0, 0usize);
    for i in rect.pixels(width) {
        if a[i] >= 0.0 && b[i] >= 0.0 && a[i].is_finite() && b[i].is_finite() {
            let d = f64::from(a[i]) - f64::from(b[i]);
            abs += d.abs();
            sq += d * d;
            count += 1;
        }
    }
    if count == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    (
        abs / count as f64 / n,
        (sq / count as f64).sqrt() / n,
        count,
    )
}

/// The region panel's numbers for `rect` (already on the image) under
/// `image`: `fits` are (title, maps) in panel order; `normaliser` as
/// docs/metrics.md#mad-and-rmse's N.
#[must_use]
pub fn region_observation(
    material: &Material,
    fits: &[(String, &SvbrdfMaps)],
    image: &MeasuredImage,
    rect: Rect,
    normaliser: f64,
) -> RegionObservation {
    let w = material.width;
    let n = w * material.height;
    let mut measured = vec![0.0f32; n];
    image.values_into(material, &mut measured);
    let clipped = clipped_mask(material, image);
    let rendered: Vec<Vec<f32>> = fits
        .iter()
        .map(|(_, m)| render_in(material, m, image, rect))
        .collect();
    let errors: Vec<Vec<f32>> = rendered
        .iter()
        .map(|r| {
            let mut e = vec![-1.0f32; n];
            for i in rect.pixels(w) {
                if measured[i] >= 0.0 && r[i] >= 0.0 {
                    e[i] = (measured[i] - r[i]).abs();
                }
            }
            e
        })
        .collect();
    let top = |imgs: &[&Vec<f32>]| {
        imgs.iter()
            .flat_map(|img| rect.pixels(w).map(|i| img[i]))
            .filter(|v| v.is_finite())
            .fold(0.0f32, f32::max)
            .max(1e-6)
    };
    let values: Vec<&Vec<f32>> = std::iter::once(&measured).chain(&rendered).collect();
    let value_top = f64::from(top(&values));
    let error_top = f64::from(top(&errors.iter().collect::<Vec<_>>()));
    let mut sources = Vec::new();
    let mut add = |title: String, img: &[f32], error: bool, clip: Option<&[bool]>| {
        let hi = if error { error_top } else { value_top };
        sources.push(SourceStats {
            title,
            stats: region_stats(&[img], w, rect, clip),
            histogram: Histogram::of(
                rect.pixels(w).map(|i| img[i]).filter(|v| *v >= 0.0),
                0.0,
                hi,
                HISTOGRAM_BINS,
            ),
            error,
        });
    };
    add("MEAS".into(), &measured, false, clipped.as_deref());
    for ((title, _), r) in fits.iter().zip(&rendered) {
        add(title.clone(), r, false, None);
    }
    for ((title, _), e) in fits.iter().zip(&errors) {
        add(format!("|MEAS - {title}|"), e, true, clipped.as_deref());
    }
    let mut pairs = Vec::new();
    for ((title, _), r) in fits.iter().zip(&rendered) {
        let (mad, rmse, count) = pair_in(&measured, r, rect, w, normaliser);
        pairs.push((format!("MEAS vs {title}"), mad, rmse, count));
    }
    if rendered.len() >= 2 {
        let (mad, rmse, count) = pair_in(&rendered[1], &rendered[0], rect, w, normaliser);
        pairs.push((format!("{} vs {}", fits[1].0, fits[0].0), mad, rmse, count));
    }
    let in_peak = |i: usize| match (fits.first(), image.geometry.bar) {
        (Some((_, maps)), None) if measured[i] >= 0.0 && maps.is_valid(i) => {
            let p = material.xyz_mm[i];
            let l = (image.geometry.led_mm - p).normalize();
            let v = (image.geometry.camera_mm - p).normalize();
            let h = (l + v).normalize();
            let cos = h.dot(maps.frame(i).n).clamp(-1.0, 1.0);
            cos.acos().to_degrees() < SPECULAR_PEAK_DEG
        }
        _ => false,
    };
    let flags: Vec<u8> = rect
        .pixels(w)
        .map(|i| {
            let clip = clipped.as_ref().is_some_and(|c| c[i]);
            let mut f = 0;
            if measured[i] < 0.0 {
                f |= if clip { CLIPPED } else { MASKED };
            }
            if in_peak(i) {
                f |= PEAK;
            }
            f
        })
        .collect();
    let specular_peak = (!fits.is_empty() && image.geometry.bar.is_none())
        .then(|| flags.iter().filter(|&&f| f & PEAK != 0).count());
    RegionObservation {
        rect,
        sources,
        pairs,
        specular_peak,
        flip: Vec::new(),
        flags,
    }
}

/// A pair's key (as `eval`'s report names it), MAD and RMSE.
pub type PairRow = (&'static str, f64, f64);

/// The pairs over every point-lit observation of the region's pixels
/// (docs/metrics.md#regions), as `eval --region` reports them: (pair key of
/// [`crate::eval`]'s report, MAD, RMSE), and the observations compared; `None`
/// when cancelled.
#[must_use]
pub fn region_all_observations(
    material: &Material,
    (reference, learned): (Option<&SvbrdfMaps>, Option<&SvbrdfMaps>),
    rect: Rect,
    normaliser: f64,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<(Vec<PairRow>, u64)> {
    let within = rect.mask(material.width, material.height);
    let split = super::compare_stacks_split(
        material,
        (reference, learned),
        [None, None],
        Some(&within),
        progress,
    )?;
    let s = split.all;
    let mut rows = Vec::new();
    for (key, sums) in [
        ("learned_reference", s.learned_reference),
        ("measured_reference", s.measured_reference),
        ("measured_learned", s.measured_learned),
    ] {
        if let Some(p) = sums.filter(|p| p.count > 0) {
            rows.push((key, p.mad(normaliser), p.rmse(normaliser)));
        }
    }
    Some((rows, s.observations))
}
