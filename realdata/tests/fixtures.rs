//! Test vectors on the real Biwi frames in `shared/fixtures/biwi/hpdb` (datasets.md §4.2: the
//! depth of `11/` is the frames of §4.2; their `angles` below are the demo package's, the same
//! matrices as the official labels), and the one real `pose.txt` vector (seq 12, frame 00003,
//! datasets.md §1.5 / §1.7).

mod common;
use common::fixture_dir;

use glam::DVec3;
use headpose_core::pose::{from_rows, rows};
use headpose_core::{Convention, EulerDeg, Intrinsics};
use headpose_realdata::biwi::{
    parse_depth_bin, read_cal, read_depth_bin, read_pose_bin, read_pose_txt, write_cal,
    write_depth_bin, write_pose_bin, write_pose_txt,
};

struct Vector {
    frame: &'static str,
    runs: usize,
    nonzero: usize,
    sum: u64,
    min: u16,
    max: u16,
    bbox: (u32, u32, u32, u32),
    first: (u32, u32, u16),
    centre: [f64; 3],
    centre_px: [f64; 2],
    angles: [f64; 3],
    spots: [(u32, u32, u16); 7],
    row0: [f64; 3],
    conv_c: [f64; 3],
}

const VECTORS: [Vector; 3] = [
    Vector {
        frame: "00100",
        runs: 513,
        nonzero: 72690,
        sum: 65772717,
        min: 831,
        max: 1030,
        bbox: (190, 561, 99, 479),
        first: (359, 99, 940),
        centre: [74.076, -83.645, 913.942],
        centre_px: [366.670, 187.301],
        angles: [-26.455, 19.148, 6.157],
        spots: [
            (367, 187, 867),
            (357, 187, 871),
            (377, 187, 871),
            (367, 177, 871),
            (367, 197, 860),
            (367, 207, 854),
            (367, 217, 848),
        ],
        row0: [0.939, -0.101, 0.328],
        conv_c: [25.941, 19.862, -3.002],
    },
    Vector {
        frame: "00200",
        runs: 465,
        nonzero: 72129,
        sum: 65161725,
        min: 831,
        max: 1030,
        bbox: (190, 562, 97, 479),
        first: (367, 97, 927),
        centre: [88.895, -76.886, 909.293],
        centre_px: [376.293, 191.312],
        angles: [-18.969, 7.379, -2.820],
        spots: [
            (376, 191, 862),
            (366, 191, 873),
            (386, 191, 865),
            (376, 181, 858),
            (376, 201, 856),
            (376, 211, 854),
            (376, 221, 848),
        ],
        row0: [0.991, 0.049, 0.128],
        conv_c: [19.420, 6.046, -5.090],
    },
    Vector {
        frame: "00300",
        runs: 511,
        nonzero: 72582,
        sum: 65428185,
        min: 831,
        max: 1026,
        bbox: (191, 562, 98, 479),
        first: (367, 98, 889),
        centre: [96.167, -69.388, 901.110],
        centre_px: [381.451, 195.660],
        angles: [-12.501, 3.284, -3.700],
        spots: [
            (381, 196, 856),
            (371, 196, 867),
            (391, 196, 856),
            (381, 186, 845),
            (381, 206, 854),
            (381, 216, 852),
            (381, 226, 850),
        ],
        row0: [0.996, 0.064, 0.057],
        conv_c: [12.698, 2.398, -4.327],
    },
];

fn count_runs(bytes: &[u8]) -> usize {
    let (w, h) = (
        i32::from_le_bytes(bytes[0..4].try_into().unwrap()) as usize,
        i32::from_le_bytes(bytes[4..8].try_into().unwrap()) as usize,
    );
    let (mut off, mut px, mut runs) = (8, 0, 0);
    while px < w * h {
        let e = i32::from_le_bytes(bytes[off..off + 4].try_into().unwrap()) as usize;
        let n = i32::from_le_bytes(bytes[off + 4..off + 8].try_into().unwrap()) as usize;
        off += 8 + 2 * n;
        px += e + n;
        runs += 1;
    }
    runs
}

