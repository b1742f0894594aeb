//! Ward to glTF (docs/export.md#the-conversion): a closed form per pixel,
//! refined by a small fit against the Ward fit's own re-renders, and the
//! conversion's error under the material's measured geometries.

use crate::io::images::MeasuredImage;
use crate::io::ubofab::Material;
use crate::model::frame::normal_from_xy;
use crate::model::measurement::white_frame_scale;
use crate::model::pbr::{DIELECTRIC_F0, PbrParams};
use crate::model::ward::{SIGMA_MAX, WardParams};
use crate::model::{LocalFrame, Observation, SvbrdfMaps, Vec3};
use rayon::prelude::*;
use std::f32::consts::PI;

/// What an invalid pixel of the fit exports as (docs/export.md#invalid-pixels):
/// mid-grey diffuse (0.18), no specular, roughness 1, no anisotropy, the
/// normal straight up.
pub const NEUTRAL: PbrParams = PbrParams {
    base: [0.18; 3],
    specular: 0.0,
    f0: [DIELECTRIC_F0; 3],
    alpha: (1.0, 1.0),
};

/// The roughness scales the refinement tries, times the closed form's.
pub const REFINE_SCALES: [f32; 9] = [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.35, 1.5];
/// At most this many measured geometries per pixel drive the refinement.
pub const REFINE_IMAGES: usize = 48;
/// At most this many measured images (evenly spaced) give the error.
pub const ERROR_IMAGES: usize = 96;
/// The smallest GGX roughness alpha written (glTF roughness 0.0316).
pub const ALPHA_MIN: f32 = 1e-3;

/// The glTF material per pixel, with its frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PbrMaps {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Physical width in mm.
    pub width_mm: f32,
    /// Physical height in mm.
    pub height_mm: f32,
    /// The BRDF's parameters per pixel.
    pub params: Vec<PbrParams>,
    /// The anisotropy direction (that of `alpha_t`) in radians, counter-
    /// clockwise from the flat sample's x axis about the normal, in [0, pi).
    pub rotation: Vec<f32>,
    /// The shading normal in the sample frame (= tangent space of the quad).
    pub normal: Vec<[f32; 3]>,
    /// Pixels the fit had no value for (they hold [`NEUTRAL`]).
    pub invalid: usize,
}

impl PbrMaps {
    /// The local frame of pixel `i`: the quad's tangent (x) made orthogonal
    /// to the normal and turned by the rotation about it (model.md#frames).
    #[must_use]
    pub fn frame(&self, i: usize) -> LocalFrame {
        let n = self.normal[i];
        LocalFrame::flat(normal_from_xy(n[0], n[1]), self.rotation[i])
    }

    /// The largest specular colour `k = f0 / 0.04` over the pixels (at least
    /// 1): glTF's `specularColorFactor`, by which the texture is divided.
    #[must_use]
    pub fn specular_colour_scale(&self) -> f32 {
        self.params
            .iter()
            .flat_map(|p| p.f0)
            .fold(1.0f32, |m, f| m.max(f / DIELECTRIC_F0))
    }
}

/// The reflectance factor of docs/model.md#measurement-model for the glTF
/// BRDF (what a calibrated pixel would hold were the surface the export).
#[inline]
#[must_use]
pub fn reflectance_factor(p: &PbrParams, frame: &LocalFrame, l: Vec3, v: Vec3) -> [f32; 3] {
    let n_dot_l = frame.n.dot(l);
    if n_dot_l <= 0.0 {
        return [0.0; 3];
    }
    let f = p.eval(frame.to_local(l), frame.to_local(v));
    let s = PI * n_dot_l * white_frame_scale(l);
    f.map(|x| x * s)
}

/// The value an observation's image holds for an RGB reflectance factor
/// (its colour channel, or its grey weights).
#[inline]
fn channel(obs: &Observation, m: [f32; 3]) -> f32 {
    match obs.colour {
        Some(c) => m[c],
        None => obs.weights[0] * m[0] + obs.weights[1] * m[1] + obs.weights[2] * m[2],
    }
}

