//! How a pixel is lit and seen: a measured observation (an LED and a camera of
//! the calibration, the measurement model of docs/model.md#measurement-model) or a free point light
//! (radiance), with the one rule for a free light's camera and reference
//! distance that the CLI (`render --light`), the window, the GPU uniform and
//! the probe all use.

use super::bar::BarLight;
use super::measurement::Surface;
use super::vec3::Vec3;

/// The geometry of one measured image (one channel of the stack).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// LED position in mm (for an LLS image, the bar's centre: where its
    /// light comes from for shadows and the half-angle view).
    pub led_mm: Vec3,
    /// Camera position in mm.
    pub camera_mm: Vec3,
    /// RGB-to-grey weights (pan images).
    pub weights: [f32; 3],
    /// Colour channel (poly images), or `None` for grey.
    pub colour: Option<usize>,
    /// The linear light source of an LLS image (`None`: a point LED).
    pub bar: Option<BarLight>,
}

impl Observation {
    /// The predicted value for a pixel at `pos_mm` with surface `s`.
    #[inline]
    #[must_use]
    pub fn predict(&self, s: &Surface, pos_mm: Vec3) -> f32 {
        let m = if let Some(bar) = &self.bar {
            bar.reflectance_factor(s, pos_mm, self.camera_mm)
        } else {
            let l = (self.led_mm - pos_mm).normalize();
            let v = (self.camera_mm - pos_mm).normalize();
            s.reflectance_factor(l, v)
        };
        self.as_observed(m)
    }

    /// The observation of an LLS image: `bar` seen from `camera_mm`, grey
    /// with `weights`.
    #[must_use]
    pub fn under_bar(bar: BarLight, camera_mm: Vec3, weights: [f32; 3]) -> Self {
        Self {
            led_mm: bar.centre_mm(),
            camera_mm,
            weights,
            colour: None,
            bar: Some(bar),
        }
    }

    /// Whether this is an LLS image.
    #[must_use]
    pub fn is_bar(&self) -> bool {
        self.bar.is_some()
    }

    /// RGB values as this image sees them: its colour channel, or its grey
    /// weights (the `as_observed` of `shaders/panel.wgsl`). The compare view
    /// reduces the fits' radiance under a free light this way to compare them
    /// like for like with a measured image.
    #[inline]
    #[must_use]
    pub fn as_observed(&self, m: [f32; 3]) -> f32 {
        match self.colour {
            Some(c) => m[c],
            None => self.weights[0] * m[0] + self.weights[1] * m[1] + self.weights[2] * m[2],
        }
    }
}

/// A free point light and the camera that sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeLight {
    /// Light position in mm.
    pub light_mm: Vec3,
    /// Camera (viewer) position in mm.
    pub camera_mm: Vec3,
    /// Irradiance is `(reference_distance_mm / d)^2`, so a light at that distance
    /// gives unit irradiance.
    pub reference_distance_mm: f32,
}

impl FreeLight {
    /// A free light at this distance gives unit irradiance: where the rig's
    /// LEDs are (docs/formats.md#scanner-layout), so a free light placed on an LED is as bright as it.
    pub const REFERENCE_DISTANCE_MM: f32 = 500.0;

    /// The camera of a material without one (no calibration at hand): straight
    /// above the sample at the rig's camera distance.
    pub const DEFAULT_CAMERA_MM: Vec3 = Vec3::new(0.0, 0.0, 640.0);

    /// The free light at `light_mm`, seen by the camera of the observation on
    /// screen (`camera_mm`; `None`: [`Self::DEFAULT_CAMERA_MM`]). The one rule:
    /// `render --light` uses the camera of the first observation, which is the
    /// one the window opens on.
    #[must_use]
    pub fn seen_from(light_mm: Vec3, camera_mm: Option<Vec3>) -> Self {
        Self {
            light_mm,
            camera_mm: camera_mm.unwrap_or(Self::DEFAULT_CAMERA_MM),
            reference_distance_mm: Self::REFERENCE_DISTANCE_MM,
        }
    }

    /// The radiance (linear RGB) of surface `s` at `pos_mm` under this light.
    #[inline]
    #[must_use]
    pub fn radiance(&self, s: &Surface, pos_mm: Vec3) -> [f32; 3] {
        let v = (self.camera_mm - pos_mm).normalize();
        s.point_light_radiance(pos_mm, self.light_mm, v, self.reference_distance_mm)
    }
}

/// The light of a panel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lighting {
    /// A measured observation: fits give what its calibrated pixel would hold.
    Observation(Observation),
    /// A free point light: fits give radiance.
    Free(FreeLight),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WardParams;

    fn lambertian() -> Surface {
        let p = WardParams {
            diffuse: [0.5; 3],
            specular: [0.0; 3],
            f0: 0.04,
            sigma_x: 0.2,
            sigma_y: 0.2,
        };
        crate::model::SvbrdfMaps::uniform(1, 1, 1.0, 1.0, &p).surface(0)
    }

    #[test]
    fn a_free_light_at_the_reference_distance_gives_unit_irradiance() {
        let s = lambertian();
        let at = |z: f32| {
            FreeLight::seen_from(Vec3::new(0.0, 0.0, z), None).radiance(&s, Vec3::default())
        };
        // A white-ish Lambertian under unit irradiance: a_d / pi.
        let a = at(FreeLight::REFERENCE_DISTANCE_MM)[0];
        assert!((a - 0.5 / std::f32::consts::PI).abs() < 1e-6, "{a}");
        assert!((at(0.5 * FreeLight::REFERENCE_DISTANCE_MM)[0] / a - 4.0).abs() < 1e-4);
        assert_eq!(
            FreeLight::seen_from(Vec3::Z, None).camera_mm,
            FreeLight::DEFAULT_CAMERA_MM
        );
    }

    #[test]
    fn a_free_light_on_an_led_matches_its_observation_up_to_the_white_frame() {
        // The measurement model divides by the white frame's cos (l.z); radiance
        // times pi / l.z is the reflectance factor under the same LED.
        let s = lambertian();
        let led = Vec3::new(100.0, -50.0, 480.0);
        let cam = Vec3::new(0.0, -300.0, 560.0);
        let p = Vec3::new(2.0, 1.0, 0.0);
        let o = Observation {
            led_mm: led,
            camera_mm: cam,
            weights: [1.0, 0.0, 0.0],
            colour: None,
            bar: None,
        };
        let f = FreeLight::seen_from(led, Some(cam));
        let l = (led - p).normalize();
        let d = (led - p).length();
        let e = (FreeLight::REFERENCE_DISTANCE_MM / d).powi(2);
        let from_radiance = f.radiance(&s, p)[0] * std::f32::consts::PI / (e * l.z);
        assert!((from_radiance - o.predict(&s, p)).abs() < 1e-5);
    }
}
