//! `isocorr render RESULT.json --png OUT.png`: both meshes side by side,
//! matched bases in shared colours, the worst matches as bold lines.

use crate::{CliError, CliResult, Failure};
use clap::{Args, ValueEnum};
use isocorr::mesh::io::write_atomic;
use isocorr::mesh::TriMesh;
use isocorr_render::{
    graph_colours, pair_html, spread_colours, write_pair_png, ErrorPanel, HtmlMap, MeshRef,
    PairPicture, View,
};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// A result written by `isocorr match`, `demo` or `eval`.
    result: PathBuf,
    /// Output PNG (a picture of one map).
    #[arg(long, required_unless_present = "html")]
    png: Option<PathBuf>,
    /// Output HTML: an interactive 3D page of all maps, self-contained.
    #[arg(long)]
    html: Option<PathBuf>,
    /// Which map to draw.
    #[arg(long, value_enum, default_value_t = MapChoice::ManyToOne)]
    map: MapChoice,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1600x800")]
    size: String,
    /// Camera: auto (principal axes), front, side, top, back.
    #[arg(long, value_enum, default_value_t = ViewChoice::Auto)]
    view: ViewChoice,
    /// Add a panel below: the target coloured by ground-truth error (needs
    /// a result with ground truth); the image grows by half its height.
    #[arg(long)]
    error_panel: bool,
    /// Source mesh, instead of the path in RESULT.json.
    #[arg(long)]
    source: Option<PathBuf>,
    /// Target mesh, instead of the path in RESULT.json.
    #[arg(long)]
    target: Option<PathBuf>,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum MapChoice {
    /// The initial one-to-one map (assignment on the spectral cost).
    InitialOneToOne,
    /// The final one-to-one map.
    OneToOne,
    /// The final many-to-one map.
    ManyToOne,
    /// The spectral baseline.
    SpectralBaseline,
}

