//! `train`: train the paper's network (Siamese by default) on generated dataset folders.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Parser;
use headpose_train::cli::train::{Finetune, finetune_biwi, train_and_report};
use headpose_train::data::{AugmentConfig, Source};
use headpose_train::engine::Engine;
use headpose_train::model::PoseTarget;
use headpose_train::preprocess::CropGeometry;
use headpose_train::train::{
    AngleWeights, LossOn, LossReduction, LrSchedule, Optimizer, TrainOptions, init_model_config,
};
use headpose_train::{BackendKind, HeadPoseNetConfig, TrainConfig};

/// Train the Siamese head-pose CNN of Venturelli et al. (VISAPP 2017) on depth frames.
///
/// Rerunning the same command resumes an interrupted run from its last finished epoch.
/// The run folder receives train.json, model.json, best.bpk (lowest validation MAE),
/// last.bpk + last-optim.bpk (resume), log.json, run.json and curves.png.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Train on generated (synthetic) dataset folders given with --data.
    #[arg(long)]
    synthetic: bool,
    /// Then fine-tune on a real dataset: `biwi` (the Biwi sequences other than the test
    /// sequences 11 and 12, validated on held-out subjects). The pre-trained run goes to
    /// RUN/pretrain, the fine-tuned one to RUN.
    #[arg(long, value_name = "DATASET", value_parser = ["biwi"])]
    finetune: Option<String>,
    /// Biwi Kinect Head Pose root (hpdb/, or a folder of NN/ sequences), for --finetune biwi.
    /// A `gen --layout biwi` folder works too.
    #[arg(long, value_name = "DIR", env = "BIWI_ROOT")]
    biwi_root: Option<PathBuf>,
    /// Start from this run's weights (its best.bpk, or a .bpk beside its model.json). With
    /// --finetune: fine-tune it instead of pre-training here. With --synthetic alone: train it
    /// further on --data with this command's schedule (a warm restart, e.g. a lower
    /// --lr-start for more epochs of a finished run). With --filters, --features or --hidden
    /// above the run's, its network is widened first, keeping what it computes (each new unit
    /// a noisy copy of a trained one whose outgoing weights start at zero).
    #[arg(long, value_name = "RUN")]
    init: Option<PathBuf>,
    /// Epochs of fine-tuning.
    #[arg(long, default_value_t = 10)]
    finetune_epochs: usize,
    /// Learning rate at the start of fine-tuning (decayed like the pre-training's to
    /// --finetune-lr-end).
    #[arg(long, default_value_t = 0.01)]
    finetune_lr_start: f64,
    #[arg(long, default_value_t = 0.0001)]
    finetune_lr_end: f64,
    /// Leave out real frames whose files are missing or corrupt (counted in run.json)
    /// instead of stopping at the first.
    #[arg(long)]
    skip_corrupt: bool,
    /// Dataset folder written by `gen` (repeat for several); needed with --synthetic.
    #[arg(long = "data", value_name = "DIR")]
    data: Vec<PathBuf>,
    /// Run folder (created; an existing run with the same configuration is resumed).
    #[arg(long, value_name = "RUN")]
    out: PathBuf,
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    /// Train the single-network baseline (no Siamese loss) on the same data and budget.
    #[arg(long)]
    no_siamese: bool,
    /// Filters of the four small convolutions (the paper's 30) [default: 30, or the --init
    /// run's]. A wider network than the paper's: for measuring whether capacity limits it.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=512))]
    filters: Option<u16>,
    /// Filters of the last convolution, the feature vector (the paper's 120) [default: 120, or
    /// the --init run's].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=2048))]
    features: Option<u16>,
    /// Units of the hidden fully connected layer (the paper's 84) [default: 84, or the --init
    /// run's].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=2048))]
    hidden: Option<u16>,
    /// What the network regresses [default: euler, the paper's; or the --init run's]:
    /// `rotation-vector` (axis times angle) has no pitch-roll coupling at high yaw and is
    /// decoded to the same Euler angles. Switching with --init keeps the output layer's weights,
    /// which near the frontal pose mean about the same for both.
    #[arg(long, value_enum, value_name = "TARGET")]
    target: Option<PoseTarget>,
    /// Which camera the input is cropped in [default: planar, the paper's; or the --init run's]:
    /// `tilt` turns a virtual camera about the camera's x axis to look at the head centre, so a
    /// head high or low in the image is seen from the front, and labels the frame in its axes
    /// (an exact pitch shift; predictions are turned back into the camera's axes).
    #[arg(long, value_enum, value_name = "GEOMETRY")]
    crop: Option<CropGeometry>,
    /// Take the loss on the outputs (the paper's) or on the Euler angles decoded from them:
    /// with --target rotation-vector, `angles` scores the smooth outputs on the per-angle metric
    /// (fast CPU engine only).
    #[arg(long, value_enum, default_value_t = LossOn::Outputs)]
    loss_on: LossOn,
    /// Huber's penalty instead of the paper's squared error on every residual (L_cnn1, L_cnn2
    /// and L_siam alike): quadratic up to DEG degrees, linear beyond, so frames with large
    /// errors pull no harder than one DEG off (fast CPU engine only).
    #[arg(long, value_name = "DEG")]
    huber: Option<f64>,
    /// Weigh each angle's squared error in the loss (every term alike), in the order of eval's
    /// tables: pitch, roll, yaw [default: 1,1,1, the paper's]. The network cannot fit every
    /// pose, so this moves its accuracy between the angles: e.g. 1.2,1.4,0.4 gives yaw's room
    /// under a goal to roll (fast CPU engine only).
    #[arg(long, value_name = "P,R,Y")]
    angle_weights: Option<String>,
    /// Flip this share of the training pairs left-right, their labels mirrored (pitch, -yaw,
    /// -roll), and validate on the mean of each frame's plain and mirrored answers: trains the
    /// network for `eval --mirror-average` (not in the paper; used with --no-augment too). At 1
    /// the network learns the other projector side only: eval and predict give it every frame
    /// mirrored, and `eval --ensemble` averages it with a plain one.
    #[arg(long, value_name = "P")]
    mirror_prob: Option<f64>,
    #[arg(long, default_value_t = 42)]
    seed: u64,
    /// Use at most N frames of each dataset folder (evenly spaced).
    #[arg(long, value_name = "N")]
    max_frames: Option<usize>,
    #[arg(long, default_value_t = 64)]
    batch_size: usize,
    #[arg(long, default_value_t = 0.1)]
    lr_start: f64,
    #[arg(long, default_value_t = 0.001)]
    lr_end: f64,
    #[arg(long, value_enum, default_value_t = LrSchedule::Exponential)]
    lr_schedule: LrSchedule,
    /// `sum` is the paper's loss; `mean` divides by the batch size (the sum diverges at lr 0.1).
    #[arg(long, value_enum, default_value_t = LossReduction::Mean)]
    loss_reduction: LossReduction,
    /// The optimiser: `sgd` (the paper's, with --momentum) or `adam` (beta_1 = --momentum,
    /// beta_2 0.999, epsilon 1e-8; its rates are per-weight steps, far smaller than SGD's: a
    /// trained run fine-tunes at 1e-5 to 3e-5 as SGD does at 3e-4 to 2e-3, see
    /// docs/experiments.md, "Loss and optimiser"; above 0.001 it is refused). Both clip the
    /// same way (--grad-clip) and add --weight-decay to the gradient (L2, not AdamW's decoupled
    /// decay), which Adam then divides by the gradient's running size like the rest of it.
    #[arg(long, value_enum, default_value_t = Optimizer::Sgd)]
    optimizer: Optimizer,
    /// SGD's momentum, Adam's beta_1.
    #[arg(long, default_value_t = 0.9)]
    momentum: f64,
    /// L2 weight decay, added to the gradient (the paper's 5e-4, with SGD). On the paper's small network its penalty
    /// ends as large as the loss itself (SZ2: 5e-4 / 2 * |w|^2 = 0.0103 against a training
    /// loss of 0.0108), so it holds the fit back; see docs/experiments.md, "Weight decay".
    #[arg(long, default_value_t = 5e-4, value_name = "W")]
    weight_decay: f64,
    /// Clip each parameter's gradient to this L2 norm (0 = no clipping).
    #[arg(long, default_value_t = 1.0)]
    grad_clip: f64,
    /// Siamese pairs need all three angles at least this far apart, degrees.
    #[arg(long, default_value_t = 30.0)]
    min_pair_diff: f64,
    /// Share of identities held out for validation (split by identity, never by frame).
    #[arg(long, default_value_t = 0.15)]
    val_fraction: f64,
    /// Turn augmentation off (patches, noise, crop jitter); overrides the flags below.
    #[arg(long)]
    no_augment: bool,
    /// Probability of the paper's patch augmentation per sample (a sub-window at a corner, a
    /// side or the centre, resized back) [default: the run config's, see docs/guide.md].
    #[arg(long, value_name = "P")]
    patch_prob: Option<f64>,
    /// Smallest patch side as a fraction of the crop side.
    #[arg(long, value_name = "F")]
    patch_min: Option<f64>,
    /// Crop-centre jitter, mm on the head plane (uniform in +-this, x and y).
    #[arg(long, value_name = "MM")]
    center_jitter: Option<f64>,
    /// Crop-size jitter, a fraction (uniform in +-this).
    #[arg(long, value_name = "F")]
    scale_jitter: Option<f64>,
    /// Gaussian depth noise added to the crop: sigma uniform in [0, this] mm.
    #[arg(long, value_name = "MM")]
    aug_noise: Option<f64>,
    #[arg(long, value_enum, default_value_t = BackendKind::Flex)]
    backend: BackendKind,
    /// What computes the training steps: `fast` (the hand-written CPU forward and backward of
    /// `headpose_train::fasttrain`, the default with `--backend flex`: burn's gradients, 5-6x
    /// faster as measured in docs/BENCHMARKS.md) or `burn` (burn's autodiff on --backend, the default
    /// on GPU backends). A run resumes only with the engine it started with.
    #[arg(long, value_enum)]
    engine: Option<Engine>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Stop after N epochs in this invocation (rerun the same command to continue).
    #[arg(long, value_name = "N")]
    stop_after: Option<usize>,
    /// No progress bars or per-epoch lines.
    #[arg(long)]
    quiet: bool,
}

