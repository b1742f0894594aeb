//! How well a fit recovers known parameters on the pixels that no shadow or mask
//! touches (the accuracy goals of docs/fitting.md#accuracy-goals are measured there).

use super::observations::ObservationSource;
use crate::model::{SvbrdfMaps, Vec3};

/// How often the truth lies within one and two predicted standard deviations
/// of a fit, per parameter of [`crate::model::maps::ParamSigma`]
/// (docs/fitting.md#uncertainty): the check that error bars mean what they say
/// (ideal 68 % and 95 %).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Coverage {
    /// Pixels compared (clean, fully fitted, with an uncertainty).
    pub pixels: usize,
    /// Per parameter in `ParamSigma::NAMES` order: the fraction within 1 sigma.
    pub within_1: [f64; 7],
    /// The fraction within 2 sigma.
    pub within_2: [f64; 7],
}

/// The 68 % and 95 % radii of a 2D Gaussian in units of its standard
/// deviation: the normal's error is an angle in the tangent plane, compared
/// with its cone's larger axis (conservative where the cone is elongated).
const DISC_68: f64 = 1.515;
const DISC_95: f64 = 2.448;

/// [`Coverage`] of `fit`'s uncertainty against `truth` on the clean pixels of
/// `source` that the full fit reached (validity 1); `None` where the fit has no
/// uncertainty. Lobes are compared in canonical form (sigma_x <= sigma_y).
#[must_use]
pub fn uncertainty_coverage(
    source: &dyn ObservationSource,
    fit: &SvbrdfMaps,
    truth: &SvbrdfMaps,
) -> Option<Coverage> {
    let u = fit.uncertainty.as_ref()?;
    let lum = |c: [f32; 3]| {
        let w = crate::model::measurement::LUMINANCE_WEIGHTS;
        f64::from(c[0] * w[0] + c[1] * w[1] + c[2] * w[2])
    };
    let (w, h) = (source.width(), source.height());
    let mut cov = Coverage::default();
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let full = fit.validity.as_ref().is_none_or(|v| v[i] > 0.99);
            if !source.clean(col, row) || !full {
                continue;
            }
            cov.pixels += 1;
            let s = u[i].to_array().map(f64::from);
            let (mut tx, mut ty, mut ta) = (truth.sigma[i][0], truth.sigma[i][1], truth.alpha[i]);
            if tx > ty {
                std::mem::swap(&mut tx, &mut ty);
                ta += std::f32::consts::FRAC_PI_2;
            }
            let normal = f64::from(
                Vec3::from_array(fit.normal[i])
                    .dot(Vec3::from_array(truth.normal[i]))
                    .clamp(-1.0, 1.0),
            )
            .acos()
            .to_degrees();
            let errors = [
                normal,
                f64::from(fit.sigma[i][0].ln() - tx.ln()),
                f64::from(fit.sigma[i][1].ln() - ty.ln()),
                lum(fit.specular[i]) * f64::from(fit.f0[i])
                    - lum(truth.specular[i]) * f64::from(truth.f0[i]),
                lum(fit.diffuse[i]) - lum(truth.diffuse[i]),
                f64::from(fit.f0[i] - truth.f0[i]),
                {
                    // An anisotropy angle and its opposite are one lobe.
                    let d = (fit.alpha[i] - ta).rem_euclid(std::f32::consts::PI);
                    f64::from(d.min(std::f32::consts::PI - d).to_degrees())
                },
            ];
            for (k, e) in errors.iter().enumerate() {
                let (one, two) = if k == 0 {
                    (DISC_68, DISC_95)
                } else {
                    (1.0, 2.0)
                };
                cov.within_1[k] += f64::from(u8::from(e.abs() <= one * s[k]));
                cov.within_2[k] += f64::from(u8::from(e.abs() <= two * s[k]));
            }
        }
    }
    let n = cov.pixels.max(1) as f64;
    for k in 0..7 {
        cov.within_1[k] /= n;
        cov.within_2[k] /= n;
    }
    Some(cov)
}

