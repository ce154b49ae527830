//! A Biwi dataset folder: sequences, frames enumerated from the files present, per-sequence
//! `depth.cal`, ground truth read from `pose.txt` (or `pose.bin`), the evaluation protocol.

use std::path::{Path, PathBuf};

use headpose_core::{DepthImage, EulerDeg, FrameLabel, HeadPose, Intrinsics};

use super::{Calibration, parse_pose_bin, pose_from_bin, read_cal, read_depth_bin, read_pose_txt};
use crate::error::{Error, Result};

/// Test sequences of the Venturelli et al. 2017 protocol (datasets.md §1.8): subjects recorded
/// only once; everything else is for training.
pub const TEST_SEQUENCES: [u32; 2] = [11, 12];

/// Subject of each Biwi sequence 1..=24 (datasets.md §1.2, the HF loader's map). Sequences of
/// the same subject share an identity and must stay in the same split.
pub const SUBJECTS: [&str; 24] = [
    "F01", "F02", "F03", "F04", "F05", "F06", "M01", "M02", "M03", "M04", "M05", "M06", "M07",
    "M08", "F03", "M09", "M10", "F05", "M11", "M12", "F02", "M01", "M13", "M14",
];

/// The subject code of a sequence (`F03`, `M01`, ...), if it is one of the 24.
pub fn subject(sequence: u32) -> Option<&'static str> {
    (1..=24)
        .contains(&sequence)
        .then(|| SUBJECTS[sequence as usize - 1])
}

/// Identity number used in [`FrameLabel::identity`]: `Fnn` -> nn, `Mnn` -> 100 + nn, a sequence
/// outside 1..=24 -> 1000 + sequence, no sequence number -> 0.
pub fn identity(sequence: Option<u32>) -> u32 {
    match sequence {
        None => 0,
        Some(s) => match subject(s) {
            Some(code) => {
                let n: u32 = code[1..].parse().unwrap_or(0);
                if code.starts_with('F') { n } else { 100 + n }
            }
            None => 1000 + s,
        },
    }
}

/// The Biwi sequence of a label made by this crate (`mesh` is `biwi:NN`).
pub fn sequence_of(label: &FrameLabel) -> Option<u32> {
    label.mesh.strip_prefix("biwi:")?.parse().ok()
}

/// Where the ground truth of a frame came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseSource {
    /// `frame_XXXXX_pose.txt`: rotation matrix and centre.
    Txt,
    /// `frame_XXXXX_pose.bin`: centre and Biwi's official angles (converted to the matrix).
    Bin,
}

/// How the folder given to [`BiwiDataset::open`] was understood.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BiwiLayout {
    /// A folder of `NN/` sequence folders (`hpdb/` or `faces_0/` or the given folder itself).
    Sequences,
    /// A single folder of frames (one sequence, e.g. the fixture folder).
    SingleFolder,
}

/// One frame: its files and its ground truth, in the project's conventions.
#[derive(Debug, Clone, PartialEq)]
pub struct BiwiFrame {
    /// Sequence number (`NN`), `None` for a single folder not named with digits.
    pub sequence: Option<u32>,
    /// The `XXXXX` of the file names.
    pub frame: u32,
    pub depth_path: PathBuf,
    pub pose_path: PathBuf,
    pub pose_source: PoseSource,
    /// `frame_XXXXX_depth_mask.png` beside the frame or in `head_pose_masks/NN/`, if present.
    pub mask_path: Option<PathBuf>,
    /// `p_cam = rotation * p_head + center` (mm), the `pose.txt` matrix as it is.
    pub pose: HeadPose,
    /// The sequence's depth camera (from its `depth.cal`).
    pub intrinsics: Intrinsics,
}

impl BiwiFrame {
    /// A dataset-wide unique id: `sequence * 100000 + frame`.
    pub fn id(&self) -> u64 {
        self.sequence.unwrap_or(0) as u64 * 100_000 + self.frame as u64
    }

    /// Biwi's official angles of the frame ([`headpose_core::Convention::Biwi`], the ones
    /// published tables use), from the matrix.
    pub fn euler(&self) -> EulerDeg {
        headpose_core::Convention::Biwi.from_matrix(&self.pose.rotation)
    }

