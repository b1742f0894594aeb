//! The scanner layout of the public Bonn UBOFAB19 release (docs/formats.md#scanner-layout): one folder
//! per material with `matXXXX.txt`, the calibration, the pan / poly / lls EXRs and
//! the position maps. Loading streams each EXR straight into the f16
//! [`ObservationStack`]s, so peak memory is the stacks plus a few decoded blocks.

use super::calibration::Calibration;
use super::clipped::ClippedSamples;
use super::error::{FormatError, Result};
use super::exr_io::{self, ExrInfo, LineSamples};
use super::image_name::{Colour, EXPECTED_FORM, ImageKind, ImageName};
use super::material_info::MaterialInfo;
use super::observations::ObservationStack;
use crate::model::Vec3;
use crate::model::measurement::LUMINANCE_WEIGHTS;
use std::path::{Path, PathBuf};

/// The files of one material folder.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialFiles {
    /// The folder.
    pub dir: PathBuf,
    /// The file prefix (`mat0001`).
    pub id: String,
    /// `matXXXX.txt`.
    pub info: PathBuf,
    /// `matXXXX_calibration.mat`.
    pub calibration: PathBuf,
    /// `matXXXX_pan.exr`.
    pub pan: PathBuf,
    /// `matXXXX_poly.exr`.
    pub poly: PathBuf,
    /// `matXXXX_lls.exr`.
    pub lls: PathBuf,
    /// `matXXXX_xyz_rot000.exr`.
    pub xyz: PathBuf,
    /// `matXXXX_xyz_others.exr`.
    pub xyz_others: PathBuf,
}

/// The suffixes of measurement files: a folder holding any of them is input that
/// we never write into.
pub const MEASUREMENT_SUFFIXES: [&str; 6] = [
    "_pan.exr",
    "_poly.exr",
    "_lls.exr",
    "_calibration.mat",
    "_xyz_rot000.exr",
    "_xyz_others.exr",
];

/// The first measurement file in `dir`, if any (used to refuse writing there).
#[must_use]
pub fn find_measurement_file(dir: &Path) -> Option<String> {
    let entries = std::fs::read_dir(dir).ok()?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if MEASUREMENT_SUFFIXES.iter().any(|s| name.ends_with(s)) {
            return Some(name);
        }
    }
    None
}

impl MaterialFiles {
    /// The file names for material `id` in `dir` (whether or not they exist).
    #[must_use]
    pub fn named(dir: &Path, id: &str) -> Self {
        let f = |suffix: &str| dir.join(format!("{id}{suffix}"));
        Self {
            dir: dir.into(),
            id: id.into(),
            info: f(".txt"),
            calibration: f("_calibration.mat"),
            pan: f("_pan.exr"),
            poly: f("_poly.exr"),
            lls: f("_lls.exr"),
            xyz: f("_xyz_rot000.exr"),
            xyz_others: f("_xyz_others.exr"),
        }
    }

    /// Finds the material in `dir` by its `*_pan.exr` file.
    pub fn find(dir: &Path) -> Result<Self> {
        let entries =
            std::fs::read_dir(dir).map_err(|e| FormatError::io(dir, "cannot list folder", e))?;
        let mut ids: Vec<String> = entries
            .flatten()
            .filter_map(|e| {
                e.file_name()
                    .to_string_lossy()
                    .strip_suffix("_pan.exr")
                    .map(str::to_string)
            })
            .collect();
        ids.sort();
        match ids.as_slice() {
            [id] => Ok(Self::named(dir, id)),
            [] => Err(FormatError::invalid(
                dir,
                "not a material folder: no matXXXX_pan.exr",
            )),
            _ => Err(FormatError::invalid(
                dir,
                format!("several materials in one folder: {}", ids.join(", ")),
            )),
        }
    }

    /// The folder of a fit of this material (`fits/<name>`).
    #[must_use]
    pub fn fit_dir(&self, name: &str) -> PathBuf {
        self.dir.join("fits").join(name)
    }
}

