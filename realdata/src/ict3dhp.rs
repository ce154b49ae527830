//! ICT-3DHP (USC ICT 3D Head Pose, datasets.md §2): sequences `02, 04, ..., 20`, each with
//! `depthAligned/` (depth registered to the colour camera, one PNG a frame) and
//! `polhemusNorm.csv` (`tx,ty,tz,rx,ry,rz` a line, rotations in radians,
//! `R = Rx(rx) Ry(ry) Rz(rz)` as in OpenFace's evaluation scripts).
//!
//! No real ICT-3DHP file was available to check the PNG naming and bit depth, so the reader
//! accepts the plausible variants and says what it found ([`IctDataset::report`]): any `.png`
//! in `depthAligned/` whose name contains digits, sorted by the last number in the name;
//! 16-bit grayscale (with or without alpha) read as millimetres; 8-bit or colour images are
//! refused with the reason.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};
use headpose_core::{Convention, DepthImage, EulerDeg, FrameLabel, HeadPose, Intrinsics};

use crate::biwi::Skipped;
use crate::error::{Error, Result};

/// The ten sequence folders of ICT-3DHP.
pub const SEQUENCES: [u32; 10] = [2, 4, 6, 8, 10, 12, 14, 16, 18, 20];
/// Ground truth file of a sequence.
pub const POLHEMUS_FILE: &str = "polhemusNorm.csv";
/// Depth folder of a sequence.
pub const DEPTH_DIR: &str = "depthAligned";

/// One line of `polhemusNorm.csv`: translation `tx, ty, tz` (units unverified; mm assumed) and
/// rotation `rx, ry, rz` in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolhemusRecord {
    pub t: DVec3,
    pub r_rad: DVec3,
}

impl PolhemusRecord {
    /// `Rx(rx) Ry(ry) Rz(rz)` (OpenFace), which is the project convention with the angles in
    /// radians: pitch = rx, yaw = ry, roll = rz.
    pub fn rotation(&self) -> DMat3 {
        Convention::Fanelli.to_matrix(self.euler())
    }

    /// The angles in degrees, as project-convention Euler angles.
    pub fn euler(&self) -> EulerDeg {
        EulerDeg::new(
            self.r_rad.x.to_degrees(),
            self.r_rad.y.to_degrees(),
            self.r_rad.z.to_degrees(),
        )
    }

    /// The record as a head pose (centre = the translation, as the paper used it).
    pub fn pose(&self) -> HeadPose {
        HeadPose {
            rotation: self.rotation(),
            center: self.t,
        }
    }

    /// The record of a pose (angles of the project convention, in radians).
    pub fn from_pose(pose: &HeadPose) -> Self {
        let e = pose.euler();
        PolhemusRecord {
            t: pose.center,
            r_rad: DVec3::new(
                e.pitch.to_radians(),
                e.yaw.to_radians(),
                e.roll.to_radians(),
            ),
        }
    }
}

/// Read a `polhemusNorm.csv`.
pub fn read_polhemus(path: impl AsRef<Path>) -> Result<Vec<PolhemusRecord>> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| Error::Polhemus {
        path: path.into(),
        line: 0,
        reason: format!("not text: {e}"),
    })?;
    parse_polhemus(text, path)
}

