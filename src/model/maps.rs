//! The 13 parameter maps of an SVBRDF fit (docs/model.md#parameter-maps), row 0 at the top.

use super::frame::{LocalFrame, geometric_tangent, normal_from_xy};
use super::measurement::Surface;
use super::vec3::Vec3;
use super::ward::{SIGMA_MAX, SIGMA_MIN, WardParams};

/// Names of the maps, in the order of docs/formats.md#maps-folder, for messages and file names.
pub const MAP_NAMES: [&str; 7] = [
    "diffuse_albedo",
    "specular_albedo",
    "fresnel_f0",
    "sigma",
    "normal",
    "anisotropy_angle",
    "height",
];

/// A full set of parameter maps, one value set per pixel, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct SvbrdfMaps {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Physical width of the sample in mm.
    pub width_mm: f32,
    /// Physical height of the sample in mm.
    pub height_mm: f32,
    /// Diffuse albedo a_d (linear RGB).
    pub diffuse: Vec<[f32; 3]>,
    /// Specular albedo a_s (linear RGB).
    pub specular: Vec<[f32; 3]>,
    /// Fresnel F0.
    pub f0: Vec<f32>,
    /// Ward (sigma_x, sigma_y).
    pub sigma: Vec<[f32; 2]>,
    /// Unit shading normal in the sample frame.
    pub normal: Vec<[f32; 3]>,
    /// Anisotropy angle alpha in radians.
    pub alpha: Vec<f32>,
    /// Height H in mm.
    pub height_map_mm: Vec<f32>,
    /// 1 where the fit is valid, 0 where it is not; `None` means valid everywhere.
    pub validity: Option<Vec<f32>>,
    /// How sure the fit is of each parameter, per pixel (the reference fit's
    /// and the learned fit's polish; `None` for fits that have none: the
    /// network alone, a vendor AxF, ground truth, fits written before).
    pub uncertainty: Option<Vec<ParamSigma>>,
    /// How sure the colour solve is of each albedo, per pixel: the standard
    /// deviations of a_d R, G, B and of a_s F0 R, G, B
    /// ([`COLOUR_SIGMA_NAMES`]); `None` where the fit has none.
    pub colour_uncertainty: Option<Vec<[f32; 6]>>,
}

/// The channel names of `colour_uncertainty.exr`, in the order of
/// [`SvbrdfMaps::colour_uncertainty`]'s entries.
pub const COLOUR_SIGMA_NAMES: [&str; 6] = [
    "diffuse_R",
    "diffuse_G",
    "diffuse_B",
    "specular_R",
    "specular_G",
    "specular_B",
];

/// The standard deviations of one pixel's fitted parameters
/// (docs/fitting.md#uncertainty), in the units a scientist reads them in. A
/// value the data does not constrain is capped at [`ParamSigma::CAP`]'s.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParamSigma {
    /// The larger axis of the shading normal's cone, degrees.
    pub normal_deg: f32,
    /// Of ln sigma_x.
    pub ln_sigma_x: f32,
    /// Of ln sigma_y.
    pub ln_sigma_y: f32,
    /// Of a_s x F0 (grey).
    pub specular: f32,
    /// Of a_d (grey).
    pub diffuse: f32,
    /// Of F0.
    pub f0: f32,
    /// Of the anisotropy angle, degrees.
    pub alpha_deg: f32,
}

impl ParamSigma {
    /// The channel names of `uncertainty.exr`, in [`ParamSigma::to_array`]'s order.
    pub const NAMES: [&'static str; 7] = [
        "normal_deg",
        "ln_sigma_x",
        "ln_sigma_y",
        "specular",
        "diffuse",
        "f0",
        "alpha_deg",
    ];

    /// The largest value of each: "the data does not constrain this" (a
    /// normal anywhere in the hemisphere, a lobe width unknown by a factor of
    /// e^10, an albedo or F0 anywhere in its range, any anisotropy angle).
    pub const CAP: Self = Self {
        normal_deg: 90.0,
        ln_sigma_x: 10.0,
        ln_sigma_y: 10.0,
        specular: 1.0,
        diffuse: 1.0,
        f0: 1.0,
        alpha_deg: 90.0,
    };

    /// As an array in [`ParamSigma::NAMES`]' order.
    #[must_use]
    pub fn to_array(self) -> [f32; 7] {
        [
            self.normal_deg,
            self.ln_sigma_x,
            self.ln_sigma_y,
            self.specular,
            self.diffuse,
            self.f0,
            self.alpha_deg,
        ]
    }

