//! `isocorr render RESULT.json --png OUT.png`: both meshes side by side,
//! the target rigidly moved onto the source by the map's pairs and seen
//! through one camera; matched bases in shared colours with numbers, the
//! worst matches as bold lines, a legend; or, for a dense map, the source
//! coloured by position and the target coloured through the map.

use crate::commands::{check_outputs, named_mesh};
use crate::{CliError, CliResult, Failure};
use clap::{Args, ValueEnum};
use isocorr::harness::{ResultFile, ResultMap};
use isocorr::mesh::io::write_atomic;
use isocorr::mesh::TriMesh;
use isocorr_render::{
    align_target, camera, dense_colours, graph_colours, pair_html, pair_png, spread_colours,
    up_axis, ErrorPanel, HtmlDense, HtmlMap, HtmlPage, MeshRef, PairPicture, PanelMesh, Rigid,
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
    /// Camera, one for both shapes (the target is first moved onto the
    /// source by the map's pairs): auto (a standing figure from the front,
    /// a long one in profile), front, side (profile), top, back.
    #[arg(long, value_enum, default_value_t = ViewChoice::Auto)]
    view: ViewChoice,
    /// The source's up axis in its file: auto (the rule in the README:
    /// +Y for a standing figure, else by the extents), x, y or z.
    #[arg(long, value_enum, default_value_t = UpChoice::Auto)]
    up: UpChoice,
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
    /// The vertex-level refined map (`maps.refined`).
    Refined,
    /// The dense map (`maps.dense`): a picture in colours.
    Dense,
}

