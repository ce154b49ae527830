//! Kinect v1 stages 0, 1 and 3: what the projector lights and the camera sees of each pixel
//! (depth, normal, material, incidence), the projector's shadow, and raw disparity. It is the
//! costliest per-pixel work of the model, so it skips the lit wall that needs none, and a test
//! holds it to the plain whole-row passes it replaced.

use glam::Vec3;
use headpose_core::kinect::{self, raw_shift as kinect_raw};

use super::{INVALID, KinectV1Drawn, TAP_GRAZING, TAP_NEAR, TAP_SURFACE, Tap, V1Work, WALL_TAP};
use crate::mesh::Material;
use crate::raster::{NO_TRIANGLE, RenderTarget, triangle_normal};
use crate::sensor::{Region, SceneView, refill, sized};

/// What stage 0 reads in every row of a frame, computed once (and the work buffers sized) for
/// [`v1_surfaces`] and the whole-row version its test compares against.
struct V1Frame<'a> {
    t: &'a RenderTarget,
    iw: usize,
    w: usize,
    fy: f32,
    cy: f32,
    wall_z: f32,
    wall_k: f32,
    doff: f32,
    c: f32,
    /// Grazing-angle dropout (radians): probability 0 below `a0`, rising to 1 over `ramp`.
    a0: f32,
    cos_a0: f32,
    ramp: f32,
    th_max: f32,
    bl: f32,
    z_min: f64,
    inv_z: &'a [f32],
}

impl<'a> V1Frame<'a> {
    fn new(view: &SceneView<'a>, d: &KinectV1Drawn, r: &Region, wk: &mut V1Work) -> Self {
        let t = view.target;
        let n = r.len();
        let (fx, fy, cx, cy) = (
            view.k.fx as f32,
            view.k.fy as f32,
            view.k.cx as f32,
            view.k.cy as f32,
        );
        sized(&mut wk.taps, n);
        sized(&mut wk.kraw, n);
        wk.spans.clear();
        let rows = &mut wk.rows;
        rows.resize(r.w);
        for x in 0..r.w {
            rows.xf[x] = (x + r.x0) as f32;
            rows.ray_x[x] = (rows.xf[x] - cx) / fx;
        }
        let (a0, a1) = (
            d.angle_start_deg.to_radians() as f32,
            d.angle_end_deg.to_radians() as f32,
        );
        V1Frame {
            t,
            iw: t.width as usize,
            w: r.w,
            fy,
            cy,
            wall_z: d.wall_mm as f32,
            wall_k: kinect_raw(d.wall_mm) as f32,
            doff: kinect::DOFF as f32,
            c: kinect::C as f32,
            a0,
            cos_a0: a0.cos(),
            ramp: (a1 - a0).max(1e-3),
            th_max: 89f32.to_radians(),
            bl: d.baseline_mm as f32,
            z_min: d.z_min_mm,
            inv_z: t.inv_z(),
        }
    }
}

