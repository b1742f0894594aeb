//! Helpers shared by the integration tests: temporary folders and tiny simulated
//! materials.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use svbrdf_inspector::sim::{ScanSettings, SetSpec, simulate_set};

/// A temporary folder removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> Self {
        static COUNTER: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("svbrdf-test-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Simulates `materials` materials of `size` px into `dir`.
pub fn simulate(
    dir: &Path,
    materials: usize,
    size: usize,
    seed: u64,
    noise: f32,
    lls: bool,
) -> Vec<PathBuf> {
    let spec = SetSpec {
        materials,
        size,
        seed,
        settings: ScanSettings {
            noise,
            lls,
            ..ScanSettings::default()
        },
        ..SetSpec::default()
    };
    simulate_set(dir, &spec, &mut |_, _, _| true).unwrap()
}

/// Simulates one material of `size` px (seed `seed`, no LLS) into `dir` and
/// loads its measurements, with every observation of pixel (3, 5) masked (a
/// pixel the fits must mark invalid).
pub fn material_with_an_empty_pixel(
    dir: &Path,
    size: usize,
    seed: u64,
) -> svbrdf_inspector::io::ubofab::Material {
    use svbrdf_inspector::io::observations::INVALID;
    use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
    let dirs = simulate(dir, 1, size, seed, 0.01, false);
    let mut m = Material::load(
        &dirs[0],
        LoadOptions {
            measurements: true,
            lls: false,
        },
        &mut |_| true,
    )
    .unwrap();
    for k in 0..m.pan.images() {
        m.pan.set(k, 3, 5, INVALID);
    }
    for k in 0..m.poly.images() {
        m.poly.set(k, 3, 5, INVALID);
    }
    m
}

/// A `w` x `h` CNN tile for `model` (pooled features in [0, 1.5), per-pixel
/// inputs in the ranges the prior reads), run through `head` (a CNN twin:
/// `[channels][h][w]` in, the head's `[RAW_OUTPUTS][h][w]` out, without the
/// prior) plus the prior, and through burn's forward pass: the pairs (twin,
/// burn) of every output.
pub fn cnn_against_burn(
    model: &svbrdf_inspector::learned::infer::LearnedModel,
    (w, h): (usize, usize),
    head: impl FnOnce(&[f32]) -> Vec<f32>,
) -> Vec<(f32, f32)> {
    use burn::tensor::{Device, Tensor, TensorData};
    use svbrdf_inspector::learned::net::{EXTRA_INPUTS, RAW_OUTPUTS, prior_raw};
    let c = model.header.config.pooled();
    let channels = c + EXTRA_INPUTS;
    let input: Vec<f32> = (0..channels * w * h)
        .map(|i| {
            let x =
                ((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f32 / (1u64 << 24) as f32;
            match (i / (w * h)).checked_sub(c) {
                None => 1.5 * x,
                Some(k) if k < 7 => 0.05 + 0.4 * x,
                Some(_) => -3.0 + 2.0 * x,
            }
        })
        .collect();
    let out = head(&input);
    assert_eq!(out.len(), RAW_OUTPUTS * w * h);
    let device = Device::flex();
    let t = Tensor::<4>::from_data(TensorData::new(input, [1, channels, h, w]), &device);
    let extra = t.clone().narrow(1, c, EXTRA_INPUTS);
    let want = model
        .net
        .forward_pooled(t.narrow(1, 0, c), extra.clone())
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let got = (Tensor::<4>::from_data(TensorData::new(out, [1, RAW_OUTPUTS, h, w]), &device)
        + prior_raw(&extra))
    .into_data()
    .try_to_vec::<f32>()
    .unwrap();
    got.into_iter().zip(want).collect()
}

/// Copies a folder tree.
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        let q = to.join(e.file_name());
        if p.is_dir() {
            copy_tree(&p, &q);
        } else {
            std::fs::copy(&p, &q).unwrap();
        }
    }
}

/// All files under a folder, relative, sorted, with their bytes.
pub fn tree_bytes(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    fn walk(base: &Path, d: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push((
                    p.strip_prefix(base).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// The surfaces of the synthetic directional capture: one material, a normal
/// tilting across the image.
pub fn directional_truth(col: usize, row: usize) -> svbrdf_inspector::model::measurement::Surface {
    use svbrdf_inspector::model::{LocalFrame, Vec3, WardParams};
    svbrdf_inspector::model::measurement::Surface {
        brdf: WardParams {
            diffuse: [0.5, 0.3, 0.2],
            specular: [0.8; 3],
            f0: 0.05,
            sigma_x: 0.15,
            sigma_y: 0.15,
        },
        frame: LocalFrame::flat(
            Vec3::new(0.05 * col as f32 - 0.1, 0.04 * row as f32 - 0.08, 1.0).normalize(),
            0.0,
        ),
    }
}

/// Writes a directional-light capture of `w` x `h` pixels (33 lights up to 60
/// degrees, 16-bit PNGs at intensity 0.5, orthographic view from above) of the
/// surfaces `truth(col, row)` into `dir`.
pub fn write_directional_capture(
    dir: &Path,
    w: usize,
    h: usize,
    truth: &dyn Fn(usize, usize) -> svbrdf_inspector::model::measurement::Surface,
) {
    use std::fmt::Write as _;
    use svbrdf_inspector::model::Vec3;
    let t = dir;
    let mut names = String::new();
    let mut dirs_txt = String::new();
    let mut ints = String::new();
    let mut k = 0;
    for theta in [0.0f32, 15.0, 30.0, 45.0, 60.0] {
        for phi in 0..8 {
            if theta == 0.0 && phi > 0 {
                continue;
            }
            let (th, ph) = (theta.to_radians(), (phi as f32 * 45.0).to_radians());
            let l = Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            let mut bytes = Vec::new();
            for row in 0..h {
                for col in 0..w {
                    let s = truth(col, row);
                    let f = s.brdf.eval(s.frame.to_local(l), s.frame.to_local(Vec3::Z));
                    let n_dot_l = s.frame.n.dot(l).max(0.0);
                    for fc in f {
                        let v = (std::f32::consts::PI * fc * n_dot_l * 0.5).clamp(0.0, 1.0);
                        bytes.extend(((v * 65535.0).round() as u16).to_be_bytes());
                    }
                }
            }
            let name = format!("img{k:02}.png");
            let file = std::fs::File::create(t.join(&name)).unwrap();
            let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Sixteen);
            enc.write_header()
                .unwrap()
                .write_image_data(&bytes)
                .unwrap();
            writeln!(names, "{name}").unwrap();
            writeln!(dirs_txt, "{} {} {}", l.x, l.y, l.z).unwrap();
            ints += "0.5 0.5 0.5\n";
            k += 1;
        }
    }
    std::fs::write(t.join("filenames.txt"), names).unwrap();
    std::fs::write(t.join("light_directions.txt"), dirs_txt).unwrap();
    std::fs::write(t.join("light_intensities.txt"), ints).unwrap();
}

/// The program itself, as a command.
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_svbrdf-inspector"))
}

/// Runs the program; returns (exit code, stdout + stderr).
pub fn run(args: &[&str]) -> (i32, String) {
    run_command(bin().args(args))
}

/// Runs `cmd` (the program with its arguments and environment set); returns
/// (exit code, stdout + stderr).
pub fn run_command(cmd: &mut std::process::Command) -> (i32, String) {
    let out = cmd.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

/// Removes a file, a link or a folder tree (whatever is at `p`).
pub fn remove_any(p: &Path) {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(p).unwrap(),
        Ok(_) => std::fs::remove_file(p).unwrap(),
        Err(_) => {}
    }
}
