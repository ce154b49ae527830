//! Kinect v1 stages 5 and 6, where the sensor reports no depth: correlation windows that fail
//! at holes and on the far side of depth edges, and surfaces the projector's light grazes.

use super::{INVALID, KinectV1Drawn, STEP_K, TAP_GRAZING, TAP_SURFACE, V1Work, valid};
use crate::sensor::noise::FastRng;
use crate::sensor::{Region, refill, sized};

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
pub(super) fn v1_windows(r: &Region, d: &KinectV1Drawn, win: usize, wk: &mut V1Work) {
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
/// [`v1_surfaces`](super::surfaces::v1_surfaces)), seeds dilated by one pixel.
#[inline(never)]
pub(super) fn v1_grazing(r: &Region, seed: u64, wk: &mut V1Work) {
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
