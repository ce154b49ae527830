//! `predict`: head pose of one depth frame, with an overlay image.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Parser;
use glam::DVec3;
use headpose_core::{CameraPreset, Convention, DepthImage, EulerDeg, HeadPose};
use headpose_train::BackendKind;
use headpose_train::eval::load_trained;
use headpose_train::plot::{COLORS, line, rect, text};
use headpose_train::preprocess::{self, CropSpec};
use headpose_train::train::batch_tensor;
use image::{Rgb, RgbImage};

/// Predict pitch, yaw and roll (degrees, project convention: R = Rx(pitch) Ry(yaw) Rz(roll))
/// of the head in a 16-bit depth PNG (millimetres), given its centre.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Run folder written by `train` (uses its best.bpk), or a .bpk file beside a model.json.
    #[arg(long, value_name = "RUN")]
    model: PathBuf,
    /// 16-bit grayscale depth PNG in millimetres (0 = no data).
    #[arg(long, value_name = "FILE.png")]
    depth: PathBuf,
    /// Head centre in the camera frame, millimetres: X,Y,Z.
    #[arg(
        long,
        value_name = "X,Y,Z",
        conflicts_with = "center_px",
        allow_hyphen_values = true
    )]
    center: Option<String>,
    /// Head centre in pixels: U,V (its depth is the median depth around it plus the run's
    /// measured face-to-centre offset).
    #[arg(long, value_name = "U,V", allow_hyphen_values = true)]
    center_px: Option<String>,
    /// Camera: kinect-v1 (default), ict3dhp, kinect-v2 or custom:fx,fy,cx,cy,width,height.
    #[arg(long, default_value = "kinect-v1")]
    camera: String,
    /// Overlay PNG to write (default: <depth file stem>.pose.png in the current folder).
    #[arg(long, value_name = "FILE.png")]
    overlay: Option<PathBuf>,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
    #[arg(long, value_enum, default_value_t = BackendKind::Flex)]
    backend: BackendKind,
}

fn numbers(s: &str, n: usize, what: &str) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("{what} `{s}`: expected {n} comma-separated numbers"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        bail!("{what} `{s}`: expected {n} comma-separated finite numbers");
    }
    Ok(v)
}

fn run(a: Args) -> Result<()> {
    let camera: CameraPreset = a
        .camera
        .parse()
        .map_err(|e| anyhow::anyhow!("--camera: {e}"))?;
    let k = camera.intrinsics();
    let trained = load_trained(&a.model, a.backend)?;
    let depth = DepthImage::read_png(&a.depth)?;
    if depth.width != k.width || depth.height != k.height {
        bail!(
            "{} is {}x{} but camera {} is {}x{}: pass the right --camera",
            a.depth.display(),
            depth.width,
            depth.height,
            camera,
            k.width,
            k.height
        );
    }
    let center = match (&a.center, &a.center_px) {
        (Some(c), _) => {
            let v = numbers(c, 3, "--center")?;
            if v[2] <= 0.0 {
                bail!("--center: Z must be positive (millimetres in front of the camera)");
            }
            DVec3::new(v[0], v[1], v[2])
        }
        (None, Some(c)) => {
            let v = numbers(c, 2, "--center-px")?;
            let offset = trained
                .info
                .as_ref()
                .map(|i| i.center_offset_mm)
                .unwrap_or(0.0) as f64;
            let d = preprocess::median_depth_around(&depth, v[0], v[1], 5).with_context(|| {
                format!(
                    "no depth measured around pixel ({}, {}): give --center X,Y,Z",
                    v[0], v[1]
                )
            })?;
            k.backproject(v[0], v[1], d + offset)
        }
        (None, None) => bail!("give the head centre: --center X,Y,Z (mm) or --center-px U,V"),
    };
    let uv = k
        .project(center)
        .context("the head centre is behind the camera")?;
    let spec = CropSpec {
        center_px: [uv.x, uv.y],
        z_mm: center.z,
    };
    let input = preprocess::network_input(&depth, &k, &spec)?;
    let t0 = std::time::Instant::now();
    let y = trained
        .net
        .forward(batch_tensor(input, 1, &trained.device))
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading the prediction: {e:?}"))?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let s = trained.config.angle_scale_deg;
    let e = EulerDeg::new(y[0] as f64 * s, y[1] as f64 * s, y[2] as f64 * s);

    let overlay = a.overlay.clone().unwrap_or_else(|| {
        let stem = a.depth.file_stem().map(|s| s.to_string_lossy().to_string());
        PathBuf::from(format!(
            "{}.pose.png",
            stem.unwrap_or_else(|| "frame".into())
        ))
    });
    draw_overlay(
        &depth,
        &k,
        &spec,
        &HeadPose::from_euler(e, center),
        &e,
        &overlay,
    )?;
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "pitch": e.pitch, "yaw": e.yaw, "roll": e.roll,
                "convention": Convention::PROJECT.describe(),
                "center_mm": center.to_array(), "center_px": [uv.x, uv.y],
                "overlay": overlay, "inference_ms": ms,
            })
        );
    } else {
        println!(
            "pitch {:.2}  yaw {:.2}  roll {:.2} degrees ({})",
            e.pitch,
            e.yaw,
            e.roll,
            Convention::PROJECT.describe()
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
    }
    Ok(())
}

fn draw_overlay(
    depth: &DepthImage,
    k: &headpose_core::Intrinsics,
    spec: &CropSpec,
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
    let b = preprocess::crop_box(spec, k, 1.0);
    rect(
        &mut img,
        b.x0,
        b.y0,
        b.x0 + b.w,
        b.y0 + b.h,
        Rgb([255, 200, 0]),
        2,
    );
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

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("predict: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
