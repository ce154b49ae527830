//! `gen`: write labelled synthetic depth datasets of heads (and benchmark the generator).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use headgen::background::Look;
use headgen::bench::{Measurement, Stage, measure_cpu};
use headgen::config::{GenConfig, HeadFrameFit, Renderer};
use headgen::head::{ExpressionSampling, HeadSource};
use headgen::layout::{self, Layout};
use headgen::sample::{Placement, PoseDistribution, Range};
use headgen::scene::SceneParams;
use headgen::sensor::Sensor;
use headgen::sensor::set_param;
use headgen::writer::{FrameRenderer, Shard, generate_with};
use headpose_core::CameraPreset;
use indicatif::{ProgressBar, ProgressStyle};

/// Synthetic Kinect-style depth frames of heads at sampled poses, with labels.
///
/// Writes DIR/depth/NNNNNN/NNNNNNNNN.png (16-bit grayscale, millimetres, 0 = no data),
/// DIR/labels.jsonl (one JSON record a frame: angles in the Fanelli convention
/// R = Rx(pitch) Ry(yaw) Rz(roll), the rotation matrix, head centre in mm and pixels,
/// intrinsics, identity, seed) and DIR/config.json. Re-running the same command into a partly
/// written folder resumes it; a larger --count extends it.
#[derive(Debug, Parser)]
#[command(name = "gen", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    generate: GenArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Measure generator throughput (frames/s) by stage, threads, triangles and resolution.
    Bench(Box<BenchArgs>),
    /// Realism report: kinect.md Part 3 statistics of real (Biwi) and synthetic frames side by
    /// side, with ratios and verdicts; writes realism.json, realism.md and a montage with --out.
    Stats(StatsArgs),
    /// Write a false-colour montage PNG of the first frames of a dataset (holes in magenta).
    Preview(PreviewArgs),
    /// Measure where a mesh's own frame sits in the project's head frame: the ICT narrow face
    /// (with its identity shape) is fitted into the mesh by point-to-plane ICP. Prints the
    /// rotation and offset and writes a head_frame.json with --out.
    HeadFrame(HeadFrameArgs),
    /// Write the compact ICT FaceKit model (what `--meshes default` embeds, see meshes/README.md)
    /// from an ICT FaceKit folder: the rendered neutral, the identities and the expressions,
    /// offsets quantised to --step-mm.
    PackIct(PackIctArgs),
}

#[derive(Debug, Args)]
struct PackIctArgs {
    /// The ICT FaceKit folder (FaceXModel/ or its parent), e.g. upstream's with 100 identities.
    #[arg(long, env = "HEADPOSE_ICT")]
    ict: PathBuf,
    /// The compact file to write (e.g. meshes/ict-facekit-compact.bin, embedded at build time).
    #[arg(long)]
    out: PathBuf,
    /// Quantisation step of the offsets in mm (a shape too large for 32,000 steps gets a
    /// coarser one).
    #[arg(long, default_value_t = headgen::ict_compact::DEFAULT_STEP_MM)]
    step_mm: f32,
}

#[derive(Debug, Args)]
struct HeadFrameArgs {
    /// The mesh (.obj, .gltf, .glb) in millimetres, in the frame to measure (e.g. Biwi's
    /// template hpdb/01.obj, in the frame its labels describe). Its axes must be roughly ours
    /// (+x the subject's left, +y the chin, +z the back of the head).
    #[arg(long)]
    mesh: PathBuf,
    /// The ICT FaceKit folder (FaceXModel/ or its parent) whose narrow face is fitted.
    #[arg(long, env = "HEADPOSE_ICT")]
    ict: PathBuf,
    /// Fit the neutral face alone, not its identity shape too.
    #[arg(long)]
    rigid_only: bool,
    /// Write the fit as head_frame.json (`mesh_to_head`, a 4x4 row-major, mm) to this file.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct StatsArgs {
    /// Real frames: a Biwi folder (hpdb/, NN/ sequences, or frame_XXXXX_depth.bin files with
    /// pose.txt or pose.bin), or a gen dataset.
    #[arg(long)]
    real: PathBuf,
    /// Synthetic frames: a gen dataset folder.
    #[arg(long)]
    synthetic: PathBuf,
    /// Folder for realism.json, realism.md (the table in Markdown) and montage.png.
    #[arg(long)]
    out: Option<PathBuf>,
    /// At most this many frames of each side.
    #[arg(long, default_value_t = 500)]
    limit: usize,
}

