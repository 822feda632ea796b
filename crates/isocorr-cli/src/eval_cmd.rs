//! `isocorr eval MANIFEST --out DIR`: run every pair of a manifest, keep
//! going past failures, and write per-pair results, `summary.csv` and
//! `summary.md` (tables grouped like the paper's Table 2, with the paper's
//! numbers beside ours). The manifest format is [`MANIFEST_FORMAT`].

use crate::commands::{named_mesh, print_stdout, SpacingArgs, BUILTIN_CREATURE};
use crate::match_cmd::{fmt_measures, run_match, Input, MethodArgs, Timing};
use crate::result_file::ResultFile;
use crate::{CliError, CliResult, Failure};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use isocorr::eval::{GroundTruth, Landmarks, MapMeasures};
use isocorr::geodesic::Method;
use isocorr::hypotheses::Verdict;
use isocorr::mesh::io::write_atomic;
use isocorr::mesh::{LoadOptions, MeshWarning, TriMesh};
use isocorr::pipeline::{Match, MatchMeasures, PreparedMesh};
use isocorr::Parallelism;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The manifest format, shown by `isocorr help eval`.
pub const MANIFEST_FORMAT: &str = "\
MANIFEST FORMAT
  A CSV file, one pair per line, with a header line naming the columns (in any order):
    name,source,target,ground_truth      required
    group                                optional; without it, a pair's group is the name of the
                                         parent folder of its source file (`builtin` for built-in
                                         shapes): summary.md has one table per group
    landmarks,symmetry                   optional; TOSCA-style .pid and .sym.info files of the source,
                                         for the left/right flip check (both or neither)
    radius,bases,dims,max_iters          optional per-row options, as --radius, --bases, --dims,
                                         --max-iters of `isocorr match` (empty cell: the default)
    largest_component                    optional; `true` keeps each mesh's largest component
    allow_reflection                     optional; `true` accepts mirror-image maps, as
                                         --allow-reflection of `isocorr match`
    starts                               optional; EM starts, as --starts (1: the paper's single start)
    table3                               optional; puts the pair in a category of the paper's
                                         Table 3: within_humans, within_animals or across_humans
  No quoting: cells must not contain commas. Empty lines and lines starting with # are skipped.
  name: letters, digits, '-', '_' and '.', unique; the result goes to OUT/pairs/NAME.json.
  source, target: mesh files relative to the manifest's folder; `$ISOCORR_DATA/...` is resolved in
    the data folder (--data, else the ISOCORR_DATA variable, else ../shared/data);
    `builtin:creature:N` is pose N of the built-in creature.
  ground_truth: `identity` (same vertex order), `none`, or a file of `source_vertex target_vertex`
    lines (0-based).

  Example:
    name,group,source,target,ground_truth,bases
    cat0-cat2,tosca,$ISOCORR_DATA/tosca/cat0.off,$ISOCORR_DATA/tosca/cat2.off,identity,100

  --resume keeps a result only if it was made from the same row (every cell but name and group):
  rows whose cells changed are run again.
";

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Manifest CSV (format below, under MANIFEST FORMAT).
    manifest: PathBuf,
    /// Output folder: pairs/<name>.json, summary.csv, summary.md.
    #[arg(long)]
    out: PathBuf,
    /// Pairs run at once (each pair also uses the thread pool).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Data folder for `$ISOCORR_DATA/` paths [default: $ISOCORR_DATA, else ../shared/data].
    #[arg(long)]
    data: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Skip pairs whose `pairs/<name>.json` is already complete and was made
    /// from the same manifest row (after an interrupted run: results are
    /// written atomically, so a file that is there is whole); rows whose
    /// cells changed are run again.
    #[arg(long)]
    resume: bool,
    /// Geodesics of the method for every pair: `dijkstra` (the paper) or `fmm`.
    #[arg(long, default_value = "dijkstra", value_parser = parse_method)]
    geodesics: Method,
    /// Geodesics of the ground-truth measures: `fmm` (default) or `dijkstra`.
    #[arg(long, default_value = "fmm", value_parser = parse_method)]
    truth_geodesics: Method,
    /// Score another method's dense maps too (repeatable): NAME=DIR reads
    /// DIR/<pair>/dense.csv (`source_vertex,target_vertex`, one line per
    /// source vertex in source order) and DIR/<pair>/peer.json (seconds)
    /// for every pair with ground truth, e.g. pyfm=OUT of peers/pyfm/run.sh.
    #[arg(long = "peer", value_name = "NAME=DIR", value_parser = crate::peer::parse_peer)]
    peers: Vec<crate::peer::PeerArg>,
    /// No dense maps (by default every pair with ground truth also gets
    /// isocorr's dense map, scored over all its vertices).
    #[arg(long)]
    no_dense: bool,
}

