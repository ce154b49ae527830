//! Kinect v1 structured light, the sensor of Biwi: the staged pipeline of
//! `../shared/reference/kinect.md` Part 2, in raw disparity units (1/8 px) so that the z^2 noise
//! growth comes for free and every output lands on the OpenNI depth table.
//!
//! The stages with most code have their own files: stage 0-1 and 3 ([`surfaces`]: depth, normals,
//! projector shadow, raw disparity), stage 2 ([`jitter`]), stages 5-6 ([`dropout`]: window
//! validity and grazing angles); the rest (noise, blobs, quantisation) runs here.

use headpose_core::DepthImage;
use headpose_core::kinect::{self, raw_shift as kinect_raw};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::blobs::{BlobDropout, grow_blobs};
use super::noise::{FastRng, NoiseWork};
use super::{Region, SceneView};
use crate::mesh::Material;
use crate::sample::{Range, stage_seed};

mod dropout;
mod jitter;
mod surfaces;

use dropout::{v1_grazing, v1_windows};
use jitter::{JitterWork, v1_jitter};
use surfaces::{RowWork, v1_surfaces};

/// Depth (mm) of raw shift `k` on the OpenNI table (`headpose_core::kinect`).
fn kinect_table_depth(k: i32) -> Option<u16> {
    u16::try_from(k).ok().and_then(kinect::openni_depth)
}

/// Kinect v1 parameters, each as a per-frame range (a single value when min == max). Defaults
/// are kinect.md Part 2's; `randomised()` widens them to its domain-randomisation ranges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KinectV1 {
    /// Projector-camera baseline (mm); projector at image-right, so shadows fall left of edges.
    pub baseline_mm: Range,
    /// Lateral jitter of the sampling position (px, standard deviation).
    pub jitter_px: Range,
    /// Disparity noise (raw units, standard deviation) and its spatial correlation (px).
    pub noise_k: Range,
    pub noise_corr_px: Range,
    /// Spatial correlation of the lateral jitter (px): the offsets are drawn on a grid of this
    /// spacing and interpolated between its nodes, as neighbouring 9x9 correlation windows share
    /// most of their pixels and so their lateral error; below 1, an independent offset per pixel.
    #[serde(default = "default_jitter_corr")]
    pub jitter_corr_px: Range,
    /// Correlation window (px, odd), the invalid share above which a window fails, and the
    /// spread of raw disparity (raw units) above which the far side of an edge fails.
    pub window_px: u32,
    pub window_invalid_share: Range,
    pub window_spread_k: Range,
    /// Grazing-angle dropout: probability 0 below `angle_start_deg`, 1 at `angle_end_deg`.
    pub angle_start_deg: Range,
    pub angle_end_deg: Range,
    /// Blob dropout by material (stage 7).
    #[serde(flatten)]
    pub blobs: BlobDropout,
    /// Nearest valid depth (mm).
    pub z_min_mm: Range,
    /// Depth of the background wall seen (and then removed) around the person, mm.
    pub wall_mm: Range,
}

fn default_jitter_corr() -> Range {
    Range::new(JITTER_CORR_PX, JITTER_CORR_PX)
}

/// Default grid spacing of the lateral jitter (px), [`KinectV1::jitter_corr_px`].
const JITTER_CORR_PX: f64 = 5.0;

/// Defaults: kinect.md Part 2's stages; their values fitted against the three Biwi
/// fixture frames with `gen stats` (ICT heads at matched pose, distance and image position), as
/// Part 2 intends ("the defaults are meant to reproduce Part 4"): a local search over the twelve
/// free values, scored on all 61 statistics of 40 frames of seed 0, with the material seed rates
/// held at physical floors (hair 0.005, eye 0.02, skin 2e-4: real holes cluster there), rounded,
/// then checked on 60 frames of seeds 7 and 11 it had not seen (42 -> 51 of 61 ok on seed 7).
/// What moved: grazing dropout 78..89 -> 82..84.5 degrees (the real contours lose few pixels but
/// keep the steep ones' jumps), window invalid-share limit 0.5 -> 0.2 with the disparity-spread
/// limit 16 -> 24 raw (an erosion of holes and contours, not of slopes), lateral jitter 0.5 ->
/// 0.4 px on a 5 px grid, smaller material blobs (median 1.5 px, log-sd 0.6: the real blobs are
/// mostly 1-4 px) from fewer seeds (skin 5e-4 -> 2.5e-4, hair 0.01 -> 0.005). What the fit
/// cannot reach is geometric: the shadows beside ears and long hair (see the README).
impl Default for KinectV1 {
    fn default() -> Self {
        let v = |x: f64| Range::new(x, x);
        KinectV1 {
            baseline_mm: v(75.0),
            jitter_px: v(0.4),
            noise_k: v(0.35),
            noise_corr_px: v(1.5),
            jitter_corr_px: v(JITTER_CORR_PX),
            window_px: 9,
            window_invalid_share: v(0.2),
            window_spread_k: v(24.0),
            angle_start_deg: v(82.0),
            angle_end_deg: v(84.5),
            blobs: BlobDropout {
                dropout_hair: v(0.005),
                dropout_eye: v(0.02),
                dropout_glasses: v(0.6),
                dropout_skin: v(0.00025),
                blob_median_px: 1.5,
                blob_log_sd: 0.6,
                blob_max_px: 160,
            },
            z_min_mm: v(500.0),
            wall_mm: Range::new(1500.0, 3500.0),
        }
    }
}

