//! The real-data code paths end to end on generated data: `gen --layout biwi|ict3dhp` read back
//! through the Biwi and ICT-3DHP loaders, then `train --synthetic --finetune biwi` and
//! `eval --dataset biwi|ict3dhp` through the CLIs.

use std::path::Path;

use headpose_core::Dataset;
use headpose_core::pose::geodesic_deg;
use headpose_realdata::biwi::BiwiDataset;
use headpose_realdata::ict3dhp::IctDataset;
use headpose_tests::{fails, ok, shared};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The same frames in the project's layout and in `layout`.
fn gen_both(dir: &Path, layout: &str, extra: &[&str]) -> (std::path::PathBuf, std::path::PathBuf) {
    let own = dir.join(format!("{layout}-own"));
    let real = dir.join(format!("{layout}-layout"));
    let mut a = vec!["--out", s(&own), "-q"];
    a.extend_from_slice(extra);
    ok("gen", &a);
    let mut b = vec!["--out", s(&real), "--layout", layout, "-q"];
    b.extend_from_slice(extra);
    ok("gen", &b);
    (own, real)
}

#[test]
fn biwi_layout_round_trips_through_the_loader() {
    let tmp = tempfile::tempdir().unwrap();
    let (own, real) = gen_both(
        tmp.path(),
        "biwi",
        &["--count", "24", "--identities", "10..14", "--seed", "3"],
    );
    let own = Dataset::open(&own).unwrap();
    let biwi = BiwiDataset::open(&real).unwrap();
    assert_eq!(biwi.len(), 24);
    // Identity 10 + i is sequence i + 1.
    assert_eq!(biwi.sequence_ids(), vec![1, 2, 3, 4]);
    assert!(real.join("config.json").is_file());
    // Every generated frame is in its sequence, in id order, with the same depth and pose.
    let mut next = [0usize; 5];
    for l in &own.labels {
        let seq = l.identity - 10 + 1;
        let wanted = [seq];
        let frames: Vec<_> = biwi.frames_of(&wanted).collect();
        let f = frames[next[seq as usize]];
        next[seq as usize] += 1;
        assert_eq!(
            f.load_depth().unwrap(),
            own.load_depth(l).unwrap(),
            "frame {}",
            l.id
        );
        assert_eq!(f.intrinsics, l.intrinsics);
        // The files hold Biwi's head frame; mapped to ours it is the label's pose.
        let ours = f.pose.from_biwi_frame();
        let err = geodesic_deg(&ours.rotation, &l.pose().rotation);
        assert!(err < 1e-3, "frame {}: rotation off by {err} degrees", l.id);
        let dc = (ours.center - l.pose().center).length();
        assert!(dc < 1e-3, "frame {}: centre off by {dc} mm", l.id);
    }
    // A layout export is written whole: an existing folder is refused, not mixed into.
    let err = fails(
        "gen",
        &["--count", "4", "--out", s(&real), "--layout", "biwi", "-q"],
    );
    assert!(err.contains("not empty"), "{err}");
    // No leftover temporary folder.
    let hidden: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(hidden.is_empty(), "{hidden:?}");
}

#[test]
fn ict_layout_round_trips_through_the_loader() {
    let tmp = tempfile::tempdir().unwrap();
    let (own, real) = gen_both(
        tmp.path(),
        "ict3dhp",
        &[
            "--count",
            "20",
            "--identities",
            "0..3",
            "--seed",
            "5",
            "--camera",
            "ict3dhp",
        ],
    );
    let own = Dataset::open(&own).unwrap();
    let ict = IctDataset::open(&real).unwrap();
    assert_eq!(ict.len(), 20);
    // The camera follows the layout: the registered ICT-3DHP camera.
    assert_eq!(own.labels[0].intrinsics, headpose_core::Intrinsics::ICT3DHP);
    let seqs: Vec<u32> = ict.sequences.iter().filter_map(|q| q.id).collect();
    assert_eq!(seqs, vec![2, 4, 6]);
    for q in &ict.sequences {
        let mine: Vec<_> = own
            .labels
            .iter()
            .filter(|l| [2, 4, 6][l.identity as usize] == q.id.unwrap())
            .collect();
        assert_eq!(q.frames.len(), mine.len());
        for (f, l) in q.frames.iter().zip(mine) {
            assert_eq!(f.load_depth().unwrap(), own.load_depth(l).unwrap());
            let err = geodesic_deg(&f.pose.rotation, &l.pose().rotation);
            assert!(err < 1e-3, "rotation off by {err} degrees");
        }
    }
    // More identities than ICT-3DHP has sequences, or another camera: refused up front.
    let e = fails(
        "gen",
        &[
            "--count",
            "4",
            "--out",
            s(&tmp.path().join("x")),
            "--layout",
            "ict3dhp",
            "--identities",
            "0..11",
        ],
    );
    assert!(e.contains("at most 10"), "{e}");
    let e = fails(
        "gen",
        &[
            "--count",
            "4",
            "--out",
            s(&tmp.path().join("y")),
            "--layout",
            "ict3dhp",
            "--camera",
            "kinect-v1",
            "--identities",
            "0..2",
        ],
    );
    assert!(e.contains("--camera ict3dhp"), "{e}");
}

