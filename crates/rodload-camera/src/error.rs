//! The crate's one error type: every refusal names the offending key or value and the fix.

use std::path::PathBuf;

/// A camera file, a segmentation setting or an extraction that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file is not valid TOML / JSON / OpenCV YAML, or has an unknown or missing key.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A value that cannot be right.
    #[error("invalid `{key}` = {value}: {reason}")]
    Invalid {
        /// The key, e.g. `camera.rotation`.
        key: String,
        /// The value as given.
        value: String,
        /// Why, and what to do.
        reason: String,
    },
    /// The image cannot be decoded, or does not fit its camera.
    #[error("image {path}: {reason}")]
    Image {
        /// The image file (empty for an image in memory).
        path: PathBuf,
        /// Why, and what to do.
        reason: String,
    },
    /// The extraction found no usable rod; the message names the fix.
    #[error("extraction failed: {0}")]
    Extract(String),
}