/// Whether a folder entry is hidden (its name starts with a dot): our own
/// temporaries and parked outputs (`.mat0001.tmp-PID`, `.NAME.old-PID`) are,
/// and so no listing, eval or batch ever takes one for a material.
#[must_use]
pub fn is_hidden(name: &std::ffi::OsStr) -> bool {
    name.as_encoded_bytes().first() == Some(&b'.')
}

/// True if `dir` looks like a material folder.
#[must_use]
pub fn is_material_dir(dir: &Path) -> bool {
    crate::io::ui_thread::disk("look at", dir);
    MaterialFiles::find(dir).is_ok()
}

/// What to load.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoadOptions {
    /// Load the point-lit measurements (pan and poly). Without them only the
    /// description, calibration, image names and positions are read (for
    /// rendering a fit under the material's geometry).
    pub measurements: bool,
    /// Also load the LLS images where the material has them (no fit uses
    /// them; 280 more images, the never-fitted test of `eval` and the
    /// window). A material without an LLS file loads without them.
    pub lls: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            measurements: true,
            lls: false,
        }
    }
}

impl LoadOptions {
    /// Every measurement, the LLS images too where they exist.
    #[must_use]
    pub fn with_lls() -> Self {
        Self {
            measurements: true,
            lls: true,
        }
    }

    /// Geometry only: no measurement stacks.
    #[must_use]
    pub fn geometry_only() -> Self {
        Self {
            measurements: false,
            lls: false,
        }
    }
}

/// A loaded material: description, geometry and measurements.
#[derive(Clone, Debug)]
pub struct Material {
    /// Its files.
    pub files: MaterialFiles,
    /// `matXXXX.txt`.
    pub info: MaterialInfo,
    /// The calibration.
    pub calibration: Calibration,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Per-pixel 3D position in mm (row-major).
    pub xyz_mm: Vec<Vec3>,
    /// The pan images, in file channel order.
    pub pan_names: Vec<ImageName>,
    /// RGB-to-grey weights of each pan image.
    pub pan_weights: Vec<[f32; 3]>,
    /// Pan measurements.
    pub pan: ObservationStack,
    /// The colour images (without colour), sorted by name.
    pub poly_names: Vec<ImageName>,
    /// Poly measurements: image `3 k + c` is colour `c` (R, G, B) of `poly_names[k]`.
    pub poly: ObservationStack,
    /// The pan samples that clipped (invalid in `pan`; lower bounds for the fits).
    pub pan_clipped: ClippedSamples,
    /// The poly samples that clipped.
    pub poly_clipped: ClippedSamples,
    /// LLS images, if loaded.
    pub lls_names: Vec<ImageName>,
    /// LLS measurements (no images where not loaded).
    pub lls: ObservationStack,
}

/// A progress callback: gets the fraction done, returns false to cancel.
pub type Progress<'a> = &'a mut dyn FnMut(f32) -> bool;

fn parse_names(info: &ExrInfo, kind: ImageKind) -> Result<Vec<ImageName>> {
    let part = info
        .parts
        .first()
        .ok_or_else(|| FormatError::invalid(&info.path, "has no image part"))?;
    part.channels
        .iter()
        .map(|c| match ImageName::parse(&c.name) {
            Some(n) if n.kind == kind => Ok(n),
            _ => Err(FormatError::BadChannelName {
                path: info.path.clone(),
                name: c.name.clone(),
                expected: EXPECTED_FORM,
            }),
        })
        .collect()
}

fn check_size(
    path: &Path,
    what: &str,
    found: (usize, usize),
    expected: (usize, usize),
) -> Result<()> {
    if found == expected {
        Ok(())
    } else {
        Err(FormatError::SizeMismatch {
            path: path.into(),
            what: what.into(),
            found_width: found.0,
            found_height: found.1,
            expected_width: expected.0,
            expected_height: expected.1,
        })
    }
}

