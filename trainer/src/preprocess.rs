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
//! **Crop geometry** ([`CropGeometry`]): the paper's crop is a box of the camera image, so a head
//! high or low in the image is seen by the network from above or below, while its label is
//! relative to the camera's axes. `--crop tilt` instead turns a virtual camera about the camera's
//! x axis until it looks at the head centre, crops its image (depth along its axis, box from its
//! depth of the centre) and labels the frame in its axes. In the project's Euler convention
//! (`Rx(pitch)` outermost) that turn is an exact pitch shift, so yaw and roll and the labels'
//! conditioning stay as they are; predictions are turned back into the camera's axes.
//!
//! For augmentation the trainer caches a *wide* crop, [`WIDE_FACTOR`] = 1.25 times the box at
//! [`WIDE_SIZE`] = 80 pixels (so exactly the same pixel size as the 64-pixel crop), and resamples
//! jittered or partial windows from it with [`window`]. The identity window of the wide crop is
//! a pixel-exact copy of its centre 64x64, so training, evaluation and prediction all see the
//! output of the same [`crop`] function.

use glam::{DMat3, DQuat, DVec3};
use headpose_core::pose::{Convention, EulerDeg};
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

impl CropSpec {
    /// The head centre's ray in normalised image coordinates, `((u - cx) / fx, (v - cy) / fy)`.
    pub fn ray(&self, k: &Intrinsics) -> [f64; 2] {
        let p = k.backproject(self.center_px[0], self.center_px[1], 1.0);
        [p.x, p.y]
    }

    /// The crop centred `offset_mm` (camera axes) away from this one's head centre: where the
    /// crop goes when the centre is known only that well (`eval --center-offset`), or one of
    /// [`center_grid`]'s crops. `None` if the moved centre is behind the camera.
    pub fn moved(&self, k: &Intrinsics, offset_mm: [f64; 3]) -> Option<CropSpec> {
        let p = k.backproject(self.center_px[0], self.center_px[1], self.z_mm)
            + DVec3::from_array(offset_mm);
        let uv = k.project(p)?;
        Some(CropSpec {
            center_px: [uv.x, uv.y],
            z_mm: p.z,
        })
    }
}

/// The head-centre offsets of `--center-average STEP`: the centre itself first, then the other
/// eight points of the 3 x 3 grid at `-STEP, 0, +STEP` mm in the camera's x and y. A network
/// trained on exactly centred crops reads part of the pose from where the face lies in the
/// crop, so each moved crop gives a slightly biased prediction, and the biases of opposite
/// moves cancel in the mean (docs/experiments.md, "Test-time crops").
pub fn center_grid(step_mm: f64) -> Vec<[f64; 3]> {
    let mut g = vec![[0.0; 3]];
    for dy in [-1.0, 0.0, 1.0] {
        for dx in [-1.0, 0.0, 1.0] {
            if (dx, dy) != (0.0, 0.0) {
                g.push([dx * step_mm, dy * step_mm, 0.0]);
            }
        }
    }
    g
}

/// The rotation by `roll_deg` (right-handed) about the head centre's ray `ray` (normalised image
/// coordinates), in camera coordinates.
pub fn ray_roll(ray: [f64; 2], roll_deg: f64) -> DMat3 {
    DMat3::from_axis_angle(
        DVec3::new(ray[0], ray[1], 1.0).normalize(),
        roll_deg.to_radians(),
    )
}

/// The view rolls of `--roll-average STEP`: none first, then `-STEP` and `+STEP` degrees. The
/// in-plane turn of the crop is the rotation a frontal network reads worst at profile (where
/// it is the nod), and predictions on crops turned by opposite amounts, turned back, average
/// their errors (docs/experiments.md, "Test-time crops").
pub fn roll_grid(step_deg: f64) -> Vec<f64> {
    vec![0.0, -step_deg, step_deg]
}

/// Which camera the crop is taken in, and so which axes the network's pose is relative to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum CropGeometry {
    /// The paper's: a box of the camera image, labels in the camera's axes.
    #[default]
    Planar,
    /// A virtual camera turned about the camera's x axis to look at the head centre: the crop
    /// and the labels in its axes (an exact pitch shift of the labels).
    Tilt,
}