    /// The ground truth as the pose of our head frame ([`headpose_core::biwi_head_frame`]):
    /// what training on Biwi frames crops at. `pose` keeps Biwi's own. Its centre depends on
    /// the true rotation, so an evaluation places crops from [`BiwiFrame::anchor`] instead.
    pub fn project_pose(&self) -> HeadPose {
        self.pose.from_biwi_frame()
    }

    /// Biwi's labelled centre and where it lies in our head frame: all the protocol gives
    /// an evaluation about where the head is.
    pub fn anchor(&self) -> headpose_core::Anchor {
        headpose_core::Anchor {
            point_mm: self.pose.center.to_array(),
            in_head_mm: headpose_core::biwi_head_frame().offset.to_array(),
        }
    }

    /// The head mask (`true` on the head), if the frame has one; its size is checked.
    pub fn load_mask(&self) -> Result<Option<Vec<bool>>> {
        let Some(p) = &self.mask_path else {
            return Ok(None);
        };
        let bytes = std::fs::read(p).map_err(|e| Error::io(p, e))?;
        let (w, h, mask) = decode_mask_png(&bytes, p)?;
        let k = &self.intrinsics;
        if (w, h) != (k.width, k.height) {
            return Err(Error::Layout {
                path: p.clone(),
                reason: format!(
                    "mask is {w}x{h} but depth.cal says {}x{}",
                    k.width, k.height
                ),
            });
        }
        Ok(Some(mask))
    }

    /// Decode the depth image, checking its size against the sequence's `depth.cal`.
    pub fn load_depth(&self) -> Result<DepthImage> {
        let img = read_depth_bin(&self.depth_path)?;
        let k = &self.intrinsics;
        if (img.width, img.height) != (k.width, k.height) {
            return Err(Error::Layout {
                path: self.depth_path.clone(),
                reason: format!(
                    "image is {}x{} but depth.cal says {}x{}",
                    img.width, img.height, k.width, k.height
                ),
            });
        }
        Ok(img)
    }

    /// The frame as a project label (`file` relative to `root` where possible), at
    /// [`BiwiFrame::project_pose`], with [`BiwiFrame::anchor`].
    pub fn label(&self, root: &Path) -> FrameLabel {
        let mut label = headpose_core::FrameLabel::new(
            self.id(),
            crate::relative_file(&self.depth_path, root),
            &self.project_pose(),
            self.intrinsics,
            match self.sequence {
                Some(s) => format!("biwi:{s:02}"),
                None => "biwi".to_string(),
            },
            identity(self.sequence),
        );
        label.anchor = Some(self.anchor());
        label
    }
}

/// One sequence folder.
#[derive(Debug, Clone, PartialEq)]
pub struct BiwiSequence {
    pub id: Option<u32>,
    pub dir: PathBuf,
    /// `depth.cal` of the sequence (or the default of [`BiwiOptions::default_intrinsics`]).
    pub calibration: Calibration,
    /// Whether `calibration` was read from a `depth.cal` (false: the default was used).
    pub calibration_from_file: bool,
    pub frames: Vec<BiwiFrame>,
}

/// A frame (or file) left out by a `skip_corrupt` option, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    pub path: PathBuf,
    pub reason: String,
}

/// Options of [`BiwiDataset::open_with`].
#[derive(Debug, Clone, Default)]
pub struct BiwiOptions {
    /// Leave out frames whose ground truth is missing or does not parse (and, with
    /// `validate_depth`, whose depth does not decode), counting them in
    /// [`BiwiDataset::skipped`], instead of failing.
    pub skip_corrupt: bool,
    /// Decode every depth.bin while opening (slow: reads the whole dataset).
    pub validate_depth: bool,
    /// Only these sequences (`None`: all).
    pub sequences: Option<Vec<u32>>,
    /// Intrinsics for sequences without a `depth.cal` (`None`: a missing depth.cal is an error).
    pub default_intrinsics: Option<Intrinsics>,
}

/// A Biwi Kinect Head Pose dataset (or a part of it).
#[derive(Debug, Clone)]
pub struct BiwiDataset {
    /// The folder holding the `NN/` folders (or the single frame folder).
    pub root: PathBuf,
    pub layout: BiwiLayout,
    /// Sorted by sequence number.
    pub sequences: Vec<BiwiSequence>,
    /// What [`BiwiOptions::skip_corrupt`] left out.
    pub skipped: Vec<Skipped>,
}

