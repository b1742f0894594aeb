//! Exports for renderers (docs/export.md): each format's own validator accepts
//! what we write (the Khronos glTF Validator, MaterialX's `validate()`,
//! OpenUSD's validators), textures read back as written, the conversion's
//! error is reported and carried as provenance, and bad requests are refused.

use crate::common::{TempDir, run, simulate};
use std::path::{Path, PathBuf};
use svbrdf_inspector::export::convert::{NEUTRAL, convert};
use svbrdf_inspector::export::textures::{Slot, Texture, dequantise};
use svbrdf_inspector::export::{Format, files};
use svbrdf_inspector::io::maps_folder::{Producer, read_fit, write_fit};
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};

/// Runs one validator when its tool is here. Where
/// `SVBRDF_EXPORT_VALIDATORS_REQUIRED` is set (CI installs them all), a
/// missing tool fails the test.
fn validate(tool: &str, args: &[&str], what: &str) -> Option<String> {
    let out = std::process::Command::new(tool).args(args).output();
    let required = std::env::var_os("SVBRDF_EXPORT_VALIDATORS_REQUIRED").is_some();
    match out {
        Ok(o) if o.status.success() => Some(String::from_utf8_lossy(&o.stdout).into_owned()),
        Ok(o) => {
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            let missing = text.contains("ModuleNotFoundError")
                || text.contains("ERR_MODULE_NOT_FOUND")
                || text.contains("Cannot find package");
            assert!(
                missing && !required,
                "{what} refused the export (or is missing while required):\n{text}"
            );
            println!("note: {what} is not installed here; skipped (see .ci/run)");
            None
        }
        Err(e) => {
            assert!(!required, "{what}: cannot run {tool}: {e}");
            println!("note: {tool} is not here; {what} skipped");
            None
        }
    }
}

fn tools() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/validate")
}

fn export(fit: &Path, out: &Path, format: &str, extra: &[&str]) -> (i32, String) {
    let mut args = vec!["export", "--format", format];
    args.extend_from_slice(extra);
    let (f, o) = (fit.to_str().unwrap(), out.to_str().unwrap());
    args.extend([f, o]);
    run(&args)
}

#[test]
fn every_format_passes_its_own_validator_and_carries_its_provenance() {
    let tmp = TempDir::new("export-valid");
    let mats = simulate(tmp.path(), 1, 32, 7, 0.01, false);
    let fit = mats[0].join("fits/ground-truth");
    for (format, main) in [
        ("gltf", "material.gltf"),
        ("materialx", "material.mtlx"),
        ("usd", "material.usda"),
    ] {
        let out = tmp.path().join(format!("export-{format}"));
        let (code, text) = export(&fit, &out, format, &[]);
        println!("{text}");
        assert_eq!(code, 0, "{text}");
        assert!(text.contains("MAD glTF vs Ward fit") && text.contains("conversion / fit error"));
        let main_path = out.join(main);
        let m = main_path.to_str().unwrap();
        let report = match format {
            "gltf" => validate(
                "node",
                &[tools().join("gltf.mjs").to_str().unwrap(), m],
                "the Khronos glTF Validator",
            ),
            "materialx" => validate(
                "python3",
                &[tools().join("materialx.py").to_str().unwrap(), m],
                "MaterialX",
            ),
            _ => validate(
                "python3",
                &[tools().join("usd.py").to_str().unwrap(), m],
                "OpenUSD",
            ),
        };
        if let Some(r) = report {
            println!("{format} validator:\n{}", &r[..r.len().min(1500)]);
            if format == "gltf" {
                let v: serde_json::Value = serde_json::from_str(&r).unwrap();
                assert_eq!(v["issues"]["numErrors"], 0, "{r}");
                assert_eq!(v["issues"]["numWarnings"], 0, "{r}");
            }
        }
        // Provenance: in export.json and in the format's own place.
        let marker: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("export.json")).unwrap()).unwrap();
        assert_eq!(marker["format"], "svbrdf-inspector-export");
        let prov = &marker["provenance"];
        assert_eq!(prov["method"], "ground-truth");
        assert_eq!(prov["material"], "mat0001");
        let mad = prov["conversion"]["mad_gltf_ward"].as_f64().unwrap();
        assert!(mad.is_finite() && mad > 0.0 && mad < 0.2, "{mad}");
        let text = std::fs::read_to_string(&main_path).unwrap();
        match format {
            "gltf" => {
                let g: serde_json::Value = serde_json::from_str(&text).unwrap();
                assert!(
                    g["asset"]["generator"]
                        .as_str()
                        .unwrap()
                        .starts_with("svbrdf-inspector")
                );
                assert_eq!(
                    g["asset"]["extras"]["conversion"]["mad_gltf_ward"].as_f64(),
                    Some(mad)
                );
                // The quad has the sample's physical size, in metres.
                let maps = read_fit(&fit).unwrap().0;
                let max = &g["accessors"][0]["max"];
                assert!(
                    (max[0].as_f64().unwrap() - f64::from(maps.width_mm) / 1000.0).abs() < 1e-6
                );
            }
            "materialx" => {
                assert!(text.contains("svbrdf_provenance=") && text.contains("mad_gltf_ward"));
            }
            _ => assert!(
                text.contains("customLayerData") && text.contains("conversion_mad_gltf_ward")
            ),
        }
    }
}

