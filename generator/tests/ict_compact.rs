//! The compact ICT FaceKit model (`meshes/ict-facekit-compact.bin`, `--meshes default`): the same
//! persons and expressions as the OBJ folder within the quantisation (skipped with a message
//! where `../shared` is absent), byte-stable datasets, and clear errors for damaged files.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::Vec3;
use headgen::head::HeadSource;
use headgen::ict::IctModel;
use headgen::ict_compact::{self, CompactError, DEFAULT_STEP_MM};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Largest coordinate error of one offset: half the 0.01 mm step.
const OFFSET_BOUND_MM: f32 = 0.5 * DEFAULT_STEP_MM + 1e-5;
/// Largest vertex error of a sampled person with expressions. A person sums 60 identity offsets,
/// each off by up to half a step, with weights of about one: the errors add up like a random
/// walk (about 0.02 mm standard deviation). Measured 0.114 mm at most over persons 0-11 and
/// 1000-1003 (identity scale 1; neutral, two drawn expressions, and jawOpen, mouthSmile_L and
/// eyeBlink_R at full weight), 0.011 mm with `--step-mm 0.001`; the bound leaves room for
/// other platforms' rounding, not for a broken model.
const PERSON_BOUND_MM: f32 = 0.2;

fn shared_ict() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ict-facekit");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipped: {} is absent", dir.display());
        None
    }
}

fn max_err(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold(0f32, |e, (x, y)| e.max((*x - *y).abs().max_element()))
}

/// Every field equal, offsets within half a step.
fn assert_same_model(compact: &IctModel, folder: &IctModel) {
    assert_eq!(compact.neutral.positions, folder.neutral.positions);
    assert_eq!(compact.neutral.triangles, folder.neutral.triangles);
    assert_eq!(compact.neutral.materials, folder.neutral.materials);
    assert_eq!(compact.source_index, folder.source_index);
    assert_eq!(compact.rigid, folder.rigid);
    assert_eq!(compact.eyes, folder.eyes);
    assert_eq!(compact.identities.len(), folder.identities.len());
    let id_err = compact
        .identities
        .iter()
        .zip(&folder.identities)
        .map(|(a, b)| max_err(a, b))
        .fold(0f32, f32::max);
    assert!(
        id_err <= OFFSET_BOUND_MM,
        "identity offsets off by {id_err} mm"
    );
    assert_eq!(compact.expressions.len(), folder.expressions.len());
    let mut ex_err = 0f32;
    for ((na, a), (nb, b)) in compact.expressions.iter().zip(&folder.expressions) {
        assert_eq!(na, nb);
        assert_eq!(a.index, b.index, "{na}: moved vertices");
        ex_err = ex_err.max(max_err(&a.offset, &b.offset));
    }
    assert!(
        ex_err <= OFFSET_BOUND_MM,
        "expression offsets off by {ex_err} mm"
    );
    eprintln!("offsets: identities within {id_err:.5} mm, expressions within {ex_err:.5} mm");
}

#[test]
fn compact_persons_match_the_obj_folder() {
    let Some(dir) = shared_ict() else { return };
    let compact = ict_compact::embedded().expect("the embedded model");
    let folder = IctModel::load(&dir).expect("the shared ICT FaceKit");
    if compact.identities.len() != folder.identities.len() {
        eprintln!(
            "skipped: the committed model has {} identities, {} has {}",
            compact.identities.len(),
            dir.display(),
            folder.identities.len()
        );
        return;
    }
    assert_same_model(&compact, &folder);
    // Whole persons through the generator's own path: identity draw, alignment, expressions.
    let ids: Vec<u32> = (0..12).chain(1000..1004).collect();
    let mut worst = 0f32;
    for range in [0..12, 1000..1004] {
        let a = HeadSource::load("default", range.clone(), 1.0).unwrap();
        let b = HeadSource::load(dir.to_str().unwrap(), range.clone(), 1.0).unwrap();
        assert_eq!((&a.triangles, &a.materials), (&b.triangles, &b.materials));
        let m = a.ict_model().unwrap();
        let full: Vec<(usize, f32)> = ["jawOpen", "mouthSmile_L", "eyeBlink_R"]
            .iter()
            .map(|n| (m.expressions.iter().position(|(e, _)| e == n).unwrap(), 1.0))
            .collect();
        for i in range {
            let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
            let drawn = a.sample_expressions(&mut rng, &Default::default());
            let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
            assert_eq!(drawn, b.sample_expressions(&mut rng, &Default::default()));
            for ex in [&[][..], &drawn, &full] {
                let (mut va, mut vb) = (Vec::new(), Vec::new());
                a.vertices(i, ex, &mut va);
                b.vertices(i, ex, &mut vb);
                worst = worst.max(max_err(&va, &vb));
            }
        }
    }
    eprintln!(
        "largest vertex error over {} persons: {worst:.5} mm",
        ids.len()
    );
    assert!(worst <= PERSON_BOUND_MM, "vertices off by {worst} mm");
}

