//! Accessories and occluders in front of the face: glasses, or a hand or a phone between the
//! camera and part of the face, as real frames have them and a pose estimator must see past.

use glam::{Mat3, Quat, Vec3};
use headpose_core::HeadPose;
use rand::Rng;
use serde::Serialize;

use super::primitives::{cuboid, ellipsoid, superellipse, tube};
use super::{SceneMesh, SceneParams};
use crate::mesh::Material;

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

pub(super) fn build_accessory<R: Rng>(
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
    use super::super::test_support::{centroid, face_pixels, head, only, pose, posed, render};
    use super::super::{SceneMesh, build_scene};
    use super::*;
    use crate::raster::triangle_normal;
    use glam::DVec3;
    use headpose_core::Intrinsics;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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
}
