//! Re-renders a fit on the CPU: under a measured observation with the measurement
//! model of docs/model.md#measurement-model (what a calibrated pixel would hold), or under a free point
//! light as radiance with exposure and sRGB tone mapping. The GPU renderer is the
//! twin of this for interactive use; this one is the reference, and feeds metrics.

use crate::io::image_name::ImageName;
use crate::io::ubofab::Material;
use crate::model::measurement::LUMINANCE_WEIGHTS;
use crate::model::{FreeLight, Observation, SvbrdfMaps, Vec3};

/// Which stack an observation lives in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stack {
    /// Pan (grey) images.
    Pan,
    /// Poly images, one channel each.
    Poly,
    /// Linear-light-source images (grey; never fitted).
    Lls,
}

impl Stack {
    /// The stack of `material` this names.
    #[must_use]
    pub fn of(self, material: &Material) -> &crate::io::observations::ObservationStack {
        match self {
            Self::Pan => &material.pan,
            Self::Poly => &material.poly,
            Self::Lls => &material.lls,
        }
    }
}

/// One measured image of a material: where its values are, its geometry and
/// its name.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasuredImage {
    /// The stack that holds it.
    pub stack: Stack,
    /// Its index in the stack (a poly channel counts as one image).
    pub index: usize,
    /// Its LED, camera and grey weights or colour channel.
    pub geometry: Observation,
    /// Its name (a poly channel's with its colour).
    pub name: ImageName,
}

impl MeasuredImage {
    /// Its values (row-major reflectance factors, `-1` where none) into `out`.
    pub fn values_into(&self, material: &Material, out: &mut [f32]) {
        self.stack.of(material).image_into(self.index, out);
    }
}

/// The free light at `light_mm` as the window shows it with `images[shown]`
/// on screen ([`FreeLight::seen_from`] its camera); `render --light` passes
/// observation 0, the one the window opens on.
#[must_use]
pub fn free_light(images: &[MeasuredImage], shown: usize, light_mm: Vec3) -> FreeLight {
    FreeLight::seen_from(light_mm, images.get(shown).map(|o| o.geometry.camera_mm))
}

/// All point-lit images of a material, pan first, then every poly channel.
#[must_use]
pub fn observations(material: &Material) -> Vec<MeasuredImage> {
    let mut out = Vec::with_capacity(material.pan.images() + material.poly.images());
    for (k, n) in material.pan_names.iter().enumerate() {
        if let Some((led_mm, camera_mm)) = material.led_and_camera(n) {
            out.push(MeasuredImage {
                stack: Stack::Pan,
                index: k,
                geometry: Observation {
                    led_mm,
                    camera_mm,
                    weights: material.pan_weights[k],
                    colour: None,
                    bar: None,
                },
                name: *n,
            });
        }
    }
    for (k, n) in material.poly_names.iter().enumerate() {
        if let Some((led_mm, camera_mm)) = material.led_and_camera(n) {
            for c in 0..3 {
                let name = ImageName {
                    colour: Some(
                        [
                            crate::io::image_name::Colour::R,
                            crate::io::image_name::Colour::G,
                            crate::io::image_name::Colour::B,
                        ][c],
                    ),
                    ..*n
                };
                out.push(MeasuredImage {
                    stack: Stack::Poly,
                    index: 3 * k + c,
                    geometry: Observation {
                        led_mm,
                        camera_mm,
                        weights: LUMINANCE_WEIGHTS,
                        colour: Some(c),
                        bar: None,
                    },
                    name,
                });
            }
        }
    }
    out
}

/// The LLS images of a material (none where they were not loaded), in file
/// order: grey under the calibration's bar (docs/model.md#linear-light-source),
/// never seen by a fit.
#[must_use]
pub fn lls_observations(material: &Material) -> Vec<MeasuredImage> {
    if material.lls.images() != material.lls_names.len() {
        return Vec::new();
    }
    material
        .lls_names
        .iter()
        .enumerate()
        .filter_map(|(k, n)| {
            let (bar, camera_mm) = material.bar_and_camera(n)?;
            Some(MeasuredImage {
                stack: Stack::Lls,
                index: k,
                geometry: Observation::under_bar(bar, camera_mm, LUMINANCE_WEIGHTS),
                name: *n,
            })
        })
        .collect()
}

