//! `eval`: the paper's metrics of a trained run on dataset folders.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;
use headpose_train::BackendKind;
use headpose_train::cli::eval::Eval;
use headpose_train::combine::Combine;
use headpose_train::protocol::EvalDataset;

/// Evaluate a trained run: MAE ± std per angle (pitch, roll, yaw), geodesic error, share of
/// frames under 5/10/15 degrees, per-frame error plot, error-versus-angle histograms, a JSON
/// report, and Table 1 of the paper with our row.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Run folder written by `train` (uses its best.bpk), or a .bpk file beside a model.json.
    /// Default: the built-in pretrained network (trainer/pretrained/README.md says how it was
    /// trained and what it measures).
    #[arg(long, value_name = "RUN")]
    model: Option<PathBuf>,
    /// Dataset folder written by `gen` to evaluate on (repeat for several; every frame is used).
    #[arg(long = "data", value_name = "DIR", required_unless_present = "dataset")]
    data: Vec<PathBuf>,
    /// A real dataset, with the paper's protocol: `biwi` (test sequences 11 and 12, Table 1) or
    /// `ict3dhp` (all ten sequences, absolute and first-frame-relative metrics, Table 2). The
    /// crop is placed from the ground-truth head centre alone, as in the paper (see
    /// --anchor-passes); angles are Biwi's official ones, R = Rz(roll) Ry(yaw) Rx(pitch).
    #[arg(long, value_enum, requires = "root", conflicts_with = "data")]
    dataset: Option<EvalDataset>,
    /// Root of the --dataset (Biwi: hpdb/ or NN/ sequences or one folder of frames such as the
    /// fixtures; ICT-3DHP: the folder of 02, 04, ..., 20). `gen --layout` folders work too.
    #[arg(long, value_name = "DIR")]
    root: Option<PathBuf>,
    /// Passes over frames whose dataset gives only its own head position (Biwi's labelled
    /// centre, which is not our head-frame origin): the first crops them as if frontal, each
    /// further one where the previous answer puts the origin. No label rotation reaches the
    /// input; 1 keeps the frontal guess.
    #[arg(long, value_name = "N", default_value_t = 3)]
    anchor_passes: usize,
    /// Leave out real frames whose files are missing or corrupt (counted) instead of failing.
    #[arg(long)]
    skip_corrupt: bool,
    /// Folder for report.json and the plots (default: RUN/eval-<name of the first --data>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Use at most N frames of each folder (evenly spaced).
    #[arg(long, value_name = "N")]
    max_frames: Option<usize>,
    /// Average each prediction with the mirrored prediction of the mirrored crop (test-time
    /// augmentation: twice the cost, not in the paper).
    #[arg(long)]
    mirror_average: bool,
    /// Average the predictions of this further run with --model's (repeat for several; each
    /// read with the same crops and mirror average; not in the paper). A run trained with
    /// `train --mirror-prob 1` reads every frame mirrored, so it joins a plain network as a
    /// second opinion whose errors differ (docs/experiments.md).
    #[arg(long, value_name = "RUN")]
    ensemble: Vec<PathBuf>,
    /// Also write crops.csv: every network's answer on every crop of every frame (camera axes,
    /// mirror-averaged where --mirror-average is on), the terms whose mean predictions.csv
    /// holds; for studying other ways of combining them.
    #[arg(long)]
    per_crop: bool,
    /// How the answers of the crops and networks become one prediction: `mean` (of them all), or
    /// `median` (each network's answers at one turn of --roll-average averaged over the
    /// --center-average centres, then the per-angle median of those means: robust to the turned
    /// crops of profile views that scatter far; measured in docs/experiments.md).
    #[arg(long, value_enum, default_value_t = Combine::Mean)]
    combine: Combine,
    /// Average the predictions of nine crops whose centres lie on a 3 x 3 grid MM apart in the
    /// camera's x and y around the head centre (test-time augmentation: nine times the cost,
    /// not in the paper). 2.5 mm, half an input pixel, is what was measured.
    #[arg(long, value_name = "MM", allow_hyphen_values = true)]
    center_average: Option<f64>,
    /// Centre every crop X,Y,Z mm (camera axes) away from the labelled head centre: how much the
    /// error grows when the centre is known only that well (docs/experiments/center_sensitivity.py).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    center_offset: Option<String>,
    /// Also average over three crops whose cameras are turned 0, -DEG and +DEG about the head
    /// centre's ray, each prediction turned back (test-time augmentation: three times the cost,
    /// 27 crops with --center-average's nine; not in the paper).
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    roll_average: Option<f64>,
    /// Turn every crop's camera DEG about the head centre's ray and its prediction back: how
    /// much the error moves when the crop is turned in its own plane.
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    roll: f64,
    #[arg(long, value_enum, default_value_t = BackendKind::Flex)]
    backend: BackendKind,
    #[arg(long)]
    quiet: bool,
}

fn run(a: Args) -> Result<()> {
    headpose_train::cli::eval::run(&Eval {
        model: a.model,
        data: a.data,
        dataset: a.dataset,
        root: a.root,
        anchor_passes: a.anchor_passes,
        skip_corrupt: a.skip_corrupt,
        out: a.out,
        max_frames: a.max_frames,
        mirror_average: a.mirror_average,
        ensemble: a.ensemble,
        per_crop: a.per_crop,
        combine: a.combine,
        center_average: a.center_average,
        center_offset: a.center_offset,
        roll_average: a.roll_average,
        roll: a.roll,
        backend: a.backend,
        quiet: a.quiet,
    })
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("eval: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
