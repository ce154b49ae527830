//! Speed of the network on a backend: `cargo run --release -p headpose-train --example bench`.
//! Threads: `RAYON_NUM_THREADS=1` for one core. Prints medians, each figure also as a
//! `RESULT<TAB>key<TAB>value` line for `scripts/bench.sh` (which compares them with the PyTorch
//! reference `scripts/torch_bench.py` on the same data).
//!
//! Environment:
//! - `BENCH_REPS` (default 20): timed repetitions of each batch-64 figure (10x that at batch 1);
//! - `BENCH_DATA=DIR`: a dataset folder written by `gen` (at least 128 frames). Its frames are the
//!   inputs of every figure (else random normal inputs), and it adds the end-to-end figure: crop +
//!   normalise (`preprocess::network_input`) + the network at batch 1, a decoded depth frame in;
//! - `BENCH_EXPORT=FILE`: write the 128 network inputs and targets used here to FILE (u32 LE count
//!   `n`, then `n x 64 x 64` f32 LE inputs, then `n x 3` f32 LE targets), the reference's input;
//! - `BENCH_NATIVE_TANH=1`: burn's tanh instead of `1 - 2 / (exp(2x) + 1)`;
//! - `BENCH_ACT=1`: also time the activation candidates on 1.73 M elements;
//! - `BENCH_WIDTHS=F,FEATURES,HIDDEN`: time a network of other widths than the paper's 30,120,84
//!   (the widened runs of docs/experiments.md, e.g. 40,160,112);
//! - `BENCH_ONLY=a,b`: only these figures, of `infer1`, `infer64`, `e2e`, `train-single`,
//!   `train-siamese`, `fast` (the fast CPU engine's batch 1, batch 64 and end to end; flex only),
//!   `fast-train` (the CPU training engine's single and Siamese steps; flex only)
//!   (to profile one of them).
//!
//! The training step is `train`'s: two weight-shared passes (Siamese) or one, `L_cnn1 + L_cnn2 +
//! L_siam` summed over the batch and divided by its size, the loss read back to the host, SGD with
//! [`TrainConfig`]'s momentum, dampening, weight decay and per-parameter gradient-norm clipping.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use headpose_core::{Dataset, DepthImage, FrameLabel};
use headpose_train::data::label_spec;
use headpose_train::fasttrain::{Example, Optim, OptimState, Tape, Trainee, Work};
use headpose_train::infer::{FastNet, Params, Scratch, simd_name, time_ms};
use headpose_train::preprocess::{INPUT_SIZE, network_input};
use headpose_train::{BackendKind, HeadPoseNetConfig, TrainConfig};

/// Frames used from `BENCH_DATA`: two batches of 64 (the Siamese pair's two sides).
const FRAMES: usize = 128;
const PIXELS: usize = INPUT_SIZE * INPUT_SIZE;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn result(key: &str, value: f64) {
    println!("RESULT\t{key}\t{value:.6}");
}

/// Network inputs (`FRAMES x 64 x 64`) and targets (`FRAMES x 3`, degrees / scale).
struct Inputs {
    x: Vec<f32>,
    t: Vec<f32>,
}

fn export(path: &Path, inp: &Inputs) -> Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    f.write_all(&(FRAMES as u32).to_le_bytes())?;
    for v in inp.x.iter().chain(&inp.t) {
        f.write_all(&v.to_le_bytes())?;
    }
    f.flush()?;
    Ok(())
}

