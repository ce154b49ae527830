//! Trainer: see the crate description. (Filled in by the trainer issue.)
