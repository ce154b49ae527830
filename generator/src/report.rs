//! `gen stats` and `gen preview`: the realism report (real Biwi frames against generated ones,
//! kinect.md Part 3 statistics) and false-colour montages of datasets.

use std::path::Path;

use anyhow::{Context, Result, bail};
use headpose_core::{Dataset, DepthImage, FrameLabel};
use headpose_realdata::biwi::BiwiDataset;
use headpose_realism::{
    FrameStats, MontageOptions, Report, compare, label_frame_stats, match_poses, write_montage_with,
};
use rayon::prelude::*;

/// Labelled frames from either a `gen` dataset or a Biwi folder (auto-detected).
pub fn load_frames(dir: &Path, limit: usize) -> Result<Vec<(FrameLabel, DepthImage)>> {
    if dir.join(headpose_core::dataset::LABELS_FILE).exists()
        || std::fs::read_dir(dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with("labels-"))
    {
        let ds = Dataset::open(dir)?;
        let labels: Vec<FrameLabel> = ds.labels.iter().take(limit).cloned().collect();
        return labels
            .into_par_iter()
            .map(|l| {
                let d = ds.load_depth(&l)?;
                Ok((l, d))
            })
            .collect();
    }
    let ds = BiwiDataset::open(dir).with_context(|| {
        format!(
            "{} is neither a gen dataset (labels.jsonl) nor Biwi frames",
            dir.display()
        )
    })?;
    let labels: Vec<FrameLabel> = ds.labels().into_iter().take(limit).collect();
    labels
        .into_par_iter()
        .map(|l| {
            let d = ds.load_depth(&l)?;
            Ok((l, d))
        })
        .collect()
}

/// Statistics of every frame, in parallel.
pub fn stats_of(frames: &[(FrameLabel, DepthImage)]) -> Vec<FrameStats> {
    frames
        .par_iter()
        .map(|(l, d)| label_frame_stats(d, l))
        .collect()
}

/// Compare real and synthetic frames; write `realism.json`, `realism.md` (the table in Markdown)
/// and `montage.png` into `out`.
pub fn realism_report(
    real_dir: &Path,
    synth_dir: &Path,
    out: Option<&Path>,
    limit: usize,
) -> Result<Report> {
    let real = load_frames(real_dir, limit)?;
    let synth = load_frames(synth_dir, limit)?;
    if real.is_empty() || synth.is_empty() {
        bail!(
            "no frames to compare ({} real, {} synthetic)",
            real.len(),
            synth.len()
        );
    }
    let report = compare(&stats_of(&real), &stats_of(&synth));
    if let Some(out) = out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let json = serde_json::to_string_pretty(&report)?;
        let path = out.join("realism.json");
        std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
        let path = out.join("realism.md");
        std::fs::write(&path, report.to_markdown())
            .with_context(|| format!("writing {}", path.display()))?;
        let matches = match_poses(
            &real.iter().map(|(l, _)| l.pose()).collect::<Vec<_>>(),
            &synth.iter().map(|(l, _)| l.pose()).collect::<Vec<_>>(),
        );
        let mut tiles = Vec::new();
        for ((l, d), m) in real.iter().zip(matches).take(8) {
            tiles.push(tile("real", l, d));
            if let Some(i) = m {
                tiles.push(tile("synthetic", &synth[i].0, &synth[i].1));
            }
        }
        let opts = MontageOptions {
            columns: Some(2),
            ..Default::default()
        };
        write_montage_with(&tiles, &out.join("montage.png"), &opts)?;
    }
    Ok(report)
}

fn tile(kind: &str, l: &FrameLabel, d: &DepthImage) -> (DepthImage, [f64; 2], String) {
    (
        d.clone(),
        l.center_px,
        format!(
            "{kind} {} p{:.0} y{:.0} r{:.0} z{:.0}",
            l.id, l.pitch, l.yaw, l.roll, l.center_mm[2]
        ),
    )
}

/// A montage of the first `count` frames of a dataset.
pub fn preview(dir: &Path, count: usize, out: &Path) -> Result<()> {
    let frames = load_frames(dir, count)?;
    if frames.is_empty() {
        bail!("{} has no frames", dir.display());
    }
    let tiles: Vec<_> = frames.iter().map(|(l, d)| tile("", l, d)).collect();
    let opts = MontageOptions {
        columns: Some(frames.len().min(6)),
        ..Default::default()
    };
    write_montage_with(&tiles, out, &opts)?;
    Ok(())
}
