//! Adapter and device set-up, apart from the render work.

use std::sync::Mutex;

use super::GpuError;

/// The Vulkan loader is not safe against instances being created on several threads at once
/// (cubecl-wgpu guards it the same way).
static INSTANCE_LOCK: Mutex<()> = Mutex::new(());

/// An open GPU device and its queue.
#[derive(Debug)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    // Kept alive for the device's lifetime.
    _adapter: wgpu::Adapter,
    _instance: wgpu::Instance,
}

impl GpuContext {
    /// The highest-performance adapter of any native backend (honouring `WGPU_BACKEND`), or
    /// [`GpuError::NoAdapter`] with the reason and what to install.
    pub fn new() -> Result<GpuContext, GpuError> {
        let (instance, adapter) = {
            let _guard = INSTANCE_LOCK.lock().unwrap_or_else(|p| p.into_inner());
            let instance = wgpu::Instance::new(
                wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
            );
            let adapter =
                pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    force_fallback_adapter: false,
                    compatible_surface: None,
                    ..Default::default()
                }))
                .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
            (instance, adapter)
        };
        let info = adapter.get_info();
        let name = format!("{} ({:?})", info.name, info.backend);
        // Everything the adapter allows: the renderer's batches are bounded by its buffer limits.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("headgen depth"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: name.clone(),
            reason: e.to_string(),
        })?;
        Ok(GpuContext {
            device,
            queue,
            info,
            limits,
            _adapter: adapter,
            _instance: instance,
        })
    }

    /// "NAME (BACKEND, DEVICE TYPE)", for logs and benchmark headers.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }
}
