//! The ICT FaceKit morphable head (see `../shared/meshes/README.md`), read from its OBJ folder;
//! [`crate::ict_compact`] stores the same model in one small file (`--meshes default`).
//!
//! Topology (faces, materials) comes from `generic_neutral_mesh.obj` only; identity and
//! expression files contribute vertex positions (`v` lines), which is what both the stripped
//! subset and the full upstream files provide. Only the outer surface is kept: face, head and
//! neck, mouth socket, eye sockets and eyeballs, selected by face range (vertex ranges would
//! break the seams).

use std::path::{Path, PathBuf};

use glam::Vec3;
use rand::Rng;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::mesh::{Material, Mesh};

/// Face ranges (0-based, inclusive) of the parts a depth sensor sees.
pub const KEPT_FACE_RANGES: [(usize, usize, Material); 2] = [
    (0, 14033, Material::Skin), // face, head and neck, mouth socket, eye sockets
    (21496, 24691, Material::Eye), // eyeballs
];
/// Eyeball centres in ICT coordinates (cm); their midpoint is the head-frame origin.
pub const EYE_LEFT_CM: [f32; 3] = [3.195, 3.616, 8.441];
pub const NEUTRAL_VERTEX_COUNT: usize = 26_719;
const NEUTRAL: &str = "generic_neutral_mesh.obj";

