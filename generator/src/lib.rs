//! The synthetic depth-data generator: head meshes rendered at sampled poses through a
//! Kinect-style sensor model into labelled datasets.
pub mod background;
pub mod bench;
pub mod config;
pub mod default_head;
pub mod frame;
#[cfg(feature = "wgpu")]
pub mod gpu;
pub mod head;
pub mod head_fit;
pub mod ict;
pub mod ict_compact;
pub mod layout;
pub mod mesh;
pub mod raster;
pub mod report;
pub mod sample;
pub mod scene;
pub mod sensor;
pub mod writer;
