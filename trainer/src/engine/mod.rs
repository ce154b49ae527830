//! The fast CPU engine: the network's forward pass for inference ([`FastNet`]) and its
//! hand-written forward and backward passes for training ([`Trainee`]), on one layout of the
//! weights ([`Params`]), compiled for the CPU's vector units at run time ([`SimdLevel`]).
//!
//! Why a second engine beside burn's: on the CPU it gives burn's outputs about 9x faster at
//! batch 1 and burn's gradients 5-6x faster (docs/BENCHMARKS.md), because this small network
//! spends most of burn's time outside the arithmetic.
//!
//! - [`simd`]: the instruction-set dispatch and the vectorised tanh;
//! - [`params`]: the parameters in the engine's layout, from and to burn's module, widening;
//! - [`forward`]: the inference pass (direct convolutions, pool and tanh fused);
//! - [`backward`]: one sample's training passes (the forward pass keeping its tape, the
//!   backward pass);
//! - [`optim`]: SGD's and Adam's steps in burn's order;
//! - [`trainee`]: a batch's loss and gradients, the penalties, the step;
//! - [`bench`](mod@bench): the engine timed against burn's forward.
//!
//! Each imports only those before it in this list (and [`crate::model`], [`crate::metrics`],
//! [`crate::preprocess`]); none imports this file, which only gathers their names.

pub mod backward;
pub mod bench;
pub mod forward;
pub mod optim;
pub mod params;
pub mod simd;
pub mod trainee;

pub use backward::{Tape, Work};
pub use bench::{BenchReport, bench, time_ms};
pub use forward::{FastNet, Scratch};
pub use optim::{ADAM_BETA_2, ADAM_EPSILON, Optim, OptimState, Optimizer};
pub use params::{LayerShape, Params};
pub use simd::{SimdLevel, simd_name, tanh_approx};
pub use trainee::{CHUNKS, Example, Head, Penalty, StepLoss, Trainee};

use crate::backend::BackendKind;

/// Which engine computes the forward pass in `eval` and `predict`, and the training steps in
/// `train`. The default per backend is [`default_engine`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// This module's CPU engine (the default on the flex backend: burn's outputs, ~9x faster
    /// at batch 1 in docs/BENCHMARKS.md's 04:57 run).
    Fast,
    /// burn's forward pass on the chosen `--backend` (the default on GPU backends).
    Burn,
}

impl Engine {
    /// How `--engine` and run.json name it.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Fast => "fast",
            Engine::Burn => "burn",
        }
    }
}

/// The default engine for a backend: on flex (the CPU) the fast CPU engine ([`Engine::Fast`]),
/// which gives burn's outputs (max |diff| 9.3e-8 measured, < 1e-4 tested) about 9x faster at
/// batch 1 (docs/BENCHMARKS.md, 04:57 run); on the GPU backends burn's forward on that device.
pub fn default_engine(backend: BackendKind) -> Engine {
    match backend {
        BackendKind::Flex => Engine::Fast,
        _ => Engine::Burn,
    }
}
