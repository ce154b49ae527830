//! Readers and writers for the real head-pose datasets the project validates on.
//!
//! - [`biwi`]: the Biwi Kinect Head Pose file formats (`frame_*_depth.bin`, `depth.cal`,
//!   `frame_*_pose.txt`, `frame_*_pose.bin`), byte-compatible writers for them, and the
//!   dataset layout (`hpdb/NN/`, `faces_0/NN/`, a single folder of frames).
//!
//! Every parser is strict (a clear [`Error`] naming the file, never a panic, whatever the
//! bytes) and every writer produces what its parser reads back. Formats and test vectors are in
//! `shared/reference/datasets.md` §1 and §4.

pub mod biwi;
pub mod error;
mod numfmt;

pub use error::{DepthBinError, Error, Result};
