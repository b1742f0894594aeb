//! Directional-light captures (docs/formats.md#directional-light-captures), the layout of photometric-stereo
//! benchmarks: `filenames.txt`, the images (16-bit PNG, 8-bit PNG or EXR, linear),
//! `light_directions.txt` (unit `x y z`, x right, y up, z towards the camera),
//! `light_intensities.txt` (`r g b` per image, divided out) and `mask.png`
//! (non-zero = valid). The camera is orthographic: `v = (0, 0, 1)` everywhere.
//!
//! 16-bit PNGs are decoded at 16 bits (never reduced to 8), divided by their
//! intensities in f32, and stored in the f16 [`ObservationStack`] like every other
//! measurement: f16 keeps a relative precision of 2^-11 at every level, so dark
//! pixels, where 8 bits would lose everything, keep their 16-bit resolution.

use super::error::{FormatError, Result};
use super::exr_io;
use super::observations::{INVALID, ObservationStack};
use crate::model::Vec3;
use half::f16;
use std::path::{Path, PathBuf};

/// A loaded directional-light capture.
#[derive(Clone, Debug)]
pub struct DirectionalCapture {
    /// The folder.
    pub dir: PathBuf,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Image file names, in order.
    pub image_names: Vec<String>,
    /// Unit light directions in the sample frame.
    pub light_dirs: Vec<Vec3>,
    /// Per-image RGB intensities (already divided out of `rgb`).
    pub intensities: Vec<[f32; 3]>,
    /// True where the mask marks the pixel valid.
    pub mask: Vec<bool>,
    /// Image `3 k + c` is colour `c` of image `k`, intensity-normalised; `-1`
    /// outside the mask, where the sensor clipped (a clipped value is only a
    /// lower bound, never a measurement) and for skipped images.
    pub rgb: ObservationStack,
    /// Samples clipped at the sensor's maximum (invalid in `rgb`).
    pub clipped: usize,
    /// Those samples as lower bounds: image `3 k + c` is at least the
    /// sensor's maximum over its intensity (docs/formats.md#clipped-samples).
    pub rgb_clipped: crate::io::clipped::ClippedSamples,
    /// What was skipped and why (an image whose intensity row is all zeros).
    pub warnings: Vec<String>,
}

/// The view direction of every pixel (orthographic camera looking down -z).
pub const VIEW_DIR: Vec3 = Vec3::Z;

/// A decoded image: width, height, channels (1 or 3 used), values in [0, 1] or HDR.
struct Decoded {
    width: usize,
    height: usize,
    channels: usize,
    data: Vec<f32>,
    /// The sensor's maximum (1 for PNG's largest code); None for HDR EXR.
    saturation: Option<f32>,
}

/// The most pixels an image of a capture (or a PNG normal map) may have:
/// 2^24, e.g. 4096 x 4096. Checked from the header, before anything is decoded.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 24;

/// Refuses a header's size before decoding: more than [`MAX_IMAGE_PIXELS`], or
/// not the `expect`ed size (the capture's first image or mask).
fn check_size(
    path: &Path,
    what: &str,
    w: usize,
    h: usize,
    expect: Option<(usize, usize)>,
    admit: Admit<'_>,
) -> Result<()> {
    if (w as u64).saturating_mul(h as u64) > MAX_IMAGE_PIXELS {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "a {w} x {h} {what}: more than the {MAX_IMAGE_PIXELS} pixels an image of a capture may have"
            ),
        });
    }
    if let Some((ew, eh)) = expect
        && (w, h) != (ew, eh)
    {
        return Err(FormatError::SizeMismatch {
            path: path.into(),
            what: what.into(),
            found_width: w,
            found_height: h,
            expected_width: ew,
            expected_height: eh,
        });
    }
    admit(w, h)
}

/// A last check of an image's size from its header, before it is decoded
/// (the first image of a capture: the whole stack it implies).
type Admit<'a> = &'a dyn Fn(usize, usize) -> Result<()>;

/// Admits any size (after the checks every image gets).
#[allow(clippy::unnecessary_wraps)] // An `Admit`: the type is the contract.
fn any_size(_: usize, _: usize) -> Result<()> {
    Ok(())
}

