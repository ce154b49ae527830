//! `predict`'s work once its command line is read: the pose of one depth frame (a PNG with its
//! head centre, or a Biwi frame placed from its labelled centre), combined over test-time crops
//! and networks, printed and drawn as an overlay; or the engines timed on it (`--bench`).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use glam::DVec3;
use headpose_core::{CameraPreset, Convention, DepthImage, EulerDeg, HeadPose};
use image::{Rgb, RgbImage};

use crate::backend::BackendKind;
use crate::combine::{Combine, Term, combine};
use crate::engine::{Engine, default_engine};
use crate::model::HeadPoseNetConfig;
use crate::plot::{COLORS, line, polygon, text};
use crate::preprocess::{self, CropGeometry, CropSpec};
use crate::run::{Trained, load_ensemble, load_trained_with};

/// What `predict` is asked to do: its command line, read (trainer/src/bin/predict.rs says what
/// each value means).
#[derive(Debug, Clone)]
pub struct Predict {
    /// The run folder or `.bpk` (`--model`); `None`: the built-in network (random weights with
    /// `bench`).
    pub model: Option<PathBuf>,
    /// The depth PNG or Biwi `depth.bin`.
    pub depth: Option<PathBuf>,
    /// `--center X,Y,Z` and `--center-px U,V` as given.
    pub center: Option<String>,
    pub center_px: Option<String>,
    /// `--camera` as given.
    pub camera: String,
    pub overlay: Option<PathBuf>,
    pub json: bool,
    pub backend: BackendKind,
    /// `None`: [`default_engine`] for `backend`.
    pub engine: Option<Engine>,
    pub mirror_average: bool,
    pub ensemble: Vec<PathBuf>,
    pub combine: Combine,
    pub center_average: Option<f64>,
    pub roll_average: Option<f64>,
    /// Time the engines with this many repetitions instead of predicting.
    pub bench: Option<usize>,
    pub anchor_passes: usize,
}

/// One prediction at head centre `center`: the angles as reported ([`Convention::REPORTED`]
/// for the head frame whose rotation into ours is `report_frame`), combined over the crops and
/// networks as `eval` combines them (each answer converted first), the centre's pixel, the
/// crop, and the time the networks took (ms).
pub fn predict_at(
    trained: &Trained,
    depth: &DepthImage,
    k: &headpose_core::Intrinsics,
    center: DVec3,
    offsets: &[[f64; 3]],
    rolls: &[f64],
    report_frame: glam::DMat3,
) -> Result<(EulerDeg, glam::DVec2, CropSpec, f64)> {
    let (uv, spec) = crop_at(k, center)?;
    let geometry = trained.config.crop_geometry();
    // The same moved and turned crops as `eval --center-average --roll-average`
    // (`CropSpec::moved`, `preprocess::crop_rolled`), in the same order.
    let mut specs = Vec::with_capacity(offsets.len() * rolls.len());
    let mut input = Vec::new();
    for &r in rolls {
        for &o in offsets {
            let s = spec
                .moved(k, o)
                .context("a --center-average crop centre is behind the camera")?;
            input.extend(preprocess::network_input_rolled(depth, k, &s, geometry, r)?);
            specs.push((s, r));
        }
    }
    let t0 = std::time::Instant::now();
    let each = trained.predict_members(input, specs.len())?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    // Each network's prediction of each crop in the camera's axes, then `--combine`d.
    let config = &trained.config;
    let answers: Vec<(usize, f64, [[f64; 3]; 1])> = each
        .iter()
        .enumerate()
        .flat_map(|(m, ys)| {
            specs.iter().zip(ys).map(move |((s, r), y)| {
                let c = geometry.to_camera_rolled(s.ray(k), *r, config.decode(*y));
                let r_ours = Convention::PROJECT.to_matrix(EulerDeg::new(c[0], c[1], c[2]));
                let shown = Convention::REPORTED.from_matrix(&(r_ours * report_frame));
                (m, *r, [shown.as_array()])
            })
        })
        .collect();
    let terms: Vec<Term> = answers
        .iter()
        .map(|(member, roll_deg, c)| Term {
            member: *member,
            roll_deg: *roll_deg,
            answers: c,
        })
        .collect();
    let [pitch, yaw, roll] = combine(trained.combine, &terms)[0];
    Ok((EulerDeg::new(pitch, yaw, roll), uv, spec, ms))
}

