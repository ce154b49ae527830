//! Readers and writers for the real head-pose datasets the project validates on.
//!
//! - [`biwi`]: the Biwi Kinect Head Pose file formats (`frame_*_depth.bin`, `depth.cal`,
//!   `frame_*_pose.txt`, `frame_*_pose.bin`), byte-compatible writers for them, and the
//!   dataset layout (`hpdb/NN/`, `faces_0/NN/`, a single folder of frames) with the evaluation
//!   protocol (test sequences 11 and 12, validation split by sequence);
//! - [`ict3dhp`]: ICT-3DHP (`NN/depthAligned/*.png`, `NN/polhemusNorm.csv`) and the
//!   first-frame-relative metric of its authors' scripts;
//! - [`export`]: writing generated frames in both layouts, so that the real-data code paths run
//!   end to end on generated data.
//!
//! Every parser is strict (a clear [`Error`] naming the file, never a panic, whatever the
//! bytes) and every writer produces what its parser reads back. Formats and test vectors are in
//! `shared/reference/datasets.md` §1, §2 and §4. Frames of both datasets convert to the project's
//! [`headpose_core::FrameLabel`] plus a [`headpose_core::DepthImage`], so the trainer can treat
//! real data like generated data.
//!
//! ```
//! use glam::DVec3;
//! use headpose_core::{DepthImage, EulerDeg, HeadPose, Intrinsics};
//! use headpose_realdata::biwi::{BiwiDataset, validation_split};
//! use headpose_realdata::export::BiwiWriter;
//!
//! let root = tempfile::tempdir().unwrap();
//! let k = Intrinsics::KINECT_V1;
//! let pose = HeadPose::from_euler(EulerDeg::new(-10.0, 20.0, 5.0), DVec3::new(30.0, -40.0, 950.0));
//! let mut depth = DepthImage::new(k.width, k.height);
//! depth.data[240 * 640 + 320] = 950;
//! for seq in [1, 11, 12, 13] {
//!     let mut w = BiwiWriter::create(root.path().join("hpdb"), seq, k).unwrap();
//!     w.write_frame(3, &depth, &pose).unwrap();
//! }
//!
//! let ds = BiwiDataset::open(root.path()).unwrap();
//! let split = ds.protocol_split(); // test on 11 and 12
//! assert_eq!(split.test, vec![11, 12]);
//! let val = validation_split(&split.train, 0.5); // whole sequences, by subject
//! let (train, skipped) = ds.load_all(ds.frames_of(&val.train), true).unwrap();
//! assert!(skipped.is_empty());
//! let label = &train[0].label; // a headpose_core::FrameLabel, angles from the matrix
//! assert!((label.euler_project().yaw - 20.0).abs() < 1e-6);
//! assert_eq!(train[0].depth, depth);
//! ```
//!
//! `FrameLabel::file` of a real frame is relative to the dataset root but names a `depth.bin`
//! (Biwi) or the dataset's PNG (ICT-3DHP): load depth through this crate ([`biwi::BiwiFrame`],
//! [`ict3dhp::IctFrame`]), not through `headpose_core::Dataset`.

pub mod biwi;
pub mod error;
pub mod export;
#[doc(hidden)]
pub mod fuzz_checks;
pub mod ict3dhp;
mod numfmt;

use std::path::{Path, PathBuf};

use headpose_core::FrameLabel;

pub use error::{DepthBinError, Error, Result};
pub use numfmt::fmt_g;

/// Load every item with `load`; with `skip_corrupt`, failures are left out and returned with
/// their reason, otherwise the first failure is the error. Shared by the Biwi and ICT-3DHP loaders.
pub(crate) fn load_each<I, S>(
    items: impl IntoIterator<Item = I>,
    skip_corrupt: bool,
    mut load: impl FnMut(I) -> Result<S>,
) -> Result<(Vec<S>, Vec<biwi::Skipped>)> {
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for item in items {
        match load(item) {
            Ok(s) => out.push(s),
            Err(e) if skip_corrupt => skipped.push(biwi::Skipped {
                path: e.path().to_path_buf(),
                reason: e.to_string(),
            }),
            Err(e) => return Err(e),
        }
    }
    Ok((out, skipped))
}

/// Read a real depth file by its extension: `.bin` as a Biwi `depth.bin`, `.png` as a 16-bit
/// depth PNG (millimetres).
pub fn read_depth_file(path: impl AsRef<Path>) -> Result<headpose_core::DepthImage> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("bin") => biwi::read_depth_bin(path),
        Some("png") => ict3dhp::read_depth_png(path),
        _ => Err(Error::Layout {
            path: path.into(),
            reason: "unknown depth file type: expected a Biwi .bin or a 16-bit .png".into(),
        }),
    }
}

/// The depth of a label made by this crate, from `root/label.file`, its size checked against
/// the label's camera.
pub(crate) fn load_label_depth(
    root: &Path,
    label: &FrameLabel,
) -> Result<headpose_core::DepthImage> {
    let path = root.join(&label.file);
    let img = read_depth_file(&path)?;
    let k = &label.intrinsics;
    if (img.width, img.height) != (k.width, k.height) {
        return Err(Error::Layout {
            path,
            reason: format!(
                "image is {}x{} but its label says {}x{}",
                img.width, img.height, k.width, k.height
            ),
        });
    }
    Ok(img)
}

/// `path` relative to `root` where it is inside it, with `/` separators.
pub(crate) fn relative_file(path: &Path, root: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .to_string_lossy()
        .replace('\\', "/")
}

/// Entries of a folder, sorted by name: (name, path, is a folder).
pub(crate) fn list_dir(dir: &Path) -> Result<Vec<(String, PathBuf, bool)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let e = e.map_err(|e| Error::io(dir, e))?;
        let path = e.path();
        let is_dir = path.is_dir();
        out.push((e.file_name().to_string_lossy().into_owned(), path, is_dir));
    }
    out.sort();
    Ok(out)
}

/// A folder name made only of (at most 4) digits, as a number: `07` -> 7.
pub(crate) fn digits_name(name: &str) -> Option<u32> {
    (!name.is_empty() && name.len() <= 4 && name.bytes().all(|b| b.is_ascii_digit()))
        .then(|| name.parse().ok())
        .flatten()
}
