//! What the scene's tests share: the procedural head, poses, parameter sets with parts switched
//! off, and renders of a head with its scene.

use glam::{DVec3, Vec3};
use headpose_core::{EulerDeg, HeadPose, Intrinsics};

use super::{SceneDrawn, SceneMesh, SceneParams, bend_neck, build_scene};
use crate::default_head;
use crate::mesh::Material;
use crate::raster::{Culling, NO_TRIANGLE, RenderTarget, rasterize};

pub(super) fn head() -> crate::mesh::Mesh {
    default_head::build(0)
}

pub(super) fn pose(pitch: f64, yaw: f64, roll: f64, z: f64) -> HeadPose {
    HeadPose::from_euler(EulerDeg::new(pitch, yaw, roll), DVec3::new(0.0, 0.0, z))
}

pub(super) fn only(body: bool, hair: bool) -> SceneParams {
    SceneParams {
        body,
        hair,
        ..SceneParams::default()
    }
}

pub(super) fn centroid(v: &[Vec3], t: &[u32; 3]) -> Vec3 {
    (v[t[0] as usize] + v[t[1] as usize] + v[t[2] as usize]) / 3.0
}

/// Head (posed) and scene together, rendered at Kinect v1 intrinsics.
pub(super) fn render(
    head_cam: &[Vec3],
    head_tris: &[[u32; 3]],
    scene: Option<&SceneMesh>,
) -> RenderTarget {
    let k = Intrinsics::KINECT_V1;
    let mut v = head_cam.to_vec();
    let mut t = head_tris.to_vec();
    let mut m = vec![Material::Skin; t.len()];
    if let Some(s) = scene {
        s.append_to(&mut v, &mut t, &mut m);
    }
    let mut target = RenderTarget::new(k.width, k.height);
    rasterize(&v, &t, &k, Culling::BackFaces, &mut target);
    target
}

pub(super) fn posed(p: &HeadPose, verts: &[Vec3]) -> Vec<Vec3> {
    let mut out = Vec::new();
    crate::frame::pose_vertices(p, verts, &mut out);
    out
}

/// The scene of `h` at `p` and the head's vertices bent with its neck (head frame).
pub(super) fn bent_scene(
    params: &SceneParams,
    h: &crate::mesh::Mesh,
    p: &HeadPose,
    seed: u64,
) -> (SceneMesh, SceneDrawn, Vec<Vec3>) {
    let mut s = SceneMesh::default();
    let d = build_scene(params, &h.positions, &h.triangles, p, seed, &mut s);
    let mut bent = h.positions.clone();
    bend_neck(&d, &mut bent);
    (s, d, bent)
}

/// Pixels showing the face (head triangles in front of the ears, between hairline and mouth).
pub(super) fn face_pixels(
    t: &RenderTarget,
    head_v: &[Vec3],
    head_t: &[[u32; 3]],
    y_top: f32,
) -> Vec<usize> {
    (0..t.tri.len())
        .filter(|&i| {
            let id = t.tri[i];
            if id == NO_TRIANGLE || id as usize >= head_t.len() {
                return false;
            }
            let g = centroid(head_v, &head_t[id as usize]);
            g.z < 0.0 && g.y > y_top && g.y < 90.0
        })
        .collect()
}