impl MapChoice {
    fn key(self) -> &'static str {
        match self {
            MapChoice::InitialOneToOne => "initial_one_to_one",
            MapChoice::OneToOne => "one_to_one",
            MapChoice::ManyToOne => "many_to_one",
            MapChoice::SpectralBaseline => "spectral_baseline",
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum ViewChoice {
    Auto,
    Front,
    Side,
    Top,
    Back,
}

fn bad(path: &Path, msg: impl std::fmt::Display) -> CliError {
    CliError::new(
        Failure::BadInput,
        anyhow::anyhow!("{}: {msg}", path.display()),
    )
}

/// A mesh named in a result: a file, or a built-in name.
fn mesh_at(p: &str) -> CliResult<TriMesh> {
    crate::commands::named_mesh(p, Path::new(p))
}

pub fn parse_size(s: &str) -> CliResult<(u32, u32)> {
    let err = || {
        CliError::new(
            Failure::BadOptions,
            anyhow::anyhow!("--size must be WIDTHxHEIGHT between 64 and 8192, got {s:?}"),
        )
    };
    let (w, h) = s.split_once('x').ok_or_else(err)?;
    let (w, h): (u32, u32) = (w.parse().map_err(|_| err())?, h.parse().map_err(|_| err())?);
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        return Err(err());
    }
    Ok((w, h))
}

/// The meshes a result names (or the given ones).
fn result_meshes(
    value: &serde_json::Value,
    result_path: &Path,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<(TriMesh, TriMesh)> {
    if let Some(m) = meshes {
        return Ok(m);
    }
    let path = |side: &str| {
        value[side]["path"]
            .as_str()
            .map(str::to_string)
            .ok_or_else(|| bad(result_path, format!("no {side}.path")))
    };
    let (s, t) = rayon::join(|| mesh_at(&path("source")?), || mesh_at(&path("target")?));
    Ok((s?, t?))
}

/// A map of a result as vertex pairs, checked against the meshes.
fn result_pairs(
    value: &serde_json::Value,
    result_path: &Path,
    key: &str,
    source: &TriMesh,
    target: &TriMesh,
) -> CliResult<Vec<(u32, u32)>> {
    let pairs: Vec<(u32, u32)> = value["maps"][key]
        .as_array()
        .ok_or_else(|| bad(result_path, format!("no map '{key}'")))?
        .iter()
        .map(|p| Some((p.get(0)?.as_u64()? as u32, p.get(1)?.as_u64()? as u32)))
        .collect::<Option<_>>()
        .ok_or_else(|| bad(result_path, "a map pair is not two vertex ids"))?;
    for &(s, t) in &pairs {
        if s as usize >= source.n_vertices() || t as usize >= target.n_vertices() {
            return Err(bad(
                result_path,
                format!(
                    "pair ({s}, {t}) is outside the meshes: is this the right result for them?"
                ),
            ));
        }
    }
    Ok(pairs)
}

/// Colours in pictures and pages.
const PALETTE: usize = 24;

/// Colour index (into a palette of `PALETTE`) of each source base vertex,
/// such that neighbouring bases differ: greedy colouring of the base
/// neighbourhood graph in RESULT.json. Each target shares its source's.
fn base_colours(value: &serde_json::Value) -> impl Fn(u32) -> usize {
    let bases: Vec<u64> = value["source"]["bases"]
        .as_array()
        .map(|b| b.iter().filter_map(|x| x.as_u64()).collect())
        .unwrap_or_default();
    let rank = |v: u64, bases: &[u64]| bases.iter().position(|&b| b == v);
    let graph: Vec<Vec<usize>> = (0..bases.len())
        .map(|b| {
            value["source"]["neighbours"][b]
                .as_array()
                .map(|n| n.iter().filter_map(|x| rank(x.as_u64()?, &bases)).collect())
                .unwrap_or_default()
        })
        .collect();
    let idx = graph_colours(&graph, PALETTE);
    move |s: u32| {
        rank(s as u64, &bases)
            .map(|r| idx[r])
            .unwrap_or(s as usize % PALETTE)
    }
}

/// Write the interactive page of every map of a result.
pub fn render_html(
    value: &serde_json::Value,
    result_path: &Path,
    html: &Path,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<()> {
    let (source, target) = result_meshes(value, result_path, meshes)?;
    let colour = base_colours(value);
    let r = value["radius"].as_f64().unwrap_or(1.0);
    let mut owned = Vec::new();
    for (key, label) in [
        ("one_to_one", "final one-to-one"),
        ("many_to_one", "final many-to-one"),
        ("initial_one_to_one", "initial one-to-one"),
        ("spectral_baseline", "spectral baseline"),
    ] {
        if value["maps"][key].is_null() {
            continue;
        }
        let pairs = result_pairs(value, result_path, key, &source, &target)?;
        let d_iso: Vec<f64> = value["pair_errors"][key]["d_iso"]
            .as_array()
            .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(0.0) / r).collect())
            .unwrap_or_else(|| vec![0.0; pairs.len()]);
        let colours: Vec<usize> = pairs.iter().map(|p| colour(p.0)).collect();
        owned.push((key, label, pairs, d_iso, colours));
    }
    let maps: Vec<HtmlMap> = owned
        .iter()
        .map(|(name, label, pairs, d_iso, colour)| HtmlMap {
            name,
            label,
            pairs,
            d_iso_r: d_iso,
            colour,
        })
        .collect();
    let title = format!(
        "{} → {}",
        value["source"]["path"].as_str().unwrap_or("source"),
        value["target"]["path"].as_str().unwrap_or("target")
    );
    let page = pair_html(
        &title,
        &MeshRef {
            positions: &source.positions,
            faces: &source.faces,
        },
        &MeshRef {
            positions: &target.positions,
            faces: &target.faces,
        },
        &maps,
    );
    write_atomic(html, page.as_bytes()).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot write {}: {e}", html.display()),
        )
    })
}

