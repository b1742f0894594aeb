//! Ground-truth normal maps of directional captures, as benchmarks ship them: a
//! MATLAB v5 variable of H x W x 3 (column-major, the first such variable), an
//! EXR with X, Y, Z (or R, G, B) channels, or a 16-bit or 8-bit RGB PNG that
//! stores `(n + 1) / 2`. Normals are in the capture's frame (x right, y up, z
//! towards the camera). Every read is bounded by the file's size, and a map with
//! NaN or zero-length normals where it matters is refused naming the file.

use super::error::{FormatError, Result};
use std::path::Path;

/// A normal map: width, height and row-major normals (not normalised).
#[derive(Clone, Debug, PartialEq)]
pub struct NormalMap {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major normals.
    pub normals: Vec<[f32; 3]>,
}

/// A `.mat` normal map of at most `pixels` pixels (the capture's): its
/// compressed variables may inflate to what H x W x 3 doubles take, and no
/// more.
fn from_mat(path: &Path, pixels: usize) -> Result<NormalMap> {
    let len = std::fs::metadata(path)
        .map_err(|e| FormatError::io(path, "cannot read", e))?
        .len();
    if len > 1 << 30 {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!("{len} bytes for a normal map"),
        });
    }
    let bytes = super::bounded::read_bytes(path, super::bounded::BINARY_LIMIT)?;
    let room = pixels.saturating_mul(3 * 8).saturating_add(1 << 20);
    let vars = super::matv5::parse_bounded(&bytes, room)
        .map_err(|e| FormatError::invalid(path, e.to_string()))?;
    for (_, v) in vars {
        if let super::matv5::MatValue::Numeric { dims, data } = v
            && let [h, w, 3] = dims[..]
        {
            // Column-major: element (r, c, k) at r + h (c + w k).
            let normals = (0..h * w)
                .map(|i| {
                    let (r, c) = (i / w, i % w);
                    let at = |k: usize| data[r + h * (c + w * k)] as f32;
                    [at(0), at(1), at(2)]
                })
                .collect();
            return Ok(NormalMap {
                width: w,
                height: h,
                normals,
            });
        }
    }
    Err(FormatError::invalid(
        path,
        "no variable of H x W x 3 numbers (expected the normal map)",
    ))
}

fn from_exr(path: &Path) -> Result<NormalMap> {
    let info = super::exr_io::read_info(path)?;
    let part = info
        .parts
        .first()
        .ok_or_else(|| FormatError::invalid(path, "has no image part"))?;
    let names: [&str; 3] = if part.channel_index("X").is_some() {
        ["X", "Y", "Z"]
    } else {
        ["R", "G", "B"]
    };
    let (w, h, ch) = super::exr_io::read_channels_f32(path, &names)?;
    Ok(NormalMap {
        width: w,
        height: h,
        normals: (0..w * h).map(|i| [ch[0][i], ch[1][i], ch[2][i]]).collect(),
    })
}

fn from_png(path: &Path) -> Result<NormalMap> {
    let img = super::directional::decode_png_public(path)?;
    if img.2 < 3 {
        return Err(FormatError::invalid(
            path,
            format!("a normal map PNG needs RGB, found {} channel(s)", img.2),
        ));
    }
    let (w, h, c) = (img.0, img.1, img.2);
    Ok(NormalMap {
        width: w,
        height: h,
        normals: (0..w * h)
            .map(|i| {
                let p = &img.3[i * c..i * c + 3];
                [2.0 * p[0] - 1.0, 2.0 * p[1] - 1.0, 2.0 * p[2] - 1.0]
            })
            .collect(),
    })
}

/// Reads a normal map (by extension: `.mat`, `.exr`, `.png`) and checks that it
/// is `width` x `height` and finite and non-zero wherever `mask` holds.
pub fn read_normal_map(
    path: &Path,
    width: usize,
    height: usize,
    mask: &[bool],
) -> Result<NormalMap> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let map = match ext.as_deref() {
        Some("mat") => from_mat(path, width * height)?,
        Some("exr") => from_exr(path)?,
        Some("png") => from_png(path)?,
        _ => {
            return Err(FormatError::invalid(
                path,
                "expected a normal map as .mat (MATLAB v5), .exr or .png",
            ));
        }
    };
    if (map.width, map.height) != (width, height) {
        return Err(FormatError::SizeMismatch {
            path: path.into(),
            what: "normal map".into(),
            found_width: map.width,
            found_height: map.height,
            expected_width: width,
            expected_height: height,
        });
    }
    for (i, n) in map.normals.iter().enumerate() {
        if mask.get(i).copied().unwrap_or(false) {
            let len2 = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
            if !(len2.is_finite() && len2 > 1e-6) {
                return Err(FormatError::invalid(
                    path,
                    format!(
                        "normal at col {}, row {} is {n:?}: expected a finite, non-zero vector inside the mask",
                        i % width,
                        i / width
                    ),
                ));
            }
        }
    }
    Ok(map)
}