/// How often the true colour albedos lie within one and two of the colour
/// solve's standard deviations ([`SvbrdfMaps::colour_uncertainty`]), pooled
/// over R, G and B, on the clean fully fitted pixels of `source`: `[a_d,
/// a_s F0]` each as (within 1, within 2) and the count of values compared;
/// `None` where the fit has none.
#[must_use]
pub fn colour_coverage(
    source: &dyn ObservationSource,
    fit: &SvbrdfMaps,
    truth: &SvbrdfMaps,
) -> Option<([(f64, f64); 2], usize)> {
    let u = fit.colour_uncertainty.as_ref()?;
    let (w, h) = (source.width(), source.height());
    let mut hits = [[0usize; 2]; 2];
    let mut count = 0usize;
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let full = fit.validity.as_ref().is_none_or(|v| v[i] > 0.99);
            if !source.clean(col, row) || !full {
                continue;
            }
            for c in 0..3 {
                let errors = [
                    fit.diffuse[i][c] - truth.diffuse[i][c],
                    fit.specular[i][c] * fit.f0[i] - truth.specular[i][c] * truth.f0[i],
                ];
                for (k, e) in errors.iter().enumerate() {
                    let s = u[i][3 * k + c];
                    hits[k][0] += usize::from(e.abs() <= s);
                    hits[k][1] += usize::from(e.abs() <= 2.0 * s);
                }
            }
            count += 3;
        }
    }
    let n = count.max(1) as f64;
    let pair = |k: usize| (hits[k][0] as f64 / n, hits[k][1] as f64 / n);
    Some(([pair(0), pair(1)], count))
}

/// How many clipped samples (docs/fitting.md#clipped-samples) a fit predicts at
/// least at their clip level, of how many, over the grey and the colour
/// observations of `source` on the fit's valid pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClipReach {
    /// Clipped grey observations predicted at or above their level.
    pub grey_reached: u64,
    /// Clipped grey observations.
    pub grey: u64,
    /// Clipped colour channels predicted at or above their level.
    pub colour_reached: u64,
    /// Clipped colour channels.
    pub colour: u64,
}

impl ClipReach {
    /// The share of all clipped samples reached (1 where none clipped).
    #[must_use]
    pub fn fraction(&self) -> f64 {
        let all = self.grey + self.colour;
        if all == 0 {
            1.0
        } else {
            (self.grey_reached + self.colour_reached) as f64 / all as f64
        }
    }
}

/// Counts [`ClipReach`] of `fit` over `source`; `slack` is the fraction of the
/// level a prediction may fall short by and still count (0: strictly).
#[must_use]
pub fn clipped_reached(source: &dyn ObservationSource, fit: &SvbrdfMaps, slack: f32) -> ClipReach {
    use crate::model::measurement::MIN_Z_DOT_L;
    use rayon::prelude::*;
    let (w, h) = (source.width(), source.height());
    (0..h)
        .into_par_iter()
        .map(|row| {
            let mut r = ClipReach::default();
            let mut px = super::observations::PixelObs::default();
            for col in 0..w {
                let i = row * w + col;
                if !fit.is_valid(i) {
                    continue;
                }
                source.gather(col, row, &mut px);
                let s = fit.surface(i);
                // The sources' value model: pi f (n . l) times their norm.
                let predict = |l: Vec3, v: Vec3, norm: f32| {
                    let k = l.z.max(MIN_Z_DOT_L) * norm;
                    s.reflectance_factor(l, v).map(|m| m * k)
                };
                for o in px.grey.iter().filter(|o| o.clipped) {
                    let m = predict(o.l, o.v, o.norm);
                    let g: f32 = (0..3).map(|c| o.weights[c] * m[c]).sum();
                    r.grey += 1;
                    r.grey_reached += u64::from(g >= o.value * (1.0 - slack));
                }
                for o in &px.colour {
                    if !o.clipped.contains(&true) {
                        continue;
                    }
                    let m = predict(o.l, o.v, o.norm);
                    for c in (0..3).filter(|&c| o.clipped[c]) {
                        r.colour += 1;
                        r.colour_reached += u64::from(m[c] >= o.rgb[c] * (1.0 - slack));
                    }
                }
            }
            r
        })
        .reduce(ClipReach::default, |a, b| ClipReach {
            grey_reached: a.grey_reached + b.grey_reached,
            grey: a.grey + b.grey,
            colour_reached: a.colour_reached + b.colour_reached,
            colour: a.colour + b.colour,
        })
}
