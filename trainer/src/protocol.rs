//! The paper's evaluation protocols on the real datasets (datasets.md §1.8, §2, §3): which
//! frames are evaluated, the ICT-3DHP authors' first-frame-relative metric, and the published
//! rows of Tables 1 and 2 printed beside ours.

use std::path::Path;

use anyhow::{Context, Result};
use headpose_core::{Convention, EulerDeg};
use headpose_realdata::biwi::{BiwiDataset, BiwiLayout};
use headpose_realdata::ict3dhp::relative_euler;
use serde::{Deserialize, Serialize};

use crate::data::{FrameMeta, Source};
use crate::metrics::{MeanStd, Metrics, metrics};

/// A real dataset `eval --dataset` knows the protocol of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum EvalDataset {
    /// Biwi Kinect Head Pose: test sequences 11 and 12 (Table 1).
    Biwi,
    /// ICT-3DHP: all ten sequences, cross-dataset (Table 2).
    Ict3dhp,
}

/// What to evaluate and how to present it.
#[derive(Debug, Clone)]
pub struct Protocol {
    pub dataset: EvalDataset,
    pub sources: Vec<Source>,
    /// One line on which frames these are, for the report and the table's caption.
    pub description: String,
    /// Whether the frames are exactly the paper's test set (else the table says so).
    pub paper_protocol: bool,
}

/// The Biwi test set: sequences 11 and 12 with the crop at the ground-truth head centre. A
/// folder without them (the fixture frames, one sequence) is evaluated whole, and says so.
pub fn biwi(root: &Path) -> Result<Protocol> {
    let ds = BiwiDataset::open(root)
        .with_context(|| format!("opening the Biwi dataset at {}", root.display()))?;
    let split = ds.protocol_split();
    Ok(
        if !split.test.is_empty() && ds.layout == BiwiLayout::Sequences {
            let n = ds.frames_of(&split.test).count();
            Protocol {
                dataset: EvalDataset::Biwi,
                sources: vec![Source::Biwi {
                    biwi: root.to_path_buf(),
                    sequences: Some(split.test.clone()),
                }],
                description: format!(
                    "Biwi test sequences {:?} ({n} frames) of {}",
                    split.test,
                    root.display()
                ),
                paper_protocol: split.test == [11, 12],
            }
        } else {
            Protocol {
                dataset: EvalDataset::Biwi,
                sources: vec![Source::Biwi {
                    biwi: root.to_path_buf(),
                    sequences: None,
                }],
                description: format!(
                    "all {} frames of {} (no test sequence 11 or 12 there: not the paper's protocol)",
                    ds.len(),
                    root.display()
                ),
                paper_protocol: false,
            }
        },
    )
}

/// ICT-3DHP: every sequence present (the paper trains nothing on it).
pub fn ict3dhp(root: &Path) -> Result<Protocol> {
    Ok(Protocol {
        dataset: EvalDataset::Ict3dhp,
        sources: vec![Source::Ict3dhp {
            ict3dhp: root.to_path_buf(),
            sequences: None,
        }],
        description: format!("all ICT-3DHP sequences of {}", root.display()),
        paper_protocol: true,
    })
}

pub fn open(dataset: EvalDataset, root: &Path) -> Result<Protocol> {
    match dataset {
        EvalDataset::Biwi => biwi(root),
        EvalDataset::Ict3dhp => ict3dhp(root),
    }
}

/// The ICT-3DHP authors' metric: per sequence (frames of one identity, in id order), ground
/// truth and prediction re-expressed relative to their first frame (`R0^T Rt`), then the
/// per-angle errors over all frames of all sequences. `pred` as reported
/// ([`Convention::REPORTED`]), the truth from `meta` (internal angles).
pub fn first_frame_relative(meta: &[FrameMeta], pred: &[[f64; 3]]) -> Metrics {
    let mut order: Vec<usize> = (0..meta.len()).collect();
    order.sort_by_key(|&i| (meta[i].dataset, meta[i].identity, meta[i].id));
    let reported = |a: [f64; 3]| Convention::REPORTED.to_matrix(EulerDeg::new(a[0], a[1], a[2]));
    let rot = |a: [f64; 3]| Convention::PROJECT.to_matrix(EulerDeg::new(a[0], a[1], a[2]));
    let (mut rel_pred, mut rel_true) = (Vec::new(), Vec::new());
    for seq in order.chunk_by(|&a, &b| {
        (meta[a].dataset, meta[a].identity) == (meta[b].dataset, meta[b].identity)
    }) {
        let p: Vec<_> = seq.iter().map(|&i| reported(pred[i])).collect();
        let t: Vec<_> = seq
            .iter()
            .map(|&i| rot(meta[i].angles.map(f64::from)))
            .collect();
        let as_arr = |e: EulerDeg| [e.pitch, e.yaw, e.roll];
        rel_pred.extend(relative_euler(&p).into_iter().map(as_arr));
        rel_true.extend(relative_euler(&t).into_iter().map(as_arr));
    }
    metrics(&rel_pred, &rel_true)
}

/// A published row: method, input, pitch, roll, yaw (as printed in the paper).
pub type Row = (
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
);

