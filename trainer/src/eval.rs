//! Loading a trained run, the paper's metrics, the report, the plots and Table 1.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::config::Config;
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::Device;
use headpose_core::pose::{geodesic_deg, rotation_vector_deg};
use headpose_core::{Convention, EulerDeg};
use serde::{Deserialize, Serialize};

use crate::backend::BackendKind;
use crate::combine::{Combine, Term, combine};
use crate::data::{CropStore, FrameMeta};
use crate::infer::{Engine, FastNet};
use crate::model::{HeadPoseNet, HeadPoseNetConfig};
use crate::plot::{Panel, Series, save_panels};
use crate::preprocess;
use crate::train::{self, MODEL_CONFIG, RUN_INFO, RunInfo};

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

    /// The engine that [`Trained::predict`] and [`evaluate`] use.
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
            .forward(train::batch_tensor(inputs, n, &self.device))
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("reading predictions: {e:?}"))?;
        Ok(y.chunks_exact(3).map(|r| [r[0], r[1], r[2]]).collect())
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
    let (dir, weights) = train::run_paths(run);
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

/// Angles (pitch, yaw, roll, degrees or scaled) predicted on a mirrored input, mapped back to
/// the unmirrored frame ([`EulerDeg::mirrored`] is its own inverse).
pub fn unmirror(y: [f64; 3]) -> [f64; 3] {
    EulerDeg::new(y[0], y[1], y[2]).mirrored().as_array()
}

/// The mean of a prediction and the prediction of its mirrored input, mapped back
/// ([`unmirror`]): `--mirror-average`'s test-time augmentation.
pub fn mirror_mean(plain: [f64; 3], mirrored: [f64; 3]) -> [f64; 3] {
    let m = unmirror(mirrored);
    std::array::from_fn(|k| 0.5 * (plain[k] + m[k]))
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

pub(crate) fn mean_std(v: &[f64]) -> MeanStd {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    MeanStd {
        mean,
        std: var.sqrt(),
    }
}

/// The paper's metrics over a set of frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub frames: usize,
    /// Absolute error per angle, degrees, mean +- std.
    pub pitch: MeanStd,
    pub roll: MeanStd,
    pub yaw: MeanStd,
    /// Geodesic angle between predicted and true rotation, degrees.
    pub geodesic: MeanStd,
    pub geodesic_median: f64,
    /// Share of frames whose geodesic error is under 5, 10, 15 degrees.
    pub share_under_5: f64,
    pub share_under_10: f64,
    pub share_under_15: f64,
    /// Share of frames whose largest per-angle error is under 5, 10, 15 degrees.
    pub share_all_angles_under_5: f64,
    pub share_all_angles_under_10: f64,
    pub share_all_angles_under_15: f64,
}

/// Angles (pitch, yaw, roll) of the internal convention, as reported
/// ([`Convention::REPORTED`]), through the matrix.
pub fn to_reported(angles: &[[f64; 3]]) -> Vec<[f64; 3]> {
    angles
        .iter()
        .map(|a| {
            let e = EulerDeg::new(a[0], a[1], a[2]);
            Convention::PROJECT
                .convert(e, Convention::REPORTED)
                .as_array()
        })
        .collect()
}

/// Per-frame absolute errors (pitch, yaw, roll) and geodesic errors; angles as reported
/// ([`Convention::REPORTED`]).
pub fn frame_errors(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let c = Convention::REPORTED;
    pred.iter()
        .zip(truth)
        .map(|(p, t)| {
            let abs = [
                (p[0] - t[0]).abs(),
                (p[1] - t[1]).abs(),
                (p[2] - t[2]).abs(),
            ];
            let g = geodesic_deg(
                &c.to_matrix(EulerDeg::new(p[0], p[1], p[2])),
                &c.to_matrix(EulerDeg::new(t[0], t[1], t[2])),
            );
            (abs, g)
        })
        .unzip()
}

