//! Kinect v2 time of flight: depth from the phase of the returned light, so its errors are
//! those of mixed and weak returns (flying pixels, multipath, signal-dependent noise), not the
//! shadows and disparity steps of Kinect v1.

use glam::Vec3;
use headpose_core::DepthImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::blobs::{BlobDropout, grow_blobs};
use super::noise::{FastRng, correlated_noise};
use super::{Region, SceneView};
use crate::mesh::Material;
use crate::raster::{NO_TRIANGLE, triangle_normal};
use crate::sample::{Range, stage_seed};

/// Kinect v2 (time of flight) parameters, each a per-frame range like [`KinectV1`]'s. There is no
/// projector shadow and no disparity table: depth is measured per pixel from the phase of the
/// returned light, so the errors are mixed ("flying") pixels across depth edges, noise that
/// grows with depth and with falling signal (dark materials, grazing angles), multipath bias in
/// concave places, and dropouts where the signal is too weak. Output is whole millimetres.
///
/// The defaults are commonly quoted Kinect v2 figures (kinect.md 1.6, [SLK], [WS]: about 1-2 mm
/// noise at 1 m, 0.5-4.5 m range), not fitted to real v2 frames (none are available here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KinectV2 {
    /// Depth noise standard deviation (mm) `noise_base_mm + noise_per_m_mm * z[m]` for a frontal
    /// surface of reflectivity 0.5, divided by the square root of the relative signal
    /// (reflectivity / 0.5 * cos(incidence)), at most 5 times larger.
    pub noise_base_mm: Range,
    pub noise_per_m_mm: Range,
    /// Spatial correlation of the noise (px; 0 = independent pixels).
    pub noise_corr_px: Range,
    /// Infrared reflectivity (0..1) by material; "other" covers the background and accessories.
    pub reflect_skin: Range,
    pub reflect_hair: Range,
    pub reflect_eye: Range,
    pub reflect_glasses: Range,
    pub reflect_cloth: Range,
    pub reflect_other: Range,
    /// Weak-signal dropout: the signal is reflectivity * cos(incidence) / z[m]^2; a pixel is lost
    /// with probability 1 below `amp_drop_lo`, falling linearly to 0 at `amp_drop_hi`.
    pub amp_drop_lo: Range,
    pub amp_drop_hi: Range,
    /// Flying pixels: a pixel whose 4-neighbour differs by more than `flying_step_mm` mixes the two
    /// returns with probability `flying_prob` (a share up to `flying_max_mix` of the other side,
    /// weighted by signal); the sensor's own edge filter removes a share `flying_invalid` of them.
    pub flying_step_mm: Range,
    pub flying_prob: Range,
    pub flying_max_mix: Range,
    pub flying_invalid: Range,
    /// Multipath: depth bias `multipath_gain * max(0, z - mean z)` over a `multipath_window_px`
    /// window of surface pixels (concave places read too far), capped at `multipath_max_mm`; a
    /// pixel at the cap is lost with probability `multipath_drop` (less in proportion below it).
    pub multipath_gain: Range,
    pub multipath_max_mm: Range,
    pub multipath_window_px: u32,
    pub multipath_drop: Range,
    /// Blob dropout by material.
    #[serde(flatten)]
    pub blobs: BlobDropout,
    /// Valid depth range (mm).
    pub z_min_mm: Range,
    pub z_max_mm: Range,
    /// Depth of the background wall seen around the person (mm); pixels mixing with it are kept
    /// only if they read at least `cut_margin_mm` nearer than it (a depth-threshold cut).
    pub wall_mm: Range,
    pub cut_margin_mm: f64,
}

impl Default for KinectV2 {
    fn default() -> Self {
        let v = |x: f64| Range::new(x, x);
        KinectV2 {
            noise_base_mm: v(0.5),
            noise_per_m_mm: v(1.0),
            noise_corr_px: v(0.0),
            reflect_skin: v(0.5),
            reflect_hair: v(0.15),
            reflect_eye: v(0.4),
            reflect_glasses: v(0.1),
            reflect_cloth: v(0.4),
            reflect_other: v(0.6),
            amp_drop_lo: v(0.01),
            amp_drop_hi: v(0.03),
            flying_step_mm: v(30.0),
            flying_prob: v(0.7),
            flying_max_mix: v(0.5),
            flying_invalid: v(0.3),
            multipath_gain: v(0.05),
            multipath_max_mm: v(10.0),
            multipath_window_px: 15,
            multipath_drop: v(0.2),
            blobs: BlobDropout {
                dropout_hair: v(0.002),
                dropout_eye: v(0.005),
                dropout_glasses: v(0.3),
                dropout_skin: v(0.0),
                blob_median_px: 3.0,
                blob_log_sd: 1.0,
                blob_max_px: 100,
            },
            z_min_mm: v(500.0),
            z_max_mm: v(4500.0),
            wall_mm: Range::new(1500.0, 3500.0),
            cut_margin_mm: 100.0,
        }
    }
}

