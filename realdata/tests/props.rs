//! Property tests: no parser panics on any input, and every writer's output reads back.

use std::path::Path;

use glam::DVec3;
use headpose_core::pose::geodesic_deg;
use headpose_core::{Convention, DepthImage, EulerDeg, HeadPose, Intrinsics};
use headpose_realdata::biwi::{
    Calibration, parse_cal, parse_depth_bin, parse_pose_bin, parse_pose_txt, write_cal,
    write_depth_bin, write_pose_bin, write_pose_txt,
};
use headpose_realdata::fmt_g;
use headpose_realdata::ict3dhp::{
    PolhemusRecord, decode_depth_png, parse_polhemus, write_polhemus,
};
use proptest::prelude::*;

fn p() -> &'static Path {
    Path::new("prop")
}

/// A depth image with runs of zeros and of values, the way sensor frames look.
fn depth_image() -> impl Strategy<Value = DepthImage> {
    (1u32..48, 1u32..48, any::<u64>(), 0u32..4).prop_map(|(w, h, seed, density)| {
        let mut img = DepthImage::new(w, h);
        let mut s = seed;
        let mut on = false;
        for d in img.data.iter_mut() {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            if (s >> 60) as u32 <= density {
                on = !on;
            }
            if on {
                *d = 1 + ((s >> 33) % 32767) as u16;
            }
        }
        img
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn depth_bin_never_panics_on_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = parse_depth_bin(&bytes, p());
    }

    #[test]
    fn depth_bin_never_panics_with_a_plausible_header(
        w in -2i32..40, h in -2i32..40, body in proptest::collection::vec(any::<u8>(), 0..400)
    ) {
        let mut b = w.to_le_bytes().to_vec();
        b.extend_from_slice(&h.to_le_bytes());
        b.extend_from_slice(&body);
        if let Ok(img) = parse_depth_bin(&b, p()) {
            prop_assert_eq!(img.data.len(), (w * h) as usize);
        }
    }

    #[test]
    fn depth_bin_round_trips(img in depth_image()) {
        let bytes = write_depth_bin(&img);
        let back = parse_depth_bin(&bytes, p()).unwrap();
        prop_assert_eq!(&back, &img);
        // And the encoding is canonical.
        prop_assert_eq!(write_depth_bin(&back), bytes);
    }

    #[test]
    fn damaged_depth_bin_is_an_error_or_an_image_never_a_panic(
        img in depth_image(), at in any::<prop::sample::Index>(), byte in any::<u8>(), cut in any::<bool>()
    ) {
        let mut bytes = write_depth_bin(&img);
        let i = at.index(bytes.len());
        if cut { bytes.truncate(i) } else { bytes[i] = byte }
        if let Ok(back) = parse_depth_bin(&bytes, p()) {
            prop_assert_eq!(back.data.len(), back.width as usize * back.height as usize);
        }
    }

    #[test]
    fn pose_bin_never_panics_and_round_trips(
        bytes in proptest::collection::vec(any::<u8>(), 0..40),
        c in prop::array::uniform3(-2000.0f32..2000.0),
        e in prop::array::uniform3(-180.0f32..180.0),
    ) {
        let _ = parse_pose_bin(&bytes, p());
        let centre = DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64);
        let euler = EulerDeg::new(e[0] as f64, e[1] as f64, e[2] as f64);
        let (c2, e2) = parse_pose_bin(&write_pose_bin(centre, euler), p()).unwrap();
        prop_assert_eq!(c2, centre);
        prop_assert_eq!(e2, euler);
    }

    #[test]
    fn text_parsers_never_panic(s in "\\PC{0,200}", t in "[0-9eE+\\-. \n,]{0,200}") {
        for text in [&s, &t] {
            let _ = parse_cal(text, p());
            let _ = parse_pose_txt(text, p());
            let _ = parse_polhemus(text, p());
        }
    }

    #[test]
    fn png_decoder_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode_depth_png(&bytes, p());
        let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
        png.extend_from_slice(&bytes);
        let _ = decode_depth_png(&png, p());
    }

    #[test]
    fn cal_round_trips(
        f in 100_000u32..2_000_000, f2 in 100_000u32..2_000_000,
        cx in 0u32..12800, cy in 0u32..9600, w in 1u32..8192, h in 1u32..8192,
        e in prop::array::uniform3(-179.0f64..179.0), t in prop::array::uniform3(-500.0f64..500.0),
    ) {
        let cal = Calibration {
            intrinsics: Intrinsics {
                fx: f as f64 / 1000.0, fy: f2 as f64 / 1000.0,
                cx: cx as f64 / 10.0, cy: cy as f64 / 10.0, width: w, height: h,
            },
            distortion: [0.0; 4],
            rotation: Convention::PROJECT.to_matrix(EulerDeg::new(e[0], e[1] / 2.0, e[2])),
            translation: DVec3::from_array(t),
        };
        let text = write_cal(&cal);
        let back = parse_cal(&text, p()).unwrap();
        // Lossless: exactly the same numbers.
        prop_assert_eq!(back, cal);
        // Writing what was read gives the same text.
        prop_assert_eq!(write_cal(&back), text);
    }

    #[test]
    fn pose_txt_round_trips(
        e in prop::array::uniform3(-179.0f64..179.0), c in prop::array::uniform3(-3000.0f64..3000.0)
    ) {
        let pose = HeadPose::from_euler(EulerDeg::new(e[0], e[1] / 2.0, e[2]), DVec3::from_array(c));
        let text = write_pose_txt(&pose);
        let back = parse_pose_txt(&text, p()).unwrap();
        prop_assert_eq!(back, pose);
        prop_assert!(geodesic_deg(&back.rotation, &pose.rotation) < 1e-9);
        prop_assert_eq!(write_pose_txt(&back), text);
    }

    #[test]
    fn polhemus_round_trips(recs in proptest::collection::vec(
        (prop::array::uniform3(-3000.0f64..3000.0), prop::array::uniform3(-3.2f64..3.2)), 0..20)
    ) {
        let recs: Vec<PolhemusRecord> = recs.into_iter()
            .map(|(t, r)| PolhemusRecord { t: DVec3::from_array(t), r_rad: DVec3::from_array(r) })
            .collect();
        prop_assert_eq!(parse_polhemus(&write_polhemus(&recs), p()).unwrap(), recs);
    }

    #[test]
    fn fmt_g_keeps_six_significant_digits(v in -1e9f64..1e9, scale in -12i32..12) {
        let v = v * 10f64.powi(scale);
        let s = fmt_g(v, 6);
        let back: f64 = s.parse().unwrap();
        prop_assert!((back - v).abs() <= 5.1e-6 * v.abs(), "{v} -> {s}");
        let exact: f64 = fmt_g(v, 17).parse().unwrap();
        prop_assert_eq!(exact, v);
    }
}