#[test]
fn depth_cal_of_the_fixture() {
    let Some(dir) = fixture_dir() else { return };
    let cal = read_cal(dir.join("depth.cal")).unwrap();
    assert_eq!(cal.intrinsics, Intrinsics::KINECT_V1);
    assert_eq!(cal.distortion, [0.0; 4]);
    assert_eq!(cal.rotation, glam::DMat3::IDENTITY);
    assert_eq!(cal.translation, DVec3::ZERO);
    // The writer reproduces the file byte for byte.
    let original = std::fs::read(dir.join("depth.cal")).unwrap();
    assert_eq!(write_cal(&cal).as_bytes(), &original[..]);
}

#[test]
fn depth_bin_vectors_of_the_fixture() {
    let Some(dir) = fixture_dir() else { return };
    for v in &VECTORS {
        let path = dir.join(format!("frame_{}_depth.bin", v.frame));
        let bytes = std::fs::read(&path).unwrap();
        let img = read_depth_bin(&path).unwrap();
        assert_eq!((img.width, img.height), (640, 480), "{}", v.frame);
        assert_eq!(img.data.len(), 640 * 480);
        assert_eq!(count_runs(&bytes), v.runs, "{}", v.frame);
        assert_eq!(img.valid_count(), v.nonzero, "{}", v.frame);
        let sum: u64 = img.data.iter().map(|&d| d as u64).sum();
        assert_eq!(sum, v.sum, "{}", v.frame);
        let nz = || img.data.iter().copied().filter(|&d| d > 0);
        assert_eq!(nz().min(), Some(v.min));
        assert_eq!(nz().max(), Some(v.max));
        let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0, u32::MAX, 0);
        for y in 0..480 {
            for x in 0..640 {
                if img.get(x, y) > 0 {
                    (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
                }
            }
        }
        assert_eq!((x0, x1, y0, y1), v.bbox, "{}", v.frame);
        let first = img.data.iter().position(|&d| d > 0).unwrap() as u32;
        assert_eq!(
            (first % 640, first / 640, img.data[first as usize]),
            v.first,
            "{}",
            v.frame
        );
        for (x, y, d) in v.spots {
            assert_eq!(img.get(x, y), d, "{} at ({x}, {y})", v.frame);
        }
        // The encoder is byte-compatible with the original files.
        let again = write_depth_bin(&img);
        assert_eq!(again.len(), bytes.len(), "{}", v.frame);
        assert!(again == bytes, "{}: re-encoded bytes differ", v.frame);
        assert_eq!(parse_depth_bin(&again, &path).unwrap(), img);
    }
}

#[test]
fn pose_bin_vectors_of_the_fixture() {
    let Some(dir) = fixture_dir() else { return };
    let k = read_cal(dir.join("depth.cal")).unwrap().intrinsics;
    for v in &VECTORS {
        let path = dir.join(format!("frame_{}_pose.bin", v.frame));
        let (c, e) = read_pose_bin(&path).unwrap();
        for (got, want) in c.to_array().iter().zip(v.centre) {
            assert!((got - want).abs() < 6e-4, "{} centre {c}", v.frame);
        }
        let uv = k.project(c).unwrap();
        assert!(
            (uv.x - v.centre_px[0]).abs() < 6e-4 && (uv.y - v.centre_px[1]).abs() < 6e-4,
            "{} centre projects to {uv}",
            v.frame
        );
        // Official angles: R = Rz(roll) Ry(yaw) Rx(pitch), the matrix of the demo's angles under
        // its own R = Rx Ry Rz, which is the convention-C reading with pitch's sign flipped.
        let m = Convention::Biwi.to_matrix(e);
        for (g, w) in rows(&m)[0].iter().zip(v.row0) {
            assert!((g - w).abs() < 6e-4, "{} row 0 {:?}", v.frame, rows(&m)[0]);
        }
        let demo = Convention::Fanelli.from_matrix(&m);
        for (g, w) in demo.as_array().iter().zip(v.angles) {
            assert!((g - w).abs() < 1e-3, "{} demo angles {demo:?}", v.frame);
        }
        for (g, w) in e
            .as_array()
            .iter()
            .zip([-v.conv_c[0], v.conv_c[1], v.conv_c[2]])
        {
            assert!((g - w).abs() < 2e-3, "{} official {e:?}", v.frame);
        }
        // The pose.bin the writer makes is the original, bit for bit.
        let original = std::fs::read(&path).unwrap();
        assert_eq!(write_pose_bin(c, e), original, "{}", v.frame);
    }
}

