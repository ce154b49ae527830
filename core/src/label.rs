//! One labelled frame, as written to a dataset's `labels*.jsonl` (one JSON object a line).

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::pose::{Convention, EulerDeg, HeadPose, from_rows};

/// The label of one frame. Angles are in degrees under `convention` ([`Convention::REPORTED`],
/// Biwi's official one, for frames this project writes; older folders say `fanelli`);
/// `rotation` carries the same pose as a matrix (rows, head to camera), the authority: readers
/// take the angles they need from it ([`FrameLabel::euler_in`]).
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
    /// The head position the dataset itself gives, where it is not our head-frame origin
    /// (Biwi's labelled centre). `center_mm` is then derived with the true rotation, so an
    /// evaluation must place its crops from this point and a rotation estimate instead
    /// ([`Anchor::our_centre`]): no label rotation may reach a network's input.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchor: Option<Anchor>,
}

/// A dataset's own head position and where that point lies in our head frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Anchor {
    /// The position as the dataset gives it, camera frame, mm.
    pub point_mm: [f64; 3],
    /// The same point in our head frame, mm (Biwi: [`crate::pose::biwi_head_frame`]'s offset).
    pub in_head_mm: [f64; 3],
}

impl Anchor {
    /// Our head-frame origin for a head of rotation `rotation` (ours, head to camera):
    /// `point - R in_head`.
    pub fn our_centre(&self, rotation: &glam::DMat3) -> DVec3 {
        DVec3::from_array(self.point_mm) - *rotation * DVec3::from_array(self.in_head_mm)
    }
}

impl FrameLabel {
    /// A label for a frame of `pose`: angles in [`Convention::REPORTED`] computed from the matrix,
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
        let e = Convention::REPORTED.from_matrix(&pose.rotation);
        let px = intrinsics.project(pose.center).unwrap_or_default();
        FrameLabel {
            id,
            file,
            pitch: e.pitch,
            yaw: e.yaw,
            roll: e.roll,
            convention: Convention::REPORTED,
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
            anchor: None,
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

    /// Angles in the project's internal convention (the networks' target), from the matrix.
    pub fn euler_project(&self) -> EulerDeg {
        self.euler_in(Convention::PROJECT)
    }

    /// Angles in `convention`, from the matrix.
    pub fn euler_in(&self, convention: Convention) -> EulerDeg {
        convention.from_matrix(&self.pose().rotation)
    }
}
