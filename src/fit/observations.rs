//! The observations of one pixel, gathered for fitting: directions, measured
//! values and confidence weights (SPEC 3.4: `w = min(vis, max(0, (n . l)(n . v)))`,
//! the visibility traced through the heightmap with the same test the simulator
//! uses, `n` the geometric normal of the heightmap).

use crate::io::directional::{DirectionalCapture, VIEW_DIR};
use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::model::Vec3;
use crate::model::frame::geometric_normal;
use crate::model::measurement::LUMINANCE_WEIGHTS;
use crate::model::visibility::HeightField;
use crate::rerender::{Stack, observations};

/// One grey observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GreyObs {
    /// Unit direction to the light (sample frame).
    pub l: Vec3,
    /// Unit direction to the camera.
    pub v: Vec3,
    /// RGB-to-grey weights of the image.
    pub weights: [f32; 3],
    /// Measured reflectance factor.
    pub value: f32,
    /// Confidence weight.
    pub weight: f32,
    /// The measurement model's normalisation: `1 / max(eps, z . l)` for the
    /// white-frame calibrated scanner, 1 for directional captures (which hold
    /// `pi f (n . l)` once the intensities are divided out).
    pub norm: f32,
}

/// One colour observation (some channels may be invalid, weight 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourObs {
    /// Unit direction to the light.
    pub l: Vec3,
    /// Unit direction to the camera.
    pub v: Vec3,
    /// Measured RGB reflectance factor.
    pub rgb: [f32; 3],
    /// Confidence weight per channel (0 where invalid).
    pub weight: [f32; 3],
    /// As [`GreyObs::norm`].
    pub norm: f32,
}

/// Everything the fitter needs of one pixel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PixelObs {
    /// Grey observations (pan images, or luminance of colour images).
    pub grey: Vec<GreyObs>,
    /// Colour observations (poly images, or the RGB images of a capture).
    pub colour: Vec<ColourObs>,
    /// Geometric tangent from the heightmap.
    pub tangent: Vec3,
    /// Height in mm.
    pub height_mm: f32,
}

/// Where the observations come from: a scanner material or a directional capture.
pub trait ObservationSource: Sync {
    /// Width in pixels.
    fn width(&self) -> usize;
    /// Height in pixels.
    fn height(&self) -> usize;
    /// Physical size in mm (width, height).
    fn size_mm(&self) -> (f32, f32);
    /// Fills `out` with the observations of pixel (`col`, `row`).
    fn gather(&self, col: usize, row: usize, out: &mut PixelObs);
    /// The heightmap in mm (row-major), which the fit records.
    fn height_map_mm(&self) -> Vec<f32>;
    /// True where no observation of the pixel is masked (`-1`) or in a cast shadow
    /// (the pixels the accuracy goals of SPEC 7 are measured on).
    fn clean(&self, col: usize, row: usize) -> bool;
}

fn scanner_norm(l: Vec3) -> f32 {
    1.0 / l.z.max(crate::model::measurement::MIN_Z_DOT_L)
}

fn confidence(n_g: Vec3, l: Vec3, v: Vec3, visible: bool) -> f32 {
    if !visible {
        return 0.0;
    }
    (n_g.dot(l) * n_g.dot(v)).clamp(0.0, 1.0)
}

/// A scanner material prepared for fitting: geometry resolved once.
pub struct ScannerSource<'a> {
    material: &'a Material,
    obs: Vec<(Stack, usize, crate::rerender::Observation)>,
    /// Per pan image: the colour image of the same capture where the pan
    /// image's grey weights are not luminance (a colour-filtered LED, SPEC 2.1).
    filtered_colour: Vec<Option<usize>>,
    /// Per observation: which distinct LED position it is lit from. Visibility
    /// depends on the light's direction only, and the four cameras (and the
    /// colour images) share each LED, so a pixel traces each LED once.
    led_slot: Vec<usize>,
    /// Distinct LED positions.
    leds: usize,
    height_mm: Vec<f32>,
    pitch: (f32, f32),
    max_height_mm: f32,
}

/// The most distinct LEDs whose visibility [`ScannerSource::gather`] caches (the
/// scanner has 24 per rotation and five rotations).
const MAX_CACHED_LEDS: usize = 256;

