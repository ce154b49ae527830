//! Reading a generated dataset folder: `config.json`, `labels.jsonl` (or one
//! `labels-IIIII-of-NNNNN.jsonl` per shard) and the depth PNGs they name.

use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};

use crate::depth::DepthImage;
use crate::error::{Error, Result};
use crate::label::FrameLabel;

/// Name of the labels file of an unsharded run.
pub const LABELS_FILE: &str = "labels.jsonl";
/// Name of the generator config written beside every dataset.
pub const CONFIG_FILE: &str = "config.json";

/// File name of the labels of shard `index` (0-based) of `count`.
pub fn shard_labels_file(index: u32, count: u32) -> String {
    if count <= 1 {
        LABELS_FILE.to_string()
    } else {
        format!("labels-{:05}-of-{:05}.jsonl", index, count)
    }
}

/// Relative path of frame `id`'s depth PNG (1,000 frames a folder keeps directories listable).
pub fn frame_file(id: u64) -> String {
    format!("depth/{:06}/{:09}.png", id / 1000, id)
}

/// How `gen` fitted each ICT person's head frame, and so what its pose labels mean (the
/// `head_frame` of `config.json`; see the generator's `IctModel::sample_person`). Meshes other
/// than the ICT model are not refitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeadFrameFit {
    /// The narrow face (ICT vertices 0-6705): what `gen` writes.
    #[default]
    NarrowFace,
    /// The whole skin (face, scalp, neck stub, sockets): folders written before `gen` recorded
    /// its head-frame fit, whose `config.json` has no `head_frame`.
    WholeSkin,
}

impl HeadFrameFit {
    /// What a `config.json` without the field means.
    pub fn before_recorded() -> HeadFrameFit {
        HeadFrameFit::WholeSkin
    }
}

impl std::fmt::Display for HeadFrameFit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            HeadFrameFit::NarrowFace => "narrow face",
            HeadFrameFit::WholeSkin => "whole skin",
        })
    }
}

/// A dataset folder with its labels, sorted by frame id.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub labels: Vec<FrameLabel>,
    pub config: Option<serde_json::Value>,
}

impl Dataset {
    /// Open a folder written by `gen`, merging the labels of all shards found in it.
    pub fn open(root: impl AsRef<Path>) -> Result<Dataset> {
        let root = root.as_ref().to_path_buf();
        let bad = |reason: String| Error::BadDataset {
            path: root.clone(),
            reason,
        };
        let entries = std::fs::read_dir(&root).map_err(|e| Error::io(&root, e))?;
        let mut files: Vec<PathBuf> = Vec::new();
        for e in entries {
            let e = e.map_err(|e| Error::io(&root, e))?;
            let name = e.file_name().to_string_lossy().to_string();
            if name == LABELS_FILE || (name.starts_with("labels-") && name.ends_with(".jsonl")) {
                files.push(e.path());
            }
        }
        files.sort();
        if files.is_empty() {
            return Err(bad(format!(
                "no {LABELS_FILE} (or labels-*-of-*.jsonl) here: is this a dataset written by `gen`?"
            )));
        }
        let mut by_id: BTreeMap<u64, FrameLabel> = BTreeMap::new();
        for f in &files {
            for label in read_labels(f)? {
                if let Some(prev) = by_id.insert(label.id, label) {
                    return Err(bad(format!(
                        "frame {} is labelled twice ({}): remove the duplicate labels file",
                        prev.id,
                        f.display()
                    )));
                }
            }
        }
        let config_path = root.join(CONFIG_FILE);
        let config = match std::fs::read(&config_path) {
            Ok(b) => Some(serde_json::from_slice(&b).map_err(|e| Error::BadDataset {
                path: config_path.clone(),
                reason: e.to_string(),
            })?),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(Error::io(config_path, e)),
        };
        Ok(Dataset {
            root,
            labels: by_id.into_values().collect(),
            config,
        })
    }

    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// The head-frame fit of a folder of ICT persons (`None` without a config or ICT frames);
    /// an unreadable `head_frame` reads as unrecorded.
    pub fn head_frame_fit(&self) -> Option<HeadFrameFit> {
        let cfg = self.config.as_ref()?;
        if !self.labels.iter().any(|l| l.mesh.starts_with("ict:")) {
            return None;
        }
        Some(
            cfg.get("head_frame")
                .and_then(|v| serde_json::from_value(v.clone()).ok())
                .unwrap_or_else(HeadFrameFit::before_recorded),
        )
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    pub fn depth_path(&self, label: &FrameLabel) -> PathBuf {
        self.root.join(&label.file)
    }

    /// Decode the depth image of a frame.
    pub fn load_depth(&self, label: &FrameLabel) -> Result<DepthImage> {
        let img = DepthImage::read_png(&self.depth_path(label))?;
        let k = &label.intrinsics;
        if img.width != k.width || img.height != k.height {
            return Err(Error::BadDataset {
                path: self.depth_path(label),
                reason: format!(
                    "image is {}x{} but its label says {}x{}",
                    img.width, img.height, k.width, k.height
                ),
            });
        }
        Ok(img)
    }
}

/// Read every complete record of a labels file. A torn last line (an interrupted run) is an
/// error here; the generator's resume logic truncates it before appending.
pub fn read_labels(path: &Path) -> Result<Vec<FrameLabel>> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(f).lines().enumerate() {
        let line = line.map_err(|e| Error::io(path, e))?;
        if line.trim().is_empty() {
            continue;
        }
        let label: FrameLabel = serde_json::from_str(&line).map_err(|e| Error::BadLabel {
            path: path.into(),
            line: i + 1,
            reason: e.to_string(),
        })?;
        out.push(label);
    }
    Ok(out)
}
