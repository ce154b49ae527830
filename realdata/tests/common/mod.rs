//! Helpers shared by the integration tests.

use std::path::PathBuf;

/// `../shared/fixtures/biwi/fanelli_demo`, or `None` (with a message) where it is absent.
pub fn fixture_dir() -> Option<PathBuf> {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/biwi/fanelli_demo");
    if dir.join("depth.cal").is_file() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: Biwi fixtures not found at {} (the shared/ folder beside the repository is absent)",
            dir.display()
        );
        None
    }
}