impl KinectV1 {
    /// Part 2's per-frame randomisation ranges (domain randomisation), but for the window's
    /// spread limit: 8..32 raw around the fitted default of 24 (Part 2's 4..16 lies below it).
    pub fn randomised() -> Self {
        KinectV1 {
            baseline_mm: Range::new(73.0, 77.0),
            jitter_px: Range::new(0.3, 0.8),
            noise_k: Range::new(0.3, 0.8),
            noise_corr_px: Range::new(1.0, 2.5),
            window_invalid_share: Range::new(0.1, 0.3),
            window_spread_k: Range::new(8.0, 32.0),
            angle_start_deg: Range::new(60.0, 72.0),
            angle_end_deg: Range::new(80.0, 88.0),
            blobs: BlobDropout {
                dropout_hair: Range::new(0.0, 0.05),
                dropout_eye: Range::new(0.0, 0.3),
                dropout_glasses: Range::new(0.2, 1.0),
                dropout_skin: Range::new(0.0, 0.002),
                ..KinectV1::default().blobs
            },
            z_min_mm: Range::new(450.0, 550.0),
            ..KinectV1::default()
        }
    }

    pub(super) fn draw(&self, seed: u64) -> KinectV1Drawn {
        let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 0));
        KinectV1Drawn {
            baseline_mm: self.baseline_mm.sample(&mut rng),
            jitter_px: self.jitter_px.sample(&mut rng),
            noise_k: self.noise_k.sample(&mut rng),
            noise_corr_px: self.noise_corr_px.sample(&mut rng),
            window_invalid_share: self.window_invalid_share.sample(&mut rng),
            window_spread_k: self.window_spread_k.sample(&mut rng),
            angle_start_deg: self.angle_start_deg.sample(&mut rng),
            angle_end_deg: self.angle_end_deg.sample(&mut rng),
            dropout: self.blobs.draw(&mut rng),
            z_min_mm: self.z_min_mm.sample(&mut rng),
            wall_mm: self.wall_mm.sample(&mut rng),
            // Drawn last, so the draws before it are what they were before it existed.
            jitter_corr_px: self.jitter_corr_px.sample(&mut rng),
        }
    }
}

/// The values of one frame, recorded in its label.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KinectV1Drawn {
    pub baseline_mm: f64,
    pub jitter_px: f64,
    pub noise_k: f64,
    pub noise_corr_px: f64,
    pub window_invalid_share: f64,
    pub window_spread_k: f64,
    pub angle_start_deg: f64,
    pub angle_end_deg: f64,
    /// Seed probabilities for skin, eye, hair, glasses.
    pub dropout: [f64; 4],
    pub z_min_mm: f64,
    pub wall_mm: f64,
    pub jitter_corr_px: f64,
}

const INVALID: f32 = f32::NEG_INFINITY;
/// Raw-disparity difference between neighbours that counts as a depth step (about 14 mm at 0.9 m;
/// a surface would need to be steeper than about 84 degrees to reach it continuously).
const STEP_K: f32 = 6.0;

/// What the later stages need of a pixel's surface, decided once per source pixel in stage 0 and
/// carried by the jitter from the nearest tap (so the jitter moves one small record, not four
/// buffers, and the per-pixel maths runs once per pixel).
#[derive(Debug, Clone, Copy)]
struct Tap {
    /// Stage 4's noise gain g = sigma(z, theta) / sigma(z, 0) (1 on the wall).
    g: f32,
    /// Stage 6's grazing-dropout probability (where `GRAZING` is set).
    pr: f32,
    /// `TAP_SURFACE`, `TAP_NEAR`, `TAP_GRAZING`.
    bits: u8,
    mat: Material,
}

