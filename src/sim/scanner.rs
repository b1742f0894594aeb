//! The virtual scanner: renders ground-truth maps into the scanner layout
//! (docs/formats.md#scanner-layout) with near-field point lights and cameras, positions from the heightmap,
//! masking (`-1`) and cast shadows from the heightmap, HDR sensor noise and
//! half-float storage. Files are generated block by block while they are written,
//! so a 1306 x 1199 material needs no more than a block of images in memory.

use super::families::Family;
use super::rig;
use super::rng::{mix, normal, uniform};
use crate::io::calibration::Calibration;
use crate::io::error::{FormatError, Result};
use crate::io::exr_io::{self, ChannelSpec};
use crate::io::image_name::{ImageName, Light};
use crate::io::maps_folder::{Producer, write_fit};
use crate::io::material_info::MaterialInfo;
use crate::io::ubofab::MaterialFiles;
use crate::model::FitRole;
use crate::model::measurement::{LUMINANCE_WEIGHTS, MIN_Z_DOT_L, Surface};
use crate::model::visibility::HeightField;
use crate::model::{BarLight, SvbrdfMaps, Vec3};
use rayon::prelude::*;
use std::path::Path;

/// Simulation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanSettings {
    /// Relative sensor noise (standard deviation as a fraction of the value);
    /// an additive floor of a tenth of it is added too.
    pub noise: f32,
    /// What fraction of the light remains in a cast shadow (inter-reflections).
    pub shadow_residual: f32,
    /// Write the LLS images too.
    pub lls: bool,
    /// The true BRDF family: the fitted Ward model, or one that is not, built
    /// per pixel from the material's maps (same albedos, F0 and frame; the Ward
    /// widths as the microfacet roughness): [`ScanTruth`].
    pub truth: ScanTruth,
    /// Values above this reflectance factor are clipped: stored as `-1` (no
    /// measurement, docs/formats.md#scanner-layout), as a saturated sensor
    /// pixel. None: no clipping.
    pub saturation: Option<f32>,
    /// Calibration error: every LED is rendered this many mm (at most) away from
    /// where the calibration file says it is (a fixed offset per LED).
    pub led_error_mm: f32,
    /// Intensity drift between lights: each LED's brightness is off by up to
    /// this fraction (fixed per LED).
    pub drift: f32,
}

/// The true BRDF family of a simulated scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanTruth {
    /// The fitted model (docs/model.md#ward-with-fresnel).
    Ward,
    /// GGX with Smith masking, roughness = the Ward widths.
    Ggx,
    /// A fabric sheen lobe on top of the GGX lobe.
    Sheen,
}

impl ScanTruth {
    /// By name (`ward`, `ggx`, `sheen`).
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "ward" => Some(Self::Ward),
            "ggx" => Some(Self::Ggx),
            "sheen" => Some(Self::Sheen),
            _ => None,
        }
    }

    /// The truth of one pixel with Ward parameters `p`.
    #[must_use]
    pub fn brdf(self, p: &crate::model::WardParams) -> super::truth::TruthBrdf {
        use super::truth::{Microfacet, TruthBrdf};
        let ggx = TruthBrdf::Microfacet {
            kind: Microfacet::Ggx,
            diffuse: p.diffuse,
            specular: p.specular,
            f0: p.f0,
            alpha: (p.sigma_x, p.sigma_y),
        };
        match self {
            Self::Ward => TruthBrdf::Ward(*p),
            Self::Ggx => ggx,
            Self::Sheen => TruthBrdf::Sheen {
                base: Box::new(ggx),
                colour: p.diffuse.map(|d| 0.5 * d),
                roughness: 0.4,
            },
        }
    }
}

impl Default for ScanSettings {
    fn default() -> Self {
        Self {
            noise: 0.01,
            shadow_residual: 0.03,
            lls: true,
            truth: ScanTruth::Ward,
            saturation: None,
            led_error_mm: 0.0,
            drift: 0.0,
        }
    }
}

/// Where an image's light and camera are, resolved from the calibration.
#[derive(Clone, Copy)]
struct ChannelGeometry {
    camera_mm: Vec3,
    /// Point LED position, or the LLS quad.
    light: LightGeometry,
    weights: [f32; 3],
    colour: Option<usize>,
    cam_slot: usize,
    light_slot: usize,
}

#[derive(Clone, Copy)]
enum LightGeometry {
    Point(Vec3),
    Bar(BarLight),
}

