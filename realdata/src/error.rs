use std::path::PathBuf;

/// Errors of the real-data readers. Every variant names the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A Biwi `frame_*_depth.bin` that does not decode.
    #[error("{path}: not a valid Biwi depth.bin: {kind}")]
    DepthBin { path: PathBuf, kind: DepthBinError },
    /// A Biwi `depth.cal` / `rgb.cal` that does not parse.
    #[error("{path}: not a valid Biwi calibration file: {reason}")]
    Cal { path: PathBuf, reason: String },
    /// A Biwi `frame_*_pose.txt` that does not parse or whose matrix is not a rotation.
    #[error("{path}: not a valid Biwi pose.txt: {reason}")]
    PoseTxt { path: PathBuf, reason: String },
    /// A Biwi `frame_*_pose.bin` that is not 6 finite little-endian float32.
    #[error("{path}: not a valid Biwi pose.bin: {reason}")]
    PoseBin { path: PathBuf, reason: String },
    /// An ICT-3DHP `polhemusNorm.csv` line that does not parse.
    #[error("{path}, line {line}: not a valid polhemusNorm.csv record: {reason}")]
    Polhemus {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    /// A depth PNG that cannot be read as millimetres.
    #[error("{path}: not a usable depth PNG: {reason}")]
    Png { path: PathBuf, reason: String },
    /// A dataset folder whose layout is not recognised or is inconsistent.
    #[error("{path}: {reason}")]
    Layout { path: PathBuf, reason: String },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// The file (or folder) the error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            Error::Io { path, .. }
            | Error::DepthBin { path, .. }
            | Error::Cal { path, .. }
            | Error::PoseTxt { path, .. }
            | Error::PoseBin { path, .. }
            | Error::Polhemus { path, .. }
            | Error::Png { path, .. }
            | Error::Layout { path, .. } => path,
        }
    }
}

/// Why a `depth.bin` does not decode. Offsets are byte offsets into the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DepthBinError {
    #[error("the file is {len} bytes, shorter than the 8-byte header (int32 width, int32 height)")]
    ShortHeader { len: usize },
    #[error("implausible image size {width}x{height} (each side must be 1..={max})")]
    BadSize { width: i32, height: i32, max: i32 },
    #[error(
        "truncated: run {run} needs {need} bytes at offset {offset} for {what}, but the file ends at {len}"
    )]
    Truncated {
        run: usize,
        offset: usize,
        need: usize,
        len: usize,
        what: &'static str,
    },
    #[error(
        "run {run} at offset {offset} has a negative count (n_empty {n_empty}, n_full {n_full})"
    )]
    NegativeCount {
        run: usize,
        offset: usize,
        n_empty: i32,
        n_full: i32,
    },
    #[error(
        "run {run} at offset {offset} (n_empty {n_empty}, n_full {n_full}) starting at pixel {pixel} overflows the {total}-pixel image"
    )]
    RunOverflow {
        run: usize,
        offset: usize,
        pixel: u64,
        n_empty: i32,
        n_full: i32,
        total: u64,
    },
    #[error("negative depth {value} at pixel {pixel} (offset {offset})")]
    NegativeDepth {
        pixel: u64,
        offset: usize,
        value: i16,
    },
    #[error("{extra} trailing bytes after the last run (the image is complete at offset {offset})")]
    TrailingBytes { offset: usize, extra: usize },
}
