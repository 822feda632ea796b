//! The layer rule of the crate docs: a module uses only the modules above
//! it in the crate's table (data flows one way). For the top layer the rule
//! holds in test code too: only `pipeline` itself, the `harness` above it
//! (which runs it per pair) and `lib.rs` (which declares it) may name
//! `pipeline`; every other module, its unit tests and `fuzzing` included,
//! builds what it needs from the layers below.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_module_below_pipeline_imports_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    assert!(files.len() > 10, "found only {files:?}");
    let mut offenders = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap().to_string_lossy().into_owned();
        if rel == "pipeline.rs" || rel == "lib.rs" || module_of(&rel) == "harness" {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if code.contains("pipeline::") || code.contains("use crate::pipeline") {
                offenders.push(format!("src/{rel}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        offenders.is_empty(),
        "modules below `pipeline` import it:\n{}",
        offenders.join("\n")
    );
}

/// The crate's layers, lowest first (the table in `lib.rs`). `synth` makes
/// test shapes from meshes and geometry; `pipeline`, the `harness` that runs
/// it over manifests, and `fuzzing` sit on top.
const LAYERS: &[&str] = &[
    "mesh",
    "geometry",
    "synth",
    "geodesic",
    "sampling",
    "distortion",
    "cost",
    "spectral",
    "assign",
    "em",
    "hypotheses",
    "refine",
    "dense",
    "eval",
    "pipeline",
    "harness",
    "fuzzing",
];

/// The module a source file belongs to: its first path component.
fn module_of(rel: &str) -> &str {
    rel.split(['/', '.']).next().unwrap()
}

#[test]
fn every_module_uses_only_the_layers_below_it_outside_tests() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let rank = |m: &str| LAYERS.iter().position(|l| *l == m);
    let mut offenders = Vec::new();
    for f in &files {
        let rel = f
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        if rel == "lib.rs" || rel.ends_with("tests.rs") || rel.contains("/testing") {
            continue;
        }
        let own = module_of(&rel);
        let own_rank =
            rank(own).unwrap_or_else(|| panic!("src/{rel}: module {own} is not in LAYERS"));
        let text = std::fs::read_to_string(f).unwrap();
        // production code only: unit tests may use test shapes from above
        let code_part = text.split("#[cfg(test)]").next().unwrap();
        for (n, line) in code_part.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            let mut rest = code;
            while let Some(k) = rest.find("crate::") {
                rest = &rest[k + "crate::".len()..];
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if let Some(r) = rank(&name) {
                    if r > own_rank {
                        offenders.push(format!(
                            "src/{rel}:{}: {own} uses {name}: {}",
                            n + 1,
                            line.trim()
                        ));
                    }
                }
            }
        }
    }
    assert!(
        offenders.is_empty(),
        "modules use higher layers:\n{}",
        offenders.join("\n")
    );
}
