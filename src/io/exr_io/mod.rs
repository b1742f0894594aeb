//! The one OpenEXR loader and writer. Every EXR the program reads goes through
//! [`read_part`] (or its helpers), which streams decoded scan lines to the caller
//! so that a 1.2 GB pan file never exists twice in memory, and guards against
//! damaged files: header sizes are checked against the file's length before any
//! pixel allocation, and a decoder panic becomes an error instead of a crash.

use super::atomic::write_file_atomically;
use super::error::{FormatError, Result};
use exr::block::reader::ChunksReader;
use exr::block::writer::ChunksWriter;
use exr::block::{BlockIndex, UncompressedBlock};
use exr::math::Vec2;
use exr::meta::attribute::{ChannelDescription, LineOrder, SampleType, Text};
use exr::meta::header::Header;
use exr::meta::{BlockDescription, MetaData};
use exr::prelude::Compression;
use half::f16;
use std::io::{BufReader, BufWriter};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

mod bounds;
mod write;

#[allow(clippy::wildcard_imports)]
use bounds::*;
pub use write::{ChannelSpec, write_exr, write_exr_clipped, write_planes, write_planes_marked};

/// The sample type of a channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleKind {
    /// Half float.
    F16,
    /// Single float.
    F32,
    /// Unsigned 32-bit integer.
    U32,
}

impl SampleKind {
    fn from_exr(t: SampleType) -> Self {
        match t {
            SampleType::F16 => Self::F16,
            SampleType::F32 => Self::F32,
            SampleType::U32 => Self::U32,
        }
    }

    /// Bytes per sample.
    #[must_use]
    pub fn bytes(self) -> u64 {
        match self {
            Self::F16 => 2,
            Self::F32 | Self::U32 => 4,
        }
    }
}

/// One channel of a part.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    /// The full channel name, layer prefix included (`left.R`, `pan_cv01_il009_rot000`).
    pub name: String,
    /// The sample type.
    pub kind: SampleKind,
    /// Subsampling factors (x, y); (1, 1) for ordinary channels.
    pub sampling: (usize, usize),
}

/// One part (header) of a file.
#[derive(Clone, Debug, PartialEq)]
pub struct PartInfo {
    /// The part's name, for multi-part files.
    pub name: Option<String>,
    /// Data window width in pixels.
    pub width: usize,
    /// Data window height in pixels.
    pub height: usize,
    /// Data window origin (x, y).
    pub origin: (i32, i32),
    /// The channels, sorted by name as stored.
    pub channels: Vec<ChannelInfo>,
    /// Deep data (several samples per pixel).
    pub deep: bool,
    /// Tiled (possibly with mip or rip levels) rather than scan lines.
    pub tiled: bool,
    /// The compression method, as OpenEXR names it.
    pub compression: String,
    /// Number of chunks in the offset table.
    pub chunk_count: usize,
    /// The output marker attribute, on images this program rendered
    /// ([`super::markers::EXR_MARKER_ATTRIBUTE`]).
    pub marker: Option<String>,
    /// The level at or above which values clipped at the sensor
    /// ([`super::markers::EXR_CLIP_LEVEL_ATTRIBUTE`]; a float, or a double).
    pub clip_level: Option<f32>,
}

impl PartInfo {
    /// The index of a channel by full name.
    #[must_use]
    pub fn channel_index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c.name == name)
    }

    fn decoded_bytes(&self) -> u64 {
        let per_pixel: u64 = self.channels.iter().map(|c| c.kind.bytes()).sum();
        self.width as u64 * self.height as u64 * per_pixel
    }
}

/// The header information of a file.
#[derive(Clone, Debug, PartialEq)]
pub struct ExrInfo {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub file_len: u64,
    /// Its parts.
    pub parts: Vec<PartInfo>,
}

/// Decoded samples of one line of one channel.
#[derive(Clone, Copy, Debug)]
pub enum LineSamples<'a> {
    /// Half floats.
    F16(&'a [f16]),
    /// Floats.
    F32(&'a [f32]),
    /// Integers.
    U32(&'a [u32]),
}

impl LineSamples<'_> {
    /// The number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        match self {
            Self::F16(s) => s.len(),
            Self::F32(s) => s.len(),
            Self::U32(s) => s.len(),
        }
    }

    /// True if there are no samples.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sample `i` as f32.
    #[inline]
    #[must_use]
    pub fn get_f32(&self, i: usize) -> f32 {
        match self {
            Self::F16(s) => s[i].to_f32(),
            Self::F32(s) => s[i],
            Self::U32(s) => s[i] as f32,
        }
    }

    /// Sample `i` as f16 (floats are rounded).
    #[inline]
    #[must_use]
    pub fn get_f16(&self, i: usize) -> f16 {
        match self {
            Self::F16(s) => s[i],
            Self::F32(s) => f16::from_f32(s[i]),
            Self::U32(s) => f16::from_f32(s[i] as f32),
        }
    }
}

