//! Kinect v1 stage 2: lateral jitter, the uncertainty of where the block matcher places depth
//! edges. It moves where each pixel samples the disparity image, smoothly in space as
//! neighbouring correlation windows share their error.

use super::{INVALID, STEP_K, V1Work, WALL_TAP, max_k, min_k, trunc_small};
use crate::sample::mix;
use crate::sensor::noise::FastRng;
use crate::sensor::{Region, refill, sized};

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
pub(super) fn v1_jitter(r: &Region, js: f32, corr: f32, wall_k: f32, seed: u64, wk: &mut V1Work) {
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
pub(super) struct JitterWork {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
