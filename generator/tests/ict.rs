//! The ICT FaceKit loader on `../shared/meshes/ict-facekit` (skipped with a message where absent).

use std::path::PathBuf;

use headgen::ict::IctModel;
use headgen::mesh::Material;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn model() -> Option<IctModel> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ict-facekit");
    if !dir.is_dir() {
        eprintln!("skipped: {} is absent", dir.display());
        return None;
    }
    Some(IctModel::load(&dir).expect("load the shared ICT FaceKit"))
}

#[test]
fn loads_the_outer_surface_only() {
    let Some(m) = model() else { return };
    let mesh = &m.neutral;
    // Faces 0-14033 and 21496-24691: 17,230 faces, mostly quads split in two.
    let quads_and_tris = 14034 + (24691 - 21496 + 1);
    assert!(mesh.triangles.len() > quads_and_tris && mesh.triangles.len() < 2 * quads_and_tris);
    assert!(
        (30_000..36_000).contains(&mesh.triangles.len()),
        "{}",
        mesh.triangles.len()
    );
    mesh.validate(std::path::Path::new("ict")).unwrap();
    // Kept vertices: face..eye sockets (0-14061) and eyeballs (21451-24590).
    assert_eq!(mesh.positions.len(), 14062 + (24590 - 21451 + 1));
    let eyes = mesh
        .materials
        .iter()
        .filter(|&&m| m == Material::Eye)
        .count();
    // 3,196 eyeball faces, quads split in two except a few triangles.
    assert!(
        eyes > 3196 + 3000 && eyes <= 2 * 3196,
        "{eyes} eye triangles"
    );
    assert_eq!(m.identities.len(), 60);
    assert_eq!(m.expressions.len(), 57);
    // Head frame: eye midpoint at the origin, nose tip (vertex 4857) 46 mm in front (-z), below (+y).
    let nose = mesh.positions[m.kept_vertex(4857).expect("nose tip is kept")];
    assert!(
        nose.x.abs() < 0.1 && (nose.z + 46.3).abs() < 0.5 && (nose.y - 32.0).abs() < 1.0,
        "{nose}"
    );
    let top = mesh
        .positions
        .iter()
        .map(|p| p.y)
        .fold(f32::INFINITY, f32::min);
    assert!((top + 108.8).abs() < 1.0, "top of the skull at y = {top}");
}

#[test]
fn people_and_expressions_differ_and_obey_the_arkit_rule() {
    let Some(m) = model() else { return };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let a = m.sample_person(&mut rng, 1.0);
    let b = m.sample_person(&mut rng, 1.0);
    let max_diff = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0f32, f32::max);
    assert!(
        max_diff > 5.0 && max_diff < 150.0,
        "two people differ by up to {max_diff} mm"
    );
    let close = m
        .expressions
        .iter()
        .position(|(n, _)| n == "mouthClose")
        .unwrap();
    let jaw = m
        .expressions
        .iter()
        .position(|(n, _)| n == "jawOpen")
        .unwrap();
    for _ in 0..500 {
        let e = m.sample_expressions(&mut rng, 6, 1.0);
        let w = |j| e.iter().find(|(i, _)| *i == j).map_or(0.0, |(_, w)| *w);
        assert!(w(close) <= w(jaw) + 1e-6);
    }
    // jawOpen moves the chin down by centimetres.
    let mut v = m.neutral.positions.clone();
    m.apply_expressions(&mut v, &[(jaw, 1.0)]);
    let moved = v
        .iter()
        .zip(&m.neutral.positions)
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0f32, f32::max);
    assert!(moved > 20.0, "jawOpen moves vertices by {moved} mm");
}

#[test]
fn sampled_people_share_the_neutral_head_frame() {
    let Some(m) = model() else { return };
    // The head frame is fitted on the narrow face: all 6,706 of its vertices, nothing else.
    assert_eq!(m.rigid.len(), 6706, "{} rigid vertices", m.rigid.len());
    assert!(m.rigid.iter().all(|&i| m.source_index[i as usize] <= 6705));
    let centroid = |v: &[glam::Vec3], idx: &[u32]| {
        idx.iter().map(|&i| v[i as usize]).sum::<glam::Vec3>() / idx.len() as f32
    };
    let eyes_neutral = centroid(&m.neutral.positions, &m.eyes);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..5 {
        let person = m.sample_person(&mut rng, 1.0);
        // Aligned: a second rigid fit onto the neutral finds nothing to rotate, so it only
        // moves the person by the (small) translation between the rigid and eye anchors.
        let mut again = person.clone();
        headgen::ict::align_rigidly(&mut again, &m.neutral.positions, &m.rigid);
        let shift = again[0] - person[0];
        let worst = again
            .iter()
            .zip(&person)
            .map(|(a, p)| (*a - *p - shift).length())
            .fold(0f32, f32::max);
        assert!(worst < 0.01, "a second fit still rotates by {worst} mm");
        // And the eyes are where the neutral's are: the head-frame origin.
        let d = (centroid(&person, &m.eyes) - eyes_neutral).length();
        assert!(d < 1e-3, "eye centroid off by {d} mm");
    }
}