/// A rendered surface (kept), not the implicit wall.
const TAP_SURFACE: u8 = 1;
/// Nearer than the sensor's minimum depth.
const TAP_NEAR: u8 = 2;
/// Lit more steeply than the start of the grazing-angle ramp: a stage 6 candidate.
const TAP_GRAZING: u8 = 4;
const WALL_TAP: Tap = Tap {
    g: 1.0,
    pr: 0.0,
    bits: 0,
    mat: Material::Other,
};

impl Default for Tap {
    fn default() -> Self {
        WALL_TAP
    }
}

impl Tap {
    #[inline]
    fn surface(&self) -> bool {
        self.bits & TAP_SURFACE != 0
    }
}

/// Per-thread working buffers of the Kinect v1 model, reused from frame to frame (the model
/// allocates nothing per frame once they have grown to the largest region seen).
#[derive(Default)]
struct V1Work {
    /// Stage 0/1: raw disparity (after the shadow) and the surface record of each pixel.
    kraw: Vec<f32>,
    taps: Vec<Tap>,
    /// Per row, the first and last pixel that is not lit wall (a surface or a shadow), `(w, 0)`
    /// where there is none.
    spans: Vec<(usize, usize)>,
    /// Per row, the pixels `lo..hi` the jitter can give a surface record: outside them every
    /// pixel carries [`WALL_TAP`] from stage 2 on, so the stages that act on surface pixels
    /// only (grazing, blobs, quantisation) skip the rest of the row exactly.
    jspans: Vec<(usize, usize)>,
    rows: RowWork,
    jit: JitterWork,
    /// After the jitter: disparity and the nearest tap's record.
    k: Vec<f32>,
    taps_j: Vec<Tap>,
    noise: NoiseWork,
    /// Stage 5: the window count of each pixel of a row, the window rows' column counts (zero
    /// padded), invalid flags, the window's width at each column, and the near edges (a row of
    /// flags, and the list).
    win_count: Vec<u32>,
    col_inv: Vec<u32>,
    inv_flag: Vec<u8>,
    col_span: Vec<f32>,
    edges: Vec<u32>,
    dropped: Vec<bool>,
    seeds: Vec<usize>,
    stack: Vec<usize>,
}

thread_local! {
    static V1_WORK: std::cell::RefCell<V1Work> = std::cell::RefCell::default();
}

/// `v.round() as i32` without the `roundf` call (round half away from zero, exact).
#[inline]
fn round_i32(v: f32) -> i32 {
    if v.abs() < 4_194_304.0 {
        let i = v as i32;
        let f = v - i as f32;
        i + (f >= 0.5) as i32 - (f <= -0.5) as i32
    } else {
        v.round() as i32
    }
}

/// `v as i32` for `0 <= v < 2^22` (jitter sample positions, clamped into the region), without
/// the saturating conversion's range and NaN fix-ups, so the loop around it vectorises: adding
/// 2^23 rounds `v` to the nearest integer in the low mantissa bits, and one compare turns the
/// rounding into truncation. Exact over that range.
#[inline]
fn trunc_small(v: f32) -> i32 {
    debug_assert!((0.0..4_194_304.0).contains(&v));
    let r = ((v + 8_388_608.0).to_bits() as i32).wrapping_sub(0x4B00_0000);
    r - ((r as f32) > v) as i32
}

/// The larger of two values that are never NaN (raw disparities are finite or [`INVALID`];
/// 1/z is finite): one compare, where `f32::max` also handles NaN. Operands that compare equal
/// may differ in the sign of zero only, which no use here can tell apart.
#[inline]
fn max_k(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// The smaller of two values that are never NaN (see [`max_k`]).
#[inline]
fn min_k(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// A measured raw disparity (not [`INVALID`]).
#[inline]
fn valid(k: f32) -> bool {
    k > INVALID
}

/// OpenNI depth (mm) of every raw shift 0..2048, 0 where the table has none.
fn openni_lut() -> &'static [u16; 2048] {
    static LUT: std::sync::OnceLock<[u16; 2048]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|k| kinect_table_depth(k as i32).unwrap_or(0)))
}

pub(super) fn kinect_v1(
    view: &SceneView,
    p: &KinectV1,
    d: &KinectV1Drawn,
    seed: u64,
) -> DepthImage {
    V1_WORK.with(|w| kinect_v1_in(view, p, d, seed, &mut w.borrow_mut()))
}