#[derive(Debug, Args)]
struct PreviewArgs {
    /// Dataset folder (gen output or Biwi frames).
    dir: PathBuf,
    /// Output PNG.
    #[arg(long, default_value = "preview.png")]
    out: PathBuf,
    /// Number of frames.
    #[arg(long, default_value_t = 12)]
    count: usize,
}

#[derive(Debug, Args)]
struct SceneArgs {
    /// Head meshes: `default` (the ICT FaceKit, its compact form embedded in gen: 60 identities,
    /// 57 expressions), an ICT FaceKit folder (FaceXModel/ or its parent), a compact model file
    /// (`gen pack-ict`), `procedural` (a head of ellipsoids built in code, a weak fallback), or
    /// one .obj/.gltf/.glb file (cm, +Y up, facing +Z).
    #[arg(long, default_value = "default", env = "HEADPOSE_MESHES")]
    meshes: String,
    /// Camera: kinect-v1 (Biwi), ict3dhp, kinect-v2, or custom:fx,fy,cx,cy,width,height
    /// [default: kinect-v1; ict3dhp with --layout ict3dhp].
    #[arg(long)]
    camera: Option<CameraPreset>,
    /// Sensor model: kinect-v1 (structured light, Biwi's), kinect-v2 (time of flight; camera
    /// kinect-v2 unless --camera says otherwise), either with -random (every parameter drawn per
    /// frame from its randomisation range), or clean.
    #[arg(long, default_value = "kinect-v1")]
    sensor: String,
    /// Shorthand for --sensor clean: the ideal depth, no sensor effects.
    #[arg(long)]
    clean: bool,
    /// Override a Kinect parameter, NAME=VALUE or NAME=MIN..MAX (repeatable), e.g.
    /// --sensor-set noise_k=0.4 --sensor-set dropout_eye=0..0.1. Names are the fields of
    /// `sensor` in config.json (an unknown name lists the known ones).
    #[arg(long = "sensor-set", value_name = "NAME=VALUE")]
    sensor_set: Vec<String>,
    /// Override a scene parameter, NAME=VALUE or NAME=MIN..MAX (repeatable), e.g.
    /// --scene-set hair_styles.long=0 --scene-set shoulder_width=380..440. Names are the fields
    /// of `scene` in config.json, dotted for nested ones (an unknown name lists the known ones).
    #[arg(long = "scene-set", value_name = "NAME=VALUE")]
    scene_set: Vec<String>,
    /// Identity numbers to draw from, START..END (END exclusive). Identity N is the same person
    /// in every dataset, so disjoint ranges give disjoint people (e.g. 1000..1100 for a test set).
    #[arg(long, default_value = "0..100")]
    identities: String,
    /// Spread of the ICT identity weights (1 = the model's own).
    #[arg(long, default_value_t = 1.0)]
    identity_scale: f32,
    /// Expressions mixed per frame (ICT only; 0 = neutral).
    #[arg(long, default_value_t = 2)]
    expressions: usize,
    /// Pose distribution: uniform (within the ranges) or biwi (truncated normal, mostly frontal).
    #[arg(long, default_value = "uniform")]
    poses: String,
    /// Pitch range in degrees (A..B or +-A).
    #[arg(long, default_value = "+-60", allow_hyphen_values = true)]
    pitch: Range,
    /// Yaw range in degrees.
    #[arg(long, default_value = "+-75", allow_hyphen_values = true)]
    yaw: Range,
    /// Roll range in degrees.
    #[arg(long, default_value = "+-50", allow_hyphen_values = true)]
    roll: Range,
    /// Head-centre distance range in mm.
    #[arg(long, default_value = "700..1300")]
    distance: Range,
    /// Image column of the head centre (the head-frame origin, between the eyes) in pixels, A..B
    /// (drawn uniformly). Default: anywhere the 300 mm crop fits. E.g. --center-u 362..382
    /// --center-v 158..170 frames the head as in Biwi's recordings (more of the body in view;
    /// Biwi's own centres lie 42 mm lower on the face, at v ≈ 191).
    #[arg(long, value_name = "A..B", allow_hyphen_values = true)]
    center_u: Option<Range>,
    /// Image row of the head centre in pixels, A..B (0 = top). Default: anywhere the crop fits.
    #[arg(long, value_name = "A..B", allow_hyphen_values = true)]
    center_v: Option<Range>,
    /// Draw back faces too (for meshes with inconsistent winding).
    #[arg(long)]
    two_sided: bool,
    /// No body (neck, shoulders, torso) below the head.
    #[arg(long)]
    no_body: bool,
    /// No hair on the scalp.
    #[arg(long)]
    no_hair: bool,
    /// Probability per frame of an accessory or occluder (glasses, a hand or a phone).
    #[arg(long, default_value_t = 0.0)]
    accessories: f32,
    /// Dataset look: biwi (the person only, background 0) or scene (a wall at 1.5-3.5 m, a seat
    /// back, furniture, all sensed and kept in the frame).
    #[arg(long, default_value = "biwi")]
    look: String,
}

