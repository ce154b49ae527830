//! A CPU z-buffer rasteriser for depth.
//!
//! Pure function of (camera-frame vertices, triangles, intrinsics) into a [`RenderTarget`]: planar
//! depth z in mm, and the index of the visible triangle per pixel (from which the sensor model
//! derives normals and materials only where it needs them).
//!
//! - Pixel centres sit at integer coordinates (OpenCV / Biwi convention: `u = fx X/Z + cx`).
//! - Vertices snap to 1/256 px; edge functions are exact 64-bit integers, so triangles sharing an
//!   edge never leave cracks and never both cover a pixel (top-left fill rule).
//! - Depth is perspective-correct: 1/z is affine in screen space, interpolated and z-tested.

use glam::Vec3;
use headpose_core::Intrinsics;

const SUB_BITS: u32 = 8;
const SUB: i64 = 1 << SUB_BITS;
/// Triangles with a vertex nearer than this (mm) are dropped rather than clipped: heads are
/// never this close to a depth camera.
pub const NEAR_MM: f32 = 10.0;
/// Sentinel of [`RenderTarget::tri`] for pixels no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Which triangles to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Culling {
    /// Draw only triangles whose counter-clockwise-from-outside side faces the camera.
    BackFaces,
    /// Draw both sides (meshes with unreliable winding); about twice the work.
    None,
}

/// Depth and triangle-id buffers, reused across frames.
#[derive(Debug, Clone)]
pub struct RenderTarget {
    pub width: u32,
    pub height: u32,
    /// 1/z in 1/mm, 0 where empty (larger is nearer, so the z-test is a plain `>`).
    inv_z: Vec<f32>,
    /// Visible triangle index per pixel, [`NO_TRIANGLE`] where empty.
    pub tri: Vec<u32>,
    /// Inclusive pixel bounds written since the last clear (x0, y0, x1, y1), for cheap clears.
    dirty: Option<(u32, u32, u32, u32)>,
    scratch: Vec<(i64, i64, f32)>,
}

impl RenderTarget {
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        RenderTarget {
            width,
            height,
            inv_z: vec![0.0; n],
            tri: vec![NO_TRIANGLE; n],
            dirty: None,
            scratch: Vec::new(),
        }
    }

    /// Reset to empty, touching only the pixels written since the last clear.
    pub fn clear(&mut self) {
        if let Some((x0, y0, x1, y1)) = self.dirty.take() {
            for y in y0..=y1 {
                let r = (y * self.width) as usize;
                self.inv_z[r + x0 as usize..=r + x1 as usize].fill(0.0);
                self.tri[r + x0 as usize..=r + x1 as usize].fill(NO_TRIANGLE);
            }
        }
    }

    /// Bounds of the covered pixels (x0, y0, x1, y1), inclusive; `None` when nothing was drawn.
    pub fn bounds(&self) -> Option<(u32, u32, u32, u32)> {
        self.dirty
    }

    /// Planar depth at pixel index `i` in mm, 0 where empty.
    #[inline]
    pub fn depth_at(&self, i: usize) -> f32 {
        let v = self.inv_z[i];
        if v > 0.0 { 1.0 / v } else { 0.0 }
    }

    /// The 1/z buffer (1/mm, 0 where empty), row-major.
    #[inline]
    pub fn inv_z(&self) -> &[f32] {
        &self.inv_z
    }

    /// The whole depth buffer in mm, 0 where empty.
    pub fn depth_mm(&self) -> Vec<f32> {
        (0..self.inv_z.len()).map(|i| self.depth_at(i)).collect()
    }

    /// Overwrite with a render made elsewhere (the wgpu renderer): `height` rows of `stride`
    /// values each (the first `width` used) of planar depth in mm and triangle indices
    /// ([`NO_TRIANGLE`] where empty).
    #[cfg(feature = "wgpu")]
    pub(crate) fn load(&mut self, depth_mm: &[f32], tri: &[u32], stride: usize) {
        let (w, h) = (self.width as usize, self.height as usize);
        debug_assert!(stride >= w && depth_mm.len() >= stride * h && tri.len() >= stride * h);
        let mut dirty: Option<(u32, u32, u32, u32)> = None;
        for y in 0..h {
            let (src, dst) = (y * stride, y * w);
            let (mut x0, mut x1) = (usize::MAX, 0);
            for x in 0..w {
                let (t, z) = (tri[src + x], depth_mm[src + x]);
                let hit = t != NO_TRIANGLE && z > 0.0;
                self.tri[dst + x] = if hit { t } else { NO_TRIANGLE };
                self.inv_z[dst + x] = if hit { 1.0 / z } else { 0.0 };
                if hit {
                    x0 = x0.min(x);
                    x1 = x;
                }
            }
            if x0 <= x1 {
                let (x0, x1, y) = (x0 as u32, x1 as u32, y as u32);
                dirty =
                    Some(dirty.map_or((x0, y, x1, y), |(a, b, c, _)| (a.min(x0), b, c.max(x1), y)));
            }
        }
        self.dirty = dirty;
    }
}

