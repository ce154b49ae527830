//! Writing files so that a reader never sees half of one: every output goes to a temporary name
//! beside its final path and is renamed into place once complete (a rename within one folder is
//! atomic on the file systems this runs on).

use std::path::{Path, PathBuf};

/// The temporary name [`write_atomic`] writes `path` under: `path` with `.tmp` appended to its
/// extension, in the same folder.
pub fn temporary_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Write `bytes` to `path` through [`temporary_name`] and a rename: `path` holds either its old
/// content or all of the new.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temporary_name(path);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_through_a_temporary_name_and_leaves_none_behind() {
        let dir = std::env::temp_dir().join(format!("headpose-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        assert_eq!(temporary_name(&p), dir.join("a.json.tmp"));
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(!temporary_name(&p).exists());
        assert!(write_atomic(&dir.join("missing/x.json"), b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
