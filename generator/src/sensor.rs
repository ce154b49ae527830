//! Sensor models: the ideal render in, a depth image as a sensor would deliver it out.
//!
//! Kinect v1 follows the staged pipeline of `../shared/reference/kinect.md` Part 2. Each stage is
//! a function of its inputs, its parameters and its own random stream (seeded from the frame seed
//! and the stage number), so one stage's randomness never shifts another's. Stages 3-8 work in raw
//! disparity units (1/8 px), which gives the z^2 noise growth for free and makes every output value
//! land exactly on the OpenNI depth table.

use glam::Vec3;
use headpose_core::{DepthImage, Intrinsics};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::mesh::Material;
use crate::raster::{NO_TRIANGLE, RenderTarget, triangle_normal};
use crate::sample::{Range, stage_seed};

use headpose_core::kinect::{self, raw_shift as kinect_raw};

/// Depth (mm) of raw shift `k` on the OpenNI table (`headpose_core::kinect`).
fn kinect_table_depth(k: i32) -> Option<u16> {
    u16::try_from(k).ok().and_then(kinect::openni_depth)
}

/// Which sensor to imitate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "model")]
pub enum Sensor {
    /// The ideal render rounded to whole millimetres: no holes, no noise (for debugging).
    Clean,
    /// Kinect v1 structured light (Biwi's sensor).
    KinectV1(Box<KinectV1>),
}

impl Sensor {
    pub fn name(&self) -> &'static str {
        match self {
            Sensor::Clean => "clean",
            Sensor::KinectV1(_) => "kinect-v1",
        }
    }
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
    /// Correlation window (px, odd), the invalid share above which a window fails, and the
    /// spread of raw disparity (raw units) above which the far side of an edge fails.
    pub window_px: u32,
    pub window_invalid_share: Range,
    pub window_spread_k: Range,
    /// Grazing-angle dropout: probability 0 below `angle_start_deg`, 1 at `angle_end_deg`.
    pub angle_start_deg: Range,
    pub angle_end_deg: Range,
    /// Blob dropout seed probability per pixel, by material.
    pub dropout_hair: Range,
    pub dropout_eye: Range,
    pub dropout_glasses: Range,
    pub dropout_skin: Range,
    /// Blob size (px): lognormal with this median and log-sd, clipped to `blob_max_px`.
    pub blob_median_px: f64,
    pub blob_log_sd: f64,
    pub blob_max_px: u32,
    /// Nearest valid depth (mm).
    pub z_min_mm: Range,
    /// Depth of the background wall seen (and then removed) around the person, mm.
    pub wall_mm: Range,
}

/// Defaults: kinect.md Part 2, with five values refitted here against the three Biwi fixture
/// frames (`gen stats`, ICT heads at matched pose and distance): disparity noise 0.35 (0.5 gave a
/// neighbour-equality rate of 0.53 against the real 0.65), window invalid-share limit 0.5 and
/// spread 16 raw (the 17 % / 8 limits eroded 4 px around every hole and step), grazing dropout
/// from 78 to 89 degrees and eye seeds 0.02 (the face is almost hole-free in real frames).
impl Default for KinectV1 {
    fn default() -> Self {
        let v = |x: f64| Range::new(x, x);
        KinectV1 {
            baseline_mm: v(75.0),
            jitter_px: v(0.5),
            noise_k: v(0.35),
            noise_corr_px: v(1.5),
            window_px: 9,
            window_invalid_share: v(0.5),
            window_spread_k: v(16.0),
            angle_start_deg: v(78.0),
            angle_end_deg: v(89.0),
            dropout_hair: v(0.01),
            dropout_eye: v(0.02),
            dropout_glasses: v(0.6),
            dropout_skin: v(0.0005),
            blob_median_px: 3.0,
            blob_log_sd: 1.3,
            blob_max_px: 160,
            z_min_mm: v(500.0),
            wall_mm: Range::new(1500.0, 3500.0),
        }
    }
}

