//! The optimiser step on the engine's parameters, in burn's order, so that a run gives the
//! same weights on either engine: per-tensor gradient-norm clipping, then weight decay, then
//! SGD's momentum without dampening (the paper's) or Adam's update ([`Optim`]).

use serde::{Deserialize, Serialize};

use super::params::Params;

/// What takes the steps (`train --optimizer`). Both add the same L2 weight decay to the
/// gradient after the same per-tensor clipping.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Optimizer {
    /// The paper's: SGD with momentum (`--momentum`).
    #[default]
    Sgd,
    /// Adam with `beta_1` = `--momentum`, `beta_2` = [`ADAM_BETA_2`], epsilon
    /// [`ADAM_EPSILON`]: a per-weight step size, for a network that SGD has stopped moving.
    Adam,
}

/// Adam's second-moment decay (burn's and PyTorch's default).
pub const ADAM_BETA_2: f32 = 0.999;
/// Adam's epsilon: PyTorch's 1e-8 rather than burn's 1e-5. Where epsilon approaches the root of
/// a weight's second moment Adam's step turns into an SGD step, and this network's gradients are
/// small (a mean loss near 0.01 in outputs scaled to [-1, 1]); chosen, not tuned.
pub const ADAM_EPSILON: f32 = 1e-8;

/// The optimiser step in burn's order (`burn::optim::Sgd` / `burn::optim::Adam` with
/// `GradientClipping::Norm`): clip each tensor's gradient, add `weight_decay * param`, then
/// SGD with momentum (`v = g` on the first step and `v = momentum * v + (1 - dampening) * g`
/// after, `param -= lr v`) or Adam (burn's update with `beta_1 = momentum`,
/// [`ADAM_BETA_2`], [`ADAM_EPSILON`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Optim {
    pub kind: Optimizer,
    pub momentum: f32,
    pub dampening: f32,
    pub weight_decay: f32,
    pub clip_norm: Option<f32>,
}

/// The optimiser's running state: SGD's velocity or Adam's first moment, Adam's second moment,
/// and the steps taken (Adam's bias correction).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OptimState {
    pub first: Option<Params>,
    pub second: Option<Params>,
    pub steps: u64,
}

impl Optim {
    /// One step at rate `lr`: `grads` clipped and decayed, then applied to `params` with the
    /// running moments in `state`.
    pub fn step(&self, lr: f32, params: &mut Params, mut grads: Params, state: &mut OptimState) {
        let first_step = state.first.is_none();
        state.steps += 1;
        let m = state.first.get_or_insert_with(|| params.zeros_like());
        // Adam's bias corrections, as burn folds them: `m * c2 / (1 - b1^t) / (sqrt(v) + eps c2)`
        // with `c2 = sqrt(1 - b2^t)`.
        let t = state.steps.min(i32::MAX as u64) as i32;
        let c2 = (1.0 - ADAM_BETA_2.powi(t)).sqrt();
        let factor = c2 / (1.0 - self.momentum.powi(t));
        // Adam's second moments, tensor by tensor beside the parameters; none for SGD.
        let mut seconds = match self.kind {
            Optimizer::Adam => Some(
                state
                    .second
                    .get_or_insert_with(|| params.zeros_like())
                    .tensors_mut(),
            ),
            Optimizer::Sgd => None,
        };
        for ((p, g), m) in params
            .tensors_mut()
            .zip(grads.tensors_mut())
            .zip(m.tensors_mut())
        {
            if let Some(max) = self.clip_norm {
                let norm = g.iter().map(|x| (x * x) as f64).sum::<f64>().sqrt() as f32;
                let coef = (max / (norm + f32::MIN_POSITIVE)).min(1.0);
                if coef < 1.0 {
                    g.iter_mut().for_each(|x| *x *= coef);
                }
            }
            match self.kind {
                Optimizer::Sgd => {
                    for ((p, g), v) in p.iter_mut().zip(g.iter()).zip(m.iter_mut()) {
                        let g = g + self.weight_decay * *p;
                        *v = if first_step {
                            g
                        } else {
                            self.momentum * *v + (1.0 - self.dampening) * g
                        };
                        *p -= lr * *v;
                    }
                }
                Optimizer::Adam => {
                    let v2 = seconds
                        .as_mut()
                        .and_then(|it| it.next())
                        .expect("Adam's second moment has the parameters' shapes");
                    let (b1, b2) = (self.momentum, ADAM_BETA_2);
                    for (((p, g), m), v) in p
                        .iter_mut()
                        .zip(g.iter())
                        .zip(m.iter_mut())
                        .zip(v2.iter_mut())
                    {
                        let g = g + self.weight_decay * *p;
                        *m = b1 * *m + (1.0 - b1) * g;
                        *v = b2 * *v + (1.0 - b2) * g * g;
                        *p -= lr * *m * factor / (v.sqrt() + ADAM_EPSILON * c2);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::HeadPoseNetConfig;
    use burn::tensor::Device;

    #[test]
    fn adam_first_step_moves_every_weight_by_lr() {
        // With bias correction Adam's first step is lr * g / (|g| + eps): lr against the
        // gradient's sign, for every weight with a gradient well above epsilon.
        let optim = Optim {
            kind: Optimizer::Adam,
            momentum: 0.9,
            dampening: 0.0,
            weight_decay: 0.0,
            clip_norm: None,
        };
        let cfg = HeadPoseNetConfig::new();
        let device = Device::flex();
        let start = Params::from_burn(&cfg.init_seeded(&device, 5), &cfg).unwrap();
        let mut grads = start.zeros_like();
        for (k, v) in grads.tensors_mut().enumerate() {
            for (i, g) in v.iter_mut().enumerate() {
                *g = if (i + k) % 2 == 0 { 1e-3 } else { -0.5 } * (1 + i % 7) as f32;
            }
        }
        let (mut p, mut state) = (start.clone(), OptimState::default());
        optim.step(0.01, &mut p, grads.clone(), &mut state);
        for ((a, b), g) in p.tensors().zip(start.tensors()).zip(grads.tensors()) {
            for ((a, b), g) in a.iter().zip(b).zip(g) {
                let want = b - 0.01 * g.signum();
                assert!((a - want).abs() < 1e-6, "{a} vs {want} (gradient {g})");
            }
        }
        assert!(state.second.is_some());
        // SGD keeps no second moment.
        let sgd = Optim {
            kind: Optimizer::Sgd,
            ..optim
        };
        let (mut p, mut s) = (start.clone(), OptimState::default());
        sgd.step(0.01, &mut p, grads, &mut s);
        assert!(s.second.is_none() && s.first.is_some());
    }
}
