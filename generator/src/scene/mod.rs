//! Geometry around a posed head: a body (neck, shoulders, upper torso), hair volumes, and optional
//! accessories (glasses, a hand or a phone in front of the face), in the camera frame (mm).
//!
//! Real Biwi frames show the person only: head, neck, shoulders and torso (kinect.md 1.5). Heads
//! from the ICT FaceKit and the default head end in a neck stub about 200-230 mm below the eye
//! line; this module adds the rest of the person and covers the stub's end.
//!
//! **Kinematics** (head frame and pose conventions of `headpose_core::pose`). The head pose is
//! given (it is the label); the body is placed from it:
//! - the torso rotation `R_t` has the project's Euler convention with
//!   `yaw_t = yaw_follow * yaw_head + lean`, `pitch_t = pitch_follow * pitch_head + lean` and a small
//!   roll, so the torso stays roughly upright while the head turns;
//! - the neck rotation is `R_n = slerp(R_t, R_h, neck_follow)`: the neck takes part of the head's
//!   rotation relative to the torso;
//! - the neck pivots at `U`, a point of the head frame on the neck stub's axis 60 mm below the eye
//!   line (behind the jaw); the neck axis runs from `U` along `R_n` down to the base of the neck
//!   `L = U + R_n (0, neck_base_drop - 60, neck_slant)`, and the apex of the shoulder line (the top of
//!   the torso) sits at `L + R_t (0, 0, torso_back)`.
//!
//! [`bend_neck`] deforms the head mesh's own neck stub (vertices below the jaw line) so it follows
//! the neck rotation instead of the head's: without it the stub turns rigidly with the head and, at
//! large pitch relative to the torso, pokes out of the neck tube.
//!
//! Every triangle winds counter-clockwise seen from outside (outward normal `(b - a) x (c - a)`),
//! as the rasteriser's back-face culling expects. All randomness comes from the `seed` argument.
//!
//! The parts live in `body`, `hair` and `accessories`, built from the shapes of `primitives`.
//! This module decides which parts a frame gets and gives each its own random stream from the
//! frame's seed, so switching one part off leaves the others' draws as they were. The background
//! of the `scene` look is built apart, in [`crate::background`], from what was drawn here.

use glam::Vec3;
use headpose_core::HeadPose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::mesh::Material;
use crate::sample::{Range, stage_seed};

mod accessories;
mod body;
mod hair;
mod primitives;
#[cfg(test)]
mod test_support;

pub use accessories::AccessoryDrawn;
pub use body::{BodyDrawn, NeckBend};
pub use hair::{HairDrawn, HairStyle, HairStyles};

use accessories::build_accessory;
use body::{Kinematics, build_body};
use hair::{build_hair, pick_style};

/// Extra geometry around a posed head, in the CAMERA frame (mm).
#[derive(Debug, Clone, Default)]
pub struct SceneMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    pub materials: Vec<Material>,
}

