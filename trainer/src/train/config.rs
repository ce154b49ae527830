//! What defines a training run ([`TrainConfig`], saved as the run's train.json): the loss, the
//! optimiser and its schedule, the augmentation, the pairs; and the optimiser of either engine
//! built from it, so that both take the same steps.

use anyhow::{Result, bail};
use burn::config::Config;
use burn::grad_clipping::GradientClippingConfig;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::momentum::MomentumConfig;
use burn::optim::{AdamConfig, SgdConfig};
use serde::{Deserialize, Serialize};

use crate::data::AugmentConfig;
use crate::engine::{ADAM_BETA_2, ADAM_EPSILON, Optim, Optimizer, Penalty};
use crate::model::{HeadPoseNetConfig, PoseTarget};

/// How the squared errors of a batch are reduced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum LossReduction {
    /// The paper's `sum ||y - f(x)||^2` over the batch.
    Sum,
    /// The same divided by the batch size (the default: at lr 0.1 the sum diverges).
    Mean,
}

/// Where the squared errors are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum LossOn {
    /// On the network's outputs against the encoded targets (the paper's, whose outputs are
    /// the angles).
    #[default]
    Outputs,
    /// On the Euler angles decoded from the outputs, whatever the target: with
    /// `--target rotation-vector`, the rotation vector's smooth outputs scored on the paper's
    /// metric (the gradient goes back through the decode's Jacobian; fast CPU engine only).
    Angles,
}

/// Weights of each angle's squared error in the loss (`train --angle-weights P,R,Y`), in every
/// term alike (`L_cnn1`, `L_cnn2`, `L_siam`). The paper weighs the three equally; a network too
/// small to fit every pose (no generalisation gap, docs/experiments.md) spends its capacity where
/// the loss pulls, so an angle with room under a goal (yaw) can give some of it to one without
/// (roll). Taken as a loss space `sqrt(w_k) * angle_k`: the same [`crate::engine::Head`]
/// path as `--loss-on angles`, so Huber's penalty applies to the weighted residual.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AngleWeights {
    pub pitch: f64,
    pub roll: f64,
    pub yaw: f64,
}

impl AngleWeights {
    /// `sqrt(w)` in the network's output order (pitch, yaw, roll): the loss space's scale.
    pub fn roots(&self) -> [f32; 3] {
        [self.pitch, self.yaw, self.roll].map(|w| w.sqrt() as f32)
    }
}

/// Learning-rate schedule from `lr_start` to `lr_end` over all epochs, updated every step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum LrSchedule {
    /// Geometric: `lr_start * (lr_end / lr_start)^t`, t from 0 to 1.
    Exponential,
    /// Linear from `lr_start` to `lr_end`.
    Linear,
}