fn solver_name(m: Method) -> &'static str {
    match m {
        Method::EdgeDijkstra => "edge-graph Dijkstra (`dijkstra`)",
        Method::FastMarching => "fast marching (`fmm`)",
    }
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse::<Method>().map_err(|e| e.to_string())
}

/// One manifest row, as written.
#[derive(Debug, Clone)]
struct Row {
    line: usize,
    name: String,
    group: String,
    source: String,
    target: String,
    ground_truth: String,
    landmarks: Option<String>,
    symmetry: Option<String>,
    radius: Option<f64>,
    bases: Option<usize>,
    dims: Option<usize>,
    max_iters: Option<usize>,
    largest_component: bool,
    allow_reflection: bool,
    starts: Option<usize>,
    /// From the command line (`--geodesics`, `--truth-geodesics`), the
    /// same for every row; part of the key so `--resume` redoes rows run
    /// with other solvers.
    geodesics: Method,
    truth_geodesics: Method,
    /// From the command line (not `--no-dense`): a dense map for pairs
    /// with ground truth.
    dense: bool,
    table3: Option<crate::report::Table3>,
}

impl Row {
    /// Everything of the row that shapes its result (all but its line,
    /// name and group), as written: stored in the result as `eval_row` so
    /// that `--resume` can tell a stale result from a finished one.
    fn key(&self) -> serde_json::Value {
        serde_json::json!({
            "source": self.source,
            "target": self.target,
            "ground_truth": self.ground_truth,
            "landmarks": self.landmarks,
            "symmetry": self.symmetry,
            "radius": self.radius,
            "bases": self.bases,
            "dims": self.dims,
            "max_iters": self.max_iters,
            "largest_component": self.largest_component,
            "allow_reflection": self.allow_reflection,
            "starts": self.starts,
            "geodesics": self.geodesics,
            "truth_geodesics": self.truth_geodesics,
            "dense": self.dense,
        })
    }
}

/// The group of a row without a `group` cell: the name of the folder that
/// holds its source file (`builtin` for built-in shapes, `.` when the
/// path has no folder).
fn default_group(source: &str) -> String {
    if source.starts_with("builtin:") {
        return "builtin".into();
    }
    Path::new(source)
        .parent()
        .and_then(|d| d.file_name())
        .map(|d| d.to_string_lossy().into_owned())
        .unwrap_or_else(|| ".".into())
}

fn bad(path: &Path, line: usize, msg: impl std::fmt::Display) -> CliError {
    CliError::new(
        Failure::BadInput,
        anyhow::anyhow!("{}: line {line}: {msg}", path.display()),
    )
}