#[test]
fn pretrain_finetune_eval_on_generated_real_layouts() {
    let tmp = tempfile::tempdir().unwrap();
    let syn = tmp.path().join("syn");
    let biwi = tmp.path().join("biwi");
    let ict = tmp.path().join("ict");
    let run = tmp.path().join("run");
    let small = ["--no-body", "--no-hair", "-q"];
    let mut a = vec!["--count", "64", "--out", s(&syn), "--identities", "0..6"];
    a.extend_from_slice(&small);
    ok("gen", &a);
    // 14 Biwi "sequences" (people 500..514): 11 and 12 are the protocol's test subjects.
    let mut b = vec![
        "--count",
        "112",
        "--out",
        s(&biwi),
        "--layout",
        "biwi",
        "--identities",
        "500..514",
        "--seed",
        "1",
    ];
    b.extend_from_slice(&small);
    ok("gen", &b);
    let mut c = vec![
        "--count",
        "24",
        "--out",
        s(&ict),
        "--layout",
        "ict3dhp",
        "--identities",
        "900..903",
        "--seed",
        "2",
    ];
    c.extend_from_slice(&small);
    ok("gen", &c);

    // Without a Biwi root: a message on how to get the dataset.
    let e = fails(
        "train",
        &[
            "--synthetic",
            "--data",
            s(&syn),
            "--finetune",
            "biwi",
            "--out",
            s(&tmp.path().join("r0")),
        ],
    );
    assert!(e.contains("--biwi-root") && e.contains("download"), "{e}");

    let train_args = [
        "--synthetic",
        "--data",
        s(&syn),
        "--finetune",
        "biwi",
        "--biwi-root",
        s(&biwi),
        "--out",
        s(&run),
        "--epochs",
        "1",
        "--finetune-epochs",
        "1",
        "--batch-size",
        "16",
        "--quiet",
    ];
    ok("train", &train_args);
    for f in ["pretrain/best.bpk", "best.bpk", "run.json", "log.json"] {
        assert!(run.join(f).is_file(), "train wrote no {f}");
    }
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("run.json")).unwrap()).unwrap();
    // Fine-tuned from the pre-trained run, never on the test sequences 11 and 12.
    assert!(
        info["init"].as_str().unwrap().ends_with("pretrain"),
        "{info}"
    );
    let seqs: Vec<u64> = info["data"][0]["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert!(!seqs.contains(&11) && !seqs.contains(&12), "{seqs:?}");
    assert_eq!(seqs.len(), 12);
    // Rerunning the finished command resumes both stages (nothing to redo).
    ok("train", &train_args);

    let table = ok(
        "eval",
        &[
            "--model",
            s(&run),
            "--dataset",
            "biwi",
            "--root",
            s(&biwi),
            "--out",
            s(&tmp.path().join("eval-biwi")),
            "--quiet",
        ],
    );
    for w in [
        "Table 1",
        "Venturelli 2017, Siamese",
        "this model",
        "[11, 12]",
        "geodesic",
        "Rz(roll) Ry(yaw) Rx(pitch)",
    ] {
        assert!(table.contains(w), "eval table lacks `{w}`:\n{table}");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("eval-biwi/report.json")).unwrap())
            .unwrap();
    // 16 test frames: sequences 11 and 12 only.
    let n11_12 = BiwiDataset::open(&biwi)
        .unwrap()
        .frames_of(&[11, 12])
        .count() as u64;
    assert_eq!(report["metrics"]["frames"].as_u64(), Some(n11_12));

    let table = ok(
        "eval",
        &[
            "--model",
            s(&run),
            "--dataset",
            "ict3dhp",
            "--root",
            s(&ict),
            "--out",
            s(&tmp.path().join("eval-ict")),
            "--quiet",
        ],
    );
    for w in ["Table 2", "first-frame-relative", "9.8 ± 10.1"] {
        assert!(table.contains(w), "eval table lacks `{w}`:\n{table}");
    }
    assert!(tmp.path().join("eval-ict/report-relative.json").is_file());

    // The real fixture frames, directly (skipped without ../shared).
    match shared() {
        None => eprintln!("skipping the fixture part: ../shared is absent"),
        Some(sh) => {
            let fx = sh.join("fixtures/biwi/hpdb/11");
            let table = ok(
                "eval",
                &[
                    "--model",
                    s(&run),
                    "--dataset",
                    "biwi",
                    "--root",
                    s(&fx),
                    "--out",
                    s(&tmp.path().join("eval-fx")),
                    "--quiet",
                ],
            );
            assert!(table.contains("not the paper's protocol"), "{table}");
            // predict on a depth.bin alone: camera from depth.cal, centre and truth from the
            // pose file beside it.
            let bin = std::fs::read_dir(&fx)
                .unwrap()
                .flatten()
                .map(|e| e.path())
                .find(|p| p.to_string_lossy().ends_with("_depth.bin"))
                .unwrap();
            let out = ok(
                "predict",
                &[
                    "--model",
                    s(&run),
                    "--depth",
                    s(&bin),
                    "--overlay",
                    s(&tmp.path().join("fx.png")),
                    "--json",
                ],
            );
            let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
            assert!(v["truth"]["yaw"].is_f64(), "{v}");
            assert!(v["geodesic_error_deg"].as_f64().unwrap() >= 0.0, "{v}");
            // The same frame, the same crop centre (Biwi's centre moved to our origin) and so
            // the same angles as eval's (its predictions.csv rounds to 3 decimals).
            let frame: u64 = bin.file_name().unwrap().to_string_lossy()[6..11]
                .parse()
                .unwrap();
            let csv = std::fs::read_to_string(tmp.path().join("eval-fx/predictions.csv")).unwrap();
            let row: Vec<f64> = csv
                .lines()
                .skip(1)
                .map(|l| l.split(',').collect::<Vec<_>>())
                .find(|c| c[0].parse::<u64>().unwrap() % 100_000 == frame)
                .unwrap()[5..8]
                .iter()
                .map(|x| x.parse().unwrap())
                .collect();
            for (name, want) in ["pitch", "yaw", "roll"].iter().zip(row) {
                let got = v[*name].as_f64().unwrap();
                assert!(
                    (got - want).abs() < 2e-3,
                    "{name}: predict {got}, eval {want}"
                );
            }
        }
    }
}