/// Every image of a material the window steps through: the point-lit ones
/// ([`observations`], so their indices are the same) and then the LLS ones.
#[must_use]
pub fn all_images(material: &Material) -> Vec<MeasuredImage> {
    let mut out = observations(material);
    out.extend(lls_observations(material));
    out
}

/// Renders `maps` under one observation into `out` (row-major), positions from
/// `xyz_mm`. Invalid fit pixels give -1.
pub fn render_observation(maps: &SvbrdfMaps, xyz_mm: &[Vec3], obs: &Observation, out: &mut [f32]) {
    use rayon::prelude::*;
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        *o = if maps.is_valid(i) {
            obs.predict(&maps.surface(i), xyz_mm[i])
        } else {
            -1.0
        };
    });
}

/// Renders radiance (RGB, linear) under a free light.
#[must_use]
pub fn render_free_light(maps: &SvbrdfMaps, xyz_mm: &[Vec3], light: &FreeLight) -> Vec<[f32; 3]> {
    use rayon::prelude::*;
    (0..maps.len())
        .into_par_iter()
        .map(|i| {
            if !maps.is_valid(i) {
                return [0.0; 3];
            }
            light.radiance(&maps.surface(i), xyz_mm[i])
        })
        .collect()
}

/// Positions of a fit's pixels on the nominal flat sample (when no measured
/// position map is at hand).
#[must_use]
pub fn nominal_positions(maps: &SvbrdfMaps) -> Vec<Vec3> {
    (0..maps.len())
        .map(|i| maps.nominal_position_mm(i % maps.width, i / maps.width))
        .collect()
}

/// Linear to sRGB-encoded [0, 1].
#[inline]
#[must_use]
pub fn linear_to_srgb(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// The colour of a pixel with no value (masked, invalid, not fitted) in 8-bit
/// sRGB; `shaders/panel.wgsl` draws the same (0.27, 0, 0.27).
pub const INVALID_SRGB8: [u8; 3] = [70, 0, 70];

/// Tone maps linear RGB with an exposure in stops to 8-bit sRGB.
#[must_use]
pub fn tonemap_srgb8(rgb: [f32; 3], exposure_stops: f32) -> [u8; 3] {
    let k = exposure_stops.exp2();
    rgb.map(|c| (linear_to_srgb(c * k) * 255.0 + 0.5) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WardParams;

    #[test]
    fn lambertian_fit_renders_its_albedo_under_any_observation() {
        let p = WardParams {
            diffuse: [0.4, 0.3, 0.2],
            specular: [0.0; 3],
            f0: 0.04,
            sigma_x: 0.2,
            sigma_y: 0.2,
        };
        let maps = SvbrdfMaps::uniform(6, 5, 6.0, 5.0, &p);
        let xyz = nominal_positions(&maps);
        let obs = Observation {
            led_mm: Vec3::new(200.0, 50.0, 300.0),
            camera_mm: Vec3::new(0.0, -100.0, 600.0),
            weights: LUMINANCE_WEIGHTS,
            colour: None,
            bar: None,
        };
        let mut out = vec![0.0; 30];
        render_observation(&maps, &xyz, &obs, &mut out);
        let grey = 0.2126 * 0.4 + 0.7152 * 0.3 + 0.0722 * 0.2;
        assert!(out.iter().all(|&v| (v - grey).abs() < 1e-5), "{out:?}");
        let red = Observation {
            colour: Some(0),
            ..obs
        };
        render_observation(&maps, &xyz, &red, &mut out);
        assert!(out.iter().all(|&v| (v - 0.4).abs() < 1e-5));
    }

    #[test]
    fn srgb_endpoints() {
        assert_eq!(tonemap_srgb8([0.0, 1.0, 2.0], 0.0), [0, 255, 255]);
        assert!((linear_to_srgb(0.5) - 0.7354).abs() < 1e-3);
    }
}
