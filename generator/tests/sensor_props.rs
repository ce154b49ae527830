//! Property tests of the sensor models on synthetic scenes (planes, a step, the procedural head):
//! Kinect v1 quantisation and projector shadows against kinect.md's formulas, Kinect v2's
//! time-of-flight behaviour, determinism per seed, and a hole-free `clean` sensor.

use glam::{DVec3, Vec3};
use headgen::frame::pose_vertices;
use headgen::head::HeadSource;
use headgen::mesh::Material;
use headgen::raster::{Culling, NO_TRIANGLE, RenderTarget, rasterize};
use headgen::sample::Range;
use headgen::sensor::{KinectV1, KinectV2, SceneView, Sensor, clean, sense};
use headpose_core::kinect::on_openni_table;
use headpose_core::{DepthImage, EulerDeg, HeadPose, Intrinsics};
use proptest::prelude::*;

/// A scene of camera-frame triangles.
#[derive(Default)]
struct Scene {
    verts: Vec<Vec3>,
    tris: Vec<[u32; 3]>,
    mats: Vec<Material>,
}

impl Scene {
    /// An axis-aligned rectangle `x0..x1` x `y0..y1` (mm) at depth `z`, facing the camera,
    /// tilted about the vertical axis by `tilt` (dz/dx).
    fn rect(&mut self, x: (f32, f32), y: (f32, f32), z: f32, tilt: f32, m: Material) {
        let b = self.verts.len() as u32;
        for (px, py) in [(x.0, y.0), (x.1, y.0), (x.1, y.1), (x.0, y.1)] {
            self.verts.push(Vec3::new(px, py, z + tilt * px));
        }
        // Counter-clockwise seen from the camera (outward normal towards -z, y down).
        for t in [[b, b + 2, b + 1], [b, b + 3, b + 2]] {
            let [p, q, r] = t.map(|i| self.verts[i as usize]);
            let t = if (q - p).cross(r - p).z < 0.0 {
                t
            } else {
                [t[0], t[2], t[1]]
            };
            self.tris.push(t);
            self.mats.push(m);
        }
    }

    fn render(&self, k: &Intrinsics) -> RenderTarget {
        let mut t = RenderTarget::new(k.width, k.height);
        rasterize(&self.verts, &self.tris, k, Culling::BackFaces, &mut t);
        t
    }

    fn sense(&self, k: &Intrinsics, sensor: &Sensor, seed: u64) -> DepthImage {
        let target = self.render(k);
        let view = SceneView {
            target: &target,
            verts_cam: &self.verts,
            triangles: &self.tris,
            materials: &self.mats,
            k,
        };
        sense(sensor, &view, seed).0
    }
}

fn half_camera() -> Intrinsics {
    Intrinsics::KINECT_V1.scaled(0.5)
}

/// A near rectangle (x in -150..150 mm, y in -100..100 mm) at `zn` in front of a plane at `zf`.
fn step_scene(zn: f32, zf: f32) -> Scene {
    let mut s = Scene::default();
    s.rect(
        (-4000.0, 4000.0),
        (-4000.0, 4000.0),
        zf,
        0.0,
        Material::Other,
    );
    s.rect((-150.0, 150.0), (-100.0, 100.0), zn, 0.0, Material::Skin);
    s
}

/// Kinect v1 with every random effect off: exact shadows and quantisation only.
fn v1_exact(erosion: bool) -> KinectV1 {
    let z = Range::new(0.0, 0.0);
    let mut p = KinectV1 {
        jitter_px: z,
        noise_k: z,
        angle_start_deg: Range::new(89.0, 89.0),
        angle_end_deg: Range::new(90.0, 90.0),
        ..KinectV1::default()
    };
    p.blobs.dropout_hair = z;
    p.blobs.dropout_eye = z;
    p.blobs.dropout_glasses = z;
    p.blobs.dropout_skin = z;
    if !erosion {
        p.window_invalid_share = Range::new(1.0, 1.0);
        p.window_spread_k = Range::new(1e9, 1e9);
    }
    p
}

