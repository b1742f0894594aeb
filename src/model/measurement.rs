//! The measurement model (docs/model.md#measurement-model): what a white-frame calibrated pixel holds, and
//! the radiance under a free light. Keep in sync with `shaders/ward.wgsl`.
//!
//! A point-lit pixel holds the reflectance factor
//! `m(l, v) = pi f(l, v) max(0, n_s . l) / max(eps, z . l)`, `z` the sample plane
//! normal: `pi f` on a flat pixel, exactly `a_d` for a Lambertian one. All
//! directions here are in the sample frame.

use super::frame::LocalFrame;
use super::vec3::Vec3;
use super::ward::WardParams;
use std::f32::consts::PI;

/// The smallest `z . l` the white-frame division uses, so grazing lights stay finite.
pub const MIN_Z_DOT_L: f32 = 1e-3;

/// The white-frame scale of docs/model.md#measurement-model: a calibrated value is the sample's
/// radiance over that of a white Lambertian frame lit from `l`, i.e. its
/// reflectance times `1 / (z . l)`. A directional capture, which holds
/// `pi f (n . l)`, becomes a scanner-like value when multiplied by it.
#[inline]
#[must_use]
pub fn white_frame_scale(l: Vec3) -> f32 {
    1.0 / l.z.max(MIN_Z_DOT_L)
}

/// The confidence weight of docs/model.md#measurement-model of an observation: 0 where the light is
/// hidden (`visible` false), else `(n_g . l)(n_g . v)` clamped to [0, 1], with
/// `n_g` the heightmap's geometric normal.
#[inline]
#[must_use]
pub fn confidence(n_g: Vec3, l: Vec3, v: Vec3, visible: bool) -> f32 {
    if !visible {
        return 0.0;
    }
    (n_g.dot(l) * n_g.dot(v)).clamp(0.0, 1.0)
}

/// Rec. 709 luminance weights: the RGB-to-grey weights of a pan image whose
/// calibration gives none (white LEDs).
pub const LUMINANCE_WEIGHTS: [f32; 3] = [0.2126, 0.7152, 0.0722];

/// One pixel's appearance: BRDF parameters and local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    /// The BRDF parameters.
    pub brdf: WardParams,
    /// The local frame (rotated tangent, bitangent, shading normal).
    pub frame: LocalFrame,
}

impl Surface {
    /// The RGB reflectance factor `m(l, v)` for unit sample-frame directions.
    #[inline]
    #[must_use]
    pub fn reflectance_factor(&self, l: Vec3, v: Vec3) -> [f32; 3] {
        let n_dot_l = self.frame.n.dot(l);
        if n_dot_l <= 0.0 {
            return [0.0; 3];
        }
        let f = self
            .brdf
            .eval(self.frame.to_local(l), self.frame.to_local(v));
        let s = PI * n_dot_l / l.z.max(MIN_Z_DOT_L);
        [f[0] * s, f[1] * s, f[2] * s]
    }

    /// The grey reflectance factor of a pan image with RGB-to-grey `weights`.
    #[inline]
    #[must_use]
    pub fn grey_reflectance_factor(&self, l: Vec3, v: Vec3, weights: [f32; 3]) -> f32 {
        let m = self.reflectance_factor(l, v);
        weights[0] * m[0] + weights[1] * m[1] + weights[2] * m[2]
    }

    /// Radiance under a point light of unit intensity at `light_pos_mm`, seen from
    /// direction `v`, for the free-light view: `f max(0, n_s . l) E` with
    /// `E = 1 / d^2` (inverse square, d in mm scaled by `distance_scale_mm`).
    #[inline]
    #[must_use]
    pub fn point_light_radiance(
        &self,
        pos_mm: Vec3,
        light_pos_mm: Vec3,
        v: Vec3,
        distance_scale_mm: f32,
    ) -> [f32; 3] {
        let to_light = light_pos_mm - pos_mm;
        let d = to_light.length().max(1e-6);
        let l = to_light * (1.0 / d);
        let n_dot_l = self.frame.n.dot(l);
        if n_dot_l <= 0.0 {
            return [0.0; 3];
        }
        let f = self
            .brdf
            .eval(self.frame.to_local(l), self.frame.to_local(v));
        let e = (distance_scale_mm / d) * (distance_scale_mm / d);
        [f[0] * n_dot_l * e, f[1] * n_dot_l * e, f[2] * n_dot_l * e]
    }
}

/// The radiance that a measured reflectance factor `m` stands for under the
/// LED it was taken with: docs/model.md#measurement-model read backwards, `m max(eps, z . l) / pi`
/// times that LED's irradiance `(distance_scale_mm / d)^2` at `pos_mm` (the
/// free light's rule, so an LED and a free light at the same place give the
/// same radiance). The compare view shows MEAS this way under a free light,
/// beside the fits' [`Surface::point_light_radiance`]; for a fit's own
/// prediction it returns exactly that radiance (tested).
#[inline]
#[must_use]
pub fn measured_radiance(m: f32, pos_mm: Vec3, led_mm: Vec3, distance_scale_mm: f32) -> f32 {
    let to_led = led_mm - pos_mm;
    let d = to_led.length().max(1e-6);
    let z_dot_l = (to_led.z / d).max(MIN_Z_DOT_L);
    let e = (distance_scale_mm / d) * (distance_scale_mm / d);
    m * z_dot_l / PI * e
}

