//! The training loop (hand-written: burn-train is not used), checkpoints, resume, the JSON log
//! and the curves: [`train`] writes a run folder ([`crate::run`] says what is in it) and
//! resumes one that an interruption left behind.
//!
//! - [`config`]: what defines a run ([`TrainConfig`]) and the optimisers built from it;
//! - [`learner`]: what takes the steps, burn's autodiff or the fast CPU engine, and the batches
//!   they see.
//!
//! The run folder's names, the run's record and the frame predictions that validation shares
//! with `eval` lived here first; their old paths below keep working.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::config::Config;
use burn::module::Module;
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::backend::BackendKind;
use crate::data::{self, CropStore, PairSampler, Source};
use crate::engine::{Engine, Optim, OptimState, Params, Trainee, default_engine};
use crate::model::{HeadPoseNet, HeadPoseNetConfig, PoseTarget};
use crate::plot::{Panel, Series, save_panels};
use crate::preprocess::CropGeometry;
use crate::run::{save_module, write_json};
use learner::Learner;

pub mod config;
pub mod learner;

pub use crate::engine::{ADAM_BETA_2, ADAM_EPSILON, Optimizer};
pub use crate::frames::{batch_tensor, predict_frames};
pub use crate::run::{
    BEST, CURVES, LAST, LAST_OPTIM, LAST_SECOND_MOMENT, LAST_VELOCITY, LOG, MODEL_CONFIG, RUN_INFO,
    RunInfo, TRAIN_CONFIG, init_model_config, run_paths,
};
pub use config::{AngleWeights, LossOn, LossReduction, LrSchedule, TrainConfig};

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
    /// ([`default_engine`]: the fast CPU engine on flex, burn on GPUs). A run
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
        .unwrap_or_else(|| default_engine(opts.backend));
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