fn parse_manifest(path: &Path) -> CliResult<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        CliError::new(
            Failure::BadInput,
            anyhow::anyhow!("{}: cannot read manifest: {e}", path.display()),
        )
    })?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines.next().ok_or_else(|| bad(path, 1, "empty manifest"))?;
    let cols: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
    for required in ["name", "source", "target", "ground_truth"] {
        if !cols.iter().any(|c| c == required) {
            return Err(bad(
                path,
                1,
                format!("the header needs a '{required}' column (found {cols:?})"),
            ));
        }
    }
    let mut rows = Vec::new();
    let mut names = std::collections::BTreeSet::new();
    for (i, l) in lines {
        let line = i + 1;
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != cols.len() {
            return Err(bad(
                path,
                line,
                format!("{} cells, the header has {}", cells.len(), cols.len()),
            ));
        }
        let get = |name: &str| {
            cols.iter()
                .position(|c| c == name)
                .map(|k| cells[k])
                .filter(|c| !c.is_empty())
        };
        fn num<T: std::str::FromStr>(
            path: &Path,
            line: usize,
            col: &str,
            v: Option<&str>,
        ) -> CliResult<Option<T>> {
            v.map(|s| {
                s.parse::<T>()
                    .map_err(|_| bad(path, line, format!("'{col}' is not a number: {s:?}")))
            })
            .transpose()
        }
        let name = get("name")
            .ok_or_else(|| bad(path, line, "empty name"))?
            .to_string();
        if !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(bad(
                path,
                line,
                format!("name {name:?} may hold only letters, digits, '-', '_' and '.'"),
            ));
        }
        if !names.insert(name.clone()) {
            return Err(bad(path, line, format!("name {name:?} appears twice")));
        }
        let source = get("source")
            .ok_or_else(|| bad(path, line, "empty source"))?
            .to_string();
        // an optional true/false cell (empty: false)
        let flag = |col: &str| match get(col) {
            None | Some("false") => Ok(false),
            Some("true") => Ok(true),
            Some(other) => Err(bad(
                path,
                line,
                format!("'{col}' is true or false, not {other:?}"),
            )),
        };
        let allow_reflection = flag("allow_reflection")?;
        let largest_component = flag("largest_component")?;
        rows.push(Row {
            line,
            group: get("group")
                .map(str::to_string)
                .unwrap_or_else(|| default_group(&source)),
            source,
            target: get("target")
                .ok_or_else(|| bad(path, line, "empty target"))?
                .to_string(),
            ground_truth: get("ground_truth").unwrap_or("none").to_string(),
            landmarks: get("landmarks").map(str::to_string),
            symmetry: get("symmetry").map(str::to_string),
            radius: num(path, line, "radius", get("radius"))?,
            bases: num(path, line, "bases", get("bases"))?,
            dims: num(path, line, "dims", get("dims"))?,
            max_iters: num(path, line, "max_iters", get("max_iters"))?,
            largest_component,
            allow_reflection,
            starts: num(path, line, "starts", get("starts"))?,
            geodesics: Method::default(),
            truth_geodesics: Method::FastMarching,
            dense: true,
            table3: get("table3")
                .map(crate::report::Table3::parse)
                .transpose()
                .map_err(|e| bad(path, line, e))?,
            name,
        });
    }
    Ok(rows)
}

/// Where manifest paths point.
struct Resolver {
    manifest_dir: PathBuf,
    data: PathBuf,
}

impl Resolver {
    fn path(&self, p: &str) -> PathBuf {
        match p.strip_prefix("$ISOCORR_DATA/") {
            Some(rest) => self.data.join(rest),
            None => self.manifest_dir.join(p),
        }
    }
    /// The mesh a manifest cell names, its warnings, and the name to
    /// record for it.
    fn mesh(
        &self,
        p: &str,
        opts: &LoadOptions,
    ) -> Result<(TriMesh, Vec<MeshWarning>, String), String> {
        let file = self.path(p);
        let shown = if p.starts_with(BUILTIN_CREATURE) {
            p.to_string()
        } else {
            file.display().to_string()
        };
        named_mesh(p, &file, opts)
            .map(|(m, w)| (m, w, shown))
            .map_err(|e| format!("{}", e.error))
    }
}

/// What one finished pair gives the summary.
#[derive(Debug, Clone)]
struct PairResult {
    /// Measures of the result (the chosen hypothesis's maps).
    measures: MatchMeasures,
    /// Measures of the maps EM reached from the first start alone: the
    /// paper's single start, what `--starts 1` gives (see [`single_start`]).
    single_start: MatchMeasures,
    /// The confidence verdict of the result.
    verdict: Verdict,
    /// EM hypotheses (starts) tried.
    hypotheses: usize,
    /// EM time for all of them, ms.
    em_ms: f64,
    /// |S|, |T|.
    bases: (usize, usize),
    /// Wall time of the pair (from its result file under `--resume`), s.
    seconds: f64,
    /// The method's own time (loading to dense map; measuring against the
    /// ground truth left out), s.
    method_seconds: f64,
}

