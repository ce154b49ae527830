//! The paper's preprocessing, one code path for every dataset (generated, Biwi, ICT-3DHP, a
//! single frame given to `predict`).
//!
//! 1. **Crop box**: centred at the head centre's pixel `(u, v)`, `w = fx * R / Z`, `h = fy * R / Z`
//!    pixels, with `R` = [`R_MM`] = 300 mm and `Z` the head centre's depth (from the labels, or
//!    from the depth map around the centre in `predict`). The box therefore always covers the same
//!    300 mm x 300 mm of the head plane, whatever the distance.
//! 2. **Depth window**: every measured depth `d` is replaced by `d - Z` clipped to
//!    `[-DEPTH_HALF_RANGE_MM, +DEPTH_HALF_RANGE_MM]` (150 mm): the background behind the head
//!    becomes "far" (+150), an occluder in front becomes "near" (-150).
//! 3. **Resampling** to the network's 64x64 by area averaging over the *measured* pixels of
//!    each output pixel's footprint (holes do not pull the average towards 0); an output pixel
//!    whose footprint holds no measurement is a hole.
//! 4. **Normalisation** ([`normalise`]): mean 0, variance 1 over the measured pixels of the
//!    64x64 crop; **holes then get the normalised "far" value** (+150 mm), i.e. a hole looks like
//!    background, which is what a Kinect's holes mostly are (hair, silhouette edges, out of range).
//!
//! For augmentation the trainer caches a *wide* crop, [`WIDE_FACTOR`] = 1.25 times the box at
//! [`WIDE_SIZE`] = 80 pixels (so exactly the same pixel size as the 64-pixel crop), and resamples
//! jittered or partial windows from it with [`window`]. The identity window of the wide crop is
//! a pixel-exact copy of its centre 64x64, so training, evaluation and prediction all see the
//! output of the same [`crop`] function.

use headpose_core::{DepthImage, Intrinsics};
use serde::{Deserialize, Serialize};

/// Side of the crop box on the head plane, millimetres (the paper's R: w = fx R / Z).
pub const R_MM: f64 = 300.0;
/// Depth values are taken relative to the head centre and clipped to +-this, millimetres.
pub const DEPTH_HALF_RANGE_MM: f32 = 150.0;
/// Side of the network input, pixels.
pub const INPUT_SIZE: usize = 64;
/// Side of the cached wide crop, pixels.
pub const WIDE_SIZE: usize = 80;
/// Wide crop box / network crop box.
pub const WIDE_FACTOR: f64 = WIDE_SIZE as f64 / INPUT_SIZE as f64;

/// Where to crop: the head centre in the image and its depth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CropSpec {
    /// Head centre, pixels (pixel centres at integer coordinates, as `Intrinsics::project`).
    pub center_px: [f64; 2],
    /// Head centre depth, mm.
    pub z_mm: f64,
}

/// A crop box in image pixels: `x0, y0` the top-left edge (continuous coordinates in which pixel
/// `u` covers `[u - 0.5, u + 0.5)`), `w, h` its size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropBox {
    pub x0: f64,
    pub y0: f64,
    pub w: f64,
    pub h: f64,
}

impl CropBox {
    pub fn center(&self) -> [f64; 2] {
        [self.x0 + self.w / 2.0, self.y0 + self.h / 2.0]
    }
}

/// The paper's crop box: `w = fx R / Z`, `h = fy R / Z`, centred at the head centre's pixel,
/// scaled by `factor` (1 for the network crop, [`WIDE_FACTOR`] for the cached wide crop).
pub fn crop_box(spec: &CropSpec, k: &Intrinsics, factor: f64) -> CropBox {
    let w = k.fx * R_MM / spec.z_mm * factor;
    let h = k.fy * R_MM / spec.z_mm * factor;
    CropBox {
        x0: spec.center_px[0] - w / 2.0,
        y0: spec.center_px[1] - h / 2.0,
        w,
        h,
    }
}

/// A square crop of depth relative to the head centre, mm, clipped to +-150; `NaN` = hole.
#[derive(Debug, Clone, PartialEq)]
pub struct Crop {
    pub size: usize,
    pub data: Vec<f32>,
}

/// Why a crop cannot be taken.
#[derive(Debug, Clone, PartialEq)]
pub enum CropError {
    BadDepth(f64),
    BadCenter([f64; 2]),
}

impl std::fmt::Display for CropError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CropError::BadDepth(z) => write!(
                f,
                "head centre depth {z} mm is not a positive finite distance"
            ),
            CropError::BadCenter(c) => write!(f, "head centre pixel {c:?} is not finite"),
        }
    }
}

