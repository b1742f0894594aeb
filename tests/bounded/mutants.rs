//! Fuzzing as a test: deterministic mutants (bit flips, truncations, duplicated
//! and deleted ranges, extreme 32- and 64-bit integers, biased towards the
//! headers) of small valid files of every format we read, each loaded through the
//! loader a user's file goes through. Every mutant must end in `Ok` or a typed
//! error: no panic, no signal, and a peak allocation (counted by this binary's
//! global allocator) within [`PEAK_LIMIT`].
//!
//! `SVBRDF_MUTANTS=N` runs N mutants per format instead of the default (longer
//! runs by hand); `SVBRDF_MUTANT_SEED=S` changes the seed.

use crate::{CASE, CURRENT, PEAK};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};

/// Peak allocation allowed per mutant above what was allocated before it.
const PEAK_LIMIT: usize = 256 << 20;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// A position, three times in four within the first 512 bytes (headers).
    fn position(&mut self, len: usize) -> usize {
        if self.below(4) < 3 {
            self.below(len.min(512))
        } else {
            self.below(len)
        }
    }
}

const EXTREME_32: [u32; 8] = [
    0,
    1,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    0xffff_fffe,
    100_000,
    0x0001_0000,
];
const EXTREME_64: [u64; 5] = [0, u64::MAX, 1 << 40, i64::MAX as u64, 1 << 33];

/// One mutant of `bytes` and what was done.
fn mutate(rng: &mut Rng, bytes: &[u8]) -> (Vec<u8>, String) {
    let mut b = bytes.to_vec();
    let len = b.len().max(1);
    match rng.below(7) {
        0 => {
            let p = rng.position(len).min(b.len() - 1);
            let bit = rng.below(8);
            b[p] ^= 1 << bit;
            (b, format!("bit {bit} of byte {p} flipped"))
        }
        1 => {
            let n = 1 + rng.below(4);
            let mut done = Vec::new();
            for _ in 0..n {
                let p = rng.position(len).min(b.len() - 1);
                b[p] = rng.next() as u8;
                done.push(p);
            }
            (b, format!("bytes {done:?} randomised"))
        }
        2 => {
            let p = rng.below(len);
            b.truncate(p);
            (b, format!("truncated to {p} bytes"))
        }
        3 => {
            let p = rng.position(len).min(b.len().saturating_sub(4));
            let v = EXTREME_32[rng.below(EXTREME_32.len())];
            let end = (p + 4).min(b.len());
            b[p..end].copy_from_slice(&v.to_le_bytes()[..end - p]);
            (b, format!("u32 {v:#x} at {p}"))
        }
        4 => {
            let p = rng.position(len).min(b.len().saturating_sub(8));
            let v = EXTREME_64[rng.below(EXTREME_64.len())];
            let end = (p + 8).min(b.len());
            b[p..end].copy_from_slice(&v.to_le_bytes()[..end - p]);
            (b, format!("u64 {v:#x} at {p}"))
        }
        5 => {
            let a = rng.below(len);
            let n = 1 + rng.below((len - a).min(4096));
            let chunk = b[a..(a + n).min(b.len())].to_vec();
            let at = (a + n).min(b.len());
            b.splice(at..at, chunk);
            (b, format!("{n} bytes at {a} duplicated"))
        }
        _ => {
            let a = rng.below(len);
            let n = 1 + rng.below((len - a).min(4096));
            b.drain(a..(a + n).min(b.len()));
            (b, format!("{n} bytes at {a} deleted"))
        }
    }
}

