//! Where heads come from: the ICT FaceKit morphable model (the compact form embedded in the
//! binary, a compact file, or an OBJ folder), the procedural head, or one static mesh file. A
//! source gives a fixed topology and, per identity and frame, vertex positions in the head frame.

use std::path::Path;

use glam::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::default_head;
use crate::ict::{IctError, IctModel};
use crate::ict_compact::{self, CompactError};
use crate::mesh::{Material, Mesh, MeshError, MeshFrame};
use crate::sample::mix;

/// `--meshes default`: the compact ICT FaceKit model embedded in the binary.
pub const DEFAULT_SPEC: &str = "default";
/// `--meshes procedural`: the head of ellipsoids built in code, a weak fallback.
pub const PROCEDURAL_SPEC: &str = "procedural";

#[derive(Debug, thiserror::Error)]
pub enum HeadError {
    #[error(transparent)]
    Ict(#[from] IctError),
    #[error(transparent)]
    Compact(#[from] CompactError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(
        "{0}: not found (give `default`, `procedural`, an ICT FaceKit folder, a compact model \
         file or an .obj/.gltf/.glb file)"
    )]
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
    Procedural,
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
    /// The compact model's fingerprint ([`ict_compact::fingerprint`]) where one was read.
    pub model: Option<String>,
}

/// Seed of ICT identity `i`'s draw: a person depends only on the identity number, not on the
/// dataset seed, so identity 7 is the same person in every dataset made from these meshes.
pub fn person_seed(i: u32) -> u64 {
    mix(0x1C7_0000 ^ i as u64)
}

/// Whether a `--meshes` spec gives a different head per identity number (every source but one
/// static mesh file).
pub fn varies_by_identity(spec: &str) -> bool {
    let path = Path::new(spec);
    spec == DEFAULT_SPEC
        || spec == PROCEDURAL_SPEC
        || path.is_dir()
        || ict_compact::is_compact_file(path)
}

impl HeadSource {
    /// `spec` is `default` (the embedded compact ICT FaceKit), `procedural`, a folder holding
    /// the ICT FaceKit, a compact model file (`gen pack-ict`), or a mesh file.
    pub fn load(
        spec: &str,
        identities: std::ops::Range<u32>,
        identity_scale: f32,
    ) -> Result<HeadSource, HeadError> {
        let ids: Vec<u32> = identities.clone().collect();
        if spec == DEFAULT_SPEC {
            let model = ict_compact::embedded()?;
            let mut source = Self::morphable(model, "ict-compact", identities, identity_scale);
            source.model = Some(ict_compact::fingerprint(ict_compact::EMBEDDED));
            return Ok(source);
        }
        if spec == PROCEDURAL_SPEC {
            let meshes: Vec<Mesh> = ids.par_iter().map(|&i| default_head::build(i)).collect();
            let topo = &meshes[0];
            return Ok(HeadSource {
                kind: Kind::Procedural,
                name: PROCEDURAL_SPEC.into(),
                triangles: topo.triangles.clone(),
                materials: topo.materials.clone(),
                first_identity: identities.start,
                persons: meshes.into_iter().map(|m| m.positions).collect(),
                identity_scale,
                model: None,
            });
        }
        let path = Path::new(spec);
        if path.is_dir() {
            let model = IctModel::load(path)?;
            return Ok(Self::morphable(model, "ict", identities, identity_scale));
        }
        if !path.exists() {
            return Err(HeadError::NotFound(spec.into()));
        }
        if ict_compact::is_compact_file(path) {
            let bytes = ict_compact::read(path)?;
            let model = ict_compact::decode(&bytes, path)?;
            let mut source = Self::morphable(model, "ict-compact", identities, identity_scale);
            source.model = Some(ict_compact::fingerprint(&bytes));
            return Ok(source);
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
            model: None,
        })
    }

    /// An ICT FaceKit source: one sampled person per identity number (the same draw whatever
    /// form the model was read from).
    fn morphable(
        model: IctModel,
        name: &str,
        identities: std::ops::Range<u32>,
        identity_scale: f32,
    ) -> HeadSource {
        let ids: Vec<u32> = identities.clone().collect();
        let persons: Vec<Vec<Vec3>> = ids
            .par_iter()
            .map(|&i| {
                let mut rng = ChaCha8Rng::seed_from_u64(person_seed(i));
                model.sample_person(&mut rng, identity_scale)
            })
            .collect();
        HeadSource {
            name: name.into(),
            triangles: model.neutral.triangles.clone(),
            materials: model.neutral.materials.clone(),
            kind: Kind::Ict(Box::new(model)),
            first_identity: identities.start,
            persons,
            identity_scale,
            model: None,
        }
    }

    /// The morphable model behind an ICT source.
    pub fn ict_model(&self) -> Option<&IctModel> {
        match &self.kind {
            Kind::Ict(m) => Some(m),
            _ => None,
        }
    }

    /// Replace the source by one fixed mesh (benchmarks).
    pub fn set_single_mesh(&mut self, mesh: Mesh) {
        self.kind = Kind::Static;
        self.model = None;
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
            Kind::Procedural => format!("procedural:{identity}"),
            Kind::Ict(_) => format!("ict:{identity}"),
            Kind::Static => self.name.clone(),
        }
    }
}