/// The method's own time of a result file's `timings_ms`, in seconds:
/// every stage from loading to the dense map, measurement left out.
fn method_seconds(t: &serde_json::Value) -> f64 {
    [
        "load",
        "prepare",
        "sampling",
        "geodesics",
        "spectral",
        "em",
        "refine",
        "dense",
    ]
    .iter()
    .filter_map(|k| t[*k].as_f64())
    .sum::<f64>()
        / 1e3
}

/// What one pair produced: its result, or why it failed.
struct Outcome {
    row: Row,
    result: Result<PairResult, String>,
}

fn verdict_of(v: &serde_json::Value) -> Option<Verdict> {
    match v.as_str()? {
        "confident" => Some(Verdict::Confident),
        "ambiguous" => Some(Verdict::Ambiguous),
        _ => None,
    }
}

/// A finished pair's result file, if complete, readable and made from
/// this very row.
fn finished(file: &Path, row: &Row) -> Option<PairResult> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(file).ok()?).ok()?;
    if v.get("eval_row")? != &row.key() {
        return None;
    }
    ResultFile::check(&v, file).ok()?;
    let measures = |x: &serde_json::Value| serde_json::from_value::<MatchMeasures>(x.clone()).ok();
    let n = |side: &str| v[side]["bases"].as_array().map(Vec::len);
    Some(PairResult {
        measures: measures(v.get("measures")?)?,
        single_start: measures(v.get("single_start")?.get("measures")?)?,
        verdict: verdict_of(&v["confidence"]["verdict"])?,
        hypotheses: v["confidence"]["hypotheses"].as_u64()? as usize,
        em_ms: v["timings_ms"]["em"].as_f64()?,
        bases: (n("source")?, n("target")?),
        seconds: v["timings_ms"]["total"].as_f64()? / 1e3,
        method_seconds: method_seconds(&v["timings_ms"]),
    })
}

/// Measures of the maps from the first start, the paper's single start:
/// [`isocorr::hypotheses::starts`] puts the best-ranked sign pattern
/// (no exchange) first, the one start that `--starts 1` runs, and EM from
/// it is deterministic, so its maps are those of a `--starts 1` run
/// (a test compares the two) without a second match. The spectral
/// baseline does not depend on the start. When the first start was
/// chosen its maps are the result's, so its measures are too; otherwise
/// they are measured here, on the meshes prepared again: `run_match`
/// (match_cmd, another area) does not hand its prepared meshes back.
/// Measured on manifests/paper.csv: 40 of 65 pairs prepared again,
/// 2.9 s of the eval's 72.6 s.
fn single_start(
    m: &Match,
    measures: &MatchMeasures,
    meshes: (TriMesh, TriMesh),
    truth: Option<&GroundTruth>,
    landmarks: Option<&Landmarks>,
) -> MatchMeasures {
    if m.confidence.chosen == 0 {
        return measures.clone();
    }
    let (ps, pt) = rayon::join(
        || PreparedMesh::new(meshes.0, Parallelism::Rayon),
        || PreparedMesh::new(meshes.1, Parallelism::Rayon),
    );
    let em = &m.hypotheses[0].em;
    let f = |map| m.measure(map, &ps, &pt, truth, landmarks);
    MatchMeasures {
        initial_one_to_one: f(&em.initial_one_to_one),
        one_to_one: f(&em.one_to_one),
        many_to_one: f(&em.many_to_one),
        spectral_baseline: measures.spectral_baseline.clone(),
        // the single start is not refined: its row of `refined` stays empty
        refined: None,
        dense: None,
    }
}

/// The row's ground truth on the loaded meshes.
fn ground_truth(
    row: &Row,
    res: &Resolver,
    sm: &TriMesh,
    tm: &TriMesh,
) -> Result<Option<GroundTruth>, String> {
    Ok(match row.ground_truth.as_str() {
        "none" => None,
        "identity" => Some(GroundTruth::check_identity(sm, tm).map_err(|e| e.to_string())?),
        file => Some(GroundTruth::from_file(&res.path(file), sm, tm).map_err(|e| e.to_string())?),
    })
}

