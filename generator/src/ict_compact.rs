//! The compact ICT FaceKit model: an [`IctModel`] in one small binary file, so real faces need
//! no OBJ folder (`meshes/ict-facekit-compact.bin`, embedded in the binary as `--meshes default`).
//!
//! The file keeps exactly what [`IctModel::load`] keeps of an ICT FaceKit folder: the rendered
//! topology and materials, the neutral's positions (head frame, mm, as f32, bit for bit), the
//! identity offsets (dense) and the expression offsets (sparse, the same vertex sets), quantised
//! to `i16` steps of `step_mm` (0.01 mm unless a shape's range needs a coarser step), the
//! original vertex numbers, the narrow-face alignment set, the eyeball vertices and the
//! expression names. Loading it gives the folder's model up to half a step per coordinate.
//!
//! Layout: the 8-byte magic [`MAGIC`], the payload's length (u64 LE) and CRC-32 (u32 LE), then
//! the payload as one zlib stream. The payload (all little-endian) is a header of counts and the
//! step, then the sections in the order [`encode`] writes them. Each quantised shape is stored
//! as three coordinate planes, each plane as differences between consecutive vertices with the
//! low bytes before the high bytes: neighbouring vertices move alike, which deflate packs well.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::ict::{IctModel, SparseDelta};
use crate::mesh::{Material, Mesh};

/// First bytes of a compact model file (format version 1).
pub const MAGIC: &[u8; 8] = b"HPICTC1\n";
/// Quantisation step of the offsets unless told otherwise, mm.
pub const DEFAULT_STEP_MM: f32 = 0.01;
/// Where the committed file lives, relative to the workspace root.
pub const COMMITTED_PATH: &str = "meshes/ict-facekit-compact.bin";
/// The committed compact model (built from `../shared/meshes/ict-facekit` by `gen pack-ict`).
pub static EMBEDDED: &[u8] = include_bytes!("../../meshes/ict-facekit-compact.bin");

/// Largest payload a reader accepts (the 60-identity model needs about 10 MB).
const MAX_PAYLOAD: u64 = 512 << 20;
const HEADER_LEN: usize = MAGIC.len() + 8 + 4;

#[derive(Debug, thiserror::Error)]
pub enum CompactError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}: not a compact ICT FaceKit model (no `HPICTC1` header)")]
    NotCompact(PathBuf),
    #[error("{path}: the compact model is truncated ({what})")]
    Truncated { path: PathBuf, what: String },
    #[error("{path}: the compact model is corrupt ({what})")]
    Corrupt { path: PathBuf, what: String },
    #[error("cannot pack the model: {0}")]
    Unpackable(String),
}

/// Whether the file at `path` starts with [`MAGIC`] (false when unreadable).
pub fn is_compact_file(path: &Path) -> bool {
    let mut head = [0u8; MAGIC.len()];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| &head == MAGIC)
}

/// The model embedded in this binary (`--meshes default`).
pub fn embedded() -> Result<IctModel, CompactError> {
    decode(EMBEDDED, Path::new(COMMITTED_PATH))
}

/// Read a compact model file.
pub fn load(path: &Path) -> Result<IctModel, CompactError> {
    decode(&read(path)?, path)
}

/// The bytes of a compact model file.
pub fn read(path: &Path) -> Result<Vec<u8>, CompactError> {
    std::fs::read(path).map_err(|e| CompactError::Io {
        path: path.into(),
        source: e,
    })
}

/// What `config.json` records of a compact model (`ict-compact-` and its payload's CRC-32 from
/// the header; [`decode`] checks that CRC).
pub fn fingerprint(bytes: &[u8]) -> String {
    let crc = bytes
        .get(16..HEADER_LEN)
        .map_or(0, |b| u32::from_le_bytes(b.try_into().expect("4 bytes")));
    format!("ict-compact-{crc:08x}")
}

/// Write `model` as a compact file (atomically), returning its size in bytes.
pub fn write(model: &IctModel, step_mm: f32, path: &Path) -> Result<u64, CompactError> {
    let bytes = encode(model, step_mm)?;
    headpose_core::files::write_atomic(path, &bytes).map_err(|e| CompactError::Io {
        path: path.into(),
        source: e,
    })?;
    Ok(bytes.len() as u64)
}