/// The closed form of one pixel: the same lobe widths as GGX roughness, the
/// specular weight the largest specular albedo, F0 per channel so that the
/// normal-incidence reflectance is Ward's, the base colour compensated for
/// the diffuse share the Fresnel term takes at normal incidence. Returns the
/// parameters and the anisotropy rotation.
#[must_use]
pub fn closed_form(w: &WardParams, ward_frame: &LocalFrame, scale: f32) -> (PbrParams, f32) {
    let wide_x = w.sigma_x >= w.sigma_y;
    let d = if wide_x { ward_frame.t } else { ward_frame.b };
    let zero = LocalFrame::flat(ward_frame.n, 0.0);
    let mut rotation = d.dot(zero.b).atan2(d.dot(zero.t));
    if rotation < 0.0 {
        rotation += PI;
    }
    if rotation >= PI {
        rotation -= PI;
    }
    let s = w
        .specular
        .iter()
        .fold(0.0f32, |m, &a| m.max(a))
        .clamp(0.0, 1.0);
    let f0 = if s > 0.0 {
        w.specular.map(|a| (a * w.f0 / s).clamp(0.0, 1.0))
    } else {
        [DIELECTRIC_F0; 3]
    };
    let keep = 1.0 - s * f0[0].max(f0[1]).max(f0[2]);
    let base = w.diffuse.map(|a| (a / keep.max(1e-3)).clamp(0.0, 1.0));
    let (wide, narrow) = (w.sigma_x.max(w.sigma_y), w.sigma_x.min(w.sigma_y));
    let alpha = (
        (wide * scale).clamp(ALPHA_MIN, SIGMA_MAX),
        (narrow * scale).clamp(ALPHA_MIN, SIGMA_MAX),
    );
    (
        PbrParams {
            base,
            specular: s,
            f0,
            alpha,
        },
        rotation,
    )
}

/// One pixel's directions (light, view) in the sample frame.
pub type Directions = Vec<(Vec3, Vec3)>;

/// Refines one pixel: for each of [`REFINE_SCALES`], the base colour by linear
/// least squares against Ward's reflectance factors under `dirs`; keeps the
/// candidate (the closed form among them) with the smallest absolute
/// difference. Returns the parameters and the
/// scale chosen.
#[must_use]
pub fn refine(
    w: &WardParams,
    ward_frame: &LocalFrame,
    frame: &LocalFrame,
    dirs: &[(Vec3, Vec3)],
) -> (PbrParams, f32) {
    let ward = crate::model::Surface {
        brdf: *w,
        frame: *ward_frame,
    };
    let targets: Vec<[f32; 3]> = dirs
        .iter()
        .map(|&(l, v)| ward.reflectance_factor(l, v))
        .collect();
    // The closed form itself is a candidate: the refinement never does worse
    // on its own directions.
    let closed = closed_form(w, ward_frame, 1.0).0;
    let closed_l1: f64 = dirs
        .iter()
        .zip(&targets)
        .map(|(&(l, v), t)| {
            let m = reflectance_factor(&closed, frame, l, v);
            (0..3).map(|c| f64::from((m[c] - t[c]).abs())).sum::<f64>()
        })
        .sum();
    let mut best = (closed, 1.0, closed_l1);
    for &k in &REFINE_SCALES {
        let mut p = closed_form(w, ward_frame, k).0;
        let mut gg = 0.0f64;
        let mut gt = [0.0f64; 3];
        let mut parts = Vec::with_capacity(dirs.len());
        for (&(l, v), t) in dirs.iter().zip(&targets) {
            let n_dot_l = frame.n.dot(l);
            if n_dot_l <= 0.0 {
                parts.push((0.0, [0.0; 3]));
                continue;
            }
            let s = PI * n_dot_l * white_frame_scale(l);
            let (g, sp) = p.parts(frame.to_local(l), frame.to_local(v));
            let (g, sp) = (g * s, sp.map(|x| x * s));
            gg += f64::from(g) * f64::from(g);
            for c in 0..3 {
                gt[c] += f64::from(g) * f64::from(t[c] - sp[c]);
            }
            parts.push((g, sp));
        }
        if gg > 0.0 {
            p.base = gt.map(|x| ((x / gg) as f32).clamp(0.0, 1.0));
        }
        let mut sse = 0.0f64;
        for ((g, sp), t) in parts.iter().zip(&targets) {
            for c in 0..3 {
                sse += f64::from(g * p.base[c] + sp[c] - t[c]).abs();
            }
        }
        if sse < best.2 {
            best = (p, k, sse);
        }
    }
    (best.0, best.1)
}

