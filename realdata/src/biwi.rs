//! Biwi Kinect Head Pose Database file formats (datasets.md §1.3–§1.6).
//!
//! - `frame_XXXXX_depth.bin`: [`read_depth_bin`], [`parse_depth_bin`], [`write_depth_bin`];
//! - `depth.cal` / `rgb.cal`: [`read_cal`], [`parse_cal`], [`write_cal`];
//! - `frame_XXXXX_pose.txt`: [`read_pose_txt`], [`parse_pose_txt`], [`write_pose_txt`];
//! - `frame_XXXXX_pose.bin`: [`read_pose_bin`], [`parse_pose_bin`], [`write_pose_bin`].
//!
//! Poses follow Biwi's own definitions ([`headpose_core::pose`], datasets.md 1.5-1.7):
//! `pose.txt` rows are the rotation `R` with `p_cam = R p_head + c` (the authority), and official
//! `pose.bin` angles are `R = Rz(roll) Ry(yaw) Rx(pitch)`, [`Convention::Biwi`]. Both are in
//! Biwi's head frame; [`headpose_core::biwi_head_frame`] maps them to ours.

use std::path::Path;

use glam::{DMat3, DVec3};
use headpose_core::pose::{from_rows, orthonormality_error, rows};
use headpose_core::{Convention, DepthImage, EulerDeg, HeadPose, Intrinsics};

use crate::error::{DepthBinError, Error, Result};

pub mod dataset;

pub use dataset::{
    BiwiDataset, BiwiFrame, BiwiLayout, BiwiOptions, BiwiSample, BiwiSequence, PoseSource, Skipped,
    Split, TEST_SEQUENCES, decode_mask_png, open_frame, protocol_split, sequence_of,
    validation_split,
};

/// Largest image side accepted in a `depth.bin` or `.cal` (the same bound as
/// [`Intrinsics::validate`]).
pub const MAX_SIDE: i32 = 8192;

/// Largest `max |M^T M - I|` accepted for a rotation read from text (the files carry about six
/// significant digits, which gives errors near 1e-6).
pub const ROTATION_TOLERANCE: f64 = 1e-3;

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

// ------------------------------------------------------------------------------------------------
// depth.bin

/// Read a Biwi `frame_XXXXX_depth.bin`.
pub fn read_depth_bin(path: impl AsRef<Path>) -> Result<DepthImage> {
    let path = path.as_ref();
    parse_depth_bin(&read_bytes(path)?, path)
}

/// Decode the bytes of a `depth.bin` (`path` is only used in errors).
///
/// Layout, all little-endian: `int32 W, int32 H`, then runs of `int32 n_empty` (that many zero
/// pixels), `int32 n_full`, `n_full x int16` depths in mm, until exactly `W*H` pixels are filled;
/// the file must end right after the last run. Anything else (a short header, a size outside
/// 1..=[`MAX_SIDE`], a negative count, a run past the end of the image, a truncated run, a
/// negative depth, trailing bytes) is a [`DepthBinError`] naming the run and byte offset.
pub fn parse_depth_bin(bytes: &[u8], path: &Path) -> Result<DepthImage> {
    let err = |kind| Error::DepthBin {
        path: path.to_path_buf(),
        kind,
    };
    let (width, height) = validate_depth_bin(bytes).map_err(err)?;
    // Second pass: the structure is known to be valid, so this cannot fail.
    let total = width as usize * height as usize;
    let mut data = Vec::with_capacity(total);
    let mut off = 8;
    while data.len() < total {
        let n_empty = le_i32(bytes, off) as usize;
        let n_full = le_i32(bytes, off + 4) as usize;
        off += 8;
        data.resize(data.len() + n_empty, 0);
        data.extend(
            bytes[off..off + 2 * n_full]
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]])),
        );
        off += 2 * n_full;
    }
    Ok(DepthImage {
        width,
        height,
        data,
    })
}

fn le_i32(b: &[u8], off: usize) -> i32 {
    i32::from_le_bytes([b[off], b[off + 1], b[off + 2], b[off + 3]])
}