/// The compact bytes of `model`, offsets quantised to `step_mm` (coarser for a shape whose
/// largest offset would not fit an `i16`).
pub fn encode(model: &IctModel, step_mm: f32) -> Result<Vec<u8>, CompactError> {
    if !(step_mm.is_finite() && step_mm > 0.0) {
        return Err(CompactError::Unpackable(format!(
            "step {step_mm} mm: expected a positive number"
        )));
    }
    let m = &model.neutral;
    let n = m.positions.len();
    if model.source_index.len() != n || model.identities.iter().any(|d| d.len() != n) {
        return Err(CompactError::Unpackable(
            "identity offsets or source indices do not match the neutral's vertices".into(),
        ));
    }
    let mut p = Vec::new();
    for c in [
        n,
        m.triangles.len(),
        model.identities.len(),
        model.expressions.len(),
        model.rigid.len(),
        model.eyes.len(),
    ] {
        put_u32(&mut p, c as u32);
    }
    p.extend_from_slice(&step_mm.to_le_bytes());
    for axis in 0..3 {
        for v in &m.positions {
            p.extend_from_slice(&v[axis].to_le_bytes());
        }
    }
    put_u32s(&mut p, &model.source_index);
    for t in &m.triangles {
        put_u32s(&mut p, t);
    }
    p.extend(m.materials.iter().map(|&mat| mat as u8));
    put_u32s(&mut p, &model.rigid);
    put_u32s(&mut p, &model.eyes);
    for d in &model.identities {
        put_shape(&mut p, d, step_mm);
    }
    for (name, d) in &model.expressions {
        let name_len = u16::try_from(name.len())
            .map_err(|_| CompactError::Unpackable(format!("expression name {name:?}")))?;
        p.extend_from_slice(&name_len.to_le_bytes());
        p.extend_from_slice(name.as_bytes());
        put_u32(&mut p, d.index.len() as u32);
        let mut prev = 0u32;
        for &i in &d.index {
            put_u32(&mut p, i.wrapping_sub(prev));
            prev = i;
        }
        put_shape(&mut p, &d.offset, step_mm);
    }
    let mut crc = flate2::Crc::new();
    crc.update(&p);
    let mut out = Vec::with_capacity(p.len() / 2);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(p.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc.sum().to_le_bytes());
    let mut z = flate2::write::ZlibEncoder::new(out, flate2::Compression::best());
    z.write_all(&p)
        .map_err(|e| CompactError::Unpackable(e.to_string()))?;
    z.finish()
        .map_err(|e| CompactError::Unpackable(e.to_string()))
}

/// Parse compact bytes (`path` names them in errors and becomes the model's `root`).
pub fn decode(bytes: &[u8], path: &Path) -> Result<IctModel, CompactError> {
    let truncated = |what: &str| CompactError::Truncated {
        path: path.into(),
        what: what.into(),
    };
    let corrupt = |what: String| CompactError::Corrupt {
        path: path.into(),
        what,
    };
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(if bytes.len() < MAGIC.len() && MAGIC.starts_with(bytes) {
            truncated("no complete header")
        } else {
            CompactError::NotCompact(path.into())
        });
    }
    if bytes.len() < HEADER_LEN {
        return Err(truncated("no complete header"));
    }
    let len = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
    let want_crc = u32::from_le_bytes(bytes[16..20].try_into().expect("4 bytes"));
    if len > MAX_PAYLOAD {
        return Err(corrupt(format!("a payload of {len} bytes is announced")));
    }
    let stream = &bytes[HEADER_LEN..];
    let mut payload = Vec::with_capacity(len as usize);
    let mut z = flate2::read::ZlibDecoder::new(stream).take(len + 1);
    match z.read_to_end(&mut payload) {
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            return Err(truncated("the compressed stream ends early"));
        }
        Err(e) => return Err(corrupt(format!("compressed stream: {e}"))),
    }
    let used = z.into_inner().total_in();
    if (payload.len() as u64) < len {
        return Err(truncated(&format!(
            "{} of {len} payload bytes",
            payload.len()
        )));
    }
    if payload.len() as u64 > len {
        return Err(corrupt(format!(
            "more than the {len} payload bytes announced"
        )));
    }
    let mut crc = flate2::Crc::new();
    crc.update(&payload);
    if crc.sum() != want_crc {
        return Err(corrupt("checksum mismatch".into()));
    }
    // The zlib stream ends with the payload's Adler-32, and the file with the stream.
    if used != stream.len() as u64 || stream[stream.len() - 4..] != adler32(&payload) {
        return Err(corrupt("the compressed stream's end is damaged".into()));
    }
    parse(&payload, path).map_err(corrupt)
}

