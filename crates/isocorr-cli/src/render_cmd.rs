//! `isocorr render RESULT.json --png OUT.png`: both meshes side by side,
//! matched bases in shared colours, the worst matches as bold lines.

use crate::commands::{check_outputs, named_mesh};
use crate::result_file::{ResultFile, ResultMap};
use crate::{CliError, CliResult, Failure};
use clap::{Args, ValueEnum};
use isocorr::mesh::io::write_atomic;
use isocorr::mesh::TriMesh;
use isocorr_render::{
    graph_colours, pair_html, pair_png, spread_colours, ErrorPanel, HtmlMap, MeshRef, PairPicture,
    View,
};
use std::collections::HashMap;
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

/// The meshes a result names (or the given ones), loaded as the result
/// was made (`--largest-component` as recorded) and checked against it.
fn result_meshes(
    rf: &ResultFile,
    result_path: &Path,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<(TriMesh, TriMesh)> {
    let (s, t) = match meshes {
        Some(m) => m,
        None => {
            let load = |p: &str| named_mesh(p, Path::new(p), &rf.load).map(|(m, _)| m);
            let (s, t) = rayon::join(|| load(&rf.source.path), || load(&rf.target.path));
            (s?, t?)
        }
    };
    rf.check_meshes(result_path, &s, &t)?;
    Ok((s, t))
}

/// Colours in pictures and pages.
const PALETTE: usize = 24;

/// Colour index (into a palette of `PALETTE`) of each source base vertex,
/// such that neighbouring bases differ: greedy colouring of the base
/// neighbourhood graph in RESULT.json. Each target shares its source's.
fn base_colours(rf: &ResultFile) -> impl Fn(u32) -> usize + '_ {
    let bases = &rf.source.bases;
    let rank: HashMap<u32, usize> = bases.iter().enumerate().map(|(k, &b)| (b, k)).collect();
    let graph: Vec<Vec<usize>> = rf
        .source
        .neighbours
        .iter()
        .map(|w| w.iter().filter_map(|v| rank.get(v).copied()).collect())
        .collect();
    let idx = graph_colours(&graph, PALETTE);
    move |s: u32| {
        rank.get(&s)
            .map(|&r| idx[r])
            .unwrap_or(s as usize % PALETTE)
    }
}

fn write_output(path: &Path, bytes: &[u8]) -> CliResult<()> {
    write_atomic(path, bytes).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot write {}: {e}", path.display()),
        )
    })
}

/// Write the interactive page of every map of a result.
pub fn render_html(
    rf: &ResultFile,
    result_path: &Path,
    html: &Path,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<()> {
    let (source, target) = result_meshes(rf, result_path, meshes)?;
    let colour = base_colours(rf);
    let owned: Vec<(&ResultMap, Vec<f64>, Vec<usize>)> = rf
        .maps
        .iter()
        .map(|m| {
            let d_iso = m.d_iso.iter().map(|d| d / rf.radius).collect();
            let colours = m.pairs.iter().map(|p| colour(p.0)).collect();
            (m, d_iso, colours)
        })
        .collect();
    let maps: Vec<HtmlMap> = owned
        .iter()
        .map(|(m, d_iso, colour)| HtmlMap {
            name: m.key,
            label: m.label,
            pairs: &m.pairs,
            d_iso_r: d_iso,
            colour,
        })
        .collect();
    let title = format!("{} → {}", rf.source.path, rf.target.path);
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
    write_output(html, page.as_bytes())
}

/// Draw `map` of the result into `png`.
#[allow(clippy::too_many_arguments)]
pub fn render_result(
    rf: &ResultFile,
    result_path: &Path,
    map: MapChoice,
    png: &Path,
    size: (u32, u32),
    view: ViewChoice,
    error_panel: bool,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<()> {
    let m = rf.map(map.key(), result_path)?;
    if error_panel && m.d_grd.is_none() {
        return Err(bad(
            result_path,
            "--error-panel needs a result with ground truth (per-pair d_grd)",
        ));
    }
    let (source, target) = result_meshes(rf, result_path, meshes)?;
    let pairs = &m.pairs;
    let colour = base_colours(rf);
    let palette = spread_colours(PALETTE);
    let colour_of = |s: u32| palette[colour(s)];
    // the worst twentieth (at least 3) of the pairs by an error
    let worst = |e: &[Option<f64>]| -> Vec<usize> {
        let mut idx: Vec<usize> = (0..e.len()).filter(|&k| e[k].is_some()).collect();
        idx.sort_by(|&a, &b| e[b].unwrap_or(0.0).total_cmp(&e[a].unwrap_or(0.0)));
        idx.truncate((pairs.len() / 20).max(3).min(idx.len()));
        idx
    };
    let d_iso: Vec<Option<f64>> = m.d_iso.iter().copied().map(Some).collect();
    let mut lines: Vec<(u32, u32, [u8; 3])> = worst(&d_iso)
        .into_iter()
        .map(|k| (pairs[k].0, pairs[k].1, [220, 30, 30]))
        .collect();
    if let Some(d_grd) = &m.d_grd {
        lines.extend(
            worst(d_grd)
                .into_iter()
                .map(|k| (pairs[k].0, pairs[k].1, [30, 60, 220])),
        );
    }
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
        error_panel: match (&m.d_grd, error_panel) {
            (Some(d_grd), true) => Some(error_panel_of(
                rf.radius,
                result_path,
                pairs,
                d_grd,
                &target,
            )?),
            _ => None,
        },
        view: match view {
            ViewChoice::Auto => View::Auto,
            ViewChoice::Front => View::Front,
            ViewChoice::Side => View::Side,
            ViewChoice::Top => View::Top,
            ViewChoice::Back => View::Back,
        },
    };
    let bytes = pair_png(&pic).map_err(|e| CliError::new(Failure::Internal, e))?;
    write_output(png, &bytes)
}

/// Per target vertex, the ground-truth error (in r) of the matched target
/// base nearest to it (Euclidean nearest: this is a picture); bases matched
/// by several sources get the mean of their errors.
fn error_panel_of(
    radius: f64,
    result_path: &Path,
    pairs: &[(u32, u32)],
    d_grd: &[Option<f64>],
    target: &TriMesh,
) -> CliResult<ErrorPanel> {
    let mut per_base: std::collections::BTreeMap<u32, (f64, usize)> = Default::default();
    for (&(_, t), e) in pairs.iter().zip(d_grd) {
        if let Some(e) = e {
            let entry = per_base.entry(t).or_default();
            entry.0 += e / radius;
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
    let outputs: Vec<&Path> = a.png.iter().chain(&a.html).map(PathBuf::as_path).collect();
    check_outputs(&outputs)?;
    let text = std::fs::read(&a.result).map_err(|e| bad(&a.result, format!("cannot read: {e}")))?;
    let value: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| bad(&a.result, format!("not a result JSON: {e}")))?;
    let rf = ResultFile::check(&value, &a.result)?;
    let meshes = match (&a.source, &a.target) {
        (Some(s), Some(t)) => Some((
            named_mesh(&s.display().to_string(), s, &rf.load)?.0,
            named_mesh(&t.display().to_string(), t, &rf.load)?.0,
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
        render_html(&rf, &a.result, html, meshes.clone())?;
        eprintln!("wrote {}", html.display());
    }
    if let Some(png) = &a.png {
        render_result(
            &rf,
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
