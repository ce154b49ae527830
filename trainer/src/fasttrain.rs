//! The CPU training engine under the path it first had: it lives in [`crate::engine`] (one
//! sample's passes in [`crate::engine::backward`], a batch's in [`crate::engine::trainee`], the
//! step in [`crate::engine::optim`]), and these names stay so that code written against
//! `headpose_train::fasttrain` keeps compiling.

pub use crate::engine::backward::{Tape, Work};
pub use crate::engine::optim::{Optim, OptimState};
pub use crate::engine::trainee::{CHUNKS, Example, Head, Penalty, StepLoss, Trainee};
