//! Hair volumes over the head mesh's scalp: a shell grown out along the scalp's normals in one of
//! a few styles, plus a sheet down the back (long hair) or a bun at the crown.

use glam::{Mat3, Vec3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::primitives::ellipsoid;
use super::{SceneMesh, SceneParams, range_f32, smoothstep};
use crate::mesh::Material;

/// Hair style weights (relative; all zero means no hair).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HairStyles {
    pub none: f32,
    pub short: f32,
    pub volume: f32,
    pub long: f32,
    pub bun: f32,
}

impl Default for HairStyles {
    fn default() -> Self {
        HairStyles {
            none: 0.15,
            short: 0.45,
            volume: 0.08,
            long: 0.20,
            bun: 0.12,
        }
    }
}

/// Hair styles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HairStyle {
    None,
    /// A thin shell over the scalp, down to the nape.
    Short,
    /// A thick shell (curly or voluminous hair).
    Volume,
    /// A shell down over the tops of the ears plus a sheet hanging down the back of the head.
    Long,
    /// A thin shell plus a bun at the back of the crown.
    Bun,
}

/// The hair as drawn.
#[derive(Debug, Clone, Serialize)]
pub struct HairDrawn {
    pub style: HairStyle,
    pub thickness_mm: f64,
    /// Length of the sheet down the back (long hair), 0 otherwise.
    pub length_mm: f64,
    pub triangles: usize,
}

pub(super) fn pick_style<R: Rng>(w: &HairStyles, rng: &mut R) -> HairStyle {
    let ws = [w.none, w.short, w.volume, w.long, w.bun].map(|x| x.max(0.0));
    let total: f32 = ws.iter().sum();
    if total <= 0.0 {
        return HairStyle::None;
    }
    let mut u = rng.random::<f32>() * total;
    let styles = [
        HairStyle::None,
        HairStyle::Short,
        HairStyle::Volume,
        HairStyle::Long,
        HairStyle::Bun,
    ];
    for (s, w) in styles.iter().zip(ws) {
        if u < w {
            return *s;
        }
        u -= w;
    }
    HairStyle::Short
}

/// Hairline of a style: the largest `y` (lowest point) hair reaches at depth `z`, head frame.
#[derive(Debug, Clone, Copy)]
struct Hairline {
    fore: f32,
    ear: f32,
    back: f32,
}

impl Hairline {
    /// Positive inside the hair region, in mm (distance above the hairline along y).
    fn margin(&self, p: Vec3) -> f32 {
        let y_max = if p.z <= 5.0 {
            self.fore
        } else if p.z <= 55.0 {
            self.fore + (self.ear - self.fore) * smoothstep(5.0, 55.0, p.z)
        } else {
            self.ear + (self.back - self.ear) * smoothstep(55.0, 100.0, p.z)
        };
        y_max - p.y
    }
}

/// Low-frequency variation in about [-1, 1]: a few random plane waves, 60-140 mm long.
struct Waves([(Vec3, f32); 3]);

impl Waves {
    fn new<R: Rng>(rng: &mut R) -> Waves {
        Waves(std::array::from_fn(|_| {
            let d = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize_or(Vec3::X);
            let k = std::f32::consts::TAU / rng.random_range(60.0..140.0);
            (d * k, rng.random_range(0.0..std::f32::consts::TAU))
        }))
    }
    fn at(&self, p: Vec3) -> f32 {
        self.0
            .iter()
            .map(|(k, ph)| (k.dot(p) + ph).sin())
            .sum::<f32>()
            / 2.0
    }
}

