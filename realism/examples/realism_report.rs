//! End-to-end use of the crate (a template for `gen stats`):
//!
//! `cargo run --release -p headpose-realism --example realism_report -- REAL_DIR [SYNTH_DIR] [OUT_DIR]`
//!
//! REAL_DIR holds Biwi frames (`frame_XXXXX_depth.bin` with `frame_XXXXX_pose.bin` or
//! `frame_XXXXX_pose.txt`; Kinect v1 intrinsics), SYNTH_DIR a dataset written by `gen` (labels and
//! PNGs). Without SYNTH_DIR the real frames are compared with themselves. Prints the table and,
//! with OUT_DIR, writes `realism.json` and `montage.png` (each real frame beside the synthetic
//! frame nearest in pose and distance).

use std::path::{Path, PathBuf};

use headpose_core::{Dataset, DepthImage, HeadPose, Intrinsics};
use headpose_realdata::biwi;
use headpose_realism::{FrameStats, compare, frame_stats, label_frame_stats, match_poses};

struct Frame {
    name: String,
    depth: DepthImage,
    k: Intrinsics,
    pose: HeadPose,
}

fn real_frames(dir: &Path) -> Vec<Frame> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("read REAL_DIR")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with("_depth.bin"))
        .collect();
    names.sort();
    names
        .into_iter()
        .filter_map(|p| {
            let stem = p
                .to_string_lossy()
                .trim_end_matches("_depth.bin")
                .to_string();
            let pose = if Path::new(&format!("{stem}_pose.bin")).exists() {
                let (c, e) = biwi::read_pose_bin(format!("{stem}_pose.bin")).ok()?;
                HeadPose::from_euler(e, c)
            } else {
                biwi::read_pose_txt(format!("{stem}_pose.txt")).ok()?
            };
            Some(Frame {
                name: Path::new(&stem).file_name()?.to_string_lossy().into_owned(),
                depth: biwi::read_depth_bin(&p).ok()?,
                k: Intrinsics::KINECT_V1,
                pose,
            })
        })
        .collect()
}

fn synthetic_frames(dir: &Path) -> Vec<(Frame, FrameStats)> {
    let ds = Dataset::open(dir).expect("open SYNTH_DIR");
    ds.labels
        .iter()
        .filter_map(|l| {
            let depth = ds.load_depth(l).ok()?;
            let stats = label_frame_stats(&depth, l);
            Some((
                Frame {
                    name: format!("synthetic {}", l.id),
                    depth,
                    k: l.intrinsics,
                    pose: l.pose(),
                },
                stats,
            ))
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(real_dir) = args.first() else {
        eprintln!("usage: realism_report REAL_DIR [SYNTH_DIR] [OUT_DIR]");
        std::process::exit(2);
    };
    let real = real_frames(Path::new(real_dir));
    let t = std::time::Instant::now();
    let real_stats: Vec<FrameStats> = real
        .iter()
        .map(|f| frame_stats(&f.depth, &f.k, f.pose.center))
        .collect();
    eprintln!(
        "{} real frames, {:.2} ms a frame",
        real.len(),
        t.elapsed().as_secs_f64() * 1e3 / real.len().max(1) as f64
    );
    let synth = match args.get(1) {
        Some(d) if !d.is_empty() => synthetic_frames(Path::new(d)),
        _ => Vec::new(),
    };
    let synth_stats: Vec<FrameStats> = if synth.is_empty() {
        real_stats.clone()
    } else {
        synth.iter().map(|(_, s)| s.clone()).collect()
    };
    let report = compare(&real_stats, &synth_stats);
    println!("{}", report.to_table());

    let Some(out) = args.get(2) else { return };
    let out = Path::new(out);
    std::fs::create_dir_all(out).expect("create OUT_DIR");
    let json = serde_json::to_string_pretty(&report).expect("serialise");
    std::fs::write(out.join("realism.json"), json).expect("write realism.json");
    let synth_poses: Vec<HeadPose> = synth.iter().map(|(f, _)| f.pose).collect();
    let matches = match_poses(
        &real.iter().map(|f| f.pose).collect::<Vec<_>>(),
        &synth_poses,
    );
    let mut tiles = Vec::new();
    for (f, m) in real.iter().zip(matches) {
        let tile = |f: &Frame| {
            let uv = f.k.project(f.pose.center).unwrap_or_default();
            (
                f.depth.clone(),
                [uv.x, uv.y],
                format!("{} z={:.0}", f.name, f.pose.center.z),
            )
        };
        tiles.push(tile(f));
        if let Some(i) = m {
            tiles.push(tile(&synth[i].0));
        }
    }
    let opts = headpose_realism::MontageOptions {
        columns: Some(if synth.is_empty() { 3 } else { 2 }),
        ..Default::default()
    };
    headpose_realism::write_montage_with(&tiles, &out.join("montage.png"), &opts)
        .expect("write montage");
    eprintln!("wrote {}", out.display());
}