/// One decoded line: channel index (into [`PartInfo::channels`]), row and first
/// column relative to the data window, and the samples.
#[derive(Clone, Copy, Debug)]
pub struct Line<'a> {
    /// Channel index.
    pub channel: usize,
    /// Row within the data window.
    pub row: usize,
    /// First column within the data window.
    pub col: usize,
    /// The samples.
    pub samples: LineSamples<'a>,
}

fn exr_error(path: &Path, e: &exr::error::Error) -> FormatError {
    match e {
        exr::error::Error::NotSupported(what) => FormatError::Unsupported {
            path: path.into(),
            what: what.to_string(),
        },
        exr::error::Error::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            FormatError::Exr {
                path: path.into(),
                reason: "file ends early (truncated)".into(),
            }
        }
        other => FormatError::Exr {
            path: path.into(),
            reason: other.to_string(),
        },
    }
}

fn panic_error(path: &Path, payload: &(dyn std::any::Any + Send)) -> FormatError {
    let msg = payload
        .downcast_ref::<&str>()
        .map(ToString::to_string)
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown".into());
    FormatError::Exr {
        path: path.into(),
        reason: format!("decoder failed on damaged data ({msg})"),
    }
}

fn part_info(h: &Header) -> PartInfo {
    let dw = h.data_window();
    PartInfo {
        name: h
            .own_attributes
            .layer_name
            .as_ref()
            .map(ToString::to_string),
        width: dw.size.0,
        height: dw.size.1,
        origin: (dw.position.0, dw.position.1),
        channels: h
            .channels
            .list
            .iter()
            .map(|c| ChannelInfo {
                name: c.name.to_string(),
                kind: SampleKind::from_exr(c.sample_type),
                sampling: (c.sampling.0, c.sampling.1),
            })
            .collect(),
        deep: h.deep,
        tiled: matches!(h.blocks, BlockDescription::Tiles(_)),
        compression: format!("{:?}", h.compression),
        chunk_count: h.chunk_count,
        marker: h
            .own_attributes
            .other
            .get(&Text::from(super::markers::EXR_MARKER_ATTRIBUTE))
            .and_then(|v| match v {
                exr::meta::attribute::AttributeValue::Text(t) => Some(t.to_string()),
                _ => None,
            }),
        clip_level: h
            .own_attributes
            .other
            .get(&Text::from(super::markers::EXR_CLIP_LEVEL_ATTRIBUTE))
            .and_then(|v| match v {
                exr::meta::attribute::AttributeValue::F32(x) => Some(*x),
                exr::meta::attribute::AttributeValue::F64(x) => Some(*x as f32),
                _ => None,
            }),
    }
}

fn open(path: &Path) -> Result<(BufReader<std::fs::File>, u64)> {
    let file = std::fs::File::open(path).map_err(|e| FormatError::io(path, "cannot open", e))?;
    let len = file
        .metadata()
        .map_err(|e| FormatError::io(path, "cannot stat", e))?
        .len();
    Ok((BufReader::new(file), len))
}

/// Reads the headers of a file (all parts) without decoding pixels.
pub fn read_info(path: &Path) -> Result<ExrInfo> {
    crate::io::ui_thread::disk("read EXR header", path);
    precheck(path)?;
    let (reader, file_len) = open(path)?;
    let meta = catch_unwind(AssertUnwindSafe(|| {
        exr::block::read(reader, false).map(exr::block::reader::Reader::into_meta_data)
    }))
    .map_err(|p| panic_error(path, p.as_ref()))?;
    let headers = match meta {
        Ok(meta) => meta.headers,
        // Validation refuses what the decoder cannot decode (subsampled channels);
        // the headers themselves are still worth showing, so read them unvalidated.
        Err(exr::error::Error::NotSupported(_)) => read_headers_unvalidated(path)?,
        Err(e) => return Err(exr_error(path, &e)),
    };
    let parts: Vec<PartInfo> = headers.iter().map(part_info).collect();
    check_plausible(path, file_len, &parts)?;
    Ok(ExrInfo {
        path: path.into(),
        file_len,
        parts,
    })
}

