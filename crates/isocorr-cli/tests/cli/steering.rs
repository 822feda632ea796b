//! Issue 10 item 4 end to end: `--anchors` held fixed and recorded,
//! `--init` refining another run's CSV, bad files exiting 3 with file and
//! line and writing nothing.

use super::{isocorr, json, s, tmp};
use std::path::Path;

fn synth(path: &Path, pose: u32) {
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
}

pub(crate) fn match_args<'a>(
    a: &'a Path,
    b: &'a Path,
    res: &'a Path,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut args = vec![
        "match",
        s(a),
        s(b),
        "--out",
        s(res),
        "--ground-truth",
        "identity",
        "--bases",
        "50",
        "-q",
    ];
    args.extend_from_slice(extra);
    args
}

pub(crate) fn run_ok(args: &[&str]) -> serde_json::Value {
    let out = isocorr(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    json(Path::new(args[4]))
}

/// `[source, target]` vertex pairs of a map in result.json.
fn pairs(v: &serde_json::Value, map: &str) -> Vec<[u64; 2]> {
    v["maps"][map]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| [p[0].as_u64().unwrap(), p[1].as_u64().unwrap()])
        .collect()
}

#[test]
fn anchors_are_held_fixed_even_against_the_best_map_and_recorded() {
    let d = tmp("anchors");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    synth(&a, 1);
    synth(&b, 4);
    let plain = run_ok(&match_args(&a, &b, &d.join("plain.json"), &[]));
    // three pairs of the default result with distinct targets, their
    // targets rotated: anchors the best map disagrees with, on bases
    let m = pairs(&plain, "many_to_one");
    let mut picked: Vec<[u64; 2]> = Vec::new();
    for p in m.iter().step_by(7) {
        if picked.len() < 3 && !picked.iter().any(|q| q[1] == p[1]) {
            picked.push(*p);
        }
    }
    assert_eq!(picked.len(), 3);
    let anchors: Vec<[u64; 2]> = (0..3)
        .map(|k| [picked[k][0], picked[(k + 1) % 3][1]])
        .collect();
    let file = d.join("anchors.txt");
    let text: String = anchors
        .iter()
        .map(|p| format!("{} {}  # landmark\n", p[0], p[1]))
        .collect();
    std::fs::write(&file, format!("# source target\n{text}")).unwrap();
    let v = run_ok(&match_args(
        &a,
        &b,
        &d.join("steered.json"),
        &["--anchors", s(&file)],
    ));
    for map in ["many_to_one", "one_to_one"] {
        let got = pairs(&v, map);
        for p in &anchors {
            assert!(got.contains(p), "{map} lost anchor {p:?}");
        }
    }
    assert_ne!(pairs(&plain, "many_to_one"), pairs(&v, "many_to_one"));
    let h = &v["options"]["hypotheses"];
    assert_eq!(h["anchors_file"].as_str(), Some(s(&file)));
    let recorded: Vec<[u64; 2]> = h["anchors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| [q["source"].as_u64().unwrap(), q["target"].as_u64().unwrap()])
        .collect();
    assert_eq!(recorded, anchors);
    assert_eq!(v["confidence"]["anchors"].as_u64(), Some(3));
    assert!(v["confidence"]["discarded_by_anchors"].is_u64());
    assert!(v["hypotheses"][0]["anchor_conflicts"].is_u64());
    assert!(v["confidence"]["init_won"].is_null());
}

#[test]
fn init_from_another_runs_csv_is_a_hypothesis_and_reported() {
    let d = tmp("init");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    synth(&a, 2);
    synth(&b, 5);
    let csv = d.join("first.csv");
    let first = run_ok(&match_args(
        &a,
        &b,
        &d.join("first.json"),
        &["--csv", s(&csv)],
    ));
    // EM from its own converged result reaches that same map again: the
    // init hypothesis ties with the best and is credited
    let v = run_ok(&match_args(
        &a,
        &b,
        &d.join("again.json"),
        &["--init", s(&csv)],
    ));
    let c = &v["confidence"];
    assert_eq!(c["init_won"].as_bool(), Some(true), "{c}");
    let i = c["init_hypothesis"].as_u64().unwrap() as usize;
    assert_eq!(c["chosen"].as_u64(), Some(i as u64));
    assert_eq!(v["hypotheses"][i]["start"]["from"].as_str(), Some("init"));
    assert_eq!(pairs(&first, "many_to_one"), pairs(&v, "many_to_one"));
    assert_eq!(
        v["options"]["hypotheses"]["init_file"].as_str(),
        Some(s(&csv))
    );
    // the map itself is not copied into the options
    assert!(v["options"]["hypotheses"]["init"].is_null());
}

#[test]
fn bad_anchor_and_init_files_exit_3_with_file_and_line_and_write_nothing() {
    let d = tmp("bad-steer");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    synth(&a, 1);
    synth(&b, 4);
    let plain = run_ok(&match_args(&a, &b, &d.join("plain.json"), &[]));
    let base = plain["source"]["bases"][0].as_u64().unwrap();
    // a mesh neighbour of that base: nearer to it than to any other base
    let off = std::fs::read_to_string(&a).unwrap();
    let neighbour = off
        .lines()
        .filter_map(|l| {
            let f: Vec<u64> = l
                .split_whitespace()
                .filter_map(|t| t.parse().ok())
                .collect();
            (f.len() == 4 && f[0] == 3 && f[1..].contains(&base)).then(|| f[1..].to_vec())
        })
        .flatten()
        .find(|&v| v != base)
        .unwrap();
    let cases: Vec<(&str, &str, String, &str)> = vec![
        ("--anchors", "three.txt", "1 2\n3 4 5\n".into(), "line 2"),
        (
            "--anchors",
            "range.txt",
            "0 0\n\n99999999 1\n".into(),
            "line 3",
        ),
        ("--anchors", "twice.txt", "7 7\n7 8\n".into(), "line 2"),
        (
            "--anchors",
            "empty.txt",
            "# nothing\n".into(),
            "no 'source_vertex target_vertex' pair",
        ),
        (
            "--anchors",
            "collide.txt",
            format!("{base} 10\n{neighbour} 2000\n"),
            "lines 1 and 2",
        ),
        (
            "--init",
            "words.txt",
            "source,target\n0 1\nzero one\n".into(),
            "line 3",
        ),
        (
            "--init",
            "missing.txt",
            String::new(),
            "cannot read init map file",
        ),
    ];
    for (flag, name, text, want) in cases {
        let file = d.join(name);
        if name != "missing.txt" {
            std::fs::write(&file, &text).unwrap();
        }
        let (res, csv) = (
            d.join(format!("{name}.json")),
            d.join(format!("{name}.csv")),
        );
        let mut args = match_args(&a, &b, &res, &[flag, s(&file)]);
        args.extend(["--csv", s(&csv)]);
        let out = isocorr(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{name}: {err}");
        assert!(
            err.contains(s(&file)) && err.contains(want),
            "{name}: {err}"
        );
        assert!(
            !res.exists() && !csv.exists(),
            "{name}: an output was written"
        );
    }
}
