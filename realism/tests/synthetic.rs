//! The statistics on synthetic scenes whose answers are known in closed form.

use glam::DVec3;
use headpose_core::{DepthImage, Intrinsics};
use headpose_realism::stats::{
    SHADOW_FB, on_openni_table, openni_depth, openni_shift, percentile_sorted,
};
use headpose_realism::{FrameStats, compare, frame_stats, summarise};
use proptest::prelude::*;

const W: u32 = 200;
const H: u32 = 120;

/// fx = fy = 500 with the principal point at the image centre: a head centre at (0, 0, 1000) mm
/// projects to (100, 60) with a 50 px head disk.
fn camera() -> Intrinsics {
    Intrinsics {
        fx: 500.0,
        fy: 500.0,
        cx: 100.0,
        cy: 60.0,
        width: W,
        height: H,
    }
}

fn centre() -> DVec3 {
    DVec3::new(0.0, 0.0, 1000.0)
}

fn image(mut f: impl FnMut(u32, u32) -> u16) -> DepthImage {
    let mut d = DepthImage::new(W, H);
    for y in 0..H {
        for x in 0..W {
            d.data[(y * W + x) as usize] = f(x, y);
        }
    }
    d
}

fn stats(d: &DepthImage) -> FrameStats {
    frame_stats(d, &camera(), centre())
}

/// Rows 10..110: a far surface (1000 mm) at x in 20..100-g, a gap of g invalid pixels, a near
/// surface (800 mm) at x in 100..180. `mirror` flips the scene left-right.
fn step_scene(g: u32, mirror: bool) -> DepthImage {
    image(|x, y| {
        let x = if mirror { W - 1 - x } else { x };
        if !(10..110).contains(&y) {
            0
        } else if (20..100 - g).contains(&x) {
            1000
        } else if (100..180).contains(&x) {
            800
        } else {
            0
        }
    })
}

#[test]
fn shadow_gap_left_of_the_near_surface() {
    let g = 11;
    let s = stats(&step_scene(g, false));
    let rows = 100;
    assert_eq!(s.shadow.gaps_left_of_near, rows);
    assert_eq!(s.shadow.px_left_of_near, rows * g as u64);
    assert_eq!(s.shadow.gaps_right_of_near, 0);
    assert_eq!(s.shadow.asymmetry, Some(1.0));
    let predicted = SHADOW_FB * (1.0 / 800.0 - 1.0 / 1000.0);
    let ratio = s.shadow.width_ratio_p50.unwrap();
    assert!((ratio - g as f64 / predicted).abs() < 1e-12, "{ratio}");
    assert_eq!(
        s.shadow.direct_steps_near_left + s.shadow.direct_steps_near_right,
        0
    );
    // Mirrored: the gap is right of near.
    let m = stats(&step_scene(g, true));
    assert_eq!(m.shadow.gaps_right_of_near, rows);
    assert_eq!(m.shadow.asymmetry, Some(-1.0));
    // Both halves are kept (>= 2000 px each); the gap is background, not a hole.
    assert_eq!(s.person_pixels, s.valid_pixels);
    assert_eq!(s.hole_pixels, 0);
}

#[test]
fn direct_steps_and_jumps() {
    // No gap: a direct step per row with the near surface on the right.
    let s = stats(&step_scene(0, false));
    assert_eq!(s.shadow.direct_steps_near_right, 100);
    assert_eq!(s.shadow.direct_steps_near_left, 0);
    assert_eq!(s.shadow.asymmetry, None, "no gaps: undefined");
    let pairs = 100 * (160 - 1);
    assert_eq!(s.horizontal_pairs, pairs);
    assert!((s.jump_rate.unwrap() - 100.0 / pairs as f64).abs() < 1e-15);
    let m = stats(&step_scene(0, true));
    assert_eq!(m.shadow.direct_steps_near_left, 100);
    // A gap wider than 40 px is not a shadow.
    let wide = stats(&step_scene(41, false));
    assert_eq!(wide.shadow.gaps_left_of_near, 0);
}

