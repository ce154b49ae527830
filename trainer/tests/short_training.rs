//! A short training on a tiny analytic dataset: the loss falls and the predictions on held-out
//! identities beat the mean-pose baseline; rerunning the command resumes instead of restarting.

use headpose_train::data::AugmentConfig;
use headpose_train::eval::{evaluate, load_trained};
use headpose_train::infer::Engine;
use headpose_train::synth::tiny_dataset;
use headpose_train::train::{TrainOptions, train};
use headpose_train::{BackendKind, TrainConfig};

/// A quiet flex run of `engine` on `data` into `out`.
fn flex_run(
    data: &std::path::Path,
    out: std::path::PathBuf,
    engine: Engine,
    stop_after: Option<usize>,
) -> TrainOptions {
    TrainOptions {
        data: vec![data.to_path_buf().into()],
        out,
        backend: BackendKind::Flex,
        engine: Some(engine),
        progress: false,
        stop_after,
        ..TrainOptions::default()
    }
}

#[test]
fn short_training_learns_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tiny_dataset(tmp.path(), 192, 4).unwrap();
    let run = tmp.path().join("run");
    let cfg = TrainConfig::new()
        .with_epochs(8)
        .with_batch_size(16)
        .with_lr_start(0.05)
        .with_lr_end(0.005)
        .with_augment(AugmentConfig::none())
        .with_val_fraction(0.25);
    let opts = TrainOptions {
        data: vec![data.clone().into()],
        out: run.clone(),
        backend: BackendKind::Flex,
        progress: false,
        stop_after: Some(6),
        ..TrainOptions::default()
    };
    // Interrupted after 6 epochs ...
    assert_eq!(train(&cfg, &opts).unwrap().log.epochs.len(), 6);
    // ... a different configuration is refused rather than silently mixed in ...
    let other = cfg.clone().with_seed(7);
    let err = train(&other, &opts).err().expect("must refuse").to_string();
    assert!(err.contains("seed"), "{err}");
    // ... and rerunning the same command resumes: epochs 1-6 are not redone.
    let opts = TrainOptions {
        stop_after: None,
        ..opts
    };
    let outcome = train(&cfg, &opts).unwrap();
    let log = outcome.log;
    assert_eq!(log.epochs.len(), 8);
    assert_eq!(
        log.epochs.iter().map(|e| e.epoch).collect::<Vec<_>>(),
        (1..=8).collect::<Vec<_>>()
    );
    let first = log.epochs[0].train_loss;
    let last = log.epochs.last().unwrap().train_loss;
    assert!(last < 0.6 * first, "loss did not fall: {first} -> {last}");
    for f in [
        "best.bpk",
        "last.bpk",
        "last-velocity.bpk",
        "log.json",
        "curves.png",
        "model.json",
        "run.json",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }

    // Held-out identities only.
    let trained = load_trained(&run, BackendKind::Flex).unwrap();
    let store = headpose_train::data::load(&[data], None, None, false, Default::default()).unwrap();
    let val: Vec<usize> = (0..store.len())
        .filter(|&i| {
            outcome
                .info
                .val_identities
                .contains(&store.meta[i].identity)
        })
        .collect();
    let sub = headpose_train::data::CropStore {
        roots: store.roots.clone(),
        meta: val.iter().map(|&i| store.meta[i]).collect(),
        wide: val
            .iter()
            .flat_map(|&i| store.wide[i * 6400..(i + 1) * 6400].to_vec())
            .collect(),
        geometry: store.geometry,
        center_offset_mm: store.center_offset_mm,
        roll_deg: store.roll_deg,
        ..Default::default()
    };
    let (report, _) = evaluate(&trained, std::slice::from_ref(&sub), false).unwrap();
    let ours = report.metrics.pitch.mean + report.metrics.yaw.mean + report.metrics.roll.mean;
    let b = &report.mean_pose_baseline;
    let base = b.pitch.mean + b.yaw.mean + b.roll.mean;
    assert!(
        ours < 0.7 * base,
        "held-out MAE sum {ours:.2} does not beat the mean pose {base:.2}"
    );

    // Mirror averaging: a left-right symmetric input has yaw and roll exactly 0, and the
    // evaluation path averages the same way as `Trained::predict`.
    let mut trained = trained;
    trained.mirror_average = true;
    let x = sub.input(0);
    let m = headpose_train::preprocess::mirror_input(&x, 64);
    let symmetric: Vec<f32> = x.iter().zip(&m).map(|(a, b)| 0.5 * (a + b)).collect();
    let y = trained.predict(symmetric, 1).unwrap()[0];
    assert_eq!((y[1], y[2]), (0.0, 0.0), "symmetric input predicted {y:?}");
    let (mirrored, pred) = evaluate(&trained, std::slice::from_ref(&sub), false).unwrap();
    assert!(mirrored.mirror_average);
    let y = trained.predict(x, 1).unwrap()[0];
    // eval reports Biwi's official angles; the network answers in the internal convention.
    let d = trained.config.decode(y);
    let want = headpose_core::Convention::PROJECT
        .convert(
            headpose_core::EulerDeg::new(d[0], d[1], d[2]),
            headpose_core::Convention::REPORTED,
        )
        .as_array();
    for k in 0..3 {
        let want = want[k];
        assert!((pred[0][k] - want).abs() < 1e-3, "{:?} vs {y:?}", pred[0]);
    }
    let m = &mirrored.metrics;
    assert!(m.pitch.mean + m.yaw.mean + m.roll.mean < 0.7 * base);
}

