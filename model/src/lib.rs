//! The LINGO motion diffusion model (SIGGRAPH Asia 2024) on burn: the MiniLM text encoder,
//! the dual-voxel ViT, the denoiser over 28 joints, the DDPM/DDIM schedule, the stage
//! scheduler, configs, feature normalisation and the run directory format. Training lives in
//! `lingo-train`, synthesis in `lingo-synth`; both use only this crate's API.
//!
//! Tensors dispatch at run time (`burn::tensor::Device`): [`device`] picks the CPU backend
//! (`flex`) or, with the `vulkan` feature, the GPU.

pub mod canonical;
pub mod checkpoint;
pub mod config;
pub mod denoiser;
pub mod diffusion;
pub mod embed;
pub mod error;
pub mod norm;
pub mod stage;
pub mod text;
pub mod vit;

pub use burn;
pub use checkpoint::Run;
pub use config::ModelConfig;
pub use denoiser::{Conditions, Denoiser};
pub use diffusion::{Sampler, Schedule};
pub use error::ModelError;
pub use norm::Normalisation;
pub use stage::StageScheduler;

use burn::tensor::Device;

/// Where tensors run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceKind {
    /// The pure-Rust CPU backend (`flex`).
    Cpu,
    /// The GPU through Vulkan (the `vulkan` feature).
    Gpu,
}

/// A device for `kind`; `Gpu` without the `vulkan` feature is an error that says how to
/// build with it.
pub fn device(kind: DeviceKind) -> Result<Device, String> {
    match kind {
        DeviceKind::Cpu => Ok(Device::flex()),
        DeviceKind::Gpu => gpu_device(),
    }
}

#[cfg(feature = "vulkan")]
fn gpu_device() -> Result<Device, String> {
    Ok(Device::vulkan(Default::default()))
}

#[cfg(not(feature = "vulkan"))]
fn gpu_device() -> Result<Device, String> {
    Err("this build has no GPU backend: rebuild with `cargo build --release -p lingo \
         --features vulkan` (needs the Vulkan loader, Debian libvulkan1)"
        .into())
}
