//! The off-screen depth pipeline: batches of frames rendered, then read back in one mapping.

use glam::Vec3;
use headpose_core::Intrinsics;

use super::{GpuContext, GpuError};
use crate::raster::{Culling, NEAR_MM, RenderTarget};

/// Row pitch of texture-to-buffer copies.
const ROW_ALIGN: u32 = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
/// Frames rendered before one read-back (fewer when the buffers would exceed the adapter's
/// limits).
pub const DEFAULT_BATCH: usize = 16;

/// One frame's geometry: camera-frame vertices (mm) and triangles, as for
/// [`rasterize`](crate::raster::rasterize).
#[derive(Debug, Clone, Copy)]
pub struct GpuScene<'a> {
    pub verts: &'a [Vec3],
    pub triangles: &'a [[u32; 3]],
}

/// A wgpu depth renderer of one image size. Holds its own handles to the device and queue.
#[derive(Debug)]
pub struct DepthRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    width: u32,
    height: u32,
    cull_back: wgpu::RenderPipeline,
    cull_none: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    camera: wgpu::Buffer,
    verts: wgpu::Buffer,
    indices: wgpu::Buffer,
    readback: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    z_view: wgpu::TextureView,
    tri_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    z_tex: wgpu::Texture,
    tri_tex: wgpu::Texture,
    max_buffer: u64,
    staging_v: Vec<f32>,
    staging_i: Vec<u32>,
}

const Z_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
const TRI_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