impl std::error::Error for CropError {}

/// The one crop function: the paper's box (times `factor`) resampled to `size` x `size` by area
/// averaging over measured pixels, values `d - Z` clipped to +-150 mm, holes `NaN`. Parts of the
/// box outside the image are holes.
pub fn crop(
    depth: &DepthImage,
    k: &Intrinsics,
    spec: &CropSpec,
    factor: f64,
    size: usize,
) -> Result<Crop, CropError> {
    if !(spec.z_mm.is_finite() && spec.z_mm > 1.0) {
        return Err(CropError::BadDepth(spec.z_mm));
    }
    if !spec.center_px.iter().all(|c| c.is_finite()) {
        return Err(CropError::BadCenter(spec.center_px));
    }
    let b = crop_box(spec, k, factor);
    let (sx, sy) = (b.w / size as f64, b.h / size as f64);
    let (iw, ih) = (depth.width as i64, depth.height as i64);
    let z = spec.z_mm as f32;
    let value = |d: u16| -> f32 { (d as f32 - z).clamp(-DEPTH_HALF_RANGE_MM, DEPTH_HALF_RANGE_MM) };
    let mut data = vec![f32::NAN; size * size];
    // Pixel u's centre is at coordinate u: the footprint [a, a + len) holds the centres
    // ceil(a) .. ceil(a + len) (exclusive).
    let range = |a: f64, len: f64| -> (i64, i64) { (a.ceil() as i64, (a + len).ceil() as i64) };
    for oy in 0..size {
        let ya = b.y0 + oy as f64 * sy;
        let (mut y_lo, mut y_hi) = range(ya, sy);
        if y_hi <= y_lo {
            // Upsampling: the footprint holds no pixel centre; take the pixel under its centre.
            let c = (ya + sy / 2.0).round() as i64;
            (y_lo, y_hi) = (c, c + 1);
        }
        for ox in 0..size {
            let xa = b.x0 + ox as f64 * sx;
            let (mut x_lo, mut x_hi) = range(xa, sx);
            if x_hi <= x_lo {
                let c = (xa + sx / 2.0).round() as i64;
                (x_lo, x_hi) = (c, c + 1);
            }
            let (mut sum, mut n) = (0.0f32, 0u32);
            for y in y_lo.max(0)..y_hi.min(ih) {
                let row = &depth.data[(y * iw) as usize..((y + 1) * iw) as usize];
                for x in x_lo.max(0)..x_hi.min(iw) {
                    let d = row[x as usize];
                    if d > 0 {
                        sum += value(d);
                        n += 1;
                    }
                }
            }
            if n > 0 {
                data[oy * size + ox] = sum / n as f32;
            }
        }
    }
    Ok(Crop { size, data })
}

/// A square window of a crop, resampled bilinearly (over measured neighbours only) to `out` x
/// `out`: `center` in crop pixels (continuous, the crop spans `[0, size]`), `side` its size in
/// crop pixels. The window `center = size/2, side = out` with `out` pixel-aligned is an exact copy.
pub fn window(c: &Crop, center: [f32; 2], side: f32, out: usize) -> Crop {
    let mut data = vec![f32::NAN; out * out];
    let s = side / out as f32;
    let n = c.size as i64;
    for oy in 0..out {
        // Source coordinate in "pixel index" units (pixel i's centre at i).
        let y = center[1] - side / 2.0 + (oy as f32 + 0.5) * s - 0.5;
        let y0 = y.floor();
        let fy = y - y0;
        for ox in 0..out {
            let x = center[0] - side / 2.0 + (ox as f32 + 0.5) * s - 0.5;
            let x0 = x.floor();
            let fx = x - x0;
            let (mut acc, mut wsum) = (0.0f32, 0.0f32);
            for (dy, wy) in [(0i64, 1.0 - fy), (1, fy)] {
                for (dx, wx) in [(0i64, 1.0 - fx), (1, fx)] {
                    let w = wy * wx;
                    if w <= 0.0 {
                        continue;
                    }
                    let (xi, yi) = (x0 as i64 + dx, y0 as i64 + dy);
                    if xi < 0 || yi < 0 || xi >= n || yi >= n {
                        continue;
                    }
                    let v = c.data[(yi * n + xi) as usize];
                    if !v.is_nan() {
                        acc += w * v;
                        wsum += w;
                    }
                }
            }
            if wsum > 1e-6 {
                data[oy * out + ox] = acc / wsum;
            }
        }
    }
    Crop { size: out, data }
}