#[test]
fn plane_has_zero_patch_residual() {
    // z = 900 + x + 2y over the whole image: every tile inside the disk is smooth (range 18 mm).
    let s = stats(&image(|x, y| (900 + x + 2 * y) as u16));
    assert!(s.smooth_patches.count > 100, "{}", s.smooth_patches.count);
    assert!(s.smooth_patches.rms_p90.unwrap() < 1e-9);
    assert_eq!(s.neighbour_equal_rate, Some(0.0));
    assert_eq!(s.neighbour_equal_rate_vertical, Some(0.0));
    assert_eq!(s.abs_dz.unwrap().p99, 1.0);
    assert_eq!(s.valid_fraction_image, 1.0);
    assert_eq!(s.head_valid_fraction, Some(1.0));
    assert_eq!(s.head_hole_fraction, Some(0.0));
    assert_eq!(s.hole_blobs.count, 0);
    assert_eq!(s.hole_blobs.bin_area_share, None);
    // The silhouette is the whole image: perimeter = the image border.
    assert_eq!(s.silhouette.perimeter_px, 2 * (W + H) as u64);
    assert_eq!(s.silhouette.perimeter_ratio, Some(1.0));
    // A non-planar (checkerboard) surface leaves a residual.
    let c = stats(&image(|x, y| 900 + 2 * ((x + y) % 2) as u16));
    assert!((c.smooth_patches.rms_p50.unwrap() - 1.0).abs() < 0.05);
    // Tiles with a range above 30 mm are not smooth.
    let steep = stats(&image(|x, _| (900 + 6 * x) as u16));
    assert_eq!(steep.smooth_patches.count, 0);
}

#[test]
fn head_disk_geometry() {
    let s = stats(&image(|_, _| 900));
    assert_eq!(s.head_center_px, [100.0, 60.0]);
    assert_eq!(s.head_disk_radius_px, 50.0);
    let brute = (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .filter(|&(x, y)| (x as f64 - 100.0).powi(2) + (y as f64 - 60.0).powi(2) <= 2500.0)
        .count();
    assert_eq!(s.head_disk_pixels, brute as u64);
    // Tiles: 7-aligned, all four corners within 50 px of (100, 60).
    let tiles = (0..H / 7)
        .flat_map(|i| (0..W / 7).map(move |j| (i, j)))
        .filter(|&(i, j)| {
            [(0, 0), (6, 0), (0, 6), (6, 6)].iter().all(|&(dx, dy)| {
                let (x, y) = ((7 * j + dx) as f64, (7 * i + dy) as f64);
                (x - 100.0).powi(2) + (y - 60.0).powi(2) <= 2500.0
            })
        })
        .count();
    assert_eq!(s.smooth_patches.count, tiles as u64);
    assert_eq!(s.neighbour_equal_rate, Some(1.0));
    // A head centre behind the camera gives an empty disk, not a panic.
    let b = frame_stats(&image(|_, _| 900), &camera(), DVec3::new(0.0, 0.0, -5.0));
    assert_eq!(b.head_disk_pixels, 0);
    assert_eq!(b.head_valid_fraction, None);
}

/// A 120x80 rectangle (x 40..160, y 20..100) at 900 mm with holes of 1, 2, 9 and 400 px, and a
/// 10x10 speck far from it.
fn holes_scene() -> DepthImage {
    image(|x, y| {
        let in_rect = (40..160).contains(&x) && (20..100).contains(&y);
        let hole = (y == 30 && (x == 50 || (60..62).contains(&x)))
            || ((80..83).contains(&x) && (40..43).contains(&y))
            || ((100..120).contains(&x) && (50..70).contains(&y));
        let speck = (2..12).contains(&x) && (2..12).contains(&y);
        if (in_rect && !hole) || speck { 1000 } else { 0 }
    })
}

#[test]
fn hole_blobs_and_person_mask() {
    let s = stats(&holes_scene());
    assert_eq!(s.valid_pixels, 9600 - 412 + 100);
    assert_eq!(s.person_pixels, 9600, "holes filled, the speck dropped");
    assert_eq!(s.hole_pixels, 412);
    let b = &s.hole_blobs;
    assert_eq!(b.count, 4);
    assert_eq!(b.bin_counts, [1, 1, 1, 0, 0, 1]);
    let share = b.bin_area_share.unwrap();
    for (got, want) in share.iter().zip([1.0, 2.0, 9.0, 0.0, 0.0, 400.0]) {
        assert!((got - want / 412.0).abs() < 1e-15);
    }
    assert_eq!(b.size_p50, Some(5.5), "numpy percentile of [1, 2, 9, 400]");
    assert!((b.size_p90.unwrap() - 282.7).abs() < 1e-9);
    assert_eq!(b.size_max, Some(400.0));
    assert!((b.per_10k_person_px.unwrap() - 4.0 * 1e4 / 9600.0).abs() < 1e-12);
    assert!((s.person_valid_fraction.unwrap() - 9188.0 / 9600.0).abs() < 1e-15);
    // Valid pixels of P next to a hole: 8 + 10 + 16 + 84.
    assert!((s.near_hole_fraction.unwrap() - 118.0 / 9188.0).abs() < 1e-15);
    // Silhouette: holes filled, a rectangle (its smoothed outline has the same perimeter).
    assert_eq!(s.silhouette.area_px, 9600);
    assert_eq!(s.silhouette.perimeter_px, 400);
    assert_eq!(s.silhouette.perimeter_ratio, Some(1.0));
    assert!((s.silhouette.perimeter2_over_area.unwrap() - 400.0 * 400.0 / 9600.0).abs() < 1e-12);
    // Holes inside the head disk (centre (100, 60), radius 50) over the disk's person pixels.
    let d = holes_scene();
    let (mut p, mut hole) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let in_disk = (x as f64 - 100.0).powi(2) + (y as f64 - 60.0).powi(2) <= 2500.0;
            if in_disk && (40..160).contains(&x) && (20..100).contains(&y) {
                p += 1;
                hole += (d.get(x, y) == 0) as u32;
            }
        }
    }
    assert!((s.head_hole_fraction.unwrap() - hole as f64 / p as f64).abs() < 1e-15);
}

