//! `train`'s work once its command line is read into a [`TrainConfig`]: one run, or (with
//! `--finetune biwi`) a run pre-trained on generated data and then fine-tuned on Biwi with the
//! paper's protocol, validated on whole held-out subjects; and the line that reports each.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use headpose_realdata::biwi::{self, BiwiDataset, validation_split};

use crate::data::Source;
use crate::train::{TrainConfig, TrainOptions, TrainOutcome, train};

/// Where to get Biwi, for the message when it is missing.
const GET_BIWI: &str = "the Biwi Kinect Head Pose database is not redistributable: download \
    kinect_head_pose_db.tgz from https://data.vision.ee.ethz.ch/cvl/gfanelli/head_pose/head_forest.html \
    (non-commercial research licence), unpack it and pass --biwi-root PATH/hpdb (or set BIWI_ROOT); \
    `gen --layout biwi` writes a synthetic folder in the same layout for trying the pipeline";

/// `train --finetune biwi`'s own settings.
#[derive(Debug, Clone)]
pub struct Finetune {
    /// The Biwi root (`--biwi-root`).
    pub biwi_root: Option<PathBuf>,
    /// The run to fine-tune (`--init`); `None`: one pre-trained here into `RUN/pretrain`.
    pub init: Option<PathBuf>,
    pub epochs: usize,
    pub lr_start: f64,
    pub lr_end: f64,
}

/// Train one run and report it.
pub fn train_and_report(cfg: &TrainConfig, opts: &TrainOptions) -> Result<()> {
    let outcome = train(cfg, opts)?;
    report(&outcome, &opts.out);
    Ok(())
}

/// Fine-tune on Biwi: the paper's protocol (train on all sequences but 11 and 12), validated on
/// whole held-out subjects, from `f.init` or from a run pre-trained first on what `synthetic`
/// gives (called only then, so that its errors come after Biwi's). `base` holds the options
/// both runs share; the fine-tuned run goes to `base.out`.
pub fn finetune_biwi(
    cfg: &TrainConfig,
    base: &TrainOptions,
    f: &Finetune,
    synthetic: impl Fn() -> Result<TrainOptions>,
) -> Result<()> {
    let root = f
        .biwi_root
        .clone()
        .with_context(|| format!("--finetune biwi needs --biwi-root DIR: {GET_BIWI}"))?;
    if !root.exists() {
        bail!("--biwi-root {} does not exist: {GET_BIWI}", root.display());
    }
    let biwi = BiwiDataset::open(&root)
        .with_context(|| format!("opening the Biwi dataset at {}", root.display()))?;
    let split = biwi.protocol_split();
    if split.train.len() < 2 {
        bail!(
            "{} has {} training sequences (all but 11 and 12; found {:?}): fine-tuning needs at \
             least two subjects, one of them held out for validation",
            root.display(),
            split.train.len(),
            biwi.sequence_ids()
        );
    }
    let val = validation_split(&split.train, cfg.val_fraction);
    let start = match &f.init {
        Some(init) => init.clone(),
        None => {
            let pre = TrainOptions {
                out: base.out.join("pretrain"),
                ..synthetic()?
            };
            if base.progress {
                eprintln!("pre-training on synthetic data into {}", pre.out.display());
            }
            let outcome = train(cfg, &pre)?;
            report(&outcome, &pre.out);
            if base.stop_after.is_some() && outcome.log.epochs.len() < cfg.epochs {
                return Ok(());
            }
            pre.out
        }
    };
    let ft_cfg = cfg
        .clone()
        .with_epochs(f.epochs)
        .with_lr_start(f.lr_start)
        .with_lr_end(f.lr_end)
        .with_max_frames(None);
    let mut sequences = [val.train.clone(), val.test.clone()].concat();
    sequences.sort_unstable();
    let val_ids: Vec<u32> = val
        .test
        .iter()
        .map(|&s| biwi::dataset::identity(Some(s)))
        .collect();
    if base.progress {
        eprintln!(
            "fine-tuning on Biwi sequences {:?}, validating on {:?} (test sequences {:?} untouched)",
            val.train, val.test, split.test
        );
    }
    let ft = TrainOptions {
        data: vec![Source::Biwi {
            biwi: root,
            sequences: Some(sequences),
        }],
        init: Some(start),
        val_identities: Some(val_ids),
        ..base.clone()
    };
    let outcome = train(&ft_cfg, &ft)?;
    report(&outcome, &base.out);
    Ok(())
}

/// The line that reports a finished run: its best epoch, validation MAE and weights file.
pub fn report(outcome: &TrainOutcome, out: &Path) {
    if let (Some(e), Some(m)) = (outcome.log.best_epoch, outcome.log.best_val_mae_mean_deg) {
        println!(
            "best epoch {e}: validation MAE {m:.2} degrees (mean of pitch, yaw, roll) on {} frames \
             of held-out identities; weights in {}",
            outcome.info.val_frames,
            out.join("best.bpk").display()
        );
    }
}