#[derive(Debug, Args)]
struct GenArgs {
    /// Number of frames in the dataset (all shards together).
    #[arg(long)]
    count: Option<u64>,
    /// Output folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Dataset seed: frame N is a pure function of (settings, seed, N).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write only shard I of N (0-based, frames with id % N == I); shards of one run may share a
    /// folder and together hold exactly the unsharded dataset.
    #[arg(long)]
    shard: Option<Shard>,
    /// Also write the ideal float depth (mm) as EXR beside each PNG.
    #[arg(long)]
    exr: bool,
    /// Folder layout: gen (the project's: PNG + labels.jsonl; shardable, resumable), biwi
    /// (NN/frame_XXXXX_depth.bin + pose.txt + depth.cal, one sequence per identity) or ict3dhp
    /// (NN/depthAligned/*.png + polhemusNorm.csv, one identity per sequence 02..20). The real
    /// layouts are written whole into a hidden folder and renamed into place when complete.
    #[arg(long, value_enum, default_value_t = Layout::Gen)]
    layout: Layout,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Renderer: cpu (the z-buffer rasteriser) or wgpu (off-screen on the GPU, in batches; the
    /// sensor model still runs on the CPU). The frames agree but for edge pixels (docs/design.md).
    #[arg(long, value_enum, default_value_t = RendererArg::Cpu)]
    renderer: RendererArg,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    #[command(flatten)]
    scene: SceneArgs,
}

#[derive(Debug, Args)]
struct BenchArgs {
    /// Frames per measurement.
    #[arg(long, default_value_t = 400)]
    frames: u64,
    /// Thread counts to measure, comma separated.
    #[arg(long, default_value = "1,2", value_delimiter = ',')]
    threads: Vec<usize>,
    /// Also sweep triangle count (procedural head at several grid sizes) and resolution.
    #[arg(long)]
    sweep: bool,
    /// Renderers to measure, comma separated: cpu, wgpu.
    #[arg(long, value_enum, default_value = "cpu", value_delimiter = ',')]
    renderer: Vec<RendererArg>,
    #[command(flatten)]
    scene: SceneArgs,
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Bench(b)) => bench(*b),
        Some(Command::Stats(s)) => {
            let report =
                headgen::report::realism_report(&s.real, &s.synthetic, s.out.as_deref(), s.limit)?;
            println!("{}", report.to_table());
            if let Some(out) = &s.out {
                println!(
                    "wrote {0}/realism.json, {0}/realism.md and {0}/montage.png",
                    out.display()
                );
            }
            Ok(())
        }
        Some(Command::Preview(p)) => {
            headgen::report::preview(&p.dir, p.count, &p.out)?;
            println!("wrote {}", p.out.display());
            Ok(())
        }
        Some(Command::HeadFrame(h)) => head_frame(&h),
        Some(Command::PackIct(p)) => pack_ict(&p),
        None => gen_dataset(cli.generate),
    }
}