/// A loaded frame, ready for the trainer: the same pair a generated dataset gives.
#[derive(Debug, Clone)]
pub struct BiwiSample {
    pub label: FrameLabel,
    pub depth: DepthImage,
}

/// `frame_XXXXX_<suffix>` -> XXXXX.
pub fn frame_number(name: &str, suffix: &str) -> Option<u32> {
    let digits = name.strip_prefix("frame_")?.strip_suffix(suffix)?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) || digits.len() > 9 {
        return None;
    }
    digits.parse().ok()
}

fn has_frames(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .any(|e| frame_number(&e.file_name().to_string_lossy(), "_depth.bin").is_some())
        })
        .unwrap_or(false)
}

impl BiwiDataset {
    /// Open a Biwi dataset with the default options (any corrupt file is an error).
    pub fn open(root: impl AsRef<Path>) -> Result<BiwiDataset> {
        Self::open_with(root, &BiwiOptions::default())
    }

    /// Open `root`, which may be the folder holding `hpdb/` (or `faces_0/`), `hpdb/` itself (any
    /// folder of `NN/` sequence folders), or a single folder of frames.
    pub fn open_with(root: impl AsRef<Path>, opts: &BiwiOptions) -> Result<BiwiDataset> {
        let given = root.as_ref();
        if !given.is_dir() {
            return Err(Error::Layout {
                path: given.into(),
                reason: "not a folder: expected a Biwi dataset (hpdb/NN/, faces_0/NN/, NN/ or a folder of frame_XXXXX_depth.bin)".into(),
            });
        }
        let mut root = given.to_path_buf();
        for sub in ["hpdb", "faces_0"] {
            if given.join(sub).is_dir() {
                root = given.join(sub);
                break;
            }
        }
        let mut seq_dirs = Vec::new();
        for (name, path, is_dir) in crate::list_dir(&root)? {
            if let (true, Some(n)) = (is_dir, crate::digits_name(&name)) {
                if has_frames(&path) {
                    seq_dirs.push((Some(n), path));
                }
            }
        }
        let layout = if !seq_dirs.is_empty() {
            BiwiLayout::Sequences
        } else if has_frames(&root) {
            let name = root
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            seq_dirs.push((crate::digits_name(&name), root.clone()));
            BiwiLayout::SingleFolder
        } else {
            return Err(Error::Layout {
                path: given.into(),
                reason: "no Biwi frames found: expected hpdb/NN/, faces_0/NN/ or NN/ folders, or a folder, holding frame_XXXXX_depth.bin files".into(),
            });
        };
        seq_dirs.sort_by_key(|(n, _)| *n);
        if let Some(wanted) = &opts.sequences {
            seq_dirs.retain(|(n, _)| n.is_some_and(|n| wanted.contains(&n)));
            if seq_dirs.is_empty() {
                return Err(Error::Layout {
                    path: root,
                    reason: format!("none of the sequences {wanted:?} is here"),
                });
            }
        }
        let masks_root = [given.parent(), Some(given), root.parent()]
            .into_iter()
            .flatten()
            .map(|p| p.join("head_pose_masks"))
            .find(|p| p.is_dir());
        let mut sequences = Vec::new();
        let mut skipped = Vec::new();
        for (id, dir) in seq_dirs {
            let mask_dir = match (&masks_root, id) {
                (Some(m), Some(n)) => Some(m.join(format!("{n:02}"))).filter(|p| p.is_dir()),
                _ => None,
            };
            sequences.push(open_sequence(
                id,
                &dir,
                mask_dir.as_deref(),
                opts,
                &mut skipped,
            )?);
        }
        Ok(BiwiDataset {
            root,
            layout,
            sequences,
            skipped,
        })
    }

    /// All frames, sequence by sequence, in frame order.
    pub fn frames(&self) -> impl Iterator<Item = &BiwiFrame> {
        self.sequences.iter().flat_map(|s| s.frames.iter())
    }

