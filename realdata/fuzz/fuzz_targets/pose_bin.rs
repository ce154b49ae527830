#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| headpose_realdata::fuzz_checks::pose_bin(data));
