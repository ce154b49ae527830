//! Biwi's head frame against ours, from Biwi's own template of subject F01
//! (`../shared/fixtures/biwi/hpdb/01.obj`): the template lands on the real frames' depth at their
//! labels, and the map between the frames that `headpose_core` uses is what fitting the ICT narrow
//! face into the template measures. Skipped with a message where `../shared` is absent.

use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3, Vec3};
use headgen::head_fit::{FitOptions, fit_frame, initial_guess};
use headgen::ict::IctModel;
use headgen::mesh::Mesh;
use headgen::raster::{Culling, RenderTarget, rasterize};
use headpose_core::pose::{geodesic_deg, rotation_vector_deg};
use headpose_core::{HeadPose, biwi_head_frame};
use headpose_realdata::biwi::BiwiDataset;

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared");
    if p.join("fixtures/biwi/hpdb/01.obj").exists() {
        Some(p)
    } else {
        eprintln!("skipped: ../shared/fixtures/biwi/hpdb is absent");
        None
    }
}

fn ict(shared: &Path) -> IctModel {
    static ICT: std::sync::OnceLock<IctModel> = std::sync::OnceLock::new();
    ICT.get_or_init(|| IctModel::load(&shared.join("meshes/ict-facekit")).unwrap())
        .clone()
}

/// Median |rendered - real| depth (mm) over the pixels where both have depth and lie within
/// 40 mm of each other (hair, shoulders and the template's neck cut are not the face).
fn median_depth_gap(
    mesh: &Mesh,
    pose: &HeadPose,
    frame: &headpose_realdata::biwi::BiwiFrame,
) -> f64 {
    let depth = frame.load_depth().unwrap();
    let k = frame.intrinsics;
    let verts: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|p| pose.head_to_camera(p.as_dvec3()).as_vec3())
        .collect();
    let mut target = RenderTarget::new(k.width, k.height);
    rasterize(&verts, &mesh.triangles, &k, Culling::None, &mut target);
    let rendered = target.depth_mm();
    let mut gaps: Vec<f64> = rendered
        .iter()
        .zip(&depth.data)
        .filter(|(r, d)| **r > 0.0 && **d > 0)
        .map(|(r, d)| (*r as f64 - *d as f64).abs())
        .filter(|g| *g < 40.0)
        .collect();
    assert!(gaps.len() > 2000, "only {} overlapping pixels", gaps.len());
    gaps.sort_by(f64::total_cmp);
    gaps[gaps.len() / 2]
}

#[test]
fn the_template_rendered_at_the_labels_lands_on_the_real_depth() {
    let Some(sh) = shared() else { return };
    let template = Mesh::load_file_coordinates(&sh.join("fixtures/biwi/hpdb/01.obj")).unwrap();
    let ds = BiwiDataset::open(sh.join("fixtures/biwi/hpdb/01")).unwrap();
    assert_eq!(ds.len(), 4);
    for f in ds.frames() {
        let at_label = median_depth_gap(&template, &f.pose, f);
        // The transposed matrix (the other reading of pose.txt) must not fit: the test can fail.
        let transposed = HeadPose {
            rotation: f.pose.rotation.transpose(),
            center: f.pose.center,
        };
        let wrong = median_depth_gap(&template, &transposed, f);
        eprintln!(
            "01/{:05}: median |dz| {at_label:.2} mm (transposed {wrong:.2})",
            f.frame
        );
        assert!(
            at_label < 4.5,
            "frame {}: median |dz| {at_label:.2} mm",
            f.frame
        );
        assert!(
            wrong > at_label + 1.0,
            "frame {}: {wrong:.2} vs {at_label:.2}",
            f.frame
        );
    }
}

#[test]
fn the_biwi_frame_in_use_is_the_one_the_template_fit_measures() {
    let Some(sh) = shared() else { return };
    let template = Mesh::load_file_coordinates(&sh.join("fixtures/biwi/hpdb/01.obj")).unwrap();
    let ict = ict(&sh);
    let opts = FitOptions {
        initial: initial_guess(&template, &ict),
        ..FitOptions::default()
    };
    let fit = fit_frame(&template, &ict, &opts);
    eprintln!("{}", fit.describe());
    let used = biwi_head_frame();
    let turn = geodesic_deg(&fit.rotation, &used.rotation);
    let moved = (fit.offset - used.offset).length();
    assert!(
        fit.median_mm < 2.5 && fit.matched > 0.6,
        "{}",
        fit.describe()
    );
    assert!(
        turn < 0.2,
        "the fit turns {turn:.3} degrees from the constant"
    );
    assert!(moved < 0.5, "the fit moves {moved:.3} mm from the constant");
}

#[test]
fn the_fit_recovers_a_known_placement_of_the_neutral_face() {
    let Some(sh) = shared() else { return };
    let ict = ict(&sh);
    // The neutral itself, turned and moved: p_mesh = r p_ours + t.
    let r = DMat3::from_rotation_y(4f64.to_radians())
        * DMat3::from_rotation_x((-3f64).to_radians())
        * DMat3::from_rotation_z(2f64.to_radians());
    let t = DVec3::new(3.0, -40.0, -10.0);
    let mut mesh = ict.neutral.clone();
    for p in &mut mesh.positions {
        *p = (r * p.as_dvec3() + t).as_vec3();
    }
    let opts = FitOptions {
        initial: initial_guess(&mesh, &ict),
        identity: false,
        ..FitOptions::default()
    };
    let fit = fit_frame(&mesh, &ict, &opts);
    let turn = geodesic_deg(&fit.rotation, &r.transpose());
    let moved = (fit.offset + r.transpose() * t).length();
    assert!(
        turn < 0.05 && moved < 0.1,
        "turn {turn:.4} deg ({:?}), offset error {moved:.4} mm\n{}",
        rotation_vector_deg(&fit.rotation),
        fit.describe()
    );
}
