//! The procedural head (`--meshes procedural`): a mesh built in code, needing no data at all.
//!
//! It is a fallback, clearly weaker than real meshes (the default, the compact ICT FaceKit): a smooth union of ellipsoids and capsules
//! (cranium, lower face, nose, brow ridge, ears, eyeballs in their sockets, neck) sampled along
//! rays from a centre into a latitude-longitude grid of about 30k triangles. Identities vary the
//! proportions; there are no expressions. The golden depth images and the sensor tests use it.

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::mesh::{Material, Mesh};

/// Proportions of one procedural person (mm, in a +y-up, face-towards-+z frame with the origin at
/// the eyeball midpoint; converted to the head frame at the end).
#[derive(Debug, Clone, Copy)]
struct Shape {
    cranium_c: Vec3,
    cranium_r: Vec3,
    face_c: Vec3,
    face_r: Vec3,
    nose_root: Vec3,
    nose_tip: Vec3,
    nose_r: f32,
    neck_r: f32,
    eye_dx: f32,
}

impl Shape {
    fn average() -> Shape {
        Shape {
            cranium_c: Vec3::new(0.0, 20.0, -70.0),
            cranium_r: Vec3::new(75.0, 95.0, 98.0),
            face_c: Vec3::new(0.0, -45.0, -35.0),
            face_r: Vec3::new(60.0, 80.0, 70.0),
            nose_root: Vec3::new(0.0, 2.0, 16.0),
            nose_tip: Vec3::new(0.0, -30.0, 40.0),
            nose_r: 8.0,
            neck_r: 55.0,
            eye_dx: 32.0,
        }
    }

