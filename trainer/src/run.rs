//! The run folder: what `train` writes where, the run's record ([`RunInfo`]), and a trained
//! network loaded from a run folder, a `.bpk` file or the network built into the binaries
//! ([`Trained`]). Everything that reads or writes a run's files by name goes through here, so
//! `train`, `eval` and `predict` cannot disagree about them.
//!
//! Run folder layout (`train --out RUN`):
//! - `train.json`: the [`TrainConfig`](crate::train::TrainConfig) (with the model config
//!   inside);
//! - `model.json`: the [`HeadPoseNetConfig`], saved with the weights;
//! - `best.bpk`: weights of the epoch with the lowest validation MAE (burnpack);
//! - `last.bpk` and the optimiser state, `last-velocity.bpk` (and Adam's
//!   `last-second-moment.bpk`; the fast engine) or `last-optim.bpk` (burn's): the latest
//!   epoch's weights and optimiser state (resume);
//! - `log.json`: per-epoch loss, validation MAE, samples per second
//!   ([`TrainLog`](crate::train::TrainLog));
//! - `run.json`: data folders, split, preprocessing ([`RunInfo`]);
//! - `curves.png`: loss and validation MAE per epoch;
//! - `data/crops-*.bin`: the preprocessed crop cache.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::config::Config;
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::backend::BackendKind;
use crate::combine::Combine;
use crate::data::Source;
use crate::engine::{Engine, FastNet, default_engine};
use crate::frames::{batch_tensor, mirror_mean, unmirror};
use crate::model::{HeadPoseNet, HeadPoseNetConfig};
use crate::preprocess;

/// The run's [`TrainConfig`](crate::train::TrainConfig).
pub const TRAIN_CONFIG: &str = "train.json";
/// The network's [`HeadPoseNetConfig`], beside every weights file.
pub const MODEL_CONFIG: &str = "model.json";
/// The weights of the epoch with the lowest validation MAE: what `--model RUN` loads.
pub const BEST: &str = "best.bpk";
/// The latest epoch's weights (resume).
pub const LAST: &str = "last.bpk";
/// burn's optimiser state (`--engine burn`; resume).
pub const LAST_OPTIM: &str = "last-optim.bpk";

/// The fast engine's optimiser state: SGD's velocity or Adam's first moment, stored as a
/// network record.
pub const LAST_VELOCITY: &str = "last-velocity.bpk";
/// Adam's second moment on the fast engine, beside [`LAST_VELOCITY`].
pub const LAST_SECOND_MOMENT: &str = "last-second-moment.bpk";
/// The per-epoch log ([`TrainLog`](crate::train::TrainLog)).
pub const LOG: &str = "log.json";
/// The run's record ([`RunInfo`]).
pub const RUN_INFO: &str = "run.json";
/// Loss and validation MAE per epoch, drawn after every epoch.
pub const CURVES: &str = "curves.png";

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
    /// What computed the training steps: `fast` (the CPU training engine,
    /// [`crate::engine::Trainee`]) or `burn` (burn's autodiff on `backend`). Runs from before the
    /// fast engine used burn.
    #[serde(default = "burn_engine")]
    pub engine: String,
    pub burn_version: String,
    pub preprocessing: String,
    pub output_scale: String,
}

fn burn_engine() -> String {
    "burn".into()
}

