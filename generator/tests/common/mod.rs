//! Helpers shared by the `gen` end-to-end tests of this package.

// Each test crate compiles its own copy and uses a subset.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// `gen --count COUNT --out DIR` of this package's binary, quiet, one thread, no hair (fast),
/// plus `args`.
pub fn gen_run(count: u32, dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gen"))
        .args([
            "--count",
            &count.to_string(),
            "--quiet",
            "--threads",
            "1",
            "--no-hair",
        ])
        .arg("--out")
        .arg(dir)
        .args(args)
        .output()
        .expect("gen runs")
}

/// The folder's `config.json`.
pub fn config(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap()).unwrap()
}