/// The pairs with ground truth, for scoring dense maps ([`crate::peer`]).
fn dense_specs<'a>(
    rows: &'a [Row],
    res: &'a Resolver,
    out_dir: &Path,
) -> Vec<crate::peer::PairSpec<'a>> {
    rows.iter()
        .filter(|r| r.ground_truth != "none")
        .map(|row| crate::peer::PairSpec {
            name: &row.name,
            group: &row.group,
            load: Box::new(move || {
                let opts = LoadOptions {
                    largest_component: row.largest_component,
                };
                let (sm, tm) = rayon::join(
                    || res.mesh(&row.source, &opts),
                    || res.mesh(&row.target, &opts),
                );
                let ((source, ..), (target, ..)) = (sm?, tm?);
                let truth = ground_truth(row, res, &source, &target)?
                    .ok_or_else(|| "no ground truth".to_string())?;
                Ok(crate::peer::LoadedPair {
                    source,
                    target,
                    truth,
                })
            }),
            result_file: out_dir.join("pairs").join(format!("{}.json", row.name)),
            radius: row.radius,
        })
        .collect()
}

fn run_row(row: &Row, res: &Resolver, out_dir: &Path, resume: bool) -> Result<PairResult, String> {
    let file = out_dir.join("pairs").join(format!("{}.json", row.name));
    if resume {
        if let Some(done) = finished(&file, row) {
            return Ok(done);
        }
    }
    let start = Instant::now();
    let load_opts = LoadOptions {
        largest_component: row.largest_component,
    };
    let (sm, tm) = rayon::join(
        || res.mesh(&row.source, &load_opts),
        || res.mesh(&row.target, &load_opts),
    );
    let ((sm, sw, sp), (tm, tw, tp)) = (sm?, tm?);
    let truth = ground_truth(row, res, &sm, &tm)?;
    let landmarks = match (&row.landmarks, &row.symmetry) {
        (Some(l), Some(y)) => Some(
            Landmarks::from_files(&res.path(l), &res.path(y), sm.n_vertices())
                .map_err(|e| e.to_string())?,
        ),
        (None, None) => None,
        _ => return Err("'landmarks' and 'symmetry' go together".into()),
    };
    let load = start.elapsed().as_secs_f64() * 1e3;
    let method = MethodArgs {
        spacing: SpacingArgs {
            radius: row.radius,
            bases: row.bases,
        },
        dims: row.dims.unwrap_or(6),
        max_iters: row.max_iters.unwrap_or(20),
        allow_reflection: row.allow_reflection,
        starts: row.starts.unwrap_or(64),
        geodesics: row.geodesics,
        truth_geodesics: row.truth_geodesics,
        no_refine: false,
        quiet: true,
        memory_limit_mib: 16384,
    };
    let opts = isocorr::pipeline::MatchOptions {
        dense: (row.dense && truth.is_some()).then(Default::default),
        ..method
            .options(truth.is_some())
            .map_err(|e| format!("{}", e.error))?
    };
    let (sp, tp) = (PathBuf::from(sp), PathBuf::from(tp));
    let meshes = (sm.clone(), tm.clone());
    let truth_kept = truth.clone();
    let (mut value, m, measures) = run_match(
        Input {
            path: &sp,
            mesh: sm,
            warnings: sw,
        },
        Input {
            path: &tp,
            mesh: tm,
            warnings: tw,
        },
        &load_opts,
        truth,
        &row.ground_truth,
        landmarks.as_ref(),
        &opts,
        true,
        Timing { load, total: start },
    )
    .map_err(|e| format!("{}", e.error))?;
    let single = single_start(
        &m,
        &measures,
        meshes,
        truth_kept.as_ref(),
        landmarks.as_ref(),
    );
    value["single_start"] = serde_json::json!({
        "hypothesis": 0,
        "start": m.hypotheses[0].start,
        "measures": single,
    });
    value["eval_row"] = row.key();
    let mut bytes = serde_json::to_vec_pretty(&value).map_err(|e| e.to_string())?;
    bytes.push(b'\n');
    write_atomic(&file, &bytes).map_err(|e| format!("cannot write {}: {e}", file.display()))?;
    Ok(PairResult {
        measures,
        single_start: single,
        verdict: m.confidence.verdict,
        hypotheses: m.confidence.hypotheses,
        em_ms: m.timings.em,
        bases: (m.source_sample.len(), m.target_sample.len()),
        seconds: start.elapsed().as_secs_f64(),
        method_seconds: method_seconds(&value["timings_ms"]),
    })
}

