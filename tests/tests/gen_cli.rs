//! End-to-end runs of `gen`: files, labels, determinism across threads and shards, resume,
//! and clear failures on bad input.

use std::collections::BTreeMap;
use std::path::Path;

use headpose_core::{Dataset, DepthImage};
use headpose_tests::{fails, ok};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file under a folder (relative path -> bytes), labels merged by frame id.
fn snapshot(dir: &Path) -> (BTreeMap<String, Vec<u8>>, Vec<String>) {
    let mut files = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().to_string();
                if rel.ends_with(".png") {
                    files.insert(rel, std::fs::read(&p).unwrap());
                }
            }
        }
    }
    let ds = Dataset::open(dir).unwrap();
    let labels = ds
        .labels
        .iter()
        .map(|l| serde_json::to_string(l).unwrap())
        .collect();
    (files, labels)
}

#[test]
fn gen_writes_a_labelled_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("data");
    let stdout = ok(
        "gen",
        &[
            "--count",
            "12",
            "--out",
            s(&out),
            "--seed",
            "7",
            "--quiet",
            "--exr",
        ],
    );
    assert!(
        stdout.contains("frames/s") && stdout.contains("on disk"),
        "{stdout}"
    );
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.len(), 12);
    let cfg = ds.config.as_ref().expect("config.json");
    assert_eq!(cfg["count"], 12);
    assert_eq!(cfg["seed"], 7);
    for (i, l) in ds.labels.iter().enumerate() {
        assert_eq!(l.id, i as u64);
        let img = ds.load_depth(l).unwrap();
        assert_eq!((img.width, img.height), (640, 480));
        let valid: Vec<u16> = img.data.iter().copied().filter(|&d| d > 0).collect();
        assert!(
            valid.len() > 3000,
            "frame {i}: {} valid pixels",
            valid.len()
        );
        // Kinect v1 output: every value on the OpenNI table, near the labelled distance.
        for &d in &valid {
            assert!(
                headpose_core::kinect::on_openni_table(d),
                "off-table depth {d}"
            );
        }
        let z = l.center_mm[2];
        let median = {
            let mut v = valid.clone();
            v.sort_unstable();
            v[v.len() / 2] as f64
        };
        assert!(
            (median - z).abs() < 200.0,
            "frame {i}: median depth {median}, centre z {z}"
        );
        // Angles (Biwi's official convention) and matrix agree; the sampled angles (the
        // internal convention) lie in the default ranges.
        assert_eq!(l.convention, headpose_core::Convention::REPORTED);
        let e = l.euler_in(l.convention);
        assert!(
            (e.pitch - l.pitch).abs() < 1e-6
                && (e.yaw - l.yaw).abs() < 1e-6
                && (e.roll - l.roll).abs() < 1e-6
        );
        let s = l.euler_project();
        assert!(s.pitch.abs() <= 60.0 && s.yaw.abs() <= 75.0 && s.roll.abs() <= 50.0);
        let uv = l.intrinsics.project(l.pose().center).unwrap();
        assert!((uv.x - l.center_px[0]).abs() < 1e-6 && (uv.y - l.center_px[1]).abs() < 1e-6);
        // The default head source: ICT FaceKit persons (the compact model inside gen).
        assert!(l.identity < 100 && l.mesh.starts_with("ict:"), "{}", l.mesh);
        assert_eq!(l.expressions.len(), 2);
        assert!(out.join(l.exr.as_ref().unwrap()).is_file());
    }
}

