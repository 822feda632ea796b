//! Pictures of dense maps, the legend, and the corrupted-dense-map checks.

use super::{isocorr, json, s, tmp};
use std::path::{Path, PathBuf};

/// The demo's result with a dense map added: ground truth (identity: the
/// creature's poses share vertex order), per-vertex errors of 0 except a
/// marked band, and headline numbers.
pub(crate) fn dense_result(dir: &Path) -> PathBuf {
    let out = isocorr(&["demo", "--out", s(dir), "-q", "--bases", "40"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut v = json(&dir.join("result.json"));
    let n = v["source"]["vertices"].as_u64().unwrap();
    v["maps"]["dense"] = (0..n).collect::<Vec<u64>>().into();
    let errors: Vec<serde_json::Value> = (0..n)
        .map(|k| match k % 7 {
            0 => serde_json::Value::Null,
            1 => 0.02.into(),
            _ => 0.0.into(),
        })
        .collect();
    v["pair_errors"]["dense"] = serde_json::json!({ "d_grd": errors });
    v["measures"]["dense"] = serde_json::json!({ "princeton_mean": 0.001, "D_grd_r": 0.01 });
    let file = dir.join("dense.json");
    std::fs::write(&file, serde_json::to_vec(&v).unwrap()).unwrap();
    file
}

fn decode(path: &Path) -> image::RgbImage {
    image::open(path).unwrap().to_rgb8()
}

/// Pixels with a strong hue (not grey, not white) in columns x0..x1, rows y0..y1.
fn colourful(img: &image::RgbImage, x0: u32, x1: u32, y0: u32, y1: u32) -> usize {
    let mut n = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.get_pixel(x, y).0;
            let (hi, lo) = (*p.iter().max().unwrap(), *p.iter().min().unwrap());
            n += usize::from(hi - lo > 40);
        }
    }
    n
}

fn dark(img: &image::RgbImage, y0: u32, y1: u32) -> usize {
    let mut n = 0;
    for y in y0..y1 {
        for x in 0..img.width() {
            n += usize::from(img.get_pixel(x, y).0.iter().all(|&c| c < 100));
        }
    }
    n
}

#[test]
fn dense_map_picture_colours_both_halves_with_a_legend_and_error_panel() {
    let d = tmp("dense-png");
    let file = dense_result(&d);
    let png = d.join("dense.png");
    let r = isocorr(&[
        "render",
        s(&file),
        "--png",
        s(&png),
        "--map",
        "dense",
        "--size",
        "800x400",
        "--error-panel",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let img = decode(&png);
    assert_eq!((img.width(), img.height()), (800, 600));
    // both shapes in colours (the grey picture has none), above the legend
    let (l, rt) = (
        colourful(&img, 0, 400, 0, 300),
        colourful(&img, 400, 800, 0, 300),
    );
    assert!(
        l > 3000 && rt > 3000,
        "colourful pixels: left {l}, right {rt}"
    );
    // the identity map copies the colours: the halves agree closely
    assert!(
        (l as f64 - rt as f64).abs() < 0.1 * l as f64,
        "{l} against {rt}"
    );
    // the legend: text in the band just above the panel
    assert!(dark(&img, 330, 400) > 300, "no legend text");
    // the error panel below: coloured by error, with its colour bar
    assert!(colourful(&img, 0, 800, 400, 600) > 1000);
    // a sparse map's picture has grey shapes and the legend too
    let sparse = d.join("sparse.png");
    let r = isocorr(&["render", s(&file), "--png", s(&sparse), "--size", "800x400"]);
    assert!(r.status.success());
    let img = decode(&sparse);
    assert!(
        dark(&img, 330, 400) > 300,
        "no legend text in the sparse picture"
    );
    assert!(
        colourful(&img, 0, 400, 0, 300) < l / 2,
        "sparse shapes are grey"
    );
}

#[test]
fn dense_picture_without_per_vertex_errors_says_so() {
    let d = tmp("dense-no-errors");
    let file = dense_result(&d);
    let mut v = json(&file);
    v["pair_errors"]["dense"] = serde_json::Value::Null;
    std::fs::write(&file, serde_json::to_vec(&v).unwrap()).unwrap();
    let png = d.join("p.png");
    let r = isocorr(&[
        "render",
        s(&file),
        "--png",
        s(&png),
        "--map",
        "dense",
        "--size",
        "400x200",
        "--error-panel",
    ]);
    assert!(r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("pair_errors.dense.d_grd"), "{err}");
    // no panel: the asked size
    assert_eq!(decode(&png).height(), 200);
}

#[test]
fn a_corrupted_dense_map_is_refused_with_a_message() {
    let d = tmp("dense-bad");
    let file = dense_result(&d);
    let good = json(&file);
    let nt = good["target"]["vertices"].as_u64().unwrap();
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "short",
            Box::new(|v| {
                v["maps"]["dense"].as_array_mut().unwrap().pop();
            }),
            "maps.dense has",
        ),
        (
            "outside",
            Box::new(move |v| v["maps"]["dense"][3] = (nt + 1).into()),
            "maps.dense[3]",
        ),
        (
            "not-a-list",
            Box::new(|v| v["maps"]["dense"] = "x".into()),
            "maps.dense is not",
        ),
        (
            "errors",
            Box::new(|v| {
                v["pair_errors"]["dense"]["d_grd"]
                    .as_array_mut()
                    .unwrap()
                    .pop();
            }),
            "pair_errors.dense.d_grd has",
        ),
        (
            "negative",
            Box::new(|v| v["pair_errors"]["dense"]["d_grd"][1] = (-1.0).into()),
            "is not an error",
        ),
        (
            "refined-outside",
            Box::new(move |v| {
                v["maps"]["refined"] =
                    serde_json::json!([[v["source"]["bases"][0].clone(), nt + 9]])
            }),
            "maps.refined[0]",
        ),
    ];
    for (name, edit, needle) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let f = d.join(format!("{name}.json"));
        std::fs::write(&f, serde_json::to_vec(&v).unwrap()).unwrap();
        let png = d.join(format!("{name}.png"));
        let r = isocorr(&["render", s(&f), "--png", s(&png), "--map", "dense"]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(3), "{name}: {err}");
        assert!(err.contains(needle), "{name}: expected {needle:?} in {err}");
        assert!(!png.exists());
    }
    // a refined map joins source bases to any target vertex: accepted
    let mut v = good.clone();
    let pairs: Vec<serde_json::Value> = v["maps"]["many_to_one"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| serde_json::json!([p[0].clone(), 5]))
        .collect();
    v["maps"]["refined"] = pairs.into();
    let f = d.join("refined.json");
    std::fs::write(&f, serde_json::to_vec(&v).unwrap()).unwrap();
    let png = d.join("refined.png");
    let r = isocorr(&[
        "render",
        s(&f),
        "--png",
        s(&png),
        "--map",
        "refined",
        "--size",
        "300x200",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}
