//! Writing a dataset folder: deterministic, shardable, resumable.
//!
//! - Frame `id` is a pure function of `(config, id)`, so thread count, sharding and resuming
//!   cannot change any byte of it.
//! - Shard `i/n` writes the frames with `id % n == i` and its own labels file
//!   (`labels-IIIII-of-NNNNN.jsonl`); the dataset reader merges them, so the shards of a run
//!   together hold exactly the frames and labels of the unsharded run.
//! - Frames are written in chunks: images first (to a temporary name, then renamed), labels
//!   after, in id order. A label therefore only exists for a complete image, and an interrupted
//!   run leaves a labels file whose complete lines are a prefix of the shard's frames; the next
//!   run drops a torn last line, skips what is labelled and continues.

use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use headpose_core::FrameLabel;
use headpose_core::dataset::{CONFIG_FILE, shard_labels_file};
use headpose_core::depth::PngSpeed;
use rayon::prelude::*;

use crate::config::{GenConfig, HeadFrameFit};
use crate::frame::{Frame, Renderer, render_frame};
use crate::head::HeadSource;

/// Frames rendered in parallel between two label flushes.
const CHUNK: usize = 512;

#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{0} already holds a dataset generated with different settings (see its config.json); \
         use a new folder, or the same settings to resume"
    )]
    ConfigMismatch(PathBuf),
    #[error(
        "{path} holds a dataset whose persons' head frames were fitted on the {old}, and this gen \
         fits them on the {new}: the labels would mean two things. Use a new folder"
    )]
    HeadFrameMismatch {
        path: PathBuf,
        old: HeadFrameFit,
        new: HeadFrameFit,
    },
    #[error("{path}: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("invalid shard {0}: expected I/N with 0 <= I < N")]
    BadShard(String),
    #[cfg(feature = "wgpu")]
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}

/// Which renderer draws the frames (the sensor model always runs on the CPU).
#[derive(Debug)]
pub enum FrameRenderer {
    /// The CPU rasteriser ([`crate::raster`]), one per worker thread.
    Cpu,
    /// The wgpu renderer, in batches (`gen --renderer wgpu`).
    #[cfg(feature = "wgpu")]
    Wgpu(Box<crate::gpu::GpuFrames>),
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> WriteError + '_ {
    move |source| WriteError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Which part of the frames this process writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    pub fn ids(&self, total: u64) -> impl Iterator<Item = u64> + '_ {
        (self.index as u64..total).step_by(self.count as usize)
    }
}

