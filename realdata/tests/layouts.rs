//! Dataset layouts: opening the fixture folder, export -> load round trips for both layouts,
//! corrupt files (clear errors naming the file, or skipped and counted), bad inputs.

mod common;
use common::fixture_dir;

use std::path::{Path, PathBuf};

use glam::DVec3;
use headpose_core::pose::geodesic_deg;
use headpose_core::{Convention, DepthImage, EulerDeg, HeadPose, Intrinsics};
use headpose_realdata::biwi::{
    self, BiwiDataset, BiwiLayout, BiwiOptions, PoseSource, read_cal, read_depth_bin, read_pose_txt,
};
use headpose_realdata::export::{BiwiWriter, export_biwi_sequence, export_ict_sequence};
use headpose_realdata::ict3dhp::{self, IctDataset, IctOptions};
use headpose_realdata::{DepthBinError, Error};

/// A 640x480 frame with an ellipse of depth around the projected centre.
fn frame(k: &Intrinsics, i: u32) -> (DepthImage, HeadPose) {
    let e = EulerDeg::new(
        -20.0 + 7.0 * i as f64,
        15.0 - 4.0 * i as f64,
        3.0 * i as f64,
    );
    let pose = HeadPose::from_euler(
        e,
        DVec3::new(40.0 + i as f64, -30.0, 900.0 + 5.0 * i as f64),
    );
    let mut img = DepthImage::new(k.width, k.height);
    let c = k.project(pose.center).unwrap();
    for y in 0..k.height {
        for x in 0..k.width {
            let (dx, dy) = ((x as f64 - c.x) / 70.0, (y as f64 - c.y) / 90.0);
            let r = dx * dx + dy * dy;
            if r < 1.0 {
                img.data[(y * k.width + x) as usize] = (850.0 + 60.0 * r + i as f64) as u16;
            }
        }
    }
    (img, pose)
}

fn assert_pose_close(a: &HeadPose, b: &HeadPose, rot_deg: f64, mm: f64) {
    let g = geodesic_deg(&a.rotation, &b.rotation);
    assert!(g < rot_deg, "rotations differ by {g} deg");
    assert!(
        (a.center - b.center).length() < mm,
        "{} vs {}",
        a.center,
        b.center
    );
}

#[test]
fn fixture_folder_opens_as_a_single_sequence() {
    let Some(dir) = fixture_dir() else { return };
    let ds = BiwiDataset::open(&dir).unwrap();
    assert_eq!(ds.layout, BiwiLayout::SingleFolder);
    assert_eq!(ds.sequences.len(), 1);
    // The fixture folder is named 11: sequence 11 (M05).
    assert_eq!(ds.sequences[0].id, Some(11));
    assert!(ds.sequences[0].calibration_from_file);
    let frames: Vec<u32> = ds.frames().map(|f| f.frame).collect();
    assert_eq!(frames, vec![100, 200, 300]);
    let labels = ds.labels();
    let want_px = [(366.670, 187.301), (376.293, 191.312), (381.451, 195.660)];
    let want_angles = [
        (-26.455, 19.148, 6.157),
        (-18.969, 7.379, -2.820),
        (-12.501, 3.284, -3.700),
    ];
    for ((f, l), (px, a)) in ds
        .frames()
        .zip(&labels)
        .zip(want_px.iter().zip(want_angles))
    {
        // pose.txt is read where it exists (the matrix is the authority).
        assert_eq!(f.pose_source, PoseSource::Txt);
        assert_eq!(l.convention, Convention::REPORTED);
        // datasets.md's vectors are Biwi's centre (`pose`); the label is at our origin.
        let c = Intrinsics::KINECT_V1.project(f.pose.center).unwrap();
        assert!((c.x - px.0).abs() < 1e-3 && (c.y - px.1).abs() < 1e-3);
        let ours = f.pose.from_biwi_frame().center;
        assert!((DVec3::from_array(l.center_mm) - ours).length() < 1e-9);
        assert!(
            l.center_px[1] < px.1 - 20.0,
            "our origin is higher on the face than Biwi's centre"
        );
        // The vectors are the demo package's angles of the same matrices; the frame's own
        // angles are Biwi's official ones of its matrix, the label's those of our head frame.
        let demo = Convention::Fanelli.from_matrix(&f.pose.rotation);
        assert!(
            (demo.pitch - a.0).abs() < 1e-3
                && (demo.yaw - a.1).abs() < 1e-3
                && (demo.roll - a.2).abs() < 1e-3,
            "{demo:?}"
        );
        let official = Convention::Fanelli.convert(EulerDeg::new(a.0, a.1, a.2), Convention::Biwi);
        let e = f.euler();
        assert!((e.pitch - official.pitch).abs() < 1e-3 && (e.roll - official.roll).abs() < 1e-3);
        let ours = Convention::REPORTED.from_matrix(&f.pose.from_biwi_frame().rotation);
        assert!((l.pitch - ours.pitch).abs() < 1e-9 && (l.roll - ours.roll).abs() < 1e-9);
        assert!(
            l.anchor
                .is_some_and(|an| an.point_mm == f.pose.center.to_array())
        );
        assert_eq!(l.intrinsics, Intrinsics::KINECT_V1);
        assert!(l.file.ends_with("_depth.bin"));
        // The label's matrix is the authoritative field and agrees with the angles (to the
        // six significant digits of pose.txt, whose rows are orthonormal to about 1e-6).
        assert!(
            geodesic_deg(
                &l.pose().rotation,
                &Convention::REPORTED.to_matrix(l.euler())
            ) < 1e-3
        );
        let s = ds.load(f).unwrap();
        assert_eq!(s.depth.width, 640);
    }
    let (samples, skipped) = ds.load_all(ds.frames(), false).unwrap();
    assert_eq!((samples.len(), skipped.len()), (3, 0));
    assert_eq!(samples[0].depth.valid_count(), 72690);
}

