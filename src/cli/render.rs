//! `render` (a fit under a measured observation or a free light) and `convert`
//! (maps folder <-> AxF).

#[allow(clippy::wildcard_imports)]
use super::*;

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
// One of the two, and a missing one names both.
#[command(group(clap::ArgGroup::new("what").required(true).args(["image", "light"])))]
pub(crate) struct RenderArgs {
    /// The material folder (geometry and calibration).
    #[arg(long)]
    pub(crate) material: PathBuf,
    /// The fit (maps folder or AxF file).
    #[arg(long)]
    pub(crate) fit: PathBuf,
    /// A measured image: a pan channel, a poly channel, or a poly image name without colour (RGB).
    #[arg(long, conflicts_with = "light")]
    pub(crate) image: Option<String>,
    /// A free point light at X,Y,Z mm: radiance, irradiance 1 at 500 mm, seen
    /// from the camera of observation 0 (as the window's free light, which
    /// opens on it).
    #[arg(long, value_parser = parse_vec3)]
    pub(crate) light: Option<Vec3>,
    /// Write a perceptual error map instead of the rendering: `flip` (NVIDIA
    /// FLIP on the images as displayed at --exposure) or `deltae2000` (CIEDE2000
    /// of the linear colours at --exposure, D65 white), between the measured
    /// image (or --against) and the fit under it (docs/metrics.md#perceptual-errors).
    #[arg(long, value_parser = parse_perceptual)]
    pub(crate) error: Option<Perceptual>,
    /// With --error: compare with this fit re-rendered instead of the measurement.
    #[arg(long, requires = "error")]
    pub(crate) against: Option<PathBuf>,
    /// Output .exr (linear; an error map's one channel `Y`, NaN where a pixel
    /// has no value) or .png (exposure, sRGB; an error map in FLIP's magma
    /// colours, 0 to 1 for FLIP, 0 to 10 for Delta E).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Exposure in stops for PNG output.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) exposure: f32,
    /// Replace an earlier output of this program at the output path (never anything else).
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct ConvertArgs {
    /// The fit to read: a maps folder or an .axf file.
    pub(crate) input: PathBuf,
    /// What to write: an .axf file, or a new maps folder.
    pub(crate) output: PathBuf,
    /// The material id written into an AxF file (default: the input's material folder name, else mat0001).
    #[arg(long)]
    pub(crate) id: Option<String>,
    /// Replace an earlier output of this program at the output path (never anything else).
    #[arg(long)]
    pub(crate) force: bool,
}

use svbrdf_inspector::metrics::perceptual::Perceptual;
use svbrdf_inspector::model::SvbrdfMaps;

fn parse_perceptual(s: &str) -> Result<Perceptual, String> {
    Perceptual::parse(s).ok_or_else(|| format!("{s:?}: the error maps are flip and deltae2000"))
}

pub(crate) fn run_render(a: &RenderArgs) -> Result<()> {
    render(a)
}

pub(crate) fn run_convert(a: ConvertArgs) -> Result<()> {
    convert(&a.input, &a.output, a.id, a.force)
}

/// The fit's (or a material's) maps, checked to be the material's size.
fn fit_of_size(fit: &Path, material: &Path, mat: &Material) -> Result<SvbrdfMaps> {
    let maps = read_any_fit(fit)?;
    if (maps.width, maps.height) != (mat.width, mat.height) {
        bail!(
            "{}: fit is {} x {}, material {} is {} x {}",
            fit.display(),
            maps.width,
            maps.height,
            material.display(),
            mat.width,
            mat.height
        );
    }
    Ok(maps)
}

/// The measured images `name` names: one pan or poly channel, or a poly
/// image's three channels.
fn named_images(mat: &Material, material: &Path, name: &str) -> Result<Vec<MeasuredImage>> {
    let obs = rerender::observations(mat);
    if let Some(o) = obs.iter().find(|o| o.name.to_string() == name) {
        return Ok(vec![*o]);
    }
    let rgb: Vec<MeasuredImage> = obs
        .iter()
        .filter(|o| o.name.without_colour().to_string() == name && o.name.colour.is_some())
        .copied()
        .collect();
    if rgb.len() != 3 {
        bail!(
            "{}: no image named {name:?} (pan channels like pan_cv01_il009_rot000, poly channels like poly_cv01_il026_rot000_R, or a poly image without colour)",
            material.display()
        );
    }
    Ok(rgb)
}

fn render(a: &RenderArgs) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    if a.error.is_some() && a.image.is_none() {
        bail!(
            "--error compares a fit with a measured image: name the image with --image, not --light"
        );
    }
    let out = a.out.as_path();
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("exr" | "png")) {
        bail!("{}: output must end in .exr or .png", out.display());
    }
    let mut inputs = vec![a.material.clone(), a.fit.clone()];
    inputs.extend(a.against.clone());
    let prepared = prepare(
        out,
        OutputKind::Image,
        &OutputOptions {
            force: a.force,
            inputs,
        },
    )?;
    print_notes(&prepared.notes);
    let options = if a.error.is_some() && a.against.is_none() {
        LoadOptions::default()
    } else {
        LoadOptions::geometry_only()
    };
    let mat = Material::load(&a.material, options, &mut |_| true)?;
    let maps = fit_of_size(&a.fit, &a.material, &mat)?;
    let (w, h) = (mat.width, mat.height);
    let under = |maps: &SvbrdfMaps, images: &[MeasuredImage]| -> Vec<Vec<f32>> {
        images
            .iter()
            .map(|im| {
                let mut img = vec![0.0; w * h];
                rerender::render_observation(maps, &mat.xyz_mm, &im.geometry, &mut img);
                img
            })
            .collect()
    };
    let channels: Vec<Vec<f32>> = if let Some(name) = a.image.as_deref() {
        let images = named_images(&mat, &a.material, name)?;
        let rendered = under(&maps, &images);
        if let Some(kind) = a.error {
            let reference = if let Some(other) = &a.against {
                under(&fit_of_size(other, &a.material, &mat)?, &images)
            } else {
                images
                    .iter()
                    .map(|im| {
                        let mut img = vec![0.0; w * h];
                        im.values_into(&mat, &mut img);
                        img
                    })
                    .collect()
            };
            return write_error_map(
                prepared,
                out,
                ext.as_deref(),
                kind,
                (w, h),
                &reference,
                &rendered,
                a.exposure,
            );
        }
        rendered
    } else {
        let light_mm = a.light.context("--light or --image is required")?;
        // The window's rule: seen from the camera of the observation it
        // opens on (observation 0), irradiance 1 at 500 mm.
        let fl = rerender::free_light(&rerender::observations(&mat), 0, light_mm);
        let rad = rerender::render_free_light(&maps, &mat.xyz_mm, &fl);
        (0..3).map(|c| rad.iter().map(|p| p[c]).collect()).collect()
    };
    if ext.as_deref() == Some("exr") {
        let names: &[&str] = if channels.len() == 1 {
            &["Y"]
        } else {
            &["R", "G", "B"]
        };
        let specs: Vec<ChannelSpec> = names.iter().map(|n| ChannelSpec::float(*n)).collect();
        prepared
            .write_file(|tmp| exr_io::write_planes_marked(tmp, w, h, &specs, &channels, true))?;
    } else {
        let mut rgb = Vec::with_capacity(w * h * 3);
        for i in 0..w * h {
            rgb.extend(rerender::tonemap_srgb8(
                rgb_at(&channels, i).map(|v| v.max(0.0)),
                a.exposure,
            ));
        }
        let bytes = svbrdf_inspector::io::output::png_bytes(w, h, &rgb);
        prepared.write_files(&[(out.to_path_buf(), bytes)])?;
    }
    println!("wrote {}", out.display());
    Ok(())
}