fn resolve(cal: &Calibration, names: &[ImageName], weights: &[[f32; 3]]) -> Vec<ChannelGeometry> {
    let rot_index = |deg: u16| {
        cal.rotations
            .iter()
            .position(|r| r.degrees == deg)
            .unwrap_or(0)
    };
    names
        .iter()
        .zip(weights)
        .map(|(n, w)| {
            let ri = rot_index(n.rotation_deg);
            let rot = &cal.rotations[ri];
            let camera_mm = rot.cameras_mm.get(&n.camera).copied().unwrap_or(Vec3::Z);
            let (light, light_slot) = match n.light {
                Light::Led(il) => (
                    LightGeometry::Point(rot.leds_mm.get(&il).copied().unwrap_or(Vec3::Z)),
                    ri * 64 + il as usize,
                ),
                Light::Lls { index, .. } => {
                    let q = rot
                        .lls_corners_mm
                        .get(index as usize - 1)
                        .copied()
                        .unwrap_or([Vec3::Z; 4]);
                    (
                        LightGeometry::Bar(BarLight::new(q)),
                        ri * 64 + 40 + index as usize,
                    )
                }
            };
            ChannelGeometry {
                camera_mm,
                light,
                weights: *w,
                colour: n.colour.map(crate::io::image_name::Colour::index),
                cam_slot: ri * 8 + n.camera as usize,
                light_slot,
            }
        })
        .collect()
}

struct Scene<'a> {
    maps: &'a SvbrdfMaps,
    surfaces: Vec<Surface>,
    /// The true BRDF per pixel where it is not the model (None: Ward).
    truths: Option<Vec<super::truth::TruthBrdf>>,
    positions: Vec<Vec3>,
    field: HeightField<'a>,
    settings: &'a ScanSettings,
    seed: u64,
}

/// Visibility cache of one pixel: 0 unknown, 1 visible, 2 blocked.
struct VisCache {
    cams: [u8; 64],
    lights: [u8; 64 * 6],
}