fn decode_png(
    path: &Path,
    what: &str,
    expect: Option<(usize, usize)>,
    admit: Admit<'_>,
) -> Result<Decoded> {
    super::bounded::check_regular(path)?;
    let file = std::fs::File::open(path).map_err(|e| FormatError::io(path, "cannot open", e))?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    // Expand palettes and low bit depths, but keep 16-bit samples at 16 bits.
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder
        .read_info()
        .map_err(|e| FormatError::invalid(path, format!("not a readable PNG: {e}")))?;
    check_size(
        path,
        what,
        reader.info().width as usize,
        reader.info().height as usize,
        expect,
        admit,
    )?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| FormatError::invalid(path, "PNG too large"))?;
    // PNG pixels are deflated: a file cannot decode to more than 1032 times
    // its size. A header that claims more is damaged; refuse it before
    // allocating from it.
    let file_len = std::fs::metadata(path)
        .map_err(|e| FormatError::io(path, "cannot stat", e))?
        .len();
    let possible = file_len.saturating_mul(1100).saturating_add(1 << 16);
    if size as u64 > possible {
        let (w, h) = (reader.info().width, reader.info().height);
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "{w} x {h} pixels claim {size} decoded bytes, but a {file_len}-byte PNG can hold at most {possible}"
            ),
        });
    }
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| FormatError::invalid(path, format!("PNG data damaged: {e}")))?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = info.color_type.samples();
    let data: Vec<f32> = match info.bit_depth {
        png::BitDepth::Sixteen => buf[..info.buffer_size()]
            .chunks_exact(2)
            .map(|b| f32::from(u16::from_be_bytes([b[0], b[1]])) / 65535.0)
            .collect(),
        _ => buf[..info.buffer_size()]
            .iter()
            .map(|&b| f32::from(b) / 255.0)
            .collect(),
    };
    Ok(Decoded {
        width,
        height,
        channels,
        data,
        saturation: Some(1.0),
    })
}

/// Decodes a PNG to (width, height, channels, values in [0, 1]), bounded by
/// the file's size; for other readers of PNG data (normal maps).
pub(crate) fn decode_png_public(path: &Path) -> Result<(usize, usize, usize, Vec<f32>)> {
    let d = decode_png(path, "normal map", None, &any_size)?;
    Ok((d.width, d.height, d.channels, d.data))
}

fn decode(
    path: &Path,
    what: &str,
    expect: Option<(usize, usize)>,
    admit: Admit<'_>,
) -> Result<Decoded> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => decode_png(path, what, expect, admit),
        Some("exr") => {
            super::bounded::check_regular(path)?;
            let info = exr_io::read_info(path)?;
            check_size(
                path,
                what,
                info.parts[0].width,
                info.parts[0].height,
                expect,
                admit,
            )?;
            let has = |n: &str| info.parts[0].channel_index(n).is_some();
            let names: &[&str] = if has("R") && has("G") && has("B") {
                &["R", "G", "B"]
            } else {
                &["Y"]
            };
            let (w, h, ch) = exr_io::read_channels_f32(path, names)?;
            let n = w * h;
            let mut data = Vec::with_capacity(n * ch.len());
            for i in 0..n {
                for c in &ch {
                    data.push(c[i]);
                }
            }
            Ok(Decoded {
                width: w,
                height: h,
                channels: ch.len(),
                data,
                saturation: None,
            })
        }
        _ => Err(FormatError::invalid(path, "expected a .png or .exr image")),
    }
}

fn read_lines(path: &Path) -> Result<Vec<String>> {
    let text = super::bounded::read_text(path, super::bounded::TEXT_LIMIT)?;
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_string)
        .collect())
}

fn read_triples(path: &Path) -> Result<Vec<[f32; 3]>> {
    read_lines(path)?
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let v: Vec<f32> = l
                .split_whitespace()
                .filter_map(|x| x.parse().ok())
                .collect();
            match v.as_slice() {
                [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok([*a, *b, *c]),
                _ => Err(FormatError::invalid(
                    path,
                    format!("line {}: {l:?} is not three numbers", k + 1),
                )),
            }
        })
        .collect()
}

/// The valid pixels of a `width` x `height` capture: non-zero in `mask.png`,
/// every pixel without one.
fn mask_of(
    mask_img: Option<&Decoded>,
    mask_path: &Path,
    width: usize,
    height: usize,
) -> Result<Vec<bool>> {
    match mask_img {
        Some(m) if (m.width, m.height) != (width, height) => Err(FormatError::SizeMismatch {
            path: mask_path.into(),
            what: "mask".into(),
            found_width: m.width,
            found_height: m.height,
            expected_width: width,
            expected_height: height,
        }),
        Some(m) => Ok((0..width * height)
            .map(|i| m.data[i * m.channels] > 0.0)
            .collect()),
        None => Ok(vec![true; width * height]),
    }
}

