//! Every file of OpenEXR's sample images (in `../shared/data/openexr-images`, made
//! by other software) goes through our one EXR loader: headers match what the
//! reference library reported in `exr_headers.txt`, pixels decode or give a typed
//! "unsupported" error, and every damaged file gives an error without a panic, a
//! hang or an allocation the file cannot justify.
//!
//! A counting allocator measures the peak allocation of each damaged-file read,
//! and of every mutant of the mutation test (`bounded/mutants.rs`: every format
//! we read, not only EXR).
#![allow(unsafe_code)] // The global allocator below must implement an unsafe trait.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use svbrdf_inspector::io::FormatError;
use svbrdf_inspector::io::exr_io;

#[path = "bounded/mutants.rs"]
mod mutants;

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// The mutant being loaded (1-based; 0 outside the mutation test), named when
/// an allocation is refused.
static CASE: AtomicUsize = AtomicUsize::new(0);

/// No single allocation of a test here may exceed this: a larger request is a
/// header's claim believed, and is refused (the process then aborts with the
/// mutant's number) instead of taking the machine's memory.
const REFUSED_ALLOCATION: usize = 1 << 30;

// SAFETY: forwards to the system allocator unchanged and only counts bytes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > REFUSED_ALLOCATION {
            report_refused(layout.size());
            return std::ptr::null_mut();
        }
        // SAFETY: same contract as the caller's.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Writes "refused allocation of N bytes (mutant K)" to stderr without
/// allocating.
fn report_refused(size: usize) {
    use std::io::Write;
    fn digits(mut v: usize, buf: &mut [u8; 24]) -> &[u8] {
        let mut i = buf.len();
        loop {
            i -= 1;
            buf[i] = b'0' + (v % 10) as u8;
            v /= 10;
            if v == 0 {
                return &buf[i..];
            }
        }
    }
    let mut a = [0u8; 24];
    let mut b = [0u8; 24];
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(b"refused allocation of ");
    let _ = err.write_all(digits(size, &mut a));
    let _ = err.write_all(b" bytes (mutant ");
    let _ = err.write_all(digits(CASE.load(Ordering::Relaxed), &mut b));
    let _ = err.write_all(b")\n");
}

#[global_allocator]
static ALLOC: Counting = Counting;

fn data_dir() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/openexr-images");
    if d.is_dir() {
        Some(d)
    } else {
        println!(
            "note: {} is absent; skipping the OpenEXR sample-image checks",
            d.display()
        );
        None
    }
}

struct Expected {
    path: String,
    parts: usize,
    channel_count: usize,
    channel_prefix: Vec<String>,
    truncated: bool,
    size: Option<(usize, usize)>,
}

fn parse_headers(text: &str) -> Vec<Expected> {
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let cols: Vec<&str> = line.split('\t').collect();
        let parts = cols[2].trim_start_matches("parts=").parse().unwrap();
        let ch = cols[5].trim_start_matches("ch=");
        let (count, names) = ch.split_once(':').unwrap();
        let truncated = names.ends_with("...");
        let channel_prefix: Vec<String> = names
            .trim_end_matches("...")
            .split(',')
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect();
        // "(array([x0, y0], dtype=int32), array([x1, y1], dtype=..." -> the four numbers.
        let nums: Vec<i64> = cols[6]
            .split("array([")
            .skip(1)
            .flat_map(|s| {
                s.split(']')
                    .next()
                    .unwrap_or("")
                    .split(',')
                    .map(|n| n.trim().parse::<i64>().ok())
                    .collect::<Vec<_>>()
            })
            .flatten()
            .collect();
        let size = (nums.len() == 4).then(|| {
            (
                (nums[2] - nums[0] + 1) as usize,
                (nums[3] - nums[1] + 1) as usize,
            )
        });
        out.push(Expected {
            path: cols[0].into(),
            parts,
            channel_count: count.parse().unwrap(),
            channel_prefix,
            truncated,
            size,
        });
    }
    out
}