/// The network input of a crop: mean 0, variance 1 over the measured pixels; holes get the
/// normalised value of "far" (+150 mm). A crop with no measurement at all is all zeros; the
/// standard deviation is floored at 1 mm so a flat crop does not blow up.
pub fn normalise(c: &Crop) -> Vec<f32> {
    let (mut n, mut sum, mut sum2) = (0usize, 0.0f64, 0.0f64);
    for &v in &c.data {
        if !v.is_nan() {
            n += 1;
            sum += v as f64;
            sum2 += (v as f64) * (v as f64);
        }
    }
    if n == 0 {
        return vec![0.0; c.data.len()];
    }
    let mean = sum / n as f64;
    let var = (sum2 / n as f64 - mean * mean).max(0.0);
    let std = var.sqrt().max(1.0);
    let far = ((DEPTH_HALF_RANGE_MM as f64 - mean) / std) as f32;
    let (mean, inv) = (mean as f32, (1.0 / std) as f32);
    c.data
        .iter()
        .map(|&v| if v.is_nan() { far } else { (v - mean) * inv })
        .collect()
}

/// A network input (`size` x `size`, rows) flipped left-right about the crop centre, the head
/// centre's pixel: the input of the mirrored head, whose pose is
/// [`headpose_core::pose::EulerDeg::mirrored`].
pub fn mirror_input(x: &[f32], size: usize) -> Vec<f32> {
    x.chunks_exact(size)
        .flat_map(|row| row.iter().rev().copied())
        .collect()
}

/// The centre `INPUT_SIZE` window of a wide crop (a pixel-exact copy).
pub fn center_window(wide: &Crop) -> Crop {
    let half = wide.size as f32 / 2.0;
    window(wide, [half, half], INPUT_SIZE as f32, INPUT_SIZE)
}

/// Network input for one frame, without augmentation: what `eval` and `predict` feed the net.
pub fn network_input(
    depth: &DepthImage,
    k: &Intrinsics,
    spec: &CropSpec,
) -> Result<Vec<f32>, CropError> {
    let wide = crop(depth, k, spec, WIDE_FACTOR, WIDE_SIZE)?;
    Ok(normalise(&center_window(&wide)))
}

/// Median of the measured depths in a `(2r+1)^2` window around a pixel, mm (`None` if none).
pub fn median_depth_around(depth: &DepthImage, u: f64, v: f64, r: i64) -> Option<f64> {
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let mut vals: Vec<u16> = Vec::new();
    for y in (cv - r).max(0)..(cv + r + 1).min(depth.height as i64) {
        for x in (cu - r).max(0)..(cu + r + 1).min(depth.width as i64) {
            let d = depth.get(x as u32, y as u32);
            if d > 0 {
                vals.push(d);
            }
        }
    }
    if vals.is_empty() {
        return None;
    }
    let mid = vals.len() / 2;
    let (_, m, _) = vals.select_nth_unstable(mid);
    Some(*m as f64)
}

/// Encoding of a clipped crop value into the cache's `u16` (0 = hole, 0.01 mm steps).
pub fn encode(v: f32) -> u16 {
    if v.is_nan() {
        0
    } else {
        (((v + DEPTH_HALF_RANGE_MM) * 100.0).round() as i32 + 1).clamp(1, u16::MAX as i32) as u16
    }
}