impl DirectionalCapture {
    /// What reading dropped: the samples clipped at the sensor's maximum, if any.
    #[must_use]
    pub fn clipped_note(&self) -> Option<String> {
        (self.clipped > 0).then(|| {
            format!(
                "{} samples clipped at the sensor's maximum were dropped (a clipped value is a lower bound, not a measurement)",
                self.clipped
            )
        })
    }

    /// The size and mask of a capture folder, without reading its images
    /// (only the first, for its size): for comparing a fit with ground truth.
    pub fn read_mask(dir: &Path) -> Result<(usize, usize, Vec<bool>)> {
        let names = read_lines(&dir.join("filenames.txt"))?;
        let Some(first) = names.first() else {
            return Err(FormatError::invalid(
                dir.join("filenames.txt"),
                "lists no images",
            ));
        };
        if first.contains("..") || Path::new(first).is_absolute() {
            return Err(FormatError::invalid(
                dir.join("filenames.txt"),
                format!("{first:?} must be a file inside the capture folder"),
            ));
        }
        let mask_path = dir.join("mask.png");
        let mask_img = if mask_path.exists() {
            Some(decode(&mask_path, "mask", None, &any_size)?)
        } else {
            None
        };
        let img = decode(
            &dir.join(first),
            "image",
            mask_img.as_ref().map(|m| (m.width, m.height)),
            &any_size,
        )?;
        let mask = mask_of(mask_img.as_ref(), &mask_path, img.width, img.height)?;
        Ok((img.width, img.height, mask))
    }

    /// Reads a capture folder. `progress(fraction)` returns false to cancel.
    pub fn read(dir: &Path, progress: &mut dyn FnMut(f32) -> bool) -> Result<Self> {
        crate::io::ui_thread::disk("read capture", dir);
        let image_names = read_lines(&dir.join("filenames.txt"))?;
        let dirs_path = dir.join("light_directions.txt");
        let light_dirs: Vec<Vec3> = read_triples(&dirs_path)?
            .into_iter()
            .map(Vec3::from_array)
            .collect();
        let int_path = dir.join("light_intensities.txt");
        let intensities = read_triples(&int_path)?;
        let n = image_names.len();
        if n == 0 {
            return Err(FormatError::invalid(
                dir.join("filenames.txt"),
                "lists no images",
            ));
        }
        for (path, count) in [
            (&dirs_path, light_dirs.len()),
            (&int_path, intensities.len()),
        ] {
            if count != n {
                return Err(FormatError::invalid(
                    path,
                    format!("has {count} lines, expected one per image ({n})"),
                ));
            }
        }
        for (k, d) in light_dirs.iter().enumerate() {
            if (d.length() - 1.0).abs() > 0.01 || d.z <= 0.0 {
                return Err(FormatError::invalid(
                    &dirs_path,
                    format!(
                        "line {}: ({}, {}, {}) is not a unit vector towards the camera side",
                        k + 1,
                        d.x,
                        d.y,
                        d.z
                    ),
                ));
            }
        }
        let mut warnings = Vec::new();
        let mut skipped = vec![false; n];
        for (k, i) in intensities.iter().enumerate() {
            if i.iter().all(|&x| x == 0.0) {
                // A light that did not fire (or was switched off): its image
                // holds no measurement.
                skipped[k] = true;
                warnings.push(format!(
                    "{}: line {}: intensity 0 0 0, image {} skipped",
                    int_path.display(),
                    k + 1,
                    image_names[k]
                ));
            } else if i.iter().any(|&x| !(x.is_finite() && x > 0.0)) {
                return Err(FormatError::invalid(
                    &int_path,
                    format!(
                        "line {}: intensities must be positive (or all 0 to skip the image)",
                        k + 1
                    ),
                ));
            }
        }
        let mut clipped = 0usize;
        let mask_path = dir.join("mask.png");
        let mask_img = if mask_path.exists() {
            Some(decode(&mask_path, "mask", None, &any_size)?)
        } else {
            None
        };
        let mut stack: Option<ObservationStack> = None;
        let mut rgb_clipped: Option<crate::io::clipped::ClippedSamples> = None;
        let (mut width, mut height) = (0, 0);
        let mut mask = Vec::new();
        for (k, name) in image_names.iter().enumerate() {
            if name.contains("..") || Path::new(name).is_absolute() {
                return Err(FormatError::invalid(
                    dir.join("filenames.txt"),
                    format!("{name:?} must be a file inside the capture folder"),
                ));
            }
            let path = dir.join(name);
            // Every image has the size of the first (or of the mask), checked
            // from its header before it is decoded.
            let expect = stack
                .as_ref()
                .map(|_| (width, height))
                .or_else(|| mask_img.as_ref().map(|m| (m.width, m.height)));
            // The first image's header tells the whole stack's size: checked
            // before that image is decoded.
            let first = stack.is_none();
            let admit = |w: usize, h: usize| {
                if first {
                    check_stack(dir, &image_names, w, h)
                } else {
                    Ok(())
                }
            };
            let img = decode(&path, "image", expect, &admit)?;
            let s = stack.get_or_insert_with(|| {
                width = img.width;
                height = img.height;
                ObservationStack::new(width, height, 3 * n)
            });
            if (img.width, img.height) != (width, height) {
                return Err(FormatError::SizeMismatch {
                    path,
                    what: "image".into(),
                    found_width: img.width,
                    found_height: img.height,
                    expected_width: width,
                    expected_height: height,
                });
            }
            if mask.is_empty() {
                mask = mask_of(mask_img.as_ref(), &mask_path, width, height)?;
            }
            let bounds = rgb_clipped.get_or_insert_with(|| {
                crate::io::clipped::ClippedSamples::new(width, height, 3 * n)
            });
            clipped += store_image(
                s,
                bounds,
                &img,
                k,
                intensities[k],
                if skipped[k] { &[] } else { &mask },
            );
            if !progress((k + 1) as f32 / n as f32) {
                return Err(FormatError::Cancelled { path: dir.into() });
            }
        }
        let rgb = stack.unwrap_or_else(|| ObservationStack::new(0, 0, 0));
        Ok(Self {
            dir: dir.into(),
            width,
            height,
            image_names,
            light_dirs,
            intensities,
            mask,
            rgb,
            clipped,
            rgb_clipped: rgb_clipped.unwrap_or_default(),
            warnings,
        })
    }
}

