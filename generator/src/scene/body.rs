//! The body under a posed head: neck, shoulders and upper torso, placed from the head pose by the
//! kinematics of the scene overview, and the bend of the head mesh's own neck stub that keeps it
//! inside the neck tube.

use glam::{DMat3, DQuat, Quat, Vec3};
use headpose_core::{Convention, EulerDeg, HeadPose};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::primitives::superellipse;
use super::{SceneMesh, SceneParams, range_f32, smoothstep};
use crate::mesh::Material;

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

/// How [`bend_neck`](super::bend_neck) deforms the head's neck stub (head frame).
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

#[derive(Debug, Clone)]
pub(super) struct Kinematics {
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
    pub(super) fn draw(p: &SceneParams, axis: Vec3, pose: &HeadPose, seed: u64) -> Kinematics {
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

    pub(super) fn bend(&self, pose: &HeadPose, head: &[Vec3]) -> NeckBend {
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
    pub(super) fn cover_stub(&mut self, pose: &HeadPose, bend: &NeckBend, head: &[Vec3]) {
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

    pub(super) fn drawn(&self, triangles: usize) -> BodyDrawn {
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

pub(super) fn build_body(k: &Kinematics, out: &mut SceneMesh) {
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

#[cfg(test)]
mod tests {
    use super::super::test_support::{bent_scene, centroid, head, only, pose, posed, render};
    use super::super::{SceneMesh, build_scene};
    use super::*;
    use crate::raster::{NO_TRIANGLE, RenderTarget, triangle_normal};
    use crate::sample::Range;
    use glam::DVec3;
    use headpose_core::Intrinsics;

    /// Nearest point of segment `a`-`b` to `p`.
    fn nearest_on(a: Vec3, b: Vec3, p: Vec3) -> Vec3 {
        let ab = b - a;
        a + ab * ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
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
