//! The fast engine timed against burn's forward pass on the same weights and inputs
//! (`predict --bench`, the `bench` example): what docs/BENCHMARKS.md reports, and the check that
//! both give the same outputs.

use anyhow::Result;
use burn::tensor::Tensor;

use super::forward::{FastNet, Scratch};
use super::simd::simd_name;
use crate::model::{HeadPoseNet, HeadPoseNetConfig};

/// What [`bench()`] measured (medians), in the current rayon pool.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    pub threads: usize,
    pub reps: usize,
    /// Instruction set the fast engine was compiled for at run time.
    pub simd: &'static str,
    pub fast_batch1_ms: f64,
    pub burn_batch1_ms: f64,
    pub fast_batch64_frames_per_s: f64,
    pub burn_batch64_frames_per_s: f64,
    /// Crop + normalise of one 640x480 frame (the preprocessing before the network), ms.
    pub crop_ms: f64,
    /// Crop + normalise + fast forward of one frame, ms.
    pub end_to_end_fast_ms: f64,
    /// Crop + normalise + burn forward of one frame, ms.
    pub end_to_end_burn_ms: f64,
    /// Largest |fast - burn| over the batch-64 outputs.
    pub max_abs_diff: f32,
}

fn median_ms(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2] * 1e3
}

/// Median wall time of `reps` calls of `f` in ms, after `reps / 10` (at least 2) warm-up calls.
pub fn time_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..reps.div_ceil(10).max(2) {
        f();
    }
    median_ms(
        (0..reps)
            .map(|_| {
                let t0 = std::time::Instant::now();
                f();
                t0.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// Speed of the fast engine against burn's forward on `net` (same weights, same inputs):
/// batch 1 on the calling thread, batch 64 in the current rayon pool, and end to end
/// (crop + normalise + forward) on `frame`. `reps` timed repetitions per batch-1 figure
/// (a tenth of that, at least 3, for batch 64).
pub fn bench(
    net: &HeadPoseNet,
    cfg: &HeadPoseNetConfig,
    device: &burn::tensor::Device,
    frame: (
        &headpose_core::DepthImage,
        &headpose_core::Intrinsics,
        &crate::preprocess::CropSpec,
    ),
    reps: usize,
) -> Result<BenchReport> {
    use burn::tensor::TensorData;
    let fast = FastNet::from_burn(net, cfg)?;
    let n = fast.input_len();
    let s = cfg.input_size;
    let (depth, k, spec) = frame;
    let x1 = crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry())?;
    let x64: Vec<f32> = (0..64)
        .flat_map(|i| x1.iter().map(move |v| v + 0.01 * ((i * 7919) % 13) as f32))
        .collect();
    let burn_fwd = |x: &[f32], b: usize| -> Vec<f32> {
        let t = Tensor::<4>::from_data(TensorData::new(x.to_vec(), [b, 1, s, s]), device);
        net.forward(t)
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap_or_default()
    };
    let mut scratch = Scratch::default();
    let fast_batch1_ms = time_ms(reps, || {
        std::hint::black_box(fast.forward(&x1, &mut scratch));
    });
    let burn_batch1_ms = time_ms(reps, || {
        std::hint::black_box(burn_fwd(&x1, 1));
    });
    let r64 = (reps / 10).max(3);
    let fast64 = time_ms(r64, || {
        std::hint::black_box(fast.forward_batch(&x64));
    });
    let burn64 = time_ms(r64, || {
        std::hint::black_box(burn_fwd(&x64, 64));
    });
    let crop_ms = time_ms(reps, || {
        std::hint::black_box(
            crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry()).ok(),
        );
    });
    let end_to_end_fast_ms = time_ms(reps, || {
        if let Ok(x) = crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry()) {
            std::hint::black_box(fast.forward(&x, &mut scratch));
        }
    });
    let end_to_end_burn_ms = time_ms(reps, || {
        if let Ok(x) = crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry()) {
            std::hint::black_box(burn_fwd(&x, 1));
        }
    });
    let a = fast.forward_batch(&x64);
    let b = burn_fwd(&x64, 64);
    let max_abs_diff = a
        .iter()
        .flatten()
        .zip(&b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    debug_assert_eq!(x64.len(), 64 * n);
    Ok(BenchReport {
        threads: rayon::current_num_threads(),
        reps,
        simd: simd_name(),
        fast_batch1_ms,
        burn_batch1_ms,
        fast_batch64_frames_per_s: 64e3 / fast64,
        burn_batch64_frames_per_s: 64e3 / burn64,
        crop_ms,
        end_to_end_fast_ms,
        end_to_end_burn_ms,
        max_abs_diff,
    })
}
