//! What each binary does once its command line is read: `src/bin/*.rs` parse the arguments into
//! these modules' structs and call their `run`, so the flows (which files are read and written,
//! in which order, what is printed) are library code beside what they use.
//!
//! - [`eval`]: evaluate a network on dataset folders or a real dataset's protocol;
//! - [`predict`]: the pose of one depth frame, or the engines timed (`--bench`);
//! - [`train`]: one run, or pre-training and fine-tuning on Biwi.
//!
//! Nothing else in the crate imports these.

pub mod eval;
pub mod predict;
pub mod train;
