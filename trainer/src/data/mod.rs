//! Loading dataset folders into memory as cached wide crops, the split by identity, the
//! augmentation and the Siamese pair sampler.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use headpose_core::FrameLabel;
use headpose_realdata::biwi::Skipped;
use indicatif::{ProgressBar, ProgressStyle};
use rand::Rng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

mod cache;
mod pairs;
mod source;

use cache::{cache_key, read_cache, write_cache};
pub use pairs::{AugmentConfig, PairSampler, augment, pair_ok};
pub use source::{Opened, Reader, Source};

use crate::preprocess::{
    self, Crop, CropGeometry, CropSpec, WIDE_FACTOR, WIDE_SIZE, decode, encode,
};

/// Pixels of one wide crop.
pub(crate) const WIDE_PIXELS: usize = WIDE_SIZE * WIDE_SIZE;

/// What the trainer keeps of a frame besides its crop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameMeta {
    /// Index of the dataset folder in the list given.
    pub dataset: u16,
    pub id: u64,
    pub identity: u32,
    /// Pitch, yaw, roll in degrees, the project's internal convention (the networks' target,
    /// [`headpose_core::Convention::PROJECT`]).
    pub angles: [f32; 3],
    /// Head centre depth minus the median measured depth around its pixel (mm; NaN if none):
    /// what `predict --center-px` adds to the depth it reads.
    pub center_offset_mm: f32,
    /// The head centre's normalised image ray ([`CropSpec::ray`]): where the crop's view
    /// frame is, for [`CropGeometry`]s other than the paper's.
    pub ray: [f32; 2],
}

/// Frames of one or more datasets, as wide crops (encoded with [`preprocess::encode`]).
#[derive(Debug, Clone, Default)]
pub struct CropStore {
    pub roots: Vec<PathBuf>,
    pub meta: Vec<FrameMeta>,
    pub wide: Vec<u16>,
    /// The camera every crop was taken in.
    pub geometry: CropGeometry,
    /// How far from each labelled head centre every crop was centred (mm, camera axes;
    /// [`moved_label`]).
    pub center_offset_mm: [f64; 3],
    /// How far every crop's camera was turned about the head centre's ray (degrees;
    /// [`CropGeometry::rolled_view`]).
    pub roll_deg: f64,
    /// How many frames were placed from a dataset's own head position ([`placed_label`]).
    pub anchored: usize,
    /// Per dataset (index [`FrameMeta::dataset`]), the rotation from the dataset's own head
    /// frame into ours ([`headpose_core::FrameMap::rotation`]; identity for generated data):
    /// angles are reported for the dataset's frame, so that Biwi's read as its labels do.
    pub report_frames: Vec<glam::DMat3>,
}

impl CropStore {
    /// Internal angles (camera axes, [`headpose_core::Convention::PROJECT`]) of every frame, as
    /// reported: for the head frame of the frame's dataset, in
    /// [`headpose_core::Convention::REPORTED`].
    pub fn reported(&self, angles: &[[f64; 3]]) -> Vec<[f64; 3]> {
        use headpose_core::{Convention, EulerDeg};
        self.meta
            .iter()
            .zip(angles)
            .map(|(m, a)| {
                let r = Convention::PROJECT.to_matrix(EulerDeg::new(a[0], a[1], a[2]));
                let q = self.report_frame(m.dataset);
                Convention::REPORTED.from_matrix(&(r * q)).as_array()
            })
            .collect()
    }

    /// The rotation from dataset `dataset`'s head frame into ours (identity where unrecorded).
    fn report_frame(&self, dataset: u16) -> glam::DMat3 {
        self.report_frames
            .get(dataset as usize)
            .copied()
            .unwrap_or(glam::DMat3::IDENTITY)
    }

    /// [`CropStore::reported`] angles as a rotation of our head frame (the inverse).
    pub fn our_rotation(&self, i: usize, reported: [f64; 3]) -> glam::DMat3 {
        use headpose_core::{Convention, EulerDeg};
        let q = self.report_frame(self.meta[i].dataset);
        let e = EulerDeg::new(reported[0], reported[1], reported[2]);
        Convention::REPORTED.to_matrix(e) * q.transpose()
    }
}