/// The unit direction from a surface point to a position (LED or camera), both mm.
#[inline]
#[must_use]
pub fn direction_to(from_mm: Vec3, to_mm: Vec3) -> Vec3 {
    (to_mm - from_mm).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lambertian(a: [f32; 3]) -> Surface {
        Surface {
            brdf: WardParams {
                diffuse: a,
                specular: [0.0; 3],
                f0: 0.04,
                sigma_x: 0.2,
                sigma_y: 0.2,
            },
            frame: LocalFrame::flat(Vec3::Z, 0.0),
        }
    }

    #[test]
    fn lambertian_flat_pixel_reads_its_albedo() {
        let s = lambertian([0.2, 0.5, 0.8]);
        for k in 0..20 {
            let th = k as f32 * 0.075;
            let l = Vec3::new(th.sin(), 0.0, th.cos());
            let v = Vec3::new(-0.3, 0.2, 0.93).normalize();
            let m = s.reflectance_factor(l, v);
            for c in 0..3 {
                assert!((m[c] - s.brdf.diffuse[c]).abs() < 1e-5, "{m:?}");
            }
        }
    }

    #[test]
    fn light_below_shading_horizon_gives_zero() {
        let mut s = lambertian([0.5; 3]);
        s.frame = LocalFrame::flat(Vec3::new(0.6, 0.0, 0.8), 0.0);
        let l = Vec3::new(-0.9, 0.0, 0.4359).normalize();
        assert_eq!(s.reflectance_factor(l, Vec3::Z), [0.0; 3]);
    }

    #[test]
    fn tilted_lambertian_follows_cosine_ratio() {
        let mut s = lambertian([0.5; 3]);
        let n = Vec3::new(0.3, 0.0, 0.954).normalize();
        s.frame = LocalFrame::flat(n, 0.0);
        let l = Vec3::new(0.5, 0.0, 0.866).normalize();
        let m = s.reflectance_factor(l, Vec3::Z)[0];
        assert!((m - 0.5 * n.dot(l) / l.z).abs() < 1e-5);
    }

    #[test]
    fn grey_uses_weights() {
        let s = lambertian([0.2, 0.5, 0.8]);
        let g = s.grey_reflectance_factor(Vec3::Z, Vec3::Z, LUMINANCE_WEIGHTS);
        let want = 0.2126 * 0.2 + 0.7152 * 0.5 + 0.0722 * 0.8;
        assert!((g - want).abs() < 1e-6);
    }

    #[test]
    fn free_light_is_inverse_square() {
        let s = lambertian([0.5; 3]);
        let a =
            s.point_light_radiance(Vec3::default(), Vec3::new(0.0, 0.0, 100.0), Vec3::Z, 100.0)[0];
        let b =
            s.point_light_radiance(Vec3::default(), Vec3::new(0.0, 0.0, 200.0), Vec3::Z, 100.0)[0];
        assert!((a - 0.5 / PI).abs() < 1e-6);
        assert!((a / b - 4.0).abs() < 1e-4);
    }

    #[test]
    fn measured_radiance_undoes_the_measurement_model() {
        // A glossy, tilted, anisotropic pixel off the sample's centre, under
        // LEDs at several places: the radiance read back from the reflectance
        // factor its LED gives equals the point-light radiance of the same
        // surface under that LED, channel by channel.
        let n = Vec3::new(0.25, -0.15, 0.95).normalize();
        let s = Surface {
            brdf: WardParams {
                diffuse: [0.3, 0.12, 0.05],
                specular: [0.9, 0.8, 0.7],
                f0: 0.3,
                sigma_x: 0.08,
                sigma_y: 0.25,
            },
            frame: LocalFrame::flat(n, 0.6),
        };
        let pos = Vec3::new(12.0, -7.0, 0.4);
        let camera = Vec3::new(30.0, 40.0, 640.0);
        for led in [
            Vec3::new(0.0, 0.0, 500.0),
            Vec3::new(300.0, -120.0, 380.0),
            Vec3::new(-420.0, 200.0, 90.0),
        ] {
            let l = direction_to(pos, led);
            let v = direction_to(pos, camera);
            let m = s.reflectance_factor(l, v);
            let want = s.point_light_radiance(pos, led, v, 500.0);
            for c in 0..3 {
                let got = measured_radiance(m[c], pos, led, 500.0);
                assert!(
                    (got - want[c]).abs() <= 1e-5 * want[c].abs().max(1e-3),
                    "{led:?} channel {c}: {got} vs {want:?}"
                );
            }
        }
        // An LED at the reference distance straight above a flat Lambertian
        // pixel: a_d / pi.
        let flat = lambertian([0.5; 3]);
        let m = flat.reflectance_factor(Vec3::Z, Vec3::Z)[0];
        let r = measured_radiance(m, Vec3::default(), Vec3::new(0.0, 0.0, 500.0), 500.0);
        assert!((r - 0.5 / PI).abs() < 1e-6);
    }
}
