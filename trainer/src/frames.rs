//! A network's answers for many frames at once: a crop store's frames through burn's forward
//! pass ([`predict_frames`]) or the fast engine ([`predict_frames_fast`]), and the map between
//! the answer for a mirrored input and the frame's own ([`unmirror`]). Training's validation,
//! `eval` and a loaded network ([`crate::run::Trained`]) all read frames through these, so they
//! read them alike.

use anyhow::Result;
use burn::tensor::{Device, Tensor, TensorData};
use headpose_core::EulerDeg;
use indicatif::ProgressBar;
use rayon::prelude::*;

use crate::data::CropStore;
use crate::engine::{FastNet, Scratch};
use crate::model::{HeadPoseNet, HeadPoseNetConfig};
use crate::preprocess::INPUT_SIZE;

/// Stack network inputs into a `[n, 1, 64, 64]` tensor.
pub fn batch_tensor(inputs: Vec<f32>, n: usize, device: &Device) -> Tensor<4> {
    Tensor::from_data(
        TensorData::new(inputs, [n, 1, INPUT_SIZE, INPUT_SIZE]),
        device,
    )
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

/// [`predict_frames`] with the fast engine (frames in parallel with rayon).
pub fn predict_frames_fast(
    f: &FastNet,
    cfg: &HeadPoseNetConfig,
    store: &CropStore,
    idx: &[usize],
    mirror: bool,
    progress: Option<&indicatif::ProgressBar>,
) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(idx.len());
    for chunk in idx.chunks(256) {
        let part: Vec<[f64; 3]> = chunk
            .par_iter()
            .map_init(Scratch::default, |scr, &i| {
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
