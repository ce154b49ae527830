//! Where frames come from: generated folders and the real datasets, opened into labels and a
//! reader of their depth.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use headpose_core::{Dataset, DepthImage, FrameLabel};
use headpose_realdata::biwi::{BiwiDataset, BiwiOptions, Skipped};
use headpose_realdata::ict3dhp::{IctDataset, IctOptions};
use serde::{Deserialize, Serialize};

/// Where frames come from: a `gen` folder, or a real dataset (or generated data written in
/// its layout by `gen --layout`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Source {
    /// A dataset folder written by `gen` (labels + 16-bit PNG depth).
    Generated(PathBuf),
    /// Biwi Kinect Head Pose (`hpdb/NN/`, `faces_0/NN/`, `NN/`, or one folder of frames);
    /// `sequences: None` = all present.
    Biwi {
        biwi: PathBuf,
        sequences: Option<Vec<u32>>,
    },
    /// ICT-3DHP (`NN/depthAligned/`, `NN/polhemusNorm.csv`).
    Ict3dhp {
        ict3dhp: PathBuf,
        sequences: Option<Vec<u32>>,
    },
}

impl Source {
    pub fn root(&self) -> &Path {
        match self {
            Source::Generated(p) => p,
            Source::Biwi { biwi, .. } => biwi,
            Source::Ict3dhp { ict3dhp, .. } => ict3dhp,
        }
    }

    /// The same source with its root made absolute (what a run records to recognise its data).
    pub fn canonical(&self) -> Source {
        let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        match self {
            Source::Generated(p) => Source::Generated(abs(p)),
            Source::Biwi { biwi, sequences } => Source::Biwi {
                biwi: abs(biwi),
                sequences: sequences.clone(),
            },
            Source::Ict3dhp { ict3dhp, sequences } => Source::Ict3dhp {
                ict3dhp: abs(ict3dhp),
                sequences: sequences.clone(),
            },
        }
    }

    /// Open the source: its frames' labels and a way to read their depth.
    pub fn open(&self, skip_corrupt: bool) -> Result<Opened> {
        Ok(match self {
            Source::Generated(dir) => {
                if !dir.is_dir() {
                    bail!("dataset folder {} does not exist", dir.display());
                }
                let ds = Dataset::open(dir)
                    .with_context(|| format!("opening dataset {}", dir.display()))?;
                Opened {
                    labels: ds.labels.clone(),
                    skipped: Vec::new(),
                    notes: head_frame_note(&ds).into_iter().collect(),
                    report_frame: glam::DMat3::IDENTITY,
                    reader: Reader::Generated(ds),
                }
            }
            Source::Biwi { biwi, sequences } => {
                let opts = BiwiOptions {
                    skip_corrupt,
                    sequences: sequences.clone(),
                    ..BiwiOptions::default()
                };
                let ds = BiwiDataset::open_with(biwi, &opts)
                    .with_context(|| format!("opening the Biwi dataset at {}", biwi.display()))?;
                Opened {
                    labels: ds.labels(),
                    skipped: ds.skipped.clone(),
                    notes: vec![ds.ground_truth_note()],
                    report_frame: headpose_core::biwi_head_frame().rotation,
                    reader: Reader::Biwi(ds),
                }
            }
            Source::Ict3dhp { ict3dhp, sequences } => {
                let opts = IctOptions {
                    skip_corrupt,
                    sequences: sequences.clone(),
                    ..IctOptions::default()
                };
                let ds = IctDataset::open_with(ict3dhp, &opts).with_context(|| {
                    format!("opening the ICT-3DHP dataset at {}", ict3dhp.display())
                })?;
                Opened {
                    labels: ds.labels(),
                    skipped: ds.skipped.clone(),
                    notes: ds.notes.clone(),
                    report_frame: glam::DMat3::IDENTITY,
                    reader: Reader::Ict3dhp(ds),
                }
            }
        })
    }
}

impl From<PathBuf> for Source {
    fn from(p: PathBuf) -> Source {
        Source::Generated(p)
    }
}

/// A note for ICT datasets written before `gen` recorded its head-frame fit: their
/// persons were fitted on the whole skin, so their labels differ from today's folders' by a
/// degree or two per person, and the two should not be mixed in one training set.
pub(super) fn head_frame_note(ds: &Dataset) -> Option<String> {
    let fit = ds.head_frame_fit()?;
    let today = headpose_core::dataset::HeadFrameFit::default();
    (fit != today).then(|| {
        format!(
            "ICT persons fitted on the {fit} (a folder written before gen recorded its \
             head-frame fit); today's gen fits the {today}, so the two kinds of folder label the \
             same head pose differently"
        )
    })
}

/// Reads the depth of a source's frames.
#[derive(Debug)]
pub enum Reader {
    Generated(Dataset),
    Biwi(BiwiDataset),
    Ict3dhp(IctDataset),
}

impl Reader {
    pub fn load_depth(&self, label: &FrameLabel) -> Result<DepthImage> {
        Ok(match self {
            Reader::Generated(ds) => ds.load_depth(label)?,
            Reader::Biwi(ds) => ds.load_depth(label)?,
            Reader::Ict3dhp(ds) => ds.load_depth(label)?,
        })
    }
}

/// An opened [`Source`].
#[derive(Debug)]
pub struct Opened {
    pub labels: Vec<FrameLabel>,
    /// Files left out while opening (with `skip_corrupt`).
    pub skipped: Vec<Skipped>,
    /// What the loader wants the user to know (missing sequences, naming found).
    pub notes: Vec<String>,
    /// The rotation from the dataset's head frame into ours (identity: the same frame).
    pub report_frame: glam::DMat3,
    pub reader: Reader,
}