impl CropStore {
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// The wide crop of frame `i`.
    pub fn crop(&self, i: usize) -> Crop {
        Crop {
            size: WIDE_SIZE,
            data: self.wide[i * WIDE_PIXELS..(i + 1) * WIDE_PIXELS]
                .iter()
                .map(|&c| decode(c))
                .collect(),
        }
    }

    /// The un-augmented network input of frame `i`.
    pub fn input(&self, i: usize) -> Vec<f32> {
        preprocess::normalise(&preprocess::center_window(&self.crop(i)))
    }

    /// [`CropStore::input`], mirrored left-right where `mirror` is set.
    pub fn input_view(&self, i: usize, mirror: bool) -> Vec<f32> {
        let x = self.input(i);
        if mirror {
            preprocess::mirror_input(&x, preprocess::INPUT_SIZE)
        } else {
            x
        }
    }

    /// Frame `i`'s pose as its crop sees it ([`CropGeometry::to_view`]): what the network
    /// regresses. The paper's crop: the label itself.
    pub fn view_angles(&self, i: usize) -> [f64; 3] {
        let m = &self.meta[i];
        self.geometry
            .to_view(m.ray.map(f64::from), m.angles.map(f64::from))
    }

    /// Poses predicted in the crops' view frames for frames `idx`, in the camera's axes (the
    /// labels'), [`CropGeometry::to_camera`].
    pub fn to_camera(&self, idx: &[usize], pred: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
        idx.iter()
            .zip(pred)
            .map(|(&i, p)| {
                self.geometry
                    .to_camera_rolled(self.meta[i].ray.map(f64::from), self.roll_deg, p)
            })
            .collect()
    }

    /// Median of the centre offsets (see [`FrameMeta::center_offset_mm`]), 0 if unknown.
    pub fn median_center_offset(&self) -> f32 {
        let mut v: Vec<f32> = self
            .meta
            .iter()
            .map(|m| m.center_offset_mm)
            .filter(|v| v.is_finite())
            .collect();
        if v.is_empty() {
            return 0.0;
        }
        let mid = v.len() / 2;
        v.select_nth_unstable_by(mid, f32::total_cmp);
        v[mid]
    }
}

/// Frames kept from `labels` when at most `max` are wanted: evenly spaced, so every identity
/// of a dataset written identity by identity is still represented.
pub fn subsample(labels: &[FrameLabel], max: Option<usize>) -> Vec<FrameLabel> {
    match max {
        Some(m) if m < labels.len() => (0..m)
            .map(|i| labels[i * labels.len() / m].clone())
            .collect(),
        _ => labels.to_vec(),
    }
}

fn progress(len: u64, msg: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>12} [{elapsed_precise}] {wide_bar} {pos}/{len} ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_message(msg.to_string());
    pb
}

/// Crop one labelled frame (wide crop; in the view rolled `roll_deg` about the head centre's
/// ray) and measure its centre offset.
pub fn crop_frame(
    reader: &Reader,
    label: &FrameLabel,
    geometry: CropGeometry,
    roll_deg: f64,
) -> Result<(Vec<u16>, f32)> {
    let depth = reader.load_depth(label)?;
    let spec = label_spec(label);
    let wide = preprocess::crop_rolled(
        &depth,
        &label.intrinsics,
        &spec,
        geometry,
        roll_deg,
        WIDE_FACTOR,
        WIDE_SIZE,
    )
    .with_context(|| format!("frame {} ({})", label.id, label.file))?;
    let offset = preprocess::median_depth_around(&depth, label.center_px[0], label.center_px[1], 3)
        .map(|m| (label.center_mm[2] - m) as f32)
        .unwrap_or(f32::NAN);
    Ok((wide.data.iter().map(|&v| encode(v)).collect(), offset))
}

/// Where a labelled frame is cropped: its head centre.
pub fn label_spec(label: &FrameLabel) -> CropSpec {
    CropSpec {
        center_px: label.center_px,
        z_mm: label.center_mm[2],
    }
}

/// Load dataset folders, through a cache in `cache_dir` (one file per folder and selection,
/// keyed by a hash of its labels and the preprocessing); decoding runs on all cores.
pub fn load(
    dirs: &[PathBuf],
    cache_dir: Option<&Path>,
    max_frames: Option<usize>,
    show_progress: bool,
    geometry: CropGeometry,
) -> Result<CropStore> {
    if dirs.is_empty() {
        bail!("no dataset folder given (--data DIR)");
    }
    let sources: Vec<Source> = dirs.iter().cloned().map(Source::from).collect();
    Ok(load_sources(
        &sources,
        cache_dir,
        max_frames,
        show_progress,
        false,
        geometry,
        [0.0; 3],
        0.0,
        None,
    )?
    .0)
}

