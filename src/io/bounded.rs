//! The one reader of side files (text lists, JSON records, small binary files):
//! it refuses what is not a regular file (a FIFO would block, a device such as
//! `/dev/zero` never ends) and anything longer than a documented limit, before
//! reading more than the limit. Links are followed (a side file may be a link
//! to the user's own file), but the file they reach is what is checked.

use super::error::{FormatError, Result};
use std::io::Read;
use std::path::Path;

/// The most bytes a text side file of a capture or material may hold
/// (`filenames.txt`, `light_directions.txt`, `light_intensities.txt`,
/// `matXXXX.txt`): 16 MiB, about 300,000 lines of three numbers.
pub const TEXT_LIMIT: u64 = 16 << 20;

/// The most bytes a JSON record of ours may hold (`simulate.json`, a report
/// part, `triage.json`): 64 MiB.
pub const JSON_LIMIT: u64 = 64 << 20;

/// The most bytes a calibration `.mat` or a normal map may hold: 1 GiB.
pub const BINARY_LIMIT: u64 = 1 << 30;

/// Reads at most `limit` bytes of the regular file at `path`; longer files and
/// anything that is not a regular file are typed errors naming the file.
pub fn read_bytes(path: &Path, limit: u64) -> Result<Vec<u8>> {
    crate::io::ui_thread::disk("read", path);
    let meta = std::fs::metadata(path).map_err(|e| FormatError::io(path, "cannot read", e))?;
    if !meta.is_file() {
        return Err(FormatError::invalid(
            path,
            "not a regular file (a FIFO, device or folder); refused",
        ));
    }
    if meta.len() > limit {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "{} bytes, more than the {limit} bytes a file of this kind may hold",
                meta.len()
            ),
        });
    }
    let file = std::fs::File::open(path).map_err(|e| FormatError::io(path, "cannot open", e))?;
    let mut buf = Vec::with_capacity(meta.len() as usize);
    // The length may change while reading (a file still being written): never
    // past the limit.
    file.take(limit + 1)
        .read_to_end(&mut buf)
        .map_err(|e| FormatError::io(path, "cannot read", e))?;
    if buf.len() as u64 > limit {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!("grew past the {limit} bytes a file of this kind may hold while read"),
        });
    }
    Ok(buf)
}

/// [`read_bytes`] as UTF-8 text.
pub fn read_text(path: &Path, limit: u64) -> Result<String> {
    String::from_utf8(read_bytes(path, limit)?)
        .map_err(|_| FormatError::invalid(path, "not UTF-8 text"))
}

/// Refuses a path that exists but is not a regular file (before an image
/// decoder opens it and blocks on a FIFO).
pub fn check_regular(path: &Path) -> Result<()> {
    crate::io::ui_thread::disk("look at", path);
    let meta = std::fs::metadata(path).map_err(|e| FormatError::io(path, "cannot open", e))?;
    if meta.is_file() {
        Ok(())
    } else {
        Err(FormatError::invalid(
            path,
            "not a regular file (a FIFO, device or folder); refused",
        ))
    }
}

/// The memory this machine has free for new allocations (Linux's
/// `MemAvailable`), or `None` where it cannot be told.
#[must_use]
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuses to hold `bytes` for `what` of `path` where they exceed 90 % of the
/// memory available (a hostile file that decodes to more than the machine
/// has, or a real one too big for it), with an error that says both numbers,
/// before anything is allocated: the system would otherwise kill the process
/// part way. Where the available memory cannot be told, nothing is refused.
pub fn check_memory(path: &Path, what: &str, bytes: u64) -> Result<()> {
    check_memory_against(path, what, bytes, available_memory())
}

/// [`check_memory`] against `available` bytes.
pub fn check_memory_against(
    path: &Path,
    what: &str,
    bytes: u64,
    available: Option<u64>,
) -> Result<()> {
    match available {
        Some(free) if bytes > free / 10 * 9 => Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "{what} would take {:.2} GB in memory, more than the {:.2} GB this machine has available",
                bytes as f64 / 1e9,
                free as f64 / 1e9
            ),
        }),
        _ => Ok(()),
    }
}

