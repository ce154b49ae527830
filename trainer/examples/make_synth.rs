//! Write a small analytic dataset (ellipsoid heads) for smoke runs before `gen` exists:
//! `cargo run --release -p headpose-train --example make_synth -- DIR FRAMES IDENTITIES [SEED]`.

use headpose_train::synth::{SynthSpec, write_dataset};

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.len() < 3 {
        anyhow::bail!("usage: make_synth DIR FRAMES IDENTITIES [SEED]");
    }
    let dir = std::path::PathBuf::from(&a[0]);
    std::fs::create_dir_all(&dir)?;
    let spec = SynthSpec {
        frames: a[1].parse()?,
        identities: a[2].parse()?,
        seed: a.get(3).map(|s| s.parse()).transpose()?.unwrap_or(1),
        ..Default::default()
    };
    let labels = write_dataset(&dir, &spec)?;
    println!("{} frames in {}", labels.len(), dir.display());
    Ok(())
}
