//! The Siamese head-pose CNN of Venturelli, Borghi, Vezzani and Cucchiara (VISAPP 2017) on depth
//! images, in burn 0.22.1 (pure-Rust `flex` CPU backend by default).
//!
//! - [`preprocess`]: the one crop function shared by every dataset (R = 300 mm box, depth window,
//!   64x64, normalisation; holes become "far");
//! - [`model`]: the network and its `#[derive(Config)]` configuration;
//! - [`data`]: dataset folders to cached crops, the split by identity, augmentation, the
//!   Siamese pair sampler;
//! - [`metrics`]: MAE +- std, geodesic error, shares under 5/10/15 degrees, per-person and
//!   yaw-band splits, the error about the head's own axes;
//! - [`engine`]: the fast CPU engine: inference (direct convolutions, AVX-512 / AVX2 at run
//!   time), training (hand-written backward), SGD and Adam steps;
//! - [`frames`]: a network's answers for a crop store's frames on either engine, the mirror map;
//! - [`run`]: the run folder (file names, `run.json`), loading a run or the built-in network;
//! - [`train`]: the training loop, checkpoints, resume, log and curves;
//! - [`eval`]: evaluating a network on a crop store, the report, plots, Table 1;
//! - [`protocol`]: the Biwi and ICT-3DHP evaluation protocols and the paper's Tables 1 and 2;
//! - [`combine`]: the mean or the median of the crops' and networks' answers;
//! - [`cli`]: what `train`, `eval` and `predict` do once their command lines are read;
//! - [`synth`]: a tiny analytic dataset writer for tests;
//! - [`backend`]: `flex`, or `wgpu` / `tch` behind Cargo features;
//! - [`args`]: command-line values shared by the binaries;
//! - [`infer`], [`fasttrain`]: the engine's first paths, kept as re-exports.
//!
//! No two modules import each other, directly or through others: each imports only modules
//! below it in trainer/README.md's module graph (docs/design.md, "Trainer modules").
//!
//! Output scale: the network predicts (pitch, yaw, roll) / 90 degrees, project Euler
//! convention (`headpose_core::Convention::PROJECT`).

pub mod args;
pub mod backend;
pub mod cli;
pub mod combine;
pub mod data;
pub mod engine;
pub mod eval;
pub mod fasttrain;
pub mod frames;
pub mod infer;
pub mod metrics;
pub mod model;
pub mod plot;
pub mod preprocess;
pub mod protocol;
pub mod run;
pub mod synth;
pub mod train;

pub use backend::BackendKind;
pub use model::{HeadPoseNet, HeadPoseNetConfig};
pub use train::TrainConfig;