/// Hair in the head frame into `out`; returns (thickness, length of the back sheet).
pub(super) fn build_hair<R: Rng>(
    style: HairStyle,
    params: &SceneParams,
    head: &[Vec3],
    tris: &[[u32; 3]],
    axis: Vec3,
    rng: &mut R,
    out: &mut SceneMesh,
) -> (f32, f32) {
    let recede = rng.random_range(-8.0f32..6.0);
    let (thick, line) = match style {
        HairStyle::None => return (0.0, 0.0),
        HairStyle::Short => (
            rng.random_range(3.0..8.0),
            Hairline {
                fore: -64.0 + recede,
                ear: -22.0,
                back: 72.0,
            },
        ),
        HairStyle::Volume => (
            rng.random_range(12.0..22.0),
            Hairline {
                fore: -62.0 + recede,
                ear: -14.0,
                back: 80.0,
            },
        ),
        HairStyle::Long => (
            rng.random_range(4.0..10.0),
            Hairline {
                fore: -60.0 + recede,
                ear: 4.0,
                back: 95.0,
            },
        ),
        HairStyle::Bun => (
            rng.random_range(3.0..7.0),
            Hairline {
                fore: -62.0 + recede,
                ear: -22.0,
                back: 72.0,
            },
        ),
    };
    let ragged = range_f32(&params.hair_ragged, rng).max(0.0);
    let waves = Waves::new(rng);

    // Shell: head triangles above the hairline, clustered per HAIR_CELL cell of the scalp, each
    // cluster offset along its mean (area-weighted) normal.
    let margin: Vec<f32> = head.iter().map(|&p| line.margin(p)).collect();
    let chosen: Vec<[u32; 3]> = tris
        .iter()
        .filter(|t| t.iter().all(|&i| margin[i as usize] > 0.0))
        .copied()
        .collect();
    let mut normals = vec![Vec3::ZERO; head.len()];
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for t in &chosen {
        let [a, b, c] = t.map(|i| head[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += n;
        }
        lo = lo.min(a.min(b).min(c));
        hi = hi.max(a.max(b).max(c));
    }
    if !chosen.is_empty() {
        cluster_shell(
            head,
            &chosen,
            &normals,
            &margin,
            (lo, hi),
            thick,
            ragged,
            &waves,
            rng,
            out,
        );
    }
    let mut length = 0.0;
    match style {
        HairStyle::Long => {
            length = rng.random_range(110.0..220.0);
            hair_sheet(head, axis, thick, length, ragged, rng, out);
        }
        HairStyle::Bun => {
            let r = rng.random_range(28.0f32..40.0);
            let centre = Vec3::new(0.0, -20.0, 60.0);
            let d = Vec3::new(rng.random_range(-0.1..0.1), -0.55, 0.83).normalize();
            let top = head
                .iter()
                .max_by(|a, b| (**a - centre).dot(d).total_cmp(&(**b - centre).dot(d)))
                .copied()
                .unwrap_or(centre + d * 100.0);
            let c = top + d * (thick + 0.55 * r);
            let axes = Mat3::from_cols(Vec3::X * r, Vec3::Y * (0.85 * r), Vec3::Z * r);
            ellipsoid(out, c, axes, 10, 16, Material::Hair, ragged, rng);
        }
        _ => {}
    }
    (thick, length)
}

/// Cell size of the hair shell's vertex clustering, mm: the shell keeps one vertex per cell, so
/// dense scalps (30k-triangle heads) give a few thousand hair triangles.
const HAIR_CELL: f32 = 6.0;

/// Merge the scalp vertices of `tris` per [`HAIR_CELL`] cell, move each cluster out along its
/// mean normal by the hair thickness (tapered at the hairline, varied at low frequency, plus a
/// ragged random offset), and keep the triangles that still span three cells.
#[allow(clippy::too_many_arguments)]
fn cluster_shell<R: Rng>(
    head: &[Vec3],
    tris: &[[u32; 3]],
    normals: &[Vec3],
    margin: &[f32],
    (lo, hi): (Vec3, Vec3),
    thick: f32,
    ragged: f32,
    waves: &Waves,
    rng: &mut R,
    out: &mut SceneMesh,
) {
    let dims = ((hi - lo) / HAIR_CELL).floor().as_uvec3() + 1;
    let (nx, ny) = (dims.x as usize, dims.y as usize);
    let mut grid = vec![u32::MAX; nx * ny * dims.z as usize];
    // Per cluster: sum of positions, of normals, of margins, count.
    let mut sums: Vec<(Vec3, Vec3, f32, f32)> = Vec::new();
    let mut cluster = vec![u32::MAX; head.len()];
    let base = out.positions.len() as u32;
    for t in tris {
        let mut ids = [0u32; 3];
        for (k, &i) in t.iter().enumerate() {
            let iu = i as usize;
            if cluster[iu] == u32::MAX {
                let p = head[iu];
                let c = ((p - lo) / HAIR_CELL).floor().as_uvec3().min(dims - 1);
                let key = c.x as usize + nx * (c.y as usize + ny * c.z as usize);
                if grid[key] == u32::MAX {
                    grid[key] = sums.len() as u32;
                    sums.push((Vec3::ZERO, Vec3::ZERO, 0.0, 0.0));
                }
                let s = &mut sums[grid[key] as usize];
                s.0 += p;
                s.1 += normals[iu].normalize_or_zero();
                s.2 += margin[iu];
                s.3 += 1.0;
                cluster[iu] = grid[key];
            }
            ids[k] = cluster[iu];
        }
        if ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2] {
            out.tri(ids.map(|i| base + i), Material::Hair);
        }
    }
    for (p, n, m, k) in &sums {
        let p = *p / *k;
        // Hair grows out of the scalp: the shell meets it at the hairline (taper 0 there, the
        // ragged offset tapered too). A shell edge standing off the scalp left a slit along the
        // hairline that rays grazing the head's outline passed through (the shell is one-sided,
        // its inside culled), so the wall showed through: ~125 px of holes a frame in the clean
        // render.
        let taper = smoothstep(0.0, 25.0, *m / *k);
        let h =
            taper * (thick * (1.0 + 0.3 * waves.at(p)) + ragged * rng.random_range(-1.0f32..1.0));
        out.push(p + n.normalize_or_zero() * h.max(0.8));
    }
}

