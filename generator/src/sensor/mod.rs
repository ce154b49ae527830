//! Sensor models: the ideal render in, a depth image as a sensor would deliver it out.
//!
//! Kinect v1 follows the staged pipeline of `../shared/reference/kinect.md` Part 2. Each stage is
//! a function of its inputs, its parameters and its own random stream (seeded from the frame seed
//! and the stage number), so one stage's randomness never shifts another's. Stages 3-8 work in raw
//! disparity units (1/8 px), which gives the z^2 noise growth for free and makes every output value
//! land exactly on the OpenNI depth table.
//!
//! [`sense`] dispatches to the two models (`kinect_v1`, `kinect_v2`); what both need lives beside
//! them: the per-pixel random stream and correlated noise (`noise`), material blob dropout
//! (`blobs`), and the working region here. The sensor reads the rasteriser's output
//! ([`RenderTarget`]) and nothing upstream of it reads this module, so the pipeline runs one way.

use glam::Vec3;
use headpose_core::{DepthImage, Intrinsics};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::mesh::Material;
use crate::raster::RenderTarget;
use crate::sample::Range;

mod blobs;
mod kinect_v1;
mod kinect_v2;
mod noise;

pub use blobs::BlobDropout;
pub use kinect_v1::{KinectV1, KinectV1Drawn};
pub use kinect_v2::{KinectV2, KinectV2Drawn};

use kinect_v1::kinect_v1;
use kinect_v2::kinect_v2;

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
}