    /// From an array in [`ParamSigma::NAMES`]' order.
    #[must_use]
    pub fn from_array(a: [f32; 7]) -> Self {
        Self {
            normal_deg: a[0],
            ln_sigma_x: a[1],
            ln_sigma_y: a[2],
            specular: a[3],
            diffuse: a[4],
            f0: a[5],
            alpha_deg: a[6],
        }
    }

    /// Every value that is not finite, negative or above its cap set to the
    /// cap (never NaN in a map).
    #[must_use]
    pub fn capped(self) -> Self {
        let cap = Self::CAP.to_array();
        let mut a = self.to_array();
        for (v, c) in a.iter_mut().zip(cap) {
            if !(v.is_finite() && *v >= 0.0 && *v <= c) {
                *v = c;
            }
        }
        Self::from_array(a)
    }
}

/// A problem found by [`SvbrdfMaps::check`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MapProblem {
    /// A map has a different number of pixels than width x height.
    #[error("map {map} has {found} pixels, expected {expected} ({width} x {height})")]
    SizeMismatch {
        /// Which map.
        map: &'static str,
        /// Pixels found.
        found: usize,
        /// Pixels expected.
        expected: usize,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// NaN or infinity in a map.
    #[error("map {map} holds a non-finite value at pixel (col {col}, row {row})")]
    NonFinite {
        /// Which map.
        map: &'static str,
        /// Column.
        col: usize,
        /// Row.
        row: usize,
    },
    /// A value outside docs/model.md#parameter-maps's range.
    #[error("map {map} holds {value} at pixel (col {col}, row {row}), expected {expected}")]
    OutOfRange {
        /// Which map.
        map: &'static str,
        /// The value.
        value: f32,
        /// Column.
        col: usize,
        /// Row.
        row: usize,
        /// The allowed range in words.
        expected: &'static str,
    },
}

