//! Writing: channels as half or float planes, atomically, optionally with
//! our marker attribute (docs/outputs.md).

#[allow(clippy::wildcard_imports)]
use super::*;

/// A channel to write.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelSpec {
    /// Its name.
    pub name: String,
    /// Its sample type (F16 or F32).
    pub kind: SampleKind,
}

impl ChannelSpec {
    /// A half-float channel.
    #[must_use]
    pub fn half(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            kind: SampleKind::F16,
        }
    }

    /// A float channel.
    #[must_use]
    pub fn float(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            kind: SampleKind::F32,
        }
    }
}

/// Writes whole row-major float images (one per channel, each `width * height`
/// values) as a scan-line EXR, atomically.
pub fn write_planes(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[ChannelSpec],
    planes: &[Vec<f32>],
) -> Result<()> {
    write_planes_marked(path, width, height, channels, planes, false)
}

/// [`write_planes`], with the output marker when `marked` (a rendered image,
/// recognised as ours later).
pub fn write_planes_marked(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[ChannelSpec],
    planes: &[Vec<f32>],
    marked: bool,
) -> Result<()> {
    if planes.len() != channels.len() || planes.iter().any(|p| p.len() != width * height) {
        return Err(FormatError::invalid(
            path,
            "image planes do not match the channels and size",
        ));
    }
    write_exr_marked(path, width, height, channels, marked, |row0, rows, out| {
        for (c, v) in planes.iter().enumerate() {
            out[c * rows * width..(c + 1) * rows * width]
                .copy_from_slice(&v[row0 * width..(row0 + rows) * width]);
        }
        Ok(())
    })
}

/// Writes a scan-line EXR (ZIP, 16 lines per block) atomically, generating the
/// pixels block by block: `fill(row0, rows, values)` fills `values[(c * rows + r) *
/// width + x]` for channel `c` in the order of `channels`. Only one block of
/// values exists at a time, so huge files stream.
pub fn write_exr(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[ChannelSpec],
    fill: impl FnMut(usize, usize, &mut [f32]) -> Result<()>,
) -> Result<()> {
    write_exr_marked(path, width, height, channels, false, fill)
}

/// [`write_exr`] with the header's `clipLevel` attribute
/// ([`crate::io::markers::EXR_CLIP_LEVEL_ATTRIBUTE`]): values at or above
/// `clip_level` clipped at the sensor (docs/formats.md#clipped-samples).
pub fn write_exr_clipped(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[ChannelSpec],
    clip_level: f32,
    fill: impl FnMut(usize, usize, &mut [f32]) -> Result<()>,
) -> Result<()> {
    write_exr_with(
        path,
        width,
        height,
        channels,
        (false, Some(clip_level)),
        fill,
    )
}

pub(super) fn write_exr_marked(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[ChannelSpec],
    marked: bool,
    fill: impl FnMut(usize, usize, &mut [f32]) -> Result<()>,
) -> Result<()> {
    write_exr_with(path, width, height, channels, (marked, None), fill)
}

/// The writer; `(marked, clip_level)` are the header's attributes: our
/// output marker, and the level at which values clipped.
fn write_exr_with(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[ChannelSpec],
    (marked, clip_level): (bool, Option<f32>),
    mut fill: impl FnMut(usize, usize, &mut [f32]) -> Result<()>,
) -> Result<()> {
    if width == 0 || height == 0 || channels.is_empty() {
        return Err(FormatError::invalid(
            path,
            "refusing to write an empty image",
        ));
    }
    // OpenEXR stores channels sorted by name; remember where each of ours goes.
    let mut order: Vec<usize> = (0..channels.len()).collect();
    order.sort_by(|&a, &b| channels[a].name.cmp(&channels[b].name));
    if order
        .windows(2)
        .any(|w| channels[w[0]].name == channels[w[1]].name)
    {
        return Err(FormatError::invalid(path, "duplicate channel names"));
    }
    let mut list = smallvec::SmallVec::<[ChannelDescription; 5]>::new();
    for &i in &order {
        let name = Text::new_or_none(&channels[i].name).ok_or_else(|| {
            FormatError::invalid(
                path,
                format!("channel name {:?} is not valid text", channels[i].name),
            )
        })?;
        let t = match channels[i].kind {
            SampleKind::F16 => SampleType::F16,
            SampleKind::F32 => SampleType::F32,
            SampleKind::U32 => SampleType::U32,
        };
        list.push(ChannelDescription::new(name, t, false));
    }
    let mut header = Header::new(Text::from("svbrdf-inspector"), (width, height), list)
        .with_encoding(
            Compression::ZIP16,
            BlockDescription::ScanLines,
            LineOrder::Increasing,
        );
    if marked {
        header.own_attributes.other.insert(
            Text::from(crate::io::markers::EXR_MARKER_ATTRIBUTE),
            exr::meta::attribute::AttributeValue::Text(Text::from(crate::io::markers::MARKER)),
        );
    }
    if let Some(level) = clip_level {
        header.own_attributes.other.insert(
            Text::from(crate::io::markers::EXR_CLIP_LEVEL_ATTRIBUTE),
            exr::meta::attribute::AttributeValue::F32(level),
        );
    }
    let mut fill_error: Option<FormatError> = None;
    write_file_atomically(path, |file| {
        let out = BufWriter::new(file);
        let mut values: Vec<f32> = Vec::new();
        let result = exr::block::write(out, smallvec::smallvec![header], true, |meta, writer| {
            let blocks = meta.collect_ordered_blocks(|index: BlockIndex| {
                let (row0, rows) = (index.pixel_position.1, index.pixel_size.1);
                values.clear();
                values.resize(channels.len() * rows * width, 0.0);
                if fill_error.is_none()
                    && let Err(e) = fill(row0, rows, &mut values)
                {
                    fill_error = Some(e);
                }
                let header = &meta.headers[index.layer];
                UncompressedBlock::from_lines(&header.channels, index, |line| {
                    let c = order[line.location.channel];
                    let r = line.location.position.1 - row0;
                    let x0 = line.location.position.0;
                    let src = &values[(c * rows + r) * width + x0..][..line.location.sample_count];
                    // The line buffer was sized by the crate for exactly these samples.
                    let _ = match channels[c].kind {
                        SampleKind::F16 => line.write_samples(|i| f16::from_f32(src[i])),
                        SampleKind::F32 => line.write_samples(|i| src[i]),
                        SampleKind::U32 => line.write_samples(|i| src[i].max(0.0) as u32),
                    };
                })
            });
            writer
                .on_progress(|_| {})
                .compress_all_blocks_parallel(&meta, blocks)
        });
        if let Some(e) = fill_error.take() {
            return Err(e);
        }
        result.map_err(|e| match e {
            // A failed write is a write error ("No space left on device"), not a
            // damaged file.
            exr::error::Error::Io(io) => FormatError::io(path, "cannot write", io),
            other => exr_error(path, &other),
        })
    })
}
