//! The observations of one pixel, gathered for fitting: directions, measured
//! values and confidence weights (docs/model.md#measurement-model: `w = min(vis, max(0, (n . l)(n . v)))`,
//! the visibility traced through the heightmap with the same test the simulator
//! uses, `n` the geometric normal of the heightmap).

use crate::io::directional::{DirectionalCapture, VIEW_DIR};
use crate::io::images::{MeasuredImage, Stack, observations};
use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::model::Vec3;
use crate::model::measurement::LUMINANCE_WEIGHTS;
use crate::model::measurement::{confidence, white_frame_scale};
use crate::model::visibility::Relief;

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
    /// Weight in least-squares sums: the confidence (docs/model.md#measurement-model) times `count`.
    pub weight: f32,
    /// How many observations this one stands for: 1, or more in a subset
    /// ([`PixelObs::subsample_into`]). Weighted sums use `weight` as it is;
    /// the reference fit's robust loss takes the confidence (`weight / count`)
    /// inside its argument and `count` outside, so a subset's robust cost
    /// estimates the full one too.
    pub count: f32,
    /// The measurement model's normalisation: `1 / max(eps, z . l)` for the
    /// white-frame calibrated scanner, 1 for directional captures (which hold
    /// `pi f (n . l)` once the intensities are divided out).
    pub norm: f32,
    /// The sample clipped at the sensor: `value` is its clip level, a lower
    /// bound (docs/fitting.md#clipped-samples). The fits penalise a prediction
    /// only where it falls below it.
    pub clipped: bool,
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
    /// Per channel: it clipped, `rgb` holds its clip level (a lower bound).
    pub clipped: [bool; 3],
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

/// The golden ratio's fractional part: consecutive multiples mod 1 spread
/// evenly over [0, 1) for any length, with no period.
const GOLDEN: f32 = 0.618_034;

impl PixelObs {
    /// The grey observations that are measurements (the clipped ones, lower
    /// bounds, left out): what a fit's starts are searched on, since a clip
    /// level reads as a dimmer highlight than the one that clipped. Borrowed
    /// where nothing clipped.
    #[must_use]
    pub fn unclipped_grey(&self) -> std::borrow::Cow<'_, [GreyObs]> {
        if self.grey.iter().any(|o| o.clipped) {
            self.grey.iter().filter(|o| !o.clipped).copied().collect()
        } else {
            std::borrow::Cow::Borrowed(&self.grey)
        }
    }

    /// An importance-weighted subset of the grey observations for the cheap
    /// stages of a fit (the learned fit's lobe search and polish): the
    /// `keep_brightest` brightest (a narrow highlight lives in a few of them)
    /// always, and about one in `stride` of the rest, chosen by a golden-ratio
    /// sequence started at `phase` (in [0, 1); vary it per pixel) so that no
    /// periodic order of the images (cameras, LED rings) aliases with the
    /// choice, their weights and counts scaled so that the subset's total weight
    /// equals the rest's: a weighted least-squares cost over the subset, or the
    /// reference fit's robust cost, estimates the cost over all of them. Colour observations, tangent and height are copied.
    /// With `stride <= 1`, or too few observations to gain, `out` is a copy.
    pub fn subsample_into(&self, keep_brightest: usize, stride: usize, phase: f32, out: &mut Self) {
        out.colour.clone_from(&self.colour);
        out.tangent = self.tangent;
        out.height_mm = self.height_mm;
        out.grey.clear();
        let n = self.grey.len();
        if stride <= 1 || n <= keep_brightest + 2 * stride {
            out.grey.extend_from_slice(&self.grey);
            return;
        }
        // Per-thread buffers: this runs once per pixel of the learned fit.
        thread_local! {
            static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<u8>)> =
                const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
        }
        SCRATCH.with(|s| {
            let (values, role) = &mut *s.borrow_mut();
            self.subsample_with(keep_brightest, stride, phase, out, values, role);
        });
    }

    fn subsample_with(
        &self,
        keep_brightest: usize,
        stride: usize,
        phase: f32,
        out: &mut Self,
        values: &mut Vec<f32>,
        role: &mut Vec<u8>,
    ) {
        let n = self.grey.len();
        // The value below which an observation is not among the brightest
        // measured ones. Clipped samples (lower bounds where a highlight
        // clipped) are all kept besides: they take no place of a measurement.
        values.clear();
        values.extend(self.grey.iter().map(|o| {
            if o.clipped {
                f32::NEG_INFINITY
            } else {
                o.value
            }
        }));
        let cut = if keep_brightest == 0 {
            f32::INFINITY
        } else {
            let (_, v, _) = values.select_nth_unstable_by(n - keep_brightest, f32::total_cmp);
            *v
        };
        let fraction = 1.0 / stride as f32;
        // Pass 1 decides (brightest, chosen from the rest) and sums the rest's
        // weights; pass 2 writes, with the chosen ones' weights scaled.
        let mut brightest = 0usize;
        let mut rest = 0usize;
        let (mut rest_weight, mut chosen_weight) = (0.0f64, 0.0f64);
        role.clear();
        role.extend(self.grey.iter().map(|o| {
            if o.clipped {
                return 2;
            }
            if o.value >= cut && brightest < keep_brightest {
                brightest += 1;
                return 2;
            }
            rest_weight += f64::from(o.weight);
            let u = (phase + rest as f32 * GOLDEN).fract();
            rest += 1;
            if u < fraction {
                chosen_weight += f64::from(o.weight);
                1
            } else {
                0
            }
        }));
        let scale = if chosen_weight > 0.0 {
            (rest_weight / chosen_weight) as f32
        } else {
            0.0
        };
        for (o, &r) in self.grey.iter().zip(role.iter()) {
            match r {
                2 => out.grey.push(*o),
                1 => out.grey.push(GreyObs {
                    weight: o.weight * scale,
                    count: o.count * scale,
                    ..*o
                }),
                _ => {}
            }
        }
    }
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
    /// (the pixels the accuracy goals of docs/fitting.md#accuracy-goals are measured on).
    fn clean(&self, col: usize, row: usize) -> bool;
}

