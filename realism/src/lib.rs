//! Sensor realism of depth frames: the statistics of `kinect.md` Part 3 ([`stats`]), a
//! real-versus-synthetic comparison ([`report`]) and false-colour montages ([`montage`]).
//!
//! # API
//! - [`frame_stats`]`(depth, intrinsics, head_centre_mm) -> FrameStats`: every Part 3 statistic
//!   of one frame (a few ms at 640x480); [`label_frame_stats`] takes the intrinsics and centre from
//!   a generated frame's [`FrameLabel`](headpose_core::FrameLabel).
//! - [`FrameStats::named_values`]: the statistics as `(name, Option<f64>)`, `None` where
//!   undefined (e.g. no shadow gaps); `FrameStats` is also `Serialize`/`Deserialize` (nested JSON).
//! - [`summarise`]`(&[FrameStats]) -> Summary`: mean, min and max per statistic over frames.
//! - [`compare`]`(real, synthetic) -> Report`: per statistic the real mean and range, the
//!   synthetic mean, their ratio and a verdict ("ok" within 25 % of the real mean or inside the
//!   real range; the table shares must be exactly 1); [`Report::to_table`] prints it, and the
//!   report is JSON-serialisable.
//! - [`write_montage`]`(&[(depth, centre_px, label)], path)`: a PNG of the frames side by side.
//! - [`match_poses`]: for each real pose the nearest synthetic one (montages at matched pose).
//!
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
//!
//! `examples/realism_report.rs` runs the whole chain on a Biwi folder and a generated dataset.

pub mod montage;
pub mod morph;
pub mod report;
pub mod stats;

pub use montage::{MontageOptions, write_montage, write_montage_with};
pub use report::{Report, ReportRow, Verdict, compare, match_poses};
pub use stats::{FrameStats, Summary, frame_stats, label_frame_stats, summarise};