/// In the middle row: (first column of the near rectangle, width of the invalid run left of it,
/// last column of the near rectangle, width of the invalid run right of it).
fn edges(img: &DepthImage, zn: f32) -> (u32, u32, u32, u32) {
    let y = img.height / 2;
    let near = |x: u32| {
        let d = img.get(x, y);
        d > 0 && (d as f32 - zn).abs() < 60.0
    };
    let xs: Vec<u32> = (0..img.width).filter(|&x| near(x)).collect();
    let (l, r) = (xs[0], *xs.last().unwrap());
    let gap_left = (0..l).rev().take_while(|&x| img.get(x, y) == 0).count() as u32;
    let gap_right = (r + 1..img.width)
        .take_while(|&x| img.get(x, y) == 0)
        .count() as u32;
    (l, gap_left, r, gap_right)
}

fn head() -> &'static HeadSource {
    static SOURCE: std::sync::OnceLock<HeadSource> = std::sync::OnceLock::new();
    SOURCE.get_or_init(|| HeadSource::load("procedural", 0..1, 1.0).unwrap())
}

/// The procedural head at a pose, as a scene.
fn head_scene(pitch: f64, yaw: f64, roll: f64, z: f64) -> Scene {
    let src = head();
    let mut local = Vec::new();
    src.vertices(0, &[], &mut local);
    let pose = HeadPose::from_euler(EulerDeg::new(pitch, yaw, roll), DVec3::new(0.0, 0.0, z));
    let mut verts = Vec::new();
    pose_vertices(&pose, &local, &mut verts);
    Scene {
        verts,
        tris: src.triangles.clone(),
        mats: src.materials.clone(),
    }
}