/// Parse `polhemusNorm.csv`: one record a line, six numbers separated by commas (or
/// whitespace), blank lines ignored, a header line (no number in it) allowed first. Anything
/// else is an error naming the line.
pub fn parse_polhemus(text: &str, path: &Path) -> Result<Vec<PolhemusRecord>> {
    let mut out = Vec::new();
    let mut seen_content = false;
    for (i, line) in text.lines().enumerate() {
        let bad = |reason: String| Error::Polhemus {
            path: path.into(),
            line: i + 1,
            reason,
        };
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        // Comma-separated (one trailing comma tolerated); a line without commas may be
        // whitespace-separated.
        let fields: Vec<&str> = if line.contains(',') {
            let mut f: Vec<&str> = line.split(',').map(str::trim).collect();
            if f.len() > 1 && f.last() == Some(&"") {
                f.pop();
            }
            f
        } else {
            line.split_whitespace().collect()
        };
        let nums: Vec<Option<f64>> = fields
            .iter()
            .map(|f| f.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        let is_header = fields.iter().all(|f| f.parse::<f64>().is_err());
        if !seen_content && is_header {
            seen_content = true;
            continue; // a header
        }
        seen_content = true;
        if let Some(j) = nums.iter().position(Option::is_none) {
            return Err(bad(format!(
                "field {} `{}` is not a finite number",
                j + 1,
                fields[j]
            )));
        }
        if nums.len() != 6 {
            return Err(bad(format!(
                "{} numbers, expected 6 (tx,ty,tz,rx,ry,rz)",
                nums.len()
            )));
        }
        let v: Vec<f64> = nums.into_iter().flatten().collect();
        out.push(PolhemusRecord {
            t: DVec3::new(v[0], v[1], v[2]),
            r_rad: DVec3::new(v[3], v[4], v[5]),
        });
    }
    Ok(out)
}

/// Format records as `polhemusNorm.csv` (`tx,ty,tz,rx,ry,rz`, shortest round-trip decimals).
pub fn write_polhemus(records: &[PolhemusRecord]) -> String {
    let mut s = String::new();
    for r in records {
        s += &format!(
            "{},{},{},{},{},{}\n",
            r.t.x, r.t.y, r.t.z, r.r_rad.x, r.r_rad.y, r.r_rad.z
        );
    }
    s
}

/// The frame number in a depth PNG's name: the last run of digits of the stem
/// (`depth00012.png`, `frame_12_depth.png`, `12.png` -> 12).
pub fn depth_frame_number(file_name: &str) -> Option<u64> {
    let lower = file_name.to_ascii_lowercase();
    let stem = lower.strip_suffix(".png")?;
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    let digits = &stem[start..end];
    (digits.len() <= 18).then(|| digits.parse().ok()).flatten()
}

/// The name with its frame number replaced by `#`s, to report the naming found.
fn naming_pattern(file_name: &str) -> String {
    let lower = file_name.to_ascii_lowercase();
    let Some(stem) = lower.strip_suffix(".png") else {
        return file_name.to_string();
    };
    let Some(end) = stem.rfind(|c: char| c.is_ascii_digit()).map(|e| e + 1) else {
        return file_name.to_string();
    };
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    format!(
        "{}{}{}",
        &file_name[..start],
        "#".repeat(end - start),
        &file_name[end..]
    )
}

/// What a depth PNG holds, as found in its header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PngFormat {
    pub width: u32,
    pub height: u32,
    pub color: String,
    pub bits: u8,
}

fn png_info<'a>(
    bytes: &'a [u8],
    path: &Path,
) -> Result<(png::Reader<std::io::Cursor<&'a [u8]>>, PngFormat)> {
    let bad = |reason: String| Error::Png {
        path: path.into(),
        reason,
    };
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::IDENTITY);
    let reader = dec.read_info().map_err(|e| bad(e.to_string()))?;
    let info = reader.info();
    let fmt = PngFormat {
        width: info.width,
        height: info.height,
        color: format!("{:?}", info.color_type),
        bits: info.bit_depth as u8,
    };
    Ok((reader, fmt))
}

/// Decode a depth PNG: 16-bit grayscale (alpha, if any, ignored) as millimetres.
pub fn decode_depth_png(bytes: &[u8], path: &Path) -> Result<(DepthImage, PngFormat)> {
    let bad = |reason: String| Error::Png {
        path: path.into(),
        reason,
    };
    let (mut reader, fmt) = png_info(bytes, path)?;
    let info = reader.info();
    let channels = match (info.color_type, info.bit_depth) {
        (png::ColorType::Grayscale, png::BitDepth::Sixteen) => 1,
        (png::ColorType::GrayscaleAlpha, png::BitDepth::Sixteen) => 2,
        (c, b) => {
            return Err(bad(format!(
                "found {c:?} at {b:?} bits; depth must be 16-bit grayscale in millimetres"
            )));
        }
    };
    let (w, h) = (fmt.width, fmt.height);
    if w as u64 * h as u64 > 8192 * 8192 {
        return Err(bad(format!("implausible size {w}x{h}")));
    }
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| bad(e.to_string()))?;
    let data: Vec<u16> = buf[..frame.buffer_size()]
        .chunks_exact(2 * channels)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect();
    if data.len() != w as usize * h as usize {
        return Err(bad("pixel data does not match the image size".into()));
    }
    Ok((
        DepthImage {
            width: w,
            height: h,
            data,
        },
        fmt,
    ))
}