/// Write `v` as pretty JSON, through a temporary file, so that an interrupted run never leaves
/// half a file.
pub(crate) fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(v)?)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// Save `net`'s weights as a burnpack record, through a temporary file as [`write_json`].
pub(crate) fn save_module(net: HeadPoseNet, path: &Path) -> Result<()> {
    let tmp = path.with_extension("bpk.tmp");
    net.save_file(&tmp)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("saving weights {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("saving weights {}", path.display()))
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

/// The network shipped in `trainer/pretrained/` (how it was trained and what it measures: that
/// folder's README.md), built into the binaries so that `predict` and `eval` work before any
/// training run: what `--model` means when it is left out.
pub mod pretrained {
    /// Its `model.json`.
    pub const MODEL_JSON: &str = include_str!("../pretrained/model.json");
    /// Its weights (`best.bpk`, burnpack).
    pub const WEIGHTS: &[u8] = include_bytes!("../pretrained/best.bpk");
    /// Its `run.json`: the preprocessing, and the depth offset `predict --center-px` adds.
    pub const RUN_JSON: &str = include_str!("../pretrained/run.json");
    /// How messages name it.
    pub const NAME: &str = "the built-in pretrained model (trainer/pretrained)";
    /// What `eval`'s report.json gives as its `model`.
    pub const REPORT_ID: &str = "built-in:trainer/pretrained";
}

/// A trained network ready for inference.
pub struct Trained {
    pub net: HeadPoseNet,
    pub config: HeadPoseNetConfig,
    pub info: Option<RunInfo>,
    pub device: Device,
    /// The fast CPU engine's copy of the weights, when it computes the forward pass
    /// ([`Engine::Fast`]); `None`: burn's forward on `device`.
    pub fast: Option<FastNet>,
    /// Average every prediction with the mirrored one of the mirrored input
    /// ([`preprocess::mirror_input`]): test-time augmentation at twice the cost.
    pub mirror_average: bool,
    /// Further networks (`eval --ensemble`), each read as this one is (crops, mirror average),
    /// the prediction the mean of all of theirs and this one's. They must crop as this one does.
    pub ensemble: Vec<Trained>,
    /// How the answers of the crops and networks become one prediction.
    pub combine: Combine,
}

impl Trained {
    /// This network and its [`Trained::ensemble`].
    pub fn members(&self) -> impl Iterator<Item = &Trained> {
        std::iter::once(self).chain(&self.ensemble)
    }

    /// Add `other` to the ensemble, checking it crops its input as this network does.
    pub fn join(&mut self, other: Trained, what: &str) -> Result<()> {
        if other.config.crop_geometry() != self.config.crop_geometry()
            || other.config.input_size != self.config.input_size
        {
            bail!(
                "{what} crops its input otherwise ({:?}, {} px) than the model it joins ({:?}, \
                 {} px): an ensemble reads one set of crops",
                other.config.crop_geometry(),
                other.config.input_size,
                self.config.crop_geometry(),
                self.config.input_size
            );
        }
        self.ensemble.push(other);
        Ok(())
    }

    /// The engine that [`Trained::predict`] and [`crate::eval::evaluate`] use.
    pub fn engine(&self) -> Engine {
        if self.fast.is_some() {
            Engine::Fast
        } else {
            Engine::Burn
        }
    }

    /// Network outputs (scaled, [`HeadPoseNetConfig::decode`] gives the angles) of `n` stacked
    /// 64x64 inputs, averaged with those of the mirrored inputs where
    /// [`Trained::mirror_average`] is set (either target mirrors as the angles do).
    pub fn predict(&self, inputs: Vec<f32>, n: usize) -> Result<Vec<[f32; 3]>> {
        let each = self.predict_members(inputs, n)?;
        let k = 1.0 / each.len() as f32;
        let mut sum = vec![[0.0f32; 3]; n];
        for y in each {
            for (s, y) in sum.iter_mut().zip(y) {
                for j in 0..3 {
                    s[j] += k * y[j];
                }
            }
        }
        Ok(sum)
    }

    /// [`Trained::predict`] of each of [`Trained::members`], in that order: every member is
    /// read as this network is (mirror average), as in `evaluate`.
    pub fn predict_members(&self, inputs: Vec<f32>, n: usize) -> Result<Vec<Vec<[f32; 3]>>> {
        self.members()
            .map(|m| m.predict_one(inputs.clone(), n, self.mirror_average))
            .collect()
    }

    /// [`Trained::predict`] of this network alone, averaged with its answers for the mirrored
    /// inputs where `mirror_average` is set.
    fn predict_one(
        &self,
        inputs: Vec<f32>,
        n: usize,
        mirror_average: bool,
    ) -> Result<Vec<[f32; 3]>> {
        if !mirror_average {
            return self.predict_plain(inputs, n);
        }
        let mirrored = preprocess::mirror_input(&inputs, self.config.input_size);
        let plain = self.predict_plain(inputs, n)?;
        let back = self.predict_plain(mirrored, n)?;
        Ok(plain
            .iter()
            .zip(back)
            .map(|(p, m)| mirror_mean(p.map(f64::from), m.map(f64::from)).map(|v| v as f32))
            .collect())
    }

    /// Outputs for `inputs` as given: a network of the other projector side
    /// ([`HeadPoseNetConfig::reads_mirrored`]) reads them flipped, its outputs mirrored back.
    fn predict_plain(&self, inputs: Vec<f32>, n: usize) -> Result<Vec<[f32; 3]>> {
        if !self.config.reads_mirrored() {
            return self.forward(inputs, n);
        }
        let flipped = preprocess::mirror_input(&inputs, self.config.input_size);
        Ok(self
            .forward(flipped, n)?
            .into_iter()
            .map(|y| unmirror(y.map(f64::from)).map(|v| v as f32))
            .collect())
    }

    fn forward(&self, inputs: Vec<f32>, n: usize) -> Result<Vec<[f32; 3]>> {
        if let Some(f) = &self.fast {
            return Ok(f.forward_batch(&inputs));
        }
        let y = self
            .net
            .forward(batch_tensor(inputs, n, &self.device))
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("reading predictions: {e:?}"))?;
        Ok(y.chunks_exact(3).map(|r| [r[0], r[1], r[2]]).collect())
    }
}

/// Load `RUN/best.bpk` with `RUN/model.json` (or a `.bpk` file with `model.json` beside it),
/// with the default engine for `backend` ([`default_engine`]).
pub fn load_trained(run: &Path, backend: BackendKind) -> Result<Trained> {
    load_trained_with(run, backend, default_engine(backend))
}

/// The built-in network ([`pretrained`]) on `backend` with `engine`.
pub fn load_pretrained(backend: BackendKind, engine: Engine) -> Result<Trained> {
    let config: HeadPoseNetConfig =
        serde_json::from_str(pretrained::MODEL_JSON).context("reading the built-in model.json")?;
    let record = ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(
        pretrained::WEIGHTS.to_vec(),
    ))
    .map_err(|e| anyhow::anyhow!("{e}"))
    .context("reading the built-in weights")?;
    let info =
        serde_json::from_str(pretrained::RUN_JSON).context("reading the built-in run.json")?;
    assemble(
        config,
        record,
        Some(info),
        backend,
        engine,
        pretrained::NAME,
    )
}

