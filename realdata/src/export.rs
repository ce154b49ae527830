//! Writing frames (a depth image and a head pose each) in the Biwi and ICT-3DHP layouts, so that
//! generated data can go through exactly the code paths real data takes.
//!
//! - Biwi: `ROOT/NN/depth.cal`, `ROOT/NN/frame_XXXXX_depth.bin`, `ROOT/NN/frame_XXXXX_pose.txt`
//!   (formats byte-compatible with the originals, see [`crate::biwi`]);
//! - ICT-3DHP: `ROOT/NN/depthAligned/depthXXXXX.png` (16-bit grayscale mm, frame numbers from 0)
//!   and `ROOT/NN/polhemusNorm.csv` (`tx,ty,tz,rx,ry,rz`, radians, `R = Rx Ry Rz`).

use std::io::Write;
use std::path::{Path, PathBuf};

use headpose_core::{DepthImage, HeadPose, Intrinsics};

use crate::biwi::{Calibration, write_cal, write_depth_bin, write_pose_txt};
use crate::error::{Error, Result};
use crate::ict3dhp::{DEPTH_DIR, POLHEMUS_FILE, PolhemusRecord, write_polhemus};

fn mkdir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p).map_err(|e| Error::io(p, e))
}

fn write(p: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(p, bytes).map_err(|e| Error::io(p, e))
}

fn check_size(img: &DepthImage, k: &Intrinsics, path: &Path) -> Result<()> {
    if (img.width, img.height) != (k.width, k.height)
        || img.data.len() != img.width as usize * img.height as usize
    {
        return Err(Error::Layout {
            path: path.into(),
            reason: format!(
                "depth image is {}x{} ({} pixels) but the camera is {}x{}",
                img.width,
                img.height,
                img.data.len(),
                k.width,
                k.height
            ),
        });
    }
    Ok(())
}

/// Writes one Biwi sequence folder `ROOT/NN/`.
#[derive(Debug)]
pub struct BiwiWriter {
    dir: PathBuf,
    intrinsics: Intrinsics,
    frames: usize,
}

impl BiwiWriter {
    /// Create `root/NN/` (two digits) with its `depth.cal` for `intrinsics`.
    pub fn create(root: impl AsRef<Path>, sequence: u32, intrinsics: Intrinsics) -> Result<Self> {
        let dir = root.as_ref().join(format!("{sequence:02}"));
        intrinsics.validate().map_err(|reason| Error::Layout {
            path: dir.clone(),
            reason: format!("invalid camera: {reason}"),
        })?;
        mkdir(&dir)?;
        let cal = Calibration::depth(intrinsics);
        write(&dir.join("depth.cal"), write_cal(&cal).as_bytes())?;
        Ok(BiwiWriter {
            dir,
            intrinsics,
            frames: 0,
        })
    }

    /// Write `frame_XXXXX_depth.bin` and `frame_XXXXX_pose.txt`; `pose` is a pose of our head
    /// frame, written in Biwi's head frame (its centre and axes) as Biwi's files have it.
    pub fn write_frame(&mut self, frame: u32, depth: &DepthImage, pose: &HeadPose) -> Result<()> {
        let depth_path = self.dir.join(format!("frame_{frame:05}_depth.bin"));
        check_size(depth, &self.intrinsics, &depth_path)?;
        write(&depth_path, &write_depth_bin(depth))?;
        let pose_path = self.dir.join(format!("frame_{frame:05}_pose.txt"));
        write(&pose_path, write_pose_txt(&pose.to_biwi_frame()).as_bytes())?;
        self.frames += 1;
        Ok(())
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn frames_written(&self) -> usize {
        self.frames
    }
}

/// Write a whole Biwi sequence; returns its folder.
pub fn export_biwi_sequence<'a>(
    root: impl AsRef<Path>,
    sequence: u32,
    intrinsics: Intrinsics,
    frames: impl IntoIterator<Item = (u32, &'a DepthImage, &'a HeadPose)>,
) -> Result<PathBuf> {
    let mut w = BiwiWriter::create(root, sequence, intrinsics)?;
    for (n, d, p) in frames {
        w.write_frame(n, d, p)?;
    }
    Ok(w.dir)
}

/// Writes one ICT-3DHP sequence folder `ROOT/NN/`.
#[derive(Debug)]
pub struct IctWriter {
    dir: PathBuf,
    intrinsics: Intrinsics,
    csv: std::fs::File,
    frames: usize,
}

impl IctWriter {
    /// Create `root/NN/depthAligned/` and an empty `root/NN/polhemusNorm.csv`, for the
    /// registered camera [`Intrinsics::ICT3DHP`] (the size of the images written is checked
    /// against it).
    pub fn create(root: impl AsRef<Path>, sequence: u32) -> Result<Self> {
        Self::create_with(root, sequence, Intrinsics::ICT3DHP)
    }

    /// As [`IctWriter::create`] with another camera (its size is what the images must have).
    pub fn create_with(
        root: impl AsRef<Path>,
        sequence: u32,
        intrinsics: Intrinsics,
    ) -> Result<Self> {
        let dir = root.as_ref().join(format!("{sequence:02}"));
        mkdir(&dir.join(DEPTH_DIR))?;
        let csv_path = dir.join(POLHEMUS_FILE);
        let csv = std::fs::File::create(&csv_path).map_err(|e| Error::io(&csv_path, e))?;
        Ok(IctWriter {
            dir,
            intrinsics,
            csv,
            frames: 0,
        })
    }

    /// Write the next frame: `depthAligned/depthXXXXX.png` and one line of the csv.
    pub fn write_frame(&mut self, depth: &DepthImage, pose: &HeadPose) -> Result<()> {
        let png = self
            .dir
            .join(DEPTH_DIR)
            .join(format!("depth{:05}.png", self.frames));
        check_size(depth, &self.intrinsics, &png)?;
        write(
            &png,
            &depth.to_png_bytes(headpose_core::depth::PngSpeed::Fast),
        )?;
        let line = write_polhemus(&[PolhemusRecord::from_pose(pose)]);
        let csv_path = self.dir.join(POLHEMUS_FILE);
        self.csv
            .write_all(line.as_bytes())
            .map_err(|e| Error::io(&csv_path, e))?;
        self.frames += 1;
        Ok(())
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn frames_written(&self) -> usize {
        self.frames
    }

    /// Flush the csv; returns the sequence folder.
    pub fn finish(mut self) -> Result<PathBuf> {
        let csv_path = self.dir.join(POLHEMUS_FILE);
        self.csv
            .flush()
            .and_then(|_| self.csv.sync_all())
            .map_err(|e| Error::io(&csv_path, e))?;
        Ok(self.dir)
    }
}

/// Write a whole ICT-3DHP sequence; returns its folder.
pub fn export_ict_sequence<'a>(
    root: impl AsRef<Path>,
    sequence: u32,
    frames: impl IntoIterator<Item = (&'a DepthImage, &'a HeadPose)>,
) -> Result<PathBuf> {
    let mut w = IctWriter::create(root, sequence)?;
    for (d, p) in frames {
        w.write_frame(d, p)?;
    }
    w.finish()
}