/// Everything that defines a training run.
#[derive(Config, Debug)]
pub struct TrainConfig {
    #[config(default = "HeadPoseNetConfig::new()")]
    pub model: HeadPoseNetConfig,
    #[config(default = "AugmentConfig::new()")]
    pub augment: AugmentConfig,
    #[config(default = 30)]
    pub epochs: usize,
    #[config(default = 64)]
    pub batch_size: usize,
    #[config(default = 0.1)]
    pub lr_start: f64,
    #[config(default = 0.001)]
    pub lr_end: f64,
    #[config(default = "LrSchedule::Exponential")]
    pub lr_schedule: LrSchedule,
    #[config(default = 0.9)]
    pub momentum: f64,
    /// SGD momentum dampening: 0 as PyTorch and the paper (burn's default is 0.1).
    #[config(default = 0.0)]
    pub dampening: f64,
    #[config(default = 5e-4)]
    pub weight_decay: f64,
    /// Siamese training (`L = L_cnn1 + L_cnn2 + L_siam`); false = the single-network baseline.
    #[config(default = true)]
    pub siamese: bool,
    /// Pairs only where all three angles differ by at least this, degrees.
    #[config(default = 30.0)]
    pub min_pair_diff_deg: f64,
    #[config(default = "LossReduction::Mean")]
    pub loss_reduction: LossReduction,
    /// Clip each parameter tensor's gradient to this L2 norm (burn's `GradientClipping::Norm`);
    /// `None` = no clipping. At lr 0.1 the Siamese loss diverges without it (measured).
    #[config(default = "Some(1.0)")]
    pub grad_clip_norm: Option<f64>,
    /// Share of identities held out for validation.
    #[config(default = 0.15)]
    pub val_fraction: f64,
    #[config(default = 42)]
    pub seed: u64,
    /// At most this many frames from each dataset folder (evenly spaced).
    pub max_frames: Option<usize>,
    /// Where the loss is taken; absent (as in every train.json written before it existed) is
    /// [`LossOn::Outputs`].
    pub loss_on: Option<LossOn>,
    /// Huber's penalty on every residual component instead of the square, quadratic up to this
    /// many degrees and linear beyond ([`Penalty::Huber`]; fast CPU engine
    /// only); absent (every train.json written before it) is the paper's squared error.
    pub huber_deg: Option<f64>,
    /// Per-angle loss weights ([`AngleWeights`]; fast CPU engine only); absent (every
    /// train.json written before it) is the paper's equal weighting.
    pub angle_weights: Option<AngleWeights>,
    /// The optimiser; absent (every train.json written before it) is the paper's SGD.
    pub optimizer: Option<Optimizer>,
    /// Share of training pairs flipped left-right, labels mirrored with them
    /// ([`EulerDeg::mirrored`](headpose_core::EulerDeg::mirrored)), and validation on the mean
    /// of each frame's plain and mirrored predictions (`eval --mirror-average`). A Kinect v1
    /// frame's projector shadows fall on one side, so a network that never saw them on the other
    /// reads mirrored frames badly; trained on both, its two answers for a frame are errors far
    /// less alike than its answers on other crops of it (docs/experiments.md, "The mirror side,
    /// ensembles and the median").
    /// Absent (every train.json written before it) is none.
    pub mirror_prob: Option<f64>,
}

impl TrainConfig {
    /// Whether the loss is taken on decoded angles that are not the outputs themselves
    /// ([`LossOn::Angles`] with a target other than the Euler angles).
    pub fn loss_through_decode(&self) -> bool {
        self.loss_on.unwrap_or_default() == LossOn::Angles
            && self.model.pose_target() != PoseTarget::Euler
    }

    /// Whether validation (and so the best checkpoint) scores the mean of each frame's plain and
    /// mirrored predictions: runs trained on both sides ([`TrainConfig::mirror_prob`] in
    /// (0, 1); at 1 the network reads only mirrored frames, [`HeadPoseNetConfig::mirrored`]).
    pub fn mirror_average(&self) -> bool {
        self.mirror_prob.is_some_and(|p| p > 0.0 && p < 1.0)
    }

    /// Whether the loss is taken in a space other than the outputs' (a decode, angle weights, or
    /// both): the fast engine's [`crate::engine::Head`] path.
    pub fn loss_has_head(&self) -> bool {
        self.loss_through_decode() || self.angle_weights.is_some()
    }

    /// The loss space's value of outputs `y` and its Jacobian `J[k][m] = d value_k / d y_m`:
    /// the scaled Euler angles ([`HeadPoseNetConfig::angles_and_jacobian`], the outputs
    /// themselves on the Euler target; `validate` refuses weights on other outputs), each
    /// component times `sqrt` of its angle weight.
    pub fn loss_space(&self, y: [f32; 3]) -> ([f32; 3], [[f32; 3]; 3]) {
        let (v, j) = self.model.angles_and_jacobian(y);
        match self.angle_weights {
            None => (v, j),
            Some(w) => {
                let r = w.roots();
                (
                    std::array::from_fn(|k| r[k] * v[k]),
                    std::array::from_fn(|k| j[k].map(|x| r[k] * x)),
                )
            }
        }
    }

    /// A frame's target in the loss space of [`TrainConfig::loss_space`], from its pose as the
    /// crop sees it (degrees).
    pub fn loss_target(&self, angles_deg: [f64; 3]) -> [f32; 3] {
        let t = if self.loss_through_decode() {
            angles_deg.map(|v| (v / self.model.angle_scale_deg) as f32)
        } else {
            self.model.encode(angles_deg)
        };
        match self.angle_weights {
            None => t,
            Some(w) => {
                let r = w.roots();
                std::array::from_fn(|k| r[k] * t[k])
            }
        }
    }