#[derive(Debug, thiserror::Error)]
pub enum IctError {
    #[error(
        "{0}: no ICT FaceKit here (expected {NEUTRAL}, identityNNN.obj and expression OBJs, directly or in FaceXModel/)"
    )]
    NotIct(PathBuf),
    #[error("{path}: {reason}")]
    Bad { path: PathBuf, reason: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// A sparse per-vertex offset (kept-vertex index, offset in mm in the head frame).
#[derive(Debug, Clone)]
pub struct SparseDelta {
    pub index: Vec<u32>,
    pub offset: Vec<Vec3>,
}

/// The loaded model, already cut to the rendered parts and converted to the head frame (mm).
#[derive(Debug, Clone)]
pub struct IctModel {
    pub root: PathBuf,
    /// Neutral mesh (head frame, mm) with the kept topology.
    pub neutral: Mesh,
    /// Dense identity offsets `I_i - N` over the kept vertices.
    pub identities: Vec<Vec<Vec3>>,
    /// Expression offsets `E_j - N`, sparse (most expressions move few vertices).
    pub expressions: Vec<(String, SparseDelta)>,
    /// Original (file) vertex index of each kept vertex, for landmarks such as the nose tip.
    pub source_index: Vec<u32>,
    /// Kept-vertex indices of the surface every sampled person is aligned on (see
    /// [`IctModel::sample_person`]): the skin of the narrow face (original vertices 0-6705,
    /// forehead to chin and cheek to cheek, no ears, scalp, neck or sockets), the part of the
    /// head a depth camera sees in most frames and a network reads the pose from.
    pub rigid: Vec<u32>,
    /// Kept-vertex indices of the eyeballs: a sampled person's eyeball centroid is put where
    /// the neutral's is, the origin of the head frame (the midpoint between the eyes).
    pub eyes: Vec<u32>,
}

/// Last original vertex of the ICT "narrow face" area (v 0-6705 / f 0-6559 in the meshes README).
const NARROW_FACE_LAST_VERTEX: u32 = 6705;

impl IctModel {
    /// Find the FaceKit folder: `dir` itself or `dir/FaceXModel`.
    pub fn locate(dir: &Path) -> Option<PathBuf> {
        [
            dir.to_path_buf(),
            dir.join("FaceXModel"),
            dir.join("ict-facekit/FaceXModel"),
        ]
        .into_iter()
        .find(|d| d.join(NEUTRAL).is_file())
    }

    pub fn load(dir: &Path) -> Result<IctModel, IctError> {
        let root = Self::locate(dir).ok_or_else(|| IctError::NotIct(dir.into()))?;
        let neutral_path = root.join(NEUTRAL);
        let text = read(&neutral_path)?;
        let (verts, faces) = parse_neutral(&text, &neutral_path)?;
        if verts.len() != NEUTRAL_VERTEX_COUNT {
            return Err(IctError::Bad {
                path: neutral_path,
                reason: format!(
                    "{} vertices; the ICT FaceKit neutral mesh has {NEUTRAL_VERTEX_COUNT}",
                    verts.len()
                ),
            });
        }
        // Keep faces by range, then the vertices they use, renumbered.
        let mut remap = vec![u32::MAX; verts.len()];
        let mut kept_src: Vec<u32> = Vec::new();
        let mut triangles = Vec::new();
        let mut materials = Vec::new();
        for &(lo, hi, mat) in &KEPT_FACE_RANGES {
            for f in faces.iter().take(hi + 1).skip(lo) {
                let mut ids = [0u32; 4];
                for (k, &v) in f.iter().enumerate() {
                    if remap[v as usize] == u32::MAX {
                        remap[v as usize] = kept_src.len() as u32;
                        kept_src.push(v);
                    }
                    ids[k] = remap[v as usize];
                }
                // Fan triangulation (quads and triangles only in this mesh).
                for k in 1..f.len() - 1 {
                    triangles.push([ids[0], ids[k], ids[k + 1]]);
                    materials.push(mat);
                }
            }
        }
        let origin = eye_midpoint();
        let to_head = |p: Vec3| {
            let q = (p - origin) * 10.0;
            Vec3::new(q.x, -q.y, -q.z)
        };
        let neutral_kept: Vec<Vec3> = kept_src.iter().map(|&i| verts[i as usize]).collect();
        let neutral = Mesh {
            positions: neutral_kept.iter().map(|&p| to_head(p)).collect(),
            triangles,
            materials,
        };
        // Identity and expression files: positions only, same vertex order.
        let mut files: Vec<PathBuf> = std::fs::read_dir(&root)
            .map_err(|e| IctError::Io {
                path: root.clone(),
                source: e,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "obj") && !p.ends_with(NEUTRAL))
            .collect();
        files.sort();
        let loaded: Vec<(String, Vec<Vec3>)> = files
            .par_iter()
            .map(|p| {
                let name = p.file_stem().unwrap().to_string_lossy().to_string();
                let text = read(p)?;
                let v = parse_positions(&text, p)?;
                if v.len() != NEUTRAL_VERTEX_COUNT {
                    return Err(IctError::Bad {
                        path: p.clone(),
                        reason: format!(
                            "{} vertices, expected {NEUTRAL_VERTEX_COUNT} as in the neutral mesh",
                            v.len()
                        ),
                    });
                }
                let delta: Vec<Vec3> = kept_src
                    .iter()
                    .map(|&i| (v[i as usize] - verts[i as usize]) * Vec3::new(10.0, -10.0, -10.0))
                    .collect();
                Ok((name, delta))
            })
            .collect::<Result<_, IctError>>()?;
        let mut identities = Vec::new();
        let mut expressions = Vec::new();
        for (name, delta) in loaded {
            if name.starts_with("identity") {
                identities.push(delta);
            } else {
                let mut index = Vec::new();
                let mut offset = Vec::new();
                for (i, d) in delta.iter().enumerate() {
                    if d.length_squared() > 1e-8 {
                        index.push(i as u32);
                        offset.push(*d);
                    }
                }
                expressions.push((name, SparseDelta { index, offset }));
            }
        }
        if identities.is_empty() {
            return Err(IctError::Bad {
                path: root,
                reason: "no identityNNN.obj files found".into(),
            });
        }
        let mut rigid = vertices_of(&neutral, Material::Skin);
        rigid.retain(|&i| kept_src[i as usize] <= NARROW_FACE_LAST_VERTEX);
        let eyes = vertices_of(&neutral, Material::Eye);
        if rigid.len() < 3 {
            return Err(IctError::Bad {
                path: root,
                reason: "the neutral mesh has no skin to align people on".into(),
            });
        }
        Ok(IctModel {
            root,
            neutral,
            identities,
            expressions,
            source_index: kept_src,
            rigid,
            eyes,
        })
    }

    /// Kept-vertex index of an original vertex index (e.g. landmark 30, the nose tip, 4857).
    pub fn kept_vertex(&self, original: u32) -> Option<usize> {
        self.source_index.iter().position(|&v| v == original)
    }

    /// A new person: `N + sum_i w_i (I_i - N)`, `w_i ~ N(0, scale^2)` clamped to +-3, then rotated
    /// so that its narrow face best fits the neutral's (least squares) and moved so that its
    /// eyeball centroid lies where the neutral's does (the head-frame origin). Aligned, the head
    /// frame and so the pose label mean the same thing for every person. Why the narrow face:
    /// the identity modes of the PCA model carry small rigid rotations (over persons 1000-1029
    /// a fit of the `idx_to_rigid_verts` set had a pitch std of 2.75 degrees), and a network
    /// trained on any one alignment reads a new face's pitch with a per-person bias. Aligned on
    /// the whole skin (face, scalp, neck stub, sockets), that bias followed the rotation which
    /// fitting only the narrow face would add, with slope -1.0 and correlation 0.5-0.77 over
    /// 60 unseen persons: the network reads the face, not the skull. Aligned on the narrow face,
    /// the same data and training gave a mean |per-person pitch bias| of 0.85-1.22 degrees
    /// instead of 1.47-1.52 at Biwi-like poses (docs/experiments.md, "The head frame fit").
    pub fn sample_person<R: Rng>(&self, rng: &mut R, scale: f32) -> Vec<Vec3> {
        let w: Vec<f32> = (0..self.identities.len())
            .map(|_| {
                let g: f32 = StandardNormal.sample(rng);
                (g * scale).clamp(-3.0, 3.0)
            })
            .collect();
        let mut out = self.neutral.positions.clone();
        for (wi, id) in w.iter().zip(&self.identities) {
            for (o, d) in out.iter_mut().zip(id) {
                *o += *d * *wi;
            }
        }
        self.align_to_head_frame(&mut out);
        out
    }

    /// Put a person's vertices in the head frame: rotated so that the narrow face best fits the
    /// neutral's, and moved so that the eyeball centroid lies where the neutral's does. Every
    /// person is placed this way, drawn ([`IctModel::sample_person`]) or fitted to a mesh
    /// ([`crate::head_fit`]), so that their poses mean the same thing.
    pub fn align_to_head_frame(&self, verts: &mut [Vec3]) {
        align_rigidly(verts, &self.neutral.positions, &self.rigid);
        if !self.eyes.is_empty() {
            let shift = (centroid(&self.neutral.positions, &self.eyes)
                - centroid(verts, &self.eyes))
            .as_vec3();
            verts.iter_mut().for_each(|p| *p += shift);
        }
    }

    /// Draw a few expression weights: each of `count` expressions in [0, max], with the
    /// ARKit rule `mouthClose <= jawOpen` enforced.
    pub fn sample_expressions<R: Rng>(
        &self,
        rng: &mut R,
        count: usize,
        max: f32,
    ) -> Vec<(usize, f32)> {
        let mut idx: Vec<usize> = (0..self.expressions.len()).collect();
        idx.shuffle(rng);
        let mut out: Vec<(usize, f32)> = idx
            .into_iter()
            .take(count)
            .map(|i| (i, rng.random_range(0.0..=max)))
            .collect();
        let find = |name: &str| self.expressions.iter().position(|(n, _)| n == name);
        if let Some(close) = find("mouthClose") {
            let jaw = find("jawOpen")
                .and_then(|j| out.iter().find(|(i, _)| *i == j).map(|(_, w)| *w))
                .unwrap_or(0.0);
            for (i, w) in out.iter_mut() {
                if *i == close {
                    *w = w.min(jaw);
                }
            }
        }
        out
    }

    /// Apply sparse expression offsets to a person's vertices in place.
    pub fn apply_expressions(&self, verts: &mut [Vec3], weights: &[(usize, f32)]) {
        for &(j, w) in weights {
            let d = &self.expressions[j].1;
            for (&i, off) in d.index.iter().zip(&d.offset) {
                verts[i as usize] += *off * w;
            }
        }
    }
}

/// Sorted indices of the vertices of the triangles of material `m`.
fn vertices_of(mesh: &Mesh, m: Material) -> Vec<u32> {
    let mut v: Vec<u32> = mesh
        .triangles
        .iter()
        .zip(&mesh.materials)
        .filter(|(_, tm)| **tm == m)
        .flat_map(|(t, _)| *t)
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Mean of the vertices `idx` of `v` (in f64: thousands of vertices are summed).
fn centroid(v: &[Vec3], idx: &[u32]) -> glam::DVec3 {
    idx.iter()
        .fold(glam::DVec3::ZERO, |s, &i| s + v[i as usize].as_dvec3())
        / idx.len() as f64
}

/// Move `verts` rigidly (rotation and translation) so that the vertices `rigid` best fit the
/// same vertices of `target` in the least-squares sense (Kabsch; the rotation is the orthogonal
/// polar factor of the cross-covariance, by Newton's iteration). Left unchanged where the fit
/// is degenerate.
pub fn align_rigidly(verts: &mut [Vec3], target: &[Vec3], rigid: &[u32]) {
    use glam::DMat3;
    if rigid.len() < 3 {
        return;
    }
    let (cp, cq) = (centroid(verts, rigid), centroid(target, rigid));
    // M = sum (q - cq)(p - cp)^T; the rotation R maximising sum q . R p is its polar factor.
    let mut m = DMat3::ZERO;
    for &i in rigid {
        let p = verts[i as usize].as_dvec3() - cp;
        let q = target[i as usize].as_dvec3() - cq;
        m += DMat3::from_cols(q * p.x, q * p.y, q * p.z);
    }
    if m.determinant()
        <= 1e-12
            * m.to_cols_array()
                .iter()
                .map(|v| v.abs())
                .sum::<f64>()
                .powi(3)
    {
        return;
    }
    let mut r = m * (3.0 / m.to_cols_array().iter().map(|v| v * v).sum::<f64>().sqrt());
    for _ in 0..60 {
        let next = (r + r.inverse().transpose()) * 0.5;
        let step = (next - r)
            .to_cols_array()
            .iter()
            .fold(0f64, |a, v| a.max(v.abs()));
        r = next;
        if step < 1e-13 {
            break;
        }
    }
    for v in verts.iter_mut() {
        *v = (r * (v.as_dvec3() - cp) + cq).as_vec3();
    }
}

fn eye_midpoint() -> Vec3 {
    Vec3::new(0.0, EYE_LEFT_CM[1], EYE_LEFT_CM[2])
}

fn read(path: &Path) -> Result<String, IctError> {
    std::fs::read_to_string(path).map_err(|e| IctError::Io {
        path: path.into(),
        source: e,
    })
}

fn parse_vec3(rest: &str, path: &Path, line: usize) -> Result<Vec3, IctError> {
    let mut it = rest.split_ascii_whitespace().map(str::parse::<f32>);
    match (it.next(), it.next(), it.next()) {
        (Some(Ok(x)), Some(Ok(y)), Some(Ok(z)))
            if x.is_finite() && y.is_finite() && z.is_finite() =>
        {
            Ok(Vec3::new(x, y, z))
        }
        _ => Err(IctError::Bad {
            path: path.into(),
            reason: format!("line {line}: expected `v x y z` with three numbers"),
        }),
    }
}

/// `v` lines of a shape file, in order.
pub fn parse_positions(text: &str, path: &Path) -> Result<Vec<Vec3>, IctError> {
    let mut out = Vec::with_capacity(NEUTRAL_VERTEX_COUNT);
    for (i, line) in text.lines().enumerate() {
        if let Some(rest) = line.strip_prefix("v ") {
            out.push(parse_vec3(rest, path, i + 1)?);
        }
    }
    Ok(out)
}

/// Vertices and faces (0-based vertex indices, 3 or 4 per face) of the neutral OBJ.
fn parse_neutral(text: &str, path: &Path) -> Result<(Vec<Vec3>, Vec<Vec<u32>>), IctError> {
    let mut verts = Vec::new();
    let mut faces = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if let Some(rest) = line.strip_prefix("v ") {
            verts.push(parse_vec3(rest, path, i + 1)?);
        } else if let Some(rest) = line.strip_prefix("f ") {
            let f: Option<Vec<u32>> = rest
                .split_ascii_whitespace()
                .map(|t| t.split('/').next()?.parse::<u32>().ok()?.checked_sub(1))
                .collect();
            match f {
                Some(f) if (3..=4).contains(&f.len()) => faces.push(f),
                _ => {
                    return Err(IctError::Bad {
                        path: path.into(),
                        reason: format!(
                            "line {}: expected a face with 3 or 4 1-based vertex indices",
                            i + 1
                        ),
                    });
                }
            }
        }
    }
    let n = verts.len() as u32;
    if let Some(f) = faces.iter().find(|f| f.iter().any(|&v| v >= n)) {
        return Err(IctError::Bad {
            path: path.into(),
            reason: format!("face {f:?} indexes past the {n} vertices"),
        });
    }
    if faces.len() <= KEPT_FACE_RANGES[1].1 {
        return Err(IctError::Bad {
            path: path.into(),
            reason: format!(
                "{} faces; the ICT FaceKit neutral mesh has 26,384",
                faces.len()
            ),
        });
    }
    Ok((verts, faces))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, Quat};
    use proptest::prelude::*;

    fn cloud() -> Vec<Vec3> {
        (0..200)
            .map(|i| {
                let t = i as f32 * 0.37;
                Vec3::new(
                    80.0 * t.sin(),
                    60.0 * (1.3 * t).cos(),
                    40.0 * (0.7 * t).sin(),
                )
            })
            .collect()
    }

    proptest! {
        #[test]
        fn a_moved_copy_aligns_back_onto_the_original(
            ax in -1.0f32..1.0, ay in -1.0f32..1.0, az in -1.0f32..1.0,
            angle in 0.0f32..0.5, t in proptest::array::uniform3(-50.0f32..50.0),
        ) {
            let target = cloud();
            let axis = Vec3::new(ax, ay, az + 2.0).normalize();
            let q = Quat::from_axis_angle(axis, angle);
            let mut moved: Vec<Vec3> = target.iter().map(|&p| q * p + Vec3::from(t)).collect();
            // Align on every other point; all of them follow.
            let rigid: Vec<u32> = (0..target.len() as u32).step_by(2).collect();
            align_rigidly(&mut moved, &target, &rigid);
            for (a, b) in moved.iter().zip(&target) {
                prop_assert!((*a - *b).length() < 2e-3, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn an_aligned_deformed_copy_is_a_fixed_point() {
        // A non-rigid deformation plus a 3 degree rotation: after one alignment a second one
        // finds nothing left to move (the fitted rotation is the identity).
        let target = cloud();
        let rot = DMat3::from_rotation_x(3f64.to_radians());
        let mut person: Vec<Vec3> = target
            .iter()
            .map(|&p| (rot * (p * Vec3::new(1.05, 0.97, 1.0)).as_dvec3()).as_vec3())
            .collect();
        let rigid: Vec<u32> = (0..target.len() as u32).collect();
        align_rigidly(&mut person, &target, &rigid);
        let once = person.clone();
        align_rigidly(&mut person, &target, &rigid);
        for (a, b) in person.iter().zip(&once) {
            assert!((*a - *b).length() < 1e-3, "{a} vs {b}");
        }
        // And the first alignment did move it (by the rotation, about 4 mm at 80 mm).
        let moved = once
            .iter()
            .zip(&target)
            .map(|(a, p)| {
                (*a - (rot * (*p * Vec3::new(1.05, 0.97, 1.0)).as_dvec3()).as_vec3()).length()
            })
            .fold(0f32, f32::max);
        assert!(moved > 1.0, "{moved}");
    }

    #[test]
    fn degenerate_fits_leave_the_vertices_alone() {
        let mut v = vec![Vec3::ONE; 10];
        let before = v.clone();
        align_rigidly(&mut v, &[Vec3::ZERO; 10], &[0, 1, 2]);
        assert_eq!(v, before);
        align_rigidly(&mut v, &[Vec3::ZERO; 10], &[0, 1]);
        assert_eq!(v, before);
    }
}