#[test]
fn closing_bridges_small_gaps_only() {
    // A 6 px wide vertical slit cut through the rectangle is closed by the 7x7 closing (so it
    // becomes a hole of P); a 7 px slit is not.
    let slit = |wd: u32| {
        image(move |x, y| {
            let in_rect = (40..160).contains(&x) && (20..100).contains(&y);
            (in_rect && !(100..100 + wd).contains(&x)) as u16 * 900
        })
    };
    let s6 = stats(&slit(6));
    assert_eq!(s6.hole_pixels, 6 * 80);
    assert_eq!(s6.hole_blobs.count, 1);
    let s7 = stats(&slit(7));
    assert_eq!(s7.hole_pixels, 0);
    assert_eq!(s7.person_pixels, s7.valid_pixels);
}

#[test]
fn ragged_outline_is_rougher_than_its_smoothing() {
    // Notches 2 px wide and 2 px deep every 6 px along the top edge. The smoothing fills them
    // partly (the digital disk's tip is one pixel wide, so shallow notches at an edge survive in
    // part).
    let d = image(|x, y| {
        let in_rect = (40..160).contains(&x) && (20..100).contains(&y);
        (in_rect && !(y < 22 && x % 6 < 2)) as u16 * 1000
    });
    let s = stats(&d);
    assert_eq!(s.silhouette.perimeter_px, 400 + 20 * 4);
    assert!(
        s.silhouette.smoothed_perimeter_px < 450,
        "{:?}",
        s.silhouette
    );
    assert!(s.silhouette.perimeter_ratio.unwrap() > 1.05);
}