    pub fn len(&self) -> usize {
        self.sequences.iter().map(|s| s.frames.len()).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Which ground truth was read: how many frames took theirs from `pose.txt` (the matrix)
    /// and how many from an official `pose.bin` (angles decoded as Biwi's convention).
    pub fn ground_truth_note(&self) -> String {
        let bin = self
            .frames()
            .filter(|f| f.pose_source == PoseSource::Bin)
            .count();
        let txt = self.len() - bin;
        let mut s = format!("ground truth: {txt} frames from pose.txt (the rotation matrix)");
        if bin > 0 {
            s.push_str(&format!(
                ", {bin} from pose.bin (no pose.txt beside them; angles read in Biwi's official \
                 convention R = Rz(roll) Ry(yaw) Rx(pitch))"
            ));
        }
        s
    }

    /// Sequence numbers present (sequences without a number are left out).
    pub fn sequence_ids(&self) -> Vec<u32> {
        self.sequences.iter().filter_map(|s| s.id).collect()
    }

    pub fn sequence(&self, id: u32) -> Option<&BiwiSequence> {
        self.sequences.iter().find(|s| s.id == Some(id))
    }

    /// Frames of the given sequences.
    pub fn frames_of<'a>(&'a self, ids: &'a [u32]) -> impl Iterator<Item = &'a BiwiFrame> + 'a {
        self.frames()
            .filter(move |f| f.sequence.is_some_and(|s| ids.contains(&s)))
    }

    /// Labels of all frames, in the project's format.
    pub fn labels(&self) -> Vec<FrameLabel> {
        self.frames().map(|f| f.label(&self.root)).collect()
    }

    /// Depth of a frame given only its label (as `headpose_core::Dataset::load_depth` does for
    /// generated data): `root/label.file`, size checked against the label's camera.
    pub fn load_depth(&self, label: &FrameLabel) -> Result<DepthImage> {
        crate::load_label_depth(&self.root, label)
    }

    /// Load one frame: label and depth.
    pub fn load(&self, frame: &BiwiFrame) -> Result<BiwiSample> {
        Ok(BiwiSample {
            label: frame.label(&self.root),
            depth: frame.load_depth()?,
        })
    }

    /// Load frames; with `skip_corrupt`, frames whose depth does not decode are left out and
    /// returned with the reason, otherwise the first failure is the error.
    pub fn load_all<'a>(
        &self,
        frames: impl IntoIterator<Item = &'a BiwiFrame>,
        skip_corrupt: bool,
    ) -> Result<(Vec<BiwiSample>, Vec<Skipped>)> {
        crate::load_each(frames, skip_corrupt, |f| self.load(f))
    }

    /// The paper's protocol on the sequences present: test on 11 and 12, train on the rest.
    pub fn protocol_split(&self) -> Split {
        protocol_split(&self.sequence_ids())
    }
}

/// Sequences split into training and test (or training and validation) sets.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Split {
    pub train: Vec<u32>,
    pub test: Vec<u32>,
}

/// Test on [`TEST_SEQUENCES`] (those present), train on the others.
pub fn protocol_split(sequences: &[u32]) -> Split {
    let mut s = sequences.to_vec();
    s.sort_unstable();
    s.dedup();
    let (test, train) = s.into_iter().partition(|q| TEST_SEQUENCES.contains(q));
    Split { train, test }
}