/// Check the whole structure without allocating the image; returns the size.
fn validate_depth_bin(bytes: &[u8]) -> std::result::Result<(u32, u32), DepthBinError> {
    let len = bytes.len();
    if len < 8 {
        return Err(DepthBinError::ShortHeader { len });
    }
    let (w, h) = (le_i32(bytes, 0), le_i32(bytes, 4));
    if !(1..=MAX_SIDE).contains(&w) || !(1..=MAX_SIDE).contains(&h) {
        return Err(DepthBinError::BadSize {
            width: w,
            height: h,
            max: MAX_SIDE,
        });
    }
    let total = w as u64 * h as u64;
    let mut pixel = 0u64;
    let mut off = 8usize;
    let mut run = 0usize;
    while pixel < total {
        if len - off < 8 {
            return Err(DepthBinError::Truncated {
                run,
                offset: off,
                need: 8,
                len,
                what: "the run header (int32 n_empty, int32 n_full)",
            });
        }
        let (n_empty, n_full) = (le_i32(bytes, off), le_i32(bytes, off + 4));
        if n_empty < 0 || n_full < 0 {
            return Err(DepthBinError::NegativeCount {
                run,
                offset: off,
                n_empty,
                n_full,
            });
        }
        if pixel + n_empty as u64 + n_full as u64 > total {
            return Err(DepthBinError::RunOverflow {
                run,
                offset: off,
                pixel,
                n_empty,
                n_full,
                total,
            });
        }
        let values = off + 8;
        let need = 2 * n_full as usize;
        if len - values < need {
            return Err(DepthBinError::Truncated {
                run,
                offset: values,
                need,
                len,
                what: "the run's int16 depth values",
            });
        }
        pixel += n_empty as u64;
        for (i, c) in bytes[values..values + need].chunks_exact(2).enumerate() {
            let value = i16::from_le_bytes([c[0], c[1]]);
            if value < 0 {
                return Err(DepthBinError::NegativeDepth {
                    pixel: pixel + i as u64,
                    offset: values + 2 * i,
                    value,
                });
            }
        }
        pixel += n_full as u64;
        off = values + need;
        run += 1;
    }
    if off != len {
        return Err(DepthBinError::TrailingBytes {
            offset: off,
            extra: len - off,
        });
    }
    Ok((w as u32, h as u32))
}

/// Encode a depth image as a Biwi `depth.bin`, byte for byte as the original files: maximal runs
/// of zeros, each followed by the maximal run of non-zero pixels after it; the last run has
/// `n_full = 0` when the image ends with zeros (verified on the three fixture frames).
///
/// int16 cannot hold depths above 32767 mm: such values (far beyond any depth sensor's range)
/// are written as 32767. Pixels missing from a `data` shorter than `width * height` are written
/// as zeros, extra ones are ignored.
pub fn write_depth_bin(img: &DepthImage) -> Vec<u8> {
    let total = img.width as usize * img.height as usize;
    let px = |i: usize| img.data.get(i).copied().unwrap_or(0).min(i16::MAX as u16);
    let nz = (0..total).filter(|&i| px(i) != 0).count();
    let mut out = Vec::with_capacity(8 + 2 * nz + 64);
    out.extend_from_slice(&clamp_i32(img.width).to_le_bytes());
    out.extend_from_slice(&clamp_i32(img.height).to_le_bytes());
    let mut i = 0;
    while i < total {
        let start = i;
        while i < total && px(i) == 0 {
            i += 1;
        }
        let n_empty = i - start;
        let full_start = i;
        while i < total && px(i) != 0 {
            i += 1;
        }
        out.extend_from_slice(&(n_empty as i32).to_le_bytes());
        out.extend_from_slice(&((i - full_start) as i32).to_le_bytes());
        for j in full_start..i {
            out.extend_from_slice(&px(j).to_le_bytes());
        }
    }
    out
}

fn clamp_i32(v: u32) -> i32 {
    v.min(i32::MAX as u32) as i32
}

