//! The closed shapes the scene is assembled from (ellipsoids, boxes, tubes), each wound outwards
//! as the rasteriser's back-face culling expects.

use glam::{Mat3, Vec3};
use rand::Rng;

use super::SceneMesh;
use crate::mesh::Material;

/// Superellipse direction: `(cos, sin)` raised to `2/n` keeping signs (boxier for larger `n`).
pub(super) fn superellipse(phi: f32, n: f32) -> (f32, f32) {
    let (s, c) = phi.sin_cos();
    let e = 2.0 / n;
    (c.signum() * c.abs().powf(e), s.signum() * s.abs().powf(e))
}

/// A UV ellipsoid: `centre + axes * (unit sphere)`, `axes` right-handed.
#[allow(clippy::too_many_arguments)]
pub(super) fn ellipsoid<R: Rng>(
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
pub(super) fn cuboid(out: &mut SceneMesh, centre: Vec3, axes: Mat3, m: Material) {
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
pub(super) fn tube(
    out: &mut SceneMesh,
    a: Vec3,
    b: Vec3,
    ra: f32,
    rb: f32,
    around: usize,
    m: Material,
) {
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

#[cfg(test)]
mod tests {
    use super::super::test_support::centroid;
    use super::*;
    use crate::raster::triangle_normal;
    use glam::Quat;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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
}
