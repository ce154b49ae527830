//! What training draws from the crops: augmented inputs and Siamese pairs.

use burn::config::Config;
use rand::Rng;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, Normal};

use crate::preprocess::{self, Crop, INPUT_SIZE, R_MM};

/// Augmentation (training only).
#[derive(Config, Debug, PartialEq)]
pub struct AugmentConfig {
    /// Probability of the paper's patch augmentation: a sub-window anchored at a corner, a side
    /// or the centre of the crop, resized back to 64x64.
    #[config(default = 0.5)]
    pub patch_prob: f64,
    /// Smallest patch side, as a fraction of the crop side.
    #[config(default = 0.75)]
    pub patch_min: f64,
    /// Crop-centre jitter, mm on the head plane (uniform in +-this, x and y).
    #[config(default = 15.0)]
    pub center_jitter_mm: f64,
    /// Crop-size jitter (uniform in +-this fraction; the real Z is imprecise too).
    #[config(default = 0.05)]
    pub scale_jitter: f64,
    /// Gaussian depth noise: sigma drawn uniformly in [0, this] mm per crop.
    #[config(default = 4.0)]
    pub noise_mm: f64,
}

impl AugmentConfig {
    pub fn none() -> Self {
        AugmentConfig::new()
            .with_patch_prob(0.0)
            .with_center_jitter_mm(0.0)
            .with_scale_jitter(0.0)
            .with_noise_mm(0.0)
    }
}

/// An augmented network input from a wide crop.
pub fn augment(wide: &Crop, cfg: &AugmentConfig, rng: &mut impl Rng) -> Vec<f32> {
    // The crop box (w = f R / Z) spans R = 300 mm of the head plane across 64 pixels.
    let mm_per_px = (R_MM / INPUT_SIZE as f64) as f32;
    let half = wide.size as f32 / 2.0;
    let mut side = INPUT_SIZE as f32;
    if cfg.scale_jitter > 0.0 {
        side *= 1.0 + rng.random_range(-cfg.scale_jitter..=cfg.scale_jitter) as f32;
    }
    let mut c = [half, half];
    if cfg.center_jitter_mm > 0.0 {
        let j = cfg.center_jitter_mm as f32 / mm_per_px;
        for v in &mut c {
            *v += rng.random_range(-j..=j);
        }
    }
    // Keep the window inside the wide crop.
    let lim = (half - side / 2.0).max(0.0);
    for v in &mut c {
        *v = v.clamp(half - lim, half + lim);
    }
    if cfg.patch_prob > 0.0 && rng.random_bool(cfg.patch_prob.clamp(0.0, 1.0)) {
        let f = rng.random_range(cfg.patch_min.min(1.0)..=1.0) as f32;
        let anchor = rng.random_range(0..9);
        let (ax, ay) = ((anchor % 3) as f32 - 1.0, (anchor / 3) as f32 - 1.0);
        let shift = side * (1.0 - f) / 2.0;
        c = [c[0] + ax * shift, c[1] + ay * shift];
        side *= f;
    }
    let mut win = preprocess::window(wide, c, side, INPUT_SIZE);
    if cfg.noise_mm > 0.0 {
        let sigma = rng.random_range(0.0..=cfg.noise_mm) as f32;
        if sigma > 0.0 {
            let n = Normal::new(0.0f32, sigma).expect("positive sigma");
            for v in &mut win.data {
                if !v.is_nan() {
                    *v += n.sample(rng);
                }
            }
        }
    }
    preprocess::normalise(&win)
}

/// Whether two frames may form a Siamese pair: all three angles differ by at least `min_deg`.
pub fn pair_ok(a: &[f32; 3], b: &[f32; 3], min_deg: f32) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() >= min_deg)
}

/// Draws Siamese pairs anew each epoch. Remembers the frames that have no partner at all.
#[derive(Debug, Clone)]
pub struct PairSampler {
    angles: Vec<[f32; 3]>,
    min_deg: f32,
    lonely: Vec<bool>,
}

impl PairSampler {
    pub fn new(angles: Vec<[f32; 3]>, min_deg: f32) -> Self {
        let n = angles.len();
        PairSampler {
            angles,
            min_deg,
            lonely: vec![false; n],
        }
    }

    /// One epoch: every frame (in random order) with a uniformly random valid partner; frames
    /// without any partner are left out. Indices are into the `angles` given to `new`.
    pub fn epoch(&mut self, rng: &mut impl Rng) -> Vec<(usize, usize)> {
        let n = self.angles.len();
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(rng);
        let mut pairs = Vec::with_capacity(n);
        for &i in &order {
            if self.lonely[i] {
                continue;
            }
            let a = self.angles[i];
            let mut found = None;
            for _ in 0..64 {
                let j = rng.random_range(0..n);
                if pair_ok(&a, &self.angles[j], self.min_deg) {
                    found = Some(j);
                    break;
                }
            }
            if found.is_none() {
                // Rare partners: collect them all and draw one uniformly.
                let all: Vec<usize> = (0..n)
                    .filter(|&j| pair_ok(&a, &self.angles[j], self.min_deg))
                    .collect();
                if all.is_empty() {
                    self.lonely[i] = true;
                } else {
                    found = Some(all[rng.random_range(0..all.len())]);
                }
            }
            if let Some(j) = found {
                pairs.push((i, j));
            }
        }
        pairs
    }
}