/// Each frame's rotation error about the head's own axes: `R_true^T R_pred` as a rotation
/// vector in the head frame, absolute, degrees (x nod, y turn, z tilt; [`HeadAxes`]).
pub fn head_axis_errors(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let c = Convention::REPORTED;
    pred.iter()
        .zip(truth)
        .map(|(p, t)| {
            let rp = c.to_matrix(EulerDeg::new(p[0], p[1], p[2]));
            let rt = c.to_matrix(EulerDeg::new(t[0], t[1], t[2]));
            rotation_vector_deg(&(rt.transpose() * rp)).abs().to_array()
        })
        .collect()
}

/// Mean absolute rotation error about the head's own axes (head frame: x towards the subject's
/// left, y towards the chin, z from the face to the back of the head), degrees. Unlike the
/// Euler angles these need no convention and do not couple as |yaw| nears 90 degrees; near the
/// frontal pose they are the pitch, yaw and roll errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadAxes {
    /// About x: nodding.
    pub nod: f64,
    /// About y: turning.
    pub turn: f64,
    /// About z, the face's forward axis: tilting.
    pub tilt: f64,
}

impl HeadAxes {
    /// The mean of `errors` ([`head_axis_errors`]) over the frames `idx`.
    fn mean(errors: &[[f64; 3]], idx: impl Iterator<Item = usize>) -> HeadAxes {
        let (mut s, mut n) = ([0.0; 3], 0usize);
        for i in idx {
            (0..3).for_each(|k| s[k] += errors[i][k]);
            n += 1;
        }
        let n = n.max(1) as f64;
        HeadAxes {
            nod: s[0] / n,
            turn: s[1] / n,
            tilt: s[2] / n,
        }
    }

    /// Over every frame of `pred` against `truth`.
    pub fn of(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> HeadAxes {
        HeadAxes::mean(&head_axis_errors(pred, truth), 0..truth.len())
    }
}

pub fn metrics(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Metrics {
    let (abs, geo) = frame_errors(pred, truth);
    let col = |k: usize| abs.iter().map(|a| a[k]).collect::<Vec<_>>();
    let n = geo.len().max(1) as f64;
    let share = |v: &[f64], lim: f64| v.iter().filter(|&&g| g < lim).count() as f64 / n;
    let max_abs: Vec<f64> = abs.iter().map(|a| a[0].max(a[1]).max(a[2])).collect();
    let mut sorted = geo.clone();
    sorted.sort_by(f64::total_cmp);
    Metrics {
        frames: geo.len(),
        pitch: mean_std(&col(0)),
        yaw: mean_std(&col(1)),
        roll: mean_std(&col(2)),
        geodesic: mean_std(&geo),
        geodesic_median: sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN),
        share_under_5: share(&geo, 5.0),
        share_under_10: share(&geo, 10.0),
        share_under_15: share(&geo, 15.0),
        share_all_angles_under_5: share(&max_abs, 5.0),
        share_all_angles_under_10: share(&max_abs, 10.0),
        share_all_angles_under_15: share(&max_abs, 15.0),
    }
}

/// One value per angle, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PerAngle {
    pub pitch: f64,
    pub roll: f64,
    pub yaw: f64,
}

/// How much of the error is each person's own constant offset. A network that reads a new
/// face's "pose 0" wrongly errs by the same amount on every frame of that person; this is what
/// showed that the head frame fitted on the whole skin could not be read from a frame
/// (docs/experiments.md, "The head frame fit").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerPerson {
    /// Persons (dataset folder and identity) among the frames.
    pub persons: usize,
    /// Mean signed error over all frames.
    pub mean_signed_error: PerAngle,
    /// Mean over persons of |that person's mean signed error|.
    pub mean_abs_bias: PerAngle,
    /// MAE after taking each person's mean signed error away from its frames.
    pub mae_without_bias: PerAngle,
}