    /// The penalty on each residual, in the outputs' units (degrees / the angle scale).
    pub fn penalty(&self) -> Penalty {
        match self.huber_deg {
            None => Penalty::Squared,
            Some(d) => Penalty::Huber {
                delta: (d / self.model.angle_scale_deg) as f32,
            },
        }
    }

    /// The optimiser ([`TrainConfig::optimizer`], absent = SGD).
    pub fn optimizer(&self) -> Optimizer {
        self.optimizer.unwrap_or_default()
    }

    /// Learning rate at training progress `t` in [0, 1].
    pub fn lr_at(&self, t: f64) -> f64 {
        let t = t.clamp(0.0, 1.0);
        match self.lr_schedule {
            LrSchedule::Exponential => self.lr_start * (self.lr_end / self.lr_start).powf(t),
            LrSchedule::Linear => self.lr_start + (self.lr_end - self.lr_start) * t,
        }
    }

    /// The optimiser as burn's (`--engine burn`; [`Optim`] is the same
    /// step for the fast engine).
    pub fn burn_optimizer(&self) -> burn::optim::ModuleOptimizer {
        let decay = Some(WeightDecayConfig::new(self.weight_decay as f32));
        let clip = self
            .grad_clip_norm
            .map(|n| GradientClippingConfig::Norm(n as f32));
        match self.optimizer() {
            Optimizer::Sgd => SgdConfig::new()
                .with_momentum(Some(
                    MomentumConfig::new()
                        .with_momentum(self.momentum)
                        .with_dampening(self.dampening)
                        .with_nesterov(false),
                ))
                .with_weight_decay(decay)
                .with_gradient_clipping(clip)
                .init(),
            Optimizer::Adam => AdamConfig::new()
                .with_beta_1(self.momentum as f32)
                .with_beta_2(ADAM_BETA_2)
                .with_epsilon(ADAM_EPSILON)
                .with_weight_decay(decay)
                .with_grad_clipping(clip)
                .init(),
        }
    }

    pub fn validate(&self) -> Result<()> {
        if self.epochs == 0 {
            bail!("--epochs must be at least 1");
        }
        if self.batch_size == 0 {
            bail!("--batch-size must be at least 1");
        }
        if !(self.lr_start > 0.0 && self.lr_end > 0.0) {
            bail!("learning rates must be positive");
        }
        if !(0.0..1.0).contains(&self.val_fraction) || self.val_fraction == 0.0 {
            bail!("--val-fraction must be in (0, 1)");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            bail!(
                "--weight-decay must be a finite number >= 0 (got {})",
                self.weight_decay
            );
        }
        if self.optimizer() == Optimizer::Adam && self.lr_start.max(self.lr_end) > 1e-3 {
            bail!(
                "--optimizer adam takes per-weight steps of about the learning rate, so --lr-start \
                 {} would move every weight that far each step: give Adam's rates explicitly, \
                 at most 0.001 (1e-5 to 3e-5 fine-tune a trained run; docs/experiments.md)",
                self.lr_start.max(self.lr_end)
            );
        }
        if !(0.0..1.0).contains(&self.momentum) {
            bail!(
                "--momentum must be in [0, 1) (got {}; it is also Adam's beta_1)",
                self.momentum
            );
        }
        if !(0.0..=180.0).contains(&self.min_pair_diff_deg) {
            bail!("--min-pair-diff must be between 0 and 180 degrees");
        }
        if let Some(d) = self.huber_deg
            && !(d.is_finite() && d > 0.0)
        {
            bail!("--huber must be a positive number of degrees (got {d})");
        }
        if let Some(p) = self.mirror_prob
            && !(0.0..=1.0).contains(&p)
        {
            bail!("--mirror-prob must be a probability in [0, 1] (got {p})");
        }
        if self.model.reads_mirrored() != (self.mirror_prob == Some(1.0)) {
            bail!(
                "a network reads mirrored frames (model.mirrored) exactly when every training \
                 pair is mirrored (--mirror-prob 1)"
            );
        }
        if let Some(w) = self.angle_weights {
            let v = [w.pitch, w.roll, w.yaw];
            if !v.iter().all(|x| x.is_finite() && *x >= 0.0) || v.iter().all(|&x| x == 0.0) {
                bail!(
                    "--angle-weights must be three finite weights >= 0, not all 0 (got {}, {}, {})",
                    w.pitch,
                    w.roll,
                    w.yaw
                );
            }
            if self.model.pose_target() != PoseTarget::Euler && !self.loss_through_decode() {
                bail!(
                    "--angle-weights weigh the Euler angles: with --target rotation-vector use \
                     --loss-on angles"
                );
            }
        }
        Ok(())
    }
}

