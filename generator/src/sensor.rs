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
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::mesh::Material;
use crate::raster::{NO_TRIANGLE, RenderTarget, triangle_normal};
use crate::sample::{Range, mix, stage_seed};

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
    /// Kinect v2 time of flight (flying pixels, 1 mm steps, amplitude-dependent noise).
    KinectV2(Box<KinectV2>),
}

impl Sensor {
    pub fn name(&self) -> &'static str {
        match self {
            Sensor::Clean => "clean",
            Sensor::KinectV1(_) => "kinect-v1",
            Sensor::KinectV2(_) => "kinect-v2",
        }
    }

    /// A sensor by its `--sensor` name: `clean`, `kinect-v1`, `kinect-v2`, or either Kinect with
    /// `-random` (every parameter drawn per frame from its randomisation range).
    pub fn named(name: &str) -> Option<Sensor> {
        Some(match name {
            "clean" => Sensor::Clean,
            "kinect-v1" => Sensor::KinectV1(Box::default()),
            "kinect-v1-random" => Sensor::KinectV1(Box::new(KinectV1::randomised())),
            "kinect-v2" => Sensor::KinectV2(Box::default()),
            "kinect-v2-random" => Sensor::KinectV2(Box::new(KinectV2::randomised())),
            _ => None?,
        })
    }

    /// The names [`Sensor::named`] accepts.
    pub const NAMES: [&'static str; 5] = [
        "kinect-v1",
        "kinect-v1-random",
        "kinect-v2",
        "kinect-v2-random",
        "clean",
    ];

    /// Set one parameter, `NAME=VALUE` or `NAME=MIN..MAX` (the config.json field names).
    pub fn set(&mut self, assignment: &str) -> Result<(), String> {
        match self {
            Sensor::Clean => Err("the clean sensor has no parameters".into()),
            Sensor::KinectV1(p) => set_param(p.as_mut(), assignment),
            Sensor::KinectV2(p) => set_param(p.as_mut(), assignment),
        }
    }
}

/// Set one field of a parameter struct from `name=value` or `name=min..max` (its JSON field
/// names; a dotted name such as `hair_styles.short` reaches into a nested struct; ranges take
/// either form, plain numbers the first, flags `true`/`false`). The one override mechanism of
/// every sensor model and of the scene.
pub fn set_param<T: Serialize + DeserializeOwned>(
    params: &mut T,
    assignment: &str,
) -> Result<(), String> {
    let (name, value) = assignment
        .split_once('=')
        .ok_or_else(|| "expected NAME=VALUE".to_string())?;
    let mut json = serde_json::to_value(&*params).map_err(|e| e.to_string())?;
    let mut slot = &mut json;
    let mut path = String::new();
    for part in name.trim().split('.') {
        let obj = slot
            .as_object_mut()
            .ok_or_else(|| format!("`{path}` is a value, not a group of parameters"))?;
        path = if path.is_empty() {
            part.to_string()
        } else {
            format!("{path}.{part}")
        };
        let mut names: Vec<&String> = obj.keys().collect();
        names.sort();
        let known = names
            .iter()
            .map(|n| n.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        slot = obj
            .get_mut(part)
            .ok_or_else(|| format!("unknown parameter `{path}`; known: {known}"))?;
    }
    let is_range = slot
        .as_object()
        .is_some_and(|o| o.len() == 2 && o.contains_key("min") && o.contains_key("max"));
    *slot = if is_range {
        let r: Range = value.parse()?;
        serde_json::to_value(r).map_err(|e| e.to_string())?
    } else if slot.is_object() {
        return Err(format!(
            "`{path}` is a group of parameters: set one of its fields, `{path}.NAME=VALUE`"
        ));
    } else if slot.is_boolean() {
        parsed::<bool>(value, "true or false")?
    } else if slot.is_u64() {
        parsed::<u64>(value, "a whole number")?
    } else {
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("`{value}` is not a number"))?;
        serde_json::json!(v)
    };
    *params = serde_json::from_value(json).map_err(|e| format!("`{value}`: {e}"))?;
    Ok(())
}

/// `value` parsed as a `T`, as JSON, or an error saying what it should have been.
fn parsed<T: std::str::FromStr + Serialize>(
    value: &str,
    what: &str,
) -> Result<serde_json::Value, String> {
    let v: T = value
        .trim()
        .parse()
        .map_err(|_| format!("`{value}` is not {what}"))?;
    Ok(serde_json::json!(v))
}

