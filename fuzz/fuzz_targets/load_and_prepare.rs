//! The whole load-and-validate path, then preparation and sampling (see
//! `isocorr::fuzzing::check_load_and_prepare`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| isocorr::fuzzing::check_load_and_prepare(data));
