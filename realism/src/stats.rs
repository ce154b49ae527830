//! The realism statistics of `kinect.md` Part 3, per frame, and their aggregate over frames.
//!
//! Every statistic follows the reference definition exactly; the few places where the definition
//! leaves a choice open are stated on the field. Common definitions:
//! - `V` = depth > 0;
//! - person mask `P`: `V` padded by 7 px, closed with a 7x7 square, cropped, holes filled
//!   (4-connected background), then the 8-connected components of >= 2000 px (or the largest);
//! - holes `H = P & !V`;
//! - head disk: the pixels within `fx * 100 / Z` px of the projected head centre;
//! - horizontal (vertical) pairs: horizontally (vertically) adjacent pixels, both valid and in `P`.
//!
//! Where the wording leaves a choice, the one taken (all reproduce Part 4 exactly):
//! - shadow gaps: consecutive valid pixels of a row are consecutive among *all* valid pixels, then
//!   both must be in `P`; the width-ratio median is over the gaps with g >= 1 of both sides;
//! - the head disk and its tiles are clipped to the image; a tile is inside the disk when all its
//!   49 pixel centres are;
//! - `abs_dk`: the raw shift of a value is the smallest k producing it (values are unique per k
//!   above about 588 mm, so this only matters closer than that);
//! - the silhouette `M` keeps the components of >= 2000 px only (no largest-component fallback,
//!   so it is empty for a frame without one, and its ratios are `None`).
//!
//! Statistics that are undefined for a frame (a share with an empty denominator, a median of no
//! samples) are `None` (JSON `null`), and [`summarise`] leaves them out.

use glam::DVec3;
use headpose_core::{DepthImage, FrameLabel, Intrinsics};
use serde::{Deserialize, Serialize};

use crate::morph::{Mask, Rect, disk_rects};

/// OpenNI shift-to-depth constant: `z = floor(C / (DOFF - k))` (kinect.md 1.2).
pub const TABLE_C: f64 = headpose_core::kinect::C;
/// OpenNI disparity offset, raw units.
pub const TABLE_DOFF: f64 = headpose_core::kinect::DOFF;
/// `f * b` (px * mm) of the projector-shadow width `w = f b (1/z_near - 1/z_far)`.
pub const SHADOW_FB: f64 = 43186.0;
/// Components of the person mask (and the silhouette) kept when at least this big.
pub const MIN_COMPONENT_PX: usize = 2000;
/// Depth step (mm) above which a pair is a jump / a shadow-gap candidate.
pub const JUMP_MM: u16 = 50;
/// Widest gap (px) counted as a projector shadow.
pub const MAX_SHADOW_GAP_PX: usize = 40;
/// Radius of the head disk, mm at the head centre's depth.
pub const HEAD_DISK_RADIUS_MM: f64 = 100.0;
/// Side of the smooth-patch tiles, px.
pub const PATCH_PX: usize = 7;
/// Largest max - min depth (mm) of a smooth patch.
pub const PATCH_MAX_RANGE_MM: u16 = 30;
/// Upper bounds (inclusive) of the hole-blob size bins; the last bin is open (>= 257).
pub const BLOB_BIN_UPPER: [usize; 5] = [1, 4, 16, 64, 256];
/// Names of the hole-blob size bins.
pub const BLOB_BIN_NAMES: [&str; 6] = ["1", "2-4", "5-16", "17-64", "65-256", ">=257"];

use headpose_core::kinect::shift_table;
pub use headpose_core::kinect::{on_openni_table, openni_depth, openni_shift};

/// Percentiles p50/p75/p90/p95/p99 (numpy `percentile`, linear interpolation).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p75: f64,
    pub p90: f64,
    pub p95: f64,
    pub p99: f64,
}

/// Components of the holes `H` (8-connected).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct HoleBlobStats {
    pub count: u64,
    /// Blobs per 10^4 person pixels.
    pub per_10k_person_px: Option<f64>,
    pub size_p50: Option<f64>,
    pub size_p90: Option<f64>,
    pub size_max: Option<f64>,
    /// Number of blobs of size 1, 2-4, 5-16, 17-64, 65-256, >= 257 px.
    pub bin_counts: [u64; 6],
    /// Share of the hole pixels in blobs of each size bin (`None` without holes).
    pub bin_area_share: Option<[f64; 6]>,
}

