use std::path::PathBuf;

/// Errors of the shared data layer. Every variant names the file or value at fault.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a valid 16-bit grayscale PNG depth image: {reason}")]
    BadPng { path: PathBuf, reason: String },
    #[error("{path}, line {line}: invalid label record: {reason}")]
    BadLabel {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{path}: {reason}")]
    BadDataset { path: PathBuf, reason: String },
    #[error("invalid camera `{0}`: {1}")]
    BadCamera(String, String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