impl SceneMesh {
    pub fn clear(&mut self) {
        self.positions.clear();
        self.triangles.clear();
        self.materials.clear();
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Append this scene after a head already in `verts`/`tris`/`mats` (camera frame): vertex
    /// indices are offset by the head's vertex count, so triangle ids `>= tris.len()` (before the
    /// call) belong to the scene.
    pub fn append_to(
        &self,
        verts: &mut Vec<Vec3>,
        tris: &mut Vec<[u32; 3]>,
        mats: &mut Vec<Material>,
    ) {
        let off = verts.len() as u32;
        verts.extend_from_slice(&self.positions);
        tris.extend(self.triangles.iter().map(|t| t.map(|i| i + off)));
        mats.extend_from_slice(&self.materials);
    }

    fn push(&mut self, p: Vec3) -> u32 {
        self.positions.push(p);
        (self.positions.len() - 1) as u32
    }

    fn tri(&mut self, t: [u32; 3], m: Material) {
        self.triangles.push(t);
        self.materials.push(m);
    }

    /// Quads between consecutive rows of a `rows` x `cols` vertex grid starting at `base`.
    /// Outward (unflipped) when rows advance along an axis `d` and columns along `t` with `d x t`
    /// pointing out (rings `(a cos f, y, b sin f)` with `f` increasing and rows going +y).
    fn grid(&mut self, base: u32, rows: usize, cols: usize, wrap: bool, flip: bool, m: Material) {
        let at = |r: usize, c: usize| base + (r * cols + c % cols) as u32;
        let span = if wrap { cols } else { cols - 1 };
        for r in 0..rows - 1 {
            for c in 0..span {
                let (a, b, c1, d) = (at(r, c), at(r + 1, c), at(r, c + 1), at(r + 1, c + 1));
                if flip {
                    self.tri([a, c1, b], m);
                    self.tri([c1, d, b], m);
                } else {
                    self.tri([a, b, c1], m);
                    self.tri([c1, b, d], m);
                }
            }
        }
    }

    /// Close a ring of `n` vertices at `ring` with a pole: `before` when the pole comes before the
    /// ring along the row axis (a top cap for rows going +y).
    fn fan(&mut self, pole: u32, ring: u32, n: usize, before: bool, flip: bool, m: Material) {
        for c in 0..n {
            let (p, q) = (ring + c as u32, ring + ((c + 1) % n) as u32);
            let t = if before { [pole, p, q] } else { [p, pole, q] };
            self.tri(if flip { [t[0], t[2], t[1]] } else { t }, m);
        }
    }

    /// Transform the vertices from `from` on.
    fn transform_from(&mut self, from: usize, f: impl Fn(Vec3) -> Vec3) {
        for p in &mut self.positions[from..] {
            *p = f(*p);
        }
    }
}

/// What the scene adds and how it varies per frame (mm, degrees, fractions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SceneParams {
    pub body: bool,
    pub hair: bool,
    /// Probability per frame of one accessory or occluder.
    pub accessories: f32,
    /// Share of accessory frames with glasses; the rest get a hand (2/3) or a phone (1/3).
    pub glasses_share: f32,
    /// Full shoulder width across the shoulder tips, arms included (bideltoid breadth: about
    /// 400 mm for small women to 520 mm for large men, commonly quoted anthropometry).
    pub shoulder_width: Range,
    /// How far each upper arm stands out beyond the shoulder tips 300 mm below them (mm): arms
    /// hang from the shoulder joints and, with the hands in the lap or on a table, the elbows sit
    /// out from the trunk, so a seated person widens downwards from the shoulders (the Biwi
    /// fixtures: about 430 mm across just below the shoulder tips, 570 mm at the image bottom).
    pub arm_spread: Range,
    /// Front-to-back depth of the chest.
    pub torso_depth: Range,
    /// From the apex of the shoulder line down to the bottom of the torso (leaves the image).
    pub torso_height: Range,
    pub neck_radius: Range,
    /// Base of the neck (apex of the shoulder line) below the eye line, along the neck.
    pub neck_base_drop: Range,
    /// How far the base of the neck sits behind its top (forward head posture).
    pub neck_slant: Range,
    /// How far the chest's front sits behind the front of the neck at its base (the torso's
    /// axis follows from it and the torso depth).
    pub chest_back: Range,
    /// Share of the head's rotation (relative to the torso) the neck takes.
    pub neck_follow: Range,
    /// Share of the head's yaw and pitch the torso takes.
    pub torso_yaw_follow: Range,
    pub torso_pitch_follow: Range,
    /// Random torso lean added to yaw and pitch, degrees.
    pub torso_lean_deg: Range,
    pub torso_roll_deg: Range,
    pub hair_styles: HairStyles,
    /// Random per-vertex offset of the hair surface (mm, peak).
    pub hair_ragged: Range,
}

impl SceneParams {
    /// Whether there is anything to build.
    pub fn enabled(&self) -> bool {
        self.body || self.hair || self.accessories > 0.0
    }
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            body: true,
            hair: true,
            accessories: 0.0,
            glasses_share: 0.5,
            shoulder_width: Range::new(400.0, 520.0),
            arm_spread: Range::new(30.0, 120.0),
            torso_depth: Range::new(200.0, 260.0),
            torso_height: Range::new(430.0, 480.0),
            neck_radius: Range::new(50.0, 65.0),
            neck_base_drop: Range::new(125.0, 150.0),
            neck_slant: Range::new(20.0, 35.0),
            chest_back: Range::new(0.0, 20.0),
            neck_follow: Range::new(0.3, 0.5),
            torso_yaw_follow: Range::new(0.15, 0.35),
            torso_pitch_follow: Range::new(0.0, 0.3),
            torso_lean_deg: Range::new(-8.0, 8.0),
            torso_roll_deg: Range::new(-4.0, 4.0),
            hair_styles: HairStyles::default(),
            hair_ragged: Range::new(0.5, 1.5),
        }
    }
}

