//! The wgpu renderer against the CPU rasteriser, scene by scene: the same silhouettes but for
//! edge pixels, and the same z-buffer within the stated tolerance.
//!
//! Needs a GPU adapter (on a CPU-only Debian machine: `apt-get install mesa-vulkan-drivers
//! libvulkan1`, Mesa's lavapipe). Without one the tests skip with a message, except when the
//! environment variable `CI` is set: there they fail, so CI really exercises the GPU path.
#![cfg(feature = "wgpu")]

use std::sync::OnceLock;

use glam::{DVec3, Vec3};
use headgen::frame::pose_vertices;
use headgen::gpu::parity::{Parity, compare};
use headgen::gpu::{DepthRenderer, GpuContext, GpuScene};
use headgen::head::HeadSource;
use headgen::mesh::Material;
use headgen::raster::{Culling, RenderTarget, rasterize};
use headgen::scene::{SceneMesh, SceneParams, bend_neck, build_scene};
use headpose_core::{EulerDeg, HeadPose, Intrinsics};

/// The stated parity tolerance (docs/design.md): over pixels covered by both renders, mean absolute
/// depth difference and its 99th percentile (mm); silhouette differences only on edges, and few.
const MEAN_MM: f64 = 0.1;
const P99_MM: f64 = 1.0;
/// Edge pixels whose coverage differs, at most this share of the covered pixels.
const EDGE_SHARE: f64 = 0.01;

/// One context for the whole test binary (the Vulkan loader dislikes concurrent instances).
fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| match GpuContext::new() {
        Ok(c) => {
            eprintln!("gpu parity: adapter {}", c.describe());
            Some(c)
        }
        Err(e) if std::env::var_os("CI").is_some() => {
            panic!("CI is set, so the GPU path must be tested, but: {e}")
        }
        Err(e) => {
            eprintln!("skipping the GPU parity tests: {e}");
            None
        }
    })
    .as_ref()
}

fn source() -> &'static HeadSource {
    static SOURCE: OnceLock<HeadSource> = OnceLock::new();
    SOURCE.get_or_init(|| HeadSource::load("procedural", 0..1, 1.0).expect("procedural head"))
}

/// Camera-frame geometry of the procedural head at a pose, with body and hair when `scene`.
fn geometry(
    pitch: f64,
    yaw: f64,
    roll: f64,
    c: [f64; 3],
    scene: bool,
) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let src = source();
    let pose = HeadPose::from_euler(EulerDeg::new(pitch, yaw, roll), DVec3::from_array(c));
    let mut head = Vec::new();
    src.vertices(0, &[], &mut head);
    let mut mesh = SceneMesh::default();
    let drawn = scene.then(|| {
        let d = build_scene(
            &SceneParams::default(),
            &head,
            &src.triangles,
            &pose,
            7,
            &mut mesh,
        );
        bend_neck(&d, &mut head);
        d
    });
    let mut cam = Vec::new();
    pose_vertices(&pose, &head, &mut cam);
    let mut tris = src.triangles.clone();
    let mut mats: Vec<Material> = src.materials.clone();
    if drawn.is_some() {
        mesh.append_to(&mut cam, &mut tris, &mut mats);
    }
    (cam, tris)
}

const POSES: [(f64, f64, f64, [f64; 3]); 5] = [
    (0.0, 0.0, 0.0, [0.0, 0.0, 1000.0]),
    (-25.0, 35.0, 12.0, [40.0, -30.0, 900.0]),
    (30.0, -60.0, -20.0, [-60.0, 40.0, 1200.0]),
    (5.0, 75.0, 0.0, [0.0, 0.0, 800.0]),
    (-50.0, -10.0, 40.0, [120.0, 90.0, 700.0]),
];

fn check(name: &str, p: &Parity) {
    eprintln!("{name}: {p}");
    assert!(p.both > 1000, "{name}: too few pixels rendered: {p}");
    assert_eq!(
        p.silhouette_diff_interior(),
        0,
        "{name}: silhouettes differ away from edges: {p}"
    );
    assert!(
        p.silhouette_diff_edge as f64 <= EDGE_SHARE * p.both as f64,
        "{name}: too many edge pixels differ: {p}"
    );
    assert!(p.mean_mm <= MEAN_MM, "{name}: mean |dz| too large: {p}");
    assert!(p.p99_mm <= P99_MM, "{name}: p99 |dz| too large: {p}");
}

fn parity_at(ctx: &GpuContext, k: &Intrinsics, culling: Culling, scene: bool) -> Parity {
    let mut gpu = DepthRenderer::new(ctx, k.width, k.height).expect("renderer");
    let geos: Vec<_> = POSES
        .iter()
        .map(|&(p, y, r, c)| geometry(p, y, r, c, scene))
        .collect();
    let mut gpu_targets: Vec<_> = geos
        .iter()
        .map(|_| RenderTarget::new(k.width, k.height))
        .collect();
    // One batch of all poses (a batch of 2, so the multi-batch path runs too).
    let mut frames: Vec<_> = geos
        .iter()
        .zip(gpu_targets.iter_mut())
        .map(|((v, t), target)| {
            (
                GpuScene {
                    verts: v,
                    triangles: t,
                },
                target,
            )
        })
        .collect();
    gpu.render(k, culling, &mut frames, 2).expect("gpu render");
    let mut total = Parity::default();
    let mut sum_mean = 0.0;
    for (i, ((v, t), g)) in geos.iter().zip(&gpu_targets).enumerate() {
        let mut cpu = RenderTarget::new(k.width, k.height);
        rasterize(v, t, k, culling, &mut cpu);
        let p = compare(&cpu, g).expect("same size");
        check(
            &format!(
                "{}x{} {culling:?} scene={scene} pose {i}",
                k.width, k.height
            ),
            &p,
        );
        total.both += p.both;
        total.silhouette_diff += p.silhouette_diff;
        total.silhouette_diff_edge += p.silhouette_diff_edge;
        total.triangle_diff += p.triangle_diff;
        total.p99_mm = total.p99_mm.max(p.p99_mm);
        total.max_mm = total.max_mm.max(p.max_mm);
        sum_mean += p.mean_mm * p.both as f64;
    }
    total.mean_mm = sum_mean / total.both.max(1) as f64;
    total
}

