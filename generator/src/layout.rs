//! Writing generated frames in the real datasets' own layouts, so that everything built for
//! Biwi and ICT-3DHP (loaders, `train --finetune biwi`, `eval --dataset ...`) runs end to end on
//! data we can make and ship, not only on datasets users must request.
//!
//! - `biwi`: `NN/depth.cal`, `NN/frame_XXXXX_depth.bin`, `NN/frame_XXXXX_pose.txt`, byte-compatible
//!   with the Biwi Kinect Head Pose database (written by `headpose_realdata::export`). One
//!   sequence per identity: identity `first + i` is sequence `i + 1`, so `--identities A..A+24`
//!   gives the 24 sequences of the real dataset, 11 and 12 being the protocol's test subjects.
//! - `ict3dhp`: `NN/depthAligned/depthXXXXX.png` and `NN/polhemusNorm.csv` for the registered
//!   ICT-3DHP camera; the i-th identity is the i-th of the sequences 02, 04, ..., 20.
//!
//! Frames are the same pure functions of `(config, id)` as in the project's own layout; within a
//! sequence they are numbered in id order. A layout export is written into a hidden sibling
//! folder and renamed into place only when complete, so an interrupted run leaves no
//! half-written dataset under the requested name (the next run clears the leftover and starts
//! again: these exports are evaluation-sized, not resumable).

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::time::Instant;

use headpose_core::Intrinsics;
use headpose_core::dataset::CONFIG_FILE;
use headpose_realdata::export::{BiwiWriter, IctWriter};
use headpose_realdata::ict3dhp::SEQUENCES as ICT_SEQUENCES;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::GenConfig;
use crate::frame::{Renderer, render_frame};
use crate::head::HeadSource;
use crate::writer::{Progress, Summary, WriteError, folder_bytes, io};

/// Frames rendered in parallel before they are written in order (a 640x480 frame is 600 KiB).
const CHUNK: usize = 128;

/// How a dataset folder is laid out on disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// The project's own: `depth/NNNNNN/NNNNNNNNN.png` (16-bit mm) and `labels.jsonl`.
    #[default]
    Gen,
    /// Biwi Kinect Head Pose: `NN/frame_XXXXX_depth.bin` + `frame_XXXXX_pose.txt` + `depth.cal`.
    Biwi,
    /// ICT-3DHP: `NN/depthAligned/depthXXXXX.png` + `NN/polhemusNorm.csv`.
    Ict3dhp,
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Layout::Gen => "gen",
            Layout::Biwi => "biwi",
            Layout::Ict3dhp => "ict3dhp",
        }
    }

    /// The camera a layout implies when none is asked for.
    pub fn default_camera(self) -> headpose_core::CameraPreset {
        match self {
            Layout::Ict3dhp => headpose_core::CameraPreset::Ict3dhp,
            _ => headpose_core::CameraPreset::KinectV1,
        }
    }
}

/// Why a configuration cannot be written in a layout.
pub fn check(cfg: &GenConfig, layout: Layout) -> Result<(), String> {
    let ids = cfg.identities[1].saturating_sub(cfg.identities[0]);
    match layout {
        Layout::Gen => Ok(()),
        Layout::Biwi if ids > 9999 => Err(format!(
            "--layout biwi writes one sequence folder per identity (at most 9999); --identities \
             spans {ids}"
        )),
        Layout::Biwi => Ok(()),
        Layout::Ict3dhp if ids as usize > ICT_SEQUENCES.len() => Err(format!(
            "--layout ict3dhp writes one identity per sequence 02, 04, ..., 20, so at most {} \
             identities; --identities spans {ids} (e.g. --identities 2000..2010)",
            ICT_SEQUENCES.len()
        )),
        Layout::Ict3dhp if cfg.intrinsics != Intrinsics::ICT3DHP => Err(
            "--layout ict3dhp needs the registered ICT-3DHP camera (--camera ict3dhp): the \
             layout carries no calibration file, its readers assume that camera"
                .into(),
        ),
        Layout::Ict3dhp => Ok(()),
    }
}

/// The sequence number of an identity in a layout.
pub fn sequence_of(cfg: &GenConfig, layout: Layout, identity: u32) -> u32 {
    let i = identity - cfg.identities[0];
    match layout {
        Layout::Ict3dhp => ICT_SEQUENCES[i as usize % ICT_SEQUENCES.len()],
        _ => i + 1,
    }
}