/// Draw `map` of the result `value` into `png`.
#[allow(clippy::too_many_arguments)]
pub fn render_result(
    value: &serde_json::Value,
    result_path: &Path,
    map: MapChoice,
    png: &Path,
    size: (u32, u32),
    view: ViewChoice,
    error_panel: bool,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<()> {
    let (source, target) = result_meshes(value, result_path, meshes)?;
    let pairs = result_pairs(value, result_path, map.key(), &source, &target)?;
    let colour = base_colours(value);
    let palette = spread_colours(PALETTE);
    let colour_of = |s: u32| palette[colour(s)];
    let worst = |key: &str| -> Vec<usize> {
        let e: Vec<Option<f64>> = value["pair_errors"][map.key()][key]
            .as_array()
            .map(|a| a.iter().map(|x| x.as_f64()).collect())
            .unwrap_or_default();
        let mut idx: Vec<usize> = (0..e.len()).filter(|&k| e[k].is_some()).collect();
        idx.sort_by(|&a, &b| e[b].unwrap_or(0.0).total_cmp(&e[a].unwrap_or(0.0)));
        idx.truncate((pairs.len() / 20).max(3).min(idx.len()));
        idx
    };
    let mut lines: Vec<(u32, u32, [u8; 3])> = worst("d_iso")
        .into_iter()
        .map(|k| (pairs[k].0, pairs[k].1, [220, 30, 30]))
        .collect();
    lines.extend(
        worst("d_grd")
            .into_iter()
            .map(|k| (pairs[k].0, pairs[k].1, [30, 60, 220])),
    );
    let pic = PairPicture {
        source: MeshRef {
            positions: &source.positions,
            faces: &source.faces,
        },
        target: MeshRef {
            positions: &target.positions,
            faces: &target.faces,
        },
        pairs: pairs.iter().map(|&(s, t)| (s, t, colour_of(s))).collect(),
        lines,
        width: size.0,
        height: size.1,
        error_panel: if error_panel {
            Some(error_panel_of(value, result_path, map, &pairs, &target)?)
        } else {
            None
        },
        view: match view {
            ViewChoice::Auto => View::Auto,
            ViewChoice::Front => View::Front,
            ViewChoice::Side => View::Side,
            ViewChoice::Top => View::Top,
            ViewChoice::Back => View::Back,
        },
    };
    write_pair_png(png, &pic).map_err(|e| CliError::new(Failure::Io, e))
}

/// Per target vertex, the ground-truth error (in r) of the matched target
/// base nearest to it (Euclidean nearest: this is a picture); bases matched
/// by several sources get the mean of their errors.
fn error_panel_of(
    value: &serde_json::Value,
    result_path: &Path,
    map: MapChoice,
    pairs: &[(u32, u32)],
    target: &TriMesh,
) -> CliResult<ErrorPanel> {
    let r = value["radius"].as_f64().unwrap_or(1.0);
    let errors: Vec<Option<f64>> = value["pair_errors"][map.key()]["d_grd"]
        .as_array()
        .ok_or_else(|| {
            bad(
                result_path,
                "--error-panel needs a result with ground truth (per-pair d_grd)",
            )
        })?
        .iter()
        .map(|x| x.as_f64().map(|e| e / r))
        .collect();
    let mut per_base: std::collections::BTreeMap<u32, (f64, usize)> = Default::default();
    for (&(_, t), e) in pairs.iter().zip(&errors) {
        if let Some(e) = e {
            let entry = per_base.entry(t).or_default();
            entry.0 += e;
            entry.1 += 1;
        }
    }
    let bases: Vec<(u32, f64)> = per_base
        .into_iter()
        .map(|(t, (sum, n))| (t, sum / n as f64))
        .collect();
    if bases.is_empty() {
        return Err(bad(result_path, "no pair has a known ground-truth error"));
    }
    let d2 = |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>();
    let vertex_error = target
        .positions
        .iter()
        .map(|&p| {
            bases
                .iter()
                .min_by(|x, y| {
                    d2(p, target.positions[x.0 as usize])
                        .total_cmp(&d2(p, target.positions[y.0 as usize]))
                })
                .map(|b| b.1)
                .unwrap_or(f64::NAN)
        })
        .collect();
    let max = bases.iter().map(|b| b.1).fold(0.0, f64::max);
    Ok(ErrorPanel {
        vertex_error,
        max,
        label: "r".into(),
    })
}

pub fn render_command(a: RenderArgs) -> CliResult<()> {
    let size = parse_size(&a.size)?;
    let text = std::fs::read(&a.result).map_err(|e| bad(&a.result, format!("cannot read: {e}")))?;
    let value: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| bad(&a.result, format!("not a result JSON: {e}")))?;
    let meshes = match (&a.source, &a.target) {
        (Some(s), Some(t)) => Some((
            mesh_at(&s.display().to_string())?,
            mesh_at(&t.display().to_string())?,
        )),
        (None, None) => None,
        _ => {
            return Err(CliError::new(
                Failure::BadOptions,
                anyhow::anyhow!("give both --source and --target, or neither"),
            ))
        }
    };
    if let Some(html) = &a.html {
        render_html(&value, &a.result, html, meshes.clone())?;
        eprintln!("wrote {}", html.display());
    }
    if let Some(png) = &a.png {
        render_result(
            &value,
            &a.result,
            a.map,
            png,
            size,
            a.view,
            a.error_panel,
            meshes,
        )?;
        eprintln!(
            "wrote {} (red lines: worst d_iso; blue: worst ground-truth error)",
            png.display()
        );
    }
    Ok(())
}
