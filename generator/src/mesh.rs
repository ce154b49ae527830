//! Triangle meshes in the head frame (see `headpose_core::pose`), and loaders for OBJ and glTF.
//!
//! Every mesh the generator renders is a [`Mesh`]: positions in millimetres in the head frame,
//! triangles with a consistent counter-clockwise-from-outside winding, and a [`Material`] per
//! triangle that the sensor model uses (hair and eyes return fewer dots than skin).

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// What a surface is made of, as far as a structured-light sensor cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Material {
    Skin = 1,
    Eye = 2,
    Hair = 3,
    Glasses = 4,
    Cloth = 5,
    Other = 6,
}

/// An indexed triangle mesh in the head frame, mm.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    pub materials: Vec<Material>,
}

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{0}: file not found")]
    NotFound(PathBuf),
    #[error("{path}: cannot read: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{path}: malformed mesh: {reason}")]
    Malformed { path: PathBuf, reason: String },
    #[error("{0}: the mesh has no triangles")]
    Empty(PathBuf),
    #[error("{0}: unsupported mesh format (expected .obj, .gltf or .glb)")]
    UnsupportedFormat(PathBuf),
}

/// How a mesh file's coordinates map to the head frame.
///
/// The default is the ICT FaceKit convention (centimetres, +Y up, face towards +Z), the
/// convention of `../shared/meshes`, with the head origin at the given point in file units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeshFrame {
    /// Millimetres per file unit (10 for cm, 1 for mm, 1000 for m).
    pub mm_per_unit: f32,
    /// Head-frame origin in file coordinates; `None` uses the bounding-box centre moved forward
    /// to 40 % of the depth, a guess for scans without landmarks.
    pub origin: Option<[f32; 3]>,
}

impl Default for MeshFrame {
    fn default() -> Self {
        MeshFrame {
            mm_per_unit: 10.0,
            origin: None,
        }
    }
}

impl MeshFrame {
    /// File point (+Y up, face +Z) to head frame (+y down, face -z), mm: a 180-degree rotation
    /// about x, so winding is preserved.
    pub fn to_head(&self, p: Vec3, origin: Vec3) -> Vec3 {
        let q = (p - origin) * self.mm_per_unit;
        Vec3::new(q.x, -q.y, -q.z)
    }
}

impl Mesh {
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Axis-aligned bounds of the positions.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        )
    }

    /// Checks the invariants every renderer relies on.
    pub fn validate(&self, path: &Path) -> Result<(), MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::Empty(path.into()));
        }
        let n = self.positions.len() as u32;
        if let Some(t) = self.triangles.iter().find(|t| t.iter().any(|&i| i >= n)) {
            return Err(MeshError::Malformed {
                path: path.into(),
                reason: format!("triangle {t:?} indexes past the {n} vertices"),
            });
        }
        if let Some(p) = self.positions.iter().find(|p| !p.is_finite()) {
            return Err(MeshError::Malformed {
                path: path.into(),
                reason: format!("vertex {p} is not finite"),
            });
        }
        if self.materials.len() != self.triangles.len() {
            return Err(MeshError::Malformed {
                path: path.into(),
                reason: "one material per triangle expected".into(),
            });
        }
        Ok(())
    }

    /// Load an OBJ or glTF/GLB file in its own coordinates (no unit or axis change): for meshes
    /// whose frame is measured rather than assumed, such as Biwi's templates ([`crate::head_fit`]).
    pub fn load_file_coordinates(path: &Path) -> Result<Mesh, MeshError> {
        if !path.exists() {
            return Err(MeshError::NotFound(path.into()));
        }
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        let (positions, triangles, materials) = match ext.as_str() {
            "obj" => load_obj_raw(path)?,
            "gltf" | "glb" => load_gltf_raw(path)?,
            _ => return Err(MeshError::UnsupportedFormat(path.into())),
        };
        let mesh = Mesh {
            positions,
            triangles,
            materials,
        };
        mesh.validate(path)?;
        Ok(mesh)
    }

    /// Load an OBJ or glTF/GLB file and bring it into the head frame.
    pub fn load(path: &Path, frame: MeshFrame) -> Result<Mesh, MeshError> {
        let mut mesh = Mesh::load_file_coordinates(path)?;
        let origin = match frame.origin {
            Some(o) => Vec3::from_array(o),
            None => {
                let (lo, hi) = mesh.bounds();
                let mut c = (lo + hi) * 0.5;
                c.z = lo.z + 0.6 * (hi.z - lo.z);
                c
            }
        };
        for p in &mut mesh.positions {
            *p = frame.to_head(*p, origin);
        }
        Ok(mesh)
    }
}

fn material_from_name(name: &str) -> Material {
    let n = name.to_ascii_lowercase();
    if n.contains("hair") || n.contains("brow") || n.contains("lash") || n.contains("beard") {
        Material::Hair
    } else if n.contains("eye")
        || n.contains("iris")
        || n.contains("sclera")
        || n.contains("cornea")
    {
        Material::Eye
    } else if n.contains("glass") || n.contains("lens") {
        Material::Glasses
    } else if n.contains("cloth") || n.contains("shirt") {
        Material::Cloth
    } else {
        Material::Skin
    }
}

type RawMesh = (Vec<Vec3>, Vec<[u32; 3]>, Vec<Material>);