/// Pixel `i` of one grey or three colour planes as RGB.
fn rgb_at(planes: &[Vec<f32>], i: usize) -> [f32; 3] {
    if planes.len() == 1 {
        [planes[0][i]; 3]
    } else {
        [planes[0][i], planes[1][i], planes[2][i]]
    }
}

/// `render --error`: the perceptual map between `reference` and `test` (grey
/// or RGB planes), over the pixels both have, written as EXR (NaN where none)
/// or PNG (magma, black where none), its mean printed.
#[allow(clippy::too_many_arguments)]
fn write_error_map(
    prepared: svbrdf_inspector::io::output::Prepared,
    out: &Path,
    ext: Option<&str>,
    kind: Perceptual,
    (w, h): (usize, usize),
    reference: &[Vec<f32>],
    test: &[Vec<f32>],
    exposure: f32,
) -> Result<()> {
    use svbrdf_inspector::metrics::perceptual::{ImagePair, mean_finite};
    let have =
        |planes: &[Vec<f32>], i: usize| planes.iter().all(|p| p[i] >= 0.0 && p[i].is_finite());
    let valid: Vec<bool> = (0..w * h)
        .map(|i| have(reference, i) && have(test, i))
        .collect();
    let r: Vec<[f32; 3]> = (0..w * h).map(|i| rgb_at(reference, i)).collect();
    let t: Vec<[f32; 3]> = (0..w * h).map(|i| rgb_at(test, i)).collect();
    let map = kind.map(
        &ImagePair {
            width: w,
            height: h,
            reference: &r,
            test: &t,
            valid: &valid,
        },
        exposure,
    )?;
    if ext == Some("exr") {
        prepared.write_file(|tmp| {
            exr_io::write_planes_marked(
                tmp,
                w,
                h,
                &[ChannelSpec::float("Y")],
                std::slice::from_ref(&map),
                true,
            )
        })?;
    } else {
        use svbrdf_inspector::metrics::perceptual::{magma, scale_top};
        let top = scale_top(kind);
        let mut rgb = Vec::with_capacity(w * h * 3);
        for &e in &map {
            rgb.extend(if e.is_finite() {
                magma(e / top)
            } else {
                [0; 3]
            });
        }
        let bytes = svbrdf_inspector::io::output::png_bytes(w, h, &rgb);
        prepared.write_files(&[(out.to_path_buf(), bytes)])?;
    }
    let valid_px = valid.iter().filter(|&&v| v).count();
    match mean_finite(&map) {
        Some(m) => println!(
            "wrote {} ({}: mean {m:.4} over {valid_px} of {} pixels)",
            out.display(),
            kind.name(),
            w * h
        ),
        None => println!(
            "wrote {} ({}: no pixel has both values)",
            out.display(),
            kind.name()
        ),
    }
    Ok(())
}

