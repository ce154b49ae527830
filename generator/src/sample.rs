//! Per-frame random choices: pose, head placement, identity. Every draw is a pure function of
//! the frame's seed, so a frame is the same whatever thread, shard or run produces it.

use glam::DVec3;
use headpose_core::{EulerDeg, Intrinsics};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Seed of frame `id` of a dataset with seed `seed` (SplitMix64 finaliser over both).
pub fn frame_seed(seed: u64, id: u64) -> u64 {
    mix(seed ^ mix(id.wrapping_add(0x5EED)))
}

/// Seed of a named stage of a frame (sensor stages draw from their own streams).
pub fn stage_seed(frame_seed: u64, stage: u64) -> u64 {
    mix(frame_seed ^ stage.wrapping_mul(0xA24B_AED4_963E_E407))
}

pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// An inclusive range of degrees or millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range {
    pub min: f64,
    pub max: f64,
}

impl Range {
    pub const fn new(min: f64, max: f64) -> Self {
        Range { min, max }
    }
    pub fn sample<R: Rng>(&self, rng: &mut R) -> f64 {
        if self.max > self.min {
            rng.random_range(self.min..=self.max)
        } else {
            self.min
        }
    }
    pub fn contains(&self, v: f64) -> bool {
        v >= self.min && v <= self.max
    }
}

