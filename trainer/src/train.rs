//! The training loop (hand-written: burn-train is not used), checkpoints, resume, the JSON log
//! and the curves.
//!
//! Run folder layout (`--out RUN`):
//! - `train.json`: the [`TrainConfig`] (with the model config inside);
//! - `model.json`: the [`HeadPoseNetConfig`], saved with the weights;
//! - `best.bpk`: weights of the epoch with the lowest validation MAE (burnpack);
//! - `last.bpk` and the optimiser state, `last-velocity.bpk` (and Adam's
//!   `last-second-moment.bpk`; the fast engine) or `last-optim.bpk` (burn's): the latest
//!   epoch's weights and optimiser state (resume);
//! - `log.json`: per-epoch loss, validation MAE, samples per second ([`TrainLog`]);
//! - `run.json`: data folders, split, preprocessing ([`RunInfo`]);
//! - `curves.png`: loss and validation MAE per epoch;
//! - `data/crops-*.bin`: the preprocessed crop cache.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::config::Config;
use burn::grad_clipping::GradientClippingConfig;
use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::momentum::MomentumConfig;
use burn::optim::{AdamConfig, GradientsParams, SgdConfig};
use burn::tensor::{Device, Tensor, TensorData};
use indicatif::{ProgressBar, ProgressStyle};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::backend::BackendKind;
use crate::data::{self, AugmentConfig, CropStore, PairSampler, Source};
use crate::fasttrain::{Example, Optim, OptimState, Trainee};
use crate::infer::{Engine, Params};
use crate::model::{HeadPoseNet, HeadPoseNetConfig, PoseTarget};
use crate::plot::{Panel, Series, save_panels};
use crate::preprocess::{CropGeometry, INPUT_SIZE};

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
/// (roll). Taken as a loss space `sqrt(w_k) * angle_k`: the same [`crate::fasttrain::Head`]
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
    /// many degrees and linear beyond ([`crate::fasttrain::Penalty::Huber`]; fast CPU engine
    /// only); absent (every train.json written before it) is the paper's squared error.
    pub huber_deg: Option<f64>,
    /// Per-angle loss weights ([`AngleWeights`]; fast CPU engine only); absent (every
    /// train.json written before it) is the paper's equal weighting.
    pub angle_weights: Option<AngleWeights>,
    /// The optimiser; absent (every train.json written before it) is the paper's SGD.
    pub optimizer: Option<Optimizer>,
    /// Share of training pairs flipped left-right, labels mirrored with them
    /// ([`EulerDeg::mirrored`]), and validation on the mean of each frame's plain and mirrored
    /// predictions (`eval --mirror-average`). A Kinect v1 frame's projector shadows fall on one
    /// side, so a network that never saw them on the other reads mirrored frames badly; trained
    /// on both, its two answers for a frame are errors far less alike than its answers on
    /// other crops of it (docs/experiments.md, "The mirror side, ensembles and the median").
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
    /// both): the fast engine's [`crate::fasttrain::Head`] path.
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
    pub fn penalty(&self) -> crate::fasttrain::Penalty {
        match self.huber_deg {
            None => crate::fasttrain::Penalty::Squared,
            Some(d) => crate::fasttrain::Penalty::Huber {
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

    /// The optimiser as burn's (`--engine burn`; [`crate::fasttrain::Optim`] is the same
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

/// One epoch of the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub lr: f64,
    /// Mean loss per training sample (pair in Siamese mode), angles scaled to [-1, 1].
    pub train_loss: f64,
    /// Validation MAE, degrees: pitch, yaw, roll.
    pub val_mae_deg: [f64; 3],
    pub val_mae_mean_deg: f64,
    /// Network images through forward + backward per second (two per Siamese pair).
    pub samples_per_sec: f64,
    pub seconds: f64,
    pub steps: usize,
}

/// The run's `log.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainLog {
    pub epochs: Vec<EpochLog>,
    pub best_epoch: Option<usize>,
    pub best_val_mae_mean_deg: Option<f64>,
}

/// The run's `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    pub data: Vec<Source>,
    /// The weights the run started from (fine-tuning), if any.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Frames left out as corrupt (with --skip-corrupt).
    #[serde(default)]
    pub skipped_frames: usize,
    pub train_frames: usize,
    pub val_frames: usize,
    pub val_identities: Vec<u32>,
    /// Median of (head centre depth - median measured depth around its pixel), mm: what
    /// `predict --center-px` adds to the depth it measures.
    pub center_offset_mm: f32,
    pub backend: String,
    /// What computed the training steps: `fast` (the CPU training engine, [`crate::fasttrain`])
    /// or `burn` (burn's autodiff on `backend`). Runs from before the fast engine used burn.
    #[serde(default = "burn_engine")]
    pub engine: String,
    pub burn_version: String,
    pub preprocessing: String,
    pub output_scale: String,
}

fn burn_engine() -> String {
    "burn".into()
}