/// How the conversion went, over the material's measured geometries.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConversionError {
    /// Images the error is over (at most [`ERROR_IMAGES`], evenly spaced).
    pub images: usize,
    /// Pixel x image values compared.
    pub values: u64,
    /// MAD (docs/metrics.md#mad-and-rmse) of the glTF re-render against the
    /// Ward fit's, normalised by the fit's largest diffuse albedo.
    pub mad_gltf_ward: f64,
    /// The same before the refinement (the closed form alone).
    pub mad_closed_form_ward: f64,
    /// `mad_gltf_ward` over the images the refinement did not use (`None`
    /// where it used them all, or did not run).
    pub mad_gltf_ward_not_refined_on: Option<f64>,
    /// `mad_closed_form_ward` over the same images.
    pub mad_closed_form_not_refined_on: Option<f64>,
    /// MAD of the Ward fit against the measurement (where measured).
    pub mad_ward_measured: Option<f64>,
    /// MAD of the glTF re-render against the measurement (where measured).
    pub mad_gltf_measured: Option<f64>,
    /// `mad_gltf_ward / mad_ward_measured`: the conversion's error as a
    /// fraction of the fit's own.
    pub relative: Option<f64>,
    /// Pixels refined, and the median roughness scale they chose.
    pub refined_pixels: usize,
    /// The median of the scales the refinement chose (1: the closed form).
    pub median_scale: f32,
}

/// The conversion of a whole fit.
#[derive(Clone, Debug)]
pub struct Conversion {
    /// The glTF material.
    pub maps: PbrMaps,
    /// Its error.
    pub error: ConversionError,
}

