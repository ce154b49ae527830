//! How far each sampled ICT person's head frame would turn if it were fitted on another part of
//! the skin: for identities START..END, the rotation (pitch / yaw / roll about the head axes,
//! degrees, small-angle) that a second least-squares fit on the narrow face, the whole face
//! part and the whole skin adds to `IctModel::sample_person`'s. Correlating these with the
//! per-person mean pitch error of an `eval` (predictions.csv) shows which surface a network
//! reads the pose from; that is how the narrow face was chosen (docs/experiments.md, "The head
//! frame fit").
//!
//! cargo run --release -p headpose-gen --example head_frame_fit -- ../shared/meshes/ict-facekit 1000 1030

use std::collections::BTreeSet;
use std::path::Path;

use glam::Vec3;
use headgen::head::person_seed;
use headgen::ict::{IctModel, align_rigidly};
use headgen::mesh::Material;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Small-angle rotation (degrees about x, y, z) a rigid fit of `subset` onto the neutral adds.
fn added_rotation(person: &[Vec3], neutral: &[Vec3], subset: &[u32]) -> Vec3 {
    // Carry three axis tips and the origin along (outside the subset) to read the rotation.
    let probes = [
        Vec3::ZERO,
        Vec3::X * 100.0,
        Vec3::Y * 100.0,
        Vec3::Z * 100.0,
    ];
    let mut v: Vec<Vec3> = person.iter().chain(&probes).copied().collect();
    let t: Vec<Vec3> = neutral.iter().chain(&probes).copied().collect();
    align_rigidly(&mut v, &t, subset);
    let n = v.len();
    let axis = |k: usize| (v[n - 3 + k] - v[n - 4]) / 100.0;
    let (x, y, z) = (axis(0), axis(1), axis(2));
    Vec3::new(y.z - z.y, z.x - x.z, x.y - y.x) * 0.5f32.to_degrees()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dir, lo, hi] = args.as_slice() else {
        return Err("usage: head_frame_fit ICT_FACEKIT_DIR START END".into());
    };
    let (lo, hi): (u32, u32) = (lo.parse()?, hi.parse()?);
    let m = IctModel::load(Path::new(dir))?;
    let skin: Vec<u32> = m
        .neutral
        .triangles
        .iter()
        .zip(&m.neutral.materials)
        .filter(|(_, mat)| **mat == Material::Skin)
        .flat_map(|(t, _)| *t)
        .collect::<BTreeSet<u32>>()
        .into_iter()
        .collect();
    let by_source = |last: u32| -> Vec<u32> {
        skin.iter()
            .copied()
            .filter(|&i| m.source_index[i as usize] <= last)
            .collect()
    };
    let regions = [
        ("narrow_face", by_source(6705)),
        ("face", by_source(9408)),
        ("skin", skin.clone()),
    ];
    print!("identity");
    for (name, _) in &regions {
        print!(",{name}_pitch,{name}_yaw,{name}_roll");
    }
    println!();
    for i in lo..hi {
        let mut rng = ChaCha8Rng::seed_from_u64(person_seed(i));
        let person = m.sample_person(&mut rng, 1.0);
        print!("{i}");
        for (_, subset) in &regions {
            let r = added_rotation(&person, &m.neutral.positions, subset);
            print!(",{:.3},{:.3},{:.3}", r.x, r.y, r.z);
        }
        println!();
    }
    Ok(())
}