/// A label whose head centre, where its crop goes, is moved by `offset_mm` (camera axes;
/// [`CropSpec::moved`]); the pose is unchanged. `None` if the centre would be behind the camera.
pub fn moved_label(label: &FrameLabel, offset_mm: [f64; 3]) -> Option<FrameLabel> {
    let spec = label_spec(label).moved(&label.intrinsics, offset_mm)?;
    let mut l = label.clone();
    l.center_px = spec.center_px;
    for (c, o) in l.center_mm.iter_mut().zip(offset_mm) {
        *c += o;
    }
    Some(l)
}

/// Rotation estimates (ours, head to camera) by (index of the source, frame id): where the
/// crops of anchored frames go ([`placed_label`]).
pub type RotationEstimates = std::collections::HashMap<(usize, u64), glam::DMat3>;

/// The label with its centre where an evaluation may crop it: unchanged without an
/// [`headpose_core::Anchor`]; with one (Biwi), our head-frame origin as the dataset's own head
/// position and the rotation `estimate` (a network's answer; frontal without one) put it. The
/// true rotation stays in the label as the truth to score against, but never moves the crop.
pub fn placed_label(label: &FrameLabel, estimate: Option<&glam::DMat3>) -> Result<FrameLabel> {
    let Some(anchor) = label.anchor else {
        return Ok(label.clone());
    };
    let centre = anchor.our_centre(estimate.unwrap_or(&glam::DMat3::IDENTITY));
    let px = label.intrinsics.project(centre).with_context(|| {
        format!(
            "frame {}: the head centre placed from the dataset's position is behind the camera",
            label.id
        )
    })?;
    let mut l = label.clone();
    l.center_mm = centre.to_array();
    l.center_px = px.to_array();
    Ok(l)
}