/// Options of a run that are not part of its configuration.
#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    pub data: Vec<Source>,
    /// Start from these weights (a run folder or a .bpk beside its model.json) instead of a
    /// random initialisation: fine-tuning.
    pub init: Option<PathBuf>,
    /// Hold out exactly these identities for validation (e.g. Biwi's validation subjects)
    /// instead of a random `val_fraction` of them.
    pub val_identities: Option<Vec<u32>>,
    /// Leave out frames whose files are missing or corrupt (counted in run.json) instead of
    /// failing.
    pub skip_corrupt: bool,
    pub out: PathBuf,
    pub backend: BackendKind,
    /// What computes the training steps; `None` = the default for the backend
    /// ([`crate::eval::default_engine`]: the fast CPU engine on flex, burn on GPUs). A run
    /// resumes only with the engine it started with (the optimiser state differs).
    pub engine: Option<Engine>,
    pub progress: bool,
    /// Stop after this many epochs *in this invocation* (as an interruption would); the run
    /// resumes when started again.
    pub stop_after: Option<usize>,
}

pub struct TrainOutcome {
    pub log: TrainLog,
    pub info: RunInfo,
}

pub const TRAIN_CONFIG: &str = "train.json";
pub const MODEL_CONFIG: &str = "model.json";
pub const BEST: &str = "best.bpk";
pub const LAST: &str = "last.bpk";
pub const LAST_OPTIM: &str = "last-optim.bpk";
/// The fast engine's optimiser state: SGD's velocity or Adam's first moment, stored as a
/// network record.
pub const LAST_VELOCITY: &str = "last-velocity.bpk";
/// Adam's second moment on the fast engine, beside [`LAST_VELOCITY`].
pub const LAST_SECOND_MOMENT: &str = "last-second-moment.bpk";
pub const LOG: &str = "log.json";
pub const RUN_INFO: &str = "run.json";
pub const CURVES: &str = "curves.png";

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(v)?)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

fn save_module(net: HeadPoseNet, path: &Path) -> Result<()> {
    let tmp = path.with_extension("bpk.tmp");
    net.save_file(&tmp)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("saving weights {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("saving weights {}", path.display()))
}

/// Stack network inputs into a `[n, 1, 64, 64]` tensor.
pub fn batch_tensor(inputs: Vec<f32>, n: usize, device: &Device) -> Tensor<4> {
    Tensor::from_data(
        TensorData::new(inputs, [n, 1, INPUT_SIZE, INPUT_SIZE]),
        device,
    )
}

/// Augmented network inputs of frames `idx` (`idx.len() x 64 x 64`), each frame's augmentation
/// seeded by `seed` and its place in the batch.
fn augmented(store: &CropStore, idx: &[usize], aug: &AugmentConfig, seed: u64) -> Vec<f32> {
    idx.par_iter()
        .enumerate()
        .flat_map_iter(|(k, &i)| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (k as u64).wrapping_mul(0x9E37_79B9));
            data::augment(&store.crop(i), aug, &mut rng)
        })
        .collect()
}

/// Training targets of frames `idx`: the pose as the crop sees it
/// ([`CropStore::view_angles`]), mirrored where `mirror` says ([`mirror_flags`]), in the loss
/// space ([`TrainConfig::loss_target`]).
fn target_rows(
    store: &CropStore,
    idx: &[usize],
    mirror: &[bool],
    cfg: &TrainConfig,
) -> Vec<[f32; 3]> {
    idx.iter()
        .zip(mirror)
        .map(|(&i, &m)| {
            let v = store.view_angles(i);
            cfg.loss_target(if m { crate::eval::unmirror(v) } else { v })
        })
        .collect()
}

/// Which places of a batch are flipped left-right ([`TrainConfig::mirror_prob`]), drawn from
/// the batch's seed. A Siamese pair is flipped as one, so its angle differences keep the
/// sizes the pair sampler chose them for.
fn mirror_flags(n: usize, prob: Option<f64>, seed: u64) -> Vec<bool> {
    match prob {
        Some(p) if p > 0.0 => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4D49_5252_4F52);
            (0..n).map(|_| rng.random_bool(p)).collect()
        }
        _ => vec![false; n],
    }
}

/// `inputs` (64x64 each) flipped left-right where `mirror` says.
fn mirror_rows(mut inputs: Vec<f32>, mirror: &[bool]) -> Vec<f32> {
    let px = INPUT_SIZE * INPUT_SIZE;
    for (x, _) in inputs.chunks_exact_mut(px).zip(mirror).filter(|(_, m)| **m) {
        let flipped = crate::preprocess::mirror_input(x, INPUT_SIZE);
        x.copy_from_slice(&flipped);
    }
    inputs
}