impl std::str::FromStr for Range {
    type Err = String;
    /// `A..B`, `A,B` or `+-A` (symmetric).
    fn from_str(s: &str) -> Result<Self, String> {
        let num = |t: &str| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{t}` is not a number"))
        };
        let r = if let Some(sym) = s.strip_prefix("+-").or_else(|| s.strip_prefix('±')) {
            let a = num(sym)?.abs();
            Range::new(-a, a)
        } else if let Some((a, b)) = s.split_once("..").or_else(|| s.split_once(',')) {
            Range::new(num(a)?, num(b)?)
        } else {
            let v = num(s)?;
            Range::new(v, v)
        };
        if r.min > r.max {
            return Err(format!("range `{s}` is empty (min > max)"));
        }
        Ok(r)
    }
}

/// How head rotations are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum PoseDistribution {
    /// Uniform within the ranges (degrees), independently per angle.
    Uniform {
        pitch: Range,
        yaw: Range,
        roll: Range,
    },
    /// Normal per angle around 0 with the given standard deviations, truncated to the ranges: a
    /// rough match to Biwi's pose histogram (mostly frontal, tails to the limits).
    Normal {
        sigma: [f64; 3],
        pitch: Range,
        yaw: Range,
        roll: Range,
    },
}

impl PoseDistribution {
    /// Biwi's range: yaw +-75, pitch +-60, roll +-50 degrees.
    pub const BIWI_RANGES: (Range, Range, Range) = (
        Range::new(-60.0, 60.0),
        Range::new(-75.0, 75.0),
        Range::new(-50.0, 50.0),
    );

    pub fn uniform_biwi() -> Self {
        let (pitch, yaw, roll) = Self::BIWI_RANGES;
        PoseDistribution::Uniform { pitch, yaw, roll }
    }

    /// Named distributions for `--poses`.
    pub fn named(name: &str, pitch: Range, yaw: Range, roll: Range) -> Option<Self> {
        match name {
            "uniform" => Some(PoseDistribution::Uniform { pitch, yaw, roll }),
            "biwi" | "normal" => Some(PoseDistribution::Normal {
                sigma: [20.0, 30.0, 12.0],
                pitch,
                yaw,
                roll,
            }),
            _ => None,
        }
    }

    pub fn sample<R: Rng>(&self, rng: &mut R) -> EulerDeg {
        match self {
            PoseDistribution::Uniform { pitch, yaw, roll } => {
                EulerDeg::new(pitch.sample(rng), yaw.sample(rng), roll.sample(rng))
            }
            PoseDistribution::Normal {
                sigma,
                pitch,
                yaw,
                roll,
            } => {
                let mut draw = |s: f64, r: &Range| {
                    let n = Normal::new(0.0, s.max(1e-9)).expect("positive sigma");
                    for _ in 0..64 {
                        let v = n.sample(rng);
                        if r.contains(v) {
                            return v;
                        }
                    }
                    r.sample(rng)
                };
                let p = draw(sigma[0], pitch);
                let y = draw(sigma[1], yaw);
                let r = draw(sigma[2], roll);
                EulerDeg::new(p, y, r)
            }
        }
    }
}

/// Where the head centre goes: a distance range, and by default anywhere in the image where the
/// paper's crop window (R = 300 mm a side) fits. `center_u_px` / `center_v_px` (`gen --center-u`,
/// `--center-v`) instead draw the centre's image column / row uniformly from a pixel range, e.g.
/// to match a real recording's framing (Biwi's demo frames: u ~ 375, v ~ 191); the crop then
/// need not fit in the image. Unset, they are left out of `config.json`, so datasets written
/// before they existed resume unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    pub distance_mm: Range,
    /// Side R (mm) of the paper's square crop, which must fit in the image around the centre.
    pub crop_mm: f64,
    /// Image column (px) of the head centre, drawn uniformly; `None` = where the crop fits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center_u_px: Option<Range>,
    /// Image row (px) of the head centre, drawn uniformly; `None` = where the crop fits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center_v_px: Option<Range>,
}

impl Default for Placement {
    fn default() -> Self {
        Placement {
            distance_mm: Range::new(700.0, 1300.0),
            crop_mm: 300.0,
            center_u_px: None,
            center_v_px: None,
        }
    }
}

impl Placement {
    pub fn sample<R: Rng>(&self, rng: &mut R, k: &Intrinsics) -> DVec3 {
        let z = self.distance_mm.sample(rng);
        let (hw, hh) = (k.fx * self.crop_mm / z / 2.0, k.fy * self.crop_mm / z / 2.0);
        let mut span = |fixed: Option<Range>, half: f64, size: u32, c: f64| {
            if let Some(r) = fixed {
                return r.sample(rng);
            }
            let (lo, hi) = (half, size as f64 - 1.0 - half);
            if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                c
            }
        };
        let u = span(self.center_u_px, hw, k.width, k.cx);
        let v = span(self.center_v_px, hh, k.height, k.cy);
        k.backproject(u, v, z)
    }

    /// Checks that the centre ranges lie inside the image of `k`.
    pub fn validate(&self, k: &Intrinsics) -> Result<(), String> {
        for (name, r, size) in [
            ("--center-u", self.center_u_px, k.width),
            ("--center-v", self.center_v_px, k.height),
        ] {
            if let Some(r) = r {
                let last = size as f64 - 1.0;
                if r.min < 0.0 || r.max > last {
                    return Err(format!(
                        "{name} {}..{} leaves the image: pixel positions must lie in 0..{last} \
                         for this {}x{} camera",
                        r.min, r.max, k.width, k.height
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn ranges_parse() {
        assert_eq!("+-75".parse::<Range>().unwrap(), Range::new(-75.0, 75.0));
        assert_eq!("-10..20".parse::<Range>().unwrap(), Range::new(-10.0, 20.0));
        assert_eq!(
            "700,1300".parse::<Range>().unwrap(),
            Range::new(700.0, 1300.0)
        );
        assert!("5..1".parse::<Range>().is_err());
        assert!("abc".parse::<Range>().is_err());
    }

    proptest! {
        #[test]
        fn poses_stay_in_range_and_crop_fits(seed in any::<u64>()) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (pr, yr, rr) = PoseDistribution::BIWI_RANGES;
            for d in [PoseDistribution::uniform_biwi(), PoseDistribution::named("biwi", pr, yr, rr).unwrap()] {
                let e = d.sample(&mut rng);
                prop_assert!(pr.contains(e.pitch) && yr.contains(e.yaw) && rr.contains(e.roll));
            }
            let k = Intrinsics::KINECT_V1;
            let p = Placement::default();
            let c = p.sample(&mut rng, &k);
            prop_assert!(p.distance_mm.contains(c.z));
            let uv = k.project(c).unwrap();
            let half = k.fx * 300.0 / c.z / 2.0;
            prop_assert!(uv.x - half >= -1e-6 && uv.x + half <= 639.0 + 1e-6);
            prop_assert!(uv.y - half >= -1e-6 && uv.y + half <= 479.0 + 1e-6);
        }
    }

    #[test]
    fn centre_ranges_place_the_head_and_leave_the_default_alone() {
        let k = Intrinsics::KINECT_V1;
        let p = Placement {
            distance_mm: Range::new(900.0, 915.0),
            center_u_px: Some(Range::new(360.0, 390.0)),
            center_v_px: Some(Range::new(185.0, 200.0)),
            ..Placement::default()
        };
        assert!(p.validate(&k).is_ok());
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..500 {
            let uv = k.project(p.sample(&mut rng, &k)).unwrap();
            assert!((360.0 - 1e-6..=390.0 + 1e-6).contains(&uv.x), "u {}", uv.x);
            assert!((185.0 - 1e-6..=200.0 + 1e-6).contains(&uv.y), "v {}", uv.y);
        }
        let bad = Placement {
            center_v_px: Some(Range::new(400.0, 500.0)),
            ..Placement::default()
        };
        let e = bad.validate(&k).unwrap_err();
        assert!(e.contains("--center-v") && e.contains("0..479"), "{e}");
        // Unset ranges are not written, so config.json of existing datasets stays the same.
        let json = serde_json::to_string(&Placement::default()).unwrap();
        assert!(!json.contains("center"), "{json}");
        let back: Placement = serde_json::from_str(&json).unwrap();
        assert_eq!(back, Placement::default());
    }

    #[test]
    fn seeds_are_distinct_per_frame() {
        let s: std::collections::HashSet<u64> = (0..10_000).map(|i| frame_seed(1, i)).collect();
        assert_eq!(s.len(), 10_000);
        assert_ne!(frame_seed(1, 5), frame_seed(2, 5));
    }
}
