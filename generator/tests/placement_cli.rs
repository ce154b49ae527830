//! `gen --center-u / --center-v` end to end: the head centres land in the ranges, config.json
//! records them (and leaves them out when unset), and bad ranges are clear errors.

mod common;
use common::config;
use std::path::Path;

fn gen_run(dir: &Path, args: &[&str]) -> std::process::Output {
    common::gen_run(6, dir, args)
}

#[test]
fn centre_ranges_place_the_head_and_are_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let (placed, plain) = (tmp.path().join("placed"), tmp.path().join("plain"));
    let out = gen_run(
        &placed,
        &["--center-u", "360..390", "--center-v", "185..200"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let p = &config(&placed)["placement"];
    assert_eq!(p["center_u_px"]["min"], 360.0);
    assert_eq!(p["center_u_px"]["max"], 390.0);
    assert_eq!(p["center_v_px"]["min"], 185.0);
    assert_eq!(p["center_v_px"]["max"], 200.0);
    let labels = std::fs::read_to_string(placed.join("labels.jsonl")).unwrap();
    assert_eq!(labels.lines().count(), 6);
    for l in labels.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        let (u, w) = (
            v["center_px"][0].as_f64().unwrap(),
            v["center_px"][1].as_f64().unwrap(),
        );
        assert!((360.0 - 1e-6..=390.0 + 1e-6).contains(&u), "u {u}");
        assert!((185.0 - 1e-6..=200.0 + 1e-6).contains(&w), "v {w}");
    }
    assert!(gen_run(&plain, &[]).status.success());
    let p = &config(&plain)["placement"];
    assert!(p.get("center_u_px").is_none() && p.get("center_v_px").is_none());
    // Resuming the placed folder without the ranges is refused: they are part of the settings.
    let again = gen_run(&placed, &[]);
    assert!(!again.status.success());
}

#[test]
fn bad_centre_ranges_are_explained() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (
            &["--center-v", "400..500"][..],
            "--center-v 400..500 leaves the image",
        ),
        (
            &["--center-u", "-5..100"][..],
            "--center-u -5..100 leaves the image",
        ),
        (&["--center-u", "390..360"][..], "is empty"),
        (&["--center-v", "top"][..], "is not a number"),
    ] {
        let out = gen_run(&tmp.path().join("x"), args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
