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

/// The path of a data file, or `None` when it (or the data folder) is
/// absent. A skip is written straight to the terminal, past the test
/// harness's output capture, so that `cargo test` shows it beside the
/// test's `ok`. With `ISOCORR_REQUIRE_DATA=1` (CI sets it when the data
/// folder exists) a missing file fails the test instead.
pub fn data_file(rel: &str) -> Option<PathBuf> {
    let p = data_dir().join(rel);
    if p.is_file() {
        return Some(p);
    }
    let test = std::thread::current()
        .name()
        .unwrap_or("a data test")
        .to_string();
    if require_data() {
        panic!(
            "{test}: real data {} not found, and ISOCORR_REQUIRE_DATA=1 forbids skipping it",
            p.display()
        );
    }
    visible(&format!(
        "SKIPPED (needs real data) {test}: {} not found; set ISOCORR_DATA",
        p.display()
    ));
    None
}

/// `true` when `ISOCORR_REQUIRE_DATA` is set to `1`: a data test that finds
/// no data fails instead of skipping.
pub fn require_data() -> bool {
    std::env::var_os("ISOCORR_REQUIRE_DATA").is_some_and(|v| v == "1")
}

/// Write a line to the process's stderr itself. `eprintln!` inside a test
/// goes to the harness's capture buffer, which a passing test discards;
/// `io::stderr()` used through `Write` is not captured.
pub fn visible(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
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