/// Write a `depth.bin` file.
pub fn save_depth_bin(path: impl AsRef<Path>, img: &DepthImage) -> Result<()> {
    let path = path.as_ref();
    std::fs::write(path, write_depth_bin(img)).map_err(|e| Error::io(path, e))
}

// ------------------------------------------------------------------------------------------------
// pose.bin

/// Read a Fanelli `frame_XXXXX_pose.bin`: the head centre (mm, depth-camera frame) and the
/// angles (degrees) in [`Convention::Fanelli`], the project convention.
pub fn read_pose_bin(path: impl AsRef<Path>) -> Result<(DVec3, EulerDeg)> {
    let path = path.as_ref();
    parse_pose_bin(&read_bytes(path)?, path)
}

/// Decode the 24 bytes of a `pose.bin`: 6 little-endian float32, centre x, y, z (mm), then pitch,
/// yaw, roll (degrees). Any other length, or a non-finite value, is an error.
pub fn parse_pose_bin(bytes: &[u8], path: &Path) -> Result<(DVec3, EulerDeg)> {
    let bad = |reason: String| Error::PoseBin {
        path: path.to_path_buf(),
        reason,
    };
    if bytes.len() != 24 {
        return Err(bad(format!(
            "{} bytes, expected exactly 24 (6 little-endian float32: centre x y z mm, pitch yaw roll deg)",
            bytes.len()
        )));
    }
    let mut v = [0f64; 6];
    for (i, c) in bytes.chunks_exact(4).enumerate() {
        let f = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        if !f.is_finite() {
            return Err(bad(format!("value {i} is {f}")));
        }
        v[i] = f as f64;
    }
    Ok((
        DVec3::new(v[0], v[1], v[2]),
        EulerDeg::new(v[3], v[4], v[5]),
    ))
}

/// Encode a `pose.bin` (float32, so about 7 significant digits survive).
pub fn write_pose_bin(center_mm: DVec3, euler: EulerDeg) -> Vec<u8> {
    [
        center_mm.x,
        center_mm.y,
        center_mm.z,
        euler.pitch,
        euler.yaw,
        euler.roll,
    ]
    .iter()
    .flat_map(|&v| (v as f32).to_le_bytes())
    .collect()
}

/// The pose of an official `pose.bin` as a [`HeadPose`] (the angles are Biwi's official
/// convention, [`Convention::Biwi`]; a demo-package `pose.bin` decodes with
/// [`pose_from_bin_in`] and [`Convention::Fanelli`]).
pub fn pose_from_bin(center_mm: DVec3, euler: EulerDeg) -> HeadPose {
    pose_from_bin_in(center_mm, euler, Convention::Biwi)
}

/// The pose of a `pose.bin` whose angles are in `convention`.
pub fn pose_from_bin_in(center_mm: DVec3, euler: EulerDeg, convention: Convention) -> HeadPose {
    HeadPose {
        rotation: convention.to_matrix(euler),
        center: center_mm,
    }
}

// ------------------------------------------------------------------------------------------------
// depth.cal / rgb.cal

/// A Biwi camera calibration file (`depth.cal`, `rgb.cal`): 27 numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The K matrix and the image size of the last line.
    pub intrinsics: Intrinsics,
    /// Four distortion coefficients (all zero in the files seen).
    pub distortion: [f64; 4],
    /// The "global rotation" (identity for `depth.cal`).
    pub rotation: DMat3,
    /// The "global translation", mm (zero for `depth.cal`).
    pub translation: DVec3,
}

impl Calibration {
    /// A `depth.cal` for a camera: no distortion, identity rotation, zero translation (the depth
    /// camera is the reference frame).
    pub fn depth(intrinsics: Intrinsics) -> Self {
        Calibration {
            intrinsics,
            distortion: [0.0; 4],
            rotation: DMat3::IDENTITY,
            translation: DVec3::ZERO,
        }
    }
}