impl std::str::FromStr for Shard {
    type Err = WriteError;
    fn from_str(s: &str) -> Result<Self, WriteError> {
        let bad = || WriteError::BadShard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct Summary {
    pub written: u64,
    pub resumed: u64,
    pub seconds: f64,
    pub bytes_on_disk: u64,
    pub labels_path: PathBuf,
}

impl Summary {
    pub fn frames_per_second(&self) -> f64 {
        self.written as f64 / self.seconds.max(1e-9)
    }
}

/// Called after each chunk with (frames done in this shard, frames of this shard).
pub type Progress<'a> = &'a (dyn Fn(u64, u64) + Sync);

/// Generate (or resume) the frames of `shard` into `out`.
pub fn generate(
    cfg: &GenConfig,
    source: &HeadSource,
    out: &Path,
    shard: Shard,
    progress: Progress,
) -> Result<Summary, WriteError> {
    generate_with(cfg, source, out, shard, progress, &mut FrameRenderer::Cpu)
}

/// [`generate`] with a choice of renderer.
pub fn generate_with(
    cfg: &GenConfig,
    source: &HeadSource,
    out: &Path,
    shard: Shard,
    progress: Progress,
    renderer: &mut FrameRenderer,
) -> Result<Summary, WriteError> {
    let start = Instant::now();
    fs::create_dir_all(out).map_err(io(out))?;
    write_config(cfg, out)?;
    let labels_path = out.join(shard_labels_file(shard.index, shard.count));
    let ids: Vec<u64> = shard.ids(cfg.count).collect();
    let done = resume_point(&labels_path, &ids)?;
    let mut labels = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&labels_path)
        .map_err(io(&labels_path))?;
    progress(done as u64, ids.len() as u64);
    let mut finished = done;
    for chunk in ids[done..].chunks(CHUNK) {
        let dirs: std::collections::BTreeSet<PathBuf> = chunk
            .iter()
            .map(|&id| {
                out.join(headpose_core::dataset::frame_file(id))
                    .parent()
                    .unwrap()
                    .to_path_buf()
            })
            .collect();
        for d in dirs {
            fs::create_dir_all(&d).map_err(io(&d))?;
        }
        let written: Vec<Result<FrameLabel, WriteError>> = match renderer {
            FrameRenderer::Cpu => chunk
                .par_iter()
                .map_init(
                    || Renderer::new(cfg),
                    |r, &id| write_frame(cfg, out, render_frame(cfg, source, id, r)),
                )
                .collect(),
            #[cfg(feature = "wgpu")]
            FrameRenderer::Wgpu(gpu) => {
                let mut all = Vec::with_capacity(chunk.len());
                for ids in chunk.chunks(gpu.batch()) {
                    let frames = gpu.render_frames(cfg, source, ids)?;
                    all.par_extend(frames.into_par_iter().map(|f| write_frame(cfg, out, f)));
                }
                all
            }
        };
        let mut text = String::new();
        for w in written {
            let label = w?;
            text.push_str(&serde_json::to_string(&label).expect("labels serialise"));
            text.push('\n');
        }
        labels
            .write_all(text.as_bytes())
            .map_err(io(&labels_path))?;
        labels.flush().map_err(io(&labels_path))?;
        finished += chunk.len();
        progress(finished as u64, ids.len() as u64);
    }
    labels.sync_all().map_err(io(&labels_path))?;
    let bytes_on_disk = folder_bytes(out);
    Ok(Summary {
        written: (ids.len() - done) as u64,
        resumed: done as u64,
        seconds: start.elapsed().as_secs_f64(),
        bytes_on_disk,
        labels_path,
    })
}

/// Write one frame's PNG (and EXR); returns its label.
fn write_frame(cfg: &GenConfig, out: &Path, frame: Frame) -> Result<FrameLabel, WriteError> {
    let png = frame.depth.to_png_bytes(PngSpeed::Fast);
    write_atomic(&out.join(&frame.label.file), &png)?;
    if let (Some(ideal), Some(exr)) = (&frame.ideal, &frame.label.exr) {
        let k = &cfg.intrinsics;
        write_exr(&out.join(exr), k.width as usize, k.height as usize, ideal)?;
    }
    Ok(frame.label)
}

/// Write `config.json`, or check that the one present allows resuming.
fn write_config(cfg: &GenConfig, out: &Path) -> Result<(), WriteError> {
    let path = out.join(CONFIG_FILE);
    if let Ok(bytes) = fs::read(&path) {
        let old: GenConfig = serde_json::from_slice(&bytes).map_err(|e| WriteError::Corrupt {
            path: path.clone(),
            reason: format!("unreadable generator config ({e}); remove it or use a new folder"),
        })?;
        if old.head_frame != cfg.head_frame {
            return Err(WriteError::HeadFrameMismatch {
                path: out.to_path_buf(),
                old: old.head_frame,
                new: cfg.head_frame,
            });
        }
        if !old.compatible(cfg) {
            return Err(WriteError::ConfigMismatch(out.to_path_buf()));
        }
        if old.count >= cfg.count {
            return Ok(());
        }
    }
    let text = serde_json::to_string_pretty(cfg).expect("config serialises");
    write_atomic(&path, text.as_bytes())
}

/// How many of `ids` the labels file already covers. Drops a torn last line; refuses a file
/// whose records do not match the expected frame sequence.
fn resume_point(path: &Path, ids: &[u64]) -> Result<usize, WriteError> {
    let Ok(f) = File::open(path) else {
        return Ok(0);
    };
    let mut reader = BufReader::new(f);
    let mut good_bytes = 0u64;
    let mut n = 0usize;
    let mut line = String::new();
    loop {
        line.clear();
        let read = reader.read_line(&mut line).map_err(io(path))?;
        if read == 0 || !line.ends_with('\n') {
            break;
        }
        let Ok(label) = serde_json::from_str::<FrameLabel>(&line) else {
            break;
        };
        if ids.get(n) != Some(&label.id) {
            return Err(WriteError::Corrupt {
                path: path.into(),
                reason: format!(
                    "record {} is frame {}, expected {:?}: this labels file was not written by these settings",
                    n + 1,
                    label.id,
                    ids.get(n)
                ),
            });
        }
        good_bytes += read as u64;
        n += 1;
    }
    let len = fs::metadata(path).map_err(io(path))?.len();
    if len != good_bytes {
        let mut f = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(io(path))?;
        f.set_len(good_bytes).map_err(io(path))?;
        f.seek(SeekFrom::End(0)).map_err(io(path))?;
    }
    Ok(n)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    headpose_core::files::write_atomic(path, bytes).map_err(io(path))
}

fn write_exr(path: &Path, w: usize, h: usize, depth: &[f32]) -> Result<(), WriteError> {
    use exr::prelude::*;
    let tmp = headpose_core::files::temporary_name(path);
    let channel = SpecificChannels::build()
        .with_channel("Z")
        .with_pixel_fn(|p: Vec2<usize>| (depth[p.1 * w + p.0],));
    let image = Image::from_channels((w, h), channel);
    image
        .write()
        .non_parallel()
        .to_file(&tmp)
        .map_err(|e| WriteError::Io {
            path: tmp.clone(),
            source: std::io::Error::other(e.to_string()),
        })?;
    fs::rename(&tmp, path).map_err(io(path))
}

/// Total size of the files under a folder.
pub fn folder_bytes(dir: &Path) -> u64 {
    let mut total = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = fs::read_dir(&d) else { continue };
        for e in rd.flatten() {
            match e.file_type() {
                Ok(t) if t.is_dir() => stack.push(e.path()),
                Ok(_) => total += e.metadata().map(|m| m.len()).unwrap_or(0),
                Err(_) => {}
            }
        }
    }
    total
}