/// Counts of what happened to the triangles, for tests and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RasterStats {
    pub drawn: usize,
    pub culled: usize,
    pub clipped: usize,
}

/// Rasterise `triangles` of `verts` (camera frame, mm) with intrinsics `k` into `target`, on top of
/// what it already holds (call [`RenderTarget::clear`] between frames).
pub fn rasterize(
    verts: &[Vec3],
    triangles: &[[u32; 3]],
    k: &Intrinsics,
    culling: Culling,
    target: &mut RenderTarget,
) -> RasterStats {
    assert_eq!(
        (target.width, target.height),
        (k.width, k.height),
        "render target and intrinsics sizes differ"
    );
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    let limit = 1.0e7f32;
    let mut proj = std::mem::take(&mut target.scratch);
    proj.clear();
    proj.extend(verts.iter().map(|p| {
        if p.z < NEAR_MM {
            return (i64::MIN, 0, 0.0);
        }
        let iz = 1.0 / p.z;
        let u = (fx * p.x * iz + cx).clamp(-limit, limit);
        let v = (fy * p.y * iz + cy).clamp(-limit, limit);
        (round_i64(u * SUB as f32), round_i64(v * SUB as f32), iz)
    }));
    let (w, h) = (target.width as i64, target.height as i64);
    let mut stats = RasterStats::default();
    let mut dirty = target
        .dirty
        .map(|(a, b, c, d)| (a as i64, b as i64, c as i64, d as i64));
    for (t, tri) in triangles.iter().enumerate() {
        let a = proj[tri[0] as usize];
        let mut b = proj[tri[1] as usize];
        let mut c = proj[tri[2] as usize];
        if a.0 == i64::MIN || b.0 == i64::MIN || c.0 == i64::MIN {
            stats.clipped += 1;
            continue;
        }
        let mut area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        // With y down, a triangle counter-clockwise seen from outside that faces the camera has a
        // negative signed area here (its outward normal points at the camera).
        if area >= 0 {
            if area == 0 || culling == Culling::BackFaces {
                stats.culled += 1;
                continue;
            }
        } else {
            std::mem::swap(&mut b, &mut c);
            area = -area;
        }
        // Pixel bounds (centres at integer coordinates), clamped to the image.
        let min_x = ((a.0.min(b.0).min(c.0) + SUB - 1) >> SUB_BITS).max(0);
        let max_x = (a.0.max(b.0).max(c.0) >> SUB_BITS).min(w - 1);
        let min_y = ((a.1.min(b.1).min(c.1) + SUB - 1) >> SUB_BITS).max(0);
        let max_y = (a.1.max(b.1).max(c.1) >> SUB_BITS).min(h - 1);
        if min_x > max_x || min_y > max_y {
            stats.culled += 1;
            continue;
        }
        stats.drawn += 1;
        // Edge e(v0 -> v1)(p) = (v1 - v0) x (p - v0); inside when all three are >= 0 (after the
        // fill-rule bias, which makes the shared edge belong to exactly one triangle).
        let edge = |v0: (i64, i64, f32), v1: (i64, i64, f32)| {
            let (dx, dy) = (v1.0 - v0.0, v1.1 - v0.1);
            let top_left = dy < 0 || (dy == 0 && dx > 0);
            let px = min_x << SUB_BITS;
            let py = min_y << SUB_BITS;
            let e0 = dx * (py - v0.1) - dy * (px - v0.0) + if top_left { 0 } else { -1 };
            (e0, -dy * SUB, dx * SUB)
        };
        let (e_bc, sx_bc, sy_bc) = edge(b, c); // weight of a
        let (e_ca, sx_ca, sy_ca) = edge(c, a); // weight of b
        let (e_ab, sx_ab, sy_ab) = edge(a, b); // weight of c
        let inv_area = 1.0 / area as f32;
        let (za, zb, zc) = (a.2 * inv_area, b.2 * inv_area, c.2 * inv_area);
        let (mut r_bc, mut r_ca, mut r_ab) = (e_bc, e_ca, e_ab);
        let mut hit = false;
        for y in min_y..=max_y {
            let (mut w0, mut w1, mut w2) = (r_bc, r_ca, r_ab);
            let span = (y * w + min_x) as usize..=(y * w + max_x) as usize;
            let (zrow, trow) = (&mut target.inv_z[span.clone()], &mut target.tri[span]);
            for (zp, tp) in zrow.iter_mut().zip(trow.iter_mut()) {
                if (w0 | w1 | w2) >= 0 {
                    // The bias only decides ownership of exact-edge pixels: undo it for depth.
                    let iz = w0 as f32 * za + w1 as f32 * zb + w2 as f32 * zc;
                    if iz > *zp {
                        *zp = iz;
                        *tp = t as u32;
                        hit = true;
                    }
                }
                w0 += sx_bc;
                w1 += sx_ca;
                w2 += sx_ab;
            }
            r_bc += sy_bc;
            r_ca += sy_ca;
            r_ab += sy_ab;
        }
        if hit {
            dirty = Some(match dirty {
                None => (min_x, min_y, max_x, max_y),
                Some((x0, y0, x1, y1)) => {
                    (x0.min(min_x), y0.min(min_y), x1.max(max_x), y1.max(max_y))
                }
            });
        }
    }
    target.dirty = dirty.map(|(a, b, c, d)| (a as u32, b as u32, c as u32, d as u32));
    target.scratch = proj;
    stats
}

