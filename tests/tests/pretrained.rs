//! The network built into `eval` and `predict` (trainer/pretrained/): what a user gets before
//! training anything. These fail if the shipped weights stop matching the preprocessing or the
//! model code (a changed crop, normalisation or layer order reads as errors of tens of degrees).

use std::path::Path;

use headpose_tests::{fails, ok, shared};

/// Bounds on the built-in network's mean geodesic error (degrees) on the real fixture frames,
/// read with the paper's protocol (`eval --dataset biwi`, three anchor passes). Measured 4.95 on
/// M05's three frames (sequence 11) and 1.43 on F01's four (sequence 01); the bounds leave that
/// much room again. The mistakes they guard against are of a larger order (the demo convention's
/// reading of frame 11/00100 is 9 degrees of roll off; the frames' own rotation is 2.5 degrees),
/// though the bounds were not measured against those mistakes.
const GEODESIC_BOUND_M05: f64 = 6.5;
const GEODESIC_BOUND_F01: f64 = 2.5;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Mean absolute errors (pitch, roll, yaw) of an `eval` report.json.
fn mae(report: &serde_json::Value) -> [f64; 3] {
    let get = |k: &str| {
        report["metrics"][k]["mean"]
            .as_f64()
            .unwrap_or_else(|| panic!("report.json has no metrics.{k}.mean: {report}"))
    };
    [get("pitch"), get("roll"), get("yaw")]
}

#[test]
fn the_built_in_model_reads_the_procedural_head() {
    // The procedural head (`--meshes procedural`) is not what the network trained on (ICT
    // FaceKit persons):
    // measured 3.63 / 3.25 / 4.15 degrees on 200 frames (X6), against 28 / 26 / 33 for the constant
    // mean pose. 8 degrees leaves room for 24 frames' sampling error, not for a broken model.
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("heads");
    let out = tmp.path().join("eval");
    let gen_args = [
        "--count",
        "24",
        "--out",
        s(&data),
        "--identities",
        "1000..1008",
        "--meshes",
        "procedural",
    ];
    ok("gen", &[&gen_args[..], &["--seed", "9", "-q"]].concat());
    let table = ok("eval", &["--data", s(&data), "--out", s(&out), "--quiet"]);
    assert!(table.contains("this model"), "{table}");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let m = mae(&v);
    assert!(
        m.iter().all(|&e| e < 8.0),
        "built-in model MAE {m:?} on the procedural head"
    );
    assert_eq!(v["model"], "built-in:trainer/pretrained", "{v}");
    // A --model that is not there is an error naming it, not a silent fall-back to this one.
    let missing = tmp.path().join("no-such-run");
    let err = fails("eval", &["--model", s(&missing), "--data", s(&data)]);
    assert!(
        err.contains("no-such-run") && err.contains("does not exist"),
        "{err}"
    );
    // No frames is an error, not a perfect score.
    let err = fails("eval", &["--data", s(&data), "--max-frames", "0"]);
    assert!(err.contains("--max-frames 0"), "{err}");
}

#[test]
fn the_built_in_model_reads_the_real_biwi_fixtures() {
    let Some(sh) = shared() else {
        eprintln!("skipping: ../shared (the real Biwi fixture frames) is absent");
        return;
    };
    // The paper's protocol on the fixtures: crops placed from Biwi's labelled centre alone
    // (`--anchor-passes`), angles in Biwi's official convention and head frame. Measured with
    // the built-in network: see docs/experiments.md, "Real Biwi frames".
    let hpdb = sh.join("fixtures/biwi/hpdb");
    let tmp = tempfile::tempdir().unwrap();
    let read = |root: &Path, name: &str| -> serde_json::Value {
        let out = tmp.path().join(name);
        let args = [
            "--dataset",
            "biwi",
            "--root",
            s(root),
            "--out",
            s(&out),
            "--quiet",
        ];
        let table = ok("eval", &args);
        assert!(table.contains("Table 1, Biwi"), "{table}");
        assert!(table.contains("Rz(roll) Ry(yaw) Rx(pitch)"), "{table}");
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
    };
    for (root, name, frames, bound) in [
        (hpdb.clone(), "m05", 3, GEODESIC_BOUND_M05),
        (hpdb.join("01"), "f01", 4, GEODESIC_BOUND_F01),
    ] {
        let v = read(&root, name);
        assert_eq!(v["metrics"]["frames"], frames, "{v}");
        assert_eq!(v["convention"], "biwi", "{v}");
        assert_eq!(v["anchor_passes"], 3, "{v}");
        let g = v["metrics"]["geodesic"]["mean"].as_f64().unwrap();
        assert!(g < bound, "{name}: mean geodesic error {g} degrees: {v}");
    }
    // predict on a raw Biwi frame reads it the same way and names the convention.
    let depth = hpdb.join("11/frame_00100_depth.bin");
    let overlay = tmp.path().join("00100.png");
    let out = ok(
        "predict",
        &["--depth", s(&depth), "--overlay", s(&overlay), "--json"],
    );
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let err = v["geodesic_error_deg"].as_f64().unwrap();
    assert!(err < 10.0, "frame 00100: geodesic error {err} degrees: {v}");
    assert_eq!(v["head_frame"], "biwi", "{v}");
    assert!(overlay.is_file(), "no overlay");
}

