//! The Off reader and validation on arbitrary bytes: a mesh or an error, never a panic.
#![no_main]
use isocorr::mesh::io::{parse_bytes, Format};
use isocorr::mesh::{validate, LoadOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = parse_bytes(data, Format::Off) {
        let _ = validate(mesh, &LoadOptions::default());
    }
});