/// Read a depth PNG file (see [`decode_depth_png`]).
pub fn read_depth_png(path: impl AsRef<Path>) -> Result<DepthImage> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    decode_depth_png(&bytes, path).map(|(img, _)| img)
}

/// The ICT-3DHP sequence of a label made by this crate (`mesh` is `ict3dhp:NN`).
pub fn sequence_of(label: &FrameLabel) -> Option<u32> {
    label.mesh.strip_prefix("ict3dhp:")?.parse().ok()
}

/// One frame: the i-th depth PNG (by frame number) with the i-th line of `polhemusNorm.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct IctFrame {
    /// Sequence number, `None` for a single sequence folder not named with digits.
    pub sequence: Option<u32>,
    /// Position in the sequence (0-based): the line of the ground truth used.
    pub index: usize,
    /// The number in the PNG's name.
    pub number: u64,
    pub png_path: PathBuf,
    pub record: PolhemusRecord,
    pub pose: HeadPose,
    pub intrinsics: Intrinsics,
}

impl IctFrame {
    /// A dataset-wide unique id: `sequence * 1000000 + index`.
    pub fn id(&self) -> u64 {
        self.sequence.unwrap_or(0) as u64 * 1_000_000 + self.index as u64
    }

    pub fn load_depth(&self) -> Result<DepthImage> {
        let img = read_depth_png(&self.png_path)?;
        let k = &self.intrinsics;
        if (img.width, img.height) != (k.width, k.height) {
            return Err(Error::Layout {
                path: self.png_path.clone(),
                reason: format!(
                    "image is {}x{} but the ICT-3DHP camera is {}x{}",
                    img.width, img.height, k.width, k.height
                ),
            });
        }
        Ok(img)
    }

    /// The frame as a project label. `identity` is the sequence number (one subject a sequence).
    pub fn label(&self, root: &Path) -> FrameLabel {
        headpose_core::FrameLabel::new(
            self.id(),
            crate::relative_file(&self.png_path, root),
            &self.pose,
            self.intrinsics,
            match self.sequence {
                Some(s) => format!("ict3dhp:{s:02}"),
                None => "ict3dhp".into(),
            },
            2000 + self.sequence.unwrap_or(0),
        )
    }
}

/// One sequence folder.
#[derive(Debug, Clone, PartialEq)]
pub struct IctSequence {
    pub id: Option<u32>,
    pub dir: PathBuf,
    pub frames: Vec<IctFrame>,
    /// PNGs found in `depthAligned/` and records in `polhemusNorm.csv`.
    pub png_count: usize,
    pub record_count: usize,
    /// The naming patterns of the PNGs (`depth#####.png`), with counts.
    pub naming: BTreeMap<String, usize>,
    /// Header of the first PNG, if it could be read.
    pub first_png: Option<PngFormat>,
    /// Smallest and largest non-zero value of the first PNG (to check the unit is mm), if it
    /// decoded.
    pub first_depth_range: Option<(u16, u16)>,
}

/// Options of [`IctDataset::open_with`].
#[derive(Debug, Clone)]
pub struct IctOptions {
    /// Pair the first `min(png, records)` frames when the counts differ (noted in the report)
    /// instead of failing.
    pub allow_count_mismatch: bool,
    /// Leave out sequences whose files are missing or corrupt (listed in `skipped`).
    pub skip_corrupt: bool,
    /// Only these sequences (`None`: all present).
    pub sequences: Option<Vec<u32>>,
    /// The camera of the registered depth ([`Intrinsics::ICT3DHP`]).
    pub intrinsics: Intrinsics,
}

impl Default for IctOptions {
    fn default() -> Self {
        IctOptions {
            allow_count_mismatch: false,
            skip_corrupt: false,
            sequences: None,
            intrinsics: Intrinsics::ICT3DHP,
        }
    }
}

/// An ICT-3DHP dataset (or some of its sequences).
#[derive(Debug, Clone)]
pub struct IctDataset {
    pub root: PathBuf,
    pub sequences: Vec<IctSequence>,
    pub skipped: Vec<Skipped>,
    /// Things worth telling the user (missing sequences, count mismatches).
    pub notes: Vec<String>,
}

