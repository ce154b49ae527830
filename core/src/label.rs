//! One labelled frame, as written to a dataset's `labels*.jsonl` (one JSON object a line).

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::pose::{Convention, EulerDeg, HeadPose, from_rows};

/// The label of one generated frame. Angles are in degrees under `convention` (always the
/// project's, [`Convention::PROJECT`], for frames this project writes); `rotation` carries the
/// same pose as a matrix (rows, head to camera), so readers never need to trust the angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameLabel {
    /// Frame index within the whole (unsharded) dataset.
    pub id: u64,
    /// Depth image path relative to the dataset folder (16-bit PNG, mm, 0 = no data).
    pub file: String,
    pub pitch: f64,
    pub yaw: f64,
    pub roll: f64,
    pub convention: Convention,
    /// Rows of R, with `p_cam = R p_head + center_mm`.
    pub rotation: [[f64; 3]; 3],
    /// Head centre (head-frame origin) in the camera frame, mm.
    pub center_mm: [f64; 3],
    /// The head centre projected into the image, pixels.
    pub center_px: [f64; 2],
    pub intrinsics: Intrinsics,
    /// Which mesh: `default`, `ict:<person>`, or a file name.
    pub mesh: String,
    /// Identity number (for splits by person; never split by frame).
    pub identity: u32,
    /// Seed of this frame: every random choice of the frame derives from it.
    pub seed: u64,
    /// Optional float depth (EXR) path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exr: Option<String>,
    /// Per-frame sensor parameters as drawn (domain randomisation), if any.
    #[serde(default, skip_serializing_if = "serde_json::Value::is_null")]
    pub sensor: serde_json::Value,
    /// What the scene around the head held (body, hair style, accessory), if any.
    #[serde(default, skip_serializing_if = "serde_json::Value::is_null")]
    pub scene: serde_json::Value,
    /// Expression weights used, by name (ICT meshes).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub expressions: Vec<(String, f32)>,
}

impl FrameLabel {
    /// A label for a frame of `pose`: angles in the project convention computed from the matrix,
    /// `center_px` the pinhole projection of the centre (zero behind the camera), seed 0 and no
    /// sensor, scene or expression records (callers fill those in).
    pub fn new(
        id: u64,
        file: String,
        pose: &HeadPose,
        intrinsics: Intrinsics,
        mesh: String,
        identity: u32,
    ) -> Self {
        let e = Convention::PROJECT.from_matrix(&pose.rotation);
        let px = intrinsics.project(pose.center).unwrap_or_default();
        FrameLabel {
            id,
            file,
            pitch: e.pitch,
            yaw: e.yaw,
            roll: e.roll,
            convention: Convention::PROJECT,
            rotation: pose.rotation_rows(),
            center_mm: pose.center.to_array(),
            center_px: px.to_array(),
            intrinsics,
            mesh,
            identity,
            seed: 0,
            exr: None,
            sensor: serde_json::Value::Null,
            scene: serde_json::Value::Null,
            expressions: Vec::new(),
        }
    }

    pub fn euler(&self) -> EulerDeg {
        EulerDeg::new(self.pitch, self.yaw, self.roll)
    }

    /// The pose from the matrix (the authoritative field).
    pub fn pose(&self) -> HeadPose {
        HeadPose {
            rotation: from_rows(&self.rotation),
            center: DVec3::from_array(self.center_mm),
        }
    }

    /// Angles in the project convention, computed from the matrix.
    pub fn euler_project(&self) -> EulerDeg {
        Convention::PROJECT.from_matrix(&self.pose().rotation)
    }
}
