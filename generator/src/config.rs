//! The generator configuration: everything that decides a dataset's content, written as
//! `config.json` beside it and checked when a run resumes into the same folder.

pub use headpose_core::dataset::HeadFrameFit;
use headpose_core::{CameraPreset, Intrinsics};
use serde::{Deserialize, Serialize};

use crate::background::Look;
use crate::head::ExpressionSampling;
use crate::sample::{Placement, PoseDistribution};
use crate::scene::SceneParams;
use crate::sensor::Sensor;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenConfig {
    /// Frames in the whole (unsharded) dataset.
    pub count: u64,
    pub seed: u64,
    pub camera: CameraPreset,
    pub intrinsics: Intrinsics,
    /// `default`, `procedural`, an ICT FaceKit folder, a compact model file, or a mesh file.
    pub meshes: String,
    /// The compact ICT FaceKit model's content where `meshes` reads one (`default`, the embedded
    /// model, or a compact file): `ict-compact-` and the CRC-32 of its payload, so that a folder
    /// is only extended from the same model. Absent for other sources, and in folders written
    /// before it was recorded, whose `default` was the procedural head: those are not resumed
    /// with today's `default`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Identity numbers drawn from, `[start, end)`.
    pub identities: [u32; 2],
    /// Standard deviation of the ICT identity weights (1 = the model's own spread).
    pub identity_scale: f32,
    pub expressions: ExpressionSampling,
    pub poses: PoseDistribution,
    pub placement: Placement,
    pub sensor: Sensor,
    /// Also write the ideal float depth as EXR (mm, 0 = no surface).
    pub exr: bool,
    /// Draw back faces too (meshes with unreliable winding).
    pub two_sided: bool,
    /// Body, hair and accessories around the head.
    #[serde(default)]
    pub scene: SceneParams,
    /// What surrounds the person: `biwi` (nothing, background 0) or `scene` (background geometry).
    #[serde(default)]
    pub look: Look,
    /// The renderer that wrote the frames: `cpu` (the z-buffer rasteriser) or `wgpu`. Their depth
    /// agrees to well under a millimetre but not bit for bit, so a folder is resumed only with the
    /// renderer it was started with. Folders written before this field was recorded read as `cpu`.
    #[serde(default)]
    pub renderer: Renderer,
    /// How each ICT person's head frame, and so its pose labels, is fitted. Recorded so that a
    /// folder begun by a generator that fitted persons differently is not extended with labels
    /// that mean something else; folders written before this field read as `whole-skin`.
    #[serde(default = "HeadFrameFit::before_recorded")]
    pub head_frame: HeadFrameFit,
}

/// The renderer recorded in `config.json` (`gen --renderer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Renderer {
    #[default]
    Cpu,
    Wgpu,
}

impl GenConfig {
    /// Whether a folder written with `self` can be resumed or extended with `other`: everything
    /// but the frame count must match (frames are a function of the seed and their index only).
    pub fn compatible(&self, other: &GenConfig) -> bool {
        GenConfig {
            count: other.count,
            ..self.clone()
        } == *other
    }
}