/// A loaded frame: label and depth.
#[derive(Debug, Clone)]
pub struct IctSample {
    pub label: FrameLabel,
    pub depth: DepthImage,
}

fn is_sequence_dir(dir: &Path) -> bool {
    dir.join(DEPTH_DIR).is_dir() || dir.join(POLHEMUS_FILE).is_file()
}

impl IctDataset {
    pub fn open(root: impl AsRef<Path>) -> Result<IctDataset> {
        Self::open_with(root, &IctOptions::default())
    }

    /// Open a folder of `NN/` sequences (or one sequence folder holding `depthAligned/`).
    pub fn open_with(root: impl AsRef<Path>, opts: &IctOptions) -> Result<IctDataset> {
        let root = root.as_ref().to_path_buf();
        if !root.is_dir() {
            return Err(Error::Layout {
                path: root,
                reason: "not a folder: expected ICT-3DHP sequence folders 02, 04, ..., 20 (each with depthAligned/ and polhemusNorm.csv)".into(),
            });
        }
        let mut dirs = Vec::new();
        for (name, path, is_dir) in crate::list_dir(&root)? {
            if let (true, Some(n)) = (is_dir, crate::digits_name(&name)) {
                if is_sequence_dir(&path) {
                    dirs.push((Some(n), path));
                }
            }
        }
        let mut notes = Vec::new();
        if dirs.is_empty() {
            if is_sequence_dir(&root) {
                let name = root
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                dirs.push((crate::digits_name(&name), root.clone()));
            } else {
                return Err(Error::Layout {
                    path: root,
                    reason: "no ICT-3DHP sequences found: expected folders 02, 04, ..., 20 each with depthAligned/ and polhemusNorm.csv".into(),
                });
            }
        } else {
            let present: Vec<u32> = dirs.iter().filter_map(|(n, _)| *n).collect();
            let missing: Vec<u32> = SEQUENCES
                .iter()
                .copied()
                .filter(|s| !present.contains(s))
                .collect();
            if !missing.is_empty() {
                notes.push(format!("sequences missing: {missing:?}"));
            }
            let extra: Vec<u32> = present
                .iter()
                .copied()
                .filter(|s| !SEQUENCES.contains(s))
                .collect();
            if !extra.is_empty() {
                notes.push(format!(
                    "sequences not in ICT-3DHP's list (read anyway): {extra:?}"
                ));
            }
        }
        dirs.sort_by_key(|(n, _)| *n);
        if let Some(wanted) = &opts.sequences {
            dirs.retain(|(n, _)| n.is_some_and(|n| wanted.contains(&n)));
        }
        let mut sequences = Vec::new();
        let mut skipped = Vec::new();
        for (id, dir) in dirs {
            match open_sequence(id, &dir, opts, &mut notes) {
                Ok(s) => sequences.push(s),
                Err(e) if opts.skip_corrupt => skipped.push(Skipped {
                    path: e.path().to_path_buf(),
                    reason: e.to_string(),
                }),
                Err(e) => return Err(e),
            }
        }
        Ok(IctDataset {
            root,
            sequences,
            skipped,
            notes,
        })
    }

    pub fn frames(&self) -> impl Iterator<Item = &IctFrame> {
        self.sequences.iter().flat_map(|s| s.frames.iter())
    }

    pub fn len(&self) -> usize {
        self.sequences.iter().map(|s| s.frames.len()).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn labels(&self) -> Vec<FrameLabel> {
        self.frames().map(|f| f.label(&self.root)).collect()
    }

    /// Depth of a frame given only its label: `root/label.file`, size checked.
    pub fn load_depth(&self, label: &FrameLabel) -> Result<DepthImage> {
        crate::load_label_depth(&self.root, label)
    }

    pub fn load(&self, frame: &IctFrame) -> Result<IctSample> {
        Ok(IctSample {
            label: frame.label(&self.root),
            depth: frame.load_depth()?,
        })
    }

    /// Load frames; with `skip_corrupt`, undecodable frames are left out and returned.
    pub fn load_all<'a>(
        &self,
        frames: impl IntoIterator<Item = &'a IctFrame>,
        skip_corrupt: bool,
    ) -> Result<(Vec<IctSample>, Vec<Skipped>)> {
        crate::load_each(frames, skip_corrupt, |f| self.load(f))
    }

