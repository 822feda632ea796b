//! The `isocorr` binary end to end: outputs, exit codes, no partial files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

// The library's data-test helpers (visible skips, ISOCORR_REQUIRE_DATA).
#[path = "../../isocorr/tests/common/mod.rs"]
mod common;
#[path = "cli/ground_truth.rs"]
mod ground_truth;
#[path = "cli/peer.rs"]
mod peer;
#[path = "cli/pictures.rs"]
mod pictures;
#[path = "cli/report.rs"]
mod report;
#[path = "cli/right_map.rs"]
mod right_map;
#[path = "cli/shard.rs"]
mod shard;
#[path = "cli/steering.rs"]
mod steering;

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
fn match_dense_writes_one_target_per_source_vertex_in_source_order() {
    let d = tmp("match-dense");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    for (pose, f) in [("1", &a), ("4", &b)] {
        assert!(
            isocorr(&["synth", "creature", "--pose", pose, "--out", s(f)])
                .status
                .success()
        );
    }
    let (res, csv, dense) = (d.join("r.json"), d.join("m.csv"), d.join("dense.csv"));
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
        "--dense",
        s(&dense),
        "-q",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&res);
    let nv = v["source"]["vertices"].as_u64().unwrap() as usize;
    let nt = v["target"]["vertices"].as_u64().unwrap();
    // the CSV: header, then source vertex k on line k, as maps.dense says
    let text = std::fs::read_to_string(&dense).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("source_vertex,target_vertex"));
    let in_json: Vec<u64> = v["maps"]["dense"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(in_json.len(), nv);
    let mut k = 0;
    for l in lines {
        let (sv, tv) = l.split_once(',').unwrap();
        assert_eq!(sv.parse::<usize>().unwrap(), k);
        let tv: u64 = tv.parse().unwrap();
        assert!(tv < nt);
        assert_eq!(tv, in_json[k]);
        k += 1;
    }
    assert_eq!(k, nv, "one line per source vertex");
    // what made the maps is on record: the tie-break's setting, and whether
    // the refined points were the dense map's (then they are, at the bases)
    assert_eq!(v["options"]["dense_tie_break"], "ambiguous");
    // (on these two creature poses the dense points are adopted)
    let adopted = v["refinement"]["adopted"]
        .as_bool()
        .expect("refinement.adopted");
    assert!(
        adopted,
        "the refined points were not taken from the dense map"
    );
    let bases = v["source"]["bases"].as_array().expect("source.bases");
    let refined = v["maps"]["refined"].as_array().unwrap();
    // the dense map's points, but for one point per polish move
    let polish_moves = v["refinement"]["rounds"].as_u64().unwrap() as usize;
    let mut differ = 0;
    for (pair, b) in refined.iter().zip(bases) {
        let b = b.as_u64().unwrap() as usize;
        assert_eq!(pair[0].as_u64().unwrap() as usize, b);
        differ += usize::from(pair[1].as_u64().unwrap() != in_json[b]);
    }
    assert!(
        differ <= polish_moves,
        "refined ≠ dense at {differ} bases after {polish_moves} polish moves"
    );
    // the answer is the refined map, and --csv writes it
    assert_eq!(v["result_map"], "refined");
    let refined = v["maps"]["refined"].as_array().unwrap();
    let csv_pairs: Vec<serde_json::Value> = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let (a, b) = l.split_once(',').unwrap();
            serde_json::json!([a.parse::<u64>().unwrap(), b.parse::<u64>().unwrap()])
        })
        .collect();
    assert_eq!(&csv_pairs, refined);
    // measured over every vertex, and better than the base-to-base map
    let m = &v["measures"];
    assert_eq!(
        m["dense"]["evaluated_vertices"].as_u64().unwrap() as usize,
        nv
    );
    let p = |k: &str| m[k]["princeton_mean"].as_f64().unwrap();
    assert!(
        p("dense") < p("many_to_one"),
        "dense {} against many-to-one {}",
        p("dense"),
        p("many_to_one")
    );
    assert!(v["timings_ms"]["dense"].as_f64().unwrap() > 0.0);
}