/// Read a Biwi `.cal` file.
pub fn read_cal(path: impl AsRef<Path>) -> Result<Calibration> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| Error::Cal {
        path: path.to_path_buf(),
        reason: format!("not text: {e}"),
    })?;
    parse_cal(text, path)
}

/// Whitespace-separated numbers of a text file, with an error naming the first bad token.
fn numbers(text: &str) -> std::result::Result<Vec<f64>, String> {
    let mut out = Vec::new();
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (i, line) in text.lines().enumerate() {
        for tok in line.split_whitespace() {
            match tok.parse::<f64>() {
                Ok(v) if v.is_finite() => out.push(v),
                _ => return Err(format!("line {}: `{}` is not a finite number", i + 1, tok)),
            }
        }
    }
    Ok(out)
}

/// Parse the text of a `.cal`: exactly 27 whitespace-separated numbers, K (3x3 row-major,
/// `fx 0 cx / 0 fy cy / 0 0 1`), 4 distortion coefficients, R (3x3 row-major), t (3, mm),
/// width and height.
pub fn parse_cal(text: &str, path: &Path) -> Result<Calibration> {
    let bad = |reason: String| Error::Cal {
        path: path.to_path_buf(),
        reason,
    };
    let v = numbers(text).map_err(bad)?;
    if v.len() != 27 {
        return Err(bad(format!(
            "found {} numbers, expected exactly 27 (K 3x3, 4 distortion, R 3x3, t 3, width height)",
            v.len()
        )));
    }
    if v[1] != 0.0 || v[3] != 0.0 || v[6] != 0.0 || v[7] != 0.0 || v[8] != 1.0 {
        return Err(bad(format!(
            "K must be [fx 0 cx; 0 fy cy; 0 0 1], found [{} {} {}; {} {} {}; {} {} {}]",
            v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]
        )));
    }
    let side = |x: f64, what: &str| {
        if x.fract() == 0.0 && (1.0..=MAX_SIDE as f64).contains(&x) {
            Ok(x as u32)
        } else {
            Err(bad(format!(
                "image {what} {x} must be a whole number of pixels in 1..={MAX_SIDE}"
            )))
        }
    };
    let intrinsics = Intrinsics {
        fx: v[0],
        fy: v[4],
        cx: v[2],
        cy: v[5],
        width: side(v[25], "width")?,
        height: side(v[26], "height")?,
    };
    intrinsics.validate().map_err(bad)?;
    let rotation = from_rows(&[
        [v[13], v[14], v[15]],
        [v[16], v[17], v[18]],
        [v[19], v[20], v[21]],
    ]);
    check_rotation(&rotation).map_err(bad)?;
    Ok(Calibration {
        intrinsics,
        distortion: [v[9], v[10], v[11], v[12]],
        rotation,
        translation: DVec3::new(v[22], v[23], v[24]),
    })
}

/// Format a `.cal` as the Biwi files: each number followed by a space, blocks separated by blank
/// lines, the last line `W H` without a trailing space (datasets.md §1.4; byte-identical to the
/// fixture's `depth.cal` for [`Intrinsics::KINECT_V1`]). Numbers are written in the shortest form
/// that reads back exactly, which is the originals' C++ `%g` form whenever a value has at most six
/// significant digits (as all values in the original files do), and loses nothing otherwise.
pub fn write_cal(cal: &Calibration) -> String {
    let k = &cal.intrinsics;
    let line = |vals: &[f64]| {
        let mut s = String::new();
        for v in vals {
            s.push_str(&fmt_num(*v));
            s.push(' ');
        }
        s.push('\n');
        s
    };
    let r = rows(&cal.rotation);
    let t = cal.translation;
    let mut s = String::new();
    s += &line(&[k.fx, 0.0, k.cx]);
    s += &line(&[0.0, k.fy, k.cy]);
    s += &line(&[0.0, 0.0, 1.0]);
    s += "\n";
    s += &line(&cal.distortion);
    s += "\n";
    for row in r {
        s += &line(&row);
    }
    s += "\n";
    s += &line(&[t.x, t.y, t.z]);
    s += "\n";
    s += &format!("{} {}\n", k.width, k.height);
    s
}

