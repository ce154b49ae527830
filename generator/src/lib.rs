//! The synthetic depth-data generator: head meshes rendered at sampled poses through a
//! Kinect-style sensor model into labelled datasets.
pub mod default_head;
pub mod ict;
pub mod mesh;
pub mod raster;
pub mod sample;
