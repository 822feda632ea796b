//! `eval`'s report end to end: the manifest's `table3` column and the
//! paper manifest itself.

use super::{isocorr, repo, s, tmp};

#[test]
fn a_table3_category_in_the_manifest_gives_the_table3_section() {
    let d = tmp("table3");
    let manifest = d.join("m.csv");
    std::fs::write(
        &manifest,
        "name,group,source,target,ground_truth,bases,table3\n\
         c1-c4,creature,builtin:creature:1,builtin:creature:4,identity,40,within_animals\n\
         c2-c5,creature,builtin:creature:2,builtin:creature:5,none,40,\n",
    )
    .unwrap();
    let out = isocorr(&["eval", s(&manifest), "--out", s(&d.join("out")), "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let md = std::fs::read_to_string(d.join("out/summary.md")).unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| Within animals"))
        .unwrap_or_else(|| panic!("{md}"));
    assert!(row.contains("/ 1 / 1 |"), "one pair listed and run: {row}");
    assert!(!md.contains("| Within humans"), "{md}");
}

#[test]
fn an_unknown_table3_category_is_refused_with_its_line() {
    let d = tmp("table3-bad");
    let manifest = d.join("m.csv");
    std::fs::write(
        &manifest,
        "name,source,target,ground_truth,table3\nc,builtin:creature:1,builtin:creature:4,identity,within_cats\n",
    )
    .unwrap();
    let out = isocorr(&["eval", s(&manifest), "--out", s(&d.join("out")), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(
        err.contains("line 2") && err.contains("within_cats"),
        "{err}"
    );
}

#[test]
fn the_paper_manifest_parses_and_names_every_table_group() {
    // with an empty data folder every pair fails to load, but only after the
    // whole manifest parsed: the failures are per pair, not the manifest's
    let d = tmp("papercsv");
    let empty = d.join("no-data");
    std::fs::create_dir_all(&empty).unwrap();
    let manifest = repo().join("manifests/paper.csv");
    let out = isocorr(&[
        "eval",
        s(&manifest),
        "--out",
        s(&d.join("out")),
        "--data",
        s(&empty),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(
        err.contains("pair(s) failed"),
        "per-pair failures, not a manifest error: {err}"
    );
    let md = std::fs::read_to_string(d.join("out/summary.md")).unwrap();
    for heading in [
        "## jump_dance",
        "## dog_wolf",
        "## tosca_across_humans",
        "## Table 3",
    ] {
        assert!(md.contains(heading), "{heading} missing");
    }
    for row in ["| Across humans", "| Within humans", "| Within animals"] {
        assert!(md.contains(row), "{row} missing");
    }
}
