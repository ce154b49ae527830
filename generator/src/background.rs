//! Dataset looks: what surrounds the person in a frame.
//!
//! - `biwi`: the person only, background 0, as Biwi's frames (its background was removed). The
//!   sensor still senses an implicit wall behind the person (for shadows and edge windows) and
//!   then drops it.
//! - `scene`: a wall at 1.5-3.5 m (tilted), often a seat back behind the person and a few pieces
//!   of furniture, all rendered as real geometry and kept in the frame. Every sensor effect
//!   (projector shadows, noise, quantisation, flying pixels, dropouts) applies to it as to the
//!   person, because the sensor sees it as just more surfaces.
//!
//! Geometry is in the camera frame (mm), built from the frame's seed only. Every triangle winds
//! counter-clockwise seen from outside, as the rasteriser's back-face culling expects.

use glam::{Mat3, Vec3};
use headpose_core::HeadPose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::mesh::Material;
use crate::sample::Range;
use crate::scene::{SceneDrawn, SceneMesh};

/// Which dataset the frames should look like.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Look {
    /// Person only, background 0 (Biwi).
    #[default]
    Biwi,
    /// Person in front of background geometry, all of it kept.
    Scene(BackgroundParams),
}

impl Look {
    /// A look by its `--look` name.
    pub fn named(name: &str) -> Option<Look> {
        match name {
            "biwi" => Some(Look::Biwi),
            "scene" => Some(Look::Scene(BackgroundParams::default())),
            _ => None,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Look::Biwi => "biwi",
            Look::Scene(_) => "scene",
        }
    }
}

/// The background of the `scene` look (mm, degrees, probabilities).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BackgroundParams {
    /// Wall distance along the optical axis; pushed back to at least 450 mm behind the head.
    pub wall_mm: Range,
    /// Wall rotation about the vertical and the horizontal axis.
    pub wall_tilt_deg: Range,
    /// Probability of a seat back behind the person.
    pub seat_back: f32,
    pub seat_width_mm: Range,
    pub seat_height_mm: Range,
    pub seat_thickness_mm: Range,
    /// Gap between the back of the torso and the seat back.
    pub seat_gap_mm: Range,
    /// Top of the seat back below the head centre.
    pub seat_top_mm: Range,
    /// Up to this many boxes (cabinets, shelves, door frames) between 1.5 m and the wall.
    pub objects: u32,
    pub object_size_mm: Range,
}

impl Default for BackgroundParams {
    fn default() -> Self {
        BackgroundParams {
            wall_mm: Range::new(1500.0, 3500.0),
            wall_tilt_deg: Range::new(-15.0, 15.0),
            seat_back: 0.5,
            seat_width_mm: Range::new(420.0, 520.0),
            seat_height_mm: Range::new(500.0, 700.0),
            seat_thickness_mm: Range::new(50.0, 90.0),
            seat_gap_mm: Range::new(0.0, 80.0),
            seat_top_mm: Range::new(60.0, 220.0),
            objects: 2,
            object_size_mm: Range::new(200.0, 900.0),
        }
    }
}

/// The background as drawn, for the label.
#[derive(Debug, Clone, Serialize)]
pub struct BackgroundDrawn {
    pub wall_mm: f64,
    pub wall_yaw_deg: f64,
    pub wall_pitch_deg: f64,
    /// Seat back: centre (camera frame, mm), width and height.
    pub seat_back: Option<([f64; 3], f64, f64)>,
    pub objects: usize,
    pub triangles: usize,
}

fn rot(yaw_deg: f32, pitch_deg: f32) -> Mat3 {
    Mat3::from_rotation_y(yaw_deg.to_radians()) * Mat3::from_rotation_x(pitch_deg.to_radians())
}

/// Append a triangle, wound so its normal `(b - a) x (c - a)` points along `out_dir`.
fn tri_facing(m: &mut SceneMesh, t: [u32; 3], out_dir: Vec3, mat: Material) {
    let [a, b, c] = t.map(|i| m.positions[i as usize]);
    let t = if (b - a).cross(c - a).dot(out_dir) >= 0.0 {
        t
    } else {
        [t[0], t[2], t[1]]
    };
    m.triangles.push(t);
    m.materials.push(mat);
}

fn push(m: &mut SceneMesh, p: Vec3) -> u32 {
    m.positions.push(p);
    (m.positions.len() - 1) as u32
}

/// A box with centre `c`, half extents `h` along the columns of `r`.
fn add_box(m: &mut SceneMesh, c: Vec3, h: Vec3, r: Mat3, mat: Material) {
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0f32, 1.0] {
            let corner = |su: f32, sv: f32| {
                let mut l = Vec3::ZERO;
                l[axis] = sign * h[axis];
                l[u] = su * h[u];
                l[v] = sv * h[v];
                c + r * l
            };
            let q = [
                push(m, corner(-1.0, -1.0)),
                push(m, corner(1.0, -1.0)),
                push(m, corner(1.0, 1.0)),
                push(m, corner(-1.0, 1.0)),
            ];
            let mut n = Vec3::ZERO;
            n[axis] = sign;
            let out_dir = r * n;
            tri_facing(m, [q[0], q[1], q[2]], out_dir, mat);
            tri_facing(m, [q[0], q[2], q[3]], out_dir, mat);
        }
    }
}

