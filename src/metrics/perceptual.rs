//! Perceptual error maps between two renderings of a material: NVIDIA's FLIP
//! (through the `nv-flip` crate, the C++ reference implementation) on the
//! images as the window displays them, and CIEDE2000 colour differences
//! (through `palette`) on their linear colours. See
//! docs/metrics.md#perceptual-errors for the conventions (display, white point,
//! what counts as a valid pixel).

use crate::io::images::{MeasuredImage, Stack, observations};
use crate::io::ubofab::Material;
use crate::metrics::region::has_value;
use crate::model::SvbrdfMaps;
use crate::rerender::tonemap_srgb8;
use palette::color_difference::Ciede2000;
use palette::{IntoColor, Lab, LinSrgb};

/// The viewing condition FLIP assumes, in pixels per degree of visual angle:
/// FLIP's own default (a 0.7 m wide 3840-pixel monitor seen from 0.7 m).
pub const FLIP_PIXELS_PER_DEGREE: f32 = nv_flip::DEFAULT_PIXELS_PER_DEGREE;

/// Which perceptual error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Perceptual {
    /// NVIDIA FLIP (LDR) on the displayed sRGB images, 0 (same) to 1.
    Flip,
    /// CIEDE2000 between the linear colours, in Delta E units (1: just
    /// noticeable side by side).
    DeltaE2000,
}

impl Perceptual {
    /// Its name on the command line (`render --error`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Flip => "flip",
            Self::DeltaE2000 => "deltae2000",
        }
    }

    /// Parses a command-line name.
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Flip, Self::DeltaE2000]
            .into_iter()
            .find(|p| p.name() == s)
    }

    /// Its map between `reference` and `test` (see [`flip_map`],
    /// [`delta_e2000_map`]).
    ///
    /// # Errors
    /// Images whose sizes disagree.
    pub fn map(self, images: &ImagePair<'_>, exposure_stops: f32) -> Result<Vec<f32>, SizeError> {
        match self {
            Self::Flip => flip_map(images, exposure_stops),
            Self::DeltaE2000 => delta_e2000_map(images, exposure_stops),
        }
    }
}

/// Two linear RGB renderings of the same `width` x `height` pixels (row-major)
/// and which pixels both have (`valid`: measured, unmasked).
#[derive(Clone, Copy, Debug)]
pub struct ImagePair<'a> {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// The reference (the measurement, or the first fit).
    pub reference: &'a [[f32; 3]],
    /// The image judged against it.
    pub test: &'a [[f32; 3]],
    /// Pixels both images have.
    pub valid: &'a [bool],
}

/// The sizes of an [`ImagePair`] disagree.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "a {width} x {height} comparison needs {} pixels in each image; got {reference} (reference), {test} (test), {valid} (valid mask)",
    width * height
)]
pub struct SizeError {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixels in the reference.
    pub reference: usize,
    /// Pixels in the test image.
    pub test: usize,
    /// Entries in the mask.
    pub valid: usize,
}

impl ImagePair<'_> {
    fn check(&self) -> Result<usize, SizeError> {
        let n = self.width * self.height;
        if self.reference.len() == n && self.test.len() == n && self.valid.len() == n {
            Ok(n)
        } else {
            Err(SizeError {
                width: self.width,
                height: self.height,
                reference: self.reference.len(),
                test: self.test.len(),
                valid: self.valid.len(),
            })
        }
    }
}

/// The two 8-bit sRGB images (RGB, row-major) the window displays for the
/// pair at `exposure_stops` (negative values black), as FLIP sees them. A pixel
/// not `valid` shows the same colour in both: the test image's where it has a
/// value, else the reference's, else black; so FLIP finds no difference there
/// and no edge that neither image has (a black hole in both would be one).
#[must_use]
pub fn displayed_pair(images: &ImagePair<'_>, exposure_stops: f32) -> (Vec<u8>, Vec<u8>) {
    let shown = |p: &[f32; 3]| {
        tonemap_srgb8(
            p.map(|c| if c.is_finite() { c.max(0.0) } else { 0.0 }),
            exposure_stops,
        )
    };
    let n = images.reference.len();
    let (mut a, mut b) = (Vec::with_capacity(n * 3), Vec::with_capacity(n * 3));
    for ((r, t), &ok) in images.reference.iter().zip(images.test).zip(images.valid) {
        if ok {
            a.extend(shown(r));
            b.extend(shown(t));
        } else {
            let fill = if has_value(t) {
                shown(t)
            } else if has_value(r) {
                shown(r)
            } else {
                [0; 3]
            };
            a.extend(fill);
            b.extend(fill);
        }
    }
    (a, b)
}