impl DepthRenderer {
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<DepthRenderer, GpuError> {
        let device = ctx.device.clone();
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let max_dim = ctx.limits.max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max_dim || height > max_dim {
            return Err(GpuError::SizeMismatch {
                target: format!("{width}x{height}"),
                camera: format!("this adapter's 1..={max_dim} pixels a side"),
            });
        }
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("depth.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("depth.wgsl").into()),
        });
        let storage = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("depth bind group"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage(1),
                storage(2),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("depth pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |cull_mode| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("depth pipeline"),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    // The CPU rasteriser's camera-facing triangles (negative area in y-down
                    // pixels) are counter-clockwise in y-up NDC.
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    // Reversed z: nearer is larger; strict, so the first of equal depths wins
                    // as on the CPU.
                    depth_compare: Some(wgpu::CompareFunction::Greater),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[Some(Z_FORMAT.into()), Some(TRI_FORMAT.into())],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let cull_back = pipeline(Some(wgpu::Face::Back));
        let cull_none = pipeline(None);
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let out_usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let z_tex = texture("view z", Z_FORMAT, out_usage);
        let tri_tex = texture("triangle id", TRI_FORMAT, out_usage);
        let depth_tex = texture(
            "depth test",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let camera = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: 32,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let verts = storage_buffer(&device, "vertices", 1 << 16);
        let indices = storage_buffer(&device, "indices", 1 << 16);
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: 2 * plane_bytes(width, height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = bind(&device, &layout, &camera, &verts, &indices);
        let renderer = DepthRenderer {
            queue: ctx.queue.clone(),
            width,
            height,
            cull_back,
            cull_none,
            layout,
            camera,
            verts,
            indices,
            readback,
            bind_group,
            z_view: z_tex.create_view(&Default::default()),
            tri_view: tri_tex.create_view(&Default::default()),
            depth_view: depth_tex.create_view(&Default::default()),
            z_tex,
            tri_tex,
            max_buffer: ctx
                .limits
                .max_buffer_size
                .min(ctx.limits.max_storage_buffer_binding_size),
            staging_v: Vec::new(),
            staging_i: Vec::new(),
            device,
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        Ok(renderer)
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Render each scene into its target (which is overwritten), in batches of up to `batch`
    /// frames between read-backs, fewer where a batch would exceed the adapter's buffer limits.
    pub fn render(
        &mut self,
        k: &Intrinsics,
        culling: Culling,
        frames: &mut [(GpuScene<'_>, &mut RenderTarget)],
        batch: usize,
    ) -> Result<(), GpuError> {
        let size = (self.width, self.height);
        for (_, t) in frames.iter() {
            if (t.width, t.height) != size || (k.width, k.height) != size {
                return Err(GpuError::SizeMismatch {
                    target: format!("{}x{}", t.width, t.height),
                    camera: format!("{}x{} (renderer {}x{})", k.width, k.height, size.0, size.1),
                });
            }
        }
        let plane = plane_bytes(self.width, self.height);
        let mut start = 0;
        while start < frames.len() {
            // Grow the batch while every buffer stays within the limits.
            let (mut end, mut v_bytes, mut i_bytes) = (start, 0u64, 0u64);
            while end < frames.len() && end - start < batch.max(1) {
                let s = &frames[end].0;
                let (v, i) = (12 * s.verts.len() as u64, 12 * s.triangles.len() as u64);
                let fits = (v_bytes + v).max(i_bytes + i) <= self.max_buffer
                    && 2 * plane * (end - start + 1) as u64 <= self.max_buffer;
                if !fits {
                    if end == start {
                        return Err(GpuError::TooLarge {
                            needed: v.max(i).max(2 * plane),
                            limit: self.max_buffer,
                        });
                    }
                    break;
                }
                v_bytes += v;
                i_bytes += i;
                end += 1;
            }
            self.render_batch(k, culling, &mut frames[start..end])?;
            start = end;
        }
        Ok(())
    }

    fn render_batch(
        &mut self,
        k: &Intrinsics,
        culling: Culling,
        frames: &mut [(GpuScene<'_>, &mut RenderTarget)],
    ) -> Result<(), GpuError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        // Pack every frame's vertices and (rebased) indices.
        self.staging_v.clear();
        self.staging_i.clear();
        let mut draws = Vec::with_capacity(frames.len());
        for (s, _) in frames.iter() {
            let vbase = (self.staging_v.len() / 3) as u32;
            let tbase = (self.staging_i.len() / 3) as u32;
            self.staging_v
                .extend(s.verts.iter().flat_map(|p| [p.x, p.y, p.z]));
            self.staging_i
                .extend(s.triangles.iter().flat_map(|t| t.map(|i| i + vbase)));
            draws.push((tbase, s.triangles.len() as u32));
        }
        let v_bytes: &[u8] = bytemuck::cast_slice(&self.staging_v);
        let i_bytes: &[u8] = bytemuck::cast_slice(&self.staging_i);
        let max = self.max_buffer;
        let grown = grow(
            &self.device,
            &mut self.verts,
            "vertices",
            v_bytes.len() as u64,
            max,
        ) | grow(
            &self.device,
            &mut self.indices,
            "indices",
            i_bytes.len() as u64,
            max,
        );
        if grown {
            self.bind_group = bind(
                &self.device,
                &self.layout,
                &self.camera,
                &self.verts,
                &self.indices,
            );
        }
        let plane = plane_bytes(self.width, self.height);
        let readback_bytes = 2 * plane * frames.len() as u64;
        if self.readback.size() < readback_bytes {
            self.readback = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("read-back"),
                size: readback_bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
        }
        let cam = [
            k.fx as f32,
            k.fy as f32,
            k.cx as f32,
            k.cy as f32,
            k.width as f32,
            k.height as f32,
            NEAR_MM,
            0.0,
        ];
        self.queue
            .write_buffer(&self.camera, 0, bytemuck::cast_slice(&cam));
        if !v_bytes.is_empty() {
            self.queue.write_buffer(&self.verts, 0, v_bytes);
        }
        if !i_bytes.is_empty() {
            self.queue.write_buffer(&self.indices, 0, i_bytes);
        }
        let pipeline = match culling {
            Culling::BackFaces => &self.cull_back,
            Culling::None => &self.cull_none,
        };
        let row_bytes = padded_row(self.width);
        let extent = wgpu::Extent3d {
            width: self.width,
            height: self.height,
            depth_or_array_layers: 1,
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("depth batch"),
            });
        for (f, &(tbase, n)) in draws.iter().enumerate() {
            {
                let clear = |value| wgpu::Operations {
                    load: wgpu::LoadOp::Clear(value),
                    store: wgpu::StoreOp::Store,
                };
                let empty = wgpu::Color {
                    r: 0.0,
                    g: 0.0,
                    b: 0.0,
                    a: 0.0,
                };
                let no_tri = wgpu::Color {
                    r: u32::MAX as f64,
                    ..empty
                };
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("depth pass"),
                    color_attachments: &[
                        Some(wgpu::RenderPassColorAttachment {
                            view: &self.z_view,
                            depth_slice: None,
                            resolve_target: None,
                            ops: clear(empty),
                        }),
                        Some(wgpu::RenderPassColorAttachment {
                            view: &self.tri_view,
                            depth_slice: None,
                            resolve_target: None,
                            ops: clear(no_tri),
                        }),
                    ],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &self.depth_view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                if n > 0 {
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, &self.bind_group, &[]);
                    pass.draw(3 * tbase..3 * (tbase + n), tbase..tbase + 1);
                }
            }
            for (j, tex) in [&self.z_tex, &self.tri_tex].into_iter().enumerate() {
                encoder.copy_texture_to_buffer(
                    tex.as_image_copy(),
                    wgpu::TexelCopyBufferInfo {
                        buffer: &self.readback,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: (2 * f + j) as u64 * plane,
                            bytes_per_row: Some(row_bytes),
                            rows_per_image: Some(self.height),
                        },
                    },
                    extent,
                );
            }
        }
        self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        // Map the whole batch once.
        let slice = self.readback.slice(..readback_bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            // The receiver outlives the poll below; a failed send cannot happen.
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let result = (|| {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            let stride = (row_bytes / 4) as usize;
            for (f, (_, target)) in frames.iter_mut().enumerate() {
                let at = |j: usize| {
                    let o = (2 * f + j) * plane as usize;
                    &view[o..o + plane as usize]
                };
                let z: &[f32] = bytemuck::try_cast_slice(at(0))
                    .map_err(|e| GpuError::Readback(format!("depth plane: {e}")))?;
                let tri: &[u32] = bytemuck::try_cast_slice(at(1))
                    .map_err(|e| GpuError::Readback(format!("triangle plane: {e}")))?;
                target.load(z, tri, stride);
            }
            Ok(())
        })();
        self.readback.unmap();
        result
    }
}

/// Bytes of one read-back plane (rows padded to the copy alignment).
fn plane_bytes(width: u32, height: u32) -> u64 {
    padded_row(width) as u64 * height as u64
}

fn padded_row(width: u32) -> u32 {
    (4 * width).div_ceil(ROW_ALIGN) * ROW_ALIGN
}

fn storage_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// Replace `buffer` by one of at least `needed` bytes (the next power of two, at most `max`) when
/// it is smaller.
fn grow(
    device: &wgpu::Device,
    buffer: &mut wgpu::Buffer,
    label: &str,
    needed: u64,
    max: u64,
) -> bool {
    if buffer.size() >= needed {
        return false;
    }
    *buffer = storage_buffer(
        device,
        label,
        needed.next_power_of_two().min(max).max(needed),
    );
    true
}

fn bind(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    camera: &wgpu::Buffer,
    verts: &wgpu::Buffer,
    indices: &wgpu::Buffer,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("depth bind group"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: camera.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: verts.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: indices.as_entire_binding(),
            },
        ],
    })
}