fn mutants_per_format() -> usize {
    std::env::var("SVBRDF_MUTANTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(250)
}

/// Loads the file under test (and whatever belongs with it).
type Loader = dyn Fn() -> Result<(), String>;

struct Outcome {
    ok: usize,
    errors: usize,
    worst_peak: usize,
    failures: Vec<String>,
}

/// Runs `mutants_per_format()` mutants of `file` through `load`, restoring the
/// file afterwards.
fn fuzz(format: &str, file: &Path, load: &Loader) -> Outcome {
    let original = std::fs::read(file).unwrap();
    let seed = std::env::var("SVBRDF_MUTANT_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2019u64);
    let mut rng = Rng(seed
        ^ format
            .bytes()
            .fold(0u64, |h, c| h.wrapping_mul(31).wrapping_add(c as u64)));
    let mut out = Outcome {
        ok: 0,
        errors: 0,
        worst_peak: 0,
        failures: Vec::new(),
    };
    let n = mutants_per_format();
    for k in 0..n {
        let (bytes, what) = mutate(&mut rng, &original);
        std::fs::write(file, &bytes).unwrap();
        CASE.store(k + 1, Ordering::Relaxed);
        let base = CURRENT.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(load));
        let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
        out.worst_peak = out.worst_peak.max(peak);
        match r {
            Ok(Ok(())) => out.ok += 1,
            Ok(Err(e)) => {
                out.errors += 1;
                if e.trim().is_empty() {
                    out.failures
                        .push(format!("{format} #{k} ({what}): empty error"));
                }
            }
            Err(_) => out
                .failures
                .push(format!("{format} #{k} ({what}): panicked")),
        }
        if peak > PEAK_LIMIT {
            out.failures.push(format!(
                "{format} #{k} ({what}): peak allocation {peak} bytes"
            ));
        }
    }
    CASE.store(0, Ordering::Relaxed);
    std::fs::write(file, &original).unwrap();
    println!(
        "{format:<22} {n:>5} mutants: {:>4} loaded, {:>4} typed errors, {} failures, worst peak allocation {:.1} MB",
        out.ok,
        out.errors,
        out.failures.len(),
        out.worst_peak as f64 / 1e6
    );
    out
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("svbrdf-mutants-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn material(dir: &Path) -> PathBuf {
    use svbrdf_inspector::sim::{ScanSettings, SetSpec, simulate_set};
    let spec = SetSpec {
        materials: 1,
        size: 8,
        seed: 3,
        settings: ScanSettings {
            lls: false,
            ..ScanSettings::default()
        },
        ..SetSpec::default()
    };
    simulate_set(&dir.join("set"), &spec, &mut |_, _, _| true).unwrap()[0].clone()
}

fn load_material(dir: &Path) -> Result<(), String> {
    Material::load(
        dir,
        LoadOptions {
            measurements: true,
            lls: false,
        },
        &mut |_| true,
    )
    .map(|_| ())
    .map_err(|e| e.to_string())
}

/// A tiny directional capture: 6 lights, 6 x 5 px, 16-bit RGB PNGs, a mask.
fn capture(dir: &Path) {
    use std::fmt::Write as _;
    let (w, h) = (6u32, 5u32);
    let mut names = String::new();
    let mut dirs = String::new();
    let mut ints = String::new();
    let png = |path: &Path, color: png::ColorType, depth: png::BitDepth, data: &[u8]| {
        let f = std::fs::File::create(path).unwrap();
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.write_header().unwrap().write_image_data(data).unwrap();
    };
    for k in 0..6u32 {
        let a = k as f32;
        let (x, y) = (0.3 * a.cos(), 0.3 * a.sin());
        let z = (1.0 - x * x - y * y).sqrt();
        let data: Vec<u8> = (0..w * h * 3)
            .flat_map(|i| ((i * 997 + k * 131) as u16 % 40_000).to_be_bytes())
            .collect();
        let name = format!("l{k}.png");
        png(
            &dir.join(&name),
            png::ColorType::Rgb,
            png::BitDepth::Sixteen,
            &data,
        );
        writeln!(names, "{name}").unwrap();
        writeln!(dirs, "{x} {y} {z}").unwrap();
        ints += "1 0.9 0.8\n";
    }
    let mask: Vec<u8> = (0..w * h)
        .map(|i| if i % 7 == 0 { 0 } else { 255 })
        .collect();
    png(
        &dir.join("mask.png"),
        png::ColorType::Grayscale,
        png::BitDepth::Eight,
        &mask,
    );
    std::fs::write(dir.join("filenames.txt"), names).unwrap();
    std::fs::write(dir.join("light_directions.txt"), dirs).unwrap();
    std::fs::write(dir.join("light_intensities.txt"), ints).unwrap();
}

#[test]
fn mutants_of_every_format_end_in_typed_errors_within_bounded_memory() {
    use svbrdf_inspector::io::axf::{read_axf, write_axf};
    use svbrdf_inspector::io::calibration::Calibration;
    use svbrdf_inspector::io::directional::DirectionalCapture;
    use svbrdf_inspector::io::maps_folder::read_fit;
    let root = scratch("all");
    let mat = material(&root);
    let id = "mat0001";
    let gt = mat.join("fits/ground-truth");
    let axf = root.join("fit.axf");
    let (maps, _) = read_fit(&gt).unwrap();
    write_axf(&axf, &maps, id).unwrap();
    let cap = root.join("capture");
    std::fs::create_dir_all(&cap).unwrap();
    capture(&cap);
    assert!(DirectionalCapture::read(&cap, &mut |_| true).is_ok());
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let compressed = root.join("calibration_compressed.mat");
    std::fs::copy(
        fixtures.join("calibration_scipy_compressed.mat"),
        &compressed,
    )
    .unwrap();
    let model = root.join("pixel.svbrdfnet");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/pixel.svbrdfnet"),
        &model,
    )
    .unwrap();

    let m = mat.clone();
    let load_mat = move || load_material(&m);
    let g = gt.clone();
    let load_fit = move || read_fit(&g).map(|_| ()).map_err(|e| e.to_string());
    let a = axf.clone();
    let load_axf = move || read_axf(&a).map(|_| ()).map_err(|e| e.to_string());
    let c = cap.clone();
    let load_cap = move || {
        DirectionalCapture::read(&c, &mut |_| true)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let cc = compressed.clone();
    let load_cal = move || {
        Calibration::read(&cc)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let md = model.clone();
    let load_model = move || {
        svbrdf_inspector::learned::LearnedModel::load(&md)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let cases: Vec<(&str, PathBuf, &Loader)> = vec![
        ("pan EXR", mat.join(format!("{id}_pan.exr")), &load_mat),
        ("poly EXR", mat.join(format!("{id}_poly.exr")), &load_mat),
        (
            "xyz EXR",
            mat.join(format!("{id}_xyz_rot000.exr")),
            &load_mat,
        ),
        (
            "calibration MAT",
            mat.join(format!("{id}_calibration.mat")),
            &load_mat,
        ),
        ("calibration MAT (zlib)", compressed.clone(), &load_cal),
        ("matXXXX.txt", mat.join(format!("{id}.txt")), &load_mat),
        ("maps EXR", gt.join("sigma.exr"), &load_fit),
        ("maps EXR (normal)", gt.join("normal.exr"), &load_fit),
        ("fit.json", gt.join("fit.json"), &load_fit),
        ("AxF", axf.clone(), &load_axf),
        ("directional PNG", cap.join("l2.png"), &load_cap),
        ("directional mask", cap.join("mask.png"), &load_cap),
        (
            "directional txt",
            cap.join("light_directions.txt"),
            &load_cap,
        ),
        (
            "intensities txt",
            cap.join("light_intensities.txt"),
            &load_cap,
        ),
        ("filenames txt", cap.join("filenames.txt"), &load_cap),
        ("model file", model.clone(), &load_model),
    ];
    let start = std::time::Instant::now();
    let mut failures = Vec::new();
    let mut worst = 0;
    for (format, file, load) in cases {
        // Unchanged, every file loads.
        assert!(load().is_ok(), "{format}: the valid file does not load");
        let o = fuzz(format, &file, load);
        worst = worst.max(o.worst_peak);
        failures.extend(o.failures);
    }
    println!(
        "all formats: {:.1} s, worst peak allocation {:.1} MB",
        start.elapsed().as_secs_f64(),
        worst as f64 / 1e6
    );
    let _ = std::fs::remove_dir_all(&root);
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The hostile headers of the data-safety issue: a maps or xyz EXR whose
/// header claims 100000 x 100000 (with a matching chunk count), and 20000 x
/// 20000 on a small maps file. Each must end in a typed error naming the file,
/// with the claimed and the possible size, in bounded memory.
#[test]
fn hostile_exr_size_claims_are_refused_before_allocating() {
    use svbrdf_inspector::io::exr_io;
    let root = scratch("hostile");
    let mat = material(&root);
    for (file, (w, h)) in [
        (mat.join("fits/ground-truth/sigma.exr"), (100_000, 100_000)),
        (mat.join("mat0001_xyz_rot000.exr"), (100_000, 100_000)),
        (mat.join("fits/ground-truth/sigma.exr"), (20_000, 20_000)),
        (mat.join("mat0001_pan.exr"), (100_000, 100_000)),
    ] {
        let original = std::fs::read(&file).unwrap();
        let bytes = hostile_copy(&original, w, h);
        std::fs::write(&file, &bytes).unwrap();
        let base = CURRENT.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let e = if file.to_string_lossy().contains("fits") {
            svbrdf_inspector::io::maps_folder::read_fit(file.parent().unwrap())
                .map(|_| ())
                .unwrap_err()
        } else {
            Material::load(&mat, LoadOptions::default(), &mut |_| true)
                .map(|_| ())
                .unwrap_err()
        };
        let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
        println!(
            "{} claiming {w} x {h}: peak allocation {:.2} MB: {e}",
            file.display(),
            peak as f64 / 1e6
        );
        assert!(
            e.to_string()
                .contains(&*file.file_name().unwrap().to_string_lossy()),
            "{e}"
        );
        assert!(
            matches!(e, svbrdf_inspector::io::FormatError::Implausible { .. }),
            "{e}"
        );
        assert!(peak < 32 << 20, "{peak} bytes allocated");
        let _ = exr_io::read_info(&file);
        std::fs::write(&file, &original).unwrap();
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// Rewrites an EXR's `dataWindow` (and `displayWindow`) to `w` x `h` and
/// appends zero offsets so that the offset table matches the new chunk count
/// (16 lines per ZIP block), as a hostile file would.
fn hostile_copy(original: &[u8], w: i32, h: i32) -> Vec<u8> {
    let mut b = original.to_vec();
    for attr in [&b"dataWindow\0box2i\0"[..], &b"displayWindow\0box2i\0"[..]] {
        let at = b
            .windows(attr.len())
            .position(|x| x == attr)
            .expect("window attribute")
            + attr.len()
            + 4;
        for (k, v) in [0i32, 0, w - 1, h - 1].iter().enumerate() {
            b[at + 4 * k..at + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
    // The header ends at the first 0 byte after the last attribute; the offset
    // table follows. Enough extra zero offsets for the claimed chunk count.
    let chunks = (h as usize).div_ceil(16);
    b.extend(std::iter::repeat_n(0u8, chunks * 8));
    b
}