/// What takes the training steps: burn's autodiff and optimiser, or the fast CPU engine.
enum Learner {
    Burn {
        net: HeadPoseNet,
        optim: burn::optim::ModuleOptimizer,
        /// The autodiff device the network trains on, and the plain one it validates on.
        ad: Device,
        device: Device,
    },
    Fast {
        t: Trainee,
        optim: Optim,
        state: OptimState,
        /// A network of the run's architecture to write the parameters into for saving.
        template: HeadPoseNet,
    },
}

impl Learner {
    /// One step on anchors `a` (and partners `p` in Siamese mode). `check` sees the batch's
    /// summed loss before the parameters change and can stop the step (a diverged loss).
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        cfg: &TrainConfig,
        store: &CropStore,
        a: &[usize],
        p: Option<&[usize]>,
        seed: u64,
        lr: f64,
        mut check: impl FnMut(f64) -> Result<()>,
    ) -> Result<()> {
        let n = a.len();
        let flip = mirror_flags(n, cfg.mirror_prob, seed);
        let x1 = mirror_rows(augmented(store, a, &cfg.augment, seed), &flip);
        let x2 =
            p.map(|p| mirror_rows(augmented(store, p, &cfg.augment, seed ^ 0xABCD_EF01), &flip));
        let t1 = target_rows(store, a, &flip, cfg);
        let t2 = p.map(|p| target_rows(store, p, &flip, cfg));
        let loss_scale = match cfg.loss_reduction {
            LossReduction::Sum => 1.0,
            LossReduction::Mean => 1.0 / n as f32,
        };
        match self {
            Learner::Fast {
                t, optim, state, ..
            } => {
                let px = INPUT_SIZE * INPUT_SIZE;
                let e1: Vec<Example<'_>> = x1.chunks_exact(px).zip(t1.iter().copied()).collect();
                let e2: Option<Vec<Example<'_>>> = match (&x2, &t2) {
                    (Some(x), Some(y)) => Some(x.chunks_exact(px).zip(y.iter().copied()).collect()),
                    _ => None,
                };
                let head = |y: [f32; 3]| cfg.loss_space(y);
                let head: Option<&crate::fasttrain::Head<'_>> =
                    cfg.loss_has_head().then_some(&head);
                let (g, loss) =
                    t.gradients_through(&e1, e2.as_deref(), loss_scale, head, cfg.penalty());
                check(loss.total)?;
                t.step(optim, lr as f32, g, state);
                Ok(())
            }
            Learner::Burn { net, optim, ad, .. } => {
                let device = &*ad;
                let tensor = |t: &[[f32; 3]]| {
                    Tensor::<2>::from_data(
                        TensorData::new(t.iter().flatten().copied().collect(), [t.len(), 3]),
                        device,
                    )
                };
                let (tt1, tt2) = (tensor(&t1), t2.as_deref().map(tensor));
                let y1 = net.forward(batch_tensor(x1, n, device));
                let d1 = y1.clone() - tt1.clone();
                let mut loss = (d1.clone() * d1).sum();
                if let (Some(x2), Some(tt2)) = (x2, tt2) {
                    let y2 = net.forward(batch_tensor(x2, n, device));
                    let d2 = y2.clone() - tt2.clone();
                    let ds = (y1 - y2) - (tt1 - tt2);
                    loss = loss + (d2.clone() * d2).sum() + (ds.clone() * ds).sum();
                }
                let lv: f32 = loss.clone().into_scalar::<f32>();
                check(lv as f64)?;
                let loss = loss.mul_scalar(loss_scale);
                let grads = GradientsParams::from_grads(loss.backward(), &*net);
                let old = std::mem::replace(net, net.clone());
                *net = optim.step(lr, old, grads);
                Ok(())
            }
        }
    }

    /// Validation predictions (degrees, the camera's axes) of frames `idx`; with
    /// `mirror_average`, each the mean of the plain and the mirrored one
    /// ([`crate::eval::mirror_mean`]).
    fn predict(
        &self,
        cfg: &HeadPoseNetConfig,
        store: &CropStore,
        idx: &[usize],
        mirror_average: bool,
    ) -> Result<Vec<[f64; 3]>> {
        let view = |mirror: bool| -> Result<Vec<[f64; 3]>> {
            Ok(match self {
                Learner::Fast { t, .. } => {
                    crate::eval::predict_frames_fast(t.engine(), cfg, store, idx, mirror, None)
                }
                Learner::Burn { net, device, .. } => {
                    predict_frames(&net.valid(), cfg, store, idx, mirror, device, None)?
                }
            })
        };
        let mut pred = view(false)?;
        if mirror_average {
            for (p, m) in pred.iter_mut().zip(view(true)?) {
                *p = crate::eval::mirror_mean(*p, m);
            }
        }
        Ok(store.to_camera(idx, pred))
    }

    /// The weights as a burn network (for saving).
    fn weights(&self) -> HeadPoseNet {
        match self {
            Learner::Fast { t, template, .. } => t.params.to_burn(template.clone()),
            Learner::Burn { net, .. } => net.valid(),
        }
    }

    /// Optimiser state into the run folder (beside last.bpk).
    fn save_state(&self, out: &Path) -> Result<()> {
        match self {
            Learner::Fast {
                state, template, ..
            } => {
                let moments = [
                    (&state.first, LAST_VELOCITY),
                    (&state.second, LAST_SECOND_MOMENT),
                ];
                for (m, file) in moments {
                    if let Some(m) = m {
                        save_module(m.to_burn(template.clone()), &out.join(file))?;
                    }
                }
                Ok(())
            }
            Learner::Burn { optim, .. } => {
                let tmp = out.join("last-optim.bpk.tmp");
                optim
                    .save(&tmp)
                    .map_err(|e| anyhow::anyhow!("{e}"))
                    .with_context(|| format!("saving optimiser state {}", tmp.display()))?;
                std::fs::rename(&tmp, out.join(LAST_OPTIM))?;
                Ok(())
            }
        }
    }

    /// Resume: the last epoch's weights and optimiser state, after `steps` steps.
    fn load_last(self, out: &Path, model: &HeadPoseNetConfig, steps: u64) -> Result<Self> {
        let load = |net: HeadPoseNet, f: &str| -> Result<HeadPoseNet> {
            net.try_load_file(out.join(f))
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("resuming from {}", out.join(f).display()))
        };
        Ok(match self {
            Learner::Burn {
                net,
                optim,
                ad,
                device,
            } => Learner::Burn {
                net: load(net, LAST)?,
                optim: optim
                    .load(out.join(LAST_OPTIM))
                    .map_err(|e| anyhow::anyhow!("{e}"))
                    .with_context(|| format!("resuming from {}", out.join(LAST_OPTIM).display()))?,
                ad,
                device,
            },
            Learner::Fast {
                optim, template, ..
            } => {
                let params = Params::from_burn(&load(template.clone(), LAST)?, model)?;
                // At least one step was taken, so the moments must be there: starting them
                // again from zero would silently change the run.
                let moment = |f: &str| -> Result<Option<Params>> {
                    Ok(Some(Params::from_burn(&load(template.clone(), f)?, model)?))
                };
                let state = OptimState {
                    first: moment(LAST_VELOCITY)?,
                    second: match optim.kind {
                        Optimizer::Adam => moment(LAST_SECOND_MOMENT)?,
                        Optimizer::Sgd => None,
                    },
                    steps,
                };
                Learner::Fast {
                    t: Trainee::new(params)?,
                    optim,
                    state,
                    template,
                }
            }
        })
    }
}

