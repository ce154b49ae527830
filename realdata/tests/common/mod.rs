//! Helpers shared by the integration tests.

use std::path::PathBuf;

/// `../shared/fixtures/biwi/hpdb`, or `None` (with a message) where it is absent.
pub fn hpdb_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/biwi/hpdb");
    if dir.join("11/depth.cal").is_file() && dir.join("01/depth.cal").is_file() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: Biwi fixtures not found at {} (the shared/ folder beside the repository is absent)",
            dir.display()
        );
        None
    }
}

/// `../shared/fixtures/biwi/hpdb/11` (person M05, three frames with official pose.bin and
/// pose.txt), or `None` (with a message) where it is absent.
pub fn fixture_dir() -> Option<PathBuf> {
    hpdb_dir().map(|d| d.join("11"))
}
