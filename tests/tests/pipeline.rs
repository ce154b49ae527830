//! The whole user journey through the CLIs: gen -> train -> eval -> predict, on tiny data.

use std::path::Path;

use headpose_core::Dataset;
use headpose_tests::{fails, ok};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn gen_train_eval_predict() {
    let tmp = tempfile::tempdir().unwrap();
    let train_data = tmp.path().join("train");
    let test_data = tmp.path().join("test");
    let run = tmp.path().join("run");
    let train_args = [
        "--synthetic",
        "--data",
        s(&train_data),
        "--out",
        s(&run),
        "--epochs",
        "2",
        "--quiet",
    ];
    // Training people 0..8, test people 1000..1004: the test identities are never seen.
    ok(
        "gen",
        &[
            "--count",
            "96",
            "--out",
            s(&train_data),
            "--identities",
            "0..8",
            "-q",
        ],
    );
    ok(
        "gen",
        &[
            "--count",
            "16",
            "--out",
            s(&test_data),
            "--identities",
            "1000..1004",
            "--seed",
            "9",
            "-q",
        ],
    );
    ok("train", &train_args);
    for f in ["best.bpk", "model.json", "log.json", "curves.png"] {
        assert!(run.join(f).is_file(), "train wrote no {f}");
    }
    let log: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("log.json")).unwrap()).unwrap();
    assert!(
        log.to_string().contains("val"),
        "log.json has no validation entries: {log}"
    );

    // Re-running the finished command resumes (nothing to do) instead of starting over.
    ok("train", &train_args);

    // A warm restart: --init with --synthetic starts from the run's weights, so at a learning
    // rate too small to move them the first epoch validates like the run's best.
    let warm = tmp.path().join("warm");
    let mut warm_args = vec!["--synthetic", "--data", s(&train_data), "--init", s(&run)];
    warm_args.extend(["--out", s(&warm), "--epochs", "1", "--quiet"]);
    warm_args.extend(["--lr-start=1e-7", "--lr-end=1e-7", "--no-augment"]);
    ok("train", &warm_args);
    let best = |dir: &Path| {
        let log: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("log.json")).unwrap()).unwrap();
        log["best_val_mae_mean_deg"].as_f64().unwrap()
    };
    let (cold, warmed) = (best(&run), best(&warm));
    assert!(
        (warmed - cold).abs() < 0.05 * cold,
        "warm start {warmed} vs its init {cold}"
    );
    // A wider network starts from the trained one widened: it computes what its init did.
    let wide = tmp.path().join("wide");
    let mut wide_args = warm_args.clone();
    let out_at = wide_args.iter().position(|a| *a == "--out").unwrap() + 1;
    wide_args[out_at] = s(&wide);
    wide_args.extend(["--features", "150", "--hidden", "100"]);
    ok("train", &wide_args);
    let model: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wide.join("model.json")).unwrap()).unwrap();
    assert_eq!(
        (model["features"].as_u64(), model["hidden"].as_u64()),
        (Some(150), Some(100))
    );
    let widened = best(&wide);
    assert!(
        (widened - cold).abs() < 0.05 * cold,
        "widened start {widened} vs its init {cold}"
    );

    // eval of the run on the test frames into `out`, with `extra` flags.
    let eval_into = |out: &Path, extra: &[&str]| -> String {
        let args = ["--model", s(&run), "--data", s(&test_data), "--out", s(out)];
        ok("eval", &[&args[..], extra].concat())
    };
    let eval_out = tmp.path().join("eval");
    let table = eval_into(&eval_out, &[]);
    for word in ["pitch", "roll", "yaw", "Venturelli"] {
        assert!(table.contains(word), "eval table lacks {word}:\n{table}");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(eval_out.join("report.json")).unwrap()).unwrap();
    assert!(report.to_string().contains("geodesic"), "{report}");
    // The test frames hold four persons: each one's constant share of the error is reported.
    assert_eq!(report["per_person"]["persons"], 4, "{report}");
    assert!(table.contains("per person (4 persons)"), "{table}");
    // Every frame falls in one band of |yaw|.
    let bands = report["by_yaw"].as_array().expect("by_yaw");
    let in_bands: u64 = bands.iter().map(|b| b["frames"].as_u64().unwrap()).sum();
    assert_eq!(
        Some(in_bands),
        report["metrics"]["frames"].as_u64(),
        "{report}"
    );
    assert!(table.contains("by |yaw|"), "{table}");
    // The error about the head's own axes: three finite, non-negative means, no larger in sum
    // than the geodesic error allows (each component is at most the rotation's angle).
    let axes = &report["head_axes"];
    let geo = report["metrics"]["geodesic"]["mean"].as_f64().unwrap();
    for k in ["nod", "turn", "tilt"] {
        let v = axes[k].as_f64().unwrap_or(f64::NAN);
        assert!(
            (0.0..=geo + 1e-9).contains(&v),
            "{k} {v} vs geodesic {geo}: {report}"
        );
    }
    assert!(table.contains("head's own axes"), "{table}");

    // `--combine median --per-crop`: each prediction is the per-angle median over the three
    // turns of the nine centres' mean, recomputed here from crops.csv.
    let median_out = tmp.path().join("eval-median");
    let tta = ["--center-average", "2.5", "--roll-average", "5"];
    eval_into(
        &median_out,
        &[&tta[..], &["--combine", "median", "--per-crop", "--quiet"]].concat(),
    );
    check_median(&median_out);

    let ds = Dataset::open(&test_data).unwrap();
    let l = &ds.labels[0];
    let depth = ds.depth_path(l);
    let c = format!("{},{},{}", l.center_mm[0], l.center_mm[1], l.center_mm[2]);
    let overlay = tmp.path().join("overlay.png");
    // predict on that frame with the run, its overlay, JSON out, and `extra` flags.
    let frame_args = |extra: &[&'static str]| -> Vec<String> {
        let mut v: Vec<String> = ["--model", s(&run), "--depth", s(&depth), "--center", &c]
            .iter()
            .map(|a| a.to_string())
            .collect();
        v.extend(["--overlay", s(&overlay), "--json"].map(String::from));
        v.extend(extra.iter().map(|a| a.to_string()));
        v
    };
    let predict_json = |args: Vec<String>| -> serde_json::Value {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = ok("predict", &args);
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}"))
    };
    let pred = predict_json(frame_args(&[]));
    for k in ["pitch", "yaw", "roll"] {
        let v = pred[k]
            .as_f64()
            .unwrap_or_else(|| panic!("no {k} in {pred}"));
        assert!(v.abs() <= 180.0);
    }
    assert!(overlay.is_file());
    let mirrored = predict_json(frame_args(&["--mirror-average"]));
    assert_eq!(mirrored["mirror_average"], true, "{mirrored}");
    assert_ne!(
        mirrored["yaw"], pred["yaw"],
        "mirror averaging changed nothing"
    );
    // An ensemble of the network with itself is the network: a mean, not a sum.
    let mut twice_args = frame_args(&["--ensemble"]);
    twice_args.push(s(&run).to_string());
    let twice = predict_json(twice_args);
    assert_eq!(twice["ensemble"][0], s(&run), "{twice}");
    for k in ["pitch", "yaw", "roll"] {
        let (a, b) = (twice[k].as_f64().unwrap(), pred[k].as_f64().unwrap());
        assert!((a - b).abs() < 1e-4, "{k}: {a} against {b} alone");
    }
    // The median of the turned crops: the run twice over is the run alone (each network-and-
    // turn mean doubled leaves the median where it was); the JSON names the combination.
    let median = predict_json(frame_args(&["--roll-average", "5", "--combine", "median"]));
    assert_eq!(median["combine"], "median", "{median}");
    let mut twice_args = frame_args(&["--roll-average", "5", "--combine", "median", "--ensemble"]);
    twice_args.push(s(&run).to_string());
    let twice = predict_json(twice_args);
    for k in ["pitch", "yaw", "roll"] {
        let (a, b) = (twice[k].as_f64().unwrap(), median[k].as_f64().unwrap());
        assert!(
            (a - b).abs() < 1e-4,
            "{k}: median {a} twice against {b} alone"
        );
    }
    let missing = tmp.path().join("no-such-run");
    let mut bad = frame_args(&["--ensemble"]);
    bad.push(s(&missing).to_string());
    let bad: Vec<&str> = bad.iter().map(String::as_str).collect();
    let e = fails("predict", &bad);
    assert!(e.contains("--ensemble"), "{e}");

    // Bad input: clear errors, no panics.
    fails(
        "eval",
        &[
            "--model",
            s(&tmp.path().join("nope")),
            "--data",
            s(&test_data),
        ],
    );
    fails(
        "predict",
        &[
            "--model",
            s(&run),
            "--depth",
            s(&tmp.path().join("missing.png")),
            "--center",
            &c,
        ],
    );
    fails(
        "train",
        &[
            "--synthetic",
            "--data",
            s(&tmp.path().join("void")),
            "--out",
            s(&run),
        ],
    );
}

