//! The Siamese head-pose CNN of Venturelli, Borghi, Vezzani and Cucchiara (VISAPP 2017) on depth
//! images, in burn 0.22.1 (pure-Rust `flex` CPU backend by default).
//!
//! - [`preprocess`]: the one crop function shared by every dataset (R = 300 mm box, depth window,
//!   64x64, normalisation; holes become "far");
//! - [`model`]: the network and its `#[derive(Config)]` configuration;
//! - [`data`]: dataset folders to cached crops, the split by identity, augmentation, the
//!   Siamese pair sampler;
//! - [`train`]: the training loop, checkpoints, resume, log and curves;
//! - [`protocol`]: the Biwi and ICT-3DHP evaluation protocols and the paper's Tables 1 and 2;
//! - [`infer`]: the fast CPU inference engine (direct convolutions, AVX-512 at run time);
//! - [`fasttrain`]: the CPU training engine on the same layout (hand-written backward, SGD);
//! - [`combine`]: the mean or the median of the crops' and networks' answers;
//! - [`eval`]: metrics (MAE +- std, geodesic error, shares under 5/10/15 degrees), plots, Table 1;
//! - [`synth`]: a tiny analytic dataset writer for tests;
//! - [`backend`]: `flex`, or `wgpu` / `tch` behind Cargo features;
//! - [`args`]: command-line values shared by the binaries.
//!
//! Output scale: the network predicts (pitch, yaw, roll) / 90 degrees, project Euler
//! convention (`headpose_core::Convention::PROJECT`).

pub mod args;
pub mod backend;
pub mod combine;
pub mod data;
pub mod eval;
pub mod fasttrain;
pub mod infer;
pub mod model;
pub mod plot;
pub mod preprocess;
pub mod protocol;
pub mod synth;
pub mod train;

pub use backend::BackendKind;
pub use model::{HeadPoseNet, HeadPoseNetConfig};
pub use train::TrainConfig;