/// What was drawn, for the label.
#[derive(Debug, Clone, Serialize)]
pub struct SceneDrawn {
    pub triangles: usize,
    pub body: Option<BodyDrawn>,
    pub hair: Option<HairDrawn>,
    pub accessory: Option<AccessoryDrawn>,
    /// Deformation of the head's own neck stub, for [`bend_neck`] (not part of the label).
    #[serde(skip)]
    pub neck_bend: Option<NeckBend>,
}

// ------------------------------------------------------------------------------------------------
// Head-mesh measurements

/// Where the head mesh's neck stub is: its axis point (x, z) at 150 mm below the eye line.
fn neck_axis(head: &[Vec3]) -> Vec3 {
    let (mut x0, mut x1, mut z0, mut z1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for p in head.iter().filter(|p| (p.y - 150.0).abs() < 10.0) {
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        z0 = z0.min(p.z);
        z1 = z1.max(p.z);
    }
    if x0 > x1 || z1 - z0 > 200.0 || z1 - z0 < 40.0 {
        return Vec3::new(0.0, 140.0, 80.0); // no usable stub: an average neck
    }
    Vec3::new(0.5 * (x0 + x1), 140.0, (0.5 * (z0 + z1)).clamp(40.0, 130.0))
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn range_f32<R: Rng>(r: &Range, rng: &mut R) -> f32 {
    r.sample(rng) as f32
}

// ------------------------------------------------------------------------------------------------
// Entry points

/// Build the scene of one frame around a head (`head_verts` in the head frame, this person's mesh
/// before [`bend_neck`]) posed at `pose`, into `out` (cleared first; camera frame).
pub fn build_scene(
    params: &SceneParams,
    head_verts: &[Vec3],
    head_tris: &[[u32; 3]],
    pose: &HeadPose,
    seed: u64,
    out: &mut SceneMesh,
) -> SceneDrawn {
    out.clear();
    let axis = neck_axis(head_verts);
    let mut kin = Kinematics::draw(params, axis, pose, stage_seed(seed, 0xB0D1));
    let bend = kin.bend(pose, head_verts);
    if params.body {
        kin.cover_stub(pose, &bend, head_verts);
    }
    let r = pose.rotation.as_mat3();
    let c = pose.center.as_vec3();
    let mut drawn = SceneDrawn {
        triangles: 0,
        body: None,
        hair: None,
        accessory: None,
        neck_bend: params.body.then_some(bend),
    };
    if params.body {
        let t0 = out.triangle_count();
        build_body(&kin, out);
        drawn.body = Some(kin.drawn(out.triangle_count() - t0));
    }
    if params.hair {
        let v0 = out.positions.len();
        let t0 = out.triangle_count();
        let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 0x4A12));
        let style = pick_style(&params.hair_styles, &mut rng);
        let (thickness, length) =
            build_hair(style, params, head_verts, head_tris, axis, &mut rng, out);
        // Hair is built in the head frame; long hair hangs over the neck, so it bends with it.
        let bend = params.body.then_some(bend);
        out.transform_from(v0, |p| {
            let p = bend.map_or(p, |b| b.apply(p));
            r * p + c
        });
        if style != HairStyle::None {
            drawn.hair = Some(HairDrawn {
                style,
                thickness_mm: thickness as f64,
                length_mm: length as f64,
                triangles: out.triangle_count() - t0,
            });
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 0xACCE));
    if params.accessories > 0.0 && rng.random::<f32>() < params.accessories {
        drawn.accessory = Some(build_accessory(params, head_verts, pose, &mut rng, out));
    }
    drawn.triangles = out.triangle_count();
    drawn
}