/// Material blob dropout, shared by the Kinect models: seed probability per pixel by material,
/// each seed grown to a random connected blob of lognormal size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlobDropout {
    pub dropout_hair: Range,
    pub dropout_eye: Range,
    pub dropout_glasses: Range,
    pub dropout_skin: Range,
    /// Blob size (px): lognormal with this median and log-sd, clipped to `blob_max_px`.
    pub blob_median_px: f64,
    pub blob_log_sd: f64,
    pub blob_max_px: u32,
}

impl BlobDropout {
    /// Seed probabilities for skin, eye, hair, glasses.
    fn draw<R: rand::Rng>(&self, rng: &mut R) -> [f64; 4] {
        [
            self.dropout_skin.sample(rng),
            self.dropout_eye.sample(rng),
            self.dropout_hair.sample(rng),
            self.dropout_glasses.sample(rng),
        ]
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

/// Defaults: kinect.md Part 2's stages; their values fitted (session 18) against the three Biwi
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

    fn draw(&self, seed: u64) -> KinectV2Drawn {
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
        Sensor::KinectV2(p) => {
            let drawn = p.draw(seed);
            let img = kinect_v2(view, p, &drawn, seed);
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
    /// The pixel bounds `(x0, y0, x1, y1)` grown by `margin` on every side and `extra_left`
    /// more on the left (where a projector shadow falls), clipped to an `iw` x `ih` image.
    fn around(
        (bx0, by0, bx1, by1): (u32, u32, u32, u32),
        margin: usize,
        extra_left: usize,
        iw: usize,
        ih: usize,
    ) -> Region {
        let x0 = (bx0 as usize).saturating_sub(margin + extra_left);
        let y0 = (by0 as usize).saturating_sub(margin);
        let x1 = (bx1 as usize + margin).min(iw - 1);
        let y1 = (by1 as usize + margin).min(ih - 1);
        Region {
            x0,
            y0,
            w: x1 - x0 + 1,
            h: y1 - y0 + 1,
        }
    }

    fn len(&self) -> usize {
        self.w * self.h
    }
}

const INVALID: f32 = f32::NEG_INFINITY;
/// Raw-disparity difference between neighbours that counts as a depth step (about 14 mm at 0.9 m;
/// a surface would need to be steeper than about 84 degrees to reach it continuously).
const STEP_K: f32 = 6.0;
/// Owner of a pixel: a rendered surface (kept), or the implicit wall behind it (sensed, then
/// removed at stage 10).
const SURFACE: u8 = 1;
const WALL: u8 = 0;

/// A small, fast, portable generator (wyrand) for the per-pixel draws; ChaCha is kept for
/// parameter draws. Its Gaussian is Irwin-Hall of four 16-bit uniforms (unit variance, tails cut
/// at 3.46 sigma), which is plenty for sub-pixel jitter and noise that is blurred anyway.
struct FastRng(u64);

impl FastRng {
    fn new(seed: u64) -> Self {
        FastRng(seed)
    }
    const STEP: u64 = 0xa076_1d64_78bd_642f;
    /// Advance by `n` draws of [`FastRng::next`] at once (the state is a counter).
    #[inline]
    fn skip(&mut self, n: u64) {
        self.0 = self.0.wrapping_add(n.wrapping_mul(Self::STEP));
    }
    #[inline]
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(Self::STEP);
        let t = (self.0 as u128).wrapping_mul((self.0 ^ 0xe703_7ed1_a0b4_28db) as u128);
        ((t >> 64) ^ t) as u64
    }
    #[inline]
    fn uniform(&mut self) -> f32 {
        (self.next() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
    #[inline]
    fn gauss(&mut self) -> f32 {
        Self::gauss_of(self.gauss_sum())
    }
    /// The integer part of [`FastRng::gauss`]: the sum of four 16-bit uniforms.
    #[inline]
    fn gauss_sum(&mut self) -> u32 {
        let v = self.next();
        ((v & 0xffff) + ((v >> 16) & 0xffff) + ((v >> 32) & 0xffff) + (v >> 48)) as u32
    }
    /// [`FastRng::gauss`] of a [`FastRng::gauss_sum`].
    #[inline]
    fn gauss_of(s: u32) -> f32 {
        (s as f32 * (1.0 / 65536.0) - 2.0) * 1.732_050_8
    }
}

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

/// `v` at length `n`, keeping its allocation and (stale) contents: for buffers a stage
/// overwrites whole.
#[inline]
fn sized<T: Clone + Default>(v: &mut Vec<T>, n: usize) {
    v.resize(n, T::default());
}

/// `v` cleared and refilled with `n` copies of `x`, keeping its allocation.
#[inline]
fn refill<T: Clone>(v: &mut Vec<T>, n: usize, x: T) {
    v.clear();
    v.resize(n, x);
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

fn kinect_v1(view: &SceneView, p: &KinectV1, d: &KinectV1Drawn, seed: u64) -> DepthImage {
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
fn v1_surfaces(view: &SceneView, d: &KinectV1Drawn, fb32: f32, r: &Region, wk: &mut V1Work) {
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
struct RowWork {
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

/// Stage 2: lateral jitter, as an uncertainty of where depth edges lie: a pixel whose jittered
/// position falls on its own continuous surface (the four taps around the position and the pixel
/// itself within `STEP_K` of each other) keeps its own disparity; elsewhere (at steps, shadows
/// and silhouettes) it takes the nearest tap's (never mixing depths across an edge). The surface
/// record follows the nearest tap.
///
/// Moving every pixel's sample by its own i.i.d. offset inside a smooth surface would be
/// unphysical for a block matcher, whose neighbouring 9x9 windows share most of their pixels (the
/// lateral error of neighbours is nearly the same): on a slope of `s` raw units it turns
/// the neighbour difference `s` into `s (1 + N(0, 0.7))`, which with the kinect.md defaults gave
/// 2.4x the real share of neighbours 2 raw steps apart and 4x the share 3 apart (`gen stats`
/// against the Biwi fixtures), and lowered the equality rate the noise level was fitted to.
///
/// For the same reason the offsets are spatially correlated (`corr` >= 1 px): drawn at the nodes
/// of a grid of spacing `corr` (a hash of the seed and the node, so no stream to skip) and
/// interpolated bilinearly, rescaled to standard deviation `js` at every position and cut at
/// the i.i.d. draws' +-2 sqrt(3) sigma. Independent offsets per pixel made the silhouette ragged
/// (perimeter 1.25x its smoothed length against the real 1.07) and left many 1-4 px holes where
/// single pixels jumped across a step.
#[inline(never)]
fn v1_jitter(r: &Region, js: f32, corr: f32, wall_k: f32, seed: u64, wk: &mut V1Work) {
    let (w, h, n) = (r.w, r.h, r.len());
    let mut rng = FastRng::new(seed);
    sized(&mut wk.k, n);
    sized(&mut wk.taps_j, n);
    let (wmax, hmax) = ((w - 1) as f32, (h - 1) as f32);
    let (kraw, taps) = (&wk.kraw[..n], &wk.taps[..n]);
    let (k, taps_j) = (&mut wk.k[..n], &mut wk.taps_j[..n]);
    let j = &mut wk.jit;
    j.resize(w);
    wk.jspans.clear();
    for y in 0..h {
        // A pixel's taps lie within `jitter_span`'s reach of it. Where all of them are lit wall
        // the result is the wall's k and record whatever the draws, so those pixels only
        // advance the random stream.
        let (lo, hi) = jitter_span(&wk.spans, y, h, w, js);
        wk.jspans.push((lo, hi));
        let row = y * w..(y + 1) * w;
        for part in [row.start..row.start + lo, row.start + hi..row.end] {
            k[part.clone()].fill(wall_k);
            taps_j[part].fill(WALL_TAP);
        }
        if corr >= 1.0 {
            j.correlated_row(y, lo, hi, js, corr, seed);
        } else {
            rng.skip(2 * lo as u64);
            // The draws, in stream order: x offset, then y offset, pixel by pixel.
            for x in lo..hi {
                j.gx[x] = rng.gauss_sum();
                j.gy[x] = rng.gauss_sum();
            }
            rng.skip(2 * (w - hi) as u64);
            for x in lo..hi {
                j.ox[x] = FastRng::gauss_of(j.gx[x]) * js;
                j.oy[x] = FastRng::gauss_of(j.gy[x]) * js;
            }
        }
        // Sample positions, clamped into the region, their cell and the nearest pixel
        // (vectorised).
        let yf = y as f32;
        let (xf, ox, oy) = (&j.xf[..w], &j.ox[..w], &j.oy[..w]);
        let (fx0s, fy0s) = (&mut j.fx0[..w], &mut j.fy0[..w]);
        let (nxs, nys) = (&mut j.nx[..w], &mut j.ny[..w]);
        for x in lo..hi {
            let sx = (xf[x] + ox[x]).max(0.0).min(wmax);
            let sy = (yf + oy[x]).max(0.0).min(hmax);
            fx0s[x] = trunc_small(sx);
            fy0s[x] = trunc_small(sy);
            nxs[x] = trunc_small(sx + 0.5);
            nys[x] = trunc_small(sy + 0.5);
        }
        // The pixel's own disparity where the position stays on its continuous surface, else
        // the nearest tap's.
        for x in lo..hi {
            let (fx0, fy0) = (j.fx0[x] as usize, j.fy0[x] as usize);
            let (fx1, fy1) = ((fx0 + 1).min(w - 1), (fy0 + 1).min(h - 1));
            let taps4 = [
                kraw[fy0 * w + fx0],
                kraw[fy0 * w + fx1],
                kraw[fy1 * w + fx0],
                kraw[fy1 * w + fx1],
            ];
            let lo = min_k(min_k(taps4[0], taps4[1]), min_k(taps4[2], taps4[3]));
            let hi = max_k(max_k(taps4[0], taps4[1]), max_k(taps4[2], taps4[3]));
            let li = y * w + x;
            let ni = j.ny[x] as usize * w + j.nx[x] as usize;
            let own = kraw[li];
            // An invalid `own` is -inf: its difference is never within the step limit.
            k[li] = if lo > INVALID && hi - lo <= STEP_K && (own - taps4[0]).abs() <= STEP_K {
                own
            } else {
                kraw[ni]
            };
            taps_j[li] = taps[ni];
        }
    }
}

/// Row buffers of [`v1_jitter`].
#[derive(Default)]
struct JitterWork {
    xf: Vec<f32>,
    gx: Vec<u32>,
    gy: Vec<u32>,
    /// Offsets (px) of the row's sample positions.
    ox: Vec<f32>,
    oy: Vec<f32>,
    /// Correlated jitter: the grid node rows around the current row (x and y offsets of unit
    /// variance per node column) and which node row `nodes0` holds.
    nodes0: Vec<[f32; 2]>,
    nodes1: Vec<[f32; 2]>,
    node_row: Option<usize>,
    /// The node rows blended at the current row, and per column `(node, weight, rescaling)` for
    /// the spacing `node_corr`.
    nodes_y: Vec<[f32; 2]>,
    node_x: Vec<(u32, f32, f32)>,
    node_corr: f32,
    fx0: Vec<i32>,
    fy0: Vec<i32>,
    nx: Vec<i32>,
    ny: Vec<i32>,
}

impl JitterWork {
    fn resize(&mut self, w: usize) {
        self.xf.clear();
        self.xf.extend((0..w).map(|x| x as f32));
        for v in [&mut self.gx, &mut self.gy] {
            refill(v, w, 0);
        }
        for v in [&mut self.ox, &mut self.oy] {
            refill(v, w, 0.0);
        }
        self.node_row = None;
        // The column table depends on the width: rebuilt on first use.
        self.node_corr = 0.0;
        for v in [&mut self.fx0, &mut self.fy0, &mut self.nx, &mut self.ny] {
            refill(v, w, 0);
        }
    }
}

impl JitterWork {
    /// Offsets of pixels `lo..hi` of row `y` from the node grid of spacing `corr` (see
    /// [`v1_jitter`]). Bilinear weights are separable, and so is the rescaling to unit variance
    /// (the weights' sum of squares is the x factor's times the y factor's): the node rows are
    /// blended in y once per row, then each pixel blends two node columns.
    fn correlated_row(&mut self, y: usize, lo: usize, hi: usize, js: f32, corr: f32, seed: u64) {
        let w = self.xf.len();
        let inv = 1.0 / corr;
        let cols = ((w as f32 * inv) as usize) + 2;
        if self.node_corr != corr {
            // Per column: the node to its left, the blend weight, the x rescaling.
            self.node_x.clear();
            self.node_x.extend((0..w).map(|x| {
                let tx = x as f32 * inv;
                let ix = tx as usize;
                let fx = tx - ix as f32;
                let norm = 1.0 / ((1.0 - fx) * (1.0 - fx) + fx * fx).sqrt();
                (ix as u32, fx, norm)
            }));
            self.node_corr = corr;
            self.node_row = None;
        }
        let ty = y as f32 * inv;
        let iy = ty as usize;
        let fy = ty - iy as f32;
        if self.node_row != Some(iy) {
            let fill = |v: &mut Vec<[f32; 2]>, row: usize| {
                v.clear();
                v.extend((0..cols).map(|ix| {
                    let node = mix(seed ^ ((row as u64) << 32 | ix as u64));
                    [node_gauss(node), node_gauss(mix(node))]
                }));
            };
            if self.node_row == Some(iy.wrapping_sub(1)) {
                std::mem::swap(&mut self.nodes0, &mut self.nodes1);
            } else {
                fill(&mut self.nodes0, iy);
            }
            fill(&mut self.nodes1, iy + 1);
            self.node_row = Some(iy);
        }
        let ynorm = js / ((1.0 - fy) * (1.0 - fy) + fy * fy).sqrt();
        self.nodes_y.clear();
        self.nodes_y
            .extend(self.nodes0.iter().zip(&self.nodes1).map(|(a, b)| {
                [
                    ((1.0 - fy) * a[0] + fy * b[0]) * ynorm,
                    ((1.0 - fy) * a[1] + fy * b[1]) * ynorm,
                ]
            }));
        let cut = 3.464 * js;
        let ny = &self.nodes_y;
        for x in lo..hi {
            let (ix, fx, norm) = self.node_x[x];
            let (a, b) = (ny[ix as usize], ny[ix as usize + 1]);
            self.ox[x] = (((1.0 - fx) * a[0] + fx * b[0]) * norm).max(-cut).min(cut);
            self.oy[x] = (((1.0 - fx) * a[1] + fx * b[1]) * norm).max(-cut).min(cut);
        }
    }
}

/// A unit-variance Gaussian (Irwin-Hall of four 16-bit uniforms, as [`FastRng::gauss`]) from a
/// 64-bit hash.
#[inline]
fn node_gauss(h: u64) -> f32 {
    let s = (h & 0xffff) + ((h >> 16) & 0xffff) + ((h >> 32) & 0xffff) + (h >> 48);
    FastRng::gauss_of(s as u32)
}

/// The pixels `lo..hi` of row `y` whose jitter taps can reach a pixel that is not lit wall:
/// the row spans of rows `y - reach..=y + reach` grown by `reach`, the farthest a tap lies from
/// its pixel (jitter `js` px, draws within +-2 sqrt(3) sigma, plus the far corner of the
/// 2x2 cell of taps).
fn jitter_span(spans: &[(usize, usize)], y: usize, h: usize, w: usize, js: f32) -> (usize, usize) {
    let reach = (js.abs() * 3.47).ceil() as usize + 1;
    let (mut lo, mut hi) = (w, 0);
    for &(a, b) in &spans[y.saturating_sub(reach)..(y + reach + 1).min(h)] {
        if a <= b {
            lo = lo.min(a);
            hi = hi.max(b);
        }
    }
    if lo > hi {
        return (0, 0);
    }
    (lo.saturating_sub(reach), (hi + reach + 1).min(w))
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

/// Stage 5: window validity (edge erosion). A correlation window fails when too many of its
/// pixels are invalid, or when it straddles a depth discontinuity and the pixel is on the far
/// side of it (raw shift k grows with depth: far pixels have the larger k). Only true steps
/// count (neighbours more than `STEP_K` raw units apart, not steep but continuous surfaces such
/// as the side of a nose), and only far pixels to the left of a near edge, where the projector
/// shadow already starts: Biwi's right-hand edges of near surfaces are direct steps with no gap
/// (kinect.md Part 4), so the block matcher keeps the near value there. Only steps across a row
/// count (the far neighbour on the left): the matcher searches along rows, so a window over a
/// step between rows (a chin over the neck, a neck over the chest) still finds its shift, and the
/// Biwi fixtures have no holes along such edges. Counting the pixels above and below as well cut
/// a band of holes `win / 2` rows high under every near surface's lower edge.
#[inline(never)]
fn v1_windows(r: &Region, d: &KinectV1Drawn, win: usize, wk: &mut V1Work) {
    let (w, h, n) = (r.w, r.h, r.len());
    let half = win / 2;
    let k = &wk.k[..n];
    // The near side of a step: a valid pixel whose left neighbour is farther by more than
    // `STEP_K` (an invalid neighbour is -inf, never farther). Steps are few (silhouettes and
    // occlusions): listed, not imaged.
    wk.edges.clear();
    for y in 0..h {
        let row = &k[y * w..(y + 1) * w];
        for x in 1..w {
            if row[x] != INVALID && row[x - 1] - row[x] > STEP_K {
                wk.edges.push((y * w + x) as u32);
            }
        }
    }
    // Invalid pixels per window: a running sum down the columns of the window's rows, then a
    // sum across the window of the column counts (zero-padded: the image edge is counted below
    // as invalid, as the window's part outside the region).
    sized(&mut wk.inv_flag, n);
    for (c, &kv) in wk.inv_flag.iter_mut().zip(k) {
        *c = !valid(kv) as u8;
    }
    let (share_lim, spread_lim) = (d.window_invalid_share as f32, d.window_spread_k as f32);
    sized(&mut wk.dropped, n);
    refill(&mut wk.col_inv, w + 2 * half, 0);
    refill(&mut wk.win_count, w, 0);
    refill(&mut wk.col_span, w, 0.0);
    for (x, c) in wk.col_span.iter_mut().enumerate() {
        *c = ((x + half + 1).min(w) - x.saturating_sub(half)) as f32;
    }
    let area = (win * win) as f32;
    let (mut ya, mut yb) = (0, 0);
    for y in 0..h {
        let (na, nb) = (y.saturating_sub(half), (y + half + 1).min(h));
        let cols = &mut wk.col_inv[half..half + w];
        for yy in yb..nb {
            for (c, v) in cols.iter_mut().zip(&wk.inv_flag[yy * w..(yy + 1) * w]) {
                *c += *v as u32;
            }
        }
        for yy in ya..na {
            for (c, v) in cols.iter_mut().zip(&wk.inv_flag[yy * w..(yy + 1) * w]) {
                *c -= *v as u32;
            }
        }
        (ya, yb) = (na, nb);
        let count = &mut wk.win_count[..w];
        count.copy_from_slice(&wk.col_inv[..w]);
        for j in 1..win {
            for (c, v) in count.iter_mut().zip(&wk.col_inv[j..j + w]) {
                *c += v;
            }
        }
        let rows = (yb - ya) as f32;
        let li0 = y * w;
        let (kr, dr) = (&k[li0..li0 + w], &mut wk.dropped[li0..li0 + w]);
        let span = &wk.col_span[..w];
        for x in 0..w {
            let counted = rows * span[x];
            let share = (count[x] as f32 + (area - counted)) / area;
            dr[x] = valid(kr[x]) & (share > share_lim);
        }
    }
    // The far side: a valid pixel whose window reaches a near edge on its right (up to
    // `win / 2` px right, `win / 2` rows up or down) nearer by more than the spread limit. The
    // sum is monotonic, so testing each edge is testing the nearest.
    for &e in &wk.edges {
        let e = e as usize;
        let (xe, ye, ke) = (e % w, e / w, k[e]);
        for yy in ye.saturating_sub(half)..(ye + half + 1).min(h) {
            let row = yy * w;
            for x in xe.saturating_sub(half)..xe {
                let kv = k[row + x];
                if valid(kv) && kv + -ke > spread_lim {
                    wk.dropped[row + x] = true;
                }
            }
        }
    }
}

/// Stage 6: grazing-angle dropout (a ramp in the projector's incidence angle, see
/// [`v1_surfaces`]), seeds dilated by one pixel.
#[inline(never)]
fn v1_grazing(r: &Region, seed: u64, wk: &mut V1Work) {
    let (w, h) = (r.w, r.h);
    let mut rng = FastRng::new(seed);
    wk.seeds.clear();
    for (y, &(lo, hi)) in wk.jspans.iter().enumerate() {
        for li in y * w + lo..y * w + hi {
            let t = &wk.taps_j[li];
            if t.bits & (TAP_SURFACE | TAP_GRAZING) != TAP_SURFACE | TAP_GRAZING || !valid(wk.k[li])
            {
                continue;
            }
            if rng.uniform() < t.pr {
                wk.seeds.push(li);
            }
        }
    }
    // Dilated over the grazing surface only (neighbours within `STEP_K` of the seed): the lost
    // blob is part of that surface. Dilating across a silhouette also dropped the first pixels
    // of the surface behind it, which left gaps right of near steps (the right-hand limbs of
    // heads over the shoulders), where Biwi has direct steps.
    let k = &wk.k;
    for &li in &wk.seeds {
        let (x, y, ks) = (li % w, li / w, k[li]);
        for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
            for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                let lj = yy * w + xx;
                if (k[lj] - ks).abs() <= STEP_K {
                    wk.dropped[lj] = true;
                }
            }
        }
    }
}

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
fn kinect_v2(view: &SceneView, p: &KinectV2, d: &KinectV2Drawn, seed: u64) -> DepthImage {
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

/// Material blob dropout over `r`: a seed with the probability of its material (`dropout`: skin,
/// eye, hair, glasses) at each surface pixel, grown to a random connected blob of lognormal size.
/// Seeds are looked for in the pixels `lo..hi` of each row (`spans`, one a row), which must hold
/// every surface pixel.
#[allow(clippy::too_many_arguments)]
fn grow_blobs(
    r: &Region,
    spans: &[(usize, usize)],
    surface_mat: impl Fn(usize) -> Option<Material>,
    p: &BlobDropout,
    dropout: [f64; 4],
    rng: &mut FastRng,
    dropped: &mut [bool],
    stack: &mut Vec<usize>,
) {
    let thresholds = dropout.map(|v| v as f32);
    for (y, &(lo, hi)) in spans.iter().enumerate() {
        for li in y * r.w + lo..y * r.w + hi {
            let Some(m) = surface_mat(li) else {
                continue;
            };
            let pm = match m {
                Material::Skin | Material::Cloth | Material::Other => thresholds[0],
                Material::Eye => thresholds[1],
                Material::Hair => thresholds[2],
                Material::Glasses => thresholds[3],
            };
            if pm <= 0.0 || rng.uniform() >= pm {
                continue;
            }
            grow_blob(r, li, p, rng, dropped, stack);
        }
    }
}

/// One blob of [`grow_blobs`] from seed `li` (rare: kept out of the scan loop).
#[inline(never)]
fn grow_blob(
    r: &Region,
    li: usize,
    p: &BlobDropout,
    rng: &mut FastRng,
    dropped: &mut [bool],
    stack: &mut Vec<usize>,
) {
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

/// Buffers of [`NoiseWork::rows`], reused from frame to frame.
#[derive(Default)]
struct NoiseWork {
    kern: Vec<f32>,
    /// One padded row of white noise.
    white: Vec<f32>,
    /// The horizontally blurred rows the vertical pass needs, a ring of `2 rad + 1`.
    ring: Vec<f32>,
    out: Vec<f32>,
}

impl NoiseWork {
    /// i.i.d. N(0, 1) over `r` blurred by a Gaussian of `sigma` px and rescaled back to unit
    /// variance, handed to `f` a row at a time (`f(y, row)`, y = 0..r.h in order). The white noise
    /// is drawn on a padded grid in row order, so both passes run without bounds clamping, and
    /// the blur streams through a ring of rows that stays in cache.
    fn rows(&mut self, r: &Region, sigma: f32, seed: u64, mut f: impl FnMut(usize, &[f32])) {
        let mut rng = FastRng::new(seed);
        let (w, h) = (r.w, r.h);
        refill(&mut self.out, w, 0.0);
        if sigma <= 0.05 {
            for y in 0..h {
                self.out.iter_mut().for_each(|v| *v = rng.gauss());
                f(y, &self.out);
            }
            return;
        }
        let rad = (3.0 * sigma).ceil() as usize;
        self.kern.clear();
        self.kern.extend((0..=2 * rad).map(|i| {
            let d = i as f32 - rad as f32;
            (-d * d / (2.0 * sigma * sigma)).exp()
        }));
        let s: f32 = self.kern.iter().sum();
        self.kern.iter_mut().for_each(|v| *v /= s);
        // Two passes of a unit-sum kernel shrink the variance by (sum k^2)^2.
        let gain = 1.0 / self.kern.iter().map(|v| v * v).sum::<f32>();
        let taps = 2 * rad + 1;
        let pw = w + 2 * rad;
        refill(&mut self.white, pw, 0.0);
        refill(&mut self.ring, taps * w, 0.0);
        // Horizontal pass of padded row `y` into its ring slot.
        let mut blur_row = |y: usize, white: &mut [f32], ring: &mut [f32], kern: &[f32]| {
            white.iter_mut().for_each(|v| *v = rng.gauss());
            let dst = &mut ring[(y % taps) * w..(y % taps + 1) * w];
            convolve(kern, dst, |j| &white[j..j + w]);
        };
        for yb in 0..taps - 1 {
            blur_row(yb, &mut self.white, &mut self.ring, &self.kern);
        }
        for y in 0..h {
            blur_row(y + taps - 1, &mut self.white, &mut self.ring, &self.kern);
            let dst = &mut self.out[..w];
            let ring = &self.ring;
            convolve(&self.kern, dst, |j| {
                let slot = (y + j) % taps;
                &ring[slot * w..(slot + 1) * w]
            });
            dst.iter_mut().for_each(|v| *v *= gain);
            f(y, dst);
        }
    }
}

/// `dst[x] = sum over j of kern[j] * src(j)[x]`, summed from 0 in the order j = 0, 1, ... (so the
/// result is the same, to the bit, as accumulating pass by pass into a zeroed `dst`). The kernel
/// sizes the noise uses (7 to 17 taps) run with the taps unrolled and the sum kept in registers,
/// one pass over `dst` instead of one a tap.
fn convolve<'a>(kern: &[f32], dst: &mut [f32], src: impl Fn(usize) -> &'a [f32]) {
    fn fixed<'a, const T: usize>(kern: &[f32], dst: &mut [f32], src: impl Fn(usize) -> &'a [f32]) {
        let k: [f32; T] = kern.try_into().expect("kernel of T taps");
        let s: [&[f32]; T] = std::array::from_fn(|j| &src(j)[..dst.len()]);
        for (x, o) in dst.iter_mut().enumerate() {
            let mut acc = 0.0;
            for j in 0..T {
                acc += k[j] * s[j][x];
            }
            *o = acc;
        }
    }
    match kern.len() {
        7 => fixed::<7>(kern, dst, src),
        9 => fixed::<9>(kern, dst, src),
        11 => fixed::<11>(kern, dst, src),
        13 => fixed::<13>(kern, dst, src),
        15 => fixed::<15>(kern, dst, src),
        17 => fixed::<17>(kern, dst, src),
        _ => {
            dst.fill(0.0);
            for (j, kv) in kern.iter().enumerate() {
                for (o, s) in dst.iter_mut().zip(src(j)) {
                    *o += kv * s;
                }
            }
        }
    }
}

/// i.i.d. N(0, 1) blurred by a Gaussian of `sigma` px and rescaled back to unit variance.
fn correlated_noise(r: &Region, sigma: f32, seed: u64) -> Vec<f32> {
    let mut out = Vec::with_capacity(r.len());
    NoiseWork::default().rows(r, sigma, seed, |_, row| out.extend_from_slice(row));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dotted names reach nested groups (the scene's hair mix), flags take true/false, and every
    /// wrong name or value is an error that names it, never a silent no-op.
    #[test]
    fn set_param_reaches_nested_fields_and_names_every_mistake() {
        use crate::scene::SceneParams;
        let mut p = SceneParams::default();
        set_param(&mut p, "hair_styles.long=0").unwrap();
        set_param(&mut p, "hair=false").unwrap();
        set_param(&mut p, "shoulder_width=380..440").unwrap();
        set_param(&mut p, "accessories=0.25").unwrap();
        assert_eq!(p.hair_styles.long, 0.0);
        assert!(!p.hair);
        assert_eq!(p.shoulder_width, Range::new(380.0, 440.0));
        assert_eq!(p.accessories, 0.25);
        let err = |a: &str| set_param(&mut SceneParams::default(), a).unwrap_err();
        assert!(err("hair_styles.curly=1").contains("unknown parameter `hair_styles.curly`"));
        assert!(
            err("hair_styles.curly=1").contains("short"),
            "lists the known names"
        );
        assert!(err("hair_styles=1").contains("group of parameters"));
        assert!(err("hair.x=1").contains("`hair` is a value"));
        assert!(err("hair=maybe").contains("not true or false"));
        assert!(err("accessories=lots").contains("not a number"));
        assert!(err("accessories").contains("NAME=VALUE"));
    }

    #[test]
    fn correlated_jitter_has_the_set_spread_and_is_smooth() {
        let (w, h, js) = (240usize, 160usize, 0.5f32);
        let field = |seed: u64| {
            let mut j = JitterWork::default();
            j.resize(w);
            let mut out = Vec::new();
            for y in 0..h {
                j.correlated_row(y, 0, w, js, 4.0, seed);
                out.extend(j.ox[..w].iter().zip(&j.oy[..w]).map(|(&a, &b)| (a, b)));
            }
            out
        };
        let f = field(11);
        assert_eq!(f, field(11), "a pure function of the seed");
        assert_ne!(f, field(12));
        let n = f.len() as f32;
        let var = |i: usize| f.iter().map(|p| [p.0, p.1][i].powi(2)).sum::<f32>() / n;
        for i in 0..2 {
            let sd = var(i).sqrt();
            assert!((sd - js).abs() < 0.06, "sd {sd}");
        }
        assert!(
            f.iter()
                .all(|p| p.0.abs() <= 3.464 * js && p.1.abs() <= 3.464 * js)
        );
        // Neighbours share most of their offset (i.i.d. offsets would give about 0).
        let mut c = 0.0;
        for y in 0..h {
            for x in 0..w - 1 {
                c += f[y * w + x].0 * f[y * w + x + 1].0;
            }
        }
        let corr = c / ((h * (w - 1)) as f32 * var(0));
        assert!(corr > 0.8, "neighbour correlation {corr}");
    }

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

    #[test]
    fn unrolled_convolution_sums_in_the_same_order() {
        let mut rng = FastRng::new(7);
        for taps in 1..=19 {
            let kern: Vec<f32> = (0..taps).map(|_| rng.uniform()).collect();
            let w = 37;
            let src: Vec<f32> = (0..w + taps).map(|_| rng.gauss()).collect();
            let mut fast = vec![0f32; w];
            convolve(&kern, &mut fast, |j| &src[j..j + w]);
            let mut slow = vec![0f32; w];
            for (j, kv) in kern.iter().enumerate() {
                for (o, s) in slow.iter_mut().zip(&src[j..j + w]) {
                    *o += kv * s;
                }
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&slow), "{taps} taps");
        }
    }
}