/// [`PerPerson`] of predictions `pred` against `truth` (pitch, yaw, roll per frame); `None`
/// with fewer than two persons.
pub fn per_person(meta: &[FrameMeta], pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Option<PerPerson> {
    use std::collections::BTreeMap;
    let mut by: BTreeMap<(u16, u32), ([f64; 3], usize)> = BTreeMap::new();
    for ((m, p), t) in meta.iter().zip(pred).zip(truth) {
        let e = by.entry((m.dataset, m.identity)).or_insert(([0.0; 3], 0));
        for k in 0..3 {
            e.0[k] += p[k] - t[k];
        }
        e.1 += 1;
    }
    if by.len() < 2 {
        return None;
    }
    let bias: BTreeMap<(u16, u32), [f64; 3]> = by
        .iter()
        .map(|(key, (sum, n))| (*key, sum.map(|v| v / *n as f64)))
        .collect();
    let mut without = [0.0; 3];
    for ((m, p), t) in meta.iter().zip(pred).zip(truth) {
        let b = bias[&(m.dataset, m.identity)];
        for k in 0..3 {
            without[k] += (p[k] - t[k] - b[k]).abs();
        }
    }
    let frames = by.values().map(|(_, n)| n).sum::<usize>() as f64;
    let signed: [f64; 3] = std::array::from_fn(|k| by.values().map(|(sum, _)| sum[k]).sum());
    let mut abs_bias = [0.0; 3];
    for b in bias.values() {
        for k in 0..3 {
            abs_bias[k] += b[k].abs() / bias.len() as f64;
        }
    }
    let angles = |v: [f64; 3]| PerAngle {
        pitch: v[0],
        yaw: v[1],
        roll: v[2],
    };
    Some(PerPerson {
        persons: bias.len(),
        mean_signed_error: angles(signed.map(|v| v / frames)),
        mean_abs_bias: angles(abs_bias),
        mae_without_bias: angles(without.map(|v| v / frames)),
    })
}

/// The errors of the frames whose |true yaw| lies in one band. With the project's Euler
/// convention (`Rx(pitch) Ry(yaw) Rz(roll)`) the pitch and roll axes line up as |yaw| nears 90,
/// so the same rotation error reads as ever larger pitch and roll errors, in opposite
/// directions: a set with many profile views scores worse per angle while its geodesic error
/// stays flat (docs/experiments.md). The bands show which of the two a set has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct YawBand {
    /// |yaw| from `lo_deg` (inclusive) to `hi_deg` (exclusive), degrees.
    pub lo_deg: f64,
    pub hi_deg: f64,
    pub frames: usize,
    /// MAE per angle, degrees.
    pub mae: PerAngle,
    /// Mean geodesic error, degrees.
    pub geodesic: f64,
    /// Mean error about the head's own axes, degrees.
    #[serde(default)]
    pub head_axes: Option<HeadAxes>,
}

/// Band edges of [`yaw_bands`], degrees of |yaw|.
pub const YAW_BAND_EDGES: [f64; 4] = [0.0, 30.0, 60.0, 180.0];