#[test]
fn biwi_export_load_round_trip_in_every_accepted_layout() {
    let k = Intrinsics::KINECT_V1;
    let tmp = tempfile::tempdir().unwrap();
    let hpdb = tmp.path().join("hpdb");
    let frames: Vec<(u32, DepthImage, HeadPose)> = [3u32, 4, 10]
        .iter()
        .map(|&n| {
            let (d, p) = frame(&k, n);
            (n, d, p)
        })
        .collect();
    for seq in [3u32, 11, 15] {
        export_biwi_sequence(&hpdb, seq, k, frames.iter().map(|(n, d, p)| (*n, d, p))).unwrap();
    }
    // depth.cal as in the original files.
    let cal = std::fs::read_to_string(hpdb.join("03/depth.cal")).unwrap();
    assert_eq!(
        cal,
        "575.816 0 320 \n0 575.816 240 \n0 0 1 \n\n0 0 0 0 \n\n1 0 0 \n0 1 0 \n0 0 1 \n\n0 0 0 \n\n640 480\n"
    );
    if let Some(dir) = fixture_dir() {
        assert_eq!(
            cal.as_bytes(),
            &std::fs::read(dir.join("depth.cal")).unwrap()[..]
        );
    }
    let check = |ds: &BiwiDataset| {
        assert_eq!(ds.layout, BiwiLayout::Sequences);
        assert_eq!(ds.sequence_ids(), vec![3, 11, 15]);
        assert_eq!(ds.len(), 9);
        for s in &ds.sequences {
            let got: Vec<u32> = s.frames.iter().map(|f| f.frame).collect();
            assert_eq!(got, vec![3, 4, 10], "gaps are fine");
            for (f, (_, d, p)) in s.frames.iter().zip(&frames) {
                assert_eq!(f.pose_source, PoseSource::Txt);
                // The files hold Biwi's centre; the pose read back, moved to our origin, is p.
                assert_pose_close(&f.pose, &p.to_biwi_frame(), 1e-3, 1e-3);
                assert_pose_close(&f.pose.from_biwi_frame(), p, 1e-3, 1e-3);
                assert_eq!(&f.load_depth().unwrap(), d);
                let l = f.label(&ds.root);
                assert_eq!(
                    l.file,
                    format!("{:02}/frame_{:05}_depth.bin", s.id.unwrap(), f.frame)
                );
                let e = p.euler();
                let got = l.euler_project();
                assert!((got.pitch - e.pitch).abs() < 1e-3 && (got.yaw - e.yaw).abs() < 1e-3);
            }
        }
        // Labels alone are enough to split and load.
        for l in ds.labels() {
            let s = biwi::sequence_of(&l).unwrap();
            assert!([3, 11, 15].contains(&s));
            assert_eq!(ds.load_depth(&l).unwrap().width, 640);
        }
        let split = ds.protocol_split();
        assert_eq!(split.test, vec![11]);
        assert_eq!(split.train, vec![3, 15]);
        assert_eq!(ds.frames_of(&split.test).count(), 3);
        // 3 and 15 are the same subject (F03): no validation split can separate them.
        assert!(biwi::validation_split(&split.train, 0.5).test.is_empty());
        // Identity follows the subject.
        let l3 = ds.sequence(3).unwrap().frames[0].label(&ds.root);
        let l15 = ds.sequence(15).unwrap().frames[0].label(&ds.root);
        assert_eq!(l3.identity, l15.identity);
        assert_ne!(l3.id, l15.id);
    };
    check(&BiwiDataset::open(tmp.path()).unwrap());
    check(&BiwiDataset::open(&hpdb).unwrap());
    let faces = tmp.path().join("faces_0");
    std::fs::rename(&hpdb, &faces).unwrap();
    check(&BiwiDataset::open(tmp.path()).unwrap());
    // Only some sequences.
    let opts = BiwiOptions {
        sequences: Some(vec![11]),
        ..Default::default()
    };
    assert_eq!(
        BiwiDataset::open_with(tmp.path(), &opts)
            .unwrap()
            .sequence_ids(),
        vec![11]
    );
    // A single sequence folder named NN.
    let one = BiwiDataset::open(faces.join("11")).unwrap();
    assert_eq!(one.layout, BiwiLayout::SingleFolder);
    assert_eq!(one.sequences[0].id, Some(11));
}