#[test]
fn dk_shares_count_raw_steps() {
    // Columns alternate between two table values 2 raw steps apart.
    let k = 700;
    let (a, b) = (openni_depth(k).unwrap(), openni_depth(k + 2).unwrap());
    let s = stats(&image(|x, _| if x % 2 == 0 { a } else { b }));
    assert_eq!(s.abs_dk_share, Some([0.0, 0.0, 1.0, 0.0, 0.0]));
    assert_eq!(s.on_table_share, Some(1.0));
    assert_eq!(s.table_pairs, s.horizontal_pairs);
    assert_eq!(s.abs_dz.unwrap().p50, b.abs_diff(a) as f64);
}

#[test]
fn openni_table_matches_the_reference_counts() {
    // kinect.md 1.2: k = 1..1054 gives 824 distinct values from 317 to 9757 mm, 228 of them in
    // 700..=1300 mm; k = 1055 leaves the 10 m limit.
    let mut values: Vec<u16> = (1..=2047).filter_map(openni_depth).collect();
    values.dedup();
    assert_eq!(values.len(), 824);
    assert_eq!((values[0], *values.last().unwrap()), (317, 9757));
    assert_eq!(
        values
            .iter()
            .filter(|&&z| (700..=1300).contains(&z))
            .count(),
        228
    );
    assert_eq!(openni_depth(1054), Some(9757));
    assert_eq!(openni_depth(1055), None);
    // The fixtures' observed range: k = 674..754 is 831..1030 mm.
    assert_eq!(openni_depth(674), Some(831));
    assert_eq!(openni_depth(754), Some(1030));
}

proptest! {
    #[test]
    fn every_table_value_is_on_table(ks in proptest::collection::vec(1u16..=1054, 1..200)) {
        let d = image(|x, y| openni_depth(ks[((y * W + x) as usize) % ks.len()]).unwrap());
        let s = stats(&d);
        prop_assert_eq!(s.on_table_share, Some(1.0));
        for &k in &ks {
            let z = openni_depth(k).unwrap();
            let k2 = openni_shift(z).unwrap();
            prop_assert_eq!(openni_depth(k2), Some(z));
            prop_assert!(k2 <= k);
        }
    }

    #[test]
    fn off_table_values_are_caught(z in 601u16..9757) {
        prop_assume!(!on_openni_table(z));
        let d = image(|x, _| if x == 0 { z } else { 900 });
        let s = stats(&d);
        prop_assert!(s.on_table_share.unwrap() < 1.0);
        prop_assert!(s.on_table_share_above_600.unwrap() < 1.0);
    }

    #[test]
    fn percentiles_match_numpy_definition(mut v in proptest::collection::vec(0.0f64..100.0, 1..50), q in 0.0f64..=100.0) {
        v.sort_by(f64::total_cmp);
        let p = percentile_sorted(&v, q).unwrap();
        // Linear interpolation between closest ranks: bounded by its neighbours, monotone in q.
        let pos = q / 100.0 * (v.len() - 1) as f64;
        prop_assert!(v[pos.floor() as usize] <= p + 1e-12 && p <= v[pos.ceil() as usize] + 1e-12);
        if q <= 99.0 {
            prop_assert!(percentile_sorted(&v, q + 1.0).unwrap() >= p - 1e-12);
        }
    }

    #[test]
    fn random_frames_do_not_panic(seed in any::<u64>(), density in 0u64..100) {
        let mut s = seed | 1;
        let d = image(|_, _| {
            s ^= s << 13; s ^= s >> 7; s ^= s << 17;
            if s % 100 < density { 700 + (s >> 40) as u16 % 600 } else { 0 }
        });
        let st = stats(&d);
        prop_assert!(st.person_pixels >= st.valid_pixels.min(1));
        prop_assert!(st.hole_pixels <= st.person_pixels);
    }
}