#[test]
fn same_seed_same_bytes_whatever_the_threads_and_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    let c = tmp.path().join("c");
    ok(
        "gen",
        &[
            "--count",
            "10",
            "--out",
            s(&a),
            "--seed",
            "3",
            "--threads",
            "1",
            "-q",
        ],
    );
    ok(
        "gen",
        &[
            "--count",
            "10",
            "--out",
            s(&b),
            "--seed",
            "3",
            "--threads",
            "2",
            "-q",
        ],
    );
    for shard in ["0/3", "2/3", "1/3"] {
        ok(
            "gen",
            &[
                "--count",
                "10",
                "--out",
                s(&c),
                "--seed",
                "3",
                "--shard",
                shard,
                "-q",
            ],
        );
    }
    let (fa, la) = snapshot(&a);
    let (fb, lb) = snapshot(&b);
    let (fc, lc) = snapshot(&c);
    assert_eq!(fa.len(), 10);
    assert!(fa == fb && la == lb, "thread count changed the output");
    assert!(fa == fc && la == lc, "shards differ from the unsharded run");
    assert!(c.join("labels-00001-of-00003.jsonl").is_file());
    // Another seed gives other frames.
    let d = tmp.path().join("d");
    ok(
        "gen",
        &["--count", "10", "--out", s(&d), "--seed", "4", "-q"],
    );
    assert_ne!(snapshot(&d).0, fa);
}

#[test]
fn interrupted_runs_resume_and_extend_without_duplicates() {
    let tmp = tempfile::tempdir().unwrap();
    let full = tmp.path().join("full");
    let part = tmp.path().join("part");
    ok("gen", &["--count", "9", "--out", s(&full), "-q", "--clean"]);
    ok("gen", &["--count", "5", "--out", s(&part), "-q", "--clean"]);
    // Simulate a crash mid-write: a torn last label line and a stray temporary file.
    let labels = part.join("labels.jsonl");
    let text = std::fs::read_to_string(&labels).unwrap();
    let cut = text.len() - 40;
    std::fs::write(&labels, &text[..cut]).unwrap();
    std::fs::write(part.join("depth/000000/000000009.png.tmp"), b"half").unwrap();
    let out = ok("gen", &["--count", "9", "--out", s(&part), "-q", "--clean"]);
    assert!(out.contains("resumed: 4 frames"), "{out}");
    let (ff, lf) = snapshot(&full);
    let (fp, lp) = snapshot(&part);
    assert_eq!(lf, lp, "labels after resume");
    assert_eq!(ff, fp, "frames after resume");
    // Re-running a complete dataset writes nothing new.
    let again = ok("gen", &["--count", "9", "--out", s(&part), "-q", "--clean"]);
    assert!(
        again.starts_with("resumed: 9") && again.contains("\n0 frames"),
        "{again}"
    );
    // Different settings into the same folder are refused.
    let err = fails(
        "gen",
        &["--count", "9", "--out", s(&part), "-q", "--seed", "99"],
    );
    assert!(err.contains("different settings"), "{err}");
}

#[test]
fn clean_mode_has_no_holes_inside_the_head() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("clean");
    ok(
        "gen",
        &[
            "--count",
            "3",
            "--out",
            s(&out),
            "-q",
            "--clean",
            "--pitch",
            "0",
            "--yaw",
            "0",
            "--roll",
            "0",
        ],
    );
    let ds = Dataset::open(&out).unwrap();
    for l in &ds.labels {
        let img: DepthImage = ds.load_depth(l).unwrap();
        let (u, v) = (l.center_px[0].round() as u32, l.center_px[1].round() as u32);
        // A 41x41 window around the centre of a frontal head is all face.
        for y in v - 20..=v + 20 {
            for x in u - 20..=u + 20 {
                assert!(img.get(x, y) > 0, "hole at ({x}, {y}) in a clean frame");
            }
        }
    }
}

