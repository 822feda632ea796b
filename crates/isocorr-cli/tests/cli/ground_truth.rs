//! Ground-truth files through `match`: bad ones refused with file and line,
//! partial ones warned about with their counts.

use super::{isocorr, json, s, tmp};

/// A tetrahedron whose vertex 4 no face uses.
const TET_WITH_LOOSE_VERTEX: &str = "OFF\n5 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n9 9 9\n\
3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n";

#[test]
fn a_ground_truth_line_naming_an_unreferenced_vertex_exits_3_with_file_and_line() {
    let d = tmp("gt-loose");
    let mesh = d.join("tet.off");
    std::fs::write(&mesh, TET_WITH_LOOSE_VERTEX).unwrap();
    for (name, text, what) in [
        ("loose.txt", "0 0\n1 4\n", "line 2"),
        (
            "empty.txt",
            "# nothing\n",
            "no 'source_vertex target_vertex' pair",
        ),
        ("three.txt", "0 0\n1 1 1\n", "line 2"),
    ] {
        let gt = d.join(name);
        std::fs::write(&gt, text).unwrap();
        let res = d.join("r.json");
        let out = isocorr(&[
            "match",
            s(&mesh),
            s(&mesh),
            "--out",
            s(&res),
            "--ground-truth",
            s(&gt),
            "-q",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{name}: {err}");
        assert!(err.contains(name) && err.contains(what), "{name}: {err}");
        assert!(!res.exists(), "{name}: nothing written");
    }
}

#[test]
fn partial_ground_truth_warns_with_counts_and_the_summary_says_how_many_pairs() {
    let d = tmp("gt-partial");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    for (pose, p) in [("1", &a), ("4", &b)] {
        assert!(
            isocorr(&["synth", "creature", "--pose", pose, "--out", s(p)])
                .status
                .success()
        );
    }
    // the true target of the first 300 source vertices only (same vertex order)
    let gt = d.join("gt.txt");
    let lines: String = (0..300).map(|v| format!("{v} {v}\n")).collect();
    std::fs::write(&gt, lines).unwrap();
    let res = d.join("r.json");
    let out = isocorr(&[
        "match",
        s(&a),
        s(&b),
        "--out",
        s(&res),
        "--ground-truth",
        s(&gt),
        "--bases",
        "60",
        "-q",
    ]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stderr}");
    let v = json(&res);
    let nv = v["source"]["vertices"].as_u64().unwrap();
    let covers = format!("covers 300 of {nv} source vertices");
    assert!(stderr.contains(&covers), "stderr: {stderr}");
    let warnings: Vec<&str> = v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w.as_str())
        .collect();
    let w = warnings
        .iter()
        .find(|w| w.contains(&covers))
        .unwrap_or_else(|| panic!("no coverage warning in {warnings:?}"));
    let m = &v["measures"]["many_to_one"];
    let (evaluated, pairs) = (
        m["evaluated_pairs"].as_u64().unwrap(),
        v["maps"]["many_to_one"].as_array().unwrap().len() as u64,
    );
    assert!(evaluated < pairs, "300 vertices cannot cover every base");
    let per_map = format!("{evaluated} of {pairs} pairs (final many-to-one)");
    assert!(w.contains(&per_map), "{w}");
    // the summary line of the many-to-one map says how many pairs D_grd is over
    let line = stdout
        .lines()
        .find(|l| l.contains("final many-to-one") && l.contains("D_grd"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        line.contains(&format!("over {evaluated} of {pairs} pairs")),
        "{line}"
    );
}

#[test]
fn full_ground_truth_gives_no_coverage_warning() {
    let d = tmp("gt-full");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    for (pose, p) in [("1", &a), ("4", &b)] {
        assert!(
            isocorr(&["synth", "creature", "--pose", pose, "--out", s(p)])
                .status
                .success()
        );
    }
    let res = d.join("r.json");
    let out = isocorr(&[
        "match",
        s(&a),
        s(&b),
        "--out",
        s(&res),
        "--ground-truth",
        "identity",
        "--bases",
        "40",
        "-q",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("covers"), "{stderr}");
    let v = json(&res);
    assert!(v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .all(|w| !w.as_str().unwrap_or("").contains("covers")));
}
