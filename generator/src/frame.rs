//! One frame, end to end: sample its parameters from its seed, pose the head, rasterise, run the
//! sensor, and label it.

use glam::{DVec3, Vec3};
use headpose_core::dataset::frame_file;
use headpose_core::{Convention, DepthImage, EulerDeg, FrameLabel, HeadPose, Intrinsics};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::GenConfig;
use crate::head::HeadSource;
use crate::raster::{Culling, RasterStats, RenderTarget, rasterize};
use crate::sample::frame_seed;
use crate::sensor::{SceneView, Sensor, sense};

/// Everything random about a frame, drawn from its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSpec {
    pub id: u64,
    pub seed: u64,
    pub identity: u32,
    pub euler: EulerDeg,
    pub center: DVec3,
    pub expressions: Vec<(usize, f32)>,
}

impl FrameSpec {
    pub fn draw(cfg: &GenConfig, source: &HeadSource, id: u64) -> FrameSpec {
        let seed = frame_seed(cfg.seed, id);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let identity = source.first_identity() + rng.random_range(0..source.identity_count());
        let euler = cfg.poses.sample(&mut rng);
        let center = cfg.placement.sample(&mut rng, &cfg.intrinsics);
        let expressions = source.sample_expressions(&mut rng, &cfg.expressions);
        FrameSpec {
            id,
            seed,
            identity,
            euler,
            center,
            expressions,
        }
    }

    pub fn pose(&self) -> HeadPose {
        HeadPose::from_euler(self.euler, self.center)
    }
}

/// Reusable per-thread buffers.
#[derive(Debug)]
pub struct Renderer {
    pub target: RenderTarget,
    head: Vec<Vec3>,
    cam: Vec<Vec3>,
}

impl Renderer {
    pub fn new(cfg: &GenConfig) -> Self {
        Renderer {
            target: RenderTarget::new(cfg.intrinsics.width, cfg.intrinsics.height),
            head: Vec::new(),
            cam: Vec::new(),
        }
    }

    /// Camera-frame vertices of the last rasterised frame.
    pub fn camera_vertices(&self) -> &[Vec3] {
        &self.cam
    }

    /// Rasterise the posed head of `spec` into `self.target`.
    pub fn rasterize(
        &mut self,
        cfg: &GenConfig,
        source: &HeadSource,
        spec: &FrameSpec,
    ) -> RasterStats {
        source.vertices(spec.identity, &spec.expressions, &mut self.head);
        pose_vertices(&spec.pose(), &self.head, &mut self.cam);
        self.target.clear();
        let culling = if cfg.two_sided {
            Culling::None
        } else {
            Culling::BackFaces
        };
        rasterize(
            &self.cam,
            &source.triangles,
            &cfg.intrinsics,
            culling,
            &mut self.target,
        )
    }
}

/// Head-frame vertices to the camera frame (f32; the pose itself is kept in f64).
pub fn pose_vertices(pose: &HeadPose, head: &[Vec3], out: &mut Vec<Vec3>) {
    let r = pose.rotation.as_mat3();
    let c = pose.center.as_vec3();
    out.clear();
    out.extend(head.iter().map(|p| r * *p + c));
}

/// A rendered, sensed and labelled frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub label: FrameLabel,
    pub depth: DepthImage,
    /// Ideal planar depth in mm (0 = no surface), when EXR output is on.
    pub ideal: Option<Vec<f32>>,
}

impl Renderer {
    /// Sense what was last rasterised.
    pub fn sense(
        &self,
        source: &HeadSource,
        k: &Intrinsics,
        sensor: &Sensor,
        seed: u64,
    ) -> (DepthImage, serde_json::Value) {
        let view = SceneView {
            target: &self.target,
            verts_cam: &self.cam,
            triangles: &source.triangles,
            materials: &source.materials,
            k,
        };
        sense(sensor, &view, seed)
    }
}

/// Render one head at a given pose: the building block of datasets, golden images and `predict`
/// style checks. `seed` drives the sensor's randomness.
pub fn render_pose(
    source: &HeadSource,
    identity: u32,
    pose: &HeadPose,
    k: &Intrinsics,
    sensor: &Sensor,
    seed: u64,
) -> DepthImage {
    let mut r = Renderer {
        target: RenderTarget::new(k.width, k.height),
        head: Vec::new(),
        cam: Vec::new(),
    };
    source.vertices(identity, &[], &mut r.head);
    pose_vertices(pose, &r.head, &mut r.cam);
    rasterize(
        &r.cam,
        &source.triangles,
        k,
        Culling::BackFaces,
        &mut r.target,
    );
    r.sense(source, k, sensor, seed).0
}

/// Render frame `id` of the dataset `cfg`.
pub fn render_frame(cfg: &GenConfig, source: &HeadSource, id: u64, r: &mut Renderer) -> Frame {
    let spec = FrameSpec::draw(cfg, source, id);
    r.rasterize(cfg, source, &spec);
    let (depth, sensor) = r.sense(source, &cfg.intrinsics, &cfg.sensor, spec.seed);
    let ideal = cfg.exr.then(|| r.target.depth_mm());
    let pose = spec.pose();
    let e = pose.euler();
    let uv = cfg.intrinsics.project(pose.center).unwrap_or_default();
    let file = frame_file(id);
    let label = FrameLabel {
        id,
        exr: cfg.exr.then(|| file.replace(".png", ".exr")),
        file,
        pitch: e.pitch,
        yaw: e.yaw,
        roll: e.roll,
        convention: Convention::PROJECT,
        rotation: pose.rotation_rows(),
        center_mm: pose.center.to_array(),
        center_px: uv.to_array(),
        intrinsics: cfg.intrinsics,
        mesh: source.mesh_label(spec.identity),
        identity: spec.identity,
        seed: spec.seed,
        sensor,
        expressions: spec
            .expressions
            .iter()
            .map(|&(j, w)| (source.expression_name(j).to_string(), w))
            .collect(),
    };
    Frame {
        label,
        depth,
        ideal,
    }
}