/// The fast CPU engine (the default on flex) and burn's autodiff take the same steps: on the
/// same data, seed and schedule their losses agree within 1e-3 (measured: 1e-7) and validation
/// errors within 0.05 degrees (measured: 4e-5), and a run refuses to resume with the other
/// engine.
#[test]
fn fast_and_burn_engines_train_alike() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tiny_dataset(tmp.path(), 96, 4).unwrap();
    // A small learning rate: the engines round differently (their sums run in other orders),
    // which in flat regions of these analytic heads can flip which input of a pool window is
    // the maximum; at large steps such differences grow chaotically over a few epochs.
    let cfg = TrainConfig::new()
        .with_epochs(2)
        .with_batch_size(16)
        .with_lr_start(0.01)
        .with_lr_end(0.005)
        .with_val_fraction(0.25);
    let run = |engine: Engine, name: &str| {
        let opts = flex_run(&data, tmp.path().join(name), engine, None);
        // One thread: burn flex's parallel sums change order with the thread schedule, and at
        // two threads under load its epoch loss moved by up to 2 % from run to run (the fast
        // engine's chunking does not depend on threads); on one thread both repeat exactly.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        (pool.install(|| train(&cfg, &opts)).unwrap(), opts)
    };
    let (fast, fast_opts) = run(Engine::Fast, "fast");
    let (burn, _) = run(Engine::Burn, "burn");
    assert_eq!(fast.info.engine, "fast");
    assert_eq!(burn.info.engine, "burn");
    for (f, b) in fast.log.epochs.iter().zip(&burn.log.epochs) {
        let rel = (f.train_loss - b.train_loss).abs() / b.train_loss;
        assert!(
            rel < 1e-3,
            "epoch {}: loss {} vs {}",
            f.epoch,
            f.train_loss,
            b.train_loss
        );
        for k in 0..3 {
            let d = (f.val_mae_deg[k] - b.val_mae_deg[k]).abs();
            assert!(
                d < 0.05,
                "epoch {}: MAE {:?} vs {:?}",
                f.epoch,
                f.val_mae_deg,
                b.val_mae_deg
            );
        }
    }
    assert!(fast_opts.out.join("last-velocity.bpk").is_file());
    // Resuming the fast run with burn's engine is refused with a message naming the engine.
    let more = cfg.clone();
    let opts = TrainOptions {
        engine: Some(Engine::Burn),
        ..fast_opts
    };
    let err = train(&more, &opts).err().expect("must refuse").to_string();
    assert!(err.contains("--engine fast"), "{err}");
    // Without --engine, rerunning a run keeps its own engine (burn's here, not flex's default).
    let burn_opts = TrainOptions {
        engine: None,
        out: tmp.path().join("burn"),
        ..opts
    };
    assert_eq!(train(&cfg, &burn_opts).unwrap().info.engine, "burn");
}