impl<'a> ScannerSource<'a> {
    /// Prepares a material (its heights come from the position map's z).
    #[must_use]
    pub fn new(material: &'a Material) -> Self {
        let obs: Vec<(Stack, usize, crate::rerender::Observation)> = observations(material)
            .into_iter()
            .map(|(s, k, o, _)| (s, k, o))
            .collect();
        let mut positions: Vec<[u32; 3]> = Vec::new();
        let led_slot = obs
            .iter()
            .map(|(_, _, o)| {
                let key = o.led_mm.to_array().map(f32::to_bits);
                positions.iter().position(|p| *p == key).unwrap_or_else(|| {
                    positions.push(key);
                    positions.len() - 1
                })
            })
            .collect();
        let height_mm: Vec<f32> = material.xyz_mm.iter().map(|p| p.z).collect();
        let pitch = (
            material.info.size_mm.0 / material.width as f32,
            material.info.size_mm.1 / material.height as f32,
        );
        let max_height_mm = crate::model::visibility::max_height(&height_mm);
        let mut filtered_colour = vec![None; material.pan_names.len()];
        for (k, &idx) in material.calibration.poly2pan_indices.iter().enumerate() {
            // The loader checked that index and colour image agree (same
            // camera, LED and rotation); only images with other weights matter.
            if k < material.poly_names.len()
                && let Some(slot) = idx.checked_sub(1).and_then(|j| filtered_colour.get_mut(j))
                && material.pan_weights[idx - 1] != LUMINANCE_WEIGHTS
            {
                *slot = Some(k);
            }
        }
        Self {
            material,
            obs,
            filtered_colour,
            led_slot,
            leds: positions.len(),
            height_mm,
            pitch,
            max_height_mm,
        }
    }
}

impl ObservationSource for ScannerSource<'_> {
    fn height_map_mm(&self) -> Vec<f32> {
        self.height_mm.clone()
    }

    fn clean(&self, col: usize, row: usize) -> bool {
        let m = self.material;
        let p = m.xyz_mm[row * m.width + col];
        let field = HeightField::with_max(
            &self.height_mm,
            m.width,
            self.pitch.0,
            self.pitch.1,
            self.max_height_mm,
        );
        self.obs.iter().all(|(stack, k, o)| {
            let value = match stack {
                Stack::Pan => m.pan.get(*k, col, row),
                Stack::Poly => m.poly.get(*k, col, row),
            };
            is_valid(value) && field.visible(col, row, (o.led_mm - p).normalize())
        })
    }

    fn width(&self) -> usize {
        self.material.width
    }

    fn height(&self) -> usize {
        self.material.height
    }

    fn size_mm(&self) -> (f32, f32) {
        self.material.info.size_mm
    }

    fn gather(&self, col: usize, row: usize, out: &mut PixelObs) {
        out.grey.clear();
        out.colour.clear();
        let m = self.material;
        let w = m.width;
        let i = row * w + col;
        let p = m.xyz_mm[i];
        let field = HeightField::with_max(
            &self.height_mm,
            w,
            self.pitch.0,
            self.pitch.1,
            self.max_height_mm,
        );
        let n_g = geometric_normal(&self.height_mm, w, col, row, self.pitch.0, self.pitch.1);
        out.tangent =
            crate::model::frame::geometric_tangent(&self.height_mm, w, col, row, self.pitch.0);
        out.height_mm = self.height_mm[i];
        let mut colour_slot: Option<(usize, usize)> = None; // (colour image, index in out.colour)
        // Visibility per distinct LED: 0 not traced yet, 1 visible, 2 blocked.
        let mut traced = [0u8; MAX_CACHED_LEDS];
        let cache = self.leds <= MAX_CACHED_LEDS;
        let mut visible = |slot: usize, l: Vec3| {
            if !cache {
                return field.visible(col, row, l);
            }
            if traced[slot] == 0 {
                traced[slot] = if field.visible(col, row, l) { 1 } else { 2 };
            }
            traced[slot] == 1
        };
        for ((stack, k, o), &slot) in self.obs.iter().zip(&self.led_slot) {
            let l = (o.led_mm - p).normalize();
            let v = (o.camera_mm - p).normalize();
            match stack {
                Stack::Pan => {
                    let value = m.pan.get(*k, col, row);
                    if !is_valid(value) {
                        continue;
                    }
                    // The grey stage fits luminance. A pan image taken under a
                    // colour-filtered LED holds its filter's weighted sum of
                    // RGB instead, which on a coloured material differs from
                    // luminance by a factor (0.58 on a reddish stone under a
                    // blue filter): take the luminance of its colour image.
                    let (value, weights) = match self.filtered_colour[*k] {
                        None => (value.to_f32(), o.weights),
                        Some(c) => {
                            let rgb = [0, 1, 2].map(|ch| m.poly.get(3 * c + ch, col, row));
                            if !rgb.iter().all(|&x| is_valid(x)) {
                                continue;
                            }
                            let lum = LUMINANCE_WEIGHTS
                                .iter()
                                .zip(rgb)
                                .map(|(w, x)| w * x.to_f32())
                                .sum();
                            (lum, LUMINANCE_WEIGHTS)
                        }
                    };
                    let weight = confidence(n_g, l, v, visible(slot, l));
                    out.grey.push(GreyObs {
                        l,
                        v,
                        weights,
                        value,
                        weight,
                        norm: scanner_norm(l),
                    });
                }
                Stack::Poly => {
                    let image = k / 3;
                    let c = o.colour.unwrap_or(0);
                    let value = m.poly.get(*k, col, row);
                    let idx = match colour_slot {
                        Some((img, idx)) if img == image => idx,
                        _ => {
                            let vis = visible(slot, l);
                            let wgt = confidence(n_g, l, v, vis);
                            out.colour.push(ColourObs {
                                l,
                                v,
                                rgb: [0.0; 3],
                                weight: [wgt; 3],
                                norm: scanner_norm(l),
                            });
                            let idx = out.colour.len() - 1;
                            colour_slot = Some((image, idx));
                            idx
                        }
                    };
                    let obs = &mut out.colour[idx];
                    if is_valid(value) {
                        obs.rgb[c] = value.to_f32();
                    } else {
                        obs.weight[c] = 0.0;
                    }
                }
            }
        }
    }
}