/// What `--model` gives: the run folder or `.bpk` file named, or the built-in network
/// ([`pretrained`]) where none is.
pub fn load_model(model: Option<&Path>, backend: BackendKind, engine: Engine) -> Result<Trained> {
    match model {
        Some(m) => load_trained_with(m, backend, engine),
        None => load_pretrained(backend, engine),
    }
}

/// [`load_trained`] with an explicit engine.
pub fn load_trained_with(run: &Path, backend: BackendKind, engine: Engine) -> Result<Trained> {
    if !run.exists() {
        bail!(
            "model {} does not exist (give a run folder written by `train`)",
            run.display()
        );
    }
    let (dir, weights) = run_paths(run);
    let cfg_path = dir.join(MODEL_CONFIG);
    if !cfg_path.is_file() {
        bail!(
            "{} has no {MODEL_CONFIG}: is it a run folder written by `train`?",
            dir.display()
        );
    }
    if !weights.is_file() {
        bail!(
            "{} not found: the run has not finished an epoch yet",
            weights.display()
        );
    }
    let config = HeadPoseNetConfig::load(&cfg_path)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("reading {}", cfg_path.display()))?;
    let record = ModuleRecord::load(&weights)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("loading weights {}", weights.display()))?;
    let info = std::fs::read(dir.join(RUN_INFO))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    assemble(
        config,
        record,
        info,
        backend,
        engine,
        &weights.display().to_string(),
    )
}

/// [`load_model`], and each of `ensemble` joined to it ([`Trained::join`]), all on `backend`
/// with `engine`; messages name the further networks as `--ensemble RUN` does.
pub fn load_ensemble(
    model: Option<&Path>,
    ensemble: &[PathBuf],
    backend: BackendKind,
    engine: Engine,
) -> Result<Trained> {
    let mut trained = load_model(model, backend, engine)?;
    for run in ensemble {
        let what = format!("--ensemble {}", run.display());
        let other = load_model(Some(run), backend, engine).context(what.clone())?;
        trained.join(other, &what)?;
    }
    Ok(trained)
}