/// Predicted angles (degrees: pitch, yaw, roll) of frames `idx` without augmentation, of the
/// mirrored inputs where `mirror` is set (whatever side the network reads,
/// [`HeadPoseNetConfig::reads_mirrored`]) (the angles as predicted, in the crops' view frames
/// and not mapped back: [`CropStore::to_camera`] does that).
pub fn predict_frames(
    net: &HeadPoseNet,
    cfg: &HeadPoseNetConfig,
    store: &CropStore,
    idx: &[usize],
    mirror: bool,
    device: &Device,
    progress: Option<&ProgressBar>,
) -> Result<Vec<[f64; 3]>> {
    let mut out = Vec::with_capacity(idx.len());
    // A network of the other projector side reads every input flipped.
    let flip = mirror != cfg.reads_mirrored();
    for chunk in idx.chunks(128) {
        let inputs: Vec<f32> = chunk
            .par_iter()
            .flat_map_iter(|&i| store.input_view(i, flip))
            .collect();
        let x = batch_tensor(inputs, chunk.len(), device);
        let y = net.forward(x).into_data();
        let y = y
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("reading predictions: {e:?}"))?;
        for r in y.chunks_exact(3) {
            out.push(cfg.answer_for_input([r[0], r[1], r[2]]));
        }
        if let Some(pb) = progress {
            pb.inc(chunk.len() as u64);
        }
    }
    Ok(out)
}

/// Mean absolute error per angle, degrees.
pub fn mae(pred: &[[f64; 3]], store: &CropStore, idx: &[usize]) -> [f64; 3] {
    let mut s = [0.0; 3];
    for (p, &i) in pred.iter().zip(idx) {
        for k in 0..3 {
            s[k] += (p[k] - store.meta[i].angles[k] as f64).abs();
        }
    }
    s.map(|v| v / idx.len().max(1) as f64)
}