/// A 16-bit depth PNG, checked to be the size of `camera`'s image.
pub fn read_depth(path: &std::path::Path, camera: &CameraPreset) -> Result<DepthImage> {
    let k = camera.intrinsics();
    let depth = DepthImage::read_png(path)?;
    if depth.width != k.width || depth.height != k.height {
        bail!(
            "{} is {}x{} but camera {} is {}x{}: pass the right --camera",
            path.display(),
            depth.width,
            depth.height,
            camera,
            k.width,
            k.height
        );
    }
    Ok(depth)
}

/// A sphere of radius 100 mm centred 1 m in front of the camera, for `--bench` without a frame.
pub fn sphere_frame(k: &headpose_core::Intrinsics) -> (DepthImage, DVec3) {
    let (c, r) = (DVec3::new(0.0, 0.0, 1000.0), 100.0);
    let mut data = vec![0u16; (k.width * k.height) as usize];
    for v in 0..k.height {
        for u in 0..k.width {
            let d = DVec3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
            let (a, b, cc) = (d.dot(d), -2.0 * d.dot(c), c.dot(c) - r * r);
            let disc = b * b - 4.0 * a * cc;
            if disc >= 0.0 {
                let t = (-b - disc.sqrt()) / (2.0 * a);
                data[(v * k.width + u) as usize] = t.round() as u16;
            }
        }
    }
    (
        DepthImage {
            width: k.width,
            height: k.height,
            data,
        },
        c,
    )
}

/// `predict --bench`: the fast engine against burn's forward on `a.model` (random weights
/// without one), on `a.depth` or a synthetic sphere, `reps` repetitions.
pub fn bench(a: &Predict, reps: usize) -> Result<()> {
    let camera: CameraPreset = a
        .camera
        .parse()
        .map_err(|e| anyhow::anyhow!("--camera: {e}"))?;
    let k = camera.intrinsics();
    let (net, cfg, device, offset) = match &a.model {
        Some(m) => {
            let t = load_trained_with(m, a.backend, Engine::Burn)?;
            let off = t.info.as_ref().map(|i| i.center_offset_mm).unwrap_or(0.0) as f64;
            (t.net, t.config, t.device, off)
        }
        None => {
            let device = a.backend.device()?;
            let cfg = HeadPoseNetConfig::new();
            (cfg.init_seeded(&device, 1), cfg, device, 0.0)
        }
    };
    let (depth, center) = match &a.depth {
        Some(p) => {
            let depth = read_depth(p, &camera)?;
            let c = head_center(a, &depth, &k, offset)?;
            (depth, c)
        }
        None => sphere_frame(&k),
    };
    let (_, spec) = crop_at(&k, center)?;
    let r = crate::engine::bench(&net, &cfg, &device, (&depth, &k, &spec), reps.max(1))?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    println!(
        "{} threads, {}, burn backend {}, medians of {} repetitions",
        r.threads,
        r.simd,
        a.backend.name(),
        r.reps
    );
    println!("{:<34} {:>12} {:>12}", "figure", "fast", "burn");
    println!(
        "{:<34} {:>12.3} {:>12.3}",
        "batch 1, ms a frame", r.fast_batch1_ms, r.burn_batch1_ms
    );
    println!(
        "{:<34} {:>12.0} {:>12.0}",
        "batch 64, frames/s", r.fast_batch64_frames_per_s, r.burn_batch64_frames_per_s
    );
    println!(
        "{:<34} {:>12.3} {:>12.3}",
        "end to end (crop + net), ms", r.end_to_end_fast_ms, r.end_to_end_burn_ms
    );
    println!(
        "crop + normalise alone {:.3} ms; max |fast - burn| {:.2e}",
        r.crop_ms, r.max_abs_diff
    );
    if let serde_json::Value::Object(m) = serde_json::to_value(&r)? {
        for (key, v) in m {
            println!("RESULT\t{key}\t{v}");
        }
    }
    Ok(())
}

