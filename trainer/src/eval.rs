//! Evaluating a trained network on the frames of a crop store: the report (`eval`'s
//! report.json), each crop's and network's answers, the error plots and Table 1's layout.
//!
//! Loading a network and the metrics lived here first; they are [`crate::run`]'s and
//! [`crate::metrics`]' now, and their old paths below keep working.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use headpose_core::Convention;
use serde::{Deserialize, Serialize};

use crate::combine::{Combine, Term, combine};
use crate::data::CropStore;
use crate::frames::predict_frames;
use crate::plot::{Panel, Series, save_panels};

pub use crate::engine::default_engine;
pub use crate::frames::{mirror_mean, predict_frames_fast, unmirror};
pub use crate::metrics::{
    HeadAxes, MeanStd, Metrics, PerAngle, PerPerson, YAW_BAND_EDGES, YawBand, frame_errors,
    head_axis_errors, metrics, per_person, yaw_bands,
};
pub use crate::run::{
    Trained, load_model, load_pretrained, load_trained, load_trained_with, pretrained,
};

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
    // No frame scores a perfect 0: say so instead of writing a report of nothing.
    if store.is_empty() {
        bail!("no frames to evaluate (every frame was left out, e.g. as corrupt)");
    }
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
                None => predict_frames(&m.net, &m.config, s, &idx, mirror, &m.device, Some(&pb)),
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
}