/// A scanner material prepared for fitting: geometry resolved once.
pub struct ScannerSource<'a> {
    material: &'a Material,
    obs: Vec<MeasuredImage>,
    /// Per pan image: the colour image of the same capture where the pan
    /// image's grey weights are not luminance (a colour-filtered LED, docs/formats.md#scanner-layout).
    filtered_colour: Vec<Option<usize>>,
    /// Per observation: which distinct LED position it is lit from. Visibility
    /// depends on the light's direction only, and the four cameras (and the
    /// colour images) share each LED, so a pixel traces each LED once.
    led_slot: Vec<usize>,
    /// Distinct LED positions.
    leds: usize,
    relief: Relief,
}

/// The most distinct LEDs whose visibility [`ScannerSource::gather`] caches (the
/// scanner has 24 per rotation and five rotations).
const MAX_CACHED_LEDS: usize = 256;

impl<'a> ScannerSource<'a> {
    /// Prepares a material (its heights come from the position map's z).
    #[must_use]
    pub fn new(material: &'a Material) -> Self {
        let obs = observations(material);
        let mut positions: Vec<[u32; 3]> = Vec::new();
        let led_slot = obs
            .iter()
            .map(|o| {
                let key = o.geometry.led_mm.to_array().map(f32::to_bits);
                positions.iter().position(|p| *p == key).unwrap_or_else(|| {
                    positions.push(key);
                    positions.len() - 1
                })
            })
            .collect();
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
            relief: material.relief(),
        }
    }
}