#[test]
fn bad_input_fails_clearly() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o = s(&out);
    assert!(fails("gen", &["--count", "0", "--out", o]).contains("--count"));
    assert!(fails("gen", &["--out", o]).contains("--count"));
    assert!(fails("gen", &["--count", "3"]).contains("--out"));
    fails("gen", &["--count", "3", "--out", o, "--bogus"]);
    fails("gen", &["--count", "many", "--out", o]);
    assert!(
        fails(
            "gen",
            &["--count", "3", "--out", o, "--meshes", "/nonexistent/heads"]
        )
        .contains("/nonexistent/heads")
    );
    assert!(fails("gen", &["--count", "3", "--out", o, "--camera", "webcam"]).contains("webcam"));
    assert!(fails("gen", &["--count", "3", "--out", o, "--shard", "3/3"]).contains("shard"));
    assert!(fails("gen", &["--count", "3", "--out", o, "--yaw", "10..-10"]).contains("empty"));
    assert!(fails("gen", &["--count", "3", "--out", o, "--sensor", "lidar"]).contains("lidar"));
    // An unwritable output folder (a path under a regular file).
    let file = tmp.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let bad = file.join("sub");
    let err = fails("gen", &["--count", "3", "--out", s(&bad)]);
    assert!(
        err.contains("file/sub") || err.contains("Not a directory"),
        "{err}"
    );
    // A malformed mesh file.
    let mesh = tmp.path().join("broken.obj");
    std::fs::write(&mesh, "v 0 0 0\nf 1 2 3\n").unwrap();
    assert!(
        fails("gen", &["--count", "3", "--out", o, "--meshes", s(&mesh)]).contains("broken.obj")
    );
    assert!(
        !out.join("labels.jsonl").exists(),
        "a failed run must not leave a dataset behind"
    );
}

#[test]
fn gen_renders_a_user_obj_mesh() {
    // A closed box "head" in cm, +Y up, facing +Z.
    let tmp = tempfile::tempdir().unwrap();
    let mesh = tmp.path().join("box.obj");
    let mut obj = String::new();
    for i in 0..8 {
        let x = if i & 1 == 0 { -8.0 } else { 8.0 };
        let y = if i & 2 == 0 { -10.0 } else { 10.0 };
        let z = if i & 4 == 0 { -10.0 } else { 10.0 };
        obj.push_str(&format!("v {x} {y} {z}\n"));
    }
    for q in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        obj.push_str(&format!("f {} {} {} {}\n", q[0], q[1], q[2], q[3]));
    }
    std::fs::write(&mesh, obj).unwrap();
    let out = tmp.path().join("boxes");
    ok(
        "gen",
        &[
            "--count",
            "2",
            "--out",
            s(&out),
            "-q",
            "--clean",
            "--meshes",
            s(&mesh),
            "--two-sided",
        ],
    );
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.labels[0].mesh, "box.obj");
    assert!(ds.load_depth(&ds.labels[0]).unwrap().valid_count() > 1000);
}

#[test]
fn ict_facekit_heads_render_when_shared_meshes_exist() {
    let Some(shared) = headpose_tests::shared() else {
        eprintln!("skipped: ../shared (ICT FaceKit meshes) is absent");
        return;
    };
    let meshes = shared.join("meshes/ict-facekit");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ict");
    ok(
        "gen",
        &[
            "--count",
            "4",
            "--out",
            s(&out),
            "-q",
            "--meshes",
            s(&meshes),
            "--identities",
            "10..14",
        ],
    );
    let ds = Dataset::open(&out).unwrap();
    for l in &ds.labels {
        assert!(l.mesh.starts_with("ict:") && (10..14).contains(&l.identity));
        assert!(ds.load_depth(l).unwrap().valid_count() > 5000);
    }
}

#[test]
fn folders_of_another_head_frame_fit_are_not_resumed() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("old");
    ok("gen", &["--count", "2", "--out", s(&d), "-q", "--clean"]);
    let path = d.join("config.json");
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(cfg["head_frame"], "narrow-face");
    // A folder from before the field was recorded: persons fitted on the whole skin.
    cfg.as_object_mut().unwrap().remove("head_frame");
    std::fs::write(&path, serde_json::to_string_pretty(&cfg).unwrap()).unwrap();
    let err = fails("gen", &["--count", "4", "--out", s(&d), "-q", "--clean"]);
    assert!(
        err.contains("fitted on the whole skin") && err.contains("narrow face"),
        "{err}"
    );
}
