//! Re-renders a fit on the CPU: under a measured observation with the measurement
//! model of docs/model.md#measurement-model (what a calibrated pixel would hold), or under a free point
//! light as radiance with exposure and sRGB tone mapping. The GPU renderer is the
//! twin of this for interactive use; this one is the reference, and feeds metrics.

use crate::model::{FreeLight, Observation, SvbrdfMaps, Vec3};

pub use crate::io::images::{MeasuredImage, Stack, all_images, lls_observations, observations};

/// The free light at `light_mm` as the window shows it with `images[shown]`
/// on screen ([`FreeLight::seen_from`] its camera); `render --light` passes
/// observation 0, the one the window opens on.
#[must_use]
pub fn free_light(images: &[MeasuredImage], shown: usize, light_mm: Vec3) -> FreeLight {
    FreeLight::seen_from(light_mm, images.get(shown).map(|o| o.geometry.camera_mm))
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
    use crate::model::measurement::LUMINANCE_WEIGHTS;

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