impl Scene<'_> {
    fn visible(&self, cache: &mut u8, col: usize, row: usize, dir: Vec3) -> bool {
        if *cache == 0 {
            *cache = if self.field.visible(col, row, dir) {
                1
            } else {
                2
            };
        }
        *cache == 1
    }

    fn value(&self, i: usize, ch: &ChannelGeometry, key: u64, vis: &mut VisCache) -> f32 {
        let (col, row) = (i % self.maps.width, i / self.maps.width);
        let p = self.positions[i];
        let v = (ch.camera_mm - p).normalize();
        if !self.visible(&mut vis.cams[ch.cam_slot % 64], col, row, v) {
            return -1.0;
        }
        let s = &self.surfaces[i];
        let m = match ch.light {
            LightGeometry::Point(led) => {
                // Where the LED really is (calibration error) and how bright
                // it really is (drift): fixed per LED, unknown to the fit.
                let slot = ch.light_slot as u64;
                let err = self.settings.led_error_mm;
                let led = if err > 0.0 {
                    led + Vec3::new(
                        err * (2.0 * uniform(self.seed ^ 0x1ed, slot * 3) - 1.0),
                        err * (2.0 * uniform(self.seed ^ 0x1ed, slot * 3 + 1) - 1.0),
                        err * (2.0 * uniform(self.seed ^ 0x1ed, slot * 3 + 2) - 1.0),
                    )
                } else {
                    led
                };
                let gain =
                    1.0 + self.settings.drift * (2.0 * uniform(self.seed ^ 0xd81f7, slot) - 1.0);
                let l = (led - p).normalize();
                let rgb = match &self.truths {
                    None => s.reflectance_factor(l, v),
                    Some(t) => {
                        let n_dot_l = s.frame.n.dot(l);
                        if n_dot_l <= 0.0 {
                            [0.0; 3]
                        } else {
                            let f = t[i].eval(s.frame.to_local(l), s.frame.to_local(v));
                            let k = std::f32::consts::PI * n_dot_l / l.z.max(MIN_Z_DOT_L);
                            f.map(|x| x * k)
                        }
                    }
                }
                .map(|x| x * gain);
                let lit = self.visible(
                    &mut vis.lights[ch.light_slot % vis.lights.len()],
                    col,
                    row,
                    l,
                );
                let m = match ch.colour {
                    Some(c) => rgb[c],
                    None => {
                        ch.weights[0] * rgb[0] + ch.weights[1] * rgb[1] + ch.weights[2] * rgb[2]
                    }
                };
                if lit {
                    m
                } else {
                    m * self.settings.shadow_residual
                }
            }
            LightGeometry::Bar(bar) => {
                // The measurement model's bar (docs/model.md#linear-light-source),
                // with the truth's BRDF; shadowed as a whole by its centre.
                let lit = self.visible(
                    &mut vis.lights[ch.light_slot % vis.lights.len()],
                    col,
                    row,
                    (bar.centre_mm() - p).normalize(),
                );
                let rgb = match &self.truths {
                    None => bar.reflectance_factor(s, p, ch.camera_mm),
                    Some(t) => {
                        let lv = s.frame.to_local(v);
                        bar.reflectance_factor_with(p, |l| {
                            let n_dot_l = s.frame.n.dot(l);
                            if n_dot_l <= 0.0 {
                                return [0.0; 3];
                            }
                            t[i].eval(s.frame.to_local(l), lv).map(|f| f * n_dot_l)
                        })
                    }
                };
                let m = ch.weights[0] * rgb[0] + ch.weights[1] * rgb[1] + ch.weights[2] * rgb[2];
                if lit {
                    m
                } else {
                    m * self.settings.shadow_residual
                }
            }
        };
        let n1 = normal(self.seed, key);
        let n2 = normal(self.seed ^ 0x5bd1_e995, key);
        let value =
            (m * (1.0 + self.settings.noise * n1) + 0.1 * self.settings.noise * n2).max(0.0);
        match self.settings.saturation {
            // A saturated pixel holds the clip level, and the file's clipLevel
            // attribute says so (docs/formats.md#clipped-samples): a lower
            // bound, not a measurement.
            Some(max) if value >= max => max,
            _ => value,
        }
    }

    fn write_file(
        &self,
        path: &Path,
        names: &[ImageName],
        geometry: &[ChannelGeometry],
        tag: u64,
        progress: &mut dyn FnMut(f32) -> bool,
    ) -> Result<()> {
        let w = self.maps.width;
        let h = self.maps.height;
        let specs: Vec<ChannelSpec> = names
            .iter()
            .map(|n| ChannelSpec::half(n.to_string()))
            .collect();
        let nch = names.len();
        let fill = |row0: usize, rows: usize, out: &mut [f32]| {
            let per_row: Vec<Vec<f32>> = (0..rows)
                .into_par_iter()
                .map(|r| {
                    let row = row0 + r;
                    let mut vals = vec![0.0f32; w * nch];
                    for col in 0..w {
                        let i = row * w + col;
                        let mut vis = VisCache {
                            cams: [0; 64],
                            lights: [0; 64 * 6],
                        };
                        for (c, g) in geometry.iter().enumerate() {
                            let key = mix(tag ^ ((c as u64) << 40) ^ i as u64);
                            vals[col * nch + c] = self.value(i, g, key, &mut vis);
                        }
                    }
                    vals
                })
                .collect();
            for (r, vals) in per_row.iter().enumerate() {
                for col in 0..w {
                    for c in 0..nch {
                        out[(c * rows + r) * w + col] = vals[col * nch + c];
                    }
                }
            }
            if progress((row0 + rows) as f32 / h as f32) {
                Ok(())
            } else {
                Err(FormatError::Cancelled { path: path.into() })
            }
        };
        match self.settings.saturation {
            Some(level) => exr_io::write_exr_clipped(path, w, h, &specs, level, fill),
            None => exr_io::write_exr(path, w, h, &specs, fill),
        }
    }
}

