//! The Kinect v1 disparity-to-depth table (OpenNI, PS1080 firmware constants), defined once for
//! the sensor model and the realism statistics (kinect.md 1.2).
//!
//! OpenNI turns the 11-bit raw shift `k` into millimetres with `z = floor(C / (DOFF - k))`; with
//! these exact constants the closed form reproduces the OpenNI table at every `k`, and every
//! valid pixel of the real Biwi frames lies on it.

use std::sync::OnceLock;

/// `C = 8 * 75 mm * 575.82 px` in the closed form.
pub const C: f64 = 345_489.449_741_721_56;
/// `DOFF = 4 (7.5 / ZPPS + 200 + 0.375)`.
pub const DOFF: f64 = 1_089.407_874_784_768;

/// Depth (mm) of raw shift `k` on the OpenNI table, `None` outside `1 <= k < 2047` or
/// `0 < z < 10000`.
pub fn openni_depth(k: u16) -> Option<u16> {
    if !(1..2047).contains(&k) {
        return None;
    }
    let z = (C / (DOFF - k as f64)).floor();
    (z > 0.0 && z < 10000.0).then_some(z as u16)
}

/// Real-valued raw shift of a depth (mm): the inverse of the table before rounding.
pub fn raw_shift(z_mm: f64) -> f64 {
    DOFF - C / z_mm
}

/// For each depth 0..10000 mm, the smallest raw shift `k` producing it, or 0 (a look-up table
/// for statistics over many pixels).
pub fn shift_table() -> &'static [u16] {
    static TABLE: OnceLock<Vec<u16>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = vec![0u16; 10000];
        for k in (1..2047u16).rev() {
            if let Some(z) = openni_depth(k) {
                t[z as usize] = k;
            }
        }
        t
    })
}

/// The smallest raw shift whose OpenNI depth is `z` mm, `None` if `z` is not on the table.
pub fn openni_shift(z: u16) -> Option<u16> {
    shift_table().get(z as usize).copied().filter(|&k| k != 0)
}

/// Whether `z` mm is a value of the OpenNI table.
pub fn on_openni_table(z: u16) -> bool {
    openni_shift(z).is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_facts_of_kinect_md() {
        let values: std::collections::BTreeSet<u16> = (1..2047).filter_map(openni_depth).collect();
        assert_eq!(values.len(), 824);
        assert_eq!(values.first(), Some(&317));
        assert_eq!(values.last(), Some(&9757));
        assert_eq!(values.range(700..=1300).count(), 228);
        assert_eq!(openni_depth(674), Some(831));
        assert_eq!(openni_depth(754), Some(1030));
        for z in values {
            let k = openni_shift(z).unwrap();
            assert_eq!(openni_depth(k), Some(z));
            // Above 600 mm a step is over 1 mm: k is the first integer at or above z's real shift.
            if z > 600 {
                let gap = k as f64 - raw_shift(z as f64);
                assert!(gap > -1e-9 && gap < 1.0, "z {z}: k {k}, gap {gap}");
            }
        }
    }
}