/// Stage 0: depth, owner (person or wall), incidence cosine and material per pixel; stage 1:
/// projector shadow, by a right-to-left row scan (kinect.md 1.5); stage 3: raw disparity.
#[inline(never)]
pub(super) fn v1_surfaces(
    view: &SceneView,
    d: &KinectV1Drawn,
    fb32: f32,
    r: &Region,
    wk: &mut V1Work,
) {
    let V1Frame {
        t,
        iw,
        w,
        fy,
        cy,
        wall_z,
        wall_k,
        doff,
        c,
        a0,
        cos_a0,
        ramp,
        th_max,
        bl,
        z_min,
        inv_z,
    } = V1Frame::new(view, d, r, wk);
    let rows = &mut wk.rows;
    for y in 0..r.h {
        let gy = y + r.y0;
        let g0 = gy * iw + r.x0;
        let tri = &t.tri[g0..g0 + w];
        let inv = &inv_z[g0..g0 + w];
        let li0 = y * w;
        // Every row buffer sliced to the row's length, so the loops below vectorise.
        let (xf, ray_x) = (&rows.xf[..w], &rows.ray_x[..w]);
        let (z, xp, kz) = (&mut rows.z[..w], &mut rows.xp[..w], &mut rows.kz[..w]);
        let (nx, ny, nz) = (&mut rows.nx[..w], &mut rows.ny[..w], &mut rows.nz[..w]);
        let (cos, acos) = (&mut rows.cos[..w], &mut rows.acos[..w]);
        let (g, pr) = (&mut rows.g[..w], &mut rows.pr[..w]);
        // The row's surface pixels lie in `sl..=sr`. Everything right of `sr` is lit wall (the
        // wall's projector position grows with x, so nothing to its right can shadow it), and
        // so is everything left of the first lit wall pixel left of `sl`: those pixels need no
        // per-pixel work, and skipping them gives exactly what the full passes give.
        let kraw = &mut wk.kraw[li0..li0 + w];
        let taps = &mut wk.taps[li0..li0 + w];
        let Some(sl) = tri.iter().position(|&t| t != NO_TRIANGLE) else {
            kraw.fill(wall_k);
            taps.fill(WALL_TAP);
            wk.spans.push((w, 0));
            continue;
        };
        let sr = tri.iter().rposition(|&t| t != NO_TRIANGLE).unwrap_or(sl);
        let e = sr + 1;
        // Depth, projector-side position and raw disparity up to the last surface pixel
        // (vectorised).
        let (tri, inv) = (&tri[..e], &inv[..e]);
        let (xf, z, xp, kz) = (&xf[..e], &mut z[..e], &mut xp[..e], &mut kz[..e]);
        for x in 0..e {
            let surf = tri[x] != NO_TRIANGLE;
            // `RenderTarget::depth_at`.
            let zs = if inv[x] > 0.0 { 1.0 / inv[x] } else { 0.0 };
            let zi = if surf { zs } else { wall_z };
            z[x] = zi;
            xp[x] = xf[x] - fb32 / zi;
            kz[x] = doff - c / zi;
        }
        // The shadow scan: a pixel is lit when nothing to its right projects left of it. Right
        // of `sr` every pixel is lit wall and the running minimum is the wall's position at
        // `sr + 1` (computed as the pass above would).
        kraw[e..].fill(wall_k);
        let mut m = if e < w {
            rows.xf[e] - fb32 / wall_z
        } else {
            f32::INFINITY
        };
        let (mut lo, mut hi) = (w, 0);
        for x in (0..e).rev() {
            let wall = tri[x] == NO_TRIANGLE;
            if xp[x] < m {
                m = xp[x];
                kraw[x] = if wall { wall_k } else { kz[x] };
                if x < sl {
                    // Lit wall left of every surface: so is the rest of the row.
                    kraw[..x].fill(wall_k);
                    break;
                }
            } else {
                kraw[x] = INVALID;
            }
            if !wall || kraw[x] != wall_k {
                lo = x;
                hi = hi.max(x);
            }
        }
        wk.spans.push((lo, hi));
        // Normals: neighbouring pixels mostly share a triangle, so one normal a run.
        let mut last = NO_TRIANGLE;
        let mut nrm = Vec3::ZERO;
        let (tri, z) = (&tri[sl..], &z[sl..]);
        let (ray_x, nx, ny, nz) = (
            &ray_x[sl..e],
            &mut nx[sl..e],
            &mut ny[sl..e],
            &mut nz[sl..e],
        );
        let (cos, acos, g, pr) = (
            &mut cos[sl..e],
            &mut acos[sl..e],
            &mut g[sl..e],
            &mut pr[sl..e],
        );
        let cosp = &mut rows.cosp[sl..e];
        let ns = e - sl;
        for x in 0..ns {
            let ti = tri[x];
            if ti != NO_TRIANGLE && ti != last {
                last = ti;
                nrm = triangle_normal(view.verts_cam, &view.triangles[ti as usize]);
            }
            (nx[x], ny[x], nz[x]) = (nrm.x, nrm.y, nrm.z);
        }
        // Incidence cosine, `(-n . ray / |ray|).clamp(0, 1)` as glam computes it, of the camera
        // ray (the [NIL] noise term) and of the projector ray (vectorised). Stage 6's grazing
        // dropout uses the projector's: the pattern stretches and thins where the projector's
        // light grazes the surface (kinect.md 1.5), and with the projector 75 mm to the right the
        // right-hand flank of a near surface is lit about 5 degrees less obliquely than the
        // camera sees it, the left-hand flank more (up to its shadow). With the camera's angle
        // the right-hand limbs of faces, ears and hair lost pixels to the ramp, which left gaps
        // right of near steps (a shadow asymmetry of 0.11 against Biwi's 0.98).
        let ry = (gy as f32 - cy) / fy;
        for x in 0..ns {
            let ray = Vec3::new(ray_x[x], ry, 1.0);
            let n = Vec3::new(nx[x], ny[x], nz[x]);
            cos[x] = (-n.dot(ray) / ray.length()).clamp(0.0, 1.0);
            let pray = Vec3::new(ray_x[x] * z[x] - bl, ry * z[x], z[x]);
            cosp[x] = (-n.dot(pray) / pray.length()).clamp(0.0, 1.0);
        }
        // The camera's angle, where the noise term needs it (libm).
        for x in 0..ns {
            if tri[x] != NO_TRIANGLE && cos[x] <= 0.995 {
                acos[x] = cos[x].acos();
            }
        }
        // Noise gain g = 1 + [NIL]'s grazing-angle term 1e-4 theta^2 / (pi/2 - theta)^2 (m,
        // theta capped at 89 degrees, 0 below 5.7) / (sqrt(z) base(z)) (vectorised), then the
        // grazing ramp in the projector's angle where it starts. Values at wall pixels are never
        // read.
        for x in 0..ns {
            let th = acos[x].min(th_max);
            let q = std::f32::consts::FRAC_PI_2 - th;
            let term = if cos[x] > 0.995 {
                0.0
            } else {
                1e-4 * th * th / (q * q)
            };
            let zm = z[x] * 1e-3;
            let base = 0.0012 + 0.0019 * (zm - 0.4) * (zm - 0.4);
            g[x] = 1.0 + term / (zm.sqrt() * base);
        }
        for x in 0..ns {
            pr[x] = if tri[x] != NO_TRIANGLE && cosp[x] < cos_a0 {
                ((cosp[x].acos() - a0) / ramp).clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
        taps[..sl].fill(WALL_TAP);
        taps[e..].fill(WALL_TAP);
        let taps = &mut taps[sl..e];
        let mut last = NO_TRIANGLE;
        let mut mat = Material::Other;
        for x in 0..ns {
            let ti = tri[x];
            if ti == NO_TRIANGLE {
                taps[x] = WALL_TAP;
                continue;
            }
            if ti != last {
                last = ti;
                mat = view.materials[ti as usize];
            }
            let mut bits = TAP_SURFACE;
            if (z[x] as f64) < z_min {
                bits |= TAP_NEAR;
            }
            let grazing = cosp[x] < cos_a0;
            if grazing {
                bits |= TAP_GRAZING;
            }
            taps[x] = Tap {
                g: g[x],
                pr: if grazing { pr[x] } else { 0.0 },
                bits,
                mat,
            };
        }
    }
}

/// Row buffers of [`v1_surfaces`].
#[derive(Default)]
pub(super) struct RowWork {
    xf: Vec<f32>,
    ray_x: Vec<f32>,
    z: Vec<f32>,
    xp: Vec<f32>,
    kz: Vec<f32>,
    nx: Vec<f32>,
    ny: Vec<f32>,
    nz: Vec<f32>,
    cos: Vec<f32>,
    cosp: Vec<f32>,
    acos: Vec<f32>,
    g: Vec<f32>,
    pr: Vec<f32>,
}

impl RowWork {
    fn resize(&mut self, w: usize) {
        for v in [
            &mut self.xf,
            &mut self.ray_x,
            &mut self.z,
            &mut self.xp,
            &mut self.kz,
            &mut self.nx,
            &mut self.ny,
            &mut self.nz,
            &mut self.cos,
            &mut self.cosp,
            &mut self.acos,
            &mut self.g,
            &mut self.pr,
        ] {
            refill(v, w, 0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::KinectV1;
    use headpose_core::Intrinsics;

    /// Stage 0 as it was before it skipped lit wall: every per-pixel pass over whole rows.
    fn v1_surfaces_full(
        view: &SceneView,
        d: &KinectV1Drawn,
        fb32: f32,
        r: &Region,
        wk: &mut V1Work,
    ) {
        let V1Frame {
            t,
            iw,
            w,
            fy,
            cy,
            wall_z,
            wall_k,
            doff,
            c,
            a0,
            cos_a0,
            ramp,
            th_max,
            bl,
            z_min,
            inv_z,
        } = V1Frame::new(view, d, r, wk);
        let rows = &mut wk.rows;
        for y in 0..r.h {
            let gy = y + r.y0;
            let g0 = gy * iw + r.x0;
            let tri = &t.tri[g0..g0 + w];
            let inv = &inv_z[g0..g0 + w];
            let li0 = y * w;
            // Every row buffer sliced to the row's length, so the loops below vectorise.
            let (xf, ray_x) = (&rows.xf[..w], &rows.ray_x[..w]);
            let (z, xp, kz) = (&mut rows.z[..w], &mut rows.xp[..w], &mut rows.kz[..w]);
            let (nx, ny, nz) = (&mut rows.nx[..w], &mut rows.ny[..w], &mut rows.nz[..w]);
            let (cos, acos) = (&mut rows.cos[..w], &mut rows.acos[..w]);
            let (g, pr) = (&mut rows.g[..w], &mut rows.pr[..w]);
            // Depth, projector-side position and raw disparity, every pixel (vectorised).
            for x in 0..w {
                let surf = tri[x] != NO_TRIANGLE;
                // `RenderTarget::depth_at`.
                let zs = if inv[x] > 0.0 { 1.0 / inv[x] } else { 0.0 };
                let zi = if surf { zs } else { wall_z };
                z[x] = zi;
                xp[x] = xf[x] - fb32 / zi;
                kz[x] = doff - c / zi;
            }
            // The shadow scan: a pixel is lit when nothing to its right projects left of it.
            let kraw = &mut wk.kraw[li0..li0 + w];
            let mut m = f32::INFINITY;
            let (mut lo, mut hi) = (w, 0);
            let mut any_surface = false;
            for x in (0..w).rev() {
                let wall = tri[x] == NO_TRIANGLE;
                if xp[x] < m {
                    m = xp[x];
                    kraw[x] = if wall { wall_k } else { kz[x] };
                } else {
                    kraw[x] = INVALID;
                }
                if !wall || kraw[x] != wall_k {
                    lo = x;
                    hi = hi.max(x);
                }
                any_surface |= !wall;
            }
            wk.spans.push((lo, hi));
            if !any_surface {
                wk.taps[li0..li0 + w].fill(WALL_TAP);
                continue;
            }
            // Normals: neighbouring pixels mostly share a triangle, so one normal a run.
            let mut last = NO_TRIANGLE;
            let mut nrm = Vec3::ZERO;
            for x in 0..w {
                let ti = tri[x];
                if ti != NO_TRIANGLE && ti != last {
                    last = ti;
                    nrm = triangle_normal(view.verts_cam, &view.triangles[ti as usize]);
                }
                (nx[x], ny[x], nz[x]) = (nrm.x, nrm.y, nrm.z);
            }
            // Incidence cosine, `(-n . ray / |ray|).clamp(0, 1)` as glam computes it (vectorised).
            let ry = (gy as f32 - cy) / fy;
            let mut cosp = vec![0f32; w];
            for x in 0..w {
                let ray = Vec3::new(ray_x[x], ry, 1.0);
                let n = Vec3::new(nx[x], ny[x], nz[x]);
                cos[x] = (-n.dot(ray) / ray.length()).clamp(0.0, 1.0);
                let pray = Vec3::new(ray_x[x] * z[x] - bl, ry * z[x], z[x]);
                cosp[x] = (-n.dot(pray) / pray.length()).clamp(0.0, 1.0);
            }
            // The camera's angle, where the noise term needs it (libm).
            for x in 0..w {
                if tri[x] != NO_TRIANGLE && cos[x] <= 0.995 {
                    acos[x] = cos[x].acos();
                }
            }
            // Noise gain g = 1 + [NIL]'s grazing-angle term 1e-4 theta^2 / (pi/2 - theta)^2 (m,
            // theta capped at 89 degrees, 0 below 5.7) / (sqrt(z) base(z)), and the grazing ramp
            // (vectorised).
            for x in 0..w {
                let th = acos[x].min(th_max);
                let q = std::f32::consts::FRAC_PI_2 - th;
                let term = if cos[x] > 0.995 {
                    0.0
                } else {
                    1e-4 * th * th / (q * q)
                };
                let zm = z[x] * 1e-3;
                let base = 0.0012 + 0.0019 * (zm - 0.4) * (zm - 0.4);
                g[x] = 1.0 + term / (zm.sqrt() * base);
                pr[x] = if tri[x] != NO_TRIANGLE && cosp[x] < cos_a0 {
                    ((cosp[x].acos() - a0) / ramp).clamp(0.0, 1.0)
                } else {
                    0.0
                };
            }
            let taps = &mut wk.taps[li0..li0 + w];
            let mut last = NO_TRIANGLE;
            let mut mat = Material::Other;
            for x in 0..w {
                let ti = tri[x];
                if ti == NO_TRIANGLE {
                    taps[x] = WALL_TAP;
                    continue;
                }
                if ti != last {
                    last = ti;
                    mat = view.materials[ti as usize];
                }
                let mut bits = TAP_SURFACE;
                if (z[x] as f64) < z_min {
                    bits |= TAP_NEAR;
                }
                let grazing = cosp[x] < cos_a0;
                if grazing {
                    bits |= TAP_GRAZING;
                }
                taps[x] = Tap {
                    g: g[x],
                    pr: if grazing { pr[x] } else { 0.0 },
                    bits,
                    mat,
                };
            }
        }
    }

    fn same_taps(a: &Tap, b: &Tap) -> bool {
        a.g.to_bits() == b.g.to_bits()
            && a.pr.to_bits() == b.pr.to_bits()
            && a.bits == b.bits
            && a.mat == b.mat
    }

    #[test]
    fn surfaces_on_the_row_spans_equal_the_full_rows() {
        use crate::frame::pose_vertices;
        use crate::raster::{Culling, rasterize};
        use headpose_core::{EulerDeg, HeadPose};
        let k = Intrinsics::KINECT_V1;
        let head = crate::default_head::build(3);
        // Two heads side by side (wall between surfaces in a row), one cut by the image's
        // right edge, one at the left edge; turned so that shadows and grazing pixels occur.
        let placements = [
            (
                EulerDeg {
                    pitch: 10.0,
                    yaw: -40.0,
                    roll: 5.0,
                },
                glam::DVec3::new(-160.0, 0.0, 900.0),
            ),
            (
                EulerDeg {
                    pitch: -15.0,
                    yaw: 60.0,
                    roll: 0.0,
                },
                glam::DVec3::new(170.0, 40.0, 1200.0),
            ),
            (
                EulerDeg {
                    pitch: 0.0,
                    yaw: 85.0,
                    roll: 0.0,
                },
                glam::DVec3::new(560.0, -60.0, 1000.0),
            ),
            (
                EulerDeg {
                    pitch: 0.0,
                    yaw: 0.0,
                    roll: 20.0,
                },
                glam::DVec3::new(-520.0, 80.0, 1100.0),
            ),
        ];
        let (mut verts, mut tris, mut mats) = (Vec::new(), Vec::new(), Vec::new());
        for (e, c) in placements {
            let mut cam = Vec::new();
            pose_vertices(&HeadPose::from_euler(e, c), &head.positions, &mut cam);
            let base = verts.len() as u32;
            verts.extend(cam);
            tris.extend(head.triangles.iter().map(|t| t.map(|i| i + base)));
            mats.extend_from_slice(&head.materials);
        }
        let mut target = RenderTarget::new(k.width, k.height);
        rasterize(&verts, &tris, &k, Culling::BackFaces, &mut target);
        let view = SceneView {
            target: &target,
            verts_cam: &verts,
            triangles: &tris,
            materials: &mats,
            k: &k,
        };
        let bounds = target.bounds().expect("drawn");
        let (iw, ih) = (k.width as usize, k.height as usize);
        for params in [KinectV1::default(), KinectV1::randomised()] {
            for seed in 0..3 {
                let d = params.draw(seed);
                let fb = k.fx * d.baseline_mm;
                for r in [
                    Region::around(bounds, 11, 40, iw, ih),
                    Region::around(bounds, 0, 0, iw, ih),
                    Region {
                        x0: 0,
                        y0: 0,
                        w: iw,
                        h: ih,
                    },
                ] {
                    let (mut a, mut b) = (V1Work::default(), V1Work::default());
                    v1_surfaces(&view, &d, fb as f32, &r, &mut a);
                    v1_surfaces_full(&view, &d, fb as f32, &r, &mut b);
                    assert_eq!(a.spans, b.spans);
                    let n = r.len();
                    for i in 0..n {
                        assert_eq!(a.kraw[i].to_bits(), b.kraw[i].to_bits(), "kraw at {i}");
                        assert!(same_taps(&a.taps[i], &b.taps[i]), "tap at {i}");
                    }
                }
            }
        }
    }
}