#[test]
fn the_shipped_pair_reads_the_procedural_head() {
    // trainer/pair: Y2 and K4, the network of the other projector side (model.mirrored), read
    // as one ensemble. Measured on 200 frames of the procedural head (`gen --count 200 --seed 9
    // --meshes procedural`, one crop): Y2 3.48 / 3.18 / 4.16, K4 3.72 / 2.96 / 4.16, the pair 3.46 / 2.90 / 4.11;
    // three turns, median 3.50 / 2.91 / 4.13. K4 answers for the frame as given only if
    // its input is flipped and its answer mirrored back: either step alone turns the signs of
    // yaw and roll, tens of degrees off at these poses.
    // eval caches its crops in the run folder: read copies, so the checkout stays as it is.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../trainer/pair");
    let tmp = tempfile::tempdir().unwrap();
    let pair = tmp.path().join("pair");
    for run in ["Y2", "K4"] {
        std::fs::create_dir_all(pair.join(run)).unwrap();
        for f in ["model.json", "best.bpk", "run.json"] {
            std::fs::copy(shipped.join(run).join(f), pair.join(run).join(f)).unwrap();
        }
    }
    let data = tmp.path().join("heads");
    let gen_args = ["--count", "24", "--out", s(&data), "--seed", "9", "-q"];
    ok(
        "gen",
        &[
            &gen_args[..],
            &["--identities", "1000..1008", "--meshes", "procedural"],
        ]
        .concat(),
    );
    let read = |name: &str, extra: &[&str]| -> serde_json::Value {
        let out = tmp.path().join(name);
        let args = ["--data", s(&data), "--out", s(&out), "--quiet"];
        let table = ok("eval", &[&args[..], extra].concat());
        assert!(table.contains("this model"), "{table}");
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
    };
    let (y2, k4) = (pair.join("Y2"), pair.join("K4"));
    let alone = read("k4", &["--model", s(&k4)]);
    let m = mae(&alone);
    assert!(m.iter().all(|&e| e < 8.0), "K4 alone: MAE {m:?}");
    let both = read("pair", &["--model", s(&y2), "--ensemble", s(&k4)]);
    let m = mae(&both);
    assert!(m.iter().all(|&e| e < 8.0), "the pair: MAE {m:?}");
    assert_eq!(both["ensemble"][0], s(&k4), "{both}");
    // The pair as its numbers were measured best (trainer/pair/README.md): three turns, the median.
    let pair_args = [
        "--model",
        s(&y2),
        "--ensemble",
        s(&k4),
        "--roll-average",
        "5",
    ];
    let median = read(
        "median",
        &[&pair_args[..], &["--combine", "median"]].concat(),
    );
    let m = mae(&median);
    assert!(m.iter().all(|&e| e < 8.0), "the pair's median: MAE {m:?}");
    assert_eq!(median["combine"], "median", "{median}");
    // A member that crops otherwise cannot join: the built-in network crops as the pair does,
    // so this checks the other failure, a member that is not there.
    let missing = tmp.path().join("no-such-run");
    let err = fails(
        "eval",
        &[
            "--model",
            s(&y2),
            "--ensemble",
            s(&missing),
            "--data",
            s(&data),
        ],
    );
    assert!(
        err.contains("--ensemble") && err.contains("no-such-run"),
        "{err}"
    );
}
