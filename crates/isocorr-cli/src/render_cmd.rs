//! `isocorr render RESULT.json --png OUT.png`: both meshes side by side,
//! matched bases in shared colours, the worst matches as bold lines.

use crate::{CliError, CliResult, Failure};
use clap::{Args, ValueEnum};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, TriMesh};
use isocorr_render::{graph_colours, spread_colours, write_pair_png, MeshRef, PairPicture, View};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// A result written by `isocorr match`, `demo` or `eval`.
    result: PathBuf,
    /// Output PNG.
    #[arg(long)]
    png: PathBuf,
    /// Which map to draw.
    #[arg(long, value_enum, default_value_t = MapChoice::ManyToOne)]
    map: MapChoice,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1600x800")]
    size: String,
    /// Camera: auto (principal axes), front, side, top, back.
    #[arg(long, value_enum, default_value_t = ViewChoice::Auto)]
    view: ViewChoice,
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

/// A mesh named in a result: a file, or `builtin:creature:N`.
fn mesh_at(p: &str) -> CliResult<TriMesh> {
    if let Some(n) = p.strip_prefix("builtin:creature:") {
        let n: u32 = n
            .parse()
            .map_err(|_| bad(Path::new(p), "bad built-in pose"))?;
        return Ok(isocorr::synth::creature(&isocorr::synth::Pose::numbered(n)));
    }
    read_mesh(Path::new(p), &LoadOptions::default())
        .map(|l| l.mesh)
        .map_err(|e| CliError::new(Failure::BadInput, e))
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

/// Draw `map` of the result `value` into `png`.
pub fn render_result(
    value: &serde_json::Value,
    result_path: &Path,
    map: MapChoice,
    png: &Path,
    size: (u32, u32),
    view: ViewChoice,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<()> {
    let (source, target) = match meshes {
        Some(m) => m,
        None => {
            let path = |side: &str| {
                value[side]["path"]
                    .as_str()
                    .map(str::to_string)
                    .ok_or_else(|| bad(result_path, format!("no {side}.path")))
            };
            (mesh_at(&path("source")?)?, mesh_at(&path("target")?)?)
        }
    };
    let pairs: Vec<(u32, u32)> = value["maps"][map.key()]
        .as_array()
        .ok_or_else(|| bad(result_path, format!("no map '{}'", map.key())))?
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
    // Colour the source bases so that neighbouring bases differ (greedy
    // colouring of the base neighbourhood graph); each target shares its
    // source's colour.
    let bases: Vec<u64> = value["source"]["bases"]
        .as_array()
        .map(|b| b.iter().filter_map(|x| x.as_u64()).collect())
        .unwrap_or_default();
    let rank = |v: u64| bases.iter().position(|&b| b == v);
    let graph: Vec<Vec<usize>> = (0..bases.len())
        .map(|b| {
            value["source"]["neighbours"][b]
                .as_array()
                .map(|n| n.iter().filter_map(|x| rank(x.as_u64()?)).collect())
                .unwrap_or_default()
        })
        .collect();
    let colours = graph_colours(&graph, &spread_colours(24));
    let fallback = spread_colours(pairs.len().max(1));
    let colour_of = |s: u32| {
        rank(s as u64)
            .map(|r| colours[r])
            .unwrap_or(fallback[s as usize % fallback.len()])
    };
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
    render_result(&value, &a.result, a.map, &a.png, size, a.view, meshes)?;
    eprintln!(
        "wrote {} (red lines: worst d_iso; blue: worst ground-truth error)",
        a.png.display()
    );
    Ok(())
}