/// Depth steps between consecutive valid pixels of a row (projector-shadow test).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ShadowStats {
    /// Gaps (g >= 1) with the near surface on the right, i.e. the gap left of near.
    pub gaps_left_of_near: u64,
    pub gaps_right_of_near: u64,
    /// Sum of the gap widths g of each side, px.
    pub px_left_of_near: u64,
    pub px_right_of_near: u64,
    /// `(px_left - px_right) / (px_left + px_right)`, `None` without gaps.
    pub asymmetry: Option<f64>,
    /// Direct steps (g = 0) with the near surface on the right / on the left.
    pub direct_steps_near_right: u64,
    pub direct_steps_near_left: u64,
    /// Median over the gaps (g >= 1, both sides) of `g / (43186 (1/z_near - 1/z_far))`.
    pub width_ratio_p50: Option<f64>,
}

/// Plane-fit residual of the smooth 7x7 tiles inside the head disk.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PatchStats {
    pub count: u64,
    /// RMS residual (mm) percentiles over the tiles.
    pub rms_p50: Option<f64>,
    pub rms_p90: Option<f64>,
}

/// Raggedness of the silhouette `M = fill_holes(components >= 2000 px of V & P)`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SilhouetteStats {
    pub area_px: u64,
    /// 4-adjacent edges between `M` and not-`M` (the image border is not-`M`).
    pub perimeter_px: u64,
    /// Perimeter of `M` opened then closed with a radius-3 disk (padded by 8 px).
    pub smoothed_perimeter_px: u64,
    /// `perimeter^2 / area`.
    pub perimeter2_over_area: Option<f64>,
    /// `perimeter / smoothed perimeter`.
    pub perimeter_ratio: Option<f64>,
}

/// Every statistic of kinect.md Part 3 for one frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FrameStats {
    pub width: u32,
    pub height: u32,
    pub valid_pixels: u64,
    /// mean(V) over the image.
    pub valid_fraction_image: f64,
    pub depth_min_mm: Option<f64>,
    pub depth_max_mm: Option<f64>,
    /// |P|.
    pub person_pixels: u64,
    /// |V & P| / |P|.
    pub person_valid_fraction: Option<f64>,
    pub head_center_z_mm: f64,
    /// (u, v), the head centre projected with the frame's intrinsics.
    pub head_center_px: [f64; 2],
    /// `fx * 100 / Z`.
    pub head_disk_radius_px: f64,
    /// Pixels of the head disk inside the image.
    pub head_disk_pixels: u64,
    /// mean(V) over the head disk.
    pub head_valid_fraction: Option<f64>,
    /// mean(!V) over head disk & P.
    pub head_hole_fraction: Option<f64>,
    /// |H|.
    pub hole_pixels: u64,
    pub hole_blobs: HoleBlobStats,
    pub shadow: ShadowStats,
    /// Share of the valid pixels whose value is on the OpenNI table (must be exactly 1).
    pub on_table_share: Option<f64>,
    /// The same among valid pixels > 600 mm (below that every integer mm is reachable).
    pub on_table_share_above_600: Option<f64>,
    pub horizontal_pairs: u64,
    pub vertical_pairs: u64,
    /// Share of horizontal pairs with equal depth.
    pub neighbour_equal_rate: Option<f64>,
    pub neighbour_equal_rate_vertical: Option<f64>,
    /// |dz| (mm) percentiles over the horizontal pairs.
    pub abs_dz: Option<Percentiles>,
    /// Horizontal pairs with both values on the table.
    pub table_pairs: u64,
    /// Share of those with |dk| = 0, 1, 2, 3, >= 4 raw steps.
    pub abs_dk_share: Option<[f64; 5]>,
    /// Share of horizontal pairs with |dz| > 50 mm.
    pub jump_rate: Option<f64>,
    pub smooth_patches: PatchStats,
    /// Share of the valid pixels of P with a hole pixel among their 8 neighbours.
    pub near_hole_fraction: Option<f64>,
    pub silhouette: SilhouetteStats,
}