fn main() -> Result<()> {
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
    let mut cfg =
        HeadPoseNetConfig::new().with_exp_tanh(std::env::var("BENCH_NATIVE_TANH").is_err());
    // BENCH_WIDTHS=F,FEATURES,HIDDEN: a wider (or narrower) network than the paper's 30,120,84.
    if let Ok(w) = std::env::var("BENCH_WIDTHS") {
        let [f, features, hidden] = headpose_train::args::numbers::<3>(&w, "BENCH_WIDTHS")?;
        cfg = cfg
            .with_filters(f as usize)
            .with_features(features as usize)
            .with_hidden(hidden as usize);
    }
    let net = cfg.init(&device);
    println!(
        "backend {}, threads {}, exp_tanh {}, widths {} / {} / {}, {} multiply-adds a frame",
        backend.name(),
        rayon::current_num_threads(),
        cfg.exp_tanh,
        cfg.filters,
        cfg.features,
        cfg.hidden,
        cfg.multiply_adds()
    );
    let sync = |t: Tensor<2>| t.into_data();
    let only = std::env::var("BENCH_ONLY").ok();
    let want = |name: &str| {
        only.as_deref()
            .is_none_or(|o| o.split(',').any(|w| w == name))
    };

    // The frames of BENCH_DATA: decoded once (PNG decoding is not part of any figure).
    let frames: Option<(Vec<DepthImage>, Vec<FrameLabel>)> = match std::env::var_os("BENCH_DATA") {
        Some(dir) => {
            let ds = Dataset::open(&dir)
                .with_context(|| format!("BENCH_DATA {}", Path::new(&dir).display()))?;
            if ds.len() < FRAMES {
                bail!(
                    "BENCH_DATA {} holds {} frames; the benchmark needs {FRAMES}",
                    ds.root.display(),
                    ds.len()
                );
            }
            let labels: Vec<FrameLabel> = ds.labels[..FRAMES].to_vec();
            let depths = labels
                .iter()
                .map(|l| ds.load_depth(l))
                .collect::<Result<Vec<_>, _>>()?;
            Some((depths, labels))
        }
        None => None,
    };
    let inputs = match &frames {
        Some((depths, labels)) => {
            let mut x = Vec::with_capacity(FRAMES * PIXELS);
            let mut t = Vec::with_capacity(FRAMES * 3);
            for (d, l) in depths.iter().zip(labels) {
                x.extend(network_input(
                    d,
                    &l.intrinsics,
                    &label_spec(l),
                    cfg.crop_geometry(),
                )?);
                let e = l.euler_project();
                t.extend(cfg.encode([e.pitch, e.yaw, e.roll]));
            }
            Inputs { x, t }
        }
        None => {
            let r = |shape: [usize; 2], d: Distribution| {
                Tensor::<2>::random(shape, d, &device)
                    .into_data()
                    .try_to_vec::<f32>()
                    .expect("f32")
            };
            Inputs {
                x: r([FRAMES, PIXELS], Distribution::Normal(0.0, 1.0)),
                t: r([FRAMES, 3], Distribution::Uniform(-1.0, 1.0)),
            }
        }
    };
    if let Some(path) = std::env::var_os("BENCH_EXPORT") {
        export(Path::new(&path), &inputs)?;
    }
    let x4 = |from: usize, n: usize, dev: &Device| -> Tensor<4> {
        Tensor::from_data(
            TensorData::new(
                inputs.x[from * PIXELS..(from + n) * PIXELS].to_vec(),
                [n, 1, INPUT_SIZE, INPUT_SIZE],
            ),
            dev,
        )
    };
    let t2 = |from: usize, n: usize, dev: &Device| -> Tensor<2> {
        Tensor::from_data(
            TensorData::new(inputs.t[from * 3..(from + n) * 3].to_vec(), [n, 3]),
            dev,
        )
    };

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

    // Inference, batch 1 (cycling through the frames).
    if want("infer1") {
        let singles: Vec<Tensor<4>> = (0..FRAMES).map(|i| x4(i, 1, &device)).collect();
        for x in singles.iter().take(10) {
            sync(net.forward(x.clone()));
        }
        let mut t = Vec::new();
        for i in 0..reps * 10 {
            let t0 = Instant::now();
            sync(net.forward(singles[i % FRAMES].clone()));
            t.push(t0.elapsed().as_secs_f64());
        }
        let b1 = median(t);
        println!(
            "inference batch 1: {:.3} ms a frame (median of {})",
            b1 * 1e3,
            reps * 10
        );
        result("infer_b1_ms", b1 * 1e3);
    }

    // Inference, batch 64.
    if want("infer64") {
        let x64 = [x4(0, 64, &device), x4(64, 64, &device)];
        sync(net.forward(x64[0].clone()));
        let mut t = Vec::new();
        for i in 0..reps {
            let t0 = Instant::now();
            sync(net.forward(x64[i % 2].clone()));
            t.push(t0.elapsed().as_secs_f64());
        }
        let b64 = 64.0 / median(t);
        println!("inference batch 64: {b64:.0} frames/s");
        result("infer_b64_fps", b64);
    }

    // End to end, batch 1: a decoded depth frame in, the three angles out.
    if let Some((depths, labels)) = frames.as_ref().filter(|_| want("e2e")) {
        let (mut crop_t, mut e2e_t) = (Vec::new(), Vec::new());
        for i in 0..reps * 10 + 10 {
            let (d, l) = (&depths[i % FRAMES], &labels[i % FRAMES]);
            let t0 = Instant::now();
            let x = network_input(d, &l.intrinsics, &label_spec(l), cfg.crop_geometry())?;
            let t1 = Instant::now();
            let y = net
                .forward(Tensor::from_data(
                    TensorData::new(x, [1, 1, INPUT_SIZE, INPUT_SIZE]),
                    &device,
                ))
                .into_data();
            std::hint::black_box(y);
            if i >= 10 {
                crop_t.push((t1 - t0).as_secs_f64());
                e2e_t.push(t0.elapsed().as_secs_f64());
            }
        }
        let (c, e) = (median(crop_t), median(e2e_t));
        println!(
            "end to end, batch 1: {:.3} ms a frame (crop + normalise {:.3} ms)",
            e * 1e3,
            c * 1e3
        );
        result("crop_ms", c * 1e3);
        result("e2e_ms", e * 1e3);
    }

    // The fast CPU engine (`infer::FastNet`, the default of `eval` / `predict` on flex): the same
    // weights and inputs, reported as `RESULT_FAST` lines (scripts/bench.sh's "fast" rows).
    if backend == BackendKind::Flex && want("fast") {
        let fast = FastNet::from_burn(&net, &cfg)?;
        let fast_result = |key: &str, value: f64| println!("RESULT_FAST\t{key}\t{value:.6}");
        let mut scratch = Scratch::default();
        let one = |i: usize| &inputs.x[(i % FRAMES) * PIXELS..][..PIXELS];
        let mut i = 0;
        let b1_ms = time_ms(reps * 10, || {
            std::hint::black_box(fast.forward(one(i), &mut scratch));
            i += 1;
        });
        let x64 = [&inputs.x[..64 * PIXELS], &inputs.x[64 * PIXELS..]];
        let mut i = 0;
        let b64 = 64e3
            / time_ms(reps, || {
                std::hint::black_box(fast.forward_batch(x64[i % 2]));
                i += 1;
            });
        println!(
            "fast engine ({}): batch 1 {b1_ms:.3} ms a frame, batch 64 {b64:.0} frames/s",
            simd_name()
        );
        fast_result("infer_b1_ms", b1_ms);
        fast_result("infer_b64_fps", b64);
        if let Some((depths, labels)) = frames.as_ref() {
            let mut i = 0;
            let e_ms = time_ms(reps * 10, || {
                let (d, l) = (&depths[i % FRAMES], &labels[i % FRAMES]);
                if let Ok(x) = network_input(d, &l.intrinsics, &label_spec(l), cfg.crop_geometry())
                {
                    std::hint::black_box(fast.forward(&x, &mut scratch));
                }
                i += 1;
            });
            println!("fast engine end to end, batch 1: {e_ms:.3} ms a frame");
            fast_result("e2e_ms", e_ms);
        }
    }

    // The CPU training engine (`fasttrain`, the default of `train` on flex): the same step on
    // the same inputs, as `RESULT_FAST` train rows.
    let tc = TrainConfig::new();
    if backend == BackendKind::Flex && want("fast-train") {
        let mut t = Trainee::new(Params::from_burn(&net, &cfg)?)?;
        let optim = Optim::from_config(&tc);
        let mut state = OptimState::default();
        let ex: Vec<Example<'_>> = inputs
            .x
            .chunks_exact(PIXELS)
            .zip(inputs.t.chunks_exact(3))
            .map(|(x, y)| (x, [y[0], y[1], y[2]]))
            .collect();
        let (a, b) = ex.split_at(64);
        // Where a single step's time goes: the forward passes (with their tapes) alone, then
        // the whole gradient (forward + backward), then the optimiser step.
        let (mut tape, mut work) = (Tape::default(), Work::default());
        let fwd_ms = time_ms(reps.max(3), || {
            for (x, _) in a {
                std::hint::black_box(t.forward(x, &mut tape, &mut work));
            }
        });
        let mut scratch = Scratch::default();
        let infer_ms = time_ms(reps.max(3), || {
            for (x, _) in a {
                std::hint::black_box(t.engine().forward(x, &mut scratch));
            }
        });
        let grad_ms = time_ms(reps.max(3), || {
            std::hint::black_box(t.gradients(a, None, 1.0 / 64.0));
        });
        println!(
            "fast engine training, batch 64 on this thread: forward {:.3} ms a sample (inference \
             forward {:.3}), backward {:.3} ms a sample",
            fwd_ms / 64.0,
            infer_ms / 64.0,
            (grad_ms - fwd_ms) / 64.0
        );
        for siamese in [false, true] {
            let ms = time_ms(reps.max(3), || {
                let (g, loss) = t.gradients(a, siamese.then_some(b), 1.0 / 64.0);
                std::hint::black_box(loss);
                t.step(&optim, tc.lr_end as f32, g, &mut state);
            });
            let s = ms / 1e3;
            if siamese {
                println!(
                    "fast engine training, Siamese step of 64 pairs: {:.1} pairs/s = {:.0} images/s",
                    64.0 / s,
                    128.0 / s
                );
                println!("RESULT_FAST\ttrain_siam_pps\t{:.6}", 64.0 / s);
            } else {
                println!("fast engine training, batch 64: {:.0} samples/s", 64.0 / s);
                println!("RESULT_FAST\ttrain_single_sps\t{:.6}", 64.0 / s);
            }
        }
    }

    // Training steps, as `train` takes them (its default optimiser settings).
    let ad = device.clone().autodiff();
    let mut net = cfg.init(&ad);
    let mut optim = tc.burn_optimizer();
    let (xa, xb) = (x4(0, 64, &ad), x4(64, 64, &ad));
    let (ta, tb) = (t2(0, 64, &ad), t2(64, 64, &ad));
    for siamese in [false, true] {
        if !want(if siamese {
            "train-siamese"
        } else {
            "train-single"
        }) {
            continue;
        }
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
            let lv: f32 = loss.clone().into_scalar::<f32>();
            std::hint::black_box(lv);
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(tc.lr_end, net, grads);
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
            result("train_siam_pps", 64.0 / s);
        } else {
            println!("training, batch 64: {:.0} samples/s", 64.0 / s);
            result("train_single_sps", 64.0 / s);
        }
    }
    let _ = net.valid();
    Ok(())
}
