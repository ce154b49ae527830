//! `eval`'s work once its command line is read: load the network (and its ensemble), crop the
//! frames (at every test-time placement, re-placed from the network's own answers where a
//! dataset gives only its head position), evaluate, and write report.json, predictions.csv,
//! crops.csv and the plots, printing the paper's table.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use glam::DMat3;
use headpose_core::pose::geodesic_deg;

use crate::backend::BackendKind;
use crate::combine::Combine;
use crate::data::{CropStore, RotationEstimates, Source};
use crate::engine::default_engine;
use crate::eval::{Evaluation, evaluate_crops, plot_errors, table};
use crate::protocol::{self, EvalDataset};
use crate::run::{Trained, load_ensemble, pretrained, run_paths};

/// What `eval` is asked to do: its command line, read (trainer/src/bin/eval.rs says what each
/// value means).
#[derive(Debug, Clone)]
pub struct Eval {
    /// The run folder or `.bpk` (`--model`); `None`: the built-in network.
    pub model: Option<PathBuf>,
    /// Generated dataset folders (`--data`), when no `dataset` is given.
    pub data: Vec<PathBuf>,
    /// A real dataset evaluated with the paper's protocol, and its root.
    pub dataset: Option<EvalDataset>,
    pub root: Option<PathBuf>,
    pub anchor_passes: usize,
    pub skip_corrupt: bool,
    /// Where report.json and the plots go; `None`: `RUN/eval-<name of the first data folder>`.
    pub out: Option<PathBuf>,
    pub max_frames: Option<usize>,
    pub mirror_average: bool,
    /// Further networks averaged with `model`.
    pub ensemble: Vec<PathBuf>,
    /// Also write crops.csv.
    pub per_crop: bool,
    pub combine: Combine,
    pub center_average: Option<f64>,
    /// `--center-offset X,Y,Z` as given (read where the crops are placed).
    pub center_offset: Option<String>,
    pub roll_average: Option<f64>,
    pub roll: f64,
    pub backend: BackendKind,
    pub quiet: bool,
}