/// Load sources (generated folders or real datasets) as [`load`] does. With `skip_corrupt`,
/// frames whose files are missing or corrupt are left out and returned with the reason;
/// otherwise the first one is the error. Every crop is centred `center_offset_mm` (camera
/// axes) away from the labelled head centre ([`moved_label`]; zero: at it), in the view turned
/// `roll_deg` about the centre's ray ([`CropGeometry::rolled_view`]; zero: the geometry's own).
/// With `estimates` (evaluation), frames whose label carries an [`headpose_core::Anchor`] are
/// first placed from it ([`placed_label`]); without (training), at their labelled centre.
#[allow(clippy::too_many_arguments)]
pub fn load_sources(
    sources: &[Source],
    cache_dir: Option<&Path>,
    max_frames: Option<usize>,
    show_progress: bool,
    skip_corrupt: bool,
    geometry: CropGeometry,
    center_offset_mm: [f64; 3],
    roll_deg: f64,
    estimates: Option<&RotationEstimates>,
) -> Result<(CropStore, Vec<Skipped>)> {
    if sources.is_empty() {
        bail!("no dataset given");
    }
    let mut store = CropStore {
        geometry,
        center_offset_mm,
        roll_deg,
        ..CropStore::default()
    };
    let mut skipped = Vec::new();
    for (di, src) in sources.iter().enumerate() {
        let opened = src.open(skip_corrupt)?;
        store.report_frames.push(opened.report_frame);
        skipped.extend(opened.skipped.iter().cloned());
        if show_progress {
            for n in &opened.notes {
                eprintln!("{}: {n}", src.root().display());
            }
        }
        if opened.labels.is_empty() {
            bail!("dataset {} has no labelled frames", src.root().display());
        }
        let mut labels = subsample(&opened.labels, max_frames);
        if let Some(est) = estimates {
            store.anchored += labels.iter().filter(|l| l.anchor.is_some()).count();
            labels = labels
                .iter()
                .map(|l| placed_label(l, est.get(&(di, l.id))))
                .collect::<Result<_>>()?;
        }
        if center_offset_mm != [0.0; 3] {
            labels = labels
                .iter()
                .map(|l| {
                    moved_label(l, center_offset_mm).with_context(|| {
                        format!(
                            "frame {}: the head centre moved by {center_offset_mm:?} mm is \
                             behind the camera",
                            l.id
                        )
                    })
                })
                .collect::<Result<_>>()?;
        }
        let key = cache_key(&labels, geometry, roll_deg)?;
        let cache_file = cache_dir.map(|c| c.join(format!("crops-{key:016x}.bin")));
        let (meta, wide) = match cache_file.as_deref().map(read_cache) {
            Some(Ok(Some((mut meta, wide))))
                if meta.len() == labels.len() || (skip_corrupt && meta.len() < labels.len()) =>
            {
                if meta.len() < labels.len() {
                    skipped.push(Skipped {
                        path: src.root().to_path_buf(),
                        reason: format!(
                            "{} frames were left out as corrupt when the crop cache was built",
                            labels.len() - meta.len()
                        ),
                    });
                }
                for m in &mut meta {
                    m.dataset = di as u16;
                }
                (meta, wide)
            }
            _ => {
                let pb = progress(labels.len() as u64, "cropping", show_progress);
                let results: Vec<Result<(Vec<u16>, f32)>> = labels
                    .par_iter()
                    .map(|l| {
                        let r = crop_frame(&opened.reader, l, geometry, roll_deg);
                        pb.inc(1);
                        r
                    })
                    .collect();
                pb.finish_and_clear();
                let mut meta = Vec::with_capacity(labels.len());
                let mut wide = Vec::with_capacity(labels.len() * WIDE_PIXELS);
                for (l, r) in labels.iter().zip(results) {
                    let (w, offset) = match r {
                        Ok(v) => v,
                        Err(e) if skip_corrupt => {
                            skipped.push(Skipped {
                                path: src.root().join(&l.file),
                                reason: format!("{e:#}"),
                            });
                            continue;
                        }
                        Err(e) => return Err(e),
                    };
                    wide.extend_from_slice(&w);
                    meta.push(FrameMeta {
                        dataset: di as u16,
                        id: l.id,
                        identity: l.identity,
                        angles: l.euler_project().as_array().map(|v| v as f32),
                        center_offset_mm: offset,
                        ray: label_spec(l).ray(&l.intrinsics).map(|v| v as f32),
                    });
                }
                if let Some(f) = &cache_file {
                    write_cache(f, &meta, &wide)
                        .with_context(|| format!("writing crop cache {}", f.display()))?;
                }
                (meta, wide)
            }
        };
        store.roots.push(src.root().to_path_buf());
        store.meta.extend(meta);
        store.wide.extend(wide);
    }
    Ok((store, skipped))
}

/// Split frame indices into (train, validation) by identity: a shuffled `val_fraction` of the
/// identities (at least one) is held out. Never splits an identity's frames.
pub fn split_by_identity(
    meta: &[FrameMeta],
    val_fraction: f64,
    rng: &mut impl Rng,
) -> Result<(Vec<usize>, Vec<usize>, Vec<u32>)> {
    let mut ids: Vec<u32> = meta.iter().map(|m| m.identity).collect();
    ids.sort_unstable();
    ids.dedup();
    if ids.len() < 2 {
        bail!(
            "the validation split is by identity and needs at least 2 identities; the data has {}",
            ids.len()
        );
    }
    ids.shuffle(rng);
    let n_val = ((ids.len() as f64 * val_fraction).round() as usize).clamp(1, ids.len() - 1);
    let mut val_ids: Vec<u32> = ids[..n_val].to_vec();
    val_ids.sort_unstable();
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (i, m) in meta.iter().enumerate() {
        if val_ids.binary_search(&m.identity).is_ok() {
            val.push(i);
        } else {
            train.push(i);
        }
    }
    Ok((train, val, val_ids))
}

/// Split frame indices into (train, validation) with the given identities held out (at least
/// one frame on each side).
pub fn split_by_identities(
    meta: &[FrameMeta],
    val_ids: &[u32],
) -> Result<(Vec<usize>, Vec<usize>, Vec<u32>)> {
    let (val, train): (Vec<usize>, Vec<usize>) =
        (0..meta.len()).partition(|&i| val_ids.contains(&meta[i].identity));
    if val.is_empty() || train.is_empty() {
        bail!(
            "holding out identities {val_ids:?} leaves {} training and {} validation frames:              both sides need frames",
            train.len(),
            val.len()
        );
    }
    let mut ids = val_ids.to_vec();
    ids.sort_unstable();
    ids.dedup();
    Ok((train, val, ids))
}

