//! Exports for renderers (docs/export.md): a Ward fit converted to glTF's
//! microfacet material ([`convert`]), its error measured under the
//! material's own measured geometries, and written as glTF 2.0, MaterialX or
//! USD with 16-bit PNG textures and a provenance record, into a new folder
//! (or our own earlier export) by the output rules of docs/outputs.md.

pub mod convert;
pub mod gltf;
pub mod materialx;
pub mod textures;
pub mod usd;

use crate::io::error::{FormatError, Result};
use crate::io::markers::EXPORT_FORMAT;
use crate::io::output::{OutputKind, OutputOptions, prepare};
use crate::io::ubofab::{LoadOptions, Material, is_material_dir};
use crate::model::SvbrdfMaps;
use convert::{Conversion, ConversionError};
use std::path::{Path, PathBuf};
use textures::Slot;

/// The file in an export folder that says what it is and where it came from.
pub const EXPORT_MARKER: &str = "export.json";

/// The formats `export` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// glTF 2.0 (`material.gltf`, `material.bin`, textures).
    Gltf,
    /// MaterialX (`material.mtlx`, textures).
    MaterialX,
    /// USD (`material.usda`, textures).
    Usd,
}

impl Format {
    /// Every format, in the order the window lists them.
    pub const ALL: [Self; 3] = [Self::Gltf, Self::MaterialX, Self::Usd];

    /// Its name on the command line.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Gltf => "gltf",
            Self::MaterialX => "materialx",
            Self::Usd => "usd",
        }
    }

    /// The format a command-line name means.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown export format {s:?}: expected gltf, materialx or usd"))
    }

    /// The main file of the export.
    #[must_use]
    pub fn main_file(self) -> &'static str {
        match self {
            Self::Gltf => "material.gltf",
            Self::MaterialX => "material.mtlx",
            Self::Usd => "material.usda",
        }
    }

    fn slots(self) -> &'static [Slot] {
        match self {
            Self::Gltf => &gltf::SLOTS,
            Self::MaterialX => &materialx::SLOTS,
            Self::Usd => &usd::SLOTS,
        }
    }
}

/// How to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// The format.
    pub format: Format,
    /// The material whose measured geometries judge the conversion (`None`:
    /// the folder the fit lives in).
    pub material: Option<PathBuf>,
    /// Refine the closed form per pixel (docs/export.md#the-conversion).
    pub refine: bool,
    /// Read the measurement too, for the error relative to the fit's own.
    pub measured: bool,
    /// Output rules (force, inputs).
    pub output: OutputOptions,
}

/// What an export wrote.
#[derive(Clone, Debug)]
pub struct ExportReport {
    /// The export folder.
    pub folder: PathBuf,
    /// Its files with their sizes in bytes.
    pub files: Vec<(String, usize)>,
    /// The conversion's error.
    pub error: ConversionError,
    /// Pixels the fit had no value for (exported as the neutral value).
    pub invalid: usize,
    /// Seconds the conversion took, and all of it.
    pub seconds: (f64, f64),
    /// What recovery and replacement said.
    pub notes: Vec<String>,
}

/// The material folder a fit belongs to: `MAT/fits/NAME` or an AxF in `MAT`.
#[must_use]
pub fn material_of_fit(fit: &Path) -> Option<PathBuf> {
    let parent = fit.parent()?;
    if is_material_dir(parent) {
        return Some(parent.to_path_buf());
    }
    let grand = parent.parent()?;
    (parent.file_name()? == "fits" && is_material_dir(grand)).then(|| grand.to_path_buf())
}

