//! The one public error type of lfw.
//!
//! Variants say what a user can act on. Stream errors carry the byte offset
//! where the problem was found, so a corrupt file can be located.

use std::path::PathBuf;

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in lfw.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An operating-system I/O error, with the path it concerns when known.
    #[error("{}: {source}", path.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "i/o".into()))]
    Io {
        /// The file or folder, when known.
        path: Option<PathBuf>,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The input ended before a complete structure could be read.
    #[error("truncated input: needed {needed} bytes at offset {offset}, have {available}")]
    Truncated {
        /// Byte offset where the structure starts.
        offset: u64,
        /// Bytes the structure needs.
        needed: u64,
        /// Bytes that were available.
        available: u64,
    },
    /// The bytes do not follow the format (`.lfw`, `.npy`, PNG, ...).
    #[error("bad format at byte {offset}: {what}")]
    Format {
        /// Byte offset of the problem (0 when not meaningful).
        offset: u64,
        /// What was wrong.
        what: String,
    },
    /// A checksum did not match: the data in this chunk is damaged.
    #[error("checksum mismatch in chunk {chunk} at byte {offset}")]
    Checksum {
        /// Index of the damaged chunk.
        chunk: u64,
        /// Byte offset of the damaged chunk.
        offset: u64,
    },
    /// A size or count exceeds the configured [`Limits`](crate::stream) before anything was allocated.
    #[error("limit exceeded: {what} is {}, limit {limit}", shown(*.value))]
    Limit {
        /// Which quantity.
        what: &'static str,
        /// The value found.
        value: u64,
        /// The limit in force.
        limit: u64,
    },
    /// A parameter given by the caller is invalid (zero-sized axis, NaN, singular optics...).
    #[error("invalid parameter: {0}")]
    Param(String),
    /// A file in a view folder is missing, or does not match the others.
    #[error("{}: {what}", path.display())]
    View {
        /// The offending file.
        path: PathBuf,
        /// What was wrong with it.
        what: String,
    },
    /// An output file exists and `--force` was not given.
    #[error("{} exists (use --force to overwrite)", .0.display())]
    Exists(PathBuf),
}

/// A count for a message: `u64::MAX` stands for one that overflowed.
fn shown(v: u64) -> String {
    if v == u64::MAX {
        "more than 2^64 - 1 (overflow)".into()
    } else {
        v.to_string()
    }
}

impl Error {
    /// Shorthand for [`Error::Param`].
    pub fn param(msg: impl Into<String>) -> Self {
        Error::Param(msg.into())
    }

    /// Shorthand for [`Error::Format`].
    pub fn format(offset: u64, what: impl Into<String>) -> Self {
        Error::Format {
            offset,
            what: what.into(),
        }
    }

    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: Some(path.into()),
            source,
        }
    }
}

impl From<std::io::Error> for Error {
    fn from(source: std::io::Error) -> Self {
        Error::Io { path: None, source }
    }
}