/// The colour images of a poly file: distinct names without colour (sorted),
/// and for every channel its slot `3 * image + colour`. Each image needs its R,
/// G and B channels.
fn colour_images(poly: &Path, poly_channels: &[ImageName]) -> Result<(Vec<ImageName>, Vec<usize>)> {
    let mut poly_names: Vec<ImageName> = Vec::new();
    let mut keys: Vec<String> = Vec::new();
    for n in poly_channels {
        let key = n.without_colour().to_string();
        if !keys.contains(&key) {
            keys.push(key);
            poly_names.push(n.without_colour());
        }
    }
    let mut order: Vec<usize> = (0..keys.len()).collect();
    order.sort_by(|&a, &b| keys[a].cmp(&keys[b]));
    let poly_names: Vec<ImageName> = order.iter().map(|&i| poly_names[i]).collect();
    let keys: Vec<String> = order.iter().map(|&i| keys[i].clone()).collect();
    let mut poly_slot = Vec::with_capacity(poly_channels.len());
    for n in poly_channels {
        let k = keys
            .binary_search(&n.without_colour().to_string())
            .unwrap_or(0);
        poly_slot.push(3 * k + n.colour.map_or(0, Colour::index));
    }
    for (k, key) in keys.iter().enumerate() {
        for c in [Colour::R, Colour::G, Colour::B] {
            if !poly_slot.contains(&(3 * k + c.index())) {
                return Err(FormatError::MissingChannel {
                    path: poly.to_path_buf(),
                    channel: format!("{key}_{}", c.letter()),
                    expected: "R, G and B channels for every colour image".into(),
                });
            }
        }
    }
    Ok((poly_names, poly_slot))
}

/// The grey weights of each pan image: from poly2panIndices/Weights where the
/// calibration has them (each index must name the pan image of the same
/// camera, LED and rotation), else the luminance weights.
fn pan_weights(
    files: &MaterialFiles,
    cal: &Calibration,
    pan_names: &[ImageName],
    poly_names: &[ImageName],
) -> Result<Vec<[f32; 3]>> {
    let mut pan_weights = vec![LUMINANCE_WEIGHTS; pan_names.len()];
    if !cal.poly2pan_indices.is_empty() {
        if cal.poly2pan_indices.len() != poly_names.len() {
            return Err(FormatError::invalid(
                &files.calibration,
                format!(
                    "poly2panIndices has {} entries, expected one per colour image ({})",
                    cal.poly2pan_indices.len(),
                    poly_names.len()
                ),
            ));
        }
        for (k, &idx) in cal.poly2pan_indices.iter().enumerate() {
            if idx == 0 || idx > pan_names.len() {
                return Err(FormatError::invalid(
                    &files.calibration,
                    format!(
                        "poly2panIndices[{k}] = {idx}, but there are {} pan images",
                        pan_names.len()
                    ),
                ));
            }
            // The index must point at the pan image of the same camera, LED
            // and rotation: a pan file missing channels shifts every index
            // after the gap, and that must not pass silently.
            let (pan, poly) = (&pan_names[idx - 1], &poly_names[k]);
            if (pan.camera, pan.led(), pan.rotation_deg)
                != (poly.camera, poly.led(), poly.rotation_deg)
            {
                return Err(FormatError::MissingChannel {
                    path: files.pan.clone(),
                    channel: ImageName {
                        kind: ImageKind::Pan,
                        colour: None,
                        ..*poly
                    }
                    .to_string(),
                    expected: format!(
                        "the pan image of colour image {poly} at poly2panIndices[{k}] = {idx}, found {pan} there (a pan channel is missing or out of order)"
                    ),
                });
            }
            pan_weights[idx - 1] = cal.poly2pan_weights[k];
        }
    }
    Ok(pan_weights)
}

