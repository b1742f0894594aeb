//! The window's rule that its UI thread never waits on the disk, made
//! checkable: the window marks each frame with [`frame`], and every entry
//! point of this module that touches the file system (side files, EXR and
//! image decoders, fit folders and their listing, output preparation,
//! recovery, atomic writes, input stamps) calls [`disk`]. A call inside a
//! frame is counted per thread and remembered, so a test can drive the window
//! through its work and assert that none happened (tests/suite/ui_app.rs),
//! and the frame log names the first one.

use std::cell::{Cell, RefCell};
use std::path::Path;

thread_local! {
    static IN_FRAME: Cell<bool> = const { Cell::new(false) };
    static CALLS: Cell<usize> = const { Cell::new(0) };
    static FIRST: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// A frame of the window on this thread; ends when dropped.
pub struct Frame {
    was: bool,
}

/// Marks this thread as drawing a frame until the returned guard is dropped.
#[must_use]
pub fn frame() -> Frame {
    Frame {
        was: IN_FRAME.with(|f| f.replace(true)),
    }
}

impl Drop for Frame {
    fn drop(&mut self) {
        IN_FRAME.with(|f| f.set(self.was));
    }
}

/// Notes a file-system call `what` on `path`: counted when this thread is
/// drawing a frame.
pub fn disk(what: &str, path: &Path) {
    if IN_FRAME.with(Cell::get) {
        CALLS.with(|c| c.set(c.get() + 1));
        FIRST.with(|f| {
            f.borrow_mut().get_or_insert_with(|| {
                // Where it was called from (this crate's frames only).
                let trace = std::backtrace::Backtrace::force_capture().to_string();
                let ours: Vec<&str> = trace
                    .lines()
                    .map(str::trim)
                    .filter(|l| l.starts_with("at ./src/") && !l.contains("ui_thread"))
                    .take(6)
                    .collect();
                format!("{what} {} (from {})", path.display(), ours.join(" < "))
            });
        });
    }
}

/// How many file-system calls this thread made inside frames, and the first.
#[must_use]
pub fn calls_in_frames() -> (usize, Option<String>) {
    (CALLS.with(Cell::get), FIRST.with(|f| f.borrow().clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calls_inside_a_frame_are_counted_and_outside_are_not() {
        let p = Path::new("x");
        disk("read", p);
        assert_eq!(calls_in_frames().0, 0);
        {
            let _f = frame();
            disk("list", Path::new("fits"));
            {
                let _nested = frame();
            }
            // Still in the outer frame after a nested one ends.
            disk("read", p);
        }
        disk("read", p);
        let (n, first) = calls_in_frames();
        assert_eq!(n, 2);
        assert!(first.is_some_and(|f| f.starts_with("list fits")));
        // Another thread has its own count.
        std::thread::spawn(|| assert_eq!(calls_in_frames().0, 0))
            .join()
            .unwrap();
    }
}