/// Inverse of [`encode`].
pub fn decode(c: u16) -> f32 {
    if c == 0 {
        f32::NAN
    } else {
        (c - 1) as f32 / 100.0 - DEPTH_HALF_RANGE_MM
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(w: u32, h: u32, d: u16) -> DepthImage {
        DepthImage {
            width: w,
            height: h,
            data: vec![d; (w * h) as usize],
        }
    }

    #[test]
    fn box_size_follows_r_and_z_and_is_centred() {
        let k = Intrinsics::KINECT_V1;
        let spec = CropSpec {
            center_px: [300.0, 200.0],
            z_mm: 1000.0,
        };
        let b = crop_box(&spec, &k, 1.0);
        assert!((b.w - 575.816 * 300.0 / 1000.0).abs() < 1e-9, "{b:?}");
        assert!((b.h - b.w).abs() < 1e-9);
        assert_eq!(b.center(), [300.0, 200.0]);
        // Twice as far: half the size, same centre.
        let b2 = crop_box(
            &CropSpec {
                z_mm: 2000.0,
                ..spec
            },
            &k,
            1.0,
        );
        assert!((b2.w * 2.0 - b.w).abs() < 1e-9);
        assert_eq!(b2.center(), b.center());
        // fx != fy gives a non-square box in pixels.
        let k2 = Intrinsics {
            fy: 2.0 * k.fx,
            ..k
        };
        let b3 = crop_box(&spec, &k2, 1.0);
        assert!((b3.h - 2.0 * b3.w).abs() < 1e-9);
    }

    #[test]
    fn crop_picks_the_right_pixels() {
        // One marked pixel at the head centre must land in the middle of the crop; a marked
        // pixel just inside the box's left edge lands in the first column.
        let k = Intrinsics {
            fx: 64.0,
            fy: 64.0,
            cx: 50.0,
            cy: 50.0,
            width: 100,
            height: 100,
        };
        let mut img = flat(100, 100, 1100);
        let spec = CropSpec {
            center_px: [50.0, 40.0],
            z_mm: 300.0,
        };
        // Box: w = 64 * 300 / 300 = 64 px, from x = 18 to 82 (edges), pixels 18.5.. -> centres 19..81
        let b = crop_box(&spec, &k, 1.0);
        assert_eq!((b.x0, b.w), (18.0, 64.0));
        img.data[40 * 100 + 50] = 350; // the centre pixel: d - Z = +50
        img.data[40 * 100 + 19] = 250; // d - Z = -50
        let c = crop(&img, &k, &spec, 1.0, 64).unwrap();
        // Pixel 50 is the 50 - 18.5 = 31.5 -> output column 32 (footprint [50-0.5.. ]).
        let row = 40 - 8; // y0 = 40 - 32 = 8
        let at = |x: usize| c.data[row * 64 + x];
        assert_eq!(at(32), 50.0);
        assert_eq!(at(1), -50.0);
        assert_eq!(at(10), 150.0, "background clips to far");
    }

    #[test]
    fn holes_are_nan_and_become_far_after_normalising() {
        let k = Intrinsics::KINECT_V1;
        let mut img = flat(640, 480, 0);
        // A square "head" at 1000 mm in the middle.
        for y in 200..280 {
            for x in 280..360 {
                img.data[y * 640 + x] = 1000 + (x as u16 % 7);
            }
        }
        let spec = CropSpec {
            center_px: [320.0, 240.0],
            z_mm: 1000.0,
        };
        let wide = crop(&img, &k, &spec, WIDE_FACTOR, WIDE_SIZE).unwrap();
        assert!(wide.data[0].is_nan());
        let x = normalise(&center_window(&wide));
        assert_eq!(x.len(), 64 * 64);
        let valid: Vec<f32> = center_window(&wide)
            .data
            .iter()
            .zip(&x)
            .filter(|(v, _)| !v.is_nan())
            .map(|(_, n)| *n)
            .collect();
        let mean = valid.iter().sum::<f32>() / valid.len() as f32;
        let var = valid.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / valid.len() as f32;
        assert!(
            mean.abs() < 1e-4 && (var - 1.0).abs() < 1e-3,
            "{mean} {var}"
        );
        assert!(x[0] > valid.iter().cloned().fold(f32::MIN, f32::max) - 1e-6);
    }

    #[test]
    fn identity_window_is_the_centre_of_the_wide_crop() {
        let k = Intrinsics::KINECT_V1;
        let mut img = flat(640, 480, 0);
        for (i, d) in img.data.iter_mut().enumerate() {
            *d = 900 + (i % 211) as u16;
        }
        let spec = CropSpec {
            center_px: [310.3, 250.7],
            z_mm: 1000.0,
        };
        let wide = crop(&img, &k, &spec, WIDE_FACTOR, WIDE_SIZE).unwrap();
        let direct = crop(&img, &k, &spec, 1.0, INPUT_SIZE).unwrap();
        let win = center_window(&wide);
        let same = win
            .data
            .iter()
            .zip(&direct.data)
            .filter(|(a, b)| (*a - *b).abs() < 1e-3)
            .count();
        assert!(same >= 64 * 64 * 99 / 100, "{same}");
    }

    #[test]
    fn bad_spec_is_an_error() {
        let img = flat(10, 10, 500);
        let k = Intrinsics::KINECT_V1;
        for z in [0.0, -5.0, f64::NAN] {
            let spec = CropSpec {
                center_px: [5.0, 5.0],
                z_mm: z,
            };
            assert!(crop(&img, &k, &spec, 1.0, 8).is_err());
        }
    }

    #[test]
    fn cache_encoding_round_trips() {
        for v in [-150.0f32, -3.21, 0.0, 42.5, 150.0] {
            assert!((decode(encode(v)) - v).abs() < 0.006);
        }
        assert!(decode(encode(f32::NAN)).is_nan());
    }
}
