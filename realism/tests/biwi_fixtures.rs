//! The statistics on the three real Biwi frames against kinect.md Part 4.

use std::path::{Path, PathBuf};

use glam::DVec3;
use headpose_core::{DepthImage, Intrinsics};
use headpose_realism::{FrameStats, frame_stats, summarise};

fn fixtures() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/biwi/hpdb/11");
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

fn read_depth_bin(path: &Path) -> DepthImage {
    headpose_realdata::biwi::read_depth_bin(path).unwrap()
}

fn read_pose_centre(path: &Path) -> DVec3 {
    headpose_realdata::biwi::read_pose_bin(path).unwrap().0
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

/// kinect.md 4.2, frames 00100 / 00200 / 00300, with the tolerance of the printed precision
/// (half a unit of the last digit; 0 for counts).
const PART4: &[(&str, [f64; 3], f64)] = &[
    ("valid_fraction_image", [0.2366, 0.2348, 0.2363], 5e-5),
    ("valid_pixels", [72690.0, 72129.0, 72582.0], 0.0),
    ("depth_min_mm", [831.0, 831.0, 831.0], 0.0),
    ("depth_max_mm", [1030.0, 1030.0, 1026.0], 0.0),
    ("person_valid_fraction", [0.9922, 0.9947, 0.9921], 5e-5),
    ("head_center_z_mm", [913.9, 909.3, 901.1], 0.05),
    ("head_disk_radius_px", [63.0, 63.3, 63.9], 0.05),
    ("head_valid_fraction", [0.7798, 0.7862, 0.7701], 5e-5),
    ("head_hole_fraction", [0.0270, 0.0102, 0.0333], 5e-5),
    ("hole_blobs.count", [68.0, 58.0, 70.0], 0.0),
    ("hole_blobs.per_10k_person_px", [9.28, 8.00, 9.57], 5e-3),
    ("hole_pixels", [570.0, 383.0, 577.0], 0.0),
    ("hole_blobs.size_p50", [3.0, 2.0, 3.0], 0.0),
    ("hole_blobs.size_p90", [23.3, 11.9, 15.0], 0.05),
    ("hole_blobs.size_max", [59.0, 79.0, 155.0], 0.0),
    ("hole_blobs.count_1", [20.0, 14.0, 22.0], 0.0),
    ("hole_blobs.count_2-4", [20.0, 28.0, 24.0], 0.0),
    ("hole_blobs.count_5-16", [19.0, 11.0, 18.0], 0.0),
    ("hole_blobs.count_17-64", [9.0, 4.0, 4.0], 0.0),
    ("hole_blobs.count_65-256", [0.0, 1.0, 2.0], 0.0),
    ("hole_blobs.count_>=257", [0.0, 0.0, 0.0], 0.0),
    ("hole_blobs.area_share_1", [0.035, 0.037, 0.038], 5e-4),
    ("hole_blobs.area_share_2-4", [0.089, 0.188, 0.118], 5e-4),
    ("hole_blobs.area_share_5-16", [0.235, 0.227, 0.248], 5e-4),
    ("hole_blobs.area_share_17-64", [0.640, 0.342, 0.175], 5e-4),
    ("hole_blobs.area_share_65-256", [0.0, 0.206, 0.421], 5e-4),
    ("neighbour_equal_rate", [0.6545, 0.6551, 0.6505], 5e-5),
    (
        "neighbour_equal_rate_vertical",
        [0.6688, 0.6751, 0.6746],
        5e-5,
    ),
    ("abs_dz.p50", [0.0; 3], 0.0),
    ("abs_dz.p75", [2.0; 3], 0.0),
    ("abs_dz.p90", [3.0; 3], 0.0),
    ("abs_dz.p95", [3.0; 3], 0.0),
    ("abs_dz.p99", [5.0; 3], 0.0),
    ("abs_dk_share_0", [0.6545, 0.6551, 0.6505], 5e-5),
    ("abs_dk_share_1", [0.3166, 0.3145, 0.3192], 5e-5),
    ("abs_dk_share_2", [0.0217, 0.0233, 0.0229], 5e-5),
    ("abs_dk_share_3", [0.0038, 0.0031, 0.0036], 5e-5),
    ("abs_dk_share_>=4", [0.0035, 0.0041, 0.0037], 5e-5),
    ("jump_rate", [0.00024, 0.00013, 0.00010], 5e-6),
    ("on_table_share", [1.0; 3], 0.0),
    ("on_table_share_above_600", [1.0; 3], 0.0),
    ("shadow.px_left_of_near", [49.0, 32.0, 37.0], 0.0),
    ("shadow.px_right_of_near", [0.0, 0.0, 1.0], 0.0),
    ("shadow.gaps_left_of_near", [13.0, 5.0, 6.0], 0.0),
    ("shadow.gaps_right_of_near", [0.0, 0.0, 1.0], 0.0),
    ("shadow.asymmetry", [1.0, 1.0, 0.947], 5e-4),
    ("shadow.direct_steps_near_right", [2.0, 0.0, 1.0], 0.0),
    ("shadow.direct_steps_near_left", [15.0, 9.0, 6.0], 0.0),
    ("shadow.width_ratio_p50", [1.01, 2.29, 2.31], 5e-3),
    ("smooth_patches.count", [142.0, 152.0, 149.0], 0.0),
    ("smooth_patches.rms_p50", [1.035, 1.078, 1.089], 5e-4),
    ("smooth_patches.rms_p90", [2.054, 1.720, 1.757], 5e-4),
    ("near_hole_fraction", [0.0118, 0.0088, 0.0112], 5e-5),
    ("silhouette.area_px", [72885.0, 72284.0, 72891.0], 0.0),
    ("silhouette.perimeter_px", [1918.0, 1832.0, 1838.0], 0.0),
    (
        "silhouette.perimeter2_over_area",
        [50.47, 46.43, 46.35],
        5e-3,
    ),
    ("silhouette.perimeter_ratio", [1.0836, 1.0639, 1.0624], 5e-5),
];

#[test]
fn real_frames_reproduce_part4() {
    let Some(dir) = fixtures() else { return };
    let frames = load_all(&dir);
    let mut failures = Vec::new();
    for &(name, want, tol) in PART4 {
        for ((id, s), w) in frames.iter().zip(want) {
            match s.value(name) {
                Some(got) if (got - w).abs() <= tol + 1e-9 => {}
                got => failures.push(format!(
                    "{id} {name}: got {got:?}, Part 4 says {w} (± {tol})"
                )),
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Every statistic of the frame is defined on real frames.
    for (id, s) in &frames {
        for (name, v) in s.named_values() {
            assert!(v.is_some_and(f64::is_finite), "{id} {name} undefined");
        }
    }
}

#[test]
fn summary_of_the_real_frames() {
    let Some(dir) = fixtures() else { return };
    let stats: Vec<FrameStats> = load_all(&dir).into_iter().map(|(_, s)| s).collect();
    let sum = summarise(&stats);
    assert_eq!(sum.frames, 3);
    let v = sum.get("valid_fraction_image").unwrap();
    assert_eq!(v.n, 3);
    let (mean, lo, hi) = (v.mean.unwrap(), v.min.unwrap(), v.max.unwrap());
    assert!((0.2348..=0.2366).contains(&mean), "{mean}");
    assert!(
        (lo - 0.234795).abs() < 1e-6 && (hi - 0.236621).abs() < 1e-6,
        "{lo} {hi}"
    );
    assert_eq!(sum.get("on_table_share").unwrap().min, Some(1.0));
    let eq = sum.get("neighbour_equal_rate").unwrap().mean.unwrap();
    assert!((eq - 0.65).abs() < 0.01, "{eq}");
}

#[test]
fn montage_of_the_real_frames() {
    let Some(dir) = fixtures() else { return };
    let k = Intrinsics::KINECT_V1;
    let tiles: Vec<(DepthImage, [f64; 2], String)> = ["00100", "00200", "00300"]
        .iter()
        .map(|id| {
            let d = read_depth_bin(&dir.join(format!("frame_{id}_depth.bin")));
            let c = read_pose_centre(&dir.join(format!("frame_{id}_pose.bin")));
            let uv = k.project(c).unwrap();
            (d, [uv.x, uv.y], format!("biwi {id} z={:.0}", c.z))
        })
        .collect();
    // REALISM_MONTAGE_OUT=path keeps the picture for a look.
    let out = std::env::var_os("REALISM_MONTAGE_OUT").map(PathBuf::from);
    let tmp = tempfile::tempdir().unwrap();
    let path = out.unwrap_or_else(|| tmp.path().join("real.png"));
    headpose_realism::write_montage(&tiles, &path).unwrap();
    assert!(std::fs::metadata(&path).unwrap().len() > 1000);
}

/// The path `gen stats` takes for synthetic frames: a dataset folder (labels + 16-bit PNGs) read
/// with `headpose_core::Dataset`, here made of the real frames themselves, so every statistic
/// must come out identical and the report all "ok".
#[test]
fn dataset_round_trip_compares_equal() {
    use headpose_core::{FrameLabel, HeadPose, dataset};
    let Some(dir) = fixtures() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let k = Intrinsics::KINECT_V1;
    let mut labels = String::new();
    let mut real = Vec::new();
    for (i, id) in ["00100", "00200", "00300"].iter().enumerate() {
        let d = read_depth_bin(&dir.join(format!("frame_{id}_depth.bin")));
        let (c, e) =
            headpose_realdata::biwi::read_pose_bin(dir.join(format!("frame_{id}_pose.bin")))
                .unwrap();
        real.push(frame_stats(&d, &k, c));
        let file = dataset::frame_file(i as u64);
        let path = tmp.path().join(&file);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        d.write_png(&path).unwrap();
        // A label carries the project's origin; the statistics move it back to Biwi's centre.
        let pose = headpose_realdata::biwi::pose_from_bin(c, e).from_biwi_frame();
        let label = FrameLabel::new(i as u64, file, &pose, k, "biwi".into(), 0);
        labels += &serde_json::to_string(&label).unwrap();
        labels.push('\n');
    }
    std::fs::write(tmp.path().join(dataset::LABELS_FILE), labels).unwrap();
    let ds = headpose_core::Dataset::open(tmp.path()).unwrap();
    let synth: Vec<FrameStats> = ds
        .labels
        .iter()
        .map(|l| headpose_realism::label_frame_stats(&ds.load_depth(l).unwrap(), l))
        .collect();
    // Equal up to the last bit of the head centre (serde_json's default float parser may be one
    // ulp off on the label's centre).
    for (a, b) in synth.iter().zip(&real) {
        for ((name, x), (_, y)) in a.named_values().into_iter().zip(b.named_values()) {
            let (x, y) = (x.unwrap(), y.unwrap());
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1.0),
                "{name}: {x} vs {y}"
            );
        }
    }
    let report = headpose_realism::compare(&real, &synth);
    assert!(report.all_ok(), "{}", report.to_table());
    assert_eq!(report.no_data, 0);
    let poses: Vec<HeadPose> = ds.labels.iter().map(|l| l.pose()).collect();
    let m = headpose_realism::match_poses(&poses, &poses);
    assert_eq!(m, vec![Some(0), Some(1), Some(2)]);
}
