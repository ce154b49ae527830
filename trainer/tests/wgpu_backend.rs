//! The wgpu backend against flex (`cargo test -p headpose-train --features wgpu --test
//! wgpu_backend`): the same weights give the same forward pass and the same gradients, and a
//! short training on wgpu writes a run that `eval` reads on either backend with the same outputs.
//!
//! Without a wgpu adapter the tests skip with a message, or fail when `CI` is set (`.ci/run`
//! installs Mesa's lavapipe, a CPU Vulkan driver, so the GPU code path really runs there).
#![cfg(feature = "wgpu")]

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use headpose_train::data::AugmentConfig;
use headpose_train::eval::load_trained;
use headpose_train::synth::tiny_dataset;
use headpose_train::train::{TrainOptions, train};
use headpose_train::{BackendKind, HeadPoseNet, HeadPoseNetConfig, TrainConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest |wgpu - flex| of a network output (outputs are degrees / 90): 1e-4 is 0.009 degrees.
const OUTPUT_TOL: f32 = 1e-4;
/// Largest |wgpu - flex| of a gradient, relative to the largest |gradient| of that parameter.
const GRAD_REL_TOL: f32 = 1e-3;

fn wgpu() -> Option<Device> {
    match BackendKind::Wgpu.device() {
        Ok(d) => {
            eprintln!("{}", BackendKind::Wgpu.describe(&d));
            Some(d)
        }
        Err(e) if std::env::var_os("CI").is_some() => {
            panic!("CI is set, so the wgpu backend must be tested, but: {e}")
        }
        Err(e) => {
            eprintln!("skipping the wgpu backend tests: {e}");
            None
        }
    }
}

/// `n` inputs drawn on the CPU (identical for both backends): N(0, 1)-like, as normalised crops.
fn inputs(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * 64 * 64)
        .map(|_| (0..4).map(|_| rng.random::<f32>()).sum::<f32>() * 1.7 - 3.4)
        .collect()
}