impl FrameStats {
    /// Every scalar statistic as `(name, value)`, in a fixed order (the same for every frame);
    /// the names are the JSON paths, with `.` between levels and `[i]` for array elements, except
    /// the size bins and dk shares, which carry their bin in the name.
    pub fn named_values(&self) -> Vec<(String, Option<f64>)> {
        let mut v: Vec<(String, Option<f64>)> = Vec::with_capacity(64);
        let mut put = |name: &str, x: Option<f64>| v.push((name.to_string(), x));
        let n = |x: u64| Some(x as f64);
        put("valid_pixels", n(self.valid_pixels));
        put("valid_fraction_image", Some(self.valid_fraction_image));
        put("depth_min_mm", self.depth_min_mm);
        put("depth_max_mm", self.depth_max_mm);
        put("person_pixels", n(self.person_pixels));
        put("person_valid_fraction", self.person_valid_fraction);
        put("head_center_z_mm", Some(self.head_center_z_mm));
        put("head_center_u_px", Some(self.head_center_px[0]));
        put("head_center_v_px", Some(self.head_center_px[1]));
        put("head_disk_radius_px", Some(self.head_disk_radius_px));
        put("head_disk_pixels", n(self.head_disk_pixels));
        put("head_valid_fraction", self.head_valid_fraction);
        put("head_hole_fraction", self.head_hole_fraction);
        put("hole_pixels", n(self.hole_pixels));
        let b = &self.hole_blobs;
        put("hole_blobs.count", n(b.count));
        put("hole_blobs.per_10k_person_px", b.per_10k_person_px);
        put("hole_blobs.size_p50", b.size_p50);
        put("hole_blobs.size_p90", b.size_p90);
        put("hole_blobs.size_max", b.size_max);
        for (name, c) in BLOB_BIN_NAMES.iter().zip(b.bin_counts) {
            put(&format!("hole_blobs.count_{name}"), n(c));
        }
        for (i, name) in BLOB_BIN_NAMES.iter().enumerate() {
            put(
                &format!("hole_blobs.area_share_{name}"),
                b.bin_area_share.map(|s| s[i]),
            );
        }
        let s = &self.shadow;
        put("shadow.gaps_left_of_near", n(s.gaps_left_of_near));
        put("shadow.gaps_right_of_near", n(s.gaps_right_of_near));
        put("shadow.px_left_of_near", n(s.px_left_of_near));
        put("shadow.px_right_of_near", n(s.px_right_of_near));
        put("shadow.asymmetry", s.asymmetry);
        put(
            "shadow.direct_steps_near_right",
            n(s.direct_steps_near_right),
        );
        put("shadow.direct_steps_near_left", n(s.direct_steps_near_left));
        put("shadow.width_ratio_p50", s.width_ratio_p50);
        put("on_table_share", self.on_table_share);
        put("on_table_share_above_600", self.on_table_share_above_600);
        put("horizontal_pairs", n(self.horizontal_pairs));
        put("vertical_pairs", n(self.vertical_pairs));
        put("neighbour_equal_rate", self.neighbour_equal_rate);
        put(
            "neighbour_equal_rate_vertical",
            self.neighbour_equal_rate_vertical,
        );
        let p = self.abs_dz;
        put("abs_dz.p50", p.map(|p| p.p50));
        put("abs_dz.p75", p.map(|p| p.p75));
        put("abs_dz.p90", p.map(|p| p.p90));
        put("abs_dz.p95", p.map(|p| p.p95));
        put("abs_dz.p99", p.map(|p| p.p99));
        put("table_pairs", n(self.table_pairs));
        for (i, name) in ["0", "1", "2", "3", ">=4"].iter().enumerate() {
            put(
                &format!("abs_dk_share_{name}"),
                self.abs_dk_share.map(|s| s[i]),
            );
        }
        put("jump_rate", self.jump_rate);
        let t = &self.smooth_patches;
        put("smooth_patches.count", n(t.count));
        put("smooth_patches.rms_p50", t.rms_p50);
        put("smooth_patches.rms_p90", t.rms_p90);
        put("near_hole_fraction", self.near_hole_fraction);
        let m = &self.silhouette;
        put("silhouette.area_px", n(m.area_px));
        put("silhouette.perimeter_px", n(m.perimeter_px));
        put(
            "silhouette.smoothed_perimeter_px",
            n(m.smoothed_perimeter_px),
        );
        put("silhouette.perimeter2_over_area", m.perimeter2_over_area);
        put("silhouette.perimeter_ratio", m.perimeter_ratio);
        v
    }