/// Build the background of one frame around a person posed at `pose` (with `scene`, the body
/// and hair as drawn, if any) into `out` (cleared first; camera frame). The intrinsics' field of
/// view bounds where furniture goes: `half_fov` is (tan of the horizontal, of the vertical) half
/// angle.
pub fn build_background(
    p: &BackgroundParams,
    pose: &HeadPose,
    scene: Option<&SceneDrawn>,
    half_fov: (f32, f32),
    seed: u64,
    out: &mut SceneMesh,
) -> BackgroundDrawn {
    out.clear();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let head = pose.center.as_vec3();
    let r = |rng: &mut ChaCha8Rng, range: &Range| range.sample(rng) as f32;

    // The wall: a large quad facing the camera, at least 450 mm behind the head centre.
    let wall = r(&mut rng, &p.wall_mm).max(head.z + 450.0);
    let yaw = r(&mut rng, &p.wall_tilt_deg);
    let pitch = r(&mut rng, &p.wall_tilt_deg);
    let rw = rot(yaw, pitch);
    let centre = Vec3::new(0.0, 0.0, wall);
    let s = 3.0 * wall;
    let (ux, uy) = (rw * Vec3::X * s, rw * Vec3::Y * s);
    let q = [
        push(out, centre - ux - uy),
        push(out, centre + ux - uy),
        push(out, centre + ux + uy),
        push(out, centre - ux + uy),
    ];
    let facing = rw * Vec3::NEG_Z;
    tri_facing(out, [q[0], q[1], q[2]], facing, Material::Other);
    tri_facing(out, [q[0], q[2], q[3]], facing, Material::Other);
    // Depth of the wall along the ray through camera-frame point `x`'s pixel.
    let wall_depth_at = |x: Vec3| {
        let dir = x / x.z;
        let t = facing.dot(centre) / facing.dot(dir);
        if t > 0.0 { t } else { f32::INFINITY }
    };

    // A seat back behind the torso (or behind the head when there is no body).
    let seat_back = (rng.random::<f32>() < p.seat_back).then(|| {
        let w = r(&mut rng, &p.seat_width_mm);
        let h = r(&mut rng, &p.seat_height_mm);
        let th = r(&mut rng, &p.seat_thickness_mm);
        let gap = r(&mut rng, &p.seat_gap_mm);
        let top = head.y + r(&mut rng, &p.seat_top_mm);
        let seat_yaw = rng.random_range(-15.0f32..=15.0);
        let back = scene
            .and_then(|s| s.body.as_ref())
            .map_or(head.z + 130.0, |b| {
                b.torso_top_mm[2] as f32 + b.torso_depth_mm as f32
            });
        let c = Vec3::new(
            head.x + rng.random_range(-30.0f32..=30.0),
            top + 0.5 * h,
            back + gap + 0.5 * th,
        );
        let behind_wall = c.z + 0.5 * th + 0.5 * w >= wall_depth_at(c);
        (!behind_wall).then(|| {
            add_box(
                out,
                c,
                Vec3::new(0.5 * w, 0.5 * h, 0.5 * th),
                rot(seat_yaw, 0.0),
                Material::Cloth,
            );
            (c.as_dvec3().to_array(), w as f64, h as f64)
        })
    });
    let seat_back = seat_back.flatten();

    // Furniture between 1.5 m and the wall, anywhere in view.
    let mut objects = 0;
    let count = rng.random_range(0..=p.objects);
    for _ in 0..count {
        let size = Vec3::new(
            r(&mut rng, &p.object_size_mm),
            r(&mut rng, &p.object_size_mm) * 1.5,
            r(&mut rng, &p.object_size_mm) * 0.6,
        );
        let (u, v) = (
            rng.random_range(-1.0f32..=1.0),
            rng.random_range(-1.0f32..=1.0),
        );
        let dir = Vec3::new(u * half_fov.0, v * half_fov.1, 1.0);
        let far = wall_depth_at(dir) - 0.5 * size.z - 0.5 * size.x - 50.0;
        let near = 1500.0 + 0.5 * size.z;
        if !far.is_finite() || far <= near {
            continue;
        }
        let z = rng.random_range(near..=far);
        let obj_yaw = rng.random_range(-30.0f32..=30.0);
        add_box(out, dir * z, 0.5 * size, rot(obj_yaw, 0.0), Material::Other);
        objects += 1;
    }
    BackgroundDrawn {
        wall_mm: wall as f64,
        wall_yaw_deg: yaw as f64,
        wall_pitch_deg: pitch as f64,
        seat_back,
        objects,
        triangles: out.triangles.len(),
    }
}