/// The head centre `a` gives (`--center`, or `--center-px` with the depth around it plus the
/// run's measured face-to-centre `offset`).
fn head_center(
    a: &Predict,
    depth: &DepthImage,
    k: &headpose_core::Intrinsics,
    offset: f64,
) -> Result<DVec3> {
    Ok(match (&a.center, &a.center_px) {
        (Some(c), _) => {
            let v = crate::args::numbers::<3>(c, "--center")?;
            if v[2] <= 0.0 {
                bail!("--center: Z must be positive (millimetres in front of the camera)");
            }
            DVec3::new(v[0], v[1], v[2])
        }
        (None, Some(c)) => {
            let v = crate::args::numbers::<2>(c, "--center-px")?;
            let d = preprocess::median_depth_around(depth, v[0], v[1], 5).with_context(|| {
                format!(
                    "no depth measured around pixel ({}, {}): give --center X,Y,Z",
                    v[0], v[1]
                )
            })?;
            k.backproject(v[0], v[1], d + offset)
        }
        (None, None) => bail!("give the head centre: --center X,Y,Z (mm) or --center-px U,V"),
    })
}

/// The crop around a head centre: its pixel and the crop specification.
pub fn crop_at(k: &headpose_core::Intrinsics, center: DVec3) -> Result<(glam::DVec2, CropSpec)> {
    let uv = k
        .project(center)
        .context("the head centre is behind the camera")?;
    Ok((
        uv,
        CropSpec {
            center_px: [uv.x, uv.y],
            z_mm: center.z,
        },
    ))
}

/// Run `predict` as `a` says.
pub fn run(a: &Predict) -> Result<()> {
    if let Some(reps) = a.bench {
        return bench(a, reps);
    }
    let camera: CameraPreset = a
        .camera
        .parse()
        .map_err(|e| anyhow::anyhow!("--camera: {e}"))?;
    let Some(depth_path) = &a.depth else {
        bail!("give --depth FILE.png");
    };
    let engine = a.engine.unwrap_or(default_engine(a.backend));
    let mut trained = load_ensemble(a.model.as_deref(), &a.ensemble, a.backend, engine)?;
    trained.mirror_average = a.mirror_average;
    trained.combine = a.combine;
    // A Biwi frame (frame_XXXXX_depth.bin): camera from the depth.cal beside it, ground truth
    // from its pose.txt / pose.bin, whose centre places the crop when none is passed: first as
    // if frontal, then where each answer puts our head-frame origin (`eval --anchor-passes`),
    // never with the label's rotation. Angles are then those of Biwi's head frame.
    let is_bin = depth_path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bin"));
    let (depth, k, biwi) = if is_bin {
        let f = headpose_realdata::biwi::open_frame(depth_path, Some(camera.intrinsics()))
            .with_context(|| format!("reading Biwi frame {}", depth_path.display()))?;
        (f.load_depth()?, f.intrinsics, Some(f))
    } else {
        (read_depth(depth_path, &camera)?, camera.intrinsics(), None)
    };
    let truth = biwi.as_ref().map(|f| f.pose);
    // Rotation from the frame's head frame into ours: Biwi's for a Biwi frame.
    let report_frame = match &biwi {
        Some(_) => headpose_core::biwi_head_frame().rotation,
        None => glam::DMat3::IDENTITY,
    };
    let offset = trained
        .info
        .as_ref()
        .map(|i| i.center_offset_mm)
        .unwrap_or(0.0) as f64;
    let anchor = biwi
        .as_ref()
        .filter(|_| a.center.is_none() && a.center_px.is_none())
        .map(|f| f.anchor());
    let passes = if anchor.is_some() {
        a.anchor_passes.max(1)
    } else {
        1
    };
    let mut center = match &anchor {
        Some(an) => an.our_centre(&glam::DMat3::IDENTITY),
        None => head_center(a, &depth, &k, offset)?,
    };
    let geometry = trained.config.crop_geometry();
    let offsets = crate::args::center_offsets(a.center_average, [0.0; 3])?;
    let rolls = crate::args::rolls(a.roll_average, 0.0)?;
    let mut pass = 0;
    let (shown, uv, spec, ms) = loop {
        let got = predict_at(&trained, &depth, &k, center, &offsets, &rolls, report_frame)?;
        pass += 1;
        match &anchor {
            Some(an) if pass < passes => {
                let ours = Convention::REPORTED.to_matrix(got.0) * report_frame.transpose();
                center = an.our_centre(&ours);
            }
            _ => break got,
        }
    };
    // Our head frame's rotation, and the angles shown (those of the frame's own head frame).
    let rotation = Convention::REPORTED.to_matrix(shown) * report_frame.transpose();
    let e = shown;
    let truth_euler = truth.map(|t| Convention::REPORTED.from_matrix(&t.rotation));
    let geodesic = truth
        .as_ref()
        .map(|t| headpose_core::pose::geodesic_deg(&t.rotation, &(rotation * report_frame)));

    let overlay = a.overlay.clone().unwrap_or_else(|| {
        let stem = depth_path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string());
        PathBuf::from(format!(
            "{}.pose.png",
            stem.unwrap_or_else(|| "frame".into())
        ))
    });
    draw_overlay(
        &depth,
        &k,
        &spec,
        geometry,
        &HeadPose { rotation, center },
        &e,
        &overlay,
    )?;
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "pitch": e.pitch, "yaw": e.yaw, "roll": e.roll,
                "convention": Convention::REPORTED.describe(),
                "head_frame": if biwi.is_some() { "biwi" } else { "ours" },
                "anchor_passes": if anchor.is_some() { passes } else { 0 },
                "center_mm": center.to_array(), "center_px": [uv.x, uv.y],
                "overlay": overlay, "inference_ms": ms, "engine": engine.name(),
                "mirror_average": trained.mirror_average,
                "combine": trained.combine,
                "ensemble": a.ensemble,
                "crop_offsets_mm": offsets,
                "crop_rolls_deg": rolls,
                "backend": a.backend.describe(&trained.device),
                "truth": truth_euler.map(|t| serde_json::json!({
                    "pitch": t.pitch, "yaw": t.yaw, "roll": t.roll,
                })),
                "geodesic_error_deg": geodesic,
            })
        );
    } else {
        println!(
            "pitch {:.2}  yaw {:.2}  roll {:.2} degrees ({})",
            e.pitch,
            e.yaw,
            e.roll,
            Convention::REPORTED.describe()
        );
        println!(
            "head centre ({:.1}, {:.1}, {:.1}) mm at pixel ({:.1}, {:.1}); overlay {}",
            center.x,
            center.y,
            center.z,
            uv.x,
            uv.y,
            overlay.display()
        );
        println!(
            "inference {ms:.2} ms ({} engine, backend {})",
            engine.name(),
            a.backend.describe(&trained.device)
        );
        if let (Some(t), Some(g)) = (truth_euler, geodesic) {
            println!(
                "ground truth pitch {:.2}  yaw {:.2}  roll {:.2}; errors {:.2} / {:.2} / {:.2}, \
                 geodesic {g:.2} degrees",
                t.pitch,
                t.yaw,
                t.roll,
                (e.pitch - t.pitch).abs(),
                (e.yaw - t.yaw).abs(),
                (e.roll - t.roll).abs()
            );
        }
    }
    Ok(())
}

