//! Speed of the network on a backend: `cargo run --release -p headpose-train --example bench`.
//! Threads: `RAYON_NUM_THREADS=1` for one core. Prints medians.

use std::time::Instant;

use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::momentum::MomentumConfig;
use burn::optim::{GradientsParams, SgdConfig};
use burn::tensor::{Distribution, Tensor};
use headpose_train::{BackendKind, HeadPoseNetConfig};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let backend = match std::env::args().nth(1).as_deref() {
        Some("wgpu") => BackendKind::Wgpu,
        Some("tch") => BackendKind::Tch,
        Some("tch-cuda") => BackendKind::TchCuda,
        _ => BackendKind::Flex,
    };
    let reps: usize = std::env::var("BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let device = backend.device()?;
    // BENCH_NATIVE_TANH=1: burn's tanh instead of 1 - 2 / (exp(2x) + 1).
    let cfg = HeadPoseNetConfig::new().with_exp_tanh(std::env::var("BENCH_NATIVE_TANH").is_err());
    let net = cfg.init(&device);
    println!(
        "backend {}, threads {}, exp_tanh {}, {} multiply-adds a frame",
        backend.name(),
        rayon::current_num_threads(),
        cfg.exp_tanh,
        cfg.multiply_adds()
    );
    let sync = |t: Tensor<2>| t.into_data();

    if std::env::var("BENCH_ACT").is_ok() {
        let a = Tensor::<4>::random([64, 30, 30, 30], Distribution::Normal(0.0, 1.0), &device);
        let time = |name: &str, f: &dyn Fn(Tensor<4>) -> Tensor<4>| {
            let _ = f(a.clone()).into_data();
            let mut t = Vec::new();
            for _ in 0..reps {
                let t0 = Instant::now();
                let _ = f(a.clone()).into_data();
                t.push(t0.elapsed().as_secs_f64());
            }
            println!("{name}: {:.2} ms for 1.73 M elements", median(t) * 1e3);
        };
        time("identity (copy out)", &|x| x);
        time("tanh", &|x| x.tanh());
        time("exp", &|x| x.exp());
        time("sigmoid", &|x| burn::tensor::activation::sigmoid(x));
        time("1-2/(exp(2x)+1)", &|x| {
            (x.mul_scalar(2.0).exp().add_scalar(1.0))
                .recip()
                .mul_scalar(-2.0)
                .add_scalar(1.0)
        });
    }

    // Inference, batch 1.
    let x1 = Tensor::<4>::random([1, 1, 64, 64], Distribution::Normal(0.0, 1.0), &device);
    for _ in 0..10 {
        sync(net.forward(x1.clone()));
    }
    let mut t = Vec::new();
    for _ in 0..reps * 10 {
        let t0 = Instant::now();
        sync(net.forward(x1.clone()));
        t.push(t0.elapsed().as_secs_f64());
    }
    println!(
        "inference batch 1: {:.3} ms a frame (median of {})",
        median(t) * 1e3,
        reps * 10
    );

    // Inference, batch 64.
    let x64 = Tensor::<4>::random([64, 1, 64, 64], Distribution::Normal(0.0, 1.0), &device);
    sync(net.forward(x64.clone()));
    let mut t = Vec::new();
    for _ in 0..reps {
        let t0 = Instant::now();
        sync(net.forward(x64.clone()));
        t.push(t0.elapsed().as_secs_f64());
    }
    println!("inference batch 64: {:.0} frames/s", 64.0 / median(t));

    // Training steps.
    let ad = device.clone().autodiff();
    let mut net = cfg.init(&ad);
    let mut optim = SgdConfig::new()
        .with_momentum(Some(
            MomentumConfig::new().with_momentum(0.9).with_dampening(0.0),
        ))
        .with_weight_decay(Some(WeightDecayConfig::new(5e-4)))
        .init();
    let xa = Tensor::<4>::random([64, 1, 64, 64], Distribution::Normal(0.0, 1.0), &ad);
    let xb = Tensor::<4>::random([64, 1, 64, 64], Distribution::Normal(0.0, 1.0), &ad);
    let ta = Tensor::<2>::random([64, 3], Distribution::Uniform(-1.0, 1.0), &ad);
    let tb = Tensor::<2>::random([64, 3], Distribution::Uniform(-1.0, 1.0), &ad);
    for siamese in [false, true] {
        let mut t = Vec::new();
        for i in 0..reps.max(3) + 2 {
            let t0 = Instant::now();
            let y1 = net.forward(xa.clone());
            let d1 = y1.clone() - ta.clone();
            let mut loss = (d1.clone() * d1).sum();
            if siamese {
                let y2 = net.forward(xb.clone());
                let d2 = y2.clone() - tb.clone();
                let ds = (y1 - y2) - (ta.clone() - tb.clone());
                loss = loss + (d2.clone() * d2).sum() + (ds.clone() * ds).sum();
            }
            let loss = loss.div_scalar(64.0);
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(0.001, net, grads);
            let _ = net.conv1.weight.val().into_data();
            if i >= 2 {
                t.push(t0.elapsed().as_secs_f64());
            }
        }
        let s = median(t);
        if siamese {
            println!(
                "training, Siamese step of 64 pairs (two passes): {:.1} pairs/s = {:.0} images/s",
                64.0 / s,
                128.0 / s
            );
        } else {
            println!("training, batch 64: {:.0} samples/s", 64.0 / s);
        }
    }
    let _ = net.valid();
    Ok(())
}