/// Streams a measurement EXR into a stack; `slot(channel)` maps a file channel to
/// a stack image.
fn load_stack(
    path: &Path,
    info: &ExrInfo,
    images: usize,
    slot: &[usize],
    progress: Progress<'_>,
    done: f32,
    share: f32,
) -> Result<ObservationStack> {
    let part = &info.parts[0];
    let bytes = (part.width as u64)
        .saturating_mul(part.height as u64)
        .saturating_mul(images as u64 * 2);
    super::bounded::check_memory(path, &format!("{images} half-float images"), bytes)?;
    let on_disk = std::fs::metadata(path).map_or(0, |m| m.len());
    super::bounded::check_inflation(path, &format!("{images} half-float images"), bytes, on_disk)?;
    let mut stack = ObservationStack::new(part.width, part.height, images);
    let total_lines = (part.channels.len() * part.height).max(1);
    let mut lines = 0usize;
    let step = (total_lines / 100).max(1);
    exr_io::read_part(path, 0, |_, line| {
        let n = line.samples.len();
        match line.samples {
            LineSamples::F16(v) => stack.set_run_f16(slot[line.channel], line.row, line.col, v),
            other => stack.set_run(
                slot[line.channel],
                line.row,
                line.col,
                (0..n).map(|i| other.get_f16(i)),
            ),
        }
        lines += 1;
        if lines.is_multiple_of(step) && !progress(done + share * lines as f32 / total_lines as f32)
        {
            return Err(FormatError::Cancelled { path: path.into() });
        }
        Ok(())
    })?;
    Ok(stack)
}

impl Material {
    /// Loads a material folder.
    pub fn load(dir: &Path, options: LoadOptions, progress: Progress<'_>) -> Result<Self> {
        crate::io::ui_thread::disk("load material", dir);
        let files = MaterialFiles::find(dir)?;
        let info = MaterialInfo::read(&files.info)?;
        let calibration = Calibration::read(&files.calibration)?;

        let pan_info = exr_io::read_info(&files.pan)?;
        let pan_names = parse_names(&pan_info, ImageKind::Pan)?;
        let poly_info = exr_io::read_info(&files.poly)?;
        let poly_channels = parse_names(&poly_info, ImageKind::Poly)?;
        let size = (pan_info.parts[0].width, pan_info.parts[0].height);
        check_size(&files.info, "pixel dimensions", info.pixels, size)?;
        check_size(
            &files.poly,
            "poly images",
            (poly_info.parts[0].width, poly_info.parts[0].height),
            size,
        )?;
        calibration.check_geometry(&files.calibration, &pan_names)?;
        calibration.check_geometry(&files.calibration, &poly_channels)?;

        let (poly_names, poly_slot) = colour_images(&files.poly, &poly_channels)?;
        let pan_weights = pan_weights(&files, &calibration, &pan_names, &poly_names)?;

        let (xw, xh, xyz) = exr_io::read_channels_f32(&files.xyz, &["X", "Y", "Z"])?;
        check_size(&files.xyz, "position map", (xw, xh), size)?;
        let xyz_mm: Vec<Vec3> = (0..xw * xh)
            .map(|i| Vec3::new(xyz[0][i], xyz[1][i], xyz[2][i]))
            .collect();
        drop(xyz);

        let with_lls = options.lls && options.measurements && files.lls.is_file();
        let (lls_share, n_lls) = if with_lls { (0.25, 1.0) } else { (0.0, 0.0) };
        let pan_share = (1.0 - lls_share) * 0.6;
        let pan_slot: Vec<usize> = (0..pan_names.len()).collect();
        let (mut pan, mut poly) = if options.measurements {
            let pan = load_stack(
                &files.pan,
                &pan_info,
                pan_names.len(),
                &pan_slot,
                progress,
                0.0,
                pan_share,
            )?;
            let poly_share = (1.0 - lls_share) * 0.4;
            let poly = load_stack(
                &files.poly,
                &poly_info,
                3 * poly_names.len(),
                &poly_slot,
                progress,
                pan_share,
                poly_share,
            )?;
            (pan, poly)
        } else {
            (
                ObservationStack::new(size.0, size.1, 0),
                ObservationStack::new(size.0, size.1, 0),
            )
        };
        // Samples at or above a file's clipLevel are lower bounds, not values.
        let clipped =
            |stack: &mut ObservationStack, info: &exr_io::ExrInfo| match info.parts[0].clip_level {
                Some(level) if stack.images() > 0 => ClippedSamples::take_from(stack, level),
                _ => ClippedSamples::none(),
            };
        let pan_clipped = clipped(&mut pan, &pan_info);
        let poly_clipped = clipped(&mut poly, &poly_info);
        let (lls_names, lls) = if n_lls > 0.0 {
            let lls_info = exr_io::read_info(&files.lls)?;
            let names = parse_names(&lls_info, ImageKind::Lls)?;
            check_size(
                &files.lls,
                "LLS images",
                (lls_info.parts[0].width, lls_info.parts[0].height),
                size,
            )?;
            calibration.check_geometry(&files.calibration, &names)?;
            calibration.check_lls_angles(&files.lls, &names)?;
            let slot: Vec<usize> = (0..names.len()).collect();
            let mut stack = load_stack(
                &files.lls,
                &lls_info,
                names.len(),
                &slot,
                progress,
                1.0 - lls_share,
                lls_share,
            )?;
            // No fit reads them: a clipped LLS sample is only invalid.
            if let Some(level) = lls_info.parts[0].clip_level {
                super::clipped::invalidate_clipped(&mut stack, level, |_, _, _| {});
            }
            (names, stack)
        } else {
            (Vec::new(), ObservationStack::new(size.0, size.1, 0))
        };
        progress(1.0);
        Ok(Self {
            files,
            info,
            calibration,
            width: size.0,
            height: size.1,
            xyz_mm,
            pan_names,
            pan_weights,
            pan,
            poly_names,
            poly,
            pan_clipped,
            poly_clipped,
            lls_names,
            lls,
        })
    }