    /// What was found, for the user: per sequence the PNG naming, format and counts.
    pub fn report(&self) -> String {
        let mut s = format!("ICT-3DHP at {}:\n", self.root.display());
        for q in &self.sequences {
            let id = q.id.map_or("-".to_string(), |n| format!("{n:02}"));
            let naming: Vec<String> = q.naming.iter().map(|(p, n)| format!("{p} x{n}")).collect();
            let fmt = q.first_png.as_ref().map_or("unreadable".to_string(), |f| {
                format!("{}x{} {} {}-bit", f.width, f.height, f.color, f.bits)
            });
            let range = q
                .first_depth_range
                .map_or("no non-zero depth".to_string(), |(a, b)| {
                    format!("non-zero values {a}..{b} (read as mm)")
                });
            s += &format!(
                "  {id}: {} frames ({} PNGs, {} ground-truth records); names {}; first PNG {fmt}, {range}\n",
                q.frames.len(),
                q.png_count,
                q.record_count,
                naming.join(", ")
            );
        }
        for n in &self.notes {
            s += &format!("  note: {n}\n");
        }
        if !self.skipped.is_empty() {
            s += &format!("  skipped {} sequences:\n", self.skipped.len());
            for k in &self.skipped {
                s += &format!("    {}\n", k.reason);
            }
        }
        s
    }
}

fn open_sequence(
    id: Option<u32>,
    dir: &Path,
    opts: &IctOptions,
    notes: &mut Vec<String>,
) -> Result<IctSequence> {
    let depth_dir = dir.join(DEPTH_DIR);
    if !depth_dir.is_dir() {
        return Err(Error::Layout {
            path: depth_dir,
            reason: "missing: each ICT-3DHP sequence has a depthAligned/ folder of depth PNGs"
                .into(),
        });
    }
    let csv = dir.join(POLHEMUS_FILE);
    let records = read_polhemus(&csv)?;
    let mut pngs: Vec<(u64, String, PathBuf)> = Vec::new();
    let mut naming: BTreeMap<String, usize> = BTreeMap::new();
    for (name, path, is_dir) in crate::list_dir(&depth_dir)? {
        if is_dir || !name.to_ascii_lowercase().ends_with(".png") {
            continue;
        }
        let Some(n) = depth_frame_number(&name) else {
            notes.push(format!(
                "{}: no frame number in the name, ignored",
                path.display()
            ));
            continue;
        };
        *naming.entry(naming_pattern(&name)).or_default() += 1;
        pngs.push((n, name, path));
    }
    pngs.sort();
    if let Some(w) = pngs.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(Error::Layout {
            path: depth_dir,
            reason: format!(
                "{} and {} have the same frame number {}",
                w[0].1, w[1].1, w[0].0
            ),
        });
    }
    if pngs.is_empty() {
        return Err(Error::Layout {
            path: depth_dir,
            reason: "no depth PNGs (names containing a frame number, ending .png)".into(),
        });
    }
    if pngs.len() != records.len() {
        let msg = format!(
            "{} depth PNGs in {} but {} records in {}",
            pngs.len(),
            depth_dir.display(),
            records.len(),
            csv.display()
        );
        if !opts.allow_count_mismatch {
            return Err(Error::Layout {
                path: dir.into(),
                reason: format!("{msg}: cannot pair frames with ground truth"),
            });
        }
        notes.push(format!(
            "{msg}: paired the first {}",
            pngs.len().min(records.len())
        ));
    }
    let first_bytes = std::fs::read(&pngs[0].2).ok();
    let first_png = first_bytes
        .as_ref()
        .and_then(|b| png_info(b, &pngs[0].2).ok().map(|(_, f)| f));
    let first_depth_range = first_bytes
        .as_ref()
        .and_then(|b| decode_depth_png(b, &pngs[0].2).ok())
        .and_then(|(img, _)| {
            let nz = img.data.iter().copied().filter(|&d| d > 0);
            Some((nz.clone().min()?, nz.max()?))
        });
    let png_count = pngs.len();
    let frames = pngs
        .into_iter()
        .zip(records.iter())
        .enumerate()
        .map(|(index, ((number, _, png_path), record))| IctFrame {
            sequence: id,
            index,
            number,
            png_path,
            record: *record,
            pose: record.pose(),
            intrinsics: opts.intrinsics,
        })
        .collect();
    Ok(IctSequence {
        id,
        dir: dir.into(),
        frames,
        png_count,
        record_count: records.len(),
        naming,
        first_png,
        first_depth_range,
    })
}