#[test]
fn textures_read_back_as_written_and_invalid_pixels_export_neutral() {
    let tmp = TempDir::new("export-round-trip");
    let mats = simulate(tmp.path(), 1, 24, 11, 0.01, false);
    let (mut maps, _) = read_fit(&mats[0].join("fits/ground-truth")).unwrap();
    // Three pixels without a value.
    let mut validity = vec![1.0; maps.len()];
    for i in [0, 100, 575] {
        validity[i] = 0.0;
    }
    maps.validity = Some(validity);
    let holes = mats[0].join("fits/holes");
    write_fit(
        &holes,
        &maps,
        &Producer {
            method: "test".into(),
            settings: serde_json::json!({}),
            seconds: 0.0,
        },
    )
    .unwrap();
    let material = Material::load(&mats[0], LoadOptions::geometry_only(), &mut |_| true).unwrap();
    let images = svbrdf_inspector::io::images::observations(&material);
    let conv = convert(&maps, &material, &images, true, &|_| true).unwrap();
    assert_eq!(conv.maps.invalid, 3);
    assert_eq!(conv.maps.params[100], NEUTRAL);
    // Geometry only: no error against the measurement.
    assert!(conv.error.mad_ward_measured.is_none() && conv.error.relative.is_none());
    let written = files(&conv, Format::Gltf, &serde_json::json!({})).unwrap();
    for slot in svbrdf_inspector::export::gltf::SLOTS {
        let (_, bytes) = written.iter().find(|(n, _)| n == slot.file()).unwrap();
        let back = Texture::read_png(slot.file(), bytes).expect("a 16-bit PNG");
        assert_eq!(back, slot.texture(&conv.maps), "{}", slot.file());
    }
    // Base colour is sRGB-encoded, data linear; the neutral pixel reads 0.18.
    let base = Slot::BaseColour.texture(&conv.maps);
    let srgb = dequantise(base.data[100 * 3]);
    let linear = if srgb <= 0.04045 {
        srgb / 12.92
    } else {
        ((srgb + 0.055) / 1.055).powf(2.4)
    };
    assert!((linear - 0.18).abs() < 1e-4, "{linear}");
    let rough = Slot::MetallicRoughness.texture(&conv.maps);
    assert_eq!(
        rough.data[100 * 3 + 1],
        65535,
        "roughness 1 at the neutral pixel"
    );
    // The command says how many.
    let out = tmp.path().join("holes-export");
    let (code, text) = export(&holes, &out, "gltf", &["--geometry-only"]);
    assert_eq!(code, 0, "{text}");
    assert!(
        text.contains("3 invalid pixels exported as the neutral value"),
        "{text}"
    );
    assert!(text.contains("measurement not read"), "{text}");
}

#[test]
fn bad_requests_are_refused_with_the_reason_and_nothing_written() {
    let tmp = TempDir::new("export-refused");
    let mats = simulate(tmp.path(), 1, 16, 3, 0.01, false);
    let fit = mats[0].join("fits/ground-truth");
    let out = tmp.path().join("e");
    // An unknown format.
    let (code, text) = export(&fit, &out, "fbx", &[]);
    assert_ne!(code, 0);
    assert!(
        text.contains("unknown export format") && text.contains("gltf, materialx or usd"),
        "{text}"
    );
    assert!(!out.exists());
    // Over an input: the fit itself, and into the material folder.
    let (code, text) = export(&fit, &fit, "gltf", &["--force"]);
    assert_ne!(code, 0);
    assert!(
        text.contains("input of this command") || text.contains("ground truth"),
        "{text}"
    );
    assert!(read_fit(&fit).is_ok(), "the fit is intact");
    let (code, text) = export(&fit, &mats[0].join("out"), "gltf", &[]);
    assert_ne!(code, 0);
    assert!(text.contains("measurement files"), "{text}");
    // A folder that is not ours.
    let theirs = tmp.path().join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::write(theirs.join("notes.txt"), b"mine").unwrap();
    let (code, text) = export(&fit, &theirs, "usd", &["--force"]);
    assert_ne!(code, 0);
    assert!(
        text.contains("not a renderer export of this program")
            || text.contains("choose a new name"),
        "{text}"
    );
    assert_eq!(std::fs::read(theirs.join("notes.txt")).unwrap(), b"mine");
    // Our own earlier export: refused without --force, replaced with it.
    let (code, text) = export(&fit, &out, "gltf", &["--no-refine"]);
    assert_eq!(code, 0, "{text}");
    let (code, text) = export(&fit, &out, "usd", &[]);
    assert_ne!(code, 0);
    assert!(text.contains("--force"), "{text}");
    let (code, text) = export(&fit, &out, "usd", &["--force"]);
    assert_eq!(code, 0, "{text}");
    assert!(out.join("material.usda").is_file() && !out.join("material.gltf").exists());
    // A fit outside any material folder needs --material.
    let lone = tmp.path().join("lone");
    svbrdf_inspector::io::maps_folder::write_fit(
        &lone,
        &read_fit(&fit).unwrap().0,
        &Producer {
            method: "test".into(),
            settings: serde_json::json!({}),
            seconds: 0.0,
        },
    )
    .unwrap();
    let (code, text) = export(&lone, &tmp.path().join("e2"), "gltf", &[]);
    assert_ne!(code, 0);
    assert!(text.contains("--material"), "{text}");
    let m = mats[0].to_str().unwrap();
    let (code, text) = export(&lone, &tmp.path().join("e2"), "gltf", &["--material", m]);
    assert_eq!(code, 0, "{text}");
}
