//! The network's view of the measurements: every valid observation of a pixel
//! becomes one token (value, light and view direction in the sample frame), so
//! one model serves any rig and any number of observations.
//!
//! [`token_features`] is the one definition of a token; training batches and
//! inference both call it.

use crate::io::directional::{DirectionalCapture, VIEW_DIR};
use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::model::Vec3;
use crate::model::measurement::{LUMINANCE_WEIGHTS, MIN_Z_DOT_L};
use crate::model::visibility::Relief;
use half::f16;

mod pixel;
pub use pixel::{
    LAMBERT_FEATURES, LOBE_FEATURES, NO_LOBE, PIXEL_INPUTS, lobe_estimate, pixel_inputs,
};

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
    /// Image `k` of a directional-light capture (channels `3 k + c` of its
    /// stack), which holds `pi f (n . l)`: divided by `max(eps, z . l)` here so
    /// that its tokens mean what the scanner's white-frame calibrated ones mean.
    Directional {
        /// Index of the image.
        k: usize,
    },
}

/// Where a light or camera is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Place {
    /// A point in mm (near field: the direction depends on the pixel).
    Point(Vec3),
    /// A unit direction (far field).
    Direction(Vec3),
}

impl Place {
    #[inline]
    fn towards(self, p: Vec3) -> Vec3 {
        match self {
            Self::Point(q) => (q - p).normalize(),
            Self::Direction(d) => d,
        }
    }
}

/// The geometry and source of one image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageGeom {
    /// The light.
    pub light: Place,
    /// The camera.
    pub camera: Place,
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

/// Where a source's values are.
#[derive(Clone, Copy)]
enum Values<'a> {
    Scanner(&'a Material),
    Directional(&'a DirectionalCapture),
}

/// A material or capture prepared for the network: its images, positions and
/// heights.
pub struct TokenSource<'a> {
    values: Values<'a>,
    /// The folder it came from (for messages).
    pub dir: std::path::PathBuf,
    /// Width and height in pixels.
    pub size_px: (usize, usize),
    /// Physical size in mm (width, height).
    pub size_mm: (f32, f32),
    /// Positions in mm (scanner) or `None` (directional: far field).
    positions: Option<&'a [Vec3]>,
    /// Every point-lit image: pan first, then colour images (to read: their
    /// places are indexed when the source is made).
    pub images: Vec<ImageGeom>,
    /// The relief (heights, pitch): flat for a directional capture.
    pub relief: Relief,
    /// Every distinct light and camera place of `images`, and each image's
    /// light and camera as indices into it: a pixel's directions are computed
    /// once per place, not once per image (many images share an LED or a
    /// camera).
    places: Vec<Place>,
    image_places: Vec<[u32; 2]>,
}

/// The distinct places of `images` (exact equality) and each image's light
/// and camera index among them.
fn index_places(images: &[ImageGeom]) -> (Vec<Place>, Vec<[u32; 2]>) {
    let mut places: Vec<Place> = Vec::new();
    let mut index = |p: Place| {
        let k = places.iter().position(|&q| q == p).unwrap_or_else(|| {
            places.push(p);
            places.len() - 1
        });
        k as u32
    };
    let image_places = images
        .iter()
        .map(|g| [index(g.light), index(g.camera)])
        .collect();
    (places, image_places)
}

