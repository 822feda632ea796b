//! `eval`'s report end to end: the manifest's `table3` column and the
//! paper manifest itself.

use super::{isocorr, json, repo, s, tmp};
use std::path::Path;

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

/// Vertices and faces of an OFF file written by `isocorr synth`.
fn read_off(path: &Path) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    assert_eq!(lines.next(), Some("OFF"));
    let counts: Vec<usize> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let nums = |l: &str| -> Vec<f64> { l.split_whitespace().map(|x| x.parse().unwrap()).collect() };
    let v: Vec<[f64; 3]> = (0..counts[0])
        .map(|_| {
            let p = nums(lines.next().unwrap());
            [p[0], p[1], p[2]]
        })
        .collect();
    let f: Vec<[u32; 3]> = (0..counts[1])
        .map(|_| {
            let p = nums(lines.next().unwrap());
            assert_eq!(p[0], 3.0);
            [p[1] as u32, p[2] as u32, p[3] as u32]
        })
        .collect();
    (v, f)
}

fn synth_creature(path: &Path, pose: u32) {
    let p = pose.to_string();
    let out = isocorr(&["synth", "creature", "--pose", &p, "--out", s(path)]);
    assert!(out.status.success());
}

/// The eval's "before" is the first start of the same run: a pair whose
/// single start flips (pose 1 against pose 4 seen in a mirror, the true map
/// being the creature's left/right symmetry) gives, in the default row's
/// `single_start`, exactly the measures of a `starts = 1` row, and the
/// summary counts it right after and wrong before.
#[test]
fn the_single_start_measures_of_a_default_run_equal_a_starts_1_run() {
    let d = tmp("single-start");
    let (a, b, rest) = (d.join("a.off"), d.join("b4.off"), d.join("rest.off"));
    synth_creature(&a, 1);
    synth_creature(&b, 4);
    synth_creature(&rest, 0);
    // pose 4 mirrored across the creature's plane of symmetry (y = 0),
    // faces reversed so that they still face outward
    let (v, f) = read_off(&b);
    let mut off = format!("OFF\n{} {} 0\n", v.len(), f.len());
    for p in &v {
        off += &format!("{} {} {}\n", p[0], -p[1], p[2]);
    }
    for t in &f {
        off += &format!("3 {} {} {}\n", t[0], t[2], t[1]);
    }
    let mirrored = d.join("b4-mirrored.off");
    std::fs::write(&mirrored, off).unwrap();
    // the symmetry from the rest pose: vertex i to the vertex nearest to i mirrored
    let (r, _) = read_off(&rest);
    let mut gt = String::new();
    for (i, p) in r.iter().enumerate() {
        let q = [p[0], -p[1], p[2]];
        let d2 = |x: &[f64; 3]| (0..3).map(|k| (x[k] - q[k]).powi(2)).sum::<f64>();
        let j = (0..r.len())
            .min_by(|&x, &y| d2(&r[x]).total_cmp(&d2(&r[y])))
            .unwrap();
        gt += &format!("{i} {j}\n");
    }
    std::fs::write(d.join("sym.txt"), gt).unwrap();
    let manifest = d.join("m.csv");
    std::fs::write(
        &manifest,
        "name,group,source,target,ground_truth,starts\n\
         many,mirror,a.off,b4-mirrored.off,sym.txt,\n\
         single,mirror,a.off,b4-mirrored.off,sym.txt,1\n",
    )
    .unwrap();
    let out = isocorr(&["eval", s(&manifest), "--out", s(&d.join("out")), "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let many = json(&d.join("out/pairs/many.json"));
    let single = json(&d.join("out/pairs/single.json"));
    assert_eq!(single["hypotheses"].as_array().unwrap().len(), 1);
    assert!(many["hypotheses"].as_array().unwrap().len() > 1);
    // every stage of the paper, every number, bit for bit (the single
    // start's maps are not refined or spread: the default run's refined
    // and dense maps come from its chosen start)
    for stage in [
        "initial_one_to_one",
        "one_to_one",
        "many_to_one",
        "spectral_baseline",
    ] {
        assert_eq!(
            many["single_start"]["measures"][stage], single["measures"][stage],
            "{stage}"
        );
        assert_eq!(
            single["single_start"]["measures"][stage], single["measures"][stage],
            "{stage}"
        );
    }
    assert!(many["single_start"]["measures"]["refined"].is_null());
    assert_eq!(
        many["single_start"]["start"],
        single["confidence"]["chosen_start"]
    );
    // not a vacuous comparison: the default chose another start, and fixed the flip
    let d_grd = |m: &serde_json::Value| m["many_to_one"]["D_grd_r"].as_f64().unwrap();
    let (before, after) = (d_grd(&single["measures"]), d_grd(&many["measures"]));
    assert!(
        before > 1.5,
        "the single start does not flip: {before:.2} r"
    );
    assert!(after <= 1.5, "the default flips: {after:.2} r");
    let md = std::fs::read_to_string(d.join("out/summary.md")).unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| mirror | "))
        .unwrap_or_else(|| panic!("{md}"));
    assert!(
        row.starts_with("| mirror | 2 / 2 | 0/2 (0 %) | 1/2 (50 %) | – |"),
        "{row}"
    );
    // summary.csv: the default row's single-start column is the starts = 1 row's D_grd
    let csv = std::fs::read_to_string(d.join("out/summary.csv")).unwrap();
    let mut lines = csv.lines();
    let cols: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| cols.iter().position(|c| *c == name).unwrap();
    let cell = |pair: &str, name: &str| -> String {
        csv.lines()
            .map(|l| l.split(',').collect::<Vec<_>>())
            .find(|c| c[0] == pair && c[2] == "many_to_one")
            .unwrap()[col(name)]
        .to_string()
    };
    assert_eq!(
        cell("many", "single_start_D_grd_r"),
        cell("single", "D_grd_r")
    );
    assert_ne!(cell("many", "D_grd_r"), cell("single", "D_grd_r"));
    assert_eq!(cell("single", "hypotheses"), "1");
    assert!(["confident", "ambiguous"].contains(&cell("many", "verdict").as_str()));
}

/// The report's `s` columns are the method's own time for the pair
/// (loading to dense map, as the dense table's and a peer's seconds are,
/// and as the paper's Table 1 seconds beside them): measuring the maps
/// against the ground truth is left out. Before, they were the pair's
/// `timings_ms.total`, the measures in it (cat0-cat2: 10.6 s, 3.7 s of
/// it the method).
#[test]
fn the_seconds_columns_are_the_method_s_own_time() {
    let d = tmp("report-seconds");
    let manifest = d.join("m.csv");
    std::fs::write(
        &manifest,
        "name,group,source,target,ground_truth,bases\n\
         c1-c4,creature,builtin:creature:1,builtin:creature:4,identity,40\n\
         t-c1-c4,table1,builtin:creature:1,builtin:creature:4,identity,80\n",
    )
    .unwrap();
    let out = d.join("out");
    let o = isocorr(&["eval", s(&manifest), "--out", s(&out), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let (mut method_all, mut total_all) = (0.0, 0.0);
    for name in ["c1-c4", "t-c1-c4"] {
        let t = &json(&out.join(format!("pairs/{name}.json")))["timings_ms"];
        let method: f64 = isocorr::harness::result::METHOD_STAGES
            .iter()
            .map(|k| t[*k].as_f64().unwrap_or(0.0))
            .sum::<f64>()
            / 1e3;
        let total = t["total"].as_f64().unwrap() / 1e3;
        assert!(
            total - method > 0.005,
            "{name}: the measures take no time to tell the two apart"
        );
        (method_all, total_all) = (method_all + method, total_all + total);
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("no row of {name}: {md}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        // the group table ends with `s`, Table 1 with `s | paper s`
        let secs = if name == "c1-c4" {
            cells[cells.len() - 2]
        } else {
            cells[cells.len() - 3]
        };
        assert_eq!(secs, format!("{method:.2}"), "{name}: {row}");
    }
    let all = md.lines().find(|l| l.contains("in all")).unwrap();
    assert!(
        all.contains(&format!("{method_all:.1} s of the method in all"))
            && all.contains(&format!("{total_all:.1} s with the measures")),
        "{all}"
    );
}