impl KinectV2 {
    /// Domain-randomisation ranges around the defaults.
    pub fn randomised() -> Self {
        KinectV2 {
            noise_base_mm: Range::new(0.3, 1.0),
            noise_per_m_mm: Range::new(0.5, 2.0),
            noise_corr_px: Range::new(0.0, 1.0),
            reflect_skin: Range::new(0.35, 0.65),
            reflect_hair: Range::new(0.05, 0.4),
            reflect_eye: Range::new(0.25, 0.5),
            reflect_glasses: Range::new(0.02, 0.3),
            reflect_cloth: Range::new(0.1, 0.8),
            reflect_other: Range::new(0.3, 0.9),
            amp_drop_lo: Range::new(0.005, 0.02),
            amp_drop_hi: Range::new(0.02, 0.05),
            flying_step_mm: Range::new(20.0, 60.0),
            flying_prob: Range::new(0.4, 1.0),
            flying_max_mix: Range::new(0.3, 0.5),
            flying_invalid: Range::new(0.0, 0.6),
            multipath_gain: Range::new(0.0, 0.1),
            multipath_max_mm: Range::new(5.0, 20.0),
            multipath_drop: Range::new(0.0, 0.5),
            blobs: BlobDropout {
                dropout_hair: Range::new(0.0, 0.01),
                dropout_eye: Range::new(0.0, 0.02),
                dropout_glasses: Range::new(0.1, 0.8),
                dropout_skin: Range::new(0.0, 0.0005),
                ..KinectV2::default().blobs
            },
            z_min_mm: Range::new(450.0, 550.0),
            z_max_mm: Range::new(4000.0, 4500.0),
            ..KinectV2::default()
        }
    }

    pub(super) fn draw(&self, seed: u64) -> KinectV2Drawn {
        let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 0));
        let mut s = |r: &Range| r.sample(&mut rng);
        let noise_base_mm = s(&self.noise_base_mm);
        let noise_per_m_mm = s(&self.noise_per_m_mm);
        let noise_corr_px = s(&self.noise_corr_px);
        let reflect = [
            s(&self.reflect_skin),
            s(&self.reflect_eye),
            s(&self.reflect_hair),
            s(&self.reflect_glasses),
            s(&self.reflect_cloth),
            s(&self.reflect_other),
        ];
        let amp_drop_lo = s(&self.amp_drop_lo);
        let amp_drop_hi = s(&self.amp_drop_hi).max(amp_drop_lo);
        let flying_step_mm = s(&self.flying_step_mm);
        let flying_prob = s(&self.flying_prob);
        let flying_max_mix = s(&self.flying_max_mix);
        let flying_invalid = s(&self.flying_invalid);
        let multipath_gain = s(&self.multipath_gain);
        let multipath_max_mm = s(&self.multipath_max_mm);
        let multipath_drop = s(&self.multipath_drop);
        let z_min_mm = s(&self.z_min_mm);
        let z_max_mm = s(&self.z_max_mm);
        let wall_mm = s(&self.wall_mm);
        KinectV2Drawn {
            noise_base_mm,
            noise_per_m_mm,
            noise_corr_px,
            reflect,
            amp_drop_lo,
            amp_drop_hi,
            flying_step_mm,
            flying_prob,
            flying_max_mix,
            flying_invalid,
            multipath_gain,
            multipath_max_mm,
            multipath_drop,
            dropout: self.blobs.draw(&mut rng),
            z_min_mm,
            z_max_mm,
            wall_mm,
        }
    }
}

/// The Kinect v2 values of one frame, recorded in its label.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KinectV2Drawn {
    pub noise_base_mm: f64,
    pub noise_per_m_mm: f64,
    pub noise_corr_px: f64,
    /// Reflectivity of skin, eye, hair, glasses, cloth, other.
    pub reflect: [f64; 6],
    pub amp_drop_lo: f64,
    pub amp_drop_hi: f64,
    pub flying_step_mm: f64,
    pub flying_prob: f64,
    pub flying_max_mix: f64,
    pub flying_invalid: f64,
    pub multipath_gain: f64,
    pub multipath_max_mm: f64,
    pub multipath_drop: f64,
    /// Blob seed probabilities for skin, eye, hair, glasses.
    pub dropout: [f64; 4],
    pub z_min_mm: f64,
    pub z_max_mm: f64,
    pub wall_mm: f64,
}

/// Owner of a pixel: a rendered surface (kept), or the implicit wall behind it (sensed, then
/// cut by depth at stage 6).
const SURFACE: u8 = 1;
const WALL: u8 = 0;

