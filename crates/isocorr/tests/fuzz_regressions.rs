//! Replays the fuzz corpus seeds and every crash reproducer kept in
//! `fuzz/regressions/` through the same checks as the fuzz targets, so a
//! bug found once by fuzzing stays fixed.

use isocorr::fuzzing::{check_load_and_prepare, check_reader};
use isocorr::mesh::io::Format;
use std::path::PathBuf;

#[test]
fn corpus_and_regressions_replay_without_panic() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let mut replayed = 0;
    for dir in ["corpus", "regressions"] {
        for (target, run) in [
            (
                "off",
                (|d: &[u8]| check_reader(Format::Off, d)) as fn(&[u8]),
            ),
            ("obj", |d| check_reader(Format::Obj, d)),
            ("ply", |d| check_reader(Format::Ply, d)),
            ("load_and_prepare", check_load_and_prepare),
        ] {
            let Ok(entries) = std::fs::read_dir(root.join(dir).join(target)) else {
                continue;
            };
            let mut files: Vec<PathBuf> = entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .collect();
            files.sort();
            for f in files {
                let data = std::fs::read(&f).unwrap();
                let ok = std::panic::catch_unwind(|| run(&data));
                assert!(ok.is_ok(), "{} panics", f.display());
                replayed += 1;
            }
        }
    }
    assert!(
        replayed >= 6,
        "the seed corpus is missing ({replayed} files)"
    );
}
