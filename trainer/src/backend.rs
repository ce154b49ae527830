//! Backend selection: `flex` (pure-Rust CPU, always built) or, behind Cargo features, `wgpu` and
//! `tch` (libtorch).

use anyhow::Result;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BackendKind {
    /// burn's pure-Rust CPU backend (the default; the fastest CPU backend that builds here
    /// without libtorch).
    #[default]
    Flex,
    /// wgpu (Vulkan/Metal/DX12 GPU); needs the `wgpu` Cargo feature.
    Wgpu,
    /// libtorch CPU; needs the `tch` Cargo feature and libtorch 2.9.
    Tch,
    /// libtorch CUDA GPU 0; needs the `tch` Cargo feature and a CUDA libtorch.
    TchCuda,
}

impl BackendKind {
    /// The execution device (without autodiff).
    pub fn device(self) -> Result<Device> {
        match self {
            BackendKind::Flex => Ok(Device::flex()),
            #[cfg(feature = "wgpu")]
            BackendKind::Wgpu => wgpu_device(),
            // burn 0.22 deprecates burn-tch in favour of CubeCL backends; it still works.
            #[cfg(feature = "tch")]
            #[allow(deprecated)]
            BackendKind::Tch => Ok(Device::libtorch()),
            #[cfg(feature = "tch")]
            #[allow(deprecated)]
            BackendKind::TchCuda => Ok(Device::libtorch_cuda(0)),
            #[allow(unreachable_patterns)]
            other => anyhow::bail!(
                "backend `{}` is not compiled in: rebuild with `--features {}`",
                other.name(),
                other.feature()
            ),
        }
    }

    /// What `device` runs on, for logs: the adapter's own name on wgpu (`llvmpipe (LLVM ...)` is
    /// Mesa's lavapipe, a CPU rasteriser, not a GPU), else the backend's name.
    pub fn describe(self, device: &Device) -> String {
        #[cfg(feature = "wgpu")]
        if self == BackendKind::Wgpu {
            if let Some(id) = device.identity() {
                let kind = if id.physical.is_some() {
                    "GPU"
                } else {
                    "no GPU: a CPU or software adapter"
                };
                return format!("wgpu on {} ({kind})", id.name);
            }
        }
        let _ = device;
        self.name().to_string()
    }

    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Flex => "flex",
            BackendKind::Wgpu => "wgpu",
            BackendKind::Tch => "tch",
            BackendKind::TchCuda => "tch-cuda",
        }
    }

    fn feature(self) -> &'static str {
        match self {
            BackendKind::Flex => "(none)",
            BackendKind::Wgpu => "wgpu",
            BackendKind::Tch | BackendKind::TchCuda => "tch",
        }
    }
}

/// The wgpu device, initialised once a process (burn's wgpu runtime can be initialised only once;
/// later calls reuse it). Unlike `Device::wgpu`, which panics at the first tensor operation when
/// no adapter exists, this acquires the adapter now and returns a clear error instead.
#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device> {
    static DEVICE: std::sync::OnceLock<std::result::Result<Device, String>> =
        std::sync::OnceLock::new();
    DEVICE
        .get_or_init(|| {
            Device::wgpu_options().init().map_err(|e| {
                format!(
                    "--backend wgpu: no usable GPU adapter ({e}). Install a Vulkan driver for the \
                     GPU (without one, Mesa's CPU driver lavapipe works, slowly: `apt-get install \
                     mesa-vulkan-drivers libvulkan1`), or use --backend flex"
                )
            })
        })
        .clone()
        .map_err(anyhow::Error::msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_backend_not_compiled_in_is_a_clear_error() {
        for (kind, compiled) in [
            (BackendKind::Wgpu, cfg!(feature = "wgpu")),
            (BackendKind::Tch, cfg!(feature = "tch")),
            (BackendKind::TchCuda, cfg!(feature = "tch")),
        ] {
            if !compiled {
                let err = kind.device().expect_err("must fail").to_string();
                assert!(err.contains("--features"), "{err}");
            }
        }
        assert_eq!(
            BackendKind::Flex.describe(&BackendKind::Flex.device().unwrap()),
            "flex"
        );
    }
}