fn head_frame(h: &HeadFrameArgs) -> Result<()> {
    use headgen::head_fit::{FitOptions, fit_frame, initial_guess};
    let mesh = headgen::mesh::Mesh::load_file_coordinates(&h.mesh)
        .with_context(|| format!("reading --mesh {}", h.mesh.display()))?;
    let ict = headgen::ict::IctModel::load(&h.ict)
        .with_context(|| format!("reading the ICT FaceKit at --ict {}", h.ict.display()))?;
    let opts = FitOptions {
        initial: initial_guess(&mesh, &ict),
        identity: !h.rigid_only,
        ..FitOptions::default()
    };
    let fit = fit_frame(&mesh, &ict, &opts);
    println!("{}", fit.describe());
    if let Some(out) = &h.out {
        let json = serde_json::to_string_pretty(&fit.head_frame_json(&h.mesh))?;
        headpose_core::files::write_atomic(out, json.as_bytes())
            .with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

fn pack_ict(p: &PackIctArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let model = headgen::ict::IctModel::load(&p.ict)
        .with_context(|| format!("reading the ICT FaceKit at --ict {}", p.ict.display()))?;
    let bytes = headgen::ict_compact::write(&model, p.step_mm, &p.out)
        .with_context(|| format!("writing {}", p.out.display()))?;
    println!(
        "wrote {}: {} ({} vertices, {} triangles, {} identities, {} expressions, step {} mm) in {:.1} s",
        p.out.display(),
        human_bytes(bytes),
        model.neutral.positions.len(),
        model.neutral.triangles.len(),
        model.identities.len(),
        model.expressions.len(),
        p.step_mm,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn parse_identities(s: &str) -> Result<std::ops::Range<u32>> {
    let (a, b) = s
        .split_once("..")
        .with_context(|| format!("--identities `{s}`: expected START..END, e.g. 0..100"))?;
    let a: u32 = a
        .trim()
        .parse()
        .with_context(|| format!("--identities `{s}`: bad start"))?;
    let b: u32 = b
        .trim()
        .parse()
        .with_context(|| format!("--identities `{s}`: bad end"))?;
    if b <= a {
        bail!("--identities `{s}` is empty: END must be greater than START");
    }
    if b - a > 5000 {
        bail!("--identities `{s}`: at most 5000 identities per dataset (each is kept in memory)");
    }
    Ok(a..b)
}

fn build_config(
    scene: &SceneArgs,
    count: u64,
    seed: u64,
    exr: bool,
    layout: Layout,
) -> Result<(GenConfig, HeadSource)> {
    let name = if scene.clean { "clean" } else { &scene.sensor };
    let mut sensor = Sensor::named(name)
        .with_context(|| format!("--sensor `{name}`: expected {}", Sensor::NAMES.join(", ")))?;
    if sensor == Sensor::Clean && !scene.sensor_set.is_empty() {
        bail!("--sensor-set needs a Kinect sensor model, not clean");
    }
    for kv in &scene.sensor_set {
        sensor
            .set(kv)
            .map_err(|e| anyhow::anyhow!("--sensor-set `{kv}`: {e}"))?;
    }
    let mut scene_params = SceneParams {
        body: !scene.no_body,
        hair: !scene.no_hair,
        accessories: scene.accessories,
        ..SceneParams::default()
    };
    for kv in &scene.scene_set {
        set_param(&mut scene_params, kv).map_err(|e| anyhow::anyhow!("--scene-set `{kv}`: {e}"))?;
    }
    scene_params.accessories = scene_params.accessories.clamp(0.0, 1.0);
    let look = Look::named(&scene.look)
        .with_context(|| format!("--look `{}`: expected biwi or scene", scene.look))?;
    let poses = PoseDistribution::named(&scene.poses, scene.pitch, scene.yaw, scene.roll)
        .with_context(|| format!("--poses `{}`: expected uniform or biwi", scene.poses))?;
    if scene.distance.min < 300.0 {
        bail!("--distance must stay above 300 mm (the Kinect sees nothing nearer)");
    }
    let camera = scene.camera.unwrap_or(match sensor {
        Sensor::KinectV2(_) => CameraPreset::KinectV2,
        _ => layout.default_camera(),
    });
    let intrinsics = camera.intrinsics();
    let placement = Placement {
        distance_mm: scene.distance,
        center_u_px: scene.center_u,
        center_v_px: scene.center_v,
        ..Placement::default()
    };
    placement
        .validate(&intrinsics)
        .map_err(anyhow::Error::msg)?;
    let mut identities = parse_identities(&scene.identities)?;
    if !headgen::head::varies_by_identity(&scene.meshes) {
        identities = 0..1;
    }
    let source = HeadSource::load(&scene.meshes, identities.clone(), scene.identity_scale)
        .with_context(|| format!("loading head meshes from `{}`", scene.meshes))?;
    let cfg = GenConfig {
        count,
        seed,
        camera,
        intrinsics,
        meshes: scene.meshes.clone(),
        model: source.model.clone(),
        identities: [identities.start, identities.end],
        identity_scale: scene.identity_scale,
        expressions: ExpressionSampling {
            count: scene.expressions,
            ..ExpressionSampling::default()
        },
        poses,
        placement,
        sensor,
        exr,
        two_sided: scene.two_sided,
        scene: scene_params,
        look,
        renderer: Renderer::Cpu,
        head_frame: HeadFrameFit::default(),
    };
    Ok((cfg, source))
}

fn gen_dataset(a: GenArgs) -> Result<()> {
    let count = a
        .count
        .context("--count N is required (e.g. gen --count 1000 --out data/)")?;
    let out = a.out.clone().context("--out DIR is required")?;
    if count == 0 {
        bail!("--count must be at least 1");
    }
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .context("setting up worker threads")?;
    }
    let (mut cfg, source) = build_config(&a.scene, count, a.seed, a.exr, a.layout)?;
    cfg.renderer = a.renderer.recorded();
    if a.layout != Layout::Gen {
        if a.shard.is_some() {
            bail!("--shard needs --layout gen (the real layouts are written whole)");
        }
        if a.exr {
            bail!("--exr needs --layout gen (the real layouts have no place for it)");
        }
        if a.renderer != RendererArg::Cpu {
            bail!(
                "--layout {} renders on the CPU: drop --renderer",
                a.layout.name()
            );
        }
        layout::check(&cfg, a.layout).map_err(anyhow::Error::msg)?;
    }
    let shard = a.shard.unwrap_or(Shard::ALL);
    let mut renderer = frame_renderer(a.renderer, &cfg)?;
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0).with_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
                .expect("valid template"),
        )
    };
    let progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let summary = match a.layout {
        Layout::Gen => generate_with(&cfg, &source, &out, shard, &progress, &mut renderer),
        other => layout::export(&cfg, &source, &out, other, &progress),
    }
    .with_context(|| format!("writing the dataset into {}", out.display()))?;
    bar.finish_and_clear();
    if summary.resumed > 0 {
        println!("resumed: {} frames were already there", summary.resumed);
    }
    println!(
        "{} frames in {:.1} s: {:.0} frames/s; {} on disk in {} ({})",
        summary.written,
        summary.seconds,
        summary.frames_per_second(),
        human_bytes(summary.bytes_on_disk),
        out.display(),
        match a.layout {
            Layout::Gen => summary
                .labels_path
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
            other => format!("{} layout", other.name()),
        }
    );
    Ok(())
}

