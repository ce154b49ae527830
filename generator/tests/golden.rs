//! Rendered fixtures: small golden depth images of the procedural head at known poses, rendered
//! clean (no sensor effects) and compared with tolerances. Regenerate after an intended change
//! with `UPDATE_GOLDEN=1 cargo test -p headpose-gen --test golden` and look at the diff.

use std::path::PathBuf;

use glam::DVec3;
use headgen::frame::render_pose;
use headgen::head::HeadSource;
use headgen::sensor::Sensor;
use headpose_core::{DepthImage, EulerDeg, HeadPose, Intrinsics};

/// (name, pitch, yaw, roll, centre mm)
const CASES: [(&str, f64, f64, f64, [f64; 3]); 4] = [
    ("frontal", 0.0, 0.0, 0.0, [0.0, 0.0, 1000.0]),
    ("up_right_tilt", -25.0, 35.0, 12.0, [40.0, -30.0, 900.0]),
    ("down_left", 30.0, -60.0, -20.0, [-60.0, 40.0, 1200.0]),
    ("profile", 5.0, 75.0, 0.0, [0.0, 0.0, 800.0]),
];

fn camera() -> Intrinsics {
    Intrinsics::KINECT_V1.scaled(0.25)
}

fn render(pitch: f64, yaw: f64, roll: f64, c: [f64; 3]) -> DepthImage {
    // Built once for all renders of all tests.
    static SOURCE: std::sync::OnceLock<HeadSource> = std::sync::OnceLock::new();
    let source = SOURCE.get_or_init(|| HeadSource::load("procedural", 0..1, 1.0).unwrap());
    let pose = HeadPose::from_euler(EulerDeg::new(pitch, yaw, roll), DVec3::from_array(c));
    render_pose(source, 0, &pose, &camera(), &Sensor::Clean, 0)
}

fn golden_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{name}.png"))
}

#[test]
fn procedural_head_matches_golden_depth_images() {
    let update = std::env::var_os("UPDATE_GOLDEN").is_some();
    for (name, p, y, r, c) in CASES {
        let img = render(p, y, r, c);
        let path = golden_path(name);
        if update {
            img.write_png(&path).unwrap();
            continue;
        }
        let gold = DepthImage::read_png(&path)
            .unwrap_or_else(|e| panic!("{e}: run with UPDATE_GOLDEN=1 to create it"));
        assert_eq!(
            (gold.width, gold.height),
            (img.width, img.height),
            "{name}: size"
        );
        let (mut sil_diff, mut both, mut close, mut worst) = (0usize, 0usize, 0usize, 0u16);
        for (a, b) in img.data.iter().zip(&gold.data) {
            match (*a > 0, *b > 0) {
                (true, true) => {
                    both += 1;
                    let d = a.abs_diff(*b);
                    close += (d <= 1) as usize;
                    worst = worst.max(d);
                }
                (false, false) => {}
                _ => sil_diff += 1,
            }
        }
        let sil = gold.valid_count();
        assert!(sil > 500, "{name}: golden image has only {sil} head pixels");
        assert!(
            sil_diff * 100 <= sil,
            "{name}: silhouettes differ at {sil_diff} of {sil} pixels"
        );
        assert!(
            close * 1000 >= both * 995,
            "{name}: only {close} of {both} pixels within 1 mm"
        );
        assert!(worst <= 10, "{name}: a pixel differs by {worst} mm");
    }
}

#[test]
fn frontal_head_is_where_the_pose_puts_it() {
    // The head-frame origin (eye midpoint) projects to the image centre for a centred frontal
    // pose; the face in front of it is nearer than the centre by roughly the depth of the eyes.
    let img = render(0.0, 0.0, 0.0, [0.0, 0.0, 1000.0]);
    let k = camera();
    let at = |x: f64, y: f64| img.get(x.round() as u32, y.round() as u32);
    let centre = at(k.cx, k.cy);
    assert!(
        (900..=990).contains(&centre),
        "depth at the projected head centre: {centre}"
    );
    // Left-right symmetric silhouette about the projected centre column.
    let cols: Vec<u32> = (0..img.width)
        .filter(|&x| (0..img.height).any(|y| img.get(x, y) > 0))
        .collect();
    let mid = (cols[0] + cols[cols.len() - 1]) as f64 / 2.0;
    assert!(
        (mid - k.cx).abs() <= 1.0,
        "silhouette centre column {mid} vs cx {}",
        k.cx
    );
    // The nose is the nearest point, just below the centre.
    let (mut best, mut bx, mut by) = (u16::MAX, 0, 0);
    for y in 0..img.height {
        for x in 0..img.width {
            let d = img.get(x, y);
            if d > 0 && d < best {
                (best, bx, by) = (d, x, y);
            }
        }
    }
    assert!(
        (bx as f64 - k.cx).abs() <= 1.5 && by as f64 > k.cy,
        "nose at ({bx}, {by})"
    );
}

#[test]
fn label_centre_projects_onto_the_head_for_any_pose() {
    // Whatever the rotation, the head centre lies inside the head, so its pixel is covered and the
    // surface there is nearer than the centre, by less than a head's depth.
    for (_, p, y, r, c) in CASES {
        let img = render(p, y, r, c);
        let uv = camera().project(DVec3::from_array(c)).unwrap();
        let d = img.get(uv.x.round() as u32, uv.y.round() as u32) as f64;
        assert!(
            d > 0.0 && d < c[2] && d > c[2] - 150.0,
            "pose ({p}, {y}, {r}): depth {d} at the centre pixel"
        );
    }
}