/// summary.md's table of the refined map beside the many-to-one map it
/// started from (pairs with ground truth), with medians.
fn refined_section(outcomes: &[Outcome]) -> String {
    use std::fmt::Write as _;
    let rows: Vec<(&str, &MapMeasures, &MapMeasures)> = outcomes
        .iter()
        .filter_map(|o| {
            let r = o.result.as_ref().ok()?;
            let refined = r.measures.refined.as_ref()?;
            (refined.ground_truth.is_some() && !o.row.name.starts_with("table1-")).then_some((
                o.row.name.as_str(),
                &r.measures.many_to_one,
                refined,
            ))
        })
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n## The refined map (vertex level) beside the many-to-one map it starts from\n\n\
         D_iso and D_grd in multiples of r; Princeton: mean error / √area over the source bases. \
         Table 1's sweep rows are left out (one pair at four N).\n\n\
         | pair | D_iso many-1 | D_iso refined | D_grd many-1 | D_grd refined | Princeton many-1 | Princeton refined |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let g = |m: &MapMeasures| {
        m.ground_truth
            .as_ref()
            .map(|g| (g.D_grd_r, g.princeton_mean))
    };
    let mut cols: [Vec<f64>; 6] = Default::default();
    for (name, a, b) in &rows {
        let (ga, gb) = (
            g(a).unwrap_or((f64::NAN, f64::NAN)),
            g(b).unwrap_or((f64::NAN, f64::NAN)),
        );
        let v = [a.D_iso_r, b.D_iso_r, ga.0, gb.0, ga.1, gb.1];
        for (c, x) in cols.iter_mut().zip(v) {
            c.push(x);
        }
        let _ = writeln!(
            s,
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4} |",
            v[0], v[1], v[2], v[3], v[4], v[5]
        );
    }
    let m: Vec<f64> = cols.iter().map(|c| crate::report::median(c)).collect();
    let _ = writeln!(
        s,
        "| **median over {} pairs** | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4} |",
        rows.len(),
        m[0],
        m[1],
        m[2],
        m[3],
        m[4],
        m[5]
    );
    s
}

fn cell(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.6}")).unwrap_or_default()
}

/// The summary.csv header; [`csv_row`] writes its lines (method
/// `isocorr`), [`crate::peer::csv_rows`] those of dense maps.
const CSV_HEADER: &str = "name,group,stage,source_bases,target_bases,D_iso_r,d_iso_max_r,D_grd_r,d_grd_max_r,princeton_mean,princeton_le_0.25,flip,verdict,hypotheses,single_start_D_iso_r,single_start_D_grd_r,single_start_flip,seconds,error,method\n";

