//! `isocorr eval --peer NAME=DIR`: another method's dense maps scored with
//! the same measures, in summary.csv, summary.md and stdout; bad peer
//! files are per-pair errors naming the file.

use super::{isocorr, s, tmp};
use std::path::Path;

fn write_map(dir: &Path, pair: &str, n: usize, shift: usize) {
    let d = dir.join(pair);
    std::fs::create_dir_all(&d).unwrap();
    let mut text = String::from("source_vertex,target_vertex\n");
    for v in 0..n {
        text += &format!("{v},{}\n", (v + shift) % n);
    }
    std::fs::write(d.join("dense.csv"), text).unwrap();
    std::fs::write(d.join("peer.json"), "{\"seconds\": 1.5}\n").unwrap();
}

fn csv_row<'a>(csv: &'a str, pair: &str, method: &str) -> Vec<&'a str> {
    csv.lines()
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|c| c[0] == pair && c[2] == "dense" && c.last() == Some(&method))
        .unwrap_or_else(|| panic!("no dense row of {pair} by {method} in\n{csv}"))
}

#[test]
fn eval_scores_a_peers_dense_maps_and_names_a_bad_file() {
    let d = tmp("peer");
    let manifest = d.join("pairs.csv");
    std::fs::write(
        &manifest,
        "name,group,source,target,ground_truth\n\
         c1-4,creature,builtin:creature:1,builtin:creature:4,identity\n\
         c2-5,creature,builtin:creature:2,builtin:creature:5,identity\n\
         c0-3-none,creature,builtin:creature:0,builtin:creature:3,none\n",
    )
    .unwrap();
    let n = isocorr::synth::creature(&isocorr::synth::Pose::numbered(1)).n_vertices();
    let peer = d.join("peer");
    write_map(&peer, "c1-4", n, 0); // the ground truth itself
    write_map(&peer, "c2-5", n - 1, 0); // one line short
    let out_dir = d.join("out");
    let arg = format!("pyfm={}", s(&peer));
    let run = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            s(&manifest),
            "--out",
            s(&out_dir),
            "--quiet",
            "--peer",
            &arg,
        ];
        args.extend_from_slice(extra);
        isocorr(&args)
    };
    let out = run(&[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("could not be scored"), "{stderr}");
    assert!(!stderr.contains("panic"), "{stderr}");
    let csv = std::fs::read_to_string(out_dir.join("summary.csv")).unwrap();
    let good = csv_row(&csv, "c1-4", "pyfm");
    assert_eq!(good.len(), 20);
    // princeton_mean, princeton_le_0.25, seconds, error
    assert_eq!(
        (good[9], good[10], good[17], good[18]),
        ("0.000000", "1.000000", "1.500", "")
    );
    let bad = csv_row(&csv, "c2-5", "pyfm");
    let file = peer.join("c2-5").join("dense.csv");
    assert!(bad[18].contains(s(&file)), "{bad:?}");
    assert!(bad[18].contains(&format!("{} entries", n - 1)), "{bad:?}");
    assert!(bad[9].is_empty());
    // no ground truth, no dense row
    assert!(!csv
        .lines()
        .any(|l| l.starts_with("c0-3-none,") && l.contains(",dense,")));
    let md = std::fs::read_to_string(out_dir.join("summary.md")).unwrap();
    let (_, dense) = md
        .split_once("## Dense maps, over all vertices")
        .expect("section");
    let line = dense.lines().find(|l| l.starts_with("| c1-4 |")).unwrap();
    assert!(line.contains("0.0000 | 100.0 % | 1.5 |"), "{line}");
    assert!(md.contains(s(&file)), "the error is listed");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("pyfm dense: Princeton 0.0000"), "{stdout}");

    // a missing pair folder names the file it looked for
    std::fs::remove_dir_all(peer.join("c2-5")).unwrap();
    let out = run(&["--resume"]);
    assert_eq!(out.status.code(), Some(3));
    let csv = std::fs::read_to_string(out_dir.join("summary.csv")).unwrap();
    let bad = csv_row(&csv, "c2-5", "pyfm");
    assert!(
        bad[18].contains(s(&file)) && bad[18].contains("cannot read"),
        "{bad:?}"
    );

    // a target vertex beyond the target mesh
    write_map(&peer, "c2-5", n, 0);
    let mut text = std::fs::read_to_string(&file).unwrap();
    text = text.replacen("\n3,3\n", &format!("\n3,{n}\n"), 1);
    std::fs::write(&file, text).unwrap();
    let out = run(&["--resume"]);
    assert_eq!(out.status.code(), Some(3));
    let csv = std::fs::read_to_string(out_dir.join("summary.csv")).unwrap();
    let bad = csv_row(&csv, "c2-5", "pyfm");
    let want = format!("source vertex 3 is mapped to target vertex {n}");
    assert!(
        bad[18].contains(s(&file)) && bad[18].contains(&want),
        "{bad:?}"
    );

    // a good map everywhere: success, and a shifted map scores above 0
    write_map(&peer, "c2-5", n, 1);
    let out = run(&["--resume"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(out_dir.join("summary.csv")).unwrap();
    let shifted: f64 = csv_row(&csv, "c2-5", "pyfm")[9].parse().unwrap();
    assert!(shifted > 0.0);
}

#[test]
fn a_malformed_peer_argument_is_a_usage_error() {
    let d = tmp("peer-arg");
    for bad in ["pyfm", "=dir", "py fm=dir", "isocorr=dir"] {
        let out = isocorr(&[
            "eval",
            "manifests/creature.csv",
            "--out",
            s(&d),
            "--peer",
            bad,
        ]);
        assert_eq!(out.status.code(), Some(2), "{bad}");
    }
}