fn human_bytes(b: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u < units.len() - 1 {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}

fn bench(b: BenchArgs) -> Result<()> {
    let (cfg, source) = build_config(&b.scene, b.frames, 1, false, Layout::Gen)?;
    println!(
        "gen bench: {} ({} triangles), {}x{}, sensor {}, {} frames per figure, {} cores",
        source.name,
        source.triangles.len(),
        cfg.intrinsics.width,
        cfg.intrinsics.height,
        cfg.sensor.name(),
        b.frames,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let gpu = open_gpu(&b.renderer)?;
    print_adapter(&gpu);
    // ms/frame is wall time per frame per thread; cpu ms/frame is the process's CPU time per
    // frame (all threads), which other jobs on a shared machine inflate much less.
    println!(
        "{:<20} {:>8} {:>8} {:>12} {:>12} {:>14}",
        "stage", "renderer", "threads", "frames/s", "ms/frame", "cpu ms/frame"
    );
    for stage in [Stage::Render, Stage::RenderSensor, Stage::RenderSensorPng] {
        for &r in &b.renderer {
            for &t in &b.threads {
                let m = measure_with(&gpu, r, &cfg, &source, stage, b.frames, t)?;
                let fps = m.frames_per_s;
                println!(
                    "{:<20} {:>8} {:>8} {:>12.0} {:>12.3} {:>14}",
                    stage.name(),
                    r.name(),
                    t,
                    fps,
                    1000.0 * t as f64 / fps,
                    m.cpu_ms_per_frame
                        .map_or("-".to_string(), |c| format!("{c:.3}"))
                );
            }
        }
    }
    if b.sweep {
        println!("\nrender only, 1 thread, procedural head:");
        println!(
            "{:>10} {:>12} {:>8} {:>12} {:>12}",
            "triangles", "resolution", "renderer", "frames/s", "ms/frame"
        );
        for (lat, lon) in [(31, 32), (61, 64), (121, 128), (241, 256), (481, 512)] {
            let mut scene_cfg = cfg.clone();
            scene_cfg.meshes = headgen::head::PROCEDURAL_SPEC.into();
            let mut src = HeadSource::load(headgen::head::PROCEDURAL_SPEC, 0..1, 1.0)?;
            let m = headgen::default_head::build_with(0, lat, lon);
            src.set_single_mesh(m);
            for scale in [0.5, 1.0, 2.0] {
                let mut c = scene_cfg.clone();
                c.intrinsics = cfg.intrinsics.scaled(scale);
                for &r in &b.renderer {
                    let fps =
                        measure_with(&gpu, r, &c, &src, Stage::Render, b.frames, 1)?.frames_per_s;
                    println!(
                        "{:>10} {:>12} {:>8} {:>12.0} {:>12.3}",
                        src.triangles.len(),
                        format!("{}x{}", c.intrinsics.width, c.intrinsics.height),
                        r.name(),
                        fps,
                        1000.0 / fps
                    );
                }
            }
        }
    }
    Ok(())
}

/// `--renderer`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum RendererArg {
    Cpu,
    Wgpu,
}

impl RendererArg {
    /// As recorded in config.json.
    fn recorded(self) -> Renderer {
        match self {
            RendererArg::Cpu => Renderer::Cpu,
            RendererArg::Wgpu => Renderer::Wgpu,
        }
    }

    fn name(self) -> &'static str {
        match self {
            RendererArg::Cpu => "cpu",
            RendererArg::Wgpu => "wgpu",
        }
    }
}

