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

use glam::{DMat3, DQuat, Mat3, Quat, Vec3};
use headpose_core::{Convention, EulerDeg, HeadPose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::mesh::Material;
use crate::sample::{Range, stage_seed};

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

/// Hair style weights (relative; all zero means no hair).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HairStyles {
    pub none: f32,
    pub short: f32,
    pub volume: f32,
    pub long: f32,
    pub bun: f32,
}

impl Default for HairStyles {
    fn default() -> Self {
        HairStyles {
            none: 0.15,
            short: 0.45,
            volume: 0.08,
            long: 0.20,
            bun: 0.12,
        }
    }
}

/// Hair styles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HairStyle {
    None,
    /// A thin shell over the scalp, down to the nape.
    Short,
    /// A thick shell (curly or voluminous hair).
    Volume,
    /// A shell down over the tops of the ears plus a sheet hanging down the back of the head.
    Long,
    /// A thin shell plus a bun at the back of the crown.
    Bun,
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

/// The body as drawn.
#[derive(Debug, Clone, Serialize)]
pub struct BodyDrawn {
    pub shoulder_width_mm: f64,
    pub arm_spread_mm: f64,
    pub torso_depth_mm: f64,
    pub torso_height_mm: f64,
    pub neck_radius_mm: f64,
    pub neck_follow: f64,
    /// Torso rotation in the project's convention (camera frame).
    pub torso_euler: EulerDeg,
    /// Apex of the shoulder line, camera frame.
    pub torso_top_mm: [f64; 3],
    pub triangles: usize,
}

/// The hair as drawn.
#[derive(Debug, Clone, Serialize)]
pub struct HairDrawn {
    pub style: HairStyle,
    pub thickness_mm: f64,
    /// Length of the sheet down the back (long hair), 0 otherwise.
    pub length_mm: f64,
    pub triangles: usize,
}

/// The accessory or occluder as drawn.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum AccessoryDrawn {
    Glasses {
        lens_width_mm: f64,
        lens_gap_mm: f64,
        triangles: usize,
    },
    Hand {
        target: &'static str,
        gap_mm: f64,
        triangles: usize,
    },
    Phone {
        target: &'static str,
        gap_mm: f64,
        triangles: usize,
    },
}

/// How [`bend_neck`] deforms the head's neck stub (head frame).
#[derive(Debug, Clone, Copy)]
pub struct NeckBend {
    /// Pivot of the neck, head frame.
    pub pivot: Vec3,
    /// Rotation of the neck relative to the head, head frame.
    pub rotation: Quat,
    /// Jaw line: weight 0 above `y = jaw_y0 + jaw_slope (z - chin_z)`, 1 from 60 mm below it.
    jaw_y0: f32,
    jaw_slope: f32,
    chin_z: f32,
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

impl NeckBend {
    /// Skinning weight of a head-frame point: 0 on the face and skull, 1 on the lower neck stub.
    pub fn weight(&self, p: Vec3) -> f32 {
        let jaw = self.jaw_y0 + self.jaw_slope * (p.z - self.chin_z);
        smoothstep(10.0, 70.0, p.y - jaw)
    }

    /// The bent position of a head-frame point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        // Most of the head lies above the ramp, where the weight is exactly 0: test that before
        // the division and the cubic of `weight` (`x <= 10` makes `x - 10 <= 0`, clamped to 0).
        let jaw = self.jaw_y0 + self.jaw_slope * (p.z - self.chin_z);
        if p.y - jaw <= 10.0 {
            return p;
        }
        let w = self.weight(p);
        if w <= 0.0 {
            return p;
        }
        let q = Quat::IDENTITY.slerp(self.rotation, w);
        self.pivot + q * (p - self.pivot)
    }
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

// ------------------------------------------------------------------------------------------------
// Body

#[derive(Debug, Clone)]
struct Kinematics {
    half_width: f32,
    arm_spread: f32,
    depth: f32,
    height: f32,
    neck_r: f32,
    neck_follow: f64,
    torso_euler: EulerDeg,
    /// Neck rotation and torso rotation, camera frame.
    r_neck: DMat3,
    r_torso: DMat3,
    /// Neck pivot (head frame and camera frame).
    pivot_head: Vec3,
    pivot: Vec3,
    /// Neck axis vector from the pivot to the base of the neck, in the neck's frame.
    neck_vec: Vec3,
    /// Apex of the shoulder line, camera frame.
    apex: Vec3,
}

impl Kinematics {
    fn draw(p: &SceneParams, axis: Vec3, pose: &HeadPose, seed: u64) -> Kinematics {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let half_width = 0.5 * range_f32(&p.shoulder_width, &mut rng);
        let depth = range_f32(&p.torso_depth, &mut rng);
        let height = range_f32(&p.torso_height, &mut rng);
        let neck_r = range_f32(&p.neck_radius, &mut rng);
        let drop = range_f32(&p.neck_base_drop, &mut rng);
        let slant = range_f32(&p.neck_slant, &mut rng);
        let chest_back = range_f32(&p.chest_back, &mut rng);
        let neck_follow = p.neck_follow.sample(&mut rng).clamp(0.0, 1.0);
        let yaw_f = p.torso_yaw_follow.sample(&mut rng);
        let pitch_f = p.torso_pitch_follow.sample(&mut rng);
        let lean_yaw = p.torso_lean_deg.sample(&mut rng);
        let lean_pitch = p.torso_lean_deg.sample(&mut rng);
        let roll = p.torso_roll_deg.sample(&mut rng);
        // Drawn last, so the draws before it are those of bodies without it.
        let arm_spread = range_f32(&p.arm_spread, &mut rng).max(0.0);
        let e = pose.euler();
        let torso_euler = EulerDeg::new(
            pitch_f * e.pitch + lean_pitch,
            yaw_f * e.yaw + lean_yaw,
            roll,
        );
        let r_torso = Convention::PROJECT.to_matrix(torso_euler);
        let q_h = DQuat::from_mat3(&pose.rotation).normalize();
        let q_t = DQuat::from_mat3(&r_torso).normalize();
        let r_neck = DMat3::from_quat(q_t.slerp(q_h, neck_follow));
        let pivot_head = Vec3::new(axis.x, 60.0, axis.z);
        let pivot = (pose.rotation * pivot_head.as_dvec3() + pose.center).as_vec3();
        let neck_vec = Vec3::new(0.0, drop - 60.0, slant);
        let base = pivot + r_neck.as_mat3() * neck_vec;
        // The torso's axis behind the neck's so that the chest front is `chest_back` behind the
        // neck's front at its base (tube radius 1.08 r in z, flared by 10 % there).
        let back = CHEST_FRONT * depth - 1.19 * neck_r + chest_back;
        let apex = base + r_torso.as_mat3() * Vec3::new(0.0, 0.0, back);
        Kinematics {
            half_width,
            arm_spread,
            depth,
            height,
            neck_r,
            neck_follow,
            torso_euler,
            r_neck,
            r_torso,
            pivot_head,
            pivot,
            neck_vec,
            apex,
        }
    }