const SHEET_AROUND: usize = 24;
const SHEET_ROWS: usize = 8;

/// Long hair hanging down the back and sides of the head (behind the ears), two-sided.
fn hair_sheet<R: Rng>(
    head: &[Vec3],
    axis: Vec3,
    thick: f32,
    length: f32,
    ragged: f32,
    rng: &mut R,
    out: &mut SceneMesh,
) {
    let theta_max = 80f32.to_radians();
    let zc = axis.z;
    let y0 = 30.0f32;
    // Head radius about the vertical axis through (0, zc), per angle bin, around y0.
    let mut rad = [0.0f32; SHEET_AROUND];
    for p in head.iter().filter(|p| (p.y - y0).abs() < 15.0) {
        let th = p.x.atan2(p.z - zc);
        if th.abs() > theta_max + 0.2 {
            continue;
        }
        let bin = (((th + theta_max) / (2.0 * theta_max)) * (SHEET_AROUND - 1) as f32).round();
        let bin = (bin.max(0.0) as usize).min(SHEET_AROUND - 1);
        rad[bin] = rad[bin].max(p.x.hypot(p.z - zc));
    }
    let fallback = rad.iter().cloned().fold(0.0, f32::max).max(70.0);
    let smooth: Vec<f32> = (0..SHEET_AROUND)
        .map(|i| {
            let lo = i.saturating_sub(1);
            let hi = (i + 1).min(SHEET_AROUND - 1);
            let m = rad[lo].max(rad[i]).max(rad[hi]);
            if m > 0.0 { m } else { fallback }
        })
        .collect();
    let sheet = 0.6 * thick + 6.0;
    let base = out.positions.len() as u32;
    for pass in 0..2 {
        for r in 0..SHEET_ROWS {
            let t = r as f32 / (SHEET_ROWS - 1) as f32;
            let y = y0 + length * t;
            for (j, &rj) in smooth.iter().enumerate() {
                let th = -theta_max + 2.0 * theta_max * j as f32 / (SHEET_AROUND - 1) as f32;
                let outer = rj + thick * 0.6 + 4.0 * t + ragged * rng.random_range(-1.0f32..1.0);
                let rr = if pass == 0 { outer } else { outer - sheet };
                out.push(Vec3::new(rr * th.sin(), y, zc + rr * th.cos()));
            }
        }
    }
    let n = (SHEET_ROWS * SHEET_AROUND) as u32;
    out.grid(base, SHEET_ROWS, SHEET_AROUND, false, true, Material::Hair);
    out.grid(
        base + n,
        SHEET_ROWS,
        SHEET_AROUND,
        false,
        false,
        Material::Hair,
    );
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{centroid, head, only, pose};
    use super::super::{SceneMesh, SceneParams, build_scene, neck_axis};
    use super::*;
    use crate::raster::triangle_normal;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn hair_styles_stay_above_the_brows_and_face_outwards() {
        let h = head();
        let p = pose(0.0, 0.0, 0.0, 0.0); // camera frame = head frame
        for style in 1..5 {
            let mut params = only(false, true);
            let mut w = [0.0f32; 5];
            w[style] = 1.0;
            params.hair_styles = HairStyles {
                none: w[0],
                short: w[1],
                volume: w[2],
                long: w[3],
                bun: w[4],
            };
            let mut s = SceneMesh::default();
            let d = build_scene(&params, &h.positions, &h.triangles, &p, 11, &mut s);
            let hd = d.hair.as_ref().unwrap();
            assert!(s.materials.iter().all(|m| *m == Material::Hair));
            assert!(
                hd.triangles > 1000 && hd.triangles < h.triangles.len() * 6 / 10,
                "{hd:?}"
            );
            let centre = Vec3::new(0.0, -20.0, 60.0);
            let mut outward = 0;
            for t in &s.triangles {
                let g = centroid(&s.positions, t);
                // Nothing in front of the face below the brows.
                assert!(
                    !(g.z < 0.0 && g.y > -40.0),
                    "{:?}: hair on the face at {g}",
                    hd.style
                );
                if triangle_normal(&s.positions, t)
                    .dot(g - Vec3::new(0.0, g.y.max(-20.0), centre.z))
                    > 0.0
                {
                    outward += 1;
                }
            }
            // The shell keeps the head's winding; the long sheet's inner side faces the neck.
            let share = outward as f64 / s.triangle_count() as f64;
            let min = if hd.style == HairStyle::Long {
                0.6
            } else {
                0.95
            };
            assert!(share > min, "{:?}: {share} outward", hd.style);
        }
        // None draws nothing.
        let mut params = only(false, true);
        params.hair_styles = HairStyles {
            none: 1.0,
            short: 0.0,
            volume: 0.0,
            long: 0.0,
            bun: 0.0,
        };
        let mut s = SceneMesh::default();
        let d = build_scene(&params, &h.positions, &h.triangles, &p, 1, &mut s);
        assert!(d.hair.is_none() && s.triangles.is_empty());
    }

    #[test]
    fn long_hair_sheet_sides_face_the_right_way() {
        let h = head();
        let axis = neck_axis(&h.positions);
        let mut s = SceneMesh::default();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        hair_sheet(&h.positions, axis, 12.0, 150.0, 0.0, &mut rng, &mut s);
        let half = s.triangle_count() / 2;
        for (i, t) in s.triangles.iter().enumerate() {
            let g = centroid(&s.positions, t);
            let radial = Vec3::new(g.x, 0.0, g.z - axis.z);
            let d = triangle_normal(&s.positions, t).dot(radial);
            assert!(
                if i < half { d > 0.0 } else { d < 0.0 },
                "sheet triangle {i}"
            );
        }
    }

    /// The styles drawn follow the weights of [`HairStyles::default`] (400 scenes: each share
    /// within 0.07 of its weight, about three standard deviations), and each style's mesh
    /// stays small. Build time is measured by `gen bench` (render with body and hair), not here.
    #[test]
    fn hair_styles_follow_their_weights() {
        let h = head();
        let p = pose(10.0, 30.0, 0.0, 1000.0);
        let mut s = SceneMesh::default();
        let params = SceneParams::default();
        let n = 400u64;
        let mut counts = std::collections::BTreeMap::new();
        for seed in 0..n {
            let d = build_scene(&params, &h.positions, &h.triangles, &p, seed, &mut s);
            let style = d.hair.as_ref().map_or(HairStyle::None, |hd| hd.style);
            *counts.entry(format!("{style:?}")).or_insert(0u64) += 1;
            assert!(
                d.triangles < 12_000,
                "seed {seed}: {} triangles",
                d.triangles
            );
        }
        println!("hair styles in {n} scenes: {counts:?}");
        let w = HairStyles::default();
        let total = w.none + w.short + w.volume + w.long + w.bun;
        for (name, weight) in [
            ("None", w.none),
            ("Short", w.short),
            ("Volume", w.volume),
            ("Long", w.long),
            ("Bun", w.bun),
        ] {
            let share = *counts.get(name).unwrap_or(&0) as f32 / n as f32;
            assert!(
                (share - weight / total).abs() < 0.07,
                "{name}: share {share}, weight {}",
                weight / total
            );
        }
    }
}