/// `v.round() as i64` (half away from zero) without the `roundf` call where `v` is small enough
/// for an exact integer and fractional split.
#[inline]
fn round_i64(v: f32) -> i64 {
    if v.abs() < 4_194_304.0 {
        let i = v as i32;
        let f = v - i as f32;
        (i + (f >= 0.5) as i32 - (f <= -0.5) as i32) as i64
    } else {
        v.round() as i64
    }
}

/// Unit normal of triangle `t` (outward for counter-clockwise-from-outside winding).
#[inline]
pub fn triangle_normal(verts: &[Vec3], tri: &[u32; 3]) -> Vec3 {
    let (a, b, c) = (
        verts[tri[0] as usize],
        verts[tri[1] as usize],
        verts[tri[2] as usize],
    );
    (b - a).cross(c - a).normalize_or_zero()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn small_k(w: u32, h: u32) -> Intrinsics {
        Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: (w as f64 - 1.0) / 2.0,
            cy: (h as f64 - 1.0) / 2.0,
            width: w,
            height: h,
        }
    }

    /// A camera-facing quad (two triangles) spanning x0..x1, y0..y1 at depth z (camera frame).
    fn quad(x0: f32, y0: f32, x1: f32, y1: f32, z: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let v = vec![
            Vec3::new(x0, y0, z),
            Vec3::new(x1, y0, z),
            Vec3::new(x1, y1, z),
            Vec3::new(x0, y1, z),
        ];
        // Facing the camera: counter-clockwise seen from -z, i.e. normal (0, 0, -1).
        let n = (v[2] - v[0]).cross(v[1] - v[0]);
        assert!(n.z < 0.0);
        (v, vec![[0, 2, 1], [0, 3, 2]])
    }

    #[test]
    fn plane_at_known_depth_renders_exactly_and_without_cracks() {
        let k = small_k(64, 48);
        let mut t = RenderTarget::new(64, 48);
        let (v, tris) = quad(-1000.0, -1000.0, 1000.0, 1000.0, 1000.0);
        let s = rasterize(&v, &tris, &k, Culling::BackFaces, &mut t);
        assert_eq!(s.drawn, 2);
        for i in 0..64 * 48 {
            assert!(
                (t.depth_at(i) - 1000.0).abs() < 1e-3,
                "pixel {i}: {}",
                t.depth_at(i)
            );
        }
        // Back side is culled.
        let flipped: Vec<[u32; 3]> = tris.iter().map(|t| [t[0], t[2], t[1]]).collect();
        let mut t2 = RenderTarget::new(64, 48);
        assert_eq!(
            rasterize(&v, &flipped, &k, Culling::BackFaces, &mut t2).drawn,
            0
        );
        assert_eq!(rasterize(&v, &flipped, &k, Culling::None, &mut t2).drawn, 2);
    }

    #[test]
    fn top_left_rule_owns_left_and_top_edges_only() {
        // A square whose edges pass exactly through pixel centres 10 and 20 (x and y).
        let k = small_k(32, 32);
        let z = 100.0;
        let to_cam = |px: f32| (px - 15.5) * z / 100.0;
        let (v, tris) = quad(to_cam(10.0), to_cam(10.0), to_cam(20.0), to_cam(20.0), z);
        let mut t = RenderTarget::new(32, 32);
        rasterize(&v, &tris, &k, Culling::BackFaces, &mut t);
        let covered = |x: usize, y: usize| t.tri[y * 32 + x] != NO_TRIANGLE;
        assert!(covered(10, 10) && covered(10, 15) && covered(15, 10));
        assert!(!covered(20, 15) && !covered(15, 20) && !covered(20, 20));
        let count = (0..32 * 32).filter(|&i| t.tri[i] != NO_TRIANGLE).count();
        assert_eq!(count, 100);
    }

    #[test]
    fn perspective_correct_depth_on_a_slanted_plane() {
        // Plane z = 1000 + 0.5 x (camera frame). Every rendered pixel's ray must meet it exactly.
        let k = small_k(80, 60);
        let v = vec![
            Vec3::new(-800.0, -800.0, 600.0),
            Vec3::new(800.0, -800.0, 1400.0),
            Vec3::new(800.0, 800.0, 1400.0),
            Vec3::new(-800.0, 800.0, 600.0),
        ];
        let mut t = RenderTarget::new(80, 60);
        rasterize(&v, &[[0, 2, 1], [0, 3, 2]], &k, Culling::None, &mut t);
        let mut n = 0;
        for y in 0..60 {
            for x in 0..80 {
                let z = t.depth_at(y * 80 + x) as f64;
                if z == 0.0 {
                    continue;
                }
                let p = k.backproject(x as f64, y as f64, z);
                // Vertices snap to 1/256 px, which tilts the plane by a few hundredths of a mm at most.
                assert!((p.z - (1000.0 + 0.5 * p.x)).abs() < 0.05, "({x},{y}) {z}");
                n += 1;
            }
        }
        assert!(n > 1000);
    }

    #[test]
    fn nearer_surface_wins() {
        let k = small_k(32, 32);
        let (mut v, mut tris) = quad(-50.0, -50.0, 50.0, 50.0, 500.0);
        let (v2, t2) = quad(-10.0, -10.0, 10.0, 10.0, 300.0);
        tris.extend(t2.iter().map(|t| t.map(|i| i + 4)));
        v.extend(v2);
        let mut t = RenderTarget::new(32, 32);
        rasterize(&v, &tris, &k, Culling::BackFaces, &mut t);
        let centre = 16 * 32 + 16;
        assert!((t.depth_at(centre) - 300.0).abs() < 1e-3);
        assert!((t.depth_at(8 * 32 + 8) - 500.0).abs() < 1e-3);
        assert_eq!(t.tri[32 + 1], NO_TRIANGLE);
        t.clear();
        assert!(t.tri.iter().all(|&x| x == NO_TRIANGLE) && t.depth_mm().iter().all(|&z| z == 0.0));
    }

    /// The smallest height (px) of triangle `t` projected on the screen: under half a pixel,
    /// the face is seen edge-on.
    fn screen_height_px(v: &[Vec3], t: &[u32; 3], k: &Intrinsics) -> f32 {
        let p = t.map(|i| {
            let q = v[i as usize];
            glam::Vec2::new(
                k.fx as f32 * q.x / q.z + k.cx as f32,
                k.fy as f32 * q.y / q.z + k.cy as f32,
            )
        });
        let area2 = (p[1] - p[0]).perp_dot(p[2] - p[0]).abs();
        let longest = (p[1] - p[0])
            .length()
            .max((p[2] - p[1]).length())
            .max((p[0] - p[2]).length());
        area2 / longest
    }

    /// A cube of half-size `s` at centre `c`, outward counter-clockwise winding.
    fn cube(c: Vec3, s: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut v = Vec::new();
        for i in 0..8 {
            let sx = if i & 1 == 0 { -s } else { s };
            let sy = if i & 2 == 0 { -s } else { s };
            let sz = if i & 4 == 0 { -s } else { s };
            v.push(c + Vec3::new(sx, sy, sz));
        }
        let quads = [
            [0, 2, 3, 1], // -z
            [4, 5, 7, 6], // +z
            [0, 1, 5, 4], // -y
            [2, 6, 7, 3], // +y
            [0, 4, 6, 2], // -x
            [1, 3, 7, 5], // +x
        ];
        let mut tris = Vec::new();
        for q in quads {
            tris.push([q[0], q[1], q[2]]);
            tris.push([q[0], q[2], q[3]]);
        }
        for t in &tris {
            let n = triangle_normal(&v, t);
            let centroid = (v[t[0] as usize] + v[t[1] as usize] + v[t[2] as usize]) / 3.0;
            assert!(n.dot(centroid - c) > 0.0, "cube winding must face out");
        }
        (v, tris)
    }

    proptest! {
        #[test]
        fn cube_silhouette_is_its_projected_hull(
            x in -60.0f32..60.0, y in -60.0f32..60.0, z in 400.0f32..900.0, s in 20.0f32..60.0,
        ) {
            let k = small_k(96, 72);
            let (v, tris) = cube(Vec3::new(x, y, z), s);
            let mut cull = RenderTarget::new(96, 72);
            let mut both = RenderTarget::new(96, 72);
            rasterize(&v, &tris, &k, Culling::BackFaces, &mut cull);
            rasterize(&v, &tris, &k, Culling::None, &mut both);
            // Culling never changes what is visible on a closed mesh (back faces may only own
            // exact-edge pixels of the silhouette).
            for i in 0..96 * 72 {
                if cull.tri[i] != NO_TRIANGLE {
                    prop_assert!(both.tri[i] != NO_TRIANGLE);
                    let (dc, db) = (cull.depth_at(i), both.depth_at(i));
                    // Two-sided rendering z-tests a superset of the triangles.
                    prop_assert!(db <= dc + 1e-3, "two-sided depth {db} behind culled {dc}");
                    // Elsewhere the two agree, except on grazing faces: the 1/256 px vertex
                    // snap tilts a face a few hundredths of a pixel wide by millimetres, so
                    // the far face it meets may win there.
                    let grazing = screen_height_px(&v, &tris[cull.tri[i] as usize], &k) < 0.5;
                    prop_assert!(grazing || (dc - db).abs() < 0.05, "culled {dc} two-sided {db}");
                }
            }
            // The axis-aligned cube's silhouette: the union of its near face (z - s) and far face
            // (z + s) projections; pixels clearly inside it are covered, clearly outside are not.
            for py in 0..72 {
                for px in 0..96 {
                    let inside_face = |zf: f32, margin: f32| {
                        let u0 = 100.0 * (x - s) / zf + 47.5;
                        let u1 = 100.0 * (x + s) / zf + 47.5;
                        let v0 = 100.0 * (y - s) / zf + 35.5;
                        let v1 = 100.0 * (y + s) / zf + 35.5;
                        (px as f32) > u0 + margin && (px as f32) < u1 - margin
                            && (py as f32) > v0 + margin && (py as f32) < v1 - margin
                    };
                    let covered = cull.tri[py * 96 + px] != NO_TRIANGLE;
                    if inside_face(z - s, 0.01) {
                        prop_assert!(covered, "hole at ({px},{py})");
                        let d = cull.depth_at(py * 96 + px);
                        prop_assert!((d - (z - s)).abs() < 0.01, "near face depth {d}");
                    }
                    let outside_hull = !inside_face(z - s, -1.01) && !inside_face(z + s, -1.01);
                    if outside_hull && !covered_between(px, py, x, y, z, s) {
                        prop_assert!(!covered, "spill at ({px},{py})");
                    }
                }
            }
        }

        #[test]
        fn shared_edges_are_covered_exactly_once(
            pts in proptest::collection::vec((0.0f32..40.0, 0.0f32..30.0), 3..12),
        ) {
            // A fan around a centre: neighbouring triangles share edges; with two-sided
            // rendering every pixel inside the fan is covered by exactly one triangle.
            let k = small_k(40, 30);
            let z = 100.0;
            let mut ang: Vec<f32> = pts.iter().map(|(u, v)| (v - 15.0).atan2(u - 20.0)).collect();
            ang.sort_by(f32::total_cmp);
            ang.dedup_by(|a, b| (*a - *b).abs() < 1e-3);
            prop_assume!(ang.len() >= 3);
            // A fan is a partition only if no angular gap reaches half a turn.
            let gaps = ang.windows(2).map(|w| w[1] - w[0]).chain([ang[0] + std::f32::consts::TAU - ang[ang.len() - 1]]);
            prop_assume!(gaps.fold(0.0f32, f32::max) < 3.0);
            let mut v = vec![Vec3::new(0.2, 0.1, z)];
            for a in &ang {
                v.push(Vec3::new(a.cos() * 14.0, a.sin() * 11.0, z));
            }
            let n = ang.len() as u32;
            let mut counts = vec![0u32; 40 * 30];
            for i in 0..n {
                let tri = [0, 1 + i, 1 + (i + 1) % n];
                let mut t = RenderTarget::new(40, 30);
                rasterize(&v, &[tri], &k, Culling::None, &mut t);
                for (c, &id) in counts.iter_mut().zip(&t.tri) {
                    *c += (id != NO_TRIANGLE) as u32;
                }
            }
            prop_assert!(counts.iter().all(|&c| c <= 1), "a pixel was drawn twice");
            // Pixels around the fan's centre are inside and must be covered (no cracks).
            let mut whole = RenderTarget::new(40, 30);
            let tris: Vec<[u32; 3]> = (0..n).map(|i| [0, 1 + i, 1 + (i + 1) % n]).collect();
            rasterize(&v, &tris, &k, Culling::None, &mut whole);
            for (i, &c) in counts.iter().enumerate() {
                prop_assert_eq!(c == 1, whole.tri[i] != NO_TRIANGLE);
            }
        }
    }

    /// Between the near and far face projections the side faces may cover pixels; the hull of
    /// both squares bounds them.
    fn covered_between(px: usize, py: usize, x: f32, y: f32, z: f32, s: f32) -> bool {
        let (mut u0, mut u1, mut v0, mut v1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for zf in [z - s, z + s] {
            u0 = u0.min(100.0 * (x - s) / zf + 47.5);
            u1 = u1.max(100.0 * (x + s) / zf + 47.5);
            v0 = v0.min(100.0 * (y - s) / zf + 35.5);
            v1 = v1.max(100.0 * (y + s) / zf + 35.5);
        }
        (px as f32) > u0 - 1.0
            && (px as f32) < u1 + 1.0
            && (py as f32) > v0 - 1.0
            && (py as f32) < v1 + 1.0
    }
}
