//! One frame, end to end: sample its parameters from its seed, pose the head, rasterise, run the
//! sensor, and label it.

use glam::{DVec3, Vec3};
use headpose_core::dataset::frame_file;
use headpose_core::{DepthImage, EulerDeg, FrameLabel, HeadPose, Intrinsics};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::background::{BackgroundDrawn, BackgroundParams, Look, build_background};
use crate::config::GenConfig;
use crate::head::HeadSource;
use crate::mesh::Material;
use crate::raster::{Culling, RasterStats, RenderTarget, rasterize};
use crate::sample::{frame_seed, stage_seed};
use crate::scene::{SceneDrawn, SceneMesh, SceneParams, bend_neck, build_scene};
use crate::sensor::{SceneView, Sensor, sense};

/// Stage number of the scene's random stream (the sensors use 0-17).
const SCENE_STAGE: u64 = 100;
/// Stage number of the background's random stream (`--look scene`).
const BACKGROUND_STAGE: u64 = 101;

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
    /// Triangles and materials of the last frame: the head's, then the scene's.
    tris: Vec<[u32; 3]>,
    mats: Vec<Material>,
    /// Rasterise on the CPU in [`Renderer::rasterize`] (the default); off, it only poses the
    /// geometry and the caller renders `target` elsewhere (the wgpu renderer).
    pub cpu_raster: bool,
    scene: SceneMesh,
    background_mesh: SceneMesh,
    /// The background of the last frame (`--look scene`), for its label.
    pub background: Option<BackgroundDrawn>,
}

impl Renderer {
    pub fn new(cfg: &GenConfig) -> Self {
        Self::with_size(cfg.intrinsics.width, cfg.intrinsics.height)
    }

    fn with_size(width: u32, height: u32) -> Self {
        Renderer {
            target: RenderTarget::new(width, height),
            head: Vec::new(),
            cam: Vec::new(),
            tris: Vec::new(),
            mats: Vec::new(),
            cpu_raster: true,
            scene: SceneMesh::default(),
            background_mesh: SceneMesh::default(),
            background: None,
        }
    }

    /// Pose the head (and the scene around it: body, hair, accessories) and rasterise it.
    fn draw(
        &mut self,
        source: &HeadSource,
        pose: &HeadPose,
        scene: Option<(&SceneParams, u64)>,
        background: Option<(&BackgroundParams, u64)>,
        k: &Intrinsics,
        culling: Culling,
    ) -> (RasterStats, Option<SceneDrawn>) {
        self.tris.clear();
        self.tris.extend_from_slice(&source.triangles);
        self.mats.clear();
        self.mats.extend_from_slice(&source.materials);
        let drawn = scene.map(|(params, seed)| {
            let drawn = build_scene(
                params,
                &self.head,
                &source.triangles,
                pose,
                seed,
                &mut self.scene,
            );
            bend_neck(&drawn, &mut self.head);
            drawn
        });
        pose_vertices(pose, &self.head, &mut self.cam);
        if drawn.is_some() {
            self.scene
                .append_to(&mut self.cam, &mut self.tris, &mut self.mats);
        }
        self.background = background.map(|(params, seed)| {
            let half_fov = (
                (k.width as f64 / (2.0 * k.fx)) as f32,
                (k.height as f64 / (2.0 * k.fy)) as f32,
            );
            let drawn = build_background(
                params,
                pose,
                drawn.as_ref(),
                half_fov,
                seed,
                &mut self.background_mesh,
            );
            self.background_mesh
                .append_to(&mut self.cam, &mut self.tris, &mut self.mats);
            drawn
        });
        self.target.clear();
        let stats = if self.cpu_raster {
            rasterize(&self.cam, &self.tris, k, culling, &mut self.target)
        } else {
            RasterStats::default()
        };
        (stats, drawn)
    }