fn bar(len: u64, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix:>10} [{elapsed_precise}] {wide_bar} {pos}/{len} steps {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

fn compare_configs(old: &TrainConfig, new: &TrainConfig) -> Vec<String> {
    let (a, b) = (
        serde_json::to_value(old).unwrap_or_default(),
        serde_json::to_value(new).unwrap_or_default(),
    );
    let mut diffs = Vec::new();
    if let (Some(a), Some(b)) = (a.as_object(), b.as_object()) {
        for (k, va) in a {
            let vb = b.get(k).cloned().unwrap_or_default();
            if *va != vb {
                diffs.push(format!("{k}: {va} in the run, {vb} now"));
            }
        }
    }
    diffs
}

/// Train (or resume) a run. Returns the log; writes everything into `opts.out`.
pub fn train(cfg: &TrainConfig, opts: &TrainOptions) -> Result<TrainOutcome> {
    cfg.validate()?;
    // The device first: a backend that cannot start (no GPU adapter) fails before any file is
    // written.
    let device = opts.backend.device()?;
    // A run being resumed keeps the engine it started with (its optimiser state is that
    // engine's); a new run takes the backend's default.
    let previous_engine = std::fs::read(opts.out.join(RUN_INFO))
        .ok()
        .and_then(|b| serde_json::from_slice::<RunInfo>(&b).ok())
        .and_then(|i| <Engine as clap::ValueEnum>::from_str(&i.engine, false).ok());
    let engine = opts
        .engine
        .or(previous_engine)
        .unwrap_or_else(|| crate::eval::default_engine(opts.backend));
    if engine == Engine::Fast && opts.backend != BackendKind::Flex {
        bail!(
            "--engine fast is the CPU training engine: use it with --backend flex, or train with \
             --engine burn on {}",
            opts.backend.name()
        );
    }
    if engine == Engine::Burn && cfg.loss_through_decode() {
        bail!(
            "--loss-on angles with a --target other than euler runs on the fast CPU engine only \
             (--backend flex, --engine fast)"
        );
    }
    if engine == Engine::Burn && cfg.huber_deg.is_some() {
        bail!("--huber runs on the fast CPU engine only (--backend flex, --engine fast)");
    }
    if engine == Engine::Burn && cfg.angle_weights.is_some() {
        bail!("--angle-weights runs on the fast CPU engine only (--backend flex, --engine fast)");
    }
    if opts.progress {
        eprintln!(
            "backend: {}; training engine: {}",
            opts.backend.describe(&device),
            engine.name()
        );
    }
    let out = &opts.out;
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating run folder {}", out.display()))?;
    let data_abs: Vec<Source> = opts.data.iter().map(Source::canonical).collect();

    // Resume or start.
    let cfg_path = out.join(TRAIN_CONFIG);
    let mut log = TrainLog::default();
    if cfg_path.exists() {
        let old = TrainConfig::load(&cfg_path)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("reading {}", cfg_path.display()))?;
        let diffs = compare_configs(&old, cfg);
        if !diffs.is_empty() {
            bail!(
                "{} already holds a run with another configuration ({}); rerun with the same flags to \
                 resume it, or choose another --out",
                out.display(),
                diffs.join("; ")
            );
        }
        if let Ok(b) = std::fs::read(out.join(LOG)) {
            log = serde_json::from_slice(&b).context("reading log.json")?;
        }
        if let Ok(b) = std::fs::read(out.join(RUN_INFO)) {
            let info: RunInfo = serde_json::from_slice(&b).context("reading run.json")?;
            // Only a finished epoch leaves optimiser state behind that the other engine
            // could not read.
            if info.engine != engine.name() && !log.epochs.is_empty() {
                bail!(
                    "{} was trained with --engine {}: rerun with --engine {} to resume it (the \
                     optimiser state of one engine does not carry over to the other), or choose \
                     another --out",
                    out.display(),
                    info.engine,
                    info.engine
                );
            }
            if info.data != data_abs {
                bail!(
                    "{} was trained on {:?}, not on {:?}: rerun with the same --data to resume, or \
                     choose another --out",
                    out.display(),
                    info.data,
                    data_abs
                );
            }
        }
    }
    cfg.save(&cfg_path)
        .with_context(|| format!("writing {}", cfg_path.display()))?;
    cfg.model
        .save(out.join(MODEL_CONFIG))
        .with_context(|| format!("writing {}", out.join(MODEL_CONFIG).display()))?;

    // Data.
    let (store, skipped) = data::load_sources(
        &opts.data,
        Some(&out.join("data")),
        cfg.max_frames,
        opts.progress,
        opts.skip_corrupt,
        cfg.model.crop_geometry(),
        [0.0; 3],
        0.0,
        None,
    )?;
    if opts.progress && !skipped.is_empty() {
        eprintln!("left out {} corrupt or missing frames:", skipped.len());
        for s in skipped.iter().take(10) {
            eprintln!("  {}: {}", s.path.display(), s.reason);
        }
    }
    let (train_idx, val_idx, val_ids) = match &opts.val_identities {
        Some(ids) => data::split_by_identities(&store.meta, ids)?,
        None => {
            let mut split_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
            data::split_by_identity(&store.meta, cfg.val_fraction, &mut split_rng)?
        }
    };
    let info = RunInfo {
        data: data_abs,
        init: opts.init.clone(),
        skipped_frames: skipped.len(),
        train_frames: train_idx.len(),
        val_frames: val_idx.len(),
        val_identities: val_ids,
        center_offset_mm: store.median_center_offset(),
        backend: opts.backend.name().into(),
        engine: engine.name().into(),
        burn_version: "0.22.1".into(),
        preprocessing: "crop w = fx R / Z, h = fy R / Z around the head centre pixel, R = 300 mm; \
                        depth - Z clipped to +-150 mm; 64x64 area average over measured pixels; \
                        mean 0 / variance 1 over measured pixels, holes = normalised +150 mm (far)"
            .to_string()
            + match cfg.model.crop_geometry() {
                CropGeometry::Planar => "",
                CropGeometry::Tilt => {
                    "; in a view camera turned about x to look at the head centre (depth along \
                     its axis, labels in its axes: pitch shifted by the centre's elevation)"
                }
            },
        output_scale: match cfg.model.pose_target() {
            PoseTarget::Euler => format!(
                "outputs are (pitch, yaw, roll) degrees / {} (project convention, fanelli)",
                cfg.model.angle_scale_deg
            ),
            PoseTarget::RotationVector => format!(
                "outputs are the rotation vector (x, y, z; axis times angle) in degrees / {} \
                 (camera axes; decoded to fanelli pitch, yaw, roll)",
                cfg.model.angle_scale_deg
            ),
        },
    };
    write_json(&out.join(RUN_INFO), &info)?;

    let ad = device.clone().autodiff();
    let mut net = cfg.model.init_seeded(&ad, cfg.seed);
    if let Some(init) = &opts.init {
        net = load_init(net, &cfg.model, init, cfg.seed)?;
    }
    let mut learner = match engine {
        Engine::Fast => Learner::Fast {
            t: Trainee::new(Params::from_burn(&net, &cfg.model)?)?,
            optim: Optim::from_config(cfg),
            state: OptimState::default(),
            template: cfg.model.init(&device),
        },
        Engine::Burn => Learner::Burn {
            net,
            optim: cfg.burn_optimizer(),
            ad: ad.clone(),
            device: device.clone(),
        },
    };
    let start_epoch = log.epochs.len();
    if start_epoch > 0 {
        if start_epoch >= cfg.epochs {
            if opts.progress {
                eprintln!(
                    "{}: all {} epochs are done (best epoch {:?}); nothing to train",
                    out.display(),
                    cfg.epochs,
                    log.best_epoch
                );
            }
            return Ok(TrainOutcome { log, info });
        }
        // One optimiser step a batch, and an epoch is logged only once all of its steps are
        // taken, so the log's steps are the optimiser's (Adam's bias correction needs them).
        // The state files are written one after another before log.json, so an interruption
        // between them can leave them an epoch apart (as SGD's velocity and last.bpk always
        // could): a known limitation.
        let steps = log.epochs.iter().map(|e| e.steps as u64).sum();
        learner = learner.load_last(out, &cfg.model, steps)?;
        if opts.progress {
            eprintln!("resuming {} after epoch {start_epoch}", out.display());
        }
    }

    let train_angles: Vec<[f32; 3]> = train_idx.iter().map(|&i| store.meta[i].angles).collect();
    let mut sampler = PairSampler::new(train_angles, cfg.min_pair_diff_deg as f32);
    let bs = cfg.batch_size;

    let end_epoch = opts
        .stop_after
        .map_or(cfg.epochs, |n| (start_epoch + n).min(cfg.epochs));
    for epoch in start_epoch..end_epoch {
        let mut rng = ChaCha8Rng::seed_from_u64(
            cfg.seed ^ (epoch as u64 + 1).wrapping_mul(0x2545_F491_4F6C_DD1D),
        );
        // Batches of (anchor, partner) training indices; partner None in single mode. Both modes
        // put the same number of images through the network per epoch (2 x train frames).
        let batches: Vec<(Vec<usize>, Option<Vec<usize>>)> = if cfg.siamese {
            let pairs = sampler.epoch(&mut rng);
            if pairs.is_empty() {
                bail!(
                    "no training pair has all three angles {} degrees apart: lower --min-pair-diff \
                     or train with --no-siamese",
                    cfg.min_pair_diff_deg
                );
            }
            pairs
                .chunks(bs)
                .map(|c| {
                    (
                        c.iter().map(|p| train_idx[p.0]).collect(),
                        Some(c.iter().map(|p| train_idx[p.1]).collect()),
                    )
                })
                .collect()
        } else {
            let mut order: Vec<usize> = train_idx.iter().chain(train_idx.iter()).copied().collect();
            order.shuffle(&mut rng);
            order.chunks(bs).map(|c| (c.to_vec(), None)).collect()
        };
        let nb = batches.len();
        let pb = bar(nb as u64, opts.progress);
        pb.set_prefix(format!("epoch {}/{}", epoch + 1, cfg.epochs));
        let t0 = Instant::now();
        let (mut loss_sum, mut loss_n, mut images) = (0.0f64, 0usize, 0usize);
        let mut lr = cfg.lr_start;
        for (b, (a, p)) in batches.iter().enumerate() {
            lr = cfg.lr_at((epoch as f64 + b as f64 / nb as f64) / cfg.epochs as f64);
            let seed = rng.next_u64_compat();
            let n = a.len();
            images += if p.is_some() { 2 * n } else { n };
            let mut per_sample = 0.0;
            learner.step(cfg, &store, a, p.as_deref(), seed, lr, |total| {
                per_sample = total / n as f64;
                if per_sample.is_finite() {
                    Ok(())
                } else {
                    bail!(
                        "the loss diverged (non-finite) at epoch {} step {b}, lr {lr:.4}: lower \
                         --lr-start, use --loss-reduction mean, or clip gradients (--grad-clip)",
                        epoch + 1
                    )
                }
            })?;
            loss_sum += per_sample * n as f64;
            loss_n += n;
            pb.inc(1);
            if b % 4 == 0 {
                pb.set_message(format!(
                    "loss {:.4} lr {lr:.4} {:.0} img/s",
                    loss_sum / loss_n as f64,
                    images as f64 / t0.elapsed().as_secs_f64()
                ));
            }
        }
        let seconds = t0.elapsed().as_secs_f64();
        pb.finish_and_clear();

        // Validation on held-out identities, without augmentation.
        let pred = learner.predict(&cfg.model, &store, &val_idx, cfg.mirror_average())?;
        let m = mae(&pred, &store, &val_idx);
        let mean = (m[0] + m[1] + m[2]) / 3.0;
        let entry = EpochLog {
            epoch: epoch + 1,
            lr,
            train_loss: loss_sum / loss_n.max(1) as f64,
            val_mae_deg: m,
            val_mae_mean_deg: mean,
            samples_per_sec: images as f64 / seconds,
            seconds,
            steps: nb,
        };
        if opts.progress {
            eprintln!(
                "epoch {:>3}/{}: loss {:.5}  val MAE pitch {:.2} yaw {:.2} roll {:.2} (mean {:.2}) deg  \
                 {:.0} samples/s  lr {:.4}",
                epoch + 1,
                cfg.epochs,
                entry.train_loss,
                m[0],
                m[1],
                m[2],
                mean,
                entry.samples_per_sec,
                lr
            );
        }
        // Checkpoint: best first, then last + optimiser, then the log that marks the epoch done.
        let best = log.best_val_mae_mean_deg.is_none_or(|b| mean < b);
        let weights = learner.weights();
        if best {
            save_module(weights.clone(), &out.join(BEST))?;
            log.best_epoch = Some(epoch + 1);
            log.best_val_mae_mean_deg = Some(mean);
        }
        save_module(weights, &out.join(LAST))?;
        learner.save_state(out)?;
        log.epochs.push(entry);
        write_json(&out.join(LOG), &log)?;
        plot_curves(&out.join(CURVES), &log)?;
    }
    Ok(TrainOutcome { log, info })
}