/// Rotations relative to the first one, `R0^T Rt`, as the ICT-3DHP authors' evaluation does.
pub fn relative_to_first(rotations: &[DMat3]) -> Vec<DMat3> {
    let Some(r0) = rotations.first() else {
        return Vec::new();
    };
    let r0t = r0.transpose();
    rotations.iter().map(|r| r0t * *r).collect()
}

/// [`relative_to_first`] as reported angles ([`Convention::REPORTED`]).
pub fn relative_euler(rotations: &[DMat3]) -> Vec<EulerDeg> {
    relative_to_first(rotations)
        .iter()
        .map(|r| Convention::REPORTED.from_matrix(r))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("polhemusNorm.csv")
    }

    #[test]
    fn polhemus_parses_and_round_trips() {
        let text = "10.5,-3,800,0.1,-0.2,0.05\n\n 1, 2, 3, 0, 0, 0 \n";
        let r = parse_polhemus(text, p()).unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].t, DVec3::new(10.5, -3.0, 800.0));
        assert_eq!(r[0].r_rad, DVec3::new(0.1, -0.2, 0.05));
        assert_eq!(parse_polhemus(&write_polhemus(&r), p()).unwrap(), r);
        // Header allowed, then strict.
        assert_eq!(
            parse_polhemus("tx,ty,tz,rx,ry,rz\n1,2,3,4,5,6\n", p())
                .unwrap()
                .len(),
            1
        );
        let e = parse_polhemus("1,2,3,4,5,6\n1,2,3,4,5\n", p()).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        assert!(parse_polhemus("1,2,3,4,5,6\ntx,ty,tz,rx,ry,rz\n", p()).is_err());
        assert!(parse_polhemus("1,2,3,4,5,nan\n", p()).is_err());
        assert!(parse_polhemus("inf,inf,inf,inf,inf,inf\n", p()).is_err());
        assert!(parse_polhemus("1,,2,3,4,5,6\n", p()).is_err());
        assert_eq!(
            parse_polhemus("1,2,3,4,5,6,\n1 2 3 4 5 6\n", p())
                .unwrap()
                .len(),
            2
        );
    }

    #[test]
    fn polhemus_rotation_is_rx_ry_rz() {
        let r = PolhemusRecord {
            t: DVec3::ZERO,
            r_rad: DVec3::new(0.3, -0.2, 0.1),
        };
        let want = DMat3::from_rotation_x(0.3)
            * DMat3::from_rotation_y(-0.2)
            * DMat3::from_rotation_z(0.1);
        assert!(
            (r.rotation() - want)
                .to_cols_array()
                .iter()
                .all(|v| v.abs() < 1e-12)
        );
        let back = PolhemusRecord::from_pose(&r.pose());
        assert!((back.r_rad - r.r_rad).length() < 1e-12);
    }

    #[test]
    fn frame_numbers_anywhere_in_the_name() {
        assert_eq!(depth_frame_number("depth00012.png"), Some(12));
        assert_eq!(depth_frame_number("frame_12_depth.PNG"), Some(12));
        assert_eq!(depth_frame_number("12.png"), Some(12));
        assert_eq!(depth_frame_number("depth.png"), None);
        assert_eq!(depth_frame_number("depth1.jpg"), None);
        assert_eq!(naming_pattern("depth00012.png"), "depth#####.png");
    }

    #[test]
    fn relative_rotations_start_at_identity() {
        let rs = [
            Convention::PROJECT.to_matrix(EulerDeg::new(10.0, 20.0, 5.0)),
            Convention::PROJECT.to_matrix(EulerDeg::new(12.0, 25.0, 5.0)),
        ];
        let rel = relative_to_first(&rs);
        assert!(headpose_core::pose::geodesic_deg(&rel[0], &DMat3::IDENTITY) < 1e-9);
        let g = headpose_core::pose::geodesic_deg(&rs[0], &rs[1]);
        assert!((headpose_core::pose::geodesic_deg(&DMat3::IDENTITY, &rel[1]) - g).abs() < 1e-9);
        assert_eq!(relative_euler(&[]).len(), 0);
    }
}