/// One summary.csv line: of stage `stage` of a finished pair (`Some`:
/// the result's measures of that stage and the single start's), or of a
/// failed one (`None`, with its error).
fn csv_row(
    s: &mut String,
    row: &Row,
    stage: &str,
    m: Option<(&PairResult, &MapMeasures, Option<&MapMeasures>)>,
    err: &str,
) {
    let of =
        |mm: Option<&MapMeasures>, f: &dyn Fn(&MapMeasures) -> Option<f64>| cell(mm.and_then(f));
    let opt = |f: &dyn Fn(&MapMeasures) -> Option<f64>| of(m.map(|m| m.1), f);
    let single = |f: &dyn Fn(&MapMeasures) -> Option<f64>| of(m.and_then(|m| m.2), f);
    let known = |f: &dyn Fn(&PairResult) -> String| m.map(|m| f(m.0)).unwrap_or_default();
    let flip = |mm: Option<&MapMeasures>| {
        mm.and_then(|m| m.flip.as_ref())
            .map(|f| f.flip.to_string())
            .unwrap_or_default()
    };
    let d_grd = |m: &MapMeasures| m.ground_truth.as_ref().map(|g| g.D_grd_r);
    let _ = writeln!(
        s,
        "{},{},{stage},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},isocorr",
        row.name,
        row.group,
        known(&|r| r.bases.0.to_string()),
        known(&|r| r.bases.1.to_string()),
        opt(&|m| Some(m.D_iso_r)),
        opt(&|m| Some(m.d_iso_max_r)),
        opt(&d_grd),
        opt(&|m| m.ground_truth.as_ref().map(|g| g.d_grd_max_r)),
        opt(&|m| m.ground_truth.as_ref().map(|g| g.princeton_mean)),
        opt(&|m| m.ground_truth.as_ref().map(|g| g.princeton_le_025)),
        flip(m.map(|m| m.1)),
        known(&|r| crate::report::verdict_name(r.verdict).to_string()),
        known(&|r| r.hypotheses.to_string()),
        single(&|m| Some(m.D_iso_r)),
        single(&d_grd),
        flip(m.and_then(|m| m.2)),
        known(&|r| format!("{:.3}", r.seconds)),
        err.replace([',', '\n'], ";"),
    );
}