impl ObservationSource for ScannerSource<'_> {
    fn height_map_mm(&self) -> Vec<f32> {
        self.relief.height_mm.clone()
    }

    fn clean(&self, col: usize, row: usize) -> bool {
        let m = self.material;
        let p = m.xyz_mm[row * m.width + col];
        let field = self.relief.field();
        self.obs.iter().all(|o| {
            let value = o.stack.of(m).get(o.index, col, row);
            is_valid(value) && field.visible(col, row, (o.geometry.led_mm - p).normalize())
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
        let field = self.relief.field();
        let n_g = self.relief.normal(col, row);
        out.tangent = self.relief.tangent(col, row);
        out.height_mm = self.relief.height_mm[i];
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
        for (image, &slot) in self.obs.iter().zip(&self.led_slot) {
            let (stack, k, o) = (image.stack, &image.index, &image.geometry);
            let l = (o.led_mm - p).normalize();
            let v = (o.camera_mm - p).normalize();
            match stack {
                // No fit reads the linear light source (its never-fitted test).
                Stack::Lls => {}
                Stack::Pan => {
                    let value = m.pan.get(*k, col, row);
                    let clip = if is_valid(value) {
                        None
                    } else {
                        match m.pan_clipped.level(*k, col, row) {
                            // A colour-filtered image's luminance needs all
                            // three channels: a clipped one is left out.
                            Some(level) if self.filtered_colour[*k].is_none() => Some(level),
                            _ => continue,
                        }
                    };
                    // The grey stage fits luminance. A pan image taken under a
                    // colour-filtered LED holds its filter's weighted sum of
                    // RGB instead, which on a coloured material differs from
                    // luminance by a factor (0.58 on a reddish stone under a
                    // blue filter): take the luminance of its colour image.
                    let (value, weights) = match self.filtered_colour[*k] {
                        None => (clip.unwrap_or_else(|| value.to_f32()), o.weights),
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
                        count: 1.0,
                        norm: white_frame_scale(l),
                        clipped: clip.is_some(),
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
                                norm: white_frame_scale(l),
                                clipped: [false; 3],
                            });
                            let idx = out.colour.len() - 1;
                            colour_slot = Some((image, idx));
                            idx
                        }
                    };
                    let obs = &mut out.colour[idx];
                    if is_valid(value) {
                        obs.rgb[c] = value.to_f32();
                    } else if let Some(level) = m.poly_clipped.level(*k, col, row) {
                        obs.rgb[c] = level;
                        obs.clipped[c] = true;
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
            let mut clipped = [false; 3];
            let w0 = confidence(Vec3::Z, l, VIEW_DIR, true);
            for ch in 0..3 {
                let v = c.rgb.get(3 * k + ch, col, row);
                if is_valid(v) {
                    rgb[ch] = v.to_f32();
                    wgt[ch] = w0;
                } else if let Some(level) = c.rgb_clipped.level(3 * k + ch, col, row) {
                    rgb[ch] = level;
                    wgt[ch] = w0;
                    clipped[ch] = true;
                }
            }
            if wgt.iter().all(|&x| x > 0.0) {
                // With a clipped channel the luminance is a lower bound too.
                let lum = crate::model::measurement::LUMINANCE_WEIGHTS;
                let value = lum[0] * rgb[0] + lum[1] * rgb[1] + lum[2] * rgb[2];
                out.grey.push(GreyObs {
                    l,
                    v: VIEW_DIR,
                    weights: lum,
                    value,
                    weight: w0,
                    count: 1.0,
                    norm: 1.0,
                    clipped: clipped.iter().any(|&x| x),
                });
            }
            out.colour.push(ColourObs {
                l,
                v: VIEW_DIR,
                rgb,
                weight: wgt,
                norm: 1.0,
                clipped,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 400 observations in the order of a rig with 8 cameras per LED: camera
    /// `k % 8`, value rising with a highlight on a few LEDs.
    fn rig() -> PixelObs {
        let grey = (0..400)
            .map(|k| {
                let led = k / 8;
                let camera = k % 8;
                let highlight = if (20..26).contains(&led) { 5.0 } else { 0.0 };
                GreyObs {
                    l: Vec3::new(0.1 * led as f32, 0.0, 1.0).normalize(),
                    v: Vec3::new(0.0, 0.1 * camera as f32, 1.0).normalize(),
                    weights: LUMINANCE_WEIGHTS,
                    value: 0.2 + 0.001 * k as f32 + highlight,
                    weight: 0.5 + 0.05 * camera as f32,
                    count: 1.0,
                    norm: 1.0,
                    clipped: false,
                }
            })
            .collect();
        PixelObs {
            grey,
            colour: Vec::new(),
            tangent: Vec3::new(1.0, 0.0, 0.0),
            height_mm: 0.0,
        }
    }

    #[test]
    fn subsample_keeps_the_brightest_and_the_rest_weight() {
        let px = rig();
        let mut sub = PixelObs::default();
        px.subsample_into(48, 8, 0.3, &mut sub);
        // 48 brightest (the 48 highlight observations) and about 352 / 8 more.
        let n = sub.grey.len();
        assert!((48 + 40..=48 + 48).contains(&n), "{n}");
        let bright: Vec<_> = sub.grey.iter().filter(|o| o.value > 4.0).collect();
        assert_eq!(bright.len(), 48);
        for o in &bright {
            assert!(px.grey.contains(o), "a brightest observation changed");
        }
        // The rest's total weight is preserved by the scaling.
        let rest = |p: &PixelObs| {
            p.grey
                .iter()
                .filter(|o| o.value <= 4.0)
                .map(|o| f64::from(o.weight))
                .sum::<f64>()
        };
        assert!((rest(&sub) / rest(&px) - 1.0).abs() < 1e-5);
        // No camera is left out (the choice does not alias with the order).
        for camera in 0..8 {
            let seen = sub
                .grey
                .iter()
                .filter(|o| o.value <= 4.0)
                .filter(|o| (o.v.y / o.v.z / 0.1 - camera as f32).abs() < 0.01)
                .count();
            assert!((2..=10).contains(&seen), "camera {camera}: {seen}");
        }
        // A weighted sum over the subset estimates the sum over all.
        let sum = |p: &PixelObs| {
            p.grey
                .iter()
                .map(|o| f64::from(o.weight) * f64::from(o.l.x).powi(2))
                .sum::<f64>()
        };
        assert!(
            (sum(&sub) / sum(&px) - 1.0).abs() < 0.05,
            "{} vs {}",
            sum(&sub),
            sum(&px)
        );
        // Another phase picks another subset.
        let mut other = PixelObs::default();
        px.subsample_into(48, 8, 0.8, &mut other);
        assert_ne!(other.grey, sub.grey);
    }

    #[test]
    fn subsample_with_stride_one_or_few_observations_copies() {
        let px = rig();
        let mut sub = PixelObs::default();
        px.subsample_into(48, 1, 0.3, &mut sub);
        assert_eq!(sub, px);
        let few = PixelObs {
            grey: px.grey[..60].to_vec(),
            ..px.clone()
        };
        few.subsample_into(48, 8, 0.3, &mut sub);
        assert_eq!(sub, few);
    }
}