/// Shortest decimal that parses back to exactly `v` (no exponent, like C++ `%g` for the
/// magnitudes found in these files).
fn fmt_num(v: f64) -> String {
    format!("{v}")
}

fn check_rotation(m: &DMat3) -> std::result::Result<(), String> {
    let (err, det) = orthonormality_error(m);
    // NaN-safe: a NaN error or determinant is not a rotation.
    let is_rotation = err.is_finite() && err <= ROTATION_TOLERANCE && det.is_finite() && det > 0.0;
    if !is_rotation {
        let r = rows(m);
        return Err(format!(
            "the matrix {r:?} is not a rotation: max |M^T M - I| = {err:.3e} (tolerance {ROTATION_TOLERANCE:.0e}), determinant {det:.6}"
        ));
    }
    Ok(())
}

// ------------------------------------------------------------------------------------------------
// pose.txt

/// Read a Biwi `frame_XXXXX_pose.txt`: rotation rows then head centre, as a [`HeadPose`]
/// (`p_cam = R p_head + c`, the project's reading of the file).
pub fn read_pose_txt(path: impl AsRef<Path>) -> Result<HeadPose> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| Error::PoseTxt {
        path: path.to_path_buf(),
        reason: format!("not text: {e}"),
    })?;
    parse_pose_txt(text, path)
}

/// Parse the text of a `pose.txt`: exactly 12 whitespace-separated numbers, the three rotation
/// rows and the centre (mm). A matrix that is not a rotation within [`ROTATION_TOLERANCE`]
/// (checked with [`orthonormality_error`], determinant positive) is an error.
pub fn parse_pose_txt(text: &str, path: &Path) -> Result<HeadPose> {
    let bad = |reason: String| Error::PoseTxt {
        path: path.to_path_buf(),
        reason,
    };
    let v = numbers(text).map_err(bad)?;
    if v.len() != 12 {
        return Err(bad(format!(
            "found {} numbers, expected exactly 12 (3 rotation rows, then the head centre x y z mm)",
            v.len()
        )));
    }
    let rotation = from_rows(&[[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]]);
    check_rotation(&rotation).map_err(bad)?;
    Ok(HeadPose {
        rotation,
        center: DVec3::new(v[9], v[10], v[11]),
    })
}

/// Format a `pose.txt` as the Biwi files: three rotation rows, a blank line, the centre; each
/// number followed by a space. Numbers are written in the shortest form that reads back exactly
/// (the originals' six-significant-digit text for values read from an original file).
pub fn write_pose_txt(pose: &HeadPose) -> String {
    let mut s = String::new();
    let mut line = |vals: &[f64]| {
        for v in vals {
            s.push_str(&fmt_num(*v));
            s.push(' ');
        }
        s.push('\n');
    };
    for row in rows(&pose.rotation) {
        line(&row);
    }
    let c = pose.center;
    line(&[]);
    line(&[c.x, c.y, c.z]);
    s
}

/// Write a `pose.txt` file.
pub fn save_pose_txt(path: impl AsRef<Path>, pose: &HeadPose) -> Result<()> {
    let path = path.as_ref();
    std::fs::write(path, write_pose_txt(pose)).map_err(|e| Error::io(path, e))
}