#[test]
fn two_outputs_on_one_path_are_refused_before_any_work() {
    let d = tmp("same-path");
    let a = d.join("a.off");
    assert!(
        isocorr(&["synth", "creature", "--pose", "1", "--out", s(&a)])
            .status
            .success()
    );
    let same = d.join("same.json");
    // the same file, spelt two ways
    let spelt = d.join(".").join("same.json");
    for other in ["--dense", "--csv"] {
        let out = isocorr(&[
            "match",
            s(&a),
            s(&a),
            "--out",
            s(&same),
            other,
            s(&spelt),
            "-q",
        ]);
        assert_eq!(out.status.code(), Some(2), "{other}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("same file"), "{err}");
        assert!(!same.exists(), "{other}: something was written");
    }
}

#[test]
fn no_refine_gives_the_papers_many_to_one_map_as_the_result() {
    let d = tmp("match-no-refine");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    for (pose, f) in [("1", &a), ("4", &b)] {
        assert!(
            isocorr(&["synth", "creature", "--pose", pose, "--out", s(f)])
                .status
                .success()
        );
    }
    let res = d.join("r.json");
    let out = isocorr(&["match", s(&a), s(&b), "--out", s(&res), "--no-refine", "-q"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&res);
    assert_eq!(v["result_map"], "many_to_one");
    assert!(v["maps"]["refined"].is_null());
    assert!(v["maps"]["dense"].is_null());
    // a picture of the missing map says why it is missing
    let png = d.join("r.png");
    let r = isocorr(&["render", s(&res), "--png", s(&png), "--map", "refined"]);
    assert_eq!(r.status.code(), Some(3));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("--no-refine"), "{err}");
    assert!(!png.exists());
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

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn data_dir() -> PathBuf {
    common::data_dir()
}

const CSV_COLUMNS: &str = "name,group,stage,source_bases,target_bases,D_iso_r,d_iso_max_r,D_grd_r,d_grd_max_r,princeton_mean,princeton_le_0.25,flip,verdict,hypotheses,single_start_D_iso_r,single_start_D_grd_r,single_start_flip,seconds,error,method";

#[test]
fn eval_on_the_creature_manifest_writes_every_file() {
    let d = tmp("eval");
    let manifest = repo().join("manifests/creature.csv");
    let out = isocorr(&["eval", s(&manifest), "--out", s(&d), "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(d.join("summary.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_COLUMNS));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(
        rows.len(),
        5 * 6,
        "5 pairs × (the paper's 3 maps and baseline, the refined map, the dense map)"
    );
    for r in &rows {
        assert_eq!(r.len(), 20);
        assert_eq!(r[19], "isocorr");
        let d_grd: f64 = r[7].parse().unwrap();
        assert!(d_grd.is_finite() && d_grd >= 0.0);
    }
    let stages: Vec<&str> = rows.iter().take(5).map(|r| r[2]).collect();
    assert_eq!(
        stages,
        [
            "initial_one_to_one",
            "one_to_one",
            "many_to_one",
            "refined",
            "spectral_baseline"
        ]
    );
    for name in [
        "creature1-4",
        "creature2-5",
        "creature0-3",
        "creature3-6",
        "creature1-4-r10",
    ] {
        let v = json(&d.join("pairs").join(format!("{name}.json")));
        assert!(v["maps"]["spectral_baseline"]
            .as_array()
            .is_some_and(|a| !a.is_empty()));
        // the CSV's many-to-one D_grd is the per-pair JSON's
        let row = rows
            .iter()
            .find(|r| r[0] == name && r[2] == "many_to_one")
            .unwrap();
        let from_json = v["measures"]["many_to_one"]["D_grd_r"].as_f64().unwrap();
        assert!((row[7].parse::<f64>().unwrap() - from_json).abs() < 1e-5);
    }
    let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
    assert!(
        md.contains("## creature") && md.contains("| creature1-4 |"),
        "{md}"
    );
    assert!(md.contains("- command: `isocorr eval"));
    if d.join("princeton.png").exists() {
        assert!(md.contains("princeton.png"));
    }
}

#[test]
fn eval_keeps_going_when_a_pair_fails() {
    let d = tmp("evalfail");
    let good = d.join("a.off");
    assert!(
        isocorr(&["synth", "creature", "--pose", "1", "--out", s(&good)])
            .status
            .success()
    );
    let manifest = d.join("m.csv");
    std::fs::write(
        &manifest,
        "name,source,target,ground_truth\nok,a.off,builtin:creature:3,identity\nmissing,a.off,nowhere.off,identity\nbadgt,a.off,a.off,gt-missing.txt\n",
    )
    .unwrap();
    let out = isocorr(&["eval", s(&manifest), "--out", s(&d.join("out")), "--quiet"]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "a failed pair makes the exit code non-zero"
    );
    let csv = std::fs::read_to_string(d.join("out/summary.csv")).unwrap();
    // 4 stages of the paper, the refined map, the dense map
    assert_eq!(csv.lines().filter(|l| l.starts_with("ok,")).count(), 6);
    let missing = csv.lines().find(|l| l.starts_with("missing,")).unwrap();
    assert!(
        missing.contains(",failed,") && missing.contains("nowhere.off"),
        "{missing}"
    );
    assert!(csv
        .lines()
        .any(|l| l.starts_with("badgt,") && l.contains("gt-missing.txt")));
    assert!(d.join("out/pairs/ok.json").is_file());
    assert!(!d.join("out/pairs/missing.json").exists());
}

/// D_iso of a vertex map recomputed from scratch: fresh edge-graph
/// Dijkstra per mapped vertex, each mesh's diameter from those fields.
fn d_iso_from_pairs(source: &Path, target: &Path, pairs: &[(u32, u32)]) -> f64 {
    use isocorr::geodesic::dijkstra::single_source;
    use isocorr::geometry::Adjacency;
    let load = |p: &Path| {
        isocorr::mesh::io::read_mesh(p, &Default::default())
            .unwrap()
            .mesh
    };
    let (a, b) = (
        Adjacency::from_mesh(&load(source)),
        Adjacency::from_mesh(&load(target)),
    );
    let fs: Vec<Vec<f64>> = pairs.iter().map(|p| single_source(&a, p.0)).collect();
    let ft: Vec<Vec<f64>> = pairs.iter().map(|p| single_source(&b, p.1)).collect();
    let diam = |f: &[Vec<f64>]| {
        f.iter()
            .flatten()
            .copied()
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max)
    };
    let (ds, dt) = (diam(&fs), diam(&ft));
    let n = pairs.len();
    (0..n)
        .map(|i| {
            (0..n)
                .filter(|&l| l != i)
                .map(|l| (fs[i][pairs[l].0 as usize] / ds - ft[i][pairs[l].1 as usize] / dt).abs())
                .sum::<f64>()
                / (n - 1) as f64
        })
        .sum::<f64>()
        / n as f64
}

#[test]
fn eval_on_real_pairs_agrees_with_a_recomputation_from_the_maps() {
    let data = data_dir();
    let (Some(_), Some(_)) = (
        common::data_file("tosca/wolf0.off"),
        common::data_file("horse_gallop/horse-gallop-0006.obj"),
    ) else {
        return;
    };
    let d = tmp("evalreal");
    let manifest = d.join("real.csv");
    std::fs::write(
        &manifest,
        "name,group,source,target,ground_truth,landmarks,symmetry\n\
         wolf0-wolf1,tosca,$ISOCORR_DATA/tosca/wolf0.off,$ISOCORR_DATA/tosca/wolf1.off,identity,$ISOCORR_DATA/tosca/landmarks/wolf.pid,$ISOCORR_DATA/tosca/landmarks/wolf.sym.info\n\
         hg6-hg31,horse_gallop,$ISOCORR_DATA/horse_gallop/horse-gallop-0006.obj,$ISOCORR_DATA/horse_gallop/horse-gallop-0031.obj,identity,,\n",
    )
    .unwrap();
    let out = isocorr(&[
        "eval",
        s(&manifest),
        "--out",
        s(&d.join("out")),
        "--data",
        s(&data),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(d.join("out/summary.csv")).unwrap();
    for name in ["wolf0-wolf1", "hg6-hg31"] {
        let v = json(&d.join("out/pairs").join(format!("{name}.json")));
        let r = v["radius"].as_f64().unwrap();
        for stage in ["one_to_one", "many_to_one", "spectral_baseline"] {
            let pairs: Vec<(u32, u32)> = v["maps"][stage]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| (p[0].as_u64().unwrap() as u32, p[1].as_u64().unwrap() as u32))
                .collect();
            let src = PathBuf::from(v["source"]["path"].as_str().unwrap());
            let tgt = PathBuf::from(v["target"]["path"].as_str().unwrap());
            let independent = d_iso_from_pairs(&src, &tgt, &pairs) / r;
            let row: Vec<&str> = csv
                .lines()
                .find(|l| l.starts_with(&format!("{name},")) && l.contains(&format!(",{stage},")))
                .unwrap()
                .split(',')
                .collect();
            let reported: f64 = row[5].parse().unwrap();
            assert!(
                (reported - independent).abs() <= 0.02 * independent,
                "{name} {stage}: D_iso {reported} r vs {independent} r"
            );
        }
    }
    let md = std::fs::read_to_string(d.join("out/summary.md")).unwrap();
    assert!(
        md.contains("paper: Horse Gallop"),
        "the paper's numbers stand beside ours"
    );
    assert!(csv.lines().any(|l| l.starts_with("wolf0-wolf1,")
        && l.contains(",many_to_one,")
        && l.contains(",false,")));
}

#[test]
fn demo_and_render_write_pictures_of_the_asked_size() {
    let d = tmp("render");
    assert!(isocorr(&["demo", "--out", s(&d), "-q"]).status.success());
    let png = std::fs::read(d.join("result.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 1600);
    let out = d.join("small.png");
    let r = isocorr(&[
        "render",
        s(&d.join("result.json")),
        "--png",
        s(&out),
        "--size",
        "320x200",
        "--map",
        "one-to-one",
        "--view",
        "side",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let png = std::fs::read(&out).unwrap();
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 320);
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 200);
    // the error panel adds half the height below
    let panel = d.join("panel.png");
    let r = isocorr(&[
        "render",
        s(&d.join("result.json")),
        "--png",
        s(&panel),
        "--size",
        "320x200",
        "--error-panel",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let png = std::fs::read(&panel).unwrap();
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 300);
    let bad = isocorr(&[
        "render",
        s(&d.join("result.json")),
        "--png",
        s(&d.join("x.png")),
        "--size",
        "12",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(!d.join("x.png").exists());
}

/// Debian's chromium (installed by `.ci/run`), or `CHROMIUM`.
fn chromium() -> Option<PathBuf> {
    let p = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    p.is_file().then_some(p)
}

#[test]
fn html_page_loads_draws_and_answers_a_click_in_a_headless_browser() {
    let d = tmp("html");
    assert!(isocorr(&["demo", "--out", s(&d), "-q"]).status.success());
    let page = d.join("result.html");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(
        !html.contains("<script src") && !html.contains("http://") && !html.contains("https://"),
        "the page must be self-contained"
    );
    let Some(chrome) = chromium() else {
        eprintln!(
            "SKIPPED: no chromium at /usr/bin/chromium (apt-get install chromium, or set CHROMIUM)"
        );
        return;
    };
    // the demo's page (it has the dense map), a page of a hand-made dense
    // map, and one of the demo's result without its dense map
    let dense = pictures::dense_result(&d.join("dense"));
    let dense_page = d.join("dense.html");
    let r = isocorr(&["render", s(&dense), "--html", s(&dense_page)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let mut v = json(&d.join("result.json"));
    v["maps"]["dense"] = serde_json::Value::Null;
    v["pair_errors"]["dense"] = serde_json::Value::Null;
    let plain = d.join("plain.json");
    std::fs::write(&plain, serde_json::to_vec(&v).unwrap()).unwrap();
    let plain_page = d.join("plain.html");
    let r = isocorr(&["render", s(&plain), "--html", s(&plain_page)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for (page, has_dense) in [(page, true), (dense_page, true), (plain_page, false)] {
        let dom = selftest_dom(&chrome, &d.join("profile"), &page);
        // the page's own check: canvas drawn and filling both halves, the
        // worst pairs' red lines drawn, the headline numbers shown without
        // a click, a click on a base selected a pair, the map selector and
        // the dense toggle switch what is drawn
        assert!(
            dom.contains("<pre id=\"selftest\">SELFTEST PASS"),
            "self-test did not pass:\n{}",
            dom.lines()
                .filter(|l| l.contains("selftest") || l.contains("errors"))
                .collect::<Vec<_>>()
                .join("\n")
        );
        // window.onerror writes every script error into #errors
        assert!(
            dom.contains("<span id=\"errors\"></span>"),
            "script errors in the page"
        );
        assert!(
            dom.contains("source vertex") && dom.contains("d_iso ="),
            "the click shows the pair and its d_iso"
        );
        assert!(
            dom.contains("D_iso") && dom.contains("Princeton"),
            "headline numbers"
        );
        assert_eq!(
            // the self-test's report, not the script's source
            !dom.contains("| no dense map |"),
            has_dense,
            "the dense toggle is tried exactly when there is a dense map"
        );
    }
}

/// The page's DOM after its `#selftest` ran in headless Chromium.
fn selftest_dom(chrome: &Path, profile: &Path, page: &Path) -> String {
    let out = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--disable-quic",
            "--window-size=1200,800",
            "--virtual-time-budget=10000",
            &format!("--user-data-dir={}", profile.display()),
            "--dump-dom",
            &format!("file://{}#selftest", page.display()),
        ])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn eval_resume_keeps_finished_pairs_and_reruns_missing_ones() {
    let d = tmp("resume");
    let manifest = repo().join("manifests/creature.csv");
    let out = d.join("out");
    assert!(isocorr(&["eval", s(&manifest), "--out", s(&out), "-q"])
        .status
        .success());
    let first = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    // as if interrupted: one result lost, one result left half-written by
    // someone else (ours are atomic; a broken file must be redone, not trusted)
    std::fs::remove_file(out.join("pairs/creature2-5.json")).unwrap();
    std::fs::write(out.join("pairs/creature0-3.json"), "{\"measures\": ").unwrap();
    let kept = std::fs::metadata(out.join("pairs/creature1-4.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert!(
        isocorr(&["eval", s(&manifest), "--out", s(&out), "-q", "--resume"])
            .status
            .success()
    );
    assert_eq!(
        std::fs::metadata(out.join("pairs/creature1-4.json"))
            .unwrap()
            .modified()
            .unwrap(),
        kept,
        "a finished pair was redone"
    );
    assert!(
        finished_json(&out.join("pairs/creature2-5.json"))
            && finished_json(&out.join("pairs/creature0-3.json"))
    );
    // the same numbers as the uninterrupted run (the seconds column aside)
    let strip = |t: &str| {
        t.lines()
            .map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                [&c[..17], &c[18..]].concat().join(",")
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(
        strip(&first),
        strip(&std::fs::read_to_string(out.join("summary.csv")).unwrap())
    );
}

fn finished_json(p: &Path) -> bool {
    std::fs::read(p)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .is_some_and(|v| v["measures"].is_object())
}

/// The malformed-input corpus, through the whole CLI: every file makes
/// `isocorr match BAD GOOD` exit 3, name the file and the problem, print no
/// panic and leave no output file.
#[test]
fn malformed_corpus_through_match() {
    let d = tmp("corpus");
    let good = d.join("good.off");
    assert!(isocorr(&["synth", "creature", "--out", s(&good)])
        .status
        .success());
    let tet = "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    let ply_head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    let mut garbage = ply_head.as_bytes().to_vec();
    garbage.extend((0..200).map(|i| (i * 97 % 256) as u8));
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.off", vec![], "empty"),
        ("magic.off", b"OFX\n3 1 0\n".to_vec(), "keyword OFF"),
        ("magic.ply", b"plx\n".to_vec(), "bad header"),
        ("truncated.off", tet.as_bytes()[..60].to_vec(), "truncated"),
        (
            "truncated.ply",
            garbage[..ply_head.len() + 20].to_vec(),
            "truncated",
        ),
        (
            "huge-count.off",
            b"OFF\n1000000000000 1 0\n0 0 0\n".to_vec(),
            "1000000000000",
        ),
        (
            "nan.off",
            tet.replace("1 0 0\n", "nan 0 0\n").into_bytes(),
            "non-finite",
        ),
        (
            "inf.obj",
            b"v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
            "non-finite",
        ),
        (
            "word.off",
            tet.replace("0 1 0\n", "0 one 0\n").into_bytes(),
            "expected a number",
        ),
        (
            "range.off",
            tet.replace("3 1 2 3", "3 1 2 7").into_bytes(),
            "refers to vertex 7",
        ),
        (
            "negative.off",
            tet.replace("3 1 2 3", "3 1 -2 3").into_bytes(),
            "refers to vertex -2",
        ),
        (
            "repeated.off",
            tet.replace("3 1 2 3", "3 1 2 1").into_bytes(),
            "more than once",
        ),
        (
            "two-corners.off",
            tet.replace("3 1 2 3", "2 1 2").into_bytes(),
            "corner",
        ),
        (
            "zero-area.off",
            b"OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n".to_vec(),
            "positive area",
        ),
        (
            "nonmanifold.off",
            b"OFF\n5 3 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n3 0 1 2\n3 1 0 3\n3 0 1 4\n".to_vec(),
            "non-manifold edge",
        ),
        (
            "components.off",
            b"OFF\n6 2 0\n0 0 0\n1 0 0\n0 1 0\n5 0 0\n6 0 0\n5 1 0\n3 0 1 2\n3 3 4 5\n".to_vec(),
            "connected components",
        ),
        ("garbage.ply", garbage, ""),
        (
            "coordinate.off",
            tet.replace("0 0 1\n", "0 0 1e300\n").into_bytes(),
            "1e150",
        ),
    ];
    for (name, bytes, needle) in cases {
        let bad = d.join(name);
        std::fs::write(&bad, &bytes).unwrap();
        let res = d.join(format!("{name}.json"));
        let out = isocorr(&["match", s(&bad), s(&good), "--out", s(&res)]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{name}: {err}");
        assert!(
            err.contains(name),
            "{name}: the error does not name the file: {err}"
        );
        assert!(
            err.to_lowercase().contains(&needle.to_lowercase()),
            "{name}: expected {needle:?} in {err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(!res.exists(), "{name}: an output file was written");
    }
    // a directory, and a mesh too small for the asked number of bases
    let res = d.join("x.json");
    let out = isocorr(&["match", s(&d), s(&good), "--out", s(&res)]);
    assert_eq!(out.status.code(), Some(3));
    let tri = d.join("triangle.off");
    std::fs::write(&tri, "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").unwrap();
    let out = isocorr(&["match", s(&tri), s(&good), "--out", s(&res)]);
    assert_ne!(out.status.code(), Some(0));
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    assert!(!res.exists());
}

#[test]
fn resource_limit_exits_5_and_far_from_isometric_warns() {
    let d = tmp("limits");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    assert!(isocorr(&["synth", "creature", "--out", s(&a)])
        .status
        .success());
    assert!(isocorr(&["synth", "sphere", "--out", s(&b)])
        .status
        .success());
    let res = d.join("r.json");
    let out = isocorr(&[
        "match",
        s(&a),
        s(&a),
        "--out",
        s(&res),
        "--ground-truth",
        "identity",
        "--memory-limit-mib",
        "0",
    ]);
    assert_eq!(
        out.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("MiB"));
    assert!(!res.exists());
    let out = isocorr(&["match", s(&a), s(&b), "--out", s(&res), "-q"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("WARNING"));
    let v = json(&res);
    assert!(v["warnings"][0].as_str().unwrap().contains("bases differ"));
    // no NaN anywhere in the output
    assert!(!std::fs::read_to_string(&res)
        .unwrap()
        .to_lowercase()
        .contains("nan"));
}

/// Issue 12 item 4: `match` states its memory estimate on stderr (before it
/// allocates the fields and matrices), for the bases it then uses; a
/// refusal names --bases and --radius.
#[test]
fn match_states_its_memory_estimate_and_a_refusal_names_the_options() {
    let d = tmp("memory_line");
    let a = d.join("a.off");
    assert!(isocorr(&["synth", "creature", "--out", s(&a)])
        .status
        .success());
    let res = d.join("r.json");
    let out = isocorr(&["match", s(&a), s(&a), "--out", s(&res), "-q"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // the last line: a diameter round may resample and say it again
    let line = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("isocorr: memory: about "))
        .next_back()
        .unwrap_or_else(|| panic!("no memory line in {stderr:?}"));
    // "N MiB for A × B bases on VS + VT vertices (…)"
    let words: Vec<&str> = line.split_whitespace().collect();
    let num = |k: usize| words[k].parse::<u64>().unwrap_or_else(|_| panic!("{line}"));
    assert_eq!(
        (words[1], words[2], words[4], words[6], words[7], words[9], words[11]),
        ("MiB", "for", "×", "bases", "on", "+", "vertices"),
        "{line}"
    );
    assert!(num(0) >= 1, "{line}");
    let v = json(&res);
    let bases = |side: &str| v[side]["bases"].as_array().unwrap().len() as u64;
    assert_eq!(
        (num(3), num(5)),
        (bases("source"), bases("target")),
        "{line}"
    );
    let verts = |side: &str| v[side]["vertices"].as_u64().unwrap();
    assert_eq!(
        (num(8), num(10)),
        (verts("source"), verts("target")),
        "{line}"
    );
    let out = isocorr(&[
        "match",
        s(&a),
        s(&a),
        "--out",
        s(&res),
        "--memory-limit-mib",
        "0",
    ]);
    assert_eq!(out.status.code(), Some(5));
    let stderr = String::from_utf8_lossy(&out.stderr);
    // refused on the source's own matrices, before the target is sampled:
    // the figure is a lower bound and says so
    assert!(
        stderr.contains("needs at least")
            && stderr.contains("the target is not sampled yet")
            && stderr.contains("--bases")
            && stderr.contains("--radius"),
        "{stderr}"
    );
    // a limit just under the whole estimate: refused on the estimate it
    // printed last (a preliminary diameter round's, if that one was already
    // over), which the message states with both meshes' bases
    let limit = (num(0) - 1).to_string();
    let out = isocorr(&[
        "match",
        s(&a),
        s(&a),
        "--out",
        s(&res),
        "--memory-limit-mib",
        &limit,
    ]);
    assert_eq!(out.status.code(), Some(5));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let printed: Vec<&str> = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("isocorr: memory: about "))
        .next_back()
        .unwrap_or_else(|| panic!("no memory line before the refusal: {stderr}"))
        .split_whitespace()
        .collect();
    let expected = format!(
        "needs about {} MiB for {} × {} bases",
        printed[0], printed[3], printed[5]
    );
    assert!(
        stderr.contains(&expected) && stderr.contains("--memory-limit-mib"),
        "{stderr} vs {expected}"
    );
}

#[test]
fn eval_killed_mid_run_leaves_whole_files_and_resumes() {
    let d = tmp("kill");
    // enough pairs that the run is still going when the first result lands
    let mut manifest = String::from("name,source,target,ground_truth\n");
    for k in 0..12 {
        manifest += &format!(
            "p{k},builtin:creature:{},builtin:creature:{},identity\n",
            k % 7,
            (k + 3) % 7
        );
    }
    let m = d.join("m.csv");
    std::fs::write(&m, manifest).unwrap();
    let out = d.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_isocorr"))
        .args(["eval", s(&m), "--out", s(&out), "-q"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pairs = out.join("pairs");
    let started = std::time::Instant::now();
    let count = || {
        std::fs::read_dir(&pairs)
            .map(|r| {
                r.flatten()
                    .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
                    .count()
            })
            .unwrap_or(0)
    };
    while count() < 2 && started.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill(); // SIGKILL: no chance to clean up
    let _ = child.wait();
    let done = count();
    assert!(done >= 2, "no result appeared before the kill");
    // every result file under its final name is whole
    for e in std::fs::read_dir(&pairs).unwrap().flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "json") {
            assert!(finished_json(&p), "{} is not a whole result", p.display());
        }
    }
    assert!(
        !out.join("summary.csv").exists() || done == 12,
        "summary written before all pairs ran"
    );
    let r = isocorr(&["eval", s(&m), "--out", s(&out), "-q", "--resume"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(count(), 12);
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv"))
            .unwrap()
            .lines()
            .count(),
        // per pair: the paper's 4 stages, the refined map, the dense map
        1 + 12 * 6
    );
}

/// An OFF mesh of two components: the built-in creature and, far away, a
/// small tetrahedron.
fn two_components(path: &Path) {
    let c = path.with_extension("creature.off");
    assert!(isocorr(&["synth", "creature", "--out", s(&c)])
        .status
        .success());
    let text = std::fs::read_to_string(&c).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("OFF"));
    let counts: Vec<usize> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let (nv, nf) = (counts[0], counts[1]);
    let body: Vec<&str> = lines.collect();
    let mut out = format!("OFF\n{} {} 0\n", nv + 4, nf + 4);
    for l in &body[..nv] {
        out += &format!("{l}\n");
    }
    for p in ["50 0 0", "51 0 0", "50 1 0", "50 0 1"] {
        out += &format!("{p}\n");
    }
    for l in &body[nv..] {
        out += &format!("{l}\n");
    }
    for f in [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]] {
        out += &format!("3 {} {} {}\n", nv + f[0], nv + f[1], nv + f[2]);
    }
    std::fs::write(path, out).unwrap();
}

#[test]
fn largest_component_is_recorded_and_honoured_by_png_and_render() {
    let d = tmp("lc");
    let two = d.join("two.off");
    two_components(&two);
    let t = d.join("t.off");
    assert!(
        isocorr(&["synth", "creature", "--pose", "3", "--out", s(&t)])
            .status
            .success()
    );
    let (res, png) = (d.join("lc.json"), d.join("lc.png"));
    let out = isocorr(&[
        "match",
        s(&two),
        s(&t),
        "--out",
        s(&res),
        "--largest-component",
        "--png",
        s(&png),
        "--bases",
        "40",
        "-q",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(png.is_file());
    let v = json(&res);
    assert_eq!(v["options"]["largest_component"], true);
    // the dropped component is in the result's warnings too
    assert!(
        v["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains("dropped 1 other component")),
        "{}",
        v["warnings"]
    );
    for args in [vec!["--png", "again.png"], vec!["--html", "again.html"]] {
        let o = d.join(args[1]);
        let r = isocorr(&["render", s(&res), args[0], s(&o)]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert!(o.is_file());
    }
}

/// Run the demo once into `dir` (quick: fewer bases).
fn demo_result(dir: &Path) -> PathBuf {
    let out = isocorr(&["demo", "--out", s(dir), "-q", "--bases", "40"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("result.json")
}

#[test]
fn render_refuses_a_corrupted_result_with_a_message() {
    let d = tmp("corrupt");
    let good = json(&demo_result(&d));
    let nv = good["target"]["vertices"].as_u64().unwrap();
    let some_non_base = (0..nv)
        .find(|v| {
            !good["target"]["bases"]
                .as_array()
                .unwrap()
                .iter()
                .any(|b| b.as_u64() == Some(*v))
        })
        .unwrap();
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "long-pair-errors",
            Box::new(|v| {
                let a = v["pair_errors"]["many_to_one"]["d_iso"]
                    .as_array_mut()
                    .unwrap();
                let extra = a.clone();
                a.extend(extra);
            }),
            "pair_errors.many_to_one.d_iso has",
        ),
        (
            "short-d-grd",
            Box::new(|v| {
                v["pair_errors"]["one_to_one"]["d_grd"]
                    .as_array_mut()
                    .unwrap()
                    .pop();
            }),
            "pair_errors.one_to_one.d_grd has",
        ),
        (
            "non-base-target",
            Box::new(move |v| v["maps"]["many_to_one"][0][1] = some_non_base.into()),
            "does not join a source base to a target base",
        ),
        (
            "vertex-outside",
            Box::new(move |v| v["target"]["bases"][0] = (nv + 5).into()),
            "is not a vertex",
        ),
        (
            "neighbours",
            Box::new(|v| {
                v["source"]["neighbours"].as_array_mut().unwrap().pop();
            }),
            "neighbours has",
        ),
        (
            "neighbour-not-a-base",
            Box::new(|v| {
                // a vertex of the mesh, but not one of its bases
                let bases: Vec<u64> = v["source"]["bases"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|b| b.as_u64().unwrap())
                    .collect();
                let other = (0..).find(|x| !bases.contains(x)).unwrap();
                v["source"]["neighbours"][0] = serde_json::json!([other]);
            }),
            "which is not a base",
        ),
        (
            "radius",
            Box::new(|v| v["radius"] = (-1.0).into()),
            "radius",
        ),
        (
            "pair-shape",
            Box::new(|v| v["maps"]["many_to_one"][3] = serde_json::json!([1])),
            "is not two vertex ids",
        ),
        (
            "vertex-count",
            Box::new(|v| {
                // more vertices than the mesh the file names has
                let n = v["source"]["vertices"].as_u64().unwrap();
                v["source"]["vertices"] = (n + 100).into();
                // (the dense map's length would give it away first)
                v["maps"]["dense"] = serde_json::Value::Null;
                v["pair_errors"]["dense"] = serde_json::Value::Null;
            }),
            "is this the right result",
        ),
        (
            "component-flag",
            Box::new(|v| v["options"]["largest_component"] = "yes".into()),
            "largest_component",
        ),
    ];
    for (name, edit, needle) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let file = d.join(format!("{name}.json"));
        std::fs::write(&file, serde_json::to_vec(&v).unwrap()).unwrap();
        let png = d.join(format!("{name}.png"));
        let r = isocorr(&["render", s(&file), "--png", s(&png), "--error-panel"]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(3), "{name}: {err}");
        assert!(err.contains(&format!("{name}.json")), "{name}: {err}");
        assert!(err.contains(needle), "{name}: expected {needle:?} in {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(!png.exists(), "{name}: a picture was written");
    }
}

#[test]
fn every_output_path_is_checked_before_the_work_starts() {
    let d = tmp("outputs");
    let a = d.join("a.off");
    assert!(isocorr(&["synth", "creature", "--out", s(&a)])
        .status
        .success());
    let (res, csv) = (d.join("r.json"), d.join("m.csv"));
    let missing = d.join("no-such-folder");
    for (flag, path) in [
        ("--png", missing.join("x.png")),
        ("--html", missing.join("x.html")),
        ("--csv", missing.join("x.csv")),
        ("--out", missing.join("x.json")),
    ] {
        let mut args = vec!["match", s(&a), s(&a), "-q", "--bases", "40"];
        if flag != "--out" {
            args.extend(["--out", s(&res)]);
        }
        if flag != "--csv" {
            args.extend(["--csv", s(&csv)]);
        }
        args.extend([flag, s(&path)]);
        let started = std::time::Instant::now();
        let out = isocorr(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(4), "{flag}: {err}");
        assert!(
            err.contains(s(&path)) && err.contains("does not exist"),
            "{flag}: {err}"
        );
        assert!(
            !res.exists() && !csv.exists(),
            "{flag}: an output was written"
        );
        eprintln!("{flag}: refused after {:?}", started.elapsed());
    }
    // an output that is a folder
    let out = isocorr(&["match", s(&a), s(&a), "--out", s(&d)]);
    assert_eq!(out.status.code(), Some(4));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is a folder"));
    // render and eval check theirs too
    let out = isocorr(&["render", "nowhere.json", "--png", s(&missing.join("p.png"))]);
    assert_eq!(out.status.code(), Some(4));
}

#[test]
fn eval_resume_redoes_a_row_whose_options_changed() {
    let d = tmp("resume-opts");
    let m = d.join("m.csv");
    let row = |dims: u32| {
        format!(
            "name,source,target,ground_truth,bases,dims\np,builtin:creature:1,builtin:creature:4,identity,40,{dims}\nq,builtin:creature:2,builtin:creature:5,identity,40,4\n"
        )
    };
    std::fs::write(&m, row(4)).unwrap();
    let out = d.join("out");
    let r = isocorr(&["eval", s(&m), "--out", s(&out), "-q"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        json(&out.join("pairs/p.json"))["options"]["spectral"]["dims"],
        4
    );
    let kept = std::fs::metadata(out.join("pairs/q.json"))
        .unwrap()
        .modified()
        .unwrap();
    std::fs::write(&m, row(5)).unwrap();
    let r = isocorr(&["eval", s(&m), "--out", s(&out), "-q", "--resume"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        json(&out.join("pairs/p.json"))["options"]["spectral"]["dims"],
        5,
        "the changed row was not redone"
    );
    assert_eq!(
        std::fs::metadata(out.join("pairs/q.json"))
            .unwrap()
            .modified()
            .unwrap(),
        kept,
        "an unchanged row was redone"
    );
}

#[test]
fn group_defaults_to_the_source_folder_and_help_gives_the_manifest_format() {
    let d = tmp("group");
    std::fs::create_dir_all(d.join("horses")).unwrap();
    let a = d.join("horses/h0.off");
    assert!(isocorr(&["synth", "creature", "--out", s(&a)])
        .status
        .success());
    std::fs::write(
        d.join("m.csv"),
        "name,source,target,ground_truth,bases\ncat0,horses/h0.off,builtin:creature:2,identity,40\n",
    )
    .unwrap();
    let out = d.join("out");
    let r = isocorr(&["eval", s(&d.join("m.csv")), "--out", s(&out), "-q"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        csv.lines().skip(1).all(|l| l.starts_with("cat0,horses,")),
        "{csv}"
    );
    let help = isocorr(&["help", "eval"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(
        text.contains("name,source,target,ground_truth")
            && text.contains("parent folder")
            && !text.contains("see `isocorr help eval`"),
        "{text}"
    );
}

#[test]
fn negative_radius_is_a_range_error_and_dims_follow_the_library() {
    let d = tmp("neg");
    let a = d.join("a.off");
    assert!(isocorr(&["synth", "sphere", "--out", s(&a)])
        .status
        .success());
    let res = d.join("r.json");
    let out = isocorr(&["match", s(&a), s(&a), "--out", s(&res), "--radius", "-0.1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--radius must be in (0, 1]"), "{err}");
    let out = isocorr(&["sample", s(&a), "--out", s(&res), "--radius", "-0.1"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--radius must be in (0, 1]"));
    // the CLI's limit is the library's (20), stated in the help
    let out = isocorr(&["match", s(&a), s(&a), "--out", s(&res), "--dims", "21"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(err.contains("between 1 and 20"), "{err}");
    let help = String::from_utf8_lossy(&isocorr(&["help", "match"]).stdout).to_string();
    assert!(help.contains("at most 20"), "{help}");
    assert!(!res.exists());
}

#[test]
fn off_data_after_the_last_face_warns_on_stderr_and_in_the_result() {
    let d = tmp("trailing");
    let a = d.join("a.off");
    assert!(isocorr(&["synth", "creature", "--out", s(&a)])
        .status
        .success());
    let mut text = std::fs::read_to_string(&a).unwrap();
    text += "3 0 1 2\n";
    let b = d.join("extra.off");
    std::fs::write(&b, text).unwrap();
    let res = d.join("r.json");
    let out = isocorr(&[
        "match",
        s(&b),
        s(&a),
        "--out",
        s(&res),
        "-q",
        "--bases",
        "40",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning")
            && err.contains("extra.off")
            && err.contains("after the last element"),
        "{err}"
    );
    let v = json(&res);
    assert!(
        v["warnings"].as_array().unwrap().iter().any(|w| {
            let w = w.as_str().unwrap();
            w.contains("extra.off") && w.contains("after the last element")
        }),
        "{}",
        v["warnings"]
    );
    assert!(v["source"]["warnings"][0]
        .as_str()
        .unwrap()
        .contains("1 line(s)"));
}

/// Above 300 bases the EM starts are screened on a coarse sampling (issue
/// 12): the summary says so (it would otherwise read "4 EM start(s)" with
/// no word of the 64 screened) and the result records the same numbers.
#[test]
fn a_screened_match_says_how_many_starts_it_screened() {
    let d = tmp("screened");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    assert!(isocorr(&["synth", "creature", "--out", s(&a)])
        .status
        .success());
    assert!(
        isocorr(&["synth", "creature", "--pose", "3", "--out", s(&b)])
            .status
            .success()
    );
    let res = d.join("r.json");
    let out = isocorr(&["match", s(&a), s(&b), "--bases", "350", "--out", s(&res)]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sc = &json(&res)["confidence"]["screening"];
    let line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("screening"))
        .unwrap_or_else(|| panic!("no screening line in {stdout}"));
    let expected = format!(
        "{} starts ran EM on {} × {} coarse bases ({} distinct coarse map(s)); the {} best ran at full size",
        sc["starts"],
        sc["coarse_bases"][0],
        sc["coarse_bases"][1],
        sc["distinct_coarse_maps"],
        sc["kept"].as_array().map_or(0, |k| k.len())
    );
    assert!(line.contains(&expected), "{line} vs {expected}");
    assert_eq!(
        json(&res)["hypotheses"].as_array().map(|h| h.len()),
        Some(4)
    );
    // and a default-size match has neither
    let small = isocorr(&["match", s(&a), s(&b), "--out", s(&res)]);
    assert!(!String::from_utf8_lossy(&small.stdout).contains("screening"));
    assert!(json(&res)["confidence"].get("screening").is_none());
    // --no-screen runs every start at full size
    let full = isocorr(&[
        "match",
        s(&a),
        s(&b),
        "--bases",
        "350",
        "--no-screen",
        "--out",
        s(&res),
    ]);
    assert!(full.status.success());
    assert!(!String::from_utf8_lossy(&full.stdout).contains("screening"));
    let v = json(&res);
    assert!(v["confidence"].get("screening").is_none());
    assert!(v["hypotheses"].as_array().map_or(0, |h| h.len()) > 4);
}