#[test]
fn corrupt_biwi_frames_are_errors_naming_the_file_or_skipped_and_counted() {
    let k = Intrinsics::KINECT_V1;
    let tmp = tempfile::tempdir().unwrap();
    let mut w = BiwiWriter::create(tmp.path(), 1, k).unwrap();
    for n in 1..=4 {
        let (d, p) = frame(&k, n);
        w.write_frame(n, &d, &p).unwrap();
    }
    let dir = w.dir().to_path_buf();
    // Frame 2: a scaled matrix; frame 3: truncated depth; frame 4: no ground truth.
    std::fs::write(
        dir.join("frame_00002_pose.txt"),
        "2 0 0\n0 2 0\n0 0 2\n\n1 2 900\n",
    )
    .unwrap();
    let bin = dir.join("frame_00003_depth.bin");
    let b = std::fs::read(&bin).unwrap();
    std::fs::write(&bin, &b[..b.len() - 3]).unwrap();
    std::fs::remove_file(dir.join("frame_00004_pose.txt")).unwrap();

    let e = BiwiDataset::open(tmp.path()).unwrap_err();
    assert!(e.to_string().contains("frame_00002_pose.txt"), "{e}");
    assert!(e.to_string().contains("not a rotation"), "{e}");

    let opts = BiwiOptions {
        skip_corrupt: true,
        ..Default::default()
    };
    let ds = BiwiDataset::open_with(tmp.path(), &opts).unwrap();
    assert_eq!(ds.len(), 2, "frames 1 and 3 remain");
    assert_eq!(ds.skipped.len(), 2);
    assert!(
        ds.skipped
            .iter()
            .any(|s| s.reason.contains("no ground truth"))
    );
    // The truncated depth shows up on loading: an error, or skipped and counted.
    let e = ds.load_all(ds.frames(), false).unwrap_err();
    assert!(
        matches!(
            e,
            Error::DepthBin {
                kind: DepthBinError::Truncated { .. },
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("frame_00003_depth.bin"));
    let (ok, skipped) = ds.load_all(ds.frames(), true).unwrap();
    assert_eq!((ok.len(), skipped.len()), (1, 1));
    // validate_depth finds it while opening.
    let opts = BiwiOptions {
        skip_corrupt: true,
        validate_depth: true,
        ..Default::default()
    };
    let ds = BiwiDataset::open_with(tmp.path(), &opts).unwrap();
    assert_eq!((ds.len(), ds.skipped.len()), (1, 3));
    // Missing depth.cal.
    std::fs::remove_file(dir.join("depth.cal")).unwrap();
    let e = BiwiDataset::open_with(tmp.path(), &opts).unwrap_err();
    assert!(e.to_string().contains("depth.cal"), "{e}");
    let opts = BiwiOptions {
        skip_corrupt: true,
        default_intrinsics: Some(k),
        ..Default::default()
    };
    let ds = BiwiDataset::open_with(tmp.path(), &opts).unwrap();
    assert!(!ds.sequences[0].calibration_from_file);
    // Not a dataset at all.
    let empty = tempfile::tempdir().unwrap();
    assert!(matches!(
        BiwiDataset::open(empty.path()),
        Err(Error::Layout { .. })
    ));
    assert!(BiwiDataset::open(empty.path().join("nope")).is_err());
}

#[test]
fn bad_input_files() {
    let tmp = tempfile::tempdir().unwrap();
    let put = |name: &str, bytes: &[u8]| -> PathBuf {
        let p = tmp.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let k = Intrinsics::KINECT_V1;
    let (d, _) = frame(&k, 1);
    let good = biwi::write_depth_bin(&d);
    // Truncated depth.bin.
    for cut in [1usize, 2, 7, 8, good.len() - 9] {
        let p = put("frame_00001_depth.bin", &good[..good.len() - cut]);
        let e = read_depth_bin(&p).unwrap_err();
        assert!(
            matches!(
                e,
                Error::DepthBin {
                    kind: DepthBinError::Truncated { .. },
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("frame_00001_depth.bin"), "{e}");
    }
    // A run overflowing the image.
    let mut over = good.clone();
    over[8..12].copy_from_slice(&(640 * 480i32).to_le_bytes());
    let p = put("over_depth.bin", &over);
    let e = read_depth_bin(&p).unwrap_err();
    assert!(
        matches!(
            e,
            Error::DepthBin {
                kind: DepthBinError::RunOverflow { run: 0, .. },
                ..
            }
        ),
        "{e}"
    );
    // Absurd size.
    let p = put("huge_depth.bin", &[0xff, 0xff, 0xff, 0x7f, 1, 0, 0, 0]);
    assert!(matches!(
        read_depth_bin(&p),
        Err(Error::DepthBin {
            kind: DepthBinError::BadSize { .. },
            ..
        })
    ));
    // A .cal without 27 numbers.
    let cal = biwi::write_cal(&biwi::Calibration::depth(k));
    let p = put("depth.cal", cal.replace("\n\n640 480\n", "\n").as_bytes());
    let e = read_cal(&p).unwrap_err();
    assert!(
        e.to_string().contains("25 numbers") && e.to_string().contains("depth.cal"),
        "{e}"
    );
    let p = put("rgb.cal", b"\xff\xfe");
    assert!(matches!(read_cal(&p), Err(Error::Cal { .. })));
    // A non-orthonormal pose.
    let p = put(
        "frame_00001_pose.txt",
        b"0.98 0.11 0.16\n-0.11 0.99 -0.007\n-0.16 -0.011 0.5\n\n43 -30 906\n",
    );
    let e = read_pose_txt(&p).unwrap_err();
    assert!(
        e.to_string().contains("not a rotation") && e.to_string().contains("frame_00001_pose.txt"),
        "{e}"
    );
    // Missing file.
    assert!(matches!(
        read_pose_txt(tmp.path().join("absent.txt")),
        Err(Error::Io { .. })
    ));
}

fn ict_frames(k: &Intrinsics, n: u32) -> Vec<(DepthImage, HeadPose)> {
    (0..n).map(|i| frame(k, i)).collect()
}

#[test]
fn ict_export_load_round_trip() {
    let k = Intrinsics::ICT3DHP;
    let tmp = tempfile::tempdir().unwrap();
    let frames = ict_frames(&k, 3);
    for seq in [2u32, 4] {
        export_ict_sequence(tmp.path(), seq, frames.iter().map(|(d, p)| (d, p))).unwrap();
    }
    let ds = IctDataset::open(tmp.path()).unwrap();
    assert_eq!(ds.sequences.len(), 2);
    assert_eq!(ds.len(), 6);
    assert!(
        ds.notes.iter().any(|n| n.contains("sequences missing")),
        "{:?}",
        ds.notes
    );
    let report = ds.report();
    assert!(
        report.contains("depth#####.png x3")
            && report.contains("16-bit")
            && report.contains("read as mm"),
        "{report}"
    );
    for s in &ds.sequences {
        let mut rots = Vec::new();
        for (f, (d, p)) in s.frames.iter().zip(&frames) {
            assert_pose_close(&f.pose, p, 1e-9, 1e-9);
            assert_eq!(&f.load_depth().unwrap(), d);
            let l = f.label(&ds.root);
            assert_eq!(l.intrinsics, k);
            assert!(
                l.file
                    .starts_with(&format!("{:02}/depthAligned/depth", s.id.unwrap()))
            );
            rots.push(f.pose.rotation);
        }
        let rel = ict3dhp::relative_to_first(&rots);
        let g = geodesic_deg(&frames[0].1.rotation, &frames[2].1.rotation);
        assert!((geodesic_deg(&glam::DMat3::IDENTITY, &rel[2]) - g).abs() < 1e-9);
    }
    let (samples, skipped) = ds.load_all(ds.frames(), false).unwrap();
    assert_eq!((samples.len(), skipped.len()), (6, 0));
    for (l, s) in ds.labels().iter().zip(&samples) {
        assert_eq!(&ds.load_depth(l).unwrap(), &s.depth);
        assert!([Some(2), Some(4)].contains(&ict3dhp::sequence_of(l)));
    }
    // A single sequence folder opens too.
    let one = IctDataset::open(tmp.path().join("04")).unwrap();
    assert_eq!(one.len(), 3);
    assert_eq!(one.sequences[0].id, Some(4));
}

#[test]
fn ict_naming_variants_mismatches_and_bad_pngs() {
    let k = Intrinsics::ICT3DHP;
    let tmp = tempfile::tempdir().unwrap();
    let frames = ict_frames(&k, 3);
    let dir = export_ict_sequence(tmp.path(), 6, frames.iter().map(|(d, p)| (d, p))).unwrap();
    let depth = dir.join("depthAligned");
    // Other names, numbers not zero padded: sorted by number, not by name.
    std::fs::rename(
        depth.join("depth00000.png"),
        depth.join("frame_9_aligned.png"),
    )
    .unwrap();
    std::fs::rename(
        depth.join("depth00001.png"),
        depth.join("frame_10_aligned.png"),
    )
    .unwrap();
    std::fs::rename(
        depth.join("depth00002.png"),
        depth.join("frame_11_aligned.png"),
    )
    .unwrap();
    std::fs::write(depth.join("notes.txt"), "not a png").unwrap();
    let ds = IctDataset::open(tmp.path()).unwrap();
    let numbers: Vec<u64> = ds.frames().map(|f| f.number).collect();
    assert_eq!(numbers, vec![9, 10, 11]);
    for (f, (d, _)) in ds.frames().zip(&frames) {
        assert_eq!(&f.load_depth().unwrap(), d);
    }
    assert!(
        ds.report().contains("frame_##_aligned.png x2"),
        "{}",
        ds.report()
    );
    // One record short: an error naming both counts, or paired with a note.
    let csv = dir.join("polhemusNorm.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let short: Vec<&str> = text.lines().take(2).collect();
    std::fs::write(&csv, short.join("\n")).unwrap();
    let e = IctDataset::open(tmp.path()).unwrap_err();
    assert!(
        e.to_string().contains("3 depth PNGs") && e.to_string().contains("2 records"),
        "{e}"
    );
    let opts = IctOptions {
        allow_count_mismatch: true,
        ..Default::default()
    };
    let ds = IctDataset::open_with(tmp.path(), &opts).unwrap();
    assert_eq!(ds.len(), 2);
    assert!(ds.notes.iter().any(|n| n.contains("paired the first 2")));
    // An 8-bit PNG is refused with the reason.
    let mut v = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut v, 640, 480);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header()
            .unwrap()
            .write_image_data(&vec![0u8; 640 * 480])
            .unwrap();
    }
    std::fs::write(depth.join("frame_9_aligned.png"), &v).unwrap();
    let e = ds.frames().next().unwrap().load_depth().unwrap_err();
    assert!(
        e.to_string().contains("16-bit") && e.to_string().contains("frame_9_aligned.png"),
        "{e}"
    );
    // A bad csv line names the line; skip_corrupt leaves the sequence out.
    std::fs::write(&csv, "1,2,3,4,5,6\n1,2,x,4,5,6\n1,2,3,4,5,6\n").unwrap();
    let e = IctDataset::open(tmp.path()).unwrap_err();
    assert!(
        e.to_string().contains("line 2") && e.to_string().contains("polhemusNorm.csv"),
        "{e}"
    );
    let opts = IctOptions {
        skip_corrupt: true,
        ..Default::default()
    };
    let ds = IctDataset::open_with(tmp.path(), &opts).unwrap();
    assert_eq!((ds.len(), ds.skipped.len()), (0, 1));
    assert!(IctDataset::open(Path::new("/nonexistent/ict")).is_err());
}

#[test]
fn single_frames_open_from_their_depth_file() {
    if let Some(dir) = fixture_dir() {
        let f = biwi::open_frame(dir.join("frame_00200_depth.bin"), None).unwrap();
        assert_eq!(
            (f.sequence, f.frame, f.pose_source),
            (Some(11), 200, PoseSource::Txt)
        );
        assert_eq!(f.intrinsics, Intrinsics::KINECT_V1);
        assert!((f.pose.center - DVec3::new(88.895, -76.886, 909.293)).length() < 1e-3);
        assert_eq!(f.load_depth().unwrap().valid_count(), 72129);
        assert_eq!(f.load_mask().unwrap(), None);
    }
    let k = Intrinsics::KINECT_V1;
    let tmp = tempfile::tempdir().unwrap();
    let (d, p) = frame(&k, 2);
    let seq = export_biwi_sequence(tmp.path(), 12, k, [(7u32, &d, &p)]).unwrap();
    let f = biwi::open_frame(seq.join("frame_00007_depth.bin"), None).unwrap();
    assert_eq!(
        (f.sequence, f.frame, f.pose_source),
        (Some(12), 7, PoseSource::Txt)
    );
    assert_pose_close(&f.pose.from_biwi_frame(), &p, 1e-9, 1e-9);
    // Errors name the file.
    let e = biwi::open_frame(seq.join("frame_00008_depth.bin"), None).unwrap_err();
    assert!(e.to_string().contains("frame_00008_depth.bin"), "{e}");
    let e = biwi::open_frame(seq.join("depth.cal"), None).unwrap_err();
    assert!(e.to_string().contains("frame_XXXXX_depth.bin"), "{e}");
    std::fs::remove_file(seq.join("depth.cal")).unwrap();
    assert!(biwi::open_frame(seq.join("frame_00007_depth.bin"), None).is_err());
    assert!(biwi::open_frame(seq.join("frame_00007_depth.bin"), Some(k)).is_ok());
}

#[test]
fn head_masks_are_found_beside_the_frames_or_in_head_pose_masks() {
    let k = Intrinsics::KINECT_V1;
    let tmp = tempfile::tempdir().unwrap();
    let hpdb = tmp.path().join("hpdb");
    let (d, p) = frame(&k, 1);
    export_biwi_sequence(&hpdb, 5, k, [(1u32, &d, &p), (2, &d, &p)]).unwrap();
    // An 8-bit mask of the non-zero depth, in head_pose_masks/05/ next to hpdb/.
    let masks = tmp.path().join("head_pose_masks/05");
    std::fs::create_dir_all(&masks).unwrap();
    let bytes: Vec<u8> = d
        .data
        .iter()
        .map(|&v| if v > 0 { 255 } else { 0 })
        .collect();
    let mut v = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut v, k.width, k.height);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header()
            .unwrap()
            .write_image_data(&bytes)
            .unwrap();
    }
    std::fs::write(masks.join("frame_00001_depth_mask.png"), &v).unwrap();
    let ds = BiwiDataset::open(tmp.path()).unwrap();
    let frames: Vec<_> = ds.frames().collect();
    let mask = frames[0].load_mask().unwrap().unwrap();
    assert_eq!(mask.iter().filter(|&&m| m).count(), d.valid_count());
    assert_eq!(frames[1].load_mask().unwrap(), None);
    // A mask of the wrong size is an error naming it.
    std::fs::write(masks.join("frame_00001_depth_mask.png"), &v[..v.len() / 2]).unwrap();
    let e = frames[0].load_mask().unwrap_err();
    assert!(e.to_string().contains("frame_00001_depth_mask.png"), "{e}");
}