#[test]
fn sample_images_match_the_reference_headers_and_decode() {
    let Some(dir) = data_dir() else { return };
    let expected = parse_headers(&std::fs::read_to_string(dir.join("exr_headers.txt")).unwrap());
    let mut checked = 0;
    for e in &expected {
        let path = dir.join(&e.path);
        if !path.exists() {
            continue; // The subset ships fewer files than the listing names.
        }
        let info = exr_io::read_info(&path).unwrap_or_else(|err| panic!("{err}"));
        assert_eq!(info.parts.len(), e.parts, "{}", e.path);
        let p0 = &info.parts[0];
        assert_eq!(p0.channels.len(), e.channel_count, "{}", e.path);
        let names: Vec<&str> = p0.channels.iter().map(|c| c.name.as_str()).collect();
        let prefix_len = if e.truncated {
            e.channel_prefix.len().saturating_sub(1)
        } else {
            e.channel_prefix.len()
        };
        for (k, want) in e.channel_prefix.iter().take(prefix_len).enumerate() {
            assert_eq!(names[k], want, "{}", e.path);
        }
        if let Some(size) = e.size {
            assert_eq!((p0.width, p0.height), size, "{}", e.path);
        }
        for part in 0..info.parts.len() {
            let mut lines = 0usize;
            let r = exr_io::read_part(&path, part, |p, line| {
                assert!(line.row < p.height && line.col + line.samples.len() <= p.width);
                lines += line.samples.len();
                Ok(())
            });
            let pi = &info.parts[part];
            let unsupported = pi.deep || pi.channels.iter().any(|c| c.sampling != (1, 1));
            match r {
                Ok(_) => {
                    assert!(!unsupported, "{} part {part} should be refused", e.path);
                    assert_eq!(
                        lines,
                        pi.width * pi.height * pi.channels.len(),
                        "{} part {part}: every sample once",
                        e.path
                    );
                }
                Err(FormatError::Unsupported { .. }) if unsupported => {}
                Err(err) => panic!("{} part {part}: {err}", e.path),
            }
        }
        checked += 1;
    }
    println!("checked {checked} sample images against exr_headers.txt");
    assert!(checked >= 25, "only {checked} files checked");
}

#[test]
fn damaged_files_give_errors_without_panic_hang_or_huge_allocation() {
    let Some(dir) = data_dir() else { return };
    let damaged = dir.join("Damaged");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&damaged)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_none_or(|x| x != "rst"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 5);
    for path in files {
        let len = std::fs::metadata(&path).unwrap().len() as usize;
        let start = std::time::Instant::now();
        let base = CURRENT.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let info = exr_io::read_info(&path);
        let read = info.as_ref().ok().map(|i| {
            (0..i.parts.len())
                .map(|part| exr_io::read_part(&path, part, |_, _| Ok(())))
                .collect::<Vec<_>>()
        });
        let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
        let failed = info.is_err() || read.as_ref().is_some_and(|r| r.iter().any(Result::is_err));
        let err_text = match (&info, &read) {
            (Err(e), _) => e.to_string(),
            (_, Some(r)) => r
                .iter()
                .find_map(|x| x.as_ref().err().map(ToString::to_string))
                .unwrap_or_default(),
            _ => String::new(),
        };
        println!(
            "{}: {len} bytes, peak allocation {peak} bytes, {:?}: {err_text}",
            path.display(),
            start.elapsed()
        );
        assert!(failed, "{} decoded without error", path.display());
        assert!(
            err_text.contains(&*path.file_name().unwrap().to_string_lossy()),
            "error must name the file: {err_text}"
        );
        // Read buffers and headers only: a small multiple of the file, whatever
        // sizes the damaged header claims.
        assert!(
            peak < 1024 * 1024 + 16 * len,
            "{}: {peak} bytes allocated",
            path.display()
        );
        assert!(
            start.elapsed().as_secs() < 20,
            "{} took too long",
            path.display()
        );
    }
}