/// FLIP (LDR, [`FLIP_PIXELS_PER_DEGREE`]) per pixel between the two images as
/// displayed at `exposure_stops`; NaN where a pixel is not valid. FLIP filters
/// over neighbourhoods: a valid pixel next to an invalid one sees there the
/// same colour in both images ([`displayed_pair`]).
///
/// # Errors
/// Images whose sizes disagree.
pub fn flip_map(images: &ImagePair<'_>, exposure_stops: f32) -> Result<Vec<f32>, SizeError> {
    let n = images.check()?;
    if n == 0 {
        return Ok(Vec::new());
    }
    let (w, h) = (images.width as u32, images.height as u32);
    let (shown_reference, shown_test) = displayed_pair(images, exposure_stops);
    let reference = nv_flip::FlipImageRgb8::with_data(w, h, &shown_reference);
    let test = nv_flip::FlipImageRgb8::with_data(w, h, &shown_test);
    let map = nv_flip::flip(reference, test, FLIP_PIXELS_PER_DEGREE).to_vec();
    Ok(map
        .into_iter()
        .zip(images.valid)
        .map(|(e, &ok)| if ok { e } else { f32::NAN })
        .collect())
}

/// CIELAB (D65 white, L* = 100 for a linear value of 1 in every channel) of a
/// linear sRGB colour scaled by `exposure_stops`; negative values count as 0.
#[must_use]
pub fn lab_of_linear(rgb: [f32; 3], exposure_stops: f32) -> [f64; 3] {
    let k = f64::from(exposure_stops).exp2();
    let [r, g, b] = rgb.map(|c| {
        if c.is_finite() {
            f64::from(c.max(0.0)) * k
        } else {
            0.0
        }
    });
    let lab: Lab<palette::white_point::D65, f64> = LinSrgb::new(r, g, b).into_color();
    [lab.l, lab.a, lab.b]
}

/// CIEDE2000 between two CIELAB colours (kL = kC = kH = 1).
#[must_use]
pub fn delta_e2000(a: [f64; 3], b: [f64; 3]) -> f64 {
    let a: Lab<palette::white_point::D65, f64> = Lab::new(a[0], a[1], a[2]);
    let b: Lab<palette::white_point::D65, f64> = Lab::new(b[0], b[1], b[2]);
    a.difference(b)
}

/// CIEDE2000 per pixel between the linear colours at `exposure_stops`
/// ([`lab_of_linear`]); NaN where a pixel is not valid.
///
/// # Errors
/// Images whose sizes disagree.
pub fn delta_e2000_map(images: &ImagePair<'_>, exposure_stops: f32) -> Result<Vec<f32>, SizeError> {
    images.check()?;
    Ok(images
        .reference
        .iter()
        .zip(images.test)
        .zip(images.valid)
        .map(|((&r, &t), &ok)| {
            if ok {
                delta_e2000(
                    lab_of_linear(r, exposure_stops),
                    lab_of_linear(t, exposure_stops),
                ) as f32
            } else {
                f32::NAN
            }
        })
        .collect())
}