    fn of_identity(identity: u32) -> Shape {
        let mut s = Shape::average();
        if identity == 0 {
            return s;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(
            0xDEF0_u64 ^ (identity as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let mut f = |spread: f32| 1.0 + rng.random_range(-spread..=spread);
        s.cranium_r *= Vec3::new(f(0.07), f(0.06), f(0.06));
        s.face_r *= Vec3::new(f(0.08), f(0.07), f(0.06));
        s.nose_tip = s.nose_root + (s.nose_tip - s.nose_root) * f(0.18);
        s.nose_r *= f(0.2);
        s.neck_r *= f(0.1);
        s.eye_dx *= f(0.05);
        s
    }
}

fn ellipsoid(p: Vec3, c: Vec3, r: Vec3) -> f32 {
    // A cheap, slightly conservative ellipsoid distance bound.
    let q = (p - c) / r;
    (q.length() - 1.0) * r.min_element()
}

fn capsule(p: Vec3, a: Vec3, b: Vec3, r: f32) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).length() - r
}

fn sphere(p: Vec3, c: Vec3, r: f32) -> f32 {
    (p - c).length() - r
}

fn smooth_union(a: f32, b: f32, k: f32) -> f32 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

fn smooth_subtract(a: f32, cut: f32, k: f32) -> f32 {
    -smooth_union(-a, cut, k)
}

/// Signed distance (bound) to the head, and which material is nearest.
fn sdf(s: &Shape, p: Vec3) -> (f32, Material) {
    let mut d = ellipsoid(p, s.cranium_c, s.cranium_r);
    d = smooth_union(d, ellipsoid(p, s.face_c, s.face_r), 25.0);
    d = smooth_union(d, capsule(p, s.nose_root, s.nose_tip, s.nose_r), 8.0);
    d = smooth_union(
        d,
        sphere(p, s.nose_tip + Vec3::new(0.0, -4.0, -10.0), s.nose_r * 1.6),
        6.0,
    );
    d = smooth_union(
        d,
        capsule(
            p,
            Vec3::new(-45.0, 20.0, 8.0),
            Vec3::new(45.0, 20.0, 8.0),
            9.0,
        ),
        12.0,
    );
    let neck = capsule(
        p,
        Vec3::new(0.0, -80.0, -75.0),
        Vec3::new(0.0, -195.0, -80.0),
        s.neck_r,
    );
    d = smooth_union(d, neck, 30.0);
    let chin = sphere(
        p,
        s.face_c + Vec3::new(0.0, -s.face_r.y * 0.85, s.face_r.z * 0.55),
        22.0,
    );
    d = smooth_union(d, chin, 15.0);
    for side in [-1.0f32, 1.0] {
        let ear = ellipsoid(
            p,
            Vec3::new(side * (s.cranium_r.x + 2.0), -5.0, -75.0),
            Vec3::new(9.0, 30.0, 17.0),
        );
        d = smooth_union(d, ear, 6.0);
        let socket = sphere(p, Vec3::new(side * s.eye_dx, 2.0, 20.0), 15.0);
        d = smooth_subtract(d, socket, 6.0);
    }
    let mut mat = Material::Skin;
    for side in [-1.0f32, 1.0] {
        let eye = sphere(p, Vec3::new(side * s.eye_dx, 0.0, 0.0), 12.0);
        if eye < d {
            d = eye;
            mat = Material::Eye;
        }
    }
    // The scalp above the hairline is marked as hair for the sensor model (no hair geometry).
    if mat == Material::Skin && p.y > 55.0 && (p.z < 0.0 || p.y > 80.0) {
        mat = Material::Hair;
    }
    (d, mat)
}

/// Grid resolution of the default head: latitudes x longitudes; 2 * (LAT - 1) * LON triangles.
pub const LAT: usize = 121;
pub const LON: usize = 128;

/// Build the default head of `identity` (0 is the average person), in the head frame.
pub fn build(identity: u32) -> Mesh {
    build_with(identity, LAT, LON)
}

/// The default head at another grid resolution (benchmarks of cost against triangle count).
pub fn build_with(identity: u32, lat: usize, lon: usize) -> Mesh {
    let (lat, lon) = (lat.max(3), lon.max(3));
    let s = Shape::of_identity(identity);
    let centre = Vec3::new(0.0, -20.0, -70.0);
    let mut positions = Vec::with_capacity(lat * lon);
    let mut mats = Vec::with_capacity(lat * lon);
    for i in 0..lat {
        // Latitude from straight up to straight down.
        let theta = std::f32::consts::PI * i as f32 / (lat - 1) as f32;
        for j in 0..lon {
            let phi = std::f32::consts::TAU * j as f32 / lon as f32;
            let dir = Vec3::new(
                theta.sin() * phi.sin(),
                theta.cos(),
                theta.sin() * phi.cos(),
            );
            // March in from outside: the outermost surface along the ray.
            let mut t = 320.0f32;
            let mut m = Material::Skin;
            for _ in 0..200 {
                let (d, mat) = sdf(&s, centre + dir * t);
                m = mat;
                if d < 0.02 {
                    break;
                }
                t -= d.max(0.05);
                if t <= 1.0 {
                    break;
                }
            }
            let p = centre + dir * t;
            positions.push(Vec3::new(p.x, -p.y, -p.z));
            mats.push(m);
        }
    }
    let mut triangles = Vec::with_capacity(2 * (lat - 1) * lon);
    let mut materials = Vec::with_capacity(2 * (lat - 1) * lon);
    let idx = |i: usize, j: usize| (i * lon + j % lon) as u32;
    let head_centre = Vec3::new(centre.x, -centre.y, -centre.z);
    for i in 0..lat - 1 {
        for j in 0..lon {
            let q = [idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)];
            for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                let [a, b, c] = t.map(|k| positions[k as usize]);
                let n = (b - a).cross(c - a);
                if n.length_squared() < 1e-12 {
                    continue; // collapsed at the poles
                }
                let out = n.dot((a + b + c) / 3.0 - head_centre) > 0.0;
                triangles.push(if out { t } else { [t[0], t[2], t[1]] });
                let m = [a, b, c].iter().zip(t).fold(Material::Skin, |acc, (_, k)| {
                    if mats[k as usize] == Material::Eye {
                        Material::Eye
                    } else if acc == Material::Skin {
                        mats[k as usize]
                    } else {
                        acc
                    }
                });
                materials.push(m);
            }
        }
    }
    Mesh {
        positions,
        triangles,
        materials,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_head_is_head_sized_and_faces_minus_z() {
        let m = build(0);
        assert!(
            m.triangles.len() > 29_000 && m.triangles.len() < 32_000,
            "{}",
            m.triangles.len()
        );
        m.validate(std::path::Path::new("default")).unwrap();
        let (lo, hi) = m.bounds();
        let size = hi - lo;
        assert!(size.x > 140.0 && size.x < 200.0, "width {size}");
        assert!(size.y > 280.0 && size.y < 380.0, "height with neck {size}");
        // The nose is the most forward point (most negative z), near x = 0, below the eyes.
        let nose = m
            .positions
            .iter()
            .min_by(|a, b| a.z.total_cmp(&b.z))
            .unwrap();
        assert!(
            nose.x.abs() < 5.0 && nose.y > 10.0 && nose.y < 45.0 && nose.z < -35.0,
            "{nose}"
        );
        assert!(m.materials.contains(&Material::Eye) && m.materials.contains(&Material::Hair));
    }

    #[test]
    fn identities_differ_but_are_deterministic() {
        let a = build(7);
        let b = build(7);
        let c = build(8);
        assert_eq!(a.positions, b.positions);
        assert_ne!(a.positions, c.positions);
    }
}
