//! The fast CPU inference engine under the path it first had: it lives in [`crate::engine`]
//! (the pass itself in [`crate::engine::forward`]), and these names stay so that code written
//! against `headpose_train::infer` keeps compiling.

pub use crate::engine::bench::{BenchReport, bench, time_ms};
pub use crate::engine::forward::{FastNet, Scratch};
pub use crate::engine::params::{LayerShape, Params};
pub use crate::engine::simd::{SimdLevel, simd_name, tanh_approx};
pub use crate::engine::{Engine, default_engine};
