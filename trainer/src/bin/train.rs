//! `train`: train the paper's network (Siamese by default) on generated dataset folders.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Parser;
use headpose_train::data::AugmentConfig;
use headpose_train::train::{LossReduction, LrSchedule, TrainOptions, train};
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
    /// Fine-tune on a real dataset (only `biwi` is planned; not built yet).
    #[arg(long, value_name = "DATASET")]
    finetune: Option<String>,
    /// Biwi Kinect Head Pose root folder, for --finetune biwi.
    #[arg(long, value_name = "DIR")]
    biwi_root: Option<PathBuf>,
    /// Dataset folder written by `gen` (repeat for several).
    #[arg(long = "data", value_name = "DIR", required = true)]
    data: Vec<PathBuf>,
    /// Run folder (created; an existing run with the same configuration is resumed).
    #[arg(long, value_name = "RUN")]
    out: PathBuf,
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    /// Train the single-network baseline (no Siamese loss) on the same data and budget.
    #[arg(long)]
    no_siamese: bool,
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
    /// Clip each parameter's gradient to this L2 norm (0 = no clipping).
    #[arg(long, default_value_t = 1.0)]
    grad_clip: f64,
    /// Siamese pairs need all three angles at least this far apart, degrees.
    #[arg(long, default_value_t = 30.0)]
    min_pair_diff: f64,
    /// Share of identities held out for validation (split by identity, never by frame).
    #[arg(long, default_value_t = 0.15)]
    val_fraction: f64,
    /// Turn augmentation off (patches, noise, crop jitter).
    #[arg(long)]
    no_augment: bool,
    #[arg(long, value_enum, default_value_t = BackendKind::Flex)]
    backend: BackendKind,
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
    if let Some(ds) = &a.finetune {
        if ds != "biwi" {
            bail!("--finetune {ds}: only `biwi` is planned");
        }
        if a.biwi_root.is_none() {
            bail!("--finetune biwi needs --biwi-root DIR (the Biwi Kinect Head Pose folder)");
        }
        bail!("Biwi fine-tuning is not built yet (a later issue); train with --synthetic for now");
    }
    if !a.synthetic {
        bail!("say what to train on: --synthetic (generated folders given with --data)");
    }
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .ok();
    }
    let augment = if a.no_augment {
        AugmentConfig::none()
    } else {
        AugmentConfig::new()
    };
    let cfg = TrainConfig::new()
        .with_model(HeadPoseNetConfig::new())
        .with_augment(augment)
        .with_epochs(a.epochs)
        .with_batch_size(a.batch_size)
        .with_lr_start(a.lr_start)
        .with_lr_end(a.lr_end)
        .with_lr_schedule(a.lr_schedule)
        .with_loss_reduction(a.loss_reduction)
        .with_siamese(!a.no_siamese)
        .with_min_pair_diff_deg(a.min_pair_diff)
        .with_val_fraction(a.val_fraction)
        .with_seed(a.seed)
        .with_grad_clip_norm((a.grad_clip > 0.0).then_some(a.grad_clip))
        .with_max_frames(a.max_frames);
    let opts = TrainOptions {
        data: a.data,
        out: a.out.clone(),
        backend: a.backend,
        progress: !a.quiet,
        stop_after: a.stop_after,
    };
    let outcome = train(&cfg, &opts)?;
    if let (Some(e), Some(m)) = (outcome.log.best_epoch, outcome.log.best_val_mae_mean_deg) {
        println!(
            "best epoch {e}: validation MAE {m:.2} degrees (mean of pitch, yaw, roll) on {} frames \
             of held-out identities; weights in {}",
            outcome.info.val_frames,
            a.out.join("best.bpk").display()
        );
    }
    Ok(())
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
