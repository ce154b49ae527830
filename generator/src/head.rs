//! Where heads come from: the embedded default, the ICT FaceKit morphable model, or one static
//! mesh file. A source gives a fixed topology and, per identity and frame, vertex positions in
//! the head frame.

use std::path::Path;

use glam::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::default_head;
use crate::ict::{IctError, IctModel};
use crate::mesh::{Material, Mesh, MeshError, MeshFrame};
use crate::sample::mix;

#[derive(Debug, thiserror::Error)]
pub enum HeadError {
    #[error(transparent)]
    Ict(#[from] IctError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("{0}: not found (give an ICT FaceKit folder, an .obj/.gltf/.glb file, or `default`)")]
    NotFound(String),
}

/// Per-frame expression choice (ICT only).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExpressionSampling {
    /// How many expressions a frame mixes (0 = neutral faces only).
    pub count: usize,
    /// Largest weight of each.
    pub max_weight: f32,
}

impl Default for ExpressionSampling {
    fn default() -> Self {
        // Mostly near-neutral faces, as Biwi's subjects (wide-open mouths are rare there).
        ExpressionSampling {
            count: 2,
            max_weight: 0.5,
        }
    }
}

#[derive(Debug)]
enum Kind {
    Default,
    Ict(Box<IctModel>),
    Static,
}

/// A loaded head source with one precomputed base shape per identity of the requested range.
#[derive(Debug)]
pub struct HeadSource {
    kind: Kind,
    pub name: String,
    pub triangles: Vec<[u32; 3]>,
    pub materials: Vec<Material>,
    first_identity: u32,
    persons: Vec<Vec<Vec3>>,
    pub identity_scale: f32,
}

/// Seed of ICT identity `i`'s draw: a person depends only on the identity number, not on the
/// dataset seed, so identity 7 is the same person in every dataset made from these meshes.
pub fn person_seed(i: u32) -> u64 {
    mix(0x1C7_0000 ^ i as u64)
}

impl HeadSource {
    /// `spec` is `default`, a folder holding the ICT FaceKit, or a mesh file.
    pub fn load(
        spec: &str,
        identities: std::ops::Range<u32>,
        identity_scale: f32,
    ) -> Result<HeadSource, HeadError> {
        let ids: Vec<u32> = identities.clone().collect();
        if spec == "default" {
            let meshes: Vec<Mesh> = ids.par_iter().map(|&i| default_head::build(i)).collect();
            let topo = &meshes[0];
            return Ok(HeadSource {
                kind: Kind::Default,
                name: "default".into(),
                triangles: topo.triangles.clone(),
                materials: topo.materials.clone(),
                first_identity: identities.start,
                persons: meshes.into_iter().map(|m| m.positions).collect(),
                identity_scale,
            });
        }
        let path = Path::new(spec);
        if path.is_dir() {
            let model = IctModel::load(path)?;
            let persons: Vec<Vec<Vec3>> = ids
                .par_iter()
                .map(|&i| {
                    let mut rng = ChaCha8Rng::seed_from_u64(person_seed(i));
                    model.sample_person(&mut rng, identity_scale)
                })
                .collect();
            return Ok(HeadSource {
                name: "ict".into(),
                triangles: model.neutral.triangles.clone(),
                materials: model.neutral.materials.clone(),
                kind: Kind::Ict(Box::new(model)),
                first_identity: identities.start,
                persons,
                identity_scale,
            });
        }
        if !path.exists() {
            return Err(HeadError::NotFound(spec.into()));
        }
        let mesh = Mesh::load(path, MeshFrame::default())?;
        Ok(HeadSource {
            kind: Kind::Static,
            name: path
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default(),
            triangles: mesh.triangles,
            materials: mesh.materials,
            first_identity: identities.start,
            persons: vec![mesh.positions],
            identity_scale,
        })
    }

    /// Replace the source by one fixed mesh (benchmarks).
    pub fn set_single_mesh(&mut self, mesh: Mesh) {
        self.kind = Kind::Static;
        self.triangles = mesh.triangles;
        self.materials = mesh.materials;
        self.persons = vec![mesh.positions];
    }

    pub fn identity_count(&self) -> u32 {
        self.persons.len() as u32
    }

    pub fn first_identity(&self) -> u32 {
        self.first_identity
    }

    /// Expression names, for labels.
    pub fn expression_name(&self, j: usize) -> &str {
        match &self.kind {
            Kind::Ict(m) => &m.expressions[j].0,
            _ => "",
        }
    }

    /// Draw expression weights for a frame (empty for sources without expressions).
    pub fn sample_expressions(
        &self,
        rng: &mut ChaCha8Rng,
        s: &ExpressionSampling,
    ) -> Vec<(usize, f32)> {
        match &self.kind {
            Kind::Ict(m) if s.count > 0 => m.sample_expressions(rng, s.count, s.max_weight),
            _ => Vec::new(),
        }
    }

    /// Head-frame vertices of `identity` with `expressions` applied, into `out`.
    pub fn vertices(&self, identity: u32, expressions: &[(usize, f32)], out: &mut Vec<Vec3>) {
        let idx = match self.kind {
            Kind::Static => 0,
            _ => (identity - self.first_identity) as usize,
        };
        out.clear();
        out.extend_from_slice(&self.persons[idx]);
        if let Kind::Ict(m) = &self.kind {
            m.apply_expressions(out, expressions);
        }
    }

    /// Label string of the mesh of an identity.
    pub fn mesh_label(&self, identity: u32) -> String {
        match self.kind {
            Kind::Default => format!("default:{identity}"),
            Kind::Ict(_) => format!("ict:{identity}"),
            Kind::Static => self.name.clone(),
        }
    }
}