impl Optim {
    /// `train`'s optimiser settings: the fast engine's copy of [`TrainConfig::burn_optimizer`].
    pub fn from_config(c: &crate::TrainConfig) -> Self {
        Optim {
            kind: c.optimizer(),
            momentum: c.momentum as f32,
            dampening: c.dampening as f32,
            weight_decay: c.weight_decay as f32,
            clip_norm: c.grad_clip_norm.map(|n| n as f32),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::trainee::tests::{max_rel_diff, paper_trainee, random_inputs, targets};
    use crate::engine::{Example, OptimState, Params, StepLoss, Tape, Trainee, Work};
    use burn::module::Module;
    use burn::optim::GradientsParams;
    use burn::tensor::{Device, Tensor, TensorData};

    #[test]
    fn mirror_prob_must_be_a_probability() {
        for p in [-0.1, 1.5, f64::NAN] {
            let e = TrainConfig::new().with_mirror_prob(Some(p)).validate();
            assert!(e.unwrap_err().to_string().contains("--mirror-prob"), "{p}");
        }
        assert!(
            TrainConfig::new()
                .with_mirror_prob(Some(0.5))
                .validate()
                .is_ok()
        );
        assert!(!TrainConfig::new().mirror_average());
        assert!(
            TrainConfig::new()
                .with_mirror_prob(Some(0.5))
                .mirror_average()
        );
        // Every pair mirrored makes a network of the other side, which the model says.
        let side = HeadPoseNetConfig::new().with_mirrored(Some(true));
        let all = TrainConfig::new().with_mirror_prob(Some(1.0));
        assert!(!all.mirror_average());
        assert!(all.validate().unwrap_err().to_string().contains("mirrored"));
        assert!(all.clone().with_model(side.clone()).validate().is_ok());
        let e = TrainConfig::new().with_model(side).validate().unwrap_err();
        assert!(e.to_string().contains("--mirror-prob 1"), "{e}");
    }

    #[test]
    fn angle_weights_scale_each_angles_pull() {
        let (t, device) = paper_trainee(23);
        let n = 8;
        let x = random_inputs(n, &device);
        let y = targets(n);
        let weighted = |pitch, roll, yaw| {
            let cfg =
                TrainConfig::new().with_angle_weights(Some(AngleWeights { pitch, roll, yaw }));
            cfg.validate().unwrap();
            assert!(cfg.loss_has_head());
            let ty: Vec<[f32; 3]> = y
                .iter()
                .map(|v| cfg.loss_target(v.map(|a| a as f64 * 90.0)))
                .collect();
            let ex: Vec<Example<'_>> = x.chunks(4096).zip(ty).collect();
            let head = |f: [f32; 3]| cfg.loss_space(f);
            let (g, l) =
                t.gradients_through(&ex[..4], Some(&ex[4..]), 0.5, Some(&head), Penalty::Squared);
            (g, l.total)
        };
        let ex: Vec<Example<'_>> = x.chunks(4096).zip(y.iter().copied()).collect();
        // Equal weights w: w times the paper's loss and gradient, in every Siamese term.
        let (g1, StepLoss { total: l1 }) = t.gradients(&ex[..4], Some(&ex[4..]), 0.5);
        let (g4, l4) = weighted(4.0, 4.0, 4.0);
        let mut g1x4 = g1.zeros_like();
        for (d, s) in g1x4.tensors_mut().zip(g1.tensors()) {
            for (a, b) in d.iter_mut().zip(s) {
                *a = 4.0 * b;
            }
        }
        assert!(max_rel_diff(&g4, &g1x4) < 1e-4);
        assert!((l4 - 4.0 * l1).abs() < 1e-4 * l4, "{l4} {l1}");
        // Only pitch weighed (output 0): the pull of targets whose yaw and roll are the outputs.
        let (mut tape, mut work) = (Tape::default(), Work::default());
        let pitch_only: Vec<[f32; 3]> = x
            .chunks(4096)
            .zip(&y)
            .map(|(xi, yi)| {
                let f = t.forward(xi, &mut tape, &mut work);
                [yi[0], f[1], f[2]]
            })
            .collect();
        let ep: Vec<Example<'_>> = x.chunks(4096).zip(pitch_only).collect();
        let (gp, _) = t.gradients(&ep[..4], Some(&ep[4..]), 0.5);
        let (gw, _) = weighted(1.0, 0.0, 0.0);
        assert!(max_rel_diff(&gw, &gp) < 1e-4);
        // Bad weights are refused.
        for w in [[-1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [f64::NAN, 1.0, 1.0]] {
            let cfg = TrainConfig::new().with_angle_weights(Some(AngleWeights {
                pitch: w[0],
                roll: w[1],
                yaw: w[2],
            }));
            assert!(
                cfg.validate()
                    .unwrap_err()
                    .to_string()
                    .contains("--angle-weights")
            );
        }
    }

    /// Three steps of `tc`'s optimiser at rates `lrs` on both engines end at the same weights:
    /// within `tol`, but for at most `allowed_over` of them, and none beyond `max_diff`.
    fn optimiser_step_matches_burn(
        tc: TrainConfig,
        lrs: [f32; 3],
        tol: f32,
        allowed_over: usize,
        max_diff: f32,
    ) {
        let cfg = HeadPoseNetConfig::new();
        let ad = Device::flex().autodiff();
        let mut net = cfg.init_seeded(&ad, 3);
        let n = 4;
        let x = random_inputs(n, &ad);
        let y = targets(n);
        let fast = Optim::from_config(&tc);
        let mut optim = tc.burn_optimizer();
        let start = Params::from_burn(&net, &cfg).unwrap();
        let mut t = Trainee::new(start.clone()).unwrap();
        let mut state = OptimState::default();
        let ex: Vec<Example<'_>> = x.chunks(4096).zip(y.iter().copied()).collect();
        for lr in lrs {
            let (g, _) = t.gradients(&ex, None, 1.0);
            t.step(&fast, lr, g, &mut state);
            let xt = Tensor::<4>::from_data(TensorData::new(x.clone(), [n, 1, 64, 64]), &ad);
            let yt = Tensor::<2>::from_data(
                TensorData::new(y.iter().flatten().copied().collect(), [n, 3]),
                &ad,
            );
            let d = net.forward(xt) - yt;
            let loss = (d.clone() * d).sum();
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(lr as f64, net, grads);
        }
        assert_eq!(state.steps, 3);
        let want = Params::from_burn(&net.valid(), &cfg).unwrap();
        let mut diffs: Vec<f32> = t
            .params
            .tensors()
            .zip(want.tensors())
            .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).abs()))
            .collect();
        diffs.sort_by(f32::total_cmp);
        let (n, worst) = (diffs.len(), diffs[diffs.len() - 1]);
        let over = diffs.iter().filter(|&&d| d > tol).count();
        assert!(
            over <= allowed_over,
            "{over} of {n} parameters differ by more than {tol} after three steps (worst {worst})"
        );
        assert!(worst < max_diff, "worst difference {worst}");
        // And they moved.
        assert_ne!(start, t.params);
    }

    #[test]
    fn sgd_step_matches_burn() {
        // train's defaults (momentum 0.9 without dampening, weight decay 5e-4, clipping 1.0),
        // with large steps, so that clipping, decay and momentum all matter.
        optimiser_step_matches_burn(TrainConfig::new(), [0.1, 0.05, 0.02], 1e-4, 0, 1e-4);
    }

    #[test]
    fn adam_step_matches_burn() {
        // Adam moves each weight by about lr a step whatever its gradient's size, so these
        // rates are large for it; decay and clipping as train's defaults. It divides by the
        // gradient's own size, so a weight whose gradient is near zero steps by what the last
        // bits of the two engines' differently ordered sums say (measured: 2 of 88,809 weights
        // differ by more than 1e-5, the worst by 1.1e-4, a hundredth of a step).
        let tc = TrainConfig::new().with_optimizer(Some(Optimizer::Adam));
        optimiser_step_matches_burn(tc, [0.01, 0.005, 0.002], 1e-5, 10, 1e-3);
    }
}