/// Converts `fit` (the material's size) to the glTF material: the closed form
/// everywhere, refined per pixel under the material's measured geometries
/// unless `refine` is false; then the error under up to [`ERROR_IMAGES`]
/// images (against the measurement too where `material` has its stacks).
/// `progress(fraction)` returns false to cancel (then `None`).
#[must_use]
pub fn convert(
    fit: &SvbrdfMaps,
    material: &Material,
    images: &[MeasuredImage],
    refine_pixels: bool,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<Conversion> {
    let n = fit.len();
    let pos = |i: usize| {
        material
            .xyz_mm
            .get(i)
            .copied()
            .unwrap_or_else(|| fit.nominal_position_mm(i % fit.width, i / fit.width))
    };
    let refine_set = if refine_pixels {
        crate::metrics::perceptual::evenly_spaced(images.len(), REFINE_IMAGES)
    } else {
        Vec::new()
    };
    let refine_obs: Vec<Observation> = refine_set.iter().map(|&k| images[k].geometry).collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let cancelled = std::sync::atomic::AtomicBool::new(false);
    let per_pixel: Vec<(PbrParams, PbrParams, f32, [f32; 3], f32)> = (0..n)
        .into_par_iter()
        .map(|i| {
            if i % 4096 == 0 {
                let d = done.fetch_add(4096, std::sync::atomic::Ordering::Relaxed);
                if !progress(0.8 * d as f32 / n.max(1) as f32) {
                    cancelled.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
            if !fit.is_valid(i) || cancelled.load(std::sync::atomic::Ordering::Relaxed) {
                return (NEUTRAL, NEUTRAL, 0.0, [0.0, 0.0, 1.0], 0.0);
            }
            let (w, wf) = (fit.ward(i), fit.frame(i));
            let (closed, rotation) = closed_form(&w, &wf, 1.0);
            let frame = LocalFrame::flat(wf.n, rotation);
            let (p, k) = if refine_pixels && !refine_obs.is_empty() {
                let x = pos(i);
                let dirs: Directions = refine_obs
                    .iter()
                    .filter(|o| o.bar.is_none())
                    .map(|o| ((o.led_mm - x).normalize(), (o.camera_mm - x).normalize()))
                    .collect();
                refine(&w, &wf, &frame, &dirs)
            } else {
                (closed, 1.0)
            };
            let nrm = [wf.n.x, wf.n.y, wf.n.z];
            (p, closed, rotation, nrm, k)
        })
        .collect();
    if cancelled.load(std::sync::atomic::Ordering::Relaxed) {
        return None;
    }
    let mut scales: Vec<f32> = (0..n)
        .filter(|&i| fit.is_valid(i))
        .map(|i| per_pixel[i].4)
        .collect();
    scales.sort_by(f32::total_cmp);
    let maps = PbrMaps {
        width: fit.width,
        height: fit.height,
        width_mm: fit.width_mm,
        height_mm: fit.height_mm,
        params: per_pixel.iter().map(|p| p.0).collect(),
        rotation: per_pixel.iter().map(|p| p.2).collect(),
        normal: per_pixel.iter().map(|p| p.3).collect(),
        invalid: (0..n).filter(|&i| !fit.is_valid(i)).count(),
    };
    let closed: Vec<PbrParams> = per_pixel.iter().map(|p| p.1).collect();
    drop(per_pixel);
    let mut error = conversion_error(
        fit,
        (&maps, &closed),
        material,
        (images, &refine_set),
        &pos,
        progress,
    )?;
    error.refined_pixels = if refine_pixels { scales.len() } else { 0 };
    error.median_scale = scales.get(scales.len() / 2).copied().unwrap_or(1.0);
    Some(Conversion { maps, error })
}

#[derive(Clone, Copy, Default)]
struct Sums {
    gltf_ward: f64,
    closed_ward: f64,
    ward_meas: f64,
    gltf_meas: f64,
    values: u64,
    measured: u64,
}

impl Sums {
    fn merge(mut self, o: Self) -> Self {
        self.gltf_ward += o.gltf_ward;
        self.closed_ward += o.closed_ward;
        self.ward_meas += o.ward_meas;
        self.gltf_meas += o.gltf_meas;
        self.values += o.values;
        self.measured += o.measured;
        self
    }
}

fn conversion_error(
    fit: &SvbrdfMaps,
    (maps, closed): (&PbrMaps, &[PbrParams]),
    material: &Material,
    (images, refined_on): (&[MeasuredImage], &[usize]),
    pos: &(dyn Fn(usize) -> Vec3 + Sync),
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<ConversionError> {
    let picked: Vec<(&MeasuredImage, bool)> =
        crate::metrics::perceptual::evenly_spaced(images.len(), ERROR_IMAGES)
            .into_iter()
            .map(|k| (&images[k], refined_on.contains(&k)))
            .filter(|(m, _)| m.geometry.bar.is_none())
            .collect();
    let n = fit.len();
    let has_measurements = picked
        .first()
        .is_some_and(|(m, _)| m.stack.of(material).images() > m.index);
    let mut measured = vec![-1.0f32; if has_measurements { n } else { 0 }];
    let mut total = Sums::default();
    let mut unseen = Sums::default();
    for (k, &(img, seen)) in picked.iter().enumerate() {
        if !progress(0.8 + 0.2 * k as f32 / picked.len().max(1) as f32) {
            return None;
        }
        if has_measurements {
            img.values_into(material, &mut measured);
        }
        let obs = img.geometry;
        let sums = (0..n)
            .into_par_iter()
            .filter(|&i| fit.is_valid(i))
            .fold(Sums::default, |mut s, i| {
                let x = pos(i);
                let (l, v) = (
                    (obs.led_mm - x).normalize(),
                    (obs.camera_mm - x).normalize(),
                );
                let ward = obs.predict(&fit.surface(i), x);
                let frame = maps.frame(i);
                let g = channel(&obs, reflectance_factor(&maps.params[i], &frame, l, v));
                let c = channel(&obs, reflectance_factor(&closed[i], &frame, l, v));
                s.gltf_ward += f64::from((g - ward).abs());
                s.closed_ward += f64::from((c - ward).abs());
                s.values += 1;
                if let Some(&m) = measured.get(i)
                    && m >= 0.0
                {
                    s.ward_meas += f64::from((ward - m).abs());
                    s.gltf_meas += f64::from((g - m).abs());
                    s.measured += 1;
                }
                s
            })
            .reduce(Sums::default, Sums::merge);
        total = total.merge(sums);
        if !seen {
            unseen = unseen.merge(sums);
        }
    }
    let norm = f64::from(fit.max_diffuse().max(1e-6));
    let mad = |x: f64, c: u64| x / c.max(1) as f64 / norm;
    let (ward_meas, gltf_meas) = if total.measured > 0 {
        (
            Some(mad(total.ward_meas, total.measured)),
            Some(mad(total.gltf_meas, total.measured)),
        )
    } else {
        (None, None)
    };
    let gltf_ward = mad(total.gltf_ward, total.values);
    Some(ConversionError {
        images: picked.len(),
        values: total.values,
        mad_gltf_ward: gltf_ward,
        mad_closed_form_ward: mad(total.closed_ward, total.values),
        mad_gltf_ward_not_refined_on: (!refined_on.is_empty() && unseen.values > 0)
            .then(|| mad(unseen.gltf_ward, unseen.values)),
        mad_closed_form_not_refined_on: (!refined_on.is_empty() && unseen.values > 0)
            .then(|| mad(unseen.closed_ward, unseen.values)),
        mad_ward_measured: ward_meas,
        mad_gltf_measured: gltf_meas,
        relative: ward_meas.filter(|&w| w > 0.0).map(|w| gltf_ward / w),
        refined_pixels: 0,
        median_scale: 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(theta_deg: f32, phi_deg: f32) -> Vec3 {
        let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
        Vec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    }

    fn ward(specular: [f32; 3], sigma: (f32, f32)) -> WardParams {
        WardParams {
            diffuse: [0.5, 0.3, 0.2],
            specular,
            f0: 0.05,
            sigma_x: sigma.0,
            sigma_y: sigma.1,
        }
    }

    #[test]
    fn a_lambertian_pixel_converts_exactly() {
        let w = ward([0.0; 3], (0.2, 0.2));
        let frame = LocalFrame::flat(normal_from_xy(0.1, -0.2), 0.3);
        let (p, rot) = closed_form(&w, &frame, 1.0);
        let export_frame = LocalFrame::flat(frame.n, rot);
        let surface = crate::model::Surface { brdf: w, frame };
        for (l, v) in [
            (dir(10.0, 0.0), dir(40.0, 200.0)),
            (dir(60.0, 90.0), dir(5.0, 10.0)),
        ] {
            let a = surface.reflectance_factor(l, v);
            let b = reflectance_factor(&p, &export_frame, l, v);
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-6, "{a:?} {b:?}");
            }
        }
    }

    #[test]
    fn the_fresnel_term_is_wards_for_a_grey_specular_albedo() {
        let w = ward([0.6; 3], (0.2, 0.2));
        let (p, _) = closed_form(&w, &LocalFrame::flat(Vec3::Z, 0.0), 1.0);
        for c in [0.0, 0.2, 0.5, 0.9, 1.0] {
            let want = 0.6 * crate::model::ward::schlick(0.05, c);
            for f in p.fresnel(c) {
                assert!((f - want).abs() < 1e-6, "{c}: {f} vs {want}");
            }
        }
        // A coloured one: normal incidence per channel, the weight the largest.
        let w = ward([0.2, 0.4, 0.8], (0.2, 0.2));
        let (p, _) = closed_form(&w, &LocalFrame::flat(Vec3::Z, 0.0), 1.0);
        assert!((p.specular - 0.8).abs() < 1e-6);
        let f = p.fresnel(1.0);
        for (c, a) in [0.2f32, 0.4, 0.8].iter().enumerate() {
            assert!((f[c] - a * 0.05).abs() < 1e-6);
        }
    }

    #[test]
    fn the_anisotropy_direction_is_the_wider_lobe_axis() {
        // Ward's frame from a tilted heightmap tangent: the exported rotation
        // must point the glTF frame's x along Ward's wide axis, whichever it is.
        let n = normal_from_xy(0.2, 0.1);
        let t_g = Vec3::new(1.0, 0.0, 0.3).normalize();
        for alpha in [-1.2f32, 0.0, 0.4, 1.5] {
            let wf = LocalFrame::new(t_g, n, alpha);
            for (sx, sy) in [(0.3, 0.1), (0.1, 0.3)] {
                let w = ward([0.5; 3], (sx, sy));
                let (p, rot) = closed_form(&w, &wf, 1.0);
                assert!((0.0..PI).contains(&rot));
                let ef = LocalFrame::flat(n, rot);
                let wide = if sx > sy { wf.t } else { wf.b };
                assert!(ef.t.dot(wide).abs() > 1.0 - 1e-5, "{alpha} {sx}");
                assert_eq!(p.alpha, (0.3, 0.1));
                // glTF's strength and roughness give the same widths back.
                let (r, a) = p.roughness_anisotropy();
                let back = PbrParams::alpha_of(r, a);
                assert!((back.0 - 0.3).abs() < 1e-5 && (back.1 - 0.1).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn refinement_never_does_worse_than_the_closed_form_on_its_own_directions() {
        let w = ward([0.5; 3], (0.25, 0.12));
        let wf = LocalFrame::flat(normal_from_xy(0.05, 0.0), 0.2);
        let (closed, rot) = closed_form(&w, &wf, 1.0);
        let ef = LocalFrame::flat(wf.n, rot);
        let dirs: Directions = (0..40)
            .map(|k| {
                (
                    dir(5.0 + k as f32, 9.0 * k as f32),
                    dir(30.0, 180.0 + 3.0 * k as f32),
                )
            })
            .collect();
        let surface = crate::model::Surface { brdf: w, frame: wf };
        let l1 = |p: &PbrParams| -> f32 {
            dirs.iter()
                .map(|&(l, v)| {
                    let (a, b) = (
                        surface.reflectance_factor(l, v),
                        reflectance_factor(p, &ef, l, v),
                    );
                    (0..3).map(|c| (a[c] - b[c]).abs()).sum::<f32>()
                })
                .sum()
        };
        let (refined, k) = refine(&w, &wf, &ef, &dirs);
        assert!(REFINE_SCALES.contains(&k));
        assert!(
            l1(&refined) <= l1(&closed) * 1.0001,
            "{} vs {}",
            l1(&refined),
            l1(&closed)
        );
    }
}