/// Hold out whole sequences for validation, never frames: about `fraction` of the sequences
/// (at least one when there are two subjects or more), taken from the highest-numbered subjects,
/// with the sequences of a subject recorded twice kept on the same side. `test` of the result is
/// the validation set; at least one subject always stays in `train`.
pub fn validation_split(train_sequences: &[u32], fraction: f64) -> Split {
    let mut seqs = train_sequences.to_vec();
    seqs.sort_unstable();
    seqs.dedup();
    // Groups of sequences by subject, ordered by their first sequence.
    let mut groups: Vec<Vec<u32>> = Vec::new();
    for &s in &seqs {
        let key = identity(Some(s));
        match groups.iter_mut().find(|g| identity(Some(g[0])) == key) {
            Some(g) => g.push(s),
            None => groups.push(vec![s]),
        }
    }
    let fraction = if fraction.is_finite() {
        fraction.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let want = ((seqs.len() as f64 * fraction).round() as usize).max(1);
    let mut val = Vec::new();
    while val.len() < want && groups.len() > 1 {
        val.extend(groups.pop().unwrap_or_default());
    }
    let mut train: Vec<u32> = groups.into_iter().flatten().collect();
    train.sort_unstable();
    val.sort_unstable();
    Split { train, test: val }
}

/// The ground truth of frame `stem` in `dir`: `stem_pose.txt`, else `stem_pose.bin`.
fn read_ground_truth(
    dir: &Path,
    stem: &str,
    depth_path: &Path,
    exists: impl Fn(&str) -> bool,
) -> Result<(PathBuf, PoseSource, HeadPose)> {
    let (txt, bin) = (format!("{stem}_pose.txt"), format!("{stem}_pose.bin"));
    if exists(&txt) {
        let p = dir.join(&txt);
        read_pose_txt(&p).map(|pose| (p, PoseSource::Txt, pose))
    } else if exists(&bin) {
        let p = dir.join(&bin);
        std::fs::read(&p)
            .map_err(|e| Error::io(&p, e))
            .and_then(|b| parse_pose_bin(&b, &p))
            .map(|(c, e)| (p, PoseSource::Bin, pose_from_bin(c, e)))
    } else {
        Err(Error::Layout {
            path: depth_path.to_path_buf(),
            reason: format!("no ground truth: neither {txt} nor {bin} is beside it"),
        })
    }
}

/// One frame from its `frame_XXXXX_depth.bin` alone (what `predict` and `eval` take): the
/// ground truth from the `pose.txt` (else `pose.bin`) beside it, the camera from the
/// `depth.cal` beside it (else `default_intrinsics`, else an error), the sequence number from
/// the folder's name if it is made of digits.
pub fn open_frame(
    depth_path: impl AsRef<Path>,
    default_intrinsics: Option<Intrinsics>,
) -> Result<BiwiFrame> {
    let depth_path = depth_path.as_ref();
    let bad = |reason: String| Error::Layout {
        path: depth_path.to_path_buf(),
        reason,
    };
    let name = depth_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let frame = frame_number(&name, "_depth.bin")
        .ok_or_else(|| bad("not a Biwi depth file name (frame_XXXXX_depth.bin)".into()))?;
    if !depth_path.is_file() {
        return Err(bad("no such file".into()));
    }
    let dir = depth_path.parent().unwrap_or(Path::new("."));
    let cal_path = dir.join("depth.cal");
    let intrinsics = if cal_path.is_file() {
        read_cal(&cal_path)?.intrinsics
    } else {
        default_intrinsics.ok_or_else(|| Error::Layout {
            path: cal_path.clone(),
            reason: "missing: a Biwi frame's folder has a depth.cal (or pass default intrinsics)"
                .into(),
        })?
    };
    let stem = &name[..name.len() - "_depth.bin".len()];
    let (pose_path, pose_source, pose) =
        read_ground_truth(dir, stem, depth_path, |n| dir.join(n).is_file())?;
    let mask_path = Some(dir.join(format!("{stem}_depth_mask.png"))).filter(|p| p.is_file());
    let sequence = dir
        .file_name()
        .and_then(|n| crate::digits_name(&n.to_string_lossy()));
    Ok(BiwiFrame {
        sequence,
        frame,
        depth_path: depth_path.to_path_buf(),
        pose_path,
        pose_source,
        mask_path,
        pose,
        intrinsics,
    })
}

/// Decode a head mask PNG (any bit depth or colour type): `true` where the first channel is
/// non-zero.
pub fn decode_mask_png(bytes: &[u8], path: &Path) -> Result<(u32, u32, Vec<bool>)> {
    let bad = |reason: String| Error::Png {
        path: path.into(),
        reason,
    };
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| bad(e.to_string()))?;
    let (w, h) = (reader.info().width, reader.info().height);
    if w as u64 * h as u64 > 8192 * 8192 {
        return Err(bad(format!("implausible size {w}x{h}")));
    }
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| bad(e.to_string()))?;
    let channels = frame.color_type.samples();
    let data = &buf[..frame.buffer_size()];
    let px = w as usize * h as usize;
    if data.len() != px * channels {
        return Err(bad("pixel data does not match the image size".into()));
    }
    Ok((
        w,
        h,
        data.chunks_exact(channels).map(|c| c[0] != 0).collect(),
    ))
}

