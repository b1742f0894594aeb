//! The network's view of the measurements: every valid observation of a pixel
//! becomes one token (value, light and view direction in the sample frame), so
//! one model serves any rig and any number of observations.
//!
//! [`token_features`] is the one definition of a token; training batches and
//! inference both call it.

use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::model::Vec3;
use crate::model::frame::{geometric_tangent, height_gradient};
use crate::model::measurement::LUMINANCE_WEIGHTS;
use crate::model::visibility::HeightField;
use half::f16;

/// Values per token.
pub const TOKEN_FEATURES: usize = 15;

/// The token of one observation: `grey` the (pan or luminance) reflectance factor,
/// `rgb` the colour values of a colour image (`None` for a grey image), `l` and
/// `v` unit directions to light and camera in the sample frame.
///
/// Features: `ln(0.01 + y)`, `y / (1 + y)`, the colour values over `1 + y` (0 for
/// grey images), a colour flag, `l`, `v`, and the normalised half vector.
#[inline]
#[must_use]
pub fn token_features(grey: f32, rgb: Option<[f32; 3]>, l: Vec3, v: Vec3) -> [f32; TOKEN_FEATURES] {
    let y = grey.max(0.0);
    let inv = 1.0 / (1.0 + y);
    let (c, flag) = match rgb {
        Some(c) => (
            [
                c[0].max(0.0) * inv,
                c[1].max(0.0) * inv,
                c[2].max(0.0) * inv,
            ],
            1.0,
        ),
        None => ([0.0; 3], 0.0),
    };
    let h = (l + v).normalize();
    [
        (0.01 + y).ln(),
        y * inv,
        c[0],
        c[1],
        c[2],
        flag,
        l.x,
        l.y,
        l.z,
        v.x,
        v.y,
        v.z,
        h.x,
        h.y,
        h.z,
    ]
}

/// What an image contributes: a pan image (one value, RGB-to-grey weights) or
/// a colour image (three channels of the poly stack).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ImageKind {
    /// Pan image `k` with its RGB-to-grey weights.
    Pan {
        /// Index in the pan stack.
        k: usize,
        /// RGB-to-grey weights.
        weights: [f32; 3],
    },
    /// Colour image whose channels are poly images `3 k .. 3 k + 2`.
    Colour {
        /// Index of the colour image (channels `3 k + c`).
        k: usize,
    },
}

/// The geometry and source of one image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageGeom {
    /// LED position in mm.
    pub led_mm: Vec3,
    /// Camera position in mm.
    pub camera_mm: Vec3,
    /// Where its values are.
    pub kind: ImageKind,
}

/// One observation of one pixel, as training and inference use it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelToken {
    /// The token features.
    pub features: [f32; TOKEN_FEATURES],
    /// Direction to the light.
    pub l: Vec3,
    /// Direction to the camera.
    pub v: Vec3,
    /// Measured values: RGB for colour images, `[y, 0, 0]` for pan images.
    pub target: [f32; 3],
    /// RGB-to-grey weights (pan images); unused for colour images.
    pub weights: [f32; 3],
    /// True for colour images.
    pub colour: bool,
}

/// A material prepared for the network: its images, positions and heights.
pub struct TokenSource<'a> {
    /// The material.
    pub material: &'a Material,
    /// Every point-lit image: pan first, then colour images.
    pub images: Vec<ImageGeom>,
    /// Heights in mm (the z of the position map), row-major.
    pub height_mm: Vec<f32>,
    /// Pixel pitch in mm (x, y).
    pub pitch_mm: (f32, f32),
    max_height_mm: f32,
}