/// The fit's maps and its producer record (a maps folder's `producer`, an
/// AxF's producer attribute as `method`).
pub fn read_fit_with_producer(fit: &Path) -> Result<(SvbrdfMaps, serde_json::Value)> {
    if crate::io::markers::is_axf(fit) {
        let maps = crate::io::axf::read_axf(fit)?;
        let producer = crate::io::axf::producer(fit).unwrap_or_else(|| "unknown".into());
        Ok((
            maps,
            serde_json::json!({ "method": "axf", "axf_producer": producer }),
        ))
    } else {
        let (maps, json) = crate::io::maps_folder::read_fit(fit)?;
        Ok((
            maps,
            serde_json::to_value(&json.producer).unwrap_or_default(),
        ))
    }
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The provenance record every export carries (in `export.json` and in the
/// format's own place).
#[must_use]
pub fn provenance(
    fit: &Path,
    material: &Path,
    producer: &serde_json::Value,
    conversion: &Conversion,
    format: Format,
) -> serde_json::Value {
    serde_json::json!({
        "program": format!("svbrdf-inspector {}", env!("CARGO_PKG_VERSION")),
        "target": format.name(),
        "material": file_name(material),
        "fit": file_name(fit),
        "method": producer.get("method").cloned().unwrap_or_default(),
        "producer": producer,
        "inputs": producer.get("settings").and_then(|s| s.get("inputs")).cloned().unwrap_or_default(),
        "pixels": [conversion.maps.width, conversion.maps.height],
        "size_mm": [conversion.maps.width_mm, conversion.maps.height_mm],
        "conversion": conversion.error,
        "invalid_pixels": conversion.maps.invalid,
        "invalid_pixels_as": "base colour 0.18, specular 0, roughness 1, no anisotropy, normal up",
        "mapping": "docs/export.md#the-conversion",
    })
}

/// The files of an export in `format` (name, bytes), the main file first.
pub fn files(
    conversion: &Conversion,
    format: Format,
    provenance: &serde_json::Value,
) -> Result<Vec<(String, Vec<u8>)>> {
    let maps = &conversion.maps;
    let e = &conversion.error;
    let main: Vec<u8> = match format {
        Format::Gltf => gltf::document(maps, provenance)
            .map_err(|what| FormatError::invalid(format.main_file(), what))?
            .into_bytes(),
        Format::MaterialX => materialx::document(maps, provenance).into_bytes(),
        Format::Usd => {
            let summary = [
                (
                    "fit_method",
                    provenance["method"].as_str().unwrap_or("").to_string(),
                ),
                (
                    "conversion_mad_gltf_ward",
                    format!("{:.6}", e.mad_gltf_ward),
                ),
                (
                    "conversion_relative_to_fit_error",
                    e.relative
                        .map_or_else(|| "not measured".into(), |r| format!("{r:.4}")),
                ),
                ("invalid_pixels", maps.invalid.to_string()),
            ];
            usd::document(maps, &summary, provenance).into_bytes()
        }
    };
    let mut out = vec![(format.main_file().to_string(), main)];
    if format == Format::Gltf {
        out.push((
            "material.bin".into(),
            gltf::quad_buffer(maps.width_mm / 1000.0, maps.height_mm / 1000.0),
        ));
    }
    for slot in format.slots() {
        out.push((slot.file().to_string(), slot.texture(maps).png()));
    }
    let marker = serde_json::json!({
        "format": EXPORT_FORMAT,
        "version": 1,
        "target": format.name(),
        "main": format.main_file(),
        "files": out.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(),
        "provenance": provenance,
    });
    out.push((
        EXPORT_MARKER.into(),
        serde_json::to_vec_pretty(&marker).unwrap_or_default(),
    ));
    Ok(out)
}

/// Exports the fit at `fit` into the folder `out`: checks and locks the
/// output first, loads the material (geometry, and the measurement where
/// `opts.measured`), converts, writes every file into a temporary folder and
/// swaps it in. `progress(fraction)` returns false to cancel.
pub fn export_fit(
    fit: &Path,
    out: &Path,
    opts: &ExportOptions,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Result<ExportReport> {
    let started = std::time::Instant::now();
    let material_dir = match &opts.material {
        Some(m) => m.clone(),
        None => material_of_fit(fit).ok_or_else(|| {
            FormatError::invalid(
                fit,
                "this fit is not inside a material folder (MAT/fits/NAME or an AxF in MAT); name the material with --material: its measured geometries judge the conversion",
            )
        })?,
    };
    let mut output = opts.output.clone();
    output.inputs.push(fit.to_path_buf());
    output.inputs.push(material_dir.clone());
    let prepared = prepare(out, OutputKind::Export, &output)?;
    let mut notes = prepared.notes.clone();
    if let Some(r) = &prepared.replaces {
        notes.push(format!("replaces {r}"));
    }
    let (maps, producer) = read_fit_with_producer(fit)?;
    let load = if opts.measured {
        LoadOptions::default()
    } else {
        LoadOptions::geometry_only()
    };
    let mut load_progress = |f: f32| progress(0.3 * f);
    let material = Material::load(&material_dir, load, &mut load_progress)?;
    if (material.width, material.height) != (maps.width, maps.height) {
        return Err(FormatError::invalid(
            fit,
            format!(
                "the fit is {} x {} pixels but its material {} is {} x {}",
                maps.width,
                maps.height,
                material_dir.display(),
                material.width,
                material.height
            ),
        ));
    }
    let images = crate::io::images::observations(&material);
    let converting = std::time::Instant::now();
    let conversion = convert::convert(&maps, &material, &images, opts.refine, &|f| {
        progress(0.3 + 0.65 * f)
    })
    .ok_or_else(|| FormatError::Cancelled {
        path: out.to_path_buf(),
    })?;
    let convert_seconds = converting.elapsed().as_secs_f64();
    drop(material);
    let prov = provenance(fit, &material_dir, &producer, &conversion, opts.format);
    let files = files(&conversion, opts.format, &prov)?;
    let sizes = files.iter().map(|(n, b)| (n.clone(), b.len())).collect();
    let folder = prepared.path().to_path_buf();
    prepared.replace_dir(|tmp| {
        for (name, bytes) in &files {
            let p = tmp.join(name);
            std::fs::write(&p, bytes).map_err(|e| FormatError::io(&p, "cannot write", e))?;
        }
        Ok(())
    })?;
    progress(1.0);
    Ok(ExportReport {
        folder,
        files: sizes,
        error: conversion.error,
        invalid: conversion.maps.invalid,
        seconds: (convert_seconds, started.elapsed().as_secs_f64()),
        notes,
    })
}