fn all_sensors() -> Vec<Sensor> {
    Sensor::NAMES
        .iter()
        .filter_map(|n| Sensor::named(n))
        .filter(|s| *s != Sensor::Clean)
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Every valid Kinect v1 value is an OpenNI table value, whatever the depth and slant of the
    /// surface and the drawn parameters.
    #[test]
    fn kinect_v1_values_lie_on_the_openni_table(
        z in 700.0f32..4000.0,
        tilt in -0.5f32..0.5,
        near in 600.0f32..1500.0,
        random in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let mut s = Scene::default();
        s.rect((-3000.0, 3000.0), (-3000.0, 3000.0), z, tilt, Material::Other);
        s.rect((-80.0, 80.0), (-80.0, 80.0), near.min(z - 100.0), 0.0, Material::Skin);
        let p = if random { KinectV1::randomised() } else { KinectV1::default() };
        let img = s.sense(&half_camera(), &Sensor::KinectV1(Box::new(p)), seed);
        let valid: Vec<u16> = img.data.iter().copied().filter(|&d| d > 0).collect();
        prop_assert!(valid.len() > 1000, "only {} valid pixels", valid.len());
        for d in valid {
            prop_assert!(on_openni_table(d), "{d} mm is not an OpenNI table value");
        }
    }

    /// The projector shadow of a near plane over a far plane lies on the image-left side of the
    /// near surface and is fx b (1/z_near - 1/z_far) wide (kinect.md 1.5); the right-hand edge is
    /// a direct step. With edge erosion on, the gap only widens, by at most half a window.
    #[test]
    fn kinect_v1_shadow_is_left_of_near_edges_with_the_formula_width(
        zn in 600.0f32..1400.0,
        dz in 150.0f32..2000.0,
        seed in any::<u64>(),
    ) {
        let zf = zn + dz;
        let k = half_camera();
        let s = step_scene(zn, zf);
        let w = k.fx * 75.0 * (1.0 / zn as f64 - 1.0 / zf as f64);
        let exact = s.sense(&k, &Sensor::KinectV1(Box::new(v1_exact(false))), seed);
        let (_, left, _, right) = edges(&exact, zn);
        prop_assert!((left as f64 - w).abs() <= 1.0, "shadow {left} px, formula {w:.2} px");
        prop_assert_eq!(right, 0, "exact: no gap right of the near surface");

        let eroded = s.sense(&k, &Sensor::KinectV1(Box::new(v1_exact(true))), seed);
        let (_, left, _, right) = edges(&eroded, zn);
        // Erosion adds at most half a window on the far side (the spread rule, where the window
        // reaches across a narrow shadow), or up to `share_px` on each side of the shadow: a
        // window centred d px from a vertical invalid run holds (half + 1 - d) invalid columns of
        // `window_px`, and fails above the invalid-share limit.
        let d = KinectV1::default();
        let half = (d.window_px / 2) as f64;
        let share_px = (1..=d.window_px / 2)
            .filter(|&dx| {
                (half + 1.0 - dx as f64) / d.window_px as f64 > d.window_invalid_share.min
            })
            .count() as f64;
        prop_assert!(
            left as f64 >= w - 1.0 && left as f64 <= w + half.max(2.0 * share_px) + 1.0,
            "eroded shadow {left} px, formula {w:.2} px"
        );
        prop_assert_eq!(right, 0, "eroded: no gap right of the near surface");
    }

    /// Steps between rows (the near rectangle's top and bottom edges) leave no holes with edge
    /// erosion on: the matcher searches along rows, and Biwi's chins over necks are direct steps.
    /// The same scene's left edge still loses its shadow and more (the test above).
    #[test]
    fn kinect_v1_steps_between_rows_leave_no_holes(
        zn in 600.0f32..1400.0,
        dz in 150.0f32..2000.0,
        seed in any::<u64>(),
    ) {
        let k = half_camera();
        let img = step_scene(zn, zn + dz).sense(&k, &Sensor::KinectV1(Box::new(v1_exact(true))), seed);
        let (l, _, r, _) = edges(&img, zn);
        let row = |y_mm: f32| (k.cy + k.fy * y_mm as f64 / zn as f64).round() as u32;
        let (top, bottom) = (row(-100.0), row(100.0));
        // Columns well inside the rectangle, rows from 8 above its top edge to 8 below its bottom.
        for x in (l + 6..r.saturating_sub(6)).step_by(7) {
            for y in top - 8..=bottom + 8 {
                prop_assert!(img.get(x, y) > 0, "hole at ({x}, {y}), edges at rows {top} and {bottom}");
            }
        }
    }

    /// Kinect v2 has no projector shadow: with flying-pixel filtering off, both sides of a near
    /// surface are direct (possibly mixed) steps, and the mixed ("flying") depths sit only at the
    /// edge, between the two surfaces.
    #[test]
    fn kinect_v2_has_flying_pixels_at_edges_and_no_shadow(
        zn in 600.0f32..1400.0,
        dz in 300.0f32..1500.0,
        seed in any::<u64>(),
    ) {
        let zf = zn + dz;
        let k = Intrinsics::KINECT_V2;
        let p = KinectV2 {
            flying_invalid: Range::new(0.0, 0.0),
            flying_prob: Range::new(1.0, 1.0),
            multipath_drop: Range::new(0.0, 0.0),
            ..KinectV2::default()
        };
        let scene = step_scene(zn, zf);
        let img = scene.sense(&k, &Sensor::KinectV2(Box::new(p)), seed);
        let (_, left, _, right) = edges(&img, zn);
        prop_assert_eq!((left, right), (0, 0), "no gaps beside the near surface");
        // Flying pixels: readings well between the two surfaces, all on the edge of the near
        // rectangle (a pixel with a 4-neighbour on the other surface).
        let target = scene.render(&k);
        let (w, h) = (img.width as usize, img.height as usize);
        let near = |x: usize, y: usize| target.tri[y * w + x] >= 2;
        let (mut flying, mut stray) = (0, 0);
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let d = img.get(x as u32, y as u32) as f32;
                if d > zn + 40.0 && d < zf - 40.0 {
                    let me = near(x, y);
                    let edge = near(x - 1, y) != me
                        || near(x + 1, y) != me
                        || near(x, y - 1) != me
                        || near(x, y + 1) != me;
                    if edge { flying += 1 } else { stray += 1 }
                }
            }
        }
        prop_assert!(flying > 20, "only {flying} flying pixels");
        prop_assert_eq!(stray, 0, "mixed depths away from the edges");
    }

    /// Same seed, same frame; another seed, another frame (every sensor model).
    #[test]
    fn sensors_are_deterministic_per_seed(
        pitch in -40.0f64..40.0,
        yaw in -60.0f64..60.0,
        z in 700.0f64..1300.0,
        seed in any::<u64>(),
    ) {
        let s = head_scene(pitch, yaw, 0.0, z);
        let k = half_camera();
        for sensor in all_sensors() {
            let a = s.sense(&k, &sensor, seed);
            let b = s.sense(&k, &sensor, seed);
            prop_assert!(a.data == b.data, "{}: same seed, different frames", sensor.name());
            let c = s.sense(&k, &sensor, seed ^ 1);
            prop_assert!(a.data != c.data, "{}: different seeds, same frame", sensor.name());
        }
    }

    /// The clean sensor leaves no holes: every pixel the mesh covers is valid, at the rendered
    /// depth rounded to a millimetre, and nothing else is.
    #[test]
    fn clean_sensor_has_no_holes(
        pitch in -60.0f64..60.0,
        yaw in -75.0f64..75.0,
        roll in -50.0f64..50.0,
        z in 500.0f64..2000.0,
    ) {
        let s = head_scene(pitch, yaw, roll, z);
        let k = half_camera();
        let target = s.render(&k);
        let img = clean(&target);
        let mut covered = 0;
        for (i, &d) in img.data.iter().enumerate() {
            let hit = target.tri[i] != NO_TRIANGLE;
            covered += hit as usize;
            prop_assert_eq!(d > 0, hit, "pixel {}", i);
            if hit {
                prop_assert!((d as f32 - target.depth_at(i)).abs() <= 0.5);
            }
        }
        prop_assert!(covered > 500);
    }
}