/// Simulates one material into `dir` (which must not hold measurements already).
pub fn scan_material(
    dir: &Path,
    id: &str,
    family: Family,
    maps: &SvbrdfMaps,
    seed: u64,
    settings: &ScanSettings,
    progress: &mut dyn FnMut(f32) -> bool,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| FormatError::io(dir, "cannot create folder", e))?;
    crate::io::maps_folder::check_output(dir, maps)?;
    let files = MaterialFiles::named(dir, id);
    let cal = rig::calibration();
    let glossiness = {
        let s = maps.sigma.iter().map(|s| s[0].min(s[1])).sum::<f32>() / maps.len() as f32;
        if s < 0.08 {
            "high"
        } else if s < 0.2 {
            "medium"
        } else {
            "low"
        }
    };
    let mean_f0 = maps.f0.iter().sum::<f32>() / maps.len() as f32;
    let info = MaterialInfo {
        name: format!("simulated {}", family.name()),
        fabric_type: family.fabric_type().into(),
        glossiness: glossiness.into(),
        fresnel_f0: Some(mean_f0),
        pixels: (maps.width, maps.height),
        size_mm: (maps.width_mm, maps.height_mm),
        extra: vec![(
            "source".into(),
            format!("svbrdf-inspector virtual scanner, seed {seed}"),
        )],
    };
    crate::io::atomic::write_bytes_atomically(&files.info, info.to_text().as_bytes())?;
    cal.write(&files.calibration)?;

    let (w, h) = (maps.width, maps.height);
    let positions: Vec<Vec3> = (0..w * h)
        .map(|i| maps.nominal_position_mm(i % w, i / w))
        .collect();
    let xyz_specs = [
        ChannelSpec::float("X"),
        ChannelSpec::float("Y"),
        ChannelSpec::float("Z"),
    ];
    let write_xyz = |path: &Path, specs: &[ChannelSpec]| {
        exr_io::write_exr(path, w, h, specs, |row0, rows, out| {
            for c in 0..specs.len() {
                for r in 0..rows {
                    for col in 0..w {
                        let p = positions[(row0 + r) * w + col].to_array();
                        out[(c * rows + r) * w + col] = p[c % 3];
                    }
                }
            }
            Ok(())
        })
    };
    write_xyz(&files.xyz, &xyz_specs)?;
    // The other rotations share the top camera's grid, so their positions agree.
    let others: Vec<ChannelSpec> = rig::ROTATIONS[1..]
        .iter()
        .flat_map(|r| ["X", "Y", "Z"].map(|c| ChannelSpec::float(format!("rot{r:03}_{c}"))))
        .collect();
    write_xyz(&files.xyz_others, &others)?;

    let scene = Scene {
        maps,
        surfaces: (0..w * h).map(|i| maps.surface(i)).collect(),
        truths: (settings.truth != ScanTruth::Ward).then(|| {
            (0..w * h)
                .map(|i| settings.truth.brdf(&maps.ward(i)))
                .collect()
        }),
        positions: positions.clone(),
        field: HeightField::new(&maps.height_map_mm, w, maps.pitch_x_mm(), maps.pitch_y_mm()),
        settings,
        seed,
    };
    let pan = rig::pan_images();
    let mut pan_weights = vec![LUMINANCE_WEIGHTS; pan.len()];
    let mut pan_sorted: Vec<String> = pan.iter().map(ToString::to_string).collect();
    pan_sorted.sort();
    for (k, &idx) in cal.poly2pan_indices.iter().enumerate() {
        let name = &pan_sorted[idx - 1];
        if let Some(j) = pan.iter().position(|p| &p.to_string() == name) {
            pan_weights[j] = cal.poly2pan_weights[k];
        }
    }
    let files_total = if settings.lls { 3.0 } else { 2.0 };
    let pan_geo = resolve(&cal, &pan, &pan_weights);
    scene.write_file(&files.pan, &pan, &pan_geo, 1, &mut |f| {
        progress(f / files_total)
    })?;
    let poly = rig::poly_channels();
    let poly_geo = resolve(&cal, &poly, &vec![LUMINANCE_WEIGHTS; poly.len()]);
    scene.write_file(&files.poly, &poly, &poly_geo, 2, &mut |f| {
        progress((1.0 + f) / files_total)
    })?;
    if settings.lls {
        let lls = rig::lls_images();
        let lls_geo = resolve(&cal, &lls, &vec![LUMINANCE_WEIGHTS; lls.len()]);
        scene.write_file(&files.lls, &lls, &lls_geo, 3, &mut |f| {
            progress((2.0 + f) / files_total)
        })?;
    }
    let producer = Producer {
        method: FitRole::GroundTruth.name().into(),
        settings: serde_json::json!({"simulator": "svbrdf-inspector virtual scanner", "family": family.name(), "seed": seed, "noise": settings.noise}),
        seconds: 0.0,
    };
    if settings.truth == ScanTruth::Ward {
        write_fit(&files.fit_dir(FitRole::GroundTruth.name()), maps, &producer)?;
    } else {
        // Only the normal, the diffuse albedo and the height are true of a
        // material that is not the Ward model.
        let truth = dir.join("truth");
        std::fs::create_dir_all(&truth)
            .map_err(|e| FormatError::io(&truth, "cannot create folder", e))?;
        let planes3 = |v: &[[f32; 3]]| -> Vec<Vec<f32>> {
            (0..3).map(|c| v.iter().map(|p| p[c]).collect()).collect()
        };
        exr_io::write_planes(
            &truth.join("normal.exr"),
            w,
            h,
            &["X", "Y", "Z"].map(ChannelSpec::float),
            &planes3(&maps.normal),
        )?;
        exr_io::write_planes(
            &truth.join("diffuse_albedo.exr"),
            w,
            h,
            &["R", "G", "B"].map(ChannelSpec::float),
            &planes3(&maps.diffuse),
        )?;
        exr_io::write_planes(
            &truth.join("height.exr"),
            w,
            h,
            &[ChannelSpec::float("Y")],
            std::slice::from_ref(&maps.height_map_mm),
        )?;
    }
    Ok(())
}
