//! The invariants the fuzz targets check, shared with the corpus regression test
//! (`tests/corpus.rs`) so that every input the fuzzer ever kept is replayed by `cargo test`.
//!
//! Each function feeds `bytes` to one parser and panics only if an invariant breaks: the parser
//! itself must never panic, and whatever it accepts must survive a write -> read round trip.

use std::path::Path;

use crate::biwi::{
    parse_cal, parse_depth_bin, parse_pose_bin, parse_pose_txt, write_cal, write_depth_bin,
    write_pose_bin, write_pose_txt,
};
use crate::ict3dhp::{decode_depth_png, parse_polhemus, write_polhemus};

fn p() -> &'static Path {
    Path::new("fuzz-input")
}

/// `depth.bin`: decode; an accepted image re-encodes canonically and decodes to itself.
pub fn depth_bin(bytes: &[u8]) {
    if let Ok(img) = parse_depth_bin(bytes, p()) {
        assert_eq!(img.data.len(), img.width as usize * img.height as usize);
        let again = write_depth_bin(&img);
        let back = parse_depth_bin(&again, p()).expect("re-encoded depth.bin must decode");
        assert_eq!(back, img);
        // Canonical: encoding what was decoded gives the same bytes again.
        assert_eq!(write_depth_bin(&back), again);
    }
}

/// `.cal`: parse text; an accepted calibration writes and reads back to itself.
pub fn cal(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    if let Ok(c) = parse_cal(text, p()) {
        let back = parse_cal(&write_cal(&c), p()).expect("written .cal must parse");
        assert_eq!(back, c);
    }
}

/// `pose.txt`: parse text; an accepted pose writes and reads back to itself.
pub fn pose_txt(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    if let Ok(pose) = parse_pose_txt(text, p()) {
        let back =
            parse_pose_txt(&write_pose_txt(&pose), p()).expect("written pose.txt must parse");
        assert_eq!(back, pose);
    }
}

/// `pose.bin`: parse; an accepted record writes back to the same 24 bytes.
pub fn pose_bin(bytes: &[u8]) {
    if let Ok((c, e)) = parse_pose_bin(bytes, p()) {
        let again = write_pose_bin(c, e);
        assert_eq!(
            parse_pose_bin(&again, p()).expect("written pose.bin must parse"),
            (c, e)
        );
        assert_eq!(again, bytes);
    }
}

/// `polhemusNorm.csv`: parse text; accepted records write and read back to themselves.
pub fn polhemus(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    if let Ok(r) = parse_polhemus(text, p()) {
        let back = parse_polhemus(&write_polhemus(&r), p()).expect("written csv must parse");
        assert_eq!(back, r);
    }
}

/// ICT-3DHP depth PNG (and Biwi head-mask PNG): decode; an accepted image is consistent with
/// its header.
pub fn depth_png(bytes: &[u8]) {
    if let Ok((w, h, mask)) = crate::biwi::decode_mask_png(bytes, p()) {
        assert_eq!(mask.len(), w as usize * h as usize);
    }
    if let Ok((img, fmt)) = decode_depth_png(bytes, p()) {
        assert_eq!((img.width, img.height), (fmt.width, fmt.height));
        assert_eq!(img.data.len(), img.width as usize * img.height as usize);
    }
}

/// Every parser on the same bytes.
pub fn all(bytes: &[u8]) {
    depth_bin(bytes);
    cal(bytes);
    pose_txt(bytes);
    pose_bin(bytes);
    polhemus(bytes);
    depth_png(bytes);
}
