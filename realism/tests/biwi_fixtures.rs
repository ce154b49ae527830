//! The statistics on the three real Biwi frames against kinect.md Part 4.

use std::path::{Path, PathBuf};

use glam::DVec3;
use headpose_core::{DepthImage, Intrinsics};
use headpose_realism::{FrameStats, frame_stats, summarise};

fn fixtures() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/biwi/fanelli_demo");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: {} is absent (the real Biwi fixtures live in ../shared beside the repository)",
            dir.display()
        );
        None
    }
}

/// Biwi `depth.bin`: LE i32 width, i32 height, then runs of (i32 empty, i32 full, full x i16 mm).
fn read_depth_bin(path: &Path) -> DepthImage {
    let b = std::fs::read(path).unwrap();
    let i32_at = |o: usize| i32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let (w, h) = (i32_at(0) as u32, i32_at(4) as u32);
    let mut img = DepthImage::new(w, h);
    let (mut p, mut o) = (0usize, 8usize);
    while p < img.data.len() {
        let (empty, full) = (i32_at(o) as usize, i32_at(o + 4) as usize);
        o += 8;
        p += empty;
        for _ in 0..full {
            img.data[p] = i16::from_le_bytes([b[o], b[o + 1]]) as u16;
            o += 2;
            p += 1;
        }
    }
    assert_eq!(p, img.data.len(), "{}", path.display());
    img
}

fn read_pose_centre(path: &Path) -> DVec3 {
    let b = std::fs::read(path).unwrap();
    let f = |i: usize| f32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap()) as f64;
    DVec3::new(f(0), f(1), f(2))
}

fn load_all(dir: &Path) -> Vec<(String, FrameStats)> {
    ["00100", "00200", "00300"]
        .iter()
        .map(|id| {
            let d = read_depth_bin(&dir.join(format!("frame_{id}_depth.bin")));
            let c = read_pose_centre(&dir.join(format!("frame_{id}_pose.bin")));
            (id.to_string(), frame_stats(&d, &Intrinsics::KINECT_V1, c))
        })
        .collect()
}

#[test]
fn dump_fixture_stats() {
    let Some(dir) = fixtures() else { return };
    for (id, s) in load_all(&dir) {
        eprintln!("{id}: {}", serde_json::to_string_pretty(&s).unwrap());
    }
}