/// Bend the head mesh's neck stub (head-frame vertices, in place) so that it follows the neck of
/// the body drawn with it: call it after [`build_scene`] and before posing the head. The face,
/// skull and ears are untouched (weight 0 above the jaw line); nothing changes without a body.
pub fn bend_neck(drawn: &SceneDrawn, head_verts: &mut [Vec3]) {
    if let Some(b) = &drawn.neck_bend {
        for p in head_verts {
            *p = b.apply(*p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::{bent_scene, face_pixels, head, only, pose, posed, render};
    use super::*;
    use crate::raster::NO_TRIANGLE;
    use headpose_core::Intrinsics;

    #[test]
    fn body_and_hair_never_cover_the_face() {
        assert_eq!(face_stays_clear(&head()), 75);
    }

    #[test]
    fn ict_head_works_too() {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/meshes/ict-facekit");
        let Ok(m) = crate::ict::IctModel::load(&dir) else {
            eprintln!("skipped: no ICT FaceKit at {}", dir.display());
            return;
        };
        assert_eq!(face_stays_clear(&m.neutral), 75);
        let p = pose(0.0, 0.0, 0.0, 1000.0);
        let mut s = SceneMesh::default();
        for seed in 0..8 {
            let d = build_scene(
                &SceneParams::default(),
                &m.neutral.positions,
                &m.neutral.triangles,
                &p,
                seed,
                &mut s,
            );
            let hair = d.hair.as_ref().map(|h| (h.style, h.triangles));
            println!("ict: {} scene triangles, hair {hair:?}", d.triangles);
            assert!(d.triangles < 12_000);
        }
    }

    fn face_stays_clear(h: &crate::mesh::Mesh) -> usize {
        let mut checked = 0;
        for pitch in [-60.0, -30.0, 0.0, 30.0, 60.0] {
            for yaw in [-75.0, -40.0, 0.0, 40.0, 75.0] {
                let p = pose(pitch, yaw, 0.0, 1000.0);
                let cam = posed(&p, &h.positions);
                let alone = render(&cam, &h.triangles, None);
                for seed in 0..3u64 {
                    let mut params = only(true, true);
                    params.hair_styles = HairStyles {
                        none: 0.0,
                        short: 0.0,
                        volume: 1.0,
                        long: (seed % 2) as f32 * 10.0,
                        bun: 0.0,
                    };
                    let (s, _, bent) = bent_scene(&params, h, &p, seed);
                    let cam_b = posed(&p, &bent);
                    let t = render(&cam_b, &h.triangles, Some(&s));
                    // The head centre's pixel is never the body's (hair may hang over it when the
                    // head looks down).
                    let k = Intrinsics::KINECT_V1;
                    let uv = k.project(p.center).unwrap();
                    let i = uv.y.round() as usize * 640 + uv.x.round() as usize;
                    let id = t.tri[i] as usize;
                    let nh = h.triangles.len();
                    assert!(
                        id < nh || s.materials[id - nh] == Material::Hair,
                        "centre covered at {pitch},{yaw}"
                    );
                    // No face pixel below the brows is covered by body or hair.
                    let face = face_pixels(&alone, &h.positions, &h.triangles, -30.0);
                    let covered = face
                        .iter()
                        .filter(|&&i| {
                            t.tri[i] == NO_TRIANGLE || t.tri[i] as usize >= h.triangles.len()
                        })
                        .count();
                    assert!(
                        covered as f64 <= 0.01 * face.len() as f64 + 3.0,
                        "pitch {pitch} yaw {yaw} seed {seed}: {covered} of {} face pixels covered",
                        face.len()
                    );
                    checked += 1;
                }
            }
        }
        checked
    }

    #[test]
    fn deterministic_per_seed_and_varied_across_seeds() {
        let h = head();
        let p = pose(10.0, 20.0, 5.0, 950.0);
        let params = SceneParams {
            accessories: 0.5,
            ..SceneParams::default()
        };
        let (mut a, mut b, mut c) = (
            SceneMesh::default(),
            SceneMesh::default(),
            SceneMesh::default(),
        );
        let da = build_scene(&params, &h.positions, &h.triangles, &p, 42, &mut a);
        build_scene(&params, &h.positions, &h.triangles, &p, 42, &mut b);
        build_scene(&params, &h.positions, &h.triangles, &p, 43, &mut c);
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.triangles, b.triangles);
        assert_ne!(a.positions, c.positions);
        let json = serde_json::to_value(&da).unwrap();
        assert!(
            json.get("body").is_some() && json.get("neck_bend").is_none(),
            "{json}"
        );
        // Every index is in range.
        let n = a.positions.len() as u32;
        assert!(a.triangles.iter().flatten().all(|&i| i < n));
        assert_eq!(a.materials.len(), a.triangles.len());
        // Params round-trip through serde, and missing fields take defaults.
        let back: SceneParams =
            serde_json::from_str(&serde_json::to_string(&params).unwrap()).unwrap();
        assert_eq!(back, params);
        let partial: SceneParams = serde_json::from_str(r#"{"hair": false}"#).unwrap();
        assert!(partial.body && !partial.hair);
    }
}
