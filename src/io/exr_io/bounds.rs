//! Reading within bounds: a header is parsed alone and its claims (data
//! window, channels, sample sizes) checked against the file's size and the
//! compression's largest expansion before the decoder allocates anything.

#[allow(clippy::wildcard_imports)]
use super::*;

/// The largest ratio of decoded pixel bytes to file bytes a compression method
/// can reach: deflate (ZIP, ZIPS, and inside PXR24 and DWA) cannot exceed 1032:1,
/// PIZ's Huffman runs stay below that, RLE writes at most 128 samples per two
/// bytes, B44 at least 3 bytes per 32, uncompressed data 1:1. A header that
/// claims more than its file can decode to is damaged, and is refused before
/// anything is allocated from it.
pub(super) fn max_expansion(compression: &str) -> u64 {
    match compression {
        "Uncompressed" => 1,
        "RLE" => 64,
        "B44" | "B44A" => 11,
        // PXR24 deflates 24-bit floats: a 32-bit sample is 4/3 of its bytes.
        "PXR24" => 1400,
        _ => 1100,
    }
}

/// Header bytes and per-chunk overhead are not pixels; allow a little slack.
pub(super) const PLAUSIBLE_SLACK: u64 = 1 << 16;

/// The most pixel bytes a file of `file_len` bytes can decode to with `part`'s
/// compression.
pub(super) fn possible_bytes(part: &PartInfo, file_len: u64) -> u64 {
    file_len
        .saturating_mul(max_expansion(&part.compression))
        .saturating_add(PLAUSIBLE_SLACK)
}

pub(super) fn check_plausible(path: &Path, file_len: u64, parts: &[PartInfo]) -> Result<()> {
    let chunks: u64 = parts.iter().map(|p| p.chunk_count as u64).sum();
    if chunks.saturating_mul(8) > file_len {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!("{chunks} chunks claimed, but the file has only {file_len} bytes"),
        });
    }
    for p in parts.iter().filter(|p| !p.deep) {
        let possible = possible_bytes(p, file_len);
        if p.decoded_bytes() > possible {
            return Err(FormatError::Implausible {
                path: path.into(),
                what: format!(
                    "{} x {} pixels x {} channels claim {} decoded bytes, but a {file_len}-byte file with {} compression can hold at most {possible}",
                    p.width,
                    p.height,
                    p.channels.len(),
                    p.decoded_bytes(),
                    p.compression
                ),
            });
        }
    }
    Ok(())
}

pub(super) fn read_headers_unvalidated(path: &Path) -> Result<exr::meta::Headers> {
    let (reader, _) = open(path)?;
    catch_unwind(AssertUnwindSafe(
        || -> exr::error::Result<exr::meta::Headers> {
            let mut read = exr::io::PeekRead::new(reader);
            exr::meta::magic_number::validate_exr(&mut read)?;
            let requirements = exr::meta::Requirements::read(&mut read)?;
            requirements.validate()?;
            Header::read_all(&mut read, &requirements, false)
        },
    ))
    .map_err(|p| panic_error(path, p.as_ref()))?
    .map_err(|e| exr_error(path, &e))
}

/// Reads the headers alone and checks their claims against the file's size,
/// before the decoder reads offset tables or anything else sized by them.
pub(super) fn precheck(path: &Path) -> Result<()> {
    let file_len = std::fs::metadata(path)
        .map_err(|e| FormatError::io(path, "cannot stat", e))?
        .len();
    let headers = read_headers_unvalidated(path)?;
    let parts: Vec<PartInfo> = headers.iter().map(part_info).collect();
    check_plausible(path, file_len, &parts)
}