/// The overlay `predict` writes: the depth frame in grey around the crop's depth window, the
/// crop's outline, the head's axes from its centre and the angles as text.
pub fn draw_overlay(
    depth: &DepthImage,
    k: &headpose_core::Intrinsics,
    spec: &CropSpec,
    geometry: CropGeometry,
    pose: &HeadPose,
    e: &EulerDeg,
    path: &std::path::Path,
) -> Result<()> {
    let z = spec.z_mm;
    let mut img = RgbImage::new(depth.width, depth.height);
    for (i, &d) in depth.data.iter().enumerate() {
        let g = if d == 0 {
            0
        } else {
            let t = ((z + 300.0 - d as f64) / 600.0).clamp(0.0, 1.0);
            (40.0 + 215.0 * t) as u8
        };
        img.put_pixel(
            (i % depth.width as usize) as u32,
            (i / depth.width as usize) as u32,
            Rgb([g, g, g]),
        );
    }
    // The crop's outline: the paper's box, or the tilted view's (a trapezoid in the image).
    let outline = preprocess::crop_outline(k, spec, geometry);
    polygon(&mut img, &outline, Rgb([255, 200, 0]), 2);
    let c = pose.center;
    let o = (spec.center_px[0], spec.center_px[1]);
    // Head x (subject's left), y (chin), and the face direction (-z), 100 mm long.
    let axes = [
        (DVec3::X, COLORS[0]),
        (DVec3::Y, COLORS[2]),
        (-DVec3::Z, COLORS[1]),
    ];
    for (ax, col) in axes {
        if let Some(p) = k.project(c + pose.rotation * (ax * 100.0)) {
            line(&mut img, o, (p.x, p.y), col, 3);
        }
    }
    text(
        &mut img,
        4,
        4,
        &format!("pitch {:.1} yaw {:.1} roll {:.1}", e.pitch, e.yaw, e.roll),
        Rgb([255, 255, 0]),
    );
    img.save(path)
        .with_context(|| format!("writing overlay {}", path.display()))
}