/// A model named as a run folder (its best.bpk) or a .bpk file: the folder holding its
/// model.json (and run.json, and the crop cache), and the weights file. What `--init` and
/// `--model` both accept.
pub fn run_paths(model: &Path) -> (PathBuf, PathBuf) {
    if model.is_dir() {
        (model.to_path_buf(), model.join(BEST))
    } else {
        (
            model.parent().map(Path::to_path_buf).unwrap_or_default(),
            model.to_path_buf(),
        )
    }
}

/// The architecture of the run (or .bpk beside a model.json) that `--init` starts from, so a
/// warm restart or fine-tune of a non-default network needs no architecture flags.
pub fn init_model_config(init: &Path) -> Result<HeadPoseNetConfig> {
    let cfg_path = run_paths(init).0.join(MODEL_CONFIG);
    HeadPoseNetConfig::load(&cfg_path)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("reading {} (the model to start from)", cfg_path.display()))
}

/// Noise on a widened network's new units, in units of their layer's weight standard deviation:
/// they start as noisy copies of trained units, as different from them as from each other (their
/// outgoing weights start at zero, so the noise does not change what the network computes).
pub const WIDEN_NOISE: f32 = 1.0;

/// Start weights for fine-tuning: `init` is a run folder (its best.bpk) or a .bpk file; the
/// model.json beside it must describe the same network, or a narrower one, which is widened to
/// this run's widths keeping its function ([`Params::widened_to`], noise [`WIDEN_NOISE`] drawn
/// from `seed`).
fn load_init(
    net: HeadPoseNet,
    model: &HeadPoseNetConfig,
    init: &Path,
    seed: u64,
) -> Result<HeadPoseNet> {
    let theirs = init_model_config(init)?;
    let (dir, file) = run_paths(init);
    let load = |net: HeadPoseNet| {
        net.try_load_file(&file)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("loading start weights {}", file.display()))
    };
    if theirs.same_network(model) {
        return load(net);
    }
    if !theirs.widens_to(model) {
        bail!(
            "{} describes another network than this run's ({theirs:?} against {model:?}): \
             fine-tune with the same model settings, or wider ones",
            dir.join(MODEL_CONFIG).display()
        );
    }
    let device = net.conv1.weight.val().device();
    let narrow = load(theirs.init(&device))?;
    let wide = Params::from_burn(&narrow, &theirs)?.widened_to(model, WIDEN_NOISE, seed)?;
    Ok(wide.to_burn(net))
}

