//! Helpers for the end-to-end tests in `tests/`: locating the workspace's binaries and running
//! them. `cargo test --workspace` builds every binary before any test runs.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Path of a workspace binary built for the current profile (target/<profile>/<name>).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    if !path.exists() {
        build_binaries(dir);
    }
    assert!(
        path.exists(),
        "{} is missing: run the suite with `cargo test --workspace`, which builds every binary",
        path.display()
    );
    path
}

/// When only this package's tests were built (`cargo test -p headpose-tests`), build the
/// workspace binaries once, into the same target folder and profile.
fn build_binaries(profile_dir: &std::path::Path) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let target = profile_dir.parent().expect("target dir");
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--workspace", "--bins"])
            .env("CARGO_TARGET_DIR", target);
        if profile_dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        eprintln!("building the workspace binaries for the end-to-end tests: {cmd:?}");
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "cargo build --workspace --bins failed");
    });
}

/// Run a binary with arguments, returning its output (never panics on a non-zero exit).
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(bin(name)).args(args).output().expect("spawn")
}

/// Run and require success, returning stdout.
pub fn ok(name: &str, args: &[&str]) -> String {
    let out = run(name, args);
    assert!(
        out.status.success(),
        "{name} {args:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Run and require a clean failure: non-zero exit, an `error:` message, no panic.
pub fn fails(name: &str, args: &[&str]) -> String {
    let out = run(name, args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{name} {args:?} should have failed");
    assert!(!err.contains("panicked"), "{name} {args:?} panicked: {err}");
    assert!(
        err.to_lowercase().contains("error"),
        "{name} {args:?}: no error message: {err}"
    );
    err
}

/// The read-only shared folder beside the checkout, if present.
pub fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared");
    p.is_dir().then_some(p)
}