fn batch(v: &[f32], n: usize, device: &Device) -> Tensor<4> {
    Tensor::from_data(TensorData::new(v.to_vec(), [n, 1, 64, 64]), device)
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// `net` saved to a file in `dir`, as `train` saves it.
fn save(net: &HeadPoseNet, dir: &tempfile::TempDir) -> std::path::PathBuf {
    let path = dir.path().join("w.bpk");
    net.clone().save_file(&path).unwrap();
    path
}

/// The saved weights on `device`, as `eval` loads them. burn reads the file lazily, at the first
/// use of each tensor: the file must outlive the network.
fn load(path: &std::path::Path, cfg: &HeadPoseNetConfig, device: &Device) -> HeadPoseNet {
    cfg.init(device).try_load_file(path).unwrap()
}

#[test]
fn wgpu_forward_matches_flex() {
    let Some(gpu) = wgpu() else { return };
    let cpu = Device::flex();
    let n = 32;
    let x = inputs(n, 3);
    // The exp-based tanh (the default) and burn's own.
    for exp_tanh in [true, false] {
        let cfg = HeadPoseNetConfig::new().with_exp_tanh(exp_tanh);
        let net = cfg.init_seeded(&cpu, 11);
        let dir = tempfile::tempdir().unwrap();
        let on_gpu = load(&save(&net, &dir), &cfg, &gpu);
        let a = values(net.forward(batch(&x, n, &cpu)));
        let b = values(on_gpu.forward(batch(&x, n, &gpu)));
        let d = max_abs_diff(&a, &b);
        let spread = a.iter().map(|v| v.abs()).fold(0.0, f32::max);
        eprintln!(
            "forward, exp_tanh {exp_tanh}, batch {n}: max |wgpu - flex| = {d:.2e} \
             (outputs up to {spread:.3}; tolerance {OUTPUT_TOL:.0e})"
        );
        assert!(spread > 1e-3, "degenerate outputs: {a:?}");
        assert!(d <= OUTPUT_TOL, "wgpu and flex forwards differ by {d}");
    }
}

#[test]
fn wgpu_gradients_match_flex() {
    let Some(gpu) = wgpu() else { return };
    let cfg = HeadPoseNetConfig::new();
    let cpu = Device::flex();
    let n = 16;
    let x = inputs(n, 4);
    let t: Vec<f32> = (0..n * 3)
        .map(|i| ((i * 37 % 23) as f32 / 23.0) - 0.5)
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let weights = save(&cfg.init_seeded(&cpu, 5), &dir);
    let step = |device: &Device| {
        let ad = device.clone().autodiff();
        let net = load(&weights, &cfg, &ad);
        let y = net.forward(batch(&x, n, &ad));
        let d = y - Tensor::<2>::from_data(TensorData::new(t.clone(), [n, 3]), &ad);
        let loss = (d.clone() * d).sum().div_scalar(n as f32);
        let lv = values(loss.clone())[0];
        let grads = loss.backward();
        let g = |p: Tensor<4>| values(p.grad(&grads).expect("a gradient"));
        let g2 = |p: Tensor<2>| values(p.grad(&grads).expect("a gradient"));
        (
            lv,
            [
                ("conv1.weight", g(net.conv1.weight.val())),
                ("conv3.weight", g(net.conv3.weight.val())),
                ("conv5.weight", g(net.conv5.weight.val())),
                ("fc2.weight", g2(net.fc2.weight.val())),
            ],
        )
    };
    let (la, ga) = step(&cpu);
    let (lb, gb) = step(&gpu);
    eprintln!("loss: flex {la:.6}, wgpu {lb:.6}");
    assert!(
        (la - lb).abs() <= 1e-4 * la.abs().max(1.0),
        "loss {la} vs {lb}"
    );
    for ((name, a), (_, b)) in ga.iter().zip(&gb) {
        let scale = a.iter().map(|v| v.abs()).fold(0.0, f32::max);
        let d = max_abs_diff(a, b);
        eprintln!(
            "gradient {name}: max |wgpu - flex| = {d:.2e}, {:.2e} of its largest value {scale:.2e}",
            d / scale
        );
        assert!(scale > 0.0, "{name}: zero gradient");
        assert!(
            d <= GRAD_REL_TOL * scale,
            "{name}: gradients differ by {d} (scale {scale})"
        );
    }
}

#[test]
fn short_training_on_wgpu_evaluates_alike_on_both_backends() {
    if wgpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let data = tiny_dataset(tmp.path(), 64, 4).unwrap();
    let run = tmp.path().join("run");
    let cfg = TrainConfig::new()
        .with_epochs(2)
        .with_batch_size(16)
        .with_lr_start(0.05)
        .with_lr_end(0.01)
        .with_augment(AugmentConfig::none())
        .with_val_fraction(0.25);
    let opts = TrainOptions {
        data: vec![data.clone().into()],
        out: run.clone(),
        backend: BackendKind::Wgpu,
        progress: false,
        ..TrainOptions::default()
    };
    let t0 = std::time::Instant::now();
    let outcome = train(&cfg, &opts).unwrap();
    eprintln!(
        "2 epochs of {} training frames on wgpu in {:.1} s",
        outcome.info.train_frames,
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(outcome.info.backend, "wgpu");
    for e in &outcome.log.epochs {
        assert!(
            e.train_loss.is_finite(),
            "epoch {}: loss {}",
            e.epoch,
            e.train_loss
        );
    }
    let store = headpose_train::data::load(&[data], None, None, false, Default::default()).unwrap();
    let n = store.len().min(24);
    let x: Vec<f32> = (0..n).flat_map(|i| store.input(i)).collect();
    let on_gpu = load_trained(&run, BackendKind::Wgpu).unwrap();
    let on_cpu = load_trained(&run, BackendKind::Flex).unwrap();
    let a = on_cpu.predict(x.clone(), n).unwrap();
    let b = on_gpu.predict(x, n).unwrap();
    let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
    let d = max_abs_diff(&flat(&a), &flat(&b));
    eprintln!("trained weights, {n} frames: max |wgpu - flex| output = {d:.2e}");
    assert!(d <= OUTPUT_TOL, "outputs differ by {d}");
}