/// Refuses a stack of the capture's images at `w` x `h` (RGB, half float)
/// that would be a decompression bomb or not fit in memory.
fn check_stack(dir: &Path, names: &[String], w: usize, h: usize) -> Result<()> {
    let n = names.len() as u64;
    let bytes = (w as u64 * h as u64).saturating_mul(6 * n);
    let what = format!("{n} images of {w} x {h}");
    super::bounded::check_inflation(dir, &what, bytes, files_size(dir, names))?;
    super::bounded::check_memory(dir, &format!("{what} (RGB, half float)"), bytes)
}

/// The bytes the capture's image files take on disk (a missing one counts 0:
/// its decode names it).
fn files_size(dir: &Path, names: &[String]) -> u64 {
    names
        .iter()
        .filter_map(|n| std::fs::metadata(dir.join(n)).ok())
        .map(|m| m.len())
        .sum()
}

/// Stores image `k` (`img`, divided by its intensities) into the capture's
/// stack, `-1` outside `mask` (empty: the whole image is skipped), its samples
/// at the sensor's maximum as lower bounds in `bounds`; returns how many
/// clipped.
fn store_image(
    s: &mut ObservationStack,
    bounds: &mut crate::io::clipped::ClippedSamples,
    img: &Decoded,
    k: usize,
    inten: [f32; 3],
    mask: &[bool],
) -> usize {
    let (width, height) = (img.width, img.height);
    let saturation = img.saturation.unwrap_or(f32::INFINITY);
    for (c, &scale) in inten.iter().enumerate() {
        bounds.set_level(3 * k + c, saturation / scale);
    }
    let mut clipped = 0;
    let mut at = Vec::new();
    for row in 0..height {
        for (c, &scale) in inten.iter().enumerate() {
            let ch = if img.channels >= 3 { c } else { 0 };
            at.clear();
            let run = (0..width).map(|col| {
                let i = row * width + col;
                let raw = img.data[i * img.channels + ch];
                if !mask.get(i).copied().unwrap_or(false) {
                    INVALID
                } else if raw >= saturation {
                    at.push(col);
                    INVALID
                } else {
                    f16::from_f32(raw / scale)
                }
            });
            s.set_run(3 * k + c, row, 0, run);
            clipped += at.len();
            for &col in &at {
                bounds.mark(3 * k + c, col, row);
            }
        }
    }
    clipped
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_png16(path: &Path, w: u32, h: u32, rgb: &[u16]) {
        let file = std::fs::File::create(path).unwrap();
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Sixteen);
        let mut wr = enc.write_header().unwrap();
        let bytes: Vec<u8> = rgb.iter().flat_map(|v| v.to_be_bytes()).collect();
        wr.write_image_data(&bytes).unwrap();
    }

    fn write_mask(path: &Path, w: u32, h: u32, m: &[u8]) {
        let file = std::fs::File::create(path).unwrap();
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(m).unwrap();
    }

    #[test]
    fn reads_16_bit_pngs_divides_intensities_and_masks() {
        let dir = std::env::temp_dir().join(format!("svbrdf-dir-capture-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // Two adjacent 16-bit levels that 8 bits would merge.
        let a: Vec<u16> = (0..4 * 3)
            .flat_map(|i| [1000 + (i % 2) as u16, 2000, 40000])
            .collect();
        write_png16(&dir.join("a.png"), 4, 3, &a);
        write_png16(&dir.join("b.png"), 4, 3, &a);
        write_mask(
            &dir.join("mask.png"),
            4,
            3,
            &[255, 255, 255, 255, 255, 0, 255, 255, 255, 255, 255, 255],
        );
        std::fs::write(dir.join("filenames.txt"), "a.png\nb.png\n").unwrap();
        std::fs::write(dir.join("light_directions.txt"), "0 0 1\n0.6 0 0.8\n").unwrap();
        std::fs::write(dir.join("light_intensities.txt"), "1 1 1\n2 2 4\n").unwrap();
        let c = DirectionalCapture::read(&dir, &mut |_| true).unwrap();
        assert_eq!((c.width, c.height, c.rgb.images()), (4, 3, 6));
        let v0 = c.rgb.get(0, 0, 0).to_f32();
        let v1 = c.rgb.get(0, 1, 0).to_f32();
        assert!((v0 - 1000.0 / 65535.0).abs() < 1e-5 && v1 > v0, "{v0} {v1}");
        // Divided by the second image's intensities.
        assert!((c.rgb.get(3, 0, 0).to_f32() - 1000.0 / 65535.0 / 2.0).abs() < 1e-5);
        assert!((c.rgb.get(5, 0, 0).to_f32() - 40000.0 / 65535.0 / 4.0).abs() < 1e-3);
        // Masked pixel (col 1, row 1) is invalid in every image.
        assert!(!super::super::observations::is_valid(c.rgb.get(2, 1, 1)));
        // A count mismatch is a typed error naming the file.
        std::fs::write(dir.join("light_intensities.txt"), "1 1 1\n").unwrap();
        let e = DirectionalCapture::read(&dir, &mut |_| true)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("light_intensities.txt") && e.contains("expected one per image"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_capture_of_flat_images_is_refused_as_a_bomb_before_it_is_decoded() {
        let dir = std::env::temp_dir().join(format!("svbrdf-dir-bomb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // 12 constant 2048^2 RGB 16-bit PNGs: 302 MB as half floats, a few
        // hundred KB on disk.
        write_png16(
            &dir.join("0.png"),
            2048,
            2048,
            &vec![30000u16; 2048 * 2048 * 3],
        );
        let n = 12;
        let names = (0..n)
            .map(|k| format!("{k}.png"))
            .collect::<Vec<_>>()
            .join("\n");
        for k in 1..n {
            std::fs::copy(dir.join("0.png"), dir.join(format!("{k}.png"))).unwrap();
        }
        std::fs::write(dir.join("filenames.txt"), names).unwrap();
        std::fs::write(dir.join("light_directions.txt"), "0 0 1\n".repeat(n)).unwrap();
        std::fs::write(dir.join("light_intensities.txt"), "1 1 1\n".repeat(n)).unwrap();
        let mut reached = 0.0f32;
        let e = DirectionalCapture::read(&dir, &mut |p| {
            reached = p;
            true
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("decompression bomb") && e.contains("12 images of 2048 x 2048"),
            "{e}"
        );
        // Refused at the first image, before the stack was allocated.
        assert!(reached == 0.0, "{reached}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