/// Table 1 of the paper, Biwi (datasets.md §3).
pub const TABLE1: &[Row] = &[
    (
        "Saeed & Al-Hamadi 2015",
        "RGB+D",
        "5.0 ± 5.8",
        "4.3 ± 4.6",
        "3.9 ± 4.2",
    ),
    (
        "Fanelli et al. 2011",
        "depth",
        "8.5 ± 9.9",
        "7.9 ± 8.3",
        "8.9 ± 13.0",
    ),
    (
        "Yang et al. 2012",
        "RGB+D",
        "9.1 ± 7.4",
        "7.4 ± 4.9",
        "8.9 ± 8.2",
    ),
    ("Baltrušaitis et al. 2012", "RGB+D", "5.1", "11.2", "6.29"),
    (
        "Papazov et al. 2015",
        "depth",
        "3.0 ± 9.6",
        "2.5 ± 7.4",
        "3.8 ± 16.0",
    ),
    (
        "Venturelli 2017, single",
        "depth",
        "2.8 ± 3.2",
        "2.3 ± 2.9",
        "3.6 ± 4.1",
    ),
    (
        "Venturelli 2017, Siamese",
        "depth",
        "2.3 ± 2.7",
        "2.1 ± 2.2",
        "2.8 ± 3.3",
    ),
];

/// Table 2 of the paper, ICT-3DHP (datasets.md §3).
pub const TABLE2: &[Row] = &[
    (
        "Saeed & Al-Hamadi 2015",
        "RGB+D",
        "4.9 ± 5.3",
        "4.4 ± 4.6",
        "5.1 ± 5.4",
    ),
    (
        "Fanelli et al. 2011 (via Crabbe)",
        "depth",
        "5.9 ± 6.3",
        "–",
        "6.3 ± 6.9",
    ),
    ("Baltrušaitis et al. 2012", "RGB+D", "7.06", "10.48", "6.90"),
    (
        "Venturelli 2017, single",
        "depth",
        "5.5 ± 6.5",
        "4.9 ± 5.0",
        "10.8 ± 11.0",
    ),
    (
        "Venturelli 2017, Siamese",
        "depth",
        "4.5 ± 4.6",
        "4.4 ± 4.5",
        "9.8 ± 10.1",
    ),
];

/// The layout of the paper's tables: published rows, then ours, then a caption naming the
/// frames, the Euler convention and the geodesic error of our rows.
pub fn paper_table(published: &[Row], ours: &[(String, &Metrics)], caption: &str) -> String {
    let mut s = format!(
        "{:<34} {:<6} {:>14} {:>14} {:>14} {:>14}\n",
        "method", "input", "pitch", "roll", "yaw", "geodesic"
    );
    s.push_str(&format!("{}\n", "-".repeat(101)));
    for (m, i, p, r, y) in published {
        s.push_str(&format!(
            "{m:<34} {i:<6} {p:>14} {r:>14} {y:>14} {:>14}\n",
            "–"
        ));
    }
    let f = |v: &MeanStd| format!("{:.2} ± {:.2}", v.mean, v.std);
    for (name, m) in ours {
        s.push_str(&format!(
            "{:<34} {:<6} {:>14} {:>14} {:>14} {:>14}\n",
            name,
            "depth",
            f(&m.pitch),
            f(&m.roll),
            f(&m.yaw),
            f(&m.geodesic)
        ));
    }
    s.push_str(caption);
    s.push_str(&format!(
        "\nangles: {}; MAE ± std in degrees; geodesic = angle of R_pred^T R_true\n",
        Convention::REPORTED.describe()
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(identity: u32, id: u64, angles: [f32; 3]) -> FrameMeta {
        FrameMeta {
            dataset: 0,
            id,
            identity,
            angles,
            center_offset_mm: 0.0,
            ray: [0.0; 2],
        }
    }

    #[test]
    fn relative_metric_forgives_a_constant_offset_per_sequence() {
        // Predictions off by a constant rotation within each sequence: the absolute error is
        // large, the first-frame-relative error is ~0 for a pure yaw offset on yaw motion.
        let mut m = Vec::new();
        let mut pred = Vec::new();
        for (seq, off) in [(2u32, 12.0), (4, -7.0)] {
            for k in 0..5 {
                let yaw = 10.0 * k as f32 - 20.0;
                m.push(meta(
                    2000 + seq,
                    seq as u64 * 1_000_000 + k,
                    [0.0, yaw, 0.0],
                ));
                pred.push([0.0, yaw as f64 + off, 0.0]);
            }
        }
        let truth: Vec<[f64; 3]> = m.iter().map(|x| x.angles.map(f64::from)).collect();
        let abs = metrics(&pred, &truth);
        assert!(abs.yaw.mean > 9.0, "{abs:?}");
        let rel = first_frame_relative(&m, &pred);
        assert!(rel.yaw.mean < 1e-6, "{rel:?}");
        assert!(rel.pitch.mean < 1e-6 && rel.roll.mean < 1e-6, "{rel:?}");
        assert_eq!(rel.frames, 10);
    }

    #[test]
    fn relative_metric_sees_errors_that_vary_within_a_sequence() {
        let m: Vec<FrameMeta> = (0..4).map(|k| meta(2002, k, [0.0, 0.0, 0.0])).collect();
        let pred: Vec<[f64; 3]> = (0..4).map(|k| [5.0 * k as f64, 0.0, 0.0]).collect();
        let rel = first_frame_relative(&m, &pred);
        // Relative pitch errors 0, 5, 10, 15.
        assert!((rel.pitch.mean - 7.5).abs() < 1e-6, "{rel:?}");
    }

    #[test]
    fn tables_hold_the_published_rows_and_ours() {
        let truth = vec![[1.0, 2.0, 3.0]; 3];
        let m = metrics(&truth, &truth);
        let t = paper_table(TABLE2, &[("ours".into(), &m)], "caption line");
        assert!(t.contains("9.8 ± 10.1"), "{t}");
        assert!(t.contains("ours") && t.contains("0.00 ± 0.00"), "{t}");
        assert!(
            t.contains("caption line") && t.contains("Rz(roll) Ry(yaw) Rx(pitch)"),
            "{t}"
        );
    }
}