/// Run `eval` as `a` says.
pub fn run(a: &Eval) -> Result<()> {
    if a.max_frames == Some(0) {
        bail!("--max-frames 0 evaluates no frame: give 1 or more, or leave it out for every frame");
    }
    let mut trained = load_ensemble(
        a.model.as_deref(),
        &a.ensemble,
        a.backend,
        default_engine(a.backend),
    )?;
    trained.mirror_average = a.mirror_average;
    trained.combine = a.combine;
    if !a.quiet {
        eprintln!("backend: {}", a.backend.describe(&trained.device));
        if a.model.is_none() {
            eprintln!("model: {}", pretrained::NAME);
        }
    }
    // Reports and the crop cache go in the run folder; the built-in model has none, so its
    // reports go in the current folder and its crops are not cached.
    let run_dir = a.model.as_deref().map(|m| run_paths(m).0);
    let protocol = match (a.dataset, &a.root) {
        (Some(d), Some(root)) => Some(protocol::open(d, root)?),
        _ => None,
    };
    let sources: Vec<Source> = match &protocol {
        Some(p) => p.sources.clone(),
        None => a.data.iter().cloned().map(Source::from).collect(),
    };
    let name = sources[0]
        .root()
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "data".into());
    let out = a.out.clone().unwrap_or_else(|| {
        run_dir
            .clone()
            .unwrap_or_default()
            .join(format!("eval-{name}"))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let base = match &a.center_offset {
        None => [0.0; 3],
        Some(s) => crate::args::numbers::<3>(s, "--center-offset")?,
    };
    let offsets = crate::args::center_offsets(a.center_average, base)?;
    let rolls = crate::args::rolls(a.roll_average, a.roll)?;
    let placements: Vec<([f64; 3], f64)> = rolls
        .iter()
        .flat_map(|&r| offsets.iter().map(move |&o| (o, r)))
        .collect();
    let cache = run_dir.as_ref().map(|d| d.join("data"));
    let (stores, evaluation, anchored) =
        anchored_evaluation(a, &trained, &sources, cache.as_deref(), &placements)?;
    let Evaluation {
        mut report,
        pred,
        crops,
    } = evaluation;
    report.anchor_passes = if anchored > 0 {
        a.anchor_passes.max(1)
    } else {
        0
    };
    let store = &stores[0];
    report.model = a
        .model
        .clone()
        .unwrap_or_else(|| pretrained::REPORT_ID.into());
    report.ensemble = a.ensemble.clone();
    // Angles as reported (Biwi's official convention, each dataset's own head frame).
    let internal: Vec<[f64; 3]> = store
        .meta
        .iter()
        .map(|m| m.angles.map(|v| v as f64))
        .collect();
    let truth = store.reported(&internal);
    plot_errors(&out, &pred, &truth)?;
    let path = out.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    let mut per_frame = String::from("id,identity,true_pitch,true_yaw,true_roll,pitch,yaw,roll\n");
    for ((m, t), p) in store.meta.iter().zip(&truth).zip(&pred) {
        per_frame.push_str(&format!(
            "{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}\n",
            m.id, m.identity, t[0], t[1], t[2], p[0], p[1], p[2]
        ));
    }
    std::fs::write(out.join("predictions.csv"), per_frame)?;
    if a.per_crop {
        let mut csv = String::from("id,member,center_x,center_y,roll_deg,pitch,yaw,roll\n");
        for c in &crops {
            let s = &stores[c.store];
            let [x, y, _] = s.center_offset_mm;
            for (m, p) in s.meta.iter().zip(&c.answers) {
                csv.push_str(&format!(
                    "{},{},{x},{y},{},{:.3},{:.3},{:.3}\n",
                    m.id, c.member, s.roll_deg, p[0], p[1], p[2]
                ));
            }
        }
        let path = out.join("crops.csv");
        std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
    }
    let m = &report.metrics;
    let relative = match &protocol {
        Some(p) if p.dataset == EvalDataset::Ict3dhp => {
            Some(protocol::first_frame_relative(&store.meta, &pred))
        }
        _ => None,
    };
    match &protocol {
        None => println!(
            "{} frames, {:.0} frames/s\n\nMAE ± std, degrees (Table 1 layout):\n{}",
            m.frames,
            report.frames_per_sec,
            table(&[
                ("this model".to_string(), m),
                (
                    "mean pose (constant baseline)".to_string(),
                    &report.mean_pose_baseline
                )
            ])
        ),
        Some(p) => {
            let (published, title) = match p.dataset {
                EvalDataset::Biwi => (protocol::TABLE1, "Table 1, Biwi"),
                EvalDataset::Ict3dhp => (protocol::TABLE2, "Table 2, ICT-3DHP"),
            };
            let mut ours = vec![("this model".to_string(), m)];
            if let Some(r) = &relative {
                ours.push(("this model, first-frame-relative".to_string(), r));
            }
            ours.push((
                "mean pose (constant baseline)".to_string(),
                &report.mean_pose_baseline,
            ));
            let caption = format!(
                "ours: {}{}",
                p.description,
                if p.paper_protocol {
                    ""
                } else {
                    "; published rows are on the paper's test set, so not comparable"
                }
            );
            println!(
                "{} frames, {:.0} frames/s\n\n{title} layout, MAE ± std, degrees:\n{}",
                m.frames,
                report.frames_per_sec,
                protocol::paper_table(published, &ours, &caption)
            );
        }
    }
    if let Some(r) = &relative {
        let path = out.join("report-relative.json");
        std::fs::write(&path, serde_json::to_string_pretty(r)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    println!(
        "geodesic error {:.2} ± {:.2} degrees (median {:.2}); under 5/10/15 degrees: {:.1} / {:.1} / {:.1} %",
        m.geodesic.mean,
        m.geodesic.std,
        m.geodesic_median,
        100.0 * m.share_under_5,
        100.0 * m.share_under_10,
        100.0 * m.share_under_15
    );
    if !report.ensemble.is_empty() {
        println!(
            "the mean of {} networks: the model and {}",
            1 + report.ensemble.len(),
            report
                .ensemble
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if report.crop_offsets_mm != [[0.0; 3]] {
        println!(
            "crops centred at {} offset(s) from the labelled head centre (mm, camera axes): {}",
            report.crop_offsets_mm.len(),
            report
                .crop_offsets_mm
                .iter()
                .map(|o| format!("({:+.1}, {:+.1}, {:+.1})", o[0], o[1], o[2]))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    if report.crop_rolls_deg.iter().any(|&r| r != 0.0) {
        println!(
            "crops turned about the head centre's ray by (degrees): {}",
            report
                .crop_rolls_deg
                .iter()
                .map(|r| format!("{r:+.1}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    if let Some(b) = &report.per_person {
        println!(
            "per person ({} persons): mean |bias| pitch {:.2} roll {:.2} yaw {:.2}; MAE without it {:.2} / {:.2} / {:.2}; mean signed error {:+.2} / {:+.2} / {:+.2} degrees",
            b.persons,
            b.mean_abs_bias.pitch,
            b.mean_abs_bias.roll,
            b.mean_abs_bias.yaw,
            b.mae_without_bias.pitch,
            b.mae_without_bias.roll,
            b.mae_without_bias.yaw,
            b.mean_signed_error.pitch,
            b.mean_signed_error.roll,
            b.mean_signed_error.yaw
        );
    }
    if let Some(h) = report.head_axes {
        println!(
            "about the head's own axes, nod / tilt / turn MAE: {:.2} / {:.2} / {:.2} degrees \
             (no Euler coupling at high yaw)",
            h.nod, h.tilt, h.turn
        );
    }
    if !report.by_yaw.is_empty() {
        let bands: Vec<String> = report
            .by_yaw
            .iter()
            .map(|b| {
                let hi = if b.hi_deg >= 180.0 {
                    "+".to_string()
                } else {
                    format!("-{}", b.hi_deg)
                };
                let axes = b
                    .head_axes
                    .map(|h| format!(", head axes {:.2} / {:.2} / {:.2}", h.nod, h.tilt, h.turn))
                    .unwrap_or_default();
                format!(
                    "{}{hi} ({} frames) {:.2} / {:.2} / {:.2}, geodesic {:.2}{axes}",
                    b.lo_deg, b.frames, b.mae.pitch, b.mae.roll, b.mae.yaw, b.geodesic
                )
            })
            .collect();
        println!(
            "by |yaw|, pitch / roll / yaw MAE: {} degrees",
            bands.join("; ")
        );
    }
    println!(
        "report {}, plots errors_per_frame.png and errors_vs_angle.png, predictions.csv in {}",
        path.display(),
        out.display()
    );
    Ok(())
}

/// Every frame of `sources` cropped at each of `placements` (centre offset, roll) and
/// evaluated. Frames whose dataset gives only its own head position (Biwi's centre) are first
/// cropped as if frontal, then again, `--anchor-passes` times in all, where each pass's answer
/// puts our head-frame origin: the protocol's centre and the network's own rotation, never the
/// label's. Returns the last pass's crops and evaluation, and how many frames were so placed.
fn anchored_evaluation(
    a: &Eval,
    trained: &Trained,
    sources: &[Source],
    cache: Option<&Path>,
    placements: &[([f64; 3], f64)],
) -> Result<(Vec<CropStore>, Evaluation, usize)> {
    let load = |estimates: &RotationEstimates| -> Result<Vec<CropStore>> {
        let mut stores = Vec::with_capacity(placements.len());
        for (i, &(offset, roll)) in placements.iter().enumerate() {
            // Crops placed from a network's own estimate are of that network alone: not cached.
            let cache = cache.filter(|_| estimates.is_empty());
            let (store, skipped) = crate::data::load_sources(
                sources,
                cache,
                a.max_frames,
                !a.quiet && estimates.is_empty(),
                a.skip_corrupt,
                trained.config.crop_geometry(),
                offset,
                roll,
                Some(estimates),
            )?;
            if i == 0 && !skipped.is_empty() && estimates.is_empty() {
                eprintln!("left out {} corrupt or missing frames:", skipped.len());
                for s in skipped.iter().take(10) {
                    eprintln!("  {}: {}", s.path.display(), s.reason);
                }
            }
            stores.push(store);
        }
        Ok(stores)
    };
    // Frames whose dataset gives only its own head position (Biwi's centre) are first cropped
    // as if frontal, then again where each pass's answer puts our head-frame origin: the
    // protocol's centre and the network's own rotation, never the label's.
    let mut estimates = RotationEstimates::new();
    let mut stores = load(&estimates)?;
    let mut evaluation = evaluate_crops(trained, &stores, !a.quiet)?;
    let anchored = stores[0].anchored;
    for pass in 1..a.anchor_passes.max(1) {
        if anchored == 0 {
            break;
        }
        let next: RotationEstimates = stores[0]
            .meta
            .iter()
            .zip(&evaluation.pred)
            .enumerate()
            .map(|(i, (m, p))| ((m.dataset as usize, m.id), stores[0].our_rotation(i, *p)))
            .collect();
        let turned = next
            .iter()
            .map(|(k, r)| geodesic_deg(estimates.get(k).unwrap_or(&DMat3::IDENTITY), r))
            .sum::<f64>()
            / next.len().max(1) as f64;
        estimates = next;
        stores = load(&estimates)?;
        evaluation = evaluate_crops(trained, &stores, !a.quiet)?;
        if !a.quiet {
            eprintln!(
                "anchor pass {pass}: {anchored} frames re-cropped where the previous answer puts \
                 the head-frame origin (estimates turned {turned:.2} degrees on average); \
                 geodesic error {:.2}",
                evaluation.report.metrics.geodesic.mean
            );
        }
    }
    Ok((stores, evaluation, anchored))
}