pub fn eval_command(a: EvalArgs) -> CliResult<()> {
    let mut rows = parse_manifest(&a.manifest)?;
    for r in &mut rows {
        r.geodesics = a.geodesics;
        r.truth_geodesics = a.truth_geodesics;
        r.dense = !a.no_dense;
    }
    if a.jobs == 0 {
        return Err(CliError::new(
            Failure::BadOptions,
            anyhow::anyhow!("--jobs must be at least 1"),
        ));
    }
    let res = Resolver {
        manifest_dir: a
            .manifest
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
        data: a
            .data
            .clone()
            .or_else(|| std::env::var_os("ISOCORR_DATA").map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from("../shared/data")),
    };
    let pairs_dir = a.out.join("pairs");
    std::fs::create_dir_all(&pairs_dir).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot create {}: {e}", pairs_dir.display()),
        )
    })?;
    let bar = if a.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(rows.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} pairs, {elapsed} elapsed, about {eta} left  {msg}",
        )
        .expect("valid template"),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
        .build()
        .map_err(|e| CliError::new(Failure::Internal, e))?;
    let started = Instant::now();
    let outcomes: Vec<Outcome> = pool.install(|| {
        use rayon::prelude::*;
        rows.par_iter()
            .map(|row| {
                // A panic in one pair is that pair's failure, not the run's.
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run_row(row, &res, &a.out, a.resume)
                }))
                .unwrap_or_else(|_| Err("internal error (panic) while matching this pair".into()));
                bar.inc(1);
                bar.set_message(row.name.clone());
                Outcome {
                    row: row.clone(),
                    result,
                }
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut csv = String::from(CSV_HEADER);
    for o in &outcomes {
        match &o.result {
            Ok(r) => {
                let single = r.single_start.stages();
                for (stage, mm) in r.measures.stages() {
                    let single = single.iter().find(|(s, _)| *s == stage).map(|x| x.1);
                    csv_row(&mut csv, &o.row, stage, Some((r, mm, single)), "");
                }
            }
            Err(e) => csv_row(&mut csv, &o.row, "failed", None, e),
        }
    }
    let write = |name: &str, text: &str| {
        let p = a.out.join(name);
        write_atomic(&p, text.as_bytes()).map_err(|e| {
            CliError::new(
                Failure::Io,
                anyhow::anyhow!("cannot write {}: {e}", p.display()),
            )
        })
    };
    // dense maps: isocorr's own, then the peers' (`--peer`)
    let ours: Vec<crate::peer::DensePair> = outcomes
        .iter()
        .filter_map(|o| {
            let r = o.result.as_ref().ok()?;
            Some(crate::peer::DensePair {
                name: o.row.name.clone(),
                group: o.row.group.clone(),
                result: Ok(crate::peer::DenseScore {
                    measures: r.measures.dense.clone()?,
                    seconds: Some(r.method_seconds),
                }),
            })
        })
        .collect();
    let mut dense = Vec::new();
    if !ours.is_empty() {
        dense.push(crate::peer::DenseRows {
            method: "isocorr".into(),
            pairs: ours,
        });
    }
    if !a.peers.is_empty() {
        dense.extend(crate::peer::score_peers(
            &a.peers,
            &dense_specs(&rows, &res, &a.out),
            a.geodesics,
            a.truth_geodesics,
        ));
    }
    crate::peer::csv_rows(&mut csv, &dense);
    write("summary.csv", &csv)?;
    let view = outcomes_view(&outcomes);
    let plot = match crate::report::princeton_plot(
        &a.out.join("princeton.png"),
        &view,
        crate::peer::plot_series(&dense),
    ) {
        Ok(written) => written.then_some("princeton.png"),
        Err(e) => {
            eprintln!("isocorr: warning: no Princeton plot: {e}");
            None
        }
    };
    let md =
        crate::report::summary_markdown(
            &a.manifest,
            &view,
            started.elapsed().as_secs_f64(),
            plot,
            &format!(
                "the method's base-to-base distances by {}, the ground-truth errors (D_grd, Princeton, flip check) by {} on the target",
                solver_name(a.geodesics),
                solver_name(a.truth_geodesics)
            ),
        );
    let md = md + &refined_section(&outcomes) + &crate::peer::markdown_section(&dense);
    write("summary.md", &md)?;
    let failed = outcomes.iter().filter(|o| o.result.is_err()).count();
    let dense_failed = dense
        .iter()
        .flat_map(|m| &m.pairs)
        .filter(|p| p.result.is_err())
        .count();
    let mut text = format!(
        "isocorr eval: {} pair(s), {} failed, {:.1} s; wrote {}/summary.csv, summary.md and pairs/\n",
        outcomes.len(),
        failed,
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    for o in &outcomes {
        match &o.result {
            // the result map: refined, else the many-to-one map
            Ok(r) => {
                text += &fmt_measures(
                    &o.row.name,
                    r.measures
                        .refined
                        .as_ref()
                        .unwrap_or(&r.measures.many_to_one),
                )
            }
            Err(e) => {
                text += &format!(
                    "  {:<20} FAILED (manifest line {}): {e}\n",
                    o.row.name, o.row.line
                )
            }
        }
    }
    text += &crate::peer::stdout_lines(&dense);
    print_stdout(&text)?;
    if dense_failed > 0 {
        return Err(CliError::new(
            Failure::BadInput,
            anyhow::anyhow!(
                "{dense_failed} dense map(s) of --peer could not be scored (see {}/summary.md)",
                a.out.display()
            ),
        ));
    }
    if failed > 0 {
        return Err(CliError::new(
            Failure::BadInput,
            anyhow::anyhow!(
                "{failed} of {} pair(s) failed (see {}/summary.md)",
                outcomes.len(),
                a.out.display()
            ),
        ));
    }
    Ok(())
}

/// The outcomes as the report reads them.
fn outcomes_view(outcomes: &[Outcome]) -> Vec<crate::report::PairOutcome<'_>> {
    outcomes
        .iter()
        .map(|o| crate::report::PairOutcome {
            name: &o.row.name,
            group: &o.row.group,
            bases: o.row.bases,
            table3: o.row.table3,
            single_start: o.result.as_ref().ok().map(|r| &r.single_start),
            verdict: o.result.as_ref().ok().map(|r| r.verdict),
            em: o.result.as_ref().ok().map(|r| (r.hypotheses, r.em_ms)),
            result: o
                .result
                .as_ref()
                .map(|r| (&r.measures, r.bases.0, r.bases.1, r.seconds))
                .map_err(|e| e.as_str()),
        })
        .collect()
}
