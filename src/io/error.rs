//! The one error type of the file-format layer. Every variant names the file and
//! says what was expected, so the UI and the CLI can show it as it is.

use std::path::PathBuf;

/// A failure to read or write one of our formats.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// The operating system refused a read or write.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What we were doing ("cannot open", "cannot write", ...).
        action: &'static str,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a well-formed OpenEXR file (truncated, damaged).
    #[error("{path}: not a readable OpenEXR file: {reason}")]
    Exr {
        /// The file.
        path: PathBuf,
        /// What the decoder found.
        reason: String,
    },
    /// The file is valid but holds something this program does not read.
    #[error("{path}: unsupported content: {what}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What was found.
        what: String,
    },
    /// The file claims more data than its size can hold.
    #[error("{path}: implausible header: {what}")]
    Implausible {
        /// The file.
        path: PathBuf,
        /// What was claimed.
        what: String,
    },
    /// A channel the layout needs is not there.
    #[error("{path}: missing channel {channel:?} (expected {expected})")]
    MissingChannel {
        /// The file.
        path: PathBuf,
        /// The channel looked for.
        channel: String,
        /// What the layout expects.
        expected: String,
    },
    /// A channel name that does not follow the scanner layout.
    #[error("{path}: channel name {name:?} does not parse: expected {expected}")]
    BadChannelName {
        /// The file.
        path: PathBuf,
        /// The name found.
        name: String,
        /// The expected form.
        expected: &'static str,
    },
    /// Two things that must have the same size do not.
    #[error(
        "{path}: {what} is {found_width} x {found_height}, expected {expected_width} x {expected_height}"
    )]
    SizeMismatch {
        /// The file.
        path: PathBuf,
        /// Which image or map.
        what: String,
        /// Found width.
        found_width: usize,
        /// Found height.
        found_height: usize,
        /// Expected width.
        expected_width: usize,
        /// Expected height.
        expected_height: usize,
    },
    /// A map holds NaN, infinity or a value out of its range.
    #[error("{path}: {problem}")]
    BadMap {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        problem: crate::model::maps::MapProblem,
    },
    /// A version or model variant this program does not know.
    #[error("{path}: unknown {what} {found:?} (this program reads {supported})")]
    UnknownVersion {
        /// The file.
        path: PathBuf,
        /// What kind of version ("format version", "model").
        what: &'static str,
        /// What was found.
        found: String,
        /// What is supported.
        supported: String,
    },
    /// The calibration lacks a light or camera that an image names.
    #[error("{path}: calibration has no position for {name} (named by image {image:?})")]
    MissingGeometry {
        /// The calibration file.
        path: PathBuf,
        /// The missing LED, camera or rotation.
        name: String,
        /// The image that names it.
        image: String,
    },
    /// Writing here would overwrite a user's measurement files.
    #[error(
        "{path}: refusing to write: the folder holds measurement files ({found}); outputs never overwrite inputs"
    )]
    WouldOverwriteInput {
        /// The output folder.
        path: PathBuf,
        /// A measurement file found there.
        found: String,
    },
    /// The output rules (docs/outputs.md) refuse this output path.
    #[error("{path}: refusing to write: {reason}")]
    OutputRefused {
        /// The output path as given.
        path: PathBuf,
        /// What is there and why it is refused.
        reason: String,
    },
    /// Another process holds the output's lock.
    #[error("{path}: output in use by {}", if *pid == 0 { "another process (it is just starting)".to_string() } else { format!("process {pid}") })]
    OutputInUse {
        /// The output path.
        path: PathBuf,
        /// The lock holder's process id (0 if unknown).
        pid: u32,
    },
    /// The user cancelled the operation.
    #[error("{path}: cancelled")]
    Cancelled {
        /// The file or folder being processed.
        path: PathBuf,
    },
    /// Any other violation of a format, in words.
    #[error("{path}: {what}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and what was expected.
        what: String,
    },
}

impl FormatError {
    /// Shorthand for [`FormatError::Invalid`].
    pub fn invalid(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.into(),
            what: what.into(),
        }
    }

    /// Shorthand for [`FormatError::Io`].
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            action,
            source,
        }
    }
}

/// Results of the format layer.
pub type Result<T, E = FormatError> = std::result::Result<T, E>;