#[test]
fn pose_txt_vector_of_sequence_12_frame_3() {
    // datasets.md 1.5 (text as in the HF card: trailing spaces, blank line) and 1.7 (angles).
    let text = "0.980639 0.109899 0.162077 \n-0.11023 0.993882 -0.00697376 \n\
                -0.161851 -0.011027 0.986754 \n\n43.4019 -30.7038 906.864 \n";
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frame_00003_pose.txt");
    std::fs::write(&path, text).unwrap();
    let pose = read_pose_txt(&path).unwrap();
    let want = from_rows(&[
        [0.980639, 0.109899, 0.162077],
        [-0.11023, 0.993882, -0.00697376],
        [-0.161851, -0.011027, 0.986754],
    ]);
    assert_eq!(pose.rotation, want);
    assert_eq!(pose.center, DVec3::new(43.4019, -30.7038, 906.864));
    let uv = Intrinsics::KINECT_V1.project(pose.center).unwrap();
    assert!((uv.x - 347.558).abs() < 1e-3 && (uv.y - 220.505).abs() < 1e-3);
    let close = |e: EulerDeg, w: [f64; 3]| {
        e.as_array()
            .iter()
            .zip(w)
            .all(|(a, b)| (a - b).abs() < 2e-3)
    };
    // The official convention (datasets.md 1.7: equal to the official pose.bin).
    assert!(
        close(
            Convention::Biwi.from_matrix(&pose.rotation),
            [-0.640, 9.314, -6.413]
        ),
        "{:?}",
        Convention::Biwi.from_matrix(&pose.rotation)
    );
    assert!(close(
        Convention::Fanelli.from_matrix(&pose.rotation),
        [0.405, 9.327, -6.394]
    ));
    assert!(close(
        Convention::DeepHeadPose.from_matrix(&pose.rotation),
        [-0.405, 9.327, -6.394]
    ));
    assert!(close(
        Convention::DeepHeadPoseOld.from_matrix(&pose.rotation),
        [0.640, 9.314, -6.413]
    ));
    // The writer reproduces that text.
    assert_eq!(write_pose_txt(&pose), text);
}

#[test]
fn official_pose_bin_and_pose_txt_read_to_the_same_matrix_on_every_shared_frame() {
    let Some(hpdb) = common::hpdb_dir() else {
        return;
    };
    let mut checked = 0;
    for seq in ["01", "11"] {
        let dir = hpdb.join(seq);
        let mut names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .filter(|n| n.ends_with("_pose.bin"))
            .collect();
        names.sort();
        for n in names {
            let (c, e) = read_pose_bin(dir.join(&n)).unwrap();
            let bin = headpose_realdata::biwi::pose_from_bin(c, e);
            let txt = read_pose_txt(dir.join(n.replace("_pose.bin", "_pose.txt"))).unwrap();
            let g = headpose_core::pose::geodesic_deg(&bin.rotation, &txt.rotation);
            assert!(
                g < 1e-3,
                "{seq}/{n}: pose.bin and pose.txt {g} degrees apart"
            );
            assert!(
                (bin.center - txt.center).length() < 1e-3,
                "{seq}/{n}: centres"
            );
            // The demo convention's reading of the same numbers is another matrix.
            let demo = Convention::Fanelli.to_matrix(e);
            let off = headpose_core::pose::geodesic_deg(&demo, &txt.rotation);
            if e.pitch.abs() > 5.0 && e.yaw.abs() > 5.0 {
                assert!(off > 1.0, "{seq}/{n}: demo reading only {off} degrees off");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 6, "01/00004-00006 and 11/00100-00300");
}
