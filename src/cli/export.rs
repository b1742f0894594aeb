//! `export`: a fit for renderers (docs/export.md).

use super::{Progress, print_notes};
use anyhow::Result;
use std::path::PathBuf;
use svbrdf_inspector::export::{ExportOptions, Format, export_fit};
use svbrdf_inspector::io::output::OutputOptions;

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct ExportArgs {
    /// gltf, materialx or usd.
    #[arg(long, value_parser = Format::parse)]
    pub(crate) format: Format,
    /// The fit: a maps folder (MAT/fits/NAME) or an .axf file.
    pub(crate) fit: PathBuf,
    /// The export folder to write (new, or an earlier export of ours with --force).
    pub(crate) out: PathBuf,
    /// The material whose measured geometries judge the conversion (default: the fit's own).
    #[arg(long)]
    pub(crate) material: Option<PathBuf>,
    /// Keep the closed form (no per-pixel refinement against the Ward fit under half the measured geometries).
    #[arg(long)]
    pub(crate) no_refine: bool,
    /// Do not read the measurement (faster; the error relative to the fit's own is then not measured).
    #[arg(long)]
    pub(crate) geometry_only: bool,
    /// Replace an earlier export of this program at OUT (never anything else).
    #[arg(long)]
    pub(crate) force: bool,
}

pub(crate) fn run(a: ExportArgs) -> Result<()> {
    let opts = ExportOptions {
        format: a.format,
        material: a.material,
        refine: !a.no_refine,
        measured: !a.geometry_only,
        output: OutputOptions {
            force: a.force,
            inputs: Vec::new(),
        },
    };
    let progress = Progress::new("export");
    let r = export_fit(&a.fit, &a.out, &opts, &|f| {
        progress.update((f * 100.0) as i32, "");
        true
    })?;
    print_notes(&r.notes);
    let e = &r.error;
    println!(
        "exported {} as {} to {}",
        a.fit.display(),
        a.format.name(),
        r.folder.display()
    );
    println!(
        "conversion error over {} measured geometries ({} values):",
        e.images, e.values
    );
    println!("  MAD glTF vs Ward fit        {:.5}", e.mad_gltf_ward);
    println!(
        "  MAD closed form vs Ward fit {:.5}",
        e.mad_closed_form_ward
    );
    if let (Some(m), Some(c)) = (
        e.mad_gltf_ward_not_refined_on,
        e.mad_closed_form_not_refined_on,
    ) {
        println!("  on the images the refinement did not use: refined {m:.5}, closed form {c:.5}");
    }
    match (e.mad_ward_measured, e.mad_gltf_measured, e.relative) {
        (Some(w), Some(g), Some(rel)) => {
            println!("  MAD Ward fit vs measured    {w:.5}");
            println!("  MAD glTF vs measured        {g:.5}");
            println!("  conversion / fit error      {rel:.3}");
        }
        _ => println!("  (measurement not read: no error relative to the fit's own)"),
    }
    if e.refined_pixels > 0 {
        println!(
            "  refined {} pixels, median roughness scale {:.2}",
            e.refined_pixels, e.median_scale
        );
    }
    if r.invalid > 0 {
        println!(
            "  {} invalid pixels exported as the neutral value (base 0.18, no specular, roughness 1)",
            r.invalid
        );
    }
    let total: usize = r.files.iter().map(|(_, b)| b).sum();
    println!(
        "{} files, {:.1} MB; conversion {:.1} s, all {:.1} s",
        r.files.len(),
        total as f64 / 1e6,
        r.seconds.0,
        r.seconds.1
    );
    Ok(())
}