fn load_obj_raw(path: &Path) -> Result<RawMesh, MeshError> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, mats) = tobj::load_obj(path, &opts).map_err(|e| match e {
        tobj::LoadError::OpenFileFailed | tobj::LoadError::ReadError => MeshError::Read {
            path: path.into(),
            reason: e.to_string(),
        },
        _ => MeshError::Malformed {
            path: path.into(),
            reason: e.to_string(),
        },
    })?;
    let mat_names: Vec<String> = mats
        .map(|m| m.into_iter().map(|m| m.name).collect())
        .unwrap_or_default();
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut materials = Vec::new();
    for m in models {
        let base = positions.len() as u32;
        let mesh = m.mesh;
        if mesh.indices.len() % 3 != 0 {
            return Err(MeshError::Malformed {
                path: path.into(),
                reason: "face indices are not a multiple of 3 after triangulation".into(),
            });
        }
        positions.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|c| Vec3::new(c[0], c[1], c[2])),
        );
        let mat = mesh
            .material_id
            .and_then(|i| mat_names.get(i))
            .map(|n| material_from_name(n))
            .unwrap_or_else(|| material_from_name(&m.name));
        for t in mesh.indices.chunks_exact(3) {
            triangles.push([base + t[0], base + t[1], base + t[2]]);
            materials.push(mat);
        }
    }
    Ok((positions, triangles, materials))
}

fn load_gltf_raw(path: &Path) -> Result<RawMesh, MeshError> {
    let (doc, buffers, _) = gltf::import(path).map_err(|e| MeshError::Malformed {
        path: path.into(),
        reason: e.to_string(),
    })?;
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut materials = Vec::new();
    // Walk the scene graph so node transforms are applied; fall back to all meshes.
    let mut stack: Vec<(gltf::Node, glam::Mat4)> = Vec::new();
    if let Some(scene) = doc.default_scene().or_else(|| doc.scenes().next()) {
        for n in scene.nodes() {
            stack.push((n, glam::Mat4::IDENTITY));
        }
    }
    while let Some((node, parent)) = stack.pop() {
        let m = parent * glam::Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let Some(pos) = reader.read_positions() else {
                    continue;
                };
                let base = positions.len() as u32;
                positions.extend(pos.map(|p| m.transform_point3(Vec3::from_array(p))));
                let count = positions.len() as u32 - base;
                let idx: Vec<u32> = match reader.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..count).collect(),
                };
                if idx.len() % 3 != 0 {
                    return Err(MeshError::Malformed {
                        path: path.into(),
                        reason: "triangle indices are not a multiple of 3".into(),
                    });
                }
                let mat = material_from_name(prim.material().name().unwrap_or(""));
                for t in idx.chunks_exact(3) {
                    triangles.push([base + t[0], base + t[1], base + t[2]]);
                    materials.push(mat);
                }
            }
        }
        for c in node.children() {
            stack.push((c, m));
        }
    }
    Ok((positions, triangles, materials))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_quads_are_split_and_frame_applied() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("q.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        let m = Mesh::load(
            &p,
            MeshFrame {
                mm_per_unit: 10.0,
                origin: Some([0.0, 0.0, 0.0]),
            },
        )
        .unwrap();
        assert_eq!(m.triangles.len(), 2);
        // +Y up in the file becomes -y (up) in the head frame, cm become mm.
        assert_eq!(m.positions[2], Vec3::new(10.0, -10.0, 0.0));
    }

    #[test]
    fn gltf_with_external_buffer_and_node_transform() {
        let dir = tempfile::tempdir().unwrap();
        let mut bin = Vec::new();
        for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for c in v {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        for i in [0u16, 1, 2, 0] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        std::fs::write(dir.path().join("tri.bin"), &bin).unwrap();
        let gltf = r#"{
          "asset": {"version": "2.0"},
          "scene": 0, "scenes": [{"nodes": [0]}],
          "nodes": [{"mesh": 0, "translation": [0, 0, 2]}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
          "materials": [{"name": "M_Hair"}],
          "buffers": [{"uri": "tri.bin", "byteLength": 44}],
          "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6}
          ],
          "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
          ]
        }"#;
        let p = dir.path().join("tri.gltf");
        std::fs::write(&p, gltf).unwrap();
        let frame = MeshFrame {
            mm_per_unit: 10.0,
            origin: Some([0.0, 0.0, 0.0]),
        };
        let m = Mesh::load(&p, frame).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert_eq!(m.materials, vec![Material::Hair]);
        // The node's translation (z + 2 units) is applied, then the head-frame flip of z.
        assert_eq!(m.positions[1], Vec3::new(10.0, 0.0, -20.0));
    }

    #[test]
    fn bad_files_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let missing = Mesh::load(&dir.path().join("nope.obj"), MeshFrame::default()).unwrap_err();
        assert!(matches!(missing, MeshError::NotFound(_)), "{missing}");
        let empty = dir.path().join("empty.obj");
        std::fs::write(&empty, "v 0 0 0\n").unwrap();
        let e = Mesh::load(&empty, MeshFrame::default()).unwrap_err();
        assert!(e.to_string().contains("no triangles"), "{e}");
        let bad = dir.path().join("bad.obj");
        std::fs::write(&bad, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap();
        let e = Mesh::load(&bad, MeshFrame::default()).unwrap_err();
        assert!(e.to_string().contains("bad.obj"), "{e}");
        let txt = dir.path().join("head.stl");
        std::fs::write(&txt, "solid").unwrap();
        assert!(matches!(
            Mesh::load(&txt, MeshFrame::default()).unwrap_err(),
            MeshError::UnsupportedFormat(_)
        ));
        let glb = dir.path().join("x.glb");
        std::fs::write(&glb, b"not a glb").unwrap();
        assert!(Mesh::load(&glb, MeshFrame::default()).is_err());
    }
}