fn run(a: Args) -> Result<()> {
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .ok();
    }
    let augment = if a.no_augment {
        AugmentConfig::none()
    } else {
        let d = AugmentConfig::new();
        // A flag's value, or the default, checked against its range.
        let pick = |name: &str, flag: Option<f64>, default: f64, (lo, hi): (f64, f64)| {
            let v = flag.unwrap_or(default);
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(anyhow::anyhow!("--{name} {v}: must lie in [{lo}, {hi}]"))
            }
        };
        AugmentConfig::new()
            .with_patch_prob(pick("patch-prob", a.patch_prob, d.patch_prob, (0.0, 1.0))?)
            .with_patch_min(pick("patch-min", a.patch_min, d.patch_min, (0.25, 1.0))?)
            .with_center_jitter_mm(pick(
                "center-jitter",
                a.center_jitter,
                d.center_jitter_mm,
                (0.0, 150.0),
            )?)
            .with_scale_jitter(pick(
                "scale-jitter",
                a.scale_jitter,
                d.scale_jitter,
                (0.0, 0.5),
            )?)
            .with_noise_mm(pick("aug-noise", a.aug_noise, d.noise_mm, (0.0, 100.0))?)
    };
    // The paper's network, or the one --init starts from; then the architecture flags.
    let mut model = match &a.init {
        Some(init) => init_model_config(init)?,
        None => HeadPoseNetConfig::new(),
    };
    for (flag, field) in [
        (a.filters, &mut model.filters),
        (a.features, &mut model.features),
        (a.hidden, &mut model.hidden),
    ] {
        if let Some(n) = flag {
            *field = n as usize;
        }
    }
    if let Some(t) = a.target {
        model.target = Some(t);
    }
    if let Some(c) = a.crop {
        model.crop = Some(c);
    }
    // What side the network reads follows this run's pairs, not the side of the run it starts
    // from; absent when plain, as in every model.json written before it.
    model.mirrored = (a.mirror_prob == Some(1.0)).then_some(true);
    let angle_weights = match &a.angle_weights {
        None => None,
        Some(s) => {
            let [pitch, roll, yaw] = headpose_train::args::numbers::<3>(s, "--angle-weights")?;
            Some(AngleWeights { pitch, roll, yaw })
        }
    };
    let cfg = TrainConfig::new()
        .with_model(model)
        .with_augment(augment)
        .with_epochs(a.epochs)
        .with_batch_size(a.batch_size)
        .with_lr_start(a.lr_start)
        .with_lr_end(a.lr_end)
        .with_lr_schedule(a.lr_schedule)
        .with_weight_decay(a.weight_decay)
        .with_loss_reduction(a.loss_reduction)
        .with_siamese(!a.no_siamese)
        .with_min_pair_diff_deg(a.min_pair_diff)
        .with_val_fraction(a.val_fraction)
        .with_seed(a.seed)
        .with_grad_clip_norm((a.grad_clip > 0.0).then_some(a.grad_clip))
        .with_max_frames(a.max_frames)
        // The default stays absent in train.json, so runs written before the flag still resume.
        .with_loss_on((a.loss_on != LossOn::Outputs).then_some(a.loss_on))
        .with_huber_deg(a.huber)
        .with_angle_weights(angle_weights)
        .with_mirror_prob(a.mirror_prob)
        .with_momentum(a.momentum)
        // The default stays absent in train.json, as --loss-on's.
        .with_optimizer((a.optimizer != Optimizer::Sgd).then_some(a.optimizer));
    let base = TrainOptions {
        out: a.out.clone(),
        backend: a.backend,
        engine: a.engine,
        progress: !a.quiet,
        stop_after: a.stop_after,
        skip_corrupt: a.skip_corrupt,
        ..TrainOptions::default()
    };
    let synthetic = || -> Result<TrainOptions> {
        if !a.synthetic {
            bail!(
                "say what to train on: --synthetic --data DIR (generated folders){}",
                if a.finetune.is_some() {
                    ", or --init RUN to fine-tune an existing run"
                } else {
                    ""
                }
            );
        }
        if a.data.is_empty() {
            bail!("--synthetic needs --data DIR (a folder written by `gen`; repeat for several)");
        }
        Ok(TrainOptions {
            data: a.data.iter().cloned().map(Source::from).collect(),
            ..base.clone()
        })
    };
    let Some(_biwi) = &a.finetune else {
        let opts = TrainOptions {
            init: a.init.clone(),
            ..synthetic()?
        };
        return train_and_report(&cfg, &opts);
    };
    let finetune = Finetune {
        biwi_root: a.biwi_root.clone(),
        init: a.init.clone(),
        epochs: a.finetune_epochs,
        lr_start: a.finetune_lr_start,
        lr_end: a.finetune_lr_end,
    };
    finetune_biwi(&cfg, &base, &finetune, synthetic)
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("train: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