/// Adam's state is both moments and the step count (its bias correction): a run stopped after
/// 2 of 4 epochs and resumed takes the same steps as one that ran through, and one whose
/// second moment is missing refuses to resume.
#[test]
fn adam_resumes_exactly() {
    use headpose_train::train::Optimizer;
    let tmp = tempfile::tempdir().unwrap();
    let data = tiny_dataset(tmp.path(), 96, 4).unwrap();
    let cfg = TrainConfig::new()
        .with_epochs(4)
        .with_batch_size(16)
        .with_lr_start(0.001)
        .with_lr_end(0.0003)
        .with_augment(AugmentConfig::none())
        .with_val_fraction(0.25)
        .with_optimizer(Some(Optimizer::Adam));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let opts = |name: &str, stop_after: Option<usize>| {
        flex_run(&data, tmp.path().join(name), Engine::Fast, stop_after)
    };
    let run = |name: &str, stop_after: Option<usize>| {
        let opts = opts(name, stop_after);
        pool.install(|| train(&cfg, &opts)).unwrap().log
    };
    let whole = run("whole", None);
    assert_eq!(run("split", Some(2)).epochs.len(), 2);
    let split_dir = tmp.path().join("split");
    assert!(split_dir.join("last-second-moment.bpk").is_file());
    // SGD's default rate (0.1) with Adam is refused before anything is written.
    let too_fast = cfg.clone().with_lr_start(0.1);
    let opts_fast = opts("too-fast", None);
    let err = train(&too_fast, &opts_fast).err().expect("must refuse");
    assert!(err.to_string().contains("--optimizer adam"), "{err}");
    assert!(!tmp.path().join("too-fast").exists());
    // Without its second moment an Adam run refuses to resume (rather than restart it at zero).
    run("broken", Some(2));
    std::fs::remove_file(tmp.path().join("broken").join("last-second-moment.bpk")).unwrap();
    let opts_broken = opts("broken", None);
    let err = pool
        .install(|| train(&cfg, &opts_broken))
        .err()
        .expect("must refuse");
    assert!(format!("{err:#}").contains("last-second-moment"), "{err:#}");
    let split = run("split", None);
    assert_eq!(split.epochs.len(), 4);
    // The training losses and weights repeat to the bit; validation's parallel sums only to
    // their last digits.
    for (a, b) in whole.epochs.iter().zip(&split.epochs) {
        assert_eq!(a.train_loss, b.train_loss, "epoch {}", a.epoch);
        for k in 0..3 {
            let d = (a.val_mae_deg[k] - b.val_mae_deg[k]).abs();
            assert!(
                d < 1e-9,
                "epoch {}: {:?} {:?}",
                a.epoch,
                a.val_mae_deg,
                b.val_mae_deg
            );
        }
    }
    // (The files themselves differ: burnpack records random parameter ids.)
    let weights = |d: &str| {
        let last = tmp.path().join(d).join("last.bpk");
        let t = load_trained(&last, BackendKind::Flex).unwrap();
        headpose_train::infer::Params::from_burn(&t.net, &t.config).unwrap()
    };
    assert!(weights("whole") == weights("split"), "weights differ");
    // And it learned something: Adam's steps are taken, not skipped.
    assert!(whole.epochs[3].train_loss < whole.epochs[0].train_loss);
}
