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
    /// Output .exr (linear) or .png (exposure, sRGB).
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

pub(crate) fn run_render(a: &RenderArgs) -> Result<()> {
    render(
        &a.material,
        &a.fit,
        a.image.as_deref(),
        a.light,
        &a.out,
        a.exposure,
        a.force,
    )
}

pub(crate) fn run_convert(a: ConvertArgs) -> Result<()> {
    convert(&a.input, &a.output, a.id, a.force)
}

fn render(
    material: &Path,
    fit: &Path,
    image: Option<&str>,
    light: Option<Vec3>,
    out: &Path,
    exposure: f32,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("exr" | "png")) {
        bail!("{}: output must end in .exr or .png", out.display());
    }
    let prepared = prepare(
        out,
        OutputKind::Image,
        &OutputOptions {
            force,
            inputs: vec![material.to_path_buf(), fit.to_path_buf()],
        },
    )?;
    print_notes(&prepared.notes);
    let mat = Material::load(material, LoadOptions::geometry_only(), &mut |_| true)?;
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
    let (w, h) = (mat.width, mat.height);
    let channels: Vec<Vec<f32>> = if let Some(name) = image {
        let obs = rerender::observations(&mat);
        if let Some(MeasuredImage { geometry: o, .. }) =
            obs.iter().find(|o| o.name.to_string() == name)
        {
            let mut img = vec![0.0; w * h];
            rerender::render_observation(&maps, &mat.xyz_mm, o, &mut img);
            vec![img]
        } else {
            let rgb: Vec<_> = obs
                .iter()
                .filter(|o| o.name.without_colour().to_string() == name && o.name.colour.is_some())
                .collect();
            if rgb.len() != 3 {
                bail!(
                    "{}: no image named {name:?} (pan channels like pan_cv01_il009_rot000, poly channels like poly_cv01_il026_rot000_R, or a poly image without colour)",
                    material.display()
                );
            }
            rgb.iter()
                .map(|MeasuredImage { geometry: o, .. }| {
                    let mut img = vec![0.0; w * h];
                    rerender::render_observation(&maps, &mat.xyz_mm, o, &mut img);
                    img
                })
                .collect()
        }
    } else {
        let light_mm = light.context("--light or --image is required")?;
        // The window's rule: seen from the camera of the observation it
        // opens on (observation 0), irradiance 1 at 500 mm.
        let fl = rerender::free_light(&rerender::observations(&mat), 0, light_mm);
        let rad = rerender::render_free_light(&maps, &mat.xyz_mm, &fl);
        (0..3).map(|c| rad.iter().map(|p| p[c]).collect()).collect()
    };
    match ext.as_deref() {
        Some("exr") => {
            let names: &[&str] = if channels.len() == 1 {
                &["Y"]
            } else {
                &["R", "G", "B"]
            };
            let specs: Vec<ChannelSpec> = names.iter().map(|n| ChannelSpec::float(*n)).collect();
            prepared.write_file(|tmp| {
                exr_io::write_planes_marked(tmp, w, h, &specs, &channels, true)
            })?;
        }
        Some("png") => {
            let mut rgb = Vec::with_capacity(w * h * 3);
            for i in 0..w * h {
                let px = if channels.len() == 1 {
                    [channels[0][i]; 3]
                } else {
                    [channels[0][i], channels[1][i], channels[2][i]]
                };
                rgb.extend(rerender::tonemap_srgb8(px.map(|v| v.max(0.0)), exposure));
            }
            let bytes = svbrdf_inspector::io::output::png_bytes(w, h, &rgb);
            prepared.write_files(&[(out.to_path_buf(), bytes)])?;
        }
        _ => bail!("{}: output must end in .exr or .png", out.display()),
    }
    println!("wrote {}", out.display());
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
