pub mod morph;
pub mod stats;
pub use stats::{FrameStats, Summary, frame_stats, summarise};
