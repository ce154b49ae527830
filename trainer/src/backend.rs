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
            BackendKind::Wgpu => Ok(Device::wgpu(Default::default())),
            #[cfg(feature = "tch")]
            BackendKind::Tch => Ok(Device::libtorch()),
            #[cfg(feature = "tch")]
            BackendKind::TchCuda => Ok(Device::libtorch_cuda(0)),
            #[allow(unreachable_patterns)]
            other => anyhow::bail!(
                "backend `{}` is not compiled in: rebuild with `--features {}`",
                other.name(),
                other.feature()
            ),
        }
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