/// Decodes the full-resolution level of part `part` and hands every line of
/// every channel to `visit`, in file order. Deep parts and subsampled channels
/// are refused with [`FormatError::Unsupported`]. Returns the file's header info.
pub fn read_part(
    path: &Path,
    part: usize,
    mut visit: impl FnMut(&PartInfo, Line<'_>) -> Result<()>,
) -> Result<ExrInfo> {
    precheck(path)?;
    let (reader, file_len) = open(path)?;
    let mut visit_error: Option<FormatError> = None;
    let mut info_out: Option<ExrInfo> = None;
    let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<()> {
        let reader = exr::block::read(reader, false).map_err(|e| exr_error(path, &e))?;
        let parts: Vec<PartInfo> = reader.headers().iter().map(part_info).collect();
        check_plausible(path, file_len, &parts)?;
        let Some(p) = parts.get(part).cloned() else {
            return Err(FormatError::invalid(
                path,
                format!("has {} parts, part {part} requested", parts.len()),
            ));
        };
        if p.deep {
            return Err(FormatError::Unsupported {
                path: path.into(),
                what: "deep data (several samples per pixel)".into(),
            });
        }
        if p.channels.iter().any(|c| c.sampling != (1, 1)) {
            return Err(FormatError::Unsupported {
                path: path.into(),
                what: "subsampled channels (luminance/chroma images)".into(),
            });
        }
        info_out = Some(ExrInfo {
            path: path.into(),
            file_len,
            parts,
        });
        let chunks = reader
            .filter_chunks(false, |_, _, block: BlockIndex| {
                block.layer == part && block.level == Vec2(0, 0)
            })
            .map_err(|e| exr_error(path, &e))?;
        let mut f16_buf: Vec<f16> = Vec::new();
        let mut f32_buf: Vec<f32> = Vec::new();
        let mut u32_buf: Vec<u32> = Vec::new();
        let result =
            chunks.decompress_parallel(false, |meta: &MetaData, block: UncompressedBlock| {
                let header = &meta.headers[block.index.layer];
                for line in block.lines(&header.channels) {
                    let n = line.location.sample_count;
                    let ch = line.location.channel;
                    let samples = match p.channels[ch].kind {
                        SampleKind::F16 => {
                            f16_buf.resize(n, f16::ZERO);
                            line.read_samples_into_slice(&mut f16_buf)?;
                            LineSamples::F16(&f16_buf)
                        }
                        SampleKind::F32 => {
                            f32_buf.resize(n, 0.0);
                            line.read_samples_into_slice(&mut f32_buf)?;
                            LineSamples::F32(&f32_buf)
                        }
                        SampleKind::U32 => {
                            u32_buf.resize(n, 0);
                            line.read_samples_into_slice(&mut u32_buf)?;
                            LineSamples::U32(&u32_buf)
                        }
                    };
                    let l = Line {
                        channel: ch,
                        row: line.location.position.1,
                        col: line.location.position.0,
                        samples,
                    };
                    if l.row >= p.height || l.col + n > p.width {
                        visit_error = Some(FormatError::Exr {
                            path: path.into(),
                            reason: "a block lies outside the data window".into(),
                        });
                        return Err(exr::error::Error::Aborted);
                    }
                    if let Err(e) = visit(&p, l) {
                        visit_error = Some(e);
                        return Err(exr::error::Error::Aborted);
                    }
                }
                Ok(())
            });
        match result {
            Ok(()) => Ok(()),
            Err(exr::error::Error::Aborted) => {
                Err(visit_error.take().unwrap_or_else(|| FormatError::Exr {
                    path: path.into(),
                    reason: "decoding aborted".into(),
                }))
            }
            Err(e) => Err(exr_error(path, &e)),
        }
    }));
    match outcome {
        Ok(Ok(())) => info_out.ok_or_else(|| FormatError::invalid(path, "no header")),
        Ok(Err(e)) => Err(e),
        Err(payload) => Err(panic_error(path, payload.as_ref())),
    }
}

/// Reads whole channels of part 0 as f32 images (row-major), by name. For small
/// images (maps, positions); measurement stacks stream through [`read_part`].
pub fn read_channels_f32(path: &Path, names: &[&str]) -> Result<(usize, usize, Vec<Vec<f32>>)> {
    let info = read_info(path)?;
    let part = info
        .parts
        .first()
        .ok_or_else(|| FormatError::invalid(path, "has no image part"))?;
    let mut wanted = Vec::with_capacity(names.len());
    for name in names {
        let idx = part
            .channel_index(name)
            .ok_or_else(|| FormatError::MissingChannel {
                path: path.into(),
                channel: (*name).to_string(),
                expected: format!(
                    "channels {}; found {}",
                    names.join(", "),
                    part.channels
                        .iter()
                        .map(|c| c.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })?;
        wanted.push(idx);
    }
    let (w, h) = (part.width, part.height);
    // read_info checked the pixels against the file's size; the f32 copies of
    // the wanted channels are at most twice that (half floats widen).
    let wanted_bytes = (w as u64 * h as u64).saturating_mul(4 * names.len() as u64);
    let possible = 2 * possible_bytes(part, info.file_len);
    if wanted_bytes > possible {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "{w} x {h} pixels x {} channels as floats claim {wanted_bytes} bytes, but a {}-byte file can hold at most {possible}",
                names.len(),
                info.file_len
            ),
        });
    }
    let mut images = vec![vec![0.0f32; w * h]; names.len()];
    read_part(path, 0, |_, line| {
        if let Some(k) = wanted.iter().position(|&c| c == line.channel) {
            let dst = &mut images[k][line.row * w + line.col..][..line.samples.len()];
            for (i, d) in dst.iter_mut().enumerate() {
                *d = line.samples.get_f32(i);
            }
        }
        Ok(())
    })?;
    Ok((w, h, images))
}