#[cfg(test)]
mod tests {
    use super::source::head_frame_note;
    use super::*;
    use headpose_core::Dataset;

    /// A Biwi-like label: true pose (ours) `rotation` at `centre`, the dataset's own position
    /// `b` (our head frame) away from it.
    fn anchored(rotation: glam::DMat3, centre: glam::DVec3, b: glam::DVec3) -> FrameLabel {
        let pose = headpose_core::HeadPose {
            rotation,
            center: centre,
        };
        let k = headpose_core::Intrinsics::KINECT_V1;
        let mut l = FrameLabel::new(7, "f.png".into(), &pose, k, "biwi:11".into(), 11);
        l.anchor = Some(headpose_core::Anchor {
            point_mm: pose.head_to_camera(b).to_array(),
            in_head_mm: b.to_array(),
        });
        l
    }

    #[test]
    fn anchored_frames_are_placed_from_the_dataset_position_and_the_estimate_only() {
        use glam::{DMat3, DVec3};
        let r = DMat3::from_rotation_y(0.5) * DMat3::from_rotation_x(-0.3);
        let (c, b) = (DVec3::new(20.0, -30.0, 900.0), DVec3::new(0.2, 37.2, 13.8));
        let l = anchored(r, c, b);
        // With the true rotation as the estimate, the crop goes to the true origin ...
        let exact = placed_label(&l, Some(&r)).unwrap();
        assert!((DVec3::from_array(exact.center_mm) - c).length() < 1e-9);
        // ... without one, as if frontal: the label's rotation does not move it.
        let frontal = placed_label(&l, None).unwrap();
        let want = DVec3::from_array(l.anchor.unwrap().point_mm) - b;
        assert!((DVec3::from_array(frontal.center_mm) - want).length() < 1e-9);
        let mut other = l.clone();
        other.rotation = headpose_core::pose::rows(&DMat3::IDENTITY);
        assert_eq!(
            placed_label(&other, None).unwrap().center_mm,
            frontal.center_mm
        );
        // The truth stays the label's, and its pixel follows the centre.
        assert_eq!(frontal.rotation, l.rotation);
        let px = l.intrinsics.project(want).unwrap();
        assert!((frontal.center_px[0] - px.x).abs() < 1e-9);
        // Labels without an anchor keep their centre.
        let mut plain = l.clone();
        plain.anchor = None;
        assert_eq!(placed_label(&plain, None).unwrap(), plain);
    }

    #[test]
    fn reported_angles_are_the_dataset_frames_official_ones() {
        use headpose_core::{Convention, EulerDeg};
        let q = headpose_core::biwi_head_frame().rotation;
        let official = EulerDeg::new(-19.847, 33.283, -3.160);
        // A Biwi label's matrix M, and our frame's rotation R = M Q^T as the loader makes it.
        let m = Convention::Biwi.to_matrix(official);
        let ours = Convention::PROJECT.from_matrix(&(m * q.transpose()));
        let meta = |dataset| FrameMeta {
            dataset,
            id: 0,
            identity: 0,
            angles: [0.0; 3],
            center_offset_mm: 0.0,
            ray: [0.0, 0.0],
        };
        let store = CropStore {
            meta: vec![meta(0), meta(1)],
            report_frames: vec![glam::DMat3::IDENTITY, q],
            ..CropStore::default()
        };
        let got = store.reported(&[ours.as_array(), ours.as_array()]);
        for (g, w) in got[1].iter().zip(official.as_array()) {
            assert!((g - w).abs() < 1e-6, "{got:?}");
        }
        // Generated data (identity frame): our rotation's own official angles.
        let plain = Convention::REPORTED.from_matrix(&(m * q.transpose()));
        assert!((got[0][0] - plain.pitch).abs() < 1e-9);
        // And back: our rotation from the reported angles.
        let back = store.our_rotation(1, got[1]);
        assert!(headpose_core::pose::geodesic_deg(&back, &(m * q.transpose())) < 1e-6);
    }

