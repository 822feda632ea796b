//! The OBJ reader and validation on arbitrary bytes: a mesh or an error, never a panic.
#![no_main]
use isocorr::mesh::io::Format;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| isocorr::fuzzing::check_reader(Format::Obj, data));
