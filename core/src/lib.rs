//! Shared definitions used by the generator, the trainer and the real-data loaders.
//!
//! Each concept is defined exactly once here so the generator's labels, the trainer's crop and
//! the evaluation's metrics cannot drift apart:
//! - [`camera`]: pinhole intrinsics and the camera presets (Kinect v1 as in Biwi, ICT-3DHP, ...);
//! - [`pose`]: the head frame, the project's Euler convention and conversions to the others;
//! - [`depth`]: a depth image in millimetres and its 16-bit PNG encoding;
//! - [`label`]: one labelled frame of a dataset;
//! - [`dataset`]: reading a generated dataset folder.

pub mod camera;
pub mod dataset;
pub mod depth;
pub mod error;
pub mod files;
pub mod kinect;
pub mod label;
pub mod pose;

pub use camera::{CameraPreset, Intrinsics};
pub use dataset::Dataset;
pub use depth::DepthImage;
pub use error::{Error, Result};
pub use label::{Anchor, FrameLabel};
pub use pose::{Convention, EulerDeg, FrameMap, HeadPose, biwi_head_frame};
