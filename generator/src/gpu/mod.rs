//! The wgpu depth renderer (`gen --renderer wgpu`, cargo feature `wgpu`, on by default).
//!
//! It produces exactly the buffers of the CPU rasteriser's [`RenderTarget`](crate::raster::RenderTarget):
//! planar depth in mm and the visible triangle's index per pixel (from which the sensor model
//! derives normals and materials), so the sensor runs on its output unchanged, on the CPU.
//!
//! - [`device`]: finding an adapter and opening a device (kept apart from the render work, as
//!   wgpu's examples do); a typed error when the machine has no adapter.
//! - [`render`]: the off-screen pipeline. The vertex shader uses the CPU rasteriser's projection
//!   (pinhole `u = fx X/Z + cx`, pixel centres at integer coordinates, camera looking down +z,
//!   mm, vertices snapped to 1/256 px) and writes view-space z (R32Float) and the triangle index
//!   (R32Uint, passed flat from the vertex shader by pulling vertices from storage buffers). Depth
//!   is tested on n/z (reversed z), which orders surfaces exactly as the CPU's `1/z` test. Several
//!   frames render before one read-back.
//!
//! Parity with the CPU rasteriser is tested in `generator/tests/gpu_parity.rs`.

pub mod device;
pub mod frames;
pub mod parity;
pub mod render;

pub use device::GpuContext;
pub use frames::GpuFrames;
pub use render::{DepthRenderer, GpuScene};

/// What can go wrong on the GPU path.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found ({0}); install a Vulkan driver (on Debian: \
         `apt-get install mesa-vulkan-drivers libvulkan1` gives the CPU lavapipe driver) \
         or use --renderer cpu"
    )]
    NoAdapter(String),
    #[error("opening the GPU device on {adapter}: {reason}")]
    Device { adapter: String, reason: String },
    #[error("the GPU rejected the render work: {0}")]
    Validation(String),
    #[error("reading the rendered frames back from the GPU: {0}")]
    Readback(String),
    #[error("render target {target} does not match the camera {camera}")]
    SizeMismatch { target: String, camera: String },
    #[error(
        "one frame needs {needed} bytes of GPU buffer, more than this adapter's limit of {limit}"
    )]
    TooLarge { needed: u64, limit: u64 },
}
