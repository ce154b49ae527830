//! The crop cache on disk: one file per folder and selection, keyed by a hash of its labels and
//! the preprocessing, so that a second run over the same frames skips decoding and cropping.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use anyhow::Result;
use headpose_core::FrameLabel;

use super::{FrameMeta, WIDE_PIXELS};
use crate::preprocess::{CropGeometry, R_MM, WIDE_SIZE};

/// Bump when the cache layout or the preprocessing changes.
pub(super) const CACHE_VERSION: u32 = 2;

pub(super) const CACHE_MAGIC: &[u8; 8] = b"HPCROP02";

/// FNV-1a, 64 bits: a hash that stays the same across Rust versions (cache keys on disk).
pub(super) fn fnv1a(h: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x100000001b3);
    }
}

pub(super) fn cache_key(
    labels: &[FrameLabel],
    geometry: CropGeometry,
    roll_deg: f64,
) -> Result<u64> {
    let mut h = 0xcbf29ce484222325u64;
    fnv1a(&mut h, &CACHE_VERSION.to_le_bytes());
    fnv1a(&mut h, serde_json::to_string(&geometry)?.as_bytes());
    // Unrolled crops keep the keys of the caches written before rolls existed.
    if roll_deg != 0.0 {
        fnv1a(&mut h, b"roll");
        fnv1a(&mut h, &roll_deg.to_le_bytes());
    }
    fnv1a(&mut h, &(WIDE_SIZE as u32).to_le_bytes());
    fnv1a(&mut h, &R_MM.to_le_bytes());
    for l in labels {
        fnv1a(&mut h, serde_json::to_string(l)?.as_bytes());
    }
    Ok(h)
}

/// `Ok(None)` when there is no cache file or it is not ours / truncated (it is then rebuilt).
pub(super) type CacheContents = (Vec<FrameMeta>, Vec<u16>);

pub(super) fn write_cache(path: &Path, meta: &[FrameMeta], wide: &[u16]) -> Result<()> {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p)?;
    }
    let tmp = path.with_extension("tmp");
    {
        let mut w = BufWriter::new(std::fs::File::create(&tmp)?);
        w.write_all(CACHE_MAGIC)?;
        w.write_all(&(meta.len() as u64).to_le_bytes())?;
        w.write_all(&(WIDE_SIZE as u32).to_le_bytes())?;
        for m in meta {
            w.write_all(&m.id.to_le_bytes())?;
            w.write_all(&m.identity.to_le_bytes())?;
            for a in m.angles {
                w.write_all(&a.to_le_bytes())?;
            }
            w.write_all(&m.center_offset_mm.to_le_bytes())?;
            for r in m.ray {
                w.write_all(&r.to_le_bytes())?;
            }
        }
        let mut bytes = Vec::with_capacity(wide.len() * 2);
        for v in wide {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&bytes)?;
        w.flush()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

pub(super) fn read_cache(path: &Path) -> Result<Option<CacheContents>> {
    let Ok(f) = std::fs::File::open(path) else {
        return Ok(None);
    };
    let mut r = BufReader::new(f);
    let mut all = Vec::new();
    r.read_to_end(&mut all)?;
    if all.len() < 20 || &all[..8] != CACHE_MAGIC {
        return Ok(None);
    }
    let u64_at = |o: usize| u64::from_le_bytes(all[o..o + 8].try_into().unwrap());
    let u32_at = |o: usize| u32::from_le_bytes(all[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(all[o..o + 4].try_into().unwrap());
    let n = u64_at(8) as usize;
    if u32_at(16) as usize != WIDE_SIZE {
        return Ok(None);
    }
    let rec = 8 + 4 + 12 + 4 + 8;
    let need = 20 + n * rec + n * WIDE_PIXELS * 2;
    if all.len() != need {
        return Ok(None);
    }
    let mut meta = Vec::with_capacity(n);
    for i in 0..n {
        let o = 20 + i * rec;
        meta.push(FrameMeta {
            dataset: 0,
            id: u64_at(o),
            identity: u32_at(o + 8),
            angles: [f32_at(o + 12), f32_at(o + 16), f32_at(o + 20)],
            center_offset_mm: f32_at(o + 24),
            ray: [f32_at(o + 28), f32_at(o + 32)],
        });
    }
    let wide = all[20 + n * rec..]
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    Ok(Some((meta, wide)))
}