    fn bend(&self, pose: &HeadPose, head: &[Vec3]) -> NeckBend {
        // Chin: the lowest vertex in front of the eyes' plane near the midline.
        let chin = head
            .iter()
            .filter(|p| p.z < -5.0 && p.x.abs() < 25.0 && p.y > 60.0 && p.y < 170.0)
            .max_by(|a, b| a.y.total_cmp(&b.y))
            .copied()
            .unwrap_or(Vec3::new(0.0, 125.0, -20.0));
        // The jaw line rises from below the chin to 85 mm below the eye line behind the stub.
        let back_z = self.pivot_head.z + 40.0;
        let jaw_slope = (85.0 - chin.y) / (back_z - chin.z).max(40.0);
        let rel = pose.rotation.transpose() * self.r_neck;
        NeckBend {
            pivot: self.pivot_head,
            rotation: DQuat::from_mat3(&rel).normalize().as_quat(),
            jaw_y0: chin.y,
            jaw_slope,
            chin_z: chin.z,
        }
    }

    /// Move the torso forward (along its own z) until the open lower rim of the head mesh's neck
    /// stub, bent with the neck, lies inside the chest (the stub then enters the torso without a
    /// step). The ICT stub flares into the top of the shoulders, wider and further forward than
    /// the neck tube the chest is placed from; with the chin up it came out in front of the
    /// chest, a bib whose lower edge stood 30-70 mm proud of the torso (a step no real neck has,
    /// and a line of holes in the sensed frame).
    fn cover_stub(&mut self, pose: &HeadPose, bend: &NeckBend, head: &[Vec3]) {
        const MARGIN_MM: f32 = 4.0;
        const RIM_MM: f32 = 15.0;
        let (r, c) = (pose.rotation.as_mat3(), pose.center.as_vec3());
        let rt_inv = self.r_torso.as_mat3().transpose();
        // The stub's open lower rim: where the stub meets the torso, a step if it is outside.
        let bottom = head.iter().fold(f32::MIN, |m, p| m.max(p.y));
        let rim_y = (bottom - RIM_MM).max(self.pivot_head.y + self.neck_vec.y);
        let (a, b_front) = (self.half_width, CHEST_FRONT * self.depth);
        let mut excess = 0f32;
        for &p in head.iter().filter(|p| p.y > rim_y) {
            let q = rt_inv * (r * bend.apply(p) + c - self.apex);
            if q.y <= 0.0 || q.y >= self.height || q.x.abs() >= 0.9 * a {
                continue;
            }
            // The chest's front at this height and x: the dome's front scale (`build_body`),
            // then the superellipse of the cross-section.
            let t = (q.y / TORSO_DOME).min(1.0).sqrt();
            let (ax, bz) = (a * t, b_front * chest_front_scale(t));
            if q.x.abs() >= ax {
                continue;
            }
            let front = -bz * (1.0 - (q.x.abs() / ax).powf(TORSO_N)).powf(1.0 / TORSO_N);
            excess = excess.max(front + MARGIN_MM - q.z);
        }
        if excess > 0.0 {
            self.apex -= self.r_torso.as_mat3() * Vec3::new(0.0, 0.0, excess);
        }
    }