    /// The value of a statistic by its [`named_values`](Self::named_values) name.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.named_values()
            .into_iter()
            .find(|(n, _)| n == name)
            .and_then(|(_, v)| v)
    }

    /// Names of all statistics, in [`named_values`](Self::named_values) order.
    pub fn stat_names() -> Vec<String> {
        FrameStats::default()
            .named_values()
            .into_iter()
            .map(|(n, _)| n)
            .collect()
    }
}

/// numpy `percentile(a, q)` (linear) of values sorted ascending; `None` if empty.
pub fn percentile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = q / 100.0 * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let t = pos - lo as f64;
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * t)
}

/// numpy linear percentile of the multiset given as a histogram of small integers.
fn percentile_hist(hist: &[u64], total: u64, q: f64) -> f64 {
    let order = |rank: u64| -> f64 {
        let mut acc = 0u64;
        for (v, &c) in hist.iter().enumerate() {
            acc += c;
            if acc > rank {
                return v as f64;
            }
        }
        (hist.len() - 1) as f64
    };
    let pos = q / 100.0 * (total - 1) as f64;
    let (lo, hi) = (pos.floor() as u64, pos.ceil() as u64);
    let (a, b) = (order(lo), order(hi));
    a + (b - a) * (pos - lo as f64)
}

