//! The `isocorr` binary end to end: outputs, exit codes, no partial files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn isocorr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_isocorr"))
        .args(args)
        .output()
        .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("isocorr-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

#[test]
fn demo_writes_a_complete_result() {
    let d = tmp("demo");
    let out = isocorr(&["demo", "--out", s(&d), "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("final many-to-one") && stdout.contains("D_grd"),
        "{stdout}"
    );
    let v = json(&d.join("result.json"));
    for side in ["source", "target"] {
        for key in ["path", "vertices", "faces", "diameter", "bases"] {
            assert!(!v[side][key].is_null(), "{side}.{key} missing");
        }
    }
    assert!(v["radius"].as_f64().unwrap() > 0.0);
    let nv = v["target"]["vertices"].as_u64().unwrap();
    for map in ["initial_one_to_one", "one_to_one", "many_to_one"] {
        let pairs = v["maps"][map].as_array().unwrap();
        assert!(!pairs.is_empty());
        assert!(pairs.iter().all(|p| p[1].as_u64().unwrap() < nv));
        for key in [
            "D_iso",
            "d_iso_max",
            "D_grd",
            "d_grd_max",
            "D_grd_r",
            "princeton_mean",
        ] {
            assert!(
                v["measures"][map][key].is_number(),
                "measures.{map}.{key} missing"
            );
        }
    }
    assert!(v["iterations"][0]["D_iso_one_to_one"].is_number());
    for key in ["load", "sampling", "geodesics", "spectral", "em", "total"] {
        assert!(v["timings_ms"][key].is_number(), "timings_ms.{key}");
    }
    assert_eq!(v["options"]["em"]["max_iters"], 20);
    assert!(d.join("many_to_one.csv").is_file());
}

#[test]
fn match_on_synth_files_with_csv() {
    let d = tmp("match");
    let (a, b) = (d.join("a.ply"), d.join("b.obj"));
    assert!(
        isocorr(&["synth", "creature", "--pose", "2", "--out", s(&a)])
            .status
            .success()
    );
    assert!(
        isocorr(&["synth", "creature", "--pose", "5", "--out", s(&b)])
            .status
            .success()
    );
    let (res, csv) = (d.join("r.json"), d.join("m.csv"));
    let out = isocorr(&[
        "match",
        s(&a),
        s(&b),
        "--out",
        s(&res),
        "--ground-truth",
        "identity",
        "--csv",
        s(&csv),
        "--bases",
        "60",
        "-q",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&res);
    let n = v["maps"]["many_to_one"].as_array().unwrap().len();
    let lines = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert_eq!(lines, n + 1, "header plus one line per pair");
    assert!(v["source"]["bases"].as_array().unwrap().len().abs_diff(60) <= 3);
    assert!(v["measures"]["many_to_one"]["D_grd_r"].as_f64().unwrap() < 0.5);
}

#[test]
fn bad_mesh_exits_3_names_the_file_and_writes_nothing() {
    let d = tmp("bad");
    let good = d.join("good.off");
    assert!(isocorr(&["synth", "sphere", "--out", s(&good)])
        .status
        .success());
    let bad = d.join("broken.off");
    std::fs::write(&bad, "OFF\n3 1 0\n0 0 0\n1 0 nan\n0 1 0\n3 0 1 2\n").unwrap();
    let res = d.join("x.json");
    let out = isocorr(&["match", s(&bad), s(&good), "--out", s(&res)]);
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("broken.off") && err.contains("non-finite"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
    assert!(!res.exists());
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        2,
        "no temporary file left"
    );
}

#[test]
fn bad_options_exit_2_and_write_nothing() {
    let d = tmp("opts");
    let good = d.join("good.off");
    assert!(isocorr(&["synth", "creature", "--out", s(&good)])
        .status
        .success());
    let res = d.join("x.json");
    for args in [
        vec!["--radius", "0"],
        vec!["--radius", "nan"],
        vec!["--bases", "1"],
        vec!["--dims", "0"],
    ] {
        let mut all = vec!["match", s(&good), s(&good), "--out", s(&res)];
        all.extend(args.iter());
        let out = isocorr(&all);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(!res.exists());
    }
    // more bases than the mesh can hold
    let out = isocorr(&[
        "match",
        s(&good),
        s(&good),
        "--out",
        s(&res),
        "--bases",
        "100000",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bases"));
    assert!(!res.exists());
}

#[test]
fn info_and_sample() {
    let d = tmp("info");
    let m = d.join("c.off");
    assert!(isocorr(&["synth", "torus", "--out", s(&m)])
        .status
        .success());
    let out = isocorr(&["info", s(&m)]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("genus             1"), "{text}");
    let j = d.join("s.json");
    assert!(
        isocorr(&["sample", s(&m), "--radius", "0.1", "--out", s(&j)])
            .status
            .success()
    );
    let v = json(&j);
    let bases = v["bases"].as_array().unwrap();
    assert_eq!(v["neighbours"].as_array().unwrap().len(), bases.len());
    assert!(v["diameter"].as_f64().unwrap() > 0.0 && v["radius"] == 0.1);
}