/// Index of a material in [`KinectV2Drawn::reflect`].
fn reflect_index(m: Material) -> usize {
    match m {
        Material::Skin => 0,
        Material::Eye => 1,
        Material::Hair => 2,
        Material::Glasses => 3,
        Material::Cloth => 4,
        Material::Other => 5,
    }
}

/// Kinect v2 time of flight: stage 0 surfaces (as Kinect v1's), 1 flying pixels, 2 multipath
/// bias and its dropout, 3 noise, 4 weak-signal dropout, 5 material blobs, 6 whole millimetres,
/// range and the depth cut of the background wall. Stage `s` draws from `stage_seed(seed, 10 + s)`
/// (blobs from 17), so no stream is shared with Kinect v1's.
pub(super) fn kinect_v2(
    view: &SceneView,
    p: &KinectV2,
    d: &KinectV2Drawn,
    seed: u64,
) -> DepthImage {
    let t = view.target;
    let (iw, ih) = (t.width as usize, t.height as usize);
    let mut out = DepthImage::new(t.width, t.height);
    let Some((bx0, by0, bx1, by1)) = t.bounds() else {
        return out;
    };
    let r = Region::around(
        (bx0, by0, bx1, by1),
        p.multipath_window_px as usize / 2 + 2,
        0,
        iw,
        ih,
    );
    let n = r.len();
    let (fx, fy, cx, cy) = (
        view.k.fx as f32,
        view.k.fy as f32,
        view.k.cx as f32,
        view.k.cy as f32,
    );

    // Stage 0: depth, owner, incidence cosine, material and reflectivity per pixel.
    let wall = d.wall_mm as f32;
    let mut z = vec![wall; n];
    let mut owner = vec![WALL; n];
    let mut cos_t = vec![1f32; n];
    let mut mat = vec![Material::Other; n];
    for y in 0..r.h {
        let gy = y + r.y0;
        for x in 0..r.w {
            let gx = x + r.x0;
            let gi = gy * iw + gx;
            let tri = t.tri[gi];
            if tri == NO_TRIANGLE {
                continue;
            }
            let li = y * r.w + x;
            z[li] = t.depth_at(gi);
            owner[li] = SURFACE;
            let nrm = triangle_normal(view.verts_cam, &view.triangles[tri as usize]);
            let ray = Vec3::new((gx as f32 - cx) / fx, (gy as f32 - cy) / fy, 1.0);
            cos_t[li] = (-nrm.dot(ray) / ray.length()).clamp(0.0, 1.0);
            mat[li] = view.materials[tri as usize];
        }
    }
    let rho: Vec<f32> = mat
        .iter()
        .map(|&m| d.reflect[reflect_index(m)] as f32)
        .collect();

    // Stage 1: flying pixels. Across a depth step a pixel's footprint sees both surfaces and the
    // phase mixes the two returns, weighted by their signal (reflectivity / z^2): the reading
    // lands between them. `with_wall`: the reading involves the background wall; `seen`: it
    // involves a rendered surface.
    let mut rng = FastRng::new(stage_seed(seed, 11));
    let mut zm = z.clone();
    let mut with_wall: Vec<bool> = owner.iter().map(|&o| o == WALL).collect();
    let mut seen: Vec<bool> = owner.iter().map(|&o| o == SURFACE).collect();
    let mut dropped = vec![false; n];
    let step = d.flying_step_mm as f32;
    let (fly_p, fly_mix, fly_inv) = (
        d.flying_prob as f32,
        d.flying_max_mix as f32,
        d.flying_invalid as f32,
    );
    for y in 0..r.h {
        for x in 0..r.w {
            let li = y * r.w + x;
            let mut best = None;
            let mut best_dz = step;
            let neighbours = [
                (x > 0).then(|| li - 1),
                (x + 1 < r.w).then(|| li + 1),
                (y > 0).then(|| li - r.w),
                (y + 1 < r.h).then(|| li + r.w),
            ];
            for j in neighbours.into_iter().flatten() {
                let dz = (z[j] - z[li]).abs();
                if dz > best_dz {
                    best_dz = dz;
                    best = Some(j);
                }
            }
            let Some(j) = best else {
                continue;
            };
            if rng.uniform() >= fly_p {
                continue;
            }
            let share = rng.uniform() * fly_mix;
            let a_own = (1.0 - share) * rho[li] / (z[li] * z[li]);
            let a_other = share * rho[j] / (z[j] * z[j]);
            if a_own + a_other > 0.0 {
                zm[li] = (a_own * z[li] + a_other * z[j]) / (a_own + a_other);
            }
            with_wall[li] |= owner[j] == WALL;
            seen[li] |= owner[j] == SURFACE;
            if rng.uniform() < fly_inv {
                dropped[li] = true;
            }
        }
    }

    // Stage 2: multipath. Light scattered from nearby surfaces arrives late, so places nearer
    // surfaces surround (concave corners, the neck under the chin) read too far.
    let mut rng = FastRng::new(stage_seed(seed, 12));
    let win = p.multipath_window_px.max(1) as usize | 1;
    let mean = box_mean(&r, &z, &owner, win);
    let (mp_gain, mp_max, mp_drop) = (
        d.multipath_gain as f32,
        d.multipath_max_mm as f32,
        d.multipath_drop as f32,
    );
    if mp_gain > 0.0 && mp_max > 0.0 {
        for li in 0..n {
            if owner[li] != SURFACE || mean[li] <= 0.0 {
                continue;
            }
            let bias = (mp_gain * (z[li] - mean[li])).clamp(0.0, mp_max);
            if bias <= 0.0 {
                continue;
            }
            zm[li] += bias;
            if rng.uniform() < mp_drop * bias / mp_max {
                dropped[li] = true;
            }
        }
    }

    // Stage 3: noise, growing with depth and with falling signal.
    let noise = correlated_noise(&r, d.noise_corr_px as f32, stage_seed(seed, 13));
    let (nb, nz) = (d.noise_base_mm as f32, d.noise_per_m_mm as f32);
    for li in 0..n {
        let rel = (rho[li] / 0.5 * cos_t[li]).max(0.04);
        zm[li] += (nb + nz * zm[li] * 1e-3) / rel.sqrt() * noise[li];
    }

    // Stage 4: weak-signal dropout (dark materials, grazing angles, distance).
    let mut rng = FastRng::new(stage_seed(seed, 14));
    let (lo, hi) = (d.amp_drop_lo as f32, d.amp_drop_hi as f32);
    for li in 0..n {
        let zz = z[li] * 1e-3;
        let a = rho[li] * cos_t[li] / (zz * zz);
        let pr = if a >= hi {
            0.0
        } else if hi > lo {
            ((hi - a) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        if pr > 0.0 && rng.uniform() < pr {
            dropped[li] = true;
        }
    }

    // Stage 5: material blob dropout (shared with Kinect v1).
    let mut rng = FastRng::new(stage_seed(seed, 17));
    grow_blobs(
        &r,
        &vec![(0, r.w); r.h],
        |li| (owner[li] == SURFACE).then(|| mat[li]),
        &p.blobs,
        d.dropout,
        &mut rng,
        &mut dropped,
        &mut Vec::new(),
    );

    // Stage 6: whole millimetres, range limits, and the depth cut that removes the wall.
    let cut = wall - p.cut_margin_mm as f32;
    let (z_lo, z_hi) = (d.z_min_mm as f32, d.z_max_mm as f32);
    for y in 0..r.h {
        let row = (y + r.y0) * iw + r.x0;
        for x in 0..r.w {
            let li = y * r.w + x;
            if dropped[li] || !seen[li] || (with_wall[li] && zm[li] >= cut) {
                continue;
            }
            let zq = zm[li].round();
            if zq >= z_lo && zq <= z_hi && zq < 65_535.0 {
                out.data[row + x] = zq as u16;
            }
        }
    }
    out
}

/// Mean of `z` over the surface pixels of the `win` x `win` window around each pixel (0 where
/// the window holds none).
fn box_mean(r: &Region, z: &[f32], owner: &[u8], win: usize) -> Vec<f32> {
    let (w, h) = (r.w, r.h);
    let mut sum = vec![0f64; (w + 1) * (h + 1)];
    let mut cnt = vec![0u32; (w + 1) * (h + 1)];
    for y in 0..h {
        let (mut rs, mut rc) = (0f64, 0u32);
        for x in 0..w {
            if owner[y * w + x] == SURFACE {
                rs += z[y * w + x] as f64;
                rc += 1;
            }
            sum[(y + 1) * (w + 1) + x + 1] = sum[y * (w + 1) + x + 1] + rs;
            cnt[(y + 1) * (w + 1) + x + 1] = cnt[y * (w + 1) + x + 1] + rc;
        }
    }
    let half = win / 2;
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(half), (y + half + 1).min(h));
        for x in 0..w {
            let (xa, xb) = (x.saturating_sub(half), (x + half + 1).min(w));
            let at = |yy: usize, xx: usize| yy * (w + 1) + xx;
            let c = cnt[at(yb, xb)] + cnt[at(ya, xa)] - cnt[at(ya, xb)] - cnt[at(yb, xa)];
            if c > 0 {
                let s = sum[at(yb, xb)] + sum[at(ya, xa)] - sum[at(ya, xb)] - sum[at(yb, xa)];
                out[y * w + x] = (s / c as f64) as f32;
            }
        }
    }
    out
}