impl<'a> TokenSource<'a> {
    /// Prepares a material.
    #[must_use]
    pub fn new(material: &'a Material) -> Self {
        let mut images = Vec::new();
        for (k, n) in material.pan_names.iter().enumerate() {
            if let Some((led_mm, camera_mm)) = material.led_and_camera(n) {
                images.push(ImageGeom {
                    led_mm,
                    camera_mm,
                    kind: ImageKind::Pan {
                        k,
                        weights: material
                            .pan_weights
                            .get(k)
                            .copied()
                            .unwrap_or(LUMINANCE_WEIGHTS),
                    },
                });
            }
        }
        for (k, n) in material.poly_names.iter().enumerate() {
            if let Some((led_mm, camera_mm)) = material.led_and_camera(n) {
                images.push(ImageGeom {
                    led_mm,
                    camera_mm,
                    kind: ImageKind::Colour { k },
                });
            }
        }
        let height_mm: Vec<f32> = material.xyz_mm.iter().map(|p| p.z).collect();
        let pitch_mm = (
            material.info.size_mm.0 / material.width as f32,
            material.info.size_mm.1 / material.height as f32,
        );
        let max_height_mm = crate::model::visibility::max_height(&height_mm);
        Self {
            material,
            images,
            height_mm,
            pitch_mm,
            max_height_mm,
        }
    }

    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.material.width
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.material.height
    }

    /// The token of image `image` at pixel (`col`, `row`), or `None` where the
    /// observation is masked (`-1`, any channel) or not finite.
    #[inline]
    #[must_use]
    pub fn token(&self, image: usize, col: usize, row: usize) -> Option<PixelToken> {
        let m = self.material;
        let g = &self.images[image];
        let p = m.xyz_mm[row * m.width + col];
        let l = (g.led_mm - p).normalize();
        let v = (g.camera_mm - p).normalize();
        let read = |x: f16| if is_valid(x) { Some(x.to_f32()) } else { None };
        match g.kind {
            ImageKind::Pan { k, weights } => {
                let y = read(m.pan.get(k, col, row))?;
                Some(PixelToken {
                    features: token_features(y, None, l, v),
                    l,
                    v,
                    target: [y, 0.0, 0.0],
                    weights,
                    colour: false,
                })
            }
            ImageKind::Colour { k } => {
                let r = read(m.poly.get(3 * k, col, row))?;
                let gr = read(m.poly.get(3 * k + 1, col, row))?;
                let b = read(m.poly.get(3 * k + 2, col, row))?;
                let rgb = [r, gr, b];
                let y =
                    LUMINANCE_WEIGHTS[0] * r + LUMINANCE_WEIGHTS[1] * gr + LUMINANCE_WEIGHTS[2] * b;
                Some(PixelToken {
                    features: token_features(y, Some(rgb), l, v),
                    l,
                    v,
                    target: rgb,
                    weights: LUMINANCE_WEIGHTS,
                    colour: true,
                })
            }
        }
    }

    /// Calls `f` with the token of every valid observation of a pixel. Reads the
    /// pixel's values with one pass over each stack's tile (`scratch` is reused).
    pub fn for_each_token(
        &self,
        col: usize,
        row: usize,
        scratch: &mut PixelScratch,
        mut f: impl FnMut(&[f32; TOKEN_FEATURES]),
    ) {
        let m = self.material;
        scratch.pan.resize(m.pan.images(), f16::ZERO);
        scratch.poly.resize(m.poly.images(), f16::ZERO);
        m.pan.pixel_into(col, row, &mut scratch.pan);
        m.poly.pixel_into(col, row, &mut scratch.poly);
        let p = m.xyz_mm[row * m.width + col];
        for g in &self.images {
            let l = (g.led_mm - p).normalize();
            let v = (g.camera_mm - p).normalize();
            match g.kind {
                ImageKind::Pan { k, .. } => {
                    let x = scratch.pan[k];
                    if is_valid(x) {
                        f(&token_features(x.to_f32(), None, l, v));
                    }
                }
                ImageKind::Colour { k } => {
                    let c = &scratch.poly[3 * k..3 * k + 3];
                    if c.iter().all(|&x| is_valid(x)) {
                        let rgb = [c[0].to_f32(), c[1].to_f32(), c[2].to_f32()];
                        let y = LUMINANCE_WEIGHTS[0] * rgb[0]
                            + LUMINANCE_WEIGHTS[1] * rgb[1]
                            + LUMINANCE_WEIGHTS[2] * rgb[2];
                        f(&token_features(y, Some(rgb), l, v));
                    }
                }
            }
        }
    }

    /// The per-pixel inputs beside the pooled tokens: the height slopes
    /// (dH/dx, dH/dy), unitless.
    #[must_use]
    pub fn slopes(&self, col: usize, row: usize) -> [f32; 2] {
        let (hx, hy) = height_gradient(
            &self.height_mm,
            self.width(),
            col,
            row,
            self.pitch_mm.0,
            self.pitch_mm.1,
        );
        [hx, hy]
    }

    /// The geometric tangent of a pixel.
    #[must_use]
    pub fn tangent(&self, col: usize, row: usize) -> Vec3 {
        geometric_tangent(&self.height_mm, self.width(), col, row, self.pitch_mm.0)
    }

    /// The confidence weight of SPEC 3.4 for a token: visibility traced through
    /// the heightmap times `(n_g . l)(n_g . v)`, clamped to [0, 1].
    #[must_use]
    pub fn confidence(&self, col: usize, row: usize, l: Vec3, v: Vec3) -> f32 {
        let field = HeightField::with_max(
            &self.height_mm,
            self.width(),
            self.pitch_mm.0,
            self.pitch_mm.1,
            self.max_height_mm,
        );
        if !field.visible(col, row, l) {
            return 0.0;
        }
        let n_g = crate::model::frame::geometric_normal(
            &self.height_mm,
            self.width(),
            col,
            row,
            self.pitch_mm.0,
            self.pitch_mm.1,
        );
        (n_g.dot(l) * n_g.dot(v)).clamp(0.0, 1.0)
    }
}

/// Reused buffers for [`TokenSource::for_each_token`].
#[derive(Default)]
pub struct PixelScratch {
    pan: Vec<f16>,
    poly: Vec<f16>,
}
