//! Replays the seeds (`fuzz/seeds/<target>/*`), every input the fuzzer kept
//! (`fuzz/corpus/<target>/*`) and every saved crash
//! (`fuzz/regressions/*`, and `fuzz/artifacts/<target>/*` where a local run left some) through
//! every parser, with the same invariants as the fuzz targets (`src/fuzz_checks.rs`).

use std::path::{Path, PathBuf};

use headpose_realdata::fuzz_checks;

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            files_under(&p, out);
        } else if p.is_file() {
            out.push(p);
        }
    }
}

#[test]
fn fuzz_corpus_replays_without_a_panic() {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let corpus = fuzz.join("corpus");
    assert!(
        corpus.is_dir(),
        "{} is missing: the corpus is part of the repository",
        corpus.display()
    );
    let mut files = Vec::new();
    for sub in ["seeds", "corpus", "regressions", "artifacts"] {
        files_under(&fuzz.join(sub), &mut files);
    }
    files.sort();
    let mut targets = std::collections::BTreeSet::new();
    for f in &files {
        if let Some(t) = f.parent().and_then(|p| p.file_name()) {
            targets.insert(t.to_string_lossy().into_owned());
        }
        let bytes = std::fs::read(f).unwrap();
        let result = std::panic::catch_unwind(|| fuzz_checks::all(&bytes));
        assert!(result.is_ok(), "{} breaks a parser invariant", f.display());
    }
    for t in [
        "depth_bin",
        "cal",
        "pose_txt",
        "pose_bin",
        "polhemus",
        "depth_png",
    ] {
        assert!(targets.contains(t), "no corpus for the {t} target");
    }
    eprintln!("replayed {} fuzz inputs", files.len());
}
