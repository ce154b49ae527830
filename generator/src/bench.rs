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

/// One figure: wall-clock throughput, and the CPU time the process spent a frame (all threads
/// together), which a shared machine inflates far less than the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub frames_per_s: f64,
    /// Process CPU time (user + system) a frame, ms; `None` where `/proc/self/stat` is missing.
    pub cpu_ms_per_frame: Option<f64>,
}

/// CPU time (user + system) of this process so far, seconds, from `/proc/self/stat` (Linux;
/// 1/100 s resolution).
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may hold spaces) in parentheses: utime is the 14th
    // field of the line, stime the 15th, in clock ticks (USER_HZ = 100 on Linux).
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    Some(ticks as f64 / 100.0)
}

/// Frames per second of `frames` frames of `cfg` at `stage` on `threads` threads.
pub fn measure(
    cfg: &GenConfig,
    source: &HeadSource,
    stage: Stage,
    frames: u64,
    threads: usize,
) -> f64 {
    measure_cpu(cfg, source, stage, frames, threads).frames_per_s
}

/// [`measure`], with the CPU time a frame.
pub fn measure_cpu(
    cfg: &GenConfig,
    source: &HeadSource,
    stage: Stage,
    frames: u64,
    threads: usize,
) -> Measurement {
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
        let cpu0 = process_cpu_seconds();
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
        let secs = t.elapsed().as_secs_f64();
        let cpu = process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
        Measurement {
            frames_per_s: frames as f64 / secs,
            cpu_ms_per_frame: cpu.map(|c| 1000.0 * c / frames as f64),
        }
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