/// The mean of a map's finite values (`None` where it has none).
#[must_use]
pub fn mean_finite(map: &[f32]) -> Option<f64> {
    let (sum, n) = map
        .iter()
        .filter(|v| v.is_finite())
        .fold((0.0, 0usize), |(s, n), &v| (s + f64::from(v), n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// At most FLIP_IMAGES displayed images per material enter `eval`'s mean
/// FLIP, evenly spaced in file order (FLIP costs about 40 times a MAD sum).
pub const FLIP_IMAGES: usize = 64;

/// The images a viewer sees of a material, in file order: each pan image alone
/// (grey) and each poly image's three channels together (RGB).
#[must_use]
pub fn displayed_images(material: &Material) -> Vec<Vec<MeasuredImage>> {
    let mut out: Vec<Vec<MeasuredImage>> = Vec::new();
    for im in observations(material) {
        match (im.stack, im.geometry.colour) {
            (Stack::Poly, Some(c)) if c > 0 => {
                if let Some(last) = out.last_mut() {
                    last.push(im);
                }
            }
            _ => out.push(vec![im]),
        }
    }
    out
}

/// At most `limit` of the indices `0..n`, evenly spaced, the first included.
#[must_use]
pub fn evenly_spaced(n: usize, limit: usize) -> Vec<usize> {
    if n <= limit {
        return (0..n).collect();
    }
    (0..limit).map(|k| k * n / limit).collect()
}

/// What one side of a comparison shows: the measurement, or a fit re-rendered.
#[derive(Clone, Copy)]
pub enum Source<'a> {
    /// The measured values.
    Measured,
    /// A fit re-rendered under the measured geometry.
    Fit(&'a SvbrdfMaps),
}

/// `source` under `image` (one grey or three colour channels) as RGB, with a
/// channel below 0 where a pixel has no value.
fn rgb_of(material: &Material, image: &[MeasuredImage], source: Source<'_>) -> Vec<[f32; 3]> {
    let n = material.width * material.height;
    let mut plane = vec![0.0f32; n];
    let mut out = vec![[0.0f32; 3]; n];
    for (c, im) in image.iter().enumerate() {
        match source {
            Source::Measured => im.values_into(material, &mut plane),
            Source::Fit(maps) => {
                crate::rerender::render_observation(
                    maps,
                    &material.xyz_mm,
                    &im.geometry,
                    &mut plane,
                );
            }
        }
        for (o, &v) in out.iter_mut().zip(&plane) {
            if image.len() == 1 {
                *o = [v; 3];
            } else {
                o[c] = v;
            }
        }
    }
    out
}

/// The perceptual map between two sources under observation `k` (an index
/// into [`observations`]) as the viewer sees it: a pan image grey, a poly
/// channel with its image's other two channels (RGB); `None` where `k` is
/// not a point-lit observation.
#[must_use]
pub fn observation_map(
    material: &Material,
    k: usize,
    (a, b): (Source<'_>, Source<'_>),
    kind: Perceptual,
    exposure_stops: f32,
) -> Option<Vec<f32>> {
    let obs = observations(material);
    let target = obs.get(k)?;
    let group = displayed_images(material)
        .into_iter()
        .find(|g| g.iter().any(|im| im == target))?;
    group_map(material, &group, (a, b), kind, exposure_stops, None)
}

/// The map between two sources under one displayed image (`group`: one grey
/// or three colour channels), over the pixels both have and `within` marks
/// where given (NaN elsewhere).
fn group_map(
    material: &Material,
    group: &[MeasuredImage],
    (a, b): (Source<'_>, Source<'_>),
    kind: Perceptual,
    exposure_stops: f32,
    within: Option<&[bool]>,
) -> Option<Vec<f32>> {
    let (ra, rb) = (rgb_of(material, group, a), rgb_of(material, group, b));
    let valid: Vec<bool> = ra
        .iter()
        .zip(&rb)
        .enumerate()
        .map(|(i, (x, y))| {
            has_value(x) && has_value(y) && within.is_none_or(|m| m.get(i) == Some(&true))
        })
        .collect();
    let pair = ImagePair {
        width: material.width,
        height: material.height,
        reference: &ra,
        test: &rb,
        valid: &valid,
    };
    kind.map(&pair, exposure_stops).ok()
}

/// FLIP's magma colour map at `t` in [0, 1] (the colours of its error maps).
#[must_use]
pub fn magma(t: f32) -> [u8; 3] {
    static LUT: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    let lut = LUT.get_or_init(|| nv_flip::magma_lut().to_vec());
    let k = ((if t.is_finite() { t } else { 0.0 }).clamp(0.0, 1.0) * 255.0).round() as usize;
    [lut[3 * k], lut[3 * k + 1], lut[3 * k + 2]]
}

/// The value at the top of a map's colour scale: 1 for FLIP, 10 Delta E.
#[must_use]
pub fn scale_top(kind: Perceptual) -> f32 {
    match kind {
        Perceptual::Flip => 1.0,
        Perceptual::DeltaE2000 => 10.0,
    }
}

/// Mean FLIP of each pair of sources (reference, test) over at most `limit`
/// of the material's displayed images ([`evenly_spaced`]), at exposure 0
/// (a reflectance factor of 1 is white), weighted by each image's valid
/// pixels (both sides have every channel, and `within` marks it where
/// given: a region, whose pixels FLIP still sees in their whole image);
/// `None` for a pair without one. `progress(fraction)` returns false to
/// cancel (then `None`).
#[must_use]
pub fn mean_flip(
    material: &Material,
    pairs: &[(Source<'_>, Source<'_>)],
    limit: usize,
    within: Option<&[bool]>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<Vec<Option<f64>>> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let images = displayed_images(material);
    let chosen = evenly_spaced(images.len(), limit);
    let (done, cancelled) = (AtomicUsize::new(0), AtomicBool::new(false));
    let sums: Vec<Vec<(f64, usize)>> = chosen
        .par_iter()
        .map(|&k| {
            if cancelled.load(Ordering::Relaxed) {
                return Vec::new();
            }
            let image = &images[k];
            let per_pair = pairs
                .iter()
                .map(|&pair| {
                    let map = group_map(material, image, pair, Perceptual::Flip, 0.0, within)
                        .unwrap_or_default();
                    let n = map.iter().filter(|v| v.is_finite()).count();
                    (mean_finite(&map).unwrap_or(0.0) * n as f64, n)
                })
                .collect();
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            if !progress(d as f32 / chosen.len().max(1) as f32) {
                cancelled.store(true, Ordering::Relaxed);
            }
            per_pair
        })
        .collect();
    if cancelled.load(Ordering::Relaxed) {
        return None;
    }
    Some(
        (0..pairs.len())
            .map(|p| {
                let (s, n) = sums
                    .iter()
                    .fold((0.0, 0usize), |(s, n), v| (s + v[p].0, n + v[p].1));
                (n > 0).then(|| s / n as f64)
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_have_no_error_and_sizes_are_checked() {
        let img: Vec<[f32; 3]> = (0..64).map(|i| [i as f32 / 64.0, 0.3, 0.1]).collect();
        let valid = vec![true; 64];
        let pair = ImagePair {
            width: 8,
            height: 8,
            reference: &img,
            test: &img,
            valid: &valid,
        };
        for p in [Perceptual::Flip, Perceptual::DeltaE2000] {
            let m = p.map(&pair, 0.0).unwrap();
            assert!(m.iter().all(|&e| e.abs() < 1e-6), "{p:?}: {m:?}");
            assert_eq!(Perceptual::parse(p.name()), Some(p));
        }
        let short = ImagePair {
            test: &img[..63],
            ..pair
        };
        let e = flip_map(&short, 0.0).unwrap_err();
        assert_eq!(e.test, 63);
        assert!(e.to_string().contains("8 x 8"), "{e}");
    }

    #[test]
    fn invalid_pixels_are_nan_and_left_out_of_the_mean() {
        let a = vec![[0.2f32; 3]; 16];
        let mut b = a.clone();
        b[5] = [0.9, 0.1, 0.1];
        let mut valid = vec![true; 16];
        valid[5] = false;
        let pair = ImagePair {
            width: 4,
            height: 4,
            reference: &a,
            test: &b,
            valid: &valid,
        };
        let de = delta_e2000_map(&pair, 0.0).unwrap();
        assert!(de[5].is_nan());
        assert_eq!(mean_finite(&de), Some(0.0));
        let flip = flip_map(&pair, 0.0).unwrap();
        assert!(flip[5].is_nan());
        assert!(mean_finite(&flip).unwrap() < 1e-6);
        assert_eq!(mean_finite(&[f32::NAN]), None);
    }

    #[test]
    fn white_is_l_100_and_exposure_scales_the_linear_value() {
        let w = lab_of_linear([1.0; 3], 0.0);
        // (a* and b* within 1e-4: palette's sRGB matrix is rounded against
        // its D65 white, by 2e-5.)
        assert!(
            (w[0] - 100.0).abs() < 1e-6 && w[1].abs() < 1e-4 && w[2].abs() < 1e-4,
            "{w:?}"
        );
        // Linear 0.5 one stop up is white.
        let w2 = lab_of_linear([0.5; 3], 1.0);
        assert!((w2[0] - 100.0).abs() < 1e-6, "{w2:?}");
        // 18 % grey: L* 49.5 (CIE 1976).
        let g = lab_of_linear([0.18; 3], 0.0);
        assert!((g[0] - 49.496).abs() < 0.01, "{g:?}");
    }
}
