//! `predict`: head pose of one depth frame, with an overlay image.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;
use headpose_train::BackendKind;
use headpose_train::cli::predict::Predict;
use headpose_train::combine::Combine;
use headpose_train::engine::Engine;

/// Predict pitch, yaw and roll (degrees, Biwi's official convention: R = Rz(roll) Ry(yaw)
/// Rx(pitch)) of the head in a 16-bit depth PNG (millimetres), given its centre, or in a Biwi
/// frame (placed from its labelled centre).
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Run folder written by `train` (uses its best.bpk), or a .bpk file beside a model.json.
    /// Default: the built-in pretrained network (trainer/pretrained/README.md says how it was
    /// trained and what it measures); with --bench, random weights.
    #[arg(long, value_name = "RUN")]
    model: Option<PathBuf>,
    /// 16-bit grayscale depth PNG in millimetres (0 = no data), or a Biwi
    /// frame_XXXXX_depth.bin (its depth.cal gives the camera; its pose.txt or pose.bin the
    /// ground truth, compared with the prediction, and the head centre unless one is given).
    /// Optional with --bench (a synthetic sphere at 1 m then).
    #[arg(long, value_name = "FILE.png", required_unless_present = "bench")]
    depth: Option<PathBuf>,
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
    /// Forward pass: `fast` (the CPU engine of `headpose_train::infer`, the default with
    /// `--backend flex`: burn's outputs, ~9x faster at batch 1 as measured in docs/BENCHMARKS.md)
    /// or `burn` (burn's forward on --backend, the default on GPU backends).
    #[arg(long, value_enum)]
    engine: Option<Engine>,
    /// Average the prediction with the mirrored prediction of the mirrored crop (test-time
    /// augmentation: twice the cost, not in the paper).
    #[arg(long)]
    mirror_average: bool,
    /// Average with the prediction of this further run (repeat for several; see
    /// `eval --ensemble`; not in the paper).
    #[arg(long, value_name = "RUN")]
    ensemble: Vec<PathBuf>,
    /// How the answers of the crops and networks become one prediction: `mean` or `median`, as
    /// `eval --combine` (`headpose_train::combine`).
    #[arg(long, value_enum, default_value_t = Combine::Mean)]
    combine: Combine,
    /// Average the predictions of nine crops whose centres lie on a 3 x 3 grid MM apart in the
    /// camera's x and y around the head centre (test-time augmentation: nine times the cost,
    /// not in the paper; see `eval --center-average`).
    #[arg(long, value_name = "MM", allow_hyphen_values = true)]
    center_average: Option<f64>,
    /// Also average over crops whose cameras are turned 0, -DEG and +DEG about the head
    /// centre's ray, each prediction turned back (test-time augmentation, not in the paper;
    /// see `eval --roll-average`).
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    roll_average: Option<f64>,
    /// Measure instead of predicting: fast engine vs burn on --backend, batch 1 (this thread),
    /// batch 64 (the rayon pool: set RAYON_NUM_THREADS) and end to end (crop + normalise +
    /// forward), medians of N repetitions. With --json one JSON object, else a table and
    /// `RESULT<TAB>key<TAB>value` lines.
    #[arg(long, value_name = "N")]
    bench: Option<usize>,
    /// On a Biwi frame without --center: passes that place the crop from the labelled centre,
    /// the first as if frontal, each further one where the previous answer puts the
    /// head-frame origin (as `eval --anchor-passes`).
    #[arg(long, value_name = "N", default_value_t = 3)]
    anchor_passes: usize,
}

fn run(a: Args) -> Result<()> {
    headpose_train::cli::predict::run(&Predict {
        model: a.model,
        depth: a.depth,
        center: a.center,
        center_px: a.center_px,
        camera: a.camera,
        overlay: a.overlay,
        json: a.json,
        backend: a.backend,
        engine: a.engine,
        mirror_average: a.mirror_average,
        ensemble: a.ensemble,
        combine: a.combine,
        center_average: a.center_average,
        roll_average: a.roll_average,
        bench: a.bench,
        anchor_passes: a.anchor_passes,
    })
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
