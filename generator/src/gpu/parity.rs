//! How closely two renders of one scene agree: the wgpu renderer against the CPU rasteriser.

use super::GpuError;
use crate::raster::{NO_TRIANGLE, RenderTarget};

/// Agreement of two renders (`a` the reference, the CPU rasteriser) of the same scene.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Parity {
    /// Pixels covered in both.
    pub both: usize,
    /// Pixels covered in exactly one.
    pub silhouette_diff: usize,
    /// Of those, the ones on the reference's silhouette edge (a 4-neighbour differs in coverage).
    pub silhouette_diff_edge: usize,
    /// Pixels covered in both whose visible triangle differs.
    pub triangle_diff: usize,
    /// Absolute depth difference (mm) over the pixels covered in both: mean, 99th percentile
    /// and maximum.
    pub mean_mm: f64,
    pub p99_mm: f64,
    pub max_mm: f64,
}

impl Parity {
    /// Silhouette differences away from the reference's edges (must be none).
    pub fn silhouette_diff_interior(&self) -> usize {
        self.silhouette_diff - self.silhouette_diff_edge
    }
}

/// Compare `b` with the reference `a` (same size).
pub fn compare(a: &RenderTarget, b: &RenderTarget) -> Result<Parity, GpuError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(GpuError::SizeMismatch {
            target: format!("{}x{}", b.width, b.height),
            camera: format!("{}x{}", a.width, a.height),
        });
    }
    let (w, h) = (a.width as usize, a.height as usize);
    let covered = |t: &RenderTarget, x: usize, y: usize| t.tri[y * w + x] != NO_TRIANGLE;
    let mut p = Parity::default();
    let mut diffs = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            match (covered(a, x, y), covered(b, x, y)) {
                (true, true) => {
                    p.both += 1;
                    p.triangle_diff += (a.tri[i] != b.tri[i]) as usize;
                    diffs.push((a.depth_at(i) as f64 - b.depth_at(i) as f64).abs());
                }
                (false, false) => {}
                (ca, _) => {
                    p.silhouette_diff += 1;
                    let edge = [(-1, 0), (1, 0), (0, -1), (0, 1)].iter().any(|&(dx, dy)| {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        nx >= 0
                            && ny >= 0
                            && (nx as usize) < w
                            && (ny as usize) < h
                            && covered(a, nx as usize, ny as usize) != ca
                    });
                    p.silhouette_diff_edge += edge as usize;
                }
            }
        }
    }
    if !diffs.is_empty() {
        diffs.sort_by(f64::total_cmp);
        p.mean_mm = diffs.iter().sum::<f64>() / diffs.len() as f64;
        p.p99_mm = diffs[((diffs.len() - 1) as f64 * 0.99).round() as usize];
        p.max_mm = diffs[diffs.len() - 1];
    }
    Ok(p)
}

impl std::fmt::Display for Parity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} px in both: |dz| mean {:.4} mm, p99 {:.4} mm, max {:.2} mm, other triangle at {} px; \
             silhouettes differ at {} px ({} on the edge)",
            self.both,
            self.mean_mm,
            self.p99_mm,
            self.max_mm,
            self.triangle_diff,
            self.silhouette_diff,
            self.silhouette_diff_edge
        )
    }
}
