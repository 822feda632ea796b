//! Shared helpers of the integration tests: the data folder and the list of
//! real meshes the tests loop over.
#![allow(dead_code)]

use std::path::PathBuf;

/// `ISOCORR_DATA`, or `../shared/data` beside the repository.
pub fn data_dir() -> PathBuf {
    match std::env::var_os("ISOCORR_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
    }
}

/// The path of a data file, or `None` with a visible message when the data
/// folder (or the file) is absent.
pub fn data_file(rel: &str) -> Option<PathBuf> {
    let p = data_dir().join(rel);
    if p.is_file() {
        Some(p)
    } else {
        eprintln!(
            "SKIPPED: real data {} not found (set ISOCORR_DATA)",
            p.display()
        );
        None
    }
}

/// One mesh per dataset, smallest to largest (4K to 52K vertices).
pub const REAL_MESHES: &[&str] = &[
    "tosca/wolf0.off",
    "faust/tr_reg_000.off",
    "pdance/pdance-001.obj",
    "horse_gallop/horse-gallop-0001.obj",
    "scape/mesh000.off",
    "pjump/pjump-001.obj",
    "tosca/centaur0.off",
    "tosca/cat0.off",
    "tosca/david0.off",
];