/// `convert`: maps folder <-> AxF, by the output rules (docs/outputs.md).
fn convert(
    input: &std::path::Path,
    output: &std::path::Path,
    id: Option<String>,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::axf::{is_axf, write_axf};
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    // A material folder is not a fit: say which fits it has.
    if input.is_dir() && !input.join("fit.json").exists() {
        let fits = svbrdf_inspector::io::fits::list_fits(input);
        if fits.is_empty() {
            bail!(
                "{}: not a fit (no fit.json); convert reads a maps folder such as MATERIAL/fits/reference or an .axf file",
                input.display()
            );
        }
        let named: Vec<String> = fits
            .iter()
            .map(|f| {
                svbrdf_inspector::io::fits::fit_path(input, f)
                    .display()
                    .to_string()
            })
            .collect();
        bail!(
            "{}: a material folder, not a fit; convert one of its fits: {}",
            input.display(),
            named.join(", ")
        );
    }
    let kind = if is_axf(output) {
        OutputKind::Axf
    } else {
        OutputKind::MapsFolder
    };
    let opts = OutputOptions {
        force,
        inputs: vec![input.to_path_buf()],
    };
    let prepared = prepare(output, kind, &opts)?;
    print_notes(&prepared.notes);
    // (After the output rules, which refuse a measurement file there first.)
    // A maps folder has no extension; any other than .axf is a mistake (a
    // folder named out.txt helps nobody).
    if !is_axf(output)
        && let Some(ext) = output.extension()
    {
        bail!(
            "{}: name an AxF file (.axf) or a maps folder (no extension), not .{}",
            output.display(),
            ext.to_string_lossy()
        );
    }
    let maps = read_any_fit(input)?;
    if is_axf(output) {
        // The material folder a maps folder sits in: matXXXX/fits/NAME.
        let id = id.unwrap_or_else(|| {
            input
                .ancestors()
                .find_map(|a| {
                    let n = a.file_name()?.to_string_lossy().into_owned();
                    (n.starts_with("mat") && n.len() == 7).then_some(n)
                })
                .unwrap_or_else(|| "mat0001".into())
        });
        prepared.write_file(|tmp| write_axf(tmp, &maps, &id))?;
    } else {
        let producer = svbrdf_inspector::io::maps_folder::Producer {
            method: "converted".into(),
            settings: serde_json::json!({ "from": input.display().to_string() }),
            seconds: 0.0,
        };
        svbrdf_inspector::io::maps_folder::write_fit_prepared(prepared, &maps, &producer)?;
    }
    println!(
        "{} -> {} ({} x {} px)",
        input.display(),
        output.display(),
        maps.width,
        maps.height
    );
    Ok(())
}