#[cfg(not(feature = "wgpu"))]
const NO_WGPU: &str =
    "--renderer wgpu: this gen was built without the `wgpu` cargo feature (it is on by default)";

#[cfg(feature = "wgpu")]
type Gpu = headgen::gpu::GpuContext;
#[cfg(not(feature = "wgpu"))]
type Gpu = std::convert::Infallible;

/// The GPU, when a renderer in `renderers` needs it.
fn open_gpu(renderers: &[RendererArg]) -> Result<Option<Gpu>> {
    if !renderers.contains(&RendererArg::Wgpu) {
        return Ok(None);
    }
    #[cfg(feature = "wgpu")]
    return Ok(Some(
        headgen::gpu::GpuContext::new().context("--renderer wgpu")?,
    ));
    #[cfg(not(feature = "wgpu"))]
    bail!(NO_WGPU)
}

fn print_adapter(gpu: &Option<Gpu>) {
    #[cfg(feature = "wgpu")]
    if let Some(g) = gpu {
        println!("wgpu adapter: {}", g.describe());
    }
    #[cfg(not(feature = "wgpu"))]
    let _ = gpu;
}

fn measure_with(
    gpu: &Option<Gpu>,
    r: RendererArg,
    cfg: &GenConfig,
    source: &HeadSource,
    stage: Stage,
    frames: u64,
    threads: usize,
) -> Result<Measurement> {
    match (r, gpu) {
        (RendererArg::Cpu, _) => Ok(measure_cpu(cfg, source, stage, frames, threads)),
        #[cfg(feature = "wgpu")]
        (RendererArg::Wgpu, Some(ctx)) => Ok(Measurement {
            frames_per_s: headgen::bench::measure_wgpu(ctx, cfg, source, stage, frames, threads)?,
            cpu_ms_per_frame: None,
        }),
        (RendererArg::Wgpu, _) => bail!("--renderer wgpu: no GPU opened"),
    }
}

/// The renderer `gen` writes a dataset with.
fn frame_renderer(r: RendererArg, cfg: &GenConfig) -> Result<FrameRenderer> {
    match r {
        RendererArg::Cpu => Ok(FrameRenderer::Cpu),
        #[cfg(feature = "wgpu")]
        RendererArg::Wgpu => {
            let gpu = headgen::gpu::GpuFrames::new(cfg).context("--renderer wgpu")?;
            eprintln!("rendering on {}", gpu.adapter());
            Ok(FrameRenderer::Wgpu(Box::new(gpu)))
        }
        #[cfg(not(feature = "wgpu"))]
        RendererArg::Wgpu => {
            let _ = cfg;
            bail!(NO_WGPU)
        }
    }
}