/// The payload's sections; any inconsistency is an error message (the CRC passed, so these
/// are files written wrongly, not damaged in transit).
fn parse(p: &[u8], path: &Path) -> Result<IctModel, String> {
    let mut r = Reader { p, at: 0 };
    let mut counts = [0usize; 6];
    for c in &mut counts {
        *c = r.u32("counts")? as usize;
    }
    let [n, tris, n_id, n_ex, n_rigid, n_eyes] = counts;
    let nominal = r.f32("step")?;
    if n == 0 || tris == 0 || n_id == 0 || n_rigid < 3 {
        return Err(format!(
            "{n} vertices, {tris} triangles, {n_id} identities, {n_rigid} alignment vertices"
        ));
    }
    if !(nominal.is_finite() && nominal > 0.0) {
        return Err(format!("step {nominal} mm"));
    }
    // Every count is checked against the bytes left before anything that large is allocated.
    r.need(n * 12, "neutral positions")?;
    let mut planes = [Vec::new(), Vec::new(), Vec::new()];
    for plane in &mut planes {
        *plane = (0..n).map(|_| r.f32("neutral")).collect::<Result<_, _>>()?;
    }
    let positions: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(planes[0][i], planes[1][i], planes[2][i]))
        .collect();
    if let Some(p) = positions.iter().find(|p| !p.is_finite()) {
        return Err(format!("neutral vertex {p} is not finite"));
    }
    let source_index = r.u32s(n, "source indices")?;
    let flat = r.u32s(tris * 3, "triangles")?;
    let in_range = |v: &[u32], what: &str| match v.iter().find(|&&i| i as usize >= n) {
        Some(i) => Err(format!("{what}: vertex {i} of {n}")),
        None => Ok(()),
    };
    in_range(&flat, "triangles")?;
    let triangles: Vec<[u32; 3]> = flat.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    let materials = r
        .bytes(tris, "materials")?
        .iter()
        .map(|&b| material(b).ok_or_else(|| format!("material code {b}")))
        .collect::<Result<_, _>>()?;
    let rigid = r.u32s(n_rigid, "alignment vertices")?;
    in_range(&rigid, "alignment vertices")?;
    let eyes = r.u32s(n_eyes, "eyeball vertices")?;
    in_range(&eyes, "eyeball vertices")?;
    r.need(n_id * (4 + n * 6), "identities")?;
    let identities = (0..n_id)
        .map(|_| r.shape(n, "identity"))
        .collect::<Result<_, _>>()?;
    let mut expressions = Vec::with_capacity(n_ex.min(r.left()));
    for _ in 0..n_ex {
        let len = u16::from_le_bytes(r.take(2, "expression name")?.try_into().expect("2")) as usize;
        let name = std::str::from_utf8(r.bytes(len, "expression name")?)
            .map_err(|_| "an expression name is not UTF-8".to_string())?
            .to_string();
        let count = r.u32(&name)? as usize;
        let mut index = r.u32s(count, &name)?;
        let mut prev = 0u32;
        for (k, i) in index.iter_mut().enumerate() {
            let next = prev.wrapping_add(*i);
            if (k > 0 && next <= prev) || next as usize >= n {
                return Err(format!("{name}: vertex indices not increasing within {n}"));
            }
            (*i, prev) = (next, next);
        }
        let offset = r.shape(count, &name)?;
        expressions.push((name, SparseDelta { index, offset }));
    }
    if r.left() > 0 {
        return Err(format!("{} bytes after the last expression", r.left()));
    }
    let neutral = Mesh {
        positions,
        triangles,
        materials,
    };
    neutral.validate(path).map_err(|e| e.to_string())?;
    Ok(IctModel {
        root: path.into(),
        neutral,
        identities,
        expressions,
        source_index,
        rigid,
        eyes,
    })
}