impl KinectV1 {
    /// Part 2's per-frame randomisation ranges (domain randomisation).
    pub fn randomised() -> Self {
        KinectV1 {
            baseline_mm: Range::new(73.0, 77.0),
            jitter_px: Range::new(0.3, 0.8),
            noise_k: Range::new(0.3, 0.8),
            noise_corr_px: Range::new(1.0, 2.5),
            window_invalid_share: Range::new(0.1, 0.3),
            window_spread_k: Range::new(4.0, 16.0),
            angle_start_deg: Range::new(60.0, 72.0),
            angle_end_deg: Range::new(80.0, 88.0),
            dropout_hair: Range::new(0.0, 0.05),
            dropout_eye: Range::new(0.0, 0.3),
            dropout_glasses: Range::new(0.2, 1.0),
            dropout_skin: Range::new(0.0, 0.002),
            z_min_mm: Range::new(450.0, 550.0),
            ..KinectV1::default()
        }
    }

    /// Set one parameter from `name=value` or `name=min..max` (the config.json field names).
    pub fn set(&mut self, assignment: &str) -> Result<(), String> {
        let (name, value) = assignment
            .split_once('=')
            .ok_or_else(|| "expected NAME=VALUE".to_string())?;
        let mut json = serde_json::to_value(&*self).expect("parameters serialise");
        let obj = json.as_object_mut().expect("a struct");
        let names: Vec<String> = obj.keys().cloned().collect();
        let slot = obj
            .get_mut(name.trim())
            .ok_or_else(|| format!("unknown parameter `{name}`; known: {}", names.join(", ")))?;
        *slot = if slot.is_object() {
            let r: Range = value.parse()?;
            serde_json::to_value(r).expect("range serialises")
        } else {
            let v: f64 = value
                .trim()
                .parse()
                .map_err(|_| format!("`{value}` is not a number"))?;
            serde_json::json!(v)
        };
        *self = serde_json::from_value(json).map_err(|e| format!("`{value}`: {e}"))?;
        Ok(())
    }

    fn draw(&self, seed: u64) -> KinectV1Drawn {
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
            dropout: [
                self.dropout_skin.sample(&mut rng),
                self.dropout_eye.sample(&mut rng),
                self.dropout_hair.sample(&mut rng),
                self.dropout_glasses.sample(&mut rng),
            ],
            z_min_mm: self.z_min_mm.sample(&mut rng),
            wall_mm: self.wall_mm.sample(&mut rng),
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
}

/// What the sensor sees of the scene: the render plus the geometry needed for normals and materials.
#[derive(Debug, Clone, Copy)]
pub struct SceneView<'a> {
    pub target: &'a RenderTarget,
    pub verts_cam: &'a [Vec3],
    pub triangles: &'a [[u32; 3]],
    pub materials: &'a [Material],
    pub k: &'a Intrinsics,
}

/// Run the sensor over a rendered view. Returns the image and the drawn parameters (JSON, for the
/// label; null for `Clean`).
pub fn sense(sensor: &Sensor, view: &SceneView, seed: u64) -> (DepthImage, serde_json::Value) {
    match sensor {
        Sensor::Clean => (clean(view.target), serde_json::Value::Null),
        Sensor::KinectV1(p) => {
            let drawn = p.draw(seed);
            let img = kinect_v1(view, p, &drawn, seed);
            (
                img,
                serde_json::to_value(drawn).expect("plain numbers serialise"),
            )
        }
    }
}

/// The ideal depth rounded to millimetres.
pub fn clean(target: &RenderTarget) -> DepthImage {
    let mut img = DepthImage::new(target.width, target.height);
    if let Some((x0, y0, x1, y1)) = target.bounds() {
        for y in y0..=y1 {
            for x in x0..=x1 {
                let i = (y * target.width + x) as usize;
                let z = target.depth_at(i);
                img.data[i] = if z > 0.0 && z < 65_535.0 {
                    z.round() as u16
                } else {
                    0
                };
            }
        }
    }
    img
}

/// A rectangular working region of the image, with per-pixel buffers.
struct Region {
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
}

impl Region {
    fn len(&self) -> usize {
        self.w * self.h
    }
}

const INVALID: f32 = f32::NEG_INFINITY;
/// Raw-disparity difference between neighbours that counts as a depth step (about 14 mm at 0.9 m;
/// a surface would need to be steeper than about 84 degrees to reach it continuously).
const STEP_K: f32 = 6.0;
const PERSON: u8 = 1;
const WALL: u8 = 0;