/// [`YawBand`]s of predictions `pred` against `truth` (pitch, yaw, roll per frame), empty bands
/// left out. The per-frame errors are computed once, then averaged per band.
pub fn yaw_bands(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Vec<YawBand> {
    let (abs, geo) = frame_errors(pred, truth);
    let axes = head_axis_errors(pred, truth);
    YAW_BAND_EDGES
        .windows(2)
        .filter_map(|e| {
            let idx: Vec<usize> = (0..truth.len())
                .filter(|&i| (e[0]..e[1]).contains(&truth[i][1].abs()))
                .collect();
            let n = idx.len() as f64;
            let mean = |v: &dyn Fn(usize) -> f64| idx.iter().map(|&i| v(i)).sum::<f64>() / n;
            (!idx.is_empty()).then(|| YawBand {
                lo_deg: e[0],
                hi_deg: e[1],
                frames: idx.len(),
                mae: PerAngle {
                    pitch: mean(&|i| abs[i][0]),
                    yaw: mean(&|i| abs[i][1]),
                    roll: mean(&|i| abs[i][2]),
                },
                geodesic: mean(&|i| geo[i]),
                head_axes: Some(HeadAxes::mean(&axes, idx.iter().copied())),
            })
        })
        .collect()
}

/// `eval`'s JSON report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub model: PathBuf,
    pub data: Vec<PathBuf>,
    pub metrics: Metrics,
    /// Predicting the mean pose of the evaluated frames for every frame (an oracle constant):
    /// what a network that learnt nothing scores.
    pub mean_pose_baseline: Metrics,
    pub frames_per_sec: f64,
    /// Whether predictions were averaged with those of the mirrored inputs.
    #[serde(default)]
    pub mirror_average: bool,
    /// Each person's constant share of the error, where the frames hold two or more persons.
    #[serde(default)]
    pub per_person: Option<PerPerson>,
    /// The errors by band of |true yaw| (0-30, 30-60, 60+ degrees).
    #[serde(default)]
    pub by_yaw: Vec<YawBand>,
    /// The mean error about the head's own axes over every frame.
    #[serde(default)]
    pub head_axes: Option<HeadAxes>,
    /// Where the crops were centred, as offsets (mm, camera axes) from each labelled head
    /// centre ([`CropStore::center_offset_mm`]); with several, each prediction is their mean
    /// (`--center-average`). Empty in reports written before it: the centre itself.
    #[serde(default)]
    pub crop_offsets_mm: Vec<[f64; 3]>,
    /// How far each of those crops' cameras was turned about the head centre's ray (degrees,
    /// [`CropStore::roll_deg`]; `--roll-average`), one per offset. Empty in reports written
    /// before it: no turn.
    #[serde(default)]
    pub crop_rolls_deg: Vec<f64>,
    /// The further networks averaged with `model` (`--ensemble`). Empty in reports written
    /// before it: the model alone.
    #[serde(default)]
    pub ensemble: Vec<PathBuf>,
    /// How the crops' and networks' answers were combined. Reports written before it: the mean.
    #[serde(default)]
    pub combine: Combine,
    /// The convention of every angle in the report and its predictions. Reports written
    /// before it: `fanelli`.
    #[serde(default = "fanelli")]
    pub convention: Convention,
    /// Passes of `eval --anchor-passes` over frames placed from a dataset's own head position
    /// (0: none were).
    #[serde(default)]
    pub anchor_passes: usize,
}

fn fanelli() -> Convention {
    Convention::Fanelli
}

/// Evaluate a trained network on every frame of `stores[0]`. Further stores hold the same
/// frames cropped elsewhere (`--center-average`): each prediction is then the mean of the
/// frame's predictions in all of them, each turned into the camera's axes first.
pub fn evaluate(
    t: &Trained,
    stores: &[CropStore],
    show_progress: bool,
) -> Result<(Report, Vec<[f64; 3]>)> {
    evaluate_crops(t, stores, show_progress).map(|e| (e.report, e.pred))
}

/// The answers of one network of an ensemble on every frame of one crop store, in the camera's
/// axes (mirror-averaged where the ensemble is): one of the terms whose mean is the prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct CropAnswers {
    /// Index of the store in `evaluate_crops`' `stores`.
    pub store: usize,
    /// Index of the network in [`Trained::members`].
    pub member: usize,
    /// (pitch, yaw, roll) per frame, degrees.
    pub answers: Vec<[f64; 3]>,
}

/// What [`evaluate_crops`] measured: the report, the per-frame predictions, and the answers they
/// are the mean of (`eval --per-crop`, to study other ways of combining them offline).
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub report: Report,
    pub pred: Vec<[f64; 3]>,
    pub crops: Vec<CropAnswers>,
}