/// Training loss and validation MAE per epoch.
pub fn plot_curves(path: &Path, log: &TrainLog) -> Result<()> {
    let ep = |f: &dyn Fn(&EpochLog) -> f64| -> Vec<(f64, f64)> {
        log.epochs.iter().map(|e| (e.epoch as f64, f(e))).collect()
    };
    let panels = [
        Panel {
            title: "training loss per sample (log)",
            x_label: "epoch",
            series: vec![Series {
                name: "loss",
                points: ep(&|e| e.train_loss),
            }],
            log_y: true,
            dots: false,
            bar_width: None,
        },
        Panel {
            title: "validation MAE, degrees",
            x_label: "epoch",
            series: vec![
                Series {
                    name: "pitch",
                    points: ep(&|e| e.val_mae_deg[0]),
                },
                Series {
                    name: "yaw",
                    points: ep(&|e| e.val_mae_deg[1]),
                },
                Series {
                    name: "roll",
                    points: ep(&|e| e.val_mae_deg[2]),
                },
            ],
            log_y: false,
            dots: false,
            bar_width: None,
        },
    ];
    save_panels(path, &panels, 2, 560, 360)
}

/// `rand` 0.9's `next_u64` lives on `RngCore`; this keeps the call site short.
trait NextU64 {
    fn next_u64_compat(&mut self) -> u64;
}