/// Adler-32 (RFC 1950), big-endian as zlib writes it.
fn adler32(data: &[u8]) -> [u8; 4] {
    let (mut a, mut b) = (1u32, 0u32);
    for chunk in data.chunks(5552) {
        for &x in chunk {
            a += x as u32;
            b += a;
        }
        (a, b) = (a % 65521, b % 65521);
    }
    ((b << 16) | a).to_be_bytes()
}

fn material(code: u8) -> Option<Material> {
    [
        Material::Skin,
        Material::Eye,
        Material::Hair,
        Material::Glasses,
        Material::Cloth,
        Material::Other,
    ]
    .into_iter()
    .find(|&m| m as u8 == code)
}

fn put_u32(p: &mut Vec<u8>, v: u32) {
    p.extend_from_slice(&v.to_le_bytes());
}

fn put_u32s(p: &mut Vec<u8>, v: &[u32]) {
    v.iter().for_each(|&x| put_u32(p, x));
}

/// One quantised shape: its step (f32), then per axis the wrapping differences of the `i16`
/// steps between consecutive vertices, low bytes then high bytes.
fn put_shape(p: &mut Vec<u8>, d: &[Vec3], nominal: f32) {
    let largest = d.iter().fold(0f32, |a, v| a.max(v.abs().max_element()));
    let step = nominal.max(largest / 32000.0);
    p.extend_from_slice(&step.to_le_bytes());
    for axis in 0..3 {
        let mut prev = 0i16;
        let diffs: Vec<u16> = d
            .iter()
            .map(|v| {
                let q = (v[axis] / step).round() as i16;
                let diff = q.wrapping_sub(prev) as u16;
                prev = q;
                diff
            })
            .collect();
        p.extend(diffs.iter().map(|&x| x as u8));
        p.extend(diffs.iter().map(|&x| (x >> 8) as u8));
    }
}