impl CropGeometry {
    /// Rotation from the crop's view frame to the camera frame (its columns are the view's axes
    /// in camera coordinates), for a head centre on the normalised image ray `ray`.
    pub fn view_rotation(self, ray: [f64; 2]) -> DMat3 {
        match self {
            CropGeometry::Planar => DMat3::IDENTITY,
            CropGeometry::Tilt => DMat3::from_quat(DQuat::from_rotation_arc(
                DVec3::Z,
                DVec3::new(0.0, ray[1], 1.0).normalize(),
            )),
        }
    }

    /// [`CropGeometry::view_rotation`] turned by `roll_deg` about the head centre's ray
    /// ([`ray_roll`]): the camera of `eval --roll-average`'s crops. Turning the camera about a
    /// line through its own centre is exactly turning the scene the other way about it, so the
    /// crop is the one this geometry takes of the head (and everything else) rolled by
    /// `-roll_deg` about its ray; the head centre keeps its place in the crop.
    pub fn rolled_view(self, ray: [f64; 2], roll_deg: f64) -> DMat3 {
        ray_roll(ray, roll_deg) * self.view_rotation(ray)
    }

    /// [`CropGeometry::to_camera`] for a pose predicted in the crop of
    /// [`CropGeometry::rolled_view`]: that crop shows the head rolled by `-roll_deg` about its
    /// ray, so the prediction, in the camera's axes, is turned back by `+roll_deg`. Roll 0 is
    /// `to_camera` bit for bit.
    pub fn to_camera_rolled(self, ray: [f64; 2], roll_deg: f64, angles: [f64; 3]) -> [f64; 3] {
        let cam = self.to_camera(ray, angles);
        if roll_deg == 0.0 {
            return cam;
        }
        let c = Convention::PROJECT;
        let m = ray_roll(ray, roll_deg) * c.to_matrix(EulerDeg::new(cam[0], cam[1], cam[2]));
        c.from_matrix(&m).as_array()
    }

    /// A pose in the camera's axes (pitch, yaw, roll, degrees, project convention) as the
    /// crop's view frame sees it: what the network regresses.
    pub fn to_view(self, ray: [f64; 2], angles: [f64; 3]) -> [f64; 3] {
        self.turned(ray, angles, true)
    }

    /// Inverse of [`CropGeometry::to_view`]: a pose predicted in the view frame, in the
    /// camera's axes.
    pub fn to_camera(self, ray: [f64; 2], angles: [f64; 3]) -> [f64; 3] {
        self.turned(ray, angles, false)
    }