/// [`evaluate`], keeping every crop's and network's answers.
pub fn evaluate_crops(
    t: &Trained,
    stores: &[CropStore],
    show_progress: bool,
) -> Result<Evaluation> {
    let Some(store) = stores.first() else {
        bail!("nothing to evaluate");
    };
    for (i, s) in stores.iter().enumerate().skip(1) {
        let same = s.len() == store.len()
            && s.meta
                .iter()
                .zip(&store.meta)
                .all(|(a, b)| (a.dataset, a.id) == (b.dataset, b.id));
        if !same {
            bail!(
                "the crops of centre offset {i} hold other frames than the centred ones \
                 (frames left out as corrupt in one but not the other?)"
            );
        }
    }
    let idx: Vec<usize> = (0..store.len()).collect();
    let members: Vec<&Trained> = t.members().collect();
    let passes = if t.mirror_average { 2 } else { 1 } * stores.len() * members.len();
    let pb = if show_progress {
        indicatif::ProgressBar::new((passes * idx.len()) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let t0 = std::time::Instant::now();
    let mut crops = Vec::with_capacity(stores.len() * members.len());
    for (si, s) in stores.iter().enumerate() {
        for (mi, m) in members.iter().enumerate() {
            let predict = |mirror: bool| match &m.fast {
                Some(f) => Ok(predict_frames_fast(
                    f,
                    &m.config,
                    s,
                    &idx,
                    mirror,
                    Some(&pb),
                )),
                None => {
                    train::predict_frames(&m.net, &m.config, s, &idx, mirror, &m.device, Some(&pb))
                }
            };
            let mut view = predict(false)?;
            if t.mirror_average {
                // In the view frame, whose mirror is the crop's.
                for (p, q) in view.iter_mut().zip(predict(true)?) {
                    *p = mirror_mean(*p, q);
                }
            }
            crops.push(CropAnswers {
                store: si,
                member: mi,
                answers: s.reported(&s.to_camera(&idx, view)),
            });
        }
    }
    let terms: Vec<Term> = crops
        .iter()
        .map(|c| Term {
            member: c.member,
            roll_deg: stores[c.store].roll_deg,
            answers: &c.answers,
        })
        .collect();
    let pred = combine(t.combine, &terms);
    let fps = idx.len() as f64 / t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let truth = store.reported(
        &store
            .meta
            .iter()
            .map(|m| m.angles.map(|a| a as f64))
            .collect::<Vec<_>>(),
    );
    let n = truth.len().max(1) as f64;
    let mut mean = [0.0; 3];
    for t in &truth {
        for k in 0..3 {
            mean[k] += t[k] / n;
        }
    }
    let baseline = metrics(&vec![mean; truth.len()], &truth);
    Ok(Evaluation {
        report: Report {
            model: PathBuf::new(),
            data: store.roots.clone(),
            metrics: metrics(&pred, &truth),
            mean_pose_baseline: baseline,
            frames_per_sec: fps,
            mirror_average: t.mirror_average,
            per_person: per_person(&store.meta, &pred, &truth),
            by_yaw: yaw_bands(&pred, &truth),
            head_axes: Some(HeadAxes::of(&pred, &truth)),
            crop_offsets_mm: stores.iter().map(|s| s.center_offset_mm).collect(),
            crop_rolls_deg: stores.iter().map(|s| s.roll_deg).collect(),
            ensemble: Vec::new(),
            combine: t.combine,
            convention: Convention::REPORTED,
            anchor_passes: 0,
        },
        pred,
        crops,
    })
}

/// [`train::predict_frames`] with the fast engine (frames in parallel with rayon).
pub fn predict_frames_fast(
    f: &FastNet,
    cfg: &HeadPoseNetConfig,
    store: &CropStore,
    idx: &[usize],
    mirror: bool,
    progress: Option<&indicatif::ProgressBar>,
) -> Vec<[f64; 3]> {
    use rayon::prelude::*;
    let mut out = Vec::with_capacity(idx.len());
    for chunk in idx.chunks(256) {
        let part: Vec<[f64; 3]> = chunk
            .par_iter()
            .map_init(crate::infer::Scratch::default, |scr, &i| {
                let flip = mirror != cfg.reads_mirrored();
                cfg.answer_for_input(f.forward(&store.input_view(i, flip), scr))
            })
            .collect();
        out.extend(part);
        if let Some(pb) = progress {
            pb.inc(chunk.len() as u64);
        }
    }
    out
}

/// Table 1's layout with the published rows and ours (generated frames: not the paper's test set).
pub fn table(ours: &[(String, &Metrics)]) -> String {
    crate::protocol::paper_table(
        crate::protocol::TABLE1,
        ours,
        "(published rows: trained on Biwi, tested on Biwi sequences 11 and 12; ours: the frames \
         given to --data, so not comparable unless that is the Biwi protocol)",
    )
}

/// Per-frame error plot and error-versus-angle histograms (10-degree bins of the true angle,
/// mean absolute error per bin), as the paper's figures.
pub fn plot_errors(dir: &Path, pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Result<()> {
    let (abs, _) = frame_errors(pred, truth);
    let names = ["pitch", "yaw", "roll"];
    let per_frame = Panel {
        title: "absolute error per frame, degrees",
        x_label: "frame",
        series: (0..3)
            .map(|k| Series {
                name: names[k],
                points: abs
                    .iter()
                    .enumerate()
                    .map(|(i, a)| (i as f64, a[k]))
                    .collect(),
            })
            .collect(),
        log_y: false,
        dots: true,
        bar_width: None,
    };
    save_panels(
        &dir.join("errors_per_frame.png"),
        &[per_frame],
        1,
        1000,
        380,
    )?;
    let bin = 10.0;
    let titles = [
        "pitch: mean abs error vs true pitch",
        "yaw: mean abs error vs true yaw",
        "roll: mean abs error vs true roll",
    ];
    let panels: Vec<Panel> = (0..3)
        .map(|k| {
            let mut bins: std::collections::BTreeMap<i64, (f64, usize)> = Default::default();
            for (a, t) in abs.iter().zip(truth) {
                let b = (t[k] / bin).floor() as i64;
                let e = bins.entry(b).or_default();
                e.0 += a[k];
                e.1 += 1;
            }
            Panel {
                title: titles[k],
                x_label: "true angle, degrees (10-degree bins)",
                series: vec![Series {
                    name: names[k],
                    points: bins
                        .iter()
                        .map(|(b, (s, n))| ((*b as f64 + 0.5) * bin, s / *n as f64))
                        .collect(),
                }],
                log_y: false,
                dots: false,
                bar_width: Some(bin * 0.9),
            }
        })
        .collect();
    save_panels(&dir.join("errors_vs_angle.png"), &panels, 3, 460, 340)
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
    fn metrics_of_known_errors() {
        let truth = vec![[0.0, 0.0, 0.0], [10.0, 20.0, 30.0]];
        let pred = vec![[1.0, 0.0, 0.0], [10.0, 26.0, 30.0]];
        let m = metrics(&pred, &truth);
        assert!((m.pitch.mean - 0.5).abs() < 1e-12 && (m.pitch.std - 0.5).abs() < 1e-12);
        assert!((m.yaw.mean - 3.0).abs() < 1e-12);
        assert_eq!(m.roll.mean, 0.0);
        assert!((m.geodesic.mean - 3.5).abs() < 0.5, "{:?}", m.geodesic);
        assert_eq!(m.share_under_5, 0.5);
        assert_eq!(m.share_under_10, 1.0);
        assert!(table(&[("ours".into(), &m)]).contains("0.50 ± 0.50"));
    }

    #[test]
    fn per_person_bias_separates_constant_offsets_from_frame_noise() {
        let meta = |dataset: u16, identity: u32| FrameMeta {
            dataset,
            id: 0,
            identity,
            angles: [0.0; 3],
            center_offset_mm: 0.0,
            ray: [0.0; 2],
        };
        // Person 1 errs +1 in pitch, person 2 -1, each +-0.5 from frame to frame; yaw has no
        // bias; the same identity number in another folder is another person.
        let m = vec![
            meta(0, 1),
            meta(0, 1),
            meta(0, 2),
            meta(0, 2),
            meta(1, 1),
            meta(1, 1),
        ];
        let truth = vec![[10.0, 20.0, 0.0]; 6];
        let pred: Vec<[f64; 3]> = [1.5, 0.5, -0.5, -1.5, 3.5, 2.5]
            .iter()
            .zip([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
            .map(|(dp, dy)| [10.0 + dp, 20.0 + dy, 0.0])
            .collect();
        let p = per_person(&m, &pred, &truth).unwrap();
        assert_eq!(p.persons, 3);
        assert!(
            (p.mean_abs_bias.pitch - (1.0 + 1.0 + 3.0) / 3.0).abs() < 1e-12,
            "{p:?}"
        );
        assert!((p.mae_without_bias.pitch - 0.5).abs() < 1e-12, "{p:?}");
        assert!((p.mean_signed_error.pitch - 1.0).abs() < 1e-12, "{p:?}");
        assert!(p.mean_abs_bias.yaw.abs() < 1e-12 && (p.mae_without_bias.yaw - 1.0).abs() < 1e-12);
        assert!(per_person(&m[..2], &pred[..2], &truth[..2]).is_none());
    }

    #[test]
    fn head_axes_are_the_error_about_the_heads_own_axes() {
        // Frontal: an error of 2 degrees of pitch is 2 degrees of nod.
        let h = HeadAxes::of(&[[2.0, 0.0, 0.0]], &[[0.0, 0.0, 0.0]]);
        assert!(
            (h.nod - 2.0).abs() < 1e-9 && h.turn < 1e-9 && h.tilt < 1e-9,
            "{h:?}"
        );
        // At 80 degrees of yaw a 1 degree tilt of the head (about its own z) reads, in the
        // reported convention R = Rz Ry Rx, as pitch and roll errors of over 5 degrees each;
        // about the head's axes it is still 1 degree of tilt.
        let c = Convention::REPORTED;
        let truth = EulerDeg::new(10.0, 80.0, 5.0);
        let tilted = c.to_matrix(truth) * glam::DMat3::from_rotation_z(1f64.to_radians());
        let p = c.from_matrix(&tilted);
        let (abs, _) = frame_errors(&[p.as_array()], &[truth.as_array()]);
        assert!(
            abs[0][0] > 5.0 && abs[0][2] > 5.0,
            "Euler errors {:?}",
            abs[0]
        );
        let h = HeadAxes::of(&[p.as_array()], &[truth.as_array()]);
        assert!(
            (h.tilt - 1.0).abs() < 1e-6 && h.turn < 1e-6 && h.nod < 1e-6,
            "{h:?}"
        );
    }

    #[test]
    fn yaw_bands_split_by_absolute_yaw() {
        // One frame per band edge case: |yaw| 10 and -20 in the first band, -30 in the second,
        // 75 in the third; the last two err by 2 degrees of pitch, the first two by nothing.
        let truth = vec![
            [0.0, 10.0, 0.0],
            [5.0, -20.0, 0.0],
            [0.0, -30.0, 0.0],
            [0.0, 75.0, 0.0],
        ];
        let mut pred = truth.clone();
        pred[2][0] += 2.0;
        pred[3][0] += 2.0;
        let b = yaw_bands(&pred, &truth);
        assert_eq!(b.len(), 3, "{b:?}");
        assert_eq!(
            b.iter().map(|b| b.frames).collect::<Vec<_>>(),
            vec![2, 1, 1]
        );
        assert_eq!(b[0].mae.pitch, 0.0);
        assert!((b[1].mae.pitch - 2.0).abs() < 1e-12 && (b[2].mae.pitch - 2.0).abs() < 1e-12);
        assert!((b[2].geodesic - 2.0).abs() < 1e-9, "{b:?}");
        assert_eq!((b[2].lo_deg, b[2].hi_deg), (60.0, 180.0));
        // Empty bands are left out.
        assert_eq!(yaw_bands(&pred[..2], &truth[..2]).len(), 1);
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
