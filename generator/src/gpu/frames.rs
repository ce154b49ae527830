//! Dataset frames through the wgpu renderer: geometry posed on the CPU threads, depth and
//! triangle ids rendered on the GPU in batches, the sensor model and labels on the CPU threads,
//! exactly as for the CPU rasteriser ([`crate::frame::finish_frame`]).

use rayon::prelude::*;

use super::render::DEFAULT_BATCH;
use super::{DepthRenderer, GpuContext, GpuError};
use crate::config::GenConfig;
use crate::frame::{Frame, FrameSpec, Renderer, finish_frame};
use crate::head::HeadSource;
use crate::raster::Culling;

/// A GPU renderer plus one CPU-side [`Renderer`] (geometry and target) per frame of a batch.
#[derive(Debug)]
pub struct GpuFrames {
    renderer: DepthRenderer,
    slots: Vec<Renderer>,
    batch: usize,
    adapter: String,
}

impl GpuFrames {
    /// Open the default adapter and set up for `cfg`'s image size.
    pub fn new(cfg: &GenConfig) -> Result<GpuFrames, GpuError> {
        let ctx = GpuContext::new()?;
        Self::with_context(&ctx, cfg, DEFAULT_BATCH)
    }

    pub fn with_context(
        ctx: &GpuContext,
        cfg: &GenConfig,
        batch: usize,
    ) -> Result<GpuFrames, GpuError> {
        let k = &cfg.intrinsics;
        Ok(GpuFrames {
            renderer: DepthRenderer::new(ctx, k.width, k.height)?,
            slots: Vec::new(),
            batch: batch.max(1),
            adapter: ctx.describe(),
        })
    }

    /// The adapter in words.
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Pose frames `ids` (in parallel) and render them on the GPU, leaving each in a slot;
    /// returns their specs and scene records, in order.
    fn draw(
        &mut self,
        cfg: &GenConfig,
        source: &HeadSource,
        ids: &[u64],
    ) -> Result<Vec<(FrameSpec, Option<crate::scene::SceneDrawn>)>, GpuError> {
        while self.slots.len() < ids.len() {
            let mut r = Renderer::new(cfg);
            r.cpu_raster = false;
            self.slots.push(r);
        }
        let drawn: Vec<_> = self.slots[..ids.len()]
            .par_iter_mut()
            .zip(ids)
            .map(|(r, &id)| {
                let spec = FrameSpec::draw(cfg, source, id);
                let (_, drawn) = r.rasterize(cfg, source, &spec);
                (spec, drawn)
            })
            .collect();
        let culling = if cfg.two_sided {
            Culling::None
        } else {
            Culling::BackFaces
        };
        let mut parts: Vec<_> = self.slots[..ids.len()]
            .iter_mut()
            .map(Renderer::gpu_parts)
            .collect();
        self.renderer
            .render(&cfg.intrinsics, culling, &mut parts, self.batch)?;
        Ok(drawn)
    }

    /// Render, sense and label frames `ids` of `cfg`; the same frames as
    /// [`crate::frame::render_frame`] but for the renderer's edge pixels.
    pub fn render_frames(
        &mut self,
        cfg: &GenConfig,
        source: &HeadSource,
        ids: &[u64],
    ) -> Result<Vec<Frame>, GpuError> {
        let mut frames = Vec::with_capacity(ids.len());
        for batch in ids.chunks(self.batch) {
            let drawn = self.draw(cfg, source, batch)?;
            let slots = &self.slots;
            frames.par_extend(
                drawn
                    .into_par_iter()
                    .enumerate()
                    .map(|(i, (spec, d))| finish_frame(cfg, source, &spec, d, &slots[i])),
            );
        }
        Ok(frames)
    }

    /// Render only (no sensor): frames `ids` into the slots, for benchmarks. Returns a checksum
    /// of the covered bounds so the work cannot be optimised away.
    pub fn render_only(
        &mut self,
        cfg: &GenConfig,
        source: &HeadSource,
        ids: &[u64],
    ) -> Result<usize, GpuError> {
        let mut sink = 0;
        for batch in ids.chunks(self.batch) {
            self.draw(cfg, source, batch)?;
            sink += self.slots[..batch.len()]
                .iter()
                .map(|r| r.target.bounds().map_or(0, |b| b.0 as usize))
                .sum::<usize>();
        }
        Ok(sink)
    }

    /// The renderer of slot `i` after the last batch (its geometry and target), for the sensor
    /// stage of benchmarks.
    pub fn slot(&self, i: usize) -> Option<&Renderer> {
        self.slots.get(i)
    }

    pub fn batch(&self) -> usize {
        self.batch
    }
}