proptest! {
    #[test]
    fn any_size_and_centre_is_handled(w in 0u32..40, h in 0u32..40, seed in any::<u64>(),
                                      cx in -100.0f64..100.0, cy in -100.0f64..100.0, cz in -50.0f64..3000.0) {
        let mut s = seed | 1;
        let mut d = DepthImage::new(w, h);
        for v in d.data.iter_mut() {
            s ^= s << 13; s ^= s >> 7; s ^= s << 17;
            *v = if s % 3 == 0 { 0 } else { 600 + (s >> 40) as u16 % 800 };
        }
        let k = Intrinsics { fx: 50.0, fy: 50.0, cx: w as f64 / 2.0, cy: h as f64 / 2.0, width: w.max(1), height: h.max(1) };
        let st = frame_stats(&d, &k, DVec3::new(cx, cy, cz));
        prop_assert!(st.hole_pixels <= st.person_pixels);
        prop_assert!(st.head_disk_pixels <= (w * h) as u64);
        let json = serde_json::to_string(&st).unwrap();
        let back: FrameStats = serde_json::from_str(&json).unwrap();
        prop_assert_eq!(back.named_values().len(), st.named_values().len());
    }
}

#[test]
fn percentile_examples() {
    assert_eq!(percentile_sorted(&[1.0, 2.0, 3.0, 4.0], 50.0), Some(2.5));
    let ten: Vec<f64> = (1..=10).map(f64::from).collect();
    assert!((percentile_sorted(&ten, 90.0).unwrap() - 9.1).abs() < 1e-12);
    assert_eq!(percentile_sorted(&[], 50.0), None);
}

#[test]
fn named_values_cover_every_json_number() {
    fn leaves(v: &serde_json::Value) -> usize {
        match v {
            serde_json::Value::Array(a) => a.iter().map(leaves).sum(),
            serde_json::Value::Object(o) => o.values().map(leaves).sum(),
            _ => 1,
        }
    }
    let s = stats(&holes_scene());
    let json = serde_json::to_value(&s).unwrap();
    // width and height are not statistics; the shadow asymmetry and width ratio are undefined
    // (no gaps) and are single nulls either way.
    assert_eq!(leaves(&json), s.named_values().len() + 2);
    let names = FrameStats::stat_names();
    assert_eq!(names.len(), s.named_values().len());
    let mut unique = names.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), names.len(), "names are unique");
    // Round trip through JSON.
    let back: FrameStats = serde_json::from_value(json).unwrap();
    assert_eq!(back, s);
}

#[test]
fn summary_and_report() {
    let real: Vec<FrameStats> = [step_scene(11, false), step_scene(9, false)]
        .iter()
        .map(stats)
        .collect();
    let sum = summarise(&real);
    let px = sum.get("shadow.px_left_of_near").unwrap();
    assert_eq!(
        (px.mean, px.min, px.max),
        (Some(1000.0), Some(900.0), Some(1100.0))
    );
    let asym = sum.get("shadow.asymmetry").unwrap();
    assert_eq!((asym.n, asym.mean), (2, Some(1.0)));
    // Undefined everywhere: no data.
    let none = summarise(&[stats(&image(|_, _| 0))]);
    assert_eq!(none.get("shadow.asymmetry").unwrap().n, 0);
    assert_eq!(none.get("shadow.asymmetry").unwrap().mean, None);

    let synth = vec![stats(&step_scene(10, false)), stats(&step_scene(30, true))];
    let report = compare(&real, &synth);
    assert_eq!(report.real_frames, 2);
    let row = report.row("shadow.asymmetry").unwrap();
    assert_eq!(row.synthetic.mean, Some(0.0));
    assert_eq!(row.verdict, headpose_realism::Verdict::Off);
    let row = report.row("valid_pixels").unwrap();
    assert_eq!(row.verdict, headpose_realism::Verdict::Ok);
    assert!(row.ratio.is_some());
    let table = report.to_table();
    assert!(table.contains("shadow.asymmetry"));
    assert!(table.lines().count() == report.rows.len() + 4, "{table}");
    assert!(table.contains("(context)"));
    let counted = report.rows.iter().filter(|r| !r.context).count();
    assert_eq!(report.ok + report.off + report.no_data, counted);
    assert!(!report.all_ok());
    let json = serde_json::to_string(&report).unwrap();
    assert!(json.contains("\"verdict\":\"off\""));
    // Identical sets compare ok everywhere there is data.
    let same = compare(&real, &real);
    assert_eq!(same.off, 0);
    assert!(same.all_ok());
}