struct Reader<'a> {
    p: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn left(&self) -> usize {
        self.p.len() - self.at
    }

    fn need(&self, bytes: usize, what: &str) -> Result<(), String> {
        if bytes > self.left() {
            Err(format!(
                "{what}: {bytes} bytes needed, {} left",
                self.left()
            ))
        } else {
            Ok(())
        }
    }

    fn take(&mut self, bytes: usize, what: &str) -> Result<&'a [u8], String> {
        self.need(bytes, what)?;
        let s = &self.p[self.at..self.at + bytes];
        self.at += bytes;
        Ok(s)
    }

    fn bytes(&mut self, count: usize, what: &str) -> Result<&'a [u8], String> {
        self.take(count, what)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, what)?.try_into().expect("4"),
        ))
    }

    fn f32(&mut self, what: &str) -> Result<f32, String> {
        Ok(f32::from_bits(self.u32(what)?))
    }

    fn u32s(&mut self, count: usize, what: &str) -> Result<Vec<u32>, String> {
        let s = self.take(count.checked_mul(4).ok_or(what)?, what)?;
        Ok(s.chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().expect("4")))
            .collect())
    }

    /// A shape written by [`put_shape`] of `count` vertices.
    fn shape(&mut self, count: usize, what: &str) -> Result<Vec<Vec3>, String> {
        self.need(count.checked_mul(6).ok_or(what)?.saturating_add(4), what)?;
        let step = self.f32(what)?;
        if !(step.is_finite() && step > 0.0) {
            return Err(format!("{what}: step {step} mm"));
        }
        let mut out = vec![Vec3::ZERO; count];
        for axis in 0..3 {
            let lo = self.take(count, what)?;
            let hi = self.take(count, what)?;
            let mut q = 0i16;
            for (k, o) in out.iter_mut().enumerate() {
                q = q.wrapping_add(u16::from_le_bytes([lo[k], hi[k]]) as i16);
                o[axis] = q as f32 * step;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny model: a tetrahedron, two identities, one expression moving two vertices.
    fn tiny() -> IctModel {
        let positions = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(0.0, 10.0, 0.0),
            Vec3::new(0.0, 0.0, 10.0),
        ];
        IctModel {
            root: "tiny".into(),
            neutral: Mesh {
                positions,
                triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
                materials: vec![
                    Material::Skin,
                    Material::Skin,
                    Material::Skin,
                    Material::Eye,
                ],
            },
            identities: vec![
                vec![Vec3::new(0.123, -4.5, 7.0); 4],
                vec![
                    Vec3::new(-300.0, 0.004, 2.5),
                    Vec3::ZERO,
                    Vec3::ONE,
                    Vec3::NEG_ONE,
                ],
            ],
            expressions: vec![(
                "jawOpen".into(),
                SparseDelta {
                    index: vec![1, 3],
                    offset: vec![Vec3::new(0.0, 12.345, -0.5), Vec3::new(1.0, 2.0, 3.0)],
                },
            )],
            source_index: vec![5, 6, 9, 100],
            rigid: vec![0, 1, 2],
            eyes: vec![1, 2, 3],
        }
    }

    #[test]
    fn a_model_survives_the_round_trip_within_half_a_step() {
        let m = tiny();
        let bytes = encode(&m, DEFAULT_STEP_MM).unwrap();
        let back = decode(&bytes, Path::new("t.bin")).unwrap();
        assert_eq!(back.neutral.positions, m.neutral.positions);
        assert_eq!(back.neutral.triangles, m.neutral.triangles);
        assert_eq!(back.neutral.materials, m.neutral.materials);
        assert_eq!(
            (&back.source_index, &back.rigid, &back.eyes),
            (&m.source_index, &m.rigid, &m.eyes)
        );
        let err = |a: &[Vec3], b: &[Vec3]| {
            assert_eq!(a.len(), b.len());
            a.iter()
                .zip(b)
                .fold(0f32, |e, (x, y)| e.max((*x - *y).abs().max_element()))
        };
        assert!(err(&back.identities[0], &m.identities[0]) <= 0.005 + 1e-6);
        // The 300 mm offset needs a coarser step: 300 / 32000 mm.
        assert!(err(&back.identities[1], &m.identities[1]) <= 0.5 * 300.0 / 32000.0 + 1e-5);
        let (name, d) = &back.expressions[0];
        assert_eq!(name, "jawOpen");
        assert_eq!(d.index, m.expressions[0].1.index);
        assert!(err(&d.offset, &m.expressions[0].1.offset) <= 0.005 + 1e-6);
        // And the bytes are a pure function of the model.
        assert_eq!(encode(&m, DEFAULT_STEP_MM).unwrap(), bytes);
    }

    #[test]
    fn every_truncation_and_damage_is_a_typed_error() {
        let bytes = encode(&tiny(), DEFAULT_STEP_MM).unwrap();
        let path = Path::new("t.bin");
        for cut in 0..bytes.len() {
            match decode(&bytes[..cut], path) {
                Err(CompactError::Truncated { .. }) | Err(CompactError::Corrupt { .. }) => {}
                other => panic!("cut at {cut}: {other:?}"),
            }
        }
        // Damage is an error, or it hit bits that carry nothing (the padding after the last
        // deflate block) and the model is the same.
        let mut harmless = 0;
        for at in 0..bytes.len() {
            let mut bad = bytes.clone();
            bad[at] ^= 0x5A;
            if let Ok(m) = decode(&bad, path) {
                let same = encode(&m, DEFAULT_STEP_MM).unwrap() == bytes;
                assert!(same, "damage at byte {at} gave another model");
                harmless += 1;
            }
        }
        assert!(harmless <= 1, "{harmless} damaged bytes passed");
        let e = decode(b"v 1 2 3\n", path).unwrap_err();
        assert!(matches!(e, CompactError::NotCompact(_)), "{e}");
        let e = decode(&bytes[..30], path).unwrap_err().to_string();
        assert!(e.contains("t.bin") && e.contains("truncated"), "{e}");
    }

    #[test]
    fn the_embedded_model_is_the_ict_facekit() {
        let m = embedded().unwrap();
        assert_eq!(m.neutral.positions.len(), m.source_index.len());
        assert!(m.identities.len() >= 60, "{}", m.identities.len());
        assert_eq!(m.expressions.len(), 57);
        assert!(m.expressions.iter().any(|(n, _)| n == "jawOpen"));
        assert!(m.neutral.materials.contains(&Material::Eye));
        assert!(m.kept_vertex(4857).is_some(), "the nose tip");
    }
}
