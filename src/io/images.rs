//! The measured images of a material: which stack holds each, its geometry
//! (LED or bar, camera, grey weights or colour channel) and its name. The one
//! listing the fitter, the held-out rules, the renderer, the metrics and the
//! window share (point-lit images in file order, then the LLS images).

use crate::io::image_name::ImageName;
use crate::io::ubofab::Material;
use crate::model::Observation;
use crate::model::measurement::LUMINANCE_WEIGHTS;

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
                    weights: material
                        .pan_weights
                        .get(k)
                        .copied()
                        .unwrap_or(LUMINANCE_WEIGHTS),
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