fn share(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

/// The window of a mask's foreground bounding box grown by one pixel, clipped to the image:
/// `(x0, y0, w, h)`. Its border is the image border or lies outside the foreground's box.
fn work_window(m: &Mask) -> Option<(usize, usize, usize, usize)> {
    let (x0, y0, x1, y1) = m.bbox()?;
    let (x0, y0) = (x0.saturating_sub(1), y0.saturating_sub(1));
    let (x1, y1) = ((x1 + 1).min(m.width - 1), (y1 + 1).min(m.height - 1));
    Some((x0, y0, x1 - x0 + 1, y1 - y0 + 1))
}

fn paste(into: &mut Mask, part: &Mask, x0: usize, y0: usize) {
    for y in 0..part.height {
        let dst = (y + y0) * into.width + x0;
        into.data[dst..dst + part.width]
            .copy_from_slice(&part.data[y * part.width..(y + 1) * part.width]);
    }
}

/// Person mask of a window whose border is background-connected (see [`person_mask`]).
fn person_mask_window(valid: &Mask) -> Mask {
    let square = [Rect { rx: 3, ry: 3 }];
    valid
        .pad(7)
        .closing(&square)
        .crop(7, 7, valid.width, valid.height)
        .fill_holes()
        .keep_large_components(MIN_COMPONENT_PX, true)
}

/// The person mask `P` of a validity mask (Part 3): pad by 7, close with a 7x7 square, crop,
/// fill holes, keep the 8-connected components of >= 2000 px or else the largest.
pub fn person_mask(valid: &Mask) -> Mask {
    let mut p = Mask::new(valid.width, valid.height);
    if let Some((x0, y0, w, h)) = work_window(valid) {
        let part = person_mask_window(&valid.crop(x0, y0, w, h));
        paste(&mut p, &part, x0, y0);
    }
    p
}

/// The validity mask `V` (depth > 0) of a depth image.
pub fn valid_mask(depth: &DepthImage) -> Mask {
    Mask {
        width: depth.width as usize,
        height: depth.height as usize,
        data: depth.data.iter().map(|&z| (z > 0) as u8).collect(),
    }
}

/// Every Part 3 statistic of one frame. `k` gives the projection of the head centre `center_mm`
/// (camera frame, mm); the image size is taken from `depth`. Runs in a few milliseconds for a
/// 640x480 Biwi-like frame.
pub fn frame_stats(depth: &DepthImage, k: &Intrinsics, center_mm: DVec3) -> FrameStats {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let d = &depth.data;
    assert_eq!(d.len(), w * h, "depth data does not match its size");
    let valid = valid_mask(depth);

    let mut st = FrameStats {
        width: depth.width,
        height: depth.height,
        ..FrameStats::default()
    };

    // Global validity and depth range.
    let mut valid_pixels = 0u64;
    let (mut zmin, mut zmax) = (u16::MAX, 0u16);
    let (mut on_table, mut above600, mut on_table600) = (0u64, 0u64, 0u64);
    let table = shift_table();
    for &z in d {
        if z == 0 {
            continue;
        }
        valid_pixels += 1;
        zmin = zmin.min(z);
        zmax = zmax.max(z);
        let t = table.get(z as usize).is_some_and(|&k| k != 0);
        on_table += t as u64;
        if z > 600 {
            above600 += 1;
            on_table600 += t as u64;
        }
    }
    st.valid_pixels = valid_pixels;
    st.valid_fraction_image = if w * h > 0 {
        valid_pixels as f64 / (w * h) as f64
    } else {
        0.0
    };
    if valid_pixels > 0 {
        st.depth_min_mm = Some(zmin as f64);
        st.depth_max_mm = Some(zmax as f64);
    }
    st.on_table_share = share(on_table, valid_pixels);
    st.on_table_share_above_600 = share(on_table600, above600);

    // Everything but the head disk is computed on the window around the valid pixels: outside
    // it there are no valid pixels, no person and no holes.
    let mut person = Mask::new(w, h);
    if let Some((x0, y0, ww, wh)) = work_window(&valid) {
        let v = valid.crop(x0, y0, ww, wh);
        let p = person_mask_window(&v);
        let hole = p.and_not(&v);
        let vp = v.and(&p);
        paste(&mut person, &p, x0, y0);
        let dw: Vec<u16> = (y0..y0 + wh)
            .flat_map(|y| d[y * w + x0..y * w + x0 + ww].iter().copied())
            .collect();
        let vp_count = vp.count() as u64;
        st.person_pixels = p.count() as u64;
        st.hole_pixels = hole.count() as u64;
        st.person_valid_fraction = share(vp_count, st.person_pixels);
        st.hole_blobs = hole_blob_stats(&hole, st.person_pixels);
        st.silhouette = silhouette_stats(&vp);
        pair_stats(&mut st, &dw, &vp.data, ww, wh, zmin, zmax);
        st.shadow = shadow_stats(&dw, &p, ww, wh);
        st.near_hole_fraction = near_hole_fraction(&vp.data, &hole, vp_count);
    }
    head_stats(&mut st, d, &person, k, center_mm, w, h);
    st
}

/// [`frame_stats`] of a labelled frame (generated, or real through the Biwi loader), with its
/// intrinsics and the head centre as Biwi's ground truth places it (kinect.md Part 3 and 4 use
/// Biwi's centre; a label's centre is the project's head-frame origin, see
/// [`headpose_core::biwi_head_frame`]).
pub fn label_frame_stats(depth: &DepthImage, label: &FrameLabel) -> FrameStats {
    frame_stats(
        depth,
        &label.intrinsics,
        label.pose().to_biwi_frame().center,
    )
}

fn hole_blob_stats(holes: &Mask, person_px: u64) -> HoleBlobStats {
    let (_, mut sizes) = holes.components8();
    sizes.sort_unstable();
    let mut b = HoleBlobStats {
        count: sizes.len() as u64,
        per_10k_person_px: share(sizes.len() as u64 * 10_000, person_px),
        ..HoleBlobStats::default()
    };
    let sorted: Vec<f64> = sizes.iter().map(|&s| s as f64).collect();
    b.size_p50 = percentile_sorted(&sorted, 50.0);
    b.size_p90 = percentile_sorted(&sorted, 90.0);
    b.size_max = sorted.last().copied();
    let mut area = [0u64; 6];
    for &s in &sizes {
        let bin = BLOB_BIN_UPPER.iter().position(|&u| s <= u).unwrap_or(5);
        b.bin_counts[bin] += 1;
        area[bin] += s as u64;
    }
    let total: u64 = area.iter().sum();
    if total > 0 {
        b.bin_area_share = Some(area.map(|a| a as f64 / total as f64));
    }
    b
}

fn silhouette_stats(vp: &Mask) -> SilhouetteStats {
    let m = vp
        .keep_large_components(MIN_COMPONENT_PX, false)
        .fill_holes();
    let disk = disk_rects(3);
    let smoothed = m.pad(8).open_close(&disk);
    let area = m.count() as u64;
    let perimeter = m.perimeter();
    let smoothed_perimeter = smoothed.perimeter();
    SilhouetteStats {
        area_px: area,
        perimeter_px: perimeter,
        smoothed_perimeter_px: smoothed_perimeter,
        perimeter2_over_area: (area > 0).then(|| (perimeter * perimeter) as f64 / area as f64),
        perimeter_ratio: (smoothed_perimeter > 0)
            .then(|| perimeter as f64 / smoothed_perimeter as f64),
    }
}

/// Horizontal and vertical pair statistics (pairs of valid pixels of P).
fn pair_stats(st: &mut FrameStats, d: &[u16], vp: &[u8], w: usize, h: usize, zmin: u16, zmax: u16) {
    let span = zmax.saturating_sub(zmin) as usize;
    let mut hist = vec![0u64; span + 1];
    let (mut pairs, mut jumps, mut table_pairs) = (0u64, 0u64, 0u64);
    let mut dk = [0u64; 5];
    let table = shift_table();
    let shift = |z: u16| table.get(z as usize).copied().unwrap_or(0);
    for y in 0..h {
        let row = y * w;
        for x in 0..w.saturating_sub(1) {
            let i = row + x;
            if vp[i] & vp[i + 1] == 0 {
                continue;
            }
            let dz = d[i].abs_diff(d[i + 1]);
            pairs += 1;
            hist[dz as usize] += 1;
            jumps += (dz > JUMP_MM) as u64;
            let (k1, k2) = (shift(d[i]), shift(d[i + 1]));
            if k1 != 0 && k2 != 0 {
                table_pairs += 1;
                dk[(k1.abs_diff(k2) as usize).min(4)] += 1;
            }
        }
    }
    let (mut vpairs, mut vequal) = (0u64, 0u64);
    for y in 0..h.saturating_sub(1) {
        for x in 0..w {
            let i = y * w + x;
            if vp[i] & vp[i + w] != 0 {
                vpairs += 1;
                vequal += (d[i] == d[i + w]) as u64;
            }
        }
    }
    st.horizontal_pairs = pairs;
    st.vertical_pairs = vpairs;
    st.neighbour_equal_rate = share(hist[0], pairs);
    st.neighbour_equal_rate_vertical = share(vequal, vpairs);
    st.jump_rate = share(jumps, pairs);
    if pairs > 0 {
        let q = |q: f64| percentile_hist(&hist, pairs, q);
        st.abs_dz = Some(Percentiles {
            p50: q(50.0),
            p75: q(75.0),
            p90: q(90.0),
            p95: q(95.0),
            p99: q(99.0),
        });
    }
    st.table_pairs = table_pairs;
    if table_pairs > 0 {
        st.abs_dk_share = Some(dk.map(|c| c as f64 / table_pairs as f64));
    }
}

fn shadow_stats(d: &[u16], person: &Mask, w: usize, h: usize) -> ShadowStats {
    let mut s = ShadowStats::default();
    let mut ratios: Vec<f64> = Vec::new();
    for y in 0..h {
        let row = y * w;
        let mut prev: Option<usize> = None;
        for x in 0..w {
            let z2 = d[row + x];
            if z2 == 0 {
                continue;
            }
            if let Some(x1) = prev {
                let z1 = d[row + x1];
                let g = x - x1 - 1;
                if person.data[row + x1] != 0
                    && person.data[row + x] != 0
                    && g <= MAX_SHADOW_GAP_PX
                    && z1.abs_diff(z2) > JUMP_MM
                {
                    let near_right = z2 < z1;
                    if g == 0 {
                        if near_right {
                            s.direct_steps_near_right += 1;
                        } else {
                            s.direct_steps_near_left += 1;
                        }
                    } else {
                        if near_right {
                            s.gaps_left_of_near += 1;
                            s.px_left_of_near += g as u64;
                        } else {
                            s.gaps_right_of_near += 1;
                            s.px_right_of_near += g as u64;
                        }
                        let (zn, zf) = (z1.min(z2) as f64, z1.max(z2) as f64);
                        ratios.push(g as f64 / (SHADOW_FB * (1.0 / zn - 1.0 / zf)));
                    }
                }
            }
            prev = Some(x);
        }
    }
    let total = s.px_left_of_near + s.px_right_of_near;
    if total > 0 {
        s.asymmetry = Some((s.px_left_of_near as f64 - s.px_right_of_near as f64) / total as f64);
    }
    ratios.sort_by(f64::total_cmp);
    s.width_ratio_p50 = percentile_sorted(&ratios, 50.0);
    s
}

fn near_hole_fraction(vp: &[u8], holes: &Mask, vp_count: u64) -> Option<f64> {
    // A pixel has a hole among its 8 neighbours iff it lies in H dilated by a 3x3 square (a
    // valid pixel is never itself a hole).
    let near_holes = holes.dilate(&[Rect { rx: 1, ry: 1 }]);
    let near = near_holes
        .data
        .iter()
        .zip(vp)
        .map(|(&a, &b)| (a & b) as u64)
        .sum();
    share(near, vp_count)
}

/// Head-disk fractions and the smooth-patch residuals.
fn head_stats(
    st: &mut FrameStats,
    d: &[u16],
    person: &Mask,
    k: &Intrinsics,
    c: DVec3,
    w: usize,
    h: usize,
) {
    st.head_center_z_mm = c.z;
    if !c.is_finite() || c.z <= 0.0 {
        // No projection: the centre stays (0, 0) with an empty disk.
        return;
    }
    let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
    let r = k.fx * HEAD_DISK_RADIUS_MM / c.z;
    st.head_center_px = [u, v];
    st.head_disk_radius_px = r;
    let r2 = r * r;
    let inside = |x: usize, y: usize| {
        let (dx, dy) = (x as f64 - u, y as f64 - v);
        dx * dx + dy * dy <= r2
    };
    let clamp = |a: f64, n: usize| a.max(0.0).min(n as f64 - 1.0);
    if w == 0 || h == 0 || u + r < 0.0 || v + r < 0.0 || u - r > w as f64 || v - r > h as f64 {
        return;
    }
    let (ya, yb) = (
        clamp((v - r).ceil(), h) as usize,
        clamp((v + r).floor(), h) as usize,
    );
    let (xa, xb) = (
        clamp((u - r).ceil(), w) as usize,
        clamp((u + r).floor(), w) as usize,
    );
    let (mut disk, mut valid, mut disk_p, mut disk_p_hole) = (0u64, 0u64, 0u64, 0u64);
    for y in ya..=yb {
        for x in xa..=xb {
            if !inside(x, y) {
                continue;
            }
            let i = y * w + x;
            disk += 1;
            let ok = d[i] > 0;
            valid += ok as u64;
            if person.data[i] != 0 {
                disk_p += 1;
                disk_p_hole += (!ok) as u64;
            }
        }
    }
    st.head_disk_pixels = disk;
    st.head_valid_fraction = share(valid, disk);
    st.head_hole_fraction = share(disk_p_hole, disk_p);

    // Smooth patches: aligned 7x7 tiles wholly inside the disk (corners inside suffice: the disk
    // is convex), all valid, max - min <= 30 mm; RMS residual of the least-squares plane.
    let n = PATCH_PX;
    let mut rms: Vec<f64> = Vec::new();
    let (ti_a, ti_b) = (ya / n, (yb + 1) / n);
    let (tj_a, tj_b) = (xa / n, (xb + 1) / n);
    for ti in ti_a..ti_b {
        for tj in tj_a..tj_b {
            let (y0, x0) = (ti * n, tj * n);
            if y0 + n > h || x0 + n > w {
                continue;
            }
            let (y1, x1) = (y0 + n - 1, x0 + n - 1);
            if !(inside(x0, y0) && inside(x1, y0) && inside(x0, y1) && inside(x1, y1)) {
                continue;
            }
            if let Some(e) = patch_rms(d, w, x0, y0) {
                rms.push(e);
            }
        }
    }
    rms.sort_by(f64::total_cmp);
    st.smooth_patches = PatchStats {
        count: rms.len() as u64,
        rms_p50: percentile_sorted(&rms, 50.0),
        rms_p90: percentile_sorted(&rms, 90.0),
    };
}

/// RMS residual (mm) of the least-squares plane through the 7x7 tile at `(x0, y0)`, `None` if a
/// pixel is invalid or the tile's depth range exceeds 30 mm. With centred coordinates the normal
/// equations are diagonal: `a = sum(x z) / sum(x^2)`, `b = sum(y z) / sum(y^2)`, `c = mean(z)`.
fn patch_rms(d: &[u16], w: usize, x0: usize, y0: usize) -> Option<f64> {
    let n = PATCH_PX;
    let half = (n / 2) as f64;
    let (mut lo, mut hi) = (u16::MAX, 0u16);
    let (mut sz, mut sxz, mut syz) = (0.0f64, 0.0f64, 0.0f64);
    for yy in 0..n {
        for xx in 0..n {
            let z = d[(y0 + yy) * w + x0 + xx];
            if z == 0 {
                return None;
            }
            lo = lo.min(z);
            hi = hi.max(z);
            let zf = z as f64;
            sz += zf;
            sxz += (xx as f64 - half) * zf;
            syz += (yy as f64 - half) * zf;
        }
    }
    if hi - lo > PATCH_MAX_RANGE_MM {
        return None;
    }
    let count = (n * n) as f64;
    let s2: f64 = (0..n).map(|i| (i as f64 - half).powi(2)).sum::<f64>() * n as f64;
    let (a, b, c) = (sxz / s2, syz / s2, sz / count);
    let mut ss = 0.0;
    for yy in 0..n {
        for xx in 0..n {
            let z = d[(y0 + yy) * w + x0 + xx] as f64;
            let r = z - (a * (xx as f64 - half) + b * (yy as f64 - half) + c);
            ss += r * r;
        }
    }
    Some((ss / count).sqrt())
}

/// Mean, minimum and maximum of one statistic over frames (frames where it is undefined left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatSummary {
    pub name: String,
    /// Frames where the statistic is defined.
    pub n: usize,
    pub mean: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

/// Per-statistic aggregate over many frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub frames: usize,
    /// In [`FrameStats::named_values`] order.
    pub stats: Vec<StatSummary>,
}

impl Summary {
    pub fn get(&self, name: &str) -> Option<&StatSummary> {
        self.stats.iter().find(|s| s.name == name)
    }
}

/// Mean, min and max of every statistic over `frames`.
pub fn summarise(frames: &[FrameStats]) -> Summary {
    let names = FrameStats::stat_names();
    let mut acc: Vec<(usize, f64, f64, f64)> =
        vec![(0, 0.0, f64::INFINITY, f64::NEG_INFINITY); names.len()];
    for f in frames {
        for (a, (_, v)) in acc.iter_mut().zip(f.named_values()) {
            if let Some(v) = v.filter(|v| v.is_finite()) {
                a.0 += 1;
                a.1 += v;
                a.2 = a.2.min(v);
                a.3 = a.3.max(v);
            }
        }
    }
    Summary {
        frames: frames.len(),
        stats: names
            .into_iter()
            .zip(acc)
            .map(|(name, (n, sum, lo, hi))| StatSummary {
                name,
                n,
                mean: (n > 0).then(|| sum / n as f64),
                min: (n > 0).then_some(lo),
                max: (n > 0).then_some(hi),
            })
            .collect(),
    }
}