/// One network from its configuration and weights, wherever they were read from (`what` names
/// the source in errors).
fn assemble(
    config: HeadPoseNetConfig,
    record: ModuleRecord,
    info: Option<RunInfo>,
    backend: BackendKind,
    engine: Engine,
    what: &str,
) -> Result<Trained> {
    if config.sizes()[7] != 1 {
        bail!("{what}: input size {} is not supported", config.input_size);
    }
    let device = backend.device()?;
    let net = config
        .init(&device)
        .try_load_record(record)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("loading weights {what}"))?;
    let fast = match engine {
        Engine::Fast => Some(FastNet::from_burn(&net, &config)?),
        Engine::Burn => None,
    };
    Ok(Trained {
        net,
        config,
        info,
        device,
        fast,
        mirror_average: false,
        ensemble: Vec::new(),
        combine: Combine::Mean,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_network_is_the_one_in_its_folder() {
        // The compiled-in bytes and the folder `--model trainer/pretrained` reads give the same
        // outputs, on both engines: one network, whichever way it is named.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("pretrained");
        let size = 64 * 64;
        let x: Vec<f32> = (0..2 * size)
            .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
            .collect();
        for engine in [Engine::Fast, Engine::Burn] {
            let built_in = load_pretrained(BackendKind::Flex, engine).unwrap();
            let folder = load_trained_with(&dir, BackendKind::Flex, engine).unwrap();
            assert_eq!(built_in.config, folder.config);
            let a = built_in.predict(x.clone(), 2).unwrap();
            let b = folder.predict(x.clone(), 2).unwrap();
            assert_eq!(a, b, "{engine:?}");
            assert!(
                a.iter().flatten().all(|v| v.is_finite() && v.abs() < 2.0),
                "{a:?}"
            );
            let info = built_in.info.as_ref().expect("run.json");
            assert_eq!(
                info.preprocessing,
                folder.info.as_ref().unwrap().preprocessing
            );
        }
    }

    #[test]
    fn a_mirror_side_network_answers_for_the_frame_as_given() {
        // The same weights, once marked as reading mirrored frames: its answer for x is the
        // plain network's answer for x flipped, mapped back. Their ensemble is the mean.
        let size = 64 * 64;
        let x: Vec<f32> = (0..3 * size)
            .map(|i| (((i % 64) * 7 + (i / 64) * 3) % 53) as f32 / 26.0 - 1.0)
            .collect();
        let flipped: Vec<f32> = x
            .chunks_exact(size)
            .flat_map(|r| preprocess::mirror_input(r, 64))
            .collect();
        for engine in [Engine::Fast, Engine::Burn] {
            let plain = load_pretrained(BackendKind::Flex, engine).unwrap();
            let mut side = load_pretrained(BackendKind::Flex, engine).unwrap();
            side.config.mirrored = Some(true);
            let want: Vec<[f32; 3]> = plain
                .predict(flipped.clone(), 3)
                .unwrap()
                .into_iter()
                .map(|y| unmirror(y.map(f64::from)).map(|v| v as f32))
                .collect();
            let got = side.predict(x.clone(), 3).unwrap();
            assert_eq!(got, want, "{engine:?}");
            let on_x = plain.predict(x.clone(), 3).unwrap();
            assert_ne!(
                got, on_x,
                "the input is not symmetric: the sides must differ"
            );
            let mut both = load_pretrained(BackendKind::Flex, engine).unwrap();
            both.join(side, "the mirror side").unwrap();
            let mean_of = |t: &Trained, a: &[[f32; 3]], b: &[[f32; 3]]| {
                for ((m, a), b) in t.predict(x.clone(), 3).unwrap().iter().zip(a).zip(b) {
                    for k in 0..3 {
                        let want = 0.5 * (a[k] + b[k]);
                        assert!((m[k] - want).abs() < 1e-6, "{m:?} {a:?} {b:?}");
                    }
                }
            };
            mean_of(&both, &on_x, &got);
            // The ensemble's mirror average is every member's.
            both.mirror_average = true;
            let mut plain_m = load_pretrained(BackendKind::Flex, engine).unwrap();
            plain_m.mirror_average = true;
            let mut side_m = load_pretrained(BackendKind::Flex, engine).unwrap();
            side_m.config.mirrored = Some(true);
            side_m.mirror_average = true;
            let a = plain_m.predict(x.clone(), 3).unwrap();
            let b = side_m.predict(x.clone(), 3).unwrap();
            assert_ne!(a, on_x, "the mirror average changes the answer");
            mean_of(&both, &a, &b);
        }
    }

    #[test]
    fn an_ensemble_refuses_a_network_that_crops_otherwise() {
        let mut a = load_pretrained(BackendKind::Flex, Engine::Fast).unwrap();
        let mut b = load_pretrained(BackendKind::Flex, Engine::Fast).unwrap();
        b.config.crop = Some(match a.config.crop_geometry() {
            preprocess::CropGeometry::Planar => preprocess::CropGeometry::Tilt,
            preprocess::CropGeometry::Tilt => preprocess::CropGeometry::Planar,
        });
        let e = a.join(b, "run B").unwrap_err().to_string();
        assert!(
            e.contains("run B") && e.contains("crops its input otherwise"),
            "{e}"
        );
        assert!(a.ensemble.is_empty());
    }
}
