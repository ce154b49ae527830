//! `gen stats` end to end: the realism report of generated frames against the Biwi fixture
//! frames (skipped where `../shared` is absent) writes realism.json, realism.md and montage.png,
//! and a missing folder is a clear error.

mod common;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixtures() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/biwi/hpdb/11");
    dir.join("frame_00100_depth.bin").exists().then_some(dir)
}

/// `gen stats --real REAL --synthetic SYNTH [--out OUT]`.
fn stats(real: &Path, synth: &Path, out: Option<&Path>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gen"));
    c.arg("stats")
        .arg("--real")
        .arg(real)
        .arg("--synthetic")
        .arg(synth);
    if let Some(o) = out {
        c.arg("--out").arg(o);
    }
    c.output().expect("gen runs")
}

#[test]
fn stats_writes_the_report_the_table_and_the_montage() {
    let Some(real) = fixtures() else {
        eprintln!("skipped: no Biwi fixture frames in ../shared/fixtures");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let out = common::gen_run(3, &data, &["--distance", "900..915"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = tmp.path().join("report");
    let out = stats(&real, &data, Some(&report));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("on_table_share"), "{stdout}");

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("realism.json")).unwrap())
            .unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert!(rows.len() > 50, "{} rows", rows.len());
    assert_eq!(json["synthetic_frames"], 3);
    // Every value the sensor writes is on the OpenNI table.
    let on_table = rows.iter().find(|r| r["name"] == "on_table_share").unwrap();
    assert_eq!(on_table["synthetic"]["min"], 1.0);

    let md = std::fs::read_to_string(report.join("realism.md")).unwrap();
    let table_rows = md.lines().filter(|l| l.starts_with("| ")).count();
    assert_eq!(
        table_rows,
        rows.len() + 1,
        "header plus a row per statistic"
    );
    assert!(
        md.contains("| on_table_share | 1.000 | [1.000, 1.000] | 1.000 | 1.00 | ok |"),
        "{md}"
    );
    let totals = format!("{} ok, {} off", json["ok"], json["off"]);
    assert!(md.contains(&totals), "{md}");

    let png = std::fs::read(report.join("montage.png")).unwrap();
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
}

#[test]
fn stats_of_a_missing_folder_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("no-such-folder");
    let out = stats(&missing, &missing, None);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such-folder"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
