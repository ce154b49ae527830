//! `gen --look biwi|scene` and `gen --sensor kinect-v2` end to end: what the frames hold, what
//! config.json and the labels record, and the errors for bad values.

mod common;
use common::config;
use std::path::Path;

use headpose_core::DepthImage;

fn gen_run(dir: &Path, args: &[&str]) -> std::process::Output {
    common::gen_run(3, dir, args)
}

fn frames(dir: &Path) -> Vec<(serde_json::Value, DepthImage)> {
    let labels = std::fs::read_to_string(dir.join("labels.jsonl")).unwrap();
    labels
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let img = DepthImage::read_png(&dir.join(v["file"].as_str().unwrap())).unwrap();
            (v, img)
        })
        .collect()
}

#[test]
fn scene_look_keeps_a_sensed_background_and_biwi_look_does_not() {
    let tmp = tempfile::tempdir().unwrap();
    let (biwi, scene) = (tmp.path().join("biwi"), tmp.path().join("scene"));
    assert!(gen_run(&biwi, &[]).status.success());
    let out = gen_run(&scene, &["--look", "scene"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(config(&biwi)["look"]["kind"], "biwi");
    assert_eq!(config(&scene)["look"]["kind"], "scene");
    for ((lb, b), (ls, s)) in frames(&biwi).into_iter().zip(frames(&scene)) {
        assert!(lb["scene"].get("background").is_none());
        let wall = ls["scene"]["background"]["wall_mm"].as_f64().unwrap();
        assert!((1500.0..=3500.0).contains(&wall), "wall at {wall} mm");
        // Same pose, same person: the background only adds pixels.
        assert_eq!(lb["pitch"], ls["pitch"]);
        let n = (b.width * b.height) as f64;
        let (vb, vs) = (b.valid_count() as f64 / n, s.valid_count() as f64 / n);
        assert!(
            vb < 0.5 && vs > 0.7,
            "valid share biwi {vb:.3}, scene {vs:.3}"
        );
        // The background went through the sensor: far values on the OpenNI table, with holes
        // (projector shadows) inside the frame.
        let far: Vec<u16> = s.data.iter().copied().filter(|&d| d >= 1500).collect();
        assert!(far.len() as f64 > 0.3 * n);
        assert!(
            far.iter()
                .all(|&d| headpose_core::kinect::on_openni_table(d))
        );
        assert!(b.data.iter().all(|&d| d < 1500 || d == 0));
        assert!(vs < 0.995, "no holes in a sensed scene");
    }
}

#[test]
fn kinect_v2_sensor_uses_the_kinect_v2_camera_by_default() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("v2");
    let out = gen_run(&dir, &["--sensor", "kinect-v2", "--look", "scene"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cfg = config(&dir);
    assert_eq!(cfg["sensor"]["model"], "kinect-v2");
    assert_eq!(cfg["camera"], "kinect-v2");
    for (label, img) in frames(&dir) {
        assert_eq!((img.width, img.height), (512, 424));
        assert!(
            label["sensor"]["flying_prob"].is_number(),
            "drawn values recorded"
        );
        // Millimetre steps: far more distinct values than the Kinect v1 table has in range.
        let values: std::collections::BTreeSet<u16> =
            img.data.iter().copied().filter(|&d| d > 0).collect();
        assert!(values.len() > 1000, "{} distinct values", values.len());
    }
    // An explicit camera wins.
    let dir = tmp.path().join("v2-v1cam");
    let args = ["--sensor", "kinect-v2", "--camera", "kinect-v1"];
    assert!(gen_run(&dir, &args).status.success());
    assert_eq!(config(&dir)["camera"], "kinect-v1");
}

#[test]
fn bad_look_and_sensor_values_are_explained() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str); 6] = [
        (
            &["--scene-set", "hair_styles.curly=1"],
            "--scene-set `hair_styles.curly=1`: unknown parameter `hair_styles.curly`",
        ),
        (
            &["--scene-set", "body=sometimes"],
            "`sometimes` is not true or false",
        ),
        (
            &["--look", "studio"],
            "--look `studio`: expected biwi or scene",
        ),
        (
            &["--sensor", "kinect-v3"],
            "expected kinect-v1, kinect-v1-random, kinect-v2",
        ),
        (
            &["--sensor", "kinect-v2", "--sensor-set", "noise_k=1"],
            "unknown parameter `noise_k`",
        ),
        (
            &["--clean", "--sensor-set", "noise_k=1"],
            "needs a Kinect sensor",
        ),
    ];
    for (args, msg) in cases {
        let out = gen_run(&tmp.path().join("x"), args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            err.contains("error: ") && err.contains(msg),
            "{args:?}: {err}"
        );
    }
}