/// A small, fast, portable generator (wyrand) for the per-pixel draws; ChaCha is kept for
/// parameter draws. Its Gaussian is Irwin-Hall of four 16-bit uniforms (unit variance, tails cut
/// at 3.46 sigma), which is plenty for sub-pixel jitter and noise that is blurred anyway.
struct FastRng(u64);

impl FastRng {
    fn new(seed: u64) -> Self {
        FastRng(seed)
    }
    #[inline]
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0xa076_1d64_78bd_642f);
        let t = (self.0 as u128).wrapping_mul((self.0 ^ 0xe703_7ed1_a0b4_28db) as u128);
        ((t >> 64) ^ t) as u64
    }
    #[inline]
    fn uniform(&mut self) -> f32 {
        (self.next() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
    #[inline]
    fn gauss(&mut self) -> f32 {
        let v = self.next();
        let s = (v & 0xffff) + ((v >> 16) & 0xffff) + ((v >> 32) & 0xffff) + (v >> 48);
        (s as f32 * (1.0 / 65536.0) - 2.0) * 1.732_050_8
    }
}

fn kinect_v1(view: &SceneView, p: &KinectV1, d: &KinectV1Drawn, seed: u64) -> DepthImage {
    let t = view.target;
    let (iw, ih) = (t.width as usize, t.height as usize);
    let mut out = DepthImage::new(t.width, t.height);
    let Some((bx0, by0, bx1, by1)) = t.bounds() else {
        return out;
    };
    // Nearest surface, for the widest shadow the person can cast on the wall.
    let mut z_near = f32::INFINITY;
    for y in by0..=by1 {
        for x in bx0..=bx1 {
            let z = t.depth_at((y * t.width + x) as usize);
            if z > 0.0 && z < z_near {
                z_near = z;
            }
        }
    }
    // Work on the person's bounds plus room for shadows and windows; the wall fills the rest of
    // the region so windows at the silhouette see a far surface, as the real sensor did.
    let fb = view.k.fx * d.baseline_mm;
    let shadow_px = (fb * (1.0 / z_near as f64 - 1.0 / d.wall_mm))
        .ceil()
        .max(0.0) as usize;
    let margin = p.window_px as usize + 2;
    let x0 = (bx0 as usize).saturating_sub(margin + shadow_px);
    let y0 = (by0 as usize).saturating_sub(margin);
    let x1 = (bx1 as usize + margin).min(iw - 1);
    let y1 = (by1 as usize + margin).min(ih - 1);
    let r = Region {
        x0,
        y0,
        w: x1 - x0 + 1,
        h: y1 - y0 + 1,
    };
    let n = r.len();
    let (fx, fy, cx, cy) = (
        view.k.fx as f32,
        view.k.fy as f32,
        view.k.cx as f32,
        view.k.cy as f32,
    );

    // Stage 0: depth, owner (person or wall), incidence cosine and material per pixel; stage 1:
    // projector shadow, by a right-to-left row scan (kinect.md 1.5). Stage 3: raw disparity.
    let mut z = vec![0f32; n];
    let mut owner = vec![WALL; n];
    let mut cos_t = vec![1f32; n];
    let mut mat = vec![Material::Other; n];
    let mut kraw = vec![INVALID; n];
    let wall_k = kinect_raw(d.wall_mm) as f32;
    let fb32 = fb as f32;
    for y in 0..r.h {
        let gy = y + r.y0;
        let mut m = f32::INFINITY;
        for x in (0..r.w).rev() {
            let gx = x + r.x0;
            let gi = gy * iw + gx;
            let li = y * r.w + x;
            let tri = t.tri[gi];
            let (zi, ki) = if tri == NO_TRIANGLE {
                (d.wall_mm as f32, wall_k)
            } else {
                let zi = t.depth_at(gi);
                owner[li] = PERSON;
                let nrm = triangle_normal(view.verts_cam, &view.triangles[tri as usize]);
                let ray = Vec3::new((gx as f32 - cx) / fx, (gy as f32 - cy) / fy, 1.0);
                cos_t[li] = (-nrm.dot(ray) / ray.length()).clamp(0.0, 1.0);
                mat[li] = view.materials[tri as usize];
                (zi, (kinect::DOFF as f32) - (kinect::C as f32) / zi)
            };
            z[li] = zi;
            let xp = gx as f32 - fb32 / zi;
            if xp < m {
                m = xp;
                kraw[li] = ki;
            }
        }
    }

    // Stage 2: lateral jitter, nearest neighbour, or bilinear where all four taps agree within one
    // raw step (never mixing depths across an edge). Owner, angle and material follow the
    // nearest tap.
    let mut rng = FastRng::new(stage_seed(seed, 2));
    let mut k = vec![INVALID; n];
    let mut src = vec![0u32; n];
    let js = d.jitter_px as f32;
    let (wmax, hmax) = ((r.w - 1) as f32, (r.h - 1) as f32);
    for y in 0..r.h {
        for x in 0..r.w {
            let sx = (x as f32 + rng.gauss() * js).clamp(0.0, wmax);
            let sy = (y as f32 + rng.gauss() * js).clamp(0.0, hmax);
            let (fx0, fy0) = (sx as usize, sy as usize);
            let (fx1, fy1) = ((fx0 + 1).min(r.w - 1), (fy0 + 1).min(r.h - 1));
            let taps = [
                kraw[fy0 * r.w + fx0],
                kraw[fy0 * r.w + fx1],
                kraw[fy1 * r.w + fx0],
                kraw[fy1 * r.w + fx1],
            ];
            let lo = taps[0].min(taps[1]).min(taps[2].min(taps[3]));
            let hi = taps[0].max(taps[1]).max(taps[2].max(taps[3]));
            let li = y * r.w + x;
            let ni = (sy + 0.5) as usize * r.w + (sx + 0.5) as usize;
            src[li] = ni as u32;
            k[li] = if lo > INVALID && hi - lo <= 1.0 {
                let (ax, ay) = (sx - fx0 as f32, sy - fy0 as f32);
                let top = taps[0] + (taps[1] - taps[0]) * ax;
                let bot = taps[2] + (taps[3] - taps[2]) * ax;
                top + (bot - top) * ay
            } else {
                kraw[ni]
            };
        }
    }
    let owner: Vec<u8> = src.iter().map(|&i| owner[i as usize]).collect();
    let cos_t: Vec<f32> = src.iter().map(|&i| cos_t[i as usize]).collect();
    let mat: Vec<Material> = src.iter().map(|&i| mat[i as usize]).collect();
    let z: Vec<f32> = src.iter().map(|&i| z[i as usize]).collect();
    drop(kraw);

    // Stage 4: correlated disparity noise with the [NIL] angle term, g = sigma(z, theta) / sigma(z, 0).
    let noise = correlated_noise(&r, d.noise_corr_px as f32, stage_seed(seed, 4));
    let nk = d.noise_k as f32;
    for li in 0..n {
        if k[li] == INVALID {
            continue;
        }
        let mut g = 1.0;
        if owner[li] == PERSON {
            let zm = z[li] * 1e-3;
            let base = 0.0012 + 0.0019 * (zm - 0.4) * (zm - 0.4);
            g += angle_noise_term(cos_t[li]) / (zm.sqrt() * base);
        }
        k[li] += nk * g * noise[li];
    }

    // Stage 5: window validity (edge erosion). A correlation window fails when too many of its
    // pixels are invalid, or when it straddles a depth discontinuity and the pixel is on the far
    // side of it. Only true steps count (neighbours more than `STEP_K` raw units apart, not steep
    // but continuous surfaces such as the side of a nose), and only far pixels to the left of a
    // near edge, where the projector shadow already starts: Biwi's right-hand edges of near
    // surfaces are direct steps with no gap (kinect.md Part 4), so the block matcher keeps the
    // near value there.
    let valid: Vec<bool> = k.iter().map(|&v| v > INVALID).collect();
    let win = p.window_px.max(1) as usize | 1;
    let invalid_share = box_share(&r, &valid, win);
    let mut near_edge = vec![INVALID; n];
    for y in 0..r.h {
        for x in 0..r.w {
            let li = y * r.w + x;
            let kv = k[li];
            if kv == INVALID {
                continue;
            }
            let mut step = false;
            if x > 0 && k[li - 1] > INVALID && kv - k[li - 1] > STEP_K {
                step = true;
            }
            if x + 1 < r.w && k[li + 1] > INVALID && kv - k[li + 1] > STEP_K {
                step = true;
            }
            if y > 0 && k[li - r.w] > INVALID && kv - k[li - r.w] > STEP_K {
                step = true;
            }
            if y + 1 < r.h && k[li + r.w] > INVALID && kv - k[li + r.w] > STEP_K {
                step = true;
            }
            if step {
                near_edge[li] = kv;
            }
        }
    }
    let kmax = window_max_right(&r, &near_edge, win);
    let (share_lim, spread_lim) = (d.window_invalid_share as f32, d.window_spread_k as f32);
    let mut dropped = vec![false; n];
    for li in 0..n {
        if valid[li] && (invalid_share[li] > share_lim || kmax[li] - k[li] > spread_lim) {
            dropped[li] = true;
        }
    }

    // Stage 6: grazing-angle dropout (a ramp in the incidence angle), seeds dilated by one pixel.
    let mut rng = FastRng::new(stage_seed(seed, 6));
    let (a0, a1) = (
        d.angle_start_deg.to_radians() as f32,
        d.angle_end_deg.to_radians() as f32,
    );
    let cos_a0 = a0.cos();
    let mut seeds = Vec::new();
    for li in 0..n {
        if owner[li] != PERSON || !valid[li] || cos_t[li] >= cos_a0 {
            continue;
        }
        let pr = ((cos_t[li].acos() - a0) / (a1 - a0).max(1e-3)).clamp(0.0, 1.0);
        if rng.uniform() < pr {
            seeds.push(li);
        }
    }
    for li in seeds {
        let (x, y) = (li % r.w, li / r.w);
        for yy in y.saturating_sub(1)..=(y + 1).min(r.h - 1) {
            for xx in x.saturating_sub(1)..=(x + 1).min(r.w - 1) {
                dropped[yy * r.w + xx] = true;
            }
        }
    }

    // Stage 7: material blob dropout: seeds by material, each grown to a random connected blob of
    // lognormal size.
    let mut rng = FastRng::new(stage_seed(seed, 7));
    let thresholds = d.dropout.map(|v| v as f32);
    let mut stack = Vec::new();
    for li in 0..n {
        if owner[li] != PERSON {
            continue;
        }
        let pm = match mat[li] {
            Material::Skin | Material::Cloth | Material::Other => thresholds[0],
            Material::Eye => thresholds[1],
            Material::Hair => thresholds[2],
            Material::Glasses => thresholds[3],
        };
        if pm <= 0.0 || rng.uniform() >= pm {
            continue;
        }
        let g = rng.gauss() as f64;
        let size = (p.blob_median_px * (p.blob_log_sd * g).exp())
            .round()
            .clamp(1.0, p.blob_max_px as f64) as usize;
        stack.clear();
        stack.push(li);
        let mut grown = 0;
        while grown < size && !stack.is_empty() {
            let pick = (rng.next() % stack.len() as u64) as usize;
            let c = stack.swap_remove(pick);
            if dropped[c] && c != li {
                continue;
            }
            dropped[c] = true;
            grown += 1;
            let (x, y) = (c % r.w, c / r.w);
            if x > 0 {
                stack.push(c - 1);
            }
            if x + 1 < r.w {
                stack.push(c + 1);
            }
            if y > 0 {
                stack.push(c - r.w);
            }
            if y + 1 < r.h {
                stack.push(c + r.w);
            }
        }
    }

    // Stages 8-10: quantise on the table, range limit, background removal.
    for y in 0..r.h {
        let row = (y + r.y0) * iw + r.x0;
        for x in 0..r.w {
            let li = y * r.w + x;
            if owner[li] != PERSON || !valid[li] || dropped[li] || (z[li] as f64) < d.z_min_mm {
                continue;
            }
            if let Some(zq) = kinect_table_depth(k[li].round() as i32) {
                out.data[row + x] = zq;
            }
        }
    }
    out
}

/// The [NIL] grazing-angle term 1e-4 theta^2 / (pi/2 - theta)^2 (m, before the 1/sqrt(z)),
/// from the incidence cosine, capped at 89 degrees.
#[inline]
fn angle_noise_term(cos_t: f32) -> f32 {
    if cos_t > 0.995 {
        return 0.0;
    }
    let th = cos_t.acos().min(89f32.to_radians());
    let q = std::f32::consts::FRAC_PI_2 - th;
    1e-4 * th * th / (q * q)
}

/// i.i.d. N(0, 1) blurred by a Gaussian of `sigma` px and rescaled back to unit variance.
fn correlated_noise(r: &Region, sigma: f32, seed: u64) -> Vec<f32> {
    let mut rng = FastRng::new(seed);
    let (w, h) = (r.w, r.h);
    if sigma <= 0.05 {
        return (0..w * h).map(|_| rng.gauss()).collect();
    }
    let rad = (3.0 * sigma).ceil() as usize;
    let mut kern: Vec<f32> = (0..=2 * rad)
        .map(|i| {
            let d = i as f32 - rad as f32;
            (-d * d / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    let s: f32 = kern.iter().sum();
    kern.iter_mut().for_each(|v| *v /= s);
    // Two passes of a unit-sum kernel shrink the variance by (sum k^2)^2.
    let gain = 1.0 / kern.iter().map(|v| v * v).sum::<f32>();
    // White noise on a padded grid, so both passes run without bounds clamping.
    let (pw, ph) = (w + 2 * rad, h + 2 * rad);
    let a: Vec<f32> = (0..pw * ph).map(|_| rng.gauss()).collect();
    let mut b = vec![0f32; w * ph];
    for y in 0..ph {
        let src = &a[y * pw..(y + 1) * pw];
        let dst = &mut b[y * w..(y + 1) * w];
        for (j, kv) in kern.iter().enumerate() {
            for (o, s) in dst.iter_mut().zip(&src[j..j + w]) {
                *o += kv * s;
            }
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        let dst = &mut out[y * w..(y + 1) * w];
        for (j, kv) in kern.iter().enumerate() {
            let src = &b[(y + j) * w..(y + j + 1) * w];
            for (o, s) in dst.iter_mut().zip(src) {
                *o += kv * s;
            }
        }
        dst.iter_mut().for_each(|v| *v *= gain);
    }
    out
}

/// Share of invalid pixels in the `win` x `win` window around each pixel (outside = invalid).
fn box_share(r: &Region, valid: &[bool], win: usize) -> Vec<f32> {
    let (w, h) = (r.w, r.h);
    let mut sat = vec![0u32; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0u32;
        for x in 0..w {
            row += (!valid[y * w + x]) as u32;
            sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
        }
    }
    let half = win / 2;
    let area = (win * win) as f32;
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(half), (y + half + 1).min(h));
        for x in 0..w {
            let (xa, xb) = (x.saturating_sub(half), (x + half + 1).min(w));
            let inside = sat[yb * (w + 1) + xb] + sat[ya * (w + 1) + xa]
                - sat[ya * (w + 1) + xb]
                - sat[yb * (w + 1) + xa];
            let counted = ((yb - ya) * (xb - xa)) as f32;
            out[y * w + x] = (inside as f32 + (area - counted)) / area;
        }
    }
    out
}

/// Maximum over the pixels up to `win / 2` to the right (x+1..=x+win/2) and `win / 2` rows up
/// and down: the near edges a far pixel's correlation window reaches on its right.
fn window_max_right(r: &Region, v: &[f32], win: usize) -> Vec<f32> {
    let (w, h) = (r.w, r.h);
    let half = win / 2;
    let mut padded = vec![INVALID; w + half + 1];
    let mut tmp = vec![INVALID; w * (h + 2 * half)];
    for y in 0..h {
        padded[..w].copy_from_slice(&v[y * w..(y + 1) * w]);
        let dst = &mut tmp[(y + half) * w..(y + half + 1) * w];
        for j in 1..=half {
            for (o, s) in dst.iter_mut().zip(&padded[j..j + w]) {
                *o = o.max(*s);
            }
        }
    }
    let mut out = vec![INVALID; w * h];
    for y in 0..h {
        let dst = &mut out[y * w..(y + 1) * w];
        for j in 0..win {
            for (o, s) in dst.iter_mut().zip(&tmp[(y + j) * w..(y + j + 1) * w]) {
                *o = o.max(*s);
            }
        }
    }
    out
}
