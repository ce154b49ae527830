//! Times `frame_stats` and its parts on a Biwi fixture frame:
//! `cargo run --release -p headpose-realism --example profile_stats -- DEPTH.bin CX CY CZ`.
use std::time::Instant;

use glam::DVec3;
use headpose_core::Intrinsics;
use headpose_realism::morph::disk_rects;
use headpose_realism::stats::{person_mask, valid_mask};

/// Prints the minimum over `n` runs (the cost without other load on the machine).
fn time<T>(name: &str, n: usize, mut f: impl FnMut() -> T) {
    let mut best = f64::INFINITY;
    for _ in 0..n {
        let t = Instant::now();
        std::hint::black_box(f());
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
    }
    println!("{name:>20}: {best:8.3} ms (min of {n})");
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let d = headpose_realdata::biwi::read_depth_bin(&a[1]).expect("read depth.bin");
    let c = DVec3::new(
        a[2].parse().unwrap(),
        a[3].parse().unwrap(),
        a[4].parse().unwrap(),
    );
    let k = Intrinsics::KINECT_V1;
    let n = 300;
    let v = valid_mask(&d);
    let p = person_mask(&v);
    time("frame_stats", n, || {
        headpose_realism::frame_stats(&d, &k, c)
    });
    time("valid_mask", n, || valid_mask(&d));
    time("person_mask", n, || person_mask(&v));
    time("fill_holes", n, || p.fill_holes());
    time("components8", n, || p.components8());
    time("perimeter", n, || p.perimeter());
    let disk = disk_rects(3);
    time("open+close disk", n, || p.open_close(&disk));
    time("and", n, || v.and(&p));
}
