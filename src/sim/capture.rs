//! Simulated directional-light captures of steep geometry (docs/formats.md#directional-light-captures's layout, as
//! photometric-stereo benchmarks ship them): an orthographic camera looking down
//! `-z`, distant lights on the hemisphere (a Fibonacci spiral over a cap), 16-bit
//! linear PNGs clipped at the sensor's maximum, `mask.png`, and
//! `light_intensities.txt` with a colour and strength per light that the images
//! carry and the reader divides out.
//!
//! The shape is a sphere filling the frame: every normal of the visible
//! hemisphere up to the rim, where attached shadows and grazing light decide the
//! fit. The material is the fitted Ward model or one that is not (GGX, Beckmann,
//! sheen: [`super::truth`]). What is true is written where it is defined:
//! `truth/normal.exr` and `truth/diffuse_albedo.exr` always, the whole fit
//! (`fits/ground-truth`: normal, albedos, lobe; validity = the mask) only for the
//! Ward truth, the one the fit's other maps mean something for.

use super::rng::Rng;
use super::truth::TruthBrdf;
use crate::io::error::{FormatError, Result};
use crate::model::FitRole;
use crate::model::{LocalFrame, SvbrdfMaps, Vec3, WardParams};
use std::fmt::Write as _;
use std::path::Path;

/// The geometry in front of the camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaptureShape {
    /// A sphere filling the frame: every normal of the visible hemisphere.
    Sphere,
    /// A height field of threads along y (three across the frame), each a
    /// cylinder's cross-section whose flanks reach 80 degrees, casting shadows
    /// on each other where they meet.
    Ridges,
}

impl CaptureShape {
    /// By name (`sphere`, `ridges`).
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "sphere" => Some(Self::Sphere),
            "ridges" => Some(Self::Ridges),
            _ => None,
        }
    }
}

pub use super::steep::RIDGE_FLANK_DEG;

/// What to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureSpec {
    /// The geometry.
    pub shape: CaptureShape,
    /// Image edge in pixels (the sphere's diameter is the edge).
    pub size: usize,
    /// Number of lights.
    pub lights: usize,
    /// The lights' largest zenith angle in degrees.
    pub max_zenith_deg: f32,
    /// The material (uniform over the sphere): the fitted model or one that is
    /// not ([`TruthBrdf`]).
    pub brdf: TruthBrdf,
    /// Relative sensor noise (plus a tenth of it additive, of the sensor's range).
    pub noise: f32,
    /// The brightest diffuse value's share of the sensor's range (highlights
    /// above the maximum are clipped, as a real sensor clips them).
    pub exposure: f32,
    /// Seed of the noise and the lights' colours and strengths.
    pub seed: u64,
    /// Cast shadows of a height field (the ridges' flanks on each other).
    pub shadows: bool,
    /// Registration error: each image is shifted by up to this many pixels in
    /// x and y (a fixed random offset per image) against the mask and the truth.
    pub misregistration_px: f32,
    /// One bounce of diffuse light between the ridges' flanks ([`RidgeBounce`]):
    /// the light a lit flank sends into the groove, which lights its shadowed
    /// neighbour. Without it a cast shadow keeps a constant 3 %.
    pub interreflection: bool,
}

impl Default for CaptureSpec {
    fn default() -> Self {
        Self {
            shape: CaptureShape::Sphere,
            size: 64,
            lights: 96,
            max_zenith_deg: 70.0,
            brdf: TruthBrdf::named("ward").unwrap_or(TruthBrdf::Ward(WardParams {
                diffuse: [0.55, 0.4, 0.3],
                specular: [0.5, 0.5, 0.5],
                f0: 0.05,
                sigma_x: 0.15,
                sigma_y: 0.15,
            })),
            noise: 0.005,
            exposure: 0.5,
            seed: 96,
            shadows: true,
            misregistration_px: 0.0,
            interreflection: false,
        }
    }
}

