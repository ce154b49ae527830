//! A tiny analytic dataset writer for tests and smoke runs, independent of the generator crate:
//! an ellipsoid head with an ellipsoid nose (so every angle is observable), ray-cast exactly at
//! known poses, written with `headpose_core`'s label, depth PNG and file-name conventions.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use glam::{DMat3, DVec3};
use headpose_core::dataset::{LABELS_FILE, frame_file};
use headpose_core::pose::rows;
use headpose_core::{Convention, DepthImage, EulerDeg, FrameLabel, HeadPose, Intrinsics};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What to write.
#[derive(Debug, Clone)]
pub struct SynthSpec {
    pub frames: usize,
    pub identities: u32,
    pub intrinsics: Intrinsics,
    /// Uniform ranges of pitch, yaw, roll, degrees (+-).
    pub range_deg: [f64; 3],
    pub seed: u64,
}

impl Default for SynthSpec {
    fn default() -> Self {
        SynthSpec {
            frames: 64,
            identities: 4,
            // Kinect v1 at a quarter of its resolution: fast to render and to decode.
            intrinsics: Intrinsics::KINECT_V1.scaled(0.25),
            range_deg: [40.0, 60.0, 40.0],
            seed: 1,
        }
    }
}

struct Ellipsoid {
    c: DVec3,
    r: DVec3,
}

impl Ellipsoid {
    /// Smallest t > 0 with o + t d on the surface (head frame).
    fn hit(&self, o: DVec3, d: DVec3) -> Option<f64> {
        let oc = (o - self.c) / self.r;
        let dd = d / self.r;
        let a = dd.dot(dd);
        let b = 2.0 * oc.dot(dd);
        let c = oc.dot(oc) - 1.0;
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let t = (-b - disc.sqrt()) / (2.0 * a);
        (t > 0.0).then_some(t)
    }
}

fn head_parts(identity: u32) -> Vec<Ellipsoid> {
    let s = 0.9 + 0.05 * (identity % 5) as f64;
    let nose = 1.0 + 0.1 * ((identity / 5) % 3) as f64;
    vec![
        // Skull: the head frame's origin is between the eyes, the face looks along -z.
        Ellipsoid {
            c: DVec3::new(0.0, 15.0, 45.0) * s,
            r: DVec3::new(75.0, 105.0, 100.0) * s,
        },
        // Nose, below the eyes and in front.
        Ellipsoid {
            c: DVec3::new(0.0, 30.0, -52.0) * s,
            r: DVec3::new(12.0, 24.0, 22.0 * nose) * s,
        },
        // Chin.
        Ellipsoid {
            c: DVec3::new(0.0, 95.0, -10.0) * s,
            r: DVec3::new(35.0, 22.0, 35.0) * s,
        },
    ]
}

/// Ray-cast a head at `pose` into a depth image (mm, 0 = no hit), with a wall `wall_mm` away.
pub fn render(k: &Intrinsics, pose: &HeadPose, identity: u32, wall_mm: Option<f64>) -> DepthImage {
    let parts = head_parts(identity);
    let rt: DMat3 = pose.rotation.transpose();
    let o = rt * (-pose.center);
    let mut img = DepthImage::new(k.width, k.height);
    for y in 0..k.height {
        for x in 0..k.width {
            let dir_cam = DVec3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0);
            let d = rt * dir_cam;
            let t = parts
                .iter()
                .filter_map(|e| e.hit(o, d))
                .fold(f64::INFINITY, f64::min);
            // dir_cam.z = 1, so t is the planar depth.
            let z = if t.is_finite() {
                t
            } else {
                wall_mm.unwrap_or(0.0)
            };
            img.data[(y * k.width + x) as usize] = z.round().clamp(0.0, 65535.0) as u16;
        }
    }
    img
}

/// The tests' tiny training set: `dir/data` with `frames` frames of `identities` heads (the
/// [`SynthSpec`] defaults otherwise). Returns the folder.
pub fn tiny_dataset(dir: &Path, frames: usize, identities: u32) -> Result<PathBuf> {
    let data = dir.join("data");
    std::fs::create_dir_all(&data).with_context(|| format!("creating {}", data.display()))?;
    write_dataset(
        &data,
        &SynthSpec {
            frames,
            identities,
            ..Default::default()
        },
    )?;
    Ok(data)
}

/// Write a dataset folder: `labels.jsonl` plus one 16-bit depth PNG per frame.
pub fn write_dataset(dir: &Path, spec: &SynthSpec) -> Result<Vec<FrameLabel>> {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let k = spec.intrinsics;
    let mut labels = Vec::with_capacity(spec.frames);
    for id in 0..spec.frames as u64 {
        let identity = (id % spec.identities.max(1) as u64) as u32;
        let e = EulerDeg::new(
            rng.random_range(-spec.range_deg[0]..=spec.range_deg[0]),
            rng.random_range(-spec.range_deg[1]..=spec.range_deg[1]),
            rng.random_range(-spec.range_deg[2]..=spec.range_deg[2]),
        );
        let center = DVec3::new(
            rng.random_range(-80.0..80.0),
            rng.random_range(-60.0..60.0),
            rng.random_range(850.0..1150.0),
        );
        let pose = HeadPose::from_euler(e, center);
        let wall = rng
            .random_bool(0.5)
            .then(|| center.z + rng.random_range(400.0..900.0));
        let img = render(&k, &pose, identity, wall);
        let file = frame_file(id);
        let path = dir.join(&file);
        std::fs::create_dir_all(path.parent().unwrap())
            .with_context(|| format!("creating {}", path.display()))?;
        img.write_png(&path)?;
        let uv = k.project(center).context("head behind the camera")?;
        // Through JSON, so optional label fields added later default as they do for readers.
        let label: FrameLabel = serde_json::from_value(serde_json::json!({
            "id": id,
            "file": file,
            "pitch": e.pitch,
            "yaw": e.yaw,
            "roll": e.roll,
            "convention": Convention::PROJECT,
            "rotation": rows(&pose.rotation),
            "center_mm": center.to_array(),
            "center_px": [uv.x, uv.y],
            "intrinsics": k,
            "mesh": "synthetic-ellipsoid",
            "identity": identity,
            "seed": spec.seed.wrapping_mul(1_000_003).wrapping_add(id),
        }))
        .context("building a label")?;
        labels.push(label);
    }
    let mut out = String::new();
    for l in &labels {
        out.push_str(&serde_json::to_string(l)?);
        out.push('\n');
    }
    std::fs::write(dir.join(LABELS_FILE), out)
        .with_context(|| format!("writing labels in {}", dir.display()))?;
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_dataset_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let spec = SynthSpec {
            frames: 5,
            ..Default::default()
        };
        let labels = write_dataset(dir.path(), &spec).unwrap();
        let ds = headpose_core::Dataset::open(dir.path()).unwrap();
        assert_eq!(ds.labels.len(), labels.len());
        for (a, b) in ds.labels.iter().zip(&labels) {
            assert_eq!((a.id, &a.file, a.identity), (b.id, &b.file, b.identity));
            assert!((a.yaw - b.yaw).abs() < 1e-9 && (a.center_mm[2] - b.center_mm[2]).abs() < 1e-9);
        }
        let img = ds.load_depth(&ds.labels[0]).unwrap();
        // The head is seen at the labelled centre pixel, closer than its centre.
        let l = &ds.labels[0];
        let d = img.get(l.center_px[0].round() as u32, l.center_px[1].round() as u32);
        assert!(d > 0 && (d as f64) < l.center_mm[2], "{d}");
    }
}