    #[test]
    fn ict_folders_from_before_the_head_frame_was_recorded_get_a_note() {
        let dir = tempfile::tempdir().unwrap();
        let spec = crate::synth::SynthSpec {
            frames: 2,
            ..Default::default()
        };
        crate::synth::write_dataset(dir.path(), &spec).unwrap();
        let mut ds = Dataset::open(dir.path()).unwrap();
        assert_eq!(head_frame_note(&ds), None, "no config.json");
        ds.config = Some(serde_json::json!({ "meshes": "meshes/ict-facekit" }));
        assert_eq!(head_frame_note(&ds), None, "not ICT persons");
        ds.labels[0].mesh = "ict:3".into();
        assert!(head_frame_note(&ds).unwrap().contains("whole skin"));
        ds.config = Some(serde_json::json!({ "meshes": "m", "head_frame": "narrow-face" }));
        assert_eq!(head_frame_note(&ds), None, "recorded");
    }
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn pairs_differ_by_the_threshold_in_every_angle(
            angles in proptest::collection::vec(proptest::array::uniform3(-90.0f32..90.0), 1..60),
            min in 0.0f32..60.0,
            seed in any::<u64>(),
        ) {
            let mut s = PairSampler::new(angles.clone(), min);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for _ in 0..2 {
                let pairs = s.epoch(&mut rng);
                for &(i, j) in &pairs {
                    for (a, b) in angles[i].iter().zip(&angles[j]) {
                        prop_assert!((a - b).abs() >= min);
                    }
                }
                // Every frame that has some partner is paired once per epoch, as the anchor.
                let mut anchors: Vec<usize> = pairs.iter().map(|p| p.0).collect();
                anchors.sort_unstable();
                let want: Vec<usize> = (0..angles.len())
                    .filter(|&i| (0..angles.len()).any(|j| pair_ok(&angles[i], &angles[j], min)))
                    .collect();
                prop_assert_eq!(anchors, want);
            }
        }
    }

    #[test]
    fn pair_rule_needs_all_three_angles() {
        assert!(pair_ok(&[0.0, 0.0, 0.0], &[30.0, -30.0, 31.0], 30.0));
        assert!(!pair_ok(&[0.0, 0.0, 0.0], &[30.0, -30.0, 29.9], 30.0));
        assert!(!pair_ok(&[0.0, 0.0, 0.0], &[90.0, 0.0, 90.0], 30.0));
    }

    #[test]
    fn the_crop_cache_round_trips_and_rejects_a_truncated_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("crops.bin");
        let meta: Vec<FrameMeta> = (0..3)
            .map(|i| FrameMeta {
                dataset: 0,
                id: 10 + i,
                identity: 7,
                angles: [i as f32, -2.5, 33.0],
                center_offset_mm: f32::NAN,
                ray: [0.1 * i as f32, -0.25],
            })
            .collect();
        let wide: Vec<u16> = (0..3 * WIDE_PIXELS).map(|v| (v % 65_000) as u16).collect();
        write_cache(&path, &meta, &wide).unwrap();
        let (m, w) = read_cache(&path).unwrap().unwrap();
        assert_eq!(w, wide);
        for (a, b) in m.iter().zip(&meta) {
            assert_eq!(
                (a.id, a.identity, a.angles, a.ray),
                (b.id, b.identity, b.angles, b.ray)
            );
            assert!(a.center_offset_mm.is_nan());
        }
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
        assert!(
            read_cache(&path).unwrap().is_none(),
            "a truncated cache is rebuilt"
        );
    }

    #[test]
    fn split_never_shares_an_identity() {
        let meta: Vec<FrameMeta> = (0..100)
            .map(|i| FrameMeta {
                dataset: 0,
                id: i,
                identity: (i % 7) as u32,
                angles: [0.0; 3],
                center_offset_mm: 0.0,
                ray: [0.0; 2],
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (train, val, val_ids) = split_by_identity(&meta, 0.2, &mut rng).unwrap();
        assert_eq!(train.len() + val.len(), 100);
        assert!(!val.is_empty() && !train.is_empty());
        for &t in &train {
            assert!(!val_ids.contains(&meta[t].identity));
        }
        for &v in &val {
            assert!(val_ids.contains(&meta[v].identity));
        }
        let one: Vec<FrameMeta> = meta
            .iter()
            .map(|m| FrameMeta { identity: 1, ..*m })
            .collect();
        assert!(split_by_identity(&one, 0.2, &mut rng).is_err());
    }
}