impl MapChoice {
    fn key(self) -> &'static str {
        match self {
            MapChoice::InitialOneToOne => "initial_one_to_one",
            MapChoice::OneToOne => "one_to_one",
            MapChoice::ManyToOne => "many_to_one",
            MapChoice::SpectralBaseline => "spectral_baseline",
            MapChoice::Refined => "refined",
            MapChoice::Dense => "dense",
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

impl ViewChoice {
    fn view(self) -> View {
        match self {
            ViewChoice::Auto => View::Auto,
            ViewChoice::Front => View::Front,
            ViewChoice::Side => View::Side,
            ViewChoice::Top => View::Top,
            ViewChoice::Back => View::Back,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, Default)]
pub enum UpChoice {
    #[default]
    Auto,
    X,
    Y,
    Z,
}

impl UpChoice {
    fn up(self, positions: &[[f64; 3]]) -> [f64; 3] {
        match self {
            UpChoice::Auto => up_axis(positions),
            UpChoice::X => [1.0, 0.0, 0.0],
            UpChoice::Y => [0.0, 1.0, 0.0],
            UpChoice::Z => [0.0, 0.0, 1.0],
        }
    }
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

/// The target moved onto the source by `pairs` (Kabsch: rotation and
/// translation, never a mirror), and a legend line saying so.
fn aligned_target(
    source: &TriMesh,
    target: &TriMesh,
    pairs: &[(u32, u32)],
    what: &str,
) -> (Vec<[f64; 3]>, String) {
    match align_target(&source.positions, &target.positions, pairs) {
        Some(fit) => {
            let moved = target.positions.iter().map(|&p| fit.apply(p)).collect();
            (
                moved,
                format!(
                    "target rigidly moved onto the source by the {} pairs of {what} (Kabsch, no mirror); one camera for both",
                    pairs.len()
                ),
            )
        }
        None => (
            target.positions.iter().map(|&p| Rigid::IDENTITY.apply(p)).collect(),
            format!("target as in its file ({what} has too few pairs to fit a rotation); one camera for both"),
        ),
    }
}

/// The dense map's pairs (every source vertex), for the alignment.
fn dense_pairs(target_of: &[u32]) -> Vec<(u32, u32)> {
    target_of
        .iter()
        .enumerate()
        .map(|(s, &t)| (s as u32, t))
        .collect()
}

/// The worst twentieth (at least 3) of the pairs by an error, worst first.
fn worst(e: &[Option<f64>], n_pairs: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..e.len()).filter(|&k| e[k].is_some()).collect();
    idx.sort_by(|&a, &b| e[b].unwrap_or(0.0).total_cmp(&e[a].unwrap_or(0.0)));
    idx.truncate((n_pairs / 20).max(3).min(idx.len()));
    idx
}

/// The source base number (index among the source bases) of each pair.
fn base_numbers(rf: &ResultFile, pairs: &[(u32, u32)]) -> Vec<u32> {
    let rank: HashMap<u32, u32> = rf
        .source
        .bases
        .iter()
        .enumerate()
        .map(|(k, &b)| (b, k as u32))
        .collect();
    pairs
        .iter()
        .map(|p| rank.get(&p.0).copied().unwrap_or(p.0))
        .collect()
}

/// The legend line of the dense colours.
fn dense_legend(unhit: usize, unreached: usize, n_target: usize) -> Vec<String> {
    let mut l = vec![
        "left: the source coloured by position (red grows to the right, green upwards, blue towards you); right: the target coloured through the map".into(),
        format!(
            "each target vertex: mean colour of the source vertices sent to it; {unhit} of {n_target} ({:.1} %) receive none and take the colour of the nearest hit vertex along the surface",
            100.0 * unhit as f64 / n_target.max(1) as f64
        ),
    ];
    if unreached > 0 {
        l.push(format!(
            "{unreached} target vertices on components no source vertex reaches are grey"
        ));
    }
    l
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
    // align by the dense map when there is one, else by the reported map
    let (align_pairs, align_what) = match (&rf.dense, rf.result_map.as_deref()) {
        (Some(d), _) => (dense_pairs(&d.target_of), "the dense map".to_string()),
        (None, key) => {
            let m = key
                .and_then(|k| rf.maps.iter().find(|m| m.key == k))
                .or(rf.maps.first())
                .ok_or_else(|| bad(result_path, "it holds no map"))?;
            (m.pairs.clone(), format!("the {} map", m.label))
        }
    };
    let (moved, alignment) = aligned_target(&source, &target, &align_pairs, &align_what);
    let axes = camera(&source.positions, up_axis(&source.positions), View::Auto);
    // per map: d_iso and d_grd in r, colour indices, base numbers
    type PageMap<'a> = (
        &'a ResultMap,
        Vec<f64>,
        Vec<Option<f64>>,
        Vec<usize>,
        Vec<u32>,
    );
    let owned: Vec<PageMap> = rf
        .maps
        .iter()
        .map(|m| {
            let d_iso = m.d_iso.iter().map(|d| d / rf.radius).collect();
            let d_grd = m
                .d_grd
                .iter()
                .flatten()
                .map(|d| d.map(|d| d / rf.radius))
                .collect();
            let colours = m.pairs.iter().map(|p| colour(p.0)).collect();
            (m, d_iso, d_grd, colours, base_numbers(rf, &m.pairs))
        })
        .collect();
    // the reported map first
    let mut order: Vec<usize> = (0..owned.len()).collect();
    if let Some(k) = rf.result_map.as_deref() {
        order.sort_by_key(|&i| owned[i].0.key != k);
    }
    let maps: Vec<HtmlMap> = order
        .iter()
        .map(|&i| {
            let (m, d_iso, d_grd, colour, number) = &owned[i];
            HtmlMap {
                name: m.key,
                label: m.label,
                pairs: &m.pairs,
                d_iso_r: d_iso,
                d_grd_r: d_grd,
                colour,
                number,
                headline: m.headline.text(),
            }
        })
        .collect();
    let source_ref = MeshRef {
        positions: &source.positions,
        faces: &source.faces,
    };
    let target_ref = MeshRef {
        positions: &moved,
        faces: &target.faces,
    };
    let dense = rf.dense.as_ref().map(|d| {
        (
            d,
            dense_colours(&source_ref, &target_ref, &d.target_of, axes),
        )
    });
    let dense_errors: Vec<f64> = rf
        .dense
        .as_ref()
        .and_then(|d| d.d_grd.as_ref())
        .map(|e| {
            e.iter()
                .map(|x| x.map_or(f64::NAN, |x| x / rf.radius))
                .collect()
        })
        .unwrap_or_default();
    let title = format!("{} → {}", rf.source.path, rf.target.path);
    let page = pair_html(&HtmlPage {
        title: &title,
        source: source_ref,
        target: MeshRef {
            positions: &moved,
            faces: &target.faces,
        },
        camera: axes,
        alignment,
        maps,
        dense: dense.as_ref().map(|(d, c)| HtmlDense {
            colours: &c.colours,
            error_r: &dense_errors,
            headline: d.headline.text(),
            legend: dense_legend(c.unhit, c.unreached, target.n_vertices()).join(". "),
        }),
    });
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
    up: UpChoice,
    error_panel: bool,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<()> {
    if let MapChoice::Dense = map {
        return render_dense(rf, result_path, png, size, view, up, error_panel, meshes);
    }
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
    let d_iso: Vec<Option<f64>> = m.d_iso.iter().copied().map(Some).collect();
    let red = worst(&d_iso, pairs.len());
    let mut lines: Vec<(u32, u32, [u8; 3])> = red
        .iter()
        .map(|&k| (pairs[k].0, pairs[k].1, [220, 30, 30]))
        .collect();
    let blue = m.d_grd.as_ref().map(|d| worst(d, pairs.len()));
    if let Some(blue) = &blue {
        lines.extend(
            blue.iter()
                .map(|&k| (pairs[k].0, pairs[k].1, [30, 60, 220])),
        );
    }
    let (moved, alignment) = aligned_target(&source, &target, pairs, "this map");
    let up_dir = up.up(&source.positions);
    let mut legend = vec![
        format!(
            "map: {} ({} pairs) · {}",
            m.label,
            pairs.len(),
            m.headline.text()
        ),
        "discs: matched bases; a source base and its partner share a colour and a number (a target disc lists every source sent to it; pale: hidden behind the surface)".to_string(),
        match &blue {
            Some(b) => format!(
                "red lines: the {} worst pairs by d_iso (isometric distortion); blue lines: the {} worst by ground-truth error",
                red.len(),
                b.len()
            ),
            None => format!(
                "red lines: the {} worst pairs by d_iso (isometric distortion); no ground truth, so no blue lines",
                red.len()
            ),
        },
        format!("view: {} · {alignment}", format!("{view:?}").to_lowercase()),
    ];
    if error_panel {
        legend.push("below: the target coloured by the ground-truth error of the matched target base nearest each vertex".into());
    }
    let panel = match (&m.d_grd, error_panel) {
        (Some(d_grd), true) => Some(error_panel_of(
            rf.radius,
            result_path,
            pairs,
            d_grd,
            &target,
        )?),
        _ => None,
    };
    let pic = PairPicture {
        source: MeshRef {
            positions: &source.positions,
            faces: &source.faces,
        },
        target: MeshRef {
            positions: &moved,
            faces: &target.faces,
        },
        pairs: pairs.iter().map(|&(s, t)| (s, t, colour_of(s))).collect(),
        pair_labels: base_numbers(rf, pairs),
        lines,
        surface_colours: None,
        width: size.0,
        height: size.1,
        error_panel: panel,
        view: view.view(),
        up: Some(up_dir),
        legend,
    };
    let bytes = pair_png(&pic).map_err(|e| CliError::new(Failure::Internal, e))?;
    write_output(png, &bytes)
}

/// The dense map's picture: source coloured by position, target through
/// the map; with `error_panel` and per-vertex errors in the result, the
/// source coloured by each vertex's ground-truth error below.
#[allow(clippy::too_many_arguments)]
fn render_dense(
    rf: &ResultFile,
    result_path: &Path,
    png: &Path,
    size: (u32, u32),
    view: ViewChoice,
    up: UpChoice,
    error_panel: bool,
    meshes: Option<(TriMesh, TriMesh)>,
) -> CliResult<()> {
    let d = rf.dense.as_ref().ok_or_else(|| {
        bad(
            result_path,
            "no map 'dense' (maps.dense): run match with --dense",
        )
    })?;
    let (source, target) = result_meshes(rf, result_path, meshes)?;
    let (moved, alignment) = aligned_target(
        &source,
        &target,
        &dense_pairs(&d.target_of),
        "the dense map",
    );
    let up_dir = up.up(&source.positions);
    let axes = camera(&source.positions, up_dir, view.view());
    let source_ref = MeshRef {
        positions: &source.positions,
        faces: &source.faces,
    };
    let target_ref = MeshRef {
        positions: &moved,
        faces: &target.faces,
    };
    let colours = dense_colours(&source_ref, &target_ref, &d.target_of, axes);
    let mut legend = vec![format!(
        "map: dense (every one of the {} source vertices → a target vertex) · {}",
        d.target_of.len(),
        d.headline.text()
    )];
    legend.extend(dense_legend(
        colours.unhit,
        colours.unreached,
        target.n_vertices(),
    ));
    legend.push(format!(
        "view: {} · {alignment}",
        format!("{view:?}").to_lowercase()
    ));
    let panel = match (&d.d_grd, error_panel) {
        (Some(e), true) => {
            let vertex_error: Vec<f64> = e
                .iter()
                .map(|x| x.map_or(f64::NAN, |x| x / rf.radius))
                .collect();
            let max = vertex_error
                .iter()
                .copied()
                .filter(|x| x.is_finite())
                .fold(0.0, f64::max);
            legend.push("below: the source coloured by the ground-truth geodesic error of each vertex's match (grey: unknown)".into());
            Some(ErrorPanel {
                vertex_error,
                mesh: PanelMesh::Source,
                max,
                label: "r".into(),
                title: "ground-truth error of each source vertex's match (dense map)".into(),
            })
        }
        (None, true) => {
            eprintln!(
                "note: {} has no per-vertex errors of the dense map (pair_errors.dense.d_grd): no error panel",
                result_path.display()
            );
            legend.push("no error panel: the result holds no per-vertex ground-truth errors of the dense map (pair_errors.dense.d_grd)".into());
            None
        }
        _ => None,
    };
    let pic = PairPicture {
        source: source_ref,
        target: target_ref,
        pairs: Vec::new(),
        pair_labels: Vec::new(),
        lines: Vec::new(),
        surface_colours: Some(colours.colours),
        width: size.0,
        height: size.1,
        view: view.view(),
        up: Some(up_dir),
        legend,
        error_panel: panel,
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
        mesh: PanelMesh::Target,
        max,
        label: "r".into(),
        title: "ground-truth error of the matched base nearest each vertex".into(),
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
            a.up,
            a.error_panel,
            meshes,
        )?;
        eprintln!("wrote {}", png.display());
    }
    Ok(())
}