#[test]
fn wgpu_depth_matches_the_cpu_rasteriser() {
    let Some(ctx) = context() else { return };
    for scale in [0.5, 1.0] {
        let k = Intrinsics::KINECT_V1.scaled(scale);
        for (culling, scene) in [
            (Culling::BackFaces, false),
            (Culling::BackFaces, true),
            (Culling::None, true),
        ] {
            let p = parity_at(ctx, &k, culling, scene);
            eprintln!(
                "ALL {}x{} {culling:?} scene={scene}: {p} (p99 = worst pose)",
                k.width, k.height
            );
        }
    }
}

#[test]
fn empty_and_behind_camera_scenes_render_nothing() {
    let Some(ctx) = context() else { return };
    let k = Intrinsics::KINECT_V1.scaled(0.25);
    let mut gpu = DepthRenderer::new(ctx, k.width, k.height).expect("renderer");
    // A big camera-facing quad with one vertex nearer than the near plane: dropped, as on the CPU.
    let v = [
        Vec3::new(-500.0, -500.0, 5.0),
        Vec3::new(500.0, -500.0, 800.0),
        Vec3::new(500.0, 500.0, 800.0),
    ];
    let tris = [[0u32, 2, 1]];
    let mut a = RenderTarget::new(k.width, k.height);
    let mut b = RenderTarget::new(k.width, k.height);
    let mut frames = [
        (
            GpuScene {
                verts: &v,
                triangles: &tris,
            },
            &mut a,
        ),
        (
            GpuScene {
                verts: &[],
                triangles: &[],
            },
            &mut b,
        ),
    ];
    gpu.render(&k, Culling::None, &mut frames, 8)
        .expect("render");
    assert!(a.bounds().is_none() && b.bounds().is_none());
    // A size mismatch is an error, not a panic.
    let mut small = RenderTarget::new(8, 8);
    let mut bad = [(
        GpuScene {
            verts: &v,
            triangles: &tris,
        },
        &mut small,
    )];
    assert!(gpu.render(&k, Culling::None, &mut bad, 8).is_err());
}

#[test]
fn gen_with_the_wgpu_renderer_writes_the_same_dataset_but_for_edge_pixels() {
    if context().is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let run = |renderer: &str| {
        let out = dir.path().join(renderer);
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_gen"))
            .args([
                "--count",
                "6",
                "--clean",
                "-q",
                "--renderer",
                renderer,
                "--out",
            ])
            .arg(&out)
            .status()
            .expect("run gen");
        assert!(status.success(), "gen --renderer {renderer} failed");
        out
    };
    let (cpu, gpu) = (run("cpu"), run("wgpu"));
    // config.json records the renderer, and a folder resumes only with the one it started with.
    for (out, name) in [(&cpu, "cpu"), (&gpu, "wgpu")] {
        let cfg: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("config.json")).expect("config.json"),
        )
        .expect("config JSON");
        assert_eq!(cfg["renderer"], name, "config.json of --renderer {name}");
    }
    let mixed = std::process::Command::new(env!("CARGO_BIN_EXE_gen"))
        .args([
            "--count",
            "8",
            "--clean",
            "-q",
            "--renderer",
            "cpu",
            "--out",
        ])
        .arg(&gpu)
        .output()
        .expect("run gen");
    assert!(
        !mixed.status.success(),
        "resuming a wgpu folder with the cpu renderer must be refused"
    );
    let labels = std::fs::read_to_string(cpu.join("labels.jsonl")).expect("cpu labels");
    assert_eq!(
        labels,
        std::fs::read_to_string(gpu.join("labels.jsonl")).expect("wgpu labels"),
        "labels differ"
    );
    let (mut both, mut within_1mm, mut one_only) = (0usize, 0usize, 0usize);
    for line in labels.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("label JSON");
        let file = v["file"].as_str().expect("file field");
        let a = headpose_core::DepthImage::read_png(&cpu.join(file)).expect("cpu png");
        let b = headpose_core::DepthImage::read_png(&gpu.join(file)).expect("wgpu png");
        for (x, y) in a.data.iter().zip(&b.data) {
            match (*x > 0, *y > 0) {
                (true, true) => {
                    both += 1;
                    within_1mm += (x.abs_diff(*y) <= 1) as usize;
                }
                (false, false) => {}
                _ => one_only += 1,
            }
        }
    }
    eprintln!(
        "gen --clean, cpu vs wgpu: {both} px in both, {within_1mm} within 1 mm, {one_only} in one only"
    );
    assert!(both > 10_000, "too few pixels: {both}");
    assert!(
        one_only as f64 <= EDGE_SHARE * both as f64,
        "{one_only} of {both} px valid in one only"
    );
    assert!(
        within_1mm as f64 >= 0.999 * both as f64,
        "only {within_1mm} of {both} px within 1 mm"
    );
}