/// The `config.json` of a layout export: the generator settings and the layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportConfig {
    pub layout: Layout,
    #[serde(flatten)]
    pub generator: GenConfig,
}

fn real(path: &Path) -> impl FnOnce(headpose_realdata::Error) -> WriteError + '_ {
    move |e| WriteError::Corrupt {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Write all frames of `cfg` into `out` in `layout` (not [`Layout::Gen`]: see
/// [`crate::writer::generate`]).
pub fn export(
    cfg: &GenConfig,
    source: &HeadSource,
    out: &Path,
    layout: Layout,
    progress: Progress,
) -> Result<Summary, WriteError> {
    let start = Instant::now();
    if layout == Layout::Gen {
        return Err(WriteError::Corrupt {
            path: out.to_path_buf(),
            reason: "the project's own layout is written by writer::generate".into(),
        });
    }
    check(cfg, layout).map_err(|reason| WriteError::Corrupt {
        path: out.to_path_buf(),
        reason,
    })?;
    if out.exists() {
        let empty = fs::read_dir(out).map_err(io(out))?.next().is_none();
        if !empty {
            return Err(WriteError::Corrupt {
                path: out.to_path_buf(),
                reason: format!(
                    "already exists and is not empty; a --layout {} export is written whole \
                     (not resumed): remove it or choose a new folder",
                    layout.name()
                ),
            });
        }
    }
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".into());
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(parent).map_err(io(parent))?;
    let tmp = parent.join(format!(".{name}.partial"));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    fs::create_dir_all(&tmp).map_err(io(&tmp))?;

    let total = cfg.count;
    progress(0, total);
    let mut biwi: BTreeMap<u32, BiwiWriter> = BTreeMap::new();
    let mut ict: BTreeMap<u32, IctWriter> = BTreeMap::new();
    let mut frame_no: BTreeMap<u32, u32> = BTreeMap::new();
    let ids: Vec<u64> = (0..total).collect();
    let mut done = 0u64;
    for chunk in ids.chunks(CHUNK) {
        let frames: Vec<_> = chunk
            .par_iter()
            .map_init(
                || Renderer::new(cfg),
                |r, &id| render_frame(cfg, source, id, r),
            )
            .collect();
        for f in frames {
            let seq = sequence_of(cfg, layout, f.label.identity);
            let pose = f.label.pose();
            match layout {
                Layout::Biwi => {
                    let w = match biwi.entry(seq) {
                        std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                        std::collections::btree_map::Entry::Vacant(e) => e.insert(
                            BiwiWriter::create(&tmp, seq, cfg.intrinsics).map_err(real(&tmp))?,
                        ),
                    };
                    let n = frame_no.entry(seq).or_insert(0);
                    w.write_frame(*n, &f.depth, &pose).map_err(real(&tmp))?;
                    *n += 1;
                }
                Layout::Ict3dhp => {
                    let w = match ict.entry(seq) {
                        std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                        std::collections::btree_map::Entry::Vacant(e) => e.insert(
                            IctWriter::create_with(&tmp, seq, cfg.intrinsics)
                                .map_err(real(&tmp))?,
                        ),
                    };
                    w.write_frame(&f.depth, &pose).map_err(real(&tmp))?;
                }
                Layout::Gen => {}
            }
        }
        done += chunk.len() as u64;
        progress(done, total);
    }
    for (_, w) in ict {
        w.finish().map_err(real(&tmp))?;
    }
    let config = ExportConfig {
        layout,
        generator: cfg.clone(),
    };
    let cfg_path = tmp.join(CONFIG_FILE);
    fs::write(
        &cfg_path,
        serde_json::to_string_pretty(&config).expect("config serialises"),
    )
    .map_err(io(&cfg_path))?;
    if out.exists() {
        fs::remove_dir(out).map_err(io(out))?;
    }
    fs::rename(&tmp, out).map_err(io(out))?;
    Ok(Summary {
        written: total,
        resumed: 0,
        seconds: start.elapsed().as_secs_f64(),
        bytes_on_disk: folder_bytes(out),
        labels_path: out.to_path_buf(),
    })
}
