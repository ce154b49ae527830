//! Material blob dropout, shared by both Kinect models: real depth frames lose connected
//! patches, not single pixels, and lose them more often on hair, eyes and glasses, whose
//! surfaces scatter or absorb the infrared light.

use serde::{Deserialize, Serialize};

use super::Region;
use super::noise::FastRng;
use crate::mesh::Material;
use crate::sample::Range;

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
    pub(super) fn draw<R: rand::Rng>(&self, rng: &mut R) -> [f64; 4] {
        [
            self.dropout_skin.sample(rng),
            self.dropout_eye.sample(rng),
            self.dropout_hair.sample(rng),
            self.dropout_glasses.sample(rng),
        ]
    }
}

/// Material blob dropout over `r`: a seed with the probability of its material (`dropout`: skin,
/// eye, hair, glasses) at each surface pixel, grown to a random connected blob of lognormal size.
/// Seeds are looked for in the pixels `lo..hi` of each row (`spans`, one a row), which must hold
/// every surface pixel.
#[allow(clippy::too_many_arguments)]
pub(super) fn grow_blobs(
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