/// Kinect v2 output is in 1 mm steps (no disparity table): a slanted plane at 2-3 m, where the
/// Kinect v1 table steps by 12-26 mm, shows nearly every millimetre.
#[test]
fn kinect_v2_measures_whole_millimetres() {
    let mut s = Scene::default();
    s.rect(
        (-3000.0, 3000.0),
        (-3000.0, 3000.0),
        2500.0,
        0.3,
        Material::Other,
    );
    let k = Intrinsics::KINECT_V2;
    let img = s.sense(&k, &Sensor::KinectV2(Box::default()), 3);
    let values: std::collections::BTreeSet<u16> =
        img.data.iter().copied().filter(|&d| d > 0).collect();
    let (lo, hi) = (*values.first().unwrap(), *values.last().unwrap());
    assert!(hi - lo > 500, "depth span {lo}..{hi}");
    let share = values.len() as f64 / (hi - lo + 1) as f64;
    assert!(
        share > 0.95,
        "{share:.3} of the millimetres in {lo}..{hi} occur"
    );
    let v1 = s.sense(&half_camera(), &Sensor::KinectV1(Box::default()), 3);
    let v1_values: std::collections::BTreeSet<u16> =
        v1.data.iter().copied().filter(|&d| d > 0).collect();
    assert!(v1_values.len() * 5 < values.len(), "Kinect v1 is quantised");
}