    /// LED and camera position (mm) of a point-lit image.
    #[must_use]
    pub fn led_and_camera(&self, name: &ImageName) -> Option<(Vec3, Vec3)> {
        let rot = self.calibration.rotation(name.rotation_deg)?;
        Some((
            *rot.leds_mm.get(&name.led()?)?,
            *rot.cameras_mm.get(&name.camera)?,
        ))
    }

    /// The linear light source and camera position (mm) of an LLS image.
    #[must_use]
    pub fn bar_and_camera(&self, name: &ImageName) -> Option<(crate::model::BarLight, Vec3)> {
        let rot = self.calibration.rotation(name.rotation_deg)?;
        let crate::io::image_name::Light::Lls { index, .. } = name.light else {
            return None;
        };
        let corners = *rot.lls_corners_mm.get((index as usize).checked_sub(1)?)?;
        Some((
            crate::model::BarLight::new(corners),
            *rot.cameras_mm.get(&name.camera)?,
        ))
    }

    /// The sample's relief: the position map's heights at the pitch of the
    /// material's physical size.
    #[must_use]
    pub fn relief(&self) -> crate::model::visibility::Relief {
        crate::model::visibility::Relief::new(
            self.xyz_mm.iter().map(|p| p.z).collect(),
            self.width,
            (
                self.info.size_mm.0 / self.width as f32,
                self.info.size_mm.1 / self.height as f32,
            ),
        )
    }

    /// Bytes of measurement data held.
    #[must_use]
    pub fn measurement_bytes(&self) -> usize {
        self.pan.bytes()
            + self.poly.bytes()
            + self.lls.bytes()
            + self.pan_clipped.bytes()
            + self.poly_clipped.bytes()
    }
}

/// The material folders of a test set, sorted by name.
pub fn list_materials(set_dir: &Path) -> Result<Vec<PathBuf>> {
    crate::io::ui_thread::disk("list materials of", set_dir);
    let entries = std::fs::read_dir(set_dir)
        .map_err(|e| FormatError::io(set_dir, "cannot list folder", e))?;
    let mut dirs: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| !is_hidden(&e.file_name()))
        .map(|e| e.path())
        .filter(|p| p.is_dir() && is_material_dir(p))
        .collect();
    dirs.sort();
    Ok(dirs)
}