/// A directional-light capture prepared for fitting (flat: no heightmap, so
/// every observation is visible; the mask has already invalidated pixels).
pub struct DirectionalSource<'a> {
    capture: &'a DirectionalCapture,
    /// Physical size to record in the fit (captures carry none).
    pub size_mm: (f32, f32),
}

impl<'a> DirectionalSource<'a> {
    /// Wraps a capture; the fit's physical size is one mm per pixel.
    #[must_use]
    pub fn new(capture: &'a DirectionalCapture) -> Self {
        Self {
            capture,
            size_mm: (capture.width as f32, capture.height as f32),
        }
    }
}

impl ObservationSource for DirectionalSource<'_> {
    fn height_map_mm(&self) -> Vec<f32> {
        vec![0.0; self.capture.width * self.capture.height]
    }

    fn clean(&self, col: usize, row: usize) -> bool {
        self.capture.mask[row * self.capture.width + col]
    }

    fn width(&self) -> usize {
        self.capture.width
    }

    fn height(&self) -> usize {
        self.capture.height
    }

    fn size_mm(&self) -> (f32, f32) {
        self.size_mm
    }

    fn gather(&self, col: usize, row: usize, out: &mut PixelObs) {
        out.grey.clear();
        out.colour.clear();
        out.tangent = Vec3::new(1.0, 0.0, 0.0);
        out.height_mm = 0.0;
        let c = self.capture;
        for (k, &l) in c.light_dirs.iter().enumerate() {
            let mut rgb = [0.0f32; 3];
            let mut wgt = [0.0f32; 3];
            let w0 = confidence(Vec3::Z, l, VIEW_DIR, true);
            for ch in 0..3 {
                let v = c.rgb.get(3 * k + ch, col, row);
                if is_valid(v) {
                    rgb[ch] = v.to_f32();
                    wgt[ch] = w0;
                }
            }
            if wgt.iter().all(|&x| x > 0.0) {
                let lum = crate::model::measurement::LUMINANCE_WEIGHTS;
                let value = lum[0] * rgb[0] + lum[1] * rgb[1] + lum[2] * rgb[2];
                out.grey.push(GreyObs {
                    l,
                    v: VIEW_DIR,
                    weights: lum,
                    value,
                    weight: w0,
                    norm: 1.0,
                });
            }
            out.colour.push(ColourObs {
                l,
                v: VIEW_DIR,
                rgb,
                weight: wgt,
                norm: 1.0,
            });
        }
    }
}