impl NextU64 for ChaCha8Rng {
    fn next_u64_compat(&mut self) -> u64 {
        rand::RngCore::next_u64(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::FrameMeta;

    #[test]
    fn mirror_flags_follow_the_probability_and_the_seed() {
        assert!(mirror_flags(64, None, 1).iter().all(|m| !m));
        assert!(mirror_flags(64, Some(0.0), 1).iter().all(|m| !m));
        assert!(mirror_flags(64, Some(1.0), 1).iter().all(|&m| m));
        let a = mirror_flags(10_000, Some(0.5), 7);
        assert_eq!(
            a,
            mirror_flags(10_000, Some(0.5), 7),
            "the same seed, the same flips"
        );
        assert_ne!(
            a,
            mirror_flags(10_000, Some(0.5), 8),
            "another batch, other flips"
        );
        let share = a.iter().filter(|&&m| m).count() as f64 / a.len() as f64;
        assert!((0.47..0.53).contains(&share), "{share}");
        let quarter = mirror_flags(10_000, Some(0.25), 7);
        let share = quarter.iter().filter(|&&m| m).count() as f64 / 1e4;
        assert!((0.22..0.28).contains(&share), "{share}");
    }

    #[test]
    fn a_flipped_input_gets_the_mirrored_label_and_the_others_stay() {
        let px = INPUT_SIZE * INPUT_SIZE;
        let angles = [[10.0, 40.0, -20.0], [-5.0, -60.0, 30.0], [25.0, 5.0, 45.0]];
        let store = CropStore {
            meta: angles
                .iter()
                .enumerate()
                .map(|(k, a)| FrameMeta {
                    dataset: 0,
                    id: k as u64,
                    identity: k as u32,
                    angles: *a,
                    center_offset_mm: 0.0,
                    ray: [0.0, 0.0],
                })
                .collect(),
            ..CropStore::default()
        };
        let idx = [0, 1, 2];
        let flip = [true, false, true];
        let cfg = TrainConfig::new();
        let t = target_rows(&store, &idx, &flip, &cfg);
        for (k, row) in t.iter().enumerate() {
            let a = store.view_angles(k);
            let want = if flip[k] { [a[0], -a[1], -a[2]] } else { a };
            assert_eq!(*row, cfg.loss_target(want), "frame {k}");
        }
        // Inputs: a left-right gradient per row, so a flip is visible everywhere.
        let x: Vec<f32> = (0..3 * px)
            .map(|i| ((i % INPUT_SIZE) as f32) + 100.0 * (i / px) as f32)
            .collect();
        let y = mirror_rows(x.clone(), &flip);
        for k in 0..3 {
            let (xk, yk) = (&x[k * px..(k + 1) * px], &y[k * px..(k + 1) * px]);
            if flip[k] {
                assert_eq!(
                    yk,
                    crate::preprocess::mirror_input(xk, INPUT_SIZE).as_slice()
                );
                assert_ne!(yk, xk);
            } else {
                assert_eq!(yk, xk);
            }
        }
        assert_eq!(
            mirror_rows(y, &flip),
            x,
            "flipping twice gives the inputs back"
        );
    }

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
}
