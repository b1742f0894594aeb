//! `simulate`: a test set in the scanner layout, or a directional-light capture.

#[allow(clippy::wildcard_imports)]
use super::*;

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct SimulateArgs {
    /// Output folder (materials go to OUT/matNNNN).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Number of materials.
    #[arg(long, default_value_t = 8)]
    pub(crate) materials: usize,
    /// Edge length in pixels.
    #[arg(long, default_value_t = 128)]
    pub(crate) size: usize,
    /// Seed (the same seed gives the same bytes).
    #[arg(long, default_value_t = 2019)]
    pub(crate) seed: u64,
    /// Relative sensor noise.
    #[arg(long, default_value_t = 0.01)]
    pub(crate) noise: f32,
    /// Skip the linear-light-source images.
    #[arg(long)]
    pub(crate) no_lls: bool,
    /// Instead of a scanner set: a directional-light capture of this shape
    /// (`sphere`: every normal of the visible hemisphere; `ridges`: a height
    /// field whose flanks reach 80 degrees and shadow each other), with 16-bit
    /// PNGs, a mask and per-light colours and strengths, into OUT itself.
    #[arg(long, value_name = "SHAPE")]
    pub(crate) capture: Option<String>,
    /// With --capture: the number of lights.
    #[arg(long, default_value_t = 96)]
    pub(crate) lights: usize,
    /// With --capture ridges: no cast shadows (only attached ones).
    #[arg(long)]
    pub(crate) no_shadows: bool,
    /// With --capture ridges: one bounce of diffuse light between the
    /// flanks (a lit flank lights its shadowed neighbour) instead of a
    /// constant 3 % in cast shadows.
    #[arg(long)]
    pub(crate) interreflection: bool,
    /// A scanner set's relief: family (each family's own threads, grain or
    /// brushing), ridges (threads whose flanks reach 80 degrees and shadow
    /// each other) or dome (a hemisphere on the sample: every normal up to
    /// the rim); the reflectance maps stay the family's.
    #[arg(long, default_value = "family")]
    pub(crate) geometry: String,
    /// With --capture: shift each image by up to this many pixels against
    /// the mask and the truth (registration error).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) misregister: f32,
    /// With --capture: the lights' largest zenith angle in degrees.
    #[arg(long, default_value_t = 70.0)]
    pub(crate) max_zenith: f32,
    /// The material's true BRDF: ward (the fitted model), ggx (microfacet
    /// lobe with Smith masking, the Ward widths as roughness) or sheen (a
    /// fabric sheen lobe on GGX); with --capture also ggx-aniso and beckmann.
    #[arg(long, default_value = "ward")]
    pub(crate) brdf: String,
    /// Clip reflectance factors above this value (stored as -1, as a
    /// saturated sensor pixel).
    #[arg(long)]
    pub(crate) saturation: Option<f32>,
    /// Calibration error: render every LED up to this many mm away from
    /// where the calibration file says it is.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) led_error: f32,
    /// Intensity drift: each LED up to this fraction brighter or darker.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) drift: f32,
}

/// The largest `--size` of a scanner set.
const MAX_SET_SIZE: usize = 2048;
/// The most `--materials` of a set.
const MAX_SET_MATERIALS: usize = 10_000;