fn open_sequence(
    id: Option<u32>,
    dir: &Path,
    mask_dir: Option<&Path>,
    opts: &BiwiOptions,
    skipped: &mut Vec<Skipped>,
) -> Result<BiwiSequence> {
    let cal_path = dir.join("depth.cal");
    let (calibration, calibration_from_file) = if cal_path.is_file() {
        (read_cal(&cal_path)?, true)
    } else if let Some(k) = opts.default_intrinsics {
        (Calibration::depth(k), false)
    } else {
        return Err(Error::Layout {
            path: cal_path,
            reason:
                "missing: every Biwi sequence folder has a depth.cal (or pass default intrinsics)"
                    .into(),
        });
    };
    let entries = crate::list_dir(dir)?;
    let files: std::collections::BTreeSet<&str> = entries
        .iter()
        .filter(|(_, _, d)| !d)
        .map(|(n, _, _)| n.as_str())
        .collect();
    let mut frames = Vec::new();
    for (name, path, is_dir) in &entries {
        if *is_dir {
            continue;
        }
        let Some(n) = frame_number(name, "_depth.bin") else {
            continue;
        };
        // Ground truth beside it, with the same spelling of the frame number.
        let stem = &name[..name.len() - "_depth.bin".len()];
        let read = read_ground_truth(dir, stem, path, |n| files.contains(n));
        let read = read.and_then(|r| {
            if opts.validate_depth {
                read_depth_bin(path).map(|_| r)
            } else {
                Ok(r)
            }
        });
        let (pose_path, pose_source, pose) = match read {
            Ok(r) => r,
            Err(e) if opts.skip_corrupt => {
                skipped.push(Skipped {
                    path: e.path().to_path_buf(),
                    reason: e.to_string(),
                });
                continue;
            }
            Err(e) => return Err(e),
        };
        let mask_name = format!("{stem}_depth_mask.png");
        let mask_path = [Some(dir), mask_dir]
            .into_iter()
            .flatten()
            .map(|d| d.join(&mask_name))
            .find(|p| p.is_file());
        frames.push(BiwiFrame {
            sequence: id,
            frame: n,
            depth_path: path.clone(),
            pose_path,
            pose_source,
            mask_path,
            pose,
            intrinsics: calibration.intrinsics,
        });
    }
    frames.sort_by_key(|f| f.frame);
    if let Some(w) = frames.windows(2).find(|w| w[0].frame == w[1].frame) {
        return Err(Error::Layout {
            path: w[1].depth_path.clone(),
            reason: format!(
                "frame {} appears twice ({} and {})",
                w[0].frame,
                w[0].depth_path.display(),
                w[1].depth_path.display()
            ),
        });
    }
    Ok(BiwiSequence {
        id,
        dir: dir.to_path_buf(),
        calibration,
        calibration_from_file,
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identities_follow_the_subject_map() {
        assert_eq!(identity(Some(3)), identity(Some(15)));
        assert_eq!(identity(Some(7)), identity(Some(22)));
        assert_ne!(identity(Some(11)), identity(Some(12)));
        assert_eq!(identity(Some(1)), 1);
        assert_eq!(identity(Some(7)), 101);
        assert_eq!(identity(Some(30)), 1030);
        assert_eq!(identity(None), 0);
    }

    #[test]
    fn protocol_and_validation_splits_are_by_sequence_and_subject() {
        let all: Vec<u32> = (1..=24).collect();
        let p = protocol_split(&all);
        assert_eq!(p.test, vec![11, 12]);
        assert_eq!(p.train.len(), 22);
        let v = validation_split(&p.train, 0.2);
        assert!(!v.test.is_empty() && !v.train.is_empty());
        for s in &v.test {
            assert!(!v.train.contains(s));
            // No subject on both sides.
            assert!(
                v.train
                    .iter()
                    .all(|t| identity(Some(*t)) != identity(Some(*s)))
            );
        }
        assert_eq!(v.train.len() + v.test.len(), 22);
        // Sequences 2 and 21 are the same subject: if either is held out, both are.
        assert_eq!(v.test.contains(&2), v.test.contains(&21));
        assert_eq!(validation_split(&[5], 0.5).test, Vec::<u32>::new());
        assert_eq!(validation_split(&[3, 15], 0.5).test, Vec::<u32>::new());
        assert_eq!(
            validation_split(&[1, 2], 0.5),
            Split {
                train: vec![1],
                test: vec![2]
            }
        );
    }

    #[test]
    fn frame_numbers() {
        assert_eq!(frame_number("frame_00003_depth.bin", "_depth.bin"), Some(3));
        assert_eq!(
            frame_number("frame_123456_depth.bin", "_depth.bin"),
            Some(123456)
        );
        assert_eq!(frame_number("frame__depth.bin", "_depth.bin"), None);
        assert_eq!(frame_number("frame_0x1_depth.bin", "_depth.bin"), None);
        assert_eq!(frame_number("frame_00003_rgb.png", "_depth.bin"), None);
    }
}