/// Kinect v2 noise grows with depth and is stronger on dark materials and at grazing angles.
#[test]
fn kinect_v2_noise_grows_with_depth_and_falling_signal() {
    // Residual RMS of a plane from its neighbours' mean (the plane is flat, so this is noise).
    fn rms(z: f32, tilt: f32, m: Material) -> f64 {
        let mut s = Scene::default();
        let half = if tilt > 0.0 { 300.0 } else { 3000.0 };
        s.rect((-half, half), (-3000.0, 3000.0), z, tilt, m);
        let k = Intrinsics::KINECT_V2;
        let p = KinectV2 {
            amp_drop_lo: Range::new(0.0, 0.0),
            amp_drop_hi: Range::new(0.0, 0.0),
            ..KinectV2::default()
        };
        let img = s.sense(&k, &Sensor::KinectV2(Box::new(p)), 11);
        let (mut sum, mut n) = (0.0, 0usize);
        for y in 1..img.height - 1 {
            for x in 1..img.width - 1 {
                let c = img.get(x, y) as f64;
                let (l, r) = (img.get(x - 1, y) as f64, img.get(x + 1, y) as f64);
                // Only where the surface is at `z` (the slanted plane spans other depths too).
                if (c - z as f64).abs() < 100.0 && l > 0.0 && r > 0.0 {
                    let e = c - 0.5 * (l + r);
                    sum += e * e;
                    n += 1;
                }
            }
        }
        assert!(n > 5_000, "{n} pixels");
        (sum / n as f64).sqrt()
    }
    let near = rms(1000.0, 0.0, Material::Skin);
    let far = rms(3000.0, 0.0, Material::Skin);
    let dark = rms(1000.0, 0.0, Material::Hair);
    let grazing = rms(1000.0, 2.5, Material::Skin);
    assert!(far > 1.5 * near, "1 m {near:.2}, 3 m {far:.2}");
    assert!(dark > 1.3 * near, "skin {near:.2}, hair {dark:.2}");
    assert!(
        grazing > 1.3 * near,
        "frontal {near:.2}, grazing {grazing:.2}"
    );
    assert!(near < 3.0, "small noise at 1 m: {near:.2}");
}

/// `--sensor-set` goes through one mechanism for every model: ranges, plain numbers, whole
/// numbers, and clear errors.
#[test]
fn sensor_parameters_are_settable_and_errors_are_clear() {
    let mut s = Sensor::named("kinect-v2").unwrap();
    s.set("noise_base_mm=0.2..0.4").unwrap();
    s.set("multipath_window_px=9").unwrap();
    s.set("dropout_hair=0.1").unwrap();
    s.set("cut_margin_mm=50").unwrap();
    let Sensor::KinectV2(p) = &s else {
        unreachable!()
    };
    assert_eq!(p.noise_base_mm, Range::new(0.2, 0.4));
    assert_eq!(p.multipath_window_px, 9);
    assert_eq!(p.blobs.dropout_hair, Range::new(0.1, 0.1));
    assert_eq!(p.cut_margin_mm, 50.0);
    let mut v1 = Sensor::named("kinect-v1").unwrap();
    v1.set("window_px=7").unwrap();
    v1.set("blob_max_px=80").unwrap();
    let e = v1.set("noise=1").unwrap_err();
    assert!(
        e.contains("unknown parameter `noise`") && e.contains("noise_k"),
        "{e}"
    );
    assert!(
        v1.set("window_px=7.5")
            .unwrap_err()
            .contains("whole number")
    );
    assert!(v1.set("noise_k=abc").unwrap_err().contains("not a number"));
    assert!(v1.set("noise_k=3..1").unwrap_err().contains("empty"));
    assert!(v1.set("noise_k").unwrap_err().contains("NAME=VALUE"));
    assert!(Sensor::Clean.set("noise_k=1").is_err());
    // Config round trip keeps the flattened blob parameters.
    let json = serde_json::to_string(&v1).unwrap();
    assert!(json.contains("\"blob_max_px\":80"), "{json}");
    assert_eq!(serde_json::from_str::<Sensor>(&json).unwrap(), v1);
}
