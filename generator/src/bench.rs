//! Throughput benchmark of the generator stages (`gen bench`): frames/s of rendering, rendering
//! plus the sensor model, and plus PNG encoding, by thread count, triangle count and resolution.
//! Numbers come from the machine it runs on; nothing here is asserted.

use std::time::Instant;

use headpose_core::depth::PngSpeed;
use rayon::prelude::*;

use crate::config::GenConfig;
use crate::frame::{FrameSpec, Renderer};
use crate::head::HeadSource;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Render,
    RenderSensor,
    RenderSensorPng,
}

impl Stage {
    pub fn name(&self) -> &'static str {
        match self {
            Stage::Render => "render",
            Stage::RenderSensor => "render+sensor",
            Stage::RenderSensorPng => "render+sensor+png",
        }
    }
}

/// Frames per second of `frames` frames of `cfg` at `stage` on `threads` threads.
pub fn measure(
    cfg: &GenConfig,
    source: &HeadSource,
    stage: Stage,
    frames: u64,
    threads: usize,
) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let specs: Vec<FrameSpec> = (0..frames)
        .map(|id| FrameSpec::draw(cfg, source, id))
        .collect();
    pool.install(|| {
        // Warm-up: one frame per thread.
        specs.par_iter().take(threads).for_each_init(
            || Renderer::new(cfg),
            |r, s| {
                r.rasterize(cfg, source, s);
            },
        );
        let t = Instant::now();
        let sink: usize = specs
            .par_iter()
            .map_init(
                || Renderer::new(cfg),
                |r, s| {
                    r.rasterize(cfg, source, s);
                    if stage == Stage::Render {
                        return r.target.bounds().map_or(0, |b| b.0 as usize);
                    }
                    let (img, _) = r.sense(&cfg.intrinsics, &cfg.sensor, s.seed);
                    if stage == Stage::RenderSensorPng {
                        img.to_png_bytes(PngSpeed::Fast).len()
                    } else {
                        img.data[img.data.len() / 2] as usize
                    }
                },
            )
            .sum();
        std::hint::black_box(sink);
        frames as f64 / t.elapsed().as_secs_f64()
    })
}

/// [`measure`] with the wgpu renderer: geometry and the sensor on `threads` CPU threads, depth
/// on the GPU in batches of [`crate::gpu::render::DEFAULT_BATCH`] frames.
#[cfg(feature = "wgpu")]
pub fn measure_wgpu(
    ctx: &crate::gpu::GpuContext,
    cfg: &GenConfig,
    source: &HeadSource,
    stage: Stage,
    frames: u64,
    threads: usize,
) -> Result<f64, crate::gpu::GpuError> {
    use crate::gpu::GpuFrames;
    use crate::gpu::render::DEFAULT_BATCH;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let ids: Vec<u64> = (0..frames).collect();
    pool.install(|| {
        let mut gpu = GpuFrames::with_context(ctx, cfg, DEFAULT_BATCH)?;
        // Warm-up: one batch (pipelines, buffer growth).
        gpu.render_only(cfg, source, &ids[..ids.len().min(DEFAULT_BATCH)])?;
        let t = Instant::now();
        let mut sink = 0;
        // Sensed frames a chunk at a time, as `gen` writes them (bounded memory).
        for chunk in ids.chunks(4 * DEFAULT_BATCH) {
            sink += match stage {
                Stage::Render => gpu.render_only(cfg, source, chunk)?,
                Stage::RenderSensor => gpu
                    .render_frames(cfg, source, chunk)?
                    .iter()
                    .map(|f| f.depth.data[f.depth.data.len() / 2] as usize)
                    .sum(),
                Stage::RenderSensorPng => gpu
                    .render_frames(cfg, source, chunk)?
                    .par_iter()
                    .map(|f| f.depth.to_png_bytes(PngSpeed::Fast).len())
                    .sum(),
            };
        }
        std::hint::black_box(sink);
        Ok(frames as f64 / t.elapsed().as_secs_f64())
    })
}