#[test]
fn pack_ict_rebuilds_the_committed_file() {
    let Some(dir) = shared_ict() else { return };
    let committed = ict_compact::embedded().unwrap();
    if committed.identities.len() != 60 {
        eprintln!("skipped: the committed model was not built from the 60 shared identities");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("compact.bin");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_gen"))
        .args(["pack-ict", "--ict"])
        .arg(&dir)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(String::from_utf8_lossy(&run.stdout).contains("60 identities, 57 expressions"));
    let bytes = std::fs::read(&out).unwrap();
    assert!(
        bytes == ict_compact::EMBEDDED,
        "gen pack-ict no longer writes meshes/ict-facekit-compact.bin: rebuild it"
    );
}

/// Every file under a folder, by relative path.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn the_default_model_gives_the_same_bytes_for_the_same_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    for d in [&a, &b] {
        let out = common::gen_run(4, d, &["--seed", "5"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (fa, fb) = (files(&a), files(&b));
    assert!(fa.len() >= 6, "{:?}", fa.keys());
    assert!(fa == fb, "two runs with seed 5 differ");
    // ICT persons with expressions, and config.json names the source.
    let labels = std::str::from_utf8(&fa["labels.jsonl"]).unwrap();
    for l in labels.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert!(v["mesh"].as_str().unwrap().starts_with("ict:"), "{l}");
        assert_eq!(v["expressions"].as_array().unwrap().len(), 2, "{l}");
    }
    assert_eq!(common::config(&a)["meshes"], "default");
    // The committed file given by path renders the same frames as the embedded copy.
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../meshes/ict-facekit-compact.bin");
    let out = common::gen_run(4, &c, &["--seed", "5", "--meshes", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fc = files(&c);
    for (k, v) in &fa {
        if k.ends_with(".png") {
            assert!(fc.get(k) == Some(v), "{k} differs");
        }
    }
}

#[test]
fn folders_begun_with_the_old_default_are_not_extended() {
    // Until the compact model, `default` meant the procedural head: such a folder (its
    // config.json without `model`) must not be extended with ICT persons.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    assert!(common::gen_run(2, &dir, &[]).status.success());
    let mut cfg = common::config(&dir);
    let model = cfg["model"].as_str().unwrap().to_string();
    assert!(model.starts_with("ict-compact-"), "{model}");
    cfg.as_object_mut().unwrap().remove("model");
    std::fs::write(dir.join("config.json"), cfg.to_string()).unwrap();
    let out = common::gen_run(4, &dir, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("different settings"),
        "{err}"
    );
    // The same model resumes (the file given by path is the embedded one).
    let dir = tmp.path().join("e");
    assert!(common::gen_run(2, &dir, &[]).status.success());
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../meshes/ict-facekit-compact.bin");
    let mut cfg = common::config(&dir);
    cfg["meshes"] = file.to_str().unwrap().into();
    std::fs::write(dir.join("config.json"), cfg.to_string()).unwrap();
    let out = common::gen_run(4, &dir, &["--meshes", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(common::config(&dir)["model"], model.as_str());
}

#[test]
fn damaged_compact_files_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let bytes = ict_compact::EMBEDDED;
    let cut = tmp.path().join("cut.bin");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let mut flipped = bytes.to_vec();
    let at = flipped.len() - 1000;
    flipped[at] ^= 0x40;
    let bad = tmp.path().join("flipped.bin");
    std::fs::write(&bad, &flipped).unwrap();
    assert!(matches!(
        ict_compact::load(&cut),
        Err(CompactError::Truncated { .. })
    ));
    assert!(matches!(
        ict_compact::load(&bad),
        Err(CompactError::Corrupt { .. })
    ));
    for (file, needle) in [(&cut, "truncated"), (&bad, "corrupt")] {
        let out = common::gen_run(
            2,
            &tmp.path().join("out"),
            &["--meshes", file.to_str().unwrap()],
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{err}");
        assert!(
            err.starts_with("error: loading head meshes")
                && err.contains(needle)
                && err.contains(file.file_name().unwrap().to_str().unwrap())
                && !err.contains("panicked"),
            "{err}"
        );
    }
}