pub(crate) fn run(a: SimulateArgs) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let SimulateArgs {
        out,
        materials,
        size,
        seed,
        noise,
        no_lls,
        capture,
        lights,
        no_shadows,
        interreflection,
        geometry,
        misregister,
        max_zenith,
        brdf,
        saturation,
        led_error,
        drift,
    } = a;
    if let Some(shape) = capture {
        return capture_command(
            &out,
            &shape,
            &brdf,
            (size, lights, max_zenith),
            seed,
            (noise, !no_shadows, misregister, interreflection),
        );
    }
    if size < 8 || materials == 0 {
        bail!("--size must be at least 8 and --materials at least 1");
    }
    // Checked before anything is written: a simulated material holds about
    // 780 half-float images of size^2 pixels in memory while it is made.
    if size > MAX_SET_SIZE || materials > MAX_SET_MATERIALS {
        bail!(
            "--size {size} --materials {materials}: at most {MAX_SET_SIZE} px and {MAX_SET_MATERIALS} materials (a {MAX_SET_SIZE}^2 material takes about {} GB while simulated)",
            (MAX_SET_SIZE * MAX_SET_SIZE * 780 * 2) >> 30
        );
    }
    let Some(geometry_kind) = svbrdf_inspector::sim::steep::Geometry::parse(&geometry) else {
        bail!(
            "--geometry {geometry:?}: expected one of {}",
            svbrdf_inspector::sim::steep::Geometry::NAMES.join(", ")
        );
    };
    let Some(truth) = svbrdf_inspector::sim::scanner::ScanTruth::parse(&brdf) else {
        bail!("--brdf {brdf:?}: a scanner set takes ward, ggx or sheen");
    };
    if saturation.is_some_and(|s| !(s.is_finite() && s > 0.0))
        || !(led_error.is_finite() && led_error >= 0.0)
        || !(0.0..1.0).contains(&drift)
    {
        bail!("--saturation must be positive, --led-error >= 0 and --drift in [0, 1)");
    }
    let spec = SetSpec {
        materials,
        size,
        seed,
        settings: ScanSettings {
            noise,
            lls: !no_lls,
            truth,
            saturation,
            led_error_mm: led_error,
            drift,
            ..ScanSettings::default()
        },
        geometry: geometry_kind,
    };
    let prepared = prepare(&out, OutputKind::SimulatedSet, &OutputOptions::default())?;
    print_notes(&prepared.notes);
    // Leftovers of a killed run (half-built materials) go first, and are named.
    for k in 0..materials {
        print_notes(&svbrdf_inspector::io::output::recover(
            &out.join(format!("mat{:04}", k + 1)),
        )?);
    }
    let before = (0..materials)
        .filter(|k| out.join(format!("mat{:04}", k + 1)).is_dir())
        .count();
    if before > 0 {
        eprintln!(
            "resuming: {before} of {materials} materials exist in {}; simulating the rest",
            out.display()
        );
    }
    let t = std::time::Instant::now();
    let dirs = simulate_set(&out, &spec, &mut progress_bar("simulating"))?;
    drop(prepared);
    println!(
        "wrote {} materials to {} in {:.1} s",
        dirs.len(),
        out.display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `simulate --capture`: a directional-light capture, built in a temporary
/// folder and swapped into place.
fn capture_command(
    out: &Path,
    shape: &str,
    brdf: &str,
    (size, lights, max_zenith): (usize, usize, f32),
    seed: u64,
    (noise, shadows, misregister, interreflection): (f32, bool, f32, bool),
) -> Result<()> {
    use svbrdf_inspector::io::output::{CAPTURE_FORMAT, OutputKind, OutputOptions, prepare};
    use svbrdf_inspector::sim::capture::{CaptureSpec, write_capture};
    let Some(shape_kind) = svbrdf_inspector::sim::capture::CaptureShape::parse(shape) else {
        bail!("--capture {shape:?}: the shapes are: sphere, ridges");
    };
    if !(8..=2048).contains(&size)
        || lights == 0
        || !(0.0..90.0).contains(&max_zenith)
        || !(0.0..=4.0).contains(&misregister)
    {
        bail!(
            "--capture needs --size 8-2048, --lights >= 1, --max-zenith below 90 and --misregister 0-4 px"
        );
    }
    let Some(truth) = svbrdf_inspector::sim::truth::TruthBrdf::named(brdf) else {
        bail!(
            "--brdf {brdf:?}: expected one of {}",
            svbrdf_inspector::sim::truth::TruthBrdf::NAMES.join(", ")
        );
    };
    let spec = CaptureSpec {
        shape: shape_kind,
        size,
        lights,
        max_zenith_deg: max_zenith,
        noise,
        seed,
        brdf: truth,
        shadows,
        misregistration_px: misregister,
        interreflection,
        ..CaptureSpec::default()
    };
    let prepared = prepare(out, OutputKind::SimulatedCapture, &OutputOptions::default())?;
    print_notes(&prepared.notes);
    let t = std::time::Instant::now();
    prepared.replace_dir(|tmp| {
        write_capture(tmp, &spec)?;
        let marker = serde_json::json!({
            "format": CAPTURE_FORMAT,
            "shape": shape,
            "brdf": brdf,
            "size": size,
            "lights": lights,
            "max_zenith_deg": max_zenith,
            "seed": seed,
            "noise": noise,
            "shadows": shadows,
            "misregister_px": misregister,
            "interreflection": interreflection,
        });
        svbrdf_inspector::io::atomic::write_bytes_atomically(
            &tmp.join(svbrdf_inspector::io::output::SET_MARKER),
            marker.to_string().as_bytes(),
        )
    })?;
    println!(
        "wrote a {size} x {size} {shape} capture ({brdf}) with {lights} lights to {} in {:.1} s (true normals in truth/normal.exr)",
        out.display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