/// The most a file may expand when decoded, where it decodes to more than
/// [`INFLATION_FLOOR`]: 64 times. Real measurements are noisy and compress
/// poorly (16-bit photographs about 1.5-3 : 1, half-float EXR and float AxF
/// maps 1.2-4 : 1); only a crafted file (a flat image, all zeros) comes near
/// deflate's 1032 : 1.
pub const MAX_INFLATION: u64 = 64;

/// Below this many decoded bytes (256 MiB) no file is refused for its
/// compression ratio: small or smooth files may compress well and cannot
/// hurt.
pub const INFLATION_FLOOR: u64 = 256 << 20;

/// Refuses `what` of `path` that would decode to `decoded` bytes from
/// `on_disk` bytes of files where that is a decompression bomb: more than
/// [`INFLATION_FLOOR`] and more than [`MAX_INFLATION`] times the files' size.
/// Checked from the headers, before anything is decoded or allocated.
pub fn check_inflation(path: &Path, what: &str, decoded: u64, on_disk: u64) -> Result<()> {
    if decoded > INFLATION_FLOOR && decoded > on_disk.saturating_mul(MAX_INFLATION) {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "{what} would decode to {:.2} GB from {:.2} MB of files ({:.0} : 1); measurements do not compress more than {MAX_INFLATION} : 1, so this is refused as a decompression bomb",
                decoded as f64 / 1e9,
                on_disk as f64 / 1e6,
                decoded as f64 / on_disk.max(1) as f64
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_that_inflate_past_the_rule_are_refused_before_decoding() {
        let p = Path::new("cap");
        // 96 flat 4000^2 RGB PNGs of 94 KB each: 9.2 GB from 9 MB.
        let e = check_inflation(p, "96 images", 96 * 4000 * 4000 * 6, 96 * 94_000).unwrap_err();
        assert!(e.to_string().contains("decompression bomb"), "{e}");
        assert!(e.to_string().contains("9.22 GB"), "{e}");
        // The same capture as real 16-bit photographs (about 2.5 : 1): kept.
        assert!(check_inflation(p, "96 images", 96 * 4000 * 4000 * 6, 96 * 38_000_000).is_ok());
        // Small decodes are never refused, however well they compress.
        assert!(check_inflation(p, "a mask", INFLATION_FLOOR, 1).is_ok());
        assert!(check_inflation(p, "a map", INFLATION_FLOOR + 1, 1).is_err());
        // Exactly at the ratio: kept; one byte past: refused.
        let on_disk = INFLATION_FLOOR;
        assert!(check_inflation(p, "x", on_disk * MAX_INFLATION, on_disk).is_ok());
        assert!(check_inflation(p, "x", on_disk * MAX_INFLATION + 1, on_disk).is_err());
    }

    #[test]
    fn what_would_not_fit_in_memory_is_refused_before_it_is_held() {
        let p = Path::new("cap");
        let gb = 1_000_000_000u64;
        // 96 RGB images of 4000^2 in half floats: 9.2 GB.
        let need = 96 * 4000 * 4000 * 6;
        let e = check_memory_against(p, "96 images", need, Some(8 * gb)).unwrap_err();
        assert!(
            e.to_string().contains("9.22 GB") && e.to_string().contains("8.00 GB"),
            "{e}"
        );
        assert!(check_memory_against(p, "96 images", need, Some(24 * gb)).is_ok());
        // Unknown: nothing refused.
        assert!(check_memory_against(p, "96 images", u64::MAX, None).is_ok());
        assert!(available_memory().is_none_or(|m| m > 0));
    }

    #[test]
    fn devices_fifos_folders_and_long_files_are_refused() {
        let e = read_bytes(Path::new("/dev/zero"), 1024)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/dev/zero") && e.contains("not a regular file"),
            "{e}"
        );
        let e = read_bytes(Path::new("/"), 1024).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        let dir = std::env::temp_dir().join(format!("bounded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let long = dir.join("long.txt");
        std::fs::write(&long, vec![b'x'; 2000]).unwrap();
        let e = read_text(&long, 1000).unwrap_err().to_string();
        assert!(e.contains("2000 bytes") && e.contains("1000"), "{e}");
        assert_eq!(read_text(&long, 2000).unwrap().len(), 2000);
        let fifo = dir.join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            let e = read_bytes(&fifo, 1000).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{e}");
            assert!(check_regular(&fifo).is_err());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