impl<'a> TokenSource<'a> {
    /// The same material or capture as the reference fit sees it (per-pixel
    /// observations with confidence weights).
    #[must_use]
    pub fn observation_source(&self) -> Box<dyn crate::fit::observations::ObservationSource + 'a> {
        match self.values {
            Values::Scanner(m) => Box::new(crate::fit::observations::ScannerSource::new(m)),
            Values::Directional(c) => Box::new(crate::fit::observations::DirectionalSource::new(c)),
        }
    }

    /// Prepares a material.
    #[must_use]
    pub fn new(material: &'a Material) -> Self {
        // The one image listing (io::images): pan images as they are, a poly
        // image once (its red channel's entry) as one colour token.
        let images: Vec<ImageGeom> = crate::io::images::observations(material)
            .into_iter()
            .filter_map(|im| {
                let kind = match (im.stack, im.geometry.colour) {
                    (crate::io::images::Stack::Pan, _) => ImageKind::Pan {
                        k: im.index,
                        weights: im.geometry.weights,
                    },
                    (crate::io::images::Stack::Poly, Some(0)) => {
                        ImageKind::Colour { k: im.index / 3 }
                    }
                    _ => return None,
                };
                Some(ImageGeom {
                    light: Place::Point(im.geometry.led_mm),
                    camera: Place::Point(im.geometry.camera_mm),
                    kind,
                })
            })
            .collect();
        let (places, image_places) = index_places(&images);
        Self {
            values: Values::Scanner(material),
            dir: material.files.dir.clone(),
            size_px: (material.width, material.height),
            size_mm: material.info.size_mm,
            positions: Some(&material.xyz_mm),
            images,
            relief: material.relief(),
            places,
            image_places,
        }
    }

    /// Prepares a directional-light capture: far-field lights, orthographic view
    /// from above, a flat heightmap, one mm per pixel (as the reference fit).
    #[must_use]
    pub fn directional(capture: &'a DirectionalCapture) -> Self {
        let images: Vec<ImageGeom> = capture
            .light_dirs
            .iter()
            .enumerate()
            .map(|(k, &l)| ImageGeom {
                light: Place::Direction(l),
                camera: Place::Direction(VIEW_DIR),
                kind: ImageKind::Directional { k },
            })
            .collect();
        let (w, h) = (capture.width, capture.height);
        let (places, image_places) = index_places(&images);
        Self {
            values: Values::Directional(capture),
            dir: capture.dir.clone(),
            size_px: (w, h),
            size_mm: (w as f32, h as f32),
            positions: None,
            images,
            relief: Relief::flat(w, h),
            places,
            image_places,
        }
    }

    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.size_px.0
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.size_px.1
    }

    #[inline]
    fn position(&self, col: usize, row: usize) -> Vec3 {
        self.positions
            .map_or(Vec3::new(0.0, 0.0, 0.0), |p| p[row * self.size_px.0 + col])
    }

    /// Builds the token of image `g` from its values (`None` where masked).
    #[inline]
    fn make_token(g: &ImageGeom, l: Vec3, v: Vec3, values: [Option<f32>; 3]) -> Option<PixelToken> {
        match g.kind {
            ImageKind::Pan { weights, .. } => {
                let y = values[0]?;
                Some(PixelToken {
                    features: token_features(y, None, l, v),
                    l,
                    v,
                    target: [y, 0.0, 0.0],
                    weights,
                    colour: false,
                })
            }
            ImageKind::Colour { .. } | ImageKind::Directional { .. } => {
                let scale = if matches!(g.kind, ImageKind::Directional { .. }) {
                    crate::model::measurement::white_frame_scale(l)
                } else {
                    1.0
                };
                let rgb = [values[0]? * scale, values[1]? * scale, values[2]? * scale];
                let y = LUMINANCE_WEIGHTS[0] * rgb[0]
                    + LUMINANCE_WEIGHTS[1] * rgb[1]
                    + LUMINANCE_WEIGHTS[2] * rgb[2];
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

    /// The token of image `image` at pixel (`col`, `row`), or `None` where the
    /// observation is masked (`-1`, any channel) or not finite.
    #[inline]
    #[must_use]
    pub fn token(&self, image: usize, col: usize, row: usize) -> Option<PixelToken> {
        let g = &self.images[image];
        let p = self.position(col, row);
        let (l, v) = (g.light.towards(p), g.camera.towards(p));
        let read = |x: f16| if is_valid(x) { Some(x.to_f32()) } else { None };
        let values = match (self.values, g.kind) {
            (Values::Scanner(m), ImageKind::Pan { k, .. }) => {
                [read(m.pan.get(k, col, row)), None, None]
            }
            (Values::Scanner(m), ImageKind::Colour { k }) => {
                std::array::from_fn(|c| read(m.poly.get(3 * k + c, col, row)))
            }
            (Values::Directional(d), ImageKind::Directional { k }) => {
                std::array::from_fn(|c| read(d.rgb.get(3 * k + c, col, row)))
            }
            _ => return None,
        };
        Self::make_token(g, l, v, values)
    }

    /// Calls `f` with the token of every valid observation of a pixel. Reads the
    /// pixel's values with one pass over each stack's tile (`scratch` is reused).
    pub fn for_each_token(
        &self,
        col: usize,
        row: usize,
        scratch: &mut PixelScratch,
        mut f: impl FnMut(&PixelToken),
    ) {
        let (a, b) = match self.values {
            Values::Scanner(m) => (&m.pan, Some(&m.poly)),
            Values::Directional(d) => (&d.rgb, None),
        };
        scratch.pan.resize(a.images(), f16::ZERO);
        a.pixel_into(col, row, &mut scratch.pan);
        if let Some(b) = b {
            scratch.poly.resize(b.images(), f16::ZERO);
            b.pixel_into(col, row, &mut scratch.poly);
        }
        let p = self.position(col, row);
        let read = |x: f16| if is_valid(x) { Some(x.to_f32()) } else { None };
        scratch.dirs.clear();
        scratch
            .dirs
            .extend(self.places.iter().map(|q| q.towards(p)));
        let indexed = self.image_places.len() == self.images.len();
        for (k, g) in self.images.iter().enumerate() {
            let (l, v) = if indexed {
                let [li, ci] = self.image_places[k];
                (scratch.dirs[li as usize], scratch.dirs[ci as usize])
            } else {
                (g.light.towards(p), g.camera.towards(p))
            };
            let values = match g.kind {
                ImageKind::Pan { k, .. } => [read(scratch.pan[k]), None, None],
                ImageKind::Colour { k } => std::array::from_fn(|c| read(scratch.poly[3 * k + c])),
                ImageKind::Directional { k } => {
                    std::array::from_fn(|c| read(scratch.pan[3 * k + c]))
                }
            };
            if let Some(t) = Self::make_token(g, l, v, values) {
                f(&t);
            }
        }
    }

    /// The per-pixel inputs beside the pooled tokens: the height slopes
    /// (dH/dx, dH/dy), unitless.
    #[must_use]
    pub fn slopes(&self, col: usize, row: usize) -> [f32; 2] {
        self.relief.slopes(col, row)
    }

    /// The geometric tangent of a pixel.
    #[must_use]
    pub fn tangent(&self, col: usize, row: usize) -> Vec3 {
        self.relief.tangent(col, row)
    }

    /// What the GPU encoder reads (`learned::infer::gpu`): the first stack (pan
    /// images, or a directional capture's RGB), the second (colour images;
    /// `None` for a capture) and the positions in mm (`None`: far field).
    #[must_use]
    pub fn stacks(
        &self,
    ) -> (
        &crate::io::observations::ObservationStack,
        Option<&crate::io::observations::ObservationStack>,
        Option<&[Vec3]>,
    ) {
        match self.values {
            Values::Scanner(m) => (&m.pan, Some(&m.poly), self.positions),
            Values::Directional(d) => (&d.rgb, None, self.positions),
        }
    }

    /// The confidence weight of docs/model.md#measurement-model for a token: visibility traced through
    /// the heightmap times `(n_g . l)(n_g . v)`, clamped to [0, 1].
    #[must_use]
    pub fn confidence(&self, col: usize, row: usize, l: Vec3, v: Vec3) -> f32 {
        let visible = self.relief.field().visible(col, row, l);
        crate::model::measurement::confidence(self.relief.normal(col, row), l, v, visible)
    }
}

/// Reused buffers for [`TokenSource::for_each_token`].
#[derive(Default)]
pub struct PixelScratch {
    pan: Vec<f16>,
    poly: Vec<f16>,
    dirs: Vec<Vec3>,
}