#[test]
fn out_of_range_augmentation_flags_are_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    for (flag, value) in [
        ("--patch-prob", "1.5"),
        ("--patch-min", "0.1"),
        ("--center-jitter", "-1"),
        ("--scale-jitter", "NaN"),
        ("--aug-noise", "1000"),
    ] {
        // `--flag=value`: clap would read a bare `-1` as a flag.
        let arg = format!("{flag}={value}");
        let err = fails(
            "train",
            &[
                "--synthetic",
                "--data",
                s(tmp.path()),
                "--out",
                s(&out),
                &arg,
            ],
        );
        assert!(err.contains(flag), "{flag} {value}: {err}");
    }
    assert!(!out.join("best.bpk").exists());
}

/// `train --filters/--features/--hidden` trains a network of other widths than the paper's:
/// model.json records them, a warm restart takes them from --init, a mismatch is refused by
/// name, and eval runs the network.
#[test]
fn a_wider_network_trains_restarts_onto_the_rotation_vector_and_evaluates() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let (run, warm) = (tmp.path().join("run"), tmp.path().join("warm"));
    ok(
        "gen",
        &[
            "--count",
            "48",
            "--out",
            s(&data),
            "--identities",
            "0..6",
            "-q",
        ],
    );
    let mut args = vec!["--synthetic", "--data", s(&data), "--out", s(&run)];
    args.extend([
        "--epochs",
        "1",
        "--quiet",
        "--filters",
        "12",
        "--features",
        "24",
    ]);
    args.extend(["--hidden", "16"]);
    ok("train", &args);
    let model = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap()
    };
    let m = model(&run);
    assert_eq!(
        (&m["filters"], &m["features"], &m["hidden"]),
        (&12.into(), &24.into(), &16.into()),
        "{m}"
    );
    let mut warm_args = vec!["--synthetic", "--data", s(&data), "--init", s(&run)];
    warm_args.extend(["--out", s(&warm), "--epochs", "1", "--quiet"]);
    warm_args.extend([
        "--target",
        "rotation-vector",
        "--crop",
        "tilt",
        "--huber",
        "2",
        "--weight-decay",
        "1e-4",
    ]);
    ok("train", &warm_args);
    assert_eq!(model(&warm)["filters"], 12);
    let tc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(warm.join("train.json")).unwrap()).unwrap();
    assert_eq!(tc["huber_deg"], 2.0, "{tc}");
    assert_eq!(tc["weight_decay"], 1e-4, "{tc}");
    let tc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("train.json")).unwrap()).unwrap();
    assert_eq!(tc["weight_decay"], 5e-4, "the paper's decay: {tc}");
    assert_eq!(
        tc["huber_deg"],
        serde_json::Value::Null,
        "the paper's squared error"
    );
    assert_eq!(
        model(&run)["target"],
        serde_json::Value::Null,
        "the paper's Euler output"
    );
    assert_eq!(model(&warm)["target"], "rotation-vector");
    assert_eq!(model(&warm)["crop"], "tilt");
    assert_eq!(
        model(&run)["crop"],
        serde_json::Value::Null,
        "the paper's crop"
    );
    // eval and predict both turn the tilted view's pose back into the camera's axes: on the
    // frame highest or lowest in the image (where the turn is largest) they agree, with one
    // crop and with --center-average's nine (each turned back with its own ray).
    let ds = Dataset::open(&data).unwrap();
    let k = &ds.labels[0].intrinsics;
    let l = ds
        .labels
        .iter()
        .max_by(|a, b| {
            (a.center_px[1] - k.cy)
                .abs()
                .total_cmp(&(b.center_px[1] - k.cy).abs())
        })
        .unwrap();
    let elevation = ((l.center_px[1] - k.cy) / k.fy).atan().to_degrees();
    assert!(
        elevation.abs() > 3.0,
        "frame {} at {elevation} degrees",
        l.id
    );
    let c = format!("{},{},{}", l.center_mm[0], l.center_mm[1], l.center_mm[2]);
    let depth = ds.depth_path(l);
    let eval_row = |extra: &[&str]| -> (Vec<f64>, serde_json::Value) {
        let ev = tmp.path().join(format!("ev{}", extra.join("")));
        let mut ea = vec!["--model", s(&warm), "--data", s(&data), "--out", s(&ev)];
        ea.extend(["--quiet"].iter().chain(extra));
        ok("eval", &ea);
        let csv = std::fs::read_to_string(ev.join("predictions.csv")).unwrap();
        let row: Vec<f64> = csv
            .lines()
            .find(|r| r.split(',').next() == Some(&l.id.to_string()))
            .unwrap_or_else(|| panic!("frame {} not in {csv}", l.id))
            .split(',')
            .skip(5)
            .map(|v| v.parse().unwrap())
            .collect();
        let report = std::fs::read(ev.join("report.json")).unwrap();
        (row, serde_json::from_slice(&report).unwrap())
    };
    let predict = |extra: &[&str]| -> Vec<f64> {
        let overlay = tmp.path().join("o.png");
        let mut pa = vec!["--model", s(&warm), "--depth", s(&depth), "--center", &c];
        pa.extend(["--json", "--overlay", s(&overlay)].iter().chain(extra));
        let out = ok("predict", &pa);
        let pred: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        ["pitch", "yaw", "roll"]
            .iter()
            .map(|key| pred[key].as_f64().unwrap())
            .collect()
    };
    let (row, _) = eval_row(&[]);
    let nine = ["--center-average", "2.5"];
    let (row9, report9) = eval_row(&nine);
    let (p, p9) = (predict(&[]), predict(&nine));
    for (i, key) in ["pitch", "yaw", "roll"].iter().enumerate() {
        assert!(
            (p[i] - row[i]).abs() < 0.01,
            "{key}: predict {}, eval {}",
            p[i],
            row[i]
        );
        assert!(
            (p9[i] - row9[i]).abs() < 0.01,
            "{key}, --center-average: predict {}, eval {}",
            p9[i],
            row9[i]
        );
    }
    assert_ne!(row9, row, "nine crops predicted what one did");
    let offsets = report9["crop_offsets_mm"].as_array().unwrap();
    assert_eq!(offsets.len(), 9, "{report9}");
    assert_eq!(offsets[0], serde_json::json!([0.0, 0.0, 0.0]), "{report9}");
    // Crops turned about the head centre's ray (--roll-average: three turns, each prediction
    // turned back): eval and predict agree, also with the nine centres (27 crops).
    let turned = ["--roll-average", "5"];
    let both = ["--roll-average", "5", "--center-average", "2.5"];
    let ((row3, report3), (row27, report27)) = (eval_row(&turned), eval_row(&both));
    let (p3, p27) = (predict(&turned), predict(&both));
    for i in 0..3 {
        assert!((p3[i] - row3[i]).abs() < 0.01, "{p3:?} {row3:?}");
        assert!((p27[i] - row27[i]).abs() < 0.01, "{p27:?} {row27:?}");
    }
    assert_ne!(row3, row, "three turned crops predicted what one did");
    assert_eq!(
        report3["crop_rolls_deg"],
        serde_json::json!([0.0, -5.0, 5.0]),
        "{report3}"
    );
    assert_eq!(report27["crop_rolls_deg"].as_array().unwrap().len(), 27);
    assert_eq!(eval_row(&["--roll", "0"]).0, row);
    assert_ne!(eval_row(&["--roll", "6"]).0, row);
    // A centre offset of zero is the labelled centre, another one moves the crop; bad ones
    // are refused by name.
    assert_eq!(eval_row(&["--center-offset", "0,0,0"]).0, row);
    assert_ne!(eval_row(&["--center-offset", "-4,0,0"]).0, row);
    for bad in [
        &["--center-offset", "1,2"][..],
        &["--center-average", "-1"],
        &["--roll-average", "0"],
    ] {
        let mut ea = vec!["--model", s(&warm), "--data", s(&data), "--quiet"];
        ea.extend(bad);
        let err = fails("eval", &ea);
        assert!(err.contains(bad[0]), "{err}");
    }
    // The loss on decoded angles has no burn autodiff path: refused before any file is written.
    let burn = tmp.path().join("burn");
    let mut refused = vec![
        "--synthetic",
        "--data",
        s(&data),
        "--out",
        s(&burn),
        "--quiet",
    ];
    refused.extend(["--target", "rotation-vector", "--loss-on", "angles"]);
    let err = fails("train", &[&refused[..], &["--engine", "burn"]].concat());
    assert!(err.contains("fast CPU engine"), "{err}");
    assert!(!burn.exists(), "a refused run left {}", burn.display());
    // So has Huber's penalty; and its width must be a positive number of degrees.
    let plain = &refused[..6];
    let err = fails(
        "train",
        &[plain, &["--huber", "1", "--engine", "burn"]].concat(),
    );
    assert!(
        err.contains("--huber") && err.contains("fast CPU engine"),
        "{err}"
    );
    let err = fails("train", &[plain, &["--huber", "0"]].concat());
    assert!(err.contains("--huber"), "{err}");
    let err = fails("train", &[plain, &["--weight-decay=-1"]].concat());
    assert!(err.contains("--weight-decay"), "{err}");
    // So have per-angle loss weights; they must be three weights, not all 0, on Euler angles.
    for bad in [
        &["--angle-weights", "1,1,1", "--engine", "burn"][..],
        &["--angle-weights", "1,2"],
        &["--angle-weights", "0,0,0"],
        &["--angle-weights", "1,1,1", "--target", "rotation-vector"],
    ] {
        let err = fails("train", &[plain, bad].concat());
        assert!(err.contains("--angle-weights"), "{bad:?}: {err}");
    }
    assert!(!burn.exists(), "a refused run left {}", burn.display());
    let other = tmp.path().join("other");
    let mut bad = vec!["--synthetic", "--data", s(&data), "--init", s(&run)];
    bad.extend([
        "--out",
        s(&other),
        "--epochs",
        "1",
        "--quiet",
        "--filters",
        "11",
    ]);
    // A narrower network than the init's (a wider one would start from it widened).
    let err = fails("train", &bad);
    assert!(err.contains("another network"), "{err}");
    let err = fails("train", &[&args[..], &["--filters", "0"]].concat());
    assert!(err.contains("--filters"), "{err}");
    let table = ok("eval", &["--model", s(&warm), "--data", s(&data)]);
    assert!(table.contains("pitch"), "{table}");
}