    fn drawn(&self, triangles: usize) -> BodyDrawn {
        BodyDrawn {
            shoulder_width_mm: 2.0 * self.half_width as f64,
            arm_spread_mm: self.arm_spread as f64,
            torso_depth_mm: self.depth as f64,
            torso_height_mm: self.height as f64,
            neck_radius_mm: self.neck_r as f64,
            neck_follow: self.neck_follow,
            torso_euler: self.torso_euler,
            torso_top_mm: self.apex.as_dvec3().to_array(),
            triangles,
        }
    }
}

/// Superellipse direction: `(cos, sin)` raised to `2/n` keeping signs (boxier for larger `n`).
fn superellipse(phi: f32, n: f32) -> (f32, f32) {
    let (s, c) = phi.sin_cos();
    let e = 2.0 / n;
    (c.signum() * c.abs().powf(e), s.signum() * s.abs().powf(e))
}

/// Shoulder tips this far below the apex (a paraboloid cap).
const TORSO_DOME: f32 = 62.0;
/// Superellipse exponent of the torso's cross-section.
const TORSO_N: f32 = 2.6;

/// Front-to-back scale of the chest's front at `t` of the dome (0 at the apex, 1 at the shoulder
/// tips). The shoulders slope as a paraboloid from the apex, but the chest's front rises
/// steeply to the base of the neck (the clavicles and the sternal notch): with the front
/// receding to the apex as well, the neck stood in front of a chest 50-70 mm behind it.
fn chest_front_scale(t: f32) -> f32 {
    t.powf(0.3)
}

const TORSO_AROUND: usize = 40;
/// Share of the torso depth in front of its axis.
const CHEST_FRONT: f32 = 0.55;
const TORSO_DOME_RINGS: usize = 9;
const TORSO_SIDE_RINGS: usize = 9;
const NECK_AROUND: usize = 20;
const NECK_RINGS: usize = 7;

fn build_body(k: &Kinematics, out: &mut SceneMesh) {
    let v0 = out.positions.len();
    // Torso in its own frame: origin at the apex of the shoulder line, +y down its axis, +z back.
    let a = k.half_width;
    let b_front = CHEST_FRONT * k.depth;
    let b_back = (1.0 - CHEST_FRONT) * k.depth;
    let dome = TORSO_DOME;
    let apex = out.push(Vec3::ZERO);
    let ring0 = out.positions.len() as u32;
    let mut rings = 0;
    let mut ring = |out: &mut SceneMesh, y: f32, sa: f32, sf: f32, sb: f32| {
        for j in 0..TORSO_AROUND {
            let phi = std::f32::consts::TAU * j as f32 / TORSO_AROUND as f32;
            let (cx, sz) = superellipse(phi, TORSO_N);
            let bz = if sz < 0.0 { b_front * sf } else { b_back * sb };
            out.push(Vec3::new(a * sa * cx, y, bz * sz));
        }
        rings += 1;
    };
    for i in 1..=TORSO_DOME_RINGS {
        let t = i as f32 / TORSO_DOME_RINGS as f32;
        ring(out, dome * t * t, t, chest_front_scale(t), t);
    }
    // Below the shoulder tips the arms spread out: `arm_spread` mm a side 300 mm down, linear
    // (the upper arms hang straight from the shoulder joints), eased in over the first 60 mm so
    // the shoulders stay round.
    for i in 1..=TORSO_SIDE_RINGS {
        let t = i as f32 / TORSO_SIDE_RINGS as f32;
        let y = dome + (k.height - dome) * t;
        let below = y - dome;
        let ease = smoothstep(0.0, 60.0, below);
        ring(
            out,
            y,
            1.0 + k.arm_spread * ease * below / (300.0 * a),
            1.0,
            1.0,
        );
    }
    let bottom = out.push(Vec3::new(0.0, k.height, 0.0));
    out.fan(apex, ring0, TORSO_AROUND, true, false, Material::Cloth);
    out.grid(ring0, rings, TORSO_AROUND, true, false, Material::Cloth);
    let last = ring0 + ((rings - 1) * TORSO_AROUND) as u32;
    out.fan(bottom, last, TORSO_AROUND, false, false, Material::Cloth);
    let rt = k.r_torso.as_mat3();
    out.transform_from(v0, |p| k.apex + rt * p);

    // Neck tube in the neck's frame (origin at the pivot): from inside the head's stub (50 mm
    // below the pivot) to 75 mm below the apex, inside the torso below the shoulder line;
    // thinner at the top to stay inside the stub.
    let v1 = out.positions.len();
    let n0 = v1 as u32;
    let (y_top, y_bot) = (50.0f32, k.neck_vec.y + 75.0);
    for i in 0..NECK_RINGS {
        let t = i as f32 / (NECK_RINGS - 1) as f32;
        let y = y_top + (y_bot - y_top) * t;
        let z = k.neck_vec.z * (y / k.neck_vec.y);
        let r = k.neck_r * (0.88 + 0.12 * smoothstep(0.0, 0.5, t) + 0.1 * smoothstep(0.7, 1.0, t));
        for j in 0..NECK_AROUND {
            let phi = std::f32::consts::TAU * j as f32 / NECK_AROUND as f32;
            out.push(Vec3::new(r * phi.cos(), y, z + 1.08 * r * phi.sin()));
        }
    }
    out.grid(n0, NECK_RINGS, NECK_AROUND, true, false, Material::Skin);
    let rn = k.r_neck.as_mat3();
    out.transform_from(v1, |p| k.pivot + rn * p);
}

// ------------------------------------------------------------------------------------------------
// Hair

fn pick_style<R: Rng>(w: &HairStyles, rng: &mut R) -> HairStyle {
    let ws = [w.none, w.short, w.volume, w.long, w.bun].map(|x| x.max(0.0));
    let total: f32 = ws.iter().sum();
    if total <= 0.0 {
        return HairStyle::None;
    }
    let mut u = rng.random::<f32>() * total;
    let styles = [
        HairStyle::None,
        HairStyle::Short,
        HairStyle::Volume,
        HairStyle::Long,
        HairStyle::Bun,
    ];
    for (s, w) in styles.iter().zip(ws) {
        if u < w {
            return *s;
        }
        u -= w;
    }
    HairStyle::Short
}

/// Hairline of a style: the largest `y` (lowest point) hair reaches at depth `z`, head frame.
#[derive(Debug, Clone, Copy)]
struct Hairline {
    fore: f32,
    ear: f32,
    back: f32,
}

impl Hairline {
    /// Positive inside the hair region, in mm (distance above the hairline along y).
    fn margin(&self, p: Vec3) -> f32 {
        let y_max = if p.z <= 5.0 {
            self.fore
        } else if p.z <= 55.0 {
            self.fore + (self.ear - self.fore) * smoothstep(5.0, 55.0, p.z)
        } else {
            self.ear + (self.back - self.ear) * smoothstep(55.0, 100.0, p.z)
        };
        y_max - p.y
    }
}

/// Low-frequency variation in about [-1, 1]: a few random plane waves, 60-140 mm long.
struct Waves([(Vec3, f32); 3]);

impl Waves {
    fn new<R: Rng>(rng: &mut R) -> Waves {
        Waves(std::array::from_fn(|_| {
            let d = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize_or(Vec3::X);
            let k = std::f32::consts::TAU / rng.random_range(60.0..140.0);
            (d * k, rng.random_range(0.0..std::f32::consts::TAU))
        }))
    }
    fn at(&self, p: Vec3) -> f32 {
        self.0
            .iter()
            .map(|(k, ph)| (k.dot(p) + ph).sin())
            .sum::<f32>()
            / 2.0
    }
}

/// Hair in the head frame into `out`; returns (thickness, length of the back sheet).
fn build_hair<R: Rng>(
    style: HairStyle,
    params: &SceneParams,
    head: &[Vec3],
    tris: &[[u32; 3]],
    axis: Vec3,
    rng: &mut R,
    out: &mut SceneMesh,
) -> (f32, f32) {
    let recede = rng.random_range(-8.0f32..6.0);
    let (thick, line) = match style {
        HairStyle::None => return (0.0, 0.0),
        HairStyle::Short => (
            rng.random_range(3.0..8.0),
            Hairline {
                fore: -64.0 + recede,
                ear: -22.0,
                back: 72.0,
            },
        ),
        HairStyle::Volume => (
            rng.random_range(12.0..22.0),
            Hairline {
                fore: -62.0 + recede,
                ear: -14.0,
                back: 80.0,
            },
        ),
        HairStyle::Long => (
            rng.random_range(4.0..10.0),
            Hairline {
                fore: -60.0 + recede,
                ear: 4.0,
                back: 95.0,
            },
        ),
        HairStyle::Bun => (
            rng.random_range(3.0..7.0),
            Hairline {
                fore: -62.0 + recede,
                ear: -22.0,
                back: 72.0,
            },
        ),
    };
    let ragged = range_f32(&params.hair_ragged, rng).max(0.0);
    let waves = Waves::new(rng);

    // Shell: head triangles above the hairline, clustered per HAIR_CELL cell of the scalp, each
    // cluster offset along its mean (area-weighted) normal.
    let margin: Vec<f32> = head.iter().map(|&p| line.margin(p)).collect();
    let chosen: Vec<[u32; 3]> = tris
        .iter()
        .filter(|t| t.iter().all(|&i| margin[i as usize] > 0.0))
        .copied()
        .collect();
    let mut normals = vec![Vec3::ZERO; head.len()];
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for t in &chosen {
        let [a, b, c] = t.map(|i| head[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += n;
        }
        lo = lo.min(a.min(b).min(c));
        hi = hi.max(a.max(b).max(c));
    }
    if !chosen.is_empty() {
        cluster_shell(
            head,
            &chosen,
            &normals,
            &margin,
            (lo, hi),
            thick,
            ragged,
            &waves,
            rng,
            out,
        );
    }
    let mut length = 0.0;
    match style {
        HairStyle::Long => {
            length = rng.random_range(110.0..220.0);
            hair_sheet(head, axis, thick, length, ragged, rng, out);
        }
        HairStyle::Bun => {
            let r = rng.random_range(28.0f32..40.0);
            let centre = Vec3::new(0.0, -20.0, 60.0);
            let d = Vec3::new(rng.random_range(-0.1..0.1), -0.55, 0.83).normalize();
            let top = head
                .iter()
                .max_by(|a, b| (**a - centre).dot(d).total_cmp(&(**b - centre).dot(d)))
                .copied()
                .unwrap_or(centre + d * 100.0);
            let c = top + d * (thick + 0.55 * r);
            let axes = Mat3::from_cols(Vec3::X * r, Vec3::Y * (0.85 * r), Vec3::Z * r);
            ellipsoid(out, c, axes, 10, 16, Material::Hair, ragged, rng);
        }
        _ => {}
    }
    (thick, length)
}

/// Cell size of the hair shell's vertex clustering, mm: the shell keeps one vertex per cell, so
/// dense scalps (30k-triangle heads) give a few thousand hair triangles.
const HAIR_CELL: f32 = 6.0;

/// Merge the scalp vertices of `tris` per [`HAIR_CELL`] cell, move each cluster out along its
/// mean normal by the hair thickness (tapered at the hairline, varied at low frequency, plus a
/// ragged random offset), and keep the triangles that still span three cells.
#[allow(clippy::too_many_arguments)]
fn cluster_shell<R: Rng>(
    head: &[Vec3],
    tris: &[[u32; 3]],
    normals: &[Vec3],
    margin: &[f32],
    (lo, hi): (Vec3, Vec3),
    thick: f32,
    ragged: f32,
    waves: &Waves,
    rng: &mut R,
    out: &mut SceneMesh,
) {
    let dims = ((hi - lo) / HAIR_CELL).floor().as_uvec3() + 1;
    let (nx, ny) = (dims.x as usize, dims.y as usize);
    let mut grid = vec![u32::MAX; nx * ny * dims.z as usize];
    // Per cluster: sum of positions, of normals, of margins, count.
    let mut sums: Vec<(Vec3, Vec3, f32, f32)> = Vec::new();
    let mut cluster = vec![u32::MAX; head.len()];
    let base = out.positions.len() as u32;
    for t in tris {
        let mut ids = [0u32; 3];
        for (k, &i) in t.iter().enumerate() {
            let iu = i as usize;
            if cluster[iu] == u32::MAX {
                let p = head[iu];
                let c = ((p - lo) / HAIR_CELL).floor().as_uvec3().min(dims - 1);
                let key = c.x as usize + nx * (c.y as usize + ny * c.z as usize);
                if grid[key] == u32::MAX {
                    grid[key] = sums.len() as u32;
                    sums.push((Vec3::ZERO, Vec3::ZERO, 0.0, 0.0));
                }
                let s = &mut sums[grid[key] as usize];
                s.0 += p;
                s.1 += normals[iu].normalize_or_zero();
                s.2 += margin[iu];
                s.3 += 1.0;
                cluster[iu] = grid[key];
            }
            ids[k] = cluster[iu];
        }
        if ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2] {
            out.tri(ids.map(|i| base + i), Material::Hair);
        }
    }
    for (p, n, m, k) in &sums {
        let p = *p / *k;
        // Hair grows out of the scalp: the shell meets it at the hairline (taper 0 there, the
        // ragged offset tapered too). A shell edge standing off the scalp left a slit along the
        // hairline that rays grazing the head's outline passed through (the shell is one-sided,
        // its inside culled), so the wall showed through: ~125 px of holes a frame in the clean
        // render.
        let taper = smoothstep(0.0, 25.0, *m / *k);
        let h =
            taper * (thick * (1.0 + 0.3 * waves.at(p)) + ragged * rng.random_range(-1.0f32..1.0));
        out.push(p + n.normalize_or_zero() * h.max(0.8));
    }
}

const SHEET_AROUND: usize = 24;
const SHEET_ROWS: usize = 8;

/// Long hair hanging down the back and sides of the head (behind the ears), two-sided.
fn hair_sheet<R: Rng>(
    head: &[Vec3],
    axis: Vec3,
    thick: f32,
    length: f32,
    ragged: f32,
    rng: &mut R,
    out: &mut SceneMesh,
) {
    let theta_max = 80f32.to_radians();
    let zc = axis.z;
    let y0 = 30.0f32;
    // Head radius about the vertical axis through (0, zc), per angle bin, around y0.
    let mut rad = [0.0f32; SHEET_AROUND];
    for p in head.iter().filter(|p| (p.y - y0).abs() < 15.0) {
        let th = p.x.atan2(p.z - zc);
        if th.abs() > theta_max + 0.2 {
            continue;
        }
        let bin = (((th + theta_max) / (2.0 * theta_max)) * (SHEET_AROUND - 1) as f32).round();
        let bin = (bin.max(0.0) as usize).min(SHEET_AROUND - 1);
        rad[bin] = rad[bin].max(p.x.hypot(p.z - zc));
    }
    let fallback = rad.iter().cloned().fold(0.0, f32::max).max(70.0);
    let smooth: Vec<f32> = (0..SHEET_AROUND)
        .map(|i| {
            let lo = i.saturating_sub(1);
            let hi = (i + 1).min(SHEET_AROUND - 1);
            let m = rad[lo].max(rad[i]).max(rad[hi]);
            if m > 0.0 { m } else { fallback }
        })
        .collect();
    let sheet = 0.6 * thick + 6.0;
    let base = out.positions.len() as u32;
    for pass in 0..2 {
        for r in 0..SHEET_ROWS {
            let t = r as f32 / (SHEET_ROWS - 1) as f32;
            let y = y0 + length * t;
            for (j, &rj) in smooth.iter().enumerate() {
                let th = -theta_max + 2.0 * theta_max * j as f32 / (SHEET_AROUND - 1) as f32;
                let outer = rj + thick * 0.6 + 4.0 * t + ragged * rng.random_range(-1.0f32..1.0);
                let rr = if pass == 0 { outer } else { outer - sheet };
                out.push(Vec3::new(rr * th.sin(), y, zc + rr * th.cos()));
            }
        }
    }
    let n = (SHEET_ROWS * SHEET_AROUND) as u32;
    out.grid(base, SHEET_ROWS, SHEET_AROUND, false, true, Material::Hair);
    out.grid(
        base + n,
        SHEET_ROWS,
        SHEET_AROUND,
        false,
        false,
        Material::Hair,
    );
}

// ------------------------------------------------------------------------------------------------
// Primitives

/// A UV ellipsoid: `centre + axes * (unit sphere)`, `axes` right-handed.
#[allow(clippy::too_many_arguments)]
fn ellipsoid<R: Rng>(
    out: &mut SceneMesh,
    centre: Vec3,
    axes: Mat3,
    rows: usize,
    cols: usize,
    m: Material,
    jitter: f32,
    rng: &mut R,
) {
    let top = out.push(centre - axes.y_axis);
    let ring0 = out.positions.len() as u32;
    for i in 1..rows {
        let beta = std::f32::consts::PI * i as f32 / rows as f32;
        for j in 0..cols {
            let phi = std::f32::consts::TAU * j as f32 / cols as f32;
            let u = Vec3::new(phi.cos() * beta.sin(), -beta.cos(), phi.sin() * beta.sin());
            let s = 1.0
                + if jitter > 0.0 {
                    jitter * rng.random_range(-1.0f32..1.0) / 40.0
                } else {
                    0.0
                };
            out.push(centre + axes * (u * s));
        }
    }
    let bottom = out.push(centre + axes.y_axis);
    out.fan(top, ring0, cols, true, false, m);
    out.grid(ring0, rows - 1, cols, true, false, m);
    let last = ring0 + ((rows - 2) * cols) as u32;
    out.fan(bottom, last, cols, false, false, m);
}

/// A box `centre + axes * [-1, 1]^3`, `axes` right-handed.
fn cuboid(out: &mut SceneMesh, centre: Vec3, axes: Mat3, m: Material) {
    let b = out.positions.len() as u32;
    for i in 0..8 {
        let s = Vec3::new(
            if i & 1 == 0 { -1.0 } else { 1.0 },
            if i & 2 == 0 { -1.0 } else { 1.0 },
            if i & 4 == 0 { -1.0 } else { 1.0 },
        );
        out.push(centre + axes * s);
    }
    for q in [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ] {
        out.tri([b + q[0], b + q[1], b + q[2]], m);
        out.tri([b + q[0], b + q[2], b + q[3]], m);
    }
}

/// A capped tube from `a` to `b` with radii `ra`, `rb`.
fn tube(out: &mut SceneMesh, a: Vec3, b: Vec3, ra: f32, rb: f32, around: usize, m: Material) {
    let d = (b - a).normalize_or(Vec3::Y);
    let n1 = d.any_orthonormal_vector();
    let n3 = n1.cross(d);
    let top = out.push(a);
    let ring0 = out.positions.len() as u32;
    for (c, r) in [(a, ra), (b, rb)] {
        for j in 0..around {
            let phi = std::f32::consts::TAU * j as f32 / around as f32;
            out.push(c + (n1 * phi.cos() + n3 * phi.sin()) * r);
        }
    }
    let bottom = out.push(b);
    out.fan(top, ring0, around, true, false, m);
    out.grid(ring0, 2, around, true, false, m);
    out.fan(bottom, ring0 + around as u32, around, false, false, m);
}

// ------------------------------------------------------------------------------------------------
// Accessories

fn build_accessory<R: Rng>(
    params: &SceneParams,
    head: &[Vec3],
    pose: &HeadPose,
    rng: &mut R,
    out: &mut SceneMesh,
) -> AccessoryDrawn {
    let t0 = out.triangle_count();
    let r = pose.rotation.as_mat3();
    let c = pose.center.as_vec3();
    if rng.random::<f32>() < params.glasses_share {
        let v0 = out.positions.len();
        let (w, gap) = glasses(head, rng, out);
        out.transform_from(v0, |p| r * p + c);
        return AccessoryDrawn::Glasses {
            lens_width_mm: w as f64,
            lens_gap_mm: gap as f64,
            triangles: out.triangle_count() - t0,
        };
    }
    // A hand or a phone between the camera and part of the face (camera frame).
    // Target points on the face (head frame) and the direction, away from the face, the hand's
    // wrist or the phone's bottom points to: only fingers or the phone's top reach the target.
    const TARGETS: [(&str, [f32; 3], [f32; 3]); 5] = [
        ("mouth", [0.0, 68.0, -30.0], [1.0, 0.3, 0.0]),
        ("chin", [0.0, 112.0, -22.0], [0.0, 1.0, 0.0]),
        ("right-cheek", [-50.0, 55.0, -5.0], [-1.0, 0.4, 0.0]),
        ("left-cheek", [50.0, 55.0, -5.0], [1.0, 0.4, 0.0]),
        ("right-temple", [-62.0, -20.0, 15.0], [-1.0, -0.2, 0.0]),
    ];
    let phone = rng.random::<f32>() < 1.0 / 3.0;
    let (name, t, dir) = if phone {
        TARGETS[2 + rng.random_range(0..3usize)]
    } else {
        TARGETS[rng.random_range(0..TARGETS.len())]
    };
    let mut dir = Vec3::from(dir);
    if name == "mouth" && rng.random::<bool>() {
        dir.x = -dir.x;
    }
    let target = r * Vec3::from(t) + c;
    let ray = target.normalize_or(Vec3::Z);
    let gap = rng.random_range(20.0f32..70.0);
    let mut away = r * dir;
    away -= ray * away.dot(ray);
    let away = away.normalize_or(Vec3::Y);
    let shift = match (phone, name) {
        (true, _) => 50.0,
        (false, "mouth") => 92.0,
        _ => 72.0,
    };
    let centre = target - ray * gap + away * shift;
    let roll = rng.random_range(-0.4f32..0.4);
    let y_l = Quat::from_axis_angle(ray, roll) * away; // towards the wrist / bottom of the phone
    let z_l = ray; // into the scene
    let x_l = y_l.cross(z_l);
    if phone {
        let axes = Mat3::from_cols(x_l * 36.0, y_l * 72.0, z_l * 4.5);
        cuboid(out, centre, axes, Material::Other);
        return AccessoryDrawn::Phone {
            target: name,
            gap_mm: gap as f64,
            triangles: out.triangle_count() - t0,
        };
    }
    let s = rng.random_range(0.88f32..1.08);
    let palm = Mat3::from_cols(x_l * (36.0 * s), y_l * (42.0 * s), z_l * (13.0 * s));
    ellipsoid(out, centre, palm, 8, 14, Material::Skin, 0.0, rng);
    // Four fingers towards -y_l, a thumb to the side.
    for f in 0..4 {
        let fx = (-1.5 + f as f32) * 17.0 * s;
        let len = [30.0, 36.0, 34.0, 27.0][f] * s;
        let base = centre + x_l * fx - y_l * (38.0 * s);
        let fc = base - y_l * len;
        let axes = Mat3::from_cols(x_l * (8.5 * s), y_l * len, z_l * (8.0 * s));
        ellipsoid(out, fc, axes, 6, 8, Material::Skin, 0.0, rng);
    }
    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let thumb = centre + x_l * (side * 40.0 * s) - y_l * (5.0 * s) - z_l * (6.0 * s);
    let ta = Mat3::from_cols(x_l * (26.0 * s), y_l * (9.0 * s), z_l * (9.0 * s));
    ellipsoid(out, thumb, ta, 6, 8, Material::Skin, 0.0, rng);
    // Forearm from the wrist outwards/down and a little towards the camera.
    let wrist = centre + y_l * (40.0 * s);
    let elbow = wrist + (y_l - ray * 0.35).normalize() * 280.0;
    tube(out, wrist, elbow, 27.0 * s, 38.0 * s, 14, Material::Skin);
    AccessoryDrawn::Hand {
        target: name,
        gap_mm: gap as f64,
        triangles: out.triangle_count() - t0,
    }
}

/// Glasses in the head frame; returns (lens width, lens gap in front of the eyes).
fn glasses<R: Rng>(head: &[Vec3], rng: &mut R, out: &mut SceneMesh) -> (f32, f32) {
    // Front of the eye region (eyelids, brows) beside the nose.
    let eye_front = head
        .iter()
        .filter(|p| p.y.abs() < 12.0 && p.x.abs() > 22.0 && p.x.abs() < 42.0)
        .map(|p| p.z)
        .fold(f32::MAX, f32::min);
    let eye_front = if eye_front.is_finite() && eye_front > -40.0 {
        eye_front
    } else {
        -14.0
    };
    let gap = rng.random_range(10.0f32..16.0);
    let hw = rng.random_range(21.0f32..27.0); // lens half width
    let hh = rng.random_range(14.0f32..20.0);
    let bridge = rng.random_range(7.0f32..10.0);
    let cy = rng.random_range(0.0f32..5.0);
    let z0 = eye_front - gap;
    let wrap = |x: f32| z0 + 10.0 * (x / 65.0).powi(2);
    const AROUND: usize = 24;
    let mut outer_x = 0.0f32;
    for side in [-1.0f32, 1.0] {
        let cx = side * (bridge + hw);
        outer_x = outer_x.max(cx.abs() + hw);
        let pt = |f: f32, phi: f32, dz: f32| {
            let (u, v) = superellipse(phi, 3.0);
            let x = cx + hw * f * u;
            Vec3::new(x, cy + hh * f * v, wrap(x) + dz)
        };
        // Lens: centre, two rings; the normal faces -z (away from the face).
        let centre = out.push(Vec3::new(cx, cy, wrap(cx)));
        let l0 = out.positions.len() as u32;
        for f in [0.5, 1.0] {
            for j in 0..AROUND {
                out.push(pt(f, std::f32::consts::TAU * j as f32 / AROUND as f32, 0.0));
            }
        }
        out.fan(centre, l0, AROUND, true, true, Material::Glasses);
        out.grid(l0, 2, AROUND, true, true, Material::Glasses);
        // Frame: a front ribbon just in front of the lens edge, and its outer wall.
        let f0 = out.positions.len() as u32;
        for (f, dz) in [(1.0, -1.2), (1.13, -1.2), (1.13, 2.5)] {
            for j in 0..AROUND {
                out.push(pt(f, std::f32::consts::TAU * j as f32 / AROUND as f32, dz));
            }
        }
        out.grid(f0, 2, AROUND, true, true, Material::Other);
        out.grid(f0 + AROUND as u32, 2, AROUND, true, true, Material::Other);
    }
    // Bridge over the nose.
    let by = cy - 0.4 * hh;
    cuboid(
        out,
        Vec3::new(0.0, by, wrap(0.0) - 1.0),
        Mat3::from_cols(Vec3::X * (bridge + 1.0), Vec3::Y * 1.5, Vec3::Z * 1.5),
        Material::Other,
    );
    // Temples: from the outer edge of each lens back to the ears, just outside the head.
    let ty = cy - 0.5 * hh;
    let head_x = head
        .iter()
        .filter(|p| (p.y - ty).abs() < 10.0 && p.z > z0 && p.z < 80.0)
        .map(|p| p.x.abs())
        .fold(0.0f32, f32::max);
    let arm_x = head_x.max(outer_x) + 3.0;
    for side in [-1.0f32, 1.0] {
        let a = Vec3::new(side * (outer_x + 1.0), ty, wrap(outer_x) + 1.0);
        let b = Vec3::new(side * arm_x, ty + 4.0, 80.0);
        let d = (b - a) * 0.5;
        let u = Vec3::Y.cross(d).normalize_or(Vec3::X) * 1.4;
        let w = d.cross(u).normalize_or(Vec3::Y) * 2.2;
        cuboid(
            out,
            (a + b) * 0.5,
            Mat3::from_cols(d, u, w),
            Material::Other,
        );
    }
    (2.0 * hw, gap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::default_head;
    use crate::raster::{Culling, NO_TRIANGLE, RenderTarget, rasterize, triangle_normal};
    use glam::DVec3;
    use headpose_core::Intrinsics;

    fn head() -> crate::mesh::Mesh {
        default_head::build(0)
    }

    fn pose(pitch: f64, yaw: f64, roll: f64, z: f64) -> HeadPose {
        HeadPose::from_euler(EulerDeg::new(pitch, yaw, roll), DVec3::new(0.0, 0.0, z))
    }

    fn only(body: bool, hair: bool) -> SceneParams {
        SceneParams {
            body,
            hair,
            ..SceneParams::default()
        }
    }

    fn centroid(v: &[Vec3], t: &[u32; 3]) -> Vec3 {
        (v[t[0] as usize] + v[t[1] as usize] + v[t[2] as usize]) / 3.0
    }

    /// Nearest point of segment `a`-`b` to `p`.
    fn nearest_on(a: Vec3, b: Vec3, p: Vec3) -> Vec3 {
        let ab = b - a;
        a + ab * ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    }

    /// Head (posed) and scene together, rendered at Kinect v1 intrinsics.
    fn render(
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

    fn posed(p: &HeadPose, verts: &[Vec3]) -> Vec<Vec3> {
        let mut out = Vec::new();
        crate::frame::pose_vertices(p, verts, &mut out);
        out
    }

    /// The scene of `h` at `p` and the head's vertices bent with its neck (head frame).
    fn bent_scene(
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

    #[test]
    fn body_winds_outwards_and_follows_the_kinematics() {
        let h = head();
        for (i, p) in [pose(0.0, 0.0, 0.0, 1000.0), pose(30.0, -50.0, 10.0, 900.0)]
            .iter()
            .enumerate()
        {
            let mut s = SceneMesh::default();
            let d = build_scene(
                &only(true, false),
                &h.positions,
                &h.triangles,
                p,
                i as u64,
                &mut s,
            );
            let b = d.body.as_ref().unwrap();
            assert_eq!(d.triangles, s.triangle_count());
            assert!(b.triangles > 1500 && b.triangles < 4000, "{}", b.triangles);
            let apex = Vec3::from_array(b.torso_top_mm.map(|x| x as f32));
            let rt = Convention::PROJECT.to_matrix(b.torso_euler).as_mat3();
            // The torso's axis, shortened so that the caps face away from its ends; the neck tube
            // is checked against its own axis (through the ring centres).
            let top = apex + rt * Vec3::new(0.0, 30.0, 0.0);
            let bottom = apex + rt * Vec3::new(0.0, b.torso_height_mm as f32 - 30.0, 0.0);
            let neck: Vec<Vec3> = s.positions[s.positions.len() - NECK_RINGS * NECK_AROUND..]
                .chunks(NECK_AROUND)
                .map(|r| r.iter().copied().sum::<Vec3>() / NECK_AROUND as f32)
                .collect();
            for (t, m) in s.triangles.iter().zip(&s.materials) {
                let n = triangle_normal(&s.positions, t);
                let g = centroid(&s.positions, t);
                let out = match m {
                    Material::Cloth => g - nearest_on(top, bottom, g),
                    Material::Skin => {
                        let c = neck
                            .iter()
                            .min_by(|a, b| (**a - g).length().total_cmp(&(**b - g).length()))
                            .unwrap();
                        g - *c
                    }
                    _ => panic!("unexpected material {m:?}"),
                };
                assert!(n.dot(out) > 0.0, "inward triangle {t:?} ({m:?})");
            }
            // Torso rotation: partial yaw follow and a small lean only.
            let e = b.torso_euler;
            assert!(e.pitch.abs() <= 0.3 * p.euler().pitch.abs() + 8.01, "{e:?}");
            assert!(e.yaw.abs() <= 0.35 * p.euler().yaw.abs() + 8.01, "{e:?}");
        }
    }

    #[test]
    fn frontal_body_sits_below_and_behind_the_face() {
        let h = head();
        let p = pose(0.0, 0.0, 0.0, 1000.0);
        let k = Intrinsics::KINECT_V1;
        let cam = posed(&p, &h.positions);
        let nose = cam.iter().map(|v| v.z).fold(f32::MAX, f32::min);
        let mut dzs = Vec::new();
        for seed in 0..12 {
            let mut s = SceneMesh::default();
            build_scene(
                &only(true, false),
                &h.positions,
                &h.triangles,
                &p,
                seed,
                &mut s,
            );
            let t = render(&cam, &h.triangles, Some(&s));
            let nh = h.triangles.len() as u32;
            // The chest, 250 mm below the eyes at the midline, belongs to the body and lies 40-150
            // mm behind the nose tip.
            let uv = k.project(DVec3::new(0.0, 250.0, 1000.0)).unwrap();
            let i = uv.y as usize * 640 + uv.x as usize;
            assert!(
                t.tri[i] != NO_TRIANGLE && t.tri[i] >= nh,
                "seed {seed}: no body at the chest"
            );
            let dz = t.depth_at(i) - nose;
            assert!(
                (30.0..150.0).contains(&dz),
                "seed {seed}: chest {dz} mm behind the nose"
            );
            dzs.push(dz);
            // Body pixels lie in rows below the eyes only, and span the shoulders.
            let (mut top, mut wide) = (480usize, 0usize);
            for y in 0..480 {
                let row: Vec<bool> = (0..640)
                    .map(|x| t.tri[y * 640 + x] >= nh && t.tri[y * 640 + x] != NO_TRIANGLE)
                    .collect();
                let n = row.iter().filter(|b| **b).count();
                if n > 0 {
                    top = top.min(y);
                }
                wide = wide.max(n);
            }
            let eye_row = k.project(DVec3::new(0.0, 0.0, 1000.0)).unwrap().y as usize;
            let chin_row = k.project(DVec3::new(0.0, 100.0, 1000.0)).unwrap().y as usize;
            assert!(
                top > eye_row && top < chin_row + 60,
                "seed {seed}: body from row {top}"
            );
            assert!(
                wide as f64 > 0.28 * 575.8,
                "seed {seed}: shoulders {wide} px wide"
            );
        }
        println!("chest behind the nose (mm): {dzs:?}");
    }

    #[test]
    fn arms_widen_the_body_downwards() {
        let h = head();
        let p = pose(0.0, 0.0, 0.0, 1000.0);
        let cam = posed(&p, &h.positions);
        let nh = h.triangles.len() as u32;
        // Body width (px) of a render row.
        let width = |t: &RenderTarget, y: usize| {
            let xs: Vec<usize> = (0..640)
                .filter(|&x| t.tri[y * 640 + x] >= nh && t.tri[y * 640 + x] != NO_TRIANGLE)
                .collect();
            xs.last().map_or(0, |l| l - xs[0] + 1)
        };
        for (spread, grows) in [(0.0, false), (100.0, true)] {
            let mut params = only(true, false);
            params.arm_spread = Range::new(spread, spread);
            params.torso_lean_deg = Range::new(0.0, 0.0);
            params.torso_roll_deg = Range::new(0.0, 0.0);
            let mut s = SceneMesh::default();
            let d = build_scene(&params, &h.positions, &h.triangles, &p, 4, &mut s);
            assert_eq!(d.body.as_ref().unwrap().arm_spread_mm, spread);
            let t = render(&cam, &h.triangles, Some(&s));
            // Rows well below the shoulder tips (about 220 mm below the eyes, row 367): each side
            // moves out `spread / 300` mm a mm down, whatever the depth, so the width in px grows
            // by `2 spread / 300` a row.
            let (r0, r1) = (400, 479);
            let (upper, lower) = (width(&t, r0), width(&t, r1));
            let gain = lower as f64 - upper as f64;
            let expected = 2.0 * spread / 300.0 * (r1 - r0) as f64;
            if grows {
                assert!(
                    (gain - expected).abs() < 0.25 * expected,
                    "{upper} -> {lower} px, expected +{expected}"
                );
            } else {
                assert!(gain.abs() < 12.0, "{upper} -> {lower} px");
            }
        }
    }

    /// Pixels showing the face (head triangles in front of the ears, between hairline and mouth).
    fn face_pixels(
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

    /// Where the head mesh's neck stub (bent with the neck) meets the body below it in the
    /// image, the depth is continuous: the stub's rim lies inside the chest. Returns the stub
    /// pixels with body pixels under them, and those of them with the body more than 30 mm
    /// behind.
    fn stub_steps(h: &crate::mesh::Mesh) -> (usize, usize) {
        let (mut edges, mut steps) = (0, 0);
        let nh = h.triangles.len();
        for pitch in [-40.0, -20.0, 0.0, 20.0] {
            for yaw in [0.0, 30.0] {
                let p = pose(pitch, yaw, 0.0, 1000.0);
                for seed in 0..3u64 {
                    let (s, _, bent) = bent_scene(&only(true, false), h, &p, seed);
                    let t = render(&posed(&p, &bent), &h.triangles, Some(&s));
                    for y in 0..479 {
                        for x in 0..640 {
                            let (i, j) = (y * 640 + x, (y + 1) * 640 + x);
                            let (a, b) = (t.tri[i], t.tri[j]);
                            if a == NO_TRIANGLE
                                || (a as usize) >= nh
                                || b == NO_TRIANGLE
                                || (b as usize) < nh
                            {
                                continue;
                            }
                            // The stub only: well below the chin (head frame, before the bend).
                            if centroid(&h.positions, &h.triangles[a as usize]).y < 150.0 {
                                continue;
                            }
                            edges += 1;
                            if t.depth_at(j) - t.depth_at(i) > 30.0 {
                                steps += 1;
                            }
                        }
                    }
                }
            }
        }
        (edges, steps)
    }

    #[test]
    fn neck_stub_enters_the_chest_without_a_step() {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/meshes/ict-facekit");
        let mut heads = vec![("default", head())];
        match crate::ict::IctModel::load(&dir) {
            Ok(m) => heads.push(("ict", m.neutral)),
            Err(_) => eprintln!("ICT part skipped: no ICT FaceKit at {}", dir.display()),
        }
        for (name, h) in &heads {
            let (edges, steps) = stub_steps(h);
            println!("{name}: {steps} of {edges} stub-over-body pixels step back > 30 mm");
            assert!(
                steps as f64 <= 0.02 * edges as f64 + 2.0,
                "{name}: {steps} of {edges} stub-over-body pixels step back > 30 mm"
            );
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
    fn neck_bend_leaves_the_face_alone_and_moves_the_stub() {
        let h = head();
        let p = pose(-40.0, 60.0, 0.0, 1000.0);
        let (_, _, bent) = bent_scene(&only(true, false), &h, &p, 3);
        let mut moved = 0;
        for (a, b) in h.positions.iter().zip(&bent) {
            if a.y < 100.0 && a.z < 40.0 || a.y < 40.0 {
                assert_eq!(a, b, "face or skull vertex moved");
            }
            if a.y > 200.0 {
                assert!(
                    (*a - *b).length() > 5.0,
                    "stub bottom did not follow the neck"
                );
                moved += 1;
            }
        }
        assert!(moved > 100);
        // No body, no bend.
        let (_, _, same) = bent_scene(&only(false, true), &h, &p, 3);
        assert_eq!(same, h.positions);
    }

    #[test]
    fn hair_styles_stay_above_the_brows_and_face_outwards() {
        let h = head();
        let p = pose(0.0, 0.0, 0.0, 0.0); // camera frame = head frame
        for style in 1..5 {
            let mut params = only(false, true);
            let mut w = [0.0f32; 5];
            w[style] = 1.0;
            params.hair_styles = HairStyles {
                none: w[0],
                short: w[1],
                volume: w[2],
                long: w[3],
                bun: w[4],
            };
            let mut s = SceneMesh::default();
            let d = build_scene(&params, &h.positions, &h.triangles, &p, 11, &mut s);
            let hd = d.hair.as_ref().unwrap();
            assert!(s.materials.iter().all(|m| *m == Material::Hair));
            assert!(
                hd.triangles > 1000 && hd.triangles < h.triangles.len() * 6 / 10,
                "{hd:?}"
            );
            let centre = Vec3::new(0.0, -20.0, 60.0);
            let mut outward = 0;
            for t in &s.triangles {
                let g = centroid(&s.positions, t);
                // Nothing in front of the face below the brows.
                assert!(
                    !(g.z < 0.0 && g.y > -40.0),
                    "{:?}: hair on the face at {g}",
                    hd.style
                );
                if triangle_normal(&s.positions, t)
                    .dot(g - Vec3::new(0.0, g.y.max(-20.0), centre.z))
                    > 0.0
                {
                    outward += 1;
                }
            }
            // The shell keeps the head's winding; the long sheet's inner side faces the neck.
            let share = outward as f64 / s.triangle_count() as f64;
            let min = if hd.style == HairStyle::Long {
                0.6
            } else {
                0.95
            };
            assert!(share > min, "{:?}: {share} outward", hd.style);
        }
        // None draws nothing.
        let mut params = only(false, true);
        params.hair_styles = HairStyles {
            none: 1.0,
            short: 0.0,
            volume: 0.0,
            long: 0.0,
            bun: 0.0,
        };
        let mut s = SceneMesh::default();
        let d = build_scene(&params, &h.positions, &h.triangles, &p, 1, &mut s);
        assert!(d.hair.is_none() && s.triangles.is_empty());
    }

    #[test]
    fn long_hair_sheet_sides_face_the_right_way() {
        let h = head();
        let axis = neck_axis(&h.positions);
        let mut s = SceneMesh::default();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        hair_sheet(&h.positions, axis, 12.0, 150.0, 0.0, &mut rng, &mut s);
        let half = s.triangle_count() / 2;
        for (i, t) in s.triangles.iter().enumerate() {
            let g = centroid(&s.positions, t);
            let radial = Vec3::new(g.x, 0.0, g.z - axis.z);
            let d = triangle_normal(&s.positions, t).dot(radial);
            assert!(
                if i < half { d > 0.0 } else { d < 0.0 },
                "sheet triangle {i}"
            );
        }
    }

    #[test]
    fn primitives_wind_outwards() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut s = SceneMesh::default();
        let q = Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 0.2);
        let c = Vec3::new(10.0, -20.0, 500.0);
        ellipsoid(
            &mut s,
            c,
            Mat3::from_quat(q) * Mat3::from_diagonal(Vec3::new(30.0, 50.0, 10.0)),
            8,
            12,
            Material::Skin,
            0.0,
            &mut rng,
        );
        cuboid(
            &mut s,
            c,
            Mat3::from_quat(q) * Mat3::from_diagonal(Vec3::new(5.0, 20.0, 3.0)),
            Material::Other,
        );
        for t in &s.triangles {
            let g = centroid(&s.positions, t);
            assert!(triangle_normal(&s.positions, t).dot(g - c) > 0.0);
        }
        let mut s = SceneMesh::default();
        let (a, b) = (Vec3::new(0.0, 0.0, 400.0), Vec3::new(100.0, 250.0, 300.0));
        tube(&mut s, a, b, 20.0, 30.0, 12, Material::Skin);
        for t in &s.triangles {
            let g = centroid(&s.positions, t);
            // A convex tube: every face looks away from its middle.
            assert!(triangle_normal(&s.positions, t).dot(g - (a + b) * 0.5) > 0.0);
        }
    }

    #[test]
    fn glasses_sit_in_front_of_the_eyes_facing_away() {
        let h = head();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut s = SceneMesh::default();
        let (_, gap) = glasses(&h.positions, &mut rng, &mut s);
        assert!((10.0..16.0).contains(&gap));
        let lens: Vec<&[u32; 3]> = s
            .triangles
            .iter()
            .zip(&s.materials)
            .filter(|(_, m)| **m == Material::Glasses)
            .map(|(t, _)| t)
            .collect();
        assert!(!lens.is_empty());
        for t in lens {
            let g = centroid(&s.positions, t);
            assert!(triangle_normal(&s.positions, t).z < -0.5);
            assert!(
                g.z < -20.0 && g.z > -45.0 && g.y.abs() < 30.0,
                "lens at {g}"
            );
        }
        // Nothing of the glasses inside the head's front: the frames are rendered in front of the
        // eyes from a frontal view.
        let p = pose(0.0, 0.0, 0.0, 1000.0);
        let cam = posed(&p, &h.positions);
        let mut sc = SceneMesh::default();
        let mut params = only(false, false);
        params.accessories = 1.0;
        params.glasses_share = 1.0;
        let d = build_scene(&params, &h.positions, &h.triangles, &p, 9, &mut sc);
        assert!(matches!(d.accessory, Some(AccessoryDrawn::Glasses { .. })));
        let t = render(&cam, &h.triangles, Some(&sc));
        let k = Intrinsics::KINECT_V1;
        for x in [-32.0, 32.0] {
            let uv = k.project(DVec3::new(x, 2.0, 1000.0)).unwrap();
            let i = uv.y.round() as usize * 640 + uv.x.round() as usize;
            let id = t.tri[i] as usize;
            assert!(id >= h.triangles.len(), "eye at {x} not behind a lens");
            assert_eq!(sc.materials[id - h.triangles.len()], Material::Glasses);
        }
    }

    #[test]
    fn occluders_cover_part_of_the_face_only() {
        let h = head();
        let mut params = only(false, false);
        params.accessories = 1.0;
        params.glasses_share = 0.0;
        let mut worst: f64 = 0.0;
        let mut any = 0;
        for seed in 0..40u64 {
            let yaw = (seed as f64 * 17.0) % 90.0 - 45.0;
            let p = pose(
                ((seed as f64) * 7.0) % 40.0 - 20.0,
                yaw,
                0.0,
                800.0 + 10.0 * seed as f64,
            );
            let cam = posed(&p, &h.positions);
            let alone = render(&cam, &h.triangles, None);
            let mut s = SceneMesh::default();
            let d = build_scene(&params, &h.positions, &h.triangles, &p, seed, &mut s);
            assert!(matches!(
                d.accessory,
                Some(AccessoryDrawn::Hand { .. } | AccessoryDrawn::Phone { .. })
            ));
            let t = render(&cam, &h.triangles, Some(&s));
            let face = face_pixels(&alone, &h.positions, &h.triangles, -60.0);
            let covered = face
                .iter()
                .filter(|&&i| t.tri[i] as usize >= h.triangles.len())
                .count();
            let share = covered as f64 / face.len() as f64;
            if share > worst {
                println!("seed {seed}: {share:.3} {:?}", d.accessory);
            }
            worst = worst.max(share);
            any += (covered > 0) as usize;
            // Everything of the occluder lies between the camera and the head.
            assert!(s.positions.iter().all(|v| v.z > 300.0));
        }
        println!("occluders: worst face coverage {worst:.3}, {any} of 40 cover something");
        assert!(worst < 0.35, "an occluder covers {worst} of the face");
        assert!(any >= 30);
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

    /// The styles drawn follow the weights of [`HairStyles::default`] (400 scenes: each share
    /// within 0.07 of its weight, about three standard deviations), and each style's mesh
    /// stays small. Build time is measured by `gen bench` (render with body and hair), not here.
    #[test]
    fn hair_styles_follow_their_weights() {
        let h = head();
        let p = pose(10.0, 30.0, 0.0, 1000.0);
        let mut s = SceneMesh::default();
        let params = SceneParams::default();
        let n = 400u64;
        let mut counts = std::collections::BTreeMap::new();
        for seed in 0..n {
            let d = build_scene(&params, &h.positions, &h.triangles, &p, seed, &mut s);
            let style = d.hair.as_ref().map_or(HairStyle::None, |hd| hd.style);
            *counts.entry(format!("{style:?}")).or_insert(0u64) += 1;
            assert!(
                d.triangles < 12_000,
                "seed {seed}: {} triangles",
                d.triangles
            );
        }
        println!("hair styles in {n} scenes: {counts:?}");
        let w = HairStyles::default();
        let total = w.none + w.short + w.volume + w.long + w.bun;
        for (name, weight) in [
            ("None", w.none),
            ("Short", w.short),
            ("Volume", w.volume),
            ("Long", w.long),
            ("Bun", w.bun),
        ] {
            let share = *counts.get(name).unwrap_or(&0) as f32 / n as f32;
            assert!(
                (share - weight / total).abs() < 0.07,
                "{name}: share {share}, weight {}",
                weight / total
            );
        }
    }

    #[test]
    fn neck_bend_shortcut_above_the_jaw_changes_nothing() {
        let b = NeckBend {
            pivot: Vec3::new(0.0, 120.0, 70.0),
            rotation: Quat::from_rotation_x(0.3),
            jaw_y0: 40.0,
            jaw_slope: 0.4,
            chin_z: -60.0,
        };
        // The bend as `weight` alone defines it.
        let full = |p: Vec3| {
            let w = b.weight(p);
            if w <= 0.0 {
                return p;
            }
            b.pivot + Quat::IDENTITY.slerp(b.rotation, w) * (p - b.pivot)
        };
        for (i, p) in head().positions.iter().enumerate() {
            // The mesh, and the mesh shifted down through the ramp and below it.
            for dy in [0.0, 40.0, 75.0, 120.0] {
                let q = *p + Vec3::new(0.0, dy + 0.37 * (i % 7) as f32, 0.0);
                assert_eq!(
                    b.apply(q).to_array().map(f32::to_bits),
                    full(q).to_array().map(f32::to_bits)
                );
            }
        }
    }
}
