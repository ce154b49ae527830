//! Sensor realism of depth frames: the statistics of `kinect.md` Part 3 ([`stats`]), a
//! real-versus-synthetic comparison ([`report`]) and false-colour montages ([`montage`]).
//!
//! Typical use (the `gen stats` command):
//! ```no_run
//! # use headpose_realism::{frame_stats, compare};
//! # fn load() -> Vec<(headpose_core::DepthImage, headpose_core::Intrinsics, glam::DVec3)> { vec![] }
//! let real: Vec<_> = load().iter().map(|(d, k, c)| frame_stats(d, k, *c)).collect();
//! let synth: Vec<_> = load().iter().map(|(d, k, c)| frame_stats(d, k, *c)).collect();
//! let report = compare(&real, &synth);
//! println!("{}", report.to_table());
//! let json = serde_json::to_string_pretty(&report).unwrap();
//! # let _ = json;
//! ```

pub mod montage;
pub mod morph;
pub mod report;
pub mod stats;

pub use montage::{MontageOptions, write_montage, write_montage_with};
pub use report::{Report, ReportRow, Verdict, compare, match_poses};
pub use stats::{FrameStats, Summary, frame_stats, label_frame_stats, summarise};