impl SvbrdfMaps {
    /// Constant maps: a flat, uniform material (useful for tests and defaults).
    #[must_use]
    pub fn uniform(
        width: usize,
        height: usize,
        width_mm: f32,
        height_mm: f32,
        p: &WardParams,
    ) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            width_mm,
            height_mm,
            diffuse: vec![p.diffuse; n],
            specular: vec![p.specular; n],
            f0: vec![p.f0; n],
            sigma: vec![[p.sigma_x, p.sigma_y]; n],
            normal: vec![[0.0, 0.0, 1.0]; n],
            alpha: vec![0.0; n],
            height_map_mm: vec![0.0; n],
            validity: None,
            uncertainty: None,
            colour_uncertainty: None,
        }
    }

    /// Placeholder maps for a fit that has not produced values yet: neutral,
    /// in-range parameters and validity 0 everywhere.
    #[must_use]
    pub fn unfitted(width: usize, height: usize, width_mm: f32, height_mm: f32) -> Self {
        let neutral = WardParams {
            diffuse: [0.0; 3],
            specular: [0.0; 3],
            f0: 0.04,
            sigma_x: 0.3,
            sigma_y: 0.3,
        };
        let mut m = Self::uniform(width, height, width_mm, height_mm, &neutral);
        m.validity = Some(vec![0.0; width * height]);
        m
    }

    /// Marks every pixel with a value that is not finite (a damaged model, a
    /// degenerate solve) invalid, with the neutral values of
    /// [`SvbrdfMaps::unfitted`] in place of its numbers, so the maps can be
    /// written and shown. Returns how many pixels it marked.
    pub fn invalidate_non_finite(&mut self) -> usize {
        let n = self.len();
        let mut marked = 0;
        for i in 0..n {
            let finite = self.diffuse[i].iter().all(|x| x.is_finite())
                && self.specular[i].iter().all(|x| x.is_finite())
                && self.f0[i].is_finite()
                && self.sigma[i].iter().all(|x| x.is_finite())
                && self.normal[i].iter().all(|x| x.is_finite())
                && self.alpha[i].is_finite();
            if finite {
                continue;
            }
            marked += 1;
            self.diffuse[i] = [0.0; 3];
            self.specular[i] = [0.0; 3];
            self.f0[i] = 0.04;
            self.sigma[i] = [0.3, 0.3];
            self.normal[i] = [0.0, 0.0, 1.0];
            self.alpha[i] = 0.0;
            self.validity.get_or_insert_with(|| vec![1.0; n])[i] = 0.0;
        }
        if !self.height_map_mm.iter().all(|h| h.is_finite()) {
            for h in &mut self.height_map_mm {
                if !h.is_finite() {
                    *h = 0.0;
                }
            }
        }
        marked
    }

    /// Pixel pitch along x in mm.
    #[must_use]
    pub fn pitch_x_mm(&self) -> f32 {
        self.width_mm / self.width as f32
    }

    /// Pixel pitch along y in mm.
    #[must_use]
    pub fn pitch_y_mm(&self) -> f32 {
        self.height_mm / self.height as f32
    }

    /// Number of pixels.
    #[must_use]
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// True for a 0 x 0 map set.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The BRDF parameters of pixel `i` (row-major index).
    #[inline]
    #[must_use]
    pub fn ward(&self, i: usize) -> WardParams {
        WardParams {
            diffuse: self.diffuse[i],
            specular: self.specular[i],
            f0: self.f0[i],
            sigma_x: self.sigma[i][0],
            sigma_y: self.sigma[i][1],
        }
    }

    /// The local frame of pixel `i` from the heightmap, shading normal and alpha.
    #[inline]
    #[must_use]
    pub fn frame(&self, i: usize) -> LocalFrame {
        let (col, row) = (i % self.width, i / self.width);
        let t_g = geometric_tangent(&self.height_map_mm, self.width, col, row, self.pitch_x_mm());
        let n = self.normal[i];
        // Re-normalise: maps read from files may carry rounding.
        let n_s = normal_from_xy(n[0], n[1]);
        LocalFrame::new(t_g, n_s, self.alpha[i])
    }

    /// The full appearance of pixel `i`.
    #[inline]
    #[must_use]
    pub fn surface(&self, i: usize) -> Surface {
        Surface {
            brdf: self.ward(i),
            frame: self.frame(i),
        }
    }

    /// True where the fit is valid.
    #[inline]
    #[must_use]
    pub fn is_valid(&self, i: usize) -> bool {
        self.validity.as_ref().is_none_or(|v| v[i] > 0.5)
    }

    /// The largest RGB value of the diffuse albedo over valid pixels: docs/metrics.md#mad-and-rmse's
    /// normaliser N.
    #[must_use]
    pub fn max_diffuse(&self) -> f32 {
        let mut m = 0.0f32;
        for (i, d) in self.diffuse.iter().enumerate() {
            if self.is_valid(i) {
                m = m.max(d[0]).max(d[1]).max(d[2]);
            }
        }
        m
    }

    /// Checks sizes, finiteness and docs/model.md#parameter-maps's ranges. Invalid pixels (validity 0)
    /// must still be finite but are not range-checked.
    pub fn check(&self) -> Result<(), MapProblem> {
        let n = self.len();
        let sizes: [(&'static str, usize); 7] = [
            ("diffuse_albedo", self.diffuse.len()),
            ("specular_albedo", self.specular.len()),
            ("fresnel_f0", self.f0.len()),
            ("sigma", self.sigma.len()),
            ("normal", self.normal.len()),
            ("anisotropy_angle", self.alpha.len()),
            ("height", self.height_map_mm.len()),
        ];
        for (map, found) in sizes {
            if found != n {
                return Err(MapProblem::SizeMismatch {
                    map,
                    found,
                    expected: n,
                    width: self.width,
                    height: self.height,
                });
            }
        }
        if let Some(u) = &self.colour_uncertainty {
            if u.len() != n {
                return Err(MapProblem::SizeMismatch {
                    map: "colour_uncertainty",
                    found: u.len(),
                    expected: n,
                    width: self.width,
                    height: self.height,
                });
            }
            if let Some(i) = u
                .iter()
                .position(|s| s.iter().any(|v| !v.is_finite() || *v < 0.0))
            {
                return Err(MapProblem::NonFinite {
                    map: "colour_uncertainty",
                    col: i % self.width.max(1),
                    row: i / self.width.max(1),
                });
            }
        }
        if let Some(u) = &self.uncertainty {
            if u.len() != n {
                return Err(MapProblem::SizeMismatch {
                    map: "uncertainty",
                    found: u.len(),
                    expected: n,
                    width: self.width,
                    height: self.height,
                });
            }
            if let Some(i) = u
                .iter()
                .position(|s| s.to_array().iter().any(|v| !v.is_finite() || *v < 0.0))
            {
                return Err(MapProblem::NonFinite {
                    map: "uncertainty",
                    col: i % self.width.max(1),
                    row: i / self.width.max(1),
                });
            }
        }
        if let Some(v) = &self.validity
            && v.len() != n
        {
            return Err(MapProblem::SizeMismatch {
                map: "validity",
                found: v.len(),
                expected: n,
                width: self.width,
                height: self.height,
            });
        }
        let w = self.width;
        let at = |i: usize| (i % w, i / w);
        for i in 0..n {
            let (col, row) = at(i);
            let values: [(&'static str, &[f32]); 7] = [
                ("diffuse_albedo", &self.diffuse[i]),
                ("specular_albedo", &self.specular[i]),
                ("fresnel_f0", std::slice::from_ref(&self.f0[i])),
                ("sigma", &self.sigma[i]),
                ("normal", &self.normal[i]),
                ("anisotropy_angle", std::slice::from_ref(&self.alpha[i])),
                ("height", std::slice::from_ref(&self.height_map_mm[i])),
            ];
            for (map, vals) in values {
                if vals.iter().any(|x| !x.is_finite()) {
                    return Err(MapProblem::NonFinite { map, col, row });
                }
            }
            if !self.is_valid(i) {
                continue;
            }
            let range = |map, value: f32, ok: bool, expected| {
                if ok {
                    Ok(())
                } else {
                    Err(MapProblem::OutOfRange {
                        map,
                        value,
                        col,
                        row,
                        expected,
                    })
                }
            };
            for &d in &self.diffuse[i] {
                range("diffuse_albedo", d, (0.0..=1.0).contains(&d), "[0, 1]")?;
            }
            for &s in &self.specular[i] {
                range("specular_albedo", s, s >= 0.0, ">= 0")?;
            }
            let f0 = self.f0[i];
            range("fresnel_f0", f0, f0 > 0.0 && f0 < 1.0, "(0, 1)")?;
            for &s in &self.sigma[i] {
                // Allow the boundary itself and float rounding around it.
                range(
                    "sigma",
                    s,
                    (SIGMA_MIN * 0.999..=SIGMA_MAX * 1.001).contains(&s),
                    "[0.01, 1]",
                )?;
            }
            let nz = self.normal[i][2];
            range("normal", nz, nz > 0.0, "z > 0")?;
        }
        Ok(())
    }

    /// The position of pixel centre (`col`, `row`) on the nominal flat sample in mm,
    /// origin at the sample's centre (x right, y up), z the height.
    #[must_use]
    pub fn nominal_position_mm(&self, col: usize, row: usize) -> Vec3 {
        let x = (col as f32 + 0.5 - self.width as f32 * 0.5) * self.pitch_x_mm();
        let y = (self.height as f32 * 0.5 - row as f32 - 0.5) * self.pitch_y_mm();
        Vec3::new(x, y, self.height_map_mm[row * self.width + col])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SvbrdfMaps {
        let p = WardParams {
            diffuse: [0.3; 3],
            specular: [1.0; 3],
            f0: 0.04,
            sigma_x: 0.2,
            sigma_y: 0.3,
        };
        SvbrdfMaps::uniform(4, 3, 4.0, 3.0, &p)
    }

    #[test]
    fn check_accepts_valid_and_names_problems() {
        let mut m = sample();
        assert_eq!(m.check(), Ok(()));
        m.f0[5] = f32::NAN;
        assert_eq!(
            m.check(),
            Err(MapProblem::NonFinite {
                map: "fresnel_f0",
                col: 1,
                row: 1
            })
        );
        let mut m = sample();
        m.sigma.pop();
        assert!(matches!(
            m.check(),
            Err(MapProblem::SizeMismatch { map: "sigma", .. })
        ));
        let mut m = sample();
        m.diffuse[0][1] = 1.5;
        assert!(matches!(
            m.check(),
            Err(MapProblem::OutOfRange {
                map: "diffuse_albedo",
                ..
            })
        ));
        // Invalid pixels are not range-checked but must be finite.
        m.validity = Some(vec![1.0; 12]);
        m.validity.as_mut().unwrap()[0] = 0.0;
        assert_eq!(m.check(), Ok(()));
    }

    #[test]
    fn normaliser_is_max_rgb_of_valid_diffuse() {
        let mut m = sample();
        m.diffuse[3] = [0.1, 0.9, 0.2];
        m.diffuse[4] = [0.95, 0.0, 0.0];
        m.validity = Some(vec![1.0; 12]);
        m.validity.as_mut().unwrap()[4] = 0.0;
        assert_eq!(m.max_diffuse(), 0.9);
    }

    #[test]
    fn nominal_positions_are_centred_with_y_up() {
        let m = sample();
        let a = m.nominal_position_mm(0, 0);
        let b = m.nominal_position_mm(3, 2);
        assert!((a.x + 1.5).abs() < 1e-6 && (a.y - 1.0).abs() < 1e-6);
        assert!((b.x - 1.5).abs() < 1e-6 && (b.y + 1.0).abs() < 1e-6);
    }
}