fn kinect_v1_in(
    view: &SceneView,
    p: &KinectV1,
    d: &KinectV1Drawn,
    seed: u64,
    wk: &mut V1Work,
) -> DepthImage {
    let t = view.target;
    let (iw, ih) = (t.width as usize, t.height as usize);
    let mut out = DepthImage::new(t.width, t.height);
    let Some((bx0, by0, bx1, by1)) = t.bounds() else {
        return out;
    };
    // Nearest surface, for the widest shadow the person can cast on the wall (1 / the largest
    // 1/z: division is monotonic, so this is the smallest depth exactly).
    let inv_z = t.inv_z();
    let mut inv_max = 0f32;
    for y in by0 as usize..=by1 as usize {
        let row = &inv_z[y * iw + bx0 as usize..=y * iw + bx1 as usize];
        inv_max = row.iter().fold(inv_max, |m, &v| max_k(m, v));
    }
    let z_near = if inv_max > 0.0 {
        1.0 / inv_max
    } else {
        f32::INFINITY
    };
    // Work on the person's bounds plus room for shadows and windows; the wall fills the rest of
    // the region so windows at the silhouette see a far surface, as the real sensor did.
    let fb = view.k.fx * d.baseline_mm;
    let shadow_px = (fb * (1.0 / z_near as f64 - 1.0 / d.wall_mm))
        .ceil()
        .max(0.0) as usize;
    let r = Region::around(
        (bx0, by0, bx1, by1),
        p.window_px as usize + 2,
        shadow_px,
        iw,
        ih,
    );
    let w = r.w;

    v1_surfaces(view, d, fb as f32, &r, wk);
    v1_jitter(
        &r,
        d.jitter_px as f32,
        d.jitter_corr_px as f32,
        kinect_raw(d.wall_mm) as f32,
        stage_seed(seed, 2),
        wk,
    );
    v1_noise(&r, d, seed, wk);
    let win = p.window_px.max(1) as usize | 1;
    v1_windows(&r, d, win, wk);
    v1_grazing(&r, stage_seed(seed, 6), wk);

    // Stage 7: material blob dropout: seeds by material, each grown to a random connected blob of
    // lognormal size.
    let mut rng = FastRng::new(stage_seed(seed, 7));
    let taps_j = &wk.taps_j;
    grow_blobs(
        &r,
        &wk.jspans,
        |li| taps_j[li].surface().then(|| taps_j[li].mat),
        &p.blobs,
        d.dropout,
        &mut rng,
        &mut wk.dropped,
        &mut wk.stack,
    );

    // Stages 8-10: quantise on the table, range limit, background removal.
    let lut = openni_lut();
    for y in 0..r.h {
        let row = (y + r.y0) * iw + r.x0;
        let dst = &mut out.data[row..row + w];
        let li0 = y * w;
        let (k, taps, dropped) = (
            &wk.k[li0..li0 + w],
            &taps_j[li0..li0 + w],
            &wk.dropped[li0..li0 + w],
        );
        let (lo, hi) = wk.jspans[y];
        for x in lo..hi {
            if taps[x].bits & (TAP_SURFACE | TAP_NEAR) != TAP_SURFACE || !valid(k[x]) || dropped[x]
            {
                continue;
            }
            let q = round_i32(k[x]);
            if (0..2048).contains(&q) {
                dst[x] = lut[q as usize];
            }
        }
    }
    out
}

/// Stage 4: correlated disparity noise with the [NIL] angle term (the gain g of each tap).
#[inline(never)]
fn v1_noise(r: &Region, d: &KinectV1Drawn, seed: u64, wk: &mut V1Work) {
    let w = r.w;
    let nk = d.noise_k as f32;
    let V1Work {
        k, taps_j, noise, ..
    } = wk;
    noise.rows(r, d.noise_corr_px as f32, stage_seed(seed, 4), |y, row| {
        let li0 = y * w;
        let (k, taps) = (&mut k[li0..li0 + w], &taps_j[li0..li0 + w]);
        // -inf (invalid) plus a finite value stays -inf: no test needed.
        for x in 0..w {
            k[x] += nk * taps[x].g * row[x];
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trunc_small_is_the_saturating_cast() {
        // Every 61st bit pattern of [0, 2^22), plus integers, halves and their neighbours.
        let top = 4_194_304f32.to_bits();
        let mut bits = (0..top).step_by(61).map(f32::from_bits).collect::<Vec<_>>();
        for i in 0..5000 {
            for v in [i as f32, i as f32 + 0.5] {
                bits.extend([v, f32::from_bits(v.to_bits() + 1)]);
                if v > 0.0 {
                    bits.push(f32::from_bits(v.to_bits() - 1));
                }
            }
        }
        for v in bits {
            assert_eq!(trunc_small(v), v as i32, "{v}");
        }
    }
}