    /// `angles` turned by the view rotation (`inverse`: by its transpose); the paper's crop
    /// returns them untouched, bit for bit.
    fn turned(self, ray: [f64; 2], angles: [f64; 3], inverse: bool) -> [f64; 3] {
        if self == CropGeometry::Planar {
            return angles;
        }
        let r = self.view_rotation(ray);
        let r = if inverse { r.transpose() } else { r };
        let c = Convention::PROJECT;
        let m = r * c.to_matrix(EulerDeg::new(angles[0], angles[1], angles[2]));
        c.from_matrix(&m).as_array()
    }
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
/// box outside the image are holes. Under a `geometry` other than the paper's the same is done
/// in the view camera ([`crop_in_view`]).
pub fn crop(
    depth: &DepthImage,
    k: &Intrinsics,
    spec: &CropSpec,
    geometry: CropGeometry,
    factor: f64,
    size: usize,
) -> Result<Crop, CropError> {
    crop_rolled(depth, k, spec, geometry, 0.0, factor, size)
}

/// [`crop`] in the camera [`CropGeometry::rolled_view`] turned `roll_deg` about the head
/// centre's ray (a test-time augmentation; roll 0 is `crop` itself).
pub fn crop_rolled(
    depth: &DepthImage,
    k: &Intrinsics,
    spec: &CropSpec,
    geometry: CropGeometry,
    roll_deg: f64,
    factor: f64,
    size: usize,
) -> Result<Crop, CropError> {
    if !(spec.z_mm.is_finite() && spec.z_mm > 1.0) {
        return Err(CropError::BadDepth(spec.z_mm));
    }
    if !spec.center_px.iter().all(|c| c.is_finite()) {
        return Err(CropError::BadCenter(spec.center_px));
    }
    if roll_deg != 0.0 {
        let view = geometry.rolled_view(spec.ray(k), roll_deg);
        return Ok(crop_in_view(depth, k, spec, &view, factor, size));
    }
    if geometry != CropGeometry::Planar {
        let view = geometry.view_rotation(spec.ray(k));
        return Ok(crop_in_view(depth, k, spec, &view, factor, size));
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

/// The crop box in normalised view-image coordinates: top-left `x0, y0`, its side, and the
/// head centre's view depth (the paper's `w = fx R / Z` over `fx`, with `Z` the view's).
struct ViewBox {
    x0: f64,
    y0: f64,
    side: f64,
    z: f64,
}

fn view_box(k: &Intrinsics, spec: &CropSpec, view: &DMat3, factor: f64) -> ViewBox {
    let [u, v] = spec.center_px;
    let centre = view.transpose() * k.backproject(u, v, spec.z_mm);
    let z = centre.z;
    let side = R_MM / z * factor;
    ViewBox {
        x0: centre.x / z - side / 2.0,
        y0: centre.y / z - side / 2.0,
        side,
        z,
    }
}

/// Camera pixel of the view-image point `(a, b)` (normalised coordinates); `None` behind the
/// camera.
fn view_to_pixel(k: &Intrinsics, view: &DMat3, a: f64, b: f64) -> Option<[f64; 2]> {
    k.project(*view * DVec3::new(a, b, 1.0)).map(|p| [p.x, p.y])
}

/// The camera pixels of a view box's corners, clockwise from the top left (NaN behind the
/// camera, which no head in front of it gives).
fn view_box_corners(k: &Intrinsics, view: &DMat3, b: &ViewBox) -> [[f64; 2]; 4] {
    let s = b.side;
    [(0.0, 0.0), (s, 0.0), (s, s), (0.0, s)]
        .map(|(da, db)| view_to_pixel(k, view, b.x0 + da, b.y0 + db).unwrap_or([f64::NAN; 2]))
}

/// The crop's outline in the camera image, pixels, clockwise from the top left: the paper's box,
/// or under another geometry the view box's image (a quadrilateral), for overlays.
pub fn crop_outline(k: &Intrinsics, spec: &CropSpec, geometry: CropGeometry) -> [[f64; 2]; 4] {
    match geometry {
        CropGeometry::Planar => {
            let b = crop_box(spec, k, 1.0);
            [
                [b.x0, b.y0],
                [b.x0 + b.w, b.y0],
                [b.x0 + b.w, b.y0 + b.h],
                [b.x0, b.y0 + b.h],
            ]
        }
        g => {
            let view = g.view_rotation(spec.ray(k));
            view_box_corners(k, &view, &view_box(k, spec, &view, 1.0))
        }
    }
}

/// [`crop`] in a virtual camera of the same centre and focal lengths turned by `view` (view
/// frame to camera frame): its box is the paper's around the head centre's projection in the
/// view image with the centre's view depth as `Z`, and its values are depths along the view's
/// axis. Every camera pixel whose centre falls in an output pixel's footprint (in the view
/// image) is averaged, as the planar crop does; an output pixel whose footprint holds no pixel
/// centre (upsampling) takes the pixel under its own centre. With `view` the identity this is
/// the planar crop up to rounding at footprint edges.
pub fn crop_in_view(
    depth: &DepthImage,
    k: &Intrinsics,
    spec: &CropSpec,
    view: &DMat3,
    factor: f64,
    size: usize,
) -> Crop {
    let to_view = view.transpose();
    let vb = view_box(k, spec, view, factor);
    let ViewBox { x0, y0, side, z } = vb;
    let (iw, ih) = (depth.width as i64, depth.height as i64);
    // The box's image in the camera: a quadrilateral, inside the hull of its corners' images.
    let (mut u_lo, mut u_hi, mut v_lo, mut v_hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for [u, v] in view_box_corners(k, view, &vb) {
        (u_lo, u_hi, v_lo, v_hi) = (u_lo.min(u), u_hi.max(u), v_lo.min(v), v_hi.max(v));
    }
    let clip = |v: f64, n: i64| (v.clamp(-1.0, n as f64) as i64).clamp(0, n);
    let (px_lo, px_hi) = (clip(u_lo.floor(), iw), clip(u_hi.ceil() + 1.0, iw));
    let (py_lo, py_hi) = (clip(v_lo.floor(), ih), clip(v_hi.ceil() + 1.0, ih));
    // Depth along the view's axis of camera pixel (x, y) measured at d, relative to the centre.
    let value = |x: i64, y: i64, d: u16| -> f32 {
        ((to_view * k.backproject(x as f64, y as f64, d as f64)).z - z)
            .clamp(-DEPTH_HALF_RANGE_MM as f64, DEPTH_HALF_RANGE_MM as f64) as f32
    };
    let n = size * size;
    let (mut sum, mut count, mut covered) = (vec![0.0f64; n], vec![0u32; n], vec![false; n]);
    for y in py_lo..py_hi {
        for x in px_lo..px_hi {
            let q = to_view * k.backproject(x as f64, y as f64, 1.0);
            if q.z <= 0.0 {
                continue;
            }
            let ox = ((q.x / q.z - x0) / side * size as f64).floor();
            let oy = ((q.y / q.z - y0) / side * size as f64).floor();
            if ox < 0.0 || oy < 0.0 || ox >= size as f64 || oy >= size as f64 {
                continue;
            }
            let o = oy as usize * size + ox as usize;
            covered[o] = true;
            let d = depth.data[(y * iw + x) as usize];
            if d > 0 {
                sum[o] += value(x, y, d) as f64;
                count[o] += 1;
            }
        }
    }
    let mut data = vec![f32::NAN; n];
    for oy in 0..size {
        for ox in 0..size {
            let o = oy * size + ox;
            if count[o] > 0 {
                data[o] = (sum[o] / count[o] as f64) as f32;
            } else if !covered[o] {
                let a = x0 + (ox as f64 + 0.5) * side / size as f64;
                let b = y0 + (oy as f64 + 0.5) * side / size as f64;
                let Some([u, v]) = view_to_pixel(k, view, a, b) else {
                    continue;
                };
                let (u, v) = (u.round() as i64, v.round() as i64);
                if (0..iw).contains(&u) && (0..ih).contains(&v) {
                    let d = depth.data[(v * iw + u) as usize];
                    if d > 0 {
                        data[o] = value(u, v, d);
                    }
                }
            }
        }
    }
    Crop { size, data }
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
/// It flips rows of `size`, so `x` may hold any number of stacked inputs: each is flipped.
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
    geometry: CropGeometry,
) -> Result<Vec<f32>, CropError> {
    network_input_rolled(depth, k, spec, geometry, 0.0)
}

/// [`network_input`] of the crop turned `roll_deg` about the head centre's ray
/// ([`crop_rolled`]).
pub fn network_input_rolled(
    depth: &DepthImage,
    k: &Intrinsics,
    spec: &CropSpec,
    geometry: CropGeometry,
    roll_deg: f64,
) -> Result<Vec<f32>, CropError> {
    let wide = crop_rolled(depth, k, spec, geometry, roll_deg, WIDE_FACTOR, WIDE_SIZE)?;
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

    fn wide_crop(img: &DepthImage, k: &Intrinsics, spec: &CropSpec, g: CropGeometry) -> Crop {
        crop(img, k, spec, g, WIDE_FACTOR, WIDE_SIZE).unwrap()
    }

    #[test]
    fn a_moved_crop_centre_is_the_offset_point_seen_by_the_camera() {
        let k = Intrinsics::KINECT_V1;
        let spec = CropSpec {
            center_px: [300.5, 210.25],
            z_mm: 950.0,
        };
        assert_eq!(spec.moved(&k, [0.0; 3]).unwrap(), spec);
        // 2 mm along x at 950 mm is fx * 2 / 950 pixels to the right, nothing else.
        let m = spec.moved(&k, [2.0, 0.0, 0.0]).unwrap();
        assert!((m.center_px[0] - spec.center_px[0] - k.fx * 2.0 / 950.0).abs() < 1e-9);
        assert!((m.center_px[1] - spec.center_px[1]).abs() < 1e-9);
        assert_eq!(m.z_mm, 950.0);
        // Any offset: the new centre seen back in 3D is the old one plus the offset.
        let o = [-3.0, 4.5, 50.0];
        let z = spec.moved(&k, o).unwrap();
        let (p, q) = (
            k.backproject(spec.center_px[0], spec.center_px[1], spec.z_mm),
            k.backproject(z.center_px[0], z.center_px[1], z.z_mm),
        );
        assert!((q - p - DVec3::from_array(o)).length() < 1e-9, "{p} {q}");
        assert_eq!(z.z_mm, 1000.0);
        assert!(
            spec.moved(&k, [0.0, 0.0, -2000.0]).is_none(),
            "behind the camera"
        );
    }

    /// Depth (mm, rounded) of a plane through `c` facing the camera with a ball in front of it,
    /// off the centre, both turned by `rot` about the camera centre.
    fn plane_and_ball(k: &Intrinsics, c: DVec3, rot: DMat3) -> DepthImage {
        let n = rot * DVec3::new(0.3, -0.4, -1.0).normalize();
        let ball = rot * (c + DVec3::new(45.0, -25.0, -70.0));
        let data = (0..k.height)
            .flat_map(|v| (0..k.width).map(move |u| (u, v)))
            .map(|(u, v)| {
                let r = k.backproject(u as f64, v as f64, 1.0);
                let mut t = n.dot(c) / n.dot(r);
                // |t r - ball| = 50: the nearer root.
                let (a, b, q) = (r.dot(r), -2.0 * r.dot(ball), ball.dot(ball) - 2500.0);
                let disc = b * b - 4.0 * a * q;
                if disc >= 0.0 {
                    t = t.min((-b - disc.sqrt()) / (2.0 * a));
                }
                (t * r.z).round() as u16
            })
            .collect();
        DepthImage {
            width: k.width,
            height: k.height,
            data,
        }
    }

    #[test]
    fn a_rolled_crop_is_the_crop_of_the_scene_rolled_back_about_the_ray() {
        let k = Intrinsics::KINECT_V1;
        let spec = CropSpec {
            center_px: [410.0, 150.0],
            z_mm: 900.0,
        };
        let c = k.backproject(spec.center_px[0], spec.center_px[1], spec.z_mm);
        let ray = spec.ray(&k);
        let scene = plane_and_ball(&k, c, DMat3::IDENTITY);
        let mean_abs = |a: &Crop, b: &Crop| {
            let d: Vec<f32> = a
                .data
                .iter()
                .zip(&b.data)
                .filter(|(x, y)| !x.is_nan() && !y.is_nan())
                .map(|(x, y)| (x - y).abs())
                .collect();
            assert!(d.len() > 4000, "{} pixels in both", d.len());
            d.iter().sum::<f32>() / d.len() as f32
        };
        for g in [CropGeometry::Planar, CropGeometry::Tilt] {
            let at = |img: &DepthImage, roll: f64| {
                crop_rolled(img, &k, &spec, g, roll, WIDE_FACTOR, WIDE_SIZE).unwrap()
            };
            // Roll 0 is the crop itself, bit for bit.
            let plain = wide_crop(&scene, &k, &spec, g);
            let zero = at(&scene, 0.0);
            assert!(
                plain
                    .data
                    .iter()
                    .zip(&zero.data)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
            for roll in [12.0, -7.0] {
                let back = plane_and_ball(&k, c, ray_roll(ray, roll).transpose());
                let same = mean_abs(&at(&scene, roll), &wide_crop(&back, &k, &spec, g));
                let unrolled = mean_abs(&at(&scene, roll), &plain);
                assert!(
                    same < 1.0,
                    "{g:?} {roll}: {same} mm from the rolled-back scene"
                );
                assert!(unrolled > 5.0 * same, "{g:?} {roll}: {unrolled} vs {same}");
            }
        }
    }

    #[test]
    fn a_rolled_crops_prediction_turns_back_to_the_pose() {
        // A perfect network shown the rolled crop reads the pose of the head rolled back by
        // -roll about the ray, in the geometry's view axes (the test above): to_camera_rolled
        // must return the head's own pose.
        let ray = [0.21, -0.13];
        let c = Convention::PROJECT;
        for g in [CropGeometry::Planar, CropGeometry::Tilt] {
            for (pose, roll) in [([10.0, -60.0, 25.0], 6.0), ([-35.0, 20.0, -40.0], -9.0)] {
                let r = c.to_matrix(EulerDeg::new(pose[0], pose[1], pose[2]));
                let seen = c
                    .from_matrix(&(ray_roll(ray, roll).transpose() * r))
                    .as_array();
                let back = g.to_camera_rolled(ray, roll, g.to_view(ray, seen));
                for i in 0..3 {
                    assert!((back[i] - pose[i]).abs() < 1e-9, "{g:?} {back:?} {pose:?}");
                }
                assert_eq!(
                    g.to_camera_rolled(ray, 0.0, pose),
                    g.to_camera(ray, pose),
                    "roll 0"
                );
                // And a roll changes the answer (the test can fail).
                let wrong = g.to_camera(ray, g.to_view(ray, seen));
                assert!((wrong[2] - pose[2]).abs() + (wrong[0] - pose[0]).abs() > 1.0);
            }
        }
    }

    #[test]
    fn the_roll_grid_is_none_then_both_ways() {
        assert_eq!(roll_grid(4.0), vec![0.0, -4.0, 4.0]);
    }

    #[test]
    fn the_center_grid_is_the_centre_then_eight_distinct_moves() {
        let g = center_grid(2.5);
        assert_eq!(g.len(), 9);
        assert_eq!(g[0], [0.0; 3]);
        for (i, a) in g.iter().enumerate() {
            assert_eq!(a[2], 0.0);
            assert!(a[0].abs() <= 2.5 && a[1].abs() <= 2.5);
            for b in &g[i + 1..] {
                assert_ne!(a, b);
            }
        }
        // Symmetric: opposite moves cancel.
        let sum = g.iter().fold([0.0; 2], |s, o| [s[0] + o[0], s[1] + o[1]]);
        assert_eq!(sum, [0.0; 2]);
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
        let c = crop(&img, &k, &spec, CropGeometry::Planar, 1.0, 64).unwrap();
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
        let wide = wide_crop(&img, &k, &spec, CropGeometry::Planar);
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
        for (geometry, center_px) in [
            (CropGeometry::Planar, [310.3, 250.7]),
            (CropGeometry::Tilt, [310.3, 250.7]),
            (CropGeometry::Tilt, [200.6, 95.2]),
        ] {
            let spec = CropSpec {
                center_px,
                z_mm: 1000.0,
            };
            let wide = wide_crop(&img, &k, &spec, geometry);
            let direct = crop(&img, &k, &spec, geometry, 1.0, INPUT_SIZE).unwrap();
            let win = center_window(&wide);
            let same = win
                .data
                .iter()
                .zip(&direct.data)
                .filter(|(a, b)| (*a - *b).abs() < 1e-3)
                .count();
            assert!(
                same >= 64 * 64 * 99 / 100,
                "{geometry:?} {center_px:?}: {same}"
            );
        }
    }

    #[test]
    fn the_view_crop_in_the_cameras_own_axes_is_the_planar_crop() {
        let k = Intrinsics::KINECT_V1;
        let mut img = flat(640, 480, 0);
        for (i, d) in img.data.iter_mut().enumerate() {
            *d = if i % 13 == 0 {
                0
            } else {
                900 + (i % 211) as u16
            };
        }
        // (Not at whole pixels: there the middle footprint edge runs through the centre pixel,
        // and which side gets it is a rounding tie.)
        for center_px in [[310.3, 250.7], [120.4, 90.6], [600.2, 400.3]] {
            let spec = CropSpec {
                center_px,
                z_mm: 1000.0,
            };
            let planar = wide_crop(&img, &k, &spec, CropGeometry::Planar);
            let view = crop_in_view(&img, &k, &spec, &DMat3::IDENTITY, WIDE_FACTOR, WIDE_SIZE);
            let same = |a: f32, b: f32| (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-3;
            let n = planar
                .data
                .iter()
                .zip(&view.data)
                .filter(|(a, b)| same(**a, **b))
                .count();
            assert!(n >= WIDE_SIZE * WIDE_SIZE * 99 / 100, "{center_px:?}: {n}");
        }
        // On the image's middle row the tilted view is the camera itself.
        let spec = CropSpec {
            center_px: [200.0, k.cy],
            z_mm: 800.0,
        };
        assert_eq!(
            CropGeometry::Tilt.view_rotation(spec.ray(&k)),
            DMat3::IDENTITY
        );
    }

    #[test]
    fn a_plane_facing_the_tilted_view_is_flat_in_its_crop() {
        // A head centre high in the image, and a plane through it square to the ray's vertical
        // part (the tilted view's axis): flat in the tilt crop, sloped in the planar one.
        let k = Intrinsics::KINECT_V1;
        let spec = CropSpec {
            center_px: [400.0, 90.0],
            z_mm: 1000.0,
        };
        let r = spec.ray(&k);
        let c = DVec3::new(r[0], r[1], 1.0) * spec.z_mm;
        let n = DVec3::new(0.0, r[1], 1.0).normalize();
        let mut img = flat(640, 480, 0);
        for y in 0..480 {
            for x in 0..640 {
                let dir = DVec3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0);
                img.data[y * 640 + x] = (n.dot(c) / n.dot(dir)).round() as u16;
            }
        }
        let spread = |g: CropGeometry| {
            let c = crop(&img, &k, &spec, g, 1.0, INPUT_SIZE).unwrap();
            let v: Vec<f32> = c.data.iter().copied().filter(|v| !v.is_nan()).collect();
            assert!(v.len() > 64 * 60, "{g:?}: {} measured", v.len());
            v.iter().fold(0.0f32, |m, x| m.max(x.abs()))
        };
        let (tilt, planar) = (spread(CropGeometry::Tilt), spread(CropGeometry::Planar));
        assert!(
            tilt < 1.0,
            "tilt crop of the facing plane reaches {tilt} mm"
        );
        assert!(
            planar > 25.0,
            "planar crop of the same plane only reaches {planar} mm"
        );
    }

    #[test]
    fn the_crop_outline_is_the_box_or_the_tilted_views_trapezoid() {
        let k = Intrinsics::KINECT_V1;
        let at = |v: f64| CropSpec {
            center_px: [400.0, v],
            z_mm: 900.0,
        };
        let planar = crop_outline(&k, &at(k.cy), CropGeometry::Planar);
        let b = crop_box(&at(k.cy), &k, 1.0);
        assert_eq!(planar[0], [b.x0, b.y0]);
        assert_eq!(planar[2], [b.x0 + b.w, b.y0 + b.h]);
        for (p, t) in planar
            .iter()
            .zip(crop_outline(&k, &at(k.cy), CropGeometry::Tilt))
        {
            assert!(
                (p[0] - t[0]).abs() < 1e-9 && (p[1] - t[1]).abs() < 1e-9,
                "{p:?} {t:?}"
            );
        }
        // High in the image the tilted view's box images as a trapezoid around the centre.
        let t = crop_outline(&k, &at(60.0), CropGeometry::Tilt);
        let (top, bottom) = (t[1][0] - t[0][0], t[2][0] - t[3][0]);
        assert!((top - bottom).abs() > 1.0, "{t:?}");
        let mid = (t[0][1] + t[3][1]) / 2.0;
        assert!((mid - 60.0).abs() < 10.0, "{t:?}");
    }

    #[test]
    fn the_tilted_view_shifts_only_the_pitch() {
        let k = Intrinsics::KINECT_V1;
        for v in [20.0, 150.0, 240.0, 333.3, 470.0] {
            let ray = CropSpec {
                center_px: [500.0, v],
                z_mm: 900.0,
            }
            .ray(&k);
            // The view is turned about x by the centre's elevation: pitch moves by that much.
            let beta = ray[1].atan().to_degrees();
            for a in [[0.0, 0.0, 0.0], [-40.0, 60.0, 30.0], [55.0, -75.0, -50.0]] {
                let g = CropGeometry::Tilt;
                let view = g.to_view(ray, a);
                let want = [a[0] + beta, a[1], a[2]];
                for i in 0..3 {
                    assert!(
                        (view[i] - want[i]).abs() < 1e-9,
                        "{v}: {a:?} -> {view:?}, want {want:?}"
                    );
                }
                let back = g.to_camera(ray, view);
                for i in 0..3 {
                    assert!((back[i] - a[i]).abs() < 1e-9, "{back:?} {a:?}");
                }
                assert_eq!(CropGeometry::Planar.to_view(ray, a), a);
            }
        }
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
            assert!(crop(&img, &k, &spec, CropGeometry::Planar, 1.0, 8).is_err());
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
