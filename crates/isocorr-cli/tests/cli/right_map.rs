//! Issue 10 end to end: faces oriented on load and named in a warning, the
//! confidence report and the result map in result.json, `--allow-reflection`
//! recorded, and the same report for one and two threads.

use super::{isocorr, s, tmp};
use std::path::Path;

/// Write pose `pose` of the creature as OFF, every third face reversed when
/// `scramble`.
fn creature_off(path: &Path, pose: u32, scramble: bool) {
    assert!(isocorr(&[
        "synth",
        "creature",
        "--pose",
        &pose.to_string(),
        "--out",
        s(path)
    ])
    .status
    .success());
    if !scramble {
        return;
    }
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut k = 0;
    for l in lines.iter_mut() {
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() == 4 && f[0] == "3" {
            if k % 3 == 1 {
                *l = format!("3 {} {} {}", f[1], f[3], f[2]);
            }
            k += 1;
        }
    }
    assert!(k > 1000, "faces found: {k}");
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

/// `isocorr match a b --out res` on the creature's usual options (the
/// steering tests' argument list), expected to succeed.
fn run_match(a: &Path, b: &Path, res: &Path, extra: &[&str]) -> serde_json::Value {
    super::steering::run_ok(&super::steering::match_args(a, b, res, extra))
}

#[test]
fn inconsistent_face_orientation_is_repaired_and_named() {
    let d = tmp("reorient");
    let (clean, scrambled, target) = (d.join("a.off"), d.join("a-bad.off"), d.join("b.off"));
    creature_off(&clean, 1, false);
    creature_off(&scrambled, 1, true);
    creature_off(&target, 4, false);
    let good = run_match(&clean, &target, &d.join("good.json"), &[]);
    let bad = run_match(&scrambled, &target, &d.join("bad.json"), &[]);
    let warnings: Vec<&str> = bad["source"]["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert!(
        warnings.iter().any(|w| w.contains("face(s) reversed")),
        "{warnings:?}"
    );
    // the stale "normals may point both ways" warning is gone
    assert!(
        !warnings.iter().any(|w| w.contains("inconsistent")),
        "{warnings:?}"
    );
    assert!(good["source"]["warnings"].as_array().unwrap().is_empty());
    // and result.json's orientation record says what the loader repaired
    let on_load = |v: &serde_json::Value, side: &str| {
        v["orientation"]["faces_reversed_on_load"][side]
            .as_u64()
            .unwrap()
    };
    assert!(on_load(&bad, "source") > 0);
    assert_eq!(on_load(&bad, "target"), 0);
    assert_eq!(on_load(&good, "source"), 0);
    // repaired, the scrambled mesh gives the clean mesh's answer
    assert_eq!(bad["confidence"], good["confidence"]);
    assert_eq!(bad["maps"], good["maps"]);
}

#[test]
fn the_report_names_the_result_map_and_is_the_same_for_one_and_two_threads() {
    let d = tmp("report-threads");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    creature_off(&a, 2, false);
    creature_off(&b, 5, false);
    let csv = d.join("m.csv");
    let one = run_match(
        &a,
        &b,
        &d.join("one.json"),
        &["--threads", "1", "--csv", s(&csv)],
    );
    let two = run_match(&a, &b, &d.join("two.json"), &["--threads", "2"]);
    for key in [
        "confidence",
        "hypotheses",
        "maps",
        "result_map",
        "orientation",
    ] {
        assert!(!one[key].is_null(), "{key} missing");
        assert_eq!(one[key], two[key], "{key} differs between 1 and 2 threads");
    }
    let c = &one["confidence"];
    for key in [
        "hypotheses",
        "chosen",
        "D_iso_r",
        "handedness",
        "runner_up",
        "verdict",
        "reason",
    ] {
        assert!(c.get(key).is_some(), "confidence.{key} missing");
    }
    assert!(c["handedness"].as_f64().unwrap() > 0.5);
    assert_eq!(
        c["base_margins_r"].as_array().unwrap().len(),
        one["source"]["bases"].as_array().unwrap().len()
    );
    // the CSV is the result map
    let map = one["result_map"].as_str().unwrap();
    let pairs = one["maps"][map].as_array().unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(lines.len(), pairs.len());
    for (l, p) in lines.iter().zip(pairs) {
        assert_eq!(*l, format!("{},{}", p[0], p[1]));
    }
    assert_eq!(one["options"]["hypotheses"]["allow_reflection"], false);
    let refl = run_match(&a, &b, &d.join("refl.json"), &["--allow-reflection"]);
    assert_eq!(refl["options"]["hypotheses"]["allow_reflection"], true);
}

/// The summary tells a user when a vertex-level judge (docs/right-map.md)
/// replaced the choice: TOSCA horse14 → horse17, whose hind legs the
/// paper's objective alone would leave swapped; since session 9 the
/// near-tie judge takes the right map from the hypotheses, and the part
/// swap, asked after it, is named as judged and not taken. Skips visibly
/// without the data.
#[test]
fn the_summary_names_a_judge_that_replaced_the_choice() {
    let (Some(a), Some(b)) = (
        super::common::data_file("tosca/horse14.off"),
        super::common::data_file("tosca/horse17.off"),
    ) else {
        return;
    };
    let d = tmp("part-swap-summary");
    let res = d.join("r.json");
    let out = isocorr(&["match", s(&a), s(&b), "--out", s(&res)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&res).unwrap()).unwrap();
    let nt = &v["confidence"]["near_ties"];
    assert_eq!(nt["replaced"], true, "near_ties: {nt}");
    let line = |name: &str| {
        text.lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap_or_else(|| panic!("no {name} line in the summary:\n{text}"))
            .to_string()
    };
    let near = line("near ties");
    assert!(near.contains("REPLACED the choice"), "{near}");
    assert!(near.contains(nt["reason"].as_str().unwrap()), "{near}");
    let ps = &v["confidence"]["part_swap"];
    let swap = line("part swap");
    assert!(swap.contains(ps["reason"].as_str().unwrap()), "{swap}");
    // the reason of the verdict says the vertex level decided
    let reason = v["confidence"]["reason"].as_str().unwrap();
    assert!(reason.contains("at vertex level"), "{reason}");
}