    /// Rasterise the posed head of `spec`, with its scene, into `self.target`.
    pub fn rasterize(
        &mut self,
        cfg: &GenConfig,
        source: &HeadSource,
        spec: &FrameSpec,
    ) -> (RasterStats, Option<SceneDrawn>) {
        source.vertices(spec.identity, &spec.expressions, &mut self.head);
        let culling = if cfg.two_sided {
            Culling::None
        } else {
            Culling::BackFaces
        };
        let scene = cfg
            .scene
            .enabled()
            .then(|| (&cfg.scene, stage_seed(spec.seed, SCENE_STAGE)));
        let background = match &cfg.look {
            Look::Biwi => None,
            Look::Scene(p) => Some((p, stage_seed(spec.seed, BACKGROUND_STAGE))),
        };
        self.draw(
            source,
            &spec.pose(),
            scene,
            background,
            &cfg.intrinsics,
            culling,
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
        k: &Intrinsics,
        sensor: &Sensor,
        seed: u64,
    ) -> (DepthImage, serde_json::Value) {
        let view = SceneView {
            target: &self.target,
            verts_cam: &self.cam,
            triangles: &self.tris,
            materials: &self.mats,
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
    let mut r = Renderer::with_size(k.width, k.height);
    source.vertices(identity, &[], &mut r.head);
    r.draw(source, pose, None, None, k, Culling::BackFaces);
    r.sense(k, sensor, seed).0
}

/// Render frame `id` of the dataset `cfg`.
pub fn render_frame(cfg: &GenConfig, source: &HeadSource, id: u64, r: &mut Renderer) -> Frame {
    let spec = FrameSpec::draw(cfg, source, id);
    let (_, drawn) = r.rasterize(cfg, source, &spec);
    finish_frame(cfg, source, &spec, drawn, r)
}

/// Sense and label frame `spec`, whose render `r` holds (`drawn`: what its scene drew, as
/// returned by [`Renderer::rasterize`]).
pub fn finish_frame(
    cfg: &GenConfig,
    source: &HeadSource,
    spec: &FrameSpec,
    drawn: Option<SceneDrawn>,
    r: &Renderer,
) -> Frame {
    let id = spec.id;
    let (depth, sensor) = r.sense(&cfg.intrinsics, &cfg.sensor, spec.seed);
    let ideal = cfg.exr.then(|| r.target.depth_mm());
    let pose = spec.pose();
    let file = frame_file(id);
    let label = FrameLabel {
        exr: cfg.exr.then(|| file.replace(".png", ".exr")),
        seed: spec.seed,
        sensor,
        scene: scene_record(drawn.as_ref(), r.background.as_ref()),
        expressions: spec
            .expressions
            .iter()
            .map(|&(j, w)| (source.expression_name(j).to_string(), w))
            .collect(),
        ..FrameLabel::new(
            id,
            file,
            &pose,
            cfg.intrinsics,
            source.mesh_label(spec.identity),
            spec.identity,
        )
    };
    Frame {
        label,
        depth,
        ideal,
    }
}

/// The label's `scene` record: what the scene drew, plus the background under `background`.
fn scene_record(
    drawn: Option<&SceneDrawn>,
    background: Option<&BackgroundDrawn>,
) -> serde_json::Value {
    let mut v = drawn.map_or(serde_json::Value::Null, |d| {
        serde_json::to_value(d).expect("scene serialises")
    });
    if let Some(b) = background {
        let b = serde_json::to_value(b).expect("background serialises");
        match &mut v {
            serde_json::Value::Object(m) => {
                m.insert("background".into(), b);
            }
            _ => v = serde_json::json!({ "background": b }),
        }
    }
    v
}

#[cfg(feature = "wgpu")]
impl Renderer {
    /// The last frame's geometry and its render target, borrowed apart, for the wgpu renderer.
    pub fn gpu_parts(&mut self) -> (crate::gpu::GpuScene<'_>, &mut RenderTarget) {
        (
            crate::gpu::GpuScene {
                verts: &self.cam,
                triangles: &self.tris,
            },
            &mut self.target,
        )
    }
}