/// Write a `.cal` file.
pub fn save_cal(path: impl AsRef<Path>, cal: &Calibration) -> Result<()> {
    let path = path.as_ref();
    std::fs::write(path, write_cal(cal)).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("mem")
    }

    fn header(w: i32, h: i32) -> Vec<u8> {
        let mut b = w.to_le_bytes().to_vec();
        b.extend_from_slice(&h.to_le_bytes());
        b
    }

    fn run(b: &mut Vec<u8>, e: i32, vals: &[i16]) {
        b.extend_from_slice(&e.to_le_bytes());
        b.extend_from_slice(&(vals.len() as i32).to_le_bytes());
        for v in vals {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }

    fn kind(r: Result<DepthImage>) -> DepthBinError {
        match r {
            Err(Error::DepthBin { kind, path }) => {
                assert_eq!(path, Path::new("mem"));
                kind
            }
            other => panic!("expected a depth.bin error, got {other:?}"),
        }
    }

    #[test]
    fn small_depth_bin_decodes_and_reencodes() {
        let mut b = header(3, 2);
        run(&mut b, 1, &[900, 901]);
        run(&mut b, 2, &[5]);
        let img = parse_depth_bin(&b, p()).unwrap();
        assert_eq!(img.data, vec![0, 900, 901, 0, 0, 5]);
        assert_eq!(write_depth_bin(&img), b);
        // All zeros: one run with n_full = 0; no zeros: one run with n_empty = 0.
        let z = DepthImage::new(4, 1);
        assert_eq!(write_depth_bin(&z)[8..], [4, 0, 0, 0, 0, 0, 0, 0]);
        let full = DepthImage {
            width: 2,
            height: 1,
            data: vec![7, 8],
        };
        let mut want = header(2, 1);
        run(&mut want, 0, &[7, 8]);
        assert_eq!(write_depth_bin(&full), want);
    }

    #[test]
    fn depth_bin_errors_are_typed() {
        assert!(matches!(
            kind(parse_depth_bin(&[1, 2, 3], p())),
            DepthBinError::ShortHeader { len: 3 }
        ));
        assert!(matches!(
            kind(parse_depth_bin(&header(0, 480), p())),
            DepthBinError::BadSize { .. }
        ));
        assert!(matches!(
            kind(parse_depth_bin(&header(-640, 480), p())),
            DepthBinError::BadSize { .. }
        ));
        assert!(matches!(
            kind(parse_depth_bin(&header(100_000, 100_000), p())),
            DepthBinError::BadSize { .. }
        ));
        // Header only.
        assert!(matches!(
            kind(parse_depth_bin(&header(2, 2), p())),
            DepthBinError::Truncated {
                run: 0,
                offset: 8,
                ..
            }
        ));
        // Overflow.
        let mut b = header(2, 2);
        run(&mut b, 3, &[1, 2]);
        assert!(matches!(
            kind(parse_depth_bin(&b, p())),
            DepthBinError::RunOverflow { run: 0, .. }
        ));
        // Huge counts that would overflow 32-bit arithmetic.
        let mut b = header(2, 2);
        b.extend_from_slice(&i32::MAX.to_le_bytes());
        b.extend_from_slice(&i32::MAX.to_le_bytes());
        assert!(matches!(
            kind(parse_depth_bin(&b, p())),
            DepthBinError::RunOverflow { .. }
        ));
        // Negative.
        let mut b = header(2, 2);
        b.extend_from_slice(&(-1i32).to_le_bytes());
        b.extend_from_slice(&5i32.to_le_bytes());
        assert!(matches!(
            kind(parse_depth_bin(&b, p())),
            DepthBinError::NegativeCount { n_empty: -1, .. }
        ));
        // Truncated values.
        let mut b = header(2, 2);
        run(&mut b, 0, &[1, 2, 3, 4]);
        b.truncate(b.len() - 1);
        assert!(matches!(
            kind(parse_depth_bin(&b, p())),
            DepthBinError::Truncated {
                run: 0,
                need: 8,
                ..
            }
        ));
        // Trailing bytes.
        let mut b = header(2, 2);
        run(&mut b, 0, &[1, 2, 3, 4]);
        b.push(0);
        assert!(matches!(
            kind(parse_depth_bin(&b, p())),
            DepthBinError::TrailingBytes { extra: 1, .. }
        ));
        // Negative depth.
        let mut b = header(2, 1);
        run(&mut b, 1, &[-3]);
        assert!(matches!(
            kind(parse_depth_bin(&b, p())),
            DepthBinError::NegativeDepth {
                pixel: 1,
                value: -3,
                ..
            }
        ));
        let msg = parse_depth_bin(&b, Path::new("x/frame_00001_depth.bin"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("x/frame_00001_depth.bin"), "{msg}");
    }

    #[test]
    fn pose_bin_round_trip_and_errors() {
        let c = DVec3::new(74.076, -83.645, 913.942);
        let e = EulerDeg::new(-26.455, 19.148, 6.157);
        let (c2, e2) = parse_pose_bin(&write_pose_bin(c, e), p()).unwrap();
        assert!((c2 - c).length() < 1e-3);
        assert!((e2.pitch - e.pitch).abs() < 1e-5 && (e2.roll - e.roll).abs() < 1e-5);
        assert!(parse_pose_bin(&[0; 23], p()).is_err());
        assert!(parse_pose_bin(&[0; 25], p()).is_err());
        let mut nan = write_pose_bin(c, e);
        nan[20..24].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(parse_pose_bin(&nan, p()).is_err());
    }

    #[test]
    fn cal_round_trip_and_errors() {
        let cal = Calibration::depth(Intrinsics::KINECT_V1);
        let text = write_cal(&cal);
        assert_eq!(
            text,
            "575.816 0 320 \n0 575.816 240 \n0 0 1 \n\n0 0 0 0 \n\n1 0 0 \n0 1 0 \n0 0 1 \n\n0 0 0 \n\n640 480\n"
        );
        assert_eq!(parse_cal(&text, p()).unwrap(), cal);
        let missing = text.replace("640 480", "640");
        let err = parse_cal(&missing, p()).unwrap_err().to_string();
        assert!(err.contains("26 numbers") && err.contains("27"), "{err}");
        assert!(parse_cal(&format!("{text} 1"), p()).is_err());
        assert!(parse_cal(&text.replace("575.816 0 320", "575.816 x 320"), p()).is_err());
        assert!(parse_cal(&text.replace("640 480", "640.5 480"), p()).is_err());
        assert!(parse_cal(&text.replace("640 480", "0 480"), p()).is_err());
        assert!(parse_cal(&text.replace("575.816 0 320", "575.816 1 320"), p()).is_err());
        assert!(parse_cal(&text.replace("1 0 0 \n0 1 0", "2 0 0 \n0 1 0"), p()).is_err());
        assert!(parse_cal("", p()).is_err());
    }

    #[test]
    fn rgb_cal_of_sequence_12_parses() {
        // datasets.md 1.4 (HF card).
        let text = "517.679 0 320 \n0 517.679 240.5 \n0 0 1 \n\n0 0 0 0 \n\n\
            0.999947 0.00432361 0.00929419 \n-0.00446314 0.999877 0.0150443 \n\
            -0.009228 -0.015085 0.999844 \n\n-24.0198 5.8896 -13.2308 \n\n640 480\n";
        let cal = parse_cal(text, p()).unwrap();
        assert_eq!(cal.intrinsics.cy, 240.5);
        assert_eq!(cal.translation, DVec3::new(-24.0198, 5.8896, -13.2308));
        assert_eq!(write_cal(&cal), text);
    }

    #[test]
    fn pose_txt_errors() {
        assert!(parse_pose_txt("1 0 0\n0 1 0\n0 0 1\n\n1 2", p()).is_err());
        assert!(parse_pose_txt("1 0 0\n0 1 0\n0 0 1\n\n1 2 3 4", p()).is_err());
        assert!(parse_pose_txt("1 0 0\n0 1 0\n0 0 nan\n\n1 2 3", p()).is_err());
        let scaled = parse_pose_txt("2 0 0\n0 2 0\n0 0 2\n\n1 2 3", p()).unwrap_err();
        assert!(scaled.to_string().contains("not a rotation"), "{scaled}");
        let mirror = parse_pose_txt("-1 0 0\n0 1 0\n0 0 1\n\n1 2 3", p()).unwrap_err();
        assert!(mirror.to_string().contains("determinant"), "{mirror}");
        let ok = parse_pose_txt("1 0 0\n0 1 0\n0 0 1\n\n1 2 3", p()).unwrap();
        assert_eq!(ok.center, DVec3::new(1.0, 2.0, 3.0));
    }
}