/// predictions.csv of `eval --combine median --per-crop` against crops.csv: per frame and turn
/// the mean over the centres, then the per-angle median over the turns (one network).
fn check_median(out: &Path) {
    use std::collections::BTreeMap;
    let rows = |f: &str| -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        text.lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    // id -> turn (as read) -> (sum of pitch, yaw, roll; count)
    let mut sums: BTreeMap<i64, BTreeMap<String, ([f64; 3], f64)>> = BTreeMap::new();
    let crops = rows("crops.csv");
    for r in &crops {
        let e = sums
            .entry(r[0] as i64)
            .or_default()
            .entry(format!("{}", r[4]))
            .or_insert(([0.0; 3], 0.0));
        for k in 0..3 {
            e.0[k] += r[5 + k];
        }
        e.1 += 1.0;
    }
    let pred = rows("predictions.csv");
    assert_eq!(crops.len(), 27 * pred.len(), "27 crops a frame");
    for p in &pred {
        let turns = &sums[&(p[0] as i64)];
        assert_eq!(turns.len(), 3, "{turns:?}");
        for k in 0..3 {
            let mut m: Vec<f64> = turns.values().map(|(s, n)| s[k] / n).collect();
            m.sort_by(f64::total_cmp);
            assert!(
                (m[1] - p[5 + k]).abs() < 2e-3,
                "frame {}: angle {k} median {} against {}",
                p[0],
                m[1],
                p[5 + k]
            );
        }
    }
}