/// `n` unit directions on the cap of zenith up to `max_zenith_deg`, evenly
/// spread (a Fibonacci spiral in the cap's area).
#[must_use]
pub fn light_directions(n: usize, max_zenith_deg: f32) -> Vec<Vec3> {
    let z_min = max_zenith_deg.to_radians().cos();
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|k| {
            let z = 1.0 - (1.0 - z_min) * (k as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * k as f32;
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// The sphere's normal at pixel (`col`, `row`) of a `size` image (x right, y up,
/// z towards the camera), or None off the sphere (and on its last 1.5 % of
/// radius, where a pixel straddles the rim).
#[must_use]
pub fn sphere_normal(col: usize, row: usize, size: usize) -> Option<Vec3> {
    sphere_normal_at(col as f32 + 0.5, row as f32 + 0.5, size)
}

/// [`sphere_normal`] at image position (`px`, `py`) (pixel centres at k + 0.5).
fn sphere_normal_at(px: f32, py: f32, size: usize) -> Option<Vec3> {
    let c = size as f32 / 2.0;
    let x = (px - c) / c;
    let y = (c - py) / c;
    let r2 = x * x + y * y;
    (r2 < 0.985 * 0.985).then(|| Vec3::new(x, y, (1.0 - r2).sqrt()))
}

/// The ridges' height (in pixels, the capture's unit) at column `col` of a
/// `size` image, and its slope dh/dx: threads side by side, each a cylinder's
/// cross-section cut where its flank reaches [`RIDGE_FLANK_DEG`] (three threads
/// across the frame).
fn ridge(col: usize, size: usize) -> (f32, f32) {
    ridge_at(col as f32 + 0.5, size)
}

/// [`ridge`] at image position `x` (pixel centres at k + 0.5).
fn ridge_at(x: f32, size: usize) -> (f32, f32) {
    super::steep::ridge(x, ridge_period(size))
}

/// Whether the ridges' point above image position `x` sees the distant light
/// `l` (the profile is the same along y, so the ray's shadow is decided in the
/// x-z plane): marched in quarter pixels until the ray clears the ridges' tops.
fn ridge_lit(x: f32, size: usize, l: Vec3) -> bool {
    if l.z <= 0.0 {
        return false;
    }
    if l.x.abs() < 1e-6 {
        return true;
    }
    let (h0, _) = ridge_at(x, size);
    let top = ridge_at(ridge_period(size) * 0.5, size).0;
    let rise = l.z / l.x.abs();
    let step = 0.25f32;
    let mut t = step;
    loop {
        let z = h0 + 1e-3 + rise * t;
        if z >= top {
            return true;
        }
        if ridge_at(x + l.x.signum() * t, size).0 > z {
            return false;
        }
        t += step;
    }
}

fn ridge_period(size: usize) -> f32 {
    (size as f32 / 3.0).max(8.0)
}

/// One bounce of diffuse light between the ridges' flanks.
///
/// The ridges are the same along y, so light is exchanged between strips of
/// the profile: a strip `q` of albedo a_d(q) under irradiance E(q) leaves with
/// radiosity a_d(q) E(q), and the strip `p` receives from it
/// `E2(p) = sum_q a_d(q) E(q) F(p <- q)`, F the form factor between infinite
/// strips where they see each other (`cos(t_p) cos(t_q) / (2 r) ds_q` for a
/// narrow strip; computed exactly for each one-pixel segment of the profile,
/// whose flanks are up to six pixels long). The receiving
/// point reflects `E2` diffusely: its reflectance factor gains `a_d(p) E2(p)`.
/// Only the diffuse part bounces (a glossy lobe's share is ignored), and only
/// once (the next bounce is smaller by another factor of a_d times the form
/// factor).
#[derive(Clone, Debug)]
pub struct RidgeBounce {
    /// Per column: the strips it sees, as (x, form factor, normal).
    pub seen: Vec<Vec<(f32, f32, Vec3)>>,
}

impl RidgeBounce {
    /// The kernel of a `size`-pixel ridges capture (strips one pixel wide in
    /// x, within one period either side, wrapping periodically like the ridges).
    #[must_use]
    pub fn new(size: usize) -> Self {
        let period = ridge_period(size);
        let reach = period.ceil() as i32;
        let normal = |slope: f32| Vec3::new(-slope, 0.0, 1.0).normalize();
        let seen = (0..size)
            .map(|col| {
                let xp = col as f32 + 0.5;
                let (hp, sp) = ridge_at(xp, size);
                let np = normal(sp);
                let mut out = Vec::new();
                for k in -reach..=reach {
                    if k == 0 {
                        continue;
                    }
                    let xq = xp + k as f32;
                    let (hq, sq) = ridge_at(xq, size);
                    let nq = normal(sq);
                    let d = Vec3::new(xq - xp, 0.0, hq - hp);
                    let r = d.dot(d).sqrt();
                    let (cp, cq) = (np.dot(d) / r, -nq.dot(d) / r);
                    if cp <= 0.0 || cq <= 0.0 {
                        continue;
                    }
                    // The segment between them must pass above the profile.
                    let steps = (r * 4.0).ceil() as usize;
                    let blocked = (1..steps).any(|s| {
                        let t = s as f32 / steps as f32;
                        ridge_at(xp + t * d.x, size).0 > hp + t * d.z + 1e-3
                    });
                    if blocked {
                        continue;
                    }
                    // The exact form factor of the strip's segment of the
                    // profile seen from p: (sin a - sin b) / 2, the angles of
                    // its ends from p's normal (an end behind p's tangent
                    // plane counts as 90 degrees).
                    let tp = Vec3::new(1.0, 0.0, sp).normalize();
                    let sin_of = |x: f32| {
                        let e = Vec3::new(x - xp, 0.0, ridge_at(x, size).0 - hp).normalize();
                        let st = e.dot(tp);
                        if e.dot(np) > 0.0 { st } else { st.signum() }
                    };
                    let f = 0.5 * (sin_of(xq + 0.5) - sin_of(xq - 0.5)).abs();
                    out.push((xq, f, nq));
                }
                out
            })
            .collect();
        Self { seen }
    }

    /// The irradiance column `col` receives from one bounce of the distant
    /// light `l` (unit strength), per unit albedo of the sending strips.
    #[must_use]
    pub fn irradiance(&self, col: usize, size: usize, l: Vec3) -> f32 {
        self.seen[col]
            .iter()
            .map(|&(xq, g, nq)| {
                let e = nq.dot(l).max(0.0);
                if e > 0.0 && ridge_lit(xq, size, l) {
                    g * e
                } else {
                    0.0
                }
            })
            .sum()
    }
}

/// The normal at pixel (`col`, `row`) of the shape (None off the shape).
#[must_use]
pub fn shape_normal(shape: CaptureShape, col: usize, row: usize, size: usize) -> Option<Vec3> {
    shape_normal_at(shape, col as f32 + 0.5, row as f32 + 0.5, size)
}

/// The normal at image position (`x`, `y`) (pixel centres at k + 0.5).
fn shape_normal_at(shape: CaptureShape, x: f32, y: f32, size: usize) -> Option<Vec3> {
    match shape {
        CaptureShape::Sphere => sphere_normal_at(x, y, size),
        CaptureShape::Ridges => {
            let (_, slope) = ridge_at(x, size);
            Some(Vec3::new(-slope, 0.0, 1.0).normalize())
        }
    }
}

/// The shape's height map in pixel units (zero for the sphere, which casts no
/// shadow on itself under these lights).
#[must_use]
pub fn shape_heights(shape: CaptureShape, size: usize) -> Vec<f32> {
    (0..size * size)
        .map(|i| match shape {
            CaptureShape::Sphere => 0.0,
            CaptureShape::Ridges => ridge(i % size, size).0,
        })
        .collect()
}

fn png16(path: &Path, w: usize, h: usize, channels: usize, data: &[u16]) -> Result<()> {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w as u32, h as u32);
        enc.set_color(if channels == 3 {
            png::ColorType::Rgb
        } else {
            png::ColorType::Grayscale
        });
        enc.set_depth(png::BitDepth::Sixteen);
        enc.write_header()
            .and_then(|mut wr| wr.write_image_data(&bytes))
            .map_err(|e| FormatError::invalid(path, format!("cannot encode PNG: {e}")))?;
    }
    crate::io::atomic::write_bytes_atomically(path, &out)
}

/// The ground truth of a capture: the sphere's normals with the material, the
/// mask as validity. For a truth that is not the Ward model, only the normals
/// and the diffuse albedo are true (the lobe maps hold a neutral stand-in).
#[must_use]
pub fn ground_truth(spec: &CaptureSpec) -> SvbrdfMaps {
    let n = spec.size;
    let ward = spec.brdf.as_ward().copied().unwrap_or(WardParams {
        diffuse: spec.brdf.diffuse(),
        specular: [0.0; 3],
        f0: 0.04,
        sigma_x: 0.3,
        sigma_y: 0.3,
    });
    let mut maps = SvbrdfMaps::uniform(n, n, n as f32, n as f32, &ward);
    let mut validity = vec![0.0; n * n];
    for row in 0..n {
        for col in 0..n {
            if let Some(nrm) = shape_normal(spec.shape, col, row, n) {
                maps.normal[row * n + col] = [nrm.x, nrm.y, nrm.z];
                validity[row * n + col] = 1.0;
            }
        }
    }
    maps.validity = Some(validity);
    maps
}

/// Writes the capture into `dir` (which must exist and be empty, or be a
/// temporary folder the caller swaps into place).
pub fn write_capture(dir: &Path, spec: &CaptureSpec) -> Result<()> {
    let n = spec.size;
    if n < 4 || spec.lights == 0 {
        return Err(FormatError::invalid(
            dir,
            "a capture needs at least 4 x 4 pixels and one light",
        ));
    }
    let lights = light_directions(spec.lights, spec.max_zenith_deg);
    let mut rng = Rng::new(spec.seed);
    // Each light's colour and strength (divided out by the reader).
    let intensities: Vec<[f32; 3]> = (0..spec.lights)
        .map(|_| {
            let s = rng.range(0.7, 1.3);
            [
                s * rng.range(0.92, 1.08),
                s * rng.range(0.92, 1.08),
                s * rng.range(0.92, 1.08),
            ]
        })
        .collect();
    // The brightest diffuse value (a_d at normal incidence, strongest light)
    // at `exposure` of the sensor's range.
    let max_d = spec
        .brdf
        .diffuse()
        .iter()
        .copied()
        .fold(0.0, f32::max)
        .max(1e-3);
    let max_i = intensities
        .iter()
        .flat_map(|i| i.iter().copied())
        .fold(0.0, f32::max);
    let gain = spec.exposure / (max_d * max_i);
    let maps = ground_truth(spec);
    let heights = shape_heights(spec.shape, n);
    let field = crate::model::visibility::HeightField::new(&heights, n, 1.0, 1.0);
    let bounce =
        (spec.interreflection && spec.shape == CaptureShape::Ridges).then(|| RidgeBounce::new(n));
    let albedo = spec.brdf.diffuse();
    let noise_seed = rng.seed();
    let (mut names, mut dirs, mut ints) = (String::new(), String::new(), String::new());
    let mut pixels = vec![0u16; n * n * 3];
    let shifts: Vec<(f32, f32)> = (0..spec.lights)
        .map(|_| {
            let m = spec.misregistration_px;
            if m > 0.0 {
                (rng.range(-m, m), rng.range(-m, m))
            } else {
                (0.0, 0.0)
            }
        })
        .collect();
    for (k, &l) in lights.iter().enumerate() {
        let (dx, dy) = shifts[k];
        // The light the ridges send each other (the same for every row).
        let bounced: Vec<f32> = match &bounce {
            Some(b) => (0..n).map(|col| b.irradiance(col, n, l)).collect(),
            None => Vec::new(),
        };
        for row in 0..n {
            for col in 0..n {
                let i = row * n + col;
                let at = (col as f32 + 0.5 + dx, row as f32 + 0.5 + dy);
                let value = match shape_normal_at(spec.shape, at.0, at.1, n) {
                    Some(nrm) => {
                        let frame = LocalFrame::flat(nrm, 0.0);
                        let f = spec.brdf.eval(frame.to_local(l), frame.to_local(Vec3::Z));
                        let cos = nrm.dot(l).max(0.0);
                        // A cast shadow keeps 3 % (light from the lit flanks),
                        // or what one bounce between the flanks brings.
                        let lit = if !spec.shadows
                            || spec.shape == CaptureShape::Sphere
                            || field.visible(col, row, Vec3::new(l.x, -l.y, l.z))
                        {
                            1.0
                        } else if bounce.is_some() {
                            0.0
                        } else {
                            0.03
                        };
                        let e2 = bounced.get(col).copied().unwrap_or(0.0);
                        let mut v = f.map(|fc| std::f32::consts::PI * fc * cos * lit);
                        for c in 0..3 {
                            v[c] += albedo[c] * albedo[c] * e2;
                        }
                        v
                    }
                    None => [0.0; 3],
                };
                for c in 0..3 {
                    let clean = value[c] * intensities[k][c] * gain;
                    let key = ((k * n * n + i) * 3 + c) as u64;
                    let e = super::rng::normal(noise_seed, key);
                    let e2 = super::rng::normal(noise_seed, key ^ 0x5555_5555_5555);
                    let noisy = clean * (1.0 + spec.noise * e) + 0.1 * spec.noise * e2;
                    pixels[i * 3 + c] = (noisy.clamp(0.0, 1.0) * 65535.0).round() as u16;
                }
            }
        }
        let name = format!("{k:03}.png");
        png16(&dir.join(&name), n, n, 3, &pixels)?;
        let _ = writeln!(names, "{name}");
        let _ = writeln!(dirs, "{:.7} {:.7} {:.7}", l.x, l.y, l.z);
        let i = intensities[k].map(|v| v * gain);
        let _ = writeln!(ints, "{:.7} {:.7} {:.7}", i[0], i[1], i[2]);
    }
    let mask: Vec<u16> = (0..n * n)
        .map(|i| {
            if shape_normal(spec.shape, i % n, i / n, n).is_some() {
                65535
            } else {
                0
            }
        })
        .collect();
    png16(&dir.join("mask.png"), n, n, 1, &mask)?;
    crate::io::atomic::write_bytes_atomically(&dir.join("filenames.txt"), names.as_bytes())?;
    crate::io::atomic::write_bytes_atomically(&dir.join("light_directions.txt"), dirs.as_bytes())?;
    crate::io::atomic::write_bytes_atomically(&dir.join("light_intensities.txt"), ints.as_bytes())?;
    write_truth(dir, spec, &maps, &heights)
}

/// Writes what is true for every material (the normals, the diffuse albedo,
/// the height under `truth/`) and, where the truth is Ward, the ground-truth
/// fit.
fn write_truth(dir: &Path, spec: &CaptureSpec, maps: &SvbrdfMaps, heights: &[f32]) -> Result<()> {
    let n = spec.size;
    let truth = dir.join("truth");
    std::fs::create_dir_all(&truth)
        .map_err(|e| FormatError::io(&truth, "cannot create folder", e))?;
    let xyz = ["X", "Y", "Z"].map(crate::io::exr_io::ChannelSpec::float);
    let rgb = ["R", "G", "B"].map(crate::io::exr_io::ChannelSpec::float);
    let planes = |v: &[[f32; 3]]| -> Vec<Vec<f32>> {
        (0..3).map(|c| v.iter().map(|p| p[c]).collect()).collect()
    };
    crate::io::exr_io::write_planes(&truth.join("normal.exr"), n, n, &xyz, &planes(&maps.normal))?;
    crate::io::exr_io::write_planes(
        &truth.join("diffuse_albedo.exr"),
        n,
        n,
        &rgb,
        &planes(&maps.diffuse),
    )?;
    crate::io::exr_io::write_planes(
        &truth.join("height.exr"),
        n,
        n,
        &[crate::io::exr_io::ChannelSpec::float("Y")],
        &[heights.to_vec()],
    )?;
    if spec.brdf.as_ward().is_some() {
        let producer = crate::io::maps_folder::Producer {
            method: FitRole::GroundTruth.name().into(),
            settings: serde_json::json!({
                "simulator": "svbrdf-inspector directional capture",
                "shape": format!("{:?}", spec.shape),
                "lights": spec.lights,
                "max_zenith_deg": spec.max_zenith_deg,
                "noise": spec.noise,
                "seed": spec.seed,
                "interreflection": spec.interreflection,
            }),
            seconds: 0.0,
        };
        crate::io::maps_folder::write_fit(&dir.join("fits/ground-truth"), maps, &producer)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bounce_kernel_is_reciprocal_and_sees_at_most_the_whole_hemisphere() {
        let n = 96;
        let b = RidgeBounce::new(n);
        let ds = |x: f32| {
            let (_, s) = ridge_at(x, n);
            (1.0 + s * s).sqrt()
        };
        let period = ridge_period(n);
        let mut pairs = 0;
        let mut mismatch = Vec::new();
        for (col, seen) in b.seen.iter().enumerate() {
            let total: f32 = seen.iter().map(|s| s.1).sum();
            // Form factors of what a strip sees add up to at most 1 (the rest
            // is sky).
            assert!((0.0..=1.0 + 1e-4).contains(&total), "column {col}: {total}");
            let xp = col as f32 + 0.5;
            for &(xq, w, _) in seen {
                let q = (xq - 0.5).round();
                if !(0.0..n as f32).contains(&q) {
                    continue;
                }
                let back = b.seen[q as usize]
                    .iter()
                    .find(|s| (s.0 - xp).abs() < 1e-3)
                    .unwrap_or_else(|| panic!("{xq} sees {xp} but not the other way"));
                // Reciprocity: F(p <- q) / ds_q == F(q <- p) / ds_p, for strips
                // far enough apart to be narrow.
                let r = (xq - xp).hypot(ridge_at(xq, n).0 - ridge_at(xp, n).0);
                if r > 4.0 * ds(xq).max(ds(xp)) && w > 1e-3 {
                    let (a, c) = (w / ds(xq), back.1 / ds(xp));
                    let off = (a - c).abs() / a.max(c);
                    assert!(off < 0.25, "{xp} {xq}: {a} vs {c}");
                    mismatch.push(off);
                    pairs += 1;
                }
            }
        }
        assert!(pairs > n / 2, "{pairs}");
        // Curved strips with a visibility test at their centre: reciprocal to a
        // few per cent (the largest where a strip is half hidden).
        mismatch.sort_by(f32::total_cmp);
        assert!(mismatch[mismatch.len() / 2] < 0.03, "{mismatch:?}");
        // A ridge's top sees only sky; the strip beside a groove sees mostly
        // the opposite flank (the flanks meet at 2 x 10 degrees).
        let top = (period * 0.5) as usize;
        assert!(b.seen[top].iter().map(|s| s.1).sum::<f32>() < 0.02);
        let groove: f32 = b.seen[0].iter().map(|s| s.1).sum();
        assert!(groove > 0.5, "{groove}");
    }

    #[test]
    fn the_profile_shadow_agrees_with_the_height_field() {
        let n = 64;
        let heights = shape_heights(CaptureShape::Ridges, n);
        let field = crate::model::visibility::HeightField::new(&heights, n, 1.0, 1.0);
        let (mut agree, mut total) = (0, 0);
        for l in light_directions(48, 80.0) {
            for col in 2..n - 2 {
                let a = ridge_lit(col as f32 + 0.5, n, l);
                let b = field.visible(col, n / 2, Vec3::new(l.x, -l.y, l.z));
                agree += usize::from(a == b);
                total += 1;
            }
        }
        // They differ only where the height field's bilinear profile grazes.
        assert!(agree as f32 > 0.97 * total as f32, "{agree} of {total}");
    }

    #[test]
    fn interreflection_lights_the_grooves_and_leaves_the_tops() {
        let t = std::env::temp_dir().join(format!("capture-bounce-{}", std::process::id()));
        let read = |bounce: bool| {
            let _ = std::fs::remove_dir_all(&t);
            std::fs::create_dir_all(&t).unwrap();
            let spec = CaptureSpec {
                shape: CaptureShape::Ridges,
                size: 48,
                lights: 12,
                noise: 0.0,
                interreflection: bounce,
                ..CaptureSpec::default()
            };
            write_capture(&t, &spec).unwrap();
            let png = std::fs::read(t.join("000.png")).unwrap();
            let mut dec = png::Decoder::new(std::io::Cursor::new(png))
                .read_info()
                .unwrap();
            let mut buf = vec![0; dec.output_buffer_size().unwrap()];
            dec.next_frame(&mut buf).unwrap();
            buf.chunks(2)
                .map(|b| f32::from(u16::from_be_bytes([b[0], b[1]])))
                .collect::<Vec<_>>()
        };
        let (plain, bounced) = (read(false), read(true));
        let _ = std::fs::remove_dir_all(&t);
        let at = |v: &[f32], col: usize| v[(24 * 48 + col) * 3];
        // Column 0 is beside a groove (brighter), the ridge's top is unchanged.
        assert!(
            at(&bounced, 0) > at(&plain, 0) * 1.05,
            "{} {}",
            at(&bounced, 0),
            at(&plain, 0)
        );
        assert!((at(&bounced, 8) - at(&plain, 8)).abs() <= 0.01 * at(&plain, 8) + 2.0);
    }
}
